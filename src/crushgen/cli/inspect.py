"""The commands that read a run's outputs: ``inspect`` its frames and fragments, ``export`` it for ParaView."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from .common import console, echo_table, fail, json_option


def inspect(
    target: Path = typer.Argument(..., help="a run directory, or any LAMMPS atom dump (id, x y z, radius)"),
    frame: Optional[int] = typer.Option(None, help="one dump frame (negative counts from the end)"),
    json_out: bool = json_option("summary"),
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

    from ..postproc.inspect import fragments_of_frame, frame_table, inspect_summary, is_run_dir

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
        from ..postproc.pictures import run_pictures

        for path in run_pictures(target, pictures, frame):
            console.print(f"picture: {path}")


def export(
    run_dir: Path = typer.Argument(..., help="a run directory"),
    vtk: bool = typer.Option(True, "--vtk", help="VTK PolyData per frame + a .pvd series for ParaView"),
    out: Optional[Path] = typer.Option(None, help="output folder (default RUN_DIR/vtk)"),
    ascii_: bool = typer.Option(False, "--ascii", help="human-readable VTK instead of binary"),
) -> None:
    """Export spheres (radius, fragment) and bonds (state, strength) for ParaView; OVITO opens dump.atoms directly."""
    from ..postproc.export import export_vtk

    files = export_vtk(run_dir, out_dir=out, binary=not ascii_)
    console.print(f"{files[-1]}  ({len(files) - 1} frame(s))")
