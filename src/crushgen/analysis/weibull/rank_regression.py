"""Weibull-plot estimators: empirical survival probability (the study's Eq. 16) and the
least-squares line of ``ln ln(1/Ps)`` on ``ln σ`` (Eq. 17), for one sample or many rows at once.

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

import numpy as np

from .strengths import WeibullFit, require_spread, validate_strengths

ESTIMATORS = ("rank", "median", "mean")


def _check_estimator(estimator: str) -> None:
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; valid options: {', '.join(ESTIMATORS)}")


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
    x = np.sort(validate_strengths(strengths))
    n = x.size
    # number of grains with strength >= x[k]; ties share the largest count
    i = n - np.searchsorted(x, x, side="left")
    ps = {"rank": i / n, "median": (i - 0.5) / n, "mean": i / (n + 1)}[estimator]
    return x, ps


def least_squares_line(xv: np.ndarray, yv: np.ndarray) -> tuple[float, float, float]:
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
    require_spread(sigma)
    xv = np.log(sigma)
    with np.errstate(divide="ignore"):
        yv = np.log(np.log(1.0 / ps))
    keep = np.isfinite(yv)
    if keep.sum() < 2 or np.ptp(xv[keep]) == 0:
        raise ValueError(
            "fewer than 2 distinct strengths remain once the Ps = 1 point is dropped; use estimator='median' or 'mean'"
        )
    m, b, r2 = least_squares_line(xv[keep], yv[keep])
    return WeibullFit(
        m=m, sigma0=float(np.exp(-b / m)), r2=r2, n=sigma.size, method=f"linear/{estimator}", n_fit=int(keep.sum())
    )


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
