"""Reading LAMMPS text dumps: the one reader both a crushgen run's dumps and a foreign dump go through.

* :func:`scan_dump` / :func:`read_frame`: frame headers and rows of any LAMMPS text dump
  (``dump custom`` or ``dump local``, plain or gzip), float64, sorted by atom id, in the simulation
  frame; a changing atom count (lost atoms) is tolerated and a frame cut short by a stopped run is
  dropped;
* :func:`coordinate_convention`: which coordinate columns a dump carries (plain, unwrapped, scaled);
* :func:`check_frame`: a frame index checked against a dump's frames;
* :func:`find_dump`: the atom dump in a folder that is not a crushgen run directory.
"""

from __future__ import annotations

import gzip
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import DataError, FrameOutOfRange

#: Coordinate column triples a dump may carry, in the order they are preferred.
COORDINATES = {
    "unscaled": ("x", "y", "z"),
    "unwrapped": ("xu", "yu", "zu"),
    "scaled": ("xs", "ys", "zs"),
    "scaled_unwrapped": ("xsu", "ysu", "zsu"),
}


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


def check_frame(frame: int, n_frames: int, dump: Path) -> int:
    """``frame`` (negative counts from the end) if the dump has it, else a DataError giving the valid range."""
    if not -n_frames <= frame < n_frames:
        valid = f"0 to {n_frames - 1}, or -{n_frames} to -1 from the end" if n_frames else "none"
        raise FrameOutOfRange(f"frame {frame}: out of range; {dump} has {n_frames} frame(s) (valid: {valid})", dump)
    return frame


def find_dump(directory: str | Path) -> Path:
    """The atom dump in a folder that is not a crushgen run directory: ``dump.atoms`` (or ``.gz``), else
    the one file that reads as a LAMMPS text dump; a DataError lists the candidates otherwise."""
    directory = Path(directory)
    for name in ("dump.atoms", "dump.atoms.gz"):
        if (directory / name).is_file():
            return directory / name
    dumps = [p for p in sorted(directory.iterdir()) if p.is_file() and _looks_like_dump(p)]
    if len(dumps) == 1:
        return dumps[0]
    found = ", ".join(p.name for p in dumps) or "none"
    raise DataError(f"{directory}: not a crushgen run directory (no crushgen.json), and not one LAMMPS dump in it "
                    f"(dumps found: {found}); give the dump file itself", directory)


def _looks_like_dump(path: Path) -> bool:
    try:
        with open_dump(path) as f:
            return f.read(5) == b"ITEM:"
    except OSError:
        return False
