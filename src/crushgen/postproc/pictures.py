"""PNG pictures of one crush: the grain before and after the peak, and the force-displacement curve.

Drawn on a bare matplotlib Agg canvas (no pyplot, no display, the global
backend untouched). Lengths are shown in mm, forces in N.

* :func:`grain_picture`: the spheres projected on the x-z and y-z planes at
  their true radii (far spheres drawn first), coloured by fragment: each
  counted fragment (see :func:`~crushgen.postproc.fragments.fragment_summary`)
  its own colour by mass rank, debris grey; bonds broken so far as segments
  between sphere centres, red for weak bonds (strength below the manifest's
  ``weak_strong_threshold`` Φ), black for strong; the platens as grey lines.
* :func:`curve_picture`: support (and moving-platen) force against platen travel, the peak,
  the cumulative broken weak and strong bonds on a twin axis, one tick per
  break along the bottom and the dump frames along the top.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..store import ATOM_DUMP, BOND_TABLE, LOAD_CELL, SPHERES, PARSE_KEYS, read_manifest
from ..canvas import save_png
from .crush import bond_breaks, force_displacement, weak_bonds
from .fragments import MIN_MASS, MIN_SPHERES, fragment_labels, fragment_table
from .dumps import check_frame, read_frame, scan_dump

WEAK, STRONG = "#d62728", "#111111"
#: Light, mutually distinct fragment colours (the weak/strong segments stay readable on top); the
#: fragments beyond them by mass rank share one colour, OTHERS, and one legend line
PALETTE = ["#9ecae1", "#a1d99b", "#fdd0a2", "#bcbddc", "#fdae6b", "#c7e9c0", "#6baed6", "#fcbba1",
           "#74c476", "#dadaeb", "#fee391", "#c994c7"]
OTHERS = "#8c6d31"
DEBRIS = "#bdbdbd"
MM = 1e3
#: the view holds the initial grain's footprint this many times over (horizontally) and the
#: platen gap (vertically); spheres thrown further are counted, not drawn at the panel's cost
VIEW_SPREAD = 1.6


def _save(fig: Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    save_png(fig, path, dpi=110)
    return path


class _Run:
    """The tables of a run directory the pictures need, read once."""

    def __init__(self, run_dir: str | Path):
        self.dir = Path(run_dir)
        self.manifest = read_manifest(self.dir, *PARSE_KEYS)
        self.spheres = pd.read_csv(self.dir / SPHERES).sort_values("id").reset_index(drop=True)
        self.bonds = pd.read_csv(self.dir / BOND_TABLE)
        self.breaks = bond_breaks(self.dir, self.manifest)
        self.platen = force_displacement(self.dir)
        self.weak = weak_bonds(self.bonds, self.manifest)
        dump = self.dir / ATOM_DUMP
        self.dump = dump if dump.exists() else None
        self.frames = scan_dump(dump) if self.dump else []

    @property
    def peak_step(self) -> int:
        return int(self.platen["step"].iloc[int(self.platen[LOAD_CELL].to_numpy().argmax())])

    def broken(self, step: int) -> np.ndarray:
        return self.bonds["bond"].isin(self.breaks.loc[self.breaks["step"] <= step, "bond"]).to_numpy()

    def positions(self, step: int) -> tuple[np.ndarray, int | None]:
        """Sphere centres and radii (n, 4) at the dump frame nearest ``step``, NaN for lost spheres."""
        if step == 0 or not self.frames:
            return self.spheres[["x", "y", "z", "radius"]].to_numpy(), None
        i = int(np.argmin([abs(f.step - step) for f in self.frames]))
        atoms = read_frame(self.dump, self.frames[i])
        out = np.full((len(self.spheres), 4), np.nan)
        out[atoms["id"].to_numpy() - 1] = atoms[["x", "y", "z", "radius"]].to_numpy()
        return out, i

    def gap(self, step: int) -> float:
        return float(np.interp(step, self.platen["step"], self.platen["gap"]))


def _colours(run: _Run, broken: np.ndarray) -> tuple[list[str], list[tuple[str, str]]]:
    """A colour per sphere by fragment mass rank, and the legend entries (colour, label): one per
    fragment up to the palette's length, then one line for all the others."""
    labels = fragment_labels(len(run.spheres), run.bonds["id1"], run.bonds["id2"], ~broken)
    table = fragment_table(run.spheres["radius"].to_numpy(), labels)
    counted = table[(table["spheres"] >= MIN_SPHERES) & (table["mass_fraction"] >= MIN_MASS)]
    named, rest = counted.iloc[:len(PALETTE)], counted.iloc[len(PALETTE):]
    by_label = {lab: PALETTE[k] for k, lab in enumerate(named["fragment"])}
    by_label.update({lab: OTHERS for lab in rest["fragment"]})
    legend = [(PALETTE[k], f"fragment {k + 1}: {m:.1%}") for k, m in enumerate(named["mass_fraction"])]
    if len(rest):
        legend.append((OTHERS, f"{len(rest)} other fragments: {rest['mass_fraction'].sum():.1%}"))
    return [by_label.get(lab, DEBRIS) for lab in labels], legend


def _view_limits(run: _Run, view: tuple[int, int, int, float]) -> tuple[tuple[float, float], tuple[float, float]]:
    """Panel limits (m): the initial grain's footprint spread VIEW_SPREAD times, and the platens."""
    h = view[0]
    x0 = run.spheres[["x", "y", "z"]].to_numpy()[:, h]
    r = run.spheres["radius"].to_numpy()
    centre, half = 0.5 * ((x0 - r).min() + (x0 + r).max()), 0.5 * ((x0 + r).max() - (x0 - r).min())
    gap = run.gap(0)
    pad = 0.05 * gap
    return (centre - VIEW_SPREAD * half, centre + VIEW_SPREAD * half), (-pad, gap + pad)


#: Views as (horizontal axis, vertical axis, depth axis, sign of depth away from the viewer):
#: x-z seen from -y, y-z seen from +x, both right-handed.
VIEWS = ((0, 2, 1, 1.0), (1, 2, 0, -1.0))


def _draw_view(ax, xyzr, colours, segments, weak, gap, view: tuple[int, int, int, float], limits) -> int:
    """One projection; returns how many spheres lie outside its limits (thrown off the grain)."""
    h, v, depth, away = view
    (x_lo, x_hi), (z_lo, z_hi) = limits
    ok = ~np.isnan(xyzr[:, 0])
    inside = ok & (xyzr[:, h] >= x_lo) & (xyzr[:, h] <= x_hi) & (xyzr[:, v] >= z_lo) & (xyzr[:, v] <= z_hi)
    order = np.argsort(-away * xyzr[ok, depth])  # far spheres first, near ones drawn over them
    pts = xyzr[ok][order] * MM
    cols = np.asarray(colours, dtype=object)[ok][order]
    ax.add_collection(
        EllipseCollection(
            2 * pts[:, 3], 2 * pts[:, 3], np.zeros(len(pts)), units="xy", offsets=pts[:, [h, v]],
            offset_transform=ax.transData, facecolors=list(cols), edgecolors="#555555", linewidths=0.3,
        )
    )
    if len(segments):
        seg = segments[:, :, [h, v]] * MM
        # a broken bond to a sphere thrown far away is drawn up to the panel's edge, not beyond
        ax.add_collection(LineCollection(seg, colors=np.where(weak, WEAK, STRONG), linewidths=0.9, zorder=3,
                                         clip_on=True))
    ax.set_xlim(x_lo * MM, x_hi * MM)
    ax.set_ylim(z_lo * MM, z_hi * MM)
    for z in (0.0, gap * MM):
        ax.axhline(z, color="#888888", linewidth=2.0, zorder=0)
    ax.set_aspect("equal")
    ax.set_xlabel(f"{'xyz'[h]} (mm)")
    ax.set_ylabel("z (mm)")
    return int((ok & ~inside).sum())


def grain_picture(run_dir: str | Path, path: str | Path, step: int | None = None) -> Path:
    """Picture of the grain, coloured by fragment, broken bonds drawn; returns the PNG path.

    Parameters
    ----------
    run_dir : str or Path
        A crushgen run directory.
    path : str or Path
        PNG file to write.
    step : int, optional
        None: two rows, the grain before loading (initial positions from
        ``spheres.csv``) and at the first dump frame at or after the peak
        force (the last frame if the peak came later), both coloured by the
        fragments of the later state, so one sees where the pieces come from.
        Without a dump, one row: the initial positions coloured by the
        fragments at the peak, and the title says so. An int: one row at the
        dump frame nearest that step (0: initial positions), coloured by the
        fragments then.
    """
    run = _Run(run_dir)
    if step is None and not run.frames:
        states = [(run.peak_step, run.peak_step)]  # a second row would repeat the initial positions
    elif step is None:
        later = next((f.step for f in run.frames if f.step >= run.peak_step), run.frames[-1].step)
        states = [(0, later), (later, later)]
    else:
        states = [(step, step)]
    fig = Figure(figsize=(11, 3.7 * len(states) + 0.5), layout="constrained")
    rows = fig.subfigures(len(states), 1, squeeze=False)[:, 0]
    for sub, (at, colour_step) in zip(rows, states):
        xyzr, frame = run.positions(at)
        broken = run.broken(colour_step)
        colours, legend = _colours(run, broken)
        ends = np.stack([run.bonds["id1"].to_numpy() - 1, run.bonds["id2"].to_numpy() - 1], axis=1)[broken]
        segments = xyzr[ends][:, :, :3]
        keep = ~np.isnan(segments).any(axis=(1, 2))
        shown = run.frames[frame].step if frame is not None else 0
        if at == 0:
            what = "before loading: initial positions (spheres.csv)"
        elif frame is None:
            what = "no atom dump: initial positions, not the deformed grain"
        else:
            what = f"dump frame {frame}, step {shown}, travel {(run.gap(0) - run.gap(shown)) * MM:.2f} mm"
        sub.suptitle(
            f"{what}\ncolours: fragments at step {colour_step}{' (peak force)' if colour_step == run.peak_step else ''}; "
            f"segments: the {int(broken.sum())} bonds broken by then",
            fontsize=9,
        )
        axes = sub.subplots(1, 2)
        outside = max(_draw_view(ax, xyzr, colours, segments[keep], run.weak[broken][keep], run.gap(shown), view,
                                 _view_limits(run, view)) for ax, view in zip(axes, VIEWS))
        if outside:
            axes[0].set_title(f"{outside} sphere(s) thrown outside the view", fontsize=8)
        handles = [Patch(color=c, label=text) for c, text in legend]
        handles += [Patch(color=DEBRIS, label="debris")]
        handles += [Line2D([], [], color=c, label=f"broken {k} bond") for c, k in ((WEAK, "weak"), (STRONG, "strong"))]
        axes[1].legend(handles=handles, loc="center left", bbox_to_anchor=(1.02, 0.5), fontsize=8, frameon=False)
    m = run.manifest
    n = len(run.spheres)
    fig.suptitle(f"{run.dir.name}: {m['size_class']} mm, seed {m['seed']}, {n} spheres, x-z and y-z views")
    return _save(fig, path)


def curve_picture(run_dir: str | Path, path: str | Path) -> Path:
    """Force-displacement curve with the bond breaks marked; returns the PNG path."""
    run = _Run(run_dir)
    t = run.platen
    fig = Figure(figsize=(9, 5.2), layout="constrained")
    ax = fig.subplots()
    ax.plot(t["travel"] * MM, t["F_top"], color="#9db4c9", linewidth=0.8, label="moving (top) platen force")
    ax.plot(t["travel"] * MM, t[LOAD_CELL], color="#1f4e79", linewidth=1.2, label="support (bottom) force")
    i = int(t[LOAD_CELL].to_numpy().argmax())
    ax.plot(t["travel"].iloc[i] * MM, t[LOAD_CELL].iloc[i], "*", color="#1f4e79", markersize=12)
    ax.annotate(
        f"peak {t[LOAD_CELL].iloc[i]:.0f} N", (t["travel"].iloc[i] * MM, t[LOAD_CELL].iloc[i]),
        xytext=(8, -4), textcoords="offset points", fontsize=9, va="top",
    )
    ax.set_xlabel("platen travel (mm)")
    ax.set_ylabel("force F (N)")
    ax.set_ylim(bottom=-0.08 * float(t["F_top"].max()))
    b = run.breaks.sort_values("step")
    weak = b["weak"].to_numpy(dtype=bool)
    travel = b["travel"].to_numpy() * MM
    rug = ax.get_xaxis_transform()
    ax.plot(travel[weak], np.full(weak.sum(), 0.025), "|", color=WEAK, transform=rug, markersize=7, alpha=0.6)
    ax.plot(travel[~weak], np.full((~weak).sum(), 0.055), "|", color=STRONG, transform=rug, markersize=7, alpha=0.6)
    if run.frames:
        steps = np.array([f.step for f in run.frames])
        ax.plot(np.interp(steps, t["step"], t["travel"]) * MM, np.full(len(steps), 0.985), "v",
                color="#777777", transform=rug, markersize=5, label="dump frames")
    twin = ax.twinx()
    for mask, colour, name in ((weak, WEAK, "weak"), (~weak, STRONG, "strong")):
        x = np.concatenate([[0.0], travel[mask], [t["travel"].iloc[-1] * MM]])
        n = np.concatenate([[0], np.arange(1, mask.sum() + 1), [mask.sum()]])
        twin.step(x, n, where="post", color=colour, linewidth=1.0, linestyle="--", label=f"broken {name} bonds")
    twin.set_ylabel("broken bonds (cumulative)")
    twin.set_ylim(bottom=0)
    lines = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], loc="upper left", fontsize=8, frameon=False)
    m = run.manifest
    ax.set_title(
        f"{run.dir.name}: {m['size_class']} mm, seed {m['seed']}; ticks: bond breaks (red weak, black strong, "
        f"Φ = {m['weak_strong_threshold'] / 1e6:.3g} MPa)",
        fontsize=9,
    )
    return _save(fig, path)


def frame_step(run_dir: str | Path, frame: int) -> int:
    """The step of dump frame ``frame`` (negative counts from the end) of a run, refused naming the valid range."""
    run = _Run(run_dir)
    if not run.frames:
        raise FileNotFoundError(f"{run.dir / ATOM_DUMP}: no atom dump, so no frame {frame} (loading.dump_interval = 0)")
    return run.frames[check_frame(frame, len(run.frames), run.dump)].step


def run_pictures(run_dir: str | Path, out_dir: str | Path, frame: int | None = None) -> list[Path]:
    """Both pictures of a run into ``out_dir`` (``grain.png``, ``curve.png``): the grain before loading
    and after the peak, or at dump frame ``frame`` alone (``-1``: the end state)."""
    out_dir = Path(out_dir)
    step = None if frame is None else frame_step(run_dir, frame)
    return [grain_picture(run_dir, out_dir / "grain.png", step), curve_picture(run_dir, out_dir / "curve.png")]
