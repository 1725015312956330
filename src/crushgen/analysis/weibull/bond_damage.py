"""The study's Eq. 23: crushing strength against the strong bonds' share of the bonds broken
before the peak force."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

from .strengths import DroppedValues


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
