"""A run directory: the contract between floors, and the only code that knows its files.

A run directory holds everything a later step needs (deck, data, bond table,
manifest, LAMMPS outputs, the crush's result), so any step can be rerun alone,
on this machine or on files copied from a cluster.  :class:`RunDir` owns the
file names, the end-of-run sentinel, the manifest's schema, the digests of the
rendered files and the stored result; reading it never writes.
"""

from __future__ import annotations

import hashlib
import math
from numbers import Real
from pathlib import Path
from typing import Callable

from ..errors import DataError, MissingData
from .io import finite_or_none, read_json_object, replace_dir, write_json

MANIFEST = "crushgen.json"
DECK = "in.crush"
DATA = "grain.data"
BOND_TABLE = "bonds.csv"
BOND_TYPES = "bond_types.csv"
SPHERES = "spheres.csv"
LOG = "log.lammps"
SCREEN = "screen.txt"
PLATEN_TABLE = "platen.txt"
BREAKS = "breaks.txt"
RESULT = "result.json"
#: the crush's failure mode, classified while its outputs were at hand (a light copy keeps it)
FAILURE_MODE = "failure_mode.json"
ATOM_DUMP = "dump.atoms"
BOND_DUMP = "dump.bonds"

#: files a rendered run directory holds, each with its digest in the manifest
INPUTS = (DECK, DATA, BOND_TABLE, BOND_TYPES, SPHERES)
#: files a run writes; cleared before a (re)run so no stale output survives
OUTPUTS = (LOG, SCREEN, PLATEN_TABLE, BREAKS, ATOM_DUMP, BOND_DUMP)

#: the line the deck prints as its last command (templates/in.crush.j2): a log without it did not finish
DONE = "CRUSHGEN_DONE"
#: the line a deck prints when its platen speeds up after the peak
SPEEDUP = "CRUSHGEN_SPEEDUP"
#: ... and when it slows down again, for a second peak
SLOWDOWN = "CRUSHGEN_SLOWDOWN"
#: the line a deck prints when the first damage ends its fast intact phase (loading.intact_speedup)
INTACT_END = "CRUSHGEN_INTACT_END"

#: the platen table's column that is the crushing force (the deck's stop rule watches the other): the
#: fixed (bottom) platen's, the load the grain transmits to its support.  The moving platen also
#: pushes the local-damping drag and the momentum of the grain's moving part, which grow with
#: platen speed and never reach the support (benchmarks/results/quasi_static.md).
LOAD_CELL = "F_bottom"

#: manifest schema this version writes; 1 lacks the digests of the rendered files
SCHEMA = 2
#: what a manifest crushgen rendered holds (a summary needs all of it)
MANIFEST_KEYS = ("digest", "seed", "size_class", "config", "grain", "deck", "weak_strong_threshold")
#: what parsing a run's outputs needs of its manifest (time step, platen speed, weak/strong threshold)
PARSE_KEYS = ("deck", "weak_strong_threshold")

#: how a result was summarised; an older one is re-summarised from the run's outputs by an explicit
#: upgrade.  1: force on the moving platen; 2: force on the support (LOAD_CELL); 3: as 2, with
#: ``porosity`` after the radius shrink (the packing's value is ``packing_porosity``) and the
#: bonded pairs' initial gaps
SUMMARY_VERSION = 3
_TOP, _SUPPORT = "the peak force on the moving (top) platen", "the peak force on the support (fixed bottom platen)"
#: the strength each summary version reads: versions that read the same force measure the same σ
PEAK_FORCE_MEANING = {1: _TOP, 2: _SUPPORT, 3: _SUPPORT}
#: numbers every current result holds (what the command line prints and a sweep's table needs)
RESULT_NUMBERS = (
    "sigma", "sigma_nominal", "peak_force", "d_gap", "d_nominal", "travel_at_peak", "steps", "spheres", "bonds",
    "broken_peak", "broken_end", "p_peak", "p_w_peak", "p_h_peak",
)
RESULT_KEYS = ("summary_version", "digest", "seed", "size_class", "complete", "psi_peak", *RESULT_NUMBERS)


def failure_bonds(stop_broken: float, n_bonds: int) -> int:
    """Bonds that must break before the stop rule may call a grain crushed: ``stop_broken`` of them,
    rounded up (the deck's count)."""
    return int(math.ceil(stop_broken * n_bonds))


def was_crushed(broken: int, stop_broken: float, n_bonds: int) -> bool:
    """Whether a crush that broke ``broken`` of its ``n_bonds`` bonds crushed the grain: at least the stop
    rule's share of them, and at least one.  A grain that rolls, topples or slides under the platen
    reaches the travel limit with (almost) every bond whole; its peak force is no crushing strength."""
    return broken >= max(1, failure_bonds(stop_broken, n_bonds))


def file_digest(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _is_number(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)


class RunDir:
    """One crush's directory.

    Parameters
    ----------
    path : str or Path
        The directory (it need not exist yet).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    def __truediv__(self, name: str) -> Path:
        """Where the run keeps the file ``name`` (what its errors name)."""
        return self.path / name

    @property
    def name(self) -> str:
        return self.path.name

    def is_run_dir(self) -> bool:
        return (self.path / MANIFEST).is_file()

    def _exists(self) -> bool:
        return self.path.is_dir()

    def _document(self, name: str, what: str, required: tuple[str, ...] = ()) -> dict | None:
        """The JSON object the run keeps as ``name`` (None when it has none), validated as a JSON object
        holding the ``required`` keys: the one read of a manifest, result or failure-mode record."""
        path = self / name
        return read_json_object(path, what, required) if path.exists() else None

    # ------------------------------------------------------------------ manifest

    def manifest(self, *required: str) -> dict:
        """The validated manifest; a :class:`DataError` naming the file when missing, damaged, newer, or
        without one of the ``required`` keys (a hand-made manifest need only hold what its reader uses)."""
        path = self / MANIFEST
        if not self._exists():
            raise MissingData(f"{self.path}: no such run directory", self.path)
        manifest = self._document(MANIFEST, "manifest", required)
        if manifest is None:
            raise MissingData(f"{self.path}: no {MANIFEST}; not a crushgen run directory", self.path)
        schema = manifest.get("schema", 1)
        if not isinstance(schema, int) or isinstance(schema, bool):
            raise DataError(f"{path}: damaged manifest: schema {schema!r} is not an integer", path)
        if schema > SCHEMA:
            raise DataError(
                f"{path}: manifest schema {schema} was written by a newer crushgen "
                f"({manifest.get('crushgen_version')}); this one reads schema {SCHEMA} and older", path
            )
        for key in ("config", "grain", "deck"):
            if key in manifest and not isinstance(manifest[key], dict):
                raise DataError(f"{path}: damaged manifest: {key!r} is not an object", path)
        if "digest" in manifest and not isinstance(manifest["digest"], str):
            raise DataError(f"{path}: damaged manifest: 'digest' is not a string", path)
        return manifest

    def config_digest(self) -> str | None:
        """The configuration digest the directory was rendered for; None when it holds no readable manifest."""
        try:
            return self.manifest("digest")["digest"]
        except DataError:
            return None

    # ----------------------------------------------------------------- rendering

    @classmethod
    def create(cls, path: str | Path, write_inputs: Callable[[Path], None], manifest: dict) -> "RunDir":
        """Write a run directory atomically: ``write_inputs(tmp)`` writes the :data:`INPUTS`, then the
        manifest is written with their digests.  A directory already at ``path`` is replaced whole."""

        def fill(tmp: Path) -> None:
            write_inputs(tmp)
            missing = [name for name in INPUTS if not (tmp / name).is_file()]
            if missing:
                raise RuntimeError(f"rendering wrote no {', '.join(missing)}")
            files = {name: file_digest(tmp / name) for name in INPUTS}
            write_json(tmp / MANIFEST, {"schema": SCHEMA, **manifest, "files": files})

        return cls(replace_dir(path, fill))

    def verify(self) -> None:
        """Check the rendered files against the digests recorded at render time.

        Raises
        ------
        DataError
            Naming the first file that changed or is gone, or when the manifest predates digests.
        """
        manifest = self.manifest()
        files = manifest.get("files")
        if not isinstance(files, dict):
            raise DataError(
                f"{self.path}: its manifest (schema {manifest.get('schema', 1)}) records no digests of the rendered "
                "files, so the deck cannot be checked before it runs; render the grain again (crushgen render)",
                self.path,
            )
        for name in INPUTS:
            path = self.path / name
            if not path.is_file():
                raise MissingData(f"{path}: missing from the run directory (rendered at {manifest.get('created', '?')})", path)
            if files.get(name) != file_digest(path):
                raise DataError(
                    f"{path}: changed since it was rendered (its digest differs from the manifest's): refusing to "
                    "run a deck crushgen did not write; render the grain again into a new folder", path
                )

    def accept_inputs(self) -> None:
        """Record the run directory's current files as the ones to run.

        For a deck edited on purpose (a benchmark's variant, a test provoking a LAMMPS error):
        whatever is recorded here runs as it is, so the promise that only numbers reach LAMMPS
        covers rendered decks only.
        """
        manifest = self.manifest()
        write_json(self.path / MANIFEST, {**manifest, "schema": SCHEMA,
                                          "files": {name: file_digest(self.path / name) for name in INPUTS}})

    def has_digests(self) -> bool:
        try:
            return isinstance(self.manifest().get("files"), dict)
        except DataError:
            return False

    # ------------------------------------------------------------------- outputs

    def clear_outputs(self) -> None:
        for name in (*OUTPUTS, RESULT, FAILURE_MODE):
            (self.path / name).unlink(missing_ok=True)

    def kept_curve(self):
        """The platen table a packed campaign keeps for the run; None for a run directory, whose curve
        is its own platen table (read by ``crushgen.postproc``)."""
        return None

    def log_text(self) -> str:
        path = self.path / LOG
        return path.read_text(errors="replace") if path.exists() else ""

    def finished(self) -> bool:
        """Whether the log holds the deck's last line (the run reached its end)."""
        return DONE in self.log_text()

    # -------------------------------------------------------------------- result

    def stored_result(self) -> dict | None:
        """``result.json`` as a JSON object, of any summary version (None when there is none).

        Raises
        ------
        DataError
            When the file is damaged: not JSON, not an object, an unknown summary version.
        """
        path = self / RESULT
        result = self._document(RESULT, "result")
        if result is None:
            return None
        version = result.get("summary_version", 1)
        if not isinstance(version, int) or isinstance(version, bool) or not 1 <= version <= SUMMARY_VERSION:
            raise DataError(f"{path}: damaged result: summary version {version!r} (this crushgen writes 1-{SUMMARY_VERSION})", path)
        return result

    def result_version(self) -> int | None:
        result = self.stored_result()
        return None if result is None else result.get("summary_version", 1)

    def result(self) -> dict | None:
        """The crush's result in the current summary version (None when the run has not finished).

        ``run_dir`` is this directory's path, wherever the run was made.

        Raises
        ------
        DataError
            When ``result.json`` is damaged, belongs to another configuration, is incomplete, or was
            summarised by an older crushgen (``upgrade`` re-summarises it).
        """
        result = self.stored_result()
        if result is None:
            return None
        path = self / RESULT
        version = result.get("summary_version", 1)
        if version != SUMMARY_VERSION:
            raise StaleResult(
                f"{path}: summarised by an older crushgen (summary version {version}: "
                f"{PEAK_FORCE_MEANING.get(version, '?')}; now {SUMMARY_VERSION}); `crushgen upgrade {self.path}` "
                "re-summarises it from the run's outputs", path
            )
        check_result(result, path)
        digest = self.config_digest()
        if digest is not None and result["digest"] != digest:
            raise DataError(f"{path}: damaged result: digest {result['digest']!r} is not the run's {digest!r}", path)
        return {**result, "run_dir": str(self.path)}

    def write_result(self, summary: dict) -> None:
        """Store a complete, current result (anything else is refused: a result is never partial)."""
        check_result(summary, self.path / RESULT)
        write_json(self.path / RESULT, {**summary, "run_dir": str(self.path)})

    def upgrade(self, summarise: Callable[[Path], dict]) -> dict | None:
        """Re-summarise an older result from the run's own outputs, keeping its wall time and engine.

        Returns the current result (None when the run has none).  The stored result is replaced only
        by a complete one: outputs that are cut or gone now leave it as it was and raise.

        Raises
        ------
        DataError
            When the outputs no longer give a complete result.
        """
        self.manifest(*MANIFEST_KEYS)
        old = self.stored_result()
        if old is None or old.get("summary_version", 1) == SUMMARY_VERSION:
            return self.result()
        fresh = summarise(self.path)
        if not fresh.get("complete"):
            raise DataError(
                f"{self.path}: its result (summary version {old.get('summary_version', 1)}) cannot be re-summarised: "
                f"the run's outputs are incomplete now ({PLATEN_TABLE}, {BREAKS} or {LOG} cut or missing); "
                f"{RESULT} is left as it was. Run the grain again in a new folder", self.path
            )
        keep = {k: old[k] for k in ("wall_time", "engine") if k in old}
        self.write_result({**fresh, **keep})
        return self.result()

    # -------------------------------------------------------------- failure mode

    def has_outputs(self) -> bool:
        """Whether LAMMPS's outputs that a failure mode is classified from are here (a light copy has none)."""
        return all((self.path / name).is_file() for name in (PLATEN_TABLE, BREAKS))

    def stored_failure_mode(self) -> dict | None:
        """The failure-mode record kept with the run (None when there is none).

        A record holds ``mode`` (a string), ``features`` and ``criteria`` (objects: what the mode was
        classified from, and with which thresholds) and the configuration ``digest`` of the run it
        belongs to.

        Raises
        ------
        DataError
            When the record is damaged or belongs to another run.
        """
        path = self / FAILURE_MODE
        record = self._document(FAILURE_MODE, "failure-mode record", FAILURE_MODE_KEYS)
        if record is None:
            return None
        if not isinstance(record["mode"], str):
            raise DataError(f"{path}: damaged failure-mode record: mode {record['mode']!r} is not a string", path)
        for key in ("features", "criteria"):
            if not isinstance(record[key], dict):
                raise DataError(f"{path}: damaged failure-mode record: {key!r} is not an object", path)
        digest = self.config_digest()
        if digest is not None and record["digest"] != digest:
            raise DataError(f"{path}: failure-mode record of another run (digest {record['digest']!r}, "
                            f"the run's is {digest!r})", path)
        return record

    def failure_mode_record(self, mode: str, features: dict, criteria: dict) -> dict:
        """The run's failure mode with what it was classified from, as its record holds it (numbers that
        are NaN or infinite as null)."""
        return {"mode": mode, "features": {k: _json_value(v) for k, v in features.items()},
                "criteria": {k: _json_value(v) for k, v in criteria.items()},
                "digest": self.manifest("digest")["digest"]}

    def write_failure_mode(self, mode: str, features: dict, criteria: dict, target: Path | None = None) -> Path:
        """Store the run's failure mode (:meth:`failure_mode_record`) in this directory or, with
        ``target``, in that one (the run's copy)."""
        return write_json(Path(target or self.path) / FAILURE_MODE, self.failure_mode_record(mode, features, criteria))


#: what a failure-mode record holds
FAILURE_MODE_KEYS = ("mode", "features", "criteria", "digest")


def _json_value(value):
    """A feature as JSON holds it: numpy scalars as Python numbers, NaN and infinities as null."""
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):
        value = value.item()
    return finite_or_none(value) if isinstance(value, float) else value


class StaleResult(DataError):
    """A result summarised by an older crushgen: an explicit upgrade re-summarises it."""


def check_result(result: dict, path: Path) -> None:
    """Refuse a result that is not a complete, current summary (a :class:`DataError` naming ``path``)."""
    missing = [k for k in RESULT_KEYS if k not in result]
    if missing:
        raise DataError(f"{path}: damaged result: no {', '.join(map(repr, missing))}", path)
    if result["summary_version"] != SUMMARY_VERSION:
        raise DataError(f"{path}: summary version {result['summary_version']!r}, not {SUMMARY_VERSION}", path)
    if result["complete"] is not True:
        raise DataError(f"{path}: an incomplete summary ('complete' is {result['complete']!r}) is not a result", path)
    bad = [k for k in RESULT_NUMBERS if not _is_number(result[k])]
    if bad:
        raise DataError(f"{path}: damaged result: {', '.join(f'{k} = {result[k]!r}' for k in bad)} (finite numbers expected)", path)
    if result["psi_peak"] is not None and not _is_number(result["psi_peak"]):
        raise DataError(f"{path}: damaged result: psi_peak = {result['psi_peak']!r}", path)


def as_run(run: "RunDir | str | Path") -> RunDir:
    """``run`` itself when it is a run (a directory or a packed one), else the run directory at that path."""
    return run if isinstance(run, RunDir) else RunDir(run)


def read_manifest(run_dir: str | Path, *required: str) -> dict:
    """The validated manifest of ``run_dir`` (see :meth:`RunDir.manifest`)."""
    return RunDir(run_dir).manifest(*required)
