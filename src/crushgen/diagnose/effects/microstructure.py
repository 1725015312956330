"""A micro-structure scale of its own: the sphere size fixed across classes, as a rock's mineral grains are.

At a fixed sphere count every class is the same grain scaled (the crush is scale-free, no size
effect).  With θ = 1 every grain has the sphere radius that the baseline's count gives in a
10.5 mm sphere (the middle of the 9-12 mm class), so a large grain holds more spheres than a small
one; θ between 0 and 1 lets the count grow as the volume to the power θ.
"""

from . import Effect, register


def _microstructure(theta: float, base) -> list[str]:
    return [f"packing.volume_exponent={theta!r}"]


register(Effect(
    name="microstructure",
    summary="spheres per grain grow as (grain volume)^θ: θ = 1 is one sphere radius in every class "
            "(that of the baseline count in a 10.5 mm sphere), θ = 0 the baseline's fixed count",
    unit="volume exponent",
    probes=(1.0,),
    bounds=(0.0, 1.0),
    overrides=_microstructure,
    size_dependent=True,
))
