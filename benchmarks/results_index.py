"""Write the index of the shipped campaigns, ``results/README.md``, from the campaigns themselves.

    python benchmarks/results_index.py [RESULTS_DIR]

One row per campaign folder: its README's title, the crushes it records (the rows of every results
table under it), the run records it keeps (the rows of every runs table) and what it weighs on disk.  The prose above the table is the index's own.
"""

from __future__ import annotations

import sys
from pathlib import Path

from crushgen.store import RESULTS, RUNS_TABLE, read_parquet, write_text

INTRO = """# Results: the campaigns crushgen ships

Every campaign, calibration, diagnosis and benchmark the documentation quotes, as a light copy
(`crushgen archive`): definitions and tables whole, each run directory packed into its campaign's
`runs.parquet` (manifest, result, failure mode). `crushgen report`, `crushgen diagnose` and a resumed
`crushgen sweep` read them as they read the originals; LAMMPS's own outputs (logs, break records,
dumps) are not kept, and `crushgen render` makes a run directory's inputs again from its manifest.
Each folder's README gives the command, the crushgen commit and engine, and the figures it showed.

Why here and not a separate data package: the documentation's figures are recomputed from these
tables (`crushgen report DIR`), so they travel with the code that reads them; packed, they are about
a thousand files. The test suite does not read them (its reference data are in `tests/data/`).

This index is written by `python benchmarks/results_index.py`.

| campaign | what it is | crushes | run records | size |
|---|---|---:|---:|---:|
"""


def title(readme: Path) -> str:
    for line in readme.read_text(encoding="utf-8").splitlines():
        if line.startswith("# "):
            return line[2:].strip().replace("|", "\\|")
    return "(no title)"


def table_rows(folder: Path, table: str) -> int:
    return sum(len(read_parquet(p)) for p in folder.rglob(table) if not p.is_symlink())


def size_mb(folder: Path) -> float:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and not p.is_symlink()) / 1e6


def main(argv: list[str] | None = None) -> Path:
    args = sys.argv[1:] if argv is None else argv
    root = Path(args[0]) if args else Path(__file__).resolve().parents[1] / "results"
    rows = [f"| [`{d.name}/`]({d.name}/README.md) | {title(d / 'README.md')} | {table_rows(d, RESULTS):,} | "
            f"{table_rows(d, RUNS_TABLE):,} | {size_mb(d):.1f} MB |"
            for d in sorted(p for p in root.iterdir() if p.is_dir())]
    return write_text(root / "README.md", INTRO + "\n".join(rows) + "\n")


if __name__ == "__main__":
    print(main())
