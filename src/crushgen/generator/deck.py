"""Render a self-contained run directory for one crush from the Jinja templates.

The templates receive numbers only: the environment's ``finalize`` hook refuses
anything that is not a finite int or float, so no string from a user (or
anywhere else) can ever become a LAMMPS command.  File names in the deck are
literals of the template.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..config import ConfigError, CrushConfig
from ..errors import MissingData
from ..store import BOND_TABLE, BOND_TYPES, DATA, DECK, RESULT, SPHERES, RunDir, failure_bonds
from ..templates import DECKS
from .grain import Grain, build_grain, sphere_table
from .micro import bond_coefficients, contact_stiffness, critical_timestep, mass_floor_radius, sphere_densities



_ENV = DECKS  # numbers only, StrictUndefined (see crushgen.templates)


@dataclass(frozen=True)
class DeckParameters:
    """Derived numbers of the deck, recorded in the manifest."""

    dt: float
    critical_dt: float
    density_scaled: float
    #: spheres smaller than this carry its sphere's mass (loading.mass_floor); the lightest sphere's radius
    floor_radius: float
    speed: float
    z_top0: float
    gap0: float
    out_every: int
    chunk: int
    max_chunks: int
    stop_travel: float
    max_travel: float
    kn_pair: float
    kn_wall: float
    skin: float
    ghost_cutoff: float


#: LAMMPS reads step intervals (thermo, fix print, dump, run N) and loop counts as 32-bit integers
INT_LIMIT = 2**31 - 1

#: the configuration fields each derived deck number follows from, named in refusals
_SOURCES = {
    "time step": "material.effective_modulus, material.stiffness_scale, material.density, loading.density_scale "
                 "and loading.timestep_factor",
    "platen speed": "loading.platen_speed, or loading.quasi_static_number with bonds.weibull_scale, "
                    "bonds.strength_scale, material.effective_modulus, material.stiffness_scale, material.density "
                    "and loading.density_scale",
    "steps between table rows": "loading.output_interval / (platen speed × time step): raise loading.platen_speed "
                                "(or loading.quasi_static_number) or lower loading.output_interval",
    "steps between dumps": "loading.dump_interval / (platen speed × time step): lower loading.dump_interval "
                           "(0: no dumps) or raise loading.platen_speed",
    "steps per chunk": "the platen gap / (platen speed × time step): raise loading.platen_speed "
                       "(or loading.quasi_static_number)",
    "chunks at most": "loading.max_travel × gap / (platen speed × time step × steps per chunk): lower "
                      "loading.max_travel",
    "bond coefficients": "bonds.radius_multiplier, bonds.weibull_scale, bonds.weibull_shape, bonds.strength_scale, "
                         "bonds.cohesion_ratio, material.effective_modulus, material.stiffness_scale, "
                         "material.stiffness_ratio and loading.bond_damping",
    "contact stiffness": "material.effective_modulus, material.stiffness_scale and material.stiffness_ratio",
}


def _refuse(what: str, value: Any, valid: str) -> ConfigError:
    return ConfigError(
        f"the deck's {what} would be {value!r} (valid range: {valid}); it follows from {_SOURCES[what]}"
    )


def _positive(what: str, value: float) -> float:
    """A float of the deck: finite and > 0, else a ConfigError naming the fields it follows from."""
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise _refuse(what, value, "a finite number > 0")
    return value


def _steps(what: str, value: float) -> int:
    """A step count of the deck: at least 1 and at most INT_LIMIT (a ConfigError otherwise)."""
    if not (math.isfinite(value) and value <= INT_LIMIT):
        raise _refuse(what, float(value), f"1-{INT_LIMIT} steps")
    return max(1, round(value))


def deck_parameters(grain: Grain, cfg: CrushConfig) -> DeckParameters:
    """The derived numbers of the deck.

    Raises
    ------
    ConfigError
        When a number is not finite or a step count exceeds what LAMMPS reads (configurations
        valid field by field whose combination is not), naming the fields it follows from.
    """
    ld = cfg.loading
    rho = cfg.material.density * ld.density_scale
    r_mean, r_max = float(grain.radii.mean()), float(grain.radii.max())
    floor_radius = mass_floor_radius(grain.radii.min(), r_mean, ld.mass_floor)
    crit = _positive("time step", critical_timestep(cfg.material, floor_radius, rho))
    dt = _positive("time step", ld.timestep_factor * crit)
    speed = _positive("platen speed", cfg.platen_speed())
    step_travel = _positive("platen speed", speed * dt)
    z_top0 = float((grain.positions[:, 2] + grain.radii).max() + 1e-3 * r_mean)
    out_every = _steps("steps between table rows", ld.output_interval / step_travel)
    # test the stop rule every 0.25 % of the gap (in whole table intervals)
    intervals = _steps("steps per chunk", 0.0025 * z_top0 / (out_every * step_travel))
    chunk = _steps("steps per chunk", out_every * intervals)
    chunks = ld.max_travel * z_top0 / (chunk * step_travel)
    max_chunks = _steps("chunks at most", math.ceil(chunks) + 2 if math.isfinite(chunks) else chunks)
    contact = contact_stiffness(cfg.material, r_mean)
    for k in (contact.kn_pair, contact.kt_pair, contact.kn_wall, contact.kt_wall):
        _positive("contact stiffness", k)
    skin = 0.3 * r_mean
    return DeckParameters(
        dt=dt,
        critical_dt=crit,
        density_scaled=rho,
        floor_radius=floor_radius,
        speed=speed,
        z_top0=z_top0,
        gap0=z_top0,
        out_every=out_every,
        chunk=chunk,
        max_chunks=max_chunks,
        stop_travel=ld.stop_travel * z_top0,
        max_travel=ld.max_travel * z_top0,
        kn_pair=contact.kn_pair,
        kn_wall=contact.kn_wall,
        skin=skin,
        ghost_cutoff=4.0 * r_max * (1.0 + cfg.bonds.gap_tolerance) + skin,
    )


def _check_coefficients(coeffs) -> None:
    values = coeffs.drop(columns="type").to_numpy(dtype=float)
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise _refuse("bond coefficients", f"{coeffs.columns[col + 1]} = {values[row, col]!r} (bond type "
                      f"{int(coeffs['type'].iloc[row])})", "finite numbers")


def _bond_coefficients(grain: Grain, cfg: CrushConfig, p: DeckParameters):
    # the damping follows the raised masses only where they are raised (true masses: every bond's own)
    floor = p.floor_radius if cfg.loading.mass_floor > 0 else 0.0
    return bond_coefficients(grain.bonds.types, cfg.material, cfg.loading, p.density_scaled, floor)


def _render_files(grain: Grain, cfg: CrushConfig, p: DeckParameters, coeffs) -> dict[str, str]:
    _check_coefficients(coeffs)
    contact = contact_stiffness(cfg.material, float(grain.radii.mean()))
    ld = cfg.loading
    dump_every = 0
    if ld.dump_interval > 0:
        every = ld.dump_interval / (p.speed * p.dt)
        # an interval beyond the run's last possible step dumps step 0 only, as that last step + 1 does
        dump_every = _steps("steps between dumps", min(every, p.chunk * (p.max_chunks + 1) + 1))
    deck = _ENV.get_template("in.crush.j2").render(
        ghost_cutoff=p.ghost_cutoff,
        skin=p.skin,
        out_every=p.out_every,
        bond_types=coeffs.to_dict("records"),
        kn_pair=contact.kn_pair,
        kt_pair=contact.kt_pair,
        kn_wall=contact.kn_wall,
        kt_wall=contact.kt_wall,
        restitution=cfg.material.restitution,
        friction=cfg.material.friction,
        platen_friction=cfg.material.platen_friction,
        local_damping=ld.local_damping,
        speed=p.speed,
        z_top0=p.z_top0,
        n_bonds=grain.n_bonds,
        dt=p.dt,
        thermo_every=p.chunk,
        dump_every=dump_every,
        max_travel=p.max_travel,
        stop_travel=p.stop_travel,
        stop_drop=ld.stop_drop,
        stop_broken=failure_bonds(ld.stop_broken, grain.n_bonds),
        chunk=p.chunk,
        max_chunks=p.max_chunks,
        speedup=ld.post_peak_speedup,
        speed_extra=p.speed * (ld.post_peak_speedup - 1.0),
        fast_drop=ld.post_peak_drop,
        fast_travel=ld.post_peak_travel * p.z_top0,
        fast_broken=int(np.ceil(ld.post_peak_broken * grain.n_bonds)),
        slow_rise=0.5 * (1.0 + ld.post_peak_drop),
        chunk_cut=_chunk_cut(p, ld.post_peak_speedup),
        intact_speedup=ld.intact_speedup,
        intact_extra=p.speed * (ld.intact_speedup - 1.0),
        intact_broken=int(np.ceil(ld.intact_broken * grain.n_bonds)),
        intact_cut=_chunk_cut(p, ld.intact_speedup),
    )
    x, r = grain.positions, grain.radii
    span = float(np.ptp(x[:, :2], axis=0).max()) + 2 * float(r.max())
    centre = x[:, :2].mean(axis=0)
    densities = sphere_densities(r, p.density_scaled, p.floor_radius)
    atoms = zip(range(1, grain.n_spheres + 1), (2 * r).tolist(), densities.tolist(), *x.T.tolist())
    b = grain.bonds.bonds
    data = _ENV.get_template("grain.data.j2").render(
        n_atoms=grain.n_spheres,
        n_bonds=grain.n_bonds,
        n_bond_types=len(grain.bonds.types),
        xlo=centre[0] - 2.5 * span, xhi=centre[0] + 2.5 * span,
        ylo=centre[1] - 2.5 * span, yhi=centre[1] + 2.5 * span,
        zlo=-0.5 * p.gap0, zhi=1.5 * p.gap0,
        atoms=atoms,
        bonds=zip(b["bond"].tolist(), b["type"].tolist(), b["id1"].tolist(), b["id2"].tolist()),
    )
    return {DECK: deck, DATA: data}


def _versions() -> dict[str, str]:
    import jinja2 as j
    import scipy

    return {"crushgen": __version__, "numpy": np.__version__, "scipy": scipy.__version__, "jinja2": j.__version__}


def write_run_dir(grain: Grain, cfg: CrushConfig, path: Path) -> Path:
    """Write deck, data file, bond tables and manifest (with the files' digests) into ``path`` atomically."""
    p = deck_parameters(grain, cfg)
    coeffs = _bond_coefficients(grain, cfg, p)
    files = _render_files(grain, cfg, p, coeffs)

    def write_inputs(tmp: Path) -> None:
        for name, text in files.items():
            (tmp / name).write_text(text)
        grain.bonds.bonds.to_csv(tmp / BOND_TABLE, index=False, float_format="%.9g")
        grain.bonds.types.merge(coeffs, on="type").to_csv(tmp / BOND_TYPES, index=False, float_format="%.9g")
        sphere_table(grain).to_csv(tmp / SPHERES, index=False, float_format="%.9g")

    manifest = {
        "crushgen_version": __version__,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "digest": cfg.digest(),
        "seed": cfg.seed,
        "size_class": cfg.grain.size_class.value,
        "config": cfg.model_dump(mode="json"),
        "grain": grain.summary(),
        "deck": asdict(p),
        "weak_strong_threshold": cfg.bonds.reference_strength,
        "versions": _versions(),
    }
    return RunDir.create(path, write_inputs, manifest).path


def _chunk_cut(p: DeckParameters, speedup: float) -> int:
    """Steps a chunk loses at ``speedup`` times the speed, so that it is about as long in travel as a
    slow chunk (and still a whole number of table rows)."""
    return p.chunk - p.out_every * max(1, round(p.chunk / p.out_every / speedup))


def run_dir_name(cfg: CrushConfig) -> str:
    return f"crush-{cfg.grain.size_class.value}-seed{cfg.seed}-{cfg.digest()[:10]}"


def render(cfg: CrushConfig, out_root: str | Path) -> Path:
    """Generate the grain of ``cfg`` and write its run directory under ``out_root``.

    The directory is named by the configuration's hash.  An existing directory rendered for the
    same hash is reused when its files still match the digests recorded at render time; one made
    before digests were recorded is rendered again unless it holds a finished crush.

    Raises
    ------
    ConfigError
        When the configuration cannot make a grain or a deck (nothing is written).
    DataError
        When the existing directory's deck or data changed since rendering (naming the file).
    """
    root = Path(out_root)
    run = RunDir(root / run_dir_name(cfg))
    if run.config_digest() == cfg.digest():
        if run.has_digests():
            try:
                run.verify()
                return run.path
            except MissingData:
                if (run / RESULT).exists():
                    raise
                # an unfinished crush whose inputs are gone (a light copy of a running campaign keeps
                # only manifests): nothing finished is lost by rendering it again
        if (run / RESULT).exists():
            return run.path  # a finished crush of an older crushgen: kept for reading, never run again
    grain = build_grain(cfg)  # a refused configuration (ConfigError) creates no directory
    root.mkdir(parents=True, exist_ok=True)
    return write_run_dir(grain, cfg, run.path)
