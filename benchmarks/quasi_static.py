"""Quasi-static curve: how the peak force depends on the platen speed.

Crushes the same grains (same seeds, so the same spheres and bonds) at several
platen speeds, given as multiples of the configured speed (``--speeds``; by
default the speed the quasi-static number I sets), and reports for each speed
the mean peak force, its paired ratio to the slowest speed's (mean over grains
with a 95 % t interval), the bottom/top platen force ratio at the peak (1 when
the grain is in equilibrium) and the steps run.  The peak force is crushgen's
measure, the support's (``LOAD_CELL``); the moving platen's peak is reported
beside it, as it also carries a drag that grows with speed.  The quasi-static
check of the core pipeline is the ratio between speed 1 and speed 0.25: the
default speed passes when the peak force is within 3 % of that of a 4× slower
platen.
Single crushes are chaotic (a 1e-10 m perturbation moves a peak by a few per
cent), so only means over grains are meaningful.

    python benchmarks/quasi_static.py --grains 8 --size 9-12 --speeds 2,1,0.5,0.25,0.125 \
        [--profile NAME] [--set key=value ...]

A crush already finished in ``--out`` (its ``result.json`` present) is read, not
rerun (re-summarised if an older crushgen summarised it), so an interrupted
curve resumes.  Writes ``quasi_static.json``, ``.md``
and ``.png`` to ``--results``.
"""

from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from crushgen.config import load_config
from crushgen.canvas import new_figure, save_png
from crush_runs import crush_or_resume, mean_of, paired_ratio
from provenance import write_record, write_page

#: the check the core pipeline states: default speed against a 4× slower one, within 3 %
CHECK_SPEEDS, CHECK_TOLERANCE = (1.0, 0.25), 0.03


def _fmt(x, spec: str = ".3f") -> str:
    """``x`` formatted, or "n/a" for a value no grain had."""
    return "n/a" if x is None else format(x, spec)


def write_figure(curve: list[dict], path: Path, size: str) -> None:
    """The curve's figure: peak-force ratios to the slowest speed, and the grain's equilibrium at its peak.

    Parameters
    ----------
    curve : list of dict
        The record's ``curve`` (``curve_point`` rows).
    path : Path
        The PNG written.
    size : str
        The size class, for the title.
    """
    fig, (ax_f, ax_b) = new_figure(9.0, 3.8, ncols=2)
    # I is unknown when the configuration fixes the platen speed; then plot against the speed itself
    by_number = all(c["quasi_static_number"] is not None for c in curve)
    qs = [c["quasi_static_number"] if by_number else c["platen_speed"] for c in curve]
    xlabel = "quasi-static number I" if by_number else "platen speed (m/s)"
    for key, label in (("ratio_to_slowest", "support (crushgen's measure)"),
                       ("ratio_to_slowest_top", "moving platen")):
        ratio = [c[key]["mean"] for c in curve]
        err = np.array([[c[key]["mean"] - c[key]["ci95"][0] for c in curve],
                        [c[key]["ci95"][1] - c[key]["mean"] for c in curve]])
        ax_f.errorbar(qs, ratio, yerr=np.nan_to_num(err), marker="o", capsize=3, label=label)
    ax_f.axhspan(1 - CHECK_TOLERANCE, 1 + CHECK_TOLERANCE, color="0.85", label="±3 %")
    ax_f.set(xscale="log", xlabel=xlabel, ylabel="peak force / slowest speed's",
             title=f"{size} mm, mean over grains (95 % CI)")
    ax_f.legend(loc="upper left")
    ax_b.plot(qs, [c["bottom_top_at_peak"] for c in curve], marker="s")
    ax_b.axhline(1.0, color="0.5", lw=0.8)
    ax_b.set(xscale="log", xlabel=xlabel, ylabel="F_bottom / F_top at the peak",
             title="equilibrium of the grain at its peak")
    save_png(fig, path)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The benchmark's command line (``--help``)."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--size", default="9-12")
    ap.add_argument("--grains", type=int, default=6)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--speeds", default="1,0.25",
                    help="platen speeds as multiples of the configured one, comma-separated (include 1 and 0.25 for the check)")
    ap.add_argument("--profile", default=None, help="a calibrated profile (name or TOML file)")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--out", default="runs/quasi_static")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--results", default=str(Path(__file__).parent / "results"))
    return ap.parse_args(argv)


def curve_point(k: float, rows: list[dict], slowest: list[dict], v: float, i0: float | None) -> dict:
    """One speed of the curve: its means over the grains and its paired ratios to the slowest speed.

    Parameters
    ----------
    k : float
        The speed as a multiple of the configured one.
    rows, slowest : list of dict
        The result rows of the grains at this speed and at the slowest, in the same grain order.
    v : float
        The configured platen speed (m/s).
    i0 : float or None
        The configured quasi-static number (None when the configuration fixes the speed).

    Returns
    -------
    dict
    """
    return {
        "speed_factor": k,
        "platen_speed": v * k,
        "quasi_static_number": None if i0 is None else i0 * k,
        "mean_peak_force": mean_of(rows, "peak_force"),
        "mean_peak_force_top": mean_of(rows, "peak_force_top"),
        "ratio_to_slowest": paired_ratio(rows, slowest),
        "ratio_to_slowest_top": paired_ratio(rows, slowest, "peak_force_top"),
        "bottom_top_at_peak": mean_of(rows, "bottom_top_at_peak"),
        "mean_steps": mean_of(rows, "steps"),
        "mean_step_at_peak": mean_of(rows, "step_at_peak"),
        "mean_wall_time": mean_of(rows, "wall_time"),
        "runs": [{key: r.get(key) for key in ("seed", "spheres", "peak_force", "peak_force_top", "bottom_top_at_peak", "steps",
                                              "step_at_peak", "wall_time", "run_dir")} for r in rows],
    }


def check(fast: list[dict], slow: list[dict]) -> dict:
    """The core pipeline's check (``CHECK_SPEEDS``): the record's keys that benchmarks/performance.py reads.

    Parameters
    ----------
    fast, slow : list of dict
        The result rows of the grains at the default speed and at the 4× slower one.

    Returns
    -------
    dict
        The mean ratios with their intervals, for the support and the moving platen, whether the
        check passes, and the per-grain peaks and steps.
    """
    support, top = paired_ratio(fast, slow), paired_ratio(fast, slow, "peak_force_top")
    return {"mean_ratio": support["mean"], "mean_ratio_ci95": support["ci95"],
            "mean_ratio_top": top["mean"], "mean_ratio_top_ci95": top["ci95"],
            "check_passes": bool(abs(support["mean"] - 1) <= CHECK_TOLERANCE),
            "per_grain": [{"seed": f["seed"], "spheres": f["spheres"], "peak_force": f["peak_force"],
                           "peak_force_slow": s["peak_force"], "steps": f["steps"], "steps_slow": s["steps"]}
                          for f, s in zip(fast, slow)]}


def _ratio_text(r: dict) -> str:
    """A paired ratio as the table prints it: mean (95 % interval)."""
    return f"{r['mean']:.3f} ({r['ci95'][0]:.3f}-{r['ci95'][1]:.3f})"


def markdown_lines(report: dict, a: argparse.Namespace, spheres: list[int], crushes: int) -> list[str]:
    """The report's Markdown, one line per list item.

    Parameters
    ----------
    report : dict
        The record.
    a : argparse.Namespace
        The command line it was made with.
    spheres : list of int
        The sphere counts of its grains, sorted.
    crushes : int
        How many crushes it read.
    """
    seeds, v, i0 = report["seeds"], report["default_speed"], report["default_quasi_static_number"]
    lines = [
        f"# Quasi-static curve ({a.size} mm, {a.grains} grains, seeds {seeds[0]}-{seeds[-1]}, {spheres[0]}-{spheres[-1]} spheres)",
        "",
        f"engine: {report['engine']['version']}; profile: {a.profile or 'none'}; overrides: {a.overrides or 'none'}; default speed {v:.4g} m/s"
        + (f" (I = {i0:g})" if i0 is not None else "") + f"; {crushes} crushes, {report['elapsed'] / 60:.0f} min wall time",
        "",
        "| speed × default | I | v (m/s) | support peak F (N) | ratio to slowest (95 % CI) "
        "| moving-platen peak (N) | ratio to slowest (95 % CI) | F_bot/F_top at peak | steps to peak | steps run |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in report["curve"]:
        lines.append(f"| {c['speed_factor']:g} | {_fmt(c['quasi_static_number'], '.3g')} | {c['platen_speed']:.4g} "
                     f"| {c['mean_peak_force']:.1f} | {_ratio_text(c['ratio_to_slowest'])} "
                     f"| {c['mean_peak_force_top']:.1f} | {_ratio_text(c['ratio_to_slowest_top'])} "
                     f"| {_fmt(c['bottom_top_at_peak'])} | {c['mean_step_at_peak']:.0f} | {c['mean_steps']:.0f} |")
    if "mean_ratio" in report:
        support = {"mean": report["mean_ratio"], "ci95": report["mean_ratio_ci95"]}
        top = {"mean": report["mean_ratio_top"], "ci95": report["mean_ratio_top_ci95"]}
        lines += ["", f"Check (default speed against 4× slower), support peak force, the measure: mean per-grain "
                      f"ratio {_ratio_text(support)}: {'within' if report['check_passes'] else 'outside'} ±{CHECK_TOLERANCE:.0%}. "
                      f"The moving platen's peak: {_ratio_text(top)}."]
    lines += ["", "Figure: `quasi_static.png`. Run directories and per-grain values: `quasi_static.json`."]
    return lines


def main(argv: list[str] | None = None) -> dict:
    """Crush the grains at every speed (resuming finished crushes) and write the curve's record.

    Parameters
    ----------
    argv : list of str, optional
        The command line (``sys.argv[1:]`` when None).

    Returns
    -------
    dict
        The record written.
    """
    a = parse_args(argv)
    speeds = sorted({float(s) for s in a.speeds.split(",")}, reverse=True)
    base = [f'grain.size_class="{a.size}"', *a.overrides]
    cfg = load_config(overrides=base, profile=a.profile)
    v = cfg.platen_speed()
    i0 = cfg.loading.quasi_static_number if cfg.loading.platen_speed is None else None
    seeds = list(range(a.first_seed, a.first_seed + a.grains))
    jobs = [([*base, f"seed={seed}", f"loading.platen_speed={v * k!r}"], a.profile, a.out) for k in speeds for seed in seeds]
    t0 = time.time()
    # slowest first: the longest crushes start early, so the two workers finish together
    with ProcessPoolExecutor(a.workers) as pool:
        rows = list(pool.map(crush_or_resume, jobs[::-1]))[::-1]
    by_speed = {k: rows[i * len(seeds):(i + 1) * len(seeds)] for i, k in enumerate(speeds)}
    curve = [curve_point(k, by_speed[k], by_speed[speeds[-1]], v, i0) for k in speeds]
    report = {"size_class": a.size, "profile": a.profile, "overrides": a.overrides, "grains": a.grains, "seeds": seeds,
              "default_speed": v, "default_quasi_static_number": i0, "curve": curve,
              "engine": rows[0]["engine"], "elapsed": time.time() - t0}
    fast, slow = (by_speed.get(k) for k in CHECK_SPEEDS)
    if fast and slow:
        report.update(check(fast, slow))
    out = Path(a.results)
    out.mkdir(parents=True, exist_ok=True)
    write_record(out / "quasi_static.json", report)
    write_figure(curve, out / "quasi_static.png", a.size)
    lines = markdown_lines(report, a, sorted({r["spheres"] for r in rows}), len(rows))
    write_page(out / "quasi_static.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return report


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
