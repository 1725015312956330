"""The grain: the study's sieve size classes, the polyhedron's shape and its sphere packing."""

from __future__ import annotations

from enum import Enum
from typing import Literal

from pydantic import Field

from .quantities import Count, Length, Ratio, Strict

#: Sieve classes of the study, in mm.
SIZE_CLASSES: dict[str, tuple[float, float]] = {
    "6-9": (6.0, 9.0),
    "9-12": (9.0, 12.0),
    "12-15": (12.0, 15.0),
    "15-18": (15.0, 18.0),
    "18-21": (18.0, 21.0),
}


#: most spheres a grain may hold (the upper bound of packing.spheres)
MAX_SPHERES = 200_000


class SizeClass(str, Enum):
    c6_9 = "6-9"
    c9_12 = "9-12"
    c12_15 = "12-15"
    c15_18 = "15-18"
    c18_21 = "18-21"

    @property
    def bounds_m(self) -> tuple[float, float]:
        lo, hi = SIZE_CLASSES[self.value]
        return lo * 1e-3, hi * 1e-3


class Resolution(str, Enum):
    count = "count"  # a target number of spheres per grain, whatever its size
    radius = "radius"  # a fixed mean sphere radius across sizes


class Seating(str, Enum):
    face = "face"  # rests on its most stable face, as a grain placed on a platen
    random = "random"  # random orientation, lowest point on the platen


class GrainConfig(Strict):
    """Shape and size of the convex polyhedron."""

    size_class: SizeClass = Field(SizeClass.c9_12, description="sieve class, mm")
    size: Length | None = Field(
        None, gt=1e-3, lt=0.1,
        description="sieve size d (m); drawn uniformly within the class when omitted",
    )
    elongation: Ratio = Field(0.75, gt=0.2, le=1.0, description="b/a of the generating ellipsoid (Zingg)")
    flatness: Ratio = Field(0.75, gt=0.2, le=1.0, description="c/b of the generating ellipsoid (Zingg)")
    vertices: Count = Field(30, ge=8, le=500, description="random points whose convex hull is the grain")
    roughness: Ratio = Field(0.15, ge=0.0, lt=0.6, description="radial scatter of hull points (angularity)")
    seating: Seating = Field(Seating.face, description="orientation on the bottom platen")
    seating_tilt: Ratio = Field(
        0.0, ge=0.0, le=90.0,
        description="face seating tilted about a random horizontal axis by up to this angle (deg): imperfect seating",
    )


class PackingConfig(Strict):
    """Sphere assembly inside the polyhedron."""

    resolution: Resolution = Field(Resolution.count, description="count: fixed spheres per grain; radius: fixed radius")
    spheres: Count = Field(2500, ge=50, le=MAX_SPHERES, description="target spheres per grain (resolution=count)")
    sphere_radius: Length = Field(0.3e-3, gt=1e-6, lt=5e-3, description="mean sphere radius (m, resolution=radius)")
    volume_exponent: Ratio = Field(
        0.0, ge=0.0, le=1.0,
        description="resolution=count: spheres = packing.spheres × (V / V_ref)^θ, V the grain's volume and V_ref "
        "that of a sphere of packing.reference_size; 0 = the same count in every grain, 1 = the same sphere radius "
        "in every grain (a micro-structure scale of its own, as a rock's mineral grains)",
    )
    reference_size: Length = Field(10.5e-3, gt=1e-4, le=0.2, description="diameter of the reference sphere of "
                                    "packing.volume_exponent (m; default the middle of the 9-12 mm class)")
    radius_spread: Ratio = Field(0.2, ge=0.0, le=0.5, description="radii uniform in r(1±spread)")
    solid_fraction: Ratio = Field(0.58, ge=0.3, le=0.64, description="target packing density of the aggregate")
    max_overlap: Ratio = Field(0.01, gt=0.0, le=0.1, description="relaxation stops when overlaps are below this × r")
    max_iterations: Count = Field(4000, ge=10, le=100_000, description="relaxation sweeps at most")
    packer: Literal["crushgen", "liggghts"] = Field(
        "crushgen", description="packing engine: crushgen's geometric relaxation, or LIGGGHTS DEM (apt-get install liggghts)"
    )
