"""Does the time a sweep expects before it starts match the time it takes?

Runs ``crushgen sweep`` (default ``--quick``: 5 classes × 8 grains at 400 spheres) into a fresh
temporary directory, reads the two lines the sweep prints, "expected: about X for N crushes ... at
C µs a sphere-step (...)" and "took Y for N crushes", and reports Y/X with the machine's load before
and after.  The goal of the project is |Y/X − 1| ≤ 0.25.  Nothing else should run on the machine
meanwhile: the sweep's probe measures the machine as it is when the campaign starts.

    python benchmarks/eta_check.py [--out benchmarks/results/eta] [-- extra sweep options]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from provenance import short_commit, write_page, write_record

DURATION = re.compile(r"(?P<value>[0-9.]+) (?P<unit>min|h)\b")


def minutes(text: str) -> float:
    m = DURATION.search(text)
    if m is None:
        raise ValueError(f"no duration in {text!r}")
    return float(m["value"]) * (60.0 if m["unit"] == "h" else 1.0)


def parse(output: str) -> dict:
    """The expected and the taken minutes, the cost of a sphere-step and its source, from a sweep's output."""
    flat = " ".join(output.split())
    expected = re.search(r"expected: about (.+?) for (\d+) crushes on (\d+) worker\(s\) at ([0-9.]+) µs a sphere-step "
                         r"\((.+?); crushgen\.runs\.estimate\)", flat)
    took = re.search(r"took (.+?) for (\d+) crushes", flat)
    if expected is None or took is None:
        raise ValueError("the sweep did not print its expected and its taken time:\n" + output[-2000:])
    return {"expected_min": minutes(expected[1]), "took_min": minutes(took[1]), "crushes": int(took[2]),
            "workers": int(expected[3]), "sphere_step_us": float(expected[4]), "cost_source": expected[5]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/eta"))
    ap.add_argument("sweep_args", nargs="*", help="sweep options after --, default --quick")
    args = ap.parse_args()
    sweep_args = args.sweep_args or ["--quick"]
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="crushgen-eta-") as tmp:
        cmd = [sys.executable, "-c", "from crushgen.cli import app; app()", "sweep", *sweep_args, "--out", str(Path(tmp) / "sweep")]
        t0 = time.monotonic()
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, "COLUMNS": "200"})
        wall = (time.monotonic() - t0) / 60.0
    if proc.returncode != 0:
        sys.exit(f"sweep failed ({proc.returncode}):\n{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}")
    row = {**parse(proc.stdout), "command_wall_min": wall, "sweep_args": sweep_args,
           "load_before": list(load_before), "load_after": list(os.getloadavg()),
           "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    row["ratio"] = row["took_min"] / row["expected_min"]
    commit = short_commit()
    row["commit"] = commit
    text = "\n".join([
        "# Expected against actual time of a sweep", "",
        f"Command: `python benchmarks/eta_check.py -- {' '.join(sweep_args)}` (crushgen commit {commit}, {row['date']}).", "",
        "| crushes | workers | cost of a sphere-step (µs) | expected (min) | took (min) | took / expected | "
        "whole command (min) | load before → after (1 min) |",
        "|---|---|---|---|---|---|---|---|",
        f"| {row['crushes']} | {row['workers']} | {row['sphere_step_us']:.2f} | {row['expected_min']:.1f} | "
        f"{row['took_min']:.1f} | **{row['ratio']:.2f}** | {wall:.1f} | {load_before[0]:.2f} → {row['load_after'][0]:.2f} |",
        "", f"The cost came from: {row['cost_source']}. The goal: took / expected within 0.75-1.25.", ""])
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_record(args.out.with_suffix(".json"), row)
    write_page(args.out.with_suffix(".md"), text)
    print(text)


if __name__ == "__main__":
    main()
