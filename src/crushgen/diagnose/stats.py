"""The statistics a gap is measured in, with bootstrap replicates.

Per class: ``ln_sigma0``, ``m`` and ``inv_m`` = 1/m (Weibull maximum likelihood), ``mean`` (MPa)
and ``cv`` of the strengths, ``loc`` = mean(ln σ), ``ln_travel`` = mean ln(platen travel at the
peak force, m) and ``post_peak_drop`` = the mean share of the peak force lost just after it, when
the data record them, and the fractions of failure modes I-III when the data carry modes.  Across classes: ``alpha``, the size-effect exponent of σ0 ∝ d^-α over the class midpoints.

The attribution fits ln σ0 and 1/m of every class, and ln travel, the post-peak drop and the
fractions of modes I and III where both sides have them.  1/m in
place of m: a bootstrap resample of a few grains can draw near-equal strengths, whose m runs off
towards infinity (bootstrap se of m up to thousands at 6-20 grains); 1/m stays bounded near 0 and its
replicates are close to normal.

Weibull statistics (ln σ0, 1/m, m) are bias-corrected and their replicates drawn from their exact
sampling law under the fitted Weibull law (the pivots of :func:`~crushgen.analysis.weibull.pivot_draws`,
for the estimator in use and each side's own n).  The nonparametric bootstrap understates their
spread at small n (se of 1/m 0.87×, of ln σ0 0.91× at 8 grains), and the MLE of m is biased upwards
(+23 % at 8 grains, +4 % at 35): a gap between 20 simulated and 35 real grains would read that
difference in bias as a gap.  The other statistics are bootstrapped over grains, their spread
widened by √(n/(n-1)) (a resampled mean's variance is short by (n-1)/n).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..config import SIZE_CLASSES
from ..analysis.weibull import ROW_ESTIMATORS as ESTIMATORS, UnbiasedWeibull, ls_slopes, unbiased_rows
from ..studies.lab import MODES, MPA
from ..analysis.strength_data import StrengthData

MODE_STATS = tuple(f"mode_{m}" for m in MODES)
#: what the attribution always fits: the Weibull σ0 and 1/m of every class (the sample sd of ln σ
#: was tried and dropped: heavy tails, z variance 2.5 at 8-17 grains)
FIT_STATS = ("ln_sigma0", "inv_m")
#: fitted as well where both sides record them for the classes compared (mode fractions: two of the
#: three, the third is their complement)
OPTIONAL_FIT_STATS = ("ln_travel", "post_peak_drop", "mode_I", "mode_III")
#: fewest grains with a recorded value for a class's ln travel or post-peak drop
MIN_RECORDED = 3
EULER = 0.5772156649015329


def midpoint(size: str) -> float:
    lo, hi = SIZE_CLASSES[size]
    return 0.5 * (lo + hi) * 1e-3


#: the statistics of a Weibull law's parameters: corrected for bias, replicated from their exact law
WEIBULL_STATS = ("ln_sigma0", "inv_m", "m")


def sample_moments(x: np.ndarray) -> dict[str, np.ndarray]:
    """The statistics of each row of ``x`` (replicates × grains) that need no Weibull fit."""
    mean = x.mean(axis=1)
    return {"mean": mean / MPA, "cv": x.std(axis=1, ddof=1) / mean, "loc": np.log(x).mean(axis=1)}


def row_statistics(x: np.ndarray, estimator: str = "mle") -> dict[str, np.ndarray]:
    """Every class statistic of each row of ``x`` (replicates × grains); σ0 and m by ``estimator``."""
    m, s0 = ESTIMATORS[estimator](x)
    return {"ln_sigma0": np.log(s0), "m": m, "inv_m": 1.0 / m, **sample_moments(x)}


def unbiased(values: dict[str, np.ndarray], n: int, estimator: str = "mle") -> dict[str, np.ndarray]:
    """``values`` of :func:`row_statistics` for samples of ``n`` grains, the Weibull ones bias-corrected."""
    m, inv_m, ln_s0 = unbiased_rows(values["m"], values["inv_m"], values["ln_sigma0"], n, estimator)
    return {**values, "m": m, "inv_m": inv_m, "ln_sigma0": ln_s0}


def _summary_point(sigma0: float, m: float) -> dict[str, float]:
    """The statistics implied by a Weibull law (for data given as σ0, m, n)."""
    g1, g2 = math.gamma(1 + 1 / m), math.gamma(1 + 2 / m)
    return {
        "ln_sigma0": math.log(sigma0), "m": m, "inv_m": 1.0 / m, "mean": sigma0 * g1 / MPA,
        "cv": math.sqrt(g2 / g1**2 - 1),
        "loc": math.log(sigma0) - EULER / m,
    }


class ClassStatistics(NamedTuple):
    """One class's statistics: ``point`` values (Weibull ones bias-corrected), their ``replicates``,
    the Weibull statistics' uncorrected ``estimate`` (as fitted, or as published), and the degrees of
    freedom ``dof`` of each replicate variance (n − 1 for a mean over grains; see
    :func:`~crushgen.analysis.weibull.variance_dof` for the Weibull ones)."""

    point: dict[str, float]
    replicates: dict[str, np.ndarray]
    estimate: dict[str, float]
    dof: dict[str, float]
    #: the grains each statistic was computed from
    grains: dict[str, int]
    #: how σ0 and m were estimated
    estimator: str = "mle"


def widen(reps: np.ndarray, n: int) -> np.ndarray:
    """Bootstrap replicates of a mean-like statistic of ``n`` grains, their spread widened by
    √(n/(n-1)) so that their variance is the unbiased one."""
    centre = np.nanmean(reps)
    return centre + (reps - centre) * math.sqrt(n / (n - 1))


def class_statistics(data: StrengthData, size: str, n_boot: int, rng: np.random.Generator,
                     modes: bool = False, estimator: str = "mle") -> ClassStatistics:
    """Point values and ``n_boot`` replicates of every statistic of one class.

    A published summary's point values are its own σ0 and m, so ``estimator`` should be the one the
    publication used (``StrengthData.estimator``).  ln σ0, 1/m and m are bias-corrected for the
    estimator at the class's n, and replicated from their sampling law (see the module docstring)."""
    boot, idx = data.resample(size, n_boot, rng)
    # the Weibull statistics' replicates come from their sampling law below: no fit of each resample
    reps = sample_moments(boot)
    n = data.n(size)
    grains = dict.fromkeys(reps, n)
    if data.grains is not None:
        point = {k: float(v[0]) for k, v in row_statistics(data.strengths(size)[None, :], estimator).items()}
        reps = {k: widen(v, n) for k, v in reps.items()}
        sigma0, m = math.exp(point["ln_sigma0"]), point["m"]
    else:
        row = data.summary.loc[data.summary["size_class"] == size].iloc[0]
        sigma0, m = float(row.sigma0), float(row.m)
        point = _summary_point(sigma0, m)
    law = UnbiasedWeibull.from_estimate(m, sigma0, n, estimator)
    estimate = {k: point[k] for k in WEIBULL_STATS}
    point.update({k: getattr(law, k) for k in WEIBULL_STATS})
    reps.update(law.replicate(n_boot, rng))
    grains.update(dict.fromkeys(WEIBULL_STATS, n))
    # a grain without a recorded value is NaN: left out, not imputed
    travel, drop = data.travel(size), data.post_peak_drop(size)
    for key, values in (("ln_travel", None if travel is None else np.log(travel)), ("post_peak_drop", drop)):
        if values is not None and np.isfinite(values).sum() >= MIN_RECORDED:
            recorded = int(np.isfinite(values).sum())
            point[key] = float(np.nanmean(values))
            reps[key] = widen(np.nanmean(values[idx], axis=1), recorded)
            grains[key] = recorded
    if modes and data.has_modes:
        labels = data.modes(size)
        for mode, key in zip(MODES, MODE_STATS):
            hit = (labels == mode).astype(float)
            point[key] = float(hit.mean())
            reps[key] = widen(hit[idx].mean(axis=1), n)
            grains[key] = n
    # a mean over grains has n − 1, ln σ0 and 1/m the pivots' (m is only ever read on its exact null law)
    dof = {key: count - 1.0 for key, count in grains.items() if key not in WEIBULL_STATS}
    dof.update(law.dof)
    return ClassStatistics(point, reps, estimate, dof, grains, estimator)


def size_exponent(ln_sigma0: dict[str, np.ndarray | float]) -> np.ndarray | float:
    """α of σ0 ∝ d^-α by least squares over the classes (vectorised over replicates)."""
    sizes = list(ln_sigma0)
    ld = np.log([midpoint(s) for s in sizes])
    ls = np.stack([np.asarray(ln_sigma0[s], float) for s in sizes], axis=-1)
    alpha = -ls_slopes(ld, np.atleast_2d(ls))  # the size-effect fit's own slope, one per replicate
    return alpha if ls.ndim > 1 else float(alpha[0])


def statistics(data: StrengthData, sizes: list[str], n_boot: int = 1000, seed: int = 0, modes: bool = False,
               estimator: str = "mle") -> ClassStatistics:
    """Point values, replicates and estimates keyed by (statistic, class); ``alpha`` has class "all"."""
    rng = np.random.default_rng(seed)
    point, reps, estimate, dof, grains = {}, {}, {}, {}, {}
    for size in sizes:
        one = class_statistics(data, size, n_boot, rng, modes, estimator)
        for merged, part in zip((point, reps, estimate, dof, grains), one):
            merged.update({(k, size): v for k, v in part.items()})
    if len(sizes) >= 2:
        ln_s0 = {s: reps[("ln_sigma0", s)] for s in sizes}
        point[("alpha", "all")] = float(size_exponent({s: point[("ln_sigma0", s)] for s in sizes}))
        reps[("alpha", "all")] = size_exponent(ln_s0)
        # α is a weighted sum of the classes' ln σ0: each class's share of its variance, with its dof
        ld = np.log([midpoint(s) for s in sizes])
        share = (ld - ld.mean()) ** 2 * np.array([np.nanvar(ln_s0[s], ddof=1) for s in sizes])
        dof[("alpha", "all")] = satterthwaite(share, np.array([dof[("ln_sigma0", s)] for s in sizes]))
    return ClassStatistics(point, reps, estimate, dof, grains, estimator)


def satterthwaite(variances: np.ndarray, dofs: np.ndarray) -> float:
    """Welch-Satterthwaite degrees of freedom of a sum of independently estimated ``variances``."""
    variances, dofs = np.asarray(variances, float), np.asarray(dofs, float)
    denominator = float(np.sum(variances**2 / dofs))
    return float(np.sum(variances) ** 2 / denominator) if denominator > 0 else math.inf
