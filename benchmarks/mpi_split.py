"""Where does one crush on 2 MPI ranks beat two serial crushes side by side?  The crossover in spheres.

    python benchmarks/mpi_split.py                        # 2,500 to 60,000 spheres -> results/mpi_split.md
    python benchmarks/mpi_split.py --spheres 2500,10000   # a subset

A sweep on a 2-core machine can run two serial crushes at once, or one crush at a time on two MPI
ranks.  For each sphere count, one 9-12 mm grain (seed 1, profile ``qiu2023-basalt-quick``) is
rendered once and its deck cut to a fixed number of loading steps (the same work in every split);
then, on the otherwise idle machine:

* **serial alone**: one serial LAMMPS (the per-crush speed-up of 2 ranks is measured against it);
* **serial pair**: two serial LAMMPS on copies of the deck, started together;
* **2 ranks**: one LAMMPS under ``mpirun -np 2``.

Throughput is steps per second of LAMMPS's own loop time (the "Loop time" line: reading the data
file and setting up bonds are excluded and reported apart); the pair's throughput is the sum of
both.  A ratio pair / 2 ranks above 1 means two serial crushes finish a campaign sooner.  The cut
deck loads the intact grain; after failure the cost per step changes for both splits alike.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from crushgen.runs.engine import find_engine
from crushgen.runs.launch import run_lammps
from crushgen.store import LOG
from crush_runs import copy_inputs, edit_deck, generate, one
from provenance import code_version, load_average, other_lammps, write_page, write_record

#: sphere-steps of each measured run (about 50 s of one serial LAMMPS here)
WORK = 4.0e7
LOOP = re.compile(r"^Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps", re.M)


def cut_deck(run_dir: Path, steps: int) -> None:
    """Run ``steps`` steps of loading, then end as a finished crush does (the chunk loop skipped)."""
    edit_deck(str(run_dir), [[r"^run\s+\d+\s*$", f"run             {steps}\njump            SELF finished"]])


def loop_time(run_dir: Path) -> tuple[float, int]:
    """(LAMMPS loop seconds, steps) of the one run in the log."""
    found = LOOP.findall((run_dir / LOG).read_text(errors="replace"))
    if not found:
        raise RuntimeError(f"{run_dir}: no 'Loop time' line in the log")
    seconds, _, steps = found[-1]
    return float(seconds), int(steps)


def timed_run(run_dir: Path, engine, ranks: int) -> dict:
    t0 = time.perf_counter()
    row = run_lammps(run_dir, engine=engine, ranks=ranks)
    wall = time.perf_counter() - t0
    loop, steps = loop_time(run_dir)
    return {"run_dir": str(run_dir), "ranks": ranks, "wall_s": wall, "loop_s": loop, "steps": steps,
            "setup_s": max(0.0, row["wall_time"] - loop), "spheres": row["spheres"]}


def measure(spheres: int, out: Path, engine, work: float = WORK) -> dict:
    src = Path(one(generate, {"spheres": spheres, "seed": 1, "out": str(out / "src")})["run_dir"])
    steps = max(200, int(round(work / spheres, -2)))
    cut_deck(src, steps)
    base = out / f"n{spheres}"
    alone = timed_run(copy_inputs(src, base / "serial-alone"), engine, 1)
    pair_dirs = [copy_inputs(src, base / f"serial-pair-{i}") for i in (1, 2)]
    with ThreadPoolExecutor(2) as pool:  # run_lammps supervises a child process: threads suffice
        pair = list(pool.map(lambda d: timed_run(d, engine, 1), pair_dirs))
    mpi = timed_run(copy_inputs(src, base / "mpi2"), engine, 2)
    pair_rate = sum(r["steps"] / r["loop_s"] for r in pair)
    mpi_rate = mpi["steps"] / mpi["loop_s"]
    return {"spheres": alone["spheres"], "steps": steps, "serial_alone": alone, "serial_pair": pair, "mpi2": mpi,
            "pair_steps_per_s": pair_rate, "mpi2_steps_per_s": mpi_rate,
            "pair_over_mpi2": pair_rate / mpi_rate,
            "mpi2_speedup_per_crush": alone["loop_s"] / mpi["loop_s"],
            "pair_slowdown_per_crush": sum(r["loop_s"] for r in pair) / 2 / alone["loop_s"]}


def crossover(rows: list[dict]) -> float | None:
    """Sphere count where pair / 2 ranks falls through 1 (log-linear between the measured counts)."""
    for a, b in zip(rows, rows[1:]):
        ra, rb = a["pair_over_mpi2"], b["pair_over_mpi2"]
        if (ra - 1.0) * (rb - 1.0) <= 0 and ra != rb:
            la, lb = math.log(a["spheres"]), math.log(b["spheres"])
            return float(math.exp(la + (1.0 - ra) * (lb - la) / (rb - ra)))
    return None


def markdown(report: dict) -> str:
    rows = report["rows"]
    lines = ["# MPI split: one crush on 2 ranks or two serial crushes at once", "",
             f"Command: `{report['command']}` (crushgen commit {report['code'].get('git_head', '?')[:7]}, engine "
             f"{report['engine']}, {os.cpu_count()} CPUs). Load average {report['load_start']} at the start, "
             f"{report['load_end']} at the end; other LAMMPS processes at the start: {report['other_lammps']}. "
             "One 9-12 mm grain per count (seed 1, profile qiu2023-basalt-quick), its deck cut to a fixed number "
             "of loading steps; steps per second of LAMMPS's loop time.", "",
             "| spheres | steps | serial alone (steps/s) | serial pair, each (steps/s) | 2 ranks (steps/s) | "
             "pair / 2 ranks (campaign throughput) | 2-rank speed-up of one crush | pair slow-down per crush | "
             "setup, serial (s) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        pair_each = ", ".join(f"{p['steps'] / p['loop_s']:.0f}" for p in r["serial_pair"])
        lines.append(f"| {r['spheres']} | {r['steps']} | {r['serial_alone']['steps'] / r['serial_alone']['loop_s']:.0f} | "
                     f"{pair_each} | {r['mpi2_steps_per_s']:.0f} | {r['pair_over_mpi2']:.2f} | "
                     f"{r['mpi2_speedup_per_crush']:.2f} | {r['pair_slowdown_per_crush']:.2f} | "
                     f"{r['serial_alone']['setup_s']:.1f} |")
    x = report["crossover_spheres"]
    lines += ["", ("Crossover (pair / 2 ranks = 1): " + (f"about {x:,.0f} spheres." if x else
                   "none in the measured range."))]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spheres", default="2500,5000,10000,20000,40000,60000")
    ap.add_argument("--out", type=Path, default=Path("mpi-split-runs"))
    ap.add_argument("--results", type=Path, default=Path(__file__).resolve().parent / "results")
    ap.add_argument("--name", default="mpi_split")
    ap.add_argument("--work", type=float, default=WORK, help="sphere-steps of each measured run")
    args = ap.parse_args(argv)
    engine = find_engine()
    report = {"command": " ".join(["python", "benchmarks/mpi_split.py", *(argv if argv is not None else sys.argv[1:])]),
              "code": code_version(), "engine": engine.version, "load_start": load_average(),
              "other_lammps": other_lammps(), "rows": []}
    for n in [int(s) for s in args.spheres.split(",")]:
        row = measure(n, args.out, engine, args.work)
        report["rows"].append(row)
        print(f"{row['spheres']} spheres: pair / 2 ranks {row['pair_over_mpi2']:.2f}, 2-rank speed-up "
              f"{row['mpi2_speedup_per_crush']:.2f}", flush=True)
    report["load_end"] = load_average()
    report["crossover_spheres"] = crossover(report["rows"])
    args.results.mkdir(parents=True, exist_ok=True)
    write_record(args.results / f"{args.name}.json", report)
    write_page(args.results / f"{args.name}.md", markdown(report))
    print(markdown(report))
    return report


if __name__ == "__main__":
    main()
