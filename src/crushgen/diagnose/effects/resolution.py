"""Sphere resolution: spheres per grain times 2^θ (bonded-sphere strength depends on it)."""

from . import Effect, register


def _resolution(theta: float, base) -> list[str]:
    return [f"packing.spheres={max(50, round(base.packing.spheres * 2.0**theta))}"]


register(Effect(
    name="resolution",
    summary="spheres per grain times 2^θ",
    unit="log2 factor",
    probes=(-1.0, 1.0),  # the coarser probe first: it is the cheaper one
    bounds=(-1.5, 1.5),
    overrides=_resolution,
))
