"""Maximum-likelihood estimate of the Weibull modulus and characteristic strength, solved for many
samples at once from the profile-likelihood equation of the shape."""

from __future__ import annotations

import numpy as np
from scipy import special

from .strengths import require_spread, validate_strengths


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
    x = validate_strengths(strengths)
    require_spread(x)
    m, s0 = mle_rows(x[None, :])
    return float(m[0]), float(s0[0])
