"""Calibration of the gap map's z for the Weibull statistics: null gaps between two samples of one law.

For each pair of sample sizes, ``--pairs`` independent pairs of Weibull samples (one law, m = 3) are
compared, and z = gap/se of ln σ0 and 1/m is computed two ways in the same run:

- **bootstrap**: uncorrected estimates, se from resampling the grains (spread widened by √(n/(n-1)));
- **corrected** (what ``crushgen diagnose`` does): bias-corrected estimates with replicates from their
  sampling law (``crushgen.diagnose.stats``).

A calibrated z has mean 0 and variance 1.  The share of 5 % tests that fire is given for the normal
reference (|z| > 1.96) and, for the corrected statistics, as the gap map's p-value reads them (on z's exact
null law, 1/m on the log scale; see ``crushgen.diagnose.null``).

    python benchmarks/gap_calibration.py --out benchmarks/results
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from crushgen.analysis.strength_data import StrengthData
from crushgen.diagnose.gap import gap_table
from crushgen.diagnose.stats import row_statistics, statistics, widen
from provenance import write_record, write_page

STATS = ("ln_sigma0", "inv_m")
SIZE = "9-12"


def sample(n: int, m: float, rng: np.random.Generator) -> StrengthData:
    grains = pd.DataFrame({"size_class": [SIZE] * n, "sigma": 30e6 * rng.weibull(m, n)})
    return StrengthData("sample", "Weibull sample", grains=grains)


def bootstrap(a: StrengthData, b: StrengthData, n_boot: int, rng: np.random.Generator) -> dict[str, tuple]:
    """z and p per statistic from uncorrected point values and grain-resampling replicates, on a
    normal reference (the gap map before the correction)."""
    sides = []
    for data in (a, b):
        x = data.strengths(SIZE)
        boot, _ = data.resample(SIZE, n_boot, rng)
        sides.append(({k: float(v[0]) for k, v in row_statistics(x[None, :]).items()},
                      {k: widen(v, x.size) for k, v in row_statistics(boot).items()}))
    (pa, ra), (pb, rb) = sides
    out = {}
    for s in STATS:
        z = (pa[s] - pb[s]) / np.sqrt(np.nanvar(ra[s], ddof=1) + np.nanvar(rb[s], ddof=1))
        out[s] = (z, 2 * sps.norm.sf(abs(z)))
    return out


def corrected(a: StrengthData, b: StrengthData, n_boot: int, rng: np.random.Generator) -> dict[str, tuple]:
    """z and p per statistic as the gap map computes them."""
    seeds = rng.integers(0, 2**31, size=2)
    table = gap_table(statistics(a, [SIZE], n_boot, int(seeds[0])), statistics(b, [SIZE], n_boot, int(seeds[1])))
    table = table.set_index("statistic")
    return {s: (float(table.loc[s, "z"]), float(table.loc[s, "p"])) for s in STATS}


METHODS = {"bootstrap": bootstrap, "corrected": corrected}


def null_z(n_sim: int, n_real: int, pairs: int, n_boot: int, m: float, seed: int) -> dict:
    rng = np.random.default_rng([seed, n_sim, n_real])
    z = {(meth, s): [] for meth in METHODS for s in STATS}
    p = {(meth, s): [] for meth in METHODS for s in STATS}
    for _ in range(pairs):
        a, b = sample(n_sim, m, rng), sample(n_real, m, rng)
        for meth, fn in METHODS.items():
            for s, (zs, ps) in fn(a, b, n_boot, rng).items():
                z[(meth, s)].append(zs)
                p[(meth, s)].append(ps)
    out = {}
    for (meth, s), v in z.items():
        v = np.asarray(v)
        # Monte-Carlo errors: of the mean, and of the variance (sd of the squared deviations / √pairs)
        out[f"{meth}:{s}"] = {"var": float(np.var(v)), "mean": float(np.mean(v)),
                              "var_se": float(np.std((v - v.mean()) ** 2) / np.sqrt(v.size)),
                              "mean_se": float(np.std(v) / np.sqrt(v.size)),
                              "tail_5pct": float(np.mean(np.abs(v) > 1.959964)),
                              "reference_5pct": float(np.mean(np.asarray(p[(meth, s)]) < 0.05))}
    return out


def markdown(res: dict, command: str) -> str:
    lines = ["# The gap map's z on null gaps (two Weibull samples of one law)", "", f"Command: `{command}`", "",
             f"{res['pairs_per_case']} pairs per row, m = {res['m']:g}; ± is the Monte-Carlo error. |z| > 1.96: the "
             "share of null gaps a 5 % test calls significant.", "",
             "| grains (sim, real) | statistic | var z: bootstrap | var z: corrected | mean z: bootstrap | "
             "mean z: corrected | \|z\| > 1.96: bootstrap | corrected | corrected, p < 0.05 (exact null law) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for key, r in res["pairs"].items():
        for s in STATS:
            b, c = r[f"bootstrap:{s}"], r[f"corrected:{s}"]
            lines.append(f"| {key} | {s} | {b['var']:.2f} ± {b['var_se']:.2f} | {c['var']:.2f} ± {c['var_se']:.2f} | "
                         f"{b['mean']:+.2f} ± {b['mean_se']:.2f} | {c['mean']:+.2f} ± {c['mean_se']:.2f} | "
                         f"{b['tail_5pct']:.3f} | {c['tail_5pct']:.3f} | {c['reference_5pct']:.3f} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="8:8,20:20,35:35,20:35,8:35", help="sim:real sample sizes, comma-separated")
    ap.add_argument("--pairs", type=int, default=2000)
    ap.add_argument("--n-boot", type=int, default=200)
    ap.add_argument("--m", type=float, default=3.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    args = ap.parse_args()
    command = (f"python benchmarks/gap_calibration.py --sizes {args.sizes} --pairs {args.pairs} "
               f"--n-boot {args.n_boot} --m {args.m:g} --seed {args.seed}")
    res = {"command": command, "m": args.m, "pairs_per_case": args.pairs, "pairs": {}}
    for spec in args.sizes.split(","):
        ns, nr = (int(v) for v in spec.split(":"))
        res["pairs"][f"{ns}, {nr}"] = null_z(ns, nr, args.pairs, args.n_boot, args.m, args.seed)
        print(spec, res["pairs"][f"{ns}, {nr}"], flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    write_record(args.out / "gap_calibration.json", res)
    write_page(args.out / "gap_calibration.md", markdown(res, command))
    print(markdown(res, command))


if __name__ == "__main__":
    main()
