"""Resolution study: does a fixed micro-structure scale (the same sphere radius R in every class) give
the study's size effect, and at what cost?

For each radius R, one campaign (``packing.resolution = "radius"``) of the chosen classes, each grain
the same across radii (campaign seed), with a calibrated profile; then per class σ0, m (MLE with
intervals), the sphere count, and the size effect σ0 ∝ d^-α with its 95 % interval, next to the
experiment's α = 0.47.  Campaigns are ordinary sweep directories under ``--out``: interrupted, the
study resumes where it stopped, and a finer radius can be added later.

    python benchmarks/resolution_study.py --estimate                       # counts and cost only
    python benchmarks/resolution_study.py --radii 0.57,0.42 --grains 12    # run (resumable)
    python benchmarks/resolution_study.py --radii 0.57 --flaws 15          # and cracks that follow porosity
    python benchmarks/resolution_study.py --analyse                        # tables of what is done, no crush

``--flaws θ`` adds, at each radius, a campaign of the same grains with the diagnosis's
``flaws_by_porosity`` effect: penny cracks of radius 2 mm, θ per cm³ per 1 % of the class's porosity
in the study's Table 1 (0.53 % at 6-9 mm to 1.13 % at 18-21 mm), so the larger classes hold more
cracks per volume, as the laboratory's porosity says they should.  The tables cover every campaign
found under ``--out``, so studies run in parts (or by two processes) end in one table.

``--estimate`` builds no grain (see crushgen.runs.estimate: sphere counts from polyhedra of the same
seeds, each crush's steps and LAMMPS time predicted from the deck's numbers and a measured cost
of a sphere-step).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

import numpy as np

from crushgen.analysis.sweep_stats import class_statistics, fit_size_effects, load_sweep, study_values
from crushgen.config import SIZE_CLASSES, CrushConfig
from crushgen.diagnose.effects import EFFECTS
from crushgen.runs.estimate import campaign_estimate
from crushgen.runs.sweep import SweepSpec, run_sweep
from crushgen.store import RESULTS
from provenance import short_commit, write_page, write_record

#: campaign directories under --out: R<radius>mm, or R<radius>mm-flaws<θ> with porosity-led cracks
CAMPAIGN = re.compile(r"^R(?P<radius>[0-9.]+)mm(?:-flaws(?P<flaws>[0-9.]+))?$")


def overrides(radius_mm: float, flaws: float = 0.0) -> list[str]:
    fixed = ['packing.resolution="radius"', f'packing.sphere_radius="{radius_mm:g} mm"']
    return fixed + EFFECTS["flaws_by_porosity"].settings(flaws, CrushConfig())


def campaign_name(radius_mm: float, flaws: float = 0.0) -> str:
    return f"R{radius_mm:g}mm" + (f"-flaws{flaws:g}" if flaws else "")


def estimate(radii: list[float], sizes: list[str], seed: int, grains: int, profile: str | None,
             workers: int) -> list[dict]:
    """Sphere counts per class and each class's cost, for every radius (crushgen.runs.estimate)."""
    rows = []
    for r in radii:
        spec = SweepSpec.with_profile(profile, sizes=sizes, grains=grains, seed=seed, overrides=overrides(r))
        rows += [{"radius_mm": r, **row} for row in campaign_estimate(spec, workers=workers).to_dict("records")]
    return rows


def analyse(root: Path, n_boot: int, seed: int) -> dict:
    data = load_sweep(root)
    stats = class_statistics(data, n_boot, seed)
    summary = fit_size_effects(stats, study_values("qiu2023"), n_boot, seed)
    res = data.results
    # a class that lost grains may be a biased sample (a packing refused for too few spheres is one of
    # the class's smallest grains), so α is also given over the classes that lost none
    failed = data.failures["size_class"].value_counts() if len(data.failures) else {}
    complete = [size for size in data.classes if not failed.get(size, 0)]
    classes = {}
    for size in data.classes:
        sub = res[res["size_class"] == size]
        row = stats.loc[size]
        classes[size] = {
            "n": int(row["n"]), "failed": int(failed.get(size, 0)),
            "spheres_mean": float(sub["spheres"].mean()) if len(sub) else None,
            "sigma0_mpa": float(row["sigma0_mle_mpa"]), "sigma0_ci": [float(row["sigma0_mle_lo_mpa"]),
                                                                      float(row["sigma0_mle_hi_mpa"])],
            "m": float(row["m_mle"]), "m_ci": [float(row["m_mle_lo"]), float(row["m_mle_hi"])],
            "lammps_s": float(sub["wall_time"].sum()) if "wall_time" in sub else None,
            # what changes with d/R besides the strength: the packing near the faces is looser, and how
            # much of the grain has broken at the peak
            "porosity": _mean(sub, "porosity"), "p_peak": _mean(sub, "p_peak"),
            "travel_share": float((sub["travel_at_peak"] / sub["d_gap"]).mean()) if len(sub) else None,
        }
    ours = summary.ours
    out = {"classes": classes, "alpha": None if ours is None else float(ours.alpha),
           "alpha_ci": list(summary.alpha_interval()), "engines": sorted(set(res.get("engine_version", []))),
           "crushes": len(res)}
    if len(complete) < len(data.classes):
        whole = fit_size_effects(stats.loc[complete], study_values("qiu2023"), n_boot, seed)
        out["complete_classes"] = complete
        out["alpha_complete"] = None if whole.ours is None else float(whole.ours.alpha)
        out["alpha_complete_ci"] = list(whole.alpha_interval()) if whole.ours is not None else None
    return out


def _mean(table, column: str) -> float | None:
    return float(table[column].mean()) if column in table and len(table) else None


def paired_flaws(plain: Path, flawed: Path) -> dict:
    """The same grains with and without flaws (common random numbers): per class the mean of
    ln(σ flawed / σ plain) with its se, and the change of the size exponent it implies, Δα = minus
    the weighted slope of that mean on ln d, with its se (much tighter than the difference of the two
    campaigns' α, since each grain's own strength cancels)."""
    a, b = load_sweep(plain).results, load_sweep(flawed).results
    both = a.merge(b, on=["size_class", "grain_index"], suffixes=("_plain", "_flawed"))
    classes, ld, mean, se = {}, [], [], []
    for size in [c for c in SIZE_CLASSES if c in set(both["size_class"])]:  # in size order
        grp = both[both["size_class"] == size]
        lr = np.log(grp["sigma_flawed"].to_numpy(float) / grp["sigma_plain"].to_numpy(float))
        if lr.size < 3:
            continue
        classes[size] = {"n": int(lr.size), "ratio": float(np.exp(lr.mean())), "ln_ratio": float(lr.mean()),
                         "se": float(lr.std(ddof=1) / np.sqrt(lr.size))}
        lo, hi = SIZE_CLASSES[size]
        ld.append(np.log(0.5 * (lo + hi)))
        mean.append(lr.mean())
        se.append(classes[size]["se"])
    out = {"classes": classes, "delta_alpha": None, "delta_alpha_se": None}
    if len(ld) >= 2:
        w = 1.0 / np.square(se)
        x, y = np.asarray(ld), np.asarray(mean)
        xm = np.sum(w * x) / w.sum()
        slope = float(np.sum(w * (x - xm) * y) / np.sum(w * (x - xm) ** 2))
        out["delta_alpha"], out["delta_alpha_se"] = -slope, float(1.0 / np.sqrt(np.sum(w * (x - xm) ** 2)))
    return out


def _fmt(value: float | None) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{value:.3f}"


def markdown(study: dict) -> str:
    lines = ["# Resolution study: a fixed sphere radius in every class", "",
             f"Command: `{study['command']}` (crushgen commit {study['commit']}, campaign seed {study['seed']}, "
             f"profile {study['profile']}, {study['grains']} grains per class); the experiment's α is 0.47.", "",
             "Flaws: θ of `flaws_by_porosity`, penny cracks (radius 2 mm) per cm³ per 1 % of the class's Table 1 "
             "porosity (0 = none).", "",
             "Porosity: after the contact-free radius shrink; p at the peak: the share of bonds broken at the "
             "peak force; travel: platen travel at the peak / platen gap (class means).", "",
             "| R (mm) | flaws | class | grains | spheres (mean) | σ0 (MPa, 95 % CI) | m (95 % CI) | α (95 % CI) | "
             "porosity | p at the peak | travel at the peak | LAMMPS time (h) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for run in study["runs"].values():
        r, f = f"{run['radius_mm']:g}", f"{run['flaws']:g}"
        a = run["alpha"]
        alpha = "—" if a is None else f"{a:.2f} ({run['alpha_ci'][0]:.2f} – {run['alpha_ci'][1]:.2f})"
        for i, (size, c) in enumerate(run["classes"].items()):
            grains = f"{c['n']}" + (f" ({c['failed']} failed)" if c.get("failed") else "")
            lines.append(f"| {r} | {f} | {size} | {grains} | {c['spheres_mean'] or 0:.0f} | {c['sigma0_mpa']:.1f} "
                         f"({c['sigma0_ci'][0]:.1f} – {c['sigma0_ci'][1]:.1f}) | {c['m']:.2f} ({c['m_ci'][0]:.2f} – "
                         f"{c['m_ci'][1]:.2f}) | {alpha if i == 0 else ''} | {_fmt(c.get('porosity'))} | "
                         f"{_fmt(c.get('p_peak'))} | {_fmt(c.get('travel_share'))} | {(c['lammps_s'] or 0) / 3600:.2f} |")
    partial = [(name, run) for name, run in study["runs"].items() if run.get("complete_classes")]
    if partial:
        lines += ["", "Failed: grains in the campaign's failures.parquet, each with its error. Where the generator "
                  "refused them for too few spheres they are the class's smallest, and its σ0 and m describe the "
                  "larger grains only. α over the classes that lost no grain:", ""]
        for name, run in partial:
            a, ci = run["alpha_complete"], run["alpha_complete_ci"]
            text = "—" if a is None else f"{a:.2f} ({ci[0]:.2f} – {ci[1]:.2f})"
            lines.append(f"- {name}: α = {text} over {', '.join(run['complete_classes'])}")
    if study.get("paired"):
        lines += ["", "## The same grains with and without flaws", "",
                  "Per class the geometric mean of σ with flaws / σ without (same seeds, shapes, packings and bond "
                  "draws) and the change of α it implies (Δα = −slope of the mean log ratio on ln d, weighted; "
                  "± one se).", "",
                  "| R (mm) | flaws | class | grains | σ ratio (± se of its log) | Δα |", "|---|---|---|---|---|---|"]
        for pair in study["paired"]:
            da = pair["delta_alpha"]
            for i, (size, c) in enumerate(pair["classes"].items()):
                text = "—" if da is None or i else f"{da:+.3f} ± {pair['delta_alpha_se']:.3f}"
                lines.append(f"| {pair['radius_mm']:g} | {pair['flaws']:g} | {size} | {c['n']} | "
                             f"{c['ratio']:.3f} (± {c['se']:.3f}) | {text} |")
    if study.get("estimate"):
        lines += ["", "## Estimated cost (no grain built)", "",
                  "| R (mm) | class | spheres | d/R | one crush (s) | class on the workers (h) |", "|---|---|---|---|---|---|"]
        lines += [f"| {e['radius_mm']} | {e['size_class']} | {e['spheres']} | {e['d_over_R']} | {e['crush_s']} | "
                  f"{e['class_h']} |" for e in study["estimate"]]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radii", default="0.57,0.42,0.3", help="sphere radii in mm, comma-separated")
    ap.add_argument("--sizes", default="6-9,12-15,18-21")
    ap.add_argument("--grains", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--profile", default="qiu2023-basalt-quick")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("resolution-study"))
    ap.add_argument("--n-boot", type=int, default=2000)
    ap.add_argument("--flaws", default="0", help="θ of flaws_by_porosity per campaign (cracks/cm³ per %% of "
                    "Table 1 porosity), comma-separated; 0 = none")
    ap.add_argument("--estimate", action="store_true", help="sphere counts and cost only; nothing is crushed")
    ap.add_argument("--analyse", action="store_true", help="only tabulate the campaigns under --out")
    args = ap.parse_args()
    radii = [float(r) for r in args.radii.split(",")]
    flaws = [float(f) for f in args.flaws.split(",")]
    sizes = [s.strip() for s in args.sizes.split(",")]
    bad = [s for s in sizes if s not in SIZE_CLASSES]
    if bad:
        sys.exit(f"--sizes: unknown class {', '.join(bad)}; valid: {', '.join(SIZE_CLASSES)}")
    commit = short_commit()
    study = {"command": " ".join(["python", "benchmarks/resolution_study.py", *sys.argv[1:]]), "commit": commit,
             "seed": args.seed, "profile": args.profile, "grains": args.grains, "runs": {},
             "estimate": estimate(radii, sizes, args.seed, args.grains, args.profile, args.workers)}
    args.out.mkdir(parents=True, exist_ok=True)
    if not (args.estimate or args.analyse):
        for r in radii:
            for f in flaws:
                spec = SweepSpec.with_profile(args.profile, sizes=sizes, grains=args.grains, seed=args.seed,
                                              overrides=overrides(r, f))
                t0 = time.monotonic()
                run_sweep(args.out / campaign_name(r, f), spec, workers=args.workers)
                print(f"{campaign_name(r, f)}: campaign done in {time.monotonic() - t0:.0f} s", flush=True)
    if not args.estimate:
        found = sorted(((float(m["radius"]), float(m["flaws"] or 0)), d) for d in args.out.iterdir()
                       if (m := CAMPAIGN.match(d.name)) and (d / RESULTS).exists())
        for (r, f), d in sorted(found, key=lambda x: (-x[0][0], x[0][1])):
            study["runs"][d.name] = {"radius_mm": r, "flaws": f, **analyse(d, args.n_boot, args.seed)}
        plain = {r: d for (r, f), d in found if f == 0}
        study["paired"] = [{"radius_mm": r, "flaws": f, **paired_flaws(plain[r], d)}
                           for (r, f), d in sorted(found) if f and r in plain]
    write_record(args.out / "resolution.json", study)
    write_page(args.out / "resolution.md", markdown(study))
    print(markdown(study))


if __name__ == "__main__":
    main()
