"""Weibull statistics of every size class of a results table (the study's Table 3)."""

from __future__ import annotations

import zlib

import numpy as np
import pandas as pd

from ...config import SIZE_CLASSES
from .mle_intervals import mle_fit
from .rank_regression import linear_fit
from .strengths import MIN_STRENGTHS, MPA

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
