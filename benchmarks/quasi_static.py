"""Quasi-static check: is the peak force insensitive to the default platen speed?

Crushes the same grains (same seeds, so the same spheres and bonds) at the
default platen speed and at a speed ``--factor`` times slower, and reports the
per-grain ratio of peak forces and its mean with a 95 % confidence interval.
Single crushes are chaotic (a 1e-10 m perturbation moves a peak by a few per
cent), so only the mean over grains is meaningful.

    python benchmarks/quasi_static.py --grains 6 --size 9-12 [--set key=value ...]

Writes ``benchmarks/results/quasi_static.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from scipy import stats

from crushgen.config import load_config
from crushgen.generator.deck import render
from crushgen.runs.launch import run_lammps


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def crush(args: tuple[list[str], str]) -> dict:
    overrides, out = args
    cfg = load_config(overrides=overrides)
    return run_lammps(render(cfg, out))


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="9-12")
    ap.add_argument("--grains", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--factor", type=float, default=4.0, help="how many times slower the reference speed is")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--out", default="runs/quasi_static")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--results", default=str(Path(__file__).parent / "results"))
    a = ap.parse_args(argv)

    base = [f'grain.size_class="{a.size}"', *a.overrides]
    v = load_config(overrides=base).platen_speed()
    jobs = []
    for seed in range(a.first_seed, a.first_seed + a.grains):
        jobs.append(([*base, f"seed={seed}"], a.out))
        jobs.append(([*base, f"seed={seed}", f"loading.platen_speed={v / a.factor!r}"], a.out))
    t0 = time.time()
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(crush, jobs))
    fast, slow = rows[0::2], rows[1::2]
    ratio = np.array([f["peak_force"] / s["peak_force"] for f, s in zip(fast, slow)])
    half = stats.t.ppf(0.975, len(ratio) - 1) * ratio.std(ddof=1) / np.sqrt(len(ratio)) if len(ratio) > 1 else np.nan
    f_mean = float(np.mean([r["peak_force"] for r in fast]))
    s_mean = float(np.mean([r["peak_force"] for r in slow]))
    report = {
        "size_class": a.size,
        "overrides": a.overrides,
        "speed": v,
        "slow_speed": v / a.factor,
        "grains": a.grains,
        "seeds": list(range(a.first_seed, a.first_seed + a.grains)),
        "mean_peak_force": f_mean,
        "mean_peak_force_slow": s_mean,
        "ratio_of_means": f_mean / s_mean,
        "mean_ratio": float(ratio.mean()),
        "mean_ratio_ci95": [float(ratio.mean() - half), float(ratio.mean() + half)],
        "per_grain": [
            {
                "seed": f["seed"],
                "spheres": f["spheres"],
                "peak_force": f["peak_force"],
                "peak_force_slow": s["peak_force"],
                "steps": f["steps"],
                "bottom_top_at_peak": f.get("bottom_top_at_peak"),
                "bottom_top_at_peak_slow": s.get("bottom_top_at_peak"),
                "steps_slow": s["steps"],
                "wall_time": f["wall_time"],
                "wall_time_slow": s["wall_time"],
                "run_dir": f["run_dir"],
                "run_dir_slow": s["run_dir"],
            }
            for f, s in zip(fast, slow)
        ],
        "engine": fast[0]["engine"],
        "elapsed": time.time() - t0,
    }
    out = Path(a.results)
    out.mkdir(parents=True, exist_ok=True)
    (out / "quasi_static.json").write_text(json.dumps(report, indent=2))
    lines = [
        f"# Quasi-static check ({a.size} mm, {a.grains} grains, seeds {report['seeds'][0]}-{report['seeds'][-1]})",
        "",
        f"engine: {report['engine']['version']}; overrides: {a.overrides or 'none'}",
        "",
        "| seed | spheres | F at v (N) | F at v/%g (N) | ratio | steps v | steps v/%g | F_bot/F_top at peak, v | same, v/%g |"
        % (a.factor, a.factor, a.factor),
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for g, r in zip(report["per_grain"], ratio):
        lines.append(
            f"| {g['seed']} | {g['spheres']} | {g['peak_force']:.1f} | {g['peak_force_slow']:.1f} | {r:.3f} | {g['steps']} "
            f"| {g['steps_slow']} | {_fmt(g['bottom_top_at_peak'])} | {_fmt(g['bottom_top_at_peak_slow'])} |"
        )
    lo, hi = report["mean_ratio_ci95"]
    lines += [
        "",
        f"v = {v} m/s, v/{a.factor:g} = {v / a.factor} m/s (density scale as configured).",
        f"Mean peak force {f_mean:.1f} N at v and {s_mean:.1f} N at v/{a.factor:g}: ratio of means {f_mean / s_mean:.3f}; "
        f"mean per-grain ratio {ratio.mean():.3f} (95 % CI {lo:.3f}-{hi:.3f}).",
    ]
    (out / "quasi_static.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return report


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
