"""The commands of a campaign: run a ``sweep``, ``upgrade`` its results, ``archive`` it, ``report`` on it."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer
from rich.text import Text

from ..config import SIZE_CLASSES, command_profile, shipped_profiles
from ..errors import EngineError
from ..store import RESULTS, Sweep
from .common import (ACCOUNT_OPTION, CORES_OPTION, JOBS_OPTION, MEMORY_OPTION, PACKER_OPTION, PROFILE_OPTION,
                     QUEUE_OPTION, SCHEDULER_OPTION, SET_OPTION, SLURM_OPTION, WALLTIME_OPTION, config_option,
                     console, find_engine, slurm_options, warn_resolution, with_packer, workers_option)


def _duration(hours: float) -> str:
    """A duration for the user: in hours from one hour on, else in minutes."""
    return f"{hours:.2f} h" if hours >= 1 else f"{hours * 60:.1f} min"


def _crush_cost(spec, engine):
    """The cost of a crush for the campaign's estimate.

    Parameters
    ----------
    spec : crushgen.runs.sweep.SweepSpec
        The campaign.
    engine : crushgen.runs.engine.Engine or None
        Measure the cost with a short probe crush on this engine (the workers are this machine's);
        None (a cluster's machines, or no LAMMPS here): the stored medians.
    """
    from ..runs.estimate import STORED_COST, measure_cost

    if engine is None:
        return STORED_COST
    # a plain line, not a status spinner: a sweep's progress bar may be live already
    console.print("measuring this machine's cost of a crush (a probe crush of a few seconds)", highlight=False)
    return measure_cost(spec, engine)


def _sweep_spec(sizes: str, grains: Optional[int], seed: int, config: Optional[Path], overrides: list[str],
                quick: bool, profile: Optional[str]):
    """The campaign the ``sweep`` options define, validated (``--quick`` fills in what is not given).

    Returns
    -------
    crushgen.runs.sweep.SweepSpec
        The campaign, with the profile and configuration file's content copied in.
    """
    from ..runs.sweep import QUICK, SweepSpec

    if quick:
        overrides = [*QUICK["overrides"], *overrides]
        grains = grains or QUICK["grains"]
        if profile is None and QUICK["profile"] in shipped_profiles():
            profile = QUICK["profile"]  # calibrated at the quick resolution
    profile = command_profile(profile)
    spec = SweepSpec.with_profile(
        profile,
        config_file=config,
        sizes=[s.strip() for s in sizes.split(",") if s.strip()],
        grains=grains or 35,
        seed=seed,
        overrides=overrides,
    )
    spec.validate()
    warn_resolution(spec.base_config(), profile)
    return spec


def _print_estimate(spec, workers: int, local: bool) -> None:
    """Print ``sweep --estimate``: the sphere count and time per class, and the grains the generator refuses.

    Parameters
    ----------
    spec : crushgen.runs.sweep.SweepSpec
        The campaign.
    workers : int
        Crushes at once.
    local : bool
        The workers are this machine's: the cost of a crush is measured here (when LAMMPS is found).
    """
    from ..generator.packing import MIN_GRAIN_SPHERES
    from ..runs.estimate import campaign_estimate

    try:
        engine = find_engine(None) if local else None
    except EngineError:
        engine = None  # without LAMMPS here, the stored cost
    cost = _crush_cost(spec, engine)
    table = campaign_estimate(spec, workers=workers, cost=cost)
    console.print(table.rename(columns={"crush_s": "s per crush", "class_h": f"h per class ({workers} workers)"})
                  .to_string(index=False))
    console.print(f"about {table['class_h'].sum():.2f} h in all (spheres x steps to the stop rule x the cost of a "
                  f"sphere-step, {cost.sphere_step_s * 1e6:.2f} µs at {cost.spheres} spheres, {cost.source}; "
                  "a guide, not a promise)")
    for row in table[table["refused"] > 0].itertuples():
        console.print(Text.assemble(("warning: ", "yellow"),
                                    f"{row.refused:.0%} of the sampled {row.size_class} mm grains would hold fewer "
                                    f"than {MIN_GRAIN_SPHERES} spheres: the generator refuses them, so the class "
                                    "would lose its smallest grains (lower packing.sphere_radius)"))


class _SweepDisplay:
    """A running sweep's progress bar, with the time it is expected to take and the time it took.

    Parameters
    ----------
    spec : crushgen.runs.sweep.SweepSpec
        The campaign.
    engine : crushgen.runs.engine.Engine or None
        Where the cost of a crush is measured (None: the stored medians, for a cluster's workers).
    workers : int
        Crushes at once.
    """

    def __init__(self, spec, engine, workers: int) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self.spec, self.engine, self.workers = spec, engine, workers
        self.bar = Progress(
            TextColumn("[bold]crushes"), BarColumn(), MofNCompleteColumn(),
            TextColumn("failed {task.fields[failed]} · in progress or queued {task.fields[running]}"),
            TimeElapsedColumn(), TextColumn("left ≈ {task.fields[left]}"), console=console,
        )
        self.task = self.bar.add_task("sweep", total=None, failed=0, running=0, left="?")
        #: set by the first report of the sweep: when it started, its crushes to do, the hours expected
        #: and the seconds a crush of each class is expected to take
        self.started: float | None = None
        self.todo, self.hours, self.crush_s = 0, 0.0, {}

    def _expect(self, p) -> None:
        """Print the time the crushes ``p`` has queued are expected to take, and start the clock."""
        from ..runs.estimate import CLUSTER_START_S, campaign_estimate, queued_grain_seconds

        self.todo = sum(p.queued.values())
        if self.todo:
            cost = _crush_cost(self.spec, self.engine)
            self.crush_s = queued_grain_seconds(campaign_estimate(self.spec, workers=self.workers, cost=cost))
            self.hours = (sum(self.crush_s[c] * n for c, n in p.queued.items()) / self.workers + CLUSTER_START_S) / 3600
            console.print(f"expected: about {_duration(self.hours)} for {self.todo} crushes on "
                          f"{self.workers} worker(s) at {cost.sphere_step_s * 1e6:.2f} µs a sphere-step "
                          f"({cost.source}; crushgen.runs.estimate)", highlight=False)
        self.started = time.monotonic()

    def show(self, p) -> None:
        """Show the sweep's progress ``p`` (a :class:`crushgen.runs.sweep.Progress`)."""
        from ..runs.estimate import remaining_seconds

        # the first call comes once the sweep has read and checked its tables, before any cluster
        # starts: the probe crush runs only for a campaign that will run
        if self.started is None and p.total:
            self._expect(p)
        left = (remaining_seconds(self.crush_s, p.queued, p.finished, time.monotonic() - self.started, self.workers)
                if self.started is not None else None)
        self.bar.update(self.task, total=p.total, completed=p.done + p.failed, failed=p.failed, running=p.running,
                        left="?" if left is None else _duration(left / 3600))

    def print_took(self) -> None:
        """Print how long the crushes took against what was expected (nothing when none was to do)."""
        if self.todo:
            took = (time.monotonic() - self.started) / 3600
            console.print(f"took {_duration(took)} for {self.todo} crushes (expected {_duration(self.hours)})")


def _print_strengths(out: Path) -> None:
    """Print the count, mean and sd of σ per class of the sweep in ``out``, and how many grains did not crush."""
    table, not_crushed = Sweep(out).strength_results()
    if len(not_crushed):
        console.print(Text(f"{len(not_crushed)} of them did not crush their grain (it rolled, toppled or slid under "
                           "the platen): left out of the strengths below and of every statistic", style="yellow"))
    if len(table):
        summary = table.groupby("size_class")["sigma"].agg(["count", "mean", "std"]) / [1, 1e6, 1e6]
        summary = summary.reindex([c for c in SIZE_CLASSES if c in summary.index])
        console.print(summary.rename(columns={"mean": "mean σ (MPa)", "std": "sd σ (MPa)"}).to_string())


def sweep(
    sizes: str = typer.Option(",".join(SIZE_CLASSES), help="comma-separated sieve classes (mm)"),
    grains: Optional[int] = typer.Option(None, min=1, help="grains per class (default 35; 8 with --quick)"),
    seed: int = typer.Option(1, help="campaign seed: grain i of class c always gets the same grain"),
    out: Path = typer.Option(Path("sweep"), help="sweep directory (resumes if it exists)"),
    config: Optional[Path] = config_option(),
    set_: list[str] = SET_OPTION,
    quick: bool = typer.Option(False, help="a small campaign: 8 grains per class at 400 spheres, with the "
                               "profile calibrated at that resolution with the study's penny cracks, "
                               "qiu2023-basalt-quick-flaws (minutes)"),
    profile: Optional[str] = PROFILE_OPTION,
    workers: int = workers_option(),
    scheduler: Optional[str] = SCHEDULER_OPTION,
    slurm: bool = SLURM_OPTION,
    queue: Optional[str] = QUEUE_OPTION,
    account: Optional[str] = ACCOUNT_OPTION,
    walltime: str = WALLTIME_OPTION,
    jobs: int = JOBS_OPTION,
    cores: int = CORES_OPTION,
    memory: str = MEMORY_OPTION,
    packer: Optional[str] = PACKER_OPTION,
    estimate: bool = typer.Option(False, help="print the sphere count per class and the estimated time, and run no "
                                  "campaign (a probe crush of a few seconds, kept nowhere, measures this machine's "
                                  "speed; the stored medians without LAMMPS or with a cluster)"),
) -> None:
    """Crush every grain of every class (default 5 classes × 35 grains); interrupted sweeps resume."""
    from ..runs.sweep import run_sweep

    spec = _sweep_spec(sizes, grains, seed, config, with_packer(set_, packer), quick, profile)
    local = not (scheduler or slurm)  # the workers are this machine's: their cost can be measured here
    if estimate:
        _print_estimate(spec, workers, local)
        return
    engine = find_engine(None)  # a missing engine is reported before any cluster starts
    slurm_opts = slurm_options(slurm, queue, account, walltime, jobs, cores, memory)
    display = _SweepDisplay(spec, engine if local else None, workers)
    with display.bar:
        table = run_sweep(out, spec, workers=workers, scheduler=scheduler, slurm=slurm_opts, on_progress=display.show)
    display.print_took()
    console.print(f"{len(table)} crushes in {out / RESULTS}")
    _print_strengths(out)


def upgrade(
    target: Path = typer.Argument(..., help="a sweep directory or a run directory"),
) -> None:
    """Re-summarise results an older crushgen wrote, from the runs' own outputs (reading never does this)."""
    from ..runs.launch import upgrade_run
    from ..runs.sweep import upgrade_sweep

    if Sweep(target).is_sweep():
        changed = upgrade_sweep(target)
        console.print(f"{target}: {changed} row(s) re-summarised")
    else:
        row = upgrade_run(target)
        console.print(f"{target}: " + ("no result yet" if row is None else f"σ = {row['sigma'] / 1e6:.3f} MPa (current)"))


def archive(
    source: Path = typer.Argument(..., help="a sweep, calibration, diagnosis or benchmark directory"),
    dest: Path = typer.Argument(..., help="a new directory for the copy"),
    running: bool = typer.Option(False, "--running", help="copy a campaign a sweep is still running on, as it "
                                 "stands (its crushes in flight are run again when the copy resumes)"),
    curves: bool = typer.Option(False, "--curves", help="keep each run's platen table too, as one curves table "
                                "(its force-displacement curve, for the report's force figure)"),
    modes: bool = typer.Option(True, "--modes/--no-modes", help="classify each finished run's failure mode from "
                               "its outputs and keep it in the copy (the copy cannot classify it later)"),
) -> None:
    """A light copy to share or commit: tables and definitions whole, each campaign's run directories
    packed into one table of their manifests, results and failure modes (runs.parquet).

    `report` and `diagnose` (also `--modes`) read the copy as they read the original, and `sweep` resumes
    on it without crushing a finished grain again; LAMMPS's other outputs (logs, break records, dumps)
    stay with the original.
    """
    from ..analysis.modes import classify_for_record
    from ..postproc.crush import force_displacement
    from ..store import archive as archive_tree

    counts = archive_tree(source, dest, running=running, curves=curves, classify=classify_for_record if modes else None,
                          read_curve=force_displacement)
    console.print(f"{dest}: {counts['run_dirs']} run directories packed, {counts['files']} files, "
                  f"{counts['bytes_after'] / 1e6:.1f} MB of {counts['bytes_before'] / 1e6:.1f} MB")
    if counts["no_curve"]:
        console.print(f"curves not kept: {len(counts['no_curve'])} (first: {counts['no_curve'][0]})", markup=False)
    if modes:
        missing = counts["not_classified"]
        console.print(f"failure modes kept: {counts['classified']}" + (f"; not classified: {len(missing)}" if missing else ""))
        for line in missing[:10]:
            console.print(f"  {line}", markup=False)
        if len(missing) > 10:
            console.print(f"  … and {len(missing) - 10} more")


def report(
    sweep_dir: Path = typer.Argument(..., help="a sweep directory written by `crushgen sweep`"),
    out: Optional[Path] = typer.Option(None, help="output folder (default SWEEP_DIR/report)"),
    study: str = typer.Option("qiu2023", help="published study to compare with"),
    n_boot: int = typer.Option(2000, min=100, help="bootstrap resamples for the confidence intervals"),
    seed: int = typer.Option(0, help="seed of the bootstrap"),
) -> None:
    """Weibull statistics, size effect, failure modes and damage ratios of a sweep, next to the study's tables."""
    from ..analysis.report import write_report

    index = write_report(sweep_dir, out, study=study, n_boot=n_boot, seed=seed)
    console.print(f"report: {index}  (Markdown: {index.with_name('report.md')})")
