"""Cohesion / tensile strength ratio of the bonds: shear-weak or shear-strong cement."""

from . import Effect, register

register(Effect(
    name="cohesion",
    summary="bond cohesion / tensile strength times 2^θ",
    unit="log2 factor",
    probes=(-1.0, 1.0),
    bounds=(-1.5, 1.5),
    overrides=lambda theta, base: [f"bonds.cohesion_ratio={base.bonds.cohesion_ratio * 2.0**theta!r}"],
))
