"""What a campaign will cost before it runs: sphere counts per class and the LAMMPS time they imply.

No grain is built: each class's count follows from the polyhedra of the campaign's own seeds and
the packing's estimate (a fixed count, or ``packing.resolution = "radius"``: counts growing as d³).
The time of a crush is scaled from a reference crush by N·(d/R), the spheres times the steps: at a
fixed sphere radius the time step is fixed and the platen travel grows with d.  The reference is a
measurement of this kind of machine (``REFERENCE``), so the estimate is a guide, not a promise.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ..config import load_config
from ..generator.geometry import make_polyhedron
from ..generator.grain import streams
from ..generator.packing import sphere_count_and_radius

#: one 2,500-sphere crush at the defaults took this many seconds of LAMMPS on a 2-core machine
#: (benchmarks/results/performance.md), at d/R of about 34 (N ≈ 0.064 (d/R)³ for these grains)
REFERENCE = {"spheres": 2500, "seconds": 157.0, "d_over_r": (2500 / 0.064) ** (1.0 / 3.0)}


def campaign_estimate(spec, sample: int = 6, workers: int = 2) -> pd.DataFrame:
    """Per class of ``spec`` (a :class:`~crushgen.runs.sweep.SweepSpec`): mean sphere count, d/R,
    estimated seconds per crush and hours for the class on ``workers`` workers."""
    base = spec.base_tree()
    rows = []
    for size in spec.sizes:
        counts, d_over_r = [], []
        for i in range(min(sample, spec.grains)):
            cfg = load_config(None, [f'grain.size_class="{size}"', f"seed={spec.grain_seed(size, i)}",
                                     *spec.overrides], base=base)
            poly = make_polyhedron(cfg.grain, streams(cfg.seed)["geometry"])
            n, r = sphere_count_and_radius(cfg.packing, poly.volume)
            counts.append(n)
            d_over_r.append(poly.sieve_size / r)
        n, dr = float(np.mean(counts)), float(np.mean(d_over_r))
        seconds = REFERENCE["seconds"] * n / REFERENCE["spheres"] * dr / REFERENCE["d_over_r"]
        rows.append({"size_class": size, "spheres": round(n), "d_over_R": round(dr, 1), "crush_s": round(seconds),
                     "class_h": round(seconds * spec.grains / workers / 3600.0, 2)})
    return pd.DataFrame(rows)
