"""Where a benchmark's figures came from: the code's commit."""

from __future__ import annotations

import subprocess
from pathlib import Path


def short_commit() -> str:
    """The short hash of the checkout the benchmarks run from ("?" outside a git checkout)."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent)
    except OSError:
        return "?"
    return out.stdout.strip() or "?"
