"""Report of a finished (or partly finished) sweep: tables and figures next to the reference study.

:func:`write_report` reads a sweep directory directly (``sweep.json``,
``results.parquet``, ``failures.parquet`` and the run directories; it imports
nothing from :mod:`crushgen.runs` or :mod:`crushgen.generator`, so a sweep
copied from a cluster can be reported anywhere) and writes into one output
directory only:

* ``index.html`` and ``report.md``: the same content, rendered twice;
* ``fig_*.png``: the figures (matplotlib, Agg canvas, no display);
* ``grains.csv``: the per-grain values the report derived itself (failure
  mode), next to the keys that find each grain in ``results.parquet``.

Every file is written to a temporary name in the output directory and renamed
into place, so a reader never sees half a report.

Conventions: the crushing strength is the results column ``sigma``
(F/d², d the platen gap at first contact, the study's Eq. 14); the size of a
class in the σ0-d fit is its sieve mid-size; strengths are shown in MPa.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import textwrap
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import jinja2
import numpy as np
import pandas as pd
from markupsafe import Markup, escape
from matplotlib import ticker

from .. import __version__
from ..config import SIZE_CLASSES
from ..layout import LOAD_CELL, read_table, write_text_atomic
from ..studies import load_study, weibull_table
from .canvas import new_figure, save_png
from .crush import PEAK_FORCE_MEANING, force_displacement, summary_version
from .modes import MODES, classify_run
from .weibull import MIN_STRENGTHS, DroppedValues, MPA, class_table, eq23_fit, size_effect, survival_probability

#: File names of the sweep layout (duplicated from crushgen.runs.sweep: postproc must not import it).
SPEC = "sweep.json"
RESULTS = "results.parquet"
FAILURES = "failures.parquet"
RUNS = "runs"

#: Columns of results.parquet the report reads.
REQUIRED_COLUMNS = (
    "run_dir", "seed", "size_class", "d_nominal", "d_gap", "porosity", "coordination",
    "peak_force", "sigma", "sigma_nominal", "p_peak", "p_w_peak", "p_h_peak", "psi_peak",
)

FIGURES = {
    "weibull": "fig_weibull.png",
    "survival": "fig_survival.png",
    "sigma0_d": "fig_sigma0_vs_d.png",
    "modes": "fig_modes.png",
    "psi_d": "fig_psi_vs_d.png",
    "eq23": "fig_eq23.png",
    "force": "fig_force_displacement.png",
}
GRAINS_CSV = "grains.csv"
DASH = "—"
#: Longest list of per-crush notes written into the report (the rest are in grains.csv).
MAX_LISTED = 20
MODE_COLOURS = {"I": "tab:blue", "II": "tab:orange", "III": "tab:red", "unclassified": "0.7"}


# ------------------------------------------------------------------------ reading


@dataclass
class SweepData:
    """What the report knows about a sweep (read from its files only)."""

    root: Path
    spec: dict | None
    results: pd.DataFrame
    failures: pd.DataFrame
    classes: list[str]
    notes: list[str] = field(default_factory=list)


def _read_spec(root: Path, notes: list[str]) -> dict | None:
    path = root / SPEC
    if not path.exists():
        notes.append(f"{SPEC} is missing: the sweep's definition is unknown; classes are those found in {RESULTS}.")
        return None
    return json.loads(path.read_text())


def check_columns(results: pd.DataFrame, required=REQUIRED_COLUMNS) -> None:
    """Raise ValueError naming the first missing column of ``results`` and listing those present."""
    missing = [c for c in required if c not in results.columns]
    if missing:
        raise ValueError(
            f"{RESULTS} has no column {missing[0]!r} (missing: {', '.join(missing)}); "
            f"columns present: {', '.join(map(str, results.columns)) or 'none'}"
        )


def _read_results(root: Path) -> pd.DataFrame:
    path = root / RESULTS
    table = read_table(path) if path.exists() else pd.DataFrame()
    if table.empty and not len(table.columns):
        # nothing finished yet (no file, or a table written from no rows): a report of empty classes
        return pd.DataFrame({c: pd.Series(dtype=float) for c in REQUIRED_COLUMNS}).astype({"size_class": object})
    check_columns(table)
    return table.reset_index(drop=True)


def _read_failures(root: Path) -> pd.DataFrame:
    path = root / FAILURES
    table = read_table(path) if path.exists() else pd.DataFrame()
    for col in ("size_class", "error", "seed", "grain_index"):
        if col not in table.columns:
            table[col] = pd.Series(dtype=object)
    return table


def order_classes(*labels) -> list[str]:
    """Sieve classes in size order, then any other label in the order first seen."""
    seen = list(dict.fromkeys(str(x) for group in labels for x in group))
    return [c for c in SIZE_CLASSES if c in seen] + [c for c in seen if c not in SIZE_CLASSES]


def load_sweep(sweep_dir: str | Path) -> SweepData:
    """Read a sweep directory's definition and tables.

    Raises
    ------
    FileNotFoundError
        When the directory does not exist or holds neither ``sweep.json`` nor ``results.parquet``.
    ValueError
        When the results table lacks a column the report needs.
    """
    root = Path(sweep_dir)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such sweep directory")
    if not (root / SPEC).exists() and not (root / RESULTS).exists():
        raise FileNotFoundError(f"{root}: not a crushgen sweep directory (it holds neither {SPEC} nor {RESULTS})")
    notes: list[str] = []
    spec = _read_spec(root, notes)
    results, failures = _read_results(root), _read_failures(root)
    labels = (spec or {}).get("sizes", []), results["size_class"].dropna(), failures["size_class"].dropna()
    classes = order_classes(*labels)
    return SweepData(root, spec, results, failures, classes, notes)


def resolve_run_dir(root: Path, run_dir) -> Path | None:
    """The run directory of a result row: as recorded, else under ``root/runs`` (a moved sweep), else None."""
    if not isinstance(run_dir, str) or not run_dir:
        return None
    recorded = Path(run_dir)
    for candidate in (recorded, root / RUNS / recorded.name):
        if candidate.is_dir():
            return candidate
    return None


# ----------------------------------------------------------------------- numbers


def mid_size(label: str) -> float:
    """Sieve mid-size of a class label in mm (NaN for a label that is not ``"lo-hi"``)."""
    if label in SIZE_CLASSES:
        lo, hi = SIZE_CLASSES[label]
        return 0.5 * (lo + hi)
    try:
        lo, hi = (float(x) for x in str(label).split("-"))
    except ValueError:
        return math.nan
    return 0.5 * (lo + hi)


def _failures_by_class(data: SweepData) -> pd.Series:
    return data.failures.groupby("size_class").size().reindex(data.classes, fill_value=0)


def _class_note(n: int, failed: int, note: str) -> str:
    """Why a class has no (or a partial) fit, in words."""
    if n == 0 and failed:
        return f"all {failed} crush(es) failed (see {FAILURES})"
    if n == 0:
        return "no finished crush"
    return note


def _class_fit(data: SweepData, label: str, n_boot: int, seed: int) -> pd.DataFrame:
    """class_table of one class (its bootstrap seed depends only on its label, so the numbers are the same)."""
    rows = data.results[data.results["size_class"] == label]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DroppedValues)
        fit = class_table(rows, strength="sigma", n_boot=n_boot, seed=seed)
    # e.g. bootstrap resamples of a small class that were all equal: worth saying, not worth a traceback
    data.notes.extend(f"Weibull fit of {label}: {w.message}." for w in caught if issubclass(w.category, DroppedValues))
    return fit


def class_statistics(data: SweepData, n_boot: int, seed: int) -> pd.DataFrame:
    """Per-class Weibull statistics (:func:`weibull.class_table`) for every class of the sweep, empty ones included."""
    parts = [_class_fit(data, label, n_boot, seed) for label in data.classes]
    table = pd.concat(parts).set_index("size_class").reindex(data.classes)
    table["n"] = table["n"].fillna(0).astype(int)
    table["failed"] = _failures_by_class(data)
    table["note"] = [_class_note(n, f, str(nt) if isinstance(nt, str) else "")
                     for n, f, nt in zip(table["n"], table["failed"], table["note"])]
    groups = data.results.groupby("size_class")
    table["mean_nominal_mpa"] = groups["sigma_nominal"].mean().reindex(data.classes) / MPA
    table["d_mid_mm"] = [mid_size(c) for c in data.classes]
    return table


def study_values(study: str) -> pd.DataFrame:
    """The study's Table 3 as one row per class: sigma0_exp, m_exp, sigma0_sim, m_sim."""
    ref = weibull_table(study)
    wide = ref.pivot(index="size_class", columns="source", values=["sigma0_mpa", "m"])
    return pd.DataFrame({
        "sigma0_exp": wide[("sigma0_mpa", "experiment")], "m_exp": wide[("m", "experiment")],
        "sigma0_sim": wide[("sigma0_mpa", "simulation")], "m_sim": wide[("m", "simulation")],
    })


def inside(value: float, lo: float, hi: float) -> str:
    """"yes"/"no" whether ``value`` lies in [lo, hi], a dash when either is unknown."""
    if not all(np.isfinite([value, lo, hi])):
        return DASH
    return "yes" if lo <= value <= hi else "no"


@dataclass
class SizeEffectSummary:
    """σ0 ∝ d^-α of our classes and of the study's, with the weakest-link 3/m."""

    ours: object | None
    exp: object | None
    sim: object | None
    classes: list[str]
    note: str = ""

    def alpha_interval(self) -> tuple[float, float]:
        """Our α interval: the bootstrap one (per-class σ0 intervals), else the regression's t interval."""
        if self.ours is None:
            return (math.nan, math.nan)
        return self.ours.alpha_ci_boot or self.ours.alpha_ci


def _fittable(stats: pd.DataFrame) -> pd.DataFrame:
    cols = ["sigma0_mle_mpa", "sigma0_mle_lo_mpa", "sigma0_mle_hi_mpa", "m_mle", "m_mle_lo", "m_mle_hi", "d_mid_mm"]
    values = stats[cols].astype(float)
    ok = np.isfinite(values).all(axis=1) & (values > 0).all(axis=1)
    return stats[ok]


def _study_size_effect(ref: pd.DataFrame, kind: str):
    d = np.array([mid_size(c) for c in ref.index])
    return size_effect(d, ref[f"sigma0_{kind}"].to_numpy(), m=ref[f"m_{kind}"].to_numpy())


def fit_size_effects(stats: pd.DataFrame, ref: pd.DataFrame, n_boot: int, seed: int) -> SizeEffectSummary:
    """Power-law fits of σ0 against the class mid-size: ours (with intervals) and the study's two columns."""
    ok = _fittable(stats)
    exp, sim = _study_size_effect(ref, "exp"), _study_size_effect(ref, "sim")
    if len(ok) < 2:
        note = (f"a size effect needs the MLE σ0 of at least 2 size classes, found {len(ok)}"
                f"{' (' + ', '.join(ok.index) + ')' if len(ok) else ''}")
        return SizeEffectSummary(None, exp, sim, list(ok.index), note)
    ours = size_effect(
        ok["d_mid_mm"], ok["sigma0_mle_mpa"], ok[["sigma0_mle_lo_mpa", "sigma0_mle_hi_mpa"]].to_numpy(),
        m=ok["m_mle"], m_ci=ok[["m_mle_lo", "m_mle_hi"]].to_numpy(), n_boot=n_boot, seed=seed,
    )
    return SizeEffectSummary(ours, exp, sim, list(ok.index))


def _mode_of(root: Path, run_dir) -> tuple[str | None, str, Path | None]:
    path = resolve_run_dir(root, run_dir)
    if path is None:
        return None, f"run directory {run_dir} no longer exists", None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # truncated tables are reported by the sweep, not here
            mode, _ = classify_run(path)
    except (OSError, ValueError, KeyError, IndexError) as exc:
        return None, f"{path.name}: not classified ({exc})", path
    return mode, "", path


def classify_modes(data: SweepData) -> pd.DataFrame:
    """Failure mode of every result row (None, with a note, where the run directory is gone or unreadable)."""
    rows = [_mode_of(data.root, r) for r in data.results["run_dir"]]
    return pd.DataFrame(rows, columns=["mode", "mode_note", "run_path"], index=data.results.index)


def _psi_kind(p_w: float, p_h: float, psi: float) -> str:
    """Why Ψ is what it is: finite, infinite (no strong bond broken) or undefined (no bond broken)."""
    if np.isfinite(psi):
        return "finite"
    return "infinite" if p_h == 0 and p_w > 0 else "undefined"


def damage_statistics(data: SweepData, study: str) -> pd.DataFrame:
    """Per class: mean damage ratios at the peak, Ψ counts, packing porosity and coordination, Table 1 porosity."""
    res = data.results.assign(psi_kind=[_psi_kind(*v) for v in data.results[["p_w_peak", "p_h_peak", "psi_peak"]]
                                        .to_numpy(dtype=float)])
    res = res.assign(psi_finite=res["psi_peak"].where(res["psi_kind"] == "finite"))
    g = res.groupby("size_class")
    out = pd.DataFrame({
        "n": g.size(), "p": g["p_peak"].mean(), "p_w": g["p_w_peak"].mean(), "p_h": g["p_h_peak"].mean(),
        "psi_mean": g["psi_finite"].mean(), "psi_n": g["psi_finite"].count(),
        "psi_inf": g["psi_kind"].apply(lambda s: int((s == "infinite").sum())),
        "psi_undef": g["psi_kind"].apply(lambda s: int((s == "undefined").sum())),
        "porosity": g["porosity"].mean(), "coordination": g["coordination"].mean(),
    }).reindex(data.classes)
    out["n"] = out["n"].fillna(0).astype(int)
    out["psi_of_means"] = out["p_w"] / out["p_h"].where(out["p_h"] > 0)
    table1 = load_study(study).get("table1", {})
    out["porosity_table1_pct"] = [table1.get(c, {}).get("porosity", math.nan) for c in data.classes]
    return out


@dataclass
class Eq23Summary:
    fit: object | None
    n_points: int
    note: str = ""


def fit_eq23(results: pd.DataFrame) -> Eq23Summary:
    """Eq. 23 fit of σ (MPa) against Ψ at the peak, over the grains with a finite Ψ."""
    keep = np.isfinite(results["psi_peak"].astype(float)) & np.isfinite(results["sigma"].astype(float))
    sigma, psi = results.loc[keep, "sigma"].to_numpy(float) / MPA, results.loc[keep, "psi_peak"].to_numpy(float)
    if keep.sum() < 3:
        note = f"Eq. 23 needs at least 3 grains with a finite Ψ, found {int(keep.sum())}"
        return Eq23Summary(None, int(keep.sum()), note)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # covariance warnings: the standard errors are then inf, reported as such
            return Eq23Summary(eq23_fit(sigma, psi), int(keep.sum()))
    except (RuntimeError, ValueError) as exc:  # curve_fit may not converge on a handful of points
        return Eq23Summary(None, int(keep.sum()), f"Eq. 23 fit failed: {exc}")


# ------------------------------------------------------------------- formatting


def fmt(x, digits: int = 2) -> str:
    """A number with ``digits`` decimals; a dash for None/NaN."""
    if x is None:
        return DASH
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    x = float(x)
    return f"{x:.{digits}f}" if math.isfinite(x) else DASH


def fmt_ci(lo, hi, digits: int = 2) -> str:
    if not all(isinstance(v, (int, float, np.number)) and math.isfinite(v) for v in (lo, hi)):
        return DASH
    return f"[{lo:.{digits}f}, {hi:.{digits}f}]"


def fmt_pct(x, digits: int = 1) -> str:
    return DASH if x is None or not math.isfinite(x) else f"{100 * x:.{digits}f}"


def _diff(a, b) -> str:
    return fmt(a - b) if all(np.isfinite([a, b])) else DASH


def heading(text: str) -> dict:
    return {"kind": "h2", "text": text}


def para(text: str) -> dict:
    return {"kind": "p", "text": text}


def bullets(items: list[str]) -> dict:
    return {"kind": "list", "items": list(items)}


def table(caption: str, header: list[str], rows: list[list[str]]) -> dict:
    return {"kind": "table", "caption": caption, "header": header, "rows": [[str(c) for c in r] for r in rows]}


def figure(key: str, caption: str) -> dict:
    return {"kind": "figure", "src": FIGURES[key], "caption": caption}


# ------------------------------------------------------------------- provenance


def _engine_versions(results: pd.DataFrame) -> str:
    if "engine_version" not in results.columns or results.empty:
        return "not recorded"
    counts = results["engine_version"].fillna("unknown").value_counts()
    return "; ".join(f"LAMMPS {v} ({n} crush{'es' if n > 1 else ''})" for v, n in counts.items())


def _range(values: pd.Series) -> str:
    values = values.dropna()
    if values.empty:
        return DASH
    lo, hi = int(values.min()), int(values.max())
    return str(lo) if lo == hi else f"{lo} – {hi}"


def _provenance_row(data: SweepData, label: str) -> list[str]:
    res = data.results[data.results["size_class"] == label]
    fails = data.failures[data.failures["size_class"] == label]
    found = sum(resolve_run_dir(data.root, r) is not None for r in res["run_dir"])
    index = _range(res["grain_index"]) if "grain_index" in res.columns else DASH
    return [label, len(res), len(fails), _range(res["seed"]), index, f"{found} / {len(res)}",
            fmt(res["d_gap"].mean() * 1e3), fmt(res["d_nominal"].mean() * 1e3)]


def provenance_blocks(data: SweepData, out_dir: Path, now: str) -> list[dict]:
    spec = data.spec or {}
    version = summary_version(data.results)
    items = [
        f"Sweep directory: `{data.root.resolve()}`; report written {now} by crushgen {__version__} "
        f"into `{out_dir.resolve()}`.",
        f"Definition ({SPEC}): classes {', '.join(spec.get('sizes', [])) or DASH}; {spec.get('grains', DASH)} grains "
        f"per class; sweep seed {spec.get('seed', DASH)}; overrides: "
        f"{', '.join(f'`{o}`' for o in spec.get('overrides', [])) or 'none'}; configuration file: "
        f"{spec.get('config_file') or 'none'}; calibrated profile: {spec.get('profile') or 'none'}.",
        f"Engine: {_engine_versions(data.results)}.",
        f"Crushes: {len(data.results)} finished ({RESULTS}), {len(data.failures)} failed ({FAILURES}).",
        f"Every per-grain value is a row of `{RESULTS}` (read it with pandas); the failure modes this report "
        f"derived are in `{GRAINS_CSV}` with each grain's digest and run directory.",
        f"Crushing strength σ = F/d², F {PEAK_FORCE_MEANING[version]} "
        f"(summary version {version}), d the platen gap at first contact "
        "(column `sigma`); σ with the nominal sieve size is column `sigma_nominal`.",
    ]
    header = ["class (mm)", "results rows", "failures", "grain seeds (min – max)", "grain index",
              "run dirs found", "mean d gap (mm)", "mean d nominal (mm)"]
    rows = [_provenance_row(data, c) for c in data.classes]
    return [heading("Provenance"), bullets(items + data.notes),
            table("Where each class's numbers come from", header, rows)]


# -------------------------------------------------------------------- sections


def _stats_row(label: str, r: pd.Series) -> list[str]:
    return [label, int(r["n"]), int(r["failed"]), fmt(r["mean_mpa"]), fmt(r["sd_mpa"]), fmt(r["mean_nominal_mpa"]),
            fmt(r["m_lin"]), fmt(r["sigma0_lin_mpa"]), fmt(r["r2_lin"], 3),
            fmt(r["m_mle"]), fmt_ci(r["m_mle_lo"], r["m_mle_hi"]),
            fmt(r["sigma0_mle_mpa"]), fmt_ci(r["sigma0_mle_lo_mpa"], r["sigma0_mle_hi_mpa"]), r["note"] or DASH]


def _compare_row(label: str, r: pd.Series, ref: pd.DataFrame, var: str) -> list[str]:
    """One class's comparison of ``var`` ("sigma0" or "m") with the study's two values."""
    ours_col, lo, hi = ("sigma0_mle_mpa", "sigma0_mle_lo_mpa", "sigma0_mle_hi_mpa") if var == "sigma0" \
        else ("m_mle", "m_mle_lo", "m_mle_hi")
    lin = r["sigma0_lin_mpa"] if var == "sigma0" else r["m_lin"]
    exp = ref[f"{var}_exp"].get(label, math.nan)
    sim = ref[f"{var}_sim"].get(label, math.nan)
    ours = r[ours_col]
    return [label, fmt(lin), fmt(ours), fmt_ci(r[lo], r[hi]), fmt(exp), fmt(sim),
            _diff(ours, exp), _diff(ours, sim), _diff(sim, exp), inside(exp, r[lo], r[hi]), inside(sim, r[lo], r[hi])]


def class_blocks(stats: pd.DataFrame, ref: pd.DataFrame, study: str) -> list[dict]:
    header = ["class (mm)", "n", "failed", "mean σ (MPa)", "sd σ (MPa)", "mean σ nominal d (MPa)",
              "m LSQ", "σ0 LSQ (MPa)", "R² LSQ", "m MLE", "m 95 % CI", "σ0 MLE (MPa)", "σ0 95 % CI (MPa)", "note"]
    rows = [_stats_row(c, r) for c, r in stats.iterrows()]
    cmp_header = ["class (mm)", "ours LSQ", "ours MLE", "ours 95 % CI", f"{study} experiment", f"{study} simulation",
                  "ours − exp", "ours − sim", "study sim − exp", "exp in our CI", "sim in our CI"]
    s0_rows = [_compare_row(c, r, ref, "sigma0") for c, r in stats.iterrows()]
    m_rows = [_compare_row(c, r, ref, "m") for c, r in stats.iterrows()]
    return [
        heading("Weibull statistics per class"),
        para("LSQ: least squares on the Weibull plot (Eq. 17) with the study's Ps = i/N (the weakest grain, "
             "Ps = 1, is left out of the fit). MLE: maximum likelihood, with 95 % bootstrap percentile intervals. "
             f"Fits need at least {MIN_STRENGTHS} grains; σ in MPa, m dimensionless."),
        table("Our classes (column `sigma` of results.parquet)", header, rows),
        table(f"σ0 (MPa): ours against {study} Table 3", cmp_header, s0_rows),
        table(f"Weibull modulus m: ours against {study} Table 3", cmp_header, m_rows),
        figure("weibull", "Weibull plot per class: ln ln(1/Ps) against ln σ, with the least-squares line."),
        figure("survival", "Survival probability Ps = i/N against σ, with the fitted (MLE) Weibull curve."),
    ]


def _alpha_text(se, ci) -> str:
    # through two points the line is exact: an R² of 1 would read as a quality it does not have
    r2 = f", R² = {fmt(se.r2, 3)}" if se.n > 2 else ", a line through two points"
    return f"α = {se.alpha:.2f} (95 % CI {fmt_ci(*ci)}{r2})"


def _weakest_link_verdict(summary: SizeEffectSummary) -> str:
    se, ci = summary.ours, summary.alpha_interval()
    if se.alpha_weibull is None or not all(np.isfinite(ci)):
        return ""
    verdict = "lies inside" if ci[0] <= se.alpha_weibull <= ci[1] else "lies outside"
    return f" The weakest-link value {verdict} our interval of α."


def size_effect_blocks(summary: SizeEffectSummary, study: str) -> list[dict]:
    blocks = [heading("Size effect")]
    exp, sim = summary.exp, summary.sim
    ref = (f"For reference, {study}'s experimental σ0 give α = {exp.alpha:.2f} "
           f"against 3/m̄ = {exp.alpha_weibull:.2f}, "
           f"its simulated σ0 α = {sim.alpha:.2f} against 3/m̄ = {sim.alpha_weibull:.2f} (same mid-sizes).")
    if summary.ours is None:
        return blocks + [para(f"No size-effect fit: {summary.note}. {ref}"), figure("sigma0_d", _SIGMA0_CAPTION)]
    se = summary.ours
    kind = "parametric bootstrap of the per-class MLE intervals" if se.alpha_ci_boot else "regression t interval"
    t_note = f"; regression t interval {fmt_ci(*se.alpha_ci)}" if all(np.isfinite(se.alpha_ci)) else \
        " (the regression's t interval needs at least 3 classes)"
    text = (f"Fitting σ0 = A d^(-α) to the MLE σ0 of {se.n} classes ({', '.join(summary.classes)}; "
            "d = sieve mid-size "
            f"in mm) gives {_alpha_text(se, summary.alpha_interval())} — interval from the {kind}{t_note}; "
            f"A = {se.A:.1f} MPa·mm^α. Weakest-link theory (Eq. 15: Ps depends on (d/d0)³(σ/σ0)^m) predicts "
            f"α = 3/m̄ = {fmt(se.alpha_weibull)} with m̄ = {fmt(se.m_mean)} the mean MLE modulus "
            f"(95 % CI {fmt_ci(*(se.alpha_weibull_ci or (math.nan, math.nan)))}).")
    return blocks + [para(text + _weakest_link_verdict(summary) + " " + ref), figure("sigma0_d", _SIGMA0_CAPTION)]


_SIGMA0_CAPTION = ("Characteristic strength σ0 against class mid-size, log-log, with our 95 % intervals "
                   "and the study's values.")


def mode_blocks(data: SweepData, modes: pd.DataFrame) -> list[dict]:
    res = data.results.assign(mode=modes["mode"].fillna("unclassified"))
    counts = res.groupby(["size_class", "mode"]).size().unstack(fill_value=0)
    counts = counts.reindex(index=data.classes, columns=[*MODES, "unclassified"], fill_value=0)
    rows = [[c, *[int(v) for v in counts.loc[c]], int(counts.loc[c].sum())] for c in data.classes]
    skipped = [n for n in modes["mode_note"] if n]
    blocks = [
        heading("Failure modes"),
        para("Mode of each crush from its force-displacement curve and its fragments "
             "(crushgen.postproc.modes.classify_run, default thresholds): I brittle, II quasi-brittle, III ductile."),
        table("Crushes per mode", ["class (mm)", "I", "II", "III", "unclassified", "total"], rows),
    ]
    if skipped:
        blocks.append(para(f"{len(skipped)} crush(es) were not classified and have no curve here"
                           f" (all listed in {GRAINS_CSV}, column mode_note):"))
        more = [f"… and {len(skipped) - MAX_LISTED} more"] if len(skipped) > MAX_LISTED else []
        blocks.append(bullets(skipped[:MAX_LISTED] + more))
    return blocks + [figure("modes", "Share of each failure mode per class."),
                     figure("force", "Example force-displacement curve of one crush per mode.")]


def _damage_row(label: str, r: pd.Series) -> list[str]:
    psi_note = f"{int(r['psi_n'])} finite, {int(r['psi_inf'])} infinite, {int(r['psi_undef'])} undefined" \
        if r["n"] else DASH
    return [label, int(r["n"]), fmt_pct(r["p"]), fmt_pct(r["p_w"]), fmt_pct(r["p_h"]), fmt(r["psi_mean"]),
            fmt(r["psi_of_means"]), psi_note, fmt_pct(r["porosity"]), fmt(r["coordination"]),
            fmt(r["porosity_table1_pct"], 3)]


def damage_blocks(damage: pd.DataFrame, eq23: Eq23Summary, study: str) -> list[dict]:
    header = ["class (mm)", "n", "p (%)", "p_w (%)", "p_h (%)", "mean Ψ (finite)", "p̄_w / p̄_h", "Ψ per grain",
              "packing porosity (%)", "coordination", f"{study} Table 1 porosity (%)"]
    rows = [_damage_row(c, r) for c, r in damage.iterrows()]
    if eq23.fit is None:
        eq_text = f"No Eq. 23 fit: {eq23.note}."
    else:
        f = eq23.fit
        eq_text = (f"Eq. 23, σ = k3 (1 + (k1 − 1)/(1 + Ψ)), fitted to the {f.n} grains with a finite Ψ: "
                   f"k1 = {fmt(f.k1)} ± {fmt(f.k1_se)}, k3 = {fmt(f.k3)} ± {fmt(f.k3_se)} MPa, R² = {fmt(f.r2, 3)} "
                   "(the study reports R² = 0.98 and no k1, k3).")
        if f.k1 <= 1:
            eq_text += (" The fitted k1 ≤ 1 contradicts the model's premise k1 = a_h/a_w > 1 "
                        "(strong bonds carry more).")
    return [
        heading("Damage at the peak force"),
        para("Damage ratios from the start of loading to the peak (means over the class): p broken/total bonds, "
             "p_w broken weak/total, p_h broken strong/total, Ψ = p_w/p_h (the study finds p ≈ 14 % for every size "
             "and Ψ rising with size). Ψ is infinite when no strong bond broke before the peak (p_h = 0 < p_w) and "
             "undefined when no bond broke; results.parquet stores both as NaN, and they are left out of the mean Ψ "
             "and of the Eq. 23 fit. The packing porosity is the void fraction of the sphere aggregate, a property "
             "of the packing and not the rock's porosity of Table 1: the two are shown side by side, not compared."),
        table("Damage ratios and packing per class", header, rows),
        para(eq_text),
        figure("psi_d", "Ψ at the peak against grain size (grains with a finite Ψ) and the class means."),
        figure("eq23", "Crushing strength against Ψ at the peak, with the Eq. 23 fit."),
    ]


def failure_blocks(data: SweepData) -> list[dict]:
    if data.failures.empty:
        return []
    rows = [[r["size_class"], fmt(r["grain_index"]) if pd.notna(r["grain_index"]) else DASH,
             r["seed"] if pd.notna(r["seed"]) else DASH, str(r["error"]).strip().splitlines()[-1][:200] if
             isinstance(r["error"], str) and r["error"].strip() else DASH]
            for _, r in data.failures.iterrows()]
    return [heading("Failed crushes"), table(f"Rows of {FAILURES} (last line of each error)",
                                             ["class (mm)", "grain index", "seed", "error"], rows)]


# ---------------------------------------------------------------------- figures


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
    exp = _study_size_effect(ref, "exp")
    grid = np.linspace(6, 21, 50)
    ax.plot(grid, exp.A * grid ** (-exp.alpha), "--", color="k", lw=0.8,
            label=f"{study} experiment fit: α = {exp.alpha:.2f}")


def plot_sigma0_d(stats: pd.DataFrame, summary: SizeEffectSummary, ref: pd.DataFrame, study: str, path: Path) -> None:
    fig, (ax,) = new_figure()
    _plot_study_points(ax, ref, study)
    ok = _fittable(stats)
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
    res = data.results
    finite = res[np.isfinite(res["psi_peak"].astype(float))]
    for label, grains in _by_class(finite, data.classes):
        ax.plot(grains["psi_peak"], grains["sigma"] / MPA, "o", color=_colour(label), label=f"{label} mm")
    if eq23.fit is not None:
        f = eq23.fit
        # over the data only: the fitted hyperbola says nothing outside them
        lo, hi = finite["psi_peak"].min(), finite["psi_peak"].max()
        psi = np.linspace(max(0.0, lo - 0.05 * (hi - lo)), hi + 0.05 * (hi - lo), 200)
        ax.plot(psi, f.k3 * (1 + (f.k1 - 1) / (1 + psi)), "k-",
                label=f"Eq. 23: k1 = {f.k1:.2f}, k3 = {f.k3:.2f} MPa, R² = {f.r2:.3f}")
    else:
        _empty_note(ax, eq23.note)
    ax.set_xlabel("Ψ = p_w / p_h at the peak (–)")
    ax.set_ylabel("crushing strength σ (MPa)")
    ax.set_title("Strength against damage ratio (Eq. 23)")
    if len(finite):
        ax.legend(fontsize="small")
    ax.grid(alpha=0.3)
    save_png(fig, path)


def example_runs(data: SweepData, modes: pd.DataFrame) -> dict[str, pd.Series]:
    """One crush per mode, the one whose strength is the median of its mode (reproducible)."""
    res = data.results.assign(mode=modes["mode"], run_path=modes["run_path"]).dropna(subset=["mode", "run_path"])
    picks = {}
    for mode, rows in res.groupby("mode"):
        rows = rows.sort_values(["sigma", "seed"])
        picks[mode] = rows.iloc[(len(rows) - 1) // 2]
    return picks


def _plot_curve(ax, row: pd.Series) -> None:
    try:
        curve = force_displacement(row["run_path"])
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


# ---------------------------------------------------------------------- rendering

_HTML = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{{ title }}</title>
<style>
body { font-family: sans-serif; max-width: 75em; margin: 2em auto; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.5em; text-align: right; }
th:first-child, td:first-child, td:last-child { text-align: left; }
caption { text-align: left; font-weight: bold; padding-bottom: 0.3em; }
figure { margin: 1em 0; } figure img { max-width: 100%; }
code { background: #f3f3f3; }
</style></head><body>
<h1>{{ title }}</h1>
{% for b in blocks %}
{%- if b.kind == "h2" %}<h2>{{ b.text }}</h2>
{%- elif b.kind == "p" %}<p>{{ b.text | code }}</p>
{%- elif b.kind == "list" %}<ul>{% for item in b['items'] %}<li>{{ item | code }}</li>{% endfor %}</ul>
{%- elif b.kind == "table" %}<table><caption>{{ b.caption | code }}</caption>
<tr>{% for h in b.header %}<th>{{ h }}</th>{% endfor %}</tr>
{% for row in b.rows %}<tr>{% for c in row %}<td>{{ c | code }}</td>{% endfor %}</tr>
{% endfor %}</table>
{%- elif b.kind == "figure" %}<figure><img src="{{ b.src }}" alt="{{ b.caption }}">
<figcaption>{{ b.caption }}</figcaption></figure>
{%- endif %}
{% endfor %}
</body></html>
"""


def _code_filter(text) -> str:
    """Escape, then turn `backticks` into <code> (the blocks use Markdown's inline code)."""
    parts = str(escape(text)).split("`")
    html = "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))
    return Markup(html)


def render_html(title: str, blocks: list[dict]) -> str:
    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    env.filters["code"] = _code_filter
    return env.from_string(_HTML).render(title=title, blocks=blocks)


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _md_table(b: dict) -> list[str]:
    lines = [f"**{b['caption']}**", "", "| " + " | ".join(map(_md_cell, b["header"])) + " |",
             "|" + "---|" * len(b["header"])]
    lines += ["| " + " | ".join(map(_md_cell, row)) + " |" for row in b["rows"]]
    return lines + [""]


def render_markdown(title: str, blocks: list[dict]) -> str:
    lines = [f"# {title}", ""]
    for b in blocks:
        if b["kind"] == "h2":
            lines += [f"## {b['text']}", ""]
        elif b["kind"] == "p":
            lines += [b["text"], ""]
        elif b["kind"] == "list":
            lines += [f"- {item}" for item in b["items"]] + [""]
        elif b["kind"] == "table":
            lines += _md_table(b)
        elif b["kind"] == "figure":
            lines += [f"![{b['caption']}]({b['src']})", "", f"*{b['caption']}*", ""]
    return "\n".join(lines)


def _write_grains(data: SweepData, modes: pd.DataFrame, path: Path) -> None:
    keep = [c for c in ("size_class", "grain_index", "seed", "digest", "run_dir") if c in data.results.columns]
    grains = data.results[keep].assign(sigma_mpa=data.results["sigma"] / MPA, psi_peak=data.results["psi_peak"],
                                       mode=modes["mode"], mode_note=modes["mode_note"])
    write_text_atomic(path, grains.to_csv(index=False))


# ------------------------------------------------------------------------- driver


def _draw_figures(data, stats, summary, ref, modes, damage, eq23, study, out: Path) -> None:
    plot_weibull(data, stats, out / FIGURES["weibull"])
    plot_survival(data, stats, out / FIGURES["survival"])
    plot_sigma0_d(stats, summary, ref, study, out / FIGURES["sigma0_d"])
    plot_modes(data, modes, out / FIGURES["modes"])
    plot_psi_d(data, damage, out / FIGURES["psi_d"])
    plot_eq23(data, eq23, out / FIGURES["eq23"])
    plot_force(data, modes, out / FIGURES["force"])


def _robustness_notes(stats: pd.DataFrame) -> list[str]:
    return [f"Class {c}: {r['note']}." for c, r in stats.iterrows() if r["note"]]


def diagnosis_blocks(root: Path, out: Path) -> list[dict]:
    """The verdicts of a `crushgen diagnose` written into ``root/diagnosis`` (none if it was not run)."""
    diag = root / "diagnosis"
    if not (diag / "gap.json").exists():
        return []
    read = lambda name: json.loads((diag / name).read_text()) if (diag / name).exists() else None  # noqa: E731
    gap, ex, co = read("gap.json"), read("explanation.json"), read("confirmation.json")
    items = [f"Where: {gap['verdict']} (against {gap['provenance']['real']})."]
    if ex:
        chosen = ex["chosen"]
        which = (f"{' + '.join(chosen['effects'])} at θ = {', '.join(f'{t:.3g}' for t in chosen['theta'])}"
                 if chosen else "no effect chosen")
        items.append(f"Why: {ex['verdict']}; {which} (fitted on {', '.join(ex['fit_sizes'])}).")
    if co:
        items += [f"How far ({r['classes']}: {r['sizes']}): remaining share of the gap {fmt(r['remaining_share'])} "
                  f"({fmt(r['ci_lo'])}-{fmt(r['ci_hi'])})" for r in co["summary"]]
    link = os.path.relpath(diag / "diagnosis.md", out)
    return [heading("Sim-to-real gap (crushgen diagnose)"), bullets(items), para(f"Details: {link}")]


def write_report(sweep_dir: str | Path, out_dir: str | Path | None = None, study: str = "qiu2023",
                 n_boot: int = 2000, seed: int = 0) -> Path:
    """Write the HTML and Markdown report of a sweep, with its figures.

    Parameters
    ----------
    sweep_dir : str or Path
        A sweep directory (``sweep.json``, ``results.parquet``, ``runs/``).
    out_dir : str or Path, optional
        Where to write; ``sweep_dir/report`` by default.  Nothing is written
        anywhere else.
    study : str
        Reference study whose tables the results are set against.
    n_boot : int
        Bootstrap resamples of each class's MLE intervals and of α.
    seed : int
        Seed of every bootstrap (the report is reproducible).

    Returns
    -------
    Path
        The written ``index.html``.

    Raises
    ------
    FileNotFoundError
        When ``sweep_dir`` does not exist or is not a sweep directory.
    ValueError
        When the results table lacks a column the report needs (the message
        names it and lists the columns present), or ``study`` is unknown.
    """
    data = load_sweep(sweep_dir)
    out = Path(out_dir) if out_dir is not None else data.root / "report"
    out.mkdir(parents=True, exist_ok=True)
    ref = study_values(study)
    stats = class_statistics(data, n_boot, seed)
    summary = fit_size_effects(stats, ref, n_boot, seed)
    modes, damage, eq23 = classify_modes(data), damage_statistics(data, study), fit_eq23(data.results)
    _draw_figures(data, stats, summary, ref, modes, damage, eq23, study, out)
    _write_grains(data, modes, out / GRAINS_CSV)
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    notes = _robustness_notes(stats)
    blocks = [
        *provenance_blocks(data, out, now),
        *([heading("Notes"), bullets(notes)] if notes else []),
        *class_blocks(stats, ref, study),
        *size_effect_blocks(summary, study),
        *mode_blocks(data, modes),
        *damage_blocks(damage, eq23, study),
        *failure_blocks(data),
        *diagnosis_blocks(data.root, out),
    ]
    title = f"Crushing sweep {data.root.name}: Weibull size effect against {study}"
    write_text_atomic(out / "report.md", render_markdown(title, blocks))
    index = out / "index.html"
    write_text_atomic(index, render_html(title, blocks))
    return index
