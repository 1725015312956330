"""What every benchmark shares: where its figures came from, and how its records are written.

Where the figures came from: the checkout (``short_commit``), the crushgen the benchmark imported
(``code_version``), and how busy the machine was while it measured (``load_average``,
``other_lammps``).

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


def code_version() -> dict:
    """Which crushgen the benchmark imported, and whether it is this checkout's, as committed.

    Returns
    -------
    dict
        ``crushgen`` (the package's folder), ``git_head`` (the checkout's commit, empty outside git),
        ``imported_from_this_tree`` and ``tree_src_modified`` (uncommitted changes to that package
        in the checkout; None when the package is imported from elsewhere or git is missing).
    """
    import crushgen

    here = Path(__file__).resolve().parent
    src = Path(crushgen.__file__).resolve().parent
    inside = str(src).startswith(str(REPOSITORY))
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True).stdout.strip()
        dirty = (subprocess.run(["git", "diff", "--quiet", "HEAD", "--", str(src)], cwd=here,
                                capture_output=True).returncode != 0) if inside else None
    except OSError:
        head, dirty = "", None
    return {"crushgen": str(src), "git_head": head, "imported_from_this_tree": inside, "tree_src_modified": dirty}


def load_average() -> list[float]:
    """The machine's 1-, 5- and 15-minute load averages (empty where ``/proc`` has none).

    Returns
    -------
    list of float
    """
    try:
        return [float(x) for x in Path("/proc/loadavg").read_text().split()[:3]]
    except OSError:
        return []


def other_lammps() -> int:
    """LAMMPS processes on the machine not started by this benchmark (a contention indicator).

    Returns
    -------
    int
        ``lmp -in …`` processes whose parent and grandparent are both other than this process.
    """
    mine = os.getpid()
    count = 0
    for p in Path("/proc").iterdir():
        if not p.name.isdigit():
            continue
        try:
            cmd = (p / "cmdline").read_bytes().split(b"\0")
            status = (p / "status").read_text()
        except OSError:
            continue
        if cmd and cmd[0].endswith(b"lmp") and b"-in" in cmd:
            ppid = int(re.search(r"PPid:\s+(\d+)", status).group(1))
            # ours descend from a spawned worker of this process; count only the others
            try:
                grand = int(re.search(r"PPid:\s+(\d+)", Path(f"/proc/{ppid}/status").read_text()).group(1))
            except (OSError, AttributeError):
                grand = -1
            if mine not in (ppid, grand):
                count += 1
    return count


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
