"""Reading TOML configuration files and profiles, with errors that name the file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from ..errors import ConfigError, DataError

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
    from ..store import read_text  # the one guarded reader of small text files

    p = Path(p)
    try:
        data = tomllib.loads(read_text(p, "TOML configuration file"))
    except DataError as exc:
        raise ConfigError(str(exc)) from None
    except (tomllib.TOMLDecodeError, ValueError) as exc:  # ValueError: an integer of too many digits
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    return data
