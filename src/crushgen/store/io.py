"""The one atomic writer, and readers that never write.

Every file crushgen leaves behind is written to a temporary name beside its
target and renamed over it, so a reader (another process, a sweep resuming
after a kill) sees the old file or the new one, never half of one.  A failed
write (disk full, quota, an exception in the caller's writer) leaves no
temporary file behind.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import uuid
from pathlib import Path
from typing import Any, Callable

from ..errors import DataError, MissingData


def _temporary(path: Path) -> Path:
    # hidden, beside the target (same file system, so the rename is atomic), unique per writer
    return path.with_name(f".{path.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}")


def replace_file(path: str | Path, write: Callable[[Path], Any]) -> Path:
    """Call ``write(tmp)`` to fill a temporary file, then rename it over ``path``."""
    path = Path(path)
    tmp = _temporary(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def replace_dir(path: str | Path, fill: Callable[[Path], Any]) -> Path:
    """Call ``fill(tmp)`` on a new temporary folder, then put it in the place of ``path``."""
    path = Path(path)
    tmp = _temporary(path)
    tmp.mkdir(parents=True)
    try:
        fill(tmp)
        if path.exists():
            shutil.rmtree(path)
        os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return path


def write_text(path: str | Path, text: str) -> Path:
    return replace_file(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def finite_or_none(x: float) -> float | None:
    """A number for a JSON record: None (null) where it is NaN or infinite, which JSON cannot hold."""
    return float(x) if math.isfinite(x) else None


def write_json(path: str | Path, value: Any) -> Path:
    return write_text(path, json.dumps(value, indent=2, default=str))


def write_parquet(path: str | Path, frame, **options) -> Path:
    return replace_file(path, lambda tmp: frame.to_parquet(tmp, index=False, **options))


def write_csv(path: str | Path, frame, **options) -> Path:
    return replace_file(path, lambda tmp: frame.to_csv(tmp, index=False, **options))


def write_png(path: str | Path, figure, dpi: int = 120) -> Path:
    return replace_file(path, lambda tmp: figure.savefig(tmp, format="png", dpi=dpi))


#: the largest JSON or TOML file crushgen reads (a manifest of 200,000 spheres is far smaller):
#: a device or a runaway file given by mistake is refused instead of read forever
MAX_TEXT_BYTES = 64 * 2**20


def read_text(path: str | Path, what: str = "file") -> str:
    """The UTF-8 text of a regular file; a :class:`DataError` naming it when it cannot be read."""
    path = Path(path)
    try:
        if not path.exists():
            raise MissingData(f"{path}: {what} not found", path)
        if not path.is_file():
            raise DataError(f"{path}: not a regular file (a {what} was expected)", path)
        if path.stat().st_size > MAX_TEXT_BYTES:
            raise DataError(f"{path}: {path.stat().st_size} bytes, more than a {what} can hold", path)
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start}); not a {what}", path) from None
    except OSError as exc:
        raise DataError(f"{path}: cannot read the {what} ({exc.strerror or exc})", path) from None


def _loads(text: str, where: str | Path, what: str) -> Any:
    """``text`` parsed as JSON; a :class:`DataError` naming ``where`` when it is not JSON or nested too
    deeply for the parser."""
    try:
        return json.loads(text)
    except RecursionError:
        raise DataError(f"{where}: damaged {what}, not valid JSON (nested too deeply)", Path(where)) from None
    except ValueError as exc:  # json.JSONDecodeError among them
        raise DataError(f"{where}: damaged {what}, not valid JSON ({exc})", Path(where)) from None


def read_json(path: str | Path, what: str = "JSON file") -> Any:
    """A JSON document; a :class:`DataError` naming the file when it is unreadable or not JSON."""
    return _loads(read_text(path, what), path, what)


def read_json_object(path: str | Path, what: str, required: tuple[str, ...] = ()) -> dict:
    """A JSON object holding at least the ``required`` keys; a :class:`DataError` naming the file otherwise."""
    return check_json_object(read_json(path, what), path, what, required)


def parse_json_object(text: str, where: str | Path, what: str, required: tuple[str, ...] = ()) -> dict:
    """A JSON object from ``text`` (a document kept in a table), checked as :func:`read_json_object`
    checks a file; ``where`` names it in the errors."""
    if not isinstance(text, str):
        raise DataError(f"{where}: damaged {what}: JSON text was expected, found {type(text).__name__}", Path(where))
    return check_json_object(_loads(text, where, what), where, what, required)


def check_json_object(value: Any, path: str | Path, what: str, required: tuple[str, ...] = ()) -> dict:
    """``value`` when it is a JSON object holding the ``required`` keys; a :class:`DataError` naming ``path``."""
    if not isinstance(value, dict):
        raise DataError(f"{path}: damaged {what}: a JSON object was expected, found {type(value).__name__}", Path(path))
    missing = [k for k in required if k not in value]
    if missing:
        raise DataError(f"{path}: damaged {what}: no {', '.join(map(repr, missing))}", Path(path))
    return value


def read_parquet(path: str | Path):
    """A Parquet table that a running sweep may be replacing, read from one snapshot.

    The sweep replaces its tables atomically (write, then rename), but
    ``pandas.read_parquet(path)`` opens the path more than once (size, footer,
    pages), so a rename in between mixes two files and fails. One open handle
    pins one inode: this read always sees one whole table.
    """
    import pandas as pd  # only the table readers need it

    try:
        with open(path, "rb") as handle:
            return pd.read_parquet(handle)
    except OSError as exc:
        if isinstance(exc, FileNotFoundError):
            raise MissingData(f"{path}: no such table", Path(path)) from None
        raise DataError(f"{path}: not a readable Parquet table ({exc})", Path(path)) from None
    except Exception as exc:  # pyarrow's errors for a damaged file are of several kinds
        raise DataError(f"{path}: not a readable Parquet table ({exc})", Path(path)) from None
