"""The ``crushgen diagnose`` sub-app: gap map, attribution, confirmation and benchmark of the sim-to-real gap."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from ..config import SIZE_CLASSES
from .common import Typer, console, fail, workers_option

app = Typer(no_args_is_help=True, help="Where simulation and laboratory disagree, why, and how far it shrinks.")

SIM_HELP = "simulated campaign: a crushgen sweep directory"
REAL_HELP = "laboratory data: qiu2023 (Table 3, experiment), a per-grain or per-class CSV, or another sweep directory"
PROBES_HELP = "all: every probe of each effect; first: only its first (cheaper)"
FURTHER_HELP = ("rounds of further probes where a fitted θ ends on the edge of its measured range (0: none; then "
                "the edge is only reported)")
OUT_HELP = "directory the diagnosis writes into (tables, figures, JSON with provenance); default SIM/diagnosis"

# shared by several stages
SIM_ARGUMENT = typer.Argument(..., help=SIM_HELP)
REAL_ARGUMENT = typer.Argument(..., help=REAL_HELP)
OUT_OPTION = typer.Option(None, help=OUT_HELP)
PROBES_OPTION = typer.Option("all", help=PROBES_HELP)


def _list(text: Optional[str], valid=None, what: str = "value") -> Optional[list[str]]:
    """The items of a comma-separated option (None when it is not given).

    Parameters
    ----------
    text : str or None
        The option's value.
    valid : list of str or None
        The items accepted; another one is an error naming it (None: any).
    what : str
        What an item is, for the error.
    """
    if text is None:
        return None
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if valid is not None and t not in valid]
    if bad:
        fail(f"unknown {what} {', '.join(bad)}; valid: {', '.join(valid)}")
    return items


def _effects(text: Optional[str]) -> Optional[list[str]]:
    """The effects of a comma-separated ``--effects`` (None: not given), each checked against the library."""
    from ..diagnose.effects import EFFECTS

    return _list(text, list(EFFECTS), "effect")


def _show(df, title: str) -> None:
    """Print ``df`` as a table titled ``title``, its floats to three significant digits."""
    t = Table(title=title)
    for c in df.columns:
        t.add_column(str(c))
    for row in df.itertuples(index=False):
        t.add_row(*[f"{v:.3g}" if isinstance(v, float) else str(v) for v in row])
    console.print(t)


@app.command()
def effects() -> None:
    """List the effect library: name, what θ means, its probes and range."""
    from ..diagnose.effects import EFFECTS

    t = Table(title="effect library")
    for c in ("effect", "θ", "probes", "range", "size-dependent", "what it changes"):
        t.add_column(c)
    for e in EFFECTS.values():
        t.add_row(e.name, e.unit, ", ".join(f"{p:g}" for p in e.probes), f"{e.bounds[0]:g} to {e.bounds[1]:g}",
                  "yes" if e.size_dependent else "no", e.summary)
    console.print(t)


@app.command()
def gap(
    sim: Path = SIM_ARGUMENT,
    real: str = REAL_ARGUMENT,
    out: Optional[Path] = OUT_OPTION,
    sizes: Optional[str] = typer.Option(None, help="classes to compare (default: those both hold)"),
    boot: int = typer.Option(1000, min=100, max=100_000, help="bootstrap replicates per side"),
    seed: int = typer.Option(0, min=0, help="seed of the bootstrap"),
    modes: bool = typer.Option(False, help="also compare failure-mode fractions and the post-peak drop (data need a mode or post_peak_drop column; reads every run's curve and fragments)"),
) -> None:
    """Gap map: simulated minus real per class and statistic, with Holm-corrected significance."""
    from ..diagnose.stages import run_gap

    out = out or sim / "diagnosis"
    result = run_gap(sim, real, out, _list(sizes, list(SIZE_CLASSES), "size class"), boot, seed, modes)
    _show(result.table[["statistic", "size_class", "sim", "real", "gap", "se", "z", "p_holm", "significant"]], "gap map")
    from ..diagnose.report import write_diagnosis

    console.print(f"{result.verdict}  →  {out / 'gap.csv'}, {out / 'gap.png'}, {write_diagnosis(out)}")


@app.command()
def explain(
    sim: Path = SIM_ARGUMENT,
    real: str = REAL_ARGUMENT,
    out: Optional[Path] = OUT_OPTION,
    effects: Optional[str] = typer.Option(None, help="effects to try, comma-separated (default: the whole library)"),
    grains: int = typer.Option(20, min=3, max=10_000, help="paired grains per class of every signature sweep "
                               "(fewer make signatures too noisy to attribute with)"),
    fit_sizes: Optional[str] = typer.Option(None, help="classes θ is fitted on (default: all); the rest are held out"),
    workers: int = workers_option("Dask workers (one serial LAMMPS each)", most=1024),
    probes: str = PROBES_OPTION,
    free_level: bool = typer.Option(False, "--free-level", help="also fit a common strength level (a re-calibrated "
                                    "strength scale), so that effects are judged on the gap's shape across classes"),
    further_probes: int = typer.Option(1, min=0, max=5, help=FURTHER_HELP),
    modes: bool = typer.Option(False, help="also fit the post-peak drop and the fractions of modes I and III where "
                               "the laboratory records them (columns post_peak_drop, mode); reads every run's curve "
                               "and fragments"),
) -> None:
    """Measure each effect's signature (common random numbers) and fit it to the gap; rank by AICc."""
    from ..diagnose.stages import run_explain

    out = out or sim / "diagnosis"
    if probes not in ("all", "first"):
        fail(f"--probes {probes!r}; valid: all, first")
    result = run_explain(sim, real, out, _effects(effects), grains,
                    _list(fit_sizes, list(SIZE_CLASSES), "size class"), workers, probes=probes,
                    free_level=free_level, further_rounds=further_probes, modes=modes)
    _show(result.table(), "attribution (best first)")
    from ..diagnose.report import write_diagnosis

    console.print(f"verdict: {result.verdict}  " + " ".join(result.notes) + f"  →  {write_diagnosis(out)}")


@app.command()
def confirm(
    sim: Path = SIM_ARGUMENT,
    real: str = REAL_ARGUMENT,
    out: Optional[Path] = typer.Option(None, help=OUT_HELP + " (must hold explanation.json)"),
    grains: Optional[int] = typer.Option(None, min=3, max=10_000, help="grains per class (default: the campaign's)"),
    workers: int = workers_option("Dask workers", most=1024),
    effect: Optional[str] = typer.Option(
        None, help="confirm this candidate of the explanation (e.g. a member of a set verdict) instead of "
        "the chosen effect; names as in explanation.csv"),
) -> None:
    """Re-simulate with the chosen effect at its fitted θ (new seeds) and measure the remaining gap."""
    from ..diagnose.report import write_diagnosis
    from ..diagnose.stages import run_confirm

    out = out or sim / "diagnosis"
    result = run_confirm(sim, real, out, grains, workers, effect=effect)
    _show(result.summary, "remaining share of the gap (after / before)")
    console.print(f"report: {write_diagnosis(out)}")


@app.command()
def report(out: Path = typer.Argument(..., help="a diagnosis directory")) -> None:
    """Write diagnosis.md from the stages found in a diagnosis directory."""
    from ..diagnose.report import write_diagnosis

    console.print(str(write_diagnosis(out)))


@app.command()
def benchmark(
    out: Path = typer.Option(Path("diagnose-benchmark"), help="benchmark directory (resumable)"),
    cases: int = typer.Option(24, min=1, max=10_000, help="synthetic laboratories"),
    grains: int = typer.Option(20, min=3, max=10_000, help="grains per class everywhere (the laboratory had 35)"),
    sizes: str = typer.Option("6-9,12-15,18-21", help="classes of every campaign"),
    effects: Optional[str] = typer.Option(None, help="effects in play (default: the whole library)"),
    seed: int = typer.Option(1, min=0, help="seed of the baseline and of the cases' draws"),
    profile: Optional[str] = typer.Option("qiu2023-basalt-quick", help="parameter profile of every campaign"),
    set_: list[str] = typer.Option(["packing.spheres=150"], "--set", help="configuration overrides"),
    workers: int = workers_option("Dask workers", most=1024),
    probes: str = PROBES_OPTION,
    independent: bool = typer.Option(True, "--independent/--shared-baseline",
                                     help="give every case a baseline campaign of its own (independent draws, as "
                                     "a user's data are), or compare all with one shared baseline (cheaper, biased)"),
    outside: str = typer.Option("mixture,weak_plane", help="causes outside the library the 'outside' cases draw "
                                "from: mixture (a share of weaker rock), weak_plane (a bedding plane of weak bonds)"),
    lab_travel: bool = typer.Option(False, "--lab-travel", help="the laboratory files also record the platen "
                                    "travel at the peak (then a fitted statistic)"),
    lab_modes: bool = typer.Option(False, "--lab-modes", help="the laboratory files also record each grain's failure "
                                   "mode and post-peak drop (then fitted; every run's curve and fragments are read)"),
    null_share: float = typer.Option(0.2, min=0.0, max=1.0, help="chance that a case is null (no effect)"),
    outside_share: float = typer.Option(0.15, min=0.0, max=1.0, help="chance that a case's cause is outside the "
                                        "library"),
    fit_sizes: Optional[str] = typer.Option(None, help="classes θ is fitted on in every case (default: all); the "
                                            "others are held out and predicted, as `explain --fit-sizes` does"),
    further_probes: int = typer.Option(1, min=0, max=5, help=FURTHER_HELP + "; measured on the signatures' "
                                       "baseline and shared by every later case"),
    interim: bool = typer.Option(False, "--interim", help="crush nothing: diagnose and score the cases finished "
                                 "so far in --out (safe beside the benchmark running there); the plan options "
                                 "are read from --out"),
    rescore_from: Optional[Path] = typer.Option(None, "--rescore-from", help="crush nothing: score this benchmark "
                                                "directory's finished cases again into --out, with laboratory "
                                                "files that record the travel at the peak when --lab-travel is "
                                                "given (strengths only otherwise); --out links to its campaigns"),
) -> None:
    """Score the diagnosis on synthetic laboratories whose cause is withheld from it."""
    from ..diagnose.benchmark import (OUTSIDE_KINDS, BenchmarkPlan, confusion, interim_score, metrics,
                                     rescore_benchmark, run_benchmark, write_benchmark_report)

    if rescore_from is not None:
        if not (rescore_from / "truth" / "labels.json").exists():
            raise typer.BadParameter(f"{rescore_from} holds no benchmark whose cases are drawn yet "
                                     "(no truth/labels.json)", param_hint="--rescore-from")
        try:
            rescore_benchmark(rescore_from, out, travel=lab_travel)
        except ValueError as err:
            raise typer.BadParameter(str(err), param_hint="--out") from err
        interim = True
    if interim:
        if not (out / "truth" / "labels.json").exists():
            raise typer.BadParameter(f"{out} holds no benchmark whose cases are drawn yet (no truth/labels.json)",
                                     param_hint="--out")
        scored, planned = interim_score(out)
        console.print(f"{len(scored)} of {planned} cases finished")
        if len(scored):
            console.print(json.dumps(metrics(scored), indent=2))
            _show(confusion(scored).reset_index(), "confusion (rows: truth, columns: call)")
            console.print(f"report: {write_benchmark_report(out)}")
        return
    plan = BenchmarkPlan(sizes=_list(sizes, list(SIZE_CLASSES), "size class"), grains=grains, cases=cases,
                         seed=seed, overrides=list(set_), profile=profile, effects=_effects(effects), probes=probes,
                         independent=independent, outside_kinds=_list(outside, list(OUTSIDE_KINDS), "outside kind"),
                         lab_travel=lab_travel, lab_modes=lab_modes, p_null=null_share, p_outside=outside_share,
                         fit_sizes=_list(fit_sizes, list(SIZE_CLASSES), "size class") if fit_sizes else None,
                         further_rounds=further_probes)
    scored = run_benchmark(out, plan, workers)
    console.print(json.dumps(metrics(scored), indent=2))
    _show(confusion(scored).reset_index(), "confusion (rows: truth, columns: call)")
    console.print(f"report: {write_benchmark_report(out)}")
