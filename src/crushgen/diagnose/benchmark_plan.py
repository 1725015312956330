"""The plan of a diagnosis benchmark and the cases it draws: what each case hides from the diagnosis.

Every case is a null case (sampling noise only), an effect of the library at a θ drawn as a share of
one of its measured probes, or a cause outside the library (one of ``OUTSIDE_KINDS``).  A benchmark
resumes only with the plan it was run with (:func:`check_resumed_plan`): its cases may grow, nothing else.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from ..store import read_json_object
from .effects import EFFECTS, get_effects
from .signature_model import REACH

OUTSIDE = "outside"
OUTSIDE_KINDS = ("mixture", "weak_plane")
#: a case's θ as a share of a measured probe: weak cases up to the reach of the fit (signature_model.REACH)
THETA_SHARE = (0.25, REACH)


@dataclass
class BenchmarkPlan:
    sizes: list[str]
    grains: int = 20  # per class, in the baseline, the signatures and every case
    cases: int = 24
    seed: int = 1
    overrides: list[str] = field(default_factory=list)
    profile: str | None = None
    effects: list[str] | None = None
    p_null: float = 0.2
    p_outside: float = 0.15
    probes: str = "all"  # or "first": each effect's first probe only
    #: explicit cases instead of random draws: dicts with truth ("null", "outside" or an effect) and theta
    fixed: list[dict] | None = None
    #: every case with a baseline campaign of its own (see the module docstring)
    independent: bool = True
    #: the causes outside the library an "outside" case draws from (OUTSIDE_KINDS)
    outside_kinds: list[str] = field(default_factory=lambda: list(OUTSIDE_KINDS))
    #: the laboratory files also record the platen travel at the peak (a fitted statistic then)
    lab_travel: bool = False
    #: the laboratory files also record each grain's failure mode and post-peak drop (fitted then; the
    #: signatures and every baseline are read with their modes)
    lab_modes: bool = False
    #: the classes θ is fitted on in every case's diagnosis; the others are held out and predicted (the
    #: out-of-library check by prediction); None: every class fitted, none held out
    fit_sizes: list[str] | None = None
    #: rounds of further probes where a fitted θ ends on the edge of its measured range, as
    #: ``diagnose explain`` measures them by default; they join the shared signatures, so every later
    #: diagnosis has them too
    further_rounds: int = 1

    def __post_init__(self) -> None:
        if not 0.0 <= self.p_null + self.p_outside <= 1.0:
            raise ValueError(f"p_null + p_outside = {self.p_null + self.p_outside:g}; valid range: 0 to 1")
        if self.fit_sizes is not None:
            stray = [c for c in self.fit_sizes if c not in self.sizes]
            if stray or not self.fit_sizes:
                raise ValueError(f"fit_sizes {stray or '[]'}: valid: classes of the plan ({', '.join(self.sizes)}), "
                                 "at least one")
        bad = [k for k in self.outside_kinds if k not in OUTSIDE_KINDS]
        if bad or not self.outside_kinds:
            raise ValueError(f"outside_kinds {bad or '[]'}: valid: {', '.join(OUTSIDE_KINDS)} (at least one)")


def plan_cases(plan: BenchmarkPlan) -> list[dict]:
    """The cases' hidden definitions (what :func:`score` compares against)."""
    rng = np.random.default_rng([plan.seed, 7])
    names = [e.name for e in get_effects(plan.effects)]
    if plan.fixed is not None:
        return [{**_case_seeds(i, plan.seed), "effect": None, "theta": None,
                 **({"kind": "mixture"} if c["truth"] == OUTSIDE else {}), **c,
                 **({"effect": c["truth"]} if c["truth"] in EFFECTS else {})} for i, c in enumerate(plan.fixed)]
    cases = []
    for i in range(plan.cases):
        u = rng.random()
        case = {**_case_seeds(i, plan.seed), "effect": None, "theta": None}
        if u < plan.p_null:
            case["truth"] = "null"
        elif u < plan.p_null + plan.p_outside:
            # a stream of its own, so that adding kinds keeps every other case of a plan's seed
            kind = np.random.default_rng([plan.seed, 11, i]).integers(len(plan.outside_kinds))
            case.update(truth=OUTSIDE, kind=plan.outside_kinds[int(kind)])
        else:
            effect = EFFECTS[names[int(rng.integers(len(names)))]]
            # a side of the effect the signatures measured, from weak to the fit's reach, so that
            # accuracy can be read against the strength of the effect (a power curve)
            probe = float(rng.choice(effect.measured_probes(plan.probes)))
            theta = float(np.clip(probe * rng.uniform(*THETA_SHARE), *effect.bounds))
            case.update(truth=effect.name, effect=effect.name, theta=theta)
        cases.append(case)
    return cases


def _case_seeds(i: int, seed: int) -> dict:
    """Case ``i``'s name, laboratory seed and baseline seed: campaign seeds of their own (the signature
    baseline has the plan's ``seed``; every campaign seed gives its grains seeds no other campaign draws)."""
    return {"case": f"case{i:03d}", "seed": 10_000 + 97 * i + seed, "baseline_seed": 500_000 + 97 * i + seed}


def outside_kind(case: dict) -> str | None:
    """The out-of-library cause of a case (labels written before there were kinds: the mixture)."""
    return case.get("kind", "mixture") if case["truth"] == OUTSIDE else None


def check_resumed_plan(root: str | Path, plan: BenchmarkPlan) -> None:
    """Refuse to resume a benchmark directory with another plan than it was run with: only ``cases`` may
    grow (a plan's cases are drawn in order, so more cases keep every earlier one).  Another number of
    grains, other classes or seeds would mix two benchmarks in one table of scores.

    Raises
    ------
    ConfigError
        Naming every field that differs, with both values.
    """
    path = Path(root) / "plan.json"
    if not path.exists():
        return
    saved = read_json_object(path, "benchmark plan")
    try:
        changed, old_cases = changed_fields(saved, plan), BenchmarkPlan(**saved).cases
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: not a plan this crushgen reads ({exc}); start the benchmark in a new --out") from None
    if plan.cases < old_cases:
        changed.append(f"cases: {old_cases} → {plan.cases} (a resume may add cases, not drop them)")
    if changed:
        raise ConfigError(f"{path}: this benchmark was run with another plan ({'; '.join(changed)}); resume it with "
                          "the same options (only --cases may grow) or start a new --out")


def changed_fields(saved: dict, plan: BenchmarkPlan) -> list[str]:
    """The fields other than ``cases`` in which ``plan`` differs from a saved plan, each with both values
    (a plan saved before a field existed holds that field's default)."""
    old, new = asdict(BenchmarkPlan(**saved)), asdict(plan)
    return [f"{k}: {old[k]!r} → {new[k]!r}" for k in new if k != "cases" and old[k] != new[k]]
