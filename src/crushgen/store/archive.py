"""A light copy of a campaign: its definitions and tables whole, its run directories packed into one table.

That is what a shared or committed campaign needs: ``crushgen report`` and ``crushgen diagnose`` read
the copy as they read the original, and ``crushgen sweep`` on it resumes without crushing a finished
grain again.  Of each run directory the copy keeps its records (manifest, result, failure mode) as one
row of its campaign's runs table (:mod:`.packed`), so a campaign of thousands of crushes is a handful
of files.  LAMMPS's outputs are left behind (log, platen table, break records, dumps; the deck and the
grain's tables can be rendered again from the manifest), so whatever reads them (``inspect``,
``export``) needs the original.  A failure mode is classified from those outputs (curve and fragments),
so the copy is the last chance to keep it: given a classifier, each finished run's mode is classified
from the original and kept in its row, where ``report`` and ``diagnose --modes`` read it.  Asked for,
the platen tables stay too, as one curves table: the force-displacement curves, which the report's
force figure reads.

A run directory that is not in a campaign's ``runs/`` folder (a lone ``crushgen render``) is copied as
files: its manifest, result and failure-mode record (and platen table).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Callable

import pandas as pd

from ..errors import DataError, MissingData
from .io import replace_dir
from .packed import (CURVES_TABLE, DOCUMENT_COLUMNS, RUNS_TABLE, CurveReader, PackedRun, packed_row, record_text,
                     write_curves_table, write_runs_table)
from .rundir import FAILURE_MODE, MANIFEST, PLATEN_TABLE, RESULT, RunDir
from .sweep import LOCK, RUNS, Sweep, SweepLocked

#: what is kept of a run directory copied as files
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


class _Copy:
    """One archive in the making: the source's listing, what goes where, and the counts."""

    def __init__(self, source: Path, files: list[Path], curves: bool, classify: Classifier | None,
                 read_curve: CurveReader | None, running: bool):
        self.source, self.files, self.curves, self.classify = source, files, curves, classify
        self.read_curve, self.running = read_curve, running
        self.run_dirs = {p.parent for p in files if p.name == MANIFEST}
        #: campaign directory -> its runs by name: a packed campaign's rows, then its run directories
        self.campaigns: dict[Path, dict[str, RunDir]] = {}
        for table in sorted(p.parent for p in files if p.name == RUNS_TABLE):
            self.campaigns[table] = {run.name: run for run in Sweep(table).packed_runs()}
        for run_dir in sorted(d for d in self.run_dirs if d.parent.name == RUNS):
            self.campaigns.setdefault(run_dir.parent.parent, {})[run_dir.name] = RunDir(run_dir)
        self.loose = sorted(d for d in self.run_dirs if d.parent.name != RUNS)
        self.counts = {"run_dirs": len(self.loose) + sum(len(runs) for runs in self.campaigns.values()),
                       "files": 0, "bytes_before": 0, "bytes_after": 0, "classified": 0, "not_classified": [],
                       "no_curve": []}

    def _kept_as_file(self, path: Path) -> bool:
        if path.name == LOCK or (path.name.startswith(".") and ".tmp-" in path.name):
            return False  # a lock, or a writer's temporary file
        if path.parent in self.campaigns and path.name in (RUNS_TABLE, CURVES_TABLE):
            return False  # written again, with the run directories packed into it
        owner = next((d for d in path.parents if d in self.run_dirs), None)
        if owner is None:
            return True
        kept = KEPT + ((PLATEN_TABLE,) if self.curves else ())
        return owner in self.loose and path.parent == owner and path.name in kept

    def copy_files(self, tmp: Path) -> None:
        """Every file that is copied as it is, tables before the run directories (the listing's order)."""
        for path in self.files:
            try:
                size = path.stat().st_size
                if self._kept_as_file(path):
                    target = tmp / path.relative_to(self.source)
                    target.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy2(path, target)
                self.counts["bytes_before"] += size
            except FileNotFoundError:
                if not self.running:
                    raise
                # gone since the listing: a writer's file replaced, or a rerun clearing its outputs

    def _mode(self, run: RunDir, kept: str | None) -> str | None:
        """The failure-mode record (JSON text) the copy keeps for a finished run: classified now from its
        outputs when asked and they are at hand, else the record it has; counted either way."""
        if self.classify is not None and run.has_outputs():
            try:
                kept = json.dumps(run.failure_mode_record(*self.classify(run.path)), separators=(",", ":"))
            except (OSError, ValueError, KeyError, IndexError) as exc:
                self.counts["not_classified"].append(f"{run.name} ({exc})")
                return None  # a record the outputs no longer confirm is not kept
        if kept is None:
            self.counts["not_classified"].append(f"{run.name} (no outputs and no failure-mode record)")
        else:
            self.counts["classified"] += 1
        return kept

    def _curve(self, run: RunDir) -> pd.DataFrame | None:
        if isinstance(run, PackedRun):
            return run.kept_curve()
        if not (run / PLATEN_TABLE).is_file():
            return None
        if self.read_curve is None:
            raise ValueError("archive(curves=True) needs read_curve to read the run directories' platen tables")
        try:
            return self.read_curve(run.path)
        except OSError as exc:
            self.counts["no_curve"].append(f"{run.name} ({exc})")
            return None

    def pack(self, tmp: Path) -> None:
        """Each campaign's runs table (and curves table)."""
        for campaign, runs in self.campaigns.items():
            rows, curves = [], {}
            for name, run in sorted(runs.items()):
                try:
                    records = {doc: record_text(run, doc) for doc in DOCUMENT_COLUMNS}
                except MissingData:
                    if not self.running:
                        raise
                    continue  # cleared for a rerun since the listing
                if records[MANIFEST] is None:
                    continue  # its manifest is gone: no run to keep
                if records[RESULT] is not None:  # in flight otherwise: it runs again when the copy resumes
                    records[FAILURE_MODE] = self._mode(run, records[FAILURE_MODE])
                    curve = self._curve(run) if self.curves else None
                    if curve is not None:
                        curves[name] = curve
                rows.append(packed_row(run, records))
            target = tmp / campaign.relative_to(self.source)
            target.mkdir(parents=True, exist_ok=True)
            write_runs_table(target, rows)
            write_curves_table(target, curves)

    def classify_loose(self, tmp: Path) -> None:
        """The failure mode of each run directory copied as files, into its copy."""
        for run_dir in self.loose:
            copy = tmp / run_dir.relative_to(self.source)
            if not (copy / RESULT).is_file():
                continue  # in flight: it runs again when the copy resumes
            kept = copy / FAILURE_MODE
            text = self._mode(RunDir(run_dir), kept.read_text() if kept.is_file() else None)
            if text is None:
                kept.unlink(missing_ok=True)
            else:
                kept.write_text(text)

    def fill(self, tmp: Path) -> None:
        self.copy_files(tmp)
        self.pack(tmp)
        self.classify_loose(tmp)
        written = [p for p in tmp.rglob("*") if p.is_file()]
        self.counts["files"], self.counts["bytes_after"] = len(written), sum(p.stat().st_size for p in written)


def archive(source: str | Path, dest: str | Path, running: bool = False, curves: bool = False,
            classify: Classifier | None = None, read_curve: CurveReader | None = None) -> dict:
    """Copy the campaign tree ``source`` (a sweep, a calibration, a diagnosis or benchmark directory) to
    ``dest``, packing each campaign's run directories into its runs table (of each its manifest, result
    and failure-mode record; with ``curves`` its platen table into the campaign's curves table, read by
    ``read_curve``).  A packed campaign is packed again: its rows, and the run directories a resumed
    sweep has added since.

    With ``classify``, every run directory that has a result and LAMMPS's outputs gets its failure mode
    classified and kept in its copy (replacing a record it had); a run without outputs keeps the record
    it has.  A run the classifier cannot read is copied without a record and named in ``not_classified``.

    With ``running`` a campaign a sweep is still running on is copied as it stands: each directory's
    tables are copied before its run directories, and a sweep writes a row only after its run's result,
    so every row of the copy has its result; crushes in flight are copied without one and run again
    when the copy is resumed.

    Returns
    -------
    dict
        ``run_dirs`` copied, ``files`` written, ``bytes`` before and after, ``classified`` (runs whose mode
        the copy records, classified now or kept), ``not_classified`` (names of the runs with a result
        but no mode, each with the reason) and ``no_curve`` (runs whose platen table could not be read).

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
    # one listing for everything: a run directory started after it is neither listed nor half-copied
    files = sorted((p for p in source.rglob("*") if p.is_file()), key=lambda p: copy_order(p.relative_to(source)))
    if not running:
        _check_idle(files)
    copy = _Copy(source, files, curves, classify, read_curve, running)
    if not copy.counts["run_dirs"]:
        raise DataError(f"{source}: holds no run directory (no {MANIFEST} and no {RUNS_TABLE}); nothing to archive",
                        source)
    replace_dir(dest, copy.fill)
    return copy.counts
