"""Dense packing of polydisperse spheres inside a convex polyhedron.

The PFC-style approach of the study: place spheres at random inside the
boundary walls, then relax their overlaps until the assembly is in
equilibrium.  Here the relaxation is geometric (each overlapping pair is
pushed apart along its normal, each sphere crossing a face is projected back
onto the plane of the face it crosses most) and fully vectorised over Verlet
lists from a KD-tree, so 10,000 spheres pack in seconds.  Radii grow from 80 % to their
final size during the first sweeps (radius expansion), which avoids jamming at
a low density.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..config import ConfigError, PackingConfig, Resolution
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


#: the fewest spheres a grain may hold: fewer cannot form a bonded network that fails by fracture
MIN_GRAIN_SPHERES = 50


def sphere_count_and_radius(cfg: PackingConfig, volume: float) -> tuple[int, float]:
    """Number of spheres and mean radius giving ``cfg.solid_fraction`` in ``volume``."""
    mean_cube = 1.0 + cfg.radius_spread**2  # E[u^3] for u uniform in [1-s, 1+s]
    if cfg.resolution is Resolution.count:
        n = cfg.spheres
        if cfg.volume_exponent:
            scaled = n * (volume / (np.pi / 6.0 * cfg.reference_size**3)) ** cfg.volume_exponent
            n = max(MIN_GRAIN_SPHERES, int(round(scaled)))
        r = (3.0 * cfg.solid_fraction * volume / (4.0 * np.pi * n * mean_cube)) ** (1.0 / 3.0)
    else:
        r = cfg.sphere_radius
        n = int(round(cfg.solid_fraction * volume / (4.0 / 3.0 * np.pi * r**3 * mean_cube)))
    return n, float(r)


def inscribed_sphere(poly: Polyhedron) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest sphere inside ``poly`` (its Chebyshev centre, a small LP)."""
    from scipy.optimize import linprog

    a_ub = np.hstack([poly.normals, np.ones((len(poly.normals), 1))])
    res = linprog([0.0, 0.0, 0.0, -1.0], A_ub=a_ub, b_ub=-poly.offsets, bounds=[(None, None)] * 3 + [(0.0, None)])
    if res.status != 0:  # pragma: no cover - a hull always has an interior
        centre = poly.vertices.mean(axis=0)
        return centre, float(max(0.0, -poly.signed_distance(centre[None])[0]))
    return res.x[:3], float(res.x[3])


#: rejection rounds of _random_inside: one candidate per unplaced sphere, then batches of candidates
_PLAIN_ROUNDS, _BATCH_ROUNDS, _BATCH = 200, 200, 8192


def _random_inside(poly: Polyhedron, radii: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Uniform random centres with each sphere wholly inside ``poly`` (rejection sampling, bounded).

    Raises
    ------
    ValueError
        When some spheres found no place within the bounded number of tries (a grain too thin
        for its spheres).
    """
    lo, hi = poly.vertices.min(axis=0), poly.vertices.max(axis=0)
    out = np.empty((len(radii), 3))
    todo = np.arange(len(radii))
    for _ in range(_PLAIN_ROUNDS):
        if not len(todo):
            return out
        cand = rng.uniform(lo, hi, size=(len(todo), 3))
        ok = poly.signed_distance(cand) <= -radii[todo]
        out[todo[ok]] = cand[ok]
        todo = todo[~ok]
    # rare: a low acceptance rate; several candidates per sphere and round, a bounded number of rounds
    for _ in range(_BATCH_ROUNDS):
        if not len(todo):
            return out
        k = max(1, _BATCH // len(todo))
        cand = rng.uniform(lo, hi, size=(len(todo), k, 3))
        ok = poly.signed_distance(cand.reshape(-1, 3)).reshape(len(todo), k) <= -radii[todo, None]
        found = ok.any(axis=1)
        first = ok.argmax(axis=1)
        out[todo[found]] = cand[found, first[found]]
        todo = todo[~found]
    if len(todo):
        raise ValueError(
            f"{len(todo)} of {len(radii)} spheres found no place inside the grain after "
            f"{_PLAIN_ROUNDS + _BATCH_ROUNDS} rounds of random tries"
        )
    return out


class _Neighbours:
    """Verlet lists of the relaxation: the pairs that may overlap and the spheres that may cross a face.

    Built with a skin beyond the largest possible contact (final radii), and rebuilt only once some
    sphere has moved more than half the skin since, so a pair or a sphere left out cannot touch before
    the next rebuild: every sweep sees exactly the overlaps a fresh KD-tree search would, at a fraction
    of its cost (a search per sweep was three quarters of the packing time).
    """

    def __init__(self, poly: Polyhedron, final: np.ndarray, skin: float):
        self.poly, self.skin = poly, skin
        self.cutoff = 2.0 * float(final.max()) + skin
        self.final = final
        self.builds = 0
        self.x_ref = None

    def update(self, x: np.ndarray) -> None:
        if self.x_ref is not None:
            moved = x - self.x_ref
            if np.einsum("ij,ij->i", moved, moved).max() <= (0.5 * self.skin) ** 2:
                return
        pairs = cKDTree(x).query_pairs(self.cutoff, output_type="ndarray")
        # lexicographic order: the sums over each sphere's pairs do not depend on the tree's traversal
        pairs = pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))] if len(pairs) else pairs.reshape(0, 2)
        self.i, self.j = pairs[:, 0], pairs[:, 1]
        depth = self.poly.signed_distance(x) + self.final  # > 0: crosses a face
        self.near_wall = np.flatnonzero(depth > -self.skin)
        self.x_ref = x.copy()
        self.builds += 1


def _push_pairs(x: np.ndarray, r: np.ndarray, nb: _Neighbours) -> tuple[np.ndarray, float]:
    i, j = nb.i, nb.j
    dvec = x[j] - x[i]
    dist = np.sqrt(np.einsum("ij,ij->i", dvec, dvec))
    overlap = r[i] + r[j] - dist
    hit = overlap > 0
    if not hit.any():
        return np.zeros_like(x), 0.0
    i, j, dvec, dist, overlap = i[hit], j[hit], dvec[hit], dist[hit], overlap[hit]
    push = (0.5 * overlap / np.maximum(dist, 1e-30))[:, None] * dvec
    disp = np.zeros_like(x)
    for k in range(3):
        disp[:, k] = np.bincount(j, push[:, k], len(x)) - np.bincount(i, push[:, k], len(x))
    worst = float((overlap / np.minimum(r[i], r[j])).max())
    return disp, worst


def _push_walls(x: np.ndarray, r: np.ndarray, poly: Polyhedron) -> np.ndarray:
    """Project each sphere crossing the boundary onto the plane of the face it crosses most.

    One projection per sphere, not the sum of the pushes of every crossed face: at a sharp corner
    that sum overshoots (past the opposite face, further each sweep, until the packing diverges).
    A projection onto a half-space that holds the feasible set never moves a sphere away from it.
    """
    s = x @ poly.normals.T + poly.offsets[None, :] + r[:, None]  # > 0: crosses face
    worst = s.argmax(axis=1)
    depth = np.maximum(s[np.arange(len(x)), worst], 0.0)
    return -depth[:, None] * poly.normals[worst]


#: Verlet skin of the relaxation's neighbour lists, in mean radii: at 2,500 spheres 0.6 rebuilds 28-45
#: times in about 1,400 sweeps (0.15: 3.5 s, 0.4: 2.1 s, 0.6-1.0: 1.9 s; a fresh search every sweep: 4.7 s)
_SKIN = 0.6

#: projection sweeps at most that bring every sphere wholly inside after the relaxation
_WALL_SWEEPS = 100


def _project_inside(x: np.ndarray, r: np.ndarray, poly: Polyhedron, centre: np.ndarray) -> np.ndarray:
    """Every sphere wholly inside ``poly``: projection sweeps, then (at a corner they converge slowly)
    a move along the line to the inscribed sphere's centre, which holds every sphere."""
    x = x.copy()
    tol = 1e-12 * float(r.mean())
    for _ in range(_WALL_SWEEPS):
        push = _push_walls(x, r, poly)
        x += push
        if (poly.signed_distance(x) + r).max() <= tol:
            return x
    s = x @ poly.normals.T + poly.offsets[None, :] + r[:, None]
    out = (s > tol).any(axis=1)
    if out.any():
        # x' = c + t (x - c) with the largest t in [0, 1] inside every face: n.c + o + r + t n.(x - c) <= 0
        c_slack = -(centre @ poly.normals.T + poly.offsets)[None, :] - r[out, None]  # >= 0 when the sphere fits at c
        toward = (x[out] - centre) @ poly.normals.T
        with np.errstate(divide="ignore", invalid="ignore"):
            limit = np.where(toward > 0, c_slack / toward, np.inf)
        t = np.clip(limit.min(axis=1) * (1.0 - 1e-9), 0.0, 1.0)
        x[out] = centre + t[:, None] * (x[out] - centre)
    return x


def _too_thin(cfg: PackingConfig, what: str) -> ConfigError:
    knob = "raise packing.spheres" if cfg.resolution is Resolution.count else "lower packing.sphere_radius"
    return ConfigError(
        f"packing: {what}; the grain is too thin for spheres of this size: {knob}, or raise "
        f"grain.elongation / grain.flatness"
    )


def pack_spheres(poly: Polyhedron, cfg: PackingConfig, rng: np.random.Generator) -> Packing:
    """Fill ``poly`` with spheres and relax their overlaps below ``cfg.max_overlap``.

    Raises
    ------
    ConfigError
        When the grain would hold fewer than ``MIN_GRAIN_SPHERES`` spheres, or its spheres do not fit inside it.
    """
    volume = poly.volume
    n, r_mean = sphere_count_and_radius(cfg, volume)
    if n < MIN_GRAIN_SPHERES:
        raise ConfigError(
            f"packing would hold only {n} spheres (fewer than {MIN_GRAIN_SPHERES}): lower packing.sphere_radius "
            f"or use packing.resolution = 'count'"
        )
    final = r_mean * rng.uniform(1 - cfg.radius_spread, 1 + cfg.radius_spread, n)
    centre, inradius = inscribed_sphere(poly)
    if final.max() >= inradius:
        raise _too_thin(
            cfg, f"the largest sphere (radius {final.max() * 1e3:.3g} mm) does not fit inside the grain "
            f"(largest inscribed sphere: radius {inradius * 1e3:.3g} mm)"
        )
    try:
        x = _random_inside(poly, 0.8 * final, rng)
    except ValueError as exc:
        raise _too_thin(cfg, str(exc)) from None
    grow = max(50, cfg.max_iterations // 10)
    worst = np.inf
    nb = _Neighbours(poly, final, _SKIN * r_mean)
    for it in range(1, cfg.max_iterations + 1):
        r = final * min(1.0, 0.8 + 0.2 * it / grow)
        nb.update(x)
        disp, worst = _push_pairs(x, r, nb)
        x += 1.2 * disp  # slight over-relaxation speeds convergence
        near = nb.near_wall
        x[near] += _push_walls(x[near], r[near], poly)
        if it >= grow and worst < cfg.max_overlap:
            break
    # final wall projections: no sphere may cross the boundary
    x = _project_inside(x, final, poly, centre)
    outside = float((poly.signed_distance(x) + final).max())
    if outside > 1e-9 * r_mean:  # pragma: no cover - every sphere fits at the centre (checked above)
        raise _too_thin(cfg, f"a sphere still crosses the boundary by {outside / r_mean:.2g} r after "
                        f"{_WALL_SWEEPS} projection sweeps")
    return Packing(x, final, it, float(worst), volume)
