"""Readers for the raw tables LAMMPS writes: the platen table, bond breaks and thermo blocks of a log.

All readers survive a halted or truncated run: they return the complete rows
they find and warn about what they dropped, never a silently wrong number.
"""

from __future__ import annotations

import io
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

PLATEN_COLUMNS = ["step", "time", "travel", "gap", "F_top", "F_bottom", "broken", "ke"]
BREAK_COLUMNS = ["id1", "id2", "step", "x", "y", "z"]


class TruncatedOutput(UserWarning):
    """A table ended in the middle of a row (a run that was stopped)."""


def _lines(path: Path) -> tuple[list[str], int]:
    """The lines of ``path`` and how many were cut: a last line without its newline was being written.

    LAMMPS writes whole lines, so an unterminated last line is a row cut mid-write (a halted run, a
    full disk, a copy that stopped); even if it still splits into the right number of fields, its
    last number may have lost digits.  It is dropped, never parsed.
    """
    text = Path(path).read_text(errors="replace")
    lines = text.splitlines()
    if lines and not text.endswith(("\n", "\r")):
        return lines[:-1], 1
    return lines, 0


def _numeric_rows(lines: list[str], ncols: int, source: str, cut: int = 0) -> np.ndarray:
    rows, bad = [], cut
    for line in lines:
        parts = line.split()
        if not parts:
            continue
        if len(parts) != ncols:
            bad += 1
            continue
        try:
            rows.append([float(p) for p in parts])
        except ValueError:
            bad += 1
    if bad:
        warnings.warn(f"{source}: skipped {bad} incomplete or malformed row(s)", TruncatedOutput, stacklevel=3)
    return np.array(rows, dtype=float).reshape(-1, ncols)


def read_platen_table(path: str | Path) -> pd.DataFrame:
    """Force-displacement table written by the deck's ``fix print`` (``platen.txt``)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no platen table (did the run start?)")
    lines, cut = _lines(path)
    if not lines and cut:
        # only a header cut mid-write: the run stopped before its first row
        lines, cut = path.read_text(errors="replace").splitlines(), 0
    if not lines or lines[0].lstrip("# ").split() != PLATEN_COLUMNS:
        raise ValueError(f"{path}: not a crushgen platen table (expected header {' '.join(PLATEN_COLUMNS)})")
    data = _numeric_rows(lines[1:], len(PLATEN_COLUMNS), str(path), cut)
    df = pd.DataFrame(data, columns=PLATEN_COLUMNS)
    df[["step", "broken"]] = df[["step", "broken"]].round().astype(np.int64)
    # fix print writes the step-0 row twice when a run is split in chunks
    return df.drop_duplicates("step", keep="last").reset_index(drop=True)


def read_breaks(path: str | Path) -> pd.DataFrame:
    """Broken bonds from the ``dump local`` of ``bond_style ... store/local`` (``breaks.txt``)."""
    path = Path(path)
    if not path.exists() or path.stat().st_size == 0:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in BREAK_COLUMNS}).astype(
            {"id1": np.int64, "id2": np.int64, "step": np.int64}
        )
    lines, cut = _lines(path)
    data = _numeric_rows(lines, len(BREAK_COLUMNS), str(path), cut)
    df = pd.DataFrame(data, columns=BREAK_COLUMNS)
    df[["id1", "id2", "step"]] = df[["id1", "id2", "step"]].round().astype(np.int64)
    lo, hi = np.minimum(df.id1, df.id2), np.maximum(df.id1, df.id2)
    df["id1"], df["id2"] = lo, hi
    return df.sort_values(["step", "id1", "id2"]).reset_index(drop=True)


def read_log_thermo(path: str | Path) -> list[pd.DataFrame]:
    """Every thermo block of a LAMMPS log, as DataFrames (a halted run keeps its complete rows)."""
    blocks: list[pd.DataFrame] = []
    header: list[str] | None = None
    body: list[str] = []

    def flush() -> None:
        if header and body:
            blocks.append(pd.DataFrame(_numeric_rows(body, len(header), str(path)), columns=header))

    lines, cut = _lines(Path(path))
    if cut:
        warnings.warn(f"{path}: dropped a last line cut mid-write", TruncatedOutput, stacklevel=2)
    for line in lines:
        words = line.split()
        if words[:1] == ["Step"]:
            flush()
            header, body = words, []
        elif header is not None:
            if line.startswith("Loop time") or line.startswith("ERROR"):
                flush()
                header, body = None, []
            elif not line.startswith("WARNING"):
                body.append(line)
    flush()
    return blocks


def log_value(text: str, prefix: str) -> str | None:
    """The rest of the last log line starting with ``prefix``."""
    found = None
    for line in io.StringIO(text):
        if line.startswith(prefix):
            found = line[len(prefix) :].strip()
    return found


def loop_time(text: str) -> tuple[float, int]:
    """(seconds, steps) of all of a log's time-step loops: the sums over its "Loop time" lines, which
    leave out reading the data, setting up and writing the final output."""
    loops = re.findall(r"^Loop time of (\S+) on \d+ procs for (\d+) steps", text, flags=re.MULTILINE)
    return sum(float(t) for t, _ in loops), sum(int(n) for _, n in loops)
