"""Pre-existing microcracks: more of them in a larger grain (weakest link)."""

from . import Effect, register

#: crack radius of the effect; θ is the crack density
RADIUS = 2e-3

register(Effect(
    name="flaws",
    summary="penny cracks of radius 2 mm, θ per cm³ of grain (Poisson): bonds across a crack are missing",
    unit="cracks/cm³",
    probes=(15.0,),
    bounds=(0.0, 25.0),
    overrides=lambda theta, base: [f"bonds.flaw_density={theta * 1e6!r}", f"bonds.flaw_radius={RADIUS!r}"],
    size_dependent=True,
))
