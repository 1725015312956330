"""Campaigns side by side: what a choice of micro-parameters does to σ0, m, travel at the peak, the
failure modes and the cost, on the same grains.

    python benchmarks/campaign_compare.py LABEL=SWEEP_DIR [LABEL=SWEEP_DIR ...] --out benchmarks/results/NAME

Each sweep is read through crushgen.store.Sweep (nothing is written into it); σ0 and m are MLE with
exact pivotal 95 % intervals and m also bias-corrected (m̂ / E[m̂/m]); modes come from each run's
curve and fragments (crushgen.analysis.modes.classify_run), so the run directories must be at hand.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


from crushgen.analysis.modes import MODES, classify_run
from crushgen.analysis.weibull import mle_fit
from crushgen.store import Sweep
from provenance import short_commit, write_page, write_record


def describe(label: str, root: Path) -> dict:
    sweep = Sweep(root).require()
    res, spec = sweep.results(), sweep.spec() or {}
    fit = mle_fit(res["sigma"].to_numpy(float) / 1e6, interval="pivotal")
    modes = []
    for recorded in res["run_dir"]:
        run = sweep.run_dir(recorded)
        modes.append(classify_run(run.path)[0] if run is not None else None)
    known = [m for m in modes if m]
    return {
        "label": label, "sweep": str(root), "overrides": spec.get("overrides", []), "profile": spec.get("profile"),
        "classes": sorted(set(res["size_class"])), "grains": len(res), "seeds": res["seed"].astype(str).tolist(),
        "sigma0_mpa": fit.sigma0, "sigma0_ci": list(fit.sigma0_ci), "m": fit.m, "m_ci": list(fit.m_ci),
        "m_unbiased": fit.m_unbiased, "mean_sigma_mpa": float(res["sigma"].mean() / 1e6),
        "travel_over_gap": float((res["travel_at_peak"] / res["d_gap"]).mean()),
        "steps_mean": float(res["steps"].mean()), "lammps_s_mean": float(res["wall_time"].mean()),
        "modes": {m: known.count(m) for m in MODES}, "engine": sorted(set(res.get("engine_version", ["?"]))),
    }


def markdown(rows: list[dict], command: str, commit: str) -> str:
    out = ["# Campaigns compared on the same grains", "",
           f"Command: `{command}` (crushgen commit {commit}). σ0, m: MLE with exact pivotal 95 % intervals; "
           "m unbiased: m̂ / E[m̂/m]. Travel at the peak as a fraction of the platen gap; modes from each run's "
           "curve and fragments.", "",
           "| campaign | overrides | grains | σ0 (MPa) | m | m unbiased | travel at peak / gap | steps | LAMMPS s per crush | modes I / II / III |",
           "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(
            f"| {r['label']} | {', '.join(f'`{o}`' for o in r['overrides']) or '—'} | {r['grains']} | "
            f"{r['sigma0_mpa']:.1f} ({r['sigma0_ci'][0]:.1f} – {r['sigma0_ci'][1]:.1f}) | {r['m']:.2f} "
            f"({r['m_ci'][0]:.2f} – {r['m_ci'][1]:.2f}) | {r['m_unbiased']:.2f} | {r['travel_over_gap']:.3f} | "
            f"{r['steps_mean']:.0f} | {r['lammps_s_mean']:.0f} | "
            f"{' / '.join(str(r['modes'][m]) for m in MODES)} |")
    out += ["", "Sweeps: " + "; ".join(f"{r['label']}: `{r['sweep']}` (profile {r['profile']}, engine "
                                        f"{', '.join(r['engine'])})" for r in rows)]
    return "\n".join(out) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("campaigns", nargs="+", help="LABEL=SWEEP_DIR")
    ap.add_argument("--out", type=Path, required=True, help="output stem (.md and .json are written)")
    args = ap.parse_args()
    pairs = [c.split("=", 1) for c in args.campaigns]
    if any(len(p) != 2 for p in pairs):
        sys.exit("each campaign is LABEL=SWEEP_DIR")
    rows = [describe(label, Path(path)) for label, path in pairs]
    commit = short_commit()
    command = " ".join(["python", "benchmarks/campaign_compare.py", *sys.argv[1:]])
    write_record(args.out.with_suffix(".json"), {"command": command, "commit": commit, "campaigns": rows})
    text = markdown(rows, command, commit)
    write_page(args.out.with_suffix(".md"), text)
    print(text)


if __name__ == "__main__":
    main()
