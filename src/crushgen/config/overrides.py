"""``--set key=value`` overrides: each value read as a TOML literal, nested into a configuration tree,
and merged over the other sources of a configuration."""

from __future__ import annotations

import tomllib
from typing import Any

from ..errors import ConfigError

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


def merge(into: dict, new: dict) -> dict:
    """Merge the nested dict ``new`` into ``into`` (``new`` wins) and return ``into``."""
    for k, v in new.items():
        if isinstance(v, dict) and isinstance(into.get(k), dict):
            merge(into[k], v)
        else:
            into[k] = v
    return into
