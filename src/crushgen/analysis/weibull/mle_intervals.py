"""Maximum-likelihood Weibull fit of one sample of strengths, with confidence intervals of the
modulus and characteristic strength: bootstrap percentiles or the exact pivotal ones."""

from __future__ import annotations

import warnings

import numpy as np
from scipy import stats

from .likelihood import mle_rows
from .small_sample import m_bias_factor, pivotal_intervals
from .strengths import DroppedValues, WeibullFit, require_spread, validate_strengths

#: interval methods of :func:`mle_fit`
INTERVALS = ("percentile", "pivotal")


def percentile_interval(values: np.ndarray, ci: float) -> tuple[float, float]:
    """Equal-tailed percentile interval of ``values`` at confidence ``ci`` (NaNs ignored)."""
    q = 50.0 * (1.0 - ci)
    lo, hi = np.nanpercentile(values, [q, 100.0 - q])
    return float(lo), float(hi)


def _bootstrap(x: np.ndarray, n_boot: int, ci: float, seed) -> tuple[tuple, tuple]:
    """Percentile bootstrap CIs of ``(m, σ0)``; resamples without spread are skipped."""
    rng = np.random.default_rng(seed)
    m, s0 = mle_rows(x[rng.integers(0, x.size, size=(n_boot, x.size))])
    flat = int(np.isnan(m).sum())
    if flat:
        msg = f"{flat} of {n_boot} bootstrap resamples had all strengths equal and were skipped"
        warnings.warn(msg, DroppedValues, stacklevel=3)
    return percentile_interval(m, ci), percentile_interval(s0, ci)


def mle_fit(strengths, n_boot: int = 2000, ci: float = 0.95, seed=0, interval: str = "percentile") -> WeibullFit:
    """Maximum-likelihood Weibull fit with bootstrap percentile confidence intervals.

    The point estimate is ``scipy.stats.weibull_min.fit(x, floc=0)``; the
    ``n_boot`` resamples are solved together by :func:`weibull_mle`'s
    vectorised profile-likelihood solver (scipy's fit would take ~20 ms each).

    Parameters
    ----------
    strengths : array_like
        Crushing strengths (finite, positive, at least 3, not all equal).
    n_boot : int
        Number of bootstrap resamples (0 for no intervals).
    ci : float
        Confidence level of the intervals, in (0, 1).
    seed : int, numpy SeedSequence or Generator
        Seed of the resampling, for reproducible intervals.
    interval : {"percentile", "pivotal"}
        ``"percentile"``: nonparametric bootstrap percentiles (they misstate m's interval at small
        n); ``"pivotal"``: the exact intervals of :func:`pivotal_intervals` (``n_boot`` unused).

    Returns
    -------
    WeibullFit
        With ``m_ci``, ``sigma0_ci`` when ``n_boot > 0`` (or ``interval="pivotal"``), and
        ``m_unbiased`` = m̂ / E[m̂/m].
    """
    x = validate_strengths(strengths)
    require_spread(x)
    if not 0.0 < ci < 1.0:
        raise ValueError(f"ci must lie in (0, 1), got {ci}")
    if interval not in INTERVALS:
        raise ValueError(f"interval {interval!r}: valid: {', '.join(INTERVALS)}")
    m, _, s0 = stats.weibull_min.fit(x, floc=0)
    m_ci = s0_ci = None
    if interval == "pivotal":
        m_ci, s0_ci = pivotal_intervals(float(m), float(s0), x.size, ci)
    elif n_boot > 0:
        m_ci, s0_ci = _bootstrap(x, int(n_boot), ci, seed)
    return WeibullFit(
        m=float(m), sigma0=float(s0), r2=np.nan, n=x.size, method="mle", n_fit=x.size,
        m_ci=m_ci, sigma0_ci=s0_ci, ci=ci if m_ci else None, m_unbiased=float(m) / m_bias_factor(x.size),
    )
