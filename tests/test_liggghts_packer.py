"""The optional LIGGGHTS packing engine (packing.packer = "liggghts").

The tests that run LIGGGHTS are skipped when it is not installed
(``apt-get install liggghts`` on Debian/Ubuntu); the configuration, deck and
missing-binary tests always run.
"""

from __future__ import annotations

import hashlib
import json
import shutil

import numpy as np
import pytest

from crushgen.config import ConfigError, load_config
from crushgen.generator import liggghts_packer as lp
from crushgen.generator.deck import render
from crushgen.generator.geometry import make_polyhedron
from crushgen.generator.grain import build_grain, streams
from crushgen.runs.launch import run_lammps

from .conftest import small_config

needs_liggghts = pytest.mark.skipif(
    shutil.which("liggghts") is None,
    reason="LIGGGHTS is not installed (apt-get install liggghts on Debian/Ubuntu)",
)


def _liggghts_config(*extra: str):
    return small_config("packing.packer=liggghts", *extra)


# --- always -----------------------------------------------------------------------------


def test_missing_binary_names_the_install_command(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))  # an empty directory: no liggghts anywhere
    monkeypatch.delenv(lp.ENV_VAR, raising=False)
    with pytest.raises(lp.LiggghtsNotFound, match="apt-get install liggghts") as info:
        lp.find_liggghts()
    assert 'packing.packer = "crushgen"' in str(info.value) and "default" in str(info.value)
    # the same error where it matters: building a grain with the LIGGGHTS packer
    with pytest.raises(lp.LiggghtsNotFound, match="apt-get install liggghts"):
        build_grain(_liggghts_config())
    # a named executable that does not exist is the same clear error
    monkeypatch.setenv(lp.ENV_VAR, str(tmp_path / "no-such-liggghts"))
    with pytest.raises(lp.LiggghtsNotFound, match="apt-get install liggghts"):
        lp.find_liggghts()


def test_missing_binary_is_a_configuration_error(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv(lp.ENV_VAR, raising=False)
    with pytest.raises(ConfigError):
        lp.find_liggghts()


def test_packer_option_default_choices_and_digest():
    cfg = load_config()
    assert cfg.packing.packer == "crushgen"
    # the default packer is left out of the hashed physics (run directories keep the names they
    # had before the option existed); the digest is the hash of exactly that physics
    physics = cfg.physics_dict()
    assert "packer" not in physics["packing"]
    assert load_config(overrides=["packing.packer=liggghts"]).physics_dict()["packing"]["packer"] == "liggghts"
    blob = json.dumps(physics, sort_keys=True, separators=(",", ":"))
    assert cfg.digest() == hashlib.sha256(blob.encode()).hexdigest()[:16]
    assert load_config(overrides=["packing.packer=crushgen"]).digest() == cfg.digest()
    # another packer is another grain: another digest
    assert load_config(overrides=["packing.packer=liggghts"]).digest() != cfg.digest()
    with pytest.raises(ConfigError, match="packing.packer.*'crushgen' or 'liggghts'"):
        load_config(overrides=["packing.packer=pfc"])


def test_deck_takes_numbers_only():
    cfg = small_config()
    rng = streams(cfg.seed)
    poly = make_polyhedron(cfg.grain, rng["geometry"])
    values = lp.deck_values(poly, cfg.packing, rng["packing"])
    deck = lp.render_deck(values)
    assert f"particles_in_region {values['spheres']}" in deck
    assert deck.count("plane ") == len(poly.normals)
    bad = dict(values, skin="0.1\nshell rm -rf /")
    with pytest.raises(TypeError, match="numbers only"):
        lp.render_deck(bad)
    missing = dict(values)
    del missing["dt"]
    with pytest.raises(Exception, match="dt"):
        lp.render_deck(missing)


def test_size_bins_keep_the_solid_fraction():
    cfg = small_config().packing
    n, radii = lp.size_bins(cfg, 1e-7)
    s = cfg.radius_spread
    r_mean = radii.mean()
    assert radii.min() > r_mean * (1 - s) * 0.98 and radii.max() < r_mean * (1 + s) * 1.02
    solid = n * np.mean(4.0 / 3.0 * np.pi * radii**3) / 1e-7
    assert solid == pytest.approx(cfg.solid_fraction, rel=1e-9)


def test_stl_has_outward_normals(tmp_path):
    cfg = small_config()
    poly = make_polyhedron(cfg.grain, streams(cfg.seed)["geometry"])
    lp.write_stl(poly, tmp_path / "grain.stl")
    lines = (tmp_path / "grain.stl").read_text().splitlines()
    normals = np.array([[float(v) for v in line.split()[2:]] for line in lines if "facet normal" in line])
    vertices = np.array([[float(v) for v in line.split()[1:]] for line in lines if "vertex" in line])
    tri = vertices.reshape(-1, 3, 3)
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", cross, normals) > 0).all()  # counter-clockwise seen from outside
    centroid = poly.vertices.mean(axis=0)
    assert (np.einsum("ij,ij->i", tri[:, 0] - centroid, normals) > 0).all()  # pointing away from the inside


# --- with LIGGGHTS ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def liggghts_grain():
    return build_grain(_liggghts_config())


@needs_liggghts
def test_liggghts_packs_the_requested_spheres_inside_the_grain(liggghts_grain):
    g = liggghts_grain
    pk = g.packing
    assert len(pk.radii) == 250  # packing.spheres of the small grain
    # every sphere inside the polyhedron, up to a small fraction of its radius (the mesh wall is soft)
    outside = g.polyhedron.signed_distance(pk.positions) + pk.radii
    assert (outside <= 0.05 * pk.radii).all()
    # overlaps small, and the returned max_overlap is the real one
    assert pk.max_overlap < 0.08
    assert lp.max_pair_overlap(pk.positions, pk.radii) == pytest.approx(pk.max_overlap)
    assert 0.3 < pk.porosity < 0.55
    # crushgen's radius law: r_mean (1 ± spread)
    spread = 0.2
    assert pk.radii.max() / pk.radii.min() < (1 + spread) / (1 - spread) * 1.01
    # a bonded grain as with crushgen's packer
    assert g.rattlers < 0.1 * len(pk.radii)
    assert 4.0 < g.coordination < 9.0


@needs_liggghts
def test_liggghts_packing_is_reproducible(liggghts_grain):
    again = build_grain(_liggghts_config())
    assert np.array_equal(again.packing.positions, liggghts_grain.packing.positions)
    assert np.array_equal(again.radii, liggghts_grain.radii)


@needs_liggghts
def test_liggghts_failure_reports_the_log(monkeypatch):
    monkeypatch.setattr(lp, "render_deck", lambda values: "no_such_command 1\n")
    cfg = _liggghts_config()
    rng = streams(cfg.seed)
    poly = make_polyhedron(cfg.grain, rng["geometry"])
    with pytest.raises(lp.LiggghtsError, match="(?s)exited with status.*no_such_command"):
        lp.pack_spheres_liggghts(poly, cfg.packing, rng["packing"])


@needs_liggghts
@pytest.mark.lammps
def test_liggghts_grain_renders_and_crushes(tmp_path, engine):
    run_dir = render(_liggghts_config(), tmp_path)
    manifest = json.loads((run_dir / "crushgen.json").read_text())
    assert manifest["config"]["packing"]["packer"] == "liggghts"
    row = run_lammps(run_dir, engine)
    assert row["peak_force"] > 0.0
    assert row["broken_end"] > 0
