"""A sweep read from its directory, and the statistics its report sets against the reference study.

Reads ``sweep.json``, ``results.parquet``, ``failures.parquet`` and the run directories through
:class:`crushgen.store.Sweep`, writing nothing (a sweep copied from a cluster can be reported
anywhere): Weibull fits per class, the size effect, failure modes, damage ratios and Eq. 23.
"""


from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from ..config import SIZE_CLASSES
from ..errors import DataError
from ..store import FAILURES, RESULTS, SPEC, RunDir, Sweep
from ..studies import load_study, weibull_table
from .modes import failure_mode
from .weibull import DroppedValues, MPA, class_table, eq23_fit, size_effect


#: Columns of results.parquet the report reads.
REQUIRED_COLUMNS = (
    "run_dir", "seed", "size_class", "d_nominal", "d_gap", "porosity", "coordination",
    "peak_force", "sigma", "sigma_nominal", "p_peak", "p_w_peak", "p_h_peak", "psi_peak",
)

DASH = "—"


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
    #: finished crushes whose grain was not crushed (left out of every statistic)
    not_crushed: pd.DataFrame = field(default_factory=pd.DataFrame)


def check_columns(results: pd.DataFrame, required=REQUIRED_COLUMNS) -> None:
    """Raise DataError naming the first missing column of ``results`` and listing those present."""
    missing = [c for c in required if c not in results.columns]
    if missing:
        raise DataError(
            f"{RESULTS} has no column {missing[0]!r} (missing: {', '.join(missing)}); "
            f"columns present: {', '.join(map(str, results.columns)) or 'none'}"
        )


def order_classes(*labels) -> list[str]:
    """Sieve classes in size order, then any other label in the order first seen."""
    seen = list(dict.fromkeys(str(x) for group in labels for x in group))
    return [c for c in SIZE_CLASSES if c in seen] + [c for c in seen if c not in SIZE_CLASSES]


def load_sweep(sweep_dir: str | Path) -> SweepData:
    """Read a sweep directory's definition and tables (through :class:`crushgen.store.Sweep`; nothing is written).

    Raises
    ------
    DataError
        When the directory does not exist, holds neither ``sweep.json`` nor ``results.parquet``, or
        its results table is damaged or lacks a column the report needs.
    """
    sweep = Sweep(sweep_dir).require()
    notes: list[str] = []
    spec = sweep.spec()
    if spec is None:
        notes.append(f"{SPEC} is missing: the sweep's definition is unknown; classes are those found in {RESULTS}.")
    results, not_crushed = sweep.strength_results()
    if len(not_crushed):
        per_class = not_crushed.groupby("size_class").size()
        notes.append(
            f"{len(not_crushed)} finished crush(es) left out of every statistic: the grain was not crushed (fewer "
            "than loading.stop_broken of its bonds broke before the travel limit; it rolled, toppled or slid "
            "under the platen): " + ", ".join(f"{n} in {c}" for c, n in per_class.items()) + ".")
    if not len(results):
        # nothing finished yet (no file, or a table written from no rows): a report of empty classes
        results = pd.DataFrame({c: pd.Series(dtype=float) for c in REQUIRED_COLUMNS}).astype({"size_class": object})
    check_columns(results)
    failures = sweep.failures()
    labels = (spec or {}).get("sizes", []), results["size_class"].dropna(), failures["size_class"].dropna()
    return SweepData(sweep.root, spec, results, failures, order_classes(*labels), notes, not_crushed)


def resolve_run_dir(root: Path, run_dir) -> RunDir | None:
    """The run of a result row (the store's rule: this sweep's ``runs/<name>`` or its row in a packed
    campaign's runs table, else the directory as recorded)."""
    return Sweep(root).run_dir(run_dir)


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


def fittable(stats: pd.DataFrame) -> pd.DataFrame:
    cols = ["sigma0_mle_mpa", "sigma0_mle_lo_mpa", "sigma0_mle_hi_mpa", "m_mle", "m_mle_lo", "m_mle_hi", "d_mid_mm"]
    values = stats[cols].astype(float)
    ok = np.isfinite(values).all(axis=1) & (values > 0).all(axis=1)
    return stats[ok]


def study_size_effect(ref: pd.DataFrame, kind: str):
    d = np.array([mid_size(c) for c in ref.index])
    return size_effect(d, ref[f"sigma0_{kind}"].to_numpy(), m=ref[f"m_{kind}"].to_numpy())


def fit_size_effects(stats: pd.DataFrame, ref: pd.DataFrame, n_boot: int, seed: int) -> SizeEffectSummary:
    """Power-law fits of σ0 against the class mid-size: ours (with intervals) and the study's two columns."""
    ok = fittable(stats)
    exp, sim = study_size_effect(ref, "exp"), study_size_effect(ref, "sim")
    if len(ok) < 2:
        note = (f"a size effect needs the MLE σ0 of at least 2 size classes, found {len(ok)}"
                f"{' (' + ', '.join(ok.index) + ')' if len(ok) else ''}")
        return SizeEffectSummary(None, exp, sim, list(ok.index), note)
    ours = size_effect(
        ok["d_mid_mm"], ok["sigma0_mle_mpa"], ok[["sigma0_mle_lo_mpa", "sigma0_mle_hi_mpa"]].to_numpy(),
        m=ok["m_mle"], m_ci=ok[["m_mle_lo", "m_mle_hi"]].to_numpy(), n_boot=n_boot, seed=seed,
    )
    return SizeEffectSummary(ours, exp, sim, list(ok.index))


def _mode_of(root: Path, run_dir) -> tuple[str | None, str, RunDir | None, str | None]:
    run = resolve_run_dir(root, run_dir)
    if run is None:
        return None, f"run directory {run_dir} no longer exists", None, None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # truncated tables are reported by the sweep, not here
            mode, _, source = failure_mode(run)
    except (OSError, ValueError, KeyError, IndexError) as exc:
        return None, f"{run.name}: not classified ({exc})", run, None
    return mode, "", run, source


def classify_modes(data: SweepData) -> pd.DataFrame:
    """Failure mode of every result row (None, with a note, where the run directory is gone or unreadable),
    where it came from (``mode_source``: the run's outputs, or the record a light copy keeps) and the run
    it was read from (``run``: a :class:`~crushgen.store.RunDir`)."""
    rows = [_mode_of(data.root, r) for r in data.results["run_dir"]]
    return pd.DataFrame(rows, columns=["mode", "mode_note", "run", "mode_source"], index=data.results.index)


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
    #: the same fit on the class means of σ and x (the study's R² = 0.98 was on few points)
    means: object | None = None
    means_note: str = ""


def strong_shares(results: pd.DataFrame) -> pd.Series:
    """x = p_h/p at the peak per grain (NaN where no bond broke before it; 0 where only weak ones did)."""
    p, ph = results["p_peak"].astype(float), results["p_h_peak"].astype(float)
    return (ph / p).where(p > 0)


def _eq23(sigma: np.ndarray, x: np.ndarray, what: str):
    if len(sigma) < 3:
        return None, f"Eq. 23 needs at least 3 {what} with a bond broken before the peak, found {len(sigma)}"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return eq23_fit(sigma, x), ""
    except ValueError as exc:
        return None, f"Eq. 23 fit failed: {exc}"


def fit_eq23(results: pd.DataFrame) -> Eq23Summary:
    """Eq. 23 fit of σ (MPa) against x = p_h/p at the peak, over every grain that broke a bond before it
    (Ψ = ∞ included as x = 0), and over the class means."""
    x = strong_shares(results)
    keep = np.isfinite(x) & np.isfinite(results["sigma"].astype(float))
    sigma = results.loc[keep, "sigma"].to_numpy(float) / MPA
    fit, note = _eq23(sigma, x[keep].to_numpy(float), "grains")
    means = pd.DataFrame({"sigma": sigma, "x": x[keep].to_numpy(float),
                          "size_class": results.loc[keep, "size_class"].to_numpy()}).groupby("size_class").mean()
    mfit, mnote = _eq23(means["sigma"].to_numpy(), means["x"].to_numpy(), "classes")
    return Eq23Summary(fit, int(keep.sum()), note, mfit, mnote)


# ------------------------------------------------------------ number formatting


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


def diff_text(a, b) -> str:
    return fmt(a - b) if all(np.isfinite([a, b])) else DASH
