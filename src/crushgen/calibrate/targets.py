"""Calibration targets: per-class statistics a simulated campaign should match.

A target holds, for each sieve class, the Weibull characteristic strength σ0
(Pa), the Weibull modulus m and the number of grains behind them, and
optionally the mean platen travel at the peak (m) with its standard deviation
(which pins the stiffness).  It comes from a shipped study (``qiu2023``), from
a CSV of per-grain laboratory results, or from a crushgen results table (a
synthetic target).

Standard errors come from the asymptotic variances of the two-parameter
Weibull maximum-likelihood estimators, Var(ln σ̂0) ≈ 1.109/(m² n) and
Var(m̂) ≈ 0.608 m²/n, so published summaries (σ0, m, n) carry an uncertainty
without the raw strengths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..analysis.lab import read_grains_csv
from ..config import SIZE_CLASSES
from ..studies import STUDIES, weibull_rows

#: asymptotic variance factors of the Weibull MLE (shape m, scale σ0)
VAR_LN_SCALE = 1.109
VAR_SHAPE = 0.608


@dataclass(frozen=True)
class ClassStats:
    n: int
    sigma0: float  # Pa
    m: float
    travel: float | None = None  # mean platen travel at the peak, m
    travel_sd: float | None = None
    n_travel: int | None = None  # grains with a recorded travel (default: n)

    def se_ln_sigma0(self) -> float:
        return math.sqrt(VAR_LN_SCALE / self.n) / self.m

    def se_m(self) -> float:
        return math.sqrt(VAR_SHAPE / self.n) * self.m

    def se_ln_travel(self) -> float | None:
        if self.travel is None or self.travel_sd is None or self.travel <= 0:
            return None
        return self.travel_sd / self.travel / math.sqrt(self.n_travel or self.n)


@dataclass
class Target:
    name: str
    classes: dict[str, ClassStats] = field(default_factory=dict)
    source: str = ""

    def restrict(self, sizes: list[str]) -> "Target":
        missing = [s for s in sizes if s not in self.classes]
        if missing:
            raise ValueError(
                f"target {self.name!r} has no class {', '.join(missing)}; it has {', '.join(self.classes)}"
            )
        return Target(self.name, {s: self.classes[s] for s in sizes}, self.source)


def class_stats(strengths: np.ndarray, travel: np.ndarray | None = None) -> ClassStats:
    """σ0, m (maximum likelihood) and the travel at peak of one class of crushes."""
    from ..analysis.weibull import mle_fit

    fit = mle_fit(np.asarray(strengths, float), n_boot=0)
    t_mean = t_sd = None
    measured = None if travel is None else np.asarray(travel, float)[np.isfinite(np.asarray(travel, float))]
    if measured is not None and len(measured) > 1:  # grains without a recorded travel are left out
        t_mean, t_sd = float(np.mean(measured)), float(np.std(measured, ddof=1))
    return ClassStats(n=len(strengths), sigma0=float(fit.sigma0), m=float(fit.m), travel=t_mean, travel_sd=t_sd,
                      n_travel=None if t_mean is None else len(measured))


def from_results(table: pd.DataFrame, name: str = "synthetic", strength: str = "sigma") -> Target:
    """A target made from a crushgen results table (e.g. a campaign at known parameters)."""
    classes = {}
    for size in SIZE_CLASSES:
        sub = table[table["size_class"] == size]
        if len(sub) >= 3:
            classes[size] = class_stats(sub[strength].to_numpy(), sub["travel_at_peak"].to_numpy())
    return Target(name, classes, source=f"crushgen results ({len(table)} crushes)")


def from_study(name: str, source: str = "experiment") -> Target:
    """A shipped study's Table 3 (``source`` = experiment or simulation)."""
    rows = weibull_rows(name, source)
    classes = {
        r.size_class: ClassStats(n=int(r.n), sigma0=float(r.sigma0_mpa) * 1e6, m=float(r.m)) for r in rows.itertuples()
    }
    return Target(name, classes, source=f"{name} Table 3 ({source})")


def from_csv(path: str) -> Target:
    """Per-grain laboratory results (see :mod:`crushgen.analysis.lab` for the columns; the travel at the
    peak, when given, pins the stiffness)."""
    df = read_grains_csv(path)
    if "travel_at_peak" not in df:
        df["travel_at_peak"] = np.nan
    target = from_results(df, name=str(path))
    for size, stats in target.classes.items():
        if stats.travel is not None and not math.isfinite(stats.travel):
            target.classes[size] = ClassStats(stats.n, stats.sigma0, stats.m)
    return target


def load_target(spec: str) -> Target:
    """``qiu2023`` (experiment), ``qiu2023:simulation``, or a CSV path."""
    name, _, source = spec.partition(":")
    if name in STUDIES:
        return from_study(name, source or "experiment")
    if spec.endswith(".csv"):
        return from_csv(spec)
    raise ValueError(f"unknown target {spec!r}; valid: {', '.join(STUDIES)}, <study>:simulation, or a per-grain CSV")
