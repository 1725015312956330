"""Dense packing of polydisperse spheres inside a convex polyhedron.

The PFC-style approach of the study: place spheres at random inside the
boundary walls, then relax their overlaps until the assembly is in
equilibrium.  Here the relaxation is geometric (each overlapping pair is
pushed apart along its normal, each sphere crossing a face is pushed back
inside) and fully vectorised over KD-tree pair lists, so 10,000 spheres pack in
seconds.  Radii grow from 80 % to their final size during the first sweeps
(radius expansion), which avoids jamming at a low density.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..config import PackingConfig, Resolution
from .geometry import Polyhedron


@dataclass(frozen=True)
class Packing:
    positions: np.ndarray  # (n, 3) m
    radii: np.ndarray  # (n,) m
    iterations: int
    max_overlap: float  # largest pair overlap / smaller radius after relaxation
    volume: float  # polyhedron volume, m3

    @property
    def porosity(self) -> float:
        """1 - solid volume / polyhedron volume (overlaps ignored, they are < 1 %)."""
        return 1.0 - float((4.0 / 3.0 * np.pi * self.radii**3).sum()) / self.volume


def sphere_count_and_radius(cfg: PackingConfig, volume: float) -> tuple[int, float]:
    """Number of spheres and mean radius giving ``cfg.solid_fraction`` in ``volume``."""
    mean_cube = 1.0 + cfg.radius_spread**2  # E[u^3] for u uniform in [1-s, 1+s]
    if cfg.resolution is Resolution.count:
        n = cfg.spheres
        r = (3.0 * cfg.solid_fraction * volume / (4.0 * np.pi * n * mean_cube)) ** (1.0 / 3.0)
    else:
        r = cfg.sphere_radius
        n = int(round(cfg.solid_fraction * volume / (4.0 / 3.0 * np.pi * r**3 * mean_cube)))
    return n, float(r)


def _random_inside(poly: Polyhedron, radii: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Uniform random centres with each sphere wholly inside ``poly`` (rejection sampling)."""
    lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
    out = np.empty((len(radii), 3))
    todo = np.arange(len(radii))
    while len(todo):
        cand = rng.uniform(lo, hi, size=(len(todo), 3))
        ok = poly.signed_distance(cand) <= -radii[todo]
        out[todo[ok]] = cand[ok]
        todo = todo[~ok]
    return out


def _push_pairs(x: np.ndarray, r: np.ndarray, tree_radius: float) -> tuple[np.ndarray, float]:
    pairs = cKDTree(x).query_pairs(tree_radius, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros_like(x), 0.0
    i, j = pairs[:, 0], pairs[:, 1]
    dvec = x[j] - x[i]
    dist = np.linalg.norm(dvec, axis=1)
    overlap = r[i] + r[j] - dist
    hit = overlap > 0
    if not hit.any():
        return np.zeros_like(x), 0.0
    i, j, dvec, dist, overlap = i[hit], j[hit], dvec[hit], dist[hit], overlap[hit]
    n = dvec / np.maximum(dist, 1e-30)[:, None]
    push = 0.5 * overlap[:, None] * n
    disp = np.zeros_like(x)
    for k in range(3):
        disp[:, k] -= np.bincount(i, push[:, k], len(x))
        disp[:, k] += np.bincount(j, push[:, k], len(x))
    worst = float((overlap / np.minimum(r[i], r[j])).max())
    return disp, worst


def _push_walls(x: np.ndarray, r: np.ndarray, poly: Polyhedron) -> np.ndarray:
    s = x @ poly.normals.T + poly.offsets[None, :] + r[:, None]  # > 0: crosses face
    s = np.clip(s, 0.0, None)
    return -(s @ poly.normals)


def pack_spheres(poly: Polyhedron, cfg: PackingConfig, rng: np.random.Generator) -> Packing:
    """Fill ``poly`` with spheres and relax their overlaps below ``cfg.max_overlap``."""
    volume = poly.volume
    n, r_mean = sphere_count_and_radius(cfg, volume)
    if n < 50:
        raise ValueError(
            f"packing would hold only {n} spheres (fewer than 50): lower packing.sphere_radius "
            f"or use packing.resolution = 'count'"
        )
    final = r_mean * rng.uniform(1 - cfg.radius_spread, 1 + cfg.radius_spread, n)
    x = _random_inside(poly, 0.8 * final, rng)
    grow = max(50, cfg.max_iterations // 10)
    worst = np.inf
    for it in range(1, cfg.max_iterations + 1):
        r = final * min(1.0, 0.8 + 0.2 * it / grow)
        disp, worst = _push_pairs(x, r, 2.0 * r.max())
        x += 1.2 * disp  # slight over-relaxation speeds convergence
        x += _push_walls(x, r, poly)
        if it >= grow and worst < cfg.max_overlap:
            break
    # final wall projections (a corner needs a few): no sphere may cross the boundary
    for _ in range(5):
        x += _push_walls(x, final, poly)
    return Packing(x, final, it, float(worst), volume)
