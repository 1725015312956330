"""Calibrated profiles shipped with crushgen: finding one by name or path, listing them, the default
one, and whether a run's sphere resolution is the one its profile was calibrated at."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .files import read_toml_document
from .schema import CrushConfig

#: calibrated profiles shipped with crushgen (``--profile NAME``)
PROFILE_DIR = Path(__file__).parent.parent / "profiles"  # crushgen/profiles, beside this package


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
