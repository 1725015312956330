"""How many of a crush's steps an approach phase could save: the steps before the grain carries load.

    python benchmarks/approach.py DIR [DIR ...] [--name approach] [--results benchmarks/results]

The top platen starts a hair above the grain's highest sphere, so there is no travel through air; what
a crush spends before its force rises is the seating of the grain: it rocks onto a stable support, and
its first contact spheres are pushed in, at forces far below its strength.  An approach phase (a fast
platen until the support first carries ``x`` of a force, then the quasi-static speed) can save at most
those steps, times (1 − 1/k) at k times the speed.  Read from the recorded platen tables of every run
directory under each DIR (a sweep, a calibration, a study), against each crush's own peak; the peak is
known only afterwards, so the shares are an upper bound on what any force threshold set beforehand saves.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from crushgen.postproc.crush import force_displacement
from crushgen.store import LOAD_CELL, RunDir, read_manifest, write_json, write_text
from provenance import short_commit

#: support forces, as shares of the crush's peak, at which the grain counts as carrying load
THRESHOLDS = (0.01, 0.05)


def seating_steps(run_dir: str | Path, thresholds=THRESHOLDS) -> dict | None:
    """Steps, travel and their shares before the support first carries each threshold × the peak, for one
    finished crush (None for a directory without a platen table, or a crush still running or failed)."""
    result = RunDir(run_dir).stored_result()
    if result is None:
        return None
    try:
        table = force_displacement(run_dir)
        manifest = read_manifest(run_dir)
    except (OSError, ValueError):
        return None
    force, step, travel = (table[c].to_numpy() for c in (LOAD_CELL, "step", "travel"))
    if len(step) < 2 or force.max() <= 0:
        return None
    row = {"run_dir": str(run_dir), "size_class": manifest.get("size_class"), "engine": result["engine"]["version"],
           "spheres": manifest["grain"]["spheres"], "steps": int(step[-1]), "gap0": manifest["deck"]["gap0"]}
    for x in thresholds:
        first = int(np.argmax(force > x * force.max()))
        row[f"steps_{x:g}"] = int(step[first])
        row[f"share_{x:g}"] = float(step[first] / step[-1])
        row[f"travel_{x:g}"] = float(travel[first] / row["gap0"])
    return row


def approach_report(roots: list[Path], results: Path, name: str = "approach") -> pd.DataFrame:
    """Per campaign and class: the share of the steps spent before the grain carries load (mean, median,
    worst) at each threshold; writes ``name``.json and ``.md`` under ``results``."""
    rows = []
    for root in roots:
        dirs = sorted({p.parent for p in root.rglob("platen.txt") if (p.parent / "crushgen.json").exists()})
        rows += [dict(r, campaign=root.name) for d in dirs if (r := seating_steps(d)) is not None]
    if not rows:
        raise SystemExit(f"no recorded crush (platen.txt with crushgen.json) under {', '.join(map(str, roots))}")
    per_run = pd.DataFrame(rows)
    engine = ", ".join(sorted(set(per_run["engine"])))
    results.mkdir(parents=True, exist_ok=True)
    agg = {"crushes": ("steps", "size"), "spheres": ("spheres", "median"), "steps": ("steps", "mean")}
    for x in THRESHOLDS:
        agg |= {f"mean_{x:g}": (f"share_{x:g}", "mean"), f"median_{x:g}": (f"share_{x:g}", "median"),
                f"max_{x:g}": (f"share_{x:g}", "max")}
    table = per_run.groupby(["campaign", "size_class"]).agg(**agg).reset_index()
    overall = {f"mean_{x:g}": float(per_run[f"share_{x:g}"].mean()) for x in THRESHOLDS}
    overall |= {f"steps_saved_{x:g}": float(per_run[f"steps_{x:g}"].sum() / per_run["steps"].sum()) for x in THRESHOLDS}
    write_json(results / f"{name}.json", {"roots": [str(r) for r in roots], "commit": short_commit(),
                                          "engine": engine, "crushes": len(per_run),
                                          "overall": overall, "classes": table.to_dict(orient="records")})
    lo, hi = THRESHOLDS
    L = [f"# Steps before the grain carries load: what an approach phase could save ({len(per_run)} crushes)", "",
         "Command: `python benchmarks/approach.py " + " ".join(str(r) for r in roots) + "` (crushgen "
         f"{short_commit()}, engine {engine}). Read from each crush's "
         f"platen table: the steps before the support's force first exceeds {lo:.0%} and {hi:.0%} of that crush's peak, "
         "as shares of the steps it ran. A fast approach up to such a force saves at most these shares (× (1 − 1/k) at "
         "k times the speed).", "",
         f"| campaign | class | crushes | spheres | mean steps | share < {lo:.0%} of peak: mean | median | worst "
         f"| share < {hi:.0%}: mean | median | worst |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for d in table.to_dict(orient="records"):
        L.append(f"| {d['campaign']} | {d['size_class']} | {d['crushes']} | {d['spheres']:.0f} | {d['steps']:.0f} | "
                 + " | ".join(f"{d[f'{s}_{x:g}']:.1%}" for x in THRESHOLDS for s in ("mean", "median", "max")) + " |")
    L += ["", f"All crushes: {overall[f'steps_saved_{lo:g}']:.1%} of the steps run come before {lo:.0%} of the peak, "
          f"{overall[f'steps_saved_{hi:g}']:.1%} before {hi:.0%}."]
    write_text(results / f"{name}.md", "\n".join(L) + "\n")
    print("\n".join(L))
    return table


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("roots", nargs="+", type=Path, help="directories holding recorded crushes")
    ap.add_argument("--name", default="approach")
    ap.add_argument("--results", type=Path, default=Path(__file__).resolve().parent / "results")
    a = ap.parse_args(argv)
    approach_report(a.roots, a.results, a.name)


if __name__ == "__main__":
    main()
