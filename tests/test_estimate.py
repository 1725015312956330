"""The cost estimate of a campaign: sphere counts per class and the steps and time of a crush,
without building a grain."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from crushgen.cli import app
from crushgen.runs.estimate import (COST_GROWTH, PROBE_SPHERES, SPHERE_STEP_S, STORED_COST, TRAVEL_STRAIN_EXPONENT,
                                    TRAVEL_TO_STOP, CrushCost,
                                    campaign_estimate, measure_cost, queued_grain_seconds,
                                    travel_at_loading_speed)
from crushgen.generator.packing import MIN_GRAIN_SPHERES
from crushgen.runs.sweep import SweepSpec


def test_a_fixed_radius_campaign_grows_as_d_cubed_and_its_steps_as_d():
    spec = SweepSpec(sizes=["6-9", "18-21"], grains=6, seed=1,
                     overrides=['packing.resolution="radius"', 'packing.sphere_radius="0.42 mm"'])
    table = campaign_estimate(spec).set_index("size_class")
    small, large = table.loc["6-9"], table.loc["18-21"]
    assert large["spheres"] / small["spheres"] == pytest.approx((large["d_over_R"] / small["d_over_R"]) ** 3, rel=0.15)
    # one sphere radius, one time step: the steps grow with the platen gap, about as d
    assert large["steps"] / small["steps"] == pytest.approx(large["d_over_R"] / small["d_over_R"], rel=0.3)
    for row in (small, large):
        cost = STORED_COST.sphere_step(row["spheres"])
        assert row["lammps_s"] == pytest.approx(cost * row["spheres"] * row["steps"], rel=0.05)
        assert row["crush_s"] > row["lammps_s"]  # and the grain's building, rendering and summary


def test_the_estimate_counts_the_grains_the_generator_would_refuse():
    """At R = 0.8 mm about half of the 6-9 mm grains hold fewer than 50 spheres (the generator refuses
    them, a campaign there measured 10 of 20); the estimate says so per class, and none at 18-21 mm."""
    from crushgen.config import ConfigError, load_config
    from crushgen.generator.grain import build_grain

    spec = SweepSpec(sizes=["6-9", "18-21"], grains=12, seed=1,
                     overrides=['packing.resolution="radius"', 'packing.sphere_radius="0.8 mm"'])
    table = campaign_estimate(spec, sample=12).set_index("size_class")
    assert 0.2 <= table.loc["6-9", "refused"] <= 0.8 and table.loc["18-21", "refused"] == 0
    # the share is the generator's own rule: a grain the estimate counts as refused is refused
    refused = 0
    for i in range(12):
        cfg = load_config(None, ['grain.size_class="6-9"', f"seed={spec.grain_seed('6-9', i)}", *spec.overrides])
        try:
            build_grain(cfg)
        except ConfigError as err:
            assert "fewer than 50" in str(err)
            refused += 1
    assert refused / 12 == pytest.approx(table.loc["6-9", "refused"], abs=0.01)
    # a refused grain costs no crush: the figures per crush are the crushed grains', the hours theirs only
    row = table.loc["6-9"]
    assert row["spheres"] >= MIN_GRAIN_SPHERES
    assert row["class_h"] == pytest.approx(row["crush_s"] * 12 * (1 - refused / 12) / 2 / 3600, rel=0.02)
    # and so does the sweep's expected time of what it has queued
    queued = queued_grain_seconds(table.reset_index())
    assert queued["6-9"] == pytest.approx(row["crush_s"] * (1 - row["refused"]))
    assert queued["18-21"] == table.loc["18-21", "crush_s"]
    fine = SweepSpec(sizes=["6-9"], grains=6, seed=1,
                     overrides=['packing.resolution="radius"', 'packing.sphere_radius="0.42 mm"'])
    assert (campaign_estimate(fine)["refused"] == 0).all()


def test_weaker_bonds_mean_a_slower_platen_and_more_steps_but_a_shorter_travel():
    """The quasi-static platen speed follows the bonds' failure strain, the travel to the stop only
    its 0.22th power: Table 2 as published (failure strain 19.63× smaller than the default profile's)
    needs 19.63^0.78 ≈ 10.2× the steps, which a count-based estimate cannot see (one 400-sphere grain
    measured 8.7× at a strain ratio of 16.1, where this rule gives 8.7×)."""
    calibrated = campaign_estimate(SweepSpec.with_profile("qiu2023-basalt", sizes=["9-12"], grains=4, seed=1))
    bare = campaign_estimate(SweepSpec(sizes=["9-12"], grains=4, seed=1))
    assert bare["steps"].iloc[0] / calibrated["steps"].iloc[0] == pytest.approx(19.63 ** (1 - TRAVEL_STRAIN_EXPONENT), rel=0.02)
    # strength and stiffness scaled together keep the failure strain, the platen's speed × time step and the steps
    pinned = campaign_estimate(SweepSpec(sizes=["9-12"], grains=4, seed=1,
                                         overrides=["bonds.strength_scale=16", "material.stiffness_scale=16"]))
    assert pinned["steps"].iloc[0] == pytest.approx(bare["steps"].iloc[0], rel=0.01)


def test_cracks_leave_the_share_of_bonds_the_generator_leaves_and_lengthen_the_travel():
    """Pre-existing cracks cut a share 1 − exp(−ρ π a² r) of the bonds on average (the generator's
    grains, with discs partly outside the faces, keep a few hundredths more), and the travel to the
    stop grows as that share to the −0.5: the same campaign costs more steps with cracks, and exactly
    as many with a density of zero."""
    import numpy as np

    from crushgen.config import load_config
    from crushgen.generator.grain import build_grain
    from crushgen.generator.packing import sphere_count_and_radius
    from crushgen.runs.estimate import intact_bond_share

    cracks = ["bonds.flaw_density=4e7", "bonds.flaw_radius=0.002", "packing.spheres=300"]
    kept, expected = [], []
    for seed in (1, 2, 3):  # about 150 cracks a grain: the Poisson count varies by ±8 %
        plain = build_grain(load_config(None, ['grain.size_class="18-21"', f"seed={seed}", cracks[2]]))
        cfg = load_config(None, ['grain.size_class="18-21"', f"seed={seed}", *cracks])
        cracked = build_grain(cfg)
        _, radius = sphere_count_and_radius(cfg.packing, cracked.polyhedron.volume)
        kept.append(len(cracked.bonds.bonds) / len(plain.bonds.bonds))
        expected.append(intact_bond_share(cfg, radius))
    assert 0.4 < np.mean(expected) < 0.7  # cracks that matter, not a trace
    assert np.mean(expected) - 0.02 <= np.mean(kept) <= np.mean(expected) + 0.06
    sizes = dict(sizes=["12-15"], grains=4, seed=1)
    with_cracks = campaign_estimate(SweepSpec(**sizes, overrides=cracks)).iloc[0]
    without = campaign_estimate(SweepSpec(**sizes, overrides=cracks[2:])).iloc[0]
    assert with_cracks["spheres"] == without["spheres"]
    ratio = with_cracks["steps"] / without["steps"]
    assert 1.1 < ratio < 1.6
    none = campaign_estimate(SweepSpec(**sizes, overrides=["bonds.flaw_density=0", "bonds.flaw_radius=0.002",
                                                           cracks[2]])).iloc[0]
    assert none["steps"] == without["steps"]


@pytest.mark.lammps
def test_the_estimate_predicts_a_measured_crush_s_steps(small_crush):
    """Against a real crush of the small grain (250 spheres, strengths × 20): the predicted steps and
    spheres lie within 40 % of what LAMMPS ran."""
    from crushgen.store import MANIFEST

    run_dir, result = small_crush
    manifest = json.loads((run_dir / MANIFEST).read_text())
    cfg = manifest["config"]
    spec = SweepSpec(sizes=[cfg["grain"]["size_class"]], grains=6, seed=cfg["seed"],
                     overrides=["packing.spheres=250", "bonds.strength_scale=20"])
    row = campaign_estimate(spec).iloc[0]
    assert row["spheres"] == 250
    assert row["steps"] == pytest.approx(result["steps"], rel=0.4)


@pytest.mark.lammps  # its probe crush measures this machine's cost of a sphere-step
def test_sweep_estimate_prints_counts_and_runs_no_campaign(tmp_path):
    out = tmp_path / "sweep"
    result = CliRunner().invoke(app, ["sweep", "--estimate", "--sizes", "6-9,18-21", "--grains", "4", "--out", str(out),
                                      "--set", "packing.resolution=radius", "--set", 'packing.sphere_radius="0.6 mm"'])
    assert result.exit_code == 0, result.output
    assert "spheres" in result.output and "h in all" in result.output.replace("\n", " ")
    assert "steps" in result.output
    # the cost of a sphere-step was measured here, by a probe that left nothing behind
    assert "measured now" in result.output.replace("\n", " ")
    assert not out.exists()


def test_a_sweep_submits_the_largest_class_first():
    """The campaign's last minutes are not one big grain running alone: 18-21 goes before 6-9, and
    within a class the grains keep their order."""
    from crushgen.runs.sweep import largest_first

    todo = [(size, i, None) for size in ("6-9", "12-15", "18-21") for i in range(3)]
    order = largest_first(todo)
    assert [s for s, _, _ in order] == ["18-21"] * 3 + ["12-15"] * 3 + ["6-9"] * 3
    assert [i for _, i, _ in order[:3]] == [0, 1, 2]


def test_a_post_peak_speedup_costs_fewer_steps_and_never_none():
    """The travel after the speed-up counts at 1/speedup: fewer steps than at constant speed, more than
    the travel to the speed-up alone, and the estimate shrinks with the factor."""
    plain = SweepSpec(sizes=["9-12"], grains=2, seed=1)
    fast = [SweepSpec(sizes=["9-12"], grains=2, seed=1, overrides=[f"loading.post_peak_speedup={k}"]) for k in (2, 8)]
    steps = [campaign_estimate(spec)["steps"].iloc[0] for spec in (plain, *fast)]
    assert steps[0] > steps[1] > steps[2] > 0
    assert steps[1] / steps[0] == pytest.approx(travel_at_loading_speed(2) / TRAVEL_TO_STOP, rel=0.02)
    assert 0.5 < travel_at_loading_speed(2) / TRAVEL_TO_STOP < 1.0


def test_a_fast_intact_phase_saves_the_steps_of_its_travel_and_combines_with_the_post_peak_speedup():
    """At 4x the speed until 0.5 % of the bonds are broken, 3/4 of that phase's share of the steps is
    saved; with both speed-ups the savings add."""
    spec = lambda *o: SweepSpec(sizes=["9-12"], grains=2, seed=1, overrides=list(o))
    plain, intact, both = (campaign_estimate(spec(*o))["steps"].iloc[0] for o in
                           ((), ("loading.intact_speedup=4",), ("loading.intact_speedup=4", "loading.post_peak_speedup=2")))
    assert intact / plain == pytest.approx(1 - 0.124 * 0.75, rel=0.02)
    assert both / plain == pytest.approx(travel_at_loading_speed(2) / TRAVEL_TO_STOP - 0.124 * 0.75, rel=0.02)
    assert travel_at_loading_speed(1, 4, 0.02) == travel_at_loading_speed(1, 4, 0.01) < travel_at_loading_speed(1)


def test_the_cost_of_a_sphere_step_grows_mildly_with_the_grain_and_scales_the_estimate():
    """A grain ten times larger costs 10^COST_GROWTH more a sphere-step; a machine twice as slow doubles
    the LAMMPS time of every class and the overhead as measured, not the steps."""
    assert STORED_COST.sphere_step(10 * PROBE_SPHERES) / STORED_COST.sphere_step(PROBE_SPHERES) == pytest.approx(10 ** COST_GROWTH)
    assert STORED_COST.sphere_step(PROBE_SPHERES) == SPHERE_STEP_S
    slow = CrushCost(2 * SPHERE_STEP_S, PROBE_SPHERES, 3.0, "a slower machine")
    spec = SweepSpec(sizes=["6-9", "18-21"], grains=3, seed=1)
    here, there = campaign_estimate(spec), campaign_estimate(spec, cost=slow)
    assert (there["steps"] == here["steps"]).all()
    assert (there["lammps_s"] / here["lammps_s"]).to_numpy() == pytest.approx(2.0, rel=0.01)
    overhead_here, overhead_there = here["crush_s"] - here["lammps_s"], there["crush_s"] - there["lammps_s"]
    assert (overhead_there / overhead_here).to_numpy() == pytest.approx(3.0, rel=0.05)


@pytest.mark.lammps
def test_the_probe_measures_this_machine_on_a_short_crush_and_keeps_nothing(tmp_path, monkeypatch):
    """The probe runs about a thousand steps of the campaign's first grain at PROBE_SPHERES spheres in a
    temporary directory; its cost of a sphere-step is LAMMPS's loop time per sphere and step, which on
    any machine lies between 0.05 and 50 µs, and the probe's directory is gone afterwards."""
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    spec = SweepSpec(sizes=["9-12"], grains=2, seed=3, overrides=["bonds.strength_scale=20"])
    cost = measure_cost(spec)
    assert abs(cost.spheres - PROBE_SPHERES) <= 2  # the packing's count, off by a rattler at most
    assert cost.steps >= 500 and "measured now" in cost.source
    assert 5e-8 < cost.sphere_step_s < 5e-5
    assert cost.overhead_scale > 0
    assert list(tmp_path.iterdir()) == []


def test_time_left_weighs_each_class_by_its_cost():
    """A campaign of one 18-21 class costing 10× a 6-9 one: with the big grains done first and on time,
    the time left is the small class's work, not half the campaign as a count would say; a machine
    running at half the estimated speed doubles it; before the workers' first crushes are in, it is
    the estimate less the time elapsed."""
    from crushgen.runs.estimate import remaining_seconds

    crush_s = {"18-21": 100.0, "6-9": 10.0}
    queued = {"18-21": 4, "6-9": 4}
    on_time = remaining_seconds(crush_s, queued, {"18-21": 4}, elapsed=200.0, workers=2)
    assert on_time == pytest.approx(20.0)
    assert remaining_seconds(crush_s, queued, {"18-21": 4}, elapsed=400.0, workers=2) == pytest.approx(40.0)
    assert remaining_seconds(crush_s, queued, {"18-21": 1}, elapsed=30.0, workers=2) == pytest.approx(220.0 - 30.0)
    assert remaining_seconds(crush_s, queued, {"18-21": 4, "6-9": 4}, elapsed=300.0, workers=2) == 0.0
