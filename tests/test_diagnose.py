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
from crushgen.diagnose.stages import confirmation_stem, run_confirm, run_explain
from crushgen.diagnose.report import write_diagnosis

pytestmark = pytest.mark.lammps

#: tiny strong grains; two classes; effects with distinct signatures.  The injected effect keeps
#: every grain's packing (common random numbers hold), so eight paired grains measure its signature
#: well above its noise; an effect that re-packs the grains (porosity) would need many more.
TINY = ["packing.spheres=120", "bonds.strength_scale=20"]
SIZES = ["6-9", "18-21"]
EFFECTS = ["cohesion", "platen_friction", "rate"]
INJECTED = -0.8  # the "laboratory"'s bond cohesion is 2^-0.8 = 0.57 of the model's


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    root = tmp_path_factory.mktemp("diagnose_bench")
    plan = BenchmarkPlan(sizes=SIZES, grains=8, seed=3, overrides=TINY, effects=EFFECTS, probes="first",
                         fixed=[{"truth": "cohesion", "theta": INJECTED}, {"truth": "null"}])
    scored = run_benchmark(root, plan, workers=2)
    return root, scored.set_index("truth")


def test_injected_effect_is_found_with_its_strength(bench):
    _, scored = bench
    case = scored.loc["cohesion"]
    assert case["call"] == "cohesion"
    assert case["theta_fit"] == pytest.approx(INJECTED, abs=0.3)


def test_null_case_is_called_null(bench):
    root, scored = bench
    assert scored.loc["null", "call"] == "null"
    m = metrics(scored.reset_index())
    assert m["false_alarm_rate"] == 0.0 and m["null_cases"] == 1
    text = write_benchmark_report(root).read_text()
    assert "| false_alarm_rate | 0.00 |" in text and "| case001 | null |" in text
    # the scorecard against the targets: each line on its own cases, a line without cases not judged
    card = pd.read_csv(root / "scorecard.csv").set_index("figure")
    assert "Against the targets" in text
    assert card.loc["null cases: false alarms", "value"] == 0.0 and card.loc["null cases: false alarms", "met"]
    covered = card.loc["named cases: θ's 95 % interval covers the truth"]
    assert covered["cases"] == 1 and covered["value"] in (0.0, 1.0)
    outside = card.loc[[f for f in card.index if f.startswith("out-of-library")][0]]
    assert outside["cases"] == 0 and pd.isna(outside["met"])
    calls = json.loads((root / "diagnoses.json").read_text())
    lo, hi = calls["case000"]["theta_ci95"]["cohesion"]
    assert lo <= calls["case000"]["theta_single"]["cohesion"] <= hi
    assert calls["case000"]["theta_single"]["cohesion"] == pytest.approx(scored.loc["cohesion", "theta_fit"])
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
            again = diagnose_case(lab, root / "cases" / case / "baseline", root / "signatures" / SIGNATURES)
        finally:
            shutil.move(hidden, root / "truth")
        assert again == calls[case]
    assert not {"truth", "theta_true", "seed"} & {k for c in calls.values() for k in c}


def test_a_fit_on_the_edge_of_the_measured_range_asks_the_benchmark_for_a_further_probe(bench, tmp_path):
    """As `diagnose explain` does by default: a θ that ends on the edge of what the probes measured is
    measured there before it is trusted (here a laboratory far weaker than any probe pushes cohesion to
    1.5 × its probe), and the fit is repeated on the signatures with that probe; at most ``rounds`` times."""
    root, _ = bench
    lab = pd.read_csv(root / "cases" / "case000" / "lab.csv")
    lab["sigma_mpa"] *= 0.2
    weak = tmp_path / "weak.csv"
    lab.to_csv(weak, index=False)
    table = pd.read_parquet(root / "signatures" / SIGNATURES)
    asked = []

    def further(more):
        asked.append(more)
        return table

    args = (weak, root / "cases" / "case000" / "baseline", root / "signatures" / SIGNATURES)
    call = diagnose_case(*args, further=further, rounds=1)
    assert asked == [{"cohesion": [-1.5]}], asked
    assert call["theta_single"]["cohesion"] == pytest.approx(-1.5)
    assert diagnose_case(*args, further=further, rounds=0) == diagnose_case(*args) == call
    assert len(asked) == 1


def test_a_benchmark_is_rescored_with_the_travel_at_the_peak_crushing_nothing(bench, tmp_path):
    """The same cases, baselines and signatures, with laboratory files that also record the platen travel
    at the peak (a laboratory's force-displacement curves give it): the diagnosis fits the mean ln
    travel too, and nothing is crushed."""
    from typer.testing import CliRunner

    from crushgen.cli import app
    from crushgen.diagnose.benchmark import RESCORE, TRAVEL_COLUMN, rescore_benchmark

    root, scored = bench
    before = sorted(p.name for p in root.glob("**/runs/*"))
    dest = tmp_path / "travel"
    out = CliRunner().invoke(app, ["diagnose", "benchmark", "--out", str(dest), "--rescore-from", str(root),
                                   "--lab-travel"])
    assert out.exit_code == 0, out.output
    assert "2 of 2 cases finished" in out.output
    assert sorted(p.name for p in root.glob("**/runs/*")) == before  # nothing crushed
    for case in ("case000", "case001"):
        lab = pd.read_csv(dest / "cases" / case / "lab.csv")
        assert list(lab.columns) == [*LAB_COLUMNS, TRAVEL_COLUMN] and (lab[TRAVEL_COLUMN] > 0).all()
        source = pd.read_csv(root / "cases" / case / "lab.csv")
        assert sorted(lab["sigma_mpa"]) == pytest.approx(sorted(source["sigma_mpa"]))
    calls = json.loads((dest / "diagnoses.json").read_text())
    plain = json.loads((root / "diagnoses.json").read_text())
    assert calls["case000"]["statistics"] == plain["case000"]["statistics"] + len(SIZES)  # ln travel per class
    assert calls["case000"]["call"] == "cohesion"  # cohesion barely moves the travel: the call stands
    text = (dest / "benchmark.md").read_text()
    assert f"Rescored from `{root}`" in text and "travel at the peak" in text
    assert json.loads((dest / RESCORE).read_text())["lab_travel"] is True
    with pytest.raises(ValueError, match="directory of its own"):
        rescore_benchmark(root, root)


def test_every_case_has_a_baseline_of_its_own_and_none_shares_the_signatures_seeds(bench):
    """Independent cases: a user's baseline is one draw, so each case gets its own, with grains no
    other campaign of the benchmark has; the signature baseline is used for the signatures only."""
    from crushgen.runs.sweep import SweepSpec

    root, _ = bench
    specs = {"signatures": json.loads((root / "baseline" / "sweep.json").read_text())}
    for case in ("case000", "case001"):
        specs[case] = json.loads((root / "cases" / case / "baseline" / "sweep.json").read_text())
        specs[f"lab-{case}"] = json.loads((root / "truth" / "sims" / case / "sweep.json").read_text())
    seeds = {name: {SweepSpec.from_dict(sp).grain_seed(size, i) for size in SIZES for i in range(8)}
             for name, sp in specs.items()}
    names = list(seeds)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert not seeds[a] & seeds[b], (a, b)
    report = (root / "benchmark.md").read_text()
    assert "a baseline campaign of its own" in report


def test_a_benchmark_committed_without_its_run_directories_resumes_with_nothing_to_crush(bench, tmp_path):
    """A long benchmark runs in parts on machines that come and go: its tables alone (every sweep's
    sweep.json and results.parquet, not runs/) are enough to resume it elsewhere; it counts its crushes
    from the tables, and the very same cases are scored again."""
    root, scored = bench
    meta = json.loads((root / "benchmark.json").read_text())
    rows = sum(len(pd.read_parquet(f.parent / "results.parquet")) for f in root.glob("**/sweep.json"))
    assert meta["crushes"] == rows == sum(1 for _ in root.glob("**/runs/*/result.json")) > 0
    clone = tmp_path / "clone"
    shutil.copytree(root, clone, ignore=shutil.ignore_patterns("runs", ".lock"))
    assert not list(clone.glob("**/runs"))
    plan = BenchmarkPlan(**{k: v for k, v in json.loads((root / "plan.json").read_text()).items()})
    # on another machine the rows' recorded run directories are gone (while they exist, the clone's rows
    # name another sweep's runs and are refused: tests/test_storage.py)
    hidden = tmp_path / "original"
    shutil.move(root, hidden)
    try:
        again = run_benchmark(clone, plan, workers=1).set_index("truth")
    finally:
        shutil.move(hidden, root)
    assert not any(any(d.iterdir()) for d in clone.glob("**/runs"))  # nothing crushed
    assert again["call"].to_dict() == scored["call"].to_dict()
    resumed = json.loads((clone / "benchmark.json").read_text())
    assert resumed["crushes"] == rows
    # the resume's time is added to the first run's, which the running record kept
    assert json.loads((root / "wall_time.json").read_text())["wall_time_s"] == meta["wall_time_s"]
    assert resumed["wall_time_s"] > meta["wall_time_s"] > 0


def test_an_interim_score_diagnoses_only_the_finished_cases(bench, tmp_path):
    """A benchmark of hours is checked while it runs: `--interim` diagnoses the cases whose laboratory
    and own baseline are complete, scores them as the finished benchmark would, and crushes nothing."""
    from typer.testing import CliRunner

    from crushgen.cli import app
    from crushgen.diagnose.benchmark import finished_cases, interim_score

    root, scored = bench
    clone = tmp_path / "running"
    shutil.copytree(root, clone, ignore=shutil.ignore_patterns(".lock"))
    (clone / "diagnoses.json").unlink()
    (clone / "benchmark.json").unlink()
    before = sorted(p.name for p in clone.glob("**/runs/*"))
    # case001's own baseline lacks a grain (a benchmark stopped within it): not finished
    own = clone / "cases" / "case001" / "baseline"
    results = pd.read_parquet(own / "results.parquet")
    results.iloc[1:].to_parquet(own / "results.parquet")
    assert [c["case"] for c in finished_cases(clone)] == ["case000"]
    interim, planned = interim_score(clone)
    assert planned == 2 and interim["case"].tolist() == ["case000"]
    pd.testing.assert_series_equal(interim.set_index("truth").loc["cohesion"], scored.loc["cohesion"])
    out = CliRunner().invoke(app, ["diagnose", "benchmark", "--out", str(clone), "--interim"])
    assert out.exit_code == 0, out.output
    assert "1 of 2 cases finished" in out.output
    text = (clone / "benchmark.md").read_text()
    assert "interim: 1 diagnosed so far" in text and "| case000 | cohesion |" in text and "case001" not in text
    assert sorted(p.name for p in clone.glob("**/runs/*")) == before  # nothing crushed
    # a folder without drawn cases is refused with the option named
    empty = CliRunner().invoke(app, ["diagnose", "benchmark", "--out", str(tmp_path / "none"), "--interim"])
    assert empty.exit_code != 0 and "--out" in empty.output


def test_explain_then_confirm_measures_the_shrinkage_on_a_held_out_class(bench):
    root, _ = bench
    lab = root / "cases" / "case000" / "lab.csv"
    # into the benchmark's directory: the signature sweeps there are resumed, not crushed again
    result = run_explain(root / "baseline", str(lab), root, effects=EFFECTS, grains=8, fit_sizes=["18-21"],
                         probes="first")
    # fitted on one class of 8 tiny grains the attribution finds the injected effect and its strength; the
    # verdict may still be "unexplained", as it is at this seed: ln σ0 and 1/m leave one degree of freedom,
    # whose residual (χ² 5.1, p = 0.024) fails the 5 % test, as a true effect does in about 5 % of draws
    # (more at 8 grains, whose bootstrap se of 1/m is about 13 % too small)
    best = min(result.candidates, key=lambda c: c.aicc)
    assert best.name == "cohesion" and best.weight > 0.5
    assert best.theta[0] == pytest.approx(INJECTED, abs=0.3)
    assert result.verdict in ("cohesion", "unexplained")
    assert (root / "gap.png").stat().st_size > 0 and (root / "signatures.png").stat().st_size > 0
    if result.verdict != "cohesion":
        with pytest.raises(ValueError, match="confirm a candidate by name"):
            run_confirm(root / "baseline", str(lab), root, workers=2)
    confirmation = run_confirm(root / "baseline", str(lab), root, workers=2, effect="cohesion")
    fitted = confirmation.summary.set_index("classes").loc["fitted"]
    # measured on a fresh campaign: most of the standardised squared gap of the fitted class is gone
    assert fitted["remaining_share"] < 0.5, confirmation.table
    # θ fitted on the large class alone must not open a gap in the held-out small class (fresh grains,
    # measured): the fixed-count model is scale-free, so cohesion acts alike in both
    held = confirmation.table[~confirmation.table["fitted_on"]]
    assert len(held) and (abs(held["gap_after"] / held["se_after"]) < 2.5).all(), held
    explanation = json.loads((root / "explanation.json").read_text())
    stem = confirmation_stem(explanation, "cohesion")
    assert stem == ("confirmation" if result.verdict == "cohesion" else "confirmation-cohesion")
    record = json.loads((root / f"{stem}.json").read_text())
    assert record["provenance"]["confirm_spec"]["seed"] != json.loads((root / "baseline" / "sweep.json").read_text())["seed"]
    # a second candidate is confirmed into the same directory on a campaign of its own; the first stays
    first = (root / f"{stem}.json").read_bytes()
    other = next(c.name for c in result.candidates if c.name != "cohesion")
    run_confirm(root / "baseline", str(lab), root, workers=2, effect=other)
    second = json.loads((root / f"confirmation-{other}.json").read_text())
    assert second["effects"] == [other] and (root / f"confirmation-{other}.csv").exists()
    assert second["provenance"]["confirm_campaign"] != record["provenance"]["confirm_campaign"]
    assert (root / f"{stem}.json").read_bytes() == first
    text = write_diagnosis(root).read_text()
    assert "held out" in text and "gap shrinks with cohesion" in text and f"gap shrinks with {other}" in text


def test_signatures_with_modes_measure_the_post_peak_drop_and_the_mode_shifts(bench, tmp_path):
    """Read with their failure modes, the cached probes give signatures of the post-peak drop and of
    the mode fractions too (every run's curve and fragments are read; nothing is crushed again)."""
    from crushgen.analysis.strength_data import from_sweep
    from crushgen.diagnose.effects import get_effects
    from crushgen.diagnose.signatures import measure_signatures

    root, _ = bench
    shutil.copytree(root / "signatures" / "probes", tmp_path / "probes")
    runs_before = sorted(p.name for p in (tmp_path / "probes").rglob("in.crush"))
    table = measure_signatures(root / "baseline", get_effects(["cohesion"]), tmp_path, grains=8, probes="first",
                               modes=True)
    assert sorted(p.name for p in (tmp_path / "probes").rglob("in.crush")) == runs_before
    rows = table.set_index(["statistic", "size_class"])
    for stat in ("post_peak_drop", "mode_I", "mode_III"):
        for size in SIZES:
            delta, se = rows.loc[(stat, size), ["delta", "se"]]
            assert -1.0 <= delta <= 1.0 and se >= 0.0, (stat, size, delta, se)
    base = from_sweep(root / "baseline", modes=True).grains
    assert base["mode"].isin(["I", "II", "III"]).all()
    # a crushed grain loses part of its peak force just after it
    assert base["post_peak_drop"].between(0.0, 1.0).all() and base["post_peak_drop"].max() > 0.1
    assert json.loads((tmp_path / "signatures.json").read_text())["modes"] is True
