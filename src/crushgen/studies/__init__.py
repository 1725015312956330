"""Published reference data shipped with crushgen (floor 1: no imports from above).

``load_study("qiu2023")`` returns the reference study's tables as package data,
so reports and the gap diagnosis compare against numbers with a named source.
"""

from __future__ import annotations

import tomllib
from importlib import resources

import pandas as pd

STUDIES = ("qiu2023",)


def load_study(name: str) -> dict:
    """The raw tables of a shipped study (a dict read from ``data/<name>.toml``)."""
    if name not in STUDIES:
        raise ValueError(f"unknown study {name!r}; shipped studies: {', '.join(STUDIES)}")
    text = resources.files("crushgen.data").joinpath(f"{name}.toml").read_text()
    return tomllib.loads(text)


def weibull_table(name: str = "qiu2023") -> pd.DataFrame:
    """Table 3 as rows: size_class, source (experiment/simulation), sigma0_mpa, m, n."""
    study = load_study(name)
    n = study["source"]["grains_per_class"]
    rows = [
        {"size_class": size, "source": source, "sigma0_mpa": v["sigma0"], "m": v["m"], "n": n}
        for source, table in study["table3"].items()
        for size, v in table.items()
    ]
    return pd.DataFrame(rows)


def weibull_rows(name: str, source: str) -> pd.DataFrame:
    """The rows of ``name``'s Weibull table from one ``source`` (experiment or simulation)."""
    table = weibull_table(name)
    rows = table[table["source"] == source]
    if rows.empty:
        raise ValueError(f"study {name!r} has no {source!r} rows; valid: {', '.join(sorted(table['source'].unique()))}")
    return rows.reset_index(drop=True)
