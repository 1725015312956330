"""Per-grain laboratory data, as researchers keep it: one CSV row per crushed grain.

Columns: ``size_class`` (a sieve class of the study) and the strength as ``sigma_mpa``, ``sigma``
(Pa) or ``peak_force_n`` with ``d_mm`` (σ = F/d²); optionally ``mode`` (I, II, III), the platen
travel at the peak force, ``travel_at_peak_mm`` (or ``travel_at_peak`` in m), and the post-peak
drop ``post_peak_drop``: the share of the peak force lost within a travel of 10 % of the travel at
the peak after it (0 to 1; what :func:`crushgen.analysis.modes.curve_features` measures on a curve).  A column the
laboratory lacks is left out, never imputed; a bad value is refused naming its line.  Both the
calibration and the diagnosis read laboratory files through :func:`read_grains_csv`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..config import SIZE_CLASSES
from ..errors import DataError

MPA = 1e6
MODES = ("I", "II", "III")
GRAIN_STRENGTH_COLUMNS = ("sigma_mpa", "sigma", "peak_force_n + d_mm")
#: the optional column of the post-peak drop (share of the peak force)
DROP_COLUMN = "post_peak_drop"


def grains_from_frame(df: pd.DataFrame, where: str) -> pd.DataFrame:
    if "size_class" not in df:
        raise DataError(f"{where}: no column 'size_class'; present: {', '.join(map(str, df.columns))}")
    number = lambda col: pd.to_numeric(df[col], errors="coerce").astype(float)  # noqa: E731 - text is NaN, refused below
    if "sigma" in df:
        sigma = number("sigma")
    elif "sigma_mpa" in df:
        sigma = number("sigma_mpa") * MPA
    elif {"peak_force_n", "d_mm"} <= set(df.columns):
        sigma = number("peak_force_n") / (number("d_mm") * 1e-3) ** 2
    else:
        raise DataError(
            f"{where}: no strength column; give one of {', '.join(GRAIN_STRENGTH_COLUMNS)} "
            f"(present: {', '.join(map(str, df.columns))})"
        )
    out = pd.DataFrame({"size_class": df["size_class"].astype(str), "sigma": sigma})
    bad = ~out["size_class"].isin(SIZE_CLASSES)
    if bad.any():
        raise DataError(f"{where}: {_row(bad)}: unknown size_class {out.loc[bad, 'size_class'].iloc[0]!r}; "
                        f"valid: {', '.join(SIZE_CLASSES)}")
    bad = ~(np.isfinite(out["sigma"]) & (out["sigma"] > 0))
    if bad.any():
        raise DataError(f"{where}: {_row(bad)}: the strength is not a finite number > 0; every strength must be")
    if "mode" in df:
        modes = df["mode"].astype("string").str.strip()
        wrong = modes.notna() & ~modes.isin(MODES)
        if wrong.any():
            raise DataError(f"{where}: {_row(wrong)}: mode {modes[wrong].iloc[0]!r}; valid: {', '.join(MODES)} or empty")
        out["mode"] = modes.astype(object).where(modes.notna(), None)
    # optional: the platen travel at the peak force, as a laboratory records it (mm), or in m
    column = next((c for c in ("travel_at_peak_mm", "travel_at_peak") if c in df), None)
    if column is not None:
        travel = pd.to_numeric(df[column], errors="coerce")
        bad = df[column].notna() & ~(np.isfinite(travel) & (travel > 0))
        if bad.any():
            raise DataError(f"{where}: {_row(bad)}: {column} {str(df[column][bad].iloc[0])!r}; "
                            f"valid: a finite number of {'mm' if column.endswith('_mm') else 'm'} > 0, or empty")
        out["travel_at_peak"] = travel * (1e-3 if column.endswith("_mm") else 1.0)
    if DROP_COLUMN in df:
        drop = pd.to_numeric(df[DROP_COLUMN], errors="coerce")
        bad = df[DROP_COLUMN].notna() & ~((drop >= 0) & (drop <= 1))
        if bad.any():
            raise DataError(f"{where}: {_row(bad)}: {DROP_COLUMN} {str(df[DROP_COLUMN][bad].iloc[0])!r}; "
                            "valid: a share of the peak force from 0 to 1, or empty")
        out[DROP_COLUMN] = drop.astype(float)
    return out


def _row(mask: pd.Series) -> str:
    """The first offending row as a reader of the CSV counts it (the header is line 1)."""
    return f"line {int(np.flatnonzero(mask.to_numpy())[0]) + 2}"


#: fewest grains of a class a Weibull fit (and so a comparison) can use
MIN_GRAINS = 3


def check_class_sizes(grains: pd.DataFrame, where: str) -> None:
    counts = grains["size_class"].value_counts()
    few = counts[counts < MIN_GRAINS]
    if len(few):
        raise DataError(f"{where}: class {few.index[0]} has {int(few.iloc[0])} grain(s); a Weibull fit needs at least "
                        f"{MIN_GRAINS} (leave the class out or add grains)")


def read_grains_csv(path: str | Path) -> pd.DataFrame:
    """A per-grain laboratory CSV as ``size_class, sigma`` (Pa) and, when given, ``mode``,
    ``travel_at_peak`` (m) and ``post_peak_drop``; classes of fewer than 3 grains are refused."""
    try:
        df = pd.read_csv(path, dtype={"size_class": str})
    except (OSError, ValueError) as exc:
        raise DataError(f"{path}: not a readable CSV ({exc})", Path(path)) from None
    grains = grains_from_frame(df, str(path))
    check_class_sizes(grains, str(path))
    return grains
