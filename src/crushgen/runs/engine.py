"""Finding a LAMMPS binary that has the styles crushgen needs.

Candidates, in order of preference:

1. ``--lmp PATH`` (or the ``CRUSHGEN_LMP`` environment variable);
2. the binary inside the PyPI ``lammps`` wheel, launched with the ``mpich``
   wheel's ``libmpi`` directory on ``LD_LIBRARY_PATH`` (set here, so the user
   types nothing);
3. ``lmp``, ``lmp_serial``, ``lmp_mpi`` on ``PATH`` (e.g. Debian's ``/usr/bin/lmp``).

Each candidate is asked for ``-h`` once; its version and the required styles
it lacks are what ``crushgen doctor`` prints.
"""

from __future__ import annotations

import functools
import importlib.metadata
import importlib.util
import os
import re
import shutil
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import EngineError

ENV_VAR = "CRUSHGEN_LMP"

#: style kind (as in ``lmp -h``) -> styles the crushing deck uses
REQUIRED_STYLES: dict[str, tuple[str, ...]] = {
    "Atom styles": ("bpm/sphere",),
    "Bond styles": ("bpm/rotational",),
    "Pair styles": ("granular",),
    "Fix styles": ("nve/bpm/sphere", "wall/gran", "wall/gran/region", "damping/cundall", "print"),
    "Compute styles": ("nbond/atom", "reduce", "ke"),
}


class EngineNotFound(EngineError):
    """No usable LAMMPS; the message carries ``crushgen doctor``'s advice."""


@dataclass
class Engine:
    """One LAMMPS binary and how to launch it."""

    path: Path
    origin: str  # "option", "environment", "pypi-wheel", "PATH"
    env: dict[str, str] = field(default_factory=dict)  # extra environment
    version: str = ""
    packages: list[str] = field(default_factory=list)
    missing: list[str] = field(default_factory=list)
    error: str = ""

    @property
    def usable(self) -> bool:
        return not self.error and not self.missing

    def environment(self) -> dict[str, str]:
        env = dict(os.environ)
        for k, v in self.env.items():
            env[k] = f"{v}:{env[k]}" if k == "LD_LIBRARY_PATH" and env.get(k) else v
        env.setdefault("OMP_NUM_THREADS", "1")
        return env

    def describe(self) -> dict:
        return {
            "path": str(self.path),
            "origin": self.origin,
            "version": self.version,
            "usable": self.usable,
            "missing_styles": self.missing,
            "error": self.error,
        }


def _wheel_candidate() -> Engine | None:
    spec = importlib.util.find_spec("lammps")
    if spec is None or not spec.submodule_search_locations:
        return None
    binary = Path(list(spec.submodule_search_locations)[0]) / "lmp"
    if not binary.exists():
        return None
    env = {}
    try:
        libs = [p for p in importlib.metadata.files("mpich") or [] if "libmpi.so" in p.name]
        if libs:
            env["LD_LIBRARY_PATH"] = str(Path(libs[0].locate()).resolve().parent)
    except importlib.metadata.PackageNotFoundError:
        pass
    return Engine(binary, "pypi-wheel", env)


def _is_python_wrapper(path: Path) -> bool:
    try:
        with open(path, "rb") as fh:
            head = fh.read(256)
    except OSError:
        return False
    return head.startswith(b"#!") and (b"python" in head or b"pyenv" in head or b"bash" in head)


def _given(text: str | os.PathLike) -> Path:
    """A binary named by the user, as an absolute path: LAMMPS starts in the run directory, where
    ``./lmp`` would name another file, and ``Path("./lmp")`` drops the ``./`` that keeps it off PATH."""
    text = os.fspath(text)
    if os.sep not in text:
        hit = shutil.which(text)
        if hit:
            return Path(hit)
    return Path(os.path.abspath(os.path.expanduser(text)))


def candidates(explicit: str | os.PathLike | None = None) -> list[Engine]:
    found: list[Engine] = []
    if explicit:
        found.append(Engine(_given(explicit), "option"))
    elif os.environ.get(ENV_VAR):
        found.append(Engine(_given(os.environ[ENV_VAR]), "environment"))
    wheel = _wheel_candidate()
    if wheel:
        found.append(wheel)
    for folder in os.environ.get("PATH", "").split(os.pathsep):
        for name in ("lmp", "lmp_serial", "lmp_mpi"):
            hit = shutil.which(name, path=folder) if folder else None
            # the wheel's console script (and pyenv shims) only wrap the wheel binary
            if hit and not _is_python_wrapper(Path(hit)):
                found.append(Engine(Path(hit), "PATH"))
    unique, seen = [], set()
    for e in found:
        key = os.path.realpath(e.path)
        if key not in seen:
            seen.add(key)
            unique.append(e)
    return unique


_SECTION = re.compile(r"^\* (.+?):?\s*$")


def parse_help(text: str) -> tuple[str, list[str], dict[str, set[str]]]:
    """Version line, installed packages and styles per kind from ``lmp -h`` output."""
    version = ""
    m = re.search(r"Large-scale Atomic/Molecular Massively Parallel Simulator - (.+)", text)
    if m:
        version = m.group(1).strip()
    packages: list[str] = []
    styles: dict[str, set[str]] = {}
    current = None
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith("Installed packages:"):
            for follow in lines[i + 1 :]:
                if not follow.strip():
                    if packages:
                        break
                    continue
                packages.extend(follow.split())
        sec = _SECTION.match(line)
        if sec:
            current = sec.group(1)
            styles[current] = set()
            continue
        if current and line.strip():
            if line.startswith("*") or line.startswith("List of"):
                current = None
                continue
            styles[current].update(line.split())
    return version, packages, styles


@functools.lru_cache(maxsize=16)
def _probe(path: str, env_items: tuple[tuple[str, str], ...]) -> tuple[str, tuple[str, ...], dict]:
    env = Engine(Path(path), "", dict(env_items)).environment()
    out = subprocess.run([path, "-h"], capture_output=True, text=True, env=env, timeout=60)
    text = out.stdout + out.stderr
    if "Large-scale Atomic/Molecular" not in text:
        raise RuntimeError(text.strip().splitlines()[-1] if text.strip() else f"exit code {out.returncode}")
    version, packages, styles = parse_help(text)
    return version, tuple(packages), styles


def inspect(engine: Engine) -> Engine:
    """Fill ``version``, ``packages`` and ``missing`` (or ``error``) of ``engine``."""
    if not engine.path.exists():
        engine.error = f"{engine.path} does not exist"
        return engine
    try:
        version, packages, styles = _probe(str(engine.path), tuple(sorted(engine.env.items())))
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        engine.error = f"cannot run {engine.path} -h: {exc}"
        return engine
    engine.version, engine.packages = version, list(packages)
    engine.missing = [
        f"{kind.split()[0].lower()} {name}"
        for kind, names in REQUIRED_STYLES.items()
        for name in names
        if name not in styles.get(kind, set())
    ]
    return engine


ADVICE = (
    "crushgen needs LAMMPS with the BPM and GRANULAR packages (bond_style bpm/rotational, "
    "atom_style bpm/sphere, pair_style granular, fix wall/gran, fix damping/cundall).\n"
    "  pip install 'lammps>=2025.7.22' mpich     # the PyPI wheel has them all\n"
    "or point crushgen at another build with --lmp PATH or CRUSHGEN_LMP=PATH.\n"
    "Debian 12's lammps package (2022) lacks BPM. Run `crushgen doctor` for details."
)


def find_engine(explicit: str | os.PathLike | None = None) -> Engine:
    """The first usable candidate; an explicit choice that is unusable is an error, not skipped."""
    found = [inspect(e) for e in candidates(explicit)]
    if explicit or os.environ.get(ENV_VAR):
        chosen = found[0]
        if not chosen.usable:
            reason = chosen.error or "lacks " + ", ".join(chosen.missing)
            raise EngineNotFound(f"LAMMPS at {chosen.path} ({chosen.origin}) is not usable: {reason}\n{ADVICE}")
        return chosen
    for e in found:
        if e.usable:
            return e
    lines = [f"  {e.path} ({e.origin}): {e.error or 'lacks ' + ', '.join(e.missing)}" for e in found]
    raise EngineNotFound("no usable LAMMPS found.\n" + ("\n".join(lines) + "\n" if lines else "") + ADVICE)


def mpiexec() -> str | None:
    """The MPI launcher, preferring the one beside the running Python (mpich wheel)."""
    import sys

    here = Path(sys.executable).parent / "mpiexec"
    if here.exists():
        return str(here)
    return shutil.which("mpiexec") or shutil.which("mpirun")
