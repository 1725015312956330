"""The storage floor: run directories and sweeps as objects, one atomic writer, reads without side effects.

Every other floor reads and writes run directories and sweeps through
:class:`RunDir` and :class:`Sweep`; no other module names their files.
"""

from .archive import archive
from .io import (finite_or_none, read_json, read_json_object, read_parquet, read_text, replace_dir, replace_file, write_csv,
                 write_json, write_parquet, write_png, write_text)
from .rundir import (ATOM_DUMP, BOND_DUMP, BOND_TABLE, BOND_TYPES, BREAKS, DATA, DECK, DONE, FAILURE_MODE, INPUTS, INTACT_END, LOAD_CELL, LOG,
                     MANIFEST, MANIFEST_KEYS, OUTPUTS, PARSE_KEYS, PEAK_FORCE_MEANING, PLATEN_TABLE, RESULT, SCHEMA, SCREEN, SLOWDOWN, SPEEDUP, SPHERES,
                     SUMMARY_VERSION, RunDir, StaleResult, as_run, check_result, failure_bonds, read_manifest,
                     was_crushed)
from .packed import CURVES_TABLE, RUNS_TABLE, PackedRun
from .sweep import (FAILURES, LOCK, RESULTS, RUNS, SPEC, Sweep, SweepLocked, check_same_measure, summary_version, tree_runs)

__all__ = [
    "ATOM_DUMP", "BOND_DUMP", "BOND_TABLE", "BOND_TYPES", "BREAKS", "DATA", "DECK", "DONE", "FAILURE_MODE", "FAILURES", "INPUTS", "INTACT_END",
    "CURVES_TABLE", "LOAD_CELL", "LOCK", "LOG", "MANIFEST", "MANIFEST_KEYS", "OUTPUTS", "PARSE_KEYS", "PEAK_FORCE_MEANING", "PLATEN_TABLE", "RESULT", "RESULTS",
    "RUNS", "RUNS_TABLE", "SCHEMA", "SCREEN", "SLOWDOWN", "SPEC", "SPEEDUP", "SPHERES", "SUMMARY_VERSION", "PackedRun", "RunDir", "StaleResult", "Sweep", "SweepLocked",
    "archive", "as_run", "check_result", "check_same_measure", "failure_bonds", "finite_or_none", "was_crushed", "read_json", "read_manifest", "read_json_object", "read_parquet", "read_text", "replace_dir",
    "replace_file", "summary_version", "tree_runs", "write_csv", "write_json", "write_parquet", "write_png", "write_text",
]
