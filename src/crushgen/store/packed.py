"""A packed campaign: the records of its run directories as the rows of one table.

A light copy (``crushgen archive``) keeps of each run directory only its records: the manifest, the
result and the failure-mode record.  Kept as two or three small files per crush, a campaign of a few
thousand crushes is tens of thousands of files; packed, it is one table beside the campaign's own::

    CAMPAIGN/runs.parquet     one row per run directory: its name, configuration digest and size class
                              (to browse), and the JSON text of its manifest, result and failure-mode
                              record (null where it has none)
    CAMPAIGN/curves.parquet   optional: every packed run's platen table, one row per printed step,
                              with a ``run`` column naming the run

A row reads as the run directory it was (:class:`PackedRun` is a :class:`RunDir` whose records come
from the table), so the sweep, the report and the diagnosis read a packed campaign as they read the
original; the digests in the manifests keep their meaning.  A packed run has none of LAMMPS's outputs
and is never written: whatever needs those, or would change a record, needs the original.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Callable

import pandas as pd

from ..errors import DataError
from .io import parse_json_object, read_parquet, read_text, write_parquet
from .rundir import FAILURE_MODE, MANIFEST, RESULT, SUMMARY_VERSION, RunDir

RUNS_TABLE = "runs.parquet"
CURVES_TABLE = "curves.parquet"
#: the column of the runs table that holds each record, by the file name it has in a run directory
DOCUMENT_COLUMNS = {MANIFEST: "manifest", RESULT: "result", FAILURE_MODE: "failure_mode"}
RUN_COLUMNS = ("name", "digest", "size_class", *DOCUMENT_COLUMNS.values())
#: the column of the curves table that names the run a row belongs to
CURVE_RUN = "run"

#: reads a run directory's platen table (``crushgen.postproc.crush.force_displacement``); the store does
#: not parse LAMMPS's outputs, its caller hands it the reader
CurveReader = Callable[[Path], pd.DataFrame]


class PackedRun(RunDir):
    """One row of a campaign's runs table, read as the run directory it was.

    Parameters
    ----------
    path : Path
        Where the run directory would be (``CAMPAIGN/runs/<name>``): what a result's ``run_dir`` names.
    table : Path
        The runs table it is a row of.
    row : dict
        The row: ``name`` and the JSON text of each record (None where the run has none).
    """

    def __init__(self, path: str | Path, table: str | Path, row: dict):
        super().__init__(path)
        self.table = Path(table)
        self._row = row

    def __repr__(self) -> str:
        return f"PackedRun({str(self.table)!r}, {self.name!r})"

    def __truediv__(self, name: str) -> Path:
        return Path(f"{self.table}[{self.name}]") / name

    def is_run_dir(self) -> bool:
        return self._row.get(DOCUMENT_COLUMNS[MANIFEST]) is not None

    def _exists(self) -> bool:
        return True

    def _document(self, name: str, what: str, required: tuple[str, ...] = ()) -> dict | None:
        text = self._row.get(DOCUMENT_COLUMNS[name])
        if text is None:
            return None
        document = parse_json_object(text, self / name, what, required)
        return {**document, "run_dir": str(self.path)} if name == RESULT else document

    def document_text(self, name: str) -> str | None:
        """The record ``name`` as the table holds it (JSON text; None when the run has none)."""
        return self._row.get(DOCUMENT_COLUMNS[name])

    def has_outputs(self) -> bool:
        return False

    def log_text(self) -> str:
        return ""

    def kept_curve(self) -> pd.DataFrame | None:
        """The run's platen table from the campaign's curves table (None when it keeps none)."""
        path = self.table.with_name(CURVES_TABLE)
        if not path.is_file():
            return None
        curves = _read_curves(str(path), *_stamp(path))
        if CURVE_RUN not in curves.columns:
            raise DataError(f"{path}: no column {CURVE_RUN!r}; not a crushgen curves table", path)
        rows = curves[curves[CURVE_RUN] == self.name]
        return rows.drop(columns=CURVE_RUN).reset_index(drop=True) if len(rows) else None

    # a packed run is a record of a finished crush: nothing here may change it
    def _read_only(self, action: str) -> DataError:
        return DataError(f"{self.table}: {self.name} is a packed run (a light copy keeps its records, not its "
                         f"files): {action} needs the original run directory", self.table)

    def verify(self) -> None:
        raise self._read_only("running its deck")

    def accept_inputs(self) -> None:
        raise self._read_only("accepting its inputs")

    def clear_outputs(self) -> None:
        raise self._read_only("clearing its outputs")

    def write_result(self, summary: dict) -> None:
        raise self._read_only("storing a result")

    def write_failure_mode(self, mode: str, features: dict, criteria: dict, target: Path | None = None) -> Path:
        if target is None:
            raise self._read_only("storing a failure mode")
        return super().write_failure_mode(mode, features, criteria, target)

    def upgrade(self, summarise) -> dict | None:
        version = self.result_version()
        if version in (None, SUMMARY_VERSION):
            return self.result()
        raise self._read_only(f"re-summarising its result (summary version {version})")


def _stamp(path: Path) -> tuple[int, int]:
    stat = path.stat()
    return stat.st_mtime_ns, stat.st_size


@lru_cache(maxsize=8)
def _read_runs(path: str, mtime_ns: int, size: int) -> dict[str, dict]:
    # keyed by the file's stamp: a table replaced since is read again
    table = read_parquet(path)
    missing = [c for c in ("name", *DOCUMENT_COLUMNS.values()) if c not in table.columns]
    if missing:
        raise DataError(f"{path}: no column {', '.join(map(repr, missing))}; not a crushgen runs table "
                        f"(columns present: {', '.join(map(str, table.columns)) or 'none'})", Path(path))
    rows = {}
    for row in table.to_dict("records"):
        row = {k: (None if isinstance(v, float) and v != v else v) for k, v in row.items()}  # NaN as none
        name = row["name"]
        if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
            raise DataError(f"{path}: damaged runs table: run name {name!r}", Path(path))
        if name in rows:
            raise DataError(f"{path}: damaged runs table: run {name!r} has several rows", Path(path))
        rows[name] = row
    return rows


@lru_cache(maxsize=2)
def _read_curves(path: str, mtime_ns: int, size: int) -> pd.DataFrame:
    return read_parquet(path)


def packed_rows(campaign: str | Path) -> dict[str, dict]:
    """The rows of ``campaign``'s runs table by run name (empty when it has none)."""
    path = Path(campaign) / RUNS_TABLE
    if not path.is_file():
        return {}
    return _read_runs(str(path), *_stamp(path))


def record_text(run: RunDir, name: str) -> str | None:
    """The record ``name`` of a run directory or packed run as a packed row holds it: compact JSON (a
    result without ``run_dir``, which names where the run was), or the file's text as it is when it is
    not a JSON object (a damaged record is kept, not mended)."""
    if isinstance(run, PackedRun):
        return run.document_text(name)
    path = run / name
    if not path.is_file():
        return None
    text = read_text(path, name)
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return text
    if not isinstance(value, dict):
        return text
    if name == RESULT:
        value.pop("run_dir", None)
    return json.dumps(value, separators=(",", ":"))


def packed_row(run: RunDir, records: dict[str, str | None]) -> dict:
    """The runs-table row of ``run`` holding ``records`` (JSON text by file name)."""
    digest = size_class = None
    if records.get(MANIFEST) is not None:
        try:
            manifest = json.loads(records[MANIFEST])
            digest, size_class = manifest.get("digest"), manifest.get("size_class")
        except (ValueError, RecursionError, AttributeError):
            pass  # a damaged manifest is packed as it is; reading it says what is wrong
    return {"name": run.name, "digest": digest if isinstance(digest, str) else None,
            "size_class": size_class if isinstance(size_class, str) else None,
            **{column: records.get(name) for name, column in DOCUMENT_COLUMNS.items()}}


def write_runs_table(campaign: Path, rows: list[dict]) -> Path:
    """Write ``campaign``'s runs table (rows sorted by run name, so a table is made the same way twice)."""
    rows = sorted(rows, key=lambda r: r["name"])
    frame = pd.DataFrame(rows, columns=list(RUN_COLUMNS)).astype(object)
    # JSON text packs about 5× with zstd; per-column statistics of long texts would only add to the footer
    return write_parquet(campaign / RUNS_TABLE, frame, compression="zstd", compression_level=19, write_statistics=False)


def write_curves_table(campaign: Path, curves: dict[str, pd.DataFrame]) -> Path | None:
    """Write ``campaign``'s curves table from each run's platen table (None when there is none)."""
    if not curves:
        return None
    frame = pd.concat([c.assign(**{CURVE_RUN: name}) for name, c in sorted(curves.items())], ignore_index=True)
    return write_parquet(campaign / CURVES_TABLE, frame[[CURVE_RUN, *(c for c in frame.columns if c != CURVE_RUN)]],
                         compression="zstd")
