"""Per-frame tables of a LAMMPS dump crushgen did not write: any granular or BPM run's ``dump custom``.

A foreign dump has no platen table, no bond record and no manifest, so what can be said per frame is
what the dump holds: its atoms, the height of the assembly (lowest and highest sphere surface), the
fastest sphere when velocities were dumped, and its pieces.  Pieces are connected components of

* the intact bonds, when a bond dump of the same run is given (``dump local`` of the bonds' two atom
  ids, e.g. ``compute property/local batom1 batom2``): exact, as for a crushgen run;
* otherwise the **contacts**: spheres whose gap is below ``contact_tolerance`` × (ri + rj).  This is
  an approximation, stated in the table's ``pieces_by`` column: two fragments still touching count
  as one, and an unbonded packing counts as one piece.

Masses are taken ∝ r³ (one density), as everywhere in crushgen.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..errors import DataError
from .fragments import fragment_stats_row, fragment_table
from .dumps import read_frame, read_rows, scan_dump

#: contact rule of the approximation: a gap below this share of ri + rj joins two spheres
CONTACT_TOLERANCE = 0.05
#: bond dump columns holding the two atom ids, by name (LAMMPS's property/local names)
BOND_ID_COLUMNS = ("batom1", "batom2")


def bond_id_columns(columns: tuple[str, ...], source: str) -> tuple[str, str]:
    """The two columns of a bond dump that hold the atom ids: ``batom1 batom2`` when so named, else
    the first two (``c_name[1] c_name[2]``, as ``dump local`` of ``property/local batom1 batom2`` writes)."""
    if set(BOND_ID_COLUMNS) <= set(columns):
        return BOND_ID_COLUMNS
    if len(columns) >= 2 and columns[0].endswith("[1]") and columns[1].endswith("[2]"):
        return columns[0], columns[1]
    raise DataError(f"{source}: no bond atom-id columns (batom1 batom2, or c_ID[1] c_ID[2] of a property/local "
                    f"compute); columns present: {' '.join(columns)}", Path(source))


def _contact_pairs(xyz: np.ndarray, r: np.ndarray, tolerance: float) -> np.ndarray:
    pairs = cKDTree(xyz).query_pairs(2.0 * r.max() * (1.0 + tolerance), output_type="ndarray")
    if len(pairs) == 0:
        return pairs.reshape(0, 2)
    gap = np.linalg.norm(xyz[pairs[:, 0]] - xyz[pairs[:, 1]], axis=1) - r[pairs[:, 0]] - r[pairs[:, 1]]
    return pairs[gap < tolerance * (r[pairs[:, 0]] + r[pairs[:, 1]])]


def _bond_pairs(bond_dump: Path, frame, ids: np.ndarray) -> np.ndarray:
    rows = read_rows(bond_dump, frame)
    a, b = bond_id_columns(frame.columns, str(bond_dump))
    ends = rows[[a, b]].to_numpy(dtype=np.int64)
    index = np.searchsorted(ids, ends)
    index = np.clip(index, 0, len(ids) - 1)
    present = (ids[index] == ends).all(axis=1)  # a bond to an atom lost from the box is gone
    return index[present]


def _labels(n: int, pairs: np.ndarray) -> np.ndarray:
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def dump_frame_table(dump: str | Path, bond_dump: str | Path | None = None,
                     contact_tolerance: float = CONTACT_TOLERANCE) -> pd.DataFrame:
    """One row per frame of any LAMMPS atom dump (id, positions, radius or diameter).

    Parameters
    ----------
    dump : str or Path
        The atom dump (plain text or gzip).
    bond_dump : str or Path, optional
        A ``dump local`` of the same run's bonds; its frames are matched to the atom dump's by step.
    contact_tolerance : float
        Without bonds, spheres whose gap is below this share of ri + rj belong to one piece.

    Returns
    -------
    pandas.DataFrame
        ``frame, step, atoms, z_bottom, z_top, height`` (the dump's length unit), ``speed_max`` (its
        speed unit; NaN without vx vy vz), ``fragments, pieces, largest, second`` and the piece counts
        by mass fraction, as :func:`~crushgen.postproc.inspect.frame_table`, and ``pieces_by``
        ("bonds" or "contacts within <tolerance>").
    """
    if not 0.0 <= contact_tolerance <= 1.0:
        raise DataError(f"contact tolerance {contact_tolerance:g}: valid range 0 to 1 (a share of ri + rj)")
    dump = Path(dump)
    frames = scan_dump(dump)
    bonds = {}
    if bond_dump is not None:
        bond_dump = Path(bond_dump)
        bonds = {f.step: f for f in scan_dump(bond_dump)}
        missing = [f.step for f in frames if f.step not in bonds]
        if missing:
            raise DataError(f"{bond_dump}: no bond frame at step(s) {', '.join(map(str, missing[:5]))} of {dump}; "
                            "the two dumps must be written at the same steps", bond_dump)
    rows = []
    for i, frame in enumerate(frames):
        atoms = read_frame(dump, frame)
        ids = atoms["id"].to_numpy(np.int64)
        xyz = atoms[["x", "y", "z"]].to_numpy(float)
        r = atoms["radius"].to_numpy(float)
        if bonds:
            pairs, by = _bond_pairs(bond_dump, bonds[frame.step], ids), "bonds"
        else:
            pairs, by = _contact_pairs(xyz, r, contact_tolerance), f"contacts within {contact_tolerance:g}"
        speed = (np.linalg.norm(atoms[["vx", "vy", "vz"]].to_numpy(float), axis=1).max()
                 if {"vx", "vy", "vz"} <= set(atoms.columns) else np.nan)
        bottom, top = float((xyz[:, 2] - r).min()), float((xyz[:, 2] + r).max())
        rows.append({"frame": i, "step": frame.step, "atoms": len(atoms), "z_bottom": bottom, "z_top": top,
                     "height": top - bottom, "speed_max": float(speed),
                     **fragment_stats_row(fragment_table(r, _labels(len(atoms), pairs))), "pieces_by": by})
    return pd.DataFrame(rows)
