"""Figures without a display: an Agg canvas per figure and atomic PNG writes."""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .store import write_png


def new_figure(width: float = 6.4, height: float = 4.6, ncols: int = 1):
    """A figure and its row of ``ncols`` axes (no pyplot state)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, ncols, squeeze=False)[0]
    return fig, axes


def save_png(fig: Figure, path: Path, dpi: int = 120) -> None:
    """Write ``fig`` to ``path`` atomically, so a reader never sees half a PNG."""
    write_png(path, fig, dpi)
