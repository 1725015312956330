"""A light copy of a campaign: its definitions and tables whole, of each run directory its manifest and result.

That is what a shared or committed campaign needs: ``crushgen report`` and ``crushgen diagnose`` read
the copy as they read the original, and ``crushgen sweep`` on it resumes without crushing a finished
grain again (each row's run directory, with its manifest and result, is still there).  LAMMPS's
outputs are left behind (log, platen table, break records, dumps; the deck and the grain's tables can
be rendered again from the manifest), so whatever reads them (``inspect``, ``export``) needs the original.
A failure mode is classified from those outputs (curve and fragments), so the copy is the last chance to
keep it: given a classifier, each finished run's mode is classified from the original and stored in its
copy (:data:`FAILURE_MODE`), where ``report`` and ``diagnose --modes`` read it.  Asked for, the platen
table stays too: the force-displacement curve, which the report's force figure and the step benchmarks
read, at a few hundred kB a crush.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Callable

from ..errors import DataError, MissingData
from .io import replace_dir
from .rundir import FAILURE_MODE, MANIFEST, PLATEN_TABLE, RESULT, RunDir
from .sweep import LOCK, Sweep, SweepLocked

#: what is kept of each run directory
KEPT = (MANIFEST, RESULT, FAILURE_MODE)

#: a failure-mode classifier: a run directory's path to its mode, the features it was classified from
#: and the thresholds used (``crushgen.analysis.modes.classify_for_record``)
Classifier = Callable[[Path], tuple[str, dict, dict]]


def copy_order(rel: Path) -> tuple:
    """Sort key of a file's path relative to the tree: within each directory its own files (tables,
    definitions) come before those of its subdirectories (``runs/``)."""
    return (*((0, part) for part in rel.parts[:-1]), (-1, rel.parts[-1]))


def _check_idle(files: list[Path]) -> None:
    """Refuse a tree (the listing of its files) in which a sweep is running (it holds a sweep lock):
    its tables are moving."""
    for lock in (p for p in files if p.name == LOCK):
        if Sweep(lock.parent).is_running():
            raise SweepLocked(f"{lock.parent}: a sweep is running on it; archive it once it has stopped",
                              lock.parent)


def archive(source: str | Path, dest: str | Path, running: bool = False, curves: bool = False,
            classify: Classifier | None = None) -> dict:
    """Copy the campaign tree ``source`` (a sweep, a calibration, a diagnosis or benchmark directory) to
    ``dest``, keeping of every run directory only its manifest, result and failure-mode record (and with
    ``curves`` its platen table).

    With ``classify``, every run directory that has a result and LAMMPS's outputs gets its failure mode
    classified and stored in its copy (replacing a record it had); a run without outputs keeps the record
    it has.  A run the classifier cannot read is copied without a record and named in ``not_classified``.

    With ``running`` a campaign a sweep is still running on is copied as it stands: each directory's
    tables are copied before its run directories, and a sweep writes a row only after its run's result,
    so every row of the copy has its result; crushes in flight are copied without one and run again
    when the copy is resumed.

    Returns
    -------
    dict
        ``run_dirs`` copied, ``files`` written, ``bytes`` before and after, ``classified`` (runs whose mode
        the copy records, classified now or kept) and ``not_classified`` (names of the runs with a result
        but no mode, each with the reason).

    Raises
    ------
    MissingData
        When ``source`` is not a directory.
    DataError
        When ``dest`` exists and is not empty, lies inside ``source``, or ``source`` holds no run
        directory; :class:`SweepLocked` while a sweep runs in ``source`` (unless ``running``).
    """
    source, dest = Path(source), Path(dest)
    if not source.is_dir():
        raise MissingData(f"{source}: no such directory", source)
    if dest.exists() and (not dest.is_dir() or any(dest.iterdir())):
        raise DataError(f"{dest}: exists and is not empty; archive into a new directory", dest)
    if dest.resolve().is_relative_to(source.resolve()):
        raise DataError(f"{dest}: lies inside {source}; archive outside the campaign", dest)
    # one listing for both: a run directory started after it is neither listed nor half-copied
    files = sorted((p for p in source.rglob("*") if p.is_file()), key=lambda p: copy_order(p.relative_to(source)))
    run_dirs = {p.parent for p in files if p.name == MANIFEST}
    if not run_dirs:
        raise DataError(f"{source}: holds no run directory (no {MANIFEST}); nothing to archive", source)
    if not running:
        _check_idle(files)
    counts = {"run_dirs": len(run_dirs), "files": 0, "bytes_before": 0, "bytes_after": 0,
              "classified": 0, "not_classified": []}
    kept = KEPT + ((PLATEN_TABLE,) if curves else ())

    def keep(path: Path) -> bool:
        if path.name == LOCK or (path.name.startswith(".") and ".tmp-" in path.name):
            return False  # a lock, or a writer's temporary file
        owner = next((d for d in path.parents if d in run_dirs), None)
        return owner is None or (path.parent == owner and path.name in kept)

    def fill(tmp: Path) -> None:
        for path in files:
            try:
                size = path.stat().st_size
                if keep(path):
                    target = tmp / path.relative_to(source)
                    target.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(path, target)
                    counts["files"] += 1
                    counts["bytes_after"] += size
                counts["bytes_before"] += size
            except FileNotFoundError:
                if not running:
                    raise
                # gone since the listing: a writer's file replaced, or a rerun clearing its outputs

    def record_modes(tmp: Path) -> None:
        for run_dir in sorted(run_dirs):
            copy = tmp / run_dir.relative_to(source)
            if not (copy / RESULT).is_file():
                continue  # in flight: it runs again when the copy resumes
            run, kept_record = RunDir(run_dir), copy / FAILURE_MODE
            if run.has_outputs():
                old = kept_record.stat().st_size if kept_record.is_file() else None  # copied from the source
                try:
                    run.write_failure_mode(*classify(run_dir), target=copy)
                except (OSError, ValueError, KeyError, IndexError) as exc:
                    if old is not None:  # a record the outputs no longer confirm is not kept
                        kept_record.unlink()
                        counts["files"] -= 1
                        counts["bytes_after"] -= old
                    counts["not_classified"].append(f"{run_dir.name} ({exc})")
                    continue
                counts["files"] += old is None
                counts["bytes_after"] += kept_record.stat().st_size - (old or 0)
            if kept_record.is_file():
                counts["classified"] += 1
            else:
                counts["not_classified"].append(f"{run_dir.name} (no outputs and no failure-mode record)")

    def fill_and_classify(tmp: Path) -> None:
        fill(tmp)
        if classify is not None:
            record_modes(tmp)

    replace_dir(dest, fill_and_classify)
    return counts
