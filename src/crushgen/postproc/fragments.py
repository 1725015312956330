"""Fragments of a crushed grain: connected pieces of the intact-bond graph.

A fragment is a set of spheres still joined, directly or through others, by
bonds that have not broken. Spheres have one density, so a fragment's mass is
proportional to the sum of its radii cubed.

Not every piece is a fragment in the study's sense (Fig. 9 counts the pieces
one can see): a sphere or two knocked off the surface is debris.
:func:`fragment_summary` counts a piece as a fragment only when it has at
least ``min_spheres`` spheres **and** at least ``min_mass`` of the grain's
mass; the mass rule keeps the count comparable between a 250-sphere and a
25 000-sphere grain, the sphere rule keeps a single large sphere from counting.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..store import BOND_TABLE, SPHERES
from .crush import bond_breaks

#: Default smallest fragment, in spheres: 1-2 spheres are surface debris.
MIN_SPHERES = 3
#: Default smallest fragment, as a fraction of the grain's mass (1 %).
MIN_MASS = 0.01


def fragment_labels(n_spheres: int, id1, id2, intact_mask=None) -> np.ndarray:
    """Fragment label of every sphere: connected components of the intact bonds.

    Parameters
    ----------
    n_spheres : int
        Number of spheres; sphere ids run 1..n_spheres.
    id1, id2 : array_like of int
        Sphere ids (1-based) at the two ends of each bond.
    intact_mask : array_like of bool, optional
        True for bonds still intact; None means every bond is intact.

    Returns
    -------
    numpy.ndarray of int
        ``labels[i]`` is the fragment of sphere id ``i + 1``; labels run
        0..k-1 for k fragments, numbered in order of their lowest sphere id.
    """
    id1 = np.asarray(id1, dtype=np.int64).ravel()
    id2 = np.asarray(id2, dtype=np.int64).ravel()
    if id1.shape != id2.shape:
        raise ValueError(f"id1 and id2 differ in length ({id1.size} != {id2.size})")
    if id1.size and (min(id1.min(), id2.min()) < 1 or max(id1.max(), id2.max()) > n_spheres):
        raise ValueError(f"bond sphere ids must lie in 1..{n_spheres}")
    if intact_mask is not None:
        intact = np.asarray(intact_mask, dtype=bool).ravel()
        if intact.shape != id1.shape:
            raise ValueError(f"intact_mask has {intact.size} entries for {id1.size} bonds")
        id1, id2 = id1[intact], id2[intact]
    ones = np.ones(id1.size, dtype=np.int8)
    graph = coo_matrix((ones, (id1 - 1, id2 - 1)), shape=(n_spheres, n_spheres))
    _, labels = connected_components(graph, directed=False)
    return labels


def fragment_table(radii, labels) -> pd.DataFrame:
    """One row per fragment: its label, sphere count and share of the grain's mass.

    Parameters
    ----------
    radii : array_like of float
        Sphere radii, in sphere order (any length unit).
    labels : array_like of int
        Fragment label per sphere, as from :func:`fragment_labels`.

    Returns
    -------
    pandas.DataFrame
        Columns ``fragment`` (label), ``spheres``, ``mass_fraction``
        (Σr³ of the fragment / Σr³ of all spheres), heaviest first; equal
        masses keep label order so the table is deterministic.
    """
    radii = np.asarray(radii, dtype=float).ravel()
    labels = np.asarray(labels).ravel()
    if radii.shape != labels.shape:
        raise ValueError(f"{radii.size} radii for {labels.size} labels")
    frame = pd.DataFrame({"fragment": labels, "volume": radii**3})
    table = frame.groupby("fragment").agg(spheres=("volume", "size"), volume=("volume", "sum")).reset_index()
    table["mass_fraction"] = table["volume"] / table["volume"].sum()
    table = table.sort_values(["mass_fraction", "fragment"], ascending=[False, True], kind="stable")
    return table[["fragment", "spheres", "mass_fraction"]].reset_index(drop=True)


def _read_spheres(run_dir: Path) -> pd.DataFrame:
    spheres = pd.read_csv(run_dir / SPHERES).sort_values("id")
    if not np.array_equal(spheres["id"].to_numpy(), np.arange(1, len(spheres) + 1)):
        raise ValueError(f"{run_dir / SPHERES}: sphere ids are not 1..{len(spheres)}")
    return spheres


class FragmentHistory:
    """A run's bond graph with the step each bond broke: its fragments at any step, the files read once.

    Parameters
    ----------
    run_dir : str or Path
        A crushgen run directory (``spheres.csv``, ``bonds.csv``, breaks, manifest).
    """

    def __init__(self, run_dir: str | Path):
        run_dir = Path(run_dir)
        self.radii = _read_spheres(run_dir)["radius"].to_numpy()
        bonds = pd.read_csv(run_dir / BOND_TABLE)
        self.id1, self.id2 = bonds["id1"].to_numpy(), bonds["id2"].to_numpy()
        first_break = bond_breaks(run_dir).groupby("bond")["step"].min()
        self.broken_at = bonds["bond"].map(first_break).astype(float).fillna(np.inf).to_numpy()

    def at(self, step: int | None = None) -> pd.DataFrame:
        """Fragment table after the bonds broken up to ``step`` (None: every recorded break)."""
        intact = ~np.isfinite(self.broken_at) if step is None else self.broken_at > step
        return fragment_table(self.radii, fragment_labels(len(self.radii), self.id1, self.id2, intact))


def fragments_at(run_dir: str | Path, step: int | None = None) -> pd.DataFrame:
    """Fragment table of a run after the bonds broken up to ``step``.

    Parameters
    ----------
    run_dir : str or Path
        A crushgen run directory (``spheres.csv``, ``bonds.csv``, breaks, manifest).
    step : int, optional
        Timestep; bonds that broke at or before it are removed. None means the
        end of the run (every recorded break).

    Returns
    -------
    pandas.DataFrame
        As :func:`fragment_table`.  For many steps of one run, :class:`FragmentHistory`
        reads its files once.
    """
    return FragmentHistory(run_dir).at(step)


def fragment_summary(table: pd.DataFrame, min_spheres: int = MIN_SPHERES, min_mass: float = MIN_MASS) -> dict:
    """Counts and sizes of the fragments in a fragment table.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`fragment_table` or :func:`fragments_at`.
    min_spheres : int, default 3
        A piece with fewer spheres is debris, not a fragment (1-2 spheres
        chipped off a surface are not a piece the study would count).
    min_mass : float, default 0.01
        A piece lighter than this fraction of the grain is debris too, so the
        count does not grow with the sphere count of larger grains.

    Returns
    -------
    dict
        ``fragments``: pieces passing both thresholds; ``pieces``: all
        connected pieces; ``largest``, ``second``: the two largest mass
        fractions (``second`` = 0 for an unbroken grain); ``ratio``:
        second / largest; ``top_two``: largest + second; ``debris_mass``: mass
        fraction outside the counted fragments.
    """
    masses = np.sort(table["mass_fraction"].to_numpy(dtype=float))[::-1]
    counted = (table["spheres"].to_numpy() >= min_spheres) & (table["mass_fraction"].to_numpy() >= min_mass)
    largest = float(masses[0]) if masses.size else 0.0
    second = float(masses[1]) if masses.size > 1 else 0.0
    return {
        "fragments": int(counted.sum()),
        "pieces": int(len(table)),
        "largest": largest,
        "second": second,
        "ratio": second / largest if largest > 0 else 0.0,
        "top_two": largest + second,
        "debris_mass": float(table["mass_fraction"].to_numpy()[~counted].sum()),
    }


#: Piece counts of :func:`frame_table` by mass fraction: [0, 1 %), [1 %, 10 %), [10 %, 100 %].
SIZE_BINS = {"pieces_lt_1pct": 0.0, "pieces_1_10pct": 0.01, "pieces_ge_10pct": 0.1}


def fragment_stats_row(table: pd.DataFrame) -> dict:
    summary = fragment_summary(table)
    masses = table["mass_fraction"].to_numpy()
    counted = masses[(table["spheres"].to_numpy() >= MIN_SPHERES) & (masses >= MIN_MASS)]
    counts = np.histogram(masses, [*SIZE_BINS.values(), math.inf])[0]
    return {
        **{k: summary[k] for k in ("fragments", "pieces", "largest", "second")},
        "fragment_sizes": np.round(counted, 6).tolist(),
        **{name: int(n) for name, n in zip(SIZE_BINS, counts)},
    }
