"""Validation on withheld effects: synthetic laboratories whose cause only the scorer knows.

Each case is a fresh campaign (new seeds) with one of: an effect of the
library switched on at a random strength, no effect (a null case: sampling
noise only), or a cause outside the library (a weaker lithology mixed into the
sample: a share of the grains much weaker, which no effect models).  The
diagnosis of a case reads only ``cases/<id>/lab.csv`` (size_class, sigma_mpa:
the form a laboratory gives) plus a baseline and the signatures; what was
done to the case lives under ``truth/`` and only :func:`score` reads it.

Cases are independent draws, as a user's data are: each case has a baseline
campaign of its own (``cases/<id>/baseline``, seeds no other campaign uses) as
well as its own laboratory, so that one baseline's sampling deviation cannot
give every case the same error.  The signatures are properties of the model:
they are measured once, on the signature baseline (``baseline/``, the plan's
seed), and every case reuses them with their errors.  ``independent=False``
compares every case with the signature baseline instead (cheaper, and biased).

Every case is diagnosed as ``diagnose explain`` diagnoses by default: a θ that ends on the edge of the
measured range gets a further probe there, measured on the signature baseline; it joins the shared
signatures (``signatures/signatures.json`` lists them), so a resumed benchmark diagnoses every case
with all of them.  A grain that was not crushed has no strength: a case's laboratory leaves it out.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd
from scipy import stats as sps

from ..analysis.lab import DROP_COLUMN
from ..errors import ConfigError
from ..runs.sweep import SweepSpec, read_results, run_sweep
from ..store import Sweep, finite_or_none, read_json, read_json_object, read_parquet, write_csv, write_json, write_text
from .data import from_csv, from_sweep
from .effects import EFFECTS, get_effects
from .explain import NULL, REACH, UNEXPLAINED, Signature, explain, signed_fit_vector
from .gap import ALPHA, gap_map
from .report import markdown_table
from .signatures import SIGNATURE_RECORD, SIGNATURES, effect_spec, load_spec, measure_signatures, signature_markdown

OUTSIDE = "outside"
#: a benchmark's wall time over all its runs, kept while it runs
WALL_TIME = "wall_time.json"
LAB_COLUMNS = ["size_class", "sigma_mpa"]
#: the optional column a laboratory may also record (BenchmarkPlan.lab_travel)
TRAVEL_COLUMN = "travel_at_peak_mm"
#: out-of-library cause "mixture": this share of the grains is of a rock this much weaker
MIXTURE_SHARE, MIXTURE_FACTOR = 0.3, 0.45
#: out-of-library cause "weak_plane": a bedding plane, a band of bonds this much weaker, this wide
WEAK_PLANE = ["bonds.weak_plane_factor=0.2", 'bonds.weak_plane_width="1.5 mm"']
OUTSIDE_KINDS = ("mixture", "weak_plane")
#: a case's θ as a share of a measured probe: weak cases up to the reach of the fit (explain.REACH)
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


def case_baseline(root: str | Path, case: str, independent: bool) -> Path:
    """The baseline campaign case ``case`` is diagnosed against."""
    return Path(root) / "cases" / case / "baseline" if independent else Path(root) / "baseline"


def outside_kind(case: dict) -> str | None:
    """The out-of-library cause of a case (labels written before there were kinds: the mixture)."""
    return case.get("kind", "mixture") if case["truth"] == OUTSIDE else None


def _lab_table(results: pd.DataFrame, case: dict, travel: bool = False, modes: bool = False) -> pd.DataFrame:
    """The laboratory file of a case's campaign: strengths, and as asked the travel at the peak and
    (``results`` then read with :func:`from_sweep` ``modes=True``) each grain's mode and post-peak drop."""
    lab = pd.DataFrame({"size_class": results["size_class"], "sigma_mpa": results["sigma"] / 1e6})
    columns = [*LAB_COLUMNS]
    if travel:
        lab[TRAVEL_COLUMN] = results["travel_at_peak"].to_numpy(float) * 1e3
        columns.append(TRAVEL_COLUMN)
    if modes:
        lab["mode"], lab[DROP_COLUMN] = results["mode"].to_numpy(object), results[DROP_COLUMN].to_numpy(float)
        columns += ["mode", DROP_COLUMN]
    if outside_kind(case) == "mixture":
        rng = np.random.default_rng(case["seed"])
        weak = rng.random(len(lab)) < MIXTURE_SHARE
        lab.loc[weak, "sigma_mpa"] *= MIXTURE_FACTOR
    # shuffled within the file so that row order carries nothing
    return lab.sample(frac=1.0, random_state=case["seed"] % 2**32).reset_index(drop=True)[columns]


def make_case(root: Path, spec: SweepSpec, case: dict, workers: int = 2, travel: bool = False,
              modes: bool = False, **sweep_kw) -> Path:
    """Crush the case's campaign (under truth/) and write the laboratory CSV the diagnosis sees."""
    sims = root / "truth" / "sims" / case["case"]
    if case["effect"]:
        case_spec = effect_spec(spec, EFFECTS[case["effect"]], case["theta"], seed=case["seed"])
    else:
        extra = WEAK_PLANE if outside_kind(case) == "weak_plane" else []
        case_spec = SweepSpec(**{**asdict(spec), "seed": case["seed"], "overrides": [*spec.overrides, *extra]})
    run_sweep(sims, case_spec, workers=workers, **sweep_kw)
    return write_lab(sims, root / "cases" / case["case"] / "lab.csv", case, travel, modes)


def write_lab(sims: Path, lab: Path, case: dict, travel: bool = False, modes: bool = False) -> Path:
    """The laboratory file ``lab`` of a case whose campaign ``sims`` has finished."""
    # a laboratory repeats a test whose grain rolled away uncrushed: it records no strength for it (both
    # readers leave such grains out); with modes every run is classified, as a laboratory classifies
    # what it crushed
    results = from_sweep(sims, modes=True).grains if modes else Sweep(sims).strength_results()[0]
    lab.parent.mkdir(parents=True, exist_ok=True)
    write_csv(lab, _lab_table(results, case, travel, modes))
    return lab


#: what a rescored benchmark directory records about its source
RESCORE = "rescore.json"


def rescore_benchmark(source: str | Path, dest: str | Path, travel: bool = True) -> list[str]:
    """A benchmark directory ``dest`` that scores ``source``'s finished cases again with laboratory files
    that also record the platen travel at the peak (``travel``; what a laboratory's force-displacement
    curves give), crushing nothing.

    ``dest`` links (relative links) to ``source``'s baselines, signatures and hidden labels and holds
    laboratory files, a plan and (after :func:`interim_score`) diagnoses of its own.  Returns the cases
    written; a case of ``source`` that has not finished is left out, so a running benchmark may be
    rescored again later.
    """
    source, dest = Path(source), Path(dest)
    if source.resolve() == dest.resolve():
        raise ValueError(f"{dest}: the rescored benchmark needs a directory of its own, not its source's")
    plan = {**saved_plan(source), "lab_travel": travel}
    dest.mkdir(parents=True, exist_ok=True)

    def link(name: str) -> None:
        here = dest / name
        here.parent.mkdir(parents=True, exist_ok=True)
        if not here.is_symlink():
            here.symlink_to(os.path.relpath(source / name, here.parent), target_is_directory=True)

    for name in ("baseline", "signatures", "truth"):
        link(name)
    write_json(dest / "plan.json", plan)
    write_json(dest / RESCORE, {"source": str(source), "lab_travel": travel})
    done = []
    for case in finished_cases(source):
        link(f"cases/{case['case']}/baseline")
        write_lab(source / "truth" / "sims" / case["case"], dest / "cases" / case["case"] / "lab.csv", case, travel,
                  plan["lab_modes"])
        done.append(case["case"])
    return done


def diagnose_case(lab_csv: str | Path, baseline_dir: str | Path, signatures: str | Path,
                  modes: bool = False, fit_sizes: list[str] | None = None,
                  further: Callable[[dict[str, list[float]]], pd.DataFrame] | None = None, rounds: int = 1) -> dict:
    """The diagnosis of one laboratory file: what a user would run, from the CSV alone (``modes``: as
    ``crushgen diagnose explain --modes``; ``fit_sizes``: as ``--fit-sizes``, the other classes held out).

    ``further`` measures the probes a fit asks for where its θ ended on the edge of the measured range
    and returns the signature table with them, up to ``rounds`` times (as ``explain --further-probes``);
    without it the signatures are used as they are."""
    real = from_csv(lab_csv)
    modes = modes and real.has_failure_records
    gap = gap_map(from_sweep(baseline_dir, modes=modes), real, modes=modes)
    holdout = [c for c in gap.sizes if c not in fit_sizes] if fit_sizes else None
    table = read_parquet(signatures)
    result = explain(gap, table, sizes=fit_sizes, holdout=holdout)
    for _ in range(rounds if further is not None else 0):
        more = result.further_probes()
        if not more:
            break
        table = further(more)
        result = explain(gap, table, sizes=fit_sizes, holdout=holdout)
    ranking = result.ranking
    if result.verdict == NULL:
        call = "null"
    elif result.verdict == UNEXPLAINED:
        call = OUTSIDE
    else:
        call = result.verdict
    alternative = next((r for r in ranking if r != call), None)
    theta = dict(zip(result.chosen.effects, result.chosen.theta)) if result.chosen else {}
    named = result.named or [call]
    singles = [c for c in result.candidates if len(c.effects) == 1]
    return {"call": call, "named": named, "top2": [call, alternative], "theta": theta, "gap_verdict": gap.verdict,
            "null_p": result.null.p_residual, "null_p_all": finite_or_none(result.null.p_all), "ranking": ranking,
            "weights": {c.name: c.weight for c in result.candidates},
            # every single effect's fit, so a truth named in a set is scored on its own θ and interval
            "theta_single": {c.name: c.theta[0] for c in singles},
            "theta_ci95": {c.name: list(c.ci[0]) for c in singles},
            "null_chi2": result.null.chi2, "statistics": len(result.keys), "holdout": holdout or []}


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
        changed, old_cases = _changed_fields(saved, plan), BenchmarkPlan(**saved).cases
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path}: not a plan this crushgen reads ({exc}); start the benchmark in a new --out") from None
    if plan.cases < old_cases:
        changed.append(f"cases: {old_cases} → {plan.cases} (a resume may add cases, not drop them)")
    if changed:
        raise ConfigError(f"{path}: this benchmark was run with another plan ({'; '.join(changed)}); resume it with "
                          "the same options (only --cases may grow) or start a new --out")


def run_benchmark(root: str | Path, plan: BenchmarkPlan, workers: int = 2, **sweep_kw) -> pd.DataFrame:
    """Baseline, signatures, cases and their diagnoses (resumable with the same plan, or more cases);
    returns the scored cases."""
    root = Path(root)
    check_resumed_plan(root, plan)
    root.mkdir(parents=True, exist_ok=True)
    clock = _WallClock(root, plan)
    spec = _baseline_spec(plan)
    baseline = root / "baseline"
    run_sweep(baseline, spec, workers=workers, **sweep_kw)
    extra = further_probes_measured(root)

    def signatures(more: dict[str, list[float]] | None = None) -> pd.DataFrame:
        for effect, thetas in (more or {}).items():
            extra[effect] = sorted({*extra.get(effect, []), *thetas})
        return measure_signatures(baseline, get_effects(plan.effects), root / "signatures", grains=plan.grains,
                                  workers=workers, probes=plan.probes, further=extra, modes=plan.lab_modes,
                                  **sweep_kw)

    signatures()
    clock.save()
    cases = plan_cases(plan)
    truth = root / "truth"
    truth.mkdir(exist_ok=True)
    write_json(truth / "labels.json", cases)
    write_json(root / "plan.json", asdict(plan))
    calls = {}
    for case in cases:
        lab = make_case(root, load_spec(baseline), case, workers=workers, travel=plan.lab_travel,
                        modes=plan.lab_modes, **sweep_kw)
        own = case_baseline(root, case["case"], plan.independent)
        if plan.independent:  # the user's simulation: another draw of the same model
            run_sweep(own, SweepSpec(**{**asdict(spec), "seed": case["baseline_seed"]}), workers=workers, **sweep_kw)
        calls[case["case"]] = _diagnose(root, plan, case, signatures)
        # after every case, so that an interim score reads the cases diagnosed so far
        write_json(root / "diagnoses.json", calls)
        clock.save()
    scored = score(root)
    write_json(root / "benchmark.json", {**_cost(root), "plan": asdict(plan), "wall_time_s": clock.save()})
    return scored


def _changed_fields(saved: dict, plan: BenchmarkPlan) -> list[str]:
    """The fields other than ``cases`` in which ``plan`` differs from a saved plan, each with both values
    (a plan saved before a field existed holds that field's default)."""
    old, new = asdict(BenchmarkPlan(**saved)), asdict(plan)
    return [f"{k}: {old[k]!r} → {new[k]!r}" for k in new if k != "cases" and old[k] != new[k]]


class _WallClock:
    """A benchmark's wall time summed over every run of it, saved after each case (``wall_time.json``)
    so that a run stopped part-way keeps the time it spent and a resume, with more cases or without,
    adds to it."""

    def __init__(self, root: Path, plan: BenchmarkPlan) -> None:
        self.path, self.plan, self.t0 = root / WALL_TIME, plan, time.monotonic()
        # a benchmark finished before this record existed kept its time in benchmark.json
        old = next((read_json(p) for p in (self.path, root / "benchmark.json") if p.exists()), {})
        same = old.get("plan") is not None and not _changed_fields(old["plan"], plan)
        self.earlier = float(old.get("wall_time_s") or 0.0) if same else 0.0

    def save(self) -> float:
        spent = self.earlier + time.monotonic() - self.t0
        write_json(self.path, {"plan": asdict(self.plan), "wall_time_s": spent})
        return spent


def _baseline_spec(plan: BenchmarkPlan) -> SweepSpec:
    return SweepSpec.with_profile(plan.profile, sizes=plan.sizes, grains=plan.grains, seed=plan.seed,
                                  overrides=list(plan.overrides))


def _diagnose(root: Path, plan: BenchmarkPlan, case: dict, further=None) -> dict:
    return diagnose_case(root / "cases" / case["case"] / "lab.csv", case_baseline(root, case["case"], plan.independent),
                         root / "signatures" / SIGNATURES, plan.lab_modes, plan.fit_sizes, further, plan.further_rounds)


def further_probes_measured(root: str | Path) -> dict[str, list[float]]:
    """The further probes a benchmark's diagnoses have asked for so far (they are part of its signatures)."""
    path = Path(root) / "signatures" / SIGNATURE_RECORD
    return {k: list(v) for k, v in read_json(path).get("further_probes", {}).items()} if path.exists() else {}


def _cost(root: Path) -> dict:
    """Crushes recorded under a benchmark (the tables' rows, not the run directories: a benchmark
    resumed from committed tables holds only the runs crushed since), the hours they took (each
    crush's wall time, summed over the workers) and their engines."""
    tables = [Sweep(spec_file.parent).results() for spec_file in sorted(root.glob("**/sweep.json"))]
    tables = [t for t in tables if len(t)]
    rows = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    hours = float(rows["wall_time"].astype(float).sum()) / 3600 if "wall_time" in rows else None
    engines = sorted(set(rows["engine_version"].astype(str))) if "engine_version" in rows else []
    return {"crushes": len(rows), "crush_hours": hours, "engine": engines}


def finished_cases(root: str | Path) -> list[dict]:
    """The cases of a benchmark whose laboratory and (independent plans) own baseline are complete:
    what an interim score may diagnose while the benchmark still runs."""
    root = Path(root)
    plan = BenchmarkPlan(**saved_plan(root))
    expected = len(plan.sizes) * plan.grains
    done = []
    for case in read_json(root / "truth" / "labels.json"):
        if not (root / "cases" / case["case"] / "lab.csv").exists():
            continue
        own = Sweep(case_baseline(root, case["case"], plan.independent))
        if plan.independent and len(own.results()) + len(own.failures()) < expected:
            continue
        done.append(case)
    return done


def interim_score(root: str | Path) -> tuple[pd.DataFrame, int]:
    """Diagnose and score the finished cases of a benchmark that may still be running (nothing is
    crushed; ``diagnoses.json`` is rewritten with these cases); returns them and the plan's case count."""
    root = Path(root)
    plan = BenchmarkPlan(**saved_plan(root))
    calls = {case["case"]: _diagnose(root, plan, case) for case in finished_cases(root)}
    write_json(root / "diagnoses.json", calls)
    return score(root), len(read_json(root / "truth" / "labels.json"))


def saved_plan(root: str | Path) -> dict:
    """The plan a benchmark directory was run with (older directories: in benchmark.json, shared baseline)."""
    root = Path(root)
    if (root / "plan.json").exists():
        return read_json(root / "plan.json")
    return read_json(root / "benchmark.json").get("plan", {})


def score(root: str | Path) -> pd.DataFrame:
    """Join the diagnoses with the hidden labels: one row per case."""
    root = Path(root)
    labels = read_json(root / "truth" / "labels.json")
    calls = read_json(root / "diagnoses.json")
    rows = []
    for case in labels:
        if case["case"] not in calls:  # not finished yet (an interim score)
            continue
        d = calls[case["case"]]
        truth = case["truth"]
        # the truth's own single-effect fit where recorded (diagnoses before it: the chosen one's θ only)
        est = d.get("theta_single", d["theta"]).get(truth) if case["effect"] else None
        ci = d.get("theta_ci95", {}).get(truth) if case["effect"] else None
        named = d.get("named", [d["call"]])  # diagnoses written before set verdicts name one call
        alone = named[0] if len(named) == 1 else None
        rows.append({
            "case": case["case"], "truth": truth, "kind": outside_kind(case), "theta_true": case["theta"],
            "call": d["call"],
            "top1": d["call"] == truth, "top2": truth in d["top2"] or truth in d["call"].split("+"),
            "in_named_set": truth in named or any(truth in n.split("+") for n in named),
            "named_alone": named == [truth],
            "theta_fit": est, "theta_error": None if est is None else est - case["theta"],
            "theta_covered": None if ci is None else bool(ci[0] <= case["theta"] <= ci[1]),
            # one effect named with Akaike weight ≥ CONFIDENT that is not the truth
            "confident_wrong": bool(alone not in (None, "null", OUTSIDE, truth) and "+" not in alone
                                    and d.get("weights", {}).get(alone, 0.0) >= CONFIDENT),
        })
    return pd.DataFrame(rows)


def metrics(scored: pd.DataFrame) -> dict:
    """Accuracy, false alarms, out-of-library calls and θ recovery of scored cases."""
    by = lambda kind: scored[scored["truth"] == kind]  # noqa: E731
    effect_cases = scored[~scored["truth"].isin(["null", OUTSIDE])]
    hit = effect_cases[effect_cases["top1"]]
    rel = (hit["theta_error"].abs() / hit["theta_true"].abs()) if len(hit) else pd.Series(dtype=float)
    return {
        "cases": len(scored),
        "top1": float(scored["top1"].mean()),
        "top2": float(scored["top2"].mean()),
        "top1_effect_cases": float(effect_cases["top1"].mean()) if len(effect_cases) else None,
        "truth_in_named_set": float(effect_cases["in_named_set"].mean()) if len(effect_cases) else None,
        "named_alone": float(effect_cases["named_alone"].mean()) if len(effect_cases) else None,
        "false_alarm_rate": float((by("null")["call"] != "null").mean()) if len(by("null")) else None,
        "null_cases": len(by("null")),
        "outside_called_unexplained": float((by(OUTSIDE)["call"] == OUTSIDE).mean()) if len(by(OUTSIDE)) else None,
        "outside_cases": len(by(OUTSIDE)),
        **{f"outside_{kind}_called_unexplained": float((sub["call"] == OUTSIDE).mean())
           for kind, sub in by(OUTSIDE).groupby("kind")},
        "theta_rel_error_median": float(rel.median()) if len(rel) else None,
        "theta_covered_named": _share(effect_cases.loc[effect_cases["in_named_set"], "theta_covered"]),
        "confident_wrong": float(effect_cases["confident_wrong"].mean()) if len(effect_cases) else None,
    }


def _share(flags: pd.Series) -> float | None:
    """The share of True among the recorded (not None) flags; None when none is recorded."""
    flags = flags.dropna()
    return float(flags.astype(bool).mean()) if len(flags) else None


def scorecard(scored: pd.DataFrame, power: pd.DataFrame) -> pd.DataFrame:
    """The benchmark against its targets: one row per figure, with its value, its target, the cases it
    is measured on and whether it is met (None: no case to measure it on)."""
    m = metrics(scored)  # the figures it already computes, judged here against their targets
    figures = ["noncentrality", "observed_chi2", "statistics"]
    cases = scored.drop(columns=[c for c in figures if c in scored]).merge(power[["case", *figures]], on="case",
                                                                             how="left")
    effect = cases[~cases["truth"].isin(["null", OUTSIDE])]
    strong = effect[effect["noncentrality"].astype(float) >= STRONG]
    null = cases[cases["truth"] == "null"]
    outside = cases[cases["truth"] == OUTSIDE]
    named = effect[effect["in_named_set"]]
    rows = []

    def row(figure, value, target, n, met):
        rows.append({"figure": figure, "value": value, "target": target, "cases": n,
                     "met": None if value is None or n == 0 else bool(met)})

    fa = m["false_alarm_rate"]
    row("null cases: false alarms", fa, "≤ 0.10", len(null), fa is not None and fa <= 0.10)
    if len(null):
        # the sum of independent χ²_k is χ² with Σk degrees of freedom: the mean's 95 % range
        dof, n = float(null["statistics"].sum()), len(null)
        lo, hi = sps.chi2.ppf(0.025, dof) / n, sps.chi2.ppf(0.975, dof) / n
        mean = float(null["observed_chi2"].mean())
        row("null cases: mean χ² of the gap", mean, f"{lo:.1f}-{hi:.1f} (95 % range, mean k = {dof / n:.1f})", n,
            lo <= mean <= hi)
    else:
        row("null cases: mean χ² of the gap", None, "inside its 95 % range", 0, False)
    in_set = float(strong["in_named_set"].mean()) if len(strong) else None
    row(f"effect cases with λ ≥ {STRONG:g}: truth in the named set", in_set, "≥ 0.90", len(strong),
        in_set is not None and in_set >= 0.90)
    alone = float(strong["named_alone"].mean()) if len(strong) else None
    row(f"effect cases with λ ≥ {STRONG:g}: truth named alone", alone, "≥ 0.70", len(strong),
        alone is not None and alone >= 0.70)
    wrong = m["confident_wrong"]
    row(f"effect cases: a confident wrong call (one effect, weight ≥ {CONFIDENT:g}, not the truth)", wrong, "≤ 0.10",
        len(effect), wrong is not None and wrong <= 0.10)
    caught = m["outside_called_unexplained"]
    row("out-of-library cases: called unexplained (in sample or by the held-out classes)", caught, "≥ 0.60",
        len(outside), caught is not None and caught >= 0.60)
    covered = m["theta_covered_named"]
    row("named cases: θ's 95 % interval covers the truth", covered, "≥ 0.85",
        int(named["theta_covered"].notna().sum()), covered is not None and covered >= 0.85)
    return pd.DataFrame(rows)


#: an effect named alone with at least this Akaike weight is a confident call
CONFIDENT = 0.9
#: the noncentrality from which an effect counts as strong (issue 14's done-when lines)
STRONG = 12.0

#: noncentrality bins of the power curve: below detection, marginal, detectable, strong
POWER_BINS = (0.0, 4.0, 12.0, 30.0, np.inf)


def power_table(root: str | Path) -> pd.DataFrame:
    """Per case, how detectable its true effect was: the noncentrality of the gap it should cause.

    λ = Σ Δ(θ_true)² / (se_gap² + se_Δ²) over the fit statistics, with Δ the effect's measured
    signature at the true θ and se_gap the errors of the case's own gap map; the gap test then
    detects it with probability P(χ²_k(λ) > its 5 % critical value).  Observed χ² is the null
    model's, what the test saw.  A case without an effect (null, outside) has no λ.
    """
    root = Path(root)
    labels = read_json(root / "truth" / "labels.json")
    diagnosed = read_json(root / "diagnoses.json")
    signatures = read_parquet(root / "signatures" / SIGNATURES)
    independent = saved_plan(root).get("independent", False)  # older directories: one shared baseline
    rows = []
    for case in (c for c in labels if c["case"] in diagnosed):
        baseline = from_sweep(case_baseline(root, case["case"], independent))
        gap = gap_map(baseline, from_csv(root / "cases" / case["case"] / "lab.csv"))
        g, se, keys, _ = signed_fit_vector(gap, gap.sizes, signatures, [case["effect"]] if case["effect"] else [])
        k, crit = len(g), float(sps.chi2.isf(ALPHA, len(g)))
        row = {"case": case["case"], "truth": case["truth"], "theta": case["theta"], "statistics": k,
               "observed_chi2": float(np.sum(g**2 / se**2)), "noncentrality": None, "detection_power": None}
        if case["effect"]:
            sig = Signature.of_effect(signatures, case["effect"], keys)
            lam = float(np.sum(sig.delta(case["theta"]) ** 2 / (se**2 + sig.se(case["theta"]) ** 2)))
            row.update(noncentrality=lam, detection_power=float(sps.ncx2.sf(crit, k, lam)))
        rows.append(row)
    return pd.DataFrame(rows)


def power_curve(scored: pd.DataFrame, power: pd.DataFrame) -> pd.DataFrame:
    """Effect cases binned by noncentrality: expected and observed detection, top-1 and top-2 hits."""
    cases = scored.merge(power[["case", "noncentrality", "detection_power"]], on="case")
    cases = cases[cases["noncentrality"].notna()].copy()
    cases["bin"] = pd.cut(cases["noncentrality"].astype(float), list(POWER_BINS), right=False)
    rows = []
    for interval, grp in cases.groupby("bin", observed=False):
        rows.append({"noncentrality": f"{interval.left:g}-{interval.right:g}", "cases": len(grp),
                     "expected_detection": grp["detection_power"].mean() if len(grp) else None,
                     "detected": (grp["call"] != "null").mean() if len(grp) else None,
                     "top1": grp["top1"].mean() if len(grp) else None,
                     "top2": grp["top2"].mean() if len(grp) else None})
    return pd.DataFrame(rows)


def _power_figure(scored: pd.DataFrame, power: pd.DataFrame, path: Path) -> None:
    from ..postproc.canvas import new_figure, save_png

    cases = scored.merge(power, on=["case", "truth"])
    cases = cases[cases["noncentrality"].notna()].sort_values("noncentrality")
    fig, (ax,) = new_figure(width=7.5, height=4.2, ncols=1)
    lam = np.maximum(cases["noncentrality"].astype(float), 0.05)
    ax.plot(lam, cases["detection_power"], "-", color="0.5", label="expected detection P(χ² > crit)")
    for hit, marker, y, label in ((cases["call"] != "null", "o", 1.08, "gap detected"),
                                  (cases["top1"].astype(bool), "*", 1.16, "effect named (top-1)")):
        ax.plot(lam[hit], np.full(int(hit.sum()), y), marker, color="#1f4e79", linestyle="none", label=label)
        ax.plot(lam[~hit], np.full(int((~hit).sum()), y - 1.2), marker, color="#d62728", linestyle="none",
                markerfacecolor="none")
    ax.set(xscale="log", xlabel="noncentrality λ of the true effect", ylabel="probability / hit (filled) or miss (open)",
           title="Benchmark cases against the strength of their effect", ylim=(-0.2, 1.25))
    ax.legend(fontsize="x-small", loc="center left")
    save_png(fig, path)


def confusion(scored: pd.DataFrame) -> pd.DataFrame:
    return pd.crosstab(scored["truth"], scored["call"], dropna=False)


def _na(value):
    """A figure that could not be computed (None or NaN) reads "n/a" in the report."""
    return "n/a" if value is None or (isinstance(value, float) and np.isnan(value)) else value


def _rescore_note(root: Path) -> list[str]:
    if not (root / RESCORE).exists():
        return []
    what = read_json(root / RESCORE)
    return [f"Rescored from `{what['source']}`, crushing nothing: the same cases, baselines and signatures, with "
            "laboratory files that " + ("also record the platen travel at the peak (`travel_at_peak_mm`, fitted as "
            "the mean ln travel)." if what["lab_travel"] else "record the strengths only."), ""]


def write_benchmark_report(root: str | Path) -> Path:
    """``root/benchmark.md``: figures of merit, confusion matrix, every case, cost and provenance."""
    root = Path(root)
    scored = score(root)
    plan = saved_plan(root)
    planned = plan["cases"] if plan["fixed"] is None else len(plan["fixed"])
    # a finished benchmark's record; an interim one (still running) counts its tables so far
    finished = len(scored) == planned and (root / "benchmark.json").exists()
    running = read_json(root / WALL_TIME) if (root / WALL_TIME).exists() else {}
    meta = read_json(root / "benchmark.json") if finished else {**_cost(root), **running}
    m = metrics(scored)
    conf = confusion(scored)
    figures = pd.DataFrame(list(m.items()), columns=["figure", "value"], dtype=object).map(_na)
    cases = scored[["case", "truth", "theta_true", "call", "theta_fit", "top2"]].set_axis(
        ["case", "truth", "θ true", "call", "θ fitted", "top-2 hit"], axis=1).map(_na)
    lines = [
        "# Diagnosis benchmark on withheld effects", "",
        f"Plan: classes {', '.join(plan['sizes'])}, {plan['grains']} grains per class in the baseline, every "
        f"signature and every case; {planned} cases"
        + ("; " if len(scored) == planned else f" (**interim: {len(scored)} diagnosed so far**); ")
        + f"profile {plan['profile']}, overrides {plan['overrides']}; probes {plan['probes']}; seed {plan['seed']}; "
        f"effects {', '.join(plan['effects'] or ['all'])}. "
        + ("Every case has a baseline campaign of its own (`cases/<id>/baseline`, fresh seeds); the signatures "
           "were measured once, on `baseline/`. " if plan.get("independent") else
           "Every case is compared with the one shared baseline `baseline/` (cases not independent). ")
        + f"Cost: {meta['crushes']} crushes"
        + (f", {meta['crush_hours']:.2f} crush-hours" if meta.get("crush_hours") is not None else "")
        + (f", {meta['wall_time_s'] / 60:.0f} min wall time (every run of it, stopped or not"
           + (")" if finished else ", so far)") if meta.get("wall_time_s")
           else "")
        + f". Engine: {', '.join(meta.get('engine', ['?']))}.", "",
        *_rescore_note(root),
        markdown_table(figures, ".2f"), "",
        "Confusion matrix (rows: truth, columns: the diagnosis' call):", "",
        markdown_table(conf.rename_axis(None, axis=1).reset_index().rename(columns={"truth": "truth \\ call"})), "",
        markdown_table(cases, ".2f"), "",
    ]
    lines += ["What each effect moves at the signature baseline (mean shift over the classes at each probe, "
              "with its z; bold: |z| > 2):", "",
              signature_markdown(read_parquet(root / "signatures" / SIGNATURES)), ""]
    power = power_table(root)
    write_csv(root / "power.csv", power)
    card = scorecard(scored, power)
    write_csv(root / "scorecard.csv", card)
    lines += ["Against the targets (`scorecard.csv`; λ: the noncentrality of the gap the true effect should cause):",
              "", markdown_table(card.assign(met=card["met"].map({True: "yes", False: "no", None: "n/a"})).map(_na),
                                 ".2f"), ""]
    curve = power_curve(scored, power)
    if len(curve) and curve["cases"].sum():
        _power_figure(scored, power, root / "power.png")
        lines += [
            "Power curve (`power.csv`, `power.png`): effect cases binned by the noncentrality λ of the gap their "
            "true effect should cause against the gap map's errors; `expected_detection` is the gap test's "
            "power at that λ, `detected` how often the diagnosis called a gap at all.", "",
            markdown_table(curve.map(_na), ".2f"), "",
        ]
    path = root / "benchmark.md"
    write_text(path, "\n".join(lines))
    return path
