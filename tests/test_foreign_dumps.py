"""Dumps crushgen did not write: a BPM deck in the style of LAMMPS's examples/bpm, run by the real engine,
then read by `crushgen inspect` (plain, gzip, any name, a folder) and checked against LAMMPS's own
fragment count (compute fragment/atom) and against MDAnalysis."""

from __future__ import annotations

import gzip
import json
import re
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from crushgen.cli import app
from crushgen.postproc.foreign import dump_frame_table
from crushgen.postproc.dumps import read_frame, scan_dump

pytestmark = pytest.mark.lammps

#: a bonded block of spheres (simple cubic, bonded to its 6 neighbours) hit by a fast sphere, units si;
#: bonds break by bpm/rotational's force limits and LAMMPS counts the pieces itself (compute
#: fragment/atom, from the special lists, hence a neighbour-list rebuild every step); the bonds are
#: made with 1-2 weights of 0, as create_bonds wants, then BPM's weights are set before the bond style
DECK = """

units           si
dimension       3
boundary        f f f
atom_style      bpm/sphere
special_bonds   lj 0 1 1 coul 0 1 1
newton          on off
comm_modify     vel yes cutoff 3.0e-3
region          box block -6e-3 6e-3 -6e-3 6e-3 -6e-3 12e-3
create_box      1 box bond/types 1 extra/bond/per/atom 10 extra/special/per/atom 50
lattice         sc 1.0e-3
region          block block -2.4e-3 2.4e-3 -2.4e-3 2.4e-3 -2.4e-3 2.4e-3 units box
create_atoms    1 region block
create_atoms    1 single 0.0 0.0 8.0e-3 units box
group           projectile id {last}
group           block subtract all projectile
set             type 1 diameter 1.0e-3
set             type 1 density 2650
velocity        projectile set 0.0 0.0 -40.0 units box
neighbor        0.5e-3 bin
neigh_modify    every 1 delay 0 check no
pair_style      granular
pair_coeff      * * hooke 1.0e4 0.5 tangential linear_history 0.5e4 1.0 0.3 damping coeff_restitution
create_bonds    many block block 1 0.9e-3 1.1e-3
special_bonds   lj 0 1 1 coul 1 1 1
bond_style      bpm/rotational store/local brkbond 100 time id1 id2
bond_coeff      1 1.0e4 0.5e4 1.0e-11 1.0e-11 0.05 0.02 1.0e-4 1.0e-4 0.05 0.05 1.0e-13 1.0e-13
fix             1 all nve/bpm/sphere
compute         frag all fragment/atom single yes
compute         pairs all property/local batom1 batom2
timestep        1.0e-7
dump            atoms all custom 1600 atomDump id type x y z radius vx vy vz c_frag
dump            bonds all local 1600 bondDump c_pairs[1] c_pairs[2]
dump_modify     atoms time yes units yes
thermo_modify   lost ignore lost/bond ignore
run             8000
"""


@pytest.fixture(scope="module")
def foreign_run(tmp_path_factory, engine):
    root = tmp_path_factory.mktemp("foreign")
    atoms = 5**3  # the block's lattice sites (-2, ..., 2 in each direction), then the projectile
    (root / "in.impact").write_text(DECK.format(last=atoms + 1))
    done = subprocess.run([str(engine.path), "-in", "in.impact", "-log", "log.lammps", "-screen", "none"],
                          cwd=root, env=engine.environment(), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, (root / "log.lammps").read_text()[-3000:]
    return root


def test_pieces_from_a_foreign_bond_dump_agree_with_lammps_own_fragment_count(foreign_run):
    table = dump_frame_table(foreign_run / "atomDump", foreign_run / "bondDump")
    frames = scan_dump(foreign_run / "atomDump")
    assert (foreign_run / "atomDump").read_text().startswith("ITEM: UNITS")  # TIME and UNITS headers are read
    assert len(table) == len(frames) == 6 and (table["pieces_by"] == "bonds").all()
    for frame, row in zip(frames, table.itertuples()):
        atoms = read_frame(foreign_run / "atomDump", frame)
        assert row.pieces == atoms["c_frag"].nunique(), row  # LAMMPS's compute fragment/atom
    # before the impact: the block and the projectile; after it the block has broken into pieces
    assert table["pieces"].iloc[0] == 2 and table["pieces"].iloc[-1] > 2
    assert table["speed_max"].iloc[0] == pytest.approx(40.0, rel=1e-3)
    # without the bonds the contact rule still sees the intact block as one piece
    contacts = dump_frame_table(foreign_run / "atomDump")
    assert contacts["pieces"].iloc[0] == 2 and contacts["pieces_by"].iloc[0] == "contacts within 0.05"


def test_the_command_line_reads_a_foreign_dump_plain_gzip_or_in_a_folder(foreign_run, tmp_path):
    plain = foreign_run / "atomDump"
    packed = tmp_path / "dump.atoms.gz"
    packed.write_bytes(gzip.compress(plain.read_bytes()))
    folder = tmp_path / "folder"
    folder.mkdir()
    shutil.copy(plain, folder / "atomDump")
    runner = CliRunner()
    tables = []
    for target in (plain, packed, folder):
        result = runner.invoke(app, ["inspect", str(target), "--json"])
        assert result.exit_code == 0, result.output
        tables.append(pd.DataFrame(json.loads(result.output)["frames"]))
    for other in tables[1:]:
        pd.testing.assert_frame_equal(other, tables[0])
    # as text: one line per frame whatever the width, units in the headers
    result = runner.invoke(app, ["inspect", str(plain), "--bonds", str(foreign_run / "bondDump")],
                           terminal_width=60)
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert len(lines) == 2 + 6 and "height [dump length unit]" in lines[1] and lines[-1].split()[-1] == "bonds"
    # a frame the dump lacks, and a dump without radii, are refused naming what is wrong
    result = runner.invoke(app, ["inspect", str(plain), "--frame", "99"])
    assert result.exit_code == 2 and "valid: 0 to 5" in result.output
    bare = tmp_path / "bare.dump"
    bare.write_text(plain.read_text().replace(" radius ", " r "))
    result = runner.invoke(app, ["inspect", str(bare)])
    assert result.exit_code == 2 and "missing required column(s): radius (or diameter)" in result.output


def test_a_foreign_dump_agrees_with_mdanalysis(foreign_run, tmp_path):
    import MDAnalysis as mda

    # MDAnalysis reads no dump whose atom count changes, nor TIME/UNITS headers (crushgen reads both):
    # the frames before spheres left the box, without those headers
    text = re.sub(r"ITEM: (UNITS|TIME)\n[^\n]*\n", "", (foreign_run / "atomDump").read_text())
    chunks = ["ITEM: TIMESTEP" + c for c in text.split("ITEM: TIMESTEP")[1:]]
    whole = [c for c in chunks if c.split("\n")[3].strip() == "126"]
    assert 3 <= len(whole) < len(chunks)  # this deck does lose spheres, which crushgen's reader follows
    dump = tmp_path / "whole.dump"
    dump.write_text("".join(whole))
    u = mda.Universe(str(dump), format="LAMMPSDUMP", atom_style="id type x y z")
    frames = scan_dump(dump)
    assert len(u.trajectory) == len(frames) == len(whole)
    for ts, frame in zip(u.trajectory, frames):
        ours = read_frame(dump, frame)
        order = np.argsort(u.atoms.ids)
        # MDAnalysis moves the box's lower corner to the origin; ours keeps the simulation frame
        theirs = u.atoms.positions[order].astype(float) + frame.origin()
        np.testing.assert_allclose(theirs, ours[["x", "y", "z"]].to_numpy(), atol=1e-9)
