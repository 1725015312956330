"""Physical quantities with optional unit suffixes, converted to SI.

Configuration values may be given as plain numbers (SI units) or as strings
such as ``"8.1 MPa"``, ``"0.3 mm"`` or ``"1 mm/min"``.  Only the suffixes
listed in :data:`UNITS` for the field's dimension are accepted, so that a
length can never be given in pascals.
"""

from __future__ import annotations

import math
import re

#: Accepted suffixes per dimension, with their factor to SI.
UNITS: dict[str, dict[str, float]] = {
    "pressure": {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "GPa": 1e9},
    "length": {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6},
    "speed": {"m/s": 1.0, "mm/s": 1e-3, "mm/min": 1e-3 / 60.0, "m/min": 1.0 / 60.0},
    "density": {"kg/m3": 1.0, "kg/m^3": 1.0, "g/cm3": 1e3, "g/cm^3": 1e3},
    "time": {"s": 1.0, "ms": 1e-3, "min": 60.0, "h": 3600.0},
}

#: ASCII digits only: Python's float() would also read full-width digits and "1_5" as 15
_NUMBER = r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"
_NUMBER_UNIT = re.compile(rf"^[ \t]*({_NUMBER})[ \t]*(\S*)[ \t]*$", re.ASCII)
_PLAIN_NUMBER = re.compile(rf"^[ \t]*{_NUMBER}[ \t]*$", re.ASCII)
_PLAIN_INTEGER = re.compile(r"^[ \t]*[-+]?[0-9]+[ \t]*$", re.ASCII)


def parse_number(text: str, integer: bool = False) -> float | int:
    """A number written as text: ASCII digits, an optional sign, point and exponent, nothing else.

    Raises
    ------
    ValueError
        For anything else (``"nan"``, ``"inf"``, ``"1_5"``, full-width digits, a unit), with the
        reason in the message.
    """
    pattern = _PLAIN_INTEGER if integer else _PLAIN_NUMBER
    kind = "an integer" if integer else "a number"
    if len(text) > 100 or not pattern.match(text):
        raise ValueError(f"cannot read {text[:40]!r}{'...' if len(text) > 40 else ''} as {kind}: write ASCII digits "
                         f"({'e.g. 400' if integer else 'e.g. 1.5 or 2e-3'}); nan, inf, '_' and other digits are refused")
    value = int(text) if integer else float(text)
    if not integer and not math.isfinite(value):
        raise ValueError(f"{text!r} is not a finite number")
    return value


def to_si(value: object, dimension: str) -> float:
    """Convert ``value`` (number, or string with a unit suffix) to SI.

    Raises
    ------
    ValueError
        If the value is not a finite number or carries an unknown suffix;
        the message lists the valid suffixes.
    """
    table = UNITS[dimension]
    if isinstance(value, bool):
        raise ValueError(f"expected a number ({dimension}), got a boolean")
    if isinstance(value, (int, float)):
        try:
            number, factor = float(value), 1.0
        except OverflowError:  # an integer too large for a float (TOML integers have any length)
            raise ValueError(f"{dimension} must be a finite number, got an integer too large for a float") from None
    elif isinstance(value, str):
        match = _NUMBER_UNIT.match(value) if len(value) <= 100 else None
        if not match:
            raise ValueError(
                f"cannot read {value[:40]!r} as a {dimension}; write a number in SI units "
                f"or a number followed by one of {', '.join(table)}"
            )
        number = float(match.group(1))
        suffix = match.group(2)
        if suffix == "":
            factor = 1.0
        elif suffix in table:
            factor = table[suffix]
        else:
            raise ValueError(
                f"unknown unit {suffix!r} for a {dimension}; valid units: {', '.join(table)}"
            )
    else:
        raise ValueError(f"expected a number ({dimension}), got {type(value).__name__}")
    result = number * factor
    if not math.isfinite(result):
        raise ValueError(f"{dimension} must be finite, got {value!r}")
    return result
