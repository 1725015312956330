"""Micro-parameters of the bonded-sphere model (Qiu et al., Table 2): parallel bonds with their
Weibull strengths and pre-existing flaws, and the stiffness, friction and mass of the spheres."""

from __future__ import annotations

from pydantic import Field, model_validator

from .grain import SIZE_CLASSES
from .quantities import Count, Density, Length, Pressure, Ratio, Strict

class BondConfig(Strict):
    """Parallel bonds and their Weibull strengths."""

    gap_tolerance: Ratio = Field(0.05, ge=0.0, le=0.5, description="bond pairs with gap < tol × (ri + rj)")
    radius_multiplier: Ratio = Field(1.0, ge=1e-3, le=1.0, description="bond radius = λ min(ri, rj) (PFC λ)")
    weibull_scale: Pressure = Field(8.1e6, ge=1e3, le=1e10, description="Φ of δ = Φ[-ln(1-U)]^(1/t), Pa")
    weibull_shape: Ratio = Field(1.5, gt=0.05, le=50.0, description="t of δ = Φ[-ln(1-U)]^(1/t)")
    cohesion_ratio: Ratio = Field(1.0, ge=1e-3, le=10.0, description="cohesion / tensile strength of each bond")
    strength_scale: Ratio = Field(1.0, ge=1e-3, le=1e4, description="calibration factor on every bond strength")
    strength_types: Count = Field(64, ge=1, le=4096, description="quantile bins of the Weibull law (bond types)")
    radius_types: Count = Field(4, ge=1, le=64, description="bins of bond radius (bond types)")
    flaw_density: Ratio = Field(
        0.0, ge=0.0, le=1e12,
        description="pre-existing penny cracks per m3 of grain (Poisson); bonds crossing a crack are missing",
    )
    flaw_radius: Length = Field(1e-3, gt=1e-5, le=0.05, description="radius of each penny crack, m")
    flaws_per_porosity: Ratio = Field(
        0.0, ge=0.0, le=1e12,
        description="more cracks where the rock is more porous: penny cracks per m3 per 1 % of the class's "
        "measured porosity (bonds.class_porosity), on top of bonds.flaw_density",
    )
    class_porosity: dict[str, Ratio] = Field(
        default_factory=dict,
        description="measured porosity (a fraction, e.g. 0.00874) of each sieve class, as a study's Table 1; "
        "read by bonds.flaws_per_porosity",
    )
    correlated_fraction: Ratio = Field(
        0.0, ge=0.0, le=1.0,
        description="share of the bond-strength variance (normal scores) that is a spatially correlated field",
    )
    correlation_length: Length = Field(2e-3, gt=1e-5, le=0.1, description="correlation length of that field, m")
    weak_plane_factor: Ratio = Field(
        1.0, gt=0.0, le=1.0,
        description="a bedding plane of weak bonds: strengths of the bonds in a band through the grain's centre "
        "(random orientation) times this factor; 1 = no plane",
    )
    weak_plane_width: Length = Field(1e-3, gt=1e-6, le=0.05, description="width of that band, m")

    @model_validator(mode="after")
    def _check_class_porosity(self) -> "BondConfig":
        for size, value in self.class_porosity.items():
            if size not in SIZE_CLASSES:
                raise ValueError(f"bonds.class_porosity: unknown class {size!r}; valid: {', '.join(SIZE_CLASSES)}")
            if not 0.0 <= value < 0.5:
                raise ValueError(f"bonds.class_porosity[{size!r}] = {value:g}: a porosity is a fraction "
                                 "(valid range: ge 0, lt 0.5; 1 % is 0.01)")
        return self

    @property
    def reference_strength(self) -> float:
        """The Weibull scale of the bond strengths as drawn, Φ × strength_scale (Pa): the one place that
        says it.  It is also the study's weak/strong threshold: a bond weaker than it is weak."""
        return self.weibull_scale * self.strength_scale

    def crack_density(self, size_class: str) -> float:
        """Penny cracks per m3 in a grain of ``size_class``: the fixed density plus the porosity-led one."""
        if self.flaws_per_porosity == 0.0:
            return self.flaw_density
        return self.flaw_density + self.flaws_per_porosity * 100.0 * self.class_porosity[size_class]


class MaterialConfig(Strict):
    """Micro-parameters of Table 2 that set stiffness, friction and mass."""

    effective_modulus: Pressure = Field(3.8e9, ge=1e6, le=1e12, description="E* of bonds and contacts, Pa")
    stiffness_ratio: Ratio = Field(1.25, ge=0.01, le=100.0, description="k̄n/k̄s (Table 2: 1e10/8e9)")
    stiffness_scale: Ratio = Field(1.0, ge=1e-3, le=1e4, description="calibration factor on every stiffness")
    density: Density = Field(2650.0, ge=10.0, le=25_000.0, description="solid density of the spheres, kg/m3")
    friction: Ratio = Field(0.1, ge=0.0, le=10.0, description="sphere-sphere friction coefficient μ*")
    platen_friction: Ratio = Field(0.1, ge=0.0, le=10.0, description="sphere-platen friction coefficient")
    friction_angle: Ratio = Field(55.0, ge=0.0, lt=90.0, description="bond friction angle φ̄ (deg; PFC rule only, recorded)")
    restitution: Ratio = Field(0.5, gt=0.0, le=1.0, description="restitution coefficient of unbonded contacts")
