"""Convergence of a numerical knob: the same grains crushed with one configuration value varied.

    python benchmarks/convergence.py --knob loading.timestep_factor --values 0.05,0.1,0.15,0.2 \
        --grains 10 --profile qiu2023-basalt-quick --set packing.spheres=400

For each value it reports the mean support peak force (crushgen's measure, ``LOAD_CELL``), its
paired per-grain ratio to the most accurate value's (the first of ``--values``, 95 % t
interval), the steps run, and a stability test: the bonds already broken when the support first
carries 10 % of its peak.  A step too long for the bonds breaks them under almost no load
(``../shared/notes/lammps-bpm-facts.md``), which shows there before it shows in the peak.
A value passes when its mean ratio is within 3 % of 1 and its early breaks are no more than the
reference's (plus 1 % of the bonds).

Crushes already finished in ``--out`` are read, not rerun (the quasi-static curve's resume).
Writes ``convergence-<knob>.json`` and ``.md`` to ``--results``.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from crushgen.config import load_config
from crush_runs import crush_or_resume, early_breaks, mean_of, paired_ratio
from provenance import write_record, write_page

TOLERANCE = 0.03
#: a value is unstable when more of the bonds break before the load than at the reference (this share more)
EARLY_MARGIN = 0.01


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--knob", required=True, help="a configuration field, e.g. loading.timestep_factor")
    ap.add_argument("--values", required=True, help="comma-separated values, the most accurate (reference) first")
    ap.add_argument("--size", default="9-12")
    ap.add_argument("--grains", type=int, default=10)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--profile", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--out", default="runs/convergence")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--results", default=str(Path(__file__).parent / "results"))
    a = ap.parse_args(argv)

    values = [float(v) for v in a.values.split(",")]
    base = [f'grain.size_class="{a.size}"', *a.overrides]
    load_config(overrides=[*base, f"{a.knob}={values[0]!r}"], profile=a.profile)  # refuse a bad knob before any crush
    seeds = list(range(a.first_seed, a.first_seed + a.grains))
    jobs = [([*base, f"seed={s}", f"{a.knob}={v!r}"], a.profile, a.out) for v in values for s in seeds]
    t0 = time.time()
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(crush_or_resume, jobs))
    by_value = {v: rows[i * len(seeds):(i + 1) * len(seeds)] for i, v in enumerate(values)}
    early = {v: [early_breaks(r["run_dir"]) for r in by_value[v]] for v in values}
    ref = values[0]
    table = []
    for v in values:
        ratio = paired_ratio(by_value[v], by_value[ref])
        stable = float(np.mean(early[v])) <= float(np.mean(early[ref])) + EARLY_MARGIN
        table.append({
            "value": v,
            "mean_peak_force": mean_of(by_value[v], "peak_force"),
            "ratio_to_reference": ratio,
            "mean_steps": mean_of(by_value[v], "steps"),
            "mean_step_at_peak": mean_of(by_value[v], "step_at_peak"),
            "steps_vs_reference": mean_of(by_value[v], "steps") / mean_of(by_value[ref], "steps"),
            "mean_ke_at_peak": mean_of(by_value[v], "ke_at_peak"),
            "early_breaks": float(np.mean(early[v])),
            "early_breaks_max": float(np.max(early[v])),
            "stable": stable,
            "passes": bool(stable and abs(ratio["mean"] - 1) <= TOLERANCE),
            "runs": [{k: r.get(k) for k in ("seed", "spheres", "peak_force", "steps", "step_at_peak", "run_dir")}
                     for r in by_value[v]],
        })
    report = {"knob": a.knob, "values": values, "reference": ref, "size_class": a.size, "profile": a.profile,
              "overrides": a.overrides, "seeds": seeds, "engine": rows[0]["engine"], "elapsed": time.time() - t0,
              "table": table}
    out = Path(a.results)
    out.mkdir(parents=True, exist_ok=True)
    stem = f"convergence-{a.knob.split('.')[-1]}"
    write_record(out / f"{stem}.json", report)
    spheres = sorted({r["spheres"] for r in rows})
    lines = [
        (f"# Convergence of `{a.knob}` ({a.size} mm, {a.grains} grains, seeds {seeds[0]}-{seeds[-1]}, "
        f"{spheres[0]}-{spheres[-1]} spheres)"),
        "",
        (f"engine: {report['engine']['version']}; profile: {a.profile or 'none'}; overrides: {a.overrides or 'none'}; "
        f"{len(rows)} crushes, {report['elapsed'] / 60:.0f} min wall time. Reference: {a.knob} = {ref:g}."),
        "",
        ("| value | support peak F (N) | ratio to reference (95 % CI) | steps run | steps vs reference "
        "| kinetic energy at the peak (J) | bonds broken before 10 % of the peak (mean, max) | passes |"),
        "|---|---|---|---|---|---|---|---|",
    ]
    for c in table:
        r = c["ratio_to_reference"]
        lines.append(f"| {c['value']:g} | {c['mean_peak_force']:.1f} | {r['mean']:.3f} ({r['ci95'][0]:.3f}-{r['ci95'][1]:.3f}) "
                     f"| {c['mean_steps']:.0f} | {c['steps_vs_reference']:.2f} | {c['mean_ke_at_peak']:.3g} "
                     f"| {c['early_breaks']:.2%}, {c['early_breaks_max']:.2%} | {'yes' if c['passes'] else 'no'} |")
    lines += ["", (f"Passes: mean ratio within ±{TOLERANCE:.0%} and early breaks at most the reference's + "
                  f"{EARLY_MARGIN:.0%} of the bonds. Run directories and per-grain values: `{stem}.json`.")]
    write_page(out / f"{stem}.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return report


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
