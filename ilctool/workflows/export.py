"""``ilctool export``: a corrections file as what the flight side flies, in one call.

:func:`run_export` checks the output, reads the corrections and picks the writer by what they
shape and the format asked for:

* corrections of one pass of a polynomial trajectory (``update --nominal TRAJ.csv``) as
  ``crazyflie`` or ``setpoints``: the shaped trajectory
  (:func:`ilctool.io.trajectory_export.write_trajectory_export`, in the trajectory's own z-up
  frame);
* any other setpoint-offset corrections, and ``ros2-params`` of any corrections: the shaped
  periodic path or the coefficients
  (:func:`ilctool.workflows.setpoint_learning.export_corrections`).

Options travel as one :class:`ExportOptions`; the result is an :class:`ExportOutcome`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ilctool.errors import CorrectionsError, MismatchError
from ilctool.io.files import read_corrections
from ilctool.io.outputs import check_outputs
from ilctool.io.trajectory_export import (
    is_trajectory_nominal,
    nominal_trajectory,
    write_trajectory_export,
)
from ilctool.workflows.setpoint_learning import export_corrections

if TYPE_CHECKING:
    from ilctool.io.trajectory_export import TrajectoryExport

__all__ = ["FORMATS", "FRAMES", "ExportOptions", "ExportOutcome", "run_export"]

#: Export formats: the path exports of :data:`ilctool.io.export.PATH_EXPORTS`, then the
#: coefficient exports of :data:`ilctool.io.export.EXPORTS` (listed without importing numpy).
FORMATS: tuple[str, ...] = ("setpoints", "crazyflie", "ros2-params")
#: Frames of a ``setpoints`` table of a periodic path: ilctool's z-up ENU, or NED.
FRAMES: tuple[str, ...] = ("enu", "ned")


@dataclass(frozen=True)
class ExportOptions:
    """What :func:`run_export` writes, checked when made.

    Attributes
    ----------
    corrections_path : path
        The corrections file (``ilctool update`` with a setpoint-offset model).
    kind : {"setpoints", "crazyflie", "ros2-params"}
        ``setpoints``: a CSV table ``t,x,y,z,vx,vy,vz,ax,ay,az`` of one period of the shaped
        path (one-pass corrections: the pass, 0 to ``S T`` inclusive); ``crazyflie``: the
        high-level commander's polynomial CSV; ``ros2-params``: the coefficients as ROS 2
        parameters.
    output : path
        File to write.
    nominal_only : bool
        The nominal path (or trajectory) alone, in the same phase.
    rate_hz : float
        ``setpoints``: rows per second of the table, Hz (checked by the writer).
    frame : {"enu", "ned"}
        ``setpoints`` of a periodic path: z-up ENU or NED columns.
    force : bool
        Overwrite an existing ``output`` (never an input).

    Raises
    ------
    CorrectionsError
        ``kind`` or ``frame`` outside its choices, ``rate_hz`` not a number.
    """

    corrections_path: str | os.PathLike[str]
    kind: str
    output: str | os.PathLike[str]
    nominal_only: bool = False
    rate_hz: float = 100.0
    frame: str = "enu"
    force: bool = False

    def __post_init__(self) -> None:
        if self.kind not in FORMATS:
            raise CorrectionsError(f"unknown export {self.kind!r}; choose one of "
                                   f"{', '.join(FORMATS)}")
        if self.frame not in FRAMES:
            raise CorrectionsError(f"unknown frame {self.frame!r}; choose one of "
                                   f"{', '.join(FRAMES)}")
        if isinstance(self.rate_hz, bool) or not isinstance(self.rate_hz, int | float) \
                or math.isnan(self.rate_hz):
            raise CorrectionsError(f"rate_hz must be a number, got {self.rate_hz!r}")


@dataclass(frozen=True)
class ExportOutcome:
    """What :func:`run_export` wrote.

    Attributes
    ----------
    written : Path
        The file written.
    trajectory : TrajectoryExport or None
        For one-pass corrections exported as a trajectory (``crazyflie``, ``setpoints``): its
        pieces, trajectory duration (s), timescale, largest deviation from the shaped path (m)
        and warnings; ``None`` for every other export.
    """

    written: Path
    trajectory: TrajectoryExport | None = None


def run_export(options: ExportOptions) -> ExportOutcome:
    """Write the export ``options`` describe (module docstring); nothing is written on error.

    Raises
    ------
    OutputExistsError, OutputError
        ``output`` exists (and not ``force``) or is the corrections file.
    CorrectionsError, MismatchError, FileFormatError
        The corrections cannot be exported so (no nominal path, ``--nominal`` or ``--frame``
        with a format they do not apply to, a trajectory asked for in NED); one line naming
        the file.
    """
    source, kind = options.corrections_path, options.kind
    check_outputs([options.output], inputs=[source], force=options.force)
    corr = read_corrections(source)
    if not is_trajectory_nominal(corr) or kind not in ("crazyflie", "setpoints"):
        return ExportOutcome(export_corrections(
            source, kind, options.output, nominal_only=options.nominal_only,
            rate_hz=options.rate_hz, force=options.force, frame=options.frame))
    name = Path(source).name
    if options.frame != "enu":
        raise MismatchError(f"{name}: a trajectory flown once is exported in its own frame "
                            f"(z up); --frame {options.frame} is for tables of periodic paths")
    written, export = write_trajectory_export(
        options.output, kind, nominal_trajectory(corr, name), corr,
        nominal_only=options.nominal_only, rate_hz=options.rate_hz, force=options.force)
    return ExportOutcome(written, export)


def _export_shaped(corrections_path: str | os.PathLike[str], kind: str,
                  output: str | os.PathLike[str], *, nominal_only: bool = False,
                  rate_hz: float = 100.0, force: bool = False, frame: str = "enu"
                  ) -> tuple[Path, TrajectoryExport | None]:
    """:func:`run_export` with its options as arguments and the outcome as ``(written,
    trajectory)``: what the deprecated name ``ilctool.workflows.one_pass.export_shaped``
    gives."""
    outcome = run_export(ExportOptions(corrections_path, kind, output,
                                       nominal_only=nominal_only, rate_hz=rate_hz, frame=frame,
                                       force=force))
    return outcome.written, outcome.trajectory
