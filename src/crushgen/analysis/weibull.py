"""Weibull statistics of particle crushing strength (Qiu et al., Eqs. 15-17 and 23).

Survival probability convention
-------------------------------
The study's Eq. 16 is ``Ps = i/N`` with ``i`` the number of grains that survive
a given stress.  Here a grain is taken to survive every stress up to and
including its own strength, so for the value ``σ`` of a grain

    i(σ) = number of grains with strength >= σ,

which, for strengths sorted ascending with rank ``k = 1..N``, is the rank
counted from the top, ``i = N - k + 1``.  The ``"rank"`` estimator (the study's)
is then ``Ps = i/N``: from 1 for the weakest grain down to 1/N for the
strongest.  Every point is finite except the weakest, whose ``Ps = 1`` gives
``ln ln(1/Ps) = -inf``; :func:`linear_fit` drops it (and only it) from the
least-squares fit and reports the number of points used in ``n_fit``.
(Counting only grains *strictly* above ``σ`` would give ``(N-1)/N .. 0``
instead, and the strongest grain would be the infinite point.)

Two plotting-position estimators keep all points finite: ``"median"`` (Hazen)
``Ps = (i - 0.5)/N`` and ``"mean"`` ``Ps = i/(N + 1)``.

Tied strengths all get the ``i`` of the definition above (every tied grain
counts as a survivor), hence the same ``Ps``.

The maximum-likelihood fit (:func:`mle_fit`) uses no plotting position at all.
"""

from __future__ import annotations

import functools
import math
import warnings
import zlib
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import special, stats

from ..config import SIZE_CLASSES

ESTIMATORS = ("rank", "median", "mean")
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


# --------------------------------------------------------------------------- input


def _validate(strengths) -> np.ndarray:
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


def _require_spread(x: np.ndarray) -> None:
    # all-equal strengths have an infinite modulus: no finite fit exists
    if np.ptp(x) == 0:
        raise ValueError(f"all {x.size} strengths are equal ({x[0]:g}); the Weibull modulus is unbounded")


def _check_estimator(estimator: str) -> None:
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; valid options: {', '.join(ESTIMATORS)}")


# --------------------------------------------------------------- survival probability


def survival_probability(strengths, estimator: str = "rank") -> tuple[np.ndarray, np.ndarray]:
    """Empirical survival probability of each grain (the study's Eq. 16).

    Parameters
    ----------
    strengths : array_like
        Crushing strengths (finite, positive, at least 3).
    estimator : {"rank", "median", "mean"}
        With ``i`` the number of grains whose strength is >= the grain's own
        (see the module docstring): ``"rank"`` ``i/N`` (the study's),
        ``"median"`` ``(i - 0.5)/N`` (Hazen), ``"mean"`` ``i/(N + 1)``.

    Returns
    -------
    sigma : ndarray
        Strengths sorted ascending.
    ps : ndarray
        Survival probability of each sorted strength (non-increasing; equal
        for tied strengths).
    """
    _check_estimator(estimator)
    x = np.sort(_validate(strengths))
    n = x.size
    # number of grains with strength >= x[k]; ties share the largest count
    i = n - np.searchsorted(x, x, side="left")
    ps = {"rank": i / n, "median": (i - 0.5) / n, "mean": i / (n + 1)}[estimator]
    return x, ps


# ------------------------------------------------------------------------ linear fit


def _line(xv: np.ndarray, yv: np.ndarray) -> tuple[float, float, float]:
    """Least-squares slope, intercept and R² of ``y`` on ``x``."""
    slope, intercept = np.polyfit(xv, yv, 1)
    resid = yv - (slope * xv + intercept)
    ss_tot = np.sum((yv - yv.mean()) ** 2)
    r2 = 1.0 - np.sum(resid**2) / ss_tot if ss_tot > 0 else np.nan
    return float(slope), float(intercept), float(r2)


def linear_fit(strengths, estimator: str = "rank") -> WeibullFit:
    """Weibull modulus and characteristic strength from the Weibull plot (Eq. 17).

    Least squares of ``ln ln(1/Ps)`` on ``ln σ``: the slope is ``m`` and the
    intercept ``-m ln σ0``.  Points with an infinite ordinate (the ``Ps = 1``
    point of the ``"rank"`` estimator) are left out.

    Parameters
    ----------
    strengths : array_like
        Crushing strengths (finite, positive, at least 3, not all equal).
    estimator : {"rank", "median", "mean"}
        Survival-probability estimator, see :func:`survival_probability`.

    Returns
    -------
    WeibullFit
    """
    sigma, ps = survival_probability(strengths, estimator)
    _require_spread(sigma)
    xv = np.log(sigma)
    with np.errstate(divide="ignore"):
        yv = np.log(np.log(1.0 / ps))
    keep = np.isfinite(yv)
    if keep.sum() < 2 or np.ptp(xv[keep]) == 0:
        raise ValueError(
            "fewer than 2 distinct strengths remain once the Ps = 1 point is dropped; use estimator='median' or 'mean'"
        )
    m, b, r2 = _line(xv[keep], yv[keep])
    return WeibullFit(
        m=m, sigma0=float(np.exp(-b / m)), r2=r2, n=sigma.size, method=f"linear/{estimator}", n_fit=int(keep.sum())
    )


# --------------------------------------------------------------------------- MLE


def _profile(m: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shape-profile score ``1/m - Σ w y`` and its derivative, rows of centred log data.

    With ``y = ln x - mean(ln x)`` the MLE equation
    ``1/m + mean(ln x) - Σ x^m ln x / Σ x^m = 0`` becomes
    ``1/m - Σ w y = 0`` with weights ``w ∝ exp(m y)``, which is free of overflow.
    """
    z = m[:, None] * y
    w = np.exp(z - z.max(axis=1, keepdims=True))
    w /= w.sum(axis=1, keepdims=True)
    mean_w = np.sum(w * y, axis=1)
    var_w = np.sum(w * y**2, axis=1) - mean_w**2
    return 1.0 / m - mean_w, -1.0 / m**2 - var_w


def _solve_shape(y: np.ndarray, tol: float = 1e-10, max_iter: int = 200) -> np.ndarray:
    """Root of the profile score for each row, safeguarded Newton (vectorised).

    The score falls strictly from +inf (m -> 0) to ``-max(y) < 0``, so the
    root is unique; a bracket [lo, hi] is kept and Newton steps that leave it
    are replaced by bisection (or doubling while no upper bound is known).
    """
    sd = y.std(axis=1)
    m = np.pi / (np.sqrt(6.0) * sd)  # moments of ln x (a Gumbel variable) as a start
    lo, hi = np.zeros_like(m), np.full_like(m, np.inf)
    for _ in range(max_iter):
        g, dg = _profile(m, y)
        lo = np.where(g > 0, m, lo)
        hi = np.where(g < 0, m, hi)
        new = m - g / dg
        # inclusive: at convergence the step lands on the bracket end it came from
        outside = ~((new >= lo) & (new <= hi))
        new = np.where(outside, np.where(np.isfinite(hi), 0.5 * (lo + hi), 2.0 * m), new)
        done = np.abs(new - m) <= tol * m
        m = new
        if done.all():
            break
    return m


def mle_rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shape and scale MLE of each row of ``x`` (NaN for rows without spread)."""
    lx = np.log(x)
    mean_lx = lx.mean(axis=1)
    y = lx - mean_lx[:, None]
    flat = np.ptp(y, axis=1) == 0
    # rows without spread have no finite root: solve a placeholder, discard the result
    y_safe = np.where(flat[:, None], np.linspace(-1.0, 1.0, x.shape[1]), y)
    m = _solve_shape(y_safe)
    # σ0 = (mean x^m)^(1/m), in logs
    log_s0 = mean_lx + (special.logsumexp(m[:, None] * y_safe, axis=1) - np.log(x.shape[1])) / m
    m[flat], log_s0[flat] = np.nan, np.nan
    return m, np.exp(log_s0)


def rank_fit_rows(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The study's estimator on each row of ``x``: shape and scale of the least-squares line of
    ``ln ln(1/Ps)`` on ``ln σ`` with ``Ps = i/N`` (:func:`linear_fit` with ``"rank"``, vectorised over
    rows; the ``Ps = 1`` points are left out).  NaN for rows with fewer than 2 distinct values left."""
    xs = np.sort(np.asarray(x, float), axis=1)
    n = xs.shape[1]
    # i = grains with strength >= the value: N minus the first position of that value (ties share it)
    pos = np.broadcast_to(np.arange(n), xs.shape)
    new_value = np.ones_like(xs, dtype=bool)
    new_value[:, 1:] = xs[:, 1:] != xs[:, :-1]
    first = np.maximum.accumulate(np.where(new_value, pos, 0), axis=1)
    ps = (n - first) / n
    use = ps < 1.0
    with np.errstate(divide="ignore"):
        lx, ly = np.log(xs), np.log(np.log(1.0 / np.where(use, ps, 0.5)))
    k = use.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mx = np.where(use, lx, 0.0).sum(axis=1) / k
        my = np.where(use, ly, 0.0).sum(axis=1) / k
        dx = np.where(use, lx - mx[:, None], 0.0)
        sxx = (dx**2).sum(axis=1)
        m = (dx * np.where(use, ly - my[:, None], 0.0)).sum(axis=1) / sxx
        log_s0 = mx - my / m
    bad = (k < 2) | ~(sxx > 0)
    m, log_s0 = np.where(bad, np.nan, m), np.where(bad, np.nan, log_s0)
    return m, np.exp(log_s0)


def weibull_mle(strengths) -> tuple[float, float]:
    """Two-parameter Weibull MLE ``(m, σ0)`` from the profile-likelihood equation.

    The same solver as the bootstrap of :func:`mle_fit`; it agrees with
    ``scipy.stats.weibull_min.fit(x, floc=0)`` to that optimiser's tolerance.

    Parameters
    ----------
    strengths : array_like
        Crushing strengths (finite, positive, at least 3, not all equal).

    Returns
    -------
    m, sigma0 : float
    """
    x = _validate(strengths)
    _require_spread(x)
    m, s0 = mle_rows(x[None, :])
    return float(m[0]), float(s0[0])


def _percentile_ci(values: np.ndarray, ci: float) -> tuple[float, float]:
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
    return _percentile_ci(m, ci), _percentile_ci(s0, ci)


#: replicates of the pivots' distributions (per sample size, computed once): their quantiles are then
#: good to about 1 % at the 2.5 % tails
PIVOT_REPLICATES = 40_000


#: estimators of (m, σ0) from rows of strengths: maximum likelihood, or the study's least squares
ROW_ESTIMATORS = {"mle": mle_rows, "rank": rank_fit_rows}


@functools.lru_cache(maxsize=64)
def pivot_draws(n: int, estimator: str = "mle", replicates: int = PIVOT_REPLICATES) -> tuple[np.ndarray, np.ndarray]:
    """Joint draws of the two pivots ``R = m̂/m`` and ``W = m̂ ln(σ̂0/σ0)`` for ``n`` strengths.

    Both estimators (maximum likelihood and least squares on Ps = i/N) are equivariant under
    σ → a σ^b, so these pivots have distributions that depend on ``n`` only, not on the true ``m`` and
    ``σ0`` (Thoman, Bain and Antle, 1969): drawn once from the standard law, they give exact intervals,
    the estimators' biases and their sampling laws at any sample size.  Row j of both arrays comes from
    the same sample; a fixed seed per ``n``, the same samples for both estimators.
    """
    if n < 3:
        raise ValueError(f"the Weibull pivots need at least 3 strengths, got {n}")
    if estimator not in ROW_ESTIMATORS:
        raise ValueError(f"estimator {estimator!r}: valid: {', '.join(ROW_ESTIMATORS)}")
    rng = np.random.default_rng(np.random.SeedSequence([0x57E1B, n]))
    x = rng.weibull(1.0, size=(replicates, n))
    m, s0 = ROW_ESTIMATORS[estimator](x)
    keep = np.isfinite(m) & (m > 0)
    return m[keep], m[keep] * np.log(s0[keep])


def weibull_pivots(n: int, replicates: int = PIVOT_REPLICATES) -> tuple[np.ndarray, np.ndarray]:
    """The MLE's pivots ``m̂/m`` and ``m̂ ln(σ̂0/σ0)`` (:func:`pivot_draws`), each sorted."""
    ratio, w = pivot_draws(n, "mle", replicates)
    return np.sort(ratio), np.sort(w)


@functools.lru_cache(maxsize=128)
def bias_constants(n: int, estimator: str = "mle") -> tuple[float, float, float]:
    """E[R], E[1/R] and E[W/R] of the pivots of :func:`pivot_draws` (R = m̂/m, W = m̂ ln(σ̂0/σ0)):
    E[m̂] = m E[R], E[1/m̂] = E[1/R]/m and E[ln σ̂0] = ln σ0 + E[W/R]/m."""
    ratio, w = pivot_draws(n, estimator)
    return float(ratio.mean()), float(np.mean(1.0 / ratio)), float(np.mean(w / ratio))


@functools.lru_cache(maxsize=128)
def variance_dof(n: int, estimator: str = "mle") -> float:
    """Satterthwaite degrees of freedom of the estimated variance of ln σ0 and 1/m at ``n`` strengths.

    Their replicates' spread is proportional to the fitted 1/m, so the estimated variance
    is itself random, as a sample variance is; matching its first two moments to a scaled χ²
    (ν = 2 E[v]² / Var[v], from the pivots) gives the ν of a Student-t reference for the gap's z:
    about 0.8 n for the MLE (5 at 8 grains, 27 at 35), fewer for least squares."""
    v = pivot_draws(n, estimator)[0] ** -2.0
    return float(2.0 * v.mean() ** 2 / v.var())


def unbiased_rows(m_hat, inv_m_hat, ln_sigma0_hat, n: int, estimator: str = "mle") -> tuple:
    """Bias-corrected (m, 1/m, ln σ0) from estimates of ``n`` strengths (arrays or floats alike)."""
    mean_r, mean_inv_r, mean_wr = bias_constants(n, estimator)
    inv_m = np.asarray(inv_m_hat) / mean_inv_r
    return np.asarray(m_hat) / mean_r, inv_m, np.asarray(ln_sigma0_hat) - mean_wr * inv_m


@dataclass(frozen=True)
class UnbiasedWeibull:
    """Bias-corrected Weibull parameters of one sample, with their exact sampling law.

    ``inv_m`` is unbiased for 1/m and ``ln_sigma0`` for ln σ0 (to the pivots' Monte-Carlo error),
    ``m`` = m̂ / E[m̂/m]; ``replicate`` draws the corrected estimates as a sample of the same size
    from the fitted law would give them (a parametric bootstrap, without re-fitting)."""

    m: float
    inv_m: float
    ln_sigma0: float
    n: int
    estimator: str

    @classmethod
    def from_estimate(cls, m_hat: float, sigma0_hat: float, n: int, estimator: str = "mle") -> "UnbiasedWeibull":
        m, inv_m, ln_s0 = unbiased_rows(m_hat, 1.0 / m_hat, math.log(sigma0_hat), n, estimator)
        return cls(m=float(m), inv_m=float(inv_m), ln_sigma0=float(ln_s0), n=n, estimator=estimator)

    @property
    def dof(self) -> dict[str, float]:
        """Degrees of freedom of the variance of the ``ln_sigma0`` and ``inv_m`` replicates
        (:func:`variance_dof`)."""
        dof = variance_dof(self.n, self.estimator)
        return {"ln_sigma0": dof, "inv_m": dof}

    def replicate(self, size: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
        """``size`` draws of the corrected (``ln_sigma0``, ``inv_m``, ``m``) under the fitted law."""
        ratio, w = pivot_draws(self.n, self.estimator)
        j = rng.integers(0, ratio.size, size=size)
        inv_r, w_r = 1.0 / ratio, w / ratio
        inv_m = self.inv_m * inv_r[j] / inv_r.mean()
        return {"inv_m": inv_m, "m": self.m * ratio[j] / ratio.mean(),
                "ln_sigma0": self.ln_sigma0 + self.inv_m * w_r[j] - w_r.mean() * inv_m}


def m_bias_factor(n: int) -> float:
    """E[m̂/m] for ``n`` strengths: the MLE's upward bias (about 1.23 at n = 8, 1.04 at n = 35)."""
    return float(weibull_pivots(n)[0].mean())


def pivotal_intervals(m_hat: float, sigma0_hat: float, n: int, ci: float = 0.95) -> tuple[tuple, tuple]:
    """Exact confidence intervals of ``m`` and ``σ0`` from the MLE pivots (see :func:`weibull_pivots`)."""
    ratio, w = weibull_pivots(n)
    q = [0.5 * (1.0 - ci), 0.5 * (1.0 + ci)]
    r_lo, r_hi = np.quantile(ratio, q)
    w_lo, w_hi = np.quantile(w, q)
    m_ci = (m_hat / r_hi, m_hat / r_lo)
    s0_ci = (sigma0_hat * math.exp(-w_hi / m_hat), sigma0_hat * math.exp(-w_lo / m_hat))
    return (float(m_ci[0]), float(m_ci[1])), (float(s0_ci[0]), float(s0_ci[1]))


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
    x = _validate(strengths)
    _require_spread(x)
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


#: interval methods of :func:`mle_fit`
INTERVALS = ("percentile", "pivotal")


# -------------------------------------------------------------------- size effect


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
    slope, intercept, r2 = _line(ld, ls)
    rng = np.random.default_rng(seed)
    boot = None
    if sigma0_ci is not None:
        draws = _lognormal_draws(rng, s0, _interval_array("sigma0_ci", sigma0_ci, n), n_boot, ci)
        boot = _percentile_ci(-ls_slopes(ld, np.log(draws)), ci)
    m_mean = aw = aw_ci = None
    if m is not None:
        mm = _positive_vector("m", m, n)
        m_mean, aw = float(mm.mean()), float(3.0 / mm.mean())
        if m_ci is not None:
            draws = _lognormal_draws(rng, mm, _interval_array("m_ci", m_ci, n), n_boot, ci)
            aw_ci = _percentile_ci(3.0 / draws.mean(axis=1), ci)
    return SizeEffect(
        alpha=-slope, alpha_ci=_t_interval(ld, ls, slope, intercept, ci), alpha_ci_boot=boot,
        A=float(np.exp(intercept)), r2=r2, n=n, m_mean=m_mean, alpha_weibull=aw, alpha_weibull_ci=aw_ci, ci=ci,
    )


# -------------------------------------------------------------------------- Eq. 23


@dataclass(frozen=True)
class Eq23Fit:
    """Fit of the study's Eq. 23, ``σ = k3 (1 + (k1 - 1)/(1 + Ψ)) = k3 (1 + (k1 - 1) x)``.

    ``x = p_h/p = 1/(1 + Ψ)`` is the strong bonds' share of the bonds broken before the peak: the
    same equation, linear in x, and defined for the grains with Ψ = ∞ (no strong bond broken,
    x = 0) that a fit in Ψ has to drop.

    Attributes
    ----------
    k1, k3 : float
        ``k1 = a_h/a_w`` (dimensionless), ``k3 = a_w k2 p`` (units of σ).
    k1_se, k3_se : float
        Standard errors (least squares; k1's by the delta method).
    r2 : float
        Coefficient of determination.
    n : int
        Number of points used.
    n_dropped : int
        Points left out for a non-finite σ or x.
    """

    k1: float
    k3: float
    k1_se: float
    k3_se: float
    r2: float
    n: int
    n_dropped: int


def _finite_pairs(sigma, x) -> tuple[np.ndarray, np.ndarray, int]:
    s, p = np.asarray(sigma, dtype=float).ravel(), np.asarray(x, dtype=float).ravel()
    if s.size != p.size:
        raise ValueError(f"sigma and x differ in length ({s.size} and {p.size})")
    keep = np.isfinite(s) & np.isfinite(p)
    dropped = int((~keep).sum())
    if dropped:
        msg = f"eq23_fit: dropped {dropped} of {s.size} point(s) with non-finite sigma or x"
        warnings.warn(msg, DroppedValues, stacklevel=3)
    s, p = s[keep], p[keep]
    if np.any((p < 0) | (p > 1)):
        raise ValueError(f"x = p_h/p is a share between 0 and 1; got {p[(p < 0) | (p > 1)].tolist()}")
    if s.size < 3:
        raise ValueError(f"eq23_fit needs at least 3 finite (sigma, x) points, got {s.size}")
    if np.ptp(p) == 0:
        raise ValueError("eq23_fit needs at least two different x = p_h/p")
    return s, p, dropped


def strong_share(psi) -> np.ndarray:
    """x = p_h/p = 1/(1 + Ψ) from the damage ratio Ψ = p_w/p_h (Ψ = ∞ gives 0)."""
    return 1.0 / (1.0 + np.asarray(psi, dtype=float))


def eq23_fit(sigma, x) -> Eq23Fit:
    """Fit the study's Eq. 23 to crushing strength against the strong bonds' share of the breaks.

    Parameters
    ----------
    sigma : array_like
        Crushing strength of each grain (or class mean).
    x : array_like
        ``p_h/p`` at the peak force (:func:`strong_share` converts Ψ).  Non-finite values (no
        bond broken before the peak) are dropped with a :class:`DroppedValues` warning.

    Returns
    -------
    Eq23Fit
    """
    s, p, dropped = _finite_pairs(sigma, x)
    line = stats.linregress(p, s)  # σ = k3 + k3 (k1 - 1) x
    k3, slope = float(line.intercept), float(line.slope)
    k1 = 1.0 + slope / k3
    # covariance of (intercept, slope) of a straight-line fit
    resid = s - (k3 + slope * p)
    dof = max(s.size - 2, 1)
    s2 = float(resid @ resid) / dof
    sxx = float(((p - p.mean()) ** 2).sum())
    var_b, var_a = s2 / sxx, s2 * (1.0 / s.size + p.mean() ** 2 / sxx)
    cov_ab = -p.mean() * s2 / sxx
    grad = np.array([-slope / k3**2, 1.0 / k3])  # d k1 / d(intercept, slope)
    k1_var = grad @ np.array([[var_a, cov_ab], [cov_ab, var_b]]) @ grad
    return Eq23Fit(
        k1=k1, k3=k3, k1_se=float(np.sqrt(k1_var)), k3_se=float(np.sqrt(var_a)),
        r2=float(line.rvalue**2), n=s.size, n_dropped=dropped,
    )


# -------------------------------------------------------------------- class table

_FIT_COLUMNS = [
    "m_lin", "sigma0_lin_mpa", "r2_lin",
    "m_mle", "m_mle_lo", "m_mle_hi", "sigma0_mle_mpa", "sigma0_mle_lo_mpa", "sigma0_mle_hi_mpa", "m_mle_unbiased",
]


def _class_order(labels) -> list:
    """Sieve classes in their size order first, any other label after, as found."""
    present = list(labels)
    known = [c for c in SIZE_CLASSES if c in present]
    return known + [c for c in present if c not in SIZE_CLASSES]


def _fit_columns(x: np.ndarray, n_boot: int, seed) -> dict:
    lin = linear_fit(x, "rank")
    # exact intervals: percentile bootstraps misstate m's at the laboratory's sample sizes
    mle = mle_fit(x, n_boot=n_boot, seed=seed, interval="pivotal" if n_boot > 0 else "percentile")
    (m_lo, m_hi), (s_lo, s_hi) = mle.m_ci or (np.nan, np.nan), mle.sigma0_ci or (np.nan, np.nan)
    return dict(zip(_FIT_COLUMNS, [
        lin.m, lin.sigma0 / MPA, lin.r2,
        mle.m, m_lo, m_hi, mle.sigma0 / MPA, s_lo / MPA, s_hi / MPA, mle.m_unbiased,
    ]))


def _class_row(label, values: np.ndarray, n_boot: int, seed) -> dict:
    valid = np.isfinite(values) & (values > 0)
    x, dropped = values[valid], int((~valid).sum())
    notes = [f"{dropped} non-finite or non-positive strength(s) left out"] if dropped else []
    row = {"size_class": label, "n": x.size, "n_invalid": dropped,
           "mean_mpa": x.mean() / MPA if x.size else np.nan,
           "sd_mpa": x.std(ddof=1) / MPA if x.size > 1 else np.nan}
    row.update(dict.fromkeys(_FIT_COLUMNS, np.nan))
    if x.size < MIN_STRENGTHS:
        notes.append(f"only {x.size} valid strength(s); a Weibull fit needs at least {MIN_STRENGTHS}")
    else:
        try:
            row.update(_fit_columns(x, n_boot, seed))
        except ValueError as exc:  # e.g. all strengths equal: report, do not crash
            notes.append(str(exc))
    row["note"] = "; ".join(notes)
    return row


def class_table(
    results: pd.DataFrame, strength: str = "sigma", by: str = "size_class", n_boot: int = 2000, seed: int = 0
) -> pd.DataFrame:
    """Per-class Weibull statistics of a results table (the study's Table 3).

    Parameters
    ----------
    results : pandas.DataFrame
        One row per crushed grain, strengths in Pa.
    strength : str
        Column of the strengths.
    by : str
        Column of the class labels.
    n_boot : int
        0 for no intervals; else the MLE's intervals are the exact pivotal ones
        (:func:`pivotal_intervals`; ``n_boot`` itself is then unused).
    seed : int
        Base seed of each class (derived from it and the class label).

    Returns
    -------
    pandas.DataFrame
        One row per class, sieve classes in size order: ``n`` (valid
        strengths), ``n_invalid``, ``mean_mpa``, ``sd_mpa``, the linear fit
        (``"rank"`` estimator) ``m_lin``, ``sigma0_lin_mpa``, ``r2_lin``, the
        MLE ``m_mle``, ``sigma0_mle_mpa`` with exact pivotal 95 % limits
        (``*_lo``, ``*_hi``), ``m_mle_unbiased`` = m̂ / E[m̂/m], and a ``note`` saying why a fit is missing or
        which values were left out (empty otherwise).
    """
    missing = [c for c in (strength, by) if c not in results.columns]
    if missing:
        raise KeyError(f"results table has no column(s) {missing}; columns are {list(results.columns)}")
    groups = {k: g[strength].to_numpy(dtype=float) for k, g in results.groupby(by, sort=False, dropna=False)}
    rows = []
    for label in _class_order(list(groups)):
        seq = np.random.SeedSequence([seed, zlib.crc32(str(label).encode())])
        rows.append(_class_row(label, groups[label], n_boot, seq))
    columns = ["size_class", "n", "n_invalid", "mean_mpa", "sd_mpa", *_FIT_COLUMNS, "note"]
    return pd.DataFrame(rows, columns=columns).rename(columns={"size_class": by})
