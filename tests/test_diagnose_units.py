"""Diagnosis without LAMMPS: data loaders, statistics, gap map, attribution on known signatures, effects."""

from __future__ import annotations

import re

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from crushgen.config import load_config
from crushgen.analysis.strength_data import StrengthData, from_csv, from_study
from crushgen.diagnose.effects import EFFECTS, Effect, get_effects, register
from crushgen.diagnose.explain import NULL, UNEXPLAINED, explain
from crushgen.diagnose.gap import gap_map, holm
from crushgen.analysis.weibull import UnbiasedWeibull
from crushgen.diagnose.stats import FIT_STATS, size_exponent
from .data import CAMPAIGNS, DATA

SIZES = ["6-9", "12-15", "18-21"]


def weibull_grains(sigma0: dict, m: float, n: int, seed: int) -> StrengthData:
    rng = np.random.default_rng(seed)
    rows = [(s, sigma0[s] * rng.weibull(m)) for s in sigma0 for _ in range(n)]
    return StrengthData("synthetic", f"Weibull seed {seed}", grains=pd.DataFrame(rows, columns=["size_class", "sigma"]))


def test_holm_matches_the_step_down_rule():
    p = np.array([0.01, 0.04, 0.03, 0.005])
    # sorted 0.005, 0.01, 0.03, 0.04 -> x4, x3, x2, x1 then running maximum
    assert holm(p).tolist() == pytest.approx([0.03, 0.06, 0.06, 0.02])


def test_same_population_gives_no_significant_gap():
    law = {s: 30e6 for s in SIZES}
    g = gap_map(weibull_grains(law, 3.0, 35, 1), weibull_grains(law, 3.0, 35, 2), n_boot=400)
    assert not g.table["significant"].any(), g.table[g.table["significant"]]
    assert g.verdict.startswith("no significant gap")


def test_shifted_class_is_where_the_gap_lies():
    real = {s: 30e6 for s in SIZES}
    sim = {**real, "18-21": 45e6}
    g = gap_map(weibull_grains(sim, 3.0, 35, 1), weibull_grains(real, 3.0, 35, 2), n_boot=400)
    sig = g.significant
    assert ("ln_sigma0", "18-21") in set(zip(sig["statistic"], sig["size_class"]))
    assert set(sig["size_class"]) <= {"18-21", "all"}
    row = g.table.set_index(["statistic", "size_class"]).loc[("ln_sigma0", "18-21")]
    assert row["ratio"] == pytest.approx(1.5, rel=0.2)


def test_published_summaries_carry_a_parametric_uncertainty():
    exp, sim = from_study("qiu2023", "experiment"), from_study("qiu2023", "simulation")
    g = gap_map(sim, exp, n_boot=400)
    assert g.verdict.startswith("no significant gap")  # the study's own model agrees with its laboratory
    se = g.table.set_index(["statistic", "size_class"]).loc[("ln_sigma0", "9-12"), "se"]
    # asymptotic se of ln σ0 for n = 35, m ≈ 3: sqrt(1.109/35)/3 per side, times sqrt(2)
    assert se == pytest.approx(np.sqrt(2 * 1.109 / 35) / 3.0, rel=0.25)


def test_size_exponent_of_a_power_law_is_recovered():
    from crushgen.diagnose.stats import midpoint

    ln_s0 = {s: np.log(30e6) - 0.5 * np.log(midpoint(s) / 0.01) for s in SIZES}
    assert size_exponent(ln_s0) == pytest.approx(0.5)


def test_csv_forms_and_their_errors(tmp_path):
    grains = tmp_path / "lab.csv"
    grains.write_text("size_class,peak_force_n,d_mm,mode\n6-9,1500,7.5,I\n6-9,1800,7.9,\n6-9,1700,7.7,II\n"
                      "9-12,2500,10.1,III\n9-12,2700,10.4,\n9-12,2200,9.8,I\n")
    data = from_csv(grains)
    assert data.grains["sigma"].iloc[0] == pytest.approx(1500 / 7.5e-3**2)
    assert data.has_modes and data.classes == ["6-9", "9-12"]
    assert "travel_at_peak" not in data.grains  # an optional column the lab lacks is left out, not imputed
    summary = tmp_path / "summary.csv"
    summary.write_text("size_class,sigma0_mpa,m,n\n6-9,36.9,3.09,35\n")
    assert from_csv(summary).summary["sigma0"].iloc[0] == pytest.approx(36.9e6)
    bad = tmp_path / "bad.csv"
    bad.write_text("size_class,strength\n6-9,30\n")
    with pytest.raises(ValueError, match="sigma_mpa.*present: size_class, strength"):
        from_csv(bad)
    wrong = tmp_path / "wrong.csv"
    wrong.write_text("size_class,sigma_mpa\n5-8,30\n")
    with pytest.raises(ValueError, match="line 2: unknown size_class '5-8'; valid: 6-9"):
        from_csv(wrong)


def test_lab_csv_with_travel_at_peak_and_its_refusals(tmp_path):
    """The optional travel column is read in mm; bad rows and too-small classes are refused by line or class."""
    head = "size_class,sigma_mpa,travel_at_peak_mm,mode\n"
    good = tmp_path / "lab.csv"
    good.write_text(head + "6-9,30,0.41,I\n6-9,35,,II\n6-9,28,0.52,\n")
    data = from_csv(good)
    assert data.grains["travel_at_peak"].iloc[0] == pytest.approx(0.41e-3)
    assert np.isnan(data.grains["travel_at_peak"].iloc[1])  # left empty: missing, not imputed
    for row, message in (("6-9,31,-0.2,I", "line 5: travel_at_peak_mm '-0.2'"),
                         ("6-9,31,x,I", "line 5: travel_at_peak_mm 'x'"),
                         ("6-9,31,0.3,IV", "line 5: mode 'IV'; valid: I, II, III"),
                         ("6-9,-31,0.3,I", "line 5: the strength is not a finite number > 0")):
        bad = tmp_path / "bad.csv"
        bad.write_text(head + "6-9,30,0.41,I\n6-9,35,,II\n6-9,28,0.52,\n" + row + "\n")
        with pytest.raises(ValueError, match=re.escape(message)):
            from_csv(bad)
    few = tmp_path / "few.csv"
    few.write_text(head + "6-9,30,0.4,I\n6-9,35,0.5,I\n6-9,28,0.5,\n9-12,25,0.6,\n9-12,26,0.7,\n")
    with pytest.raises(ValueError, match="class 9-12 has 2 grain.*at least 3"):
        from_csv(few)


def test_lab_csv_with_the_post_peak_drop_and_its_refusals(tmp_path):
    """The optional post-peak drop is a share of the peak force: 0 to 1, empty = missing."""
    head = "size_class,sigma_mpa,post_peak_drop,mode\n"
    rows = "6-9,30,0.85,I\n6-9,35,,II\n6-9,28,0.3,III\n"
    good = tmp_path / "lab.csv"
    good.write_text(head + rows)
    data = from_csv(good)
    assert data.has_drops and data.post_peak_drop("6-9")[0] == pytest.approx(0.85)
    assert np.isnan(data.post_peak_drop("6-9")[1])
    plain = tmp_path / "plain.csv"
    plain.write_text("size_class,sigma_mpa\n6-9,30\n6-9,31\n6-9,29\n")
    assert not from_csv(plain).has_drops and from_csv(plain).post_peak_drop("6-9") is None
    for row, message in (("6-9,31,1.5,I", "line 5: post_peak_drop '1.5'; valid: a share of the peak force from 0 to 1"),
                         ("6-9,31,-0.1,I", "line 5: post_peak_drop '-0.1'"),
                         ("6-9,31,big,I", "line 5: post_peak_drop 'big'")):
        bad = tmp_path / "bad.csv"
        bad.write_text(head + rows + row + "\n")
        with pytest.raises(ValueError, match=re.escape(message)):
            from_csv(bad)


def test_every_effect_changes_the_configuration_and_its_digest():
    base = load_config(overrides=["packing.spheres=400"], profile="qiu2023-basalt-quick")
    for effect in get_effects():
        for theta in effect.probes:
            cfg = load_config(overrides=["packing.spheres=400", *effect.settings(theta, base)],
                              profile="qiu2023-basalt-quick")
            assert cfg.digest() != base.digest(), effect.name
        assert effect.settings(0.0, base) == []
        with pytest.raises(ValueError, match=f"effect {effect.name}: θ = .* outside its range"):
            effect.settings(effect.bounds[1] + 1.0, base)


def test_registry_refuses_duplicates_and_baseline_probes():
    with pytest.raises(ValueError, match="registered twice"):
        register(EFFECTS["flaws"])
    with pytest.raises(ValueError, match="probes must be non-zero"):
        register(Effect("x", "", "", (0.0,), (0, 1), lambda t, b: []))
    with pytest.raises(ValueError, match="unknown effect.*valid: cohesion"):
        get_effects(["no_such"])


# ------------------------------------------------------------------ attribution on known signatures

def known_signatures(keys) -> pd.DataFrame:
    """Three effects with distinct, exactly known linear signatures on (loc, scatter) of three classes."""
    patterns = {
        "flaws": lambda stat, size: -0.03 * (1 + SIZES.index(size)) if stat == "ln_sigma0" else 0.0,  # per crack/cm³
        "cohesion": lambda stat, size: 0.2 if stat == "ln_sigma0" else 0.0,  # per log2 factor, uniform
        "correlation": lambda stat, size: -1.5 if stat == "inv_m" else 0.0,
    }
    rows = []
    for effect, f in patterns.items():
        for theta in EFFECTS[effect].probes:
            rows += [{"effect": effect, "theta": theta, "statistic": s, "size_class": c, "delta": f(s, c) * theta,
                      "se": 0.01} for s, c in keys]
    return pd.DataFrame(rows)


def gap_with(vector: dict, se: float = 0.03):
    keys = [(s, c) for c in SIZES for s in FIT_STATS]
    law = {s: 30e6 for s in SIZES}
    g = gap_map(weibull_grains(law, 3.0, 20, 1), weibull_grains(law, 3.0, 20, 2), n_boot=200)
    t = g.table.set_index(["statistic", "size_class"])
    for k in keys:
        t.loc[k, "gap"] = vector.get(k, 0.0)
        t.loc[k, "se"] = se
    g.table = t.reset_index()
    return g, keys


def test_injected_flaw_signature_is_found_with_its_strength():
    _, keys = gap_with({})
    # the simulation lacks 6 cracks/cm³ that the laboratory grains have: sim − real = −Δ_flaws(6)
    g, keys = gap_with({("ln_sigma0", c): 0.03 * 6 * (1 + SIZES.index(c)) for c in SIZES})
    result = explain(g, known_signatures(keys), effects=["flaws", "cohesion", "correlation"])
    assert result.verdict == "flaws"
    assert result.chosen.theta[0] == pytest.approx(6.0, abs=0.3)
    lo, hi = result.chosen.ci[0]
    assert lo < 6.0 < hi
    assert result.ranking[0] == "flaws"


def test_gap_within_noise_is_called_null():
    g, keys = gap_with({("ln_sigma0", "6-9"): 0.02, ("inv_m", "12-15"): -0.03})
    assert explain(g, known_signatures(keys), effects=["flaws", "cohesion"]).verdict == NULL


def test_gap_no_effect_can_produce_is_called_unexplained():
    # the middle class alone weaker in the laboratory: no signature has that shape
    g, keys = gap_with({("ln_sigma0", "12-15"): 0.5, ("inv_m", "6-9"): -0.4})
    result = explain(g, known_signatures(keys), effects=["flaws", "cohesion", "correlation"])
    assert result.verdict == UNEXPLAINED
    assert result.chosen is None and result.notes


def test_pair_is_tried_when_no_single_effect_suffices():
    g, keys = gap_with({**{("ln_sigma0", c): -0.2 * 1.0 for c in SIZES}, **{("inv_m", c): 1.5 * 0.7 for c in SIZES}})
    result = explain(g, known_signatures(keys), effects=["flaws", "cohesion", "correlation"])
    assert set(result.verdict.split("+")) == {"cohesion", "correlation"}
    assert dict(zip(result.chosen.effects, result.chosen.theta)) == pytest.approx({"cohesion": 1.0, "correlation": 0.7}, abs=0.1)


def _with_signature(sigs: pd.DataFrame, effect: str, pattern, keys, se: float = 0.01) -> pd.DataFrame:
    rows = [{"effect": effect, "theta": theta, "statistic": s, "size_class": c, "delta": pattern(s, c) * theta,
             "se": se} for theta in EFFECTS[effect].probes for s, c in keys]
    return pd.concat([sigs, pd.DataFrame(rows)], ignore_index=True)


def test_two_effects_that_move_the_statistics_alike_give_a_set_verdict_with_design_advice():
    # porosity (−2 per unit solid fraction, on every class's ln σ0) moves the statistics exactly as
    # cohesion does: a uniform weakening can be either, and the diagnosis must say so
    g, keys = gap_with({("ln_sigma0", c): 0.2 for c in SIZES})
    sigs = _with_signature(known_signatures(keys), "porosity", lambda s, c: -2.0 if s == "ln_sigma0" else 0.0, keys)
    result = explain(g, sigs, effects=["flaws", "cohesion", "correlation", "porosity"])
    assert set(result.named) == {"cohesion", "porosity"}
    assert result.verdict in ("cohesion or porosity", "porosity or cohesion")
    weights = {c.name: c.weight for c in result.candidates}
    assert weights["cohesion"] == pytest.approx(weights["porosity"], rel=0.05) and weights["flaws"] < 0.2
    assert sum(c.weight for c in result.candidates) + result.null.weight == pytest.approx(1.0)
    (sep,) = result.separations
    assert sep.expected_chi2 == pytest.approx(0.0, abs=1e-6) and sep.grains_factor == float("inf")
    assert any("no number of grains" in n for n in result.notes)
    # a porosity that also lowers m in the largest class is separable, and the advice names that cell
    sigs = _with_signature(known_signatures(keys), "porosity",
                           lambda s, c: -2.0 if s == "ln_sigma0" else (-0.35 if c == "18-21" else 0.0), keys)
    result = explain(g, sigs, effects=["cohesion", "porosity"])
    assert set(result.named) == {"cohesion", "porosity"}
    (sep,) = result.separations
    assert sep.key == ("inv_m", "18-21") and sep.share > 0.9
    assert 1.5 < sep.grains_factor < 6  # expected χ² ≈ (0.035 / 0.033)² ≈ 1.1 of the 4 needed
    assert any("inv_m in 18-21" in n and "present grains" in n for n in result.notes)


def test_a_signature_within_its_noise_is_no_candidate():
    g, keys = gap_with({("ln_sigma0", c): 0.03 * 6 * (1 + SIZES.index(c)) for c in SIZES})
    sigs = _with_signature(known_signatures(keys), "porosity", lambda s, c: 0.01 if s == "ln_sigma0" else 0.0, keys,
                           se=0.05)
    result = explain(g, sigs, effects=["flaws", "porosity"])
    assert "porosity" in result.unmeasurable and "porosity" not in result.ranking
    assert any("no measurable effect" in n and "porosity" in n for n in result.notes)
    assert result.verdict == "flaws"
    # beside the errors-in-variables χ², the one with the signature taken as exact (never smaller)
    chosen = result.chosen
    assert chosen.chi2_exact >= chosen.chi2 and np.isfinite(chosen.chi2_exact)
    assert {"chi2_exact_signature", "akaike_weight", "theta_on_bound"} <= set(result.table().columns)


def test_signatures_of_size_independent_effects_are_pooled_over_classes_of_a_scale_free_baseline():
    from crushgen.diagnose.explain import Signature

    _, keys = gap_with({})
    rng = np.random.default_rng(5)
    sigs = known_signatures(keys)
    noisy = sigs["effect"] == "cohesion"
    sigs.loc[noisy, "delta"] += rng.normal(0.0, 0.05, noisy.sum())
    sigs.loc[noisy, "se"] = 0.05
    plain = Signature.from_table(sigs, "cohesion", keys, pool=True)  # no scale_free column: as measured
    assert np.ptp(plain.deltas[-1][::2]) > 0.01
    sigs["scale_free"] = True
    pooled = Signature.from_table(sigs, "cohesion", keys, pool=True)
    loc = [i for i, (stat, _) in enumerate(keys) if stat == "ln_sigma0"]
    at_probe = pooled.deltas[list(pooled.thetas).index(1.0)]
    assert np.ptp(at_probe[loc]) == pytest.approx(0.0, abs=1e-12)  # one shift for every class
    assert at_probe[loc[0]] == pytest.approx(0.2, abs=3 * 0.05 / np.sqrt(len(SIZES)))
    assert pooled.ses[-1][loc[0]] == pytest.approx(0.05 / np.sqrt(len(SIZES)))
    # its significance counts each pooled statistic once, not once per class it is copied to
    from scipy import stats

    z2 = sum((pooled.deltas[i][loc[0]] / pooled.ses[i][loc[0]]) ** 2 for i in range(len(pooled.thetas))
             if pooled.thetas[i] != 0)
    assert pooled.p_value() == pytest.approx(stats.chi2.sf(z2, 2 * 2))  # 2 probes × (ln σ0, m), m's shift 0
    # a size-dependent effect (flaws) is never pooled: its shifts differ between classes by design
    g, _ = gap_with({("ln_sigma0", c): 0.03 * 6 * (1 + SIZES.index(c)) for c in SIZES})
    result = explain(g, sigs, effects=["flaws", "cohesion"])
    assert result.verdict == "flaws" and any("pooled" in n for n in result.notes)


def test_held_out_classes_catch_a_cause_that_fits_the_fitted_classes_by_accident():
    # flaws (weaker with size) explains the two small classes; the largest class is held out
    flaws_gap = {("ln_sigma0", c): 0.03 * 6 * (1 + SIZES.index(c)) for c in SIZES}
    g, keys = gap_with(flaws_gap)
    sigs = known_signatures(keys)
    kept = explain(g, sigs, effects=["flaws", "cohesion"], sizes=SIZES[:2], holdout=SIZES[2:])
    assert kept.verdict == "flaws" and kept.chosen.p_holdout > 0.05
    # the same small classes, but the held-out class is not weaker at all: flaws predicts a gap there
    # that is not seen, so nothing in the library explains the data
    g, keys = gap_with({**flaws_gap, ("ln_sigma0", "18-21"): 0.0})
    result = explain(g, sigs, effects=["flaws", "cohesion"], sizes=SIZES[:2], holdout=SIZES[2:])
    assert result.verdict == UNEXPLAINED
    flaws = next(c for c in result.candidates if c.name == "flaws")
    assert flaws.p_residual > 0.05 and flaws.p_holdout < 0.05  # fits in sample, fails held out
    assert any("fail the held-out 18-21" in n for n in result.notes)
    assert "p_holdout" in result.table().columns


def test_theta_on_the_edge_of_the_measured_range_asks_for_a_further_probe():
    # a gap that flaws could close only at θ = 40 cracks/cm³, beyond 1.5× its one probe (15)
    g, keys = gap_with({("ln_sigma0", c): 0.03 * 40 * (1 + SIZES.index(c)) for c in SIZES}, se=0.8)
    result = explain(g, known_signatures(keys), effects=["flaws"])
    assert result.verdict == "flaws"
    assert result.chosen.on_bound and result.chosen.theta[0] == pytest.approx(22.5, abs=0.01)
    assert any("further probe" in n for n in result.notes)
    inside = explain(*gap_with({("ln_sigma0", c): 0.03 * 6 * (1 + SIZES.index(c)) for c in SIZES})[:1],
                     known_signatures(keys), effects=["flaws"])
    assert not inside.chosen.on_bound and not any("further probe" in n for n in inside.notes)


def test_theta_is_not_fitted_on_the_side_no_probe_measured():
    # cohesion measured only at its first probe, θ = -1 (--probes first); the gap is what θ = +1
    # would give if the signature were a straight line through 0.  That side was never measured,
    # so θ must stay within 1.5× the probe on the measured side, and the verdict must not be cohesion.
    g, keys = gap_with({("ln_sigma0", c): -0.2 for c in SIZES})
    sigs = known_signatures(keys)
    sigs = sigs[(sigs["effect"] != "cohesion") | (sigs["theta"] == -1.0)]
    both_sides = explain(g, known_signatures(keys), effects=["cohesion"])
    one_side = explain(g, sigs, effects=["cohesion"])
    assert both_sides.verdict == "cohesion" and both_sides.chosen.theta[0] == pytest.approx(1.0, abs=0.05)
    (theta,) = one_side.candidates[0].theta
    assert -1.5 <= theta <= 0.0 and one_side.verdict != "cohesion"


def test_free_level_judges_the_shape_of_the_gap_not_its_level():
    # the laboratory has 6 cracks/cm³ the simulation lacks, and the simulation was calibrated 25 %
    # too strong: sim − real = −Δ_flaws(6) + ln 1.25 on every class's ln σ0
    level = np.log(1.25)
    g, keys = gap_with({("ln_sigma0", c): 0.03 * 6 * (1 + SIZES.index(c)) + level for c in SIZES})
    sigs = known_signatures(keys)
    fixed = explain(g, sigs, effects=["flaws", "cohesion", "correlation"])
    free = explain(g, sigs, effects=["flaws", "cohesion", "correlation"], free_level=True)
    assert fixed.verdict != "flaws"  # the level alone spoils the fixed-level fit
    assert free.verdict == "flaws" and free.chosen.theta[0] == pytest.approx(6.0, abs=0.3)
    assert free.chosen.level == pytest.approx(-level, abs=0.02)  # strengths × 0.8 re-calibrate it
    assert free.table()["strength_factor"].iloc[1] == pytest.approx(0.8, abs=0.02)
    # a pure level is no gap once the level is free, and cohesion (a uniform shift) is then no explanation
    g, keys = gap_with({("ln_sigma0", c): level for c in SIZES})
    assert explain(g, sigs, effects=["flaws", "cohesion"], free_level=True).verdict == NULL
    assert explain(g, sigs, effects=["flaws", "cohesion"]).verdict == "cohesion"


# ------------------------------------------------------------------ the command line on the shipped campaign

CAMPAIGN = CAMPAIGNS / "campaign-400x35"


def test_gap_command_finds_the_missing_size_effect_of_the_fixed_count_campaign(tmp_path):
    from typer.testing import CliRunner

    from crushgen.cli import app

    out = tmp_path / "diag"
    res = CliRunner().invoke(app, ["diagnose", "gap", str(CAMPAIGN), "qiu2023", "--out", str(out), "--boot", "400"])
    assert res.exit_code == 0, res.output
    table = pd.read_csv(out / "gap.csv", dtype={"size_class": str}).set_index(["statistic", "size_class"])
    # 400 spheres in every grain: no size effect in the simulation, α = 0.47 in the laboratory
    alpha = table.loc[("alpha", "all")]
    assert bool(alpha["significant"]) and alpha["sim"] < 0.1 < 0.4 < alpha["real"]
    record = json.loads((out / "gap.json").read_text())
    assert record["provenance"]["campaign"]["seed"] == 1 and record["provenance"]["engine"]
    assert (out / "gap.png").stat().st_size > 10_000
    assert "Where the gap lies" in (out / "diagnosis.md").read_text()


@pytest.mark.parametrize("args, message", [
    (["gap", str(CAMPAIGN), "qiu2023", "--sizes", "6-9,5-8"], "unknown size class 5-8; valid: 6-9"),
    (["explain", str(CAMPAIGN), "qiu2023", "--effects", "flaws,gravity"], "unknown effect gravity; valid: cohesion"),
    (["explain", str(CAMPAIGN), "qiu2023", "--probes", "some"], "--probes 'some'; valid: all, first"),
    (["gap", str(CAMPAIGN), "nowhere.csv"], "not a study (qiu2023), a CSV file or a sweep directory"),
])
def test_diagnose_bad_input_is_one_clear_line(args, message, tmp_path):
    from typer.testing import CliRunner

    from crushgen.cli import app

    res = CliRunner().invoke(app, ["diagnose", *args, "--out", str(tmp_path / "d")])
    assert res.exit_code == 2 and message in res.output.replace("\n", " "), res.output
    assert "Traceback" not in res.output


def test_failure_mode_fractions_enter_the_gap_map_when_both_sides_have_modes():
    def with_modes(share_I: float, seed: int) -> StrengthData:
        data = weibull_grains({s: 30e6 for s in SIZES}, 3.0, 40, seed)
        rng = np.random.default_rng(seed)
        modes = np.where(rng.random(len(data.grains)) < share_I, "I", "III")
        return StrengthData(data.name, data.source, grains=data.grains.assign(mode=modes))

    g = gap_map(with_modes(0.8, 1), with_modes(0.2, 2), n_boot=400, modes=True)
    t = g.table.set_index(["statistic", "size_class"])
    assert {("mode_I", s) for s in SIZES} <= set(t.index)
    assert all(t.loc[("mode_I", s), "significant"] for s in SIZES)
    assert not any(t.loc[("ln_sigma0", s), "significant"] for s in SIZES)
    without = gap_map(with_modes(0.8, 1), weibull_grains({s: 30e6 for s in SIZES}, 3.0, 40, 2), n_boot=200, modes=True)
    assert "mode_I" not in set(without.table["statistic"])  # one side without modes: not compared


def test_benchmark_cases_lie_on_the_measured_side_of_each_effect():
    from crushgen.diagnose.benchmark import BenchmarkPlan, plan_cases

    cases = plan_cases(BenchmarkPlan(sizes=["6-9", "18-21"], cases=400, probes="first", p_null=0, p_outside=0))
    thetas = {}
    for case in cases:
        effect = EFFECTS[case["truth"]]
        first = effect.probes[0]
        assert np.sign(case["theta"]) == np.sign(first), case  # a cheap-side probe was all that was measured
        assert effect.bounds[0] <= case["theta"] <= effect.bounds[1]
        thetas.setdefault(effect.name, []).append(case["theta"] / first)
    shares = np.concatenate(list(thetas.values()))
    assert shares.min() < 0.5 and shares.max() > 1.2  # weak and strong cases, for a power curve
    assert set(thetas) == set(EFFECTS)


def test_relevel_zeroes_the_mean_location_gap_of_the_fitted_classes_only():
    from crushgen.diagnose.confirm import relevel

    real = {("ln_sigma0", "6-9"): 3.6, ("ln_sigma0", "18-21"): 3.2, ("m", "6-9"): 3.0, ("m", "18-21"): 2.7}
    sim = {("ln_sigma0", "6-9"): 3.5, ("ln_sigma0", "18-21"): 3.6, ("m", "6-9"): 4.0, ("m", "18-21"): 2.0}
    shifted, shift = relevel(sim, real, ["6-9"])
    assert shift == pytest.approx(0.1)
    assert shifted[("ln_sigma0", "6-9")] == pytest.approx(3.6)  # calibrated on 6-9
    assert shifted[("ln_sigma0", "18-21")] - real[("ln_sigma0", "18-21")] == pytest.approx(0.5)  # held out keeps its shape
    assert shifted[("m", "6-9")] == 4.0 and shifted[("m", "18-21")] == 2.0
    reps, shifts = relevel({k: np.array([v, v + 0.2]) for k, v in sim.items()}, real, ["6-9", "18-21"])
    np.testing.assert_allclose(shifts, [-0.15, -0.35])


# ------------------------------------------------------------------ travel at the peak, 1/m

def with_travel(data: StrengthData, median_mm: float, seed: int, missing: int = 0) -> StrengthData:
    """``data`` with a lognormal travel at the peak per grain (the first ``missing`` left empty)."""
    rng = np.random.default_rng(seed)
    grains = data.grains.copy()
    travel = median_mm * 1e-3 * np.exp(0.2 * rng.standard_normal(len(grains)))
    travel[:missing] = np.nan
    grains["travel_at_peak"] = travel
    return StrengthData(data.name, data.source, grains=grains)


def test_travel_at_the_peak_is_fitted_only_where_both_sides_record_it():
    from crushgen.diagnose.stats import OPTIONAL_FIT_STATS

    law = {s: 30e6 for s in SIZES}
    sim, real = weibull_grains(law, 3.0, 20, 1), weibull_grains(law, 3.0, 20, 2)
    # a laboratory without the column: ln σ0 and 1/m only, and no travel cell at all (not imputed)
    plain = gap_map(with_travel(sim, 0.5, 3), real, n_boot=300)
    assert plain.fit_statistics() == FIT_STATS == ("ln_sigma0", "inv_m")
    assert "ln_travel" not in set(plain.table["statistic"])
    # both record it: the simulation's grains travel 1.3× less far before their peak
    g = gap_map(with_travel(sim, 0.5, 3), with_travel(real, 0.65, 4, missing=2), n_boot=300)
    assert g.fit_statistics() == FIT_STATS + ("ln_travel",)
    assert OPTIONAL_FIT_STATS[0] == "ln_travel"
    values, se, keys = g.fit_vector()
    assert len(keys) == 3 * len(SIZES) and ("ln_travel", "18-21") in keys
    row = g.table.set_index(["statistic", "size_class"]).loc[("ln_travel", "6-9")]
    assert row["ratio"] == pytest.approx(1 / 1.3, rel=0.1) and row["significant"]
    # se of a mean of 20 (or 18) logs with sd 0.2, on both sides
    assert row["se"] == pytest.approx(np.sqrt(0.2**2 / 20 + 0.2**2 / 18), rel=0.3)
    # signatures measured before travel was recorded: the travel gap is left out, and the note says why
    sigs = known_signatures([(s, c) for c in SIZES for s in FIT_STATS])
    result = explain(g, sigs, effects=["flaws", "cohesion", "correlation"])
    assert all(stat != "ln_travel" for stat, _ in result.keys)
    assert any("ln_travel" in n and "not fitted" in n for n in result.notes)
    # an effect whose signature moves travel alone explains it, at the θ that closes it: the gap is
    # sim − real = −ln 1.3, and adding the effect gives −ln 1.3 − 0.2 θ, so θ ≈ −ln(1.3)/0.2
    sigs = _with_signature(known_signatures(keys), "rate",
                           lambda s, c: -0.2 if s == "ln_travel" else 0.0, keys)
    result = explain(g, sigs, effects=["cohesion", "rate"])
    assert result.verdict == "rate" and result.chosen.theta[0] == pytest.approx(-np.log(1.3) / 0.2, rel=0.35)


def with_mechanics(data: StrengthData, p_mode: dict, drop: float, seed: int) -> StrengthData:
    """``data`` with a failure mode per grain drawn with probabilities ``p_mode`` and a post-peak drop
    that follows the mode (brittle grains lose more of their peak), around ``drop``."""
    rng = np.random.default_rng(seed)
    grains = data.grains.copy()
    modes = rng.choice(list(p_mode), size=len(grains), p=list(p_mode.values()))
    grains["mode"] = modes
    shift = pd.Series(modes).map({"I": 0.2, "II": 0.0, "III": -0.2}).to_numpy()
    grains["post_peak_drop"] = np.clip(drop + shift + 0.05 * rng.standard_normal(len(grains)), 0, 1)
    return StrengthData(data.name, data.source, grains=grains)


def test_the_post_peak_drop_and_mode_fractions_are_fitted_where_both_sides_have_them():
    """With modes and drops on both sides the attribution fits them too (a cell with no spread on either
    side, such as a mode no grain of the class shows, is left out); an effect that only makes grains
    more ductile explains a gap in modes and drop that ln σ0 and 1/m do not show."""
    law = {s: 30e6 for s in SIZES}
    sim = with_mechanics(weibull_grains(law, 3.0, 30, 1), {"I": 0.1, "II": 0.3, "III": 0.6}, 0.4, 5)
    real = with_mechanics(weibull_grains(law, 3.0, 30, 2), {"I": 0.4, "II": 0.4, "III": 0.2}, 0.55, 6)
    g = gap_map(sim, real, n_boot=400, modes=True)
    assert g.fit_statistics() == FIT_STATS + ("post_peak_drop", "mode_I", "mode_III")
    values, se, keys = g.fit_vector()
    assert len(keys) == 5 * len(SIZES) and np.all(se > 0)
    t = g.table.set_index(["statistic", "size_class"])
    assert t.loc[("post_peak_drop", "6-9"), "gap"] < 0 and t.loc[("mode_III", "6-9"), "gap"] > 0
    # no Mode I grain on either side in one class: that cell says nothing and is not fitted
    grains = [d.grains.copy() for d in (sim, real)]
    for frame in grains:
        frame.loc[(frame["size_class"] == "6-9") & (frame["mode"] == "I"), "mode"] = "II"
    g0 = gap_map(*(StrengthData(d.name, d.source, grains=f) for d, f in zip((sim, real), grains)), n_boot=400,
                 modes=True)
    keys0 = g0.fit_vector()[2]
    assert ("mode_I", "6-9") not in keys0 and ("mode_I", "18-21") in keys0
    # an effect that moves only the mechanical statistics (its signature made up here: per unit θ, more
    # brittle grains); the gaps are about −0.29 (drop), −0.3 (mode I), +0.4 (mode III): θ ≈ 0.5
    brittle = {"post_peak_drop": 0.6, "mode_I": 0.6, "mode_III": -0.8}
    sigs = _with_signature(known_signatures(keys), "platen_friction", lambda s, c: brittle.get(s, 0.0), keys)
    result = explain(g, sigs, effects=["cohesion", "platen_friction"], pairs=False)
    assert result.verdict == "platen_friction"
    assert 0.35 < result.chosen.theta[0] < 0.6


def test_paired_signatures_carry_the_drop_and_the_mode_fractions():
    from crushgen.diagnose.signatures import _paired

    rng = np.random.default_rng(3)
    n = 20
    base = pd.DataFrame({"size_class": "9-12", "grain_index": range(n), "sigma": 30e6 * rng.weibull(3.0, n),
                         "mode": ["III"] * 10 + ["II"] * 6 + ["I"] * 4, "post_peak_drop": np.linspace(0.2, 0.6, n)})
    probe = base.assign(sigma=base["sigma"] * 1.1, mode=["III"] * 4 + ["II"] * 6 + ["I"] * 10,
                        post_peak_drop=base["post_peak_drop"] + 0.1)
    out = _paired(base, probe, "9-12", 500, np.random.default_rng(0))
    assert out["ln_sigma0"][0] == pytest.approx(np.log(1.1))
    assert out["post_peak_drop"][0] == pytest.approx(0.1) and out["post_peak_drop"][1] < 1e-9
    assert out["mode_I"][0] == pytest.approx(0.3) and out["mode_III"][0] == pytest.approx(-0.3)
    assert out["mode_I"][1] > 0
    # a campaign read without its modes has none of them
    assert set(_paired(base.drop(columns=["mode", "post_peak_drop"]), probe, "9-12", 100, rng)) == set(FIT_STATS)


def test_the_inverse_modulus_stays_bounded_where_the_modulus_runs_off():
    """At six grains a bootstrap resample can draw near-equal strengths and its m runs off; 1/m does not.
    The gap map's Weibull replicates come from their sampling law instead, bounded either way."""
    from crushgen.analysis.weibull import mle_rows
    from crushgen.diagnose.stats import class_statistics

    data = weibull_grains({"9-12": 30e6}, 3.0, 6, 7)
    x = data.strengths("9-12")
    m_boot, _ = mle_rows(x[np.random.default_rng(0).integers(0, 6, size=(2000, 6))])
    m_boot = m_boot[np.isfinite(m_boot)]
    assert np.percentile(m_boot, 99.5) > 4 * np.median(m_boot)
    assert np.max(1 / m_boot) < 2.0 and np.std(1 / m_boot) < 0.6 * np.median(1 / m_boot)
    one = class_statistics(data, "9-12", 2000, np.random.default_rng(0))
    inv = one.replicates["inv_m"]
    assert np.all(np.isfinite(inv)) and inv.min() > 0.0 and np.std(inv) < 0.6 * np.median(inv)
    assert one.estimate["inv_m"] == pytest.approx(1 / one.estimate["m"])


@pytest.mark.parametrize("n", [8, 20, 35])
def test_weibull_statistics_are_unbiased_and_their_se_is_the_sampling_spread(n):
    """ln σ0 and 1/m of n grains, over 4,000 independent samples (m = 3): the corrected values are
    unbiased where the raw MLE's 1/m is not, and the replicates' variance is never short of the
    estimates' own (the nonparametric bootstrap's is about 0.76× for 1/m at 8 grains): it is scaled by
    the estimated (1/m)², a little above (1/m)² on average, so about 1.10× at 8 grains, 1.03× at 35."""
    from crushgen.analysis.weibull import mle_rows

    rng = np.random.default_rng(4000 + n)  # other draws than the pivots' own
    m_hat, s0_hat = mle_rows(30e6 * rng.weibull(3.0, size=(4000, n)))
    laws = [UnbiasedWeibull.from_estimate(m, s, n) for m, s in zip(m_hat, s0_hat)]
    inv_m, ln_s0 = np.array([w.inv_m for w in laws]), np.array([w.ln_sigma0 for w in laws])
    reps = [w.replicate(400, rng) for w in laws]
    var_inv = np.array([np.var(r["inv_m"], ddof=1) for r in reps])
    var_ln = np.array([np.var(r["ln_sigma0"], ddof=1) for r in reps])
    se_mean = np.std(inv_m) / np.sqrt(len(inv_m))
    assert abs(inv_m.mean() - 1 / 3) < 3 * se_mean
    if n == 8:  # the raw MLE's 1/m is biased low by about 10 % at 8 grains
        assert (1 / m_hat).mean() < 1 / 3 - 5 * se_mean
    assert abs(ln_s0.mean() - np.log(30e6)) < 3 * np.std(ln_s0) / np.sqrt(len(ln_s0))
    # to the Monte-Carlo error of 4,000 samples (a few %)
    assert 0.97 < var_inv.mean() / np.var(inv_m) < 1.0 + 1.2 / n + 0.03
    assert 0.97 < var_ln.mean() / np.var(ln_s0) < 1.0 + 1.2 / n + 0.03


def test_the_gap_map_uses_the_corrected_weibull_statistics():
    """A class's point values and replicates of ln σ0 and 1/m are those of its bias-corrected law."""
    from crushgen.analysis.weibull import weibull_mle
    from crushgen.diagnose.stats import class_statistics

    data = weibull_grains({"9-12": 30e6}, 3.0, 12, 3)
    one = class_statistics(data, "9-12", 4000, np.random.default_rng(1))
    m, s0 = weibull_mle(data.strengths("9-12"))
    law = UnbiasedWeibull.from_estimate(m, s0, 12)
    assert one.estimate["m"] == pytest.approx(m) and one.point["m"] == pytest.approx(law.m) and law.m < m
    assert one.point["inv_m"] == pytest.approx(law.inv_m) and law.inv_m > 1 / m
    expected = law.replicate(200_000, np.random.default_rng(2))
    for key in ("inv_m", "ln_sigma0"):
        assert np.std(one.replicates[key]) == pytest.approx(np.std(expected[key]), rel=0.05)


def test_a_theta_on_the_edge_of_its_probes_asks_for_a_further_probe_there():
    """flaws is probed at 15 cracks/cm³ and may be fitted up to 1.5× that (22.5); a gap that needs 30
    ends on that edge: the explanation asks for a probe at 22.5, then at the effect's bound 25, then
    for nothing more (the bound is measured)."""
    g, keys = gap_with({("ln_sigma0", c): 0.03 * 30 * (1 + SIZES.index(c)) for c in SIZES})
    sigs = known_signatures(keys)
    flaws = lambda s, c: -0.03 * (1 + SIZES.index(c)) if s == "ln_sigma0" else 0.0  # noqa: E731
    asked = []
    for _ in range(3):
        result = explain(g, sigs, effects=["flaws", "cohesion"], pairs=False)
        more = result.further_probes()
        asked.append(more)
        for theta in more.get("flaws", []):
            rows = [{"effect": "flaws", "theta": theta, "statistic": s, "size_class": c,
                     "delta": flaws(s, c) * theta, "se": 0.01} for s, c in keys]
            sigs = pd.concat([sigs, pd.DataFrame(rows)], ignore_index=True)
    assert asked == [{"flaws": [22.5]}, {"flaws": [25.0]}, {}]
    # at the bound the gap that needs 30 is still not closed: unexplained, with flaws best and on its edge
    assert result.verdict == UNEXPLAINED and result.ranking[0] == "flaws"
    best = next(c for c in result.candidates if c.name == "flaws")
    assert best.on_bound and best.theta[0] == pytest.approx(25.0)
    assert result.probed["flaws"] == (15.0, 22.5, 25.0)
    # a gap inside the measured range asks for nothing
    g, keys = gap_with({("ln_sigma0", c): 0.03 * 10 * (1 + SIZES.index(c)) for c in SIZES})
    inside = explain(g, known_signatures(keys), effects=["flaws", "cohesion"], pairs=False)
    assert inside.verdict == "flaws" and inside.further_probes() == {}


def test_outside_cases_come_in_two_kinds_and_labs_may_record_travel():
    """Out-of-library cases are a weaker-rock mixture or a bedding plane of weak bonds; adding kinds
    keeps every other case of a plan's seed; a laboratory file may carry the travel at the peak."""
    from crushgen.diagnose.benchmark import (LAB_COLUMNS, OUTSIDE, TRAVEL_COLUMN, WEAK_PLANE, BenchmarkPlan,
                                             _lab_table, plan_cases)

    plan = BenchmarkPlan(sizes=["6-9", "18-21"], cases=200, probes="first", p_null=0.2, p_outside=0.3)
    cases = plan_cases(plan)
    outside = [c for c in cases if c["truth"] == OUTSIDE]
    kinds = {c["kind"] for c in outside}
    assert kinds == {"mixture", "weak_plane"} and len(outside) > 40
    only = plan_cases(BenchmarkPlan(sizes=["6-9", "18-21"], cases=200, probes="first", p_null=0.2, p_outside=0.3,
                                    outside_kinds=["mixture"]))
    strip = lambda cs: [{k: v for k, v in c.items() if k != "kind"} for c in cs]  # noqa: E731
    assert strip(only) == strip(cases)  # the same cases, whatever the kinds
    with pytest.raises(ValueError, match="outside_kinds.*valid: mixture, weak_plane"):
        BenchmarkPlan(sizes=["6-9"], outside_kinds=["meteorite"])
    # the bedding plane is a configuration the generator understands (and no effect of the library has)
    cfg = load_config(overrides=WEAK_PLANE)
    assert cfg.bonds.weak_plane_factor == 0.2 and cfg.bonds.weak_plane_width == pytest.approx(1.5e-3)
    results = pd.DataFrame({"size_class": ["6-9"] * 4, "sigma": [30e6, 31e6, 32e6, 33e6],
                            "travel_at_peak": [4e-4, 5e-4, 6e-4, 7e-4]})
    plane = {"case": "c", "seed": 3, "truth": OUTSIDE, "kind": "weak_plane"}
    lab = _lab_table(results, plane)
    assert list(lab.columns) == LAB_COLUMNS and sorted(lab["sigma_mpa"]) == [30.0, 31.0, 32.0, 33.0]
    with_travel = _lab_table(results, plane, travel=True)
    assert list(with_travel.columns) == [*LAB_COLUMNS, TRAVEL_COLUMN]
    assert sorted(with_travel[TRAVEL_COLUMN]) == pytest.approx([0.4, 0.5, 0.6, 0.7])
    # a laboratory that also classified its grains: mode and post-peak drop travel with each grain's row
    classified = results.assign(mode=["I", "II", "III", "II"], post_peak_drop=[0.9, 0.5, 0.2, 0.6])
    with_modes = _lab_table(classified, plane, modes=True)
    assert list(with_modes.columns) == [*LAB_COLUMNS, "mode", "post_peak_drop"]
    by_sigma = with_modes.set_index("sigma_mpa")
    assert by_sigma.loc[30.0, "mode"] == "I" and by_sigma.loc[32.0, "post_peak_drop"] == pytest.approx(0.2)
    many = pd.DataFrame({"size_class": ["6-9"] * 40, "sigma": [30e6] * 40, "travel_at_peak": [5e-4] * 40})
    mixed = _lab_table(many, {**plane, "kind": "mixture", "seed": 1})["sigma_mpa"]
    weak = np.isclose(mixed, 30.0 * 0.45)
    assert (weak | np.isclose(mixed, 30.0)).all() and 4 <= weak.sum() <= 24  # about 30 % of the grains


def test_a_published_table_is_compared_with_the_estimator_it_was_made_with():
    """The study's Table 3 is least squares on Ps = i/N: the simulated grains are estimated the same
    way against it (and the table's parametric replicates re-estimated so); grains against grains: MLE."""
    from crushgen.analysis.weibull import linear_fit

    exp = from_study("qiu2023")
    assert exp.estimator == "rank"
    sizes = ["6-9", "9-12", "18-21"]
    sim = weibull_grains({s: 33e6 for s in sizes}, 2.9, 35, 5)
    g = gap_map(sim, exp, sizes=sizes, n_boot=300)
    assert g.estimator == "rank"
    t = g.table.set_index(["statistic", "size_class"])
    fit = linear_fit(sim.strengths("9-12"), "rank")
    assert t.loc[("m", "9-12"), "sim_estimate"] == pytest.approx(fit.m)
    assert t.loc[("ln_sigma0", "9-12"), "sim_estimate"] == pytest.approx(np.log(fit.sigma0))
    assert t.loc[("m", "9-12"), "real_estimate"] == pytest.approx(2.93)
    assert t.loc[("inv_m", "9-12"), "real_estimate"] == pytest.approx(1 / 2.93)
    # the gap is of bias-corrected values, corrected for the least-squares estimator at each side's n
    law = UnbiasedWeibull.from_estimate(2.93, 33.7e6, 35, "rank")
    assert t.loc[("inv_m", "9-12"), "real"] == pytest.approx(law.inv_m) != pytest.approx(1 / 2.93, rel=1e-3)
    assert gap_map(sim, weibull_grains({s: 33e6 for s in sizes}, 2.9, 35, 6), n_boot=100).estimator == "mle"


def test_the_signature_summary_says_which_statistics_each_effect_moves():
    from crushgen.diagnose.signatures import signature_summary

    keys = [(s, c) for c in SIZES for s in FIT_STATS]
    table = known_signatures(keys)
    summary = signature_summary(table).set_index(["effect", "statistic"])
    # cohesion moves ln σ0 of every class by 0.2 per unit θ (probes ±1), and 1/m not at all
    up = summary[summary["theta"] == 1.0].loc[("cohesion", "ln_sigma0")]
    assert up["delta"] == pytest.approx(0.2) and up["moves"] == "yes" and up["classes"] == ", ".join(SIZES)
    assert summary[summary["theta"] == 1.0].loc[("cohesion", "inv_m"), "moves"] == "no"
    # the mean's se is the classes' combined: 0.01 / √3
    assert up["se"] == pytest.approx(0.01 / np.sqrt(3))
    assert summary.loc[("correlation", "inv_m"), "moves"] == "yes"


def test_the_exact_null_law_of_z_is_near_normal_at_35_grains_and_refuses_other_statistics():
    from crushgen.diagnose.null import null_p, null_z

    for stat in ("ln_sigma0", "inv_m"):
        z = null_z(stat, 35, 35)
        assert abs(z.mean()) < 0.03 and 0.9 < z.var() < 1.15, (stat, z.mean(), z.var())
    assert null_p(0.0, "inv_m", 8, 35) > 0.9
    assert null_p(50.0, "ln_sigma0", 8, 35) == pytest.approx(2 / (null_z("ln_sigma0", 8, 35).size + 1))
    # m and 1/m are one test on the log scale, with opposite signs
    assert null_p(2.0, "m", 8, 35) == pytest.approx(null_p(-2.0, "inv_m", 8, 35), rel=0.02)
    with pytest.raises(ValueError, match="valid: ln_sigma0, inv_m, m"):
        null_z("mean", 8, 35)


def test_null_gaps_between_8_and_35_grains_are_called_significant_at_the_nominal_rate():
    """At 8 against 35 grains a normal reference called about 8 % (ln σ0) and 12 % (1/m, linear
    scale) of null gaps significant at 5 %; the exact null law brings both to the nominal rate."""
    from crushgen.diagnose.gap import gap_table
    from crushgen.diagnose.stats import statistics

    rng = np.random.default_rng(11)
    p = {"ln_sigma0": [], "inv_m": []}
    for i in range(400):
        a, b = (StrengthData("s", "Weibull", grains=pd.DataFrame({"size_class": "9-12", "sigma": 30e6 * rng.weibull(3.0, n)}))
                for n in (8, 35))
        t = gap_table(statistics(a, ["9-12"], 200, 2 * i), statistics(b, ["9-12"], 200, 2 * i + 1)).set_index("statistic")
        for stat in p:
            p[stat].append(t.loc[stat, "p"])
    for stat, values in p.items():
        rate = np.mean(np.asarray(values) < 0.05)
        # binomial sd at 400 pairs: 0.011
        assert 0.025 < rate < 0.075, (stat, rate)


def test_both_members_of_a_set_verdict_confirmed_in_one_directory_are_reported(tmp_path):
    """The committed study's set verdict (flaws or flaws_by_porosity) with both members confirmed:
    the chosen member's confirmation.json and the other's confirmation-<name>.json in one directory
    both reach diagnosis.md and the sweep report, each with its own remaining share."""
    import shutil

    from crushgen.analysis.report import diagnosis_blocks
    from crushgen.diagnose.report import confirmation_records, write_diagnosis
    from crushgen.diagnose.stages import confirmation_stem

    committed = DATA / "diagnoses" / "heldout-400x35"
    diag = tmp_path / "sweep" / "diagnosis"
    diag.mkdir(parents=True)
    for name in ("gap.json", "gap.csv", "explanation.json", "explanation.csv", "confirmation.json", "confirmation.csv"):
        shutil.copy(committed / "diagnosis" / name, diag / name)
    for ext in ("json", "csv"):
        shutil.copy(committed / "diagnosis-fbp" / f"confirmation.{ext}", diag / f"confirmation-flaws_by_porosity.{ext}")
    # the chosen member's file is confirmation.json, named or not; the other member's carries its name
    explanation = json.loads((diag / "explanation.json").read_text())
    assert confirmation_stem(explanation, None) == confirmation_stem(explanation, "flaws") == "confirmation"
    assert confirmation_stem(explanation, "flaws_by_porosity") == "confirmation-flaws_by_porosity"
    records = confirmation_records(diag)
    assert [stem for stem, _ in records] == ["confirmation", "confirmation-flaws_by_porosity"]
    assert [r["effects"] for _, r in records] == [["flaws"], ["flaws_by_porosity"]]
    held = {r["effects"][0]: next(s for s in r["summary"] if s["classes"] == "held out")["remaining_share"]
            for _, r in records}
    assert held["flaws"] != held["flaws_by_porosity"]
    text = write_diagnosis(diag).read_text()
    assert "gap shrinks with flaws (" in text and "gap shrinks with flaws_by_porosity (" in text
    blocks = json.dumps(diagnosis_blocks(tmp_path / "sweep", tmp_path / "report"), ensure_ascii=False)
    for effect in held:
        assert f"How far with {effect} (held out" in blocks


def test_the_scorecard_measures_each_target_on_its_own_cases():
    """Null χ² against the range of a mean of χ²_k draws, the strong cases' set and alone calls, a
    confident wrong call, out-of-library catches and θ coverage, each on the cases it concerns."""
    from scipy import stats

    from crushgen.diagnose.benchmark import OUTSIDE, scorecard

    scored = pd.DataFrame([
        {"case": "c0", "truth": "null", "call": "null", "in_named_set": False, "named_alone": False,
         "confident_wrong": False, "theta_covered": None},
        {"case": "c1", "truth": "null", "call": "cohesion", "in_named_set": False, "named_alone": False,
         "confident_wrong": False, "theta_covered": None},
        {"case": "c2", "truth": "flaws", "call": "flaws", "in_named_set": True, "named_alone": True,
         "confident_wrong": False, "theta_covered": True},
        {"case": "c3", "truth": "cohesion", "call": "porosity or cohesion", "in_named_set": True,
         "named_alone": False, "confident_wrong": False, "theta_covered": False},
        {"case": "c4", "truth": "shape", "call": "seating", "in_named_set": False, "named_alone": False,
         "confident_wrong": True, "theta_covered": None},
        {"case": "c5", "truth": OUTSIDE, "call": OUTSIDE, "in_named_set": False, "named_alone": False,
         "confident_wrong": False, "theta_covered": None},
    ])
    # what score() also writes, which the figures the scorecard shares with metrics() read
    scored = scored.assign(top1=scored["call"] == scored["truth"], top2=scored["call"] == scored["truth"],
                           kind=None, theta_true=[None, None, 10.0, -1.0, 0.5, None],
                           theta_error=[None, None, 1.0, None, None, None])
    power = pd.DataFrame({"case": [f"c{i}" for i in range(6)], "noncentrality": [None, None, 40.0, 20.0, 3.0, None],
                          "observed_chi2": [3.0, 9.0, 50.0, 30.0, 5.0, 20.0], "statistics": [4, 4, 4, 4, 4, 4]})
    card = scorecard(scored, power).set_index("figure")
    fa = card.loc["null cases: false alarms"]
    assert fa["value"] == 0.5 and fa["cases"] == 2 and not fa["met"]
    chi = card.loc["null cases: mean χ² of the gap"]
    assert chi["value"] == 6.0 and chi["met"] == (stats.chi2.ppf(0.025, 8) / 2 <= 6.0 <= stats.chi2.ppf(0.975, 8) / 2)
    strong = [f for f in card.index if "λ ≥ 12" in f]
    assert card.loc[strong[0], "value"] == 1.0 and card.loc[strong[0], "cases"] == 2  # the λ = 3 case is left out
    assert card.loc[strong[1], "value"] == 0.5
    wrong = next(f for f in card.index if "confident wrong" in f)
    assert card.loc[wrong, "value"] == pytest.approx(1 / 3) and not card.loc[wrong, "met"]
    assert card.loc[next(f for f in card.index if "out-of-library" in f), "value"] == 1.0
    covered = card.loc["named cases: θ's 95 % interval covers the truth"]
    assert covered["value"] == 0.5 and covered["cases"] == 2
    # a plan without out-of-library cases cannot meet or miss that line
    none = scorecard(scored[scored["truth"] != OUTSIDE], power).set_index("figure")
    assert pd.isna(none.loc[next(f for f in none.index if "out-of-library" in f), "met"])


def test_the_null_model_is_tested_once_on_every_class():
    """The null model fits nothing, so it has nothing to hold out: one χ² over the fitted and the
    held-out classes at 5 %, not two checks at 2.5 % that a gap spread over every class can pass both
    of.  A uniform shift of z = √5 in every class's ln σ0: fitted classes χ² 10 on 4 (p 0.04), held-out
    5 on 2 (p 0.08), together 15 on 6 (p 0.02)."""
    shift = np.sqrt(5.0) * 0.03
    g, keys = gap_with({("ln_sigma0", c): shift for c in SIZES})
    result = explain(g, known_signatures(keys), effects=["flaws", "cohesion"], sizes=SIZES[:2], holdout=SIZES[2:])
    null = result.null
    assert 0.025 < null.p_residual < 0.05 and 0.025 < null.p_holdout < 0.1
    assert null.p_all == pytest.approx(stats.chi2.sf(15.0, 6), rel=1e-6)
    assert not null.fits() and result.verdict != NULL
    assert "cohesion" in result.verdict.split(" or ")
    assert any("all classes together do" in n for n in result.notes)
    # a fitted model keeps its two checks: its θ was fitted on the fitted classes only
    assert all(np.isnan(c.p_all) for c in result.candidates)
    # without held-out classes the null model's one test is its residual, as before
    alone = explain(g, known_signatures(keys), effects=["flaws", "cohesion"])
    assert np.isnan(alone.null.p_all) and alone.null.fits() == (alone.null.p_residual >= 0.05)


def _held_out_rejections(gap_se: dict, signature_se: float, draws: int, seed: int) -> float:
    """Share of draws in which the true model (cohesion at θ = 1, a uniform shift of ln σ0) fails its
    held-out check: fitted on SIZES[:2], held out SIZES[2:], the gap and (when ``signature_se`` > 0)
    a pooled signature measured anew in every draw."""
    rng = np.random.default_rng(seed)
    g, keys = gap_with({})
    table = g.table.set_index(["statistic", "size_class"])
    truth = {k: (-0.2 if k[0] == "ln_sigma0" else 0.0) for k in keys}  # sim − real = −Δ_cohesion(1)
    per_class = signature_se * np.sqrt(len(SIZES))  # pooled over the classes: se of the mean = signature_se
    failed = 0
    for _ in range(draws):
        for k in keys:
            table.loc[k, ["gap", "se"]] = truth[k] + gap_se[k[1]] * rng.standard_normal(), gap_se[k[1]]
        g.table = table.reset_index()
        rows = [{"effect": "cohesion", "theta": t, "statistic": s, "size_class": c, "scale_free": True,
                 "delta": -truth[(s, c)] * t + per_class * rng.standard_normal(), "se": max(per_class, 1e-4)}
                for t in EFFECTS["cohesion"].probes for s, c in keys]
        result = explain(g, pd.DataFrame(rows), effects=["cohesion"], sizes=SIZES[:2], holdout=SIZES[2:],
                         pairs=False)
        failed += not result.candidates[0].passes_holdout()
    return failed / draws


@pytest.mark.parametrize("gap_se, signature_se", [
    # a precise held-out class: taking θ̂ as exact rejects the true model in 29 % of these draws
    ({"6-9": 0.06, "12-15": 0.06, "18-21": 0.02}, 0.0),
    # a noisy pooled signature: its error is shared by the held-out class and cancels in θ̂·Δ (counted
    # as independent noise it rejects none of these draws)
    ({c: 0.02 for c in SIZES}, 0.03),
])
def test_the_held_out_check_rejects_the_true_model_at_its_nominal_rate(gap_se, signature_se):
    """The held-out classes are predicted with θ fitted on the others: their residual carries the error
    of θ̂ (and of a shared signature) besides their own noise, so the true model fails its 2.5 % check
    in about 2.5 % of the draws."""
    assert 0.01 <= _held_out_rejections(gap_se, signature_se, draws=300, seed=3) <= 0.05


def test_a_benchmark_resumes_only_with_its_own_plan(tmp_path):
    """A resume with other grains, classes or seeds would mix two benchmarks in one table of scores: it is
    refused before anything is crushed, naming each changed field; more cases are the one change allowed
    (the earlier cases are drawn the same)."""
    import dataclasses
    import json

    from crushgen.diagnose.benchmark import BenchmarkPlan, check_resumed_plan, run_benchmark
    from crushgen.errors import ConfigError

    plan = BenchmarkPlan(sizes=["6-9", "12-15"], grains=8, cases=4, seed=2, overrides=["packing.spheres=150"])
    saved = dataclasses.asdict(plan)
    saved.pop("further_rounds")  # a plan written before a field existed holds its default
    (tmp_path / "plan.json").write_text(json.dumps(saved))
    check_resumed_plan(tmp_path, plan)
    check_resumed_plan(tmp_path, dataclasses.replace(plan, cases=9))
    with pytest.raises(ConfigError, match=r"grains: 8 → 20; seed: 2 → 3"):
        run_benchmark(tmp_path, dataclasses.replace(plan, grains=20, seed=3))
    with pytest.raises(ConfigError, match=r"cases: 4 → 3"):
        run_benchmark(tmp_path, dataclasses.replace(plan, cases=3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]  # refused before anything ran
    (tmp_path / "plan.json").write_text(json.dumps({**saved, "from_the_future": 1}))
    with pytest.raises(ConfigError, match="not a plan this crushgen reads"):
        check_resumed_plan(tmp_path, plan)


def test_a_benchmarks_wall_time_adds_every_run_of_it_stopped_or_resumed_with_more_cases(tmp_path):
    """A benchmark of hours runs in parts: each part's time is saved as it goes (a part stopped by hand
    keeps what it spent), a resume with more cases adds to it, and another plan starts a count of its own."""
    import dataclasses
    import json

    from crushgen.diagnose.benchmark import WALL_TIME, BenchmarkPlan, _WallClock

    plan = BenchmarkPlan(sizes=["6-9", "12-15"], grains=8, cases=4, seed=2)
    (tmp_path / WALL_TIME).write_text(json.dumps({"plan": dataclasses.asdict(plan), "wall_time_s": 600.0}))
    more = _WallClock(tmp_path, dataclasses.replace(plan, cases=9))
    spent = more.save()
    assert 600.0 <= spent < 660.0
    saved = json.loads((tmp_path / WALL_TIME).read_text())
    assert saved["wall_time_s"] == spent and saved["plan"]["cases"] == 9
    # the part after it adds to what the resumed part saved, not to the first part alone
    assert _WallClock(tmp_path, dataclasses.replace(plan, cases=9)).save() >= spent
    assert _WallClock(tmp_path, dataclasses.replace(plan, seed=3)).save() < 60.0
    # a benchmark finished before the running record existed kept its time in benchmark.json
    (tmp_path / WALL_TIME).unlink()
    (tmp_path / "benchmark.json").write_text(json.dumps({"plan": dataclasses.asdict(plan), "wall_time_s": 300.0}))
    assert 300.0 <= _WallClock(tmp_path, plan).save() < 360.0
