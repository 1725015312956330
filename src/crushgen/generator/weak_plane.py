"""A bedding plane of weak bonds: a band through the grain in which every bond is weaker.

Sedimentary and foliated rocks, and basalt with flow banding, split along planes.  The plane goes
through the polyhedron's centre with a uniformly random orientation; a bond whose midpoint lies
within half the band's width of it has its tensile strength and cohesion multiplied by ``factor``.
The weak bonds get bond types of their own (a copy of the type table, strengths scaled), so the
binning of every other bond is untouched.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .bonds import BondTable

STRENGTHS = ("tensile_strength", "cohesion")


def random_normal(rng: np.random.Generator) -> np.ndarray:
    n = rng.normal(size=3)
    return n / np.linalg.norm(n)


def weaken_plane(table: BondTable, x: np.ndarray, centre: np.ndarray, factor: float, width: float,
                 rng: np.random.Generator) -> tuple[BondTable, int]:
    """``table`` with the bonds in the band weakened, and how many they are."""
    normal = random_normal(rng)  # drawn whatever the band holds, so that the stream stays aligned
    if factor == 1.0 or len(table.bonds) == 0:
        return table, 0
    b = table.bonds
    mid = 0.5 * (x[b["id1"].to_numpy() - 1] + x[b["id2"].to_numpy() - 1])
    weak = np.abs((mid - centre) @ normal) < 0.5 * width
    if not weak.any():
        return table, 0
    shift = len(table.types)
    weak_types = table.types.copy()
    weak_types["type"] += shift
    weak_types[list(STRENGTHS)] *= factor
    bonds = b.copy()
    bonds.loc[weak, "type"] += shift
    for col in STRENGTHS:
        bonds.loc[weak, col] *= factor
    return BondTable(bonds, pd.concat([table.types, weak_types], ignore_index=True)), int(weak.sum())
