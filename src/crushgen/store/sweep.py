"""A sweep directory: a campaign's definition, its run directories and its tables.

Layout::

    SWEEP/sweep.json          the campaign's definition (classes, grains, seed, configuration content)
    SWEEP/runs/<run dir>/     one hash-named run directory per grain (see :class:`RunDir`)
    SWEEP/runs.parquet        a packed campaign's run directories, one row each (see :mod:`.packed`)
    SWEEP/results.parquet     one row per finished crush (replaced atomically after each)
    SWEEP/failures.parquet    crushes that failed twice, with their error
    SWEEP/.lock               held while a sweep runs on the directory

:class:`Sweep` is the one reader of these files (``report``, ``diagnose``,
``calibrate`` and the benchmarks all read a sweep through it, so they agree on
what it holds) and the one writer.  Reading never writes: rows summarised by an
older crushgen are returned as they are, labelled by their summary version,
until an explicit upgrade (``crushgen upgrade``) re-summarises them.
"""

from __future__ import annotations

import fcntl
import os
from collections import Counter
from contextlib import contextmanager
from pathlib import Path
from typing import Iterable, Iterator

import numpy as np
import pandas as pd

from ..errors import DataError, MissingData
from .io import read_json_object, read_parquet, write_json, write_parquet
from .packed import RUNS_TABLE, PackedRun, packed_rows
from .rundir import MANIFEST, PEAK_FORCE_MEANING, RunDir, was_crushed

SPEC = "sweep.json"
RESULTS = "results.parquet"
FAILURES = "failures.parquet"
RUNS = "runs"
LOCK = ".lock"

#: columns without which a table is not a crushgen results table
KEY_COLUMNS = ("digest", "run_dir", "size_class")
FAILURE_COLUMNS = ("digest", "size_class", "grain_index", "seed", "error")


class SweepLocked(DataError):
    """Another sweep holds this directory."""


class Sweep:
    """One campaign's directory.

    Parameters
    ----------
    root : str or Path
        The sweep directory (it need not exist yet).
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)

    def __repr__(self) -> str:
        return f"Sweep({str(self.root)!r})"

    @property
    def runs(self) -> Path:
        return self.root / RUNS

    @property
    def results_path(self) -> Path:
        return self.root / RESULTS

    def is_sweep(self) -> bool:
        return self.root.is_dir() and ((self.root / SPEC).is_file() or self.results_path.is_file())

    def require(self) -> "Sweep":
        """This sweep, or a :class:`DataError` saying why the folder is not one."""
        if not self.root.is_dir():
            raise MissingData(f"{self.root}: no such sweep directory", self.root)
        if not self.is_sweep():
            raise MissingData(f"{self.root}: not a crushgen sweep directory (it holds neither {SPEC} nor {RESULTS})", self.root)
        return self

    # ---------------------------------------------------------------- definition

    def spec(self) -> dict | None:
        """The campaign's definition as written (None when ``sweep.json`` is missing)."""
        path = self.root / SPEC
        if not path.exists():
            return None
        spec = read_json_object(path, "sweep definition", ("sizes", "grains", "seed"))
        if not isinstance(spec["sizes"], list):
            raise DataError(f"{path}: damaged sweep definition: 'sizes' is not a list", path)
        return spec

    def write_spec(self, spec: dict) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        write_json(self.root / SPEC, spec)

    # -------------------------------------------------------------------- tables

    def _table(self, name: str, required: tuple[str, ...]) -> pd.DataFrame:
        path = self.root / name
        if not path.exists():
            return pd.DataFrame({c: pd.Series(dtype=object) for c in required})
        table = read_parquet(path)
        if not len(table) and not len(table.columns):  # written from no rows
            return pd.DataFrame({c: pd.Series(dtype=object) for c in required})
        missing = [c for c in required if c not in table.columns]
        if missing:
            raise DataError(
                f"{path}: no column {', '.join(map(repr, missing))}; not a crushgen table "
                f"(columns present: {', '.join(map(str, table.columns)) or 'none'})", path
            )
        return table.reset_index(drop=True)

    def results(self) -> pd.DataFrame:
        """One row per finished crush, as stored (empty, with the key columns, before any finished)."""
        return self._table(RESULTS, KEY_COLUMNS)

    def crushed(self, table: pd.DataFrame) -> pd.Series:
        """Whether each row of ``table`` (this sweep's results) crushed its grain (:func:`was_crushed`).

        A row's ``crushed`` value as summarised; for a row summarised before crushgen recorded it, the
        rule applied to its run directory's manifest; True when that is not at hand either (a published
        table: nothing says otherwise).
        """
        flags = []
        recorded = table["crushed"] if "crushed" in table else pd.Series([None] * len(table), index=table.index)
        for flag, run_dir, broken, bonds in zip(recorded, table["run_dir"], table.get("broken_end", recorded),
                                                table.get("bonds", recorded)):
            if isinstance(flag, (bool, np.bool_)):
                flags.append(bool(flag))
                continue
            run = self.run_dir(run_dir)
            if run is None or broken is None or bonds is None or not run.is_run_dir():
                flags.append(True)
                continue
            stop_broken = run.manifest("config")["config"]["loading"]["stop_broken"]
            flags.append(was_crushed(int(broken), float(stop_broken), int(bonds)))
        return pd.Series(flags, index=table.index, dtype=bool)

    def strength_results(self) -> tuple[pd.DataFrame, pd.DataFrame]:
        """The finished crushes whose grain was crushed (what strength statistics use), and those whose
        grain was not (it rolled, toppled or slid and reached the travel limit nearly intact)."""
        table = self.results()
        if not len(table):
            return table, table
        mask = self.crushed(table)
        return table[mask].reset_index(drop=True), table[~mask].reset_index(drop=True)

    def failures(self) -> pd.DataFrame:
        return self._table(FAILURES, FAILURE_COLUMNS)

    def write_results(self, rows: list[dict]) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        write_parquet(self.results_path, pd.DataFrame(rows))

    def write_failures(self, rows: list[dict]) -> None:
        self.root.mkdir(parents=True, exist_ok=True)
        write_parquet(self.root / FAILURES, pd.DataFrame(rows))

    # ------------------------------------------------------------ run directories

    def run_dir(self, recorded) -> RunDir | None:
        """The run directory of a result row: this sweep's own (:meth:`find_run`, so a moved or copied
        sweep finds its own), else the path as recorded, else None (a published table without its runs)."""
        if not isinstance(recorded, str) or not recorded:
            return None
        own = self.find_run(Path(recorded).name)
        if own is not None:
            return own
        return RunDir(recorded) if Path(recorded).is_dir() else None

    def find_run(self, name: str) -> RunDir | None:
        """This sweep's run ``name``: its directory ``runs/<name>``, else its row in the runs table of a
        packed campaign (a :class:`PackedRun`), else None.  A directory comes first: a packed campaign
        resumed crushes its missing grains into ``runs/``."""
        if not isinstance(name, str) or not name:
            return None
        if (self.runs / name).is_dir():
            return RunDir(self.runs / name)
        row = packed_rows(self.root).get(name)
        return None if row is None else self._packed_run(name, row)

    def packed_runs(self) -> list[PackedRun]:
        """The runs of this campaign's runs table (none unless it is a packed campaign)."""
        return [self._packed_run(name, row) for name, row in packed_rows(self.root).items()]

    def _packed_run(self, name: str, row: dict) -> PackedRun:
        # addressed where its directory would be, so its result's run_dir names this sweep's runs/<name>
        return PackedRun(self.runs / name, self.root / RUNS_TABLE, row)

    def own_run_dir(self, name: str) -> RunDir:
        return RunDir(self.runs / name)

    def check_rows(self, rows: Iterable[dict], expected: dict[str, str]) -> None:
        """Refuse rows that are not this campaign's: ``expected`` maps each grain's digest to its run
        directory's name.  Duplicated digests, digests of another definition and rows whose run
        directory is another sweep's, still on disk (the curves would be read from there, so the two
        sweeps would share files), are each a :class:`DataError` naming the table.

        A row of this definition whose run directory is gone from everywhere (a committed or published
        table without its runs, cloned elsewhere) stands: its digest is one this definition makes, so it
        is this campaign's crush, and resuming skips it."""
        rows = list(rows)
        counts = Counter(r.get("digest") for r in rows)
        twice = sorted(str(d) for d, n in counts.items() if n > 1)
        foreign = [r for r in rows if r.get("digest") not in expected]
        outside = [r for r in rows if r.get("digest") in expected
                   and self.find_run(expected[r["digest"]]) is None and self._elsewhere(r.get("run_dir"))]
        where = self.results_path
        if twice:
            raise DataError(f"{where}: {len(twice)} grain(s) have several rows (digest {twice[0]}): a damaged or "
                            "merged table; move it away and resume to rebuild it from the run directories", where)
        if foreign:
            raise DataError(
                f"{where}: {len(foreign)} of {len(rows)} rows are not grains of this sweep's definition "
                f"(first: digest {foreign[0].get('digest')!r}, {foreign[0].get('run_dir')!r}): a table of another "
                "campaign or an edited definition; move it away and resume to rebuild it from the run directories",
                where,
            )
        if outside:
            raise DataError(
                f"{where}: {len(outside)} row(s) name run directories that are not in {self.runs} (first: "
                f"{outside[0].get('run_dir')!r}, still there): a table copied from another sweep; copy its run "
                "directories too, or move the table away and resume", where
            )

    def _elsewhere(self, recorded) -> bool:
        """Whether a row's recorded run directory exists outside this sweep's ``runs/``."""
        if not isinstance(recorded, str) or not recorded:
            return False
        try:
            path = Path(recorded)
            return path.is_dir() and path.resolve().parent != self.runs.resolve()
        except OSError:
            return False

    # ---------------------------------------------------------------------- lock

    def is_running(self) -> bool:
        """Whether a sweep holds this directory's lock now (probed without taking it for long, and
        without writing to the lock file)."""
        path = self.root / LOCK
        if not path.exists():
            return False
        with open(path) as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_SH | fcntl.LOCK_NB)
            except BlockingIOError:
                return True
            fcntl.flock(fh, fcntl.LOCK_UN)
        return False

    @contextmanager
    def lock(self) -> Iterator[None]:
        """Hold the sweep's lock (a :class:`SweepLocked` error when another process holds it)."""
        self.root.mkdir(parents=True, exist_ok=True)
        fh = open(self.root / LOCK, "a+")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            owner = fh.read().strip() or "?"
            fh.close()
            raise SweepLocked(f"{self.root}: another sweep is running on this directory (pid {owner}); "
                              "wait for it or use another --out", self.root) from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()


def tree_runs(root: str | Path) -> list[RunDir]:
    """Every run under the folder ``root`` (a sweep, a calibration, a benchmark): each run directory,
    and each packed run of a runs table whose directory is not there (:meth:`Sweep.find_run`'s rule)."""
    root = Path(root)
    runs = {p.parent: RunDir(p.parent) for p in root.rglob(MANIFEST) if p.is_file()}
    for table in root.rglob(RUNS_TABLE):
        for run in Sweep(table.parent).packed_runs():
            runs.setdefault(run.path, run)
    return [runs[path] for path in sorted(runs)]


def summary_version(results: pd.DataFrame, where: str = "results") -> int:
    """The summary version of a results table (1 for tables written before the column existed)."""
    if "summary_version" not in results.columns or results["summary_version"].isna().all():
        return 1
    versions = set(results["summary_version"].dropna().astype(int))
    if len(versions) > 1:
        raise DataError(f"{where}: rows of summary versions {sorted(versions)} mixed: `crushgen upgrade` "
                        "re-summarises the older ones from their run directories")
    return versions.pop()


def check_same_measure(version_a: int | None, version_b: int | None, name_a: str, name_b: str) -> None:
    """Refuse to compare two campaigns whose strengths were read on different platens."""
    if PEAK_FORCE_MEANING.get(version_a) != PEAK_FORCE_MEANING.get(version_b) or None in (
            PEAK_FORCE_MEANING.get(version_a), PEAK_FORCE_MEANING.get(version_b)):
        raise DataError(
            f"{name_a} holds summary version {version_a} ({PEAK_FORCE_MEANING.get(version_a, '?')}) and {name_b} "
            f"version {version_b} ({PEAK_FORCE_MEANING.get(version_b, '?')}): not the same measure; re-summarise "
            "the older one (`crushgen upgrade SWEEP_DIR`) before comparing"
        )
