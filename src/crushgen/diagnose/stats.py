"""The statistics a gap is measured in, with bootstrap replicates.

Per class: ``ln_sigma0``, ``m`` and ``inv_m`` = 1/m (Weibull maximum likelihood), ``mean`` (MPa)
and ``cv`` of the strengths, ``loc`` = mean(ln σ), ``ln_travel`` = mean ln(platen travel at the
peak force, m) when the data record it, and the fractions of failure modes I-III when the data carry
modes.  Across classes: ``alpha``, the size-effect exponent of σ0 ∝ d^-α over the class midpoints.

The attribution fits ln σ0 and 1/m of every class, and ln travel where both sides have it.  1/m in
place of m: a bootstrap resample of a few grains can draw near-equal strengths, whose m runs off
towards infinity (bootstrap se of m up to thousands at 6-20 grains); 1/m stays bounded near 0 and its
replicates are close to normal.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import SIZE_CLASSES
from ..analysis.weibull import ls_slopes, mle_rows, rank_fit_rows
from ..analysis.lab import MODES, MPA
from .data import StrengthData

MODE_STATS = tuple(f"mode_{m}" for m in MODES)
#: what the attribution always fits: the Weibull σ0 and 1/m of every class (the sample sd of ln σ
#: was tried and dropped: heavy tails, z variance 2.5 at 8-17 grains)
FIT_STATS = ("ln_sigma0", "inv_m")
#: fitted as well where both sides record it for the classes compared
OPTIONAL_FIT_STATS = ("ln_travel",)
#: fewest grains with a recorded travel for a class's ln travel
MIN_TRAVELS = 3
EULER = 0.5772156649015329


def midpoint(size: str) -> float:
    lo, hi = SIZE_CLASSES[size]
    return 0.5 * (lo + hi) * 1e-3


#: how σ0 and m are estimated: maximum likelihood, or the study's least squares on Ps = i/N
ESTIMATORS = {"mle": mle_rows, "rank": rank_fit_rows}


def row_statistics(x: np.ndarray, estimator: str = "mle") -> dict[str, np.ndarray]:
    """Every class statistic of each row of ``x`` (replicates × grains); σ0 and m by ``estimator``."""
    m, s0 = ESTIMATORS[estimator](x)
    ln = np.log(x)
    mean = x.mean(axis=1)
    return {
        "ln_sigma0": np.log(s0), "m": m, "inv_m": 1.0 / m, "mean": mean / MPA,
        "cv": x.std(axis=1, ddof=1) / mean, "loc": ln.mean(axis=1),
    }


def _summary_point(sigma0: float, m: float) -> dict[str, float]:
    """The statistics implied by a Weibull law (for data given as σ0, m, n)."""
    g1, g2 = math.gamma(1 + 1 / m), math.gamma(1 + 2 / m)
    return {
        "ln_sigma0": math.log(sigma0), "m": m, "inv_m": 1.0 / m, "mean": sigma0 * g1 / MPA,
        "cv": math.sqrt(g2 / g1**2 - 1),
        "loc": math.log(sigma0) - EULER / m,
    }


def class_statistics(data: StrengthData, size: str, n_boot: int, rng: np.random.Generator,
                     modes: bool = False, estimator: str = "mle") -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Point values and ``n_boot`` bootstrap replicates of every statistic of one class.

    A published summary's point values are its own σ0 and m, so ``estimator`` should be the one the
    publication used (``StrengthData.estimator``); its replicates re-estimate them the same way."""
    boot, idx = data.resample(size, n_boot, rng)
    reps = row_statistics(boot, estimator)
    if data.grains is not None:
        point = {k: float(v[0]) for k, v in row_statistics(data.strengths(size)[None, :], estimator).items()}
    else:
        row = data.summary.loc[data.summary["size_class"] == size].iloc[0]
        point = _summary_point(float(row.sigma0), float(row.m))
    travel = data.travel(size)
    if travel is not None and np.isfinite(travel).sum() >= MIN_TRAVELS:
        ln_t = np.log(travel)  # a grain without a recorded travel is NaN: left out, not imputed
        point["ln_travel"] = float(np.nanmean(ln_t))
        reps["ln_travel"] = np.nanmean(ln_t[idx], axis=1)
    if modes and data.has_modes:
        labels = data.modes(size)
        for mode, key in zip(MODES, MODE_STATS):
            hit = (labels == mode).astype(float)
            point[key] = float(hit.mean())
            reps[key] = hit[idx].mean(axis=1)
    return point, reps


def size_exponent(ln_sigma0: dict[str, np.ndarray | float]) -> np.ndarray | float:
    """α of σ0 ∝ d^-α by least squares over the classes (vectorised over replicates)."""
    sizes = list(ln_sigma0)
    ld = np.log([midpoint(s) for s in sizes])
    ls = np.stack([np.asarray(ln_sigma0[s], float) for s in sizes], axis=-1)
    alpha = -ls_slopes(ld, np.atleast_2d(ls))  # the size-effect fit's own slope, one per replicate
    return alpha if ls.ndim > 1 else float(alpha[0])


def statistics(data: StrengthData, sizes: list[str], n_boot: int = 1000, seed: int = 0, modes: bool = False,
               estimator: str = "mle") -> tuple[dict[tuple[str, str], float], dict[tuple[str, str], np.ndarray]]:
    """Point values and replicates keyed by (statistic, class); ``alpha`` has class "all"."""
    rng = np.random.default_rng(seed)
    point, reps = {}, {}
    for size in sizes:
        p, r = class_statistics(data, size, n_boot, rng, modes, estimator)
        point.update({(k, size): v for k, v in p.items()})
        reps.update({(k, size): v for k, v in r.items()})
    if len(sizes) >= 2:
        point[("alpha", "all")] = float(size_exponent({s: point[("ln_sigma0", s)] for s in sizes}))
        reps[("alpha", "all")] = size_exponent({s: reps[("ln_sigma0", s)] for s in sizes})
    return point, reps
