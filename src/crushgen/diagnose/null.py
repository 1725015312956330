"""The exact null laws of the gap map's z for the Weibull statistics.

When the simulation and the laboratory follow one Weibull law, the z of a ln σ0, 1/m or m cell is a
function of the two samples' pivots only (both estimators are equivariant under σ → a σ^b), so its
law depends on the two sample sizes and the estimator, not on σ0 or m.  It is drawn here from the
same pivots that replicate the statistics (:func:`~crushgen.analysis.weibull.pivot_draws`), with z
computed by the one formula the gap map uses (:func:`cell_z`), and the cell's p-value is read off it.

A normal reference is wrong at small n: the se of a class of 8 grains is itself uncertain by about a
third, and it is correlated with the estimate (both scale with 1/m̂), so neither a normal nor a
Student-t law with Welch-Satterthwaite degrees of freedom holds at every pair of sizes.  1/m and m
are compared on the log scale, where the spread of the estimate (that of ln m̂/m) does not depend on
its value; their z is the same test with opposite signs.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import numpy as np

from ..analysis.weibull import bias_constants, pivot_draws, unbiased_rows

#: the statistics whose null law is drawn here
NULL_LAW_STATS = ("ln_sigma0", "inv_m", "m")


class PivotConstants(NamedTuple):
    """What z needs of the pivots at one sample size: the variance of a ln σ0 estimate per unit
    (1/m)², and the mean and variance of ln(m̂/m)."""

    k_ln_sigma0: float
    mean_log_ratio: float
    log_mean_ratio: float
    var_log_ratio: float


@functools.lru_cache(maxsize=128)
def pivot_constants(n: int, estimator: str = "mle") -> PivotConstants:
    ratio, w = pivot_draws(n, estimator)
    _, mean_inv_r, mean_wr = bias_constants(n, estimator)
    inv_r, w_r = 1.0 / ratio, w / ratio
    log_r = np.log(ratio)
    return PivotConstants(float(np.var(w_r - mean_wr * inv_r / mean_inv_r)), float(log_r.mean()),
                          float(np.log(ratio.mean())), float(log_r.var()))


def cell_z(stat: str, sim: dict, real: dict, n_sim: int, n_real: int, estimator: str = "mle"):
    """z of one Weibull cell from each side's corrected ``ln_sigma0``, ``inv_m`` and ``m`` (floats, or
    arrays of draws alike), the side's sample size and the estimator."""
    if stat not in NULL_LAW_STATS:
        raise ValueError(f"no exact null law for {stat!r}; valid: {', '.join(NULL_LAW_STATS)}")
    a, b = pivot_constants(n_sim, estimator), pivot_constants(n_real, estimator)
    if stat == "ln_sigma0":
        se = np.sqrt(sim["inv_m"] ** 2 * a.k_ln_sigma0 + real["inv_m"] ** 2 * b.k_ln_sigma0)
        return (sim["ln_sigma0"] - real["ln_sigma0"]) / se

    # ln m̂ − E[ln(m̂/m)] estimates ln m without bias; the corrected m is m̂ / E[m̂/m]
    def log_m(side: dict, c: PivotConstants):
        return np.log(side["m"]) + c.log_mean_ratio - c.mean_log_ratio

    z = (log_m(sim, a) - log_m(real, b)) / math.sqrt(a.var_log_ratio + b.var_log_ratio)
    return z if stat == "m" else -z


def _standard_side(n: int, estimator: str, shift: int = 0) -> dict[str, np.ndarray]:
    """The corrected statistics of samples of the standard law (m = σ0 = 1), one per pivot draw: there
    m̂ = R and ln σ̂0 = W/R."""
    ratio, w = (np.roll(v, shift) for v in pivot_draws(n, estimator))
    m, inv_m, ln_sigma0 = unbiased_rows(ratio, 1.0 / ratio, w / ratio, n, estimator)
    return {"inv_m": inv_m, "m": m, "ln_sigma0": ln_sigma0}


@functools.lru_cache(maxsize=64)
def null_z(stat: str, n_sim: int, n_real: int, estimator: str = "mle") -> np.ndarray:
    """Sorted draws of the gap map's z for ``stat`` when both sides are samples of one Weibull law."""
    sim = _standard_side(n_sim, estimator)
    # equal sizes share one set of pivot draws (a fixed seed per n): pair each row with another
    real = _standard_side(n_real, estimator, shift=sim["m"].size // 2 if n_sim == n_real else 0)
    return np.sort(cell_z(stat, sim, real, n_sim, n_real, estimator))


def null_p(z: float, stat: str, n_sim: int, n_real: int, estimator: str = "mle") -> float:
    """Two-sided p-value of ``z`` on its exact null law (:func:`null_z`)."""
    draws = null_z(stat, n_sim, n_real, estimator)
    below = np.searchsorted(draws, z, side="right")
    above = draws.size - np.searchsorted(draws, z, side="left")
    return float(min(1.0, 2.0 * (min(below, above) + 1) / (draws.size + 1)))
