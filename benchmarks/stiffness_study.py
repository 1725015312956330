"""Stiffness study: what pinning the stiffness does to a strength-calibrated grain.

Calibrating the bond strength alone (``bonds.strength_scale``, Table 2's E* unchanged) leaves the
bonds failing at a strain of strength_scale × Φ/E*, about 3 % instead of the study's 0.21 %, and the
grains peak at several per cent of the platen gap.  Scaling the stiffness too (``material.stiffness_scale``,
which multiplies E* and so every bond and contact stiffness) brings the failure strain down; at
stiffness_scale = strength_scale it is the study's Φ/E* again.  This study crushes the *same* grains
(campaign seed, shapes, packings and bond draws) at several stiffness scales and tabulates, per
stiffness: σ0 and m (MLE with exact intervals), the travel at the peak as a share of the gap, the
share of bonds broken at the peak, the failure modes, the steps of a crush, and the geometric mean
of each grain's σ against its σ at the first stiffness.

    python benchmarks/stiffness_study.py --stiffness 1,4,pinned --grains 20      # run (resumable)
    python benchmarks/stiffness_study.py --analyse                               # tables of what is done

``pinned`` stands for the profile's strength scale.  Each campaign is an ordinary sweep directory
under ``--out`` (``k<scale>``), so the study resumes where it stopped; the platen speed follows the
stiffness through the quasi-static number (``CrushConfig.platen_speed``), so every campaign is equally
quasi-static.  The stop rule keeps its travels in units of the gap: a stiffer grain does not peak
at 1/k of the travel (one 9-12 mm grain of 400 spheres peaked at 9.8 % of the gap with strength × 16.1
and Table 2's stiffness, at 4.3 % with Table 2 as published, whose failure strain is 16× smaller),
so travels scaled by 1/k stop before the peak.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from crushgen.analysis.sweep_stats import class_statistics, classify_modes, load_sweep
from crushgen.config import SIZE_CLASSES
from crushgen.runs.sweep import SweepSpec, run_sweep
from crushgen.store import RESULTS, write_json, write_text

#: campaign directories under --out: k<stiffness scale>
CAMPAIGN = re.compile(r"^k(?P<scale>[0-9.]+)$")


def stiffness_scales(text: str, spec: SweepSpec) -> list[float]:
    """``"1,4,pinned"`` as numbers, ``pinned`` being the profile's strength scale (failure strain Φ/E*)."""
    pinned = spec.base_config().bonds.strength_scale
    out = []
    for item in (t.strip() for t in text.split(",") if t.strip()):
        try:
            out.append(pinned if item == "pinned" else float(item))
        except ValueError:
            sys.exit(f"--stiffness {item!r}: expected a number or 'pinned'")
        if out[-1] <= 0:
            sys.exit(f"--stiffness {item!r}: a stiffness scale must be positive")
    return out


def campaign_name(scale: float) -> str:
    return f"k{scale:g}"


def analyse(root: Path, n_boot: int, seed: int) -> dict:
    data = load_sweep(root)
    stats = class_statistics(data, n_boot, seed)
    res = data.results.join(classify_modes(data))
    classes = {}
    for size in data.classes:
        sub = res[res["size_class"] == size]
        row = stats.loc[size]
        modes = sub["mode"].value_counts()
        classes[size] = {
            "n": int(row["n"]),
            "sigma0_mpa": float(row["sigma0_mle_mpa"]),
            "sigma0_ci": [float(row["sigma0_mle_lo_mpa"]), float(row["sigma0_mle_hi_mpa"])],
            "m": float(row["m_mle"]), "m_ci": [float(row["m_mle_lo"]), float(row["m_mle_hi"])],
            "travel_share": float((sub["travel_at_peak"] / sub["d_gap"]).mean()),
            "p_peak": float(sub["p_peak"].mean()),
            "modes": {m: int(modes.get(m, 0)) for m in ("I", "II", "III")},
            "unclassified": int(sub["mode"].isna().sum()),
            "steps": float(sub["steps"].mean()),
            "step_at_peak": float(sub["step_at_peak"].mean()),
            "lammps_h": float(sub["wall_time"].sum()) / 3600.0,
        }
    return {"classes": classes, "crushes": len(res), "engines": sorted(set(res.get("engine_version", [])))}


def paired(first: Path, other: Path) -> dict:
    """Per class the geometric mean of σ(this stiffness) / σ(first stiffness) over the same grains, with
    the se of its log."""
    a, b = load_sweep(first).results, load_sweep(other).results
    both = a.merge(b, on=["size_class", "grain_index"], suffixes=("_a", "_b"))
    out = {}
    for size, grp in both.groupby("size_class"):
        lr = np.log(grp["sigma_b"].to_numpy(float) / grp["sigma_a"].to_numpy(float))
        if lr.size >= 3:
            out[size] = {"n": int(lr.size), "ratio": float(np.exp(lr.mean())),
                         "se": float(lr.std(ddof=1) / np.sqrt(lr.size))}
    return out


def markdown(study: dict) -> str:
    lines = ["# Stiffness study: the same grains at several stiffness scales", "",
             f"Command: `{study['command']}` (crushgen commit {study['commit']}, campaign seed {study['seed']}, "
             f"profile {study['profile']} with strength scale {study['strength_scale']:g}, {study['grains']} grains "
             "per class).", "",
             "Failure strain: the bonds' reference strength over the stiffened modulus, strength_scale × Φ / "
             "(stiffness_scale × E*); the study's Table 2 has Φ/E* = "
             f"{study['table2_strain'] * 100:.3f} %. Travel: platen travel at the peak / platen gap; p at the "
             "peak: share of bonds broken at the peak force (class means). σ ratio: geometric mean over the same "
             "grains of σ against σ at the first stiffness (± se of its log).", "",
             "| stiffness scale | failure strain | class | grains | σ0 (MPa, 95 % CI) | m (95 % CI) | σ ratio | "
             "travel at the peak | p at the peak | modes I / II / III | steps (to peak) | LAMMPS time (h) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for run in study["runs"].values():
        for size, c in run["classes"].items():
            pr = run.get("paired", {}).get(size)
            ratio = "1" if pr is None else f"{pr['ratio']:.3f} (± {pr['se']:.3f})"
            md = c["modes"]
            lines.append(
                f"| {run['stiffness_scale']:g} | {run['failure_strain'] * 100:.3f} % | {size} | {c['n']} | "
                f"{c['sigma0_mpa']:.1f} ({c['sigma0_ci'][0]:.1f} – {c['sigma0_ci'][1]:.1f}) | {c['m']:.2f} "
                f"({c['m_ci'][0]:.2f} – {c['m_ci'][1]:.2f}) | {ratio} | {c['travel_share']:.4f} | {c['p_peak']:.3f} | "
                f"{md['I']} / {md['II']} / {md['III']} | {c['steps']:.0f} ({c['step_at_peak']:.0f}) | "
                f"{c['lammps_h']:.2f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stiffness", default="1,4,pinned", help="stiffness scales, comma-separated; 'pinned' = the "
                    "profile's strength scale (the study's failure strain)")
    ap.add_argument("--sizes", default="9-12")
    ap.add_argument("--grains", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--profile", default="qiu2023-basalt-quick")
    ap.add_argument("--set", dest="overrides", action="append", default=[], help="extra configuration override")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("stiffness-study"))
    ap.add_argument("--n-boot", type=int, default=2000)
    ap.add_argument("--analyse", action="store_true", help="only tabulate the campaigns under --out")
    args = ap.parse_args()
    sizes = [s.strip() for s in args.sizes.split(",")]
    bad = [s for s in sizes if s not in SIZE_CLASSES]
    if bad:
        sys.exit(f"--sizes: unknown class {', '.join(bad)}; valid: {', '.join(SIZE_CLASSES)}")

    def spec_for(scale: float) -> SweepSpec:
        return SweepSpec.with_profile(args.profile, sizes=sizes, grains=args.grains, seed=args.seed,
                                      overrides=[*args.overrides, f"material.stiffness_scale={scale:g}"])

    base = spec_for(1.0).base_config()
    scales = stiffness_scales(args.stiffness, spec_for(1.0))
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip() or "?"
    table2_strain = base.bonds.weibull_scale / base.material.effective_modulus
    study = {"command": " ".join(["python", "benchmarks/stiffness_study.py", *sys.argv[1:]]), "commit": commit,
             "seed": args.seed, "profile": args.profile, "grains": args.grains,
             "strength_scale": base.bonds.strength_scale, "table2_strain": table2_strain, "runs": {}}
    args.out.mkdir(parents=True, exist_ok=True)
    if not args.analyse:
        for k in scales:
            t0 = time.monotonic()
            run_sweep(args.out / campaign_name(k), spec_for(k), workers=args.workers)
            print(f"{campaign_name(k)}: campaign done in {time.monotonic() - t0:.0f} s", flush=True)
    found = sorted((float(m["scale"]), d) for d in args.out.iterdir()
                   if (m := CAMPAIGN.match(d.name)) and (d / RESULTS).exists())
    for k, d in found:
        run = {"stiffness_scale": k, "failure_strain": table2_strain * base.bonds.strength_scale / k,
               **analyse(d, args.n_boot, args.seed)}
        if found and d != found[0][1]:
            run["paired"] = paired(found[0][1], d)
        study["runs"][d.name] = run
    write_json(args.out / "stiffness.json", study)
    write_text(args.out / "stiffness.md", markdown(study))
    print(markdown(study))


if __name__ == "__main__":
    main()
