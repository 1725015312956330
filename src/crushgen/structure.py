"""What a grain's sphere and bond tables say about its micro-structure.

* porosity: 1 - (volume of the spheres LAMMPS is given) / (volume of the polyhedron), after the
  contact-free radius shrink and without the rattlers that were dropped; the packing's void
  fraction before the shrink is reported apart as ``packing_porosity``.
* initial bond gap: the surface gap of each bonded pair when the crush starts, as a fraction of
  r1 + r2.  The shrink opens every bonded contact a little; a bond that breaks in compression then
  carries nothing until its gap closes, where PFC would keep a contact spring in parallel.
"""

from __future__ import annotations

import numpy as np


def grain_porosity(radii: np.ndarray, polyhedron_volume: float) -> float:
    """Void fraction of the polyhedron around spheres of ``radii`` (overlaps ignored: there are none)."""
    return 1.0 - float((4.0 / 3.0 * np.pi * np.asarray(radii, float) ** 3).sum()) / float(polyhedron_volume)


def initial_bond_gaps(length: np.ndarray, r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """Surface gap of each bonded pair over r1 + r2 (0: touching)."""
    return np.asarray(length, float) / (np.asarray(r1, float) + np.asarray(r2, float)) - 1.0
