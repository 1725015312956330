"""The command line's default profile: a bare command gets the study's calibrated basalt, ``--profile none``
gets Table 2 as published, and a run at another resolution than the profile's is warned about."""

from __future__ import annotations

import json
import tomllib

import pytest
from typer.testing import CliRunner

from crushgen.cli import app
from crushgen.config import (DEFAULT_PROFILE, CrushConfig, command_profile, load_config,
                             profile_path, profile_resolution_warning, shipped_profiles)
from crushgen.store import RunDir

SMALL = ["--size", "6-9", "--seed", "2", "--set", "packing.spheres=150"]


def test_the_default_profile_ships_at_the_default_resolution_fitted_on_twenty_grains_or_more():
    assert DEFAULT_PROFILE in shipped_profiles()
    prov = tomllib.loads(profile_path(DEFAULT_PROFILE).read_text())["profile"]
    default = CrushConfig().packing
    assert prov["resolution"] == {"mode": default.resolution.value, "spheres": default.spheres}
    assert prov["grains_per_class"] >= 20
    assert prov["summary_version"] >= 2  # σ on the support's force, as the laboratory's load cell
    assert prov["fit_classes"] == ["9-12"]
    # the fitted scale is what a load gives
    assert load_config(profile=DEFAULT_PROFILE).bonds.strength_scale == pytest.approx(prov["fitted"]["strength_scale"]["value"])


def test_command_profile_resolution():
    assert command_profile(None) == DEFAULT_PROFILE
    assert command_profile("none") is None and command_profile("NONE") is None
    assert command_profile("qiu2023-basalt-quick") == "qiu2023-basalt-quick"


def test_a_profile_used_at_another_resolution_is_warned_about(tmp_path):
    quick = load_config(profile="qiu2023-basalt-quick")
    assert profile_resolution_warning(quick, "qiu2023-basalt-quick") is None
    assert profile_resolution_warning(quick, None) is None
    other = load_config(overrides=["packing.spheres=1000"], profile="qiu2023-basalt-quick")
    msg = profile_resolution_warning(other, "qiu2023-basalt-quick")
    assert "400 spheres" in msg and "1000 spheres" in msg
    radius = load_config(overrides=["packing.resolution=radius", "packing.sphere_radius='0.6 mm'"],
                         profile=DEFAULT_PROFILE)
    assert "resolution = 'radius'" in profile_resolution_warning(radius, DEFAULT_PROFILE)
    # a plain configuration file has no [profile] block: nothing to compare
    plain = tmp_path / "plain.toml"
    plain.write_text("[bonds]\nstrength_scale = 3.0\n")
    assert profile_resolution_warning(other, plain) is None


def test_render_applies_the_default_profile_unless_told_none(tmp_path):
    runner = CliRunner()
    calibrated = runner.invoke(app, ["render", "--out", str(tmp_path / "a"), *SMALL])
    assert calibrated.exit_code == 0, calibrated.output
    bare = runner.invoke(app, ["render", "--out", str(tmp_path / "b"), "--profile", "none", *SMALL])
    assert bare.exit_code == 0, bare.output

    def scale(root):
        (run,) = list(root.iterdir())
        return RunDir(run).manifest("config")["config"]["bonds"]["strength_scale"]

    assert scale(tmp_path / "a") == pytest.approx(load_config(profile=DEFAULT_PROFILE).bonds.strength_scale)
    assert scale(tmp_path / "b") == CrushConfig().bonds.strength_scale == 1.0
    # 150 spheres is not the profile's resolution: said on stderr, not on the result's stdout
    assert "warning: profile qiu2023-basalt was calibrated at 2500 spheres" in calibrated.stderr
    assert "warning" not in bare.stderr


@pytest.mark.lammps
def test_a_bare_crush_says_which_calibration_its_strength_comes_from(tmp_path):
    result = CliRunner().invoke(app, ["crush", "--out", str(tmp_path), *SMALL])
    assert result.exit_code == 0, result.output
    prov = tomllib.loads(profile_path(DEFAULT_PROFILE).read_text())["profile"]
    value = prov["fitted"]["strength_scale"]["value"]
    assert (f"profile: qiu2023-basalt (strength_scale {value}; fitted on {prov['grains_per_class']} grains of 9-12 "
            f"at 2500 spheres)") in result.stdout.replace("\n", "")
    assert "crushing strength" in result.stdout
    bare = CliRunner().invoke(app, ["crush", "--out", str(tmp_path / "bare"), "--profile", "none", "--json", *SMALL])
    assert bare.exit_code == 0, bare.output
    row = json.loads(bare.stdout)  # --json prints the result alone
    assert row["sigma"] > 0 and row["broken_peak"] > 0


def test_the_flaws_profile_carries_the_diagnosed_cracks_with_its_own_strength_calibration():
    """The quick profile with the diagnosis's penny cracks (that of `crushgen sweep --quick`): the cracks are in its configuration, its
    strength scale is the one fitted with them in place (stronger bonds than the crack-free profile's,
    since the cracks remove bonds), at the quick profile's resolution, with all four held-out classes."""
    from crushgen.runs.sweep import QUICK

    name = "qiu2023-basalt-quick-flaws"
    # the README's main job (`crushgen sweep --quick`) runs with it, so it must ship
    assert name in shipped_profiles() and QUICK["profile"] == name
    prov = tomllib.loads(profile_path(name).read_text())["profile"]
    cfg, plain = load_config(profile=name), load_config(profile="qiu2023-basalt-quick")
    assert cfg.bonds.flaw_density == pytest.approx(2.33e7) and cfg.bonds.flaw_radius == pytest.approx(2e-3)
    assert plain.bonds.flaw_density == 0.0
    assert cfg.bonds.strength_scale == pytest.approx(prov["fitted"]["strength_scale"]["value"])
    assert cfg.bonds.strength_scale > plain.bonds.strength_scale
    assert cfg.packing.spheres == plain.packing.spheres == prov["resolution"]["spheres"]
    assert prov["fit_classes"] == ["9-12"] and prov["grains_per_class"] >= 20
    assert sorted(h["size_class"] for h in prov["held_out"]) == ["12-15", "15-18", "18-21", "6-9"]
