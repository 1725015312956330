"""Launching LAMMPS on a run directory as a subprocess.

The log stays in the run directory.  A LAMMPS error, a crash, a kill or a
timeout raises :class:`LammpsError` quoting the error line and the last lines
of the log, never a silent partial result.  A run that finished leaves
``result.json``; running a directory that has one does nothing (resume).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

from ..layout import ATOM_DUMP, BOND_DUMP, BREAKS, DECK, LOG, PLATEN_TABLE, RESULT, SCREEN, read_manifest
from ..postproc.crush import summarise
from .engine import Engine, find_engine, mpiexec


class LammpsError(RuntimeError):
    """LAMMPS failed; ``str()`` carries the error line and the log's tail."""

    def __init__(self, message: str, run_dir: Path, tail: str):
        super().__init__(f"{message}\nrun directory: {run_dir}\nlast lines of the log:\n{tail}")
        self.run_dir = run_dir
        self.tail = tail


def log_tail(run_dir: Path, lines: int = 15) -> str:
    for name in (LOG, SCREEN):
        path = Path(run_dir) / name
        if path.exists() and path.stat().st_size:
            text = path.read_text(errors="replace").splitlines()
            return "\n".join("    " + t for t in text[-lines:])
    return "    (no log written)"


def _error_line(run_dir: Path) -> str | None:
    for name in (SCREEN, LOG):
        path = Path(run_dir) / name
        if path.exists():
            for line in path.read_text(errors="replace").splitlines():
                if line.startswith("ERROR"):
                    return line.strip()
    return None


#: files a run writes; cleared before a (re)run so no stale output survives
OUTPUTS = (LOG, SCREEN, PLATEN_TABLE, BREAKS, ATOM_DUMP, BOND_DUMP)


def _die_with_parent() -> None:
    """In the child: ask Linux to kill LAMMPS if the process that launched it dies (no orphans)."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass
    os.setsid()  # own process group, so a timeout stops mpiexec and its ranks together


def command(engine: Engine, ranks: int) -> list[str]:
    base = [str(engine.path), "-in", DECK, "-log", LOG, "-screen", SCREEN, "-nocite"]
    if ranks > 1:
        launcher = mpiexec()
        if launcher is None:
            raise RuntimeError("mpi_ranks > 1 needs mpiexec (pip install mpich)")
        return [launcher, "-n", str(ranks), *base]
    return base


def run_lammps(
    run_dir: str | Path,
    engine: Engine | None = None,
    ranks: int | None = None,
    timeout: float | None = None,
) -> dict:
    """Run the deck in ``run_dir`` and return its summary (also written to ``result.json``)."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    result_path = run_dir / RESULT
    if result_path.exists():
        return json.loads(result_path.read_text())
    engine = engine or find_engine()
    run_cfg = manifest["config"]["run"]
    ranks = ranks or int(run_cfg["mpi_ranks"])
    timeout = timeout or float(run_cfg["timeout"])
    for name in OUTPUTS:
        (run_dir / name).unlink(missing_ok=True)
    start = time.monotonic()
    proc = subprocess.Popen(
        command(engine, ranks),
        cwd=run_dir,
        env=engine.environment(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        preexec_fn=_die_with_parent,
    )
    try:
        _, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise LammpsError(f"LAMMPS exceeded the wall-clock limit of {timeout:g} s", run_dir, log_tail(run_dir))
    except BaseException:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise
    wall = time.monotonic() - start
    if proc.returncode != 0:
        error = _error_line(run_dir)
        if proc.returncode < 0:
            why = f"LAMMPS was killed by signal {-proc.returncode}"
        else:
            why = f"LAMMPS exited with code {proc.returncode}"
        if error:
            why += f": {error}"
        elif stderr:
            why += f": {stderr.decode(errors='replace').strip().splitlines()[-1]}"
        raise LammpsError(why, run_dir, log_tail(run_dir))
    summary = summarise(run_dir)
    summary["wall_time"] = wall
    summary["engine"] = {**engine.describe(), "ranks": ranks}
    tmp = result_path.with_suffix(".tmp")
    tmp.write_text(json.dumps(summary, indent=2))
    os.replace(tmp, result_path)
    return summary
