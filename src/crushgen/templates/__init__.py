"""Jinja templates of the LAMMPS and LIGGGHTS decks, and the one environment that renders them.

Only numbers reach a deck: every substituted value must be a finite int or
float (LAMMPS has a ``shell`` command, so no string a user typed may pass), and
a missing value is an error (StrictUndefined), never an empty field.
"""

from __future__ import annotations

import math
from typing import Any

import jinja2
import numpy as np


def only_numbers(value: Any) -> Any:
    """Jinja ``finalize``: let finite numbers through, refuse everything else."""
    if isinstance(value, jinja2.Undefined):
        str(value)  # StrictUndefined raises UndefinedError naming the missing value
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"deck templates accept numbers only, got {type(value).__name__}: {value!r}")
    if isinstance(value, (int, np.integer)):
        return int(value)
    if not math.isfinite(value):
        raise ValueError(f"non-finite number {value!r} in a deck")
    return f"{float(value):.12g}"


DECKS = jinja2.Environment(
    loader=jinja2.PackageLoader("crushgen", "templates"),
    undefined=jinja2.StrictUndefined,
    finalize=only_numbers,
    autoescape=False,
    keep_trailing_newline=True,
)
