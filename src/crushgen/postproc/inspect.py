"""Look inside a crush frame by frame: the LAMMPS dumps as an MDAnalysis Universe and as tables.

A run rendered with ``loading.dump_interval > 0`` writes ``dump.atoms``
(``dump custom``: ``id mol type radius x y z vx vy vz fx fy fz``) and
``dump.bonds`` (``dump local``: the intact bonds, columns named ``batom1 batom2 btype``; runs rendered
before they were named have ``c_bond_list[1..3]``)
every few thousand steps. This module reads them:

* the dumps are read by :mod:`crushgen.postproc.dumps` (``scan_dump`` / ``read_frame``), the one
  reader a foreign dump goes through too;
* :func:`open_universe`: an MDAnalysis Universe of the atom dump, with radii,
  velocities when dumped and, for a crushgen run, the bond topology of
  ``bonds.csv`` (or the data file) and the sphere masses;
* :func:`frame_table`, :func:`fragments_of_frame`, :func:`inspect_summary`:
  per frame, the platen state, the bonds broken so far and the fragments.

Units. crushgen runs use LAMMPS ``units si``; MDAnalysis assumes Å and ps
but converts nothing for this format, so the Universe holds the **raw SI
values**: positions and radii in m, velocities in m/s, forces in N, masses in
kg and ``ts.time`` in s (``dt`` is taken from the manifest; a foreign dump
has ``dt = 1``, so its time is the step). MDAnalysis moves dump positions so
that the box starts at the origin; :func:`open_universe` moves them back, so
z = 0 is the bottom platen as in LAMMPS. Precision: ``dump custom`` writes
6 significant digits (about 1e-9 m at grain size), and MDAnalysis holds
positions as float32 (1e-7 relative); :func:`read_frame` keeps float64.
For a crushgen run the radii come from ``spheres.csv`` (9 digits).

Which bonds are broken at a frame comes from ``breaks.txt`` (bonds broken at
or before the frame's step), the record every other crushgen table uses;
``dump.bonds``, when present, gives an independent count (``broken_dump``).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from ..store import ATOM_DUMP, BOND_DUMP, BOND_TABLE, DATA, LOAD_CELL, MANIFEST, SPHERES, PARSE_KEYS, read_manifest
from .crush import bond_breaks, force_displacement, weak_bonds
from .dumps import check_frame, coordinate_convention, find_dump, read_frame, scan_dump
from .foreign import dump_frame_table
from .fragments import fragment_labels, fragment_stats_row, fragment_summary, fragment_table, fragments_at

def is_run_dir(path: Path) -> bool:
    return path.is_dir() and (path / MANIFEST).exists()


def _dump_path(target: str | Path) -> Path:
    target = Path(target)
    path = target / ATOM_DUMP if target.is_dir() else target
    if not path.exists():
        hint = " (render the run with loading.dump_interval > 0)" if target.is_dir() else ""
        raise FileNotFoundError(f"{path}: no atom dump{hint}")
    return path


def bond_topology(run_dir: str | Path) -> pd.DataFrame:
    """The bonds of the initial grain: ``bond, id1, id2, type`` (and strengths when ``bonds.csv`` has them).

    Read from ``bonds.csv``, or from the ``Bonds`` section of ``grain.data``
    when the table is missing (a run directory trimmed to its LAMMPS files).
    """
    run_dir = Path(run_dir)
    if (run_dir / BOND_TABLE).exists():
        return pd.read_csv(run_dir / BOND_TABLE)
    lines = (run_dir / DATA).read_text().splitlines()
    start = next((i for i, s in enumerate(lines) if s.split("#")[0].strip() == "Bonds"), None)
    rows = []
    if start is not None:
        for line in lines[start + 1 :]:
            words = line.split("#")[0].split()
            if not words and rows:
                break
            if words:
                rows.append([int(w) for w in words[:4]])
    return pd.DataFrame(rows, columns=["bond", "type", "id1", "id2"]).astype(np.int64)


def _matching_shift(lab: np.ndarray, mda: np.ndarray, origin: np.ndarray, convention: str) -> int:
    """How many box origins MDAnalysis subtracted: 1 for x y z; 2 for scaled columns in MDAnalysis 2.x
    (it subtracts the origin after already placing scaled positions relative to it). Checked on the
    first frame, so a future MDAnalysis that changes this is caught, not silently misplaced."""
    preferred = (2, 1, 0) if convention.startswith("scaled") else (1, 2, 0)
    tol = 1e-5 * max(1.0, float(np.abs(lab).max()))
    for k in preferred:
        if np.allclose(mda + k * origin, lab, rtol=0.0, atol=tol):
            return k
    raise RuntimeError("MDAnalysis placed the dump positions where crushgen did not expect; cannot fix the origin")


class _RestoreOrigin:
    """MDAnalysis transformation: add back the box origin MDAnalysis subtracted from each frame."""

    parallelizable = True

    def __init__(self, shifts: np.ndarray):
        self.shifts = shifts

    def __call__(self, ts):
        ts.positions = ts.positions + self.shifts[ts.frame]
        return ts


def open_universe(run_dir_or_dump: str | Path):
    """An MDAnalysis Universe of a LAMMPS atom dump (format ``LAMMPSDUMP``), in SI units as dumped.

    Parameters
    ----------
    run_dir_or_dump : str or Path
        A crushgen run directory (its ``dump.atoms`` is read) or any LAMMPS
        ``dump custom`` text file with ``id``, a coordinate triple (``x y z``,
        ``xu yu zu``, ``xs ys zs`` or ``xsu ysu zsu``) and ``radius`` (or
        ``diameter``).

    Returns
    -------
    MDAnalysis.Universe
        One atom per sphere in id order; ``atoms.radii`` (m; the first frame's,
        or ``spheres.csv``'s for a crushgen run),
        velocities and forces when dumped, positions in the simulation frame.
        For a crushgen run (the dump's directory has a manifest) also:
        ``bonds`` (every bond of the initial grain, types = bond type),
        ``atoms.masses`` (kg, with the deck's scaled density) and
        ``trajectory.dt`` (s).

    Raises
    ------
    ValueError
        A required column is missing (the message lists the columns present),
        or the atom count changes between frames (MDAnalysis needs it fixed;
        :func:`read_frame` reads such dumps frame by frame).
    """
    dump = _dump_path(run_dir_or_dump)
    frames = scan_dump(dump)
    if not frames:
        raise ValueError(f"{dump}: no complete frame")
    convention = coordinate_convention(frames[0].columns, str(dump))
    counts = {f.rows for f in frames}
    if len(counts) > 1 or any(f.header_lines != 9 or f.columns != frames[0].columns for f in frames):
        raise ValueError(
            f"{dump}: atom count ({sorted(counts)}), columns or header layout change between frames; "
            "MDAnalysis needs them fixed (crushgen.postproc.inspect.read_frame reads such dumps)"
        )
    run_dir = dump.parent if is_run_dir(dump.parent) else None
    manifest = read_manifest(run_dir, *PARSE_KEYS) if run_dir else None
    dt = float(manifest["deck"]["dt"]) if manifest else 1.0

    import MDAnalysis as mda

    with warnings.catch_warnings():
        # masses are set below for crushgen runs; types default to 1 as in LAMMPS
        warnings.filterwarnings("ignore", message="Guessed all Masses", category=UserWarning)
        warnings.filterwarnings("ignore", message=".*atom types to 1", category=UserWarning)
        u = mda.Universe(
            str(dump), format="LAMMPSDUMP", topology_format="LAMMPSDUMP", dt=dt,
            lammps_coordinate_convention=convention,
        )
    first = read_frame(dump, frames[0])
    lab = first[["x", "y", "z"]].to_numpy()
    origins = np.array([f.origin() for f in frames])
    k = _matching_shift(lab, u.trajectory[0].positions.astype(float), origins[0], convention)
    u.trajectory.add_transformations(_RestoreOrigin((k * origins).astype(np.float32)))
    u.trajectory[0]
    if manifest is None:
        u.add_TopologyAttr("radii", first["radius"].to_numpy(dtype=float))
        return u
    ids = u.atoms.ids
    spheres = pd.read_csv(run_dir / SPHERES).set_index("id")
    if not np.isin(ids, spheres.index).all() or len(ids) != len(spheres):
        raise ValueError(f"{dump}: the atom ids differ from those of {SPHERES}")
    radii = spheres["radius"].reindex(ids).to_numpy()  # 9 digits; the dump has LAMMPS's default 6
    u.add_TopologyAttr("radii", radii)
    # spheres smaller than the deck's floor radius carry its sphere's mass (loading.mass_floor)
    mass_radii = np.maximum(radii, float(manifest["deck"].get("floor_radius", 0.0)))
    u.atoms.masses = float(manifest["deck"]["density_scaled"]) * 4.0 / 3.0 * math.pi * mass_radii**3
    bonds = bond_topology(run_dir)
    ends = np.column_stack([np.searchsorted(ids, bonds["id1"]), np.searchsorted(ids, bonds["id2"])])
    u.add_bonds([tuple(map(int, e)) for e in ends], types=[str(t) for t in bonds["type"]])
    return u


# ---------------------------------------------------------------- per-frame tables


#: Platen-table columns interpolated at each frame's step.
PLATEN_STATE = ("travel", "gap", "F_top", "F_bottom")


def _bond_dump_counts(run_dir: Path) -> dict[int, int]:
    path = run_dir / BOND_DUMP
    if not path.exists():
        return {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a cut-short frame only loses the cross-check
        return {f.step: f.rows for f in scan_dump(path)}


def _broken_mask(bonds: pd.DataFrame, breaks: pd.DataFrame, step: int) -> np.ndarray:
    return bonds["bond"].isin(breaks.loc[breaks["step"] <= step, "bond"]).to_numpy()


def frame_table(run_dir: str | Path) -> pd.DataFrame:
    """One row per atom-dump frame of a crushgen run: platen state, damage and fragments.

    Parameters
    ----------
    run_dir : str or Path
        A crushgen run directory rendered with ``loading.dump_interval > 0``.

    Returns
    -------
    pandas.DataFrame
        ``frame, step, time`` (s), ``travel, gap`` (m), ``F_top, F_bottom``
        (N; linear interpolation of the platen table between its rows),
        ``broken, broken_weak, broken_strong`` (bonds broken at or before the
        step), ``broken_dump`` (from ``dump.bonds``; NaN without it),
        ``fragments`` (pieces counted by
        :func:`~crushgen.postproc.fragments.fragment_summary`), ``pieces``,
        ``largest``, ``second`` (mass fractions), ``fragment_sizes`` (list:
        mass fractions of the counted fragments, heaviest first) and the piece
        counts by mass fraction ``pieces_ge_10pct``, ``pieces_1_10pct``,
        ``pieces_lt_1pct``.
    """
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir, *PARSE_KEYS)
    frames = scan_dump(_dump_path(run_dir))
    spheres = pd.read_csv(run_dir / SPHERES).sort_values("id")
    bonds = pd.read_csv(run_dir / BOND_TABLE)
    breaks = bond_breaks(run_dir, manifest)
    platen = force_displacement(run_dir)
    dumped = _bond_dump_counts(run_dir)
    weak_bond = weak_bonds(bonds, manifest)
    radii = spheres["radius"].to_numpy()
    rows = []
    for i, frame in enumerate(frames):
        broken = _broken_mask(bonds, breaks, frame.step)
        labels = fragment_labels(len(spheres), bonds["id1"], bonds["id2"], ~broken)
        rows.append({
            "frame": i,
            "step": frame.step,
            "time": frame.step * manifest["deck"]["dt"],
            **{c: float(np.interp(frame.step, platen["step"], platen[c])) for c in PLATEN_STATE},
            "broken": int(broken.sum()),
            "broken_weak": int((broken & weak_bond).sum()),
            "broken_strong": int((broken & ~weak_bond).sum()),
            "broken_dump": len(bonds) - dumped[frame.step] if frame.step in dumped else math.nan,
            **fragment_stats_row(fragment_table(radii, labels)),
        })
    return pd.DataFrame(rows)


def fragments_of_frame(run_dir: str | Path, frame: int) -> pd.DataFrame:
    """Fragment table (as :func:`~crushgen.postproc.fragments.fragments_at`) at a dump frame's step.

    ``frame`` counts from 0; negative values count from the last frame. The
    step is kept in ``table.attrs["step"]``.
    """
    dump = _dump_path(run_dir)
    frames = scan_dump(dump)
    step = frames[check_frame(frame, len(frames), dump)].step
    table = fragments_at(run_dir, step)
    table.attrs["step"] = step
    return table


def _plain(value):
    """JSON-ready value: numpy scalars to Python, NaN and inf to None."""
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _plain_dict(d: dict) -> dict:
    return {k: _plain(v) for k, v in d.items()}


def _records(df: pd.DataFrame) -> list[dict]:
    return [{k: _plain(v) for k, v in row.items()} for row in df.to_dict("records")]


def _dump_info(dump: Path | None) -> dict:
    frames = scan_dump(dump) if dump is not None else []
    return {
        "atom_dump": str(dump) if dump is not None else None,
        "n_frames": len(frames),
        "steps": [f.step for f in frames],
        "columns": list(frames[0].columns) if frames else [],
        "atoms": sorted({f.rows for f in frames}),
    }


def inspect_summary(run_dir: str | Path, frame: int | None = None, bond_dump: str | Path | None = None,
                    contact_tolerance: float = 0.05) -> dict:
    """What the dumps of a run (or any LAMMPS atom dump) hold, as a JSON-ready dict.

    Parameters
    ----------
    run_dir : str or Path
        A crushgen run directory, any LAMMPS atom dump file (plain or gzip), or a folder holding one.
    frame : int, optional
        A dump frame (negative counts from the end): adds its row of
        :func:`frame_table` (for a foreign dump, of
        :func:`~crushgen.postproc.foreign.dump_frame_table`) and, for a run, its fragment table under
        ``"frame"``. None gives the whole frame table under ``"frames"``.
    bond_dump, contact_tolerance
        For a foreign dump: its bonds' ``dump local``, or the contact rule of the piece count
        (see :mod:`crushgen.postproc.foreign`).

    Returns
    -------
    dict
        ``source``, ``atom_dump`` (None without dumps), ``n_frames``,
        ``steps``, ``columns``, ``atoms`` (the atom counts seen); for a run
        directory also ``units``, ``spheres``, ``bonds``, ``peak`` (force N,
        step, travel m), ``end_fragments`` (fragment summary at the end of
        the run) and the frame information.
    """
    target = Path(run_dir)
    if not is_run_dir(target):
        dump = find_dump(target) if target.is_dir() else _dump_path(target)
        info = {"source": str(target), **_dump_info(dump)}
        if info["columns"]:
            info["coordinates"] = coordinate_convention(info["columns"], str(dump))  # id, positions, radius
        table = dump_frame_table(dump, bond_dump, contact_tolerance)
        if frame is None:
            info["frames"] = _records(table)
        else:
            info["frame"] = _records(table.iloc[[check_frame(frame, len(table), dump)]])[0]
        return info
    manifest = read_manifest(target, "grain", *PARSE_KEYS)
    platen = force_displacement(target)
    peak = platen.iloc[int(platen[LOAD_CELL].to_numpy().argmax())]
    dump = target / ATOM_DUMP
    info = {
        "source": str(target),
        "units": "SI (m, s, N, kg)",
        "spheres": int(manifest["grain"]["spheres"]),
        "bonds": int(manifest["grain"]["bonds"]),
        "peak": {"force": float(peak[LOAD_CELL]), "step": int(peak["step"]), "travel": float(peak["travel"])},
        "end_fragments": _plain_dict(fragment_summary(fragments_at(target))),
        **_dump_info(dump if dump.exists() else None),
    }
    if not dump.exists():
        if frame is not None:
            raise FileNotFoundError(f"{dump}: no atom dump, so no frame {frame} (loading.dump_interval = 0)")
        return info
    table = frame_table(target)
    if frame is None:
        info["frames"] = _records(table)
    else:
        row = _records(table.iloc[[check_frame(frame, len(table), dump)]])[0]
        row["fragment_table"] = _records(fragments_of_frame(target, frame))
        info["frame"] = row
    return info
