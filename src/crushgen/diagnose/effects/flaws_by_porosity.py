"""Microcracks that follow the rock's measured porosity: more of them per volume in a more porous class.

The study's Table 1 porosity rises from 0.53 % (6-9 mm) to 1.13 % (18-21 mm): the larger grains
carry more voids and cracks per volume, on top of holding more volume.  θ is the crack density per
1 % of porosity, so a class of porosity P % holds θ·P cracks per cm³.  The porosities are the
baseline's ``bonds.class_porosity`` when it gives them, else the reference study's Table 1.
"""

from ...studies import load_study
from . import Effect, register
from .flaws import RADIUS


def table1_porosity(study: str = "qiu2023") -> dict[str, float]:
    """Each class's porosity (a fraction) from a shipped study's Table 1."""
    return {size: round(row["porosity"] / 100.0, 8) for size, row in load_study(study)["table1"].items()}


def _overrides(theta: float, base) -> list[str]:
    porosity = base.bonds.class_porosity or table1_porosity()
    table = ", ".join(f'"{size}" = {value!r}' for size, value in porosity.items())
    return [f"bonds.flaws_per_porosity={theta * 1e6!r}", f"bonds.flaw_radius={RADIUS!r}",
            f"bonds.class_porosity={{{table}}}"]


register(Effect(
    name="flaws_by_porosity",
    summary="penny cracks of radius 2 mm, θ per cm³ per 1 % of each class's measured porosity "
            "(the baseline's bonds.class_porosity, else the study's Table 1)",
    unit="cracks/cm³ per % porosity",
    probes=(15.0,),
    bounds=(0.0, 25.0),
    overrides=_overrides,
    size_dependent=True,
))
