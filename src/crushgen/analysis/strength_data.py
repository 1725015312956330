"""Crushing-strength data of a laboratory or a simulation: the one loader calibration and diagnosis share.

Researchers hold their data in one of two forms, and both are accepted:

* per grain: a CSV with ``size_class`` and the strength as ``sigma_mpa``,
  ``sigma`` (Pa) or ``peak_force_n`` with ``d_mm`` (σ = F/d²); optionally
  ``mode`` (I, II, III), ``d_mm``, ``travel_at_peak_mm`` (the platen travel at the peak
  force) and ``post_peak_drop`` (share of the peak force lost just after it); at least 3 grains
  per class;
* per class, as published: ``size_class, sigma0_mpa, m, n``.

A crushgen sweep directory and a shipped study's Table 3 (``qiu2023``) load
into the same object.  Uncertainty comes from resampling: grains with
replacement within each class, or, for summaries, a parametric bootstrap that
draws ``n`` strengths from the published Weibull law.  A crushgen sweep read with
``modes=True`` classifies every run's failure mode and measures its post-peak drop from its curve.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..studies.lab import DROP_COLUMN, MPA, grains_from_frame, read_grains_csv
from ..config import SIZE_CLASSES
from ..errors import DataError, MissingData
from ..store import RESULTS, RunDir, Sweep, summary_version
from ..studies import STUDIES, weibull_rows

SUMMARY_COLUMNS = ("size_class", "sigma0_mpa", "m", "n")


@dataclass(frozen=True)
class StrengthData:
    """Strengths of one side of the comparison.

    Exactly one of ``grains`` (columns size_class, sigma [Pa], optional mode)
    and ``summary`` (columns size_class, sigma0 [Pa], m, n) is set.
    """

    name: str
    source: str
    grains: pd.DataFrame | None = None
    summary: pd.DataFrame | None = None
    #: how a crushgen campaign's strengths were summarised (postproc.crush.SUMMARY_VERSION); None for lab data
    summary_version: int | None = None
    #: how a summary's σ0 and m were estimated: "mle", or "rank" (least squares on Ps = i/N, the study's)
    estimator: str = "mle"
    #: a campaign's crushes left out because the grain was not crushed (it reached the travel limit intact)
    not_crushed: int = 0

    @property
    def classes(self) -> list[str]:
        table = self.grains if self.grains is not None else self.summary
        present = set(table["size_class"])
        return [c for c in SIZE_CLASSES if c in present]

    @property
    def has_modes(self) -> bool:
        return self.grains is not None and "mode" in self.grains and self.grains["mode"].notna().any()

    @property
    def has_drops(self) -> bool:
        return self.grains is not None and DROP_COLUMN in self.grains and self.grains[DROP_COLUMN].notna().any()

    @property
    def has_failure_records(self) -> bool:
        """Modes or post-peak drops recorded: what a simulation read with its modes is compared on."""
        return self.has_modes or self.has_drops

    def n(self, size: str) -> int:
        if self.grains is not None:
            return int((self.grains["size_class"] == size).sum())
        return int(self.summary.loc[self.summary["size_class"] == size, "n"].iloc[0])

    def strengths(self, size: str) -> np.ndarray:
        if self.grains is None:
            raise ValueError(f"{self.name}: only class summaries, no per-grain strengths")
        return self.grains.loc[self.grains["size_class"] == size, "sigma"].to_numpy(float)

    def travel(self, size: str) -> np.ndarray | None:
        """Platen travel at the peak force (m) of each grain of ``size`` (NaN where not recorded), or None."""
        if self.grains is None or "travel_at_peak" not in self.grains:
            return None
        return self.grains.loc[self.grains["size_class"] == size, "travel_at_peak"].to_numpy(float)

    def post_peak_drop(self, size: str) -> np.ndarray | None:
        """Post-peak drop (share of the peak force) of each grain of ``size`` (NaN where not recorded), or None."""
        if self.grains is None or DROP_COLUMN not in self.grains:
            return None
        return self.grains.loc[self.grains["size_class"] == size, DROP_COLUMN].to_numpy(float)

    def modes(self, size: str) -> np.ndarray:
        return self.grains.loc[self.grains["size_class"] == size, "mode"].to_numpy(object)

    def resample(self, size: str, n_boot: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray | None]:
        """(n_boot, n) strengths of bootstrap replicates and, for grains, the resampled indices."""
        if self.grains is not None:
            x = self.strengths(size)
            idx = rng.integers(0, len(x), size=(n_boot, len(x)))
            return x[idx], idx
        row = self.summary.loc[self.summary["size_class"] == size].iloc[0]
        draws = row.sigma0 * rng.weibull(row.m, size=(n_boot, int(row.n)))
        return draws, None


def from_csv(path: str | Path) -> StrengthData:
    """Per-grain or per-class laboratory data (see the module docstring for the columns)."""
    df = pd.read_csv(path, dtype={"size_class": str})
    where = str(path)
    if set(SUMMARY_COLUMNS) <= set(df.columns):
        summary = pd.DataFrame({
            "size_class": df["size_class"], "sigma0": df["sigma0_mpa"].astype(float) * MPA,
            "m": df["m"].astype(float), "n": df["n"].astype(int),
        })
        if (summary[["sigma0", "m", "n"]] <= 0).any().any():
            raise ValueError(f"{where}: sigma0_mpa, m and n must be positive")
        return StrengthData(Path(path).stem, f"per-class summary {where}", summary=summary)
    return StrengthData(Path(path).stem, f"per-grain CSV {where}", grains=read_grains_csv(path))


def from_study(name: str, source: str = "experiment") -> StrengthData:
    """A shipped study's Weibull table (its Table 3) as per-class summaries."""
    rows = weibull_rows(name, source)
    summary = pd.DataFrame({
        "size_class": rows["size_class"], "sigma0": rows["sigma0_mpa"] * MPA, "m": rows["m"], "n": rows["n"],
    })
    # the study fitted its Weibull plots (Eq. 17) by least squares on Ps = i/N (Eq. 16)
    return StrengthData(name, f"{name} Table 3 ({source})", summary=summary, estimator="rank")


def from_sweep(root: str | Path, modes: bool = False) -> StrengthData:
    """A crushgen campaign: the results table of a sweep directory (failure modes classified and
    post-peak drops measured when asked; that reads every run's curve and fragments)."""
    sweep = Sweep(root).require()
    root, path = sweep.root, sweep.results_path
    if not path.exists():
        raise MissingData(f"{root}: no {RESULTS}; no crush of this sweep has finished", root)
    table, left_out = sweep.strength_results()
    if not len(table):
        raise MissingData(f"{root}: none of its {len(left_out)} finished crushes crushed its grain", root)
    grains = grains_from_frame(table, str(path))
    if "travel_at_peak" in table:  # m, as the simulation records it
        grains["travel_at_peak"] = table["travel_at_peak"].astype(float).to_numpy()
    if "grain_index" in table:
        grains["grain_index"] = table["grain_index"].to_numpy()
    if modes:
        from .modes import failure_mode

        classified = [failure_mode(_run_path(sweep, d)) for d in table["run_dir"]]
        grains["mode"] = [mode for mode, _, _ in classified]
        grains[DROP_COLUMN] = [float(features["post_peak_drop"]) for _, features, _ in classified]
    source = f"crushgen sweep {root}"
    if len(left_out):
        source += f" ({len(left_out)} crushes left out: the grain was not crushed)"
    return StrengthData(root.name, source, grains=grains, summary_version=summary_version(table, str(path)),
                        not_crushed=len(left_out))


def _run_path(sweep: Sweep, recorded) -> RunDir:
    run = sweep.run_dir(recorded)
    if run is None:
        raise DataError(f"{sweep.results_path}: run directory {recorded!r} is not at hand; failure modes need it "
                        "(or its light copy's failure-mode record)")
    return run


def load_data(spec: str | Path, modes: bool = False) -> StrengthData:
    """``qiu2023`` (experiment), ``qiu2023:simulation``, a CSV, or a sweep directory."""
    text = str(spec)
    name, _, source = text.partition(":")
    if name in STUDIES:
        return from_study(name, source or "experiment")
    path = Path(text)
    if path.is_dir():
        return from_sweep(path, modes=modes)
    if path.suffix == ".csv" and path.exists():
        return from_csv(path)
    raise ValueError(f"{text!r}: not a study ({', '.join(STUDIES)}), a CSV file or a sweep directory")
