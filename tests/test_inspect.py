"""Frame-by-frame inspection, pictures and VTK export: one real small crush with dumps, and hand-made dumps."""

from __future__ import annotations

import base64
import json
import shutil
import struct
import subprocess
import sys
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from crushgen.store import ATOM_DUMP, BOND_DUMP, BOND_TABLE, DATA, SPHERES, read_manifest
from crushgen.postproc.export import export_vtk
from crushgen.postproc.fragments import fragment_labels
from crushgen.postproc.inspect import (
    fragments_of_frame,
    frame_table,
    inspect_summary,
    open_universe,
)
from crushgen.postproc.dumps import read_frame, scan_dump
from crushgen.postproc.pictures import curve_picture, grain_picture

FIXTURES = Path(__file__).parent / "data" / "inspect"
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def dumped_crush(tmp_path_factory, engine):
    """A 200-sphere crush with ~16 dump frames (travel 0.1 mm between dumps)."""
    from crushgen.config import load_config
    from crushgen.generator.deck import render
    from crushgen.runs.launch import run_lammps

    cfg = load_config(
        overrides=[
            'grain.size_class="6-9"',
            "packing.spheres=200",
            "bonds.strength_scale=20",
            "seed=3",
            "loading.dump_interval=1e-4",
        ]
    )
    run_dir = render(cfg, tmp_path_factory.mktemp("dumped"))
    run_lammps(run_dir, engine)
    return run_dir


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    return struct.unpack(">II", data[16:24])


def _decode(array: ET.Element) -> np.ndarray:
    """Values of a VTK XML DataArray, ASCII or inline binary with a UInt64 header."""
    kind = {"Float64": "<f8", "Int64": "<i8", "Int32": "<i4"}[array.get("type")]
    if array.get("format") == "ascii":
        return np.array(array.text.split(), dtype=kind)
    raw = base64.b64decode(array.text)
    n = struct.unpack("<Q", raw[:8])[0]
    return np.frombuffer(raw[8 : 8 + n], dtype=kind)


def _arrays(piece: ET.Element, section: str) -> dict[str, np.ndarray]:
    return {a.get("Name"): _decode(a) for a in piece.find(section)}


# ---------------------------------------------------------------- hand-made dumps (no LAMMPS)


def test_missing_radius_lists_missing_and_present_columns():
    with pytest.raises(ValueError) as err:
        open_universe(FIXTURES / "no_radius.dump")
    message = str(err.value)
    assert "radius" in message.split("Columns present")[0]
    assert "Columns present: id type x y z vx vy vz" in message
    frame = scan_dump(FIXTURES / "no_radius.dump")[0]
    with pytest.raises(ValueError, match="vx vy vz"):
        read_frame(FIXTURES / "no_radius.dump", frame)


def test_missing_coordinates_and_id_are_named(tmp_path):
    text = (FIXTURES / "no_radius.dump").read_text().replace("id type x y z vx vy vz", "ident type a b c vx vy radius")
    path = tmp_path / "odd.dump"
    path.write_text(text)
    with pytest.raises(ValueError) as err:
        open_universe(path)
    missing = str(err.value).split("Columns present")[0]
    assert "id" in missing and "x y z" in missing and "radius" not in missing


def test_foreign_scaled_dump_opens_in_the_simulation_frame():
    """Scaled coordinates, shuffled ids, a box that grows: positions must come back as LAMMPS had them."""
    u = open_universe(FIXTURES / "foreign_scaled.dump")
    assert u.atoms.n_atoms == 4 and u.trajectory.n_frames == 2
    assert list(u.atoms.ids) == [1, 2, 3, 4]
    np.testing.assert_allclose(u.atoms.radii, [0.2, 0.1, 0.3, 0.25])
    expected = np.array([[-1.0, 0.0, 2.0], [0.0, 1.0, 3.0], [1.0, 2.0, 4.0], [0.5, -0.5, 1.5]])
    u.trajectory[0]
    np.testing.assert_allclose(u.atoms.positions, expected, atol=1e-6)
    u.trajectory[1]
    np.testing.assert_allclose(u.atoms.positions, expected + [0.0, 0.0, 0.5], atol=1e-6)
    assert u.trajectory.ts.data["step"] == 100
    np.testing.assert_allclose(u.atoms.velocities[:, 2], 0.5)
    assert not hasattr(u, "bonds") or len(u.bonds) == 0  # no crushgen run, no topology


def test_foreign_diameter_dump_and_its_summary():
    u = open_universe(FIXTURES / "foreign_diameter.dump")
    np.testing.assert_allclose(u.atoms.radii, [1.0, 0.5, 0.25])  # diameter / 2, in id order
    u.trajectory[-1]
    np.testing.assert_allclose(u.atoms.positions[0], [18.0, 0.0, 5.0], atol=1e-5)
    summary = inspect_summary(FIXTURES / "foreign_diameter.dump")
    assert summary["n_frames"] == 2 and summary["steps"] == [500, 1000] and summary["atoms"] == [3]
    json.dumps(summary)


def test_a_frame_cut_short_is_dropped_with_a_warning(tmp_path):
    lines = (FIXTURES / "foreign_scaled.dump").read_text().splitlines(keepends=True)
    path = tmp_path / "cut.dump"
    path.write_text("".join(lines[:-1]))  # the second frame loses its last atom
    with pytest.warns(UserWarning, match="cut short"):
        frames = scan_dump(path)
    assert [f.step for f in frames] == [0]


def test_postproc_imports_neither_runs_nor_generator():
    code = (
        "import sys, crushgen.postproc.inspect, crushgen.postproc.export, crushgen.postproc.pictures; "
        "bad = [m for m in sys.modules if m.startswith(('crushgen.runs', 'crushgen.generator'))]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------- the real crush


@pytest.mark.lammps
def test_universe_of_the_run(dumped_crush):
    run_dir = dumped_crush
    spheres = pd.read_csv(run_dir / SPHERES).sort_values("id")
    bonds = pd.read_csv(run_dir / BOND_TABLE)
    frames = scan_dump(run_dir / ATOM_DUMP)
    assert 5 <= len(frames) <= 20
    u = open_universe(run_dir)
    assert u.atoms.n_atoms == len(spheres) == read_manifest(run_dir)["grain"]["spheres"]
    assert u.trajectory.n_frames == len(frames) > 1
    np.testing.assert_allclose(u.atoms.radii, spheres["radius"], rtol=1e-12)
    dumped = read_frame(run_dir / ATOM_DUMP, frames[0])["radius"]
    np.testing.assert_allclose(u.atoms.radii, dumped, rtol=2e-6)  # the dump has 6 digits
    u.trajectory[0]
    # the first frame is the grain as generated, in metres, bottom platen at z = 0
    np.testing.assert_allclose(u.atoms.positions, spheres[["x", "y", "z"]], atol=1e-8)
    assert len(u.bonds) == len(bonds)
    assert u.trajectory.ts.has_velocities
    dt = read_manifest(run_dir)["deck"]["dt"]
    ts = u.trajectory[3]
    assert ts.time == pytest.approx(frames[3].step * dt)
    # masses as LAMMPS has them: density (mass-scaled) x volume from the data file's Atoms section
    lines = (run_dir / DATA).read_text().splitlines()
    start = lines.index("Atoms # bpm/sphere") + 2
    atoms = np.array([line.split()[:5] for line in lines[start : start + len(spheres)]], dtype=float)
    lammps_mass = atoms[:, 4] * np.pi / 6 * atoms[:, 3] ** 3
    np.testing.assert_allclose(u.atoms.masses, lammps_mass[np.argsort(atoms[:, 0])], rtol=1e-6)


@pytest.mark.lammps
def test_frame_table_tracks_damage(dumped_crush):
    table = frame_table(dumped_crush)
    assert len(table) == len(scan_dump(dumped_crush / ATOM_DUMP))
    assert table["broken"].is_monotonic_increasing and table["broken"].iloc[-1] > table["broken"].iloc[0]
    assert table["broken"].iloc[0] == 0 and table["fragments"].iloc[0] == 1 and table["pieces"].iloc[0] == 1
    # breaks.txt and dump.bonds are written independently by LAMMPS; they must agree
    assert (table["broken"] == table["broken_dump"]).all()
    assert (table["broken_weak"] + table["broken_strong"] == table["broken"]).all()
    assert table["gap"].is_monotonic_decreasing
    assert (table[["pieces_ge_10pct", "pieces_1_10pct", "pieces_lt_1pct"]].sum(axis=1) == table["pieces"]).all()
    assert all(len(s) == n for s, n in zip(table["fragment_sizes"], table["fragments"]))
    assert table["largest"].iloc[-1] < 1.0


@pytest.mark.lammps
def test_fragments_all_intact_and_all_broken(dumped_crush):
    spheres = pd.read_csv(dumped_crush / SPHERES)
    bonds = pd.read_csv(dumped_crush / BOND_TABLE)
    n = len(spheres)
    intact = fragment_labels(n, bonds["id1"], bonds["id2"], np.ones(len(bonds), bool))
    broken = fragment_labels(n, bonds["id1"], bonds["id2"], np.zeros(len(bonds), bool))
    assert len(np.unique(intact)) == 1
    assert len(np.unique(broken)) == n


@pytest.mark.lammps
def test_fragments_of_frame_and_summary(dumped_crush):
    first, last = fragments_of_frame(dumped_crush, 0), fragments_of_frame(dumped_crush, -1)
    assert len(first) == 1 and first["spheres"].iloc[0] == 200
    assert len(last) > 1 and last["spheres"].sum() == 200
    assert last["mass_fraction"].sum() == pytest.approx(1.0)
    assert last.attrs["step"] == scan_dump(dumped_crush / ATOM_DUMP)[-1].step
    with pytest.raises(IndexError):
        fragments_of_frame(dumped_crush, 99)
    summary = json.loads(json.dumps(inspect_summary(dumped_crush, frame=-1)))
    assert summary["frame"]["pieces"] == len(summary["frame"]["fragment_table"]) == len(last)
    whole = json.loads(json.dumps(inspect_summary(dumped_crush)))
    assert len(whole["frames"]) == whole["n_frames"] > 1
    assert whole["peak"]["force"] > 0 and whole["units"].startswith("SI")


@pytest.mark.lammps
def test_vtk_series(dumped_crush, tmp_path):
    table = frame_table(dumped_crush)
    paths = export_vtk(dumped_crush, tmp_path / "vtk")
    vtps, pvd = paths[:-1], paths[-1]
    assert len(vtps) == len(table) and pvd.suffix == ".pvd"
    listed = [d.get("file") for d in ET.parse(pvd).getroot().iter("DataSet")]
    assert listed == [p.name for p in vtps]
    times = [float(d.get("timestep")) for d in ET.parse(pvd).getroot().iter("DataSet")]
    np.testing.assert_allclose(times, table["time"], rtol=1e-8)
    bonds = pd.read_csv(dumped_crush / BOND_TABLE)
    for i in (0, len(vtps) - 1):
        piece = ET.parse(vtps[i]).getroot().find("PolyData/Piece")
        assert int(piece.get("NumberOfPoints")) == 200 and int(piece.get("NumberOfLines")) == len(bonds)
        points = _decode(piece.find("Points/DataArray")).reshape(-1, 3)
        lines = _arrays(piece, "Lines")
        cells, point_data = _arrays(piece, "CellData"), _arrays(piece, "PointData")
        assert points.shape == (200, 3) and lines["connectivity"].size == 2 * len(bonds)
        # a vertex cell per sphere first, then the bonds: cell arrays span both, cell_kind tells them apart
        assert int(piece.get("NumberOfVerts")) == 200 and (_arrays(piece, "Verts")["connectivity"] == np.arange(200)).all()
        assert (cells["cell_kind"] == 0).sum() == 200 and (cells["cell_kind"][:200] == 0).all()
        cells = {k: v[cells["cell_kind"] == 1] for k, v in cells.items()}
        assert (cells["state"] == 0).sum() == table["broken"].iloc[i]
        assert len(np.unique(point_data["fragment"])) == table["pieces"].iloc[i]
        np.testing.assert_allclose(np.sort(cells["tensile_strength"]), np.sort(bonds["tensile_strength"]))
    # the ASCII variant holds the same numbers
    ascii_paths = export_vtk(dumped_crush, tmp_path / "ascii", binary=False)
    a = ET.parse(ascii_paths[-2]).getroot().find("PolyData/Piece")
    b = ET.parse(vtps[-1]).getroot().find("PolyData/Piece")
    np.testing.assert_allclose(_decode(a.find("Points/DataArray")), _decode(b.find("Points/DataArray")), rtol=1e-8)


@pytest.mark.lammps
def test_pictures_are_pngs(dumped_crush, tmp_path):
    grain = grain_picture(dumped_crush, tmp_path / "grain.png")
    one = grain_picture(dumped_crush, tmp_path / "start.png", step=0)
    curve = curve_picture(dumped_crush, tmp_path / "curve.png")
    for path in (grain, one, curve):
        width, height = _png_size(path)
        assert width > 600 and height > 300 and path.stat().st_size > 20_000
    assert _png_size(grain)[1] > _png_size(one)[1]  # two states stacked, one state alone


@pytest.mark.lammps
def test_a_run_without_dumps_still_inspects(dumped_crush, tmp_path):
    bare = tmp_path / "bare"
    shutil.copytree(dumped_crush, bare, ignore=shutil.ignore_patterns(ATOM_DUMP, BOND_DUMP))
    summary = inspect_summary(bare)
    assert summary["n_frames"] == 0 and summary["end_fragments"]["pieces"] > 1
    with pytest.raises(FileNotFoundError, match="dump_interval"):
        frame_table(bare)
    picture = grain_picture(bare, tmp_path / "bare.png")
    # one row (initial positions, fragments at the peak), not two identical ones
    assert _png_size(picture) == _png_size(grain_picture(bare, tmp_path / "bare0.png", step=0))
    assert picture.stat().st_size > 20_000
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        paths = export_vtk(bare, tmp_path / "bare_vtk")
    assert len(paths) == 2 and any("initial grain only" in str(w.message) for w in caught)


@pytest.mark.lammps
def test_pictures_of_a_chosen_frame_keep_the_grain_in_view(dumped_crush, tmp_path):
    """--frame picks the frame drawn (-1: the end state), refused out of range; fragments get distinct
    colours up to the palette's length and one colour for the rest; the panels hold the grain, not the
    spheres thrown far away."""
    from crushgen.errors import FrameOutOfRange
    from crushgen.postproc import pictures

    last = scan_dump(dumped_crush / ATOM_DUMP)[-1].step
    assert pictures.frame_step(dumped_crush, -1) == last and pictures.frame_step(dumped_crush, 0) == 0
    with pytest.raises(FrameOutOfRange, match="valid: 0 to"):
        pictures.frame_step(dumped_crush, 99)
    grain, curve = pictures.run_pictures(dumped_crush, tmp_path / "end", frame=-1)
    assert _png_size(grain)[1] == _png_size(pictures.grain_picture(dumped_crush, tmp_path / "one.png", step=last))[1]
    run = pictures._Run(dumped_crush)
    colours, legend = pictures._colours(run, np.ones(len(run.bonds), dtype=bool))  # every bond broken
    assert set(colours) == {pictures.DEBRIS}  # single spheres are debris
    colours, legend = pictures._colours(run, run.broken(last))
    shown = [c for c, _ in legend]
    assert len(set(shown)) == len(shown)  # no colour stands for two legend lines
    for view in pictures.VIEWS:
        (lo, hi), (z_lo, z_hi) = pictures._view_limits(run, view)
        x0 = run.spheres[["x", "y", "z"]].to_numpy()[:, view[0]]
        assert lo < x0.min() and hi > x0.max() and z_lo < 0 < run.gap(0) < z_hi
    from typer.testing import CliRunner

    from crushgen.cli import app

    bare = tmp_path / "bare.dump"
    shutil.copy(dumped_crush / ATOM_DUMP, bare)
    result = CliRunner().invoke(app, ["inspect", str(bare), "--pictures", str(tmp_path / "p")])
    assert result.exit_code == 2 and "--pictures draws crushgen run directories" in result.output
    assert "frame" not in result.output.split("error:")[0]  # refused before any table is printed
