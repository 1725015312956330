"""The gap map: simulated minus real, per class and statistic, with its significance.

Every cell is a difference of point estimates with a standard error from both
sides' replicates, a standardised gap z and a two-sided p-value.  For ln σ0, 1/m and m the p-value
is read off z's exact law when both sides follow one Weibull law (:mod:`.null`): a normal reference
called 7-8 % of null gaps between 8 and 35 grains significant at 5 %.  Their z is that of
:func:`.null.cell_z`, with the pivots' exact spread (1/m and m on the log scale, where it does not
depend on the fitted value; on the linear scale z was skewed, mean −0.3 to −0.5 on null gaps between
8 and 35 grains); the gap and its se from the replicates stay on the linear scale for the fit.  The other
statistics' p-values use a Student-t law with Welch-Satterthwaite degrees of freedom (n − 1 a side).  The Weibull
statistics (ln σ0, 1/m, m) are corrected for each side's small-sample bias and
replicated from their exact sampling law; the columns ``sim_estimate`` and
``real_estimate`` keep them as fitted or published (see :mod:`.stats`).  The
other statistics are bootstrapped over grains (a parametric bootstrap for
published summaries).  The
cells are many tests at once, so significance is judged after Holm's
step-down correction of the family-wise error rate; "no significant gap" is
the answer when no cell survives it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import stats as sps

from ..analysis.strength_data import StrengthData
from .null import NULL_LAW_STATS, cell_z, null_p
from .stats import FIT_STATS, OPTIONAL_FIT_STATS, ClassStatistics, satterthwaite, statistics

ALPHA = 0.05
#: statistics on a log scale: their gap reads as a ratio
LOG_STATS = {"ln_sigma0", "ln_travel"}


def holm(p: np.ndarray) -> np.ndarray:
    """Holm-adjusted p-values (family-wise error rate)."""
    p = np.asarray(p, float)
    order = np.argsort(p)
    adj = np.empty_like(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adj[i] = running
    return adj


@dataclass
class GapMap:
    """The gap table and what it was computed from."""

    table: pd.DataFrame
    sim: str
    real: str
    n_boot: int
    seed: int
    sizes: list[str] = field(default_factory=list)
    #: how σ0 and m were estimated on both sides ("mle", or "rank": a published summary's least squares)
    estimator: str = "mle"

    @property
    def significant(self) -> pd.DataFrame:
        return self.table[self.table["significant"]]

    @property
    def verdict(self) -> str:
        sig = self.significant
        if sig.empty:
            return "no significant gap (Holm-corrected, family-wise α = 0.05)"
        cells = ", ".join(f"{r.statistic}[{r.size_class}]" for r in sig.itertuples())
        return f"significant gap in {len(sig)} of {len(self.table)} cells: {cells}"

    def fit_statistics(self, sizes: list[str] | None = None) -> tuple[str, ...]:
        """The statistics the attribution fits: ln σ0 and 1/m, and each optional one (ln travel, the
        post-peak drop, the fractions of modes I and III) that both sides hold for every class of ``sizes``."""
        sizes = sizes or self.sizes
        present = set(zip(self.table["statistic"], self.table["size_class"]))
        return FIT_STATS + tuple(s for s in OPTIONAL_FIT_STATS if all((s, c) in present for c in sizes))

    def fit_vector(self, sizes: list[str] | None = None) -> tuple[np.ndarray, np.ndarray, list[tuple[str, str]]]:
        """The gaps the attribution fits (see :meth:`fit_statistics`), their se and keys; cells whose se
        is 0 are left out."""
        sizes = sizes or self.sizes
        t = self.table.set_index(["statistic", "size_class"])
        keys = [(s, c) for c in sizes for s in self.fit_statistics(sizes)]
        # a cell without spread on either side (no grain of a mode in the class, on both sides) says nothing
        keys = [k for k in keys if np.isfinite(t.loc[k, "se"]) and t.loc[k, "se"] > 0]
        return t.loc[keys, "gap"].to_numpy(float), t.loc[keys, "se"].to_numpy(float), keys


def gap_table(sim: ClassStatistics, real: ClassStatistics) -> pd.DataFrame:
    """One row per statistic and class both sides hold: the gap of the (bias-corrected) point values,
    its se from both sides' replicates, z, p, and each side's uncorrected ``*_estimate``.  p is read
    off the exact null law of z for the Weibull statistics (:mod:`.null`), else off a Student-t law
    with the Welch-Satterthwaite ``dof``."""
    sim_point, sim_reps, real_point, real_reps = sim.point, sim.replicates, real.point, real.replicates
    rows = []
    for key in sim_point:
        if key not in real_point:
            continue
        stat, size = key
        gap = sim_point[key] - real_point[key]
        variances = np.array([np.nanvar(sim_reps[key], ddof=1), np.nanvar(real_reps[key], ddof=1)])
        se = float(np.sqrt(variances.sum()))
        z = gap / se if se > 0 else (0.0 if gap == 0 else np.inf * np.sign(gap))
        if stat in NULL_LAW_STATS and se > 0:
            n_sim, n_real = sim.grains[key], real.grains[key]
            z = float(cell_z(stat, {k: sim_point[(k, size)] for k in NULL_LAW_STATS},
                             {k: real_point[(k, size)] for k in NULL_LAW_STATS}, n_sim, n_real, sim.estimator))
            p, dof = null_p(z, stat, n_sim, n_real, sim.estimator), np.nan
        else:
            dof = satterthwaite(variances, np.array([sim.dof.get(key, np.inf), real.dof.get(key, np.inf)]))
            p = float(2 * sps.t.sf(abs(z), dof))
        rows.append({
            "statistic": stat, "size_class": size, "sim": sim_point[key], "real": real_point[key],
            "gap": gap, "se": se, "z": z, "dof": dof, "p": p,
            "ratio": float(np.exp(gap)) if stat in LOG_STATS else np.nan,
            "sim_estimate": sim.estimate.get(key, sim_point[key]),
            "real_estimate": real.estimate.get(key, real_point[key]),
        })
    table = pd.DataFrame(rows)
    if not table.empty:
        table["p_holm"] = holm(table["p"].to_numpy())
        table["significant"] = table["p_holm"] < ALPHA
    return table


def comparison_estimator(*sides: StrengthData) -> str:
    """How σ0 and m are estimated on every side: like with like, so a published summary's own
    estimator (the study's is least squares on Ps = i/N) when one side is a summary, else MLE."""
    return next((d.estimator for d in sides if d.summary is not None), "mle")


def gap_map(sim: StrengthData, real: StrengthData, sizes: list[str] | None = None, n_boot: int = 1000,
            seed: int = 0, modes: bool = False) -> GapMap:
    """Compare ``sim`` with ``real`` on the classes both hold (or ``sizes``)."""
    common = [c for c in sim.classes if c in real.classes]
    sizes = sizes or common
    missing = [c for c in sizes if c not in common]
    if missing:
        raise ValueError(
            f"class(es) {', '.join(missing)} not in both data sets; common classes: {', '.join(common) or 'none'}"
        )
    for data in (sim, real):
        short = [c for c in sizes if data.n(c) < 3]
        if short:
            raise ValueError(f"{data.name}: class {short[0]} has {data.n(short[0])} grains; at least 3 are needed")
    estimator = comparison_estimator(real, sim)
    table = gap_table(statistics(sim, sizes, n_boot, seed, modes, estimator),
                      statistics(real, sizes, n_boot, seed + 1, modes, estimator))
    return GapMap(table, sim.source, real.source, n_boot, seed, list(sizes), estimator)
