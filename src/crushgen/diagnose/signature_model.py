"""An effect's signature as a fit uses it: the shift Δ(θ) it makes in every fit statistic, and that
shift's error, piecewise linear in θ through its measured probes and the baseline (θ = 0)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps

from .effects import EFFECTS

#: θ may go this far past the outermost measured probe, on the side it was measured; a signature
#: is a straight line through its probes, and beyond them that line is a guess, not a measurement
REACH = 1.5


def pooled(sub: pd.DataFrame) -> pd.DataFrame:
    """One effect's signature rows with every class given the inverse-variance mean of its statistic's
    shifts over the classes, and that mean's error."""
    out = sub.copy()
    for (_, _), grp in sub.groupby(["theta", "statistic"]):
        ok = grp["se"].to_numpy(float)
        use = np.isfinite(ok) & (ok > 0) & np.isfinite(grp["delta"].to_numpy(float))
        if not use.any():
            continue
        w = 1.0 / ok[use] ** 2
        out.loc[grp.index, "delta"] = float(np.sum(w * grp["delta"].to_numpy(float)[use]) / w.sum())
        out.loc[grp.index, "se"] = float(1.0 / np.sqrt(w.sum()))
    return out


@dataclass(frozen=True)
class Signature:
    """Δ(θ) of one effect on the fit vector, piecewise linear through θ = 0."""

    effect: str
    thetas: np.ndarray  # probes and 0, sorted
    deltas: np.ndarray  # (len(thetas), K)
    ses: np.ndarray  # (len(thetas), K)
    #: pooled over classes: every class holds the same shift of a statistic (one measurement, not K)
    pooled: bool = False
    keys: tuple = ()

    @classmethod
    def from_table(cls, table: pd.DataFrame, effect: str, keys: list[tuple[str, str]],
                   pool: bool = False) -> "Signature":
        """The signature of ``effect`` on ``keys``; with ``pool``, and a baseline the table marks
        ``scale_free``, each statistic's shift is the inverse-variance mean over the classes."""
        sub = table[table["effect"] == effect]
        if sub.empty:
            raise ValueError(f"no signature measured for effect {effect!r}; measured: {', '.join(table['effect'].unique())}")
        pool = pool and "scale_free" in sub and bool(sub["scale_free"].all())
        if pool:
            sub = pooled(sub)
        thetas = sorted({0.0, *sub["theta"].astype(float)})
        d = np.zeros((len(thetas), len(keys)))
        s = np.zeros_like(d)
        idx = sub.set_index(["theta", "statistic", "size_class"])
        for i, t in enumerate(thetas):
            if t == 0.0:
                continue
            for k, (stat, size) in enumerate(keys):
                d[i, k], s[i, k] = idx.loc[(t, stat, size), ["delta", "se"]]
        return cls(effect, np.array(thetas), d, s, pool, tuple(keys))

    @classmethod
    def of_effect(cls, table: pd.DataFrame, effect: str, keys: list[tuple[str, str]]) -> "Signature":
        """The signature of a registered effect, pooled over classes unless the effect is size-dependent."""
        return cls.from_table(table, effect, keys, pool=not EFFECTS[effect].size_dependent)

    def _interp(self, values: np.ndarray, theta: float) -> np.ndarray:
        t = self.thetas
        if theta <= t[0]:
            i = 0
        elif theta >= t[-1]:
            i = len(t) - 2
        else:
            i = int(np.searchsorted(t, theta)) - 1
        w = (theta - t[i]) / (t[i + 1] - t[i])  # linear extrapolation of the end segments
        return (1 - w) * values[i] + w * values[i + 1]

    def span(self, bounds: tuple[float, float]) -> tuple[float, float]:
        """The θ range a fit may use: the effect's bounds within ``REACH`` × the measured probes (and 0)."""
        return max(bounds[0], REACH * float(self.thetas.min())), min(bounds[1], REACH * float(self.thetas.max()))

    def delta(self, theta: float) -> np.ndarray:
        return self._interp(self.deltas, theta)

    def se(self, theta: float) -> np.ndarray:
        return np.abs(self._interp(self.ses, theta))

    def slope(self, theta: float) -> np.ndarray:
        """dΔ/dθ at ``theta`` (at a probe, the mean of the two segments that meet there)."""
        h = 1e-6 * float(self.thetas.max() - self.thetas.min())
        return (self.delta(theta + h) - self.delta(theta - h)) / (2 * h)

    def error_covariance(self, theta: float, other: "Signature") -> np.ndarray:
        """Covariance of this signature's errors at ``theta`` on its keys with those of ``other`` (the same
        effect on other keys): a pooled shift is one measurement copied to every class, so its errors
        are shared by every entry of its statistic; unpooled classes were measured on their own grains."""
        mine = [key[0] if self.pooled else tuple(key) for key in self.keys]
        theirs = [key[0] if other.pooled else tuple(key) for key in other.keys]
        shared = np.array([[x == y for y in theirs] for x in mine], dtype=float).reshape(len(mine), len(theirs))
        return shared * np.outer(self.se(theta), other.se(theta))

    def p_value(self) -> float:
        """p of "this effect changes nothing at its probes": χ² of Δ/se over every probe and statistic."""
        probe = self.thetas != 0.0
        d, se = self.deltas[probe], self.ses[probe]
        if self.pooled:  # one measurement per statistic, whatever the number of classes it is copied to
            first = sorted({stat: i for i, (stat, _) in reversed(list(enumerate(self.keys)))}.values())
            d, se = d[:, first], se[:, first]
        ok = se > 0
        z2 = float(np.sum((d[ok] / se[ok]) ** 2))
        if np.any((~ok) & (d != 0)):  # an exact, non-zero shift: measurable by definition
            return 0.0
        return float(sps.chi2.sf(z2, int(ok.sum()))) if ok.any() else 1.0

    def exact(self) -> "Signature":
        """The same signature with its errors set to zero (taken as exact)."""
        return Signature(self.effect, self.thetas, self.deltas, np.zeros_like(self.ses), self.pooled, self.keys)
