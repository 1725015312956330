"""Do two campaigns of the same grains give the same statistics?  A fast campaign against a reference.

    python benchmarks/campaign_equivalence.py REFERENCE.parquet FAST.parquet \
        --labels "old defaults" "new defaults" --name campaign_equivalence

Both tables are sweep results (``results.parquet``) of the same classes, seeds and grains, run
with different numerical settings.  Per class it reports σ0 and m (maximum likelihood, bootstrap
95 % intervals, the study's Table 3 statistics) of both, their ratios, and the paired per-grain
ratio of σ (same grain in both campaigns; a t interval).  The issue's test of a speed lever:
σ0 within 3 % and σ0 and m each inside the other campaign's interval.  Where the tables sit in
their sweep directories, the failure modes too (from the runs' outputs, or the records a light copy
keeps): counts per class, the share of grains whose mode is the same in both, and a paired
permutation test of equal mode counts.  The cost side: steps and LAMMPS time per crush in each.
Writes ``<name>.md`` and ``.json`` to ``--results``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from crushgen.store import check_same_measure, read_parquet, summary_version
from crushgen.analysis.weibull import class_table, mle_rows
from provenance import write_record, write_page

TOLERANCE = 0.03
KEYS = ["size_class", "grain_index"]


def _inside(x: float, lo: float, hi: float) -> bool:
    return bool(lo <= x <= hi)


def _paired(ref: pd.Series, fast: pd.Series) -> tuple[float, float, float]:
    r = (fast / ref).to_numpy()
    half = stats.t.ppf(0.975, len(r) - 1) * r.std(ddof=1) / np.sqrt(len(r))
    return float(r.mean()), float(r.mean() - half), float(r.mean() + half)


def _pairs(ref: pd.DataFrame, fast: pd.DataFrame) -> pd.DataFrame:
    """One row per grain in both campaigns, their columns suffixed ``_ref`` and ``_fast``."""
    return ref.merge(fast, on=KEYS, suffixes=("_ref", "_fast"))


def shared_grains(ref: pd.DataFrame, fast: pd.DataFrame, min_grains: int) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Both tables cut to the grains both hold (a campaign still running), without classes of fewer
    than ``min_grains`` such grains; the classes left out are printed."""
    keys = ref[KEYS].merge(fast[KEYS])
    counts = keys["size_class"].value_counts()
    keep = keys[keys["size_class"].isin(counts[counts >= min_grains].index)]
    left_out = sorted((set(ref["size_class"]) | set(fast["size_class"])) - set(keep["size_class"]))
    if left_out:
        print(f"classes left out (fewer than {min_grains} grains in both): {', '.join(left_out)}", file=sys.stderr)
    return ref.merge(keep, on=KEYS), fast.merge(keep, on=KEYS)


def compare(ref: pd.DataFrame, fast: pd.DataFrame) -> list[dict]:
    # a moving-platen table against a support table would "find" a 15-20 % difference
    check_same_measure(summary_version(ref), summary_version(fast), "the reference", "the fast campaign")
    joined = _pairs(ref, fast)
    if (joined["seed_ref"] != joined["seed_fast"]).any():
        raise ValueError("the campaigns crushed different grains (seeds differ for the same class and index)")
    tab = {"ref": class_table(ref).set_index("size_class"), "fast": class_table(fast).set_index("size_class")}
    rows = []
    for size in tab["ref"].index:
        a, b = tab["ref"].loc[size], tab["fast"].loc[size]
        pair = joined[joined.size_class == size]
        mean, lo, hi = _paired(pair["sigma_ref"], pair["sigma_fast"])
        s0 = b.sigma0_mle_mpa / a.sigma0_mle_mpa
        rows.append({
            "size_class": size, "n": int(min(a.n, b.n)),
            "sigma0_ref": a.sigma0_mle_mpa, "sigma0_ref_ci": [a.sigma0_mle_lo_mpa, a.sigma0_mle_hi_mpa],
            "sigma0_fast": b.sigma0_mle_mpa, "sigma0_fast_ci": [b.sigma0_mle_lo_mpa, b.sigma0_mle_hi_mpa],
            "m_ref": a.m_mle, "m_ref_ci": [a.m_mle_lo, a.m_mle_hi], "m_fast": b.m_mle, "m_fast_ci": [b.m_mle_lo, b.m_mle_hi],
            "sigma0_ratio": s0, "m_ratio": b.m_mle / a.m_mle,
            "paired_sigma_ratio": mean, "paired_sigma_ratio_ci": [lo, hi],
            "sigma0_within_tolerance": bool(abs(s0 - 1) <= TOLERANCE),
            "inside_each_other": (_inside(b.sigma0_mle_mpa, a.sigma0_mle_lo_mpa, a.sigma0_mle_hi_mpa)
                                  and _inside(a.sigma0_mle_mpa, b.sigma0_mle_lo_mpa, b.sigma0_mle_hi_mpa)
                                  and _inside(b.m_mle, a.m_mle_lo, a.m_mle_hi)
                                  and _inside(a.m_mle, b.m_mle_lo, b.m_mle_hi)),
        })
    return rows


def pooled(ref: pd.DataFrame, fast: pd.DataFrame) -> dict:
    """The paired σ ratio over every grain of every class: a lever's bias averaged over the classes,
    with the power of all the pairs (a class's own row has a 35th of it at 35 grains per class)."""
    joined = _pairs(ref, fast)
    mean, lo, hi = _paired(joined["sigma_ref"], joined["sigma_fast"])
    log_ratio = np.log(joined["sigma_fast"] / joined["sigma_ref"])
    # the same σ for every grain (a campaign against itself) is no evidence of a bias
    p = float(stats.wilcoxon(log_ratio).pvalue) if log_ratio.any() else 1.0
    return {"n": len(joined), "paired_sigma_ratio": mean, "paired_sigma_ratio_ci": [lo, hi], "wilcoxon_p": p}


def null_failure_rate(ref: pd.DataFrame, fast: pd.DataFrame, draws: int = 4000, seed: int = 0) -> dict:
    """How often the σ0-within-3 % criterion fails when a lever has no bias at all, at these grains and
    this path noise: each class's paired log ratios are centred (no bias) and their signs drawn at random
    (a grain's two paths are exchangeable), each draw's fast σ0 is the MLE of the reference σ times them.
    Returns the share of draws that fail in each class and in at least one class."""
    joined = _pairs(ref, fast)
    rng = np.random.default_rng(seed)
    fails = {}
    for size, pair in joined.groupby("size_class", sort=False):
        sigma = pair["sigma_ref"].to_numpy(float)
        noise = np.log(pair["sigma_fast"].to_numpy(float) / sigma)
        noise -= noise.mean()
        flips = rng.choice([-1.0, 1.0], size=(draws, len(sigma)))
        _, s0_fast = mle_rows(sigma * np.exp(flips * noise))
        _, s0_ref = mle_rows(sigma[None, :])
        fails[size] = np.abs(s0_fast / s0_ref[0] - 1) > TOLERANCE
    any_class = np.any(np.stack(list(fails.values())), axis=0)
    return {"draws": draws, "per_class": {k: float(v.mean()) for k, v in fails.items()}, "any_class": float(any_class.mean())}


MODES = ("I", "II", "III")
#: the label of the row that pools every class
ALL = "all classes"


def modes_of(table_path: str | Path, table: pd.DataFrame) -> pd.Series | None:
    """The failure mode of each row of ``table`` (None where unclassified), read from the sweep directory
    the table sits in; None when it sits in none."""
    root = Path(table_path).parent
    if not (root / "sweep.json").exists():
        return None
    from crushgen.analysis.sweep_stats import classify_modes, load_sweep

    data = load_sweep(root)
    keyed = data.results[KEYS].assign(mode=classify_modes(data)["mode"])
    return table[KEYS].merge(keyed, on=KEYS, how="left")["mode"]


def paired_mode_test(ref: np.ndarray, fast: np.ndarray, draws: int = 20000, seed: int = 0) -> float:
    """p-value of equal mode counts in two campaigns of the same grains: under the null the two modes of
    a grain are exchangeable, so each pair is swapped at random and the statistic (the sum over the modes
    of |count in one − count in the other|) compared with the observed one."""
    diff = np.stack([(ref == m).astype(float) - (fast == m) for m in MODES], axis=1)
    observed = np.abs(diff.sum(axis=0)).sum()
    if observed == 0:
        return 1.0
    signs = np.random.default_rng(seed).choice([-1.0, 1.0], size=(draws, len(ref)))
    return float((np.abs(signs @ diff).sum(axis=1) >= observed - 1e-9).mean())


def compare_modes(ref: pd.DataFrame, fast: pd.DataFrame, ref_modes: pd.Series, fast_modes: pd.Series) -> list[dict]:
    """Per class: mode counts of both campaigns, the share of grains classified alike, the paired test."""
    both = ref[KEYS].assign(ref=ref_modes.to_numpy()).merge(fast[KEYS].assign(fast=fast_modes.to_numpy()), on=KEYS)
    both = both.dropna(subset=["ref", "fast"])
    groups = [*both.groupby("size_class", sort=False)]
    if len(groups) > 1:  # the same test on every pair: a shift too small for one class may show here
        groups.append((ALL, both))
    rows = []
    for size, pair in groups:
        a, b = pair["ref"].to_numpy(), pair["fast"].to_numpy()
        rows.append({"size_class": size, "n": len(pair),
                     "ref": [int((a == m).sum()) for m in MODES], "fast": [int((b == m).sum()) for m in MODES],
                     "same_mode": float((a == b).mean()), "p_equal_counts": paired_mode_test(a, b)})
    return rows


def cost(t: pd.DataFrame) -> dict:
    wall = pd.to_numeric(t["wall_time"], errors="coerce")  # seconds per crush, launch to parse
    return {"crushes": len(t), "mean_steps": float(t["steps"].mean()), "mean_step_at_peak": float(t["step_at_peak"].mean()),
            "steps_over_steps_to_peak": float((t["steps"] / t["step_at_peak"].clip(lower=1)).mean()),
            "crush_hours": float(wall.sum() / 3600), "spheres": [int(t["spheres"].min()), int(t["spheres"].max())],
            "engine": str(t["engine_version"].iloc[0])}


#: the settings a speed lever may change; any other difference makes the two campaigns different
#: physics (another strength, another profile), which no equivalence test can judge
NUMERICAL = ("loading.timestep_factor", "loading.post_peak_", "loading.intact_", "loading.mass_floor",
             "loading.stop_", "loading.max_travel", "loading.output_interval", "run.")


def _leaves(tree: dict, prefix: str = "") -> dict:
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def setting_differences(reference: str | Path, fast: str | Path) -> dict[str, tuple]:
    """The configuration fields in which the two campaigns differ (read from the ``sweep.json`` beside
    each results table): field -> (reference value, fast value); empty when either has no definition."""
    specs = [Path(p).parent / "sweep.json" for p in (reference, fast)]
    if not all(f.exists() for f in specs):
        return {}
    from crushgen.runs.sweep import SweepSpec

    a, b = (_leaves(SweepSpec.from_dict(json.loads(f.read_text())).base_config().model_dump(mode="json")) for f in specs)
    return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def check_only_numerical(differences: dict[str, tuple]) -> None:
    """Refuse two campaigns that differ in anything a speed lever does not set, naming the fields."""
    physical = {k: v for k, v in differences.items() if not k.startswith(NUMERICAL)}
    if physical:
        listed = "; ".join(f"{k}: {r!r} against {f!r}" for k, (r, f) in physical.items())
        raise SystemExit(f"error: the campaigns differ in more than numerical settings ({listed}); run the fast "
                         "campaign with the reference's values (--set), or pass --any-difference to compare anyway")


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("reference")
    ap.add_argument("fast")
    ap.add_argument("--labels", nargs=2, default=["reference", "fast"])
    ap.add_argument("--name", default="campaign_equivalence")
    ap.add_argument("--results", default=str(Path(__file__).parent / "results"))
    ap.add_argument("--min-grains", type=int, default=10, help="leave out classes with fewer grains in both")
    ap.add_argument("--any-difference", action="store_true",
                    help="compare even when the campaigns differ in more than numerical settings")
    a = ap.parse_args(argv)
    differences = setting_differences(a.reference, a.fast)
    if not a.any_difference:
        check_only_numerical(differences)
    ref, fast = shared_grains(read_parquet(a.reference), read_parquet(a.fast), a.min_grains)
    rows = compare(ref, fast)
    found = [modes_of(a.reference, ref), modes_of(a.fast, fast)]
    modes = compare_modes(ref, fast, *found) if all(m is not None for m in found) else []
    report = {"reference": a.reference, "fast": a.fast, "labels": a.labels, "tolerance": TOLERANCE, "classes": rows, "modes": modes,
              "pooled": pooled(ref, fast), "null_failure_rate": null_failure_rate(ref, fast),
              "differences": {k: list(v) for k, v in differences.items()},
              "cost": {a.labels[0]: cost(ref), a.labels[1]: cost(fast)},
              "passes": all(r["sigma0_within_tolerance"] and r["inside_each_other"] for r in rows)}
    c0, c1 = report["cost"][a.labels[0]], report["cost"][a.labels[1]]
    L = [f"# {a.labels[1]} against {a.labels[0]}: the same grains, per class", "",
         (f"Reference: `{a.reference}`; fast: `{a.fast}`. Engine {c1['engine']}. σ0 and m: maximum likelihood, "
         "bootstrap 95 % intervals; paired σ ratio: the same grain in both, mean with a 95 % t interval."), "",
         "Settings that differ: " + ("; ".join(f"`{k}` {r!r} → {f!r}" for k, (r, f) in differences.items())
                                     or "none recorded (no sweep.json beside a table)") + ".", "",
         (f"| class | n | σ0 {a.labels[0]} (MPa) | σ0 {a.labels[1]} (MPa) | σ0 ratio | m {a.labels[0]} | m {a.labels[1]} "
         "| m ratio | paired σ ratio | σ0 within 3 % | σ0, m inside each other's interval |"),
         "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        L.append(f"| {r['size_class']} | {r['n']} | {r['sigma0_ref']:.2f} ({r['sigma0_ref_ci'][0]:.1f}-{r['sigma0_ref_ci'][1]:.1f}) "
                 f"| {r['sigma0_fast']:.2f} ({r['sigma0_fast_ci'][0]:.1f}-{r['sigma0_fast_ci'][1]:.1f}) | {r['sigma0_ratio']:.3f} "
                 f"| {r['m_ref']:.2f} ({r['m_ref_ci'][0]:.2f}-{r['m_ref_ci'][1]:.2f}) "
                 f"| {r['m_fast']:.2f} ({r['m_fast_ci'][0]:.2f}-{r['m_fast_ci'][1]:.2f}) | {r['m_ratio']:.3f} "
                 f"| {r['paired_sigma_ratio']:.3f} ({r['paired_sigma_ratio_ci'][0]:.3f}-{r['paired_sigma_ratio_ci'][1]:.3f}) "
                 f"| {'yes' if r['sigma0_within_tolerance'] else 'no'} | {'yes' if r['inside_each_other'] else 'no'} |")
    pool, null = report["pooled"], report["null_failure_rate"]
    L += ["", (f"**{'Equivalent' if report['passes'] else 'Not equivalent'}** by the test (every class within 3 % and "
              "inside each other's intervals)."), "",
          (f"All classes pooled ({pool['n']} grains): paired σ ratio {pool['paired_sigma_ratio']:.3f} "
           f"({pool['paired_sigma_ratio_ci'][0]:.3f}-{pool['paired_sigma_ratio_ci'][1]:.3f}), Wilcoxon signed-rank "
           f"p {pool['wilcoxon_p']:.2g}. Without any bias, at these grains and this path noise (each class's paired "
           f"log ratios centred, signs drawn at random, {null['draws']} draws), σ0 would miss 3 % in "
           + ", ".join(f"{k} {v:.1%}" for k, v in null["per_class"].items())
           + f" of draws, and in at least one class in **{null['any_class']:.1%}**: the test's false-failure rate."), ""]
    if modes:
        L += [("Failure modes (I / II / III; the same grains, classified alike in both: share; p: paired permutation "
               "test of equal counts, the two modes of a grain swapped at random):"), "",
              f"| class | n | {a.labels[0]} | {a.labels[1]} | same mode | p |", "|---|---|---|---|---|---|"]
        L += [f"| {m['size_class']} | {m['n']} | {' / '.join(map(str, m['ref']))} | {' / '.join(map(str, m['fast']))} "
              f"| {m['same_mode']:.2f} | {m['p_equal_counts']:.2f} |" for m in modes]
        L += [""]
    L += [
          "| campaign | crushes | mean steps | mean steps to peak | steps / steps to peak | crush wall time (h, summed) |",
          "|---|---|---|---|---|---|"]
    for label, c in report["cost"].items():
        L.append(f"| {label} | {c['crushes']} | {c['mean_steps']:.0f} | {c['mean_step_at_peak']:.0f} "
                 f"| {c['steps_over_steps_to_peak']:.2f} | {c['crush_hours']:.2f} |")
    L += ["", (f"Steps per crush, {a.labels[1]} / {a.labels[0]}: {c1['mean_steps'] / c0['mean_steps']:.3f}. Crush times "
              "are wall times, two at a time on the same machine; they are comparable only when the "
              "machine's load was.")]
    out = Path(a.results)
    out.mkdir(parents=True, exist_ok=True)
    write_record(out / f"{a.name}.json", report, default=float)
    write_page(out / f"{a.name}.md", "\n".join(L) + "\n")
    print("\n".join(L))
    return report


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
