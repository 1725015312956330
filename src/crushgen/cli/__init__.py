"""crushgen command line: the ``crushgen`` app, which puts the commands together in the order it lists them.

Each command is one function calling one library function, in the module of its concern: one grain
(:mod:`.crush`), campaigns (:mod:`.campaign`), a run's outputs (:mod:`.inspect`), setting up
(:mod:`.setup`) and the ``diagnose`` sub-app (:mod:`.diagnose`); :mod:`.common` holds what they share.
"""

from __future__ import annotations

from . import campaign, crush, inspect, setup
from .common import Typer
from .diagnose import app as diagnose_app

__all__ = ["app", "main"]

app = Typer(
    add_completion=False,
    no_args_is_help=True,
    help="DEM crushing of single rock grains (LAMMPS BPM) with Weibull bond strength. All quantities in SI units "
    "unless a unit is written (e.g. --set bonds.weibull_scale='8.1 MPa').",
)

# typer names each command after its function (show_config: show-config) and lists them in this order
for _command in (crush.render, crush.run, crush.crush,
                 campaign.sweep, campaign.upgrade, campaign.archive, campaign.report,
                 inspect.inspect, inspect.export,
                 setup.calibrate, setup.doctor, setup.show_config):
    app.command()(_command)
del _command
app.add_typer(diagnose_app, name="diagnose")


def main() -> None:  # pragma: no cover
    """Run the command line (what the ``crushgen`` script does)."""
    app()
