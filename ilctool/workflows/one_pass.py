r"""Learning across flights that each fly one pass of an uploaded polynomial trajectory.

The Crazyflie/Crazyswarm practice: upload a piecewise-polynomial trajectory (``figure8.csv``),
take off, start it with a timescale ``S`` (often relative to where the vehicle hovers), fly it
once, land. Each flight is one learning iteration:

1. the flight's log holds the setpoint sent (the reference) and the motion-capture pose;
2. ``ilctool update`` measures its error against the nominal trajectory over the pass (phase
   ``theta = 2 pi t / (S T)`` from the pass's start) and writes setpoint offsets
   ``corr<i>.json`` carrying the nominal trajectory;
3. ``ilctool export corr<i>.json --format crazyflie`` (:func:`export_shaped`) writes the shaped
   trajectory ``nominal + offsets`` at the nominal's durations
   (:mod:`ilctool.io.trajectory_export`);
4. the next flight uploads that file and starts it with the same timescale.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ilctool.io.trajectory_export import TrajectoryExport

__all__ = ["export_shaped"]


def export_shaped(corrections_path: str | os.PathLike[str], kind: str,
                  output: str | os.PathLike[str], *, nominal_only: bool = False,
                  rate_hz: float = 100.0, force: bool = False
                  ) -> tuple[Path, TrajectoryExport | None]:
    """``ilctool export``: the shaped trajectory of one-pass corrections, or (other
    corrections) what :func:`ilctool.workflows.stack.export_corrections` writes.

    Returns
    -------
    path : Path
        The file written.
    export : TrajectoryExport or None
        For a nominal trajectory: pieces, duration, timescale, deviation, warnings.

    Raises
    ------
    OutputExistsError, OutputError, CorrectionsError, MismatchError
        One line; nothing is written.
    """
    from ilctool.io.files import read_corrections
    from ilctool.io.outputs import check_outputs
    from ilctool.io.trajectory_export import (
        is_trajectory_nominal,
        nominal_trajectory,
        write_trajectory_export,
    )
    from ilctool.workflows.stack import export_corrections

    check_outputs([output], inputs=[corrections_path], force=force)
    corr = read_corrections(corrections_path)
    if not is_trajectory_nominal(corr) or kind not in ("crazyflie", "setpoints"):
        return export_corrections(corrections_path, kind, output, nominal_only=nominal_only,
                                  rate_hz=rate_hz, force=force), None
    nominal = nominal_trajectory(corr, Path(corrections_path).name)
    return write_trajectory_export(output, kind, nominal, corr, nominal_only=nominal_only,
                                   rate_hz=rate_hz, force=force)
