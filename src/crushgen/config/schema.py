"""One validated configuration of a crush: its sections assembled, the checks that span them, its digest.

Every value that can reach a LAMMPS deck passes through this model: numbers are checked for type,
finiteness and range; choices are enumerations.  Unknown keys are refused.  Defaults follow Qiu et
al., Table 2 (see ``data/qiu2023.toml``); where the study is ambiguous the choice made here is
documented next to the field and in docs/model.md.
"""

from __future__ import annotations

from typing import Any

from pydantic import Field, model_validator

from .digest import digest_of, physics_parameters
from .grain import MAX_SPHERES, GrainConfig, PackingConfig, Resolution
from .loading import LoadingConfig, top_platen_speed
from .micro import BondConfig, MaterialConfig
from .quantities import Count, Seconds, Strict

class RunConfig(Strict):
    """How the engine is launched."""

    mpi_ranks: Count = Field(1, ge=1, le=1024, description="MPI ranks per crush")
    timeout: Seconds = Field(3600.0, gt=0.0, le=30 * 86400.0, description="wall-clock limit per crush, s")
    stall_timeout: Seconds = Field(
        600.0, gt=0.0, le=30 * 86400.0,
        description="stall watchdog: kill a crush whose log and tables have not changed for this long, s",
    )



class CrushConfig(Strict):
    """Everything that defines one crush; its hash names the run directory."""

    seed: Count = Field(1, ge=0, lt=2**63, description="seed of geometry, packing and strengths")
    grain: GrainConfig = GrainConfig()
    packing: PackingConfig = PackingConfig()
    bonds: BondConfig = BondConfig()
    material: MaterialConfig = MaterialConfig()
    loading: LoadingConfig = LoadingConfig()
    run: RunConfig = RunConfig()

    @model_validator(mode="after")
    def _check_size(self) -> "CrushConfig":
        if self.grain.size is not None:
            lo, hi = self.grain.size_class.bounds_m
            if not lo <= self.grain.size <= hi:
                raise ValueError(
                    f"grain.size = {self.grain.size * 1e3:g} mm lies outside class "
                    f"{self.grain.size_class.value} mm (valid range {lo * 1e3:g}-{hi * 1e3:g} mm)"
                )
        return self

    @model_validator(mode="after")
    def _check_resolution(self) -> "CrushConfig":
        """With resolution = 'radius' the sphere count follows from the grain: refuse an absurd one now.

        The count is estimated, before anything is built, from the largest grain the class (or the
        fixed size) can give: the generating ellipsoid itself, whose intermediate axis is the sieve
        size.  The polyhedron lies inside it, so the estimate errs on the large side.
        """
        pk, g = self.packing, self.grain
        d = g.size if g.size is not None else g.size_class.bounds_m[1]
        if pk.resolution is Resolution.count:
            # the ellipsoid's volume π d³ f / (6 e) against the reference sphere's π d_ref³ / 6
            n = pk.spheres * ((d / pk.reference_size) ** 3 * g.flatness / g.elongation) ** pk.volume_exponent
            if n > MAX_SPHERES:
                raise ValueError(
                    f"packing.volume_exponent = {pk.volume_exponent:g} would put about {n:.3g} spheres into a grain "
                    f"of up to {d * 1e3:g} mm (class {g.size_class.value} mm), more than the {MAX_SPHERES} allowed "
                    "(lower packing.spheres or packing.volume_exponent, or raise packing.reference_size)"
                )
            return self
        mean_cube = 1.0 + pk.radius_spread**2
        # solid_fraction × ellipsoid volume / mean sphere volume, the ellipsoid's semi-axes d/(2e), d/2, d f/2
        per_r3 = pk.solid_fraction * d**3 * g.flatness / (8.0 * g.elongation * mean_cube)
        n = per_r3 / pk.sphere_radius**3
        if n > MAX_SPHERES:
            r_min = (per_r3 / MAX_SPHERES) ** (1.0 / 3.0)
            raise ValueError(
                f"packing.sphere_radius = {pk.sphere_radius * 1e3:g} mm would put about {n:.3g} spheres into a "
                f"grain of up to {d * 1e3:g} mm (class {g.size_class.value} mm), more than the {MAX_SPHERES} "
                f"allowed (valid range for this grain: packing.sphere_radius >= {r_min * 1e3:.3g} mm; "
                f"or use packing.resolution = 'count')"
            )
        return self

    @model_validator(mode="after")
    def _check_flaw_porosity(self) -> "CrushConfig":
        b, size = self.bonds, self.grain.size_class.value
        if b.flaws_per_porosity > 0 and size not in b.class_porosity:
            given = ", ".join(b.class_porosity) or "none"
            raise ValueError(f"bonds.class_porosity has no porosity for class {size} (given: {given}); "
                             "bonds.flaws_per_porosity needs the porosity of every class it crushes")
        return self

    def platen_speed(self) -> float:
        """Top platen speed (m/s): the configured one, else the quasi-static speed
        (:func:`~crushgen.config.loading.top_platen_speed`)."""
        return top_platen_speed(self.loading, self.material, self.bonds)

    def physics_dict(self) -> dict[str, Any]:
        """Parameters that change the result (not how it is launched).

        Fields added after campaigns were run (``DIGEST_OPTIONAL``) are left out
        while they hold their default, so existing run directories keep their names.
        """
        return physics_parameters(self.model_dump(mode="json", exclude={"run"}))

    def digest(self) -> str:
        """Stable hash of the physics parameters, used to name run directories."""
        return digest_of(self.physics_dict())
