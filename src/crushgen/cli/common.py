"""What every crushgen command shares: the consoles, the one error path and the shared options.

Every command runs inside :func:`guarded`: a :class:`crushgen.errors.CrushgenError`, a
file-system error or a bad value becomes one ``error:`` line naming the path or field, with exit
code 2 (3 for engine problems: LAMMPS, MPI, the Dask scheduler), never a traceback.  User text
(paths, values, LAMMPS output) is printed as it is: rich markup is off on both consoles.

An option that several commands take is defined here once, as a ``typer.Option`` default (``*_OPTION``)
or, where its help text varies by command, a function that makes one (``*_option``).
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any, Callable, Optional

import typer
from rich.console import Console
from rich.text import Text

from ..config import (DEFAULT_PROFILE, SIZE_CLASSES, CrushConfig, command_profile, load_config,
                      profile_resolution_warning, shipped_profiles)
from ..errors import CrushgenError

console = Console(markup=False)
err = Console(stderr=True, markup=False)


def fail(message: str, code: int = 2) -> None:
    """Print ``error: message`` on one line and exit.

    Parameters
    ----------
    message : str
        What went wrong; printed as it is (not wrapped, no markup read in it).
    code : int
        Exit code: 2 for bad input, 3 for the engine.
    """
    err.print(Text.assemble(("error:", "bold red"), " ", str(message)), highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def os_error(exc: OSError) -> str:
    """An OSError as one line: the file and the system's reason (PermissionError, ENOSPC, EFBIG...)."""
    if exc.strerror and exc.filename:
        other = f" -> {exc.filename2}" if getattr(exc, "filename2", None) else ""
        return f"{exc.filename}{other}: {exc.strerror}"
    return str(exc) or type(exc).__name__


def guarded(command: Callable[..., Any]) -> Callable[..., Any]:
    """``command`` with crushgen's one error path (see the module docstring)."""

    @functools.wraps(command)
    def run(*args, **kwargs):
        try:
            return command(*args, **kwargs)
        except CrushgenError as exc:
            fail(str(exc), exc.exit_code)
        except OSError as exc:  # a missing, unreadable or unwritable file or folder; a full disk
            fail(os_error(exc))
        except (ValueError, IndexError, KeyError) as exc:  # a reader's refusal of a damaged file
            fail(f"{type(exc).__name__}: {exc}" if isinstance(exc, KeyError) else str(exc))

    return run


class Typer(typer.Typer):
    """A typer app whose every command runs through :func:`guarded`."""

    def command(self, *args, **kwargs):
        register = super().command(*args, **kwargs)
        return lambda fn: register(guarded(fn))


#: units of the columns the commands print (JSON output keeps the bare names, in SI)
COLUMN_UNITS = {
    "time": "s", "travel": "m", "gap": "m", "F_top": "N", "F_bottom": "N", "largest": "mass share",
    "second": "mass share", "mass_fraction": "mass share", "z_bottom": "dump length unit",
    "z_top": "dump length unit", "height": "dump length unit", "speed_max": "dump speed unit",
}


def echo_table(table, title: str) -> None:
    """Print a table whole, with the unit of each column in its header.

    It is never wrapped at the terminal's width, so a redirected output stays one row per line.

    Parameters
    ----------
    table : pandas.DataFrame
        The rows to print.
    title : str
        Printed above the table, after ``# ``.
    """
    typer.echo(f"# {title}")
    named = table.rename(columns={c: f"{c} [{COLUMN_UNITS[c]}]" for c in table.columns if c in COLUMN_UNITS})
    typer.echo(named.to_string(index=False))


SIZE_HELP = f"sieve class in mm, one of {', '.join(SIZE_CLASSES)}"
SET_HELP = "override a configuration value, e.g. --set packing.spheres=500 --set loading.platen_speed='0.02 m/s'"
PROFILE_HELP = (f"calibrated parameter profile: a shipped name ({', '.join(shipped_profiles()) or 'none shipped'}) "
                f"or a TOML path; default {DEFAULT_PROFILE} (the study's basalt calibrated at the default "
                "resolution); 'none' for Table 2 as published (uncalibrated); --config and --set apply on top")
LMP_HELP = "LAMMPS binary to use (default: $CRUSHGEN_LMP, else the PyPI wheel's, else lmp on PATH)"
PACKER_HELP = "sphere packing engine: crushgen (default) or liggghts (LIGGGHTS DEM, apt-get install liggghts); same as --set packing.packer=NAME"

# what one grain is made of: shared by the commands that render grains
SIZE_OPTION = typer.Option(None, help=SIZE_HELP)
GRAIN_SEED_OPTION = typer.Option(None, help="seed of geometry, packing and bond strengths")
SET_OPTION = typer.Option([], "--set", help=SET_HELP)
PROFILE_OPTION = typer.Option(None, help=PROFILE_HELP)
PACKER_OPTION = typer.Option(None, help=PACKER_HELP)
LMP_OPTION = typer.Option(None, help=LMP_HELP)
# where crushes run: shared by every command that runs campaigns
SCHEDULER_OPTION = typer.Option(None, help="address of an existing Dask scheduler, e.g. tcp://10.0.0.1:8786")
SLURM_OPTION = typer.Option(False, help="run on a SLURM cluster through dask-jobqueue")
QUEUE_OPTION = typer.Option(None, help="SLURM partition (with --slurm)")
ACCOUNT_OPTION = typer.Option(None, help="SLURM account (with --slurm)")
WALLTIME_OPTION = typer.Option("04:00:00", help="SLURM job wall time (with --slurm)")
JOBS_OPTION = typer.Option(4, min=1, help="SLURM jobs to start (with --slurm)")
CORES_OPTION = typer.Option(1, min=1, help="cores per SLURM job (with --slurm)")
MEMORY_OPTION = typer.Option("2GB", help="memory per SLURM job (with --slurm)")


def config_option(note: str = "") -> Any:
    """The ``--config`` option: a TOML configuration file.

    Parameters
    ----------
    note : str
        What the file is to this command, printed in brackets after the help text (none if empty).
    """
    return typer.Option(None, help="TOML configuration file" + (f" ({note})" if note else ""))


def json_option(what: str = "result") -> Any:
    """The ``--json`` flag: print ``what`` the command prints as JSON instead of a table."""
    return typer.Option(False, "--json", help=f"print the {what} as JSON")


def workers_option(text: str = "concurrent crushes on the local Dask cluster", most: int | None = None) -> Any:
    """The ``--workers`` option: how many crushes run at once (one serial LAMMPS per Dask worker).

    Parameters
    ----------
    text : str
        The option's help text.
    most : int or None
        The largest count accepted (None: no limit).
    """
    return typer.Option(2, min=1, max=most, help=text)


def slurm_options(slurm: bool, queue: str | None, account: str | None, walltime: str, jobs: int, cores: int,
                  memory: str) -> dict | None:
    """dask-jobqueue's SLURMCluster arguments from the SLURM options, one serial crush per job process.

    Returns
    -------
    dict or None
        The arguments; None without ``--slurm``.
    """
    if not slurm:
        return None
    return {"queue": queue, "account": account, "walltime": walltime, "cores": cores, "memory": memory,
            "processes": 1, "jobs": jobs}


def find_engine(lmp: Optional[str]):
    """The LAMMPS a command runs (see :func:`crushgen.runs.engine.find_engine`).

    Imported only when a command needs it, so that ``crushgen --help`` and the commands that run no
    LAMMPS start without loading the run machinery.
    """
    from ..runs.engine import find_engine as find

    return find(lmp)


def warn_resolution(cfg: CrushConfig, profile: Optional[str]) -> None:
    """Warn on stderr when ``cfg``'s sphere resolution is not the one ``profile`` was calibrated at."""
    warning = profile_resolution_warning(cfg, profile)
    if warning:
        err.print(f"warning: {warning}", highlight=False, soft_wrap=True)


def with_packer(overrides: list[str], packer: Optional[str]) -> list[str]:
    """``overrides`` with ``--packer NAME`` added as the override ``packing.packer=NAME``.

    LIGGGHTS must be installed to be chosen: a missing one is reported here, before anything runs.
    """
    if packer is None:
        return list(overrides)
    if packer not in ("crushgen", "liggghts"):
        fail(f"--packer {packer!r}: unknown packing engine; valid: crushgen, liggghts")
    if packer == "liggghts":
        from ..generator.liggghts_packer import find_liggghts

        find_liggghts()
    return [*overrides, f"packing.packer={packer}"]


def grain_config(size: Optional[str], seed: Optional[int], config: Optional[Path], overrides: list[str],
                 profile: Optional[str] = None) -> CrushConfig:
    """The validated configuration of one grain from a command's options.

    Parameters
    ----------
    size : str or None
        ``--size``: the sieve class (None: the configuration's).
    seed : int or None
        ``--seed`` (None: the configuration's).
    config : Path or None
        ``--config``: a TOML configuration file.
    overrides : list of str
        ``--set`` values, applied after ``size`` and ``seed``.
    profile : str or None
        ``--profile`` (None: the default profile; ``"none"``: no profile).
    """
    extra = list(overrides or [])
    if size is not None:
        if size not in SIZE_CLASSES:
            fail(f"--size {size!r}: unknown sieve class; valid: {', '.join(SIZE_CLASSES)}")
        extra.insert(0, f'grain.size_class="{size}"')
    if seed is not None:
        extra.insert(0, f"seed={seed}")
    profile = command_profile(profile)
    cfg = load_config(config, extra, profile=profile)
    warn_resolution(cfg, profile)
    return cfg
