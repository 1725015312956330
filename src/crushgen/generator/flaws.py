"""Pre-existing flaws: penny-shaped microcracks that cut the bonds crossing them.

Laboratory grains hold microcracks from blasting, crushing and weathering; the
number in a grain grows with its volume, which is the classic origin of the
size effect (weakest link).  Cracks are a Poisson process of ``density`` per m3
inside the polyhedron, with uniformly random orientation and radius ``radius``;
a bond whose centre line pierces a crack disc is missing from the start.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .geometry import Polyhedron

#: rejection-sampling rounds for crack centres before giving up (a convex grain fills a good share of its box)
MAX_ROUNDS = 200


def crack_centres(poly: Polyhedron, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` points uniform inside ``poly``."""
    lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
    found = np.empty((0, 3))
    for _ in range(MAX_ROUNDS):
        if len(found) >= count:
            break
        trial = rng.uniform(lo, hi, size=(max(2 * count, 16), 3))
        found = np.vstack([found, trial[poly.signed_distance(trial) <= 0]])
    else:
        raise RuntimeError(f"could not place {count} crack centres inside the grain")
    return found[:count]


def cut_bonds(x: np.ndarray, pairs: np.ndarray, poly: Polyhedron, density: float, radius: float,
              rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """Mask of the bonds (rows of ``pairs``) cut by cracks, and the number of cracks drawn."""
    cut = np.zeros(len(pairs), dtype=bool)
    count = int(rng.poisson(density * poly.volume)) if density > 0 else 0
    if count == 0 or len(pairs) == 0:
        return cut, count
    centres = crack_centres(poly, count, rng)
    normals = rng.normal(size=(count, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    p, q = x[pairs[:, 0]], x[pairs[:, 1]]
    half = 0.5 * np.linalg.norm(q - p, axis=1).max()
    near = cKDTree(0.5 * (p + q)).query_ball_point(centres, radius + half)
    for c, n, idx in zip(centres, normals, near):
        if not idx:
            continue
        idx = np.asarray(idx)
        sp, sq = (p[idx] - c) @ n, (q[idx] - c) @ n
        crosses = sp * sq < 0
        t = np.where(crosses, sp / np.where(crosses, sp - sq, 1.0), 0.0)
        hit = p[idx] + t[:, None] * (q[idx] - p[idx])
        cut[idx[crosses & (np.linalg.norm(hit - c, axis=1) < radius)]] = True
    return cut, count
