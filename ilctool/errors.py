"""The exception hierarchy of ilctool.

Every error ilctool raises on purpose derives from :class:`IlcError`. Each subclass also inherits
the builtin exception it refines (``LogFormatError`` is a ``ValueError``), so callers that only
know the builtins still catch them. The command line turns any ``IlcError`` into one line on
stderr and exit code 1.
"""

from __future__ import annotations

__all__ = [
    "IlcError",
    "LogFormatError",
    "TopicError",
    "SegmentationError",
    "FitError",
    "ModelError",
    "CorrectionsError",
    "FileFormatError",
    "MismatchError",
    "OutputExistsError",
    "OutputError",
    "SolverError",
    "LimitError",
    "ResourceLimitError",
    "SimulationError",
    "CrashError",
    "ScenarioError",
    "IdentificationError",
    "TrajectoryError",
    "WorkerError",
]


class IlcError(Exception):
    """Root of all errors ilctool raises deliberately."""


class LogFormatError(IlcError, ValueError):
    """A flight log is truncated, corrupt, empty, of an unknown format or holds bad samples."""


class TopicError(IlcError, KeyError):
    """A requested topic or field is missing from a log; the message lists what exists."""

    def __str__(self) -> str:  # KeyError would repr() the message; keep it readable
        return str(self.args[0]) if self.args else ""


class SegmentationError(IlcError, ValueError):
    """No circle, too few complete circles, or an unusable time window."""


class FitError(IlcError, ValueError):
    """The Fourier fit is ill-posed (too few samples, phase coverage too poor)."""


class ModelError(IlcError, ValueError):
    """A closed-loop model is malformed, unstable or has a singular harmonic response."""


class CorrectionsError(IlcError, ValueError):
    """A corrections value is malformed (shapes, names, gamma)."""


class FileFormatError(IlcError, ValueError):
    """An ilctool JSON file (model, fit, corrections) is unreadable or violates its schema."""


class MismatchError(IlcError, ValueError):
    """Files that must agree (dimensions, order, omega, names) do not."""


class OutputExistsError(IlcError, FileExistsError):
    """An output file exists and ``force`` was not given."""


class OutputError(IlcError, OSError):
    """An output cannot be written (permissions, a file where a directory should be, disk full)."""


class SolverError(IlcError, RuntimeError):
    """An optimisation problem was infeasible or its solver failed."""


class LimitError(IlcError, ValueError):
    """A correction would exceed hard safety limits."""


class ResourceLimitError(IlcError, MemoryError):
    """Reading an input would exceed a resource budget of :mod:`ilctool.io.limits`.

    The message names the limit and how to raise it (``ILCTOOL_MAX_MEMORY``).
    """


class SimulationError(IlcError, RuntimeError):
    """The simulator could not run as configured."""


class CrashError(SimulationError):
    """The simulated flight crashed (pendulum fell, vehicle diverged)."""


class ScenarioError(IlcError, ValueError):
    """A scenario name or scenario file is unknown or invalid."""


class IdentificationError(IlcError, ValueError):
    """Identification data is insufficient or degenerate (too few or collinear experiments)."""


class TrajectoryError(IlcError, ValueError):
    """A piecewise polynomial trajectory is malformed, or a flight does not fly it."""


class WorkerError(IlcError, RuntimeError):
    """A worker process of a batch could not start, or died while it ran a task."""
