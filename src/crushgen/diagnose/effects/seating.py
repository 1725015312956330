"""Seating: a grain that does not rest on a stable face but is tilted onto an edge."""

from . import Effect, register

register(Effect(
    name="seating",
    summary="face seating tilted about a random horizontal axis by up to θ degrees",
    unit="deg",
    probes=(30.0,),
    bounds=(0.0, 45.0),
    overrides=lambda theta, base: [f"grain.seating_tilt={theta!r}"],
))
