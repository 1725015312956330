"""From a run directory's raw output to the measured quantities of one crush.

* peak force F: the largest force on the fixed (bottom) platen, the load the
  grain transmits to its support (``layout.LOAD_CELL``: the moving platen's
  force also carries a rate-dependent drag; its peak is ``peak_force_top``);
* crushing strength σ = F/d² (the study's Eq. 14), with d the platen gap at
  first contact (``sigma``) and, for comparison, with the nominal sieve size
  (``sigma_nominal``);
* bond-break records joined with the bond table (each broken bond's strength,
  step, platen travel);
* damage ratios up to the peak, as the study defines them: p = broken/total,
  p_w = broken weak/total, p_h = broken strong/total (weak: strength below the
  Weibull scale Φ), Ψ = p_w/p_h; the per-kind fractions (broken weak / weak)
  are reported as ``weak_fraction_broken`` and ``strong_fraction_broken``.
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from ..store import (BOND_TABLE, BREAKS, DONE, SLOWDOWN, SPEEDUP, LOAD_CELL, MANIFEST_KEYS, PARSE_KEYS, PLATEN_TABLE, SPHERES,
                     SUMMARY_VERSION, RunDir, as_run, finite_or_none, was_crushed)
from ..structure import grain_porosity, initial_bond_gaps
from .tables import TruncatedOutput, log_value, read_breaks, read_platen_table

def weak_bonds(bonds: pd.DataFrame, manifest: dict) -> np.ndarray:
    """Which of ``bonds`` (a bond table or break records, with ``tensile_strength``) are weak: the
    study's definition, a strength below the Weibull scale Φ of the run's bond strengths (the
    manifest's ``weak_strong_threshold``, Φ × the strength scale); the others are strong."""
    return (bonds["tensile_strength"] < manifest["weak_strong_threshold"]).to_numpy()


def force_displacement(run_dir: "str | Path | RunDir") -> pd.DataFrame:
    """Platen table of a run: step, time, travel (m), gap (m), F_top, F_bottom (N), broken, ke.

    A packed run's curve comes from its campaign's curves table (when the light copy kept one)."""
    run = as_run(run_dir)
    kept = run.kept_curve()
    return kept if kept is not None else read_platen_table(run.path / PLATEN_TABLE)


def bond_breaks(run_dir: str | Path, manifest: dict | None = None) -> pd.DataFrame:
    """Every broken bond with its strength, the step it broke and the platen travel then."""
    run_dir = Path(run_dir)
    manifest = manifest or RunDir(run_dir).manifest(*PARSE_KEYS)
    breaks = read_breaks(run_dir / BREAKS)
    bonds = pd.read_csv(run_dir / BOND_TABLE)
    joined = breaks.merge(bonds, on=["id1", "id2"], how="left", validate="one_to_one")
    if joined["bond"].isna().any():
        raise ValueError(f"{run_dir}: {int(joined['bond'].isna().sum())} broken bond(s) are not in {BOND_TABLE}")
    deck = manifest["deck"]
    joined["time"] = joined["step"] * deck["dt"]
    joined["travel"] = joined["time"] * deck["speed"]
    joined["weak"] = weak_bonds(joined, manifest)
    return joined


def damage_ratios(breaks: pd.DataFrame, bonds: pd.DataFrame, manifest: dict) -> dict[str, float]:
    """p, p_w, p_h, Ψ of the study for the breaks given (e.g. those before the peak), weak and strong
    as :func:`weak_bonds` tells them apart."""
    total = len(bonds)
    weak_total = int(weak_bonds(bonds, manifest).sum())
    weak = int(weak_bonds(breaks, manifest).sum())
    strong = len(breaks) - weak
    return {
        "broken": len(breaks),
        "p": len(breaks) / total,
        "p_w": weak / total,
        "p_h": strong / total,
        "psi": weak / strong if strong else math.inf if weak else math.nan,
        "weak_fraction_broken": weak / weak_total if weak_total else math.nan,
        "strong_fraction_broken": strong / (total - weak_total) if total > weak_total else math.nan,
    }


def lost_spheres(log_text: str, spheres: int) -> int:
    """Spheres LAMMPS dropped from the box (``thermo_modify lost ignore``), from its last "Loop time" line.

    Spheres and small fragments knocked off the grain fly on (nothing damps a free sphere) until
    they leave the fixed box and are deleted; the bonds a fragment still held vanish from the
    count of intact bonds without being recorded as breaks.
    """
    counts = re.findall(r"^Loop time of .* with (\d+) atoms", log_text, flags=re.MULTILINE)
    return spheres - int(counts[-1]) if counts else 0


def _bonds_that_can_leave(bonds: pd.DataFrame, lost: int) -> int:
    """The most bonds ``lost`` deleted spheres can take with them: their ``lost`` largest bond counts."""
    degree = np.bincount(np.concatenate([bonds["id1"].to_numpy(), bonds["id2"].to_numpy()]))
    return int(np.sort(degree)[::-1][: max(lost, 0)].sum())


def _breaks_agree_with_table(
    run_dir: Path, breaks: pd.DataFrame, table: pd.DataFrame, bonds: pd.DataFrame, lost: int
) -> bool:
    """The break file holds the bonds the platen table counts as broken (else a TruncatedOutput warning).

    Both are written every ``out_every`` steps, so at the table's last step they agree except for
    the last interval's breaks (a run stopped between the two writes) and the bonds taken by
    spheres that flew out of the box (``lost``; the table counts their bonds as gone).  Any
    larger difference means a lost, emptied or cut break file, and damage ratios computed from
    it would be silently wrong.
    """
    counted = int(table["broken"].iloc[-1])
    recorded = int((breaks["step"] <= table["step"].iloc[-1]).sum())
    last_interval = counted - int(table["broken"].iloc[-2]) if len(table) > 1 else counted
    if abs(recorded - counted) <= last_interval + _bonds_that_can_leave(bonds, lost):
        return True
    warnings.warn(
        f"{run_dir}: {BREAKS} records {recorded} broken bonds up to step {int(table['step'].iloc[-1])} "
        f"but {PLATEN_TABLE} counts {counted} ({lost} spheres left the box): the break file is "
        f"incomplete or lost, so the damage ratios (p, p_w, p_h, psi) and broken counts are not trustworthy",
        TruncatedOutput,
        stacklevel=3,
    )
    return False


def _structure(run_dir: Path, grain: dict, bonds: pd.DataFrame) -> dict:
    """Porosity after the radius shrink and the bonded pairs' initial gaps, from the run's own tables
    (so an older run directory, whose manifest holds only the packing's porosity, gives them too)."""
    radii = pd.read_csv(run_dir / SPHERES).set_index("id")["radius"]
    gaps = initial_bond_gaps(bonds["length"], radii.loc[bonds["id1"]].to_numpy(), radii.loc[bonds["id2"]].to_numpy())
    return {
        "porosity": grain_porosity(radii.to_numpy(), grain["polyhedron_volume"]),
        # manifests before the shrink was accounted for call the packing's value "porosity"
        "packing_porosity": grain.get("packing_porosity", grain["porosity"]),
        "bond_gap_mean": float(gaps.mean()) if len(gaps) else 0.0,
    }


def speed_changes(log_text: str) -> tuple[int | None, int]:
    """The step at which the platen first sped up after the peak (loading.post_peak_speedup; None if it
    never did), and how often it slowed down again for a second peak."""
    first, slowdowns = None, 0
    for line in log_text.splitlines():
        if line.startswith(SPEEDUP + " step ") and first is None:
            first = int(line.split()[2])
        elif line.startswith(SLOWDOWN + " step "):
            slowdowns += 1
    return first, slowdowns


def summarise(run_dir: str | Path) -> dict:
    """The result row of one crush (a halted run yields what it has, with ``complete = False``).

    A platen table cut mid-row, or a break file that disagrees with the platen table's count of
    broken bonds (lost, emptied, cut), gives a ``TruncatedOutput`` warning and ``complete = False``:
    never a silently wrong peak or damage ratio.
    """
    run = RunDir(run_dir)
    run_dir = run.path
    manifest = run.manifest(*MANIFEST_KEYS)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = force_displacement(run_dir)
    for w in caught:  # shown to the caller, and a cut table is never a complete result
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    table_cut = any(issubclass(w.category, TruncatedOutput) for w in caught)
    if table.empty:
        raise ValueError(f"{run_dir}: the platen table has no rows")
    bonds = pd.read_csv(run_dir / BOND_TABLE)
    breaks = bond_breaks(run_dir, manifest)
    i_peak = int(table[LOAD_CELL].to_numpy().argmax())
    peak = table.iloc[i_peak]
    at_peak = damage_ratios(breaks[breaks["step"] <= peak["step"]], bonds, manifest)
    at_end = damage_ratios(breaks, bonds, manifest)
    gap0 = manifest["deck"]["gap0"]
    d_nominal = manifest["grain"]["sieve_size"]
    log_text = run.log_text()
    complete = DONE in log_text and not table_cut
    if DONE not in log_text:
        warnings.warn(f"{run_dir}: the run did not finish; results cover the part that ran", stacklevel=2)
    lost = lost_spheres(log_text, manifest["grain"]["spheres"])
    if not _breaks_agree_with_table(run_dir, breaks, table, bonds, lost):
        complete = False
    row = {
        "run_dir": str(run_dir),
        "digest": manifest["digest"],
        "seed": manifest["seed"],
        "size_class": manifest["size_class"],
        "d_nominal": d_nominal,
        "d_gap": gap0,
        "spheres": manifest["grain"]["spheres"],
        "bonds": manifest["grain"]["bonds"],
        **_structure(run_dir, manifest["grain"], bonds),
        "coordination": manifest["grain"]["coordination"],
        "summary_version": SUMMARY_VERSION,
        "peak_force": float(peak[LOAD_CELL]),
        "peak_force_top": float(table["F_top"].max()),
        # quasi-static indicator: the support carries the load the moving platen applies
        "bottom_top_at_peak": float(peak["F_bottom"] / peak["F_top"]) if peak["F_top"] > 0 else None,
        "ke_at_peak": float(peak["ke"]),
        "travel_at_peak": float(peak["travel"]),
        "step_at_peak": int(peak["step"]),
        "steps": int(table["step"].iloc[-1]),
        "final_travel": float(table["travel"].iloc[-1]),
        "sigma": float(peak[LOAD_CELL]) / gap0**2,
        "sigma_nominal": float(peak[LOAD_CELL]) / d_nominal**2,
        "complete": complete,
        "lost_spheres": lost,
        "lammps_wall_time": log_value(log_text, "Total wall time:"),
    }
    row["speedup_step"], row["slowdowns"] = speed_changes(log_text)
    row.update({f"{k}_peak": finite_or_none(v) for k, v in at_peak.items()})
    row.update({f"{k}_end": finite_or_none(v) for k, v in at_end.items()})
    row["broken_peak"] = int(at_peak["broken"])
    row["broken_end"] = int(at_end["broken"])
    row["crushed"] = was_crushed(row["broken_end"], manifest["config"]["loading"]["stop_broken"], len(bonds))
    return row
