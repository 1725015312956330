"""The effect library: physical effects the baseline model leaves out.

Each effect is one module in this package that calls :func:`register` once.
An effect maps a strength θ (θ = 0 is the baseline) to configuration
overrides that the generator and templates already understand, so an effect
never edits a deck.  ``probes`` are the θ values its signature is measured at;
``bounds`` the range a fit may use (at most a little beyond the probes, so a
fit never leans on a long extrapolation).
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from typing import Callable

from ...config import CrushConfig


@dataclass(frozen=True)
class Effect:
    name: str
    summary: str
    unit: str
    probes: tuple[float, ...]
    bounds: tuple[float, float]
    overrides: Callable[[float, CrushConfig], list[str]]
    #: breaks the scale invariance of a fixed-count grain, so it can move the size effect
    size_dependent: bool = False

    def settings(self, theta: float, base: CrushConfig) -> list[str]:
        """``--set`` overrides of this effect at strength ``theta`` on top of ``base``."""
        lo, hi = self.bounds
        if not lo <= theta <= hi:
            raise ValueError(f"effect {self.name}: θ = {theta:g} outside its range {lo:g} to {hi:g} {self.unit}")
        return [] if theta == 0 else self.overrides(theta, base)

    def measured_probes(self, probes: str = "all") -> tuple[float, ...]:
        """The probes a signature measures: ``"all"``, or ``"first"`` only (the cheaper side)."""
        if probes not in ("all", "first"):
            raise ValueError(f"probes={probes!r}; valid: all, first")
        return self.probes if probes == "all" else self.probes[:1]


EFFECTS: dict[str, Effect] = {}


def register(effect: Effect) -> Effect:
    if effect.name in EFFECTS:
        raise ValueError(f"effect {effect.name!r} registered twice")
    if 0.0 in effect.probes or not effect.probes:
        raise ValueError(f"effect {effect.name!r}: probes must be non-zero θ values (θ = 0 is the baseline)")
    EFFECTS[effect.name] = effect
    return effect


def get_effects(names: list[str] | None = None) -> list[Effect]:
    """The registered effects named (all when ``names`` is None), in registration order."""
    if names is None:
        return list(EFFECTS.values())
    unknown = [n for n in names if n not in EFFECTS]
    if unknown:
        raise ValueError(f"unknown effect(s) {', '.join(unknown)}; valid: {', '.join(EFFECTS)}")
    return [EFFECTS[n] for n in names]


for _module in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    importlib.import_module(f"{__name__}.{_module.name}")
