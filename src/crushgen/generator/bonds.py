"""Parallel bonds between neighbouring spheres, with Weibull-distributed strength.

Each bond draws U ~ U(0, 1) and gets the strength δ = Φ[-ln(1-U)]^(1/t) (the
study's Eq. 13), used as its tensile strength σ̄c; its cohesion is
c̄ = cohesion_ratio × σ̄c (both follow the same law with the same Φ in the study,
and one draw per bond keeps "weak" and "strong" bonds well defined).

LAMMPS ``bpm/rotational`` holds strength per bond *type*, so bonds are binned:
``strength_types`` equal-probability quantile bins of U (each bin represented by
the Weibull quantile at its centre) times ``radius_types`` bins of bond radius
(represented by the bin's root-mean-square radius, so the mean bond area is
kept).  The per-bond table keeps both the drawn and the applied strength.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..config import BondConfig
from .strength_field import correlate


def weibull_strength(u: np.ndarray, scale: float, shape: float) -> np.ndarray:
    """The study's Eq. 13: δ = Φ[-ln(1-U)]^(1/t)."""
    return scale * (-np.log1p(-u)) ** (1.0 / shape)


def find_bonds(x: np.ndarray, r: np.ndarray, gap_tolerance: float) -> np.ndarray:
    """Pairs (i < j) whose gap is below ``gap_tolerance × (ri + rj)``."""
    reach = 2.0 * r.max() * (1.0 + gap_tolerance)
    pairs = cKDTree(x).query_pairs(reach, output_type="ndarray")
    if len(pairs) == 0:
        return pairs.reshape(0, 2)
    dist = np.linalg.norm(x[pairs[:, 0]] - x[pairs[:, 1]], axis=1)
    keep = dist < (r[pairs[:, 0]] + r[pairs[:, 1]]) * (1.0 + gap_tolerance)
    pairs = np.sort(pairs[keep], axis=1)
    return pairs[np.lexsort((pairs[:, 1], pairs[:, 0]))]


def largest_cluster(n: int, pairs: np.ndarray) -> np.ndarray:
    """Boolean mask of the spheres in the largest bonded cluster (rattlers are dropped)."""
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels == np.bincount(labels).argmax()


@dataclass(frozen=True)
class BondTable:
    """Bonds (0-based sphere indices) and the bond types that represent them in LAMMPS."""

    bonds: pd.DataFrame  # one row per bond
    types: pd.DataFrame  # one row per bond type: radius, length, tensile_strength, cohesion


def quantile_bins(u: np.ndarray, k: int) -> np.ndarray:
    """Equal-probability bin index of each U in ``k`` bins."""
    return np.minimum((u * k).astype(int), k - 1)


def build_bond_table(
    x: np.ndarray, r: np.ndarray, pairs: np.ndarray, cfg: BondConfig, rng: np.random.Generator,
    field_rng: np.random.Generator | None = None,
) -> BondTable:
    """Draw strengths for ``pairs`` and bin them into LAMMPS bond types.

    ``field_rng`` draws the correlated strength field (``cfg.correlated_fraction`` > 0).
    """
    i, j = pairs[:, 0], pairs[:, 1]
    radius = cfg.radius_multiplier * np.minimum(r[i], r[j])
    length = np.linalg.norm(x[i] - x[j], axis=1)
    u = rng.random(len(pairs))
    if cfg.correlated_fraction > 0:
        if field_rng is None:
            raise ValueError("bonds.correlated_fraction > 0 needs a random stream for the strength field")
        u = correlate(u, 0.5 * (x[i] + x[j]), cfg.correlated_fraction, cfg.correlation_length, field_rng)
    scale = cfg.reference_strength
    drawn = weibull_strength(u, scale, cfg.weibull_shape)

    ks, kr = cfg.strength_types, min(cfg.radius_types, len(pairs))
    s_bin = quantile_bins(u, ks)
    s_value = weibull_strength((np.arange(ks) + 0.5) / ks, scale, cfg.weibull_shape)
    # radius bins by rank, so each holds the same number of bonds
    rank = np.empty(len(radius), dtype=int)
    rank[np.argsort(radius, kind="stable")] = np.arange(len(radius))
    r_bin = rank * kr // len(radius)
    r_value = np.sqrt(np.bincount(r_bin, radius**2, kr) / np.bincount(r_bin, minlength=kr))
    l_value = np.bincount(r_bin, length, kr) / np.bincount(r_bin, minlength=kr)

    btype = r_bin * ks + s_bin + 1  # LAMMPS types start at 1
    t = np.arange(kr * ks)
    types = pd.DataFrame(
        {
            "type": t + 1,
            "radius": r_value[t // ks],
            "length": l_value[t // ks],
            "tensile_strength": s_value[t % ks],
            "cohesion": cfg.cohesion_ratio * s_value[t % ks],
        }
    )
    bonds = pd.DataFrame(
        {
            "bond": np.arange(1, len(pairs) + 1),
            "id1": i + 1,  # LAMMPS atom ids
            "id2": j + 1,
            "type": btype,
            "radius": radius,
            "length": length,
            "u": u,
            "strength_drawn": drawn,
            "tensile_strength": s_value[s_bin],
            "cohesion": cfg.cohesion_ratio * s_value[s_bin],
        }
    )
    return BondTable(bonds, types)


def drop_bonds(table: BondTable, missing: np.ndarray) -> BondTable:
    """The table without the bonds flagged in ``missing`` (bond ids renumbered from 1; types kept)."""
    if not missing.any():
        return table
    bonds = table.bonds.loc[~missing].reset_index(drop=True)
    bonds["bond"] = np.arange(1, len(bonds) + 1)
    return BondTable(bonds, table.types)
