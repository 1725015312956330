"""crushgen's exceptions: one base class, one subclass per kind of problem.

The command line turns each into one ``error:`` line and an exit code: 2 for
configuration and data on disk, 3 for the engine (LAMMPS, MPI, a Dask cluster).
They also derive from the built-in class a caller would expect (``ValueError``
for bad values, ``RuntimeError`` for a failed engine), so code written against
those keeps working.
"""

from __future__ import annotations


class CrushgenError(Exception):
    """Any problem crushgen reports to its user; ``str()`` is the whole message."""

    exit_code = 2


class ConfigError(CrushgenError, ValueError):
    """A configuration value is invalid; the message names the field and the valid range."""


class DataError(CrushgenError, ValueError):
    """A file on disk (manifest, result, table, dump) is missing, damaged, foreign or of another version.

    ``path`` is the offending file or directory.
    """

    def __init__(self, message: str, path=None):
        super().__init__(message)
        self.path = path


class EngineError(CrushgenError, RuntimeError):
    """The engine could not be found or failed (LAMMPS, mpiexec, the Dask scheduler)."""

    exit_code = 3


class MissingData(DataError, FileNotFoundError):
    """A file or directory crushgen needs is not there."""

    def __init__(self, message: str, path=None):
        DataError.__init__(self, message, path)


class FrameOutOfRange(DataError, IndexError):
    """A dump frame the dump does not have."""

    def __init__(self, message: str, path=None):
        DataError.__init__(self, message, path)
