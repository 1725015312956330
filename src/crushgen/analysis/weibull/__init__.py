"""Weibull statistics of particle crushing strength (Qiu et al., Eqs. 15-17 and 23).

Every name is importable from here; the submodules each hold one part:

``strengths``
    Checks on a sample of strengths, the :class:`WeibullFit` record, units and warnings.
``rank_regression``
    The Weibull plot: survival probability (Eq. 16, and its convention) and the least-squares
    line (Eq. 17).
``likelihood``
    The maximum-likelihood estimate, vectorised over samples.
``small_sample``
    The estimators' pivots: small-sample biases, their corrections and exact intervals.
``mle_intervals``
    The maximum-likelihood fit of one sample with bootstrap or pivotal intervals.
``size_scaling``
    The size effect ``σ0 = A d^(-α)`` against the weakest-link ``3/m``.
``bond_damage``
    Eq. 23: strength against the strong bonds' share of the pre-peak breaks.
``sieve_classes``
    The per-class table of Weibull statistics (the study's Table 3).
"""

from __future__ import annotations

from .bond_damage import Eq23Fit, eq23_fit, strong_share
from .likelihood import mle_rows, weibull_mle
from .mle_intervals import INTERVALS, mle_fit
from .rank_regression import ESTIMATORS, linear_fit, rank_fit_rows, survival_probability
from .sieve_classes import class_table
from .size_scaling import SizeEffect, ls_slopes, size_effect
from .small_sample import (
    PIVOT_REPLICATES,
    ROW_ESTIMATORS,
    UnbiasedWeibull,
    bias_constants,
    m_bias_factor,
    pivot_draws,
    pivotal_intervals,
    unbiased_rows,
    variance_dof,
    weibull_pivots,
)
from .strengths import MIN_STRENGTHS, MPA, DroppedValues, WeibullFit

__all__ = [
    "DroppedValues",
    "ESTIMATORS",
    "Eq23Fit",
    "INTERVALS",
    "MIN_STRENGTHS",
    "MPA",
    "PIVOT_REPLICATES",
    "ROW_ESTIMATORS",
    "SizeEffect",
    "UnbiasedWeibull",
    "WeibullFit",
    "bias_constants",
    "class_table",
    "eq23_fit",
    "linear_fit",
    "ls_slopes",
    "m_bias_factor",
    "mle_fit",
    "mle_rows",
    "pivot_draws",
    "pivotal_intervals",
    "rank_fit_rows",
    "size_effect",
    "strong_share",
    "survival_probability",
    "unbiased_rows",
    "variance_dof",
    "weibull_mle",
    "weibull_pivots",
]
