"""Shared fixtures: small real grains and real LAMMPS crushes (a few hundred spheres, seconds each)."""

from __future__ import annotations

import pytest

from crushgen.config import CrushConfig, load_config
from crushgen.generator.deck import render
from crushgen.runs.engine import find_engine
from crushgen.runs.launch import run_lammps

#: A small, strong grain: 250 spheres of the 6-9 mm class, bond strengths x20
#: (about the calibration factor the study's parameters need in LAMMPS), so
#: that the curve shows a clear peak within a few seconds of LAMMPS.
SMALL = [
    'grain.size_class="6-9"',
    "packing.spheres=250",
    "bonds.strength_scale=20",
]


def small_config(*extra: str, seed: int = 7) -> CrushConfig:
    return load_config(overrides=[f"seed={seed}", *SMALL, *extra])


@pytest.fixture(scope="session")
def engine():
    return find_engine()


@pytest.fixture(scope="session")
def small_crush(tmp_path_factory, engine):
    """One real crush of the small grain: (run directory, result row)."""
    root = tmp_path_factory.mktemp("small_crush")
    run_dir = render(small_config(), root)
    return run_dir, run_lammps(run_dir, engine)
