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

This module runs a benchmark: it crushes every case's campaign and writes its laboratory file, diagnoses
the case, resumes, rescores, and scores while the benchmark runs.  The plan and its draws are in
:mod:`.benchmark_plan`, the directory's records in :mod:`.benchmark_records`, the scoring in
:mod:`.benchmark_scoring`, the power curve in :mod:`.benchmark_power` and the report in
:mod:`.benchmark_report`; their public names import from here too.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from ..studies.lab import DROP_COLUMN
from ..runs.sweep import SweepSpec, run_sweep
from ..store import Sweep, finite_or_none, read_json, read_parquet, write_csv, write_json
from .benchmark_plan import (OUTSIDE, OUTSIDE_KINDS, THETA_SHARE, BenchmarkPlan, changed_fields, check_resumed_plan,
                             outside_kind, plan_cases)
from .benchmark_power import POWER_BINS, power_curve, power_table
from .benchmark_records import (RESCORE, WALL_TIME, benchmark_cost, case_baseline, finished_cases,
                                further_probes_measured, saved_plan)
from .benchmark_report import write_benchmark_report
from .benchmark_scoring import CONFIDENT, STRONG, confusion, metrics, score, scorecard
from ..analysis.strength_data import from_csv, from_sweep
from .effects import EFFECTS, get_effects
from .explain import NULL, UNEXPLAINED, explain
from .gap import gap_map
from .signatures import SIGNATURES, effect_spec, load_spec, measure_signatures

#: the names the CLI, the tests and the benchmarks import from here, wherever they are defined
__all__ = [
    "OUTSIDE", "OUTSIDE_KINDS", "THETA_SHARE", "BenchmarkPlan", "plan_cases", "outside_kind", "check_resumed_plan",
    "WALL_TIME", "RESCORE", "saved_plan", "case_baseline", "finished_cases", "further_probes_measured",
    "LAB_COLUMNS", "TRAVEL_COLUMN", "MIXTURE_SHARE", "MIXTURE_FACTOR", "WEAK_PLANE", "make_case", "write_lab",
    "rescore_benchmark", "diagnose_case", "run_benchmark", "interim_score",
    "CONFIDENT", "STRONG", "score", "metrics", "scorecard", "confusion",
    "POWER_BINS", "power_table", "power_curve", "write_benchmark_report",
]

LAB_COLUMNS = ["size_class", "sigma_mpa"]
#: the optional column a laboratory may also record (BenchmarkPlan.lab_travel)
TRAVEL_COLUMN = "travel_at_peak_mm"
#: out-of-library cause "mixture": this share of the grains is of a rock this much weaker
MIXTURE_SHARE, MIXTURE_FACTOR = 0.3, 0.45
#: out-of-library cause "weak_plane": a bedding plane, a band of bonds this much weaker, this wide
WEAK_PLANE = ["bonds.weak_plane_factor=0.2", 'bonds.weak_plane_width="1.5 mm"']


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
        make_case(root, load_spec(baseline), case, workers=workers, travel=plan.lab_travel, modes=plan.lab_modes,
                  **sweep_kw)
        own = case_baseline(root, case["case"], plan.independent)
        if plan.independent:  # the user's simulation: another draw of the same model
            run_sweep(own, SweepSpec(**{**asdict(spec), "seed": case["baseline_seed"]}), workers=workers, **sweep_kw)
        calls[case["case"]] = _diagnose(root, plan, case, signatures)
        # after every case, so that an interim score reads the cases diagnosed so far
        write_json(root / "diagnoses.json", calls)
        clock.save()
    scored = score(root)
    write_json(root / "benchmark.json", {**benchmark_cost(root), "plan": asdict(plan), "wall_time_s": clock.save()})
    return scored


class _WallClock:
    """A benchmark's wall time summed over every run of it, saved after each case (``wall_time.json``)
    so that a run stopped part-way keeps the time it spent and a resume, with more cases or without,
    adds to it."""

    def __init__(self, root: Path, plan: BenchmarkPlan) -> None:
        self.path, self.plan, self.t0 = root / WALL_TIME, plan, time.monotonic()
        # a benchmark finished before this record existed kept its time in benchmark.json
        old = next((read_json(p) for p in (self.path, root / "benchmark.json") if p.exists()), {})
        same = old.get("plan") is not None and not changed_fields(old["plan"], plan)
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


def interim_score(root: str | Path) -> tuple[pd.DataFrame, int]:
    """Diagnose and score the finished cases of a benchmark that may still be running (nothing is
    crushed; ``diagnoses.json`` is rewritten with these cases); returns them and the plan's case count."""
    root = Path(root)
    plan = BenchmarkPlan(**saved_plan(root))
    calls = {case["case"]: _diagnose(root, plan, case) for case in finished_cases(root)}
    write_json(root / "diagnoses.json", calls)
    return score(root), len(read_json(root / "truth" / "labels.json"))
