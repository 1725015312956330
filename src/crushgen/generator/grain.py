"""A whole grain: polyhedron, sphere packing, bonds and their Weibull table.

Geometry, packing and strengths draw from three independent random streams
spawned from the seed, so that changing a strength parameter keeps the very
same spheres and bonds (common random numbers for calibration and diagnosis).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..config import CrushConfig
from ..structure import grain_porosity, initial_bond_gaps
from .bonds import BondTable, build_bond_table, drop_bonds, find_bonds, largest_cluster
from .flaws import cut_bonds
from .geometry import Polyhedron, make_polyhedron
from .packing import Packing, pack_spheres
from .weak_plane import weaken_plane


@dataclass(frozen=True)
class Grain:
    polyhedron: Polyhedron
    positions: np.ndarray  # (n, 3) m, lowest sphere touching z = 0
    radii: np.ndarray  # (n,) m
    bonds: BondTable
    packing: Packing
    rattlers: int  # spheres dropped because no bond tied them to the grain
    radius_factor: float  # radii shrink that removed the last overlaps (<= 1)
    cracks: int = 0  # pre-existing penny cracks drawn (bonds.flaw_density)
    weak_plane_bonds: int = 0  # bonds in the weak band (bonds.weak_plane_factor < 1)

    @property
    def n_spheres(self) -> int:
        return len(self.radii)

    @property
    def n_bonds(self) -> int:
        return len(self.bonds.bonds)

    @property
    def coordination(self) -> float:
        """Mean number of bonds per sphere."""
        return 2.0 * self.n_bonds / self.n_spheres

    @property
    def height(self) -> float:
        """Platen gap at first contact: distance between the lowest and highest sphere surfaces."""
        return float((self.positions[:, 2] + self.radii).max() - (self.positions[:, 2] - self.radii).min())

    @property
    def porosity(self) -> float:
        """Void fraction of the polyhedron after the radius shrink (see :mod:`crushgen.postproc.structure`)."""
        return grain_porosity(self.radii, self.packing.volume)

    def bond_gaps(self) -> np.ndarray:
        """Initial surface gap of each bonded pair over r1 + r2."""
        b = self.bonds.bonds
        i, j = b["id1"].to_numpy() - 1, b["id2"].to_numpy() - 1
        return initial_bond_gaps(b["length"].to_numpy(), self.radii[i], self.radii[j])

    def summary(self) -> dict:
        gaps = self.bond_gaps()
        return {
            "sieve_size": self.polyhedron.sieve_size,
            "height": self.height,
            "polyhedron_volume": self.packing.volume,
            "spheres": self.n_spheres,
            "bonds": self.n_bonds,
            "rattlers": self.rattlers,
            "coordination": self.coordination,
            "porosity": self.porosity,
            "packing_porosity": self.packing.porosity,
            "bond_gap_mean": float(gaps.mean()) if len(gaps) else 0.0,
            "bond_gap_max": float(gaps.max()) if len(gaps) else 0.0,
            "mean_radius": float(self.radii.mean()),
            "packing_iterations": self.packing.iterations,
            "max_overlap": self.packing.max_overlap,
            "radius_factor": self.radius_factor,
            "cracks": self.cracks,
        }


def streams(seed: int) -> dict[str, np.random.Generator]:
    # appending names keeps the earlier streams: SeedSequence children are indexed
    names = ("geometry", "packing", "strength", "flaws", "field", "plane")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {n: np.random.default_rng(s) for n, s in zip(names, children)}


def build_grain(cfg: CrushConfig) -> Grain:
    """Generate the grain that ``cfg`` (and its seed) defines."""
    rng = streams(cfg.seed)
    poly = make_polyhedron(cfg.grain, rng["geometry"])
    if cfg.packing.packer == "liggghts":
        from .liggghts_packer import pack_spheres_liggghts

        packing = pack_spheres_liggghts(poly, cfg.packing, rng["packing"])
    else:
        packing = pack_spheres(poly, cfg.packing, rng["packing"])
    pairs = find_bonds(packing.positions, packing.radii, cfg.bonds.gap_tolerance)
    keep = largest_cluster(len(packing.radii), pairs)
    new_index = np.cumsum(keep) - 1
    x, r = packing.positions[keep], packing.radii[keep]
    pairs = new_index[pairs[keep[pairs[:, 0]]]]
    # Shrink radii by the worst residual overlap so that no two spheres overlap:
    # bonds take their reference state at the first step, but a bonded overlap
    # would turn into a contact force the moment its bond breaks and release
    # energy that the loading never put in (a cascade of spurious breaks).
    factor = contact_free_factor(x, r, pairs)
    r = r * factor
    # cracks in the polyhedron's frame, before the grain is set on the platen
    cut, cracks = cut_bonds(x, pairs, poly, cfg.bonds.crack_density(cfg.grain.size_class.value),
                             cfg.bonds.flaw_radius, rng["flaws"])
    x = x.copy()
    x[:, 2] -= (x[:, 2] - r).min()  # rest on the bottom platen
    table = build_bond_table(x, r, pairs, cfg.bonds, rng["strength"], rng["field"])
    # strengths were drawn for every pair first, so a crack removes bonds without reshuffling the others
    table = drop_bonds(table, cut)
    table, weakened = weaken_plane(table, x, x.mean(axis=0), cfg.bonds.weak_plane_factor, cfg.bonds.weak_plane_width,
                                   rng["plane"])
    return Grain(poly, x, r, table, packing, int((~keep).sum()), factor, cracks, weakened)


def contact_free_factor(x: np.ndarray, r: np.ndarray, pairs: np.ndarray) -> float:
    """Largest common radius factor (<= 1) that leaves every bonded pair without overlap."""
    if len(pairs) == 0:
        return 1.0
    dist = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    return float(min(1.0, (dist / (r[pairs[:, 0]] + r[pairs[:, 1]])).min() * (1.0 - 1e-9)))


def sphere_table(grain: Grain) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "id": np.arange(1, grain.n_spheres + 1),
            "x": grain.positions[:, 0],
            "y": grain.positions[:, 1],
            "z": grain.positions[:, 2],
            "radius": grain.radii,
        }
    )
