"""Does a light copy read as its original?  Every campaign of two trees read through the store, compared.

    python benchmarks/archive_equivalence.py ORIGINAL COPY [--reports NAME ...] [--out DIR]

For every sweep in ORIGINAL (a directory holding ``results.parquet``) and its counterpart in COPY: the
results table, and of each row's run its manifest, result (its ``run_dir`` aside, which names where
the run is) and failure-mode record, what ``diagnose`` reads of the sweep (``from_sweep``, with the
failure modes when every run keeps one) and whether each grain was crushed.  With ``--reports``, the
named sweeps (relative paths) are also reported (``crushgen report``) from both trees and the
Markdown compared line by line, the lines naming the sweep's folder and the time of writing aside and
each tree's path written alike.
Prints one line per sweep and exits 1 on the first difference it cannot explain.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
from pathlib import Path

import pandas as pd

from crushgen.analysis.strength_data import from_sweep
from crushgen.errors import DataError
from crushgen.store import RESULTS, Sweep

#: report lines that name where the report was made, or when
_PLACE_AND_TIME = ("Sweep directory:", "report written", "Generated", "Written")


def sweeps(root: Path) -> list[Path]:
    """The sweep directories of a tree, relative to it."""
    return sorted(p.parent.relative_to(root) for p in root.rglob(RESULTS))


def fingerprint(sweep_dir: Path) -> dict:
    """What the store and the diagnosis read of a sweep, as JSON-comparable values."""
    sweep = Sweep(sweep_dir)
    table = sweep.results()
    runs = {}
    for recorded in table["run_dir"]:
        run = sweep.run_dir(recorded)
        if run is None:
            runs[str(recorded)] = None
            continue
        result = run.stored_result()
        if result is not None:
            result = {k: v for k, v in result.items() if k != "run_dir"}
        try:
            mode = run.stored_failure_mode()
        except DataError as exc:
            mode = f"unreadable: {exc}"
        runs[run.name] = {"manifest": run.manifest(), "result": result, "failure_mode": mode}
    crushed = sweep.crushed(table).tolist() if len(table) else []
    grains = {}
    for modes in (True, False):
        try:
            grains = from_sweep(sweep_dir, modes=modes).grains.to_dict("list")
            break
        except DataError:
            continue
    return {"results": table.drop(columns=["run_dir"]).to_json(orient="records", double_precision=15),
            "runs": runs, "crushed": crushed, "grains": json.dumps(grains, sort_keys=True, default=str)}


def report_lines(tree: Path, rel: str, out: Path) -> list[str]:
    """The lines of the report of sweep ``rel`` of ``tree``, with the tree's path (as given, absolute,
    or relative to the report) written ``TREE``."""
    from crushgen.analysis.report import write_report

    index = write_report(tree / rel, out, n_boot=2000, seed=0)
    names = sorted({str(tree), str(tree.resolve()), os.path.relpath(tree.resolve(), out.resolve())}, key=len, reverse=True)
    lines = []
    for line in index.with_name("report.md").read_text().splitlines():
        if any(mark in line for mark in _PLACE_AND_TIME):
            continue
        for name in names:  # a path into the tree, or the tree itself in backticks
            line = re.sub(r"(?<![\w.-])" + re.escape(name) + r"(?=/)", "TREE", line).replace(f"`{name}`", "`TREE`")
        lines.append(line)
    return lines


def compare(original: Path, copy: Path, reports: list[str], out: Path) -> int:
    differ = 0
    for rel in sweeps(original):
        a, b = fingerprint(original / rel), fingerprint(copy / rel)
        same = [key for key in a if a[key] == b[key]]
        verdict = "same" if len(same) == len(a) else f"DIFFERS in {', '.join(k for k in a if k not in same)}"
        print(f"{rel}: {len(a['runs'])} runs, {verdict}")
        differ += verdict != "same"
    for rel in reports:
        lines = [report_lines(tree, rel, out / side / rel) for side, tree in (("original", original), ("copy", copy))]
        changed = [(x, y) for x, y in zip(*lines) if x != y] + [("(length)", "")] * (len(lines[0]) != len(lines[1]))
        print(f"{rel}: report {'same' if not changed else f'DIFFERS in {len(changed)} lines, first: {changed[0]}'}")
        differ += bool(changed)
    return differ


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("original", type=Path)
    parser.add_argument("copy", type=Path)
    parser.add_argument("--reports", nargs="*", default=[], help="sweeps (relative paths) to report from both trees")
    parser.add_argument("--out", type=Path, help="where the reports go (default: a temporary folder)")
    args = parser.parse_args(argv)
    pd.set_option("display.width", 200)
    with tempfile.TemporaryDirectory() as tmp:
        differ = compare(args.original, args.copy, args.reports, args.out or Path(tmp))
    print("every sweep reads the same" if not differ else f"{differ} sweep(s) or report(s) differ")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
