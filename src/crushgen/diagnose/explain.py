"""Attribution: which effect of the library explains the gap, at what strength θ.

The fit statistics are ln σ0 and 1/m of every class, and the mean ln travel at
the peak where both sides record it (``GapMap.fit_statistics``).  Each effect's
signature (its paired shift of every fit statistic at its probes) is interpolated linearly in θ through
the baseline (θ = 0; :class:`~crushgen.diagnose.signature_model.Signature`).  Adding the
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
  residual (χ² test at 5 %; with held-out classes the residual of the fitted classes and the
  prediction of the held-out ones, against its prediction error (:func:`prediction_covariance`),
  are two tests at 2.5 % each, a family-wise 5 %);
* a set, ``a or b``: several effects fit and their AICc differ by less than
  ``SET_DAICC``, so the data cannot tell them apart.  The Akaike weights of the
  members are given, with what would separate them: the statistic and class
  that differ most between their fitted signatures, and about how many times
  the present grains (on both sides) would make the expected χ² difference
  ``SEPARATION``;
* ``unexplained``: even the best single effect and the best pair leave a
  significant residual, so the cause is outside the library.

A signature whose probes do not differ significantly from the baseline (a χ²
test of Δ/se over every statistic) is "no measurable effect at this probe" and
is not a candidate.  Each candidate carries, beside the errors-in-variables χ²,
the χ² with its signature taken as exact, and whether θ ended on the edge of the
measured range (then a further probe is needed, not an extrapolation).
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
from .signature_model import REACH, Signature, pooled

#: the attribution's names, the signature model's included, so that they import from here as well
__all__ = [
    "NULL", "UNEXPLAINED", "CHI2_95", "SET_DAICC", "SEPARATION", "GRID", "REACH", "pooled", "Signature", "Gap",
    "prediction_covariance", "aicc", "Candidate", "Separation", "Explanation", "signed_fit_vector",
    "akaike_weights", "explain",
]

NULL, UNEXPLAINED = "no significant gap", "unexplained"
CHI2_95 = 3.841458820694124
#: candidates whose AICc lie this close to the best one's cannot be told apart (Burnham & Anderson's
#: "substantial support")
SET_DAICC = 2.0
#: expected χ² difference at which two effects count as separated: Akaike weights of about 0.9 to 0.1
SEPARATION = 4.0
GRID = 241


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


def prediction_covariance(fitted: Gap, sigs: list[Signature], held: Gap, held_sigs: list[Signature],
                          thetas) -> np.ndarray:
    """Covariance of the held-out residual g_h + Δ_h(θ̂) (+ the level): the held-out gap's noise, its
    signatures' errors, and the error of θ̂ (and the level) fitted on the other classes, propagated to
    first order (the delta method).

    θ̂ is the weighted least-squares fit with the weights the fit used, θ̂ − θ ≈ −A (ε_g + ε_Δ) with
    A = (JᵀWJ)⁻¹JᵀW; the fitted and the held-out classes were crushed on different grains, so only a
    pooled signature's shared error ties their errors together (the cross term).  Without it a held-out
    check takes the fitted θ as exact and rejects the true model too often wherever θ̂ is less precise
    than the held-out gap."""
    cov = np.diag(held.se**2)
    err_f = np.diag(fitted.se**2)  # the fitted entries' true error covariance (pooled errors shared)
    cross = np.zeros((len(fitted.gap), len(held.gap)))
    for s, hs, t in zip(sigs, held_sigs, thetas):
        cov += hs.error_covariance(t, hs)
        err_f += s.error_covariance(t, s)
        cross += s.error_covariance(t, hs)
    if not sigs and fitted.level is None:  # nothing fitted: nothing to propagate
        return cov
    jac_f = np.column_stack([s.slope(t) for s, t in zip(sigs, thetas)] +
                            ([fitted.level] if fitted.level is not None else []))
    jac_h = np.column_stack([s.slope(t) for s, t in zip(held_sigs, thetas)] +
                            ([held.level] if held.level is not None else []))
    w = 1.0 / np.diag(err_f)  # the fit's weights: its variances are this covariance's diagonal
    gain = np.linalg.pinv(jac_f.T @ (w[:, None] * jac_f)) @ (jac_f.T * w)  # A: fitted errors -> parameter error
    spread = jac_h @ gain
    cov += spread @ err_f @ spread.T - spread @ cross - (spread @ cross).T
    return cov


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
    #: χ² at the same θ with the signature taken as exact (no signature variance in the denominator)
    chi2_exact: float = float("nan")
    #: Akaike weight among the null model and every candidate
    weight: float = float("nan")
    #: θ ended on the edge of the range the probes measured
    on_bound: bool = False
    #: the held-out classes' gap at the fitted θ (and level): χ² and its p (NaN without held-out classes)
    chi2_holdout: float = float("nan")
    p_holdout: float = float("nan")
    #: p of the χ² over the fitted and the held-out statistics together, for a model that fits nothing
    #: (the null model without a free level): it has nothing to hold out, so it gets one test on all
    p_all: float = float("nan")

    @property
    def alpha(self) -> float:
        """The level of each of the model's checks: with held-out classes a model is checked twice (the
        fitted classes' residual, the held-out classes' prediction), and the two share the family-wise
        ``ALPHA`` (Bonferroni), so that a true model is rejected 5 % of the time, not about 10 %."""
        return ALPHA / 2 if np.isfinite(self.p_holdout) else ALPHA

    def fits_in_sample(self) -> bool:
        return self.p_residual >= self.alpha

    def passes_holdout(self) -> bool:
        return not self.p_holdout < self.alpha  # NaN (no held-out classes) passes

    def fits(self) -> bool:
        """The residual is consistent with noise in the fitted classes and in the held-out ones.

        A model that fits nothing predicts every class alike; splitting its χ² into two checks at half
        the level each would only cost power, so it is one test over all statistics at ``ALPHA``."""
        if np.isfinite(self.p_all):
            return self.p_all >= ALPHA
        return self.fits_in_sample() and self.passes_holdout()

    @property
    def name(self) -> str:
        return "+".join(self.effects) or "(none)"

    def row(self) -> dict:
        return {
            "effect": self.name,
            "theta": ", ".join(f"{t:.3g}" for t in self.theta) or "–",
            **({} if self.level is None else {"strength_factor": float(np.exp(self.level))}),
            "ci95": ", ".join(f"{lo:.3g} to {hi:.3g}" for lo, hi in self.ci),
            "chi2": self.chi2, "chi2_exact_signature": self.chi2_exact, "aicc": self.aicc,
            "akaike_weight": self.weight, "p_residual": self.p_residual, "explained": self.explained,
            "theta_on_bound": self.on_bound, "chi2_holdout": self.chi2_holdout, "p_holdout": self.p_holdout,
            "p_all": self.p_all,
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
class Separation:
    """How far apart two candidates' explanations lie, and what would tell them apart."""

    effects: tuple[str, str]
    #: expected χ² of the worse-fitting member refitted to the gap the other predicts (noise-free)
    expected_chi2: float
    #: the statistic and class contributing most to it, and its share
    key: tuple[str, str]
    share: float

    @property
    def grains_factor(self) -> float:
        """Grains per class (on both sides) relative to now that would make the expected χ² ``SEPARATION``."""
        return SEPARATION / self.expected_chi2 if self.expected_chi2 > 0 else float("inf")

    def advice(self) -> str:
        a, b = self.effects
        stat, size = self.key
        need = self.grains_factor
        more = ("already separable in principle (the noise hides it)" if need <= 1 else
                "no number of grains would separate them on these statistics" if not np.isfinite(need) else
                f"about {need:.2g}× the present grains per class on both sides would separate them")
        return (f"{a} and {b}: their fitted signatures differ by an expected χ² of {self.expected_chi2:.2g} "
                f"(separation needs {SEPARATION:g}); {stat} in {size} carries {100 * self.share:.0f} % of it; {more}")


@dataclass
class Explanation:
    verdict: str
    chosen: Candidate | None
    candidates: list[Candidate]
    null: Candidate
    keys: list[tuple[str, str]]
    sizes: list[str]
    notes: list[str] = field(default_factory=list)
    #: the effects the verdict names: one, a pair, or several that cannot be told apart
    members: list[Candidate] = field(default_factory=list)
    separations: list[Separation] = field(default_factory=list)
    #: effects whose signature did not differ from the baseline at their probes (not candidates)
    unmeasurable: dict[str, float] = field(default_factory=dict)
    #: the θ range each effect's fit could use (its bounds within REACH × its measured probes)
    spans: dict[str, tuple[float, float]] = field(default_factory=dict)
    #: the θ each effect's signature was measured at
    probed: dict[str, tuple[float, ...]] = field(default_factory=dict)

    def further_probes(self) -> dict[str, list[float]]:
        """Probes to measure where the θ of a named effect, or of a best single effect (within
        ``SET_DAICC``; an edge often leaves a residual that makes the verdict "unexplained"), ended on
        the edge of its measured range: at that edge, so that a refit has a measurement there (none
        where the edge is the effect's own bound and the probes already reach it)."""
        singles = sorted((c for c in self.candidates if len(c.effects) == 1), key=lambda c: c.aicc)
        best = [c for c in singles if c.aicc - singles[0].aicc < SET_DAICC]
        out: dict[str, list[float]] = {}
        for c in {c.name: c for c in (*self.members, *best)}.values():
            if not c.on_bound:
                continue
            for effect, theta in zip(c.effects, c.theta):
                lo, hi = self.spans[effect]
                edge = hi if abs(theta - hi) <= abs(theta - lo) else lo
                probe = float(f"{edge:.3g}")
                measured = any(abs(probe - t) <= 1e-3 * (hi - lo) for t in self.probed.get(effect, ()))
                if edge != 0.0 and abs(theta - edge) <= 1e-3 * (hi - lo) and not measured:
                    out.setdefault(effect, []).append(probe)
        return out

    @property
    def ranking(self) -> list[str]:
        """Single effects, best first by AICc."""
        return [c.name for c in sorted(self.candidates, key=lambda c: c.aicc) if len(c.effects) == 1]

    @property
    def named(self) -> list[str]:
        """The effects (or pairs, as ``a+b``) the verdict names."""
        return [c.name for c in self.members]

    def table(self) -> pd.DataFrame:
        rows = [self.null.row()] + [c.row() for c in sorted(self.candidates, key=lambda c: c.aicc)]
        df = pd.DataFrame(rows)
        df["delta_aicc"] = df["aicc"] - self.null.aicc
        return df


def _separation(problem: Gap, keys: list[tuple[str, str]], a: Candidate, b: Candidate, sigs: dict[str, Signature],
                bounds: dict) -> Separation:
    """Expected χ² between two single-effect explanations: each member refitted to the gap the other
    predicts at its fitted θ (no noise); the smaller of the two, with its largest contribution."""
    best = None
    for x, y in ((a, b), (b, a)):
        sx, sy = sigs[x.effects[0]], sigs[y.effects[0]]
        predicted = Gap(-sx.delta(x.theta[0]), np.sqrt(problem.se**2 + sx.se(x.theta[0]) ** 2), problem.level)
        theta, chi, _ = _fit_single(predicted, sy, bounds[y.effects[0]])
        if best is None or chi < best[0]:
            r, var, _ = predicted.residual([sy], [theta])
            best = (chi, r**2 / var)
    chi, parts = best
    k = int(np.argmax(parts))
    return Separation((a.name, b.name), float(chi), keys[k], float(parts[k] / parts.sum()) if parts.sum() else 0.0)


def _level_mask(keys: list[tuple[str, str]]) -> np.ndarray:
    """1 on the ln σ0 entries of a fit vector: the ones a strength level shifts."""
    return np.array([1.0 if stat == "ln_sigma0" else 0.0 for stat, _ in keys])


def signed_fit_vector(gap: GapMap, sizes: list[str], signatures: pd.DataFrame,
                   names: list[str]) -> tuple[np.ndarray, np.ndarray, list[tuple[str, str]], list[str]]:
    """The gap's fit vector on ``sizes``, restricted to the statistics every named effect's signature
    holds; and the statistics left out for want of a signature."""
    g, se, keys = gap.fit_vector(sizes)
    if not names:
        return g, se, keys, []
    measured = signatures[signatures["effect"].isin(names)]
    signed = set.intersection(*(set(measured.loc[measured["effect"] == n, "statistic"]) for n in names))
    keep = [i for i, (stat, _) in enumerate(keys) if stat in signed]
    unsigned = sorted({stat for stat, _ in keys} - signed)
    return g[keep], se[keep], [keys[i] for i in keep], unsigned


def akaike_weights(aiccs: list[float]) -> np.ndarray:
    a = np.asarray(aiccs, float)
    w = np.exp(-(a - np.nanmin(a)) / 2)
    return w / np.nansum(w)


class _FitProblem:
    """The gap :func:`explain` attributes, posed once for every model it tries: the fit vector of the
    fitted classes, each effect's signature on it and the θ range its fit may use, and the same for the
    held-out classes, against which each model is checked.

    Parameters
    ----------
    gap : GapMap
        The gap map to explain.
    signatures : pandas.DataFrame
        The signature table.
    names : list of str
        The effects to try.
    sizes : list of str
        The classes fitted.
    holdout : list of str
        The classes held out (none of ``sizes``); may be empty.
    free_level : bool
        Every model also fits a common shift of ln σ0.
    """

    def __init__(self, gap: GapMap, signatures: pd.DataFrame, names: list[str], sizes: list[str],
                 holdout: list[str], free_level: bool) -> None:
        g, se, self.keys, self.unsigned = signed_fit_vector(gap, sizes, signatures, names)
        self.k = len(g)
        self.problem = Gap(g, se, _level_mask(self.keys) if free_level else None)
        self.sizes, self.holdout = sizes, holdout
        self.sigs = {n: Signature.of_effect(signatures, n, self.keys) for n in names}
        self.spans = {n: self.sigs[n].span(EFFECTS[n].bounds) for n in names}
        if holdout:
            self.hg, self.hse, hkeys, _ = signed_fit_vector(gap, holdout, signatures, names)
            self.hsigs = {n: Signature.of_effect(signatures, n, hkeys) for n in names}
            self.hlevel = _level_mask(hkeys)
        self.chi0 = self.problem.chi2([], [])  # the null model's χ²: what a candidate's share explained is of

    def held_out(self, effects: tuple[str, ...], theta, lvl: float | None) -> tuple[float, float]:
        """χ² and p of the held-out gap at the fitted θ, shifted by the fitted level (not refitted),
        against its prediction error (:func:`prediction_covariance`); NaN without held-out classes."""
        if not self.holdout:
            return float("nan"), float("nan")
        fitted, held = [self.sigs[e] for e in effects], [self.hsigs[e] for e in effects]
        r, _, _ = Gap(self.hg + (lvl or 0.0) * self.hlevel, self.hse).residual(held, theta)
        cov = prediction_covariance(self.problem, fitted, Gap(self.hg, self.hse, None if lvl is None else self.hlevel),
                                    held, theta)
        chi = float(r @ np.linalg.solve(cov, r))
        return chi, float(sps.chi2.sf(chi, len(self.hg)))

    def candidate(self, effects: tuple[str, ...], theta, ci, chi: float) -> Candidate:
        """The model of ``effects`` at their fitted ``theta`` (interval ``ci``, χ² ``chi``), judged.

        Returns
        -------
        Candidate
            With its AICc, residual p, the share of the null χ² it removes, its level, its χ² with the
            signatures taken as exact, whether θ ended on the edge of its span, and its held-out check.
        """
        problem, spans, k = self.problem, self.spans, self.k
        n_par = len(effects) + problem.nuisance
        used = [self.sigs[e] for e in effects]
        on_bound = any(min(abs(t - spans[e][0]), abs(t - spans[e][1])) <= 1e-3 * (spans[e][1] - spans[e][0])
                       for e, t in zip(effects, theta))
        lvl = None if problem.level is None else problem.residual(used, theta)[2]
        chi_h, p_h = self.held_out(effects, theta, lvl)
        p_all = float(sps.chi2.sf(chi + chi_h, k + len(self.hg))) if self.holdout and n_par == 0 else float("nan")
        return Candidate(effects, theta, ci, chi, aicc(chi, n_par, k), float(sps.chi2.sf(chi, k - n_par)),
                         1 - chi / self.chi0 if self.chi0 > 0 else 0.0, lvl,
                         chi2_exact=problem.chi2([s.exact() for s in used], theta), on_bound=bool(on_bound and effects),
                         chi2_holdout=chi_h, p_holdout=p_h, p_all=p_all)


def _signature_notes(signatures: pd.DataFrame, unsigned: list[str], unmeasurable: dict[str, float]) -> list[str]:
    """What an explanation says of the signatures it was given, before any fit.

    Parameters
    ----------
    signatures : pandas.DataFrame
        The signature table.
    unsigned : list of str
        Statistics of the gap that no signature holds (not fitted).
    unmeasurable : dict
        Effects whose signature did not differ from the baseline at its probes, with that p.

    Returns
    -------
    list of str
        One note for each of: unsigned statistics, a scale-free baseline, unmeasurable effects.
    """
    notes: list[str] = []
    if unsigned:
        notes.append(f"the gap has {', '.join(unsigned)} but the signatures do not (measured before it was "
                     "recorded, or a side lacks it): not fitted; measuring the signatures again (the probes are "
                     "cached, nothing is crushed) adds it")
    if "scale_free" in signatures and bool(signatures["scale_free"].all()):
        notes.append("the baseline is scale-free (a fixed sphere count): the signatures of the size-independent "
                     "effects are pooled over the classes")
    if unmeasurable:
        notes.append("no measurable effect at the probes of " + ", ".join(
            f"{n} (p = {p:.2g})" for n, p in unmeasurable.items()) + ": not a candidate; a stronger probe or more "
            "grains would be needed to say what it does")
    return notes


def _weigh(models: list[Candidate]) -> None:
    """Set every model's Akaike weight among ``models``."""
    for c, w in zip(models, akaike_weights([c.aicc for c in models])):
        c.weight = float(w)


#: a verdict, the candidates it names, and the separations of a set's members
_Verdict = tuple[str, list[Candidate], list[Separation]]


def _set_verdict(fit: _FitProblem, null: Candidate, cands: list[Candidate], fitting: list[Candidate],
                 notes: list[str]) -> _Verdict:
    """The verdict when single effects fit: the best one, or the set within ``SET_DAICC`` of it with
    what would separate its members (noted in ``notes``).

    Returns
    -------
    tuple
        The verdict, the candidates it names, and the separations of the set's members (empty for one).
    """
    members = [c for c in fitting if c.aicc - fitting[0].aicc < SET_DAICC]
    if len(members) == 1:
        return members[0].name, members, []
    _weigh([null, *cands])  # the notes quote the weights
    seps = [_separation(fit.problem, fit.keys, a, b, fit.sigs, fit.spans)
            for a, b in itertools.combinations(members, 2)]
    notes.append("the data cannot tell these apart (Akaike weights " +
                 ", ".join(f"{c.name} {c.weight:.2f}" for c in members) + ")")
    notes += [sp.advice() for sp in seps]
    return " or ".join(c.name for c in members), members, seps


def _pair_verdict(fit: _FitProblem, null: Candidate, cands: list[Candidate], singles: list[Candidate],
                  top_pairs: int, notes: list[str]) -> _Verdict | None:
    """Fit the pairs of the ``top_pairs`` best single effects (appended to ``cands``); the best pair
    that fits and beats the null model, or None.

    Returns
    -------
    tuple or None
        The verdict, the pair it names and no separations; None when no pair explains the gap.
    """
    top = [c.effects[0] for c in singles[:top_pairs]]
    for a, b in itertools.combinations(top, 2):
        theta, chi = _fit_pair(fit.problem, [fit.sigs[a], fit.sigs[b]], [fit.spans[a], fit.spans[b]])
        cands.append(fit.candidate((a, b), theta, ((np.nan, np.nan),) * 2, chi))
    both = sorted([c for c in cands if len(c.effects) == 2 and c.fits()],
                  key=lambda c: c.aicc)
    if both and both[0].aicc < null.aicc:
        notes.append("no single effect leaves a residual consistent with noise; a pair does")
        return both[0].name, both[:1], []
    return None


def _verdict(fit: _FitProblem, null: Candidate, cands: list[Candidate], notes: list[str], pairs: bool,
             top_pairs: int) -> _Verdict:
    """Decide between no gap, an effect or a set of them, a pair, and unexplained (see the module
    docstring), appending the reasons to ``notes`` and any pair tried to ``cands``.

    Returns
    -------
    tuple
        The verdict, the candidates it names, and the separations of a set's members.
    """
    if null.fits():
        return NULL, [], []
    if null.fits_in_sample():
        if not null.passes_holdout():
            notes.append(f"the fitted classes show no gap; the held-out ones do (p = {null.p_holdout:.2g})")
        else:  # only the one test over every class fails
            notes.append(f"neither the fitted classes (p = {null.p_residual:.2g}) nor the held-out ones "
                         f"(p = {null.p_holdout:.2g}) show a gap alone; all classes together do (p = {null.p_all:.2g})")
    singles = sorted(cands, key=lambda c: c.aicc)
    in_sample = [c for c in singles if c.fits_in_sample() and c.aicc < null.aicc]
    fitting = [c for c in in_sample if c.passes_holdout()]
    if fit.holdout and len(fitting) < len(in_sample):
        notes.append("fit classes " + ", ".join(fit.sizes) + " but fail the held-out " + ", ".join(fit.holdout) + ": " +
                     ", ".join(f"{c.name} (p = {c.p_holdout:.2g})" for c in in_sample if not c.passes_holdout()))
    if fitting:
        return _set_verdict(fit, null, cands, fitting, notes)
    if pairs and fit.k > 3 + fit.problem.nuisance:
        pair = _pair_verdict(fit, null, cands, singles, top_pairs, notes)
        if pair is not None:
            return pair
    if in_sample:
        notes.append("every effect that fits the fitted classes fails the held-out ones: the cause lies outside "
                     "the library, or acts across sizes as no effect in it does")
    else:
        notes.append("even the best effect leaves a significant residual: the cause lies outside the library")
    return UNEXPLAINED, [], []


def explain(gap: GapMap, signatures: pd.DataFrame, effects: list[str] | None = None,
            sizes: list[str] | None = None, pairs: bool = True, top_pairs: int = 4,
            free_level: bool = False, holdout: list[str] | None = None) -> Explanation:
    """Attribute the gap of ``gap`` (on ``sizes``, default all its classes) to the library's effects.

    ``free_level`` fits a common shift of ln σ0 (a re-calibrated strength scale) in every model.
    ``holdout`` classes are not fitted: each candidate's θ (and level) must also leave their gap
    consistent with noise, else it is no explanation (the two checks at 2.5 % each, a family-wise
    5 %: :attr:`Candidate.alpha`); when every candidate that
    fits fails them the verdict is unexplained.
    """
    sizes = sizes or gap.sizes
    holdout = [c for c in (holdout or []) if c not in sizes]
    names = effects or [e for e in EFFECTS if e in set(signatures["effect"])]
    fit = _FitProblem(gap, signatures, names, sizes, holdout, free_level)
    unmeasurable = {n: p for n in names if (p := fit.sigs[n].p_value()) >= ALPHA}
    notes = _signature_notes(signatures, fit.unsigned, unmeasurable)
    null = fit.candidate((), (), (), fit.chi0)
    if free_level:
        notes.insert(0, f"every model also fits the strength level (null model: strengths × {np.exp(null.level):.3g})")
    cands = []
    for n in names:
        if n in unmeasurable:
            continue
        theta, chi, ci = _fit_single(fit.problem, fit.sigs[n], fit.spans[n])
        cands.append(fit.candidate((n,), (theta,), (ci,), chi))
    verdict, members, separations = _verdict(fit, null, cands, notes, pairs, top_pairs)
    _weigh([null, *cands])  # over every candidate tried, pairs included
    for c in members:
        if c.on_bound:
            notes.append(f"θ of {c.name} ends on the edge of its measured range {fit.spans[c.effects[0]]}: "
                         "measure a further probe there before trusting it")
    return Explanation(verdict, members[0] if members else None, cands, null, fit.keys, list(sizes), notes,
                       members, separations, unmeasurable, fit.spans,
                       {n: tuple(float(t) for t in fit.sigs[n].thetas if t != 0.0) for n in names})
