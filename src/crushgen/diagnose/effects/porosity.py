"""Porosity of the aggregate: a looser sphere packing, fewer bonds."""

from . import Effect, register

register(Effect(
    name="porosity",
    summary="solid fraction of the packing lowered by θ",
    unit="solid fraction",
    probes=(0.1,),
    bounds=(0.0, 0.15),
    overrides=lambda theta, base: [f"packing.solid_fraction={max(0.3, base.packing.solid_fraction - theta)!r}"],
))
