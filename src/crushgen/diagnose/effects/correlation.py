"""Spatially correlated bond strength (mineral domains, veins, weathered zones)."""

from . import Effect, register

#: correlation length of the effect; θ is the correlated share of the strength variance
LENGTH = 3e-3

register(Effect(
    name="correlation",
    summary="bond strengths correlated over 3 mm; θ = share of their normal-score variance in the field",
    unit="variance share",
    probes=(0.7,),
    bounds=(0.0, 1.0),
    overrides=lambda theta, base: [f"bonds.correlated_fraction={theta!r}", f"bonds.correlation_length={LENGTH!r}"],
    size_dependent=True,
))
