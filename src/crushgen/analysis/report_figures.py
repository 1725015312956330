"""The figures of a sweep report (matplotlib, Agg canvas, no display), one function per figure."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib import ticker

from ..config import SIZE_CLASSES
from ..store import LOAD_CELL
from ..canvas import new_figure, save_png
from ..postproc.crush import force_displacement
from .modes import MODES
from .sweep_stats import (Eq23Summary, SizeEffectSummary, SweepData, fittable, fmt, fmt_ci, mid_size, strong_shares,
                          order_classes, study_size_effect)
from .weibull import MIN_STRENGTHS, MPA, survival_probability

#: file name of each figure in the report directory
FIGURES = {
    "weibull": "fig_weibull.png",
    "survival": "fig_survival.png",
    "sigma0_d": "fig_sigma0_vs_d.png",
    "modes": "fig_modes.png",
    "psi_d": "fig_psi_vs_d.png",
    "eq23": "fig_eq23.png",
    "force": "fig_force_displacement.png",
}
MODE_COLOURS = {"I": "tab:blue", "II": "tab:orange", "III": "tab:red", "unclassified": "0.7"}


#: Legend to the right of the axes: with five classes it would hide the points.
_OUTSIDE = {"loc": "upper left", "bbox_to_anchor": (1.01, 1.0)}


def _colour(label: str) -> str:
    order = order_classes(SIZE_CLASSES, [label])
    return f"C{order.index(label) % 10}"


def _empty_note(ax, text: str) -> None:
    # wrapped by hand: matplotlib's wrap=True ignores the axes' width
    ax.text(0.5, 0.5, textwrap.fill(text, 45), transform=ax.transAxes, ha="center", va="center", color="0.4")


def _by_class(frame: pd.DataFrame, classes: list[str]):
    """(label, rows) in the sweep's class order (groupby would sort the labels as text: 12-15 before 6-9)."""
    for label in classes:
        rows = frame[frame["size_class"] == label]
        if len(rows):
            yield label, rows


def _strengths(data: SweepData, label: str) -> np.ndarray:
    x = data.results.loc[data.results["size_class"] == label, "sigma"].to_numpy(float) / MPA
    return x[np.isfinite(x) & (x > 0)]


def plot_weibull(data: SweepData, stats: pd.DataFrame, path: Path) -> None:
    fig, (ax,) = new_figure(width=9.0)
    drawn = 0
    for label, r in stats.iterrows():
        x = _strengths(data, label)
        if x.size < MIN_STRENGTHS or not np.isfinite(r["m_lin"]):
            continue
        sigma, ps = survival_probability(x)
        keep = ps < 1  # the weakest grain's Ps = 1 has ln ln(1/Ps) = -inf
        lx, ly = np.log(sigma[keep]), np.log(np.log(1 / ps[keep]))
        ax.plot(lx, ly, "o", color=_colour(label), label=f"{label} mm (n = {x.size})")
        line = np.linspace(lx.min() - 0.1, lx.max() + 0.1, 50)  # over the plotted points only
        ax.plot(line, r["m_lin"] * (line - np.log(r["sigma0_lin_mpa"])), "-", color=_colour(label),
                label=f"LSQ: m = {r['m_lin']:.2f}, σ0 = {r['sigma0_lin_mpa']:.2f} MPa,\nR² = {r['r2_lin']:.3f}")
        drawn += 1
    if not drawn:
        _empty_note(ax, f"no class has {MIN_STRENGTHS} or more grains with a fit")
    ax.set_xlabel("ln σ  (σ in MPa)")
    ax.set_ylabel("ln ln(1/Ps)  (–)")
    ax.set_title("Weibull plot (Eq. 17)")
    if drawn:
        ax.legend(fontsize="small", title="weakest grain of each class\n(Ps = 1) not shown", title_fontsize="x-small",
                  **_OUTSIDE)
    ax.grid(alpha=0.3)
    save_png(fig, path)


def plot_survival(data: SweepData, stats: pd.DataFrame, path: Path) -> None:
    fig, (ax,) = new_figure(width=9.0)
    drawn = 0
    for label, r in stats.iterrows():
        x = _strengths(data, label)
        if x.size < MIN_STRENGTHS:
            continue
        sigma, ps = survival_probability(x)
        ax.plot(sigma, ps, "o", color=_colour(label), label=f"{label} mm, Ps = i/N (n = {x.size})")
        if np.isfinite(r["m_mle"]):
            grid = np.linspace(0, 1.3 * sigma.max(), 200)
            ax.plot(grid, np.exp(-(grid / r["sigma0_mle_mpa"]) ** r["m_mle"]), "--", color=_colour(label),
                    label=f"MLE Weibull: m = {r['m_mle']:.2f},\nσ0 = {r['sigma0_mle_mpa']:.2f} MPa")
        drawn += 1
    if drawn:
        ax.axhline(math.exp(-1), color="0.5", lw=0.8, ls=":", label="Ps = 1/e (σ = σ0)")
        ax.legend(fontsize="small", **_OUTSIDE)
    else:
        _empty_note(ax, f"no class has {MIN_STRENGTHS} or more grains")
    ax.set_xlabel("crushing strength σ (MPa)")
    ax.set_ylabel("survival probability Ps (–)")
    ax.set_ylim(0, 1.05)
    ax.set_title("Survival probability (Eq. 16)")
    ax.grid(alpha=0.3)
    save_png(fig, path)


def _plot_study_points(ax, ref: pd.DataFrame, study: str) -> None:
    d = [mid_size(c) for c in ref.index]
    ax.plot(d, ref["sigma0_exp"], "s", mfc="none", color="k", label=f"{study} experiment")
    ax.plot(d, ref["sigma0_sim"], "^", mfc="none", color="0.45", label=f"{study} simulation")
    exp = study_size_effect(ref, "exp")
    grid = np.linspace(6, 21, 50)
    ax.plot(grid, exp.A * grid ** (-exp.alpha), "--", color="k", lw=0.8,
            label=f"{study} experiment fit: α = {exp.alpha:.2f}")


def plot_sigma0_d(stats: pd.DataFrame, summary: SizeEffectSummary, ref: pd.DataFrame, study: str, path: Path) -> None:
    fig, (ax,) = new_figure()
    _plot_study_points(ax, ref, study)
    ok = fittable(stats)
    if len(ok):
        s0 = ok["sigma0_mle_mpa"].to_numpy(float)
        err = [s0 - ok["sigma0_mle_lo_mpa"].to_numpy(float), ok["sigma0_mle_hi_mpa"].to_numpy(float) - s0]
        ax.errorbar(ok["d_mid_mm"], s0, yerr=err, fmt="o", color="C3", capsize=4, label="this sweep, MLE σ0 (95 % CI)")
    if summary.ours is not None:
        se, ci = summary.ours, summary.alpha_interval()
        d = np.linspace(6, 21, 50)
        ax.plot(d, se.A * d ** (-se.alpha), "-", color="C3",
                label=rf"this sweep fit $\sigma_0 \propto d^{{-\alpha}}$: α = {se.alpha:.2f} {fmt_ci(*ci)}, "
                      rf"3/$\bar{{m}}$ = {fmt(se.alpha_weibull)}")
    else:
        _empty_note(ax, f"no power-law fit: {summary.note}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks([6, 9, 12, 15, 18, 21], labels=["6", "9", "12", "15", "18", "21"])
    ax.minorticks_off()
    # σ0 spans less than a decade: label 1-1.5-2-3-4-5-7 steps, not only powers of ten
    ax.yaxis.set_major_locator(ticker.LogLocator(base=10, subs=(1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 7.0)))
    ax.yaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_xlabel("class mid-size d (mm)")
    ax.set_ylabel("characteristic strength σ0 (MPa)")
    ax.set_title("Size effect of σ0")
    ax.legend(fontsize="small")
    ax.grid(alpha=0.3, which="both")
    save_png(fig, path)


def plot_modes(data: SweepData, modes: pd.DataFrame, path: Path) -> None:
    fig, (ax,) = new_figure()
    res = data.results.assign(mode=modes["mode"].fillna("unclassified"))
    counts = res.groupby(["size_class", "mode"]).size().unstack(fill_value=0)
    counts = counts.reindex(index=data.classes, columns=[*MODES, "unclassified"], fill_value=0)
    totals = counts.sum(axis=1)
    share = counts.div(totals.where(totals > 0), axis=0).fillna(0)
    bottom = np.zeros(len(share))
    for mode in share.columns:
        if mode == "unclassified" and not counts[mode].any():
            continue
        ax.bar(share.index, share[mode], bottom=bottom, color=MODE_COLOURS[mode],
               label=f"Mode {mode}" if mode in MODES else mode)
        bottom += share[mode].to_numpy()
    for i, n in enumerate(totals):
        ax.text(i, 1.02, f"n = {n}", ha="center", fontsize="small")
    ax.set_ylim(0, 1.12)
    ax.set_xlabel("size class (mm)")
    ax.set_ylabel("share of crushes (–)")
    ax.set_title("Failure modes per class")
    ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    save_png(fig, path)


def plot_psi_d(data: SweepData, damage: pd.DataFrame, path: Path) -> None:
    fig, (ax,) = new_figure()
    res = data.results
    finite = res[np.isfinite(res["psi_peak"].astype(float))]
    for label, grains in _by_class(finite, data.classes):
        ax.plot(grains["d_nominal"] * 1e3, grains["psi_peak"], "o", alpha=0.6, color=_colour(label),
                label=f"{label} mm grains (nominal d)")
    means = damage[np.isfinite(damage["psi_mean"].astype(float))]
    if len(means):
        ax.plot([mid_size(c) for c in means.index], means["psi_mean"], "D-", color="k",
                label="class mean of finite Ψ (at mid-size)")
    else:
        _empty_note(ax, "no grain has a finite Ψ at the peak")
    ax.set_xlabel("grain size d (mm)")
    ax.set_ylabel("Ψ = p_w / p_h at the peak (–)")
    ax.set_title("Damage ratio Ψ against size")
    if len(finite) or len(means):
        ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    save_png(fig, path)


def plot_eq23(data: SweepData, eq23: Eq23Summary, path: Path) -> None:
    fig, (ax,) = new_figure()
    res = data.results.assign(x=strong_shares(data.results))
    broke = res[np.isfinite(res["x"])]
    for label, grains in _by_class(broke, data.classes):
        ax.plot(grains["x"], grains["sigma"] / MPA, "o", color=_colour(label), alpha=0.6, label=f"{label} mm")
    if eq23.fit is not None:
        f = eq23.fit
        x = np.linspace(broke["x"].min(), broke["x"].max(), 50)  # over the data only
        ax.plot(x, f.k3 * (1 + (f.k1 - 1) * x), "k-",
                label=f"Eq. 23 (grains): k1 = {f.k1:.2f}, k3 = {f.k3:.2f} MPa, R² = {f.r2:.3f}")
        means = broke.groupby("size_class")[["x", "sigma"]].mean()
        ax.plot(means["x"], means["sigma"] / MPA, "ks", mfc="none", ms=8, label="class means")
        if eq23.means is not None:
            m, xm = eq23.means, np.linspace(means["x"].min(), means["x"].max(), 20)
            ax.plot(xm, m.k3 * (1 + (m.k1 - 1) * xm), "k--", label=f"Eq. 23 (class means): R² = {m.r2:.3f}")
    else:
        _empty_note(ax, eq23.note)
    ax.set_xlabel("x = p_h / p = 1 / (1 + Ψ) at the peak (–)")
    ax.set_ylabel("crushing strength σ (MPa)")
    ax.set_title("Strength against the strong bonds' share of the breaks (Eq. 23)")
    if len(broke):
        ax.legend(fontsize="small")
    save_png(fig, path)


def example_runs(data: SweepData, modes: pd.DataFrame) -> dict[str, pd.Series]:
    """One crush per mode, the one whose strength is the median of its mode (reproducible)."""
    res = data.results.assign(mode=modes["mode"], run=modes["run"]).dropna(subset=["mode", "run"])
    picks = {}
    for mode, rows in res.groupby("mode"):
        rows = rows.sort_values(["sigma", "seed"])
        picks[mode] = rows.iloc[(len(rows) - 1) // 2]
    return picks


def _plot_curve(ax, row: pd.Series) -> None:
    try:
        curve = force_displacement(row["run"])
    except (OSError, ValueError) as exc:
        _empty_note(ax, f"curve unreadable: {exc}")
        return
    ax.plot(curve["travel"] * 1e3, curve[LOAD_CELL] / 1e3, "-", color=MODE_COLOURS[row["mode"]],
            label=f"{row['size_class']} mm, seed {row['seed']}")
    ax.legend(fontsize="x-small", loc="upper left")


def plot_force(data: SweepData, modes: pd.DataFrame, path: Path) -> None:
    fig, axes = new_figure(width=11, height=3.8, ncols=3)
    picks = example_runs(data, modes)
    for ax, mode in zip(axes, MODES):
        if mode in picks:
            _plot_curve(ax, picks[mode])
        else:
            _empty_note(ax, f"no crush classified as Mode {mode}")
        ax.set_title(f"Mode {mode}")
        ax.set_xlabel("platen travel (mm)")
        ax.set_ylabel("support (bottom-platen) force F (kN)")
        ax.grid(alpha=0.3)
    save_png(fig, path)



def draw_figures(data, stats, summary, ref, modes, damage, eq23, study, out: Path) -> None:
    plot_weibull(data, stats, out / FIGURES["weibull"])
    plot_survival(data, stats, out / FIGURES["survival"])
    plot_sigma0_d(stats, summary, ref, study, out / FIGURES["sigma0_d"])
    plot_modes(data, modes, out / FIGURES["modes"])
    plot_psi_d(data, damage, out / FIGURES["psi_d"])
    plot_eq23(data, eq23, out / FIGURES["eq23"])
    plot_force(data, modes, out / FIGURES["force"])


