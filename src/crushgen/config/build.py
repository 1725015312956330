"""Building one validated crush configuration from its sources (defaults, a base, a profile, a file,
overrides), with errors that name every offending field and its valid range."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from ..errors import ConfigError
from .files import read_toml
from .overrides import merge, overrides_tree
from .profiles import profile_path
from .schema import CrushConfig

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
