"""The cost estimate of a campaign: sphere counts per class without building a grain."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from crushgen.cli import app
from crushgen.runs.estimate import REFERENCE, campaign_estimate
from crushgen.runs.sweep import SweepSpec


def test_a_fixed_radius_campaign_grows_as_d_cubed_and_its_cost_as_n_d_over_r():
    spec = SweepSpec(sizes=["6-9", "18-21"], grains=6, seed=1,
                     overrides=['packing.resolution="radius"', 'packing.sphere_radius="0.42 mm"'])
    table = campaign_estimate(spec).set_index("size_class")
    small, large = table.loc["6-9"], table.loc["18-21"]
    assert large["spheres"] / small["spheres"] == pytest.approx((large["d_over_R"] / small["d_over_R"]) ** 3, rel=0.15)
    assert large["crush_s"] / small["crush_s"] == pytest.approx(
        large["spheres"] * large["d_over_R"] / (small["spheres"] * small["d_over_R"]), rel=0.05)
    # at the reference's own resolution the estimate is the reference
    ref = campaign_estimate(SweepSpec(sizes=["9-12"], grains=6, seed=1)).iloc[0]
    assert ref["spheres"] == REFERENCE["spheres"]
    assert ref["crush_s"] == pytest.approx(REFERENCE["seconds"], rel=0.15)


def test_sweep_estimate_prints_counts_and_runs_nothing(tmp_path):
    out = tmp_path / "sweep"
    result = CliRunner().invoke(app, ["sweep", "--estimate", "--sizes", "6-9,18-21", "--grains", "4", "--out", str(out),
                                      "--set", "packing.resolution=radius", "--set", 'packing.sphere_radius="0.6 mm"'])
    assert result.exit_code == 0, result.output
    assert "spheres" in result.output and "h in all" in result.output.replace("\n", " ")
    assert not out.exists()
