"""The run directory contract: file names every floor agrees on, and the manifest reader.

A run directory holds everything a later step needs (deck, data, bond table,
manifest, LAMMPS outputs), so any step can be rerun alone, on this machine or
on files copied from a cluster.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

MANIFEST = "crushgen.json"
DECK = "in.crush"
DATA = "grain.data"
BOND_TABLE = "bonds.csv"
BOND_TYPES = "bond_types.csv"
SPHERES = "spheres.csv"
LOG = "log.lammps"
SCREEN = "screen.txt"
PLATEN_TABLE = "platen.txt"
BREAKS = "breaks.txt"
RESULT = "result.json"
ATOM_DUMP = "dump.atoms"
BOND_DUMP = "dump.bonds"
#: the platen table's column that is the crushing force (the deck's stop rule watches the other): the
#: fixed (bottom) platen's, the load the grain transmits to its support.  The moving platen also
#: pushes the local-damping drag and the momentum of the grain's moving part, which grow with
#: platen speed and never reach the support: at I = 0.01 its peak is 1.15x that of a 4x slower
#: platen, the support's 1.00x (benchmarks/results/quasi_static.md).
LOAD_CELL = "F_bottom"

#: Manifest schema this version writes and reads.
SCHEMA = 1


def read_manifest(run_dir: str | Path) -> dict:
    """The manifest of ``run_dir``; a clear error when it is missing or from a newer crushgen."""
    path = Path(run_dir) / MANIFEST
    if not path.exists():
        raise FileNotFoundError(f"{run_dir}: no {MANIFEST}; not a crushgen run directory")
    try:
        manifest = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: corrupt manifest ({exc})") from None
    if int(manifest.get("schema", 0)) > SCHEMA:
        raise ValueError(
            f"{path}: manifest schema {manifest.get('schema')} was written by a newer crushgen "
            f"({manifest.get('crushgen_version')}); this one reads schema {SCHEMA}"
        )
    return manifest


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` through a temporary file renamed over ``path``: a reader sees the old or the new file."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def read_table(path: str | Path):
    """A Parquet table that a running sweep may be replacing, read from one snapshot.

    The sweep replaces its tables atomically (write, then rename), but
    ``pandas.read_parquet(path)`` opens the path more than once (size, footer,
    pages), so a rename in between mixes two files and fails. One open handle
    pins one inode: this read always sees one whole table.
    """
    import pandas as pd  # only the table readers need it

    with open(path, "rb") as handle:
        try:
            return pd.read_parquet(handle)
        except (OSError, ValueError) as exc:  # pyarrow's errors for a damaged file
            raise ValueError(f"{path}: not a readable Parquet table ({exc})") from None
