"""Figures of the diagnosis: the gap map and the effects' signatures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..canvas import new_figure, save_png


def _heatmap(ax, values: np.ndarray, rows: list[str], cols: list[str], label: str, marks=None, limit: float = 4.0):
    image = ax.imshow(np.clip(values, -limit, limit), cmap="RdBu_r", vmin=-limit, vmax=limit, aspect="auto")
    ax.set_xticks(range(len(cols)), cols, rotation=45, ha="right")
    ax.set_yticks(range(len(rows)), rows)
    for (i, j), v in np.ndenumerate(values):
        if np.isfinite(v):
            star = "*" if marks is not None and marks[i, j] else ""
            ax.text(j, i, f"{v:.1f}{star}", ha="center", va="center", fontsize=7,
                    color="white" if abs(v) > 0.6 * limit else "black")
    ax.figure.colorbar(image, ax=ax, label=label, shrink=0.8)


def gap_figure(table: pd.DataFrame, path: Path, title: str) -> Path:
    """Standardised gap z (sim − real) per statistic and class; * marks Holm-significant cells."""
    per_class = table[table["size_class"] != "all"]
    z = per_class.pivot(index="statistic", columns="size_class", values="z")
    sig = per_class.pivot(index="statistic", columns="size_class", values="significant")
    z = z.loc[[s for s in dict.fromkeys(per_class["statistic"]) if s in z.index]]
    z = z[[c for c in dict.fromkeys(per_class["size_class"])]]
    sig = sig.loc[z.index, z.columns].fillna(False).to_numpy(bool)
    fig, (ax,) = new_figure(6.4, 0.5 * len(z) + 2.0)
    _heatmap(ax, z.to_numpy(float), list(z.index), list(z.columns), "z = gap / se", sig)
    alpha = table[table["statistic"] == "alpha"]
    if len(alpha):
        a = alpha.iloc[0]
        title += f"\nsize exponent α: sim {a.sim:.2f}, real {a.real:.2f} (z = {a.z:.1f}{'*' if a.significant else ''})"
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("size class (mm)")
    save_png(fig, path)
    return path


def signature_figure(signatures: pd.DataFrame, path: Path) -> Path:
    """Each effect's shift of every fit statistic at its largest probe, in units of its own se."""
    rows, cols, values = [], None, []
    for (effect, theta), sub in signatures.groupby(["effect", "theta"], sort=False):
        sub = sub.assign(cell=sub["statistic"] + " " + sub["size_class"])
        rows.append(f"{effect} θ={theta:g}")
        cols = list(sub["cell"])
        values.append((sub["delta"] / sub["se"].where(sub["se"] > 0)).to_numpy(float))
    fig, (ax,) = new_figure(max(6.4, 0.55 * len(cols) + 2), 0.4 * len(rows) + 2.2)
    _heatmap(ax, np.array(values), rows, cols, "Δ / se (paired, common random numbers)", limit=6.0)
    ax.set_title("effect signatures: shift of each statistic when the effect is switched on", fontsize=9)
    save_png(fig, path)
    return path
