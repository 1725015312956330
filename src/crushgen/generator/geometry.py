"""Irregular convex polyhedra standing for rock grains of a sieve class.

A grain is the convex hull of random points on a scattered ellipsoid with
Zingg ratios b/a (elongation) and c/b (flatness), scaled so that its
intermediate dimension (the one a square sieve mesh measures) equals the drawn
sieve size d, and turned so that it rests on the bottom platen (z = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from ..config import GrainConfig, Seating


@dataclass(frozen=True)
class Polyhedron:
    """A convex polyhedron as half-spaces ``normals @ x + offsets <= 0``."""

    vertices: np.ndarray  # (n, 3) hull vertices, m
    normals: np.ndarray  # (f, 3) outward unit normals
    offsets: np.ndarray  # (f,)
    sieve_size: float  # d used to scale the grain, m

    @property
    def volume(self) -> float:
        return float(ConvexHull(self.vertices).volume)

    @property
    def extent(self) -> np.ndarray:
        return self.vertices.max(axis=0) - self.vertices.min(axis=0)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Largest signed distance to the face planes: < 0 inside, per point."""
        return (points @ self.normals.T + self.offsets).max(axis=1)


def _hull(points: np.ndarray, sieve_size: float) -> Polyhedron:
    hull = ConvexHull(points)
    eq = hull.equations
    # merge coplanar triangles: identical planes up to round-off
    _, keep = np.unique(np.round(eq, 9), axis=0, return_index=True)
    eq = eq[np.sort(keep)]
    return Polyhedron(points[hull.vertices], eq[:, :3], eq[:, 3], sieve_size)


def _rest_on_face(points: np.ndarray) -> np.ndarray:
    """Rotate so that the face nearest to the centroid (a stable face) lies on z = 0."""
    hull = ConvexHull(points)
    centroid = points[hull.vertices].mean(axis=0)
    dist = -(hull.equations[:, :3] @ centroid + hull.equations[:, 3])
    normal = hull.equations[np.argmin(dist), :3]
    rot, _ = Rotation.align_vectors([[0.0, 0.0, -1.0]], [normal])
    return rot.apply(points - centroid)


def _tilt(points: np.ndarray, max_deg: float, rng: np.random.Generator) -> np.ndarray:
    """Tilt about a random horizontal axis by an angle uniform in [0, max_deg]: a grain not seated on a face."""
    azimuth, angle = rng.uniform(0, 2 * np.pi), np.radians(rng.uniform(0, max_deg))
    axis = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    return Rotation.from_rotvec(angle * axis).apply(points)


def make_polyhedron(cfg: GrainConfig, rng: np.random.Generator) -> Polyhedron:
    """Draw a grain of ``cfg.size_class`` (or of size ``cfg.size``).

    The sieve size d is uniform within the class unless given.  Returned
    coordinates are in metres with the lowest vertex on z = 0 and the grain
    centred on the z axis.
    """
    lo, hi = cfg.size_class.bounds_m
    d = cfg.size if cfg.size is not None else float(rng.uniform(lo, hi))
    semi = np.array([1.0, cfg.elongation, cfg.elongation * cfg.flatness])
    u = rng.normal(size=(cfg.vertices, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    scatter = 1.0 - cfg.roughness * rng.random(cfg.vertices)
    pts = u * semi * scatter[:, None]
    # intermediate dimension (y extent) equals the sieve size
    pts *= d / np.ptp(pts[:, 1])
    # random azimuth: the study's grains have no preferred direction
    if cfg.seating is Seating.face:
        pts = _rest_on_face(pts)
        pts = Rotation.from_euler("z", rng.uniform(0, 2 * np.pi)).apply(pts)
        if cfg.seating_tilt > 0:  # drawn last, so the untilted grain is the same grain
            pts = _tilt(pts, cfg.seating_tilt, rng)
    else:
        pts = Rotation.random(random_state=rng).apply(pts)
    pts[:, :2] -= pts[:, :2].mean(axis=0)
    pts[:, 2] -= pts[:, 2].min()
    return _hull(pts, d)
