"""Calibration targets: per-class statistics a simulated campaign should match.

A target holds, for each sieve class, the Weibull characteristic strength σ0
(Pa), the Weibull modulus m and the number of grains behind them, and
optionally the platen travel at the peak as the mean of its logarithm with the
standard deviation of that logarithm (the statistic the diagnosis compares;
it pins the stiffness).  It is made from the strength data the diagnosis reads
too (:mod:`crushgen.analysis.strength_data`): a shipped study (``qiu2023``), a
laboratory CSV (per grain, or per class as published), or a crushgen results
table (a synthetic target).

Standard errors come from the asymptotic variances of the two-parameter
Weibull maximum-likelihood estimators, Var(ln σ̂0) ≈ 1.109/(m² n) and
Var(m̂) ≈ 0.608 m²/n, so published summaries (σ0, m, n) carry an uncertainty
without the raw strengths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from ..analysis import strength_data
from ..analysis.strength_data import StrengthData
from ..config import SIZE_CLASSES
from ..studies import STUDIES

#: asymptotic variance factors of the Weibull MLE (shape m, scale σ0)
VAR_LN_SCALE = 1.109
VAR_SHAPE = 0.608
#: fewest grains of a class a target is made from
MIN_GRAINS = 3


@dataclass(frozen=True)
class ClassStats:
    n: int
    sigma0: float  # Pa
    m: float
    ln_travel: float | None = None  # mean of ln(platen travel at the peak / m)
    ln_travel_sd: float | None = None  # standard deviation of that logarithm
    n_travel: int | None = None  # grains with a recorded travel (default: n)

    def se_ln_sigma0(self) -> float:
        return math.sqrt(VAR_LN_SCALE / self.n) / self.m

    def se_m(self) -> float:
        return math.sqrt(VAR_SHAPE / self.n) * self.m

    def se_ln_travel(self) -> float | None:
        if self.ln_travel is None or self.ln_travel_sd is None:
            return None
        return self.ln_travel_sd / math.sqrt(self.n_travel or self.n)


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
    """σ0, m (maximum likelihood) and the mean and spread of ln travel at the peak of one class of crushes
    (grains without a recorded travel are left out, never imputed)."""
    from ..analysis.weibull import mle_fit

    fit = mle_fit(np.asarray(strengths, float), n_boot=0)
    stats = ClassStats(n=len(strengths), sigma0=float(fit.sigma0), m=float(fit.m))
    if travel is None:
        return stats
    measured = np.asarray(travel, float)
    measured = measured[np.isfinite(measured) & (measured > 0)]
    if len(measured) < 2:
        return stats
    ln = np.log(measured)
    return replace(stats, ln_travel=float(ln.mean()), ln_travel_sd=float(ln.std(ddof=1)), n_travel=len(measured))


def from_data(data: StrengthData, name: str | None = None) -> Target:
    """The target of strength data: per grain, each class of at least :data:`MIN_GRAINS` fitted; per
    class, the published σ0, m and n."""
    classes = {}
    if data.grains is not None:
        for size in data.classes:
            strengths = data.strengths(size)
            if len(strengths) >= MIN_GRAINS:
                classes[size] = class_stats(strengths, data.travel(size))
    else:
        for row in data.summary.itertuples():
            classes[row.size_class] = ClassStats(n=int(row.n), sigma0=float(row.sigma0), m=float(row.m))
    return Target(name or data.name, classes, source=data.source)


def from_results(table: pd.DataFrame, name: str = "synthetic", strength: str = "sigma") -> Target:
    """A target made from a crushgen results table (e.g. a campaign at known parameters)."""
    classes = {}
    for size in SIZE_CLASSES:
        sub = table[table["size_class"] == size]
        if len(sub) >= MIN_GRAINS:
            travel = sub["travel_at_peak"].to_numpy() if "travel_at_peak" in sub else None
            classes[size] = class_stats(sub[strength].to_numpy(), travel)
    return Target(name, classes, source=f"crushgen results ({len(table)} crushes)")


def from_study(name: str, source: str = "experiment") -> Target:
    """A shipped study's Table 3 (``source`` = experiment or simulation)."""
    return from_data(strength_data.from_study(name, source))


def from_csv(path: str) -> Target:
    """Laboratory results: per grain (see :mod:`crushgen.studies.lab` for the columns; the travel at the
    peak, when given, pins the stiffness) or per class (``size_class, sigma0_mpa, m, n``)."""
    return from_data(strength_data.from_csv(path), name=str(path))


def load_target(spec: str) -> Target:
    """``qiu2023`` (experiment), ``qiu2023:simulation``, or a laboratory CSV path."""
    name, _, source = spec.partition(":")
    if name in STUDIES:
        return from_study(name, source or "experiment")
    if spec.endswith(".csv"):
        return from_csv(spec)
    raise ValueError(f"unknown target {spec!r}; valid: {', '.join(STUDIES)}, <study>:simulation, or a per-grain CSV")
