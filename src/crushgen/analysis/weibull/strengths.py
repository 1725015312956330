"""Samples of crushing strength: the checks every Weibull fit applies, and the record a fit returns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIN_STRENGTHS = 3
MPA = 1e6


class DroppedValues(UserWarning):
    """Some input values could not be used and were left out of a fit."""


@dataclass(frozen=True)
class WeibullFit:
    """A two-parameter Weibull fit of crushing strengths.

    Attributes
    ----------
    m : float
        Weibull modulus (shape).
    sigma0 : float
        Characteristic strength (scale; 37 % of grains survive it), in the
        units of the input.
    r2 : float
        Coefficient of determination of the Weibull-plot regression (NaN for
        the maximum-likelihood fit, which makes no regression).
    n : int
        Number of strengths.
    method : str
        ``"linear/<estimator>"`` or ``"mle"``.
    n_fit : int
        Number of points the fit used (``n - 1`` for the ``"rank"`` estimator,
        whose ``Ps = 1`` point is dropped).
    m_ci, sigma0_ci : tuple of float or None
        Confidence intervals (MLE only): bootstrap percentiles or exact pivotal ones.
    ci : float or None
        Confidence level of the intervals.
    """

    m: float
    sigma0: float
    r2: float
    n: int
    method: str
    n_fit: int
    m_ci: tuple[float, float] | None = None
    sigma0_ci: tuple[float, float] | None = None
    ci: float | None = None
    #: the MLE's m divided by its small-sample bias E[m̂/m] (MLE only)
    m_unbiased: float | None = None


def validate_strengths(strengths) -> np.ndarray:
    """Return the strengths as a 1-D float array, or raise naming the bad values."""
    x = np.asarray(strengths, dtype=float).ravel()
    bad = ~np.isfinite(x)
    if bad.any():
        raise ValueError(
            f"strengths contain {bad.sum()} non-finite value(s) {x[bad].tolist()} at index {np.flatnonzero(bad).tolist()}"
        )
    bad = x <= 0
    if bad.any():
        raise ValueError(
            f"strengths must be positive; got {bad.sum()} value(s) <= 0: {x[bad].tolist()}"
            f" at index {np.flatnonzero(bad).tolist()}"
        )
    if x.size < MIN_STRENGTHS:
        raise ValueError(f"a Weibull fit needs at least {MIN_STRENGTHS} strengths, got {x.size}")
    return x


def require_spread(x: np.ndarray) -> None:
    """Raise if all strengths are equal."""
    # all-equal strengths have an infinite modulus: no finite fit exists
    if np.ptp(x) == 0:
        raise ValueError(f"all {x.size} strengths are equal ({x[0]:g}); the Weibull modulus is unbounded")
