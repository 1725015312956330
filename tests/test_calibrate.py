"""A tiny real calibration: recover two parameters from a synthetic target made by crushgen itself."""

from __future__ import annotations

import math

import pytest

from crushgen.calibrate import Calibration, load_target
from crushgen.calibrate.targets import ClassStats, from_results
from crushgen.config import ConfigError, CrushConfig, load_config
from crushgen.runs.sweep import SweepSpec, run_sweep

pytestmark = pytest.mark.lammps

TINY = ["packing.spheres=120"]
TRUE = {"strength_scale": 20.0, "stiffness_scale": 1.0}


def test_recovers_strength_and_stiffness_scales(tmp_path):
    # the synthetic "laboratory": other grains (seed 11) crushed at the true parameters
    spec = SweepSpec(sizes=["6-9"], grains=8, seed=11,
                     overrides=[*TINY, *(f"{k.replace('strength', 'bonds.strength').replace('stiffness', 'material.stiffness')}={v}" for k, v in TRUE.items())])
    lab = run_sweep(tmp_path / "lab", spec, workers=2)
    target = from_results(lab, name="synthetic")
    assert target.classes["6-9"].ln_travel is not None

    cal = Calibration(target, tmp_path / "cal", ["strength_scale", "stiffness_scale"], grains=8, seed=1, on_event=print,
                      base_overrides=[*TINY, "bonds.strength_scale=8", "material.stiffness_scale=2.5"])
    result = cal.fit(max_evals=8)
    print(result.params, result.chi2, result.crushes)
    for name, true in TRUE.items():
        p = result.params[name]
        lo, hi = p["ci95"]
        assert p["sd_log"] > 0
        # recovered within the reported uncertainty
        assert lo <= true <= hi, f"{name}: fitted {p['value']:.3g} (95 % CI {lo:.3g}-{hi:.3g}), true {true}"
    # the strength is well determined by σ0 (8 grains of 120 spheres: CI within a factor of a few,
    # observed 1.7-4.3 with generation-1 grains, 6.8 with generation 2: fit 18.0, true 20, the local
    # Jacobian's strength-stiffness correlation widens it); the stiffness, pinned only by the noisy
    # travel at the peak, much less (observed up to 15)
    s_lo, s_hi = result.params["strength_scale"]["ci95"]
    assert s_hi / s_lo < 8.0
    # started a factor 2.5 off in strength: the fit really moved, by more than its own uncertainty
    # (generation-2 grains: 8 -> 18.0 with sd(ln) 0.49, a move of 1.7 sd; generation 1 moved 2.6 sd)
    moved = abs(math.log(result.params["strength_scale"]["value"] / 8))
    assert moved > 0.4 and moved > 1.5 * result.params["strength_scale"]["sd_log"]
    assert result.crushes >= 8 * 3


def test_study_target_and_errors():
    target = load_target("qiu2023")
    assert target.classes["9-12"] == ClassStats(n=35, sigma0=33.68e6, m=2.93)
    # asymptotic MLE errors: se(ln σ0) = 1.053/(m sqrt n), se(m) = 0.78 m / sqrt n
    assert target.classes["9-12"].se_ln_sigma0() == pytest.approx(1.0531 / (2.93 * math.sqrt(35)), rel=1e-3)
    assert target.classes["9-12"].se_m() == pytest.approx(0.7797 * 2.93 / math.sqrt(35), rel=1e-3)
    assert load_target("qiu2023:simulation").classes["6-9"].sigma0 == 39.82e6
    with pytest.raises(ValueError, match="unknown target 'foo'; valid: qiu2023"):
        load_target("foo")
    with pytest.raises(ValueError, match="no class 5-7"):
        target.restrict(["5-7"])
    with pytest.raises(ConfigError, match="unknown parameter.*valid: strength_scale"):
        Calibration(target, "/tmp/x", ["youngs"])


def test_profile_round_trip(tmp_path):
    from crushgen.calibrate.fit import CalibrationResult
    from crushgen.calibrate.profile import write_profile

    result = CalibrationResult(
        target="qiu2023", fit_classes=["9-12"], chi2=1.0, dof=1, grains=8, seed=1,
        params={"strength_scale": {"value": 23.5, "sd_log": 0.05, "ci95": [21.3, 25.9], "key": "bonds.strength_scale"}},
        base_overrides=["packing.spheres=400"],
    )
    path = write_profile(result, {"version": "test"}, tmp_path / "p.toml", "p")
    cfg = load_config(profile=path, overrides=["seed=3"])
    assert cfg.bonds.strength_scale == 23.5 and cfg.packing.spheres == 400 and cfg.seed == 3
    with pytest.raises(ConfigError, match="no such profile"):
        load_config(profile="nonexistent")


def test_strength_and_stiffness_scaled_together_keep_table_2s_failure_strain(tmp_path):
    """strength_stiffness_scale sets both scales to its value in every candidate and in the written
    profile, so the bonds' failure strain strength_scale × Φ / (stiffness_scale × E*) stays Table 2's
    Φ/E*; fitting it beside a parameter that sets one of the same keys is refused, naming both."""
    from crushgen.calibrate.fit import CalibrationResult
    from crushgen.calibrate.profile import write_profile

    target = load_target("qiu2023").restrict(["9-12"])
    cal = Calibration(target, tmp_path / "cal", ["strength_stiffness_scale"], base_overrides=["packing.spheres=400"])
    cfg = load_config(None, cal._overrides({"strength_stiffness_scale": 16.1}))
    assert cfg.bonds.strength_scale == cfg.material.stiffness_scale == 16.1
    strain = cfg.bonds.weibull_scale * cfg.bonds.strength_scale / (cfg.material.effective_modulus * cfg.material.stiffness_scale)
    table2 = CrushConfig()
    assert strain == pytest.approx(table2.bonds.weibull_scale / table2.material.effective_modulus)
    for clash in (["strength_stiffness_scale", "strength_scale"], ["stiffness_scale", "strength_stiffness_scale"]):
        with pytest.raises(ConfigError, match="strength_stiffness_scale.*(bonds.strength_scale|material.stiffness_scale)"):
            Calibration(target, tmp_path / "x", clash)
    result = CalibrationResult(
        target="qiu2023", fit_classes=["9-12"], chi2=0.0, dof=0, grains=20, seed=1,
        params={"strength_stiffness_scale": {"value": 16.1, "sd_log": 0.05, "ci95": [14.0, 18.0],
                                             "key": "bonds.strength_scale", "tied_keys": ["material.stiffness_scale"]}},
        base_overrides=["packing.spheres=400"],
    )
    written = load_config(profile=write_profile(result, {"version": "test"}, tmp_path / "p.toml", "p"))
    assert written.bonds.strength_scale == written.material.stiffness_scale == 16.1


def _strings(tree):
    if isinstance(tree, dict):
        for v in tree.values():
            yield from _strings(v)
    elif isinstance(tree, list):
        for v in tree:
            yield from _strings(v)
    elif isinstance(tree, str):
        yield tree


def test_profiles_record_resolution_and_grains_and_no_machine_path(tmp_path):
    """A written profile and every shipped one say at what resolution and on how many grains they were
    fitted, and name no file of the machine they were made on."""
    import tomllib

    from crushgen.calibrate.fit import CalibrationResult
    from crushgen.calibrate.profile import write_profile
    from crushgen.config import PROFILE_DIR

    result = CalibrationResult(
        target="qiu2023", fit_classes=["9-12"], chi2=1.0, dof=1, grains=20, seed=1,
        params={"strength_scale": {"value": 23.5, "sd_log": 0.05, "ci95": [21.3, 25.9], "key": "bonds.strength_scale"}},
        base_overrides=["packing.spheres=400"], resolution={"mode": "count", "spheres": 400},
    )
    written = write_profile(result, {"version": "test", "origin": "pypi-wheel"}, tmp_path / "p.toml", "p")
    for path in [written, *sorted(PROFILE_DIR.glob("*.toml"))]:
        doc = tomllib.loads(path.read_text())
        prov = doc["profile"]
        assert prov["grains_per_class"] >= 8 and prov["resolution"]["mode"] in ("count", "radius"), path
        assert "engine_path" not in prov, path
        machine = [s for s in _strings(doc) if s.startswith(("/", "~")) or "site-packages" in s or "\\" in s]
        assert not machine, (path, machine)


def test_a_laboratory_csv_pins_the_travel_the_same_way_the_diagnosis_reads_it(tmp_path):
    """One reader of laboratory files and one travel statistic: travel_at_peak_mm reaches the calibration
    target in m as the mean of its logarithm, the value the diagnosis compares; a per-class CSV is a
    target too."""
    import numpy as np

    from crushgen.analysis.strength_data import from_csv as data_from_csv
    from crushgen.calibrate.targets import from_csv as target_from_csv
    from crushgen.diagnose.stats import class_statistics

    lab = tmp_path / "lab.csv"
    lab.write_text("size_class,sigma_mpa,travel_at_peak_mm\n9-12,30,0.40\n9-12,35,0.50\n9-12,28,0.45\n9-12,40,\n")
    target = target_from_csv(str(lab))
    assert target.classes["9-12"].ln_travel == pytest.approx(np.log([0.40e-3, 0.50e-3, 0.45e-3]).mean())
    assert target.classes["9-12"].n_travel == 3 and target.classes["9-12"].n == 4
    diagnosed = class_statistics(data_from_csv(lab), "9-12", n_boot=10, rng=np.random.default_rng(0))
    assert diagnosed.point["ln_travel"] == pytest.approx(target.classes["9-12"].ln_travel)
    summary = tmp_path / "summary.csv"
    summary.write_text("size_class,sigma0_mpa,m,n\n9-12,33.68,2.93,35\n")
    assert target_from_csv(str(summary)).classes["9-12"] == ClassStats(n=35, sigma0=33.68e6, m=2.93)
    assert data_from_csv(lab).grains["travel_at_peak"].dropna().tolist() == pytest.approx([0.40e-3, 0.50e-3, 0.45e-3])
    lab.write_text("size_class,sigma_mpa,travel_at_peak_mm\n9-12,30,0\n9-12,35,0.5\n9-12,28,0.45\n")
    with pytest.raises(ValueError, match="line 2: travel_at_peak_mm '0"):
        target_from_csv(str(lab))
