"""One validated configuration model for a crush, with the reference study's defaults.

Every value that can reach a LAMMPS deck passes through this model: numbers are
checked for type, finiteness and range; choices are enumerations.  Unknown keys
are refused.  Values are stored in SI units (m, Pa, kg, s); in TOML files and
``--set`` overrides they may also be written with a unit suffix, e.g.
``weibull_scale = "8.1 MPa"``.

Defaults follow Qiu et al., Table 2 (see ``data/qiu2023.toml``); where the
study is ambiguous the choice made here is documented next to the field and in
docs/model.md.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from enum import Enum
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

from .errors import ConfigError, DataError
from .units import parse_number, to_si

#: Sieve classes of the study, in mm.
SIZE_CLASSES: dict[str, tuple[float, float]] = {
    "6-9": (6.0, 9.0),
    "9-12": (9.0, 12.0),
    "12-15": (12.0, 15.0),
    "15-18": (15.0, 18.0),
    "18-21": (18.0, 21.0),
}


def _si(dimension: str):
    return BeforeValidator(lambda v: to_si(v, dimension))


def _finite(v: Any) -> Any:
    if isinstance(v, bool):
        raise ValueError("expected a number, got a boolean")
    if isinstance(v, str):  # strictly: pydantic's lax mode reads "nan", "1_5" and full-width digits
        return parse_number(v)
    try:
        finite = not isinstance(v, (int, float)) or math.isfinite(v)
    except OverflowError:  # an integer too large for a float (TOML integers have any length)
        finite = False
    if not finite:
        raise ValueError("must be a finite number")
    return v


def _integer(v: Any) -> Any:
    # pydantic's lax mode would read true/false as 1/0
    if isinstance(v, bool):
        raise ValueError("expected an integer, got a boolean")
    if isinstance(v, str):
        return parse_number(v, integer=True)
    return v


Finite = BeforeValidator(_finite)
Pressure = Annotated[float, _si("pressure")]
Length = Annotated[float, _si("length")]
Speed = Annotated[float, _si("speed")]
Density = Annotated[float, _si("density")]
Seconds = Annotated[float, _si("time")]
Ratio = Annotated[float, Finite]
Count = Annotated[int, BeforeValidator(_integer)]

#: most spheres a grain may hold (the upper bound of packing.spheres)
MAX_SPHERES = 200_000


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)


class SizeClass(str, Enum):
    c6_9 = "6-9"
    c9_12 = "9-12"
    c12_15 = "12-15"
    c15_18 = "15-18"
    c18_21 = "18-21"

    @property
    def bounds_m(self) -> tuple[float, float]:
        lo, hi = SIZE_CLASSES[self.value]
        return lo * 1e-3, hi * 1e-3


class Resolution(str, Enum):
    count = "count"  # a target number of spheres per grain, whatever its size
    radius = "radius"  # a fixed mean sphere radius across sizes


class Seating(str, Enum):
    face = "face"  # rests on its most stable face, as a grain placed on a platen
    random = "random"  # random orientation, lowest point on the platen


class GrainConfig(Strict):
    """Shape and size of the convex polyhedron."""

    size_class: SizeClass = Field(SizeClass.c9_12, description="sieve class, mm")
    size: Length | None = Field(
        None, gt=1e-3, lt=0.1,
        description="sieve size d (m); drawn uniformly within the class when omitted",
    )
    elongation: Ratio = Field(0.75, gt=0.2, le=1.0, description="b/a of the generating ellipsoid (Zingg)")
    flatness: Ratio = Field(0.75, gt=0.2, le=1.0, description="c/b of the generating ellipsoid (Zingg)")
    vertices: Count = Field(30, ge=8, le=500, description="random points whose convex hull is the grain")
    roughness: Ratio = Field(0.15, ge=0.0, lt=0.6, description="radial scatter of hull points (angularity)")
    seating: Seating = Field(Seating.face, description="orientation on the bottom platen")
    seating_tilt: Ratio = Field(
        0.0, ge=0.0, le=90.0,
        description="face seating tilted about a random horizontal axis by up to this angle (deg): imperfect seating",
    )


class PackingConfig(Strict):
    """Sphere assembly inside the polyhedron."""

    resolution: Resolution = Field(Resolution.count, description="count: fixed spheres per grain; radius: fixed radius")
    spheres: Count = Field(2500, ge=50, le=MAX_SPHERES, description="target spheres per grain (resolution=count)")
    sphere_radius: Length = Field(0.3e-3, gt=1e-6, lt=5e-3, description="mean sphere radius (m, resolution=radius)")
    volume_exponent: Ratio = Field(
        0.0, ge=0.0, le=1.0,
        description="resolution=count: spheres = packing.spheres × (V / V_ref)^θ, V the grain's volume and V_ref "
        "that of a sphere of packing.reference_size; 0 = the same count in every grain, 1 = the same sphere radius "
        "in every grain (a micro-structure scale of its own, as a rock's mineral grains)",
    )
    reference_size: Length = Field(10.5e-3, gt=1e-4, le=0.2, description="diameter of the reference sphere of "
                                    "packing.volume_exponent (m; default the middle of the 9-12 mm class)")
    radius_spread: Ratio = Field(0.2, ge=0.0, le=0.5, description="radii uniform in r(1±spread)")
    solid_fraction: Ratio = Field(0.58, ge=0.3, le=0.64, description="target packing density of the aggregate")
    max_overlap: Ratio = Field(0.01, gt=0.0, le=0.1, description="relaxation stops when overlaps are below this × r")
    max_iterations: Count = Field(4000, ge=10, le=100_000, description="relaxation sweeps at most")
    packer: Literal["crushgen", "liggghts"] = Field(
        "crushgen", description="packing engine: crushgen's geometric relaxation, or LIGGGHTS DEM (apt-get install liggghts)"
    )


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
        ld, mat, b = self.loading, self.material, self.bonds
        if ld.platen_speed is not None:
            return ld.platen_speed
        modulus = mat.effective_modulus * mat.stiffness_scale
        sigma_ref = b.weibull_scale * b.strength_scale
        return ld.quasi_static_number * sigma_ref / math.sqrt(mat.density * ld.density_scale * modulus)

    def physics_dict(self) -> dict[str, Any]:
        """Parameters that change the result (not how it is launched).

        Fields added after campaigns were run (``DIGEST_OPTIONAL``) are left out
        while they hold their default, so existing run directories keep their names.
        """
        tree = self.model_dump(mode="json", exclude={"run"})
        for dotted, default in DIGEST_OPTIONAL.items():
            section, key = dotted.split(".")
            if tree[section].get(key) == default:
                del tree[section][key]
        if tree["loading"].get("post_peak_speedup", 1.0) == 1.0:  # the rule's thresholds then change nothing
            for key in ("post_peak_drop", "post_peak_travel", "post_peak_broken"):
                tree["loading"].pop(key, None)
        tree["generation"] = GENERATION
        return tree

    def digest(self) -> str:
        """Stable hash of the physics parameters, used to name run directories."""
        blob = json.dumps(self.physics_dict(), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


#: Version of the grain generator's output: bumped whenever the same configuration and seed
#: would give another grain (packing, bonding or strength drawing changed), so that run
#: directories and sweeps made by an older generator are never mistaken for current ones.
#: 1: up to crushgen commit f48862b; 2: projection packing (a32da5d) and a stop rule that waits
#: for broken bonds (generation-1 campaigns hold a few "crushes" stopped by a seating transient
#: at under 1 MPa with no bond broken); 3: the relaxation sums each sphere's pushes over Verlet lists
#: in sorted order (round-off differences that a jammed packing amplifies to other sphere positions).
GENERATION = 3

#: fields (and their defaults) that the digest omits at their default: the effect library's knobs
DIGEST_OPTIONAL: dict[str, Any] = {
    "packing.packer": "crushgen",
    "grain.seating_tilt": 0.0,
    "packing.volume_exponent": 0.0,
    "packing.reference_size": 10.5e-3,
    "bonds.flaw_density": 0.0,
    "bonds.flaw_radius": 1e-3,
    "bonds.flaws_per_porosity": 0.0,
    "bonds.class_porosity": {},
    "bonds.correlated_fraction": 0.0,
    "bonds.correlation_length": 2e-3,
    "bonds.weak_plane_factor": 1.0,
    "bonds.weak_plane_width": 1e-3,
    "loading.post_peak_speedup": 1.0,
    "loading.intact_speedup": 1.0,
    "loading.intact_broken": 0.005,
    "loading.mass_floor": 0.0,
    "loading.post_peak_drop": 0.7,
    "loading.post_peak_travel": 0.01,
    "loading.post_peak_broken": 0.1,
}


def _describe(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        field = ".".join(str(p) for p in e["loc"]) or "(config)"
        msg = e["msg"]
        ctx = e.get("ctx") or {}
        bounds = [f"{k} {v}" for k, v in ctx.items() if k in ("gt", "ge", "lt", "le")]
        if e["type"] == "extra_forbidden":
            msg = "unknown key"
        elif e["type"] == "enum":
            msg = f"invalid choice {e.get('input')!r}; valid: {ctx.get('expected', '')}"
        elif e["type"] == "dict_type":
            shown = repr(e.get("input"))
            msg = (f"expected a table of sieve class = value, such as {{\"9-12\" = 0.00874}}; got "
                   f"{shown[:60] + '…' if len(shown) > 60 else shown}")
        if bounds and "valid range" not in msg:
            msg += f" (valid range: {', '.join(bounds)})"
        lines.append(f"{field}: {msg}")
    return "invalid configuration:\n  " + "\n  ".join(lines)


def _set_path(tree: dict, dotted: str, value: Any) -> None:
    keys = dotted.split(".")
    node = tree
    for k in keys[:-1]:
        node = node.setdefault(k, {})
        if not isinstance(node, dict):
            raise ConfigError(f"{dotted}: {k} is not a section")
    node[keys[-1]] = value


def _parse_override(item: str) -> tuple[str, Any]:
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected key=value, e.g. bonds.weibull_shape=1.5")
    key, raw = item.split("=", 1)
    key, raw = key.strip(), raw.strip()
    if any(c in raw for c in "\n\r\u2028\u2029\x0b\x0c\x1c\x1d\x1e\x85"):
        # parsed as the TOML document 'v = <raw>', the text after a line break would be more TOML and be dropped
        raise ConfigError(f"--set {key}: the value spans several lines; give one value on one line")
    try:  # TOML literal (number, bool, quoted string); bare words stay strings
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw
    except ValueError:  # an integer of more digits than Python converts
        raise ConfigError(f"--set {key}: the number has {len(raw)} characters; not a configuration value") from None
    if isinstance(value, (int, float)) and not isinstance(value, bool) and "_" in raw:
        # TOML reads 1_5 as 15; on a command line that is a typo far more often than a digit separator
        raise ConfigError(f"--set {key}={raw}: write the number without '_' (TOML would read it as {value!r})")
    return key, value


def overrides_tree(overrides: list[str]) -> dict[str, Any]:
    """``["bonds.strength_scale=20", ...]`` as a nested dict (the shape of a TOML config file)."""
    tree: dict[str, Any] = {}
    for item in overrides:
        key, value = _parse_override(item)
        _set_path(tree, key, value)
    return tree


#: calibrated profiles shipped with crushgen (``--profile NAME``)
PROFILE_DIR = Path(__file__).parent / "profiles"


#: the profile the command line applies when ``--profile`` is not given: the study's basalt,
#: calibrated at the default resolution, so that a bare ``crushgen crush`` gives laboratory strengths
DEFAULT_PROFILE = "qiu2023-basalt"
#: ``--profile none``: Table 2 as published, no calibration applied
NO_PROFILE = "none"


def shipped_profiles() -> list[str]:
    return sorted(p.stem for p in PROFILE_DIR.glob("*.toml"))


def command_profile(name: str | None) -> str | None:
    """The profile a command runs with: ``name``; the default profile when ``name`` is None; no
    profile for ``"none"`` (or when the default profile is not installed).
    """
    if name is None:
        return DEFAULT_PROFILE if DEFAULT_PROFILE in shipped_profiles() else None
    if str(name).lower() == NO_PROFILE:
        return None
    return name


def profile_provenance(name: str | Path) -> dict[str, Any]:
    """The ``[profile]`` block of a profile (empty for a plain configuration file)."""
    block = read_toml_document(profile_path(name)).get("profile", {})
    return block if isinstance(block, dict) else {}


def profile_resolution_warning(cfg: "CrushConfig", name: str | Path | None) -> str | None:
    """Why ``cfg``'s strengths are not those the profile was calibrated for, or None.

    A profile's bond-strength scale holds at the sphere resolution it was fitted at: a
    bonded-sphere grain's strength moves with the sphere count, so a run at another resolution
    gets strengths the calibration did not check.
    """
    if name is None:
        return None
    res = profile_provenance(name).get("resolution")
    if not isinstance(res, dict):
        return None
    pk = cfg.packing
    if res.get("mode") != pk.resolution.value:
        now = f"resolution = '{pk.resolution.value}'"
    elif pk.resolution.value == "count" and res.get("spheres") != pk.spheres:
        now = f"{pk.spheres} spheres"
    elif pk.resolution.value == "count" and res.get("volume_exponent", 0.0) != pk.volume_exponent:
        now = f"spheres growing as the volume to the power {pk.volume_exponent:g}"
    elif pk.resolution.value == "radius" and not math.isclose(res.get("sphere_radius_m", -1.0), pk.sphere_radius, rel_tol=1e-6):
        now = f"sphere radius {pk.sphere_radius * 1e3:g} mm"
    else:
        return None
    at = (f"{res.get('spheres')} spheres" if res.get("mode") == "count"
          else f"sphere radius {float(res.get('sphere_radius_m', float('nan'))) * 1e3:g} mm")
    return (f"profile {name} was calibrated at {at}; this run uses {now}, so its strengths are not "
            f"calibrated (calibrate at this resolution, or use the profile's)")


def profile_path(name: str | Path) -> Path:
    """A profile given by name (shipped) or by path; a clear error listing the shipped ones."""
    p = Path(name)
    if p.suffix == ".toml" and p.exists():
        return p
    shipped = PROFILE_DIR / f"{name}.toml"
    if shipped.exists():
        return shipped
    raise ConfigError(f"--profile {name!s}: no such profile file or shipped profile; shipped: {', '.join(shipped_profiles()) or 'none'}")


def read_toml(p: str | Path) -> dict[str, Any]:
    """A configuration file or profile as a nested dict (its ``[profile]`` provenance block left out).

    Raises
    ------
    ConfigError
        As :func:`read_toml_document`.
    """
    data = read_toml_document(p)
    data.pop("profile", None)  # provenance block of calibrated profiles
    return data


def read_toml_document(p: str | Path) -> dict[str, Any]:
    """A TOML file as it is, ``[profile]`` block included.

    Raises
    ------
    ConfigError
        Naming the file when it is missing, not a regular file, unreadable, not UTF-8 or not TOML.
    """
    from .store import read_text  # the one guarded reader of small text files

    p = Path(p)
    try:
        data = tomllib.loads(read_text(p, "TOML configuration file"))
    except DataError as exc:
        raise ConfigError(str(exc)) from None
    except (tomllib.TOMLDecodeError, ValueError) as exc:  # ValueError: an integer of too many digits
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return data


def load_config(
    path: str | Path | None = None,
    overrides: list[str] | None = None,
    base: dict[str, Any] | None = None,
    profile: str | Path | None = None,
) -> CrushConfig:
    """Build a validated :class:`CrushConfig` from defaults, a profile, a TOML file and ``key=value`` overrides.

    Later sources win: defaults < ``base`` < ``profile`` < ``path`` < ``overrides``.

    Raises
    ------
    ConfigError
        Naming every offending field with its valid range.
    """
    tree: dict[str, Any] = json.loads(json.dumps(base)) if base else {}
    if profile is not None:
        merge(tree, read_toml(profile_path(profile)))
    if path is not None:
        merge(tree, read_toml(Path(path)))
    merge(tree, overrides_tree(overrides or []))
    try:
        return CrushConfig.model_validate(tree)
    except ValidationError as exc:
        raise ConfigError(_describe(exc)) from None


def merge(into: dict, new: dict) -> dict:
    """Merge the nested dict ``new`` into ``into`` (``new`` wins) and return ``into``."""
    for k, v in new.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            merge(into[k], v)
        else:
            into[k] = v
    return into
