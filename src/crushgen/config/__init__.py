"""One validated configuration model for a crush, with the reference study's defaults.

Every value that can reach a LAMMPS deck passes through this model: numbers are
checked for type, finiteness and range; choices are enumerations.  Unknown keys
are refused.  Values are stored in SI units (m, Pa, kg, s); in TOML files and
``--set`` overrides they may also be written with a unit suffix, e.g.
``weibull_scale = "8.1 MPa"``.

Defaults follow Qiu et al., Table 2 (see ``data/qiu2023.toml``); where the
study is ambiguous the choice made here is documented next to the field and in
docs/model.md.

The parts, from the bottom up: ``quantities`` (unit-aware number types), ``grain``
(sieve classes, shape, sphere packing), ``micro`` (bonds and contact material),
``loading`` (platens, stop rules, quasi-static speed), ``digest`` (what names a run
directory), ``schema`` (the whole crush); above them ``overrides`` (``--set``),
``files`` (TOML files), ``profiles`` (shipped calibrations) and ``build``
(:func:`load_config`).  Every name is importable from ``crushgen.config``.
"""

from __future__ import annotations

from ..errors import ConfigError, DataError
from .build import load_config
from .digest import DIGEST_OPTIONAL, GENERATION
from .files import read_toml, read_toml_document
from .grain import MAX_SPHERES, SIZE_CLASSES, GrainConfig, PackingConfig, Resolution, Seating, SizeClass
from .loading import LoadingConfig
from .micro import BondConfig, MaterialConfig
from .overrides import merge, overrides_tree
from .profiles import (DEFAULT_PROFILE, NO_PROFILE, PROFILE_DIR, command_profile, profile_path, profile_provenance,
                       profile_resolution_warning, shipped_profiles)
from .quantities import Count, Density, Finite, Length, Pressure, Ratio, Seconds, Speed, Strict
from .schema import CrushConfig, RunConfig

__all__ = [
    "BondConfig", "ConfigError", "Count", "CrushConfig", "DEFAULT_PROFILE", "DIGEST_OPTIONAL", "DataError", "Density",
    "Finite", "GENERATION", "GrainConfig", "Length", "LoadingConfig", "MAX_SPHERES", "MaterialConfig", "NO_PROFILE",
    "PROFILE_DIR", "PackingConfig", "Pressure", "Ratio", "Resolution", "RunConfig", "SIZE_CLASSES", "Seating",
    "Seconds", "SizeClass", "Speed", "Strict", "command_profile", "load_config", "merge", "overrides_tree",
    "profile_path", "profile_provenance", "profile_resolution_warning", "read_toml", "read_toml_document",
    "shipped_profiles",
]
