"""Loading of the grain between two platens: platen speed, damping, time step and the stop rules,
and the quasi-static platen speed that follows from the grain's stiffness and bond strength."""

from __future__ import annotations

import math

from pydantic import Field, model_validator

from .micro import BondConfig, MaterialConfig
from .quantities import Length, Ratio, Speed, Strict

class LoadingConfig(Strict):
    """Platens, damping, time step and the stop rule."""

    platen_speed: Speed | None = Field(
        None, ge=1e-9, le=10.0,
        description="top platen speed, m/s (default: from quasi_static_number, see CrushConfig.platen_speed)",
    )
    quasi_static_number: Ratio = Field(
        0.01, ge=1e-6, le=1.0,
        description="I = v·sqrt(ρ S E*)/σ_ref: platen speed over wave speed, relative to the bond failure strain",
    )
    density_scale: Ratio = Field(100.0, ge=1.0, le=1e6, description="mass scaling S (effective speed v·√S)")
    local_damping: Ratio = Field(0.7, ge=0.0, lt=1.0, description="PFC local damping (fix damping/cundall)")
    bond_damping: Ratio = Field(0.05, ge=0.0, le=1.0, description="viscous bond damping, fraction of critical")
    # the time step follows the lightest sphere; in a quasi-static crush the smallest spheres' inertia
    # hardly matters, so giving them more mass (PFC's density scaling) buys a longer step for all
    mass_floor: Ratio = Field(
        0.0, ge=0.0, le=1.0,
        description="no sphere lighter than this × the mass of a sphere of the mean radius (the smaller "
        "spheres' density raised to it); the time step then follows the lightest sphere so made; 0: every "
        "sphere its true mass",
    )
    timestep_factor: Ratio = Field(
        0.2, ge=1e-3, le=0.5,
        description="dt = factor × sqrt(m_min / k_max) (0.3 still converged, 0.4 breaks bonds before the load: "
        "benchmarks/results/convergence-timestep_factor.md)",
    )
    # the defaults run on until the grain has come apart, as the failure modes judge its fragments; for a
    # strength-only study 0.6 / 0.01 / 0.15 costs a third fewer steps with the same σ0 and m but sees Mode I
    # a third as often (benchmarks/results/stop_rules.md)
    stop_drop: Ratio = Field(0.3, gt=0.0, lt=1.0, description="stop once force < stop_drop × peak ...")
    stop_travel: Ratio = Field(0.03, ge=0.0, le=0.5, description="... and travel past the peak > this × gap")
    stop_broken: Ratio = Field(
        0.02, ge=0.0, le=0.5,
        description="... and at least this share of the bonds broken: a grain that rolls or seats under the "
        "platen, with its first contact sphere knocked away, is not crushed yet",
    )
    max_travel: Ratio = Field(0.3, gt=0.0, le=0.9, description="never move the platen more than this × gap")
    # before the first bonds break the grain is elastic: a faster platen there only shortens the climb,
    # which is about an eighth of a crush's steps (benchmarks/results/approach.md)
    intact_speedup: Ratio = Field(
        1.0, ge=1.0, le=8.0,
        description="platen speed × this until intact_broken of the bonds are broken, then the quasi-static "
        "speed; 1: constant speed",
    )
    intact_broken: Ratio = Field(
        0.005, gt=0.0, le=0.05,
        description="share of the bonds broken that ends the fast intact phase (below stop_broken and "
        "post_peak_broken, so that neither rule can fire at the fast speed)",
    )
    # once the grain has failed its crushing force is known and the rest of the crush only decides its
    # fragments: the platen may finish faster
    post_peak_speedup: Ratio = Field(
        1.0, ge=1.0, le=20.0,
        description="platen speed × this once the force has fallen past the peak (post_peak_drop, "
        "post_peak_travel, post_peak_broken); 1: constant speed",
    )
    post_peak_drop: Ratio = Field(
        0.7, gt=0.0, lt=1.0, description="speed up once the moving platen's force < this × its peak ...",
    )
    post_peak_travel: Ratio = Field(
        0.01, ge=0.0, le=0.5, description="... and the travel past that peak > this × gap ...",
    )
    # an early drop, the first contact sphere knocked away, breaks about 2 % of the bonds; a crushing
    # peak a quarter of them
    post_peak_broken: Ratio = Field(
        0.1, ge=0.0, le=1.0, description="... and at least this share of the bonds broken",
    )
    output_interval: Length = Field(2e-6, gt=0.0, le=1e-3, description="platen travel between table rows, m")
    dump_interval: Length = Field(0.0, ge=0.0, le=1e-2, description="platen travel between dumps, m (0: no dumps)")

    @model_validator(mode="after")
    def _check_intact_phase(self) -> "LoadingConfig":
        if self.intact_speedup > 1.0:
            for name in ("stop_broken", *(("post_peak_broken",) if self.post_peak_speedup > 1.0 else ())):
                if self.intact_broken >= getattr(self, name):
                    raise ValueError(
                        f"loading.intact_broken = {self.intact_broken:g} must be below loading.{name} = "
                        f"{getattr(self, name):g} when loading.intact_speedup > 1 (valid range: gt 0, lt "
                        f"{getattr(self, name):g}): the fast intact phase must end before that rule can act")
        return self


def top_platen_speed(loading: LoadingConfig, material: MaterialConfig, bonds: BondConfig) -> float:
    """Top platen speed (m/s): the configured one, else the quasi-static speed.

    A crush is quasi-static when the platen moves slowly compared with the
    elastic waves that carry its load through the grain, measured against
    the strain at which bonds fail: (v/c)/ε_f = v·sqrt(ρ S E*)/σ_ref = I,
    with c = sqrt(E*/(ρ S)) the wave speed of the mass-scaled solid and
    ε_f = σ_ref/E* (σ_ref = strength_scale × Φ).  Weak bonds fail at small
    strains and need a slower platen.  At I = 0.01 the support's peak force (the
    crushing force) is 1.00× that of a 4× slower crush; the moving platen's, which
    also carries a drag, is 1.15× (benchmarks/quasi_static.py).
    """
    ld, mat, b = loading, material, bonds
    if ld.platen_speed is not None:
        return ld.platen_speed
    modulus = mat.effective_modulus * mat.stiffness_scale
    sigma_ref = b.reference_strength
    return ld.quasi_static_number * sigma_ref / math.sqrt(mat.density * ld.density_scale * modulus)
