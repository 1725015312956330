"""Small-sample laws of the Weibull estimators: the pivots ``m̂/m`` and ``m̂ ln(σ̂0/σ0)``, which
depend on the number of grains only, and what follows from them: the estimators' biases and
their corrections, the degrees of freedom of their spread, and exact confidence intervals."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .likelihood import mle_rows
from .rank_regression import rank_fit_rows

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
