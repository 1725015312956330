"""Which ``bond_coeff`` slot of ``bpm/rotational`` limits which load, settled by real LAMMPS runs.

crushgen writes the 12 coefficients of a bond type in the order of the
``bond_coeff`` line of ``templates/in.crush.j2``::

    Kr Ks Kt Kb Fcr Fcs Tct Tcb gn gs gr gt

i.e. slot 7 is the twisting-torque limit and slot 8 the bending one (as the
LAMMPS source's ``coeff()`` reads them), while the LAMMPS manual lists the
bending limit first.  These tests take that line from crushgen's own template
and render it with crushgen's own Jinja environment, so they check the order
crushgen really writes; then they load two bonded spheres until the bond breaks:

* bending and twisting: sphere 1 is never integrated (held in place and
  orientation), sphere 2 is free and receives a torque that grows
  geometrically with time, about an axis perpendicular to the bond (bending)
  or along it (twist).  Neither LAMMPS's ``fix addtorque`` (which acts on a
  group through forces on its atoms) nor any other fix puts a torque on one
  sphere, so sphere 2 carries a unit point dipole (``atom_style hybrid
  bpm/sphere dipole``) in a uniform field of ``fix efield``: torque = mu x E.
  The dipole does not turn with the sphere (no ``update dipole``), so the
  torque keeps its direction.  The run halts at the step the bond breaks; the
  bond's bending (twisting) moment at that step is K x rotation angle of
  sphere 2, which is what LAMMPS compares with the limit.  The two limits
  differ by a factor of 100, in both arrangements, so a swapped order fails
  by two orders of magnitude.
* tension: sphere 2 is pulled away along the bond at constant slow speed
  (``fix move``); the largest bond force before the break is compared with
  the value in the Fcr slot (Fcs is set 10x larger, so a Fcr/Fcs swap fails).
"""

from __future__ import annotations

import math
import re
import subprocess
from pathlib import Path
from types import SimpleNamespace

import pytest

from crushgen.generator.deck import _ENV

pytestmark = pytest.mark.lammps

TEMPLATE = Path(__file__).parents[1] / "src/crushgen/templates/in.crush.j2"

# -- two 2 mm spheres, SI units ---------------------------------------------------
RADIUS = 1.0e-3  # m
DENSITY = 2650.0  # kg/m3
R0 = 2.0 * RADIUS  # bond length, spheres touching
MASS = DENSITY * 4.0 / 3.0 * math.pi * RADIUS**3  # 1.11e-5 kg
KR = 1.0e4  # N (normalize yes: F = Kr (r - r0)/r0)
KS = KR / 1.25
KT = 1.0e-2  # N m / rad
KB = 1.0e-2
HUGE_FORCE = 1.0e6  # N: force limits that never matter in the torque tests
SMALL_T, LARGE_T = 1.0e-5, 1.0e-3  # N m: the two torque limits (bend angle 1e-3 or 0.1 rad)


def crushgen_bond_coeff_line(**values: float) -> str:
    """The ``bond_coeff`` line exactly as crushgen writes it: its template line, its Jinja environment."""
    lines = [l for l in TEMPLATE.read_text().splitlines() if l.startswith("bond_coeff")]
    assert len(lines) == 1, "expected one bond_coeff line in in.crush.j2"
    names = re.findall(r"\{\{\s*b\.(\w+)\s*\}\}", lines[0])
    assert len(names) == 13 and names[0] == "type"  # type + 12 coefficients
    assert set(names[1:]) == set(values), "the template's coefficients changed names"
    return _ENV.from_string(lines[0]).render(b=SimpleNamespace(type=1, **values))


def crushgen_slots() -> list[str]:
    line = [l for l in TEMPLATE.read_text().splitlines() if l.startswith("bond_coeff")][0]
    return re.findall(r"\{\{\s*b\.(\w+)\s*\}\}", line)[1:]


def damping(zeta: float) -> dict[str, float]:
    """Bond damping as a fraction of critical, with crushgen's formulas (micro.bond_coefficients)."""
    m_eff = MASS / 2.0
    i_eff = 0.4 * m_eff * RADIUS**2
    return {
        "gn": 2.0 * zeta * math.sqrt(m_eff * KR / R0),
        "gs": 2.0 * zeta * math.sqrt(m_eff * KS / R0),
        "gr": 4.0 * zeta * math.sqrt(i_eff * KB) / R0,
        "gt": 4.0 * zeta * math.sqrt(i_eff * KT),
    }


def run_lammps(engine, workdir: Path, deck: str, data: str) -> str:
    (workdir / "in.test").write_text(deck)
    (workdir / "data.test").write_text(data)
    proc = subprocess.run(
        [str(engine.path), "-in", "in.test", "-log", "log.lammps", "-screen", "none", "-nocite"],
        cwd=workdir,
        env=engine.environment(),
        timeout=120,
        capture_output=True,
        text=True,
    )
    log = (workdir / "log.lammps").read_text() if (workdir / "log.lammps").exists() else ""
    assert proc.returncode == 0, f"LAMMPS failed:\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}\n{log[-3000:]}"
    return log


def result(log: str, tag: str) -> dict[str, float]:
    """The last ``print`` line ``TAG key value key value ...`` of the log."""
    lines = [l for l in log.splitlines() if l.startswith(tag + " ")]
    assert lines, f"no {tag} line in the log:\n{log[-3000:]}"
    words = lines[-1].split()[1:]
    return {k: float(v) for k, v in zip(words[::2], words[1::2])}


def broken_bonds(workdir: Path) -> list[list[float]]:
    """Rows ``id1 id2 time`` that bond_style ... store/local recorded."""
    path = workdir / "breaks.txt"
    if not path.exists():
        return []
    return [[float(x) for x in l.split()] for l in path.read_text().splitlines() if l.strip()]


HEADER = """\
units           si
dimension       3
boundary        f f f
atom_style      {atom_style}
newton          on off
comm_modify     vel yes cutoff 0.3
special_bonds   lj 0 1 1 coul 1 1 1
read_data       data.test
{extra}
bond_style      bpm/rotational store/local brk 1 id1 id2 time smooth no normalize yes
{bond_coeff}
pair_style      zero {cutoff}
pair_coeff      * *
group           held id 1
group           driven id 2
compute         nb all nbond/atom
compute         nbs all reduce sum c_nb
dump            brk all local 1 breaks.txt f_brk[1] f_brk[2] f_brk[3]
dump_modify     brk header no
"""


def data_file(atoms: str, style_comment: str) -> str:
    box = 0.01
    return (
        "two bonded spheres\n\n2 atoms\n1 atom types\n1 bonds\n1 bond types\n\n"
        f"{-box} {box} xlo xhi\n{-box} {box} ylo yhi\n{-box} {box} zlo zhi\n\n"
        f"Atoms # {style_comment}\n\n{atoms}\nBonds\n\n1 1 1 2\n"
    )


# -- torque tests ---------------------------------------------------------------------

TORQUE_DT = 5.0e-8  # s; fastest bond mode sqrt(m r0/Kr) = 6.7e-7 s... ; pure bending mode ~ 4e-5 s
TAU = 1.5e-3  # s: the torque grows by e every TAU (>> bending period), i.e. quasi-statically
T_START = 1.0e-7  # N m at t = 0, 100x below the smaller limit
T_END = 3.0e-2  # N m: far above the larger limit (30 x); the run must stop before
MAX_STEPS = int(math.ceil(TAU * math.log(T_END / T_START) / TORQUE_DT))


def torque_deck(coeffs: dict[str, float], load: str) -> tuple[str, str]:
    # sphere 2 carries a unit dipole along y; E along x gives torque mu x E = -E z
    # (bending: axis perpendicular to the bond, which lies along x); E along z
    # gives +E x (twist about the bond axis).
    atoms = (
        # id type x y z | bpm/sphere: mol diameter density | dipole: q mux muy muz
        f"1 1 0.0 0.0 0.0 1 {2 * RADIUS} {DENSITY} 0.0 0.0 0.0 0.0\n"
        f"2 1 {R0} 0.0 0.0 1 {2 * RADIUS} {DENSITY} 0.0 0.0 1.0 0.0\n"
    )
    field = {"bend": "v_T 0.0 0.0", "twist": "0.0 0.0 v_T"}[load]
    deck = HEADER.format(
        atom_style="hybrid bpm/sphere dipole",
        extra="mass            * 1.0  # per-type mass the hybrid style asks for; per-atom masses are used",
        bond_coeff=crushgen_bond_coeff_line(**coeffs),
        cutoff=3.0 * RADIUS,
    )
    deck += f"""
# sphere 1 is not integrated at all: fixed position and orientation
fix             integrate driven nve/bpm/sphere
variable        T equal {T_START}*exp(time/{TAU})
fix             torque driven efield {field}
compute         q driven property/atom quatw quati quatj quatk
compute         qs driven reduce sum c_q[1] c_q[2] c_q[3] c_q[4]
variable        qw equal c_qs[1]
variable        qx equal c_qs[2]
variable        qy equal c_qs[3]
variable        qz equal c_qs[4]
variable        x2 equal x[2]
variable        y2 equal y[2]
variable        stepnow equal step
variable        nbonded equal c_nbs/2
fix             stop all halt 1 v_nbonded < 1 error continue
timestep        {TORQUE_DT}
thermo          20000
thermo_style    custom step time v_T c_nbs v_qw v_qx v_qy v_qz v_x2 v_y2
thermo_modify   lost/bond ignore
run             {MAX_STEPS}
print           "BONDLAW step ${{stepnow}} T ${{T}} bonds ${{nbonded}} qw ${{qw}} qx ${{qx}} qy ${{qy}} qz ${{qz}} x2 ${{x2}} y2 ${{y2}}"
"""
    return deck, data_file(atoms, "hybrid")


def rotation(r: dict[str, float]) -> tuple[float, float, float]:
    """Rotation of sphere 2 (sphere 1 keeps the identity): angle about x, about y, about z (small-angle parts)."""
    w = abs(r["qw"])
    s = 1.0 if r["qw"] >= 0 else -1.0
    vec = [s * r["qx"], s * r["qy"], s * r["qz"]]
    norm = math.sqrt(sum(v * v for v in vec))
    angle = 2.0 * math.atan2(norm, w)
    if norm == 0.0:
        return 0.0, 0.0, 0.0
    return tuple(angle * v / norm for v in vec)  # type: ignore[return-value]


def break_under_torque(engine, tmp_path: Path, load: str, slot7: float, slot8: float):
    coeffs = dict(
        kr=KR, ks=KS, kt=KT, kb=KB, fcr=HUGE_FORCE, fcs=HUGE_FORCE, **damping(0.05)
    )
    # fill slots 7 and 8 of crushgen's line, whatever names it gives them
    slots = crushgen_slots()
    coeffs[slots[6]] = slot7
    coeffs[slots[7]] = slot8
    deck, data = torque_deck(coeffs, load)
    log = run_lammps(engine, tmp_path, deck, data)
    r = result(log, "BONDLAW")
    assert r["bonds"] == 0, f"the bond never broke (torque reached {r['T']:.3g} N m)"
    breaks = broken_bonds(tmp_path)
    assert len(breaks) == 1 and sorted(breaks[0][:2]) == [1.0, 2.0]
    ax, ay, az = rotation(r)
    if load == "bend":
        moment = KB * math.hypot(ay, az)
        off_axis = abs(ax)  # twist that crept in
    else:
        moment = KT * abs(ax)
        off_axis = math.hypot(ay, az)
    return SimpleNamespace(applied=r["T"], moment=moment, off_axis=off_axis, step=r["step"], brk=breaks[0], raw=r)


# crushgen's order: slot 7 = Tct (twist), slot 8 = Tcb (bending)
SLOTS = pytest.mark.parametrize(
    "slot7, slot8", [(SMALL_T, LARGE_T), (LARGE_T, SMALL_T)], ids=["Tct-small-Tcb-large", "Tct-large-Tcb-small"]
)


@SLOTS
@pytest.mark.parametrize("load", ["bend", "twist"])
def test_torque_limit_slots(engine, tmp_path, load, slot7, slot8):
    """Bending is limited by slot 8 (Tcb), twisting by slot 7 (Tct), whichever of the two is smaller."""
    b = break_under_torque(engine, tmp_path, load, slot7, slot8)
    expected = slot8 if load == "bend" else slot7
    print(f"{load}: slots 7/8 = {slot7:g}/{slot8:g}: K*angle at break {b.moment:.4g}, applied {b.applied:.4g} N m")
    # a clean test: hardly any rotation about the other axes
    assert b.off_axis < 1e-3 * max(abs(b.moment / KB), 1e-12) + 1e-9
    assert b.moment == pytest.approx(expected, rel=0.2), (
        f"{load} broke at K*angle = {b.moment:.3g} N m; slot 7 = {slot7:g}, slot 8 = {slot8:g}"
    )
    # under a pure moment on a free sphere the bond carries no shear: applied torque = bond moment
    assert b.applied == pytest.approx(expected, rel=0.2)


# -- tension test ---------------------------------------------------------------------

FCR = 50.0  # N: breaks at strain Fcr/Kr = 0.5 %, i.e. 10 um of stretch
FCS = 10.0 * FCR
PULL_SPEED = 1.0e-2  # m/s
TENSION_DT = 1.0e-7  # s; no sphere is integrated, so only resolution matters: 1 nm per step
TENSION_STEPS = 20000  # 20 um, twice the stretch at break


def test_tension_breaks_at_fcr(engine, tmp_path):
    coeffs = dict(kr=KR, ks=KS, kt=KT, kb=KB, tct=LARGE_T, tcb=LARGE_T, **damping(0.0))
    slots = crushgen_slots()
    coeffs[slots[4]] = FCR
    coeffs[slots[5]] = FCS
    atoms = (
        # id mol type diameter density x y z
        f"1 1 1 {2 * RADIUS} {DENSITY} 0.0 0.0 0.0\n"
        f"2 1 1 {2 * RADIUS} {DENSITY} {R0} 0.0 0.0\n"
    )
    deck = HEADER.format(
        atom_style="bpm/sphere", extra="", bond_coeff=crushgen_bond_coeff_line(**coeffs), cutoff=3.0 * RADIUS
    )
    deck += f"""
# sphere 1 is not integrated (held); sphere 2 moves away along the bond at constant speed
fix             pull driven move linear {PULL_SPEED} 0.0 0.0
compute         bforce all bond/local dist force
compute         fmax all reduce max c_bforce[2] inputs local
compute         fmin all reduce min c_bforce[2] inputs local
variable        Fhi equal c_fmax
variable        Flo equal c_fmin
variable        r equal x[2]-x[1]
variable        nbonded equal c_nbs/2
variable        stepnow equal step
fix             table all print 10 "${{stepnow}} ${{r}} ${{nbonded}} ${{Fhi}} ${{Flo}}" file pull.txt screen no
timestep        {TENSION_DT}
thermo          1000
thermo_style    custom step time v_r c_nbs
thermo_modify   lost/bond ignore
run             {TENSION_STEPS}
print           "BONDLAW step ${{stepnow}} r ${{r}} bonds ${{nbonded}}"
"""
    log = run_lammps(engine, tmp_path, deck, data_file(atoms, "bpm/sphere"))
    r = result(log, "BONDLAW")
    assert r["bonds"] == 0, "the bond never broke"
    breaks = broken_bonds(tmp_path)
    assert len(breaks) == 1 and sorted(breaks[0][:2]) == [1.0, 2.0]

    rows = [[float(x) for x in l.split()] for l in (tmp_path / "pull.txt").read_text().splitlines()[1:]]
    bonded = [row for row in rows if row[2] == 1]
    f_max = max(max(row[3], -row[4]) for row in bonded)
    r_last = max(row[1] for row in bonded)
    print(f"tension: largest bond force {f_max:.4g} N (Fcr = {FCR:g}, Fcs = {FCS:g}); stretch {r_last - R0:.3g} m")
    # compute bond/local reports F*r for this bond style (its single() returns F, not F/r,
    # and the compute multiplies by r), so the stretch is the reliable measure of the force
    assert f_max / r_last == pytest.approx(FCR, rel=0.1) or f_max == pytest.approx(FCR, rel=0.1)
    # the force is Kr (r - r0)/r0 (normalize yes) and the bond broke at r0 (1 + Fcr/Kr)
    assert KR * (r_last - R0) / R0 == pytest.approx(FCR, rel=0.1)
