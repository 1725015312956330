"""Look inside a crush frame by frame: the LAMMPS dumps as an MDAnalysis Universe and as tables.

A run rendered with ``loading.dump_interval > 0`` writes ``dump.atoms``
(``dump custom``: ``id mol type radius x y z vx vy vz fx fy fz``) and
``dump.bonds`` (``dump local``: the intact bonds, columns named ``batom1 batom2 btype``; runs rendered
before they were named have ``c_bond_list[1..3]``)
every few thousand steps. This module reads them:

* :func:`scan_dump` / :func:`read_frame`: a small reader of any LAMMPS text
  dump (``dump custom`` or ``dump local``), float64, sorted by atom id, in
  the simulation frame; it tolerates a changing atom count (lost atoms) and
  drops a frame cut short by a stopped run;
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

import gzip
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import DataError, FrameOutOfRange
from ..store import ATOM_DUMP, BOND_DUMP, BOND_TABLE, DATA, LOAD_CELL, MANIFEST, SPHERES, PARSE_KEYS, read_manifest
from .crush import bond_breaks, force_displacement
from .fragments import MIN_MASS, MIN_SPHERES, fragment_labels, fragment_summary, fragment_table, fragments_at

#: Coordinate column triples a dump may carry, in the order they are preferred.
COORDINATES = {
    "unscaled": ("x", "y", "z"),
    "unwrapped": ("xu", "yu", "zu"),
    "scaled": ("xs", "ys", "zs"),
    "scaled_unwrapped": ("xsu", "ysu", "zsu"),
}
#: Piece counts of :func:`frame_table` by mass fraction: [0, 1 %), [1 %, 10 %), [10 %, 100 %].
SIZE_BINS = {"pieces_lt_1pct": 0.0, "pieces_1_10pct": 0.01, "pieces_ge_10pct": 0.1}


@dataclass(frozen=True)
class DumpFrame:
    """Header of one frame of a LAMMPS text dump.

    Attributes
    ----------
    step : int
        Timestep.
    rows : int
        Number of atoms (``dump custom``) or entries (``dump local``).
    bounds : numpy.ndarray
        Box lines as written, shape (3, 2), or (3, 3) with the tilt factors.
    columns : tuple of str
        Column names of the ``ITEM: ATOMS`` / ``ITEM: ENTRIES`` line.
    offset : int
        Byte offset of the first data row.
    header_lines : int
        Lines before the first data row (9 for a plain dump).
    """

    step: int
    rows: int
    bounds: np.ndarray
    columns: tuple[str, ...]
    offset: int
    header_lines: int

    def origin(self) -> np.ndarray:
        """Lower corner of the box (for a triclinic box, of the parallelepiped, not its bounding box)."""
        lo = self.bounds[:, 0].astype(float).copy()
        if self.bounds.shape[1] == 3:
            xy, xz, yz = self.bounds[:, 2]
            lo[0] -= min(0.0, xy, xz, xy + xz)
            lo[1] -= min(0.0, yz)
        return lo

    def cell(self) -> np.ndarray:
        """Box edge vectors as rows (a, b, c), for turning scaled coordinates into positions."""
        hi = self.bounds[:, 1].astype(float).copy()
        xy = xz = yz = 0.0
        if self.bounds.shape[1] == 3:
            xy, xz, yz = self.bounds[:, 2]
            hi[0] -= max(0.0, xy, xz, xy + xz)
            hi[1] -= max(0.0, yz)
        lx, ly, lz = hi - self.origin()
        return np.array([[lx, 0.0, 0.0], [xy, ly, 0.0], [xz, yz, lz]])


GZIP_MAGIC = b"\x1f\x8b"


def open_dump(path: str | Path):
    """A dump opened for binary reading: plain text, or gzip (``dump ... *.gz``), told apart by content."""
    path = Path(path)
    with open(path, "rb") as f:
        gz = f.read(2) == GZIP_MAGIC
    return gzip.open(path, "rb") if gz else open(path, "rb")


def scan_dump(path: str | Path) -> list[DumpFrame]:
    """Frame headers of a LAMMPS text dump (plain or gzip), without reading the data rows into memory.

    A last frame cut short (a run stopped while writing) is dropped with a warning.
    """
    path = Path(path)
    frames: list[DumpFrame] = []
    with open_dump(path) as f:
        while True:
            header = _read_header(f, path)
            if header is None:
                return frames
            step, rows, bounds, columns, n_lines = header
            offset = f.tell()
            if not all(f.readline().endswith(b"\n") for _ in range(rows)):
                warnings.warn(f"{path}: frame at step {step} is cut short; dropped", stacklevel=2)
                return frames
            frames.append(DumpFrame(step, rows, bounds, columns, offset, n_lines))


def _read_header(f, path: Path):
    """(step, rows, bounds, columns, lines) of the next frame; None at the end of the file."""
    step = rows = columns = None
    bounds, n_lines = np.zeros((3, 2)), 0
    while columns is None:
        line = f.readline()
        if not line:
            if n_lines:
                warnings.warn(f"{path}: last frame has an incomplete header; dropped", stacklevel=3)
            return None
        if not line.strip():
            continue
        item = line.decode(errors="replace").strip()
        n_lines += 1
        if not item.startswith("ITEM:"):
            raise ValueError(f"{path}: not a LAMMPS text dump (unexpected line {item[:60]!r})")
        # TIMESTEP, NUMBER OF ATOMS/ENTRIES, BOX BOUNDS, then the column line; TIME and UNITS are optional
        if item.startswith(("ITEM: ATOMS", "ITEM: ENTRIES")):
            columns = tuple(item.split()[2:])
            continue
        values = [f.readline().split() for _ in range(3 if item.startswith("ITEM: BOX BOUNDS") else 1)]
        n_lines += len(values)
        if any(not v for v in values):
            warnings.warn(f"{path}: last frame has an incomplete header; dropped", stacklevel=3)
            return None
        if item.startswith("ITEM: TIMESTEP"):
            step = int(values[0][0])
        elif item.startswith("ITEM: NUMBER OF"):
            rows = int(values[0][0])
        elif item.startswith("ITEM: BOX BOUNDS"):
            bounds = np.array(values, dtype=float)
    if step is None or rows is None:
        raise ValueError(f"{path}: a frame without TIMESTEP or NUMBER OF items; not a LAMMPS text dump")
    return step, rows, bounds, columns, n_lines


def coordinate_convention(columns, source: str = "dump") -> str:
    """Name of the coordinate triple in ``columns``, or ValueError naming what is missing and present."""
    columns = tuple(columns)
    found = next((name for name, cols in COORDINATES.items() if set(cols) <= set(columns)), None)
    missing = [] if "id" in columns else ["id"]
    if found is None:
        missing.append("x y z (or xu yu zu, xs ys zs, xsu ysu zsu)")
    if "radius" not in columns and "diameter" not in columns:
        missing.append("radius (or diameter)")
    if missing:
        raise DataError(
            f"{source}: missing required column(s): {'; '.join(missing)}. Columns present: {' '.join(columns)}"
        )
    return found


def read_rows(path: Path, frame: DumpFrame) -> pd.DataFrame:
    """The data rows of one frame, with the frame's column names."""
    with open_dump(path) as f:
        f.seek(frame.offset)
        return pd.read_csv(f, sep=r"\s+", header=None, names=list(frame.columns), nrows=frame.rows, index_col=False)


def read_frame(path: str | Path, frame: DumpFrame) -> pd.DataFrame:
    """The atoms of one dump frame, sorted by id, with ``x y z`` in the simulation frame and ``radius``.

    Scaled coordinates are turned into positions with the frame's box;
    ``radius`` is taken from a ``diameter`` column when there is no radius.
    The other columns are kept as they are.
    """
    path = Path(path)
    convention = coordinate_convention(frame.columns, str(path))
    atoms = read_rows(path, frame).sort_values("id", kind="stable").reset_index(drop=True)
    cols = list(COORDINATES[convention])
    xyz = atoms[cols].to_numpy(dtype=float)
    if convention.startswith("scaled"):
        xyz = frame.origin() + xyz @ frame.cell()
    atoms[["x", "y", "z"]] = xyz
    if "radius" not in atoms:
        atoms["radius"] = atoms["diameter"] / 2.0
    return atoms


# ---------------------------------------------------------------- run directories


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


def fragment_stats_row(table: pd.DataFrame) -> dict:
    summary = fragment_summary(table)
    masses = table["mass_fraction"].to_numpy()
    counted = masses[(table["spheres"].to_numpy() >= MIN_SPHERES) & (masses >= MIN_MASS)]
    counts = np.histogram(masses, [*SIZE_BINS.values(), math.inf])[0]
    return {
        **{k: summary[k] for k in ("fragments", "pieces", "largest", "second")},
        "fragment_sizes": np.round(counted, 6).tolist(),
        **{name: int(n) for name, n in zip(SIZE_BINS, counts)},
    }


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
    threshold = manifest["weak_strong_threshold"]
    weak_bond = (bonds["tensile_strength"] < threshold).to_numpy()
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


def check_frame(frame: int, n_frames: int, dump: Path) -> int:
    """``frame`` (negative counts from the end) if the dump has it, else a DataError giving the valid range."""
    if not -n_frames <= frame < n_frames:
        valid = f"0 to {n_frames - 1}, or -{n_frames} to -1 from the end" if n_frames else "none"
        raise FrameOutOfRange(f"frame {frame}: out of range; {dump} has {n_frames} frame(s) (valid: {valid})", dump)
    return frame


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
        from .foreign import dump_frame_table, find_dump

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
