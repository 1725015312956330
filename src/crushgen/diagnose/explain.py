"""Attribution: which effect of the library explains the gap, at what strength θ.

Each effect's signature (its paired shift of every fit statistic at its
probes) is interpolated linearly in θ through the baseline (θ = 0).  Adding the
effect at θ turns the gap g into g + Δ(θ); θ is fitted by weighted least
squares, χ²(θ) = Σ (g + Δ(θ))² / (se_g² + se_Δ(θ)²), over the effect's range,
with a profile-likelihood 95 % interval (Δχ² = 3.84).

Effects are ranked by AICc (complexity: one θ per effect, the null model has
none).  With ``free_level`` every model, the null one included, also fits a
common shift ℓ of ln σ0 in all classes: a re-calibrated strength scale (bond
strengths × e^ℓ), so that effects are judged on the shape of the gap across
classes and not on the level a calibration sets.  The verdict is one of:

* ``no significant gap``: the null model's χ² is consistent with sampling noise;
* an effect (or a pair): the best model by AICc that also leaves no significant
  residual (χ² test at 5 %);
* ``unexplained``: even the best single effect and the best pair leave a
  significant residual, so the cause is outside the library.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy import optimize
from scipy import stats as sps

from .effects import EFFECTS
from .gap import ALPHA, GapMap

NULL, UNEXPLAINED = "no significant gap", "unexplained"
CHI2_95 = 3.841458820694124
GRID = 241
#: θ may go this far past the outermost measured probe, on the side it was measured; a signature
#: is a straight line through its probes, and beyond them that line is a guess, not a measurement
REACH = 1.5


@dataclass(frozen=True)
class Signature:
    """Δ(θ) of one effect on the fit vector, piecewise linear through θ = 0."""

    effect: str
    thetas: np.ndarray  # probes and 0, sorted
    deltas: np.ndarray  # (len(thetas), K)
    ses: np.ndarray  # (len(thetas), K)

    @classmethod
    def from_table(cls, table: pd.DataFrame, effect: str, keys: list[tuple[str, str]]) -> "Signature":
        sub = table[table["effect"] == effect]
        if sub.empty:
            raise ValueError(f"no signature measured for effect {effect!r}; measured: {', '.join(table['effect'].unique())}")
        thetas = sorted({0.0, *sub["theta"].astype(float)})
        d = np.zeros((len(thetas), len(keys)))
        s = np.zeros_like(d)
        idx = sub.set_index(["theta", "statistic", "size_class"])
        for i, t in enumerate(thetas):
            if t == 0.0:
                continue
            for k, (stat, size) in enumerate(keys):
                d[i, k], s[i, k] = idx.loc[(t, stat, size), ["delta", "se"]]
        return cls(effect, np.array(thetas), d, s)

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


@dataclass(frozen=True)
class Gap:
    """The fit vector of a gap map, its errors and, when the level is free, which entries it shifts."""

    gap: np.ndarray
    se: np.ndarray
    level: np.ndarray | None = None  # 1 on the ln σ0 entries when the strength level is fitted too

    def residual(self, sigs: list[Signature], thetas) -> tuple[np.ndarray, np.ndarray, float]:
        """Gap left by ``sigs`` at ``thetas`` (after the best level, if free), its variance and the level."""
        shift = sum((s.delta(t) for s, t in zip(sigs, thetas)), np.zeros_like(self.gap))
        var = self.se**2 + sum((s.se(t) ** 2 for s, t in zip(sigs, thetas)), np.zeros_like(self.gap))
        r, level = self.gap + shift, 0.0
        if self.level is not None:  # weighted least squares for ℓ, in closed form
            level = -float(np.sum(self.level * r / var) / np.sum(self.level**2 / var))
            r = r + level * self.level
        return r, var, level

    def chi2(self, sigs: list[Signature], thetas) -> float:
        r, var, _ = self.residual(sigs, thetas)
        return float(np.sum(r**2 / var))

    @property
    def nuisance(self) -> int:
        return 0 if self.level is None else 1


def aicc(chi2: float, params: int, k: int) -> float:
    """AICc of a model with ``params`` fitted θ on ``k`` statistics (plain AIC where AICc is undefined, k ≤ p + 1)."""
    corr = 2 * params * (params + 1) / (k - params - 1) if k - params - 1 > 0 else 0.0
    return chi2 + 2 * params + corr


@dataclass
class Candidate:
    effects: tuple[str, ...]
    theta: tuple[float, ...]
    ci: tuple[tuple[float, float], ...]
    chi2: float
    aicc: float
    p_residual: float
    explained: float  # share of the null χ² removed
    level: float | None = None  # fitted shift of ln σ0 (free level only): strengths × e^level

    def row(self) -> dict:
        return {
            "effect": "+".join(self.effects) or "(none)",
            "theta": ", ".join(f"{t:.3g}" for t in self.theta) or "–",
            **({} if self.level is None else {"strength_factor": float(np.exp(self.level))}),
            "ci95": ", ".join(f"{lo:.3g} to {hi:.3g}" for lo, hi in self.ci),
            "chi2": self.chi2, "aicc": self.aicc, "p_residual": self.p_residual, "explained": self.explained,
        }


def _fit_single(gap: Gap, sig: Signature, bounds) -> tuple[float, float, tuple[float, float]]:
    grid = np.linspace(bounds[0], bounds[1], GRID)
    chi = np.array([gap.chi2([sig], [t]) for t in grid])
    i = int(np.argmin(chi))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, GRID - 1)]
    res = optimize.minimize_scalar(lambda t: gap.chi2([sig], [t]), bounds=(lo, hi), method="bounded")
    theta, best = (float(res.x), float(res.fun)) if res.fun < chi[i] else (float(grid[i]), float(chi[i]))
    if not np.isfinite(best):
        raise ValueError(f"effect {sig.effect!r}: its signature has no finite error (re-measure it with more grains)")
    inside = np.append(grid[chi <= best + CHI2_95], theta)  # a minimum sharper than the grid keeps θ̂ itself
    return theta, best, (float(inside.min()), float(inside.max()))


def _fit_pair(gap: Gap, sigs: list[Signature], bounds) -> tuple[tuple[float, float], float]:
    g = [np.linspace(b[0], b[1], 25) for b in bounds]
    best = min(((gap.chi2(sigs, (a, b)), (a, b)) for a in g[0] for b in g[1]), key=lambda x: x[0])
    res = optimize.minimize(lambda t: gap.chi2(sigs, t), best[1], method="L-BFGS-B", bounds=bounds)
    return (tuple(map(float, res.x)), float(res.fun)) if res.fun < best[0] else (best[1], best[0])


@dataclass
class Explanation:
    verdict: str
    chosen: Candidate | None
    candidates: list[Candidate]
    null: Candidate
    keys: list[tuple[str, str]]
    sizes: list[str]
    notes: list[str] = field(default_factory=list)

    @property
    def ranking(self) -> list[str]:
        """Single effects, best first by AICc."""
        return ["+".join(c.effects) for c in sorted(self.candidates, key=lambda c: c.aicc) if len(c.effects) == 1]

    def table(self) -> pd.DataFrame:
        rows = [self.null.row()] + [c.row() for c in sorted(self.candidates, key=lambda c: c.aicc)]
        df = pd.DataFrame(rows)
        df["delta_aicc"] = df["aicc"] - self.null.aicc
        return df


def explain(gap: GapMap, signatures: pd.DataFrame, effects: list[str] | None = None,
            sizes: list[str] | None = None, pairs: bool = True, top_pairs: int = 4,
            free_level: bool = False) -> Explanation:
    """Attribute the gap of ``gap`` (on ``sizes``, default all its classes) to the library's effects.

    ``free_level`` fits a common shift of ln σ0 (a re-calibrated strength scale) in every model.
    """
    sizes = sizes or gap.sizes
    g, se, keys = gap.fit_vector(sizes)
    k = len(g)
    level = np.array([1.0 if stat == "ln_sigma0" else 0.0 for stat, _ in keys]) if free_level else None
    problem = Gap(g, se, level)
    names = effects or [e for e in EFFECTS if e in set(signatures["effect"])]
    sigs = {n: Signature.from_table(signatures, n, keys) for n in names}

    def candidate(effects_, theta, ci, chi) -> Candidate:
        n_par = len(effects_) + problem.nuisance
        return Candidate(effects_, theta, ci, chi, aicc(chi, n_par, k), float(sps.chi2.sf(chi, k - n_par)),
                         1 - chi / chi0 if chi0 > 0 else 0.0,
                         None if level is None else problem.residual([sigs[e] for e in effects_], theta)[2])

    chi0 = problem.chi2([], [])
    null = candidate((), (), (), chi0)
    cands = []
    for n in names:
        theta, chi, ci = _fit_single(problem, sigs[n], sigs[n].span(EFFECTS[n].bounds))
        cands.append(candidate((n,), (theta,), (ci,), chi))
    notes = [f"every model also fits the strength level (null model: strengths × {np.exp(null.level):.3g})"] \
        if free_level else []

    def done(verdict: str, chosen: Candidate | None) -> Explanation:
        return Explanation(verdict, chosen, cands, null, keys, list(sizes), notes)

    if null.p_residual >= ALPHA:
        return done(NULL, None)
    singles = sorted(cands, key=lambda c: c.aicc)
    fitting = [c for c in singles if c.p_residual >= ALPHA and c.aicc < null.aicc]
    if fitting:
        return done("+".join(fitting[0].effects), fitting[0])
    if pairs and k > 3 + problem.nuisance:
        top = [c.effects[0] for c in singles[:top_pairs]]
        for a, b in itertools.combinations(top, 2):
            theta, chi = _fit_pair(problem, [sigs[a], sigs[b]],
                                   [sigs[a].span(EFFECTS[a].bounds), sigs[b].span(EFFECTS[b].bounds)])
            cands.append(candidate((a, b), theta, ((np.nan, np.nan),) * 2, chi))
        both = sorted([c for c in cands if len(c.effects) == 2 and c.p_residual >= ALPHA], key=lambda c: c.aicc)
        if both and both[0].aicc < null.aicc:
            notes.append("no single effect leaves a residual consistent with noise; a pair does")
            return done("+".join(both[0].effects), both[0])
    notes.append("even the best effect leaves a significant residual: the cause lies outside the library")
    return done(UNEXPLAINED, None)
