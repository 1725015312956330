"""Makespan of a campaign on W workers: crushes submitted class by class (the definition's order) or
the largest class first (what `crushgen sweep` does), replayed from a finished sweep's measured crush
times.

Each order is played through greedy list scheduling, as Dask runs submitted tasks: a free worker
takes the next crush in the order.  The crush times are the sweep's own (``wall_time`` of each
result), so the figures are those of that campaign on this machine; no LAMMPS runs.

    python benchmarks/scheduling.py SWEEP_DIR [SWEEP_DIR ...] --workers 2 --out benchmarks/results/scheduling
"""

from __future__ import annotations

import argparse
import heapq
from pathlib import Path

import pandas as pd

from crushgen.config import SIZE_CLASSES
from crushgen.store import Sweep
from provenance import write_record, write_page


def makespan(durations: list[float], workers: int) -> float:
    """Greedy list scheduling: each crush, in order, goes to the worker that frees first."""
    free = [0.0] * workers
    for d in durations:
        heapq.heappush(free, heapq.heappop(free) + d)
    return max(free)


def orders(results: pd.DataFrame, sizes: list[str]) -> dict[str, list[float]]:
    rank = {s: i for i, s in enumerate(sizes)}
    table = results.assign(_class=results["size_class"].map(rank))
    as_defined = table.sort_values(["_class", "grain_index"])["wall_time"].tolist()
    largest = table.assign(_upper=table["size_class"].map(lambda s: -SIZE_CLASSES[s][1]))
    largest_first = largest.sort_values(["_upper", "grain_index"])["wall_time"].tolist()
    return {"class by class": as_defined, "largest class first": largest_first}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sweeps", nargs="+", type=Path)
    ap.add_argument("--workers", default="2", help="worker counts, comma-separated")
    ap.add_argument("--out", type=Path, default=Path("scheduling"))
    args = ap.parse_args()
    rows = []
    for root in args.sweeps:
        sweep = Sweep(root).require()
        spec = sweep.spec() or {}
        results = sweep.results()
        sizes = spec.get("sizes") or list(dict.fromkeys(results["size_class"]))
        total = float(results["wall_time"].sum())
        for workers in (int(w) for w in args.workers.split(",")):
            spans = {name: makespan(d, workers) for name, d in orders(results, sizes).items()}
            rows.append({"sweep": str(root), "crushes": len(results), "workers": workers,
                         "crush_time_h": total / 3600,
                         "lower_bound_h": max(total / workers, float(results["wall_time"].max())) / 3600,
                         **{f"{k}_h": v / 3600 for k, v in spans.items()},
                         "saved": 1 - spans["largest class first"] / spans["class by class"]})
    table = pd.DataFrame(rows)
    args.out.mkdir(parents=True, exist_ok=True)
    write_record(args.out / "scheduling.json", table.to_dict("records"))
    lines = ["# Makespan by submission order (replayed from measured crush times)", "",
             f"Command: `python benchmarks/scheduling.py {' '.join(map(str, args.sweeps))} --workers {args.workers}` "
             "(crushgen's `largest_first` order against the definition's).",
             "Lower bound: the larger of the total crush time over the workers and the longest crush.", "",
             "| sweep | crushes | workers | crush time (h) | lower bound (h) | class by class (h) | largest first (h) | saved |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {Path(r['sweep']).name} | {r['crushes']} | {r['workers']} | {r['crush_time_h']:.2f} | "
                     f"{r['lower_bound_h']:.2f} | "
                     f"{r['class by class_h']:.2f} | {r['largest class first_h']:.2f} | {100 * r['saved']:.0f} % |")
    write_page(args.out / "scheduling.md", "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
