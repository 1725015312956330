"""Outside readers open crushgen's outputs and agree with it: meshio and pyvista (VTK) on the exports,
OVITO on the LAMMPS dumps (its bond-based clusters against crushgen's fragment counts).

Each reader is optional (`pip install 'crushgen[interop]'`); a missing one skips its test with the reason.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from crushgen.postproc.export import export_vtk
from crushgen.postproc.inspect import frame_table
from crushgen.store import ATOM_DUMP, BOND_DUMP, BOND_TABLE, SPHERES

pytestmark = pytest.mark.lammps

#: OVITO's mapping of crushgen's dump.bonds columns (batom1 batom2 btype): the bond's two particle ids
OVITO_BOND_COLUMNS = ["Particle Identifiers.1", "Particle Identifiers.2", "Bond Type"]


@pytest.fixture(scope="module")
def exported(tmp_path_factory, engine):
    """A 200-sphere crush with dump frames, exported; with crushgen's own frame table."""
    from crushgen.config import load_config
    from crushgen.generator.deck import render
    from crushgen.runs.launch import run_lammps

    cfg = load_config(overrides=['grain.size_class="6-9"', "packing.spheres=200", "bonds.strength_scale=20",
                                 "seed=3", "loading.dump_interval=1e-4"])
    run_dir = render(cfg, tmp_path_factory.mktemp("interop"))
    run_lammps(run_dir, engine)
    files = export_vtk(run_dir)
    return run_dir, files, frame_table(run_dir)


def test_meshio_reads_every_unstructured_grid_and_agrees(exported):
    meshio = pytest.importorskip("meshio", reason="meshio is not installed (pip install 'crushgen[interop]')")
    run_dir, files, table = exported
    spheres = pd.read_csv(run_dir / SPHERES).sort_values("id")
    bonds = pd.read_csv(run_dir / BOND_TABLE)
    vtus = sorted(run_dir.glob("vtk/grain_*.vtu"))
    assert len(vtus) == len(table) == len(files) - 1
    for path, row in zip(vtus, table.itertuples()):
        mesh = meshio.read(path)
        kinds = {block.type: len(block.data) for block in mesh.cells}
        assert kinds == {"vertex": len(spheres), "line": len(bonds)}
        # the dump's radii (6 significant digits) against spheres.csv's (9)
        np.testing.assert_allclose(mesh.point_data["radius"].ravel(), spheres["radius"], rtol=1e-5)
        state = np.concatenate([c.ravel() for c in mesh.cell_data["state"]])
        kind = np.concatenate([c.ravel() for c in mesh.cell_data["cell_kind"]])
        assert (state[kind == 1] == 0).sum() == row.broken
        assert len(np.unique(mesh.point_data["fragment"])) == row.pieces


def test_pyvista_reads_both_series_and_the_polydata_has_a_cell_per_sphere(exported):
    pv = pytest.importorskip("pyvista", reason="pyvista is not installed (pip install 'crushgen[interop]')")
    run_dir, files, table = exported
    bonds = pd.read_csv(run_dir / BOND_TABLE)
    for name in ("grain.pvd", "grain_vtu.pvd"):
        reader = pv.get_reader(run_dir / "vtk" / name)
        assert reader.number_time_points == len(table)
        np.testing.assert_allclose(reader.time_values, table["time"], rtol=1e-8)
        reader.set_active_time_point(len(table) - 1)
        last = reader.read()
        grid = last[0] if isinstance(last, pv.MultiBlock) else last
        assert grid.n_points == 200 and grid.n_cells == 200 + len(bonds)
        state, kind = grid.cell_data["state"], grid.cell_data["cell_kind"]
        assert (state[kind == 1] == 0).sum() == table["broken"].iloc[-1]
    poly = pv.read(files[0])
    assert poly.n_verts == 200 and poly.n_lines == len(bonds)


def test_ovito_reads_the_dumps_and_its_clusters_are_crushgen_s_fragments(exported):
    pytest.importorskip("ovito", reason="OVITO's Python module is not installed (pip install 'crushgen[interop]')")
    from ovito.io import import_file
    from ovito.modifiers import ClusterAnalysisModifier, LoadTrajectoryModifier

    run_dir, _, table = exported
    pipeline = import_file(str(run_dir / ATOM_DUMP))
    first = pipeline.compute(0)
    assert first.particles.count == 200 and "Radius" in first.particles  # the radius column mapped by itself
    spheres = pd.read_csv(run_dir / SPHERES).sort_values("id")
    order = np.argsort(first.particles["Particle Identifier"])
    np.testing.assert_allclose(first.particles["Radius"][order], spheres["radius"], rtol=1e-5)
    bonds = LoadTrajectoryModifier()
    bonds.source.load(str(run_dir / BOND_DUMP), columns=OVITO_BOND_COLUMNS)
    pipeline.modifiers.append(bonds)
    pipeline.modifiers.append(ClusterAnalysisModifier(neighbor_mode=ClusterAnalysisModifier.NeighborMode.Bonding))
    assert pipeline.source.num_frames == len(table)
    for row in table.itertuples():
        data = pipeline.compute(row.frame)
        assert data.attributes["Timestep"] == row.step
        assert data.attributes["ClusterAnalysis.cluster_count"] == row.pieces, row
