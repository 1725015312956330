"""What every crushgen command shares: the consoles, the one error path and the exit codes.

Every command runs inside :func:`guarded`: a :class:`crushgen.errors.CrushgenError`, a
file-system error or a bad value becomes one ``error:`` line naming the path or field, with exit
code 2 (3 for engine problems: LAMMPS, MPI, the Dask scheduler), never a traceback.  User text
(paths, values, LAMMPS output) is printed as it is: rich markup is off on both consoles.
"""

from __future__ import annotations

import functools
from typing import Any, Callable

import typer
from rich.console import Console
from rich.text import Text

from .errors import CrushgenError

console = Console(markup=False)
err = Console(stderr=True, markup=False)


def fail(message: str, code: int = 2) -> None:
    """Print ``error: message`` on one line (not wrapped, no markup read in it) and exit with ``code``."""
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
    """A table printed whole, never wrapped at the terminal's width (a redirected output stays one row
    per line), with the unit of each column in its header."""
    typer.echo(f"# {title}")
    named = table.rename(columns={c: f"{c} [{COLUMN_UNITS[c]}]" for c in table.columns if c in COLUMN_UNITS})
    typer.echo(named.to_string(index=False))
