"""Where a crush's steps go, and so what a loading that changes speed by phase could save.

    python benchmarks/approach.py DIR [DIR ...] [--name approach] [--results benchmarks/results]

Read from the recorded platen table of every finished crush under each DIR (a sweep, a calibration, a
study), the phases of a crush as shares of the steps it ran:

* **seating**: before the support first carries 1 % (5 %) of the crush's peak.  The top platen starts a
  hair above the grain's highest sphere, so this is no travel through air: the grain rocks onto a
  stable support and its first contact spheres are pushed in.  An *approach phase* (a fast platen up
  to a force threshold) saves at most this share, times (1 − 1/k) at k times the speed;
* **intact**: before 0.5 % (1 %) of the bonds are broken, what a platen "faster while no bonds
  break" could speed up;
* **to the peak** and **after it** (the post-peak speed-up and the stop rule act there).

The peak is known only afterwards, so the seating shares bound what any threshold set beforehand saves.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from crushgen.postproc.crush import force_displacement
from crushgen.store import LOAD_CELL, as_run
from provenance import short_commit, write_page, write_record
from stop_replay import recorded_crushes

#: support forces, as shares of the crush's peak, below which the grain is still seating
FORCE_SHARES = (0.01, 0.05)
#: shares of the bonds broken below which the grain counts as intact
BROKEN_SHARES = (0.005, 0.01)


def phase_steps(run_dir: str | Path) -> dict | None:
    """The step at which each phase of one finished crush ends, and its share of the steps run (None for
    a directory without a platen table, or a crush still running or failed)."""
    run = as_run(run_dir)
    result = run.stored_result()
    if result is None:
        return None
    try:
        table = force_displacement(run)
        manifest = run.manifest()
    except (OSError, ValueError):
        return None
    force, step, broken = (table[c].to_numpy() for c in (LOAD_CELL, "step", "broken"))
    if len(step) < 2 or force.max() <= 0:
        return None
    bonds = manifest["grain"]["bonds"]
    ends = {f"seating_{x:g}": int(step[np.argmax(force > x * force.max())]) for x in FORCE_SHARES}
    for x in BROKEN_SHARES:
        reached = broken >= max(1.0, x * bonds)
        # a crush that never broke that share of its bonds was intact throughout
        ends[f"intact_{x:g}"] = int(step[np.argmax(reached)] if reached.any() else step[-1])
    ends["to_peak"] = int(step[int(force.argmax())])
    row = {"run_dir": str(run.path), "size_class": manifest.get("size_class"), "engine": result["engine"]["version"],
           "spheres": manifest["grain"]["spheres"], "steps": int(step[-1])}
    for phase, end in ends.items():
        row[f"steps_{phase}"] = end
        row[f"share_{phase}"] = end / row["steps"]
    return row


#: the phases, in the report's order, with their labels
PHASES = {**{f"seating_{x:g}": f"support < {x:.0%} of peak" for x in FORCE_SHARES},
          **{f"intact_{x:g}": f"< {x:.1%} of bonds broken" for x in BROKEN_SHARES}, "to_peak": "to the peak"}


def approach_report(roots: list[Path], results: Path, name: str = "approach") -> pd.DataFrame:
    """Per campaign and class: each phase's share of the steps (mean, median, worst); over all crushes
    the share of all steps run in each phase.  Writes ``name``.json and ``.md`` under ``results``."""
    rows = []
    for root in roots:
        rows += [dict(r, campaign=root.name) for d in recorded_crushes(root) if (r := phase_steps(d)) is not None]
    if not rows:
        raise SystemExit(f"no finished crush (platen.txt, crushgen.json, result.json) under {', '.join(map(str, roots))}")
    per_run = pd.DataFrame(rows)
    engine = ", ".join(sorted(set(per_run["engine"])))
    agg = {"crushes": ("steps", "size"), "spheres": ("spheres", "median"), "steps": ("steps", "mean")}
    for p in PHASES:
        agg |= {f"{s}_{p}": (f"share_{p}", s) for s in ("mean", "median", "max")}
    table = per_run.groupby(["campaign", "size_class"]).agg(**agg).reset_index()
    overall = {p: float(per_run[f"steps_{p}"].sum() / per_run["steps"].sum()) for p in PHASES}
    results.mkdir(parents=True, exist_ok=True)
    write_record(results / f"{name}.json", {"roots": [str(r) for r in roots], "commit": short_commit(), "engine": engine,
                                          "crushes": len(per_run), "share_of_all_steps": overall,
                                          "classes": table.to_dict(orient="records")})
    L = [f"# Where a crush's steps go ({len(per_run)} crushes)", "",
         "Command: `python benchmarks/approach.py " + " ".join(str(r) for r in roots) + f"` (crushgen {short_commit()}, "
         f"engine {engine}). Each cell: the phase's share of the crush's steps, mean / median / worst over the class. "
         "A loading k times faster in a phase saves at most that share × (1 − 1/k).", "",
         "| campaign | class | crushes | spheres (median) | mean steps | " + " | ".join(PHASES.values()) + " |",
         "|---|---|---|---|---|" + "---|" * len(PHASES)]
    for d in table.to_dict(orient="records"):
        L.append(f"| {d['campaign']} | {d['size_class']} | {d['crushes']} | {d['spheres']:.0f} | {d['steps']:.0f} | "
                 + " | ".join(" / ".join(f"{d[f'{s}_{p}']:.1%}" for s in ("mean", "median", "max")) for p in PHASES) + " |")
    L += ["", "Share of all the steps run: " + "; ".join(f"{label} {overall[p]:.1%}" for p, label in PHASES.items())
          + f"; after the peak {1 - overall['to_peak']:.1%}."]
    write_page(results / f"{name}.md", "\n".join(L) + "\n")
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
