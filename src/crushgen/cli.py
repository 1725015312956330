"""crushgen command line: one function per command, each calling one library function."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table
from rich.text import Text

from .cli_common import Typer, console, echo_table, err, fail
from .errors import EngineError
from .config import (DEFAULT_PROFILE, SIZE_CLASSES, CrushConfig, command_profile, load_config,
                     profile_resolution_warning, shipped_profiles)
from .store import MANIFEST_KEYS, RESULTS, RunDir, Sweep, write_text

app = Typer(
    add_completion=False,
    no_args_is_help=True,
    help="DEM crushing of single rock grains (LAMMPS BPM) with Weibull bond strength. All quantities in SI units "
    "unless a unit is written (e.g. --set bonds.weibull_scale='8.1 MPa').",
)

SIZE_HELP = f"sieve class in mm, one of {', '.join(SIZE_CLASSES)}"
SET_HELP = "override a configuration value, e.g. --set packing.spheres=500 --set loading.platen_speed='0.02 m/s'"
PROFILE_HELP = (f"calibrated parameter profile: a shipped name ({', '.join(shipped_profiles()) or 'none shipped'}) "
                f"or a TOML path; default {DEFAULT_PROFILE} (the study's basalt calibrated at the default "
                "resolution); 'none' for Table 2 as published (uncalibrated); --config and --set apply on top")
LMP_HELP = "LAMMPS binary to use (default: $CRUSHGEN_LMP, else the PyPI wheel's, else lmp on PATH)"
# where crushes run: shared by every command that runs campaigns
SCHEDULER_OPTION = typer.Option(None, help="address of an existing Dask scheduler, e.g. tcp://10.0.0.1:8786")
SLURM_OPTION = typer.Option(False, help="run on a SLURM cluster through dask-jobqueue")
QUEUE_OPTION = typer.Option(None, help="SLURM partition (with --slurm)")
ACCOUNT_OPTION = typer.Option(None, help="SLURM account (with --slurm)")
WALLTIME_OPTION = typer.Option("04:00:00", help="SLURM job wall time (with --slurm)")
JOBS_OPTION = typer.Option(4, min=1, help="SLURM jobs to start (with --slurm)")
CORES_OPTION = typer.Option(1, min=1, help="cores per SLURM job (with --slurm)")
MEMORY_OPTION = typer.Option("2GB", help="memory per SLURM job (with --slurm)")


def _slurm_options(slurm: bool, queue: str | None, account: str | None, walltime: str, jobs: int, cores: int,
                   memory: str) -> dict | None:
    """dask-jobqueue's SLURMCluster arguments, one serial crush per job process; None without --slurm."""
    if not slurm:
        return None
    return {"queue": queue, "account": account, "walltime": walltime, "cores": cores, "memory": memory,
            "processes": 1, "jobs": jobs}


PACKER_HELP = "sphere packing engine: crushgen (default) or liggghts (LIGGGHTS DEM, apt-get install liggghts); same as --set packing.packer=NAME"


_fail = fail


def _render(cfg: CrushConfig, out: Path) -> Path:
    """Render the run directory of ``cfg`` under ``out``."""
    from .generator.deck import render as render_dir

    return render_dir(cfg, out)


def _config(
    size: Optional[str], seed: Optional[int], config: Optional[Path], overrides: list[str], profile: Optional[str] = None
) -> CrushConfig:
    extra = list(overrides or [])
    if size is not None:
        if size not in SIZE_CLASSES:
            _fail(f"--size {size!r}: unknown sieve class; valid: {', '.join(SIZE_CLASSES)}")
        extra.insert(0, f'grain.size_class="{size}"')
    if seed is not None:
        extra.insert(0, f"seed={seed}")
    profile = command_profile(profile)
    cfg = load_config(config, extra, profile=profile)
    _warn_resolution(cfg, profile)
    return cfg


def _profile_line(profile: Optional[str]) -> str:
    """Which calibration a crush ran with, in one line (provenance of its σ)."""
    from .config import profile_provenance

    command = command_profile(profile)
    if command is None:
        return "profile: none (the study's Table 2 as published, uncalibrated)"
    prov = profile_provenance(command)
    if not prov:
        return f"profile: {command} (a configuration file without a calibration record)"
    fitted = ", ".join(f"{k} {v.get('value')}" for k, v in prov.get("fitted", {}).items())
    res = prov.get("resolution", {})
    at = f"{res.get('spheres')} spheres" if res.get("mode") == "count" else f"resolution {res.get('mode', '?')}"
    return (f"profile: {command} ({fitted or 'no fitted values'}; fitted on {prov.get('grains_per_class', '?')} grains "
            f"of {', '.join(prov.get('fit_classes', [])) or '?'} at {at})")


def _warn_resolution(cfg: CrushConfig, profile: Optional[str]) -> None:
    warning = profile_resolution_warning(cfg, profile)
    if warning:
        err.print(f"warning: {warning}", highlight=False, soft_wrap=True)


def _with_packer(overrides: list[str], packer: Optional[str]) -> list[str]:
    """``--packer NAME`` as the override packing.packer=NAME; LIGGGHTS must be installed to be chosen."""
    if packer is None:
        return list(overrides)
    if packer not in ("crushgen", "liggghts"):
        _fail(f"--packer {packer!r}: unknown packing engine; valid: crushgen, liggghts")
    if packer == "liggghts":
        from .generator.liggghts_packer import find_liggghts

        find_liggghts()
    return [*overrides, f"packing.packer={packer}"]


def _engine(lmp: Optional[str]):
    from .runs.engine import find_engine

    return find_engine(lmp)


def _psi(psi) -> str:
    """Ψ = p_w/p_h for the summary: a number, or why there is none (no strong bond broken: Ψ = ∞)."""
    return "n/a (no strong bond broken)" if psi is None else f"{psi:.3g}"


def _print_result(row: dict) -> None:
    t = Table(show_header=False, box=None)
    fmt = [
        ("crushing strength σ = F/d²", f"{row['sigma'] / 1e6:.3f} MPa  (d = platen gap {row['d_gap'] * 1e3:.3f} mm)"),
        ("σ with nominal size", f"{row['sigma_nominal'] / 1e6:.3f} MPa  (d = {row['d_nominal'] * 1e3:.3f} mm)"),
        ("peak force F", f"{row['peak_force']:.2f} N at {row['travel_at_peak'] * 1e3:.4f} mm travel"),
        ("spheres / bonds", f"{row['spheres']} / {row['bonds']}"),
        ("damage at peak p", f"{row['p_peak']:.4f}  (p_w {row['p_w_peak']:.4f}, p_h {row['p_h_peak']:.4f}, Ψ {_psi(row['psi_peak'])})"),
        ("broken bonds peak / end", f"{row['broken_peak']} / {row['broken_end']}"),
        ("steps", f"{row['steps']}"),
        ("wall time", f"{row.get('wall_time', float('nan')):.1f} s"),
        ("engine", f"{row.get('engine', {}).get('version', '?')} ({row.get('engine', {}).get('path', '?')})"),
        ("run directory", row["run_dir"]),
        *([("not crushed", "fewer than loading.stop_broken of the bonds broke before the travel limit (the grain "
            "rolled, toppled or slid): σ is no crushing strength")] if row.get("crushed") is False else []),
    ]
    for k, v in fmt:
        t.add_row(k, v)
    console.print(t)


@app.command()
def render(
    size: Optional[str] = typer.Option(None, help=SIZE_HELP),
    seed: Optional[int] = typer.Option(None, help="seed of geometry, packing and bond strengths"),
    out: Path = typer.Option(Path("runs"), help="root folder; the run directory inside is named by the parameters' hash"),
    config: Optional[Path] = typer.Option(None, help="TOML configuration file (see `crushgen show-config`)"),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    profile: Optional[str] = typer.Option(None, help=PROFILE_HELP),
    packer: Optional[str] = typer.Option(None, help=PACKER_HELP),
) -> None:
    """Generate a grain and write a self-contained LAMMPS run directory (deck, data, bond table, manifest)."""
    cfg = _config(size, seed, config, _with_packer(set_, packer), profile)
    path = _render(cfg, out)
    manifest = RunDir(path).manifest(*MANIFEST_KEYS)
    g = manifest["grain"]
    console.print(
        f"{path}\n  {g['spheres']} spheres, {g['bonds']} bonds, porosity {g['porosity']:.3f}, "
        f"coordination {g['coordination']:.2f}, gap {manifest['deck']['gap0'] * 1e3:.3f} mm, "
        f"dt {manifest['deck']['dt']:.3e} s"
    )


@app.command()
def run(
    run_dir: Path = typer.Argument(..., help="a run directory written by `crushgen render`"),
    lmp: Optional[str] = typer.Option(None, help=LMP_HELP),
    ranks: Optional[int] = typer.Option(None, min=1, help="MPI ranks (default: run.mpi_ranks of the manifest)"),
    json_out: bool = typer.Option(False, "--json", help="print the result as JSON"),
) -> None:
    """Run LAMMPS on a rendered run directory and print the crush's result."""
    from .runs.launch import run_lammps
    RunDir(run_dir).manifest(*MANIFEST_KEYS)  # not a run directory, or a damaged one: said before LAMMPS is looked for
    row = run_lammps(run_dir, _engine(lmp), ranks)
    console.print_json(json.dumps(row)) if json_out else _print_result(row)


@app.command()
def crush(
    size: Optional[str] = typer.Option(None, help=SIZE_HELP),
    seed: Optional[int] = typer.Option(None, help="seed of geometry, packing and bond strengths"),
    out: Path = typer.Option(Path("runs"), help="root folder of run directories"),
    config: Optional[Path] = typer.Option(None, help="TOML configuration file"),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    lmp: Optional[str] = typer.Option(None, help=LMP_HELP),
    json_out: bool = typer.Option(False, "--json", help="print the result as JSON"),
    profile: Optional[str] = typer.Option(None, help=PROFILE_HELP),
    packer: Optional[str] = typer.Option(None, help=PACKER_HELP),
) -> None:
    """Render, run and summarise one crush: σ (MPa), F (N), d, spheres, bonds, p, Ψ, wall time."""
    from .runs.launch import run_lammps

    cfg = _config(size, seed, config, _with_packer(set_, packer), profile)
    engine = _engine(lmp)
    row = run_lammps(_render(cfg, out), engine)
    if json_out:
        console.print_json(json.dumps(row))
    else:
        console.print(_profile_line(profile), highlight=False, soft_wrap=True)
        _print_result(row)


@app.command()
def sweep(
    sizes: str = typer.Option(",".join(SIZE_CLASSES), help="comma-separated sieve classes (mm)"),
    grains: Optional[int] = typer.Option(None, min=1, help="grains per class (default 35; 8 with --quick)"),
    seed: int = typer.Option(1, help="campaign seed: grain i of class c always gets the same grain"),
    out: Path = typer.Option(Path("sweep"), help="sweep directory (resumes if it exists)"),
    config: Optional[Path] = typer.Option(None, help="TOML configuration file"),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    quick: bool = typer.Option(False, help="a small campaign: 8 grains per class at 400 spheres, with the "
                               "profile calibrated at that resolution with the study's penny cracks, "
                               "qiu2023-basalt-quick-flaws (minutes)"),
    profile: Optional[str] = typer.Option(None, help=PROFILE_HELP),
    workers: int = typer.Option(2, min=1, help="concurrent crushes on the local Dask cluster"),
    scheduler: Optional[str] = SCHEDULER_OPTION,
    slurm: bool = SLURM_OPTION,
    queue: Optional[str] = QUEUE_OPTION,
    account: Optional[str] = ACCOUNT_OPTION,
    walltime: str = WALLTIME_OPTION,
    jobs: int = JOBS_OPTION,
    cores: int = CORES_OPTION,
    memory: str = MEMORY_OPTION,
    packer: Optional[str] = typer.Option(None, help=PACKER_HELP),
    estimate: bool = typer.Option(False, help="print the sphere count per class and the estimated time, and run no "
                                  "campaign (a probe crush of a few seconds, kept nowhere, measures this machine's "
                                  "speed; the stored medians without LAMMPS or with a cluster)"),
) -> None:
    """Crush every grain of every class (default 5 classes × 35 grains); interrupted sweeps resume."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .runs.sweep import QUICK, SweepSpec, run_sweep

    overrides = _with_packer(set_, packer)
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
    _warn_resolution(spec.base_config(), profile)
    from .generator.packing import MIN_GRAIN_SPHERES
    from .runs.estimate import CLUSTER_START_S, campaign_estimate, queued_grain_seconds, remaining_seconds

    local = not (scheduler or slurm)  # the workers are this machine's: their cost can be measured here
    if estimate:
        try:
            engine = _engine(None) if local else None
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
        return
    engine = _engine(None)  # a missing engine is reported before any cluster starts
    slurm_opts = _slurm_options(slurm, queue, account, walltime, jobs, cores, memory)
    bar = Progress(
        TextColumn("[bold]crushes"), BarColumn(), MofNCompleteColumn(),
        TextColumn("failed {task.fields[failed]} · in progress or queued {task.fields[running]}"),
        TimeElapsedColumn(), TextColumn("left ≈ {task.fields[left]}"), console=console,
    )
    task = bar.add_task("sweep", total=None, failed=0, running=0, left="?")
    started = {}

    def show(p) -> None:
        # the first call comes once the sweep has read and checked its tables, before any cluster
        # starts: the probe crush runs only for a campaign that will run
        if not started and p.total:
            todo, crush_s, hours = sum(p.queued.values()), {}, 0.0
            if todo:
                cost = _crush_cost(spec, engine if local else None)
                crush_s = queued_grain_seconds(campaign_estimate(spec, workers=workers, cost=cost))
                hours = (sum(crush_s[c] * n for c, n in p.queued.items()) / workers + CLUSTER_START_S) / 3600
                console.print(f"expected: about {_duration(hours)} for {todo} crushes on "
                              f"{workers} worker(s) at {cost.sphere_step_s * 1e6:.2f} µs a sphere-step "
                              f"({cost.source}; crushgen.runs.estimate)", highlight=False)
            started.update(t=time.monotonic(), todo=todo, hours=hours, crush_s=crush_s)
        left = (remaining_seconds(started["crush_s"], p.queued, p.finished, time.monotonic() - started["t"], workers)
                if started else None)
        bar.update(task, total=p.total, completed=p.done + p.failed, failed=p.failed, running=p.running,
                   left="?" if left is None else _duration(left / 3600))

    with bar:
        table = run_sweep(out, spec, workers=workers, scheduler=scheduler, slurm=slurm_opts, on_progress=show)
    if started.get("todo"):
        took = (time.monotonic() - started["t"]) / 3600
        console.print(f"took {_duration(took)} for {started['todo']} crushes (expected {_duration(started['hours'])})")
    console.print(f"{len(table)} crushes in {out / RESULTS}")
    table, not_crushed = Sweep(out).strength_results()
    if len(not_crushed):
        console.print(Text(f"{len(not_crushed)} of them did not crush their grain (it rolled, toppled or slid under "
                           "the platen): left out of the strengths below and of every statistic", style="yellow"))
    if len(table):
        summary = table.groupby("size_class")["sigma"].agg(["count", "mean", "std"]) / [1, 1e6, 1e6]
        summary = summary.reindex([c for c in SIZE_CLASSES if c in summary.index])
        console.print(summary.rename(columns={"mean": "mean σ (MPa)", "std": "sd σ (MPa)"}).to_string())


def _crush_cost(spec, engine):
    """The cost of a crush for the campaign's estimate: measured by a short probe crush on ``engine``
    (the workers are this machine's), else (None: a cluster's machines, or no LAMMPS here) the stored
    medians."""
    from .runs.estimate import STORED_COST, measure_cost

    if engine is None:
        return STORED_COST
    # a plain line, not a status spinner: a sweep's progress bar may be live already
    console.print("measuring this machine's cost of a crush (a probe crush of a few seconds)", highlight=False)
    return measure_cost(spec, engine)


def _duration(hours: float) -> str:
    return f"{hours:.2f} h" if hours >= 1 else f"{hours * 60:.1f} min"


@app.command()
def upgrade(
    target: Path = typer.Argument(..., help="a sweep directory or a run directory"),
) -> None:
    """Re-summarise results an older crushgen wrote, from the runs' own outputs (reading never does this)."""
    from .runs.launch import upgrade_run
    from .runs.sweep import upgrade_sweep

    if Sweep(target).is_sweep():
        changed = upgrade_sweep(target)
        console.print(f"{target}: {changed} row(s) re-summarised")
    else:
        row = upgrade_run(target)
        console.print(f"{target}: " + ("no result yet" if row is None else f"σ = {row['sigma'] / 1e6:.3f} MPa (current)"))


@app.command()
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
    from .analysis.modes import classify_for_record
    from .postproc.crush import force_displacement
    from .store import archive as archive_tree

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


@app.command()
def report(
    sweep_dir: Path = typer.Argument(..., help="a sweep directory written by `crushgen sweep`"),
    out: Optional[Path] = typer.Option(None, help="output folder (default SWEEP_DIR/report)"),
    study: str = typer.Option("qiu2023", help="published study to compare with"),
    n_boot: int = typer.Option(2000, min=100, help="bootstrap resamples for the confidence intervals"),
    seed: int = typer.Option(0, help="seed of the bootstrap"),
) -> None:
    """Weibull statistics, size effect, failure modes and damage ratios of a sweep, next to the study's tables."""
    from .analysis.report import write_report

    index = write_report(sweep_dir, out, study=study, n_boot=n_boot, seed=seed)
    console.print(f"report: {index}  (Markdown: {index.with_name('report.md')})")


@app.command()
def inspect(
    target: Path = typer.Argument(..., help="a run directory, or any LAMMPS atom dump (id, x y z, radius)"),
    frame: Optional[int] = typer.Option(None, help="one dump frame (negative counts from the end)"),
    json_out: bool = typer.Option(False, "--json", help="print the summary as JSON"),
    pictures: Optional[Path] = typer.Option(None, help="write grain and force-displacement pictures (PNG) here"),
    bonds: Optional[Path] = typer.Option(None, help="a foreign dump's bond dump (dump local of batom1 batom2): "
                                         "pieces from its intact bonds"),
    contact_tolerance: float = typer.Option(0.05, min=0.0, max=1.0, help="a foreign dump without bonds: spheres "
                                            "closer than this share of ri + rj form one piece (an approximation)"),
) -> None:
    """Per dump frame: platen gap, force, broken bonds and fragments (sizes as fractions of the grain's mass).

    Any LAMMPS atom dump works too (plain or gzip, any name, scaled or triclinic): per frame its atoms,
    height, fastest sphere and pieces (from its bond dump, or from contacts as a stated approximation).
    """
    import pandas as pd

    from .postproc.inspect import fragments_of_frame, frame_table, inspect_summary, is_run_dir

    if pictures is not None and not is_run_dir(target):  # refused before anything is printed
        fail(f"{target}: --pictures draws crushgen run directories (they hold the platen table and the bond "
             "record); this is not one")
    if json_out or not is_run_dir(target):
        summary = inspect_summary(target, frame, bonds, contact_tolerance)
        if json_out:
            console.print_json(json.dumps(summary, default=float))
        else:
            rows = summary["frames"] if frame is None else [summary["frame"]]
            echo_table(pd.DataFrame(rows).drop(columns=["fragment_sizes"], errors="ignore"),
                       f"{summary['atom_dump']}: {summary['n_frames']} frame(s), columns {' '.join(summary['columns'])}")
    else:
        table = frame_table(target).drop(columns=["fragment_sizes"], errors="ignore")
        if frame is not None:
            fragments = fragments_of_frame(target, frame)  # refuses a frame the dump does not have
            table = table.iloc[[frame]]
            echo_table(fragments, f"fragments at step {fragments.attrs['step']}")
        echo_table(table, "frames")
    if pictures is not None:
        from .postproc.pictures import run_pictures

        for path in run_pictures(target, pictures, frame):
            console.print(f"picture: {path}")


@app.command()
def export(
    run_dir: Path = typer.Argument(..., help="a run directory"),
    vtk: bool = typer.Option(True, "--vtk", help="VTK PolyData per frame + a .pvd series for ParaView"),
    out: Optional[Path] = typer.Option(None, help="output folder (default RUN_DIR/vtk)"),
    ascii_: bool = typer.Option(False, "--ascii", help="human-readable VTK instead of binary"),
) -> None:
    """Export spheres (radius, fragment) and bonds (state, strength) for ParaView; OVITO opens dump.atoms directly."""
    from .postproc.export import export_vtk

    files = export_vtk(run_dir, out_dir=out, binary=not ascii_)
    console.print(f"{files[-1]}  ({len(files) - 1} frame(s))")


@app.command()
def calibrate(
    target: str = typer.Option("qiu2023", help="qiu2023 (experiment), qiu2023:simulation, or a per-grain CSV (size_class, sigma_mpa)"),
    classes: str = typer.Option("9-12", help="comma-separated classes to fit; the target's other classes are predicted"),
    params: str = typer.Option("strength_scale", help="comma-separated parameters: strength_scale, stiffness_scale, "
                               "cohesion_ratio, radius_multiplier, weibull_shape, strength_stiffness_scale (strength "
                               "and stiffness × one value: the bonds fail at Table 2's strain Φ/E*)"),
    grains: int = typer.Option(8, min=3, help="grains per class in every candidate's campaign (the same grains each time)"),
    seed: int = typer.Option(1, help="campaign seed (common random numbers)"),
    out: Path = typer.Option(Path("calibration"), help="work folder: one cached campaign per candidate (resumes)"),
    config: Optional[Path] = typer.Option(None, help="TOML configuration file (the starting point)"),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    profile: Optional[str] = typer.Option(None, help="start from this profile (default: none, the study's Table 2 "
                                          "as published)"),
    save: Path = typer.Option(Path("profiles/calibrated.toml"), help="where to write the calibrated profile"),
    max_evals: int = typer.Option(10, min=2, help="campaigns at most during the fit"),
    predict: bool = typer.Option(True, help="crush the held-out classes with the fitted parameters"),
    workers: int = typer.Option(2, min=1, help="concurrent crushes on the local Dask cluster"),
    start: list[str] = typer.Option([], "--start", help="starting value of a fitted parameter, e.g. "
                                    "--start strength_scale=14.542 (default: the configuration's value)"),
    scheduler: Optional[str] = SCHEDULER_OPTION,
    slurm: bool = SLURM_OPTION,
    queue: Optional[str] = QUEUE_OPTION,
    account: Optional[str] = ACCOUNT_OPTION,
    walltime: str = WALLTIME_OPTION,
    jobs: int = JOBS_OPTION,
    cores: int = CORES_OPTION,
    memory: str = MEMORY_OPTION,
) -> None:
    """Fit micro-parameters to a target's σ0 (and m, travel at peak) on some classes; predict the others."""
    from .calibrate import Calibration, load_target
    from .calibrate.fit import start_values
    from .calibrate.profile import write_profile

    names = [p.strip() for p in params.split(",") if p.strip()]
    initial = start_values(start, names)
    fit_classes = [c.strip() for c in classes.split(",") if c.strip()]
    full = load_target(target)
    fit_target = full.restrict(fit_classes)
    cal = Calibration(fit_target, out, names, grains=grains,
                      seed=seed, base_overrides=list(set_), config_file=str(config) if config else None,
                      profile=profile, workers=workers, on_event=lambda m: console.print(m, highlight=False),
                      cluster={"scheduler": scheduler,
                               "slurm": _slurm_options(slurm, queue, account, walltime, jobs, cores, memory)})
    engine = _engine(None)
    result = cal.fit(max_evals=max_evals, initial=initial)
    held_out = [c for c in full.classes if c not in fit_classes] if predict else []
    cal.predict(result, full, held_out)
    path = write_profile(result, {"version": engine.version, "origin": engine.origin}, save, save.stem)
    write_text(out / "calibration.json", result.to_json())
    for name, p in result.params.items():
        console.print(f"{name} = {p['value']:.4g}  (95 % CI {p['ci95'][0]:.4g}-{p['ci95'][1]:.4g})")
    for pr in result.predictions:
        console.print(
            f"{pr['size_class']}: predicted σ0 {pr['sigma0_sim_mpa']:.2f} MPa "
            f"({pr['sigma0_sim_ci'][0]:.2f}-{pr['sigma0_sim_ci'][1]:.2f}), m {pr['m_sim']:.2f}; "
            f"target σ0 {pr.get('sigma0_target_mpa', float('nan')):.2f}, m {pr.get('m_target', float('nan')):.2f}"
        )
    console.print(f"{result.crushes} crushes, {result.wall_time:.0f} s; profile {path}; details {out / 'calibration.json'}")


@app.command()
def doctor(lmp: Optional[str] = typer.Option(None, help=LMP_HELP)) -> None:
    """Say which LAMMPS crushgen uses, and which required styles each candidate lacks."""

    from .runs.engine import ENV_VAR, REQUIRED_STYLES, candidates, find_engine, inspect

    t = Table(title="LAMMPS candidates")
    for col in ("origin", "path", "version", "status"):
        t.add_column(col)
    for e in candidates(lmp):
        inspect(e)
        lacks = [f"no {pkg} package" for pkg in ("BPM", "GRANULAR") if e.packages and pkg not in e.packages]
        reason = e.error or "; ".join([*lacks, "lacks " + ", ".join(e.missing)])
        status = Text("usable", style="green") if e.usable else Text(reason, style="red")
        t.add_row(e.origin, str(e.path), e.version or "?", status)
    console.print(t)
    need = "; ".join(f"{k.lower()}: {', '.join(v)}" for k, v in REQUIRED_STYLES.items())
    console.print(f"required styles — {need}", highlight=False)
    chosen = find_engine(lmp)
    extra = f" (LD_LIBRARY_PATH += {chosen.env['LD_LIBRARY_PATH']})" if chosen.env.get("LD_LIBRARY_PATH") else ""
    console.print(f"crushgen uses: {chosen.path} — {chosen.version}{extra}")
    console.print(f"override with --lmp PATH or {ENV_VAR}=PATH")


@app.command("show-config")
def show_config(
    config: Optional[Path] = typer.Option(None, help="TOML configuration file"),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    profile: Optional[str] = typer.Option(None, help=PROFILE_HELP),
) -> None:
    """Print the full validated configuration a crush would use (the study's Table 2 with the default
    profile's calibration, SI units) as JSON."""
    cfg = _config(None, None, config, set_, profile)
    console.print_json(cfg.model_dump_json())


from .cli_diagnose import app as _diagnose_app  # noqa: E402 - the subcommands after the main ones

app.add_typer(_diagnose_app, name="diagnose")


def main() -> None:  # pragma: no cover
    app()
