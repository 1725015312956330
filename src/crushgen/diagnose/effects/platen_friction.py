"""Friction between the grain and the steel platens."""

from . import Effect, register

register(Effect(
    name="platen_friction",
    summary="sphere-platen friction coefficient plus θ",
    unit="friction coefficient",
    probes=(0.4,),
    bounds=(-0.1, 0.6),
    overrides=lambda theta, base: [f"material.platen_friction={max(0.0, base.material.platen_friction + theta)!r}"],
))
