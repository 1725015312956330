"""Calibrated parameter sets saved as named TOML profiles.

A profile is an ordinary crushgen configuration file (the sections of
``crushgen show-config``) plus a ``[profile]`` block that records where its
numbers came from: the target, the fitted classes, seeds, resolution, engine,
the fitted values with their uncertainty, and the held-out predictions.
``crushgen crush/sweep --profile NAME`` loads it as the base configuration.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import Any

import tomli_w

from ..config import overrides_tree
from ..store import SUMMARY_VERSION, write_text
from .fit import CalibrationResult


def profile_document(result: CalibrationResult, engine: dict[str, str], name: str) -> dict[str, Any]:
    tree = overrides_tree([*result.base_overrides, *(f"{key}={p['value']!r}" for p in result.params.values()
                                                     for key in (p["key"], *p.get("tied_keys", ())))])
    provenance: dict[str, Any] = {
        "name": name,
        "created": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "target": result.target,
        "fit_classes": result.fit_classes,
        "grains_per_class": result.grains,
        "campaign_seed": result.seed,
        "engine": engine.get("version", "?"),
        # where the engine came from (pypi-wheel, PATH, option), never a path of the machine it ran on
        "engine_origin": engine.get("origin", "?"),
        "resolution": result.resolution,
        # which platen's force the strengths were read on (postproc.crush.PEAK_FORCE_MEANING)
        "summary_version": SUMMARY_VERSION,
        "chi2": result.chi2,
        "dof": result.dof,
        "crushes": result.crushes,
        "wall_time_s": round(result.wall_time, 1),  # of the fit itself (cached candidates cost nothing)
        "crush_time_s": round(sum(e.crush_seconds for e in result.evaluations), 1),  # LAMMPS, every candidate
        "fitted": {k: {"value": v["value"], "ci95": v["ci95"], "sd_log": v["sd_log"]} for k, v in result.params.items()},
    }
    if result.predictions:
        provenance["held_out"] = [
            {k: v for k, v in p.items() if k != "sweep_dir" and v is not None} for p in result.predictions
        ]
    return {"profile": provenance, **tree}


def write_profile(result: CalibrationResult, engine: dict[str, str], path: str | Path, name: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, "# crushgen calibrated profile: a configuration file with its provenance in [profile]\n"
               + tomli_w.dumps(profile_document(result, engine, name)))
    return path
