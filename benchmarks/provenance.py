"""What every benchmark shares: where its figures came from, and how its records are written.

A record (the JSON and Markdown a benchmark leaves in ``results/``) is written atomically (the
store's writer: a reader never sees half of one) and names no absolute path of the machine that made
it: a path inside the repository is written relative to it, one inside the working directory
relative to that, one inside the Python environment as ``<python>/…``, the temporary folder as
``<tmp>/…`` and the home folder as ``~/…``.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from crushgen.store import write_text

REPOSITORY = Path(__file__).resolve().parents[1]


def short_commit() -> str:
    """The short hash of the checkout the benchmarks run from ("?" outside a git checkout)."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent)
    except OSError:
        return "?"
    return out.stdout.strip() or "?"


def _prefixes() -> list[tuple[str, str]]:
    """(absolute folder, what a record writes in its place), longest folder first."""
    places = [(REPOSITORY, ""), (Path.cwd(), ""), (Path(sys.prefix), "<python>/"),
              (Path(sys.base_prefix), "<python>/"), (Path(tempfile.gettempdir()), "<tmp>/"), (Path.home(), "~/")]
    pairs = {}
    for folder, label in places:
        for form in {str(folder), os.path.realpath(folder)}:
            if form not in ("/", "") and form not in pairs:
                pairs[form] = label
    return sorted(pairs.items(), key=lambda item: len(item[0]), reverse=True)


def portable(text: str) -> str:
    """``text`` with the machine's absolute folders written as the module says."""
    for folder, label in _prefixes():
        text = re.sub(re.escape(folder) + r"/", label, text)
        text = re.sub(re.escape(folder) + r"(?![\w.+/-])", label.rstrip("/") or ".", text)
    return text


def write_record(path: str | Path, value: Any, **dumps) -> Path:
    """Write a benchmark's JSON record atomically, its paths portable."""
    return write_text(path, portable(json.dumps(value, indent=2, **({"default": str} | dumps))))


def write_page(path: str | Path, text: str) -> Path:
    """Write a benchmark's Markdown (or any text) atomically, its paths portable."""
    return write_text(path, portable(text if text.endswith("\n") else text + "\n"))
