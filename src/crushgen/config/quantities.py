"""Number types of the configuration's fields, and the strict base model of every section.

Values are stored in SI units (m, Pa, kg, s); in TOML files and ``--set`` overrides they may also
be written with a unit suffix, e.g. ``weibull_scale = "8.1 MPa"``.  A number must be finite and of
its kind (a boolean is neither a number nor a count), and a section refuses unknown keys.
"""

from __future__ import annotations

import math
from typing import Annotated, Any

from pydantic import BaseModel, BeforeValidator, ConfigDict

from ..units import parse_number, to_si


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


#: base of every section: unknown keys are refused, assignments are validated
class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, frozen=False)
