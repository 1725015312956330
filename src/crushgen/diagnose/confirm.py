"""Confirmation: re-simulate with the chosen effect and measure the gap that remains.

θ was fitted on some classes (``fit_sizes``); a fresh campaign (new seeds, so
neither the baseline's nor the signatures' grains) is run with the effect at θ
on every class, and the gap to the real data is measured again, not predicted.
The held-out classes show whether the shrinkage is physics or fitting.  The
remaining share of the gap is the ratio of the standardised squared gaps,
after / before, with a bootstrap interval over grains of all three data sets, next to the χ² test of
the gap before (a share of a gap that was only noise means nothing).

With ``free_level`` (the attribution fitted the strength level too), both campaigns are re-levelled
the way a calibration on the fitted classes would: their ln σ0 is shifted so that its mean gap over
the fitted classes is zero, and the gaps that remain, fitted and held out, are the shape's.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats as sps

from ..store import check_same_measure
from ..runs.sweep import run_sweep
from ..analysis.strength_data import StrengthData, from_sweep
from .effects import get_effects
from .gap import comparison_estimator
from .signatures import effect_spec, load_spec
from .stats import FIT_STATS, statistics


@dataclass
class Confirmation:
    effects: tuple[str, ...]
    theta: tuple[float, ...]
    sweep_dir: str
    fit_sizes: list[str]
    table: pd.DataFrame  # per class and statistic: gap before, after, their se
    summary: pd.DataFrame  # per group (fit / held out / all): remaining share and its CI
    levels: dict | None = None  # free level: the strength factor each campaign was re-levelled by


def relevel(sim: dict, real: dict, fit_sizes: list[str]) -> tuple[dict, object]:
    """``sim`` with ln σ0 shifted so that its mean gap to ``real`` over ``fit_sizes`` is zero.

    Works on point values and on bootstrap replicates alike; returns the shifted statistics and
    the shift (a float or an array of replicates).
    """
    shift = -sum(sim[("ln_sigma0", s)] - real[("ln_sigma0", s)] for s in fit_sizes) / len(fit_sizes)
    return {k: v + shift if k[0] == "ln_sigma0" else v for k, v in sim.items()}, shift


def remaining_share(before: dict, after: dict, real: dict, keys: list, se: np.ndarray) -> tuple[float, np.ndarray]:
    """Σ(after gap / se)² / Σ(before gap / se)² for point values (dict of floats) or replicates (arrays)."""
    num = sum(((after[k] - real[k]) / s) ** 2 for k, s in zip(keys, se))
    den = sum(((before[k] - real[k]) / s) ** 2 for k, s in zip(keys, se))
    return num / den


def confirm(baseline_dir: str | Path, real: StrengthData, effects: tuple[str, ...], theta: tuple[float, ...],
            root: str | Path, fit_sizes: list[str], grains: int | None = None, seed_offset: int = 1000,
            n_boot: int = 1000, workers: int = 2, free_level: bool = False, campaign: str = "confirm",
            **sweep_kw) -> Confirmation:
    """Crush a fresh campaign ``root/campaign`` with ``effects`` at ``theta`` and compare its gap with the
    baseline's."""
    spec = load_spec(baseline_dir)
    sizes = [s for s in spec.sizes if s in real.classes]
    new = spec
    for effect, t in zip(get_effects(list(effects)), theta):
        new = effect_spec(new, effect, t, grains=grains or spec.grains, seed=spec.seed + seed_offset)
    sweep_dir = Path(root) / campaign
    run_sweep(sweep_dir, new, workers=workers, **sweep_kw)
    before, after = from_sweep(baseline_dir), from_sweep(sweep_dir)
    check_same_measure(before.summary_version, after.summary_version, f"baseline {baseline_dir}",
                       f"confirmation campaign {sweep_dir}")
    estimator = comparison_estimator(real)
    bp, br, *_ = statistics(before, sizes, n_boot, 1, estimator=estimator)
    ap, ar, *_ = statistics(after, sizes, n_boot, 2, estimator=estimator)
    rp, rr, *_ = statistics(real, sizes, n_boot, 3, estimator=estimator)
    levels = None
    if free_level:
        (bp, lb), (ap, la) = relevel(bp, rp, fit_sizes), relevel(ap, rp, fit_sizes)
        br, ar = relevel(br, rr, fit_sizes)[0], relevel(ar, rr, fit_sizes)[0]
        levels = {"before": float(np.exp(lb)), "after": float(np.exp(la))}
    rows = []
    for size in sizes:
        for stat in FIT_STATS:
            k = (stat, size)
            rows.append({
                "size_class": size, "statistic": stat, "fitted_on": size in fit_sizes,
                "gap_before": bp[k] - rp[k], "se_before": float(np.nanstd(br[k] - rr[k], ddof=1)),
                "gap_after": ap[k] - rp[k], "se_after": float(np.nanstd(ar[k] - rr[k], ddof=1)),
            })
    table = pd.DataFrame(rows)
    groups = {"fitted": [s for s in sizes if s in fit_sizes], "held out": [s for s in sizes if s not in fit_sizes],
              "all": sizes}
    summary = []
    for name, group in groups.items():
        if not group:
            continue
        keys = [(stat, s) for s in group for stat in FIT_STATS]
        se = table.set_index(["statistic", "size_class"]).loc[keys, "se_before"].to_numpy()
        point = remaining_share(bp, ap, rp, keys, se)
        reps = remaining_share(br, ar, rr, keys, se)
        lo, hi = np.nanpercentile(reps, [2.5, 97.5])
        # a share of a gap that was noise to begin with means nothing: say whether there was one
        chi2_before = float(sum(((bp[k] - rp[k]) / e) ** 2 for k, e in zip(keys, se)))
        summary.append({"classes": name, "sizes": ", ".join(group), "remaining_share": float(point),
                        "ci_lo": float(lo), "ci_hi": float(hi), "chi2_before": chi2_before,
                        "p_before": float(sps.chi2.sf(chi2_before, len(keys)))})
    return Confirmation(tuple(effects), tuple(theta), str(sweep_dir), list(fit_sizes), table, pd.DataFrame(summary),
                        levels)
