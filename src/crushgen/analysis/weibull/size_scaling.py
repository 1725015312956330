"""Size effect on crushing strength: the power law ``σ0 = A d^(-α)`` fitted across size classes,
with its intervals, beside the weakest-link prediction ``α = 3/m``."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from .mle_intervals import percentile_interval
from .rank_regression import least_squares_line


@dataclass(frozen=True)
class SizeEffect:
    """Power law ``σ0 = A d^(-α)`` across size classes.

    Attributes
    ----------
    alpha : float
        Size-effect exponent from the log-log least squares.
    alpha_ci : tuple of float
        t-based interval from the regression's standard error (NaN with 2 classes).
    alpha_ci_boot : tuple of float or None
        Parametric-bootstrap interval, when per-class σ0 intervals were given.
    A : float
        Prefactor, in the units of σ0 with d in the units given.
    r2 : float
        R² of the log-log regression.
    n : int
        Number of size classes.
    m_mean : float or None
        Mean Weibull modulus of the classes, when given.
    alpha_weibull : float or None
        Weakest-link prediction ``3/m_mean`` (Eq. 15: ``Ps`` depends on
        ``(d/d0)^3 (σ/σ0)^m``, so ``σ0 ∝ d^(-3/m)``).
    alpha_weibull_ci : tuple of float or None
        Its parametric-bootstrap interval, when per-class m intervals were given.
    ci : float
        Confidence level of the intervals.
    """

    alpha: float
    alpha_ci: tuple[float, float]
    alpha_ci_boot: tuple[float, float] | None
    A: float
    r2: float
    n: int
    m_mean: float | None
    alpha_weibull: float | None
    alpha_weibull_ci: tuple[float, float] | None
    ci: float


def _positive_vector(name: str, v, n: int | None = None) -> np.ndarray:
    a = np.asarray(v, dtype=float).ravel()
    if n is not None and a.size != n:
        raise ValueError(f"{name} has {a.size} value(s), expected {n} (one per size class)")
    bad = ~(np.isfinite(a) & (a > 0))
    if bad.any():
        raise ValueError(
            f"{name} must be finite and positive; bad value(s) {a[bad].tolist()} at index {np.flatnonzero(bad).tolist()}"
        )
    return a


def _interval_array(name: str, v, n: int) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape != (n, 2):
        raise ValueError(f"{name} must hold one (low, high) pair per size class, shape ({n}, 2); got {a.shape}")
    _positive_vector(name, a)
    if np.any(a[:, 1] < a[:, 0]):
        raise ValueError(f"{name}: every interval needs low <= high")
    return a


def _lognormal_draws(rng, centre: np.ndarray, interval: np.ndarray, n_boot: int, ci: float) -> np.ndarray:
    """Draws ``exp(N(ln centre, s))`` with ``s`` from the width of the log interval."""
    z = stats.norm.ppf(0.5 + ci / 2.0)
    s = (np.log(interval[:, 1]) - np.log(interval[:, 0])) / (2.0 * z)
    return np.exp(np.log(centre) + s * rng.standard_normal((n_boot, centre.size)))


def ls_slopes(ld: np.ndarray, ls: np.ndarray) -> np.ndarray:
    """Least-squares slope of each row of ``ls`` on the common abscissa ``ld``."""
    dc = ld - ld.mean()
    return (ls - ls.mean(axis=1, keepdims=True)) @ dc / np.sum(dc**2)


def _t_interval(ld: np.ndarray, ls: np.ndarray, slope: float, intercept: float, ci: float) -> tuple[float, float]:
    dof = ld.size - 2
    if dof < 1:
        return (np.nan, np.nan)
    resid = ls - (slope * ld + intercept)
    se = np.sqrt(np.sum(resid**2) / dof / np.sum((ld - ld.mean()) ** 2))
    half = stats.t.ppf(0.5 + ci / 2.0, dof) * se
    return (-slope - half, -slope + half)


def size_effect(d, sigma0, sigma0_ci=None, m=None, m_ci=None, n_boot: int = 2000, ci: float = 0.95, seed=0) -> SizeEffect:
    """Fit ``σ0 = A d^(-α)`` across size classes and compare with weakest-link ``3/m``.

    Parameters
    ----------
    d : array_like
        Representative size of each class (e.g. the sieve mid-size), positive.
    sigma0 : array_like
        Characteristic strength of each class, positive.
    sigma0_ci : array_like of shape (n, 2), optional
        Per-class interval of σ0.  Enables a parametric bootstrap of α: each
        class's σ0 is drawn log-normally, centred (in logs) on its estimate with
        a log standard deviation of ``ln(high/low) / (2 z)``, and the log-log
        slope refitted for every draw.
    m : array_like, optional
        Weibull modulus of each class; gives ``alpha_weibull = 3/mean(m)``.
    m_ci : array_like of shape (n, 2), optional
        Per-class interval of m; gives the interval of ``alpha_weibull`` by
        the same log-normal parametric bootstrap.
    n_boot : int
        Number of parametric-bootstrap draws.
    ci : float
        Confidence level of every interval.
    seed : int, numpy SeedSequence or Generator
        Seed of the bootstrap.

    Returns
    -------
    SizeEffect
        ``alpha_ci`` is the regression's t interval (needs 3 classes; NaN with 2).
    """
    s0 = _positive_vector("sigma0", sigma0)
    n = s0.size
    dd = _positive_vector("d", d, n)
    if n < 2 or np.ptp(dd) == 0:
        raise ValueError(
            f"a size effect needs at least 2 size classes of different d, got {n} class(es)"
            f" with {np.unique(dd).size} distinct d"
        )
    ld, ls = np.log(dd), np.log(s0)
    slope, intercept, r2 = least_squares_line(ld, ls)
    rng = np.random.default_rng(seed)
    boot = None
    if sigma0_ci is not None:
        draws = _lognormal_draws(rng, s0, _interval_array("sigma0_ci", sigma0_ci, n), n_boot, ci)
        boot = percentile_interval(-ls_slopes(ld, np.log(draws)), ci)
    m_mean = aw = aw_ci = None
    if m is not None:
        mm = _positive_vector("m", m, n)
        m_mean, aw = float(mm.mean()), float(3.0 / mm.mean())
        if m_ci is not None:
            draws = _lognormal_draws(rng, mm, _interval_array("m_ci", m_ci, n), n_boot, ci)
            aw_ci = percentile_interval(3.0 / draws.mean(axis=1), ci)
    return SizeEffect(
        alpha=-slope, alpha_ci=_t_interval(ld, ls, slope, intercept, ci), alpha_ci_boot=boot,
        A=float(np.exp(intercept)), r2=r2, n=n, m_mean=m_mean, alpha_weibull=aw, alpha_weibull_ci=aw_ci, ci=ci,
    )
