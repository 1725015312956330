"""Signatures: how each effect moves every class's statistics, measured with common random numbers.

For every probe θ of an effect, the baseline campaign is run again on its own
first ``grains`` grains (same seeds, so the same shapes, packings and bond
draws) with the effect switched on.  The signature is the paired difference
of each fit statistic, effect minus baseline, with a paired bootstrap over
grains for its standard error: the noise of the grains cancels, the effect
remains.
"""

from __future__ import annotations

from dataclasses import asdict, replace
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import DataError
from ..runs.sweep import SweepSpec, run_sweep
from ..store import SPEC, Sweep, check_same_measure, summary_version, write_json, write_parquet
from .effects import Effect
from ..studies.lab import DROP_COLUMN, MODES
from ..analysis.strength_data import from_sweep
from .stats import FIT_STATS, MODE_STATS, OPTIONAL_FIT_STATS, row_statistics, unbiased

SIGNATURES = "signatures.parquet"
#: how the signatures were measured: baseline, grains, effects, probes (the further ones too)
SIGNATURE_RECORD = "signatures.json"


def load_spec(sweep_dir: str | Path) -> SweepSpec:
    """The definition of the campaign in ``sweep_dir``."""
    sweep = Sweep(sweep_dir).require()
    spec = sweep.spec()
    if spec is None:
        raise DataError(f"{sweep_dir}: no {SPEC}; the campaign's definition is unknown", sweep.root)
    return SweepSpec.from_dict(spec, str(sweep.root / SPEC))


def base_config(spec: SweepSpec):
    """The configuration every grain of ``spec`` shares (class and seed aside)."""
    return spec.base_config()


def effect_spec(spec: SweepSpec, effect: Effect, theta: float, grains: int | None = None,
                seed: int | None = None) -> SweepSpec:
    """``spec`` with ``effect`` at ``theta`` (and optionally fewer grains or other seeds)."""
    extra = effect.settings(theta, base_config(spec))
    return replace(spec, overrides=[*spec.overrides, *extra], grains=grains or spec.grains,
                   seed=spec.seed if seed is None else seed)


def _paired(base: pd.DataFrame, probe: pd.DataFrame, size: str, n_boot: int, rng) -> dict[str, tuple[float, float]]:
    """Paired difference (probe - base) of each fit statistic in ``size`` and its bootstrap se.

    ln travel (the mean ln of the platen travel at the peak), the post-peak drop and the fractions of
    modes I and III are among them when both campaigns record them for every common grain.
    """
    b = base[base["size_class"] == size].set_index("grain_index")
    p = probe[probe["size_class"] == size].set_index("grain_index")
    common = b.index.intersection(p.index)
    if len(common) < 3:
        raise RuntimeError(f"class {size}: only {len(common)} grains crushed in both baseline and probe")
    xb, xp = b.loc[common, "sigma"].to_numpy(float), p.loc[common, "sigma"].to_numpy(float)
    idx = rng.integers(0, len(common), size=(n_boot, len(common)))
    # in the gap map's units: Weibull statistics bias-corrected at this n (it scales the shifts of 1/m)
    n = len(common)
    point_b, point_p = unbiased(row_statistics(xb[None, :]), n), unbiased(row_statistics(xp[None, :]), n)
    reps_b, reps_p = unbiased(row_statistics(xb[idx]), n), unbiased(row_statistics(xp[idx]), n)
    for key, (vb, vp) in _per_grain(b.loc[common], p.loc[common]).items():
        if np.isfinite(vb).all() and np.isfinite(vp).all():
            point_b[key], point_p[key] = vb.mean()[None], vp.mean()[None]
            reps_b[key], reps_p[key] = vb[idx].mean(axis=1), vp[idx].mean(axis=1)
    inflate = np.sqrt(n / (n - 1))  # the bootstrap's small-sample shortfall, as in the gap map
    # a resample that drew one grain over and over has no Weibull modulus (m → ∞): leave it out
    return {s: (float(point_p[s][0] - point_b[s][0]), float(np.nanstd(reps_p[s] - reps_b[s], ddof=1)) * inflate)
            for s in (*FIT_STATS, *OPTIONAL_FIT_STATS) if s in point_b}


def _per_grain(b: pd.DataFrame, p: pd.DataFrame) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The per-grain values behind the optional statistics both tables hold (baseline, probe)."""
    out = {}
    if "travel_at_peak" in b and "travel_at_peak" in p:
        out["ln_travel"] = (np.log(b["travel_at_peak"].to_numpy(float)), np.log(p["travel_at_peak"].to_numpy(float)))
    if DROP_COLUMN in b and DROP_COLUMN in p:
        out[DROP_COLUMN] = (b[DROP_COLUMN].to_numpy(float), p[DROP_COLUMN].to_numpy(float))
    if "mode" in b and "mode" in p and b["mode"].notna().all() and p["mode"].notna().all():
        for mode, key in zip(MODES, MODE_STATS):
            if key in OPTIONAL_FIT_STATS:
                out[key] = ((b["mode"] == mode).to_numpy(float), (p["mode"] == mode).to_numpy(float))
    return out


def _grain_table(sweep_dir: str | Path, modes: bool) -> tuple[pd.DataFrame, int]:
    """A campaign's per-grain table and its summary version: its results, or with ``modes`` also
    each run's failure mode and post-peak drop (read from its curve and fragments)."""
    if not modes:
        results = Sweep(sweep_dir).require().strength_results()[0]
        return results, summary_version(results)
    data = from_sweep(sweep_dir, modes=True)
    return data.grains, data.summary_version


def measure_signatures(baseline_dir: str | Path, effects: list[Effect], root: str | Path, grains: int = 20,
                       workers: int = 2, n_boot: int = 500, seed: int = 0, probes: str = "all",
                       further: dict[str, list[float]] | None = None, modes: bool = False,
                       **sweep_kw) -> pd.DataFrame:
    """Run (or resume) the probes of ``effects`` on the baseline's first ``grains`` grains.

    ``probes="first"`` measures only each effect's first probe (half the cost for
    two-sided effects; the other side is then a linear extrapolation).  ``further``
    adds probes per effect name (a fit that ended on the edge of the measured range).  ``modes``
    also measures the shifts of the post-peak drop and of the fractions of modes I and III (every
    run's curve and fragments are read; the laboratory must record modes for them to be fitted).

    Returns one row per effect, probe θ, class and statistic: ``delta`` (probe
    minus baseline) and its ``se``; the table is also written to
    ``root/signatures.parquet``.
    """
    root = Path(root)
    spec = load_spec(baseline_dir)
    grains = min(grains, spec.grains)
    baseline, version = _grain_table(baseline_dir, modes)
    baseline = baseline[baseline["grain_index"] < grains]
    rng = np.random.default_rng(seed)
    # at a fixed sphere count every class is the same grain scaled: an effect with no length scale of
    # its own then shifts every class's statistics alike, and its signature may be pooled over classes
    pk = spec.base_config().packing
    scale_free = pk.resolution.value == "count" and pk.volume_exponent == 0
    rows = []
    for effect in effects:
        thetas = sorted({*effect.measured_probes(probes), *(further or {}).get(effect.name, [])}, key=abs)
        for theta in thetas:
            sweep_dir = root / "probes" / f"{effect.name}@{theta:g}"
            run_sweep(sweep_dir, effect_spec(spec, effect, theta, grains), workers=workers, **sweep_kw)
            probe, probe_version = _grain_table(sweep_dir, modes)
            check_same_measure(version, probe_version, f"baseline {baseline_dir}", f"probe {sweep_dir}")
            for size in spec.sizes:
                for stat, (delta, se) in _paired(baseline, probe, size, n_boot, rng).items():
                    rows.append({"effect": effect.name, "theta": theta, "size_class": size, "statistic": stat,
                                 "delta": delta, "se": se, "grains": grains, "sweep_dir": str(sweep_dir),
                                 "scale_free": scale_free})
    table = pd.DataFrame(rows)
    root.mkdir(parents=True, exist_ok=True)
    write_parquet(root / SIGNATURES, table)
    write_json(root / SIGNATURE_RECORD,
               {"baseline": str(baseline_dir), "grains": grains, "effects": [e.name for e in effects], "probes": probes,
                "further_probes": further or {}, "modes": modes,
                "baseline_spec": asdict(spec)})
    return table


def signature_summary(table: pd.DataFrame) -> pd.DataFrame:
    """What each effect moves: per effect, probe and statistic, the inverse-variance mean shift over the
    classes, its se and z, and the classes where the shift alone is significant (|z| > 2).

    One row per (effect, theta, statistic): ``delta``, ``se``, ``z``, ``moves`` ("yes" when |z| > 2,
    "no" otherwise) and ``classes`` (the classes of |Δ/se| > 2).  Read it as the signature table of the
    effect library at the baseline it was measured on (``signatures.json`` names it).
    """
    rows = []
    for (effect, theta, stat), grp in table.groupby(["effect", "theta", "statistic"], sort=False):
        se = grp["se"].to_numpy(float)
        d = grp["delta"].to_numpy(float)
        ok = np.isfinite(se) & (se > 0) & np.isfinite(d)
        if not ok.any():
            continue
        w = 1.0 / se[ok] ** 2
        mean, err = float(np.sum(w * d[ok]) / w.sum()), float(1.0 / np.sqrt(w.sum()))
        strong = grp.loc[ok & (np.abs(d / np.where(ok, se, 1.0)) > 2), "size_class"]
        rows.append({"effect": effect, "theta": float(theta), "statistic": stat, "delta": mean, "se": err,
                     "z": mean / err, "moves": "yes" if abs(mean / err) > 2 else "no",
                     "classes": ", ".join(strong) or "–"})
    return pd.DataFrame(rows)


def signature_markdown(table: pd.DataFrame) -> str:
    """:func:`signature_summary` as a Markdown table: one row per effect and probe, one column per
    statistic, each cell the mean shift and its z, in bold where the effect moves the statistic."""
    summary = signature_summary(table)
    if summary.empty:
        return "(no signature measured)"
    stats = list(dict.fromkeys(summary["statistic"]))
    lines = ["| effect | θ | " + " | ".join(stats) + " |", "|---|---|" + "---|" * len(stats)]
    for (effect, theta), grp in summary.groupby(["effect", "theta"], sort=False):
        cells = grp.set_index("statistic")
        row = []
        for stat in stats:
            if stat not in cells.index:
                row.append("–")
                continue
            c = cells.loc[stat]
            text = f"{c['delta']:+.3g} (z {c['z']:+.1f})"
            row.append(f"**{text}**" if c["moves"] == "yes" else text)
        lines.append(f"| {effect} | {theta:g} | " + " | ".join(row) + " |")
    return "\n".join(lines)
