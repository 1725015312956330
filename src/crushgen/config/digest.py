"""What names a run directory: the hash of a crush's physics parameters, and the generator's generation.

Committed campaigns are matched by this digest, so it must not move: fields added after campaigns
were run are left out while they hold their default, and launch settings never enter it.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any

#: Version of the grain generator's output: bumped whenever the same configuration and seed
#: would give another grain (packing, bonding or strength drawing changed), so that run
#: directories and sweeps made by an older generator are never mistaken for current ones.
#: 1: up to crushgen commit f48862b; 2: projection packing (a32da5d) and a stop rule that waits
#: for broken bonds (generation-1 campaigns hold a few "crushes" stopped by a seating transient
#: at under 1 MPa with no bond broken); 3: the relaxation sums each sphere's pushes over Verlet lists
#: in sorted order (round-off differences that a jammed packing amplifies to other sphere positions).
GENERATION = 3

#: fields (and their defaults) that the digest omits at their default: the effect library's knobs
DIGEST_OPTIONAL: dict[str, Any] = {
    "packing.packer": "crushgen",
    "grain.seating_tilt": 0.0,
    "packing.volume_exponent": 0.0,
    "packing.reference_size": 10.5e-3,
    "bonds.flaw_density": 0.0,
    "bonds.flaw_radius": 1e-3,
    "bonds.flaws_per_porosity": 0.0,
    "bonds.class_porosity": {},
    "bonds.correlated_fraction": 0.0,
    "bonds.correlation_length": 2e-3,
    "bonds.weak_plane_factor": 1.0,
    "bonds.weak_plane_width": 1e-3,
    "loading.post_peak_speedup": 1.0,
    "loading.intact_speedup": 1.0,
    "loading.intact_broken": 0.005,
    "loading.mass_floor": 0.0,
    "loading.post_peak_drop": 0.7,
    "loading.post_peak_travel": 0.01,
    "loading.post_peak_broken": 0.1,
}


def physics_parameters(tree: dict[str, Any]) -> dict[str, Any]:
    """The parameters of a configuration that change the result: ``tree``, the configuration dumped
    as JSON without its ``run`` section, pruned in place of the ``DIGEST_OPTIONAL`` fields at their
    defaults (and of the post-peak thresholds while that rule is off), with the generation added."""
    for dotted, default in DIGEST_OPTIONAL.items():
        section, key = dotted.split(".")
        if tree[section].get(key) == default:
            del tree[section][key]
    if tree["loading"].get("post_peak_speedup", 1.0) == 1.0:  # the rule's thresholds then change nothing
        for key in ("post_peak_drop", "post_peak_travel", "post_peak_broken"):
            tree["loading"].pop(key, None)
    tree["generation"] = GENERATION
    return tree


def digest_of(physics: dict[str, Any]) -> str:
    """Stable hash of the physics parameters (:func:`physics_parameters`), used to name run directories."""
    blob = json.dumps(physics, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:16]
