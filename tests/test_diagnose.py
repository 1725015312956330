"""The diagnosis on real, small LAMMPS campaigns: an injected effect is found, a null case is called null,
the shrinkage is measured on a fresh campaign, and the scorer's labels never reach the diagnosis."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from crushgen.diagnose.benchmark import (LAB_COLUMNS, BenchmarkPlan, diagnose_case, metrics, run_benchmark,
                                         write_benchmark_report)
from crushgen.diagnose.signatures import SIGNATURES
from crushgen.diagnose.stages import run_confirm, run_explain
from crushgen.diagnose.report import write_diagnosis

pytestmark = pytest.mark.lammps

#: tiny strong grains; two classes; effects with distinct signatures
TINY = ["packing.spheres=120", "bonds.strength_scale=20"]
SIZES = ["6-9", "18-21"]
EFFECTS = ["porosity", "platen_friction", "rate"]
INJECTED = 0.12  # solid fraction removed in the "laboratory"


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    root = tmp_path_factory.mktemp("diagnose_bench")
    plan = BenchmarkPlan(sizes=SIZES, grains=8, seed=3, overrides=TINY, effects=EFFECTS, probes="first",
                         fixed=[{"truth": "porosity", "theta": INJECTED}, {"truth": "null"}])
    scored = run_benchmark(root, plan, workers=2)
    return root, scored.set_index("truth")


def test_injected_effect_is_found_with_its_strength(bench):
    _, scored = bench
    case = scored.loc["porosity"]
    assert case["call"] == "porosity"
    assert case["theta_fit"] == pytest.approx(INJECTED, abs=0.05)


def test_null_case_is_called_null(bench):
    root, scored = bench
    assert scored.loc["null", "call"] == "null"
    m = metrics(scored.reset_index())
    assert m["false_alarm_rate"] == 0.0 and m["null_cases"] == 1
    text = write_benchmark_report(root).read_text()
    assert "| false_alarm_rate | 0.00 |" in text and "| case001 | null |" in text
    # the power curve: the injected effect's signature predicts a gap above the noise (λ > 1), its
    # detection power is the gap test's (P(χ²_k(λ) > the 5 % critical value)), and the gap the laboratory
    # file showed is a plausible draw of χ²_k(λ); the null case has no λ.  λ stays small here (about 3):
    # the signature is measured on 8 tiny grains, so its own error on ln σ0 (0.12-0.15) is as large as
    # the gap se, and λ saturates near (Δ/se_Δ)² whatever θ is injected.
    from scipy import stats

    power = pd.read_csv(root / "power.csv", keep_default_na=False, na_values=[""]).set_index("case")
    injected = power.loc["case000"]
    k, lam = int(injected["statistics"]), float(injected["noncentrality"])
    assert lam > 1
    assert injected["detection_power"] == pytest.approx(stats.ncx2.sf(stats.chi2.isf(0.05, k), k, lam))
    assert injected["observed_chi2"] > stats.chi2.isf(0.05, k)  # and the test did see it
    assert 0.005 < stats.ncx2.cdf(injected["observed_chi2"], injected["statistics"], injected["noncentrality"]) < 0.995
    assert pd.isna(power.loc["case001", "noncentrality"]) and power.loc["case001", "truth"] == "null"
    assert (root / "power.png").stat().st_size > 10_000 and "Power curve" in text


def test_diagnosis_sees_only_the_laboratory_file(bench, tmp_path):
    root, _ = bench
    calls = json.loads((root / "diagnoses.json").read_text())
    for case in ("case000", "case001"):
        lab = root / "cases" / case / "lab.csv"
        assert list(pd.read_csv(lab).columns) == LAB_COLUMNS
        # the hidden labels and the case campaigns moved out of reach: the very same diagnosis
        hidden = tmp_path / f"hidden-{case}"
        shutil.move(root / "truth", hidden)
        try:
            again = diagnose_case(lab, root / "baseline", root / "signatures" / SIGNATURES)
        finally:
            shutil.move(hidden, root / "truth")
        assert again == calls[case]
    assert not {"truth", "theta_true", "seed"} & {k for c in calls.values() for k in c}


def test_explain_then_confirm_measures_the_shrinkage_on_a_held_out_class(bench):
    root, _ = bench
    lab = root / "cases" / "case000" / "lab.csv"
    # into the benchmark's directory: the signature sweeps there are resumed, not crushed again
    result = run_explain(root / "baseline", str(lab), root, effects=EFFECTS, grains=8, fit_sizes=["18-21"],
                         probes="first")
    assert result.verdict == "porosity"
    assert (root / "gap.png").stat().st_size > 0 and (root / "signatures.png").stat().st_size > 0
    confirmation = run_confirm(root / "baseline", str(lab), root, workers=2)
    fitted = confirmation.summary.set_index("classes").loc["fitted"]
    # measured on a fresh campaign: most of the standardised squared gap of the fitted class is gone
    assert fitted["remaining_share"] < 0.5, confirmation.table
    # the held-out small class barely feels porosity at 120 spheres: θ fitted on the large class must
    # not open a gap there (fresh grains, measured)
    held = confirmation.table[~confirmation.table["fitted_on"]]
    assert len(held) and (abs(held["gap_after"] / held["se_after"]) < 2.5).all(), held
    record = json.loads((root / "confirmation.json").read_text())
    assert record["provenance"]["confirm_spec"]["seed"] != json.loads((root / "baseline" / "sweep.json").read_text())["seed"]
    text = write_diagnosis(root).read_text()
    assert "held out" in text and "porosity" in text
