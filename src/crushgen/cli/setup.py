"""The commands that set crushgen up: ``calibrate`` a profile, ``doctor`` the engine, ``show-config``."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table
from rich.text import Text

from ..store import write_text
from .common import (ACCOUNT_OPTION, CORES_OPTION, JOBS_OPTION, LMP_OPTION, MEMORY_OPTION, PROFILE_OPTION,
                     QUEUE_OPTION, SCHEDULER_OPTION, SET_OPTION, SLURM_OPTION, WALLTIME_OPTION, config_option,
                     console, find_engine, grain_config, slurm_options, workers_option)


def calibrate(
    target: str = typer.Option("qiu2023", help="qiu2023 (experiment), qiu2023:simulation, or a per-grain CSV (size_class, sigma_mpa)"),
    classes: str = typer.Option("9-12", help="comma-separated classes to fit; the target's other classes are predicted"),
    params: str = typer.Option("strength_scale", help="comma-separated parameters: strength_scale, stiffness_scale, "
                               "cohesion_ratio, radius_multiplier, weibull_shape, strength_stiffness_scale (strength "
                               "and stiffness × one value: the bonds fail at Table 2's strain Φ/E*)"),
    grains: int = typer.Option(8, min=3, help="grains per class in every candidate's campaign (the same grains each time)"),
    seed: int = typer.Option(1, help="campaign seed (common random numbers)"),
    out: Path = typer.Option(Path("calibration"), help="work folder: one cached campaign per candidate (resumes)"),
    config: Optional[Path] = config_option("the starting point"),
    set_: list[str] = SET_OPTION,
    profile: Optional[str] = typer.Option(None, help="start from this profile (default: none, the study's Table 2 "
                                          "as published)"),
    save: Path = typer.Option(Path("profiles/calibrated.toml"), help="where to write the calibrated profile"),
    max_evals: int = typer.Option(10, min=2, help="campaigns at most during the fit"),
    predict: bool = typer.Option(True, help="crush the held-out classes with the fitted parameters"),
    workers: int = workers_option(),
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
    from ..calibrate import Calibration, load_target
    from ..calibrate.fit import start_values
    from ..calibrate.profile import write_profile

    names = [p.strip() for p in params.split(",") if p.strip()]
    initial = start_values(start, names)
    fit_classes = [c.strip() for c in classes.split(",") if c.strip()]
    full = load_target(target)
    fit_target = full.restrict(fit_classes)
    cal = Calibration(fit_target, out, names, grains=grains,
                      seed=seed, base_overrides=list(set_), config_file=str(config) if config else None,
                      profile=profile, workers=workers, on_event=lambda m: console.print(m, highlight=False),
                      cluster={"scheduler": scheduler,
                               "slurm": slurm_options(slurm, queue, account, walltime, jobs, cores, memory)})
    engine = find_engine(None)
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


def doctor(lmp: Optional[str] = LMP_OPTION) -> None:
    """Say which LAMMPS crushgen uses, and which required styles each candidate lacks."""
    from ..runs.engine import ENV_VAR, REQUIRED_STYLES, candidates, inspect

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


def show_config(
    config: Optional[Path] = config_option(),
    set_: list[str] = SET_OPTION,
    profile: Optional[str] = PROFILE_OPTION,
) -> None:
    """Print the full validated configuration a crush would use (the study's Table 2 with the default
    profile's calibration, SI units) as JSON."""
    cfg = grain_config(None, None, config, set_, profile)
    console.print_json(cfg.model_dump_json())
