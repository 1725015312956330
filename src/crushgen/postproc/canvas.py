"""Figures without a display: an Agg canvas per figure and atomic PNG writes."""

from __future__ import annotations

import os
from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def new_figure(width: float = 6.4, height: float = 4.6, ncols: int = 1):
    """A figure and its row of ``ncols`` axes (no pyplot state)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, ncols, squeeze=False)[0]
    return fig, axes


def save_png(fig: Figure, path: Path) -> None:
    """Write ``fig`` to ``path`` through a temporary file, so a reader never sees half a PNG."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    fig.savefig(tmp, format="png", dpi=120)
    os.replace(tmp, path)
