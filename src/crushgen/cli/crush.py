"""The commands of one grain: ``render`` its run directory, ``run`` LAMMPS on it, or ``crush`` (both)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from ..config import CrushConfig, command_profile
from ..store import MANIFEST_KEYS, RunDir
from .common import (GRAIN_SEED_OPTION, LMP_OPTION, PACKER_OPTION, PROFILE_OPTION, SET_OPTION, SIZE_OPTION,
                     config_option, console, find_engine, grain_config, json_option, with_packer)


def _render(cfg: CrushConfig, out: Path) -> Path:
    """Render the run directory of ``cfg`` under ``out``."""
    from ..generator.deck import render as render_dir

    return render_dir(cfg, out)


def _profile_line(profile: Optional[str]) -> str:
    """Which calibration a crush ran with, in one line (provenance of its σ)."""
    from ..config import profile_provenance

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


def _psi(psi) -> str:
    """Ψ = p_w/p_h for the summary: a number, or why there is none (no strong bond broken: Ψ = ∞)."""
    return "n/a (no strong bond broken)" if psi is None else f"{psi:.3g}"


def _print_result(row: dict) -> None:
    """Print one crush's result row as a two-column table of quantities and values."""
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


def render(
    size: Optional[str] = SIZE_OPTION,
    seed: Optional[int] = GRAIN_SEED_OPTION,
    out: Path = typer.Option(Path("runs"), help="root folder; the run directory inside is named by the parameters' hash"),
    config: Optional[Path] = config_option("see `crushgen show-config`"),
    set_: list[str] = SET_OPTION,
    profile: Optional[str] = PROFILE_OPTION,
    packer: Optional[str] = PACKER_OPTION,
) -> None:
    """Generate a grain and write a self-contained LAMMPS run directory (deck, data, bond table, manifest)."""
    cfg = grain_config(size, seed, config, with_packer(set_, packer), profile)
    path = _render(cfg, out)
    manifest = RunDir(path).manifest(*MANIFEST_KEYS)
    g = manifest["grain"]
    console.print(
        f"{path}\n  {g['spheres']} spheres, {g['bonds']} bonds, porosity {g['porosity']:.3f}, "
        f"coordination {g['coordination']:.2f}, gap {manifest['deck']['gap0'] * 1e3:.3f} mm, "
        f"dt {manifest['deck']['dt']:.3e} s"
    )


def run(
    run_dir: Path = typer.Argument(..., help="a run directory written by `crushgen render`"),
    lmp: Optional[str] = LMP_OPTION,
    ranks: Optional[int] = typer.Option(None, min=1, help="MPI ranks (default: run.mpi_ranks of the manifest)"),
    json_out: bool = json_option(),
) -> None:
    """Run LAMMPS on a rendered run directory and print the crush's result."""
    from ..runs.launch import run_lammps

    RunDir(run_dir).manifest(*MANIFEST_KEYS)  # not a run directory, or a damaged one: said before LAMMPS is looked for
    row = run_lammps(run_dir, find_engine(lmp), ranks)
    console.print_json(json.dumps(row)) if json_out else _print_result(row)


def crush(
    size: Optional[str] = SIZE_OPTION,
    seed: Optional[int] = GRAIN_SEED_OPTION,
    out: Path = typer.Option(Path("runs"), help="root folder of run directories"),
    config: Optional[Path] = config_option(),
    set_: list[str] = SET_OPTION,
    lmp: Optional[str] = LMP_OPTION,
    json_out: bool = json_option(),
    profile: Optional[str] = PROFILE_OPTION,
    packer: Optional[str] = PACKER_OPTION,
) -> None:
    """Render, run and summarise one crush: σ (MPa), F (N), d, spheres, bonds, p, Ψ, wall time."""
    from ..runs.launch import run_lammps

    cfg = grain_config(size, seed, config, with_packer(set_, packer), profile)
    engine = find_engine(lmp)
    row = run_lammps(_render(cfg, out), engine)
    if json_out:
        console.print_json(json.dumps(row))
    else:
        console.print(_profile_line(profile), highlight=False, soft_wrap=True)
        _print_result(row)
