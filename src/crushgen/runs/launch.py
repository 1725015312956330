"""Launching LAMMPS on a run directory as a subprocess.

The log stays in the run directory.  A LAMMPS error, a crash, a kill, a
timeout, a stall (no output for ``run.stall_timeout`` seconds) or output that
could not be written completely (disk full, file-size limit) raises
:class:`LammpsError` quoting the error line and the last lines of the log,
never a silent partial result.  A run that finished leaves ``result.json``;
running a directory that has one does nothing (resume).  Before LAMMPS starts, the
deck and data are checked against the digests recorded when they were rendered.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
import warnings
from pathlib import Path

from ..config import RunConfig
from ..errors import DataError, EngineError
from ..postproc.crush import summarise
from ..store import DECK, DONE, LOG, MANIFEST_KEYS, OUTPUTS, RESULT, SCREEN, SUMMARY_VERSION, RunDir, as_run
from ..postproc.tables import TruncatedOutput
from .engine import Engine, find_engine, mpiexec


class LammpsError(EngineError):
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
            raise EngineError("mpi_ranks > 1 needs mpiexec (pip install mpich)")
        return [launcher, "-n", str(ranks), *base]
    return base


def _output_state(run_dir: Path) -> tuple:
    """Size and modification time of every output file: any change means LAMMPS is writing."""
    state = []
    for name in OUTPUTS:
        try:
            st = os.stat(run_dir / name)
        except OSError:
            state.append(None)
        else:
            state.append((st.st_size, st.st_mtime_ns))
    return tuple(state)


def _watch(proc: subprocess.Popen, run_dir: Path, timeout: float, stall: float, start: float) -> str | None:
    """Wait for ``proc``; the reason to kill it (wall-clock limit, stall), or None once it exited."""
    poll = max(0.05, min(1.0, stall / 20, timeout / 20))
    state, changed = _output_state(run_dir), start
    while True:
        try:
            proc.wait(timeout=poll)
            return None
        except subprocess.TimeoutExpired:
            pass
        now = time.monotonic()
        if now - start > timeout:
            return f"LAMMPS exceeded the wall-clock limit of {timeout:g} s"
        new = _output_state(run_dir)
        if new != state:
            state, changed = new, now
        elif now - changed > stall:
            return (
                f"no output for {stall:g} s: LAMMPS stopped writing its log and tables "
                "(hung; stall watchdog run.stall_timeout) and was killed"
            )


def _disk_note(run_dir: Path) -> str:
    """A hint when the disk of the run directory is (nearly) full: LAMMPS then fails without a word."""
    try:
        free = shutil.disk_usage(run_dir).free
    except OSError:
        return ""
    return f" (only {free // 1024} KiB free on the disk of the run directory: disk full?)" if free < 2**20 else ""


def _kill_group(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:  # already gone
        pass
    proc.wait()


def read_result(run_dir: "str | Path | RunDir") -> dict | None:
    """The current result of a finished run (None: not finished); reading never writes.

    Raises
    ------
    DataError
        When ``result.json`` is damaged, or older (``crushgen upgrade`` re-summarises it).
    """
    return as_run(run_dir).result()


def upgrade_run(run_dir: "str | Path | RunDir") -> dict | None:
    """Re-summarise a result written by an older crushgen from the run's own outputs (an explicit step)."""
    return as_run(run_dir).upgrade(summarise)


def finished_result(run_dir: "str | Path | RunDir") -> dict | None:
    """The result a run already has (a run directory or a packed run), upgraded when an older crushgen
    wrote it; None when the crush must be run (again): there is no result, or a damaged one (with a
    warning)."""
    run = as_run(run_dir)
    try:
        if run.result_version() not in (None, SUMMARY_VERSION):
            return run.upgrade(summarise)
        return run.result()
    except DataError as exc:
        if exc.path != run / RESULT:
            raise
        warnings.warn(f"{exc}; running the crush again", stacklevel=3)
        return None


def run_lammps(
    run_dir: str | Path,
    engine: Engine | None = None,
    ranks: int | None = None,
    timeout: float | None = None,
    stall_timeout: float | None = None,
) -> dict:
    """Run the deck in ``run_dir`` and return its summary (also written to ``result.json``).

    ``timeout`` (default ``run.timeout``) limits the wall-clock time; ``stall_timeout`` (default
    ``run.stall_timeout``) kills LAMMPS when none of its output files changed for that long.
    """
    run = RunDir(run_dir)
    run_dir = run.path
    manifest = run.manifest(*MANIFEST_KEYS)
    done = finished_result(run.path)
    if done is not None:
        return done
    run.verify()  # the deck and data that run are the rendered ones
    engine = engine or find_engine()
    run_cfg = manifest["config"]["run"]
    ranks = ranks or int(run_cfg["mpi_ranks"])
    timeout = timeout or float(run_cfg["timeout"])
    # manifests written before the watchdog existed carry no stall_timeout
    stall = stall_timeout or float(run_cfg.get("stall_timeout", RunConfig.model_fields["stall_timeout"].default))
    run.clear_outputs()
    start = time.monotonic()
    # stderr goes to an unnamed file, not a pipe: a pipe nobody drains while we poll could fill and block LAMMPS
    with tempfile.TemporaryFile() as err_file:
        proc = subprocess.Popen(
            command(engine, ranks),
            cwd=run_dir,
            env=engine.environment(),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=err_file,
            preexec_fn=_die_with_parent,
        )
        try:
            reason = _watch(proc, run_dir, timeout, stall, start)
        except BaseException:
            _kill_group(proc)
            raise
        if reason:
            _kill_group(proc)
            raise LammpsError(reason, run_dir, log_tail(run_dir))
        err_file.seek(max(0, os.fstat(err_file.fileno()).st_size - 65536))
        stderr = err_file.read()
    wall = time.monotonic() - start
    if proc.returncode != 0:
        error = _error_line(run_dir)
        if proc.returncode < 0:
            why = f"LAMMPS was killed by signal {-proc.returncode}"
        else:
            why = f"LAMMPS exited with code {proc.returncode}"
        if error:
            why += f": {error}"
        elif stderr.strip():
            why += f": {stderr.decode(errors='replace').strip().splitlines()[-1]}"
        raise LammpsError(why + _disk_note(run_dir), run_dir, log_tail(run_dir))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary = summarise(run_dir)
    truncated = [str(w.message) for w in caught if issubclass(w.category, TruncatedOutput)]
    for w in caught:
        if not issubclass(w.category, TruncatedOutput) and "did not finish" not in str(w.message):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    if truncated or not summary["complete"]:
        # LAMMPS ignores failed writes (disk full, file-size limit) and exits 0: its output is not a result
        what = "; ".join(truncated) or f"{LOG} has no {DONE} line (the deck did not reach its end)"
        raise LammpsError(
            f"LAMMPS exited normally but its output is incomplete (disk full or file-size limit?): {what}"
            + _disk_note(run_dir),
            run_dir, log_tail(run_dir),
        )
    summary["wall_time"] = wall
    summary["engine"] = {**engine.describe(), "ranks": ranks}
    run.write_result(summary)
    return run.result()
