r"""Export setpoint offsets of one pass of a polynomial trajectory: the shaped trajectory.

A corrections file of one-pass learning (``ilctool update --nominal TRAJ.csv``) carries the
setpoint offsets ``v_hat`` in the pass's phase ``theta = 2 pi t / (S T)`` and, as its
``nominal``, the pass of the nominal trajectory as a Fourier series in that phase with a
``trajectory`` record (file, sha256, timescale ``S``, relative, the pieces' ``durations_s`` and
``coefficients``, one CSV row of x, y, z, yaw coefficients a piece), from which
:func:`nominal_trajectory` takes the nominal trajectory. What the flight side needs
(:mod:`ilctool.core.paths.shaped_trajectory`):

* ``crazyflie``: the shaped trajectory ``nominal + v_hat`` as the same CSV the nominal one came
  in (``Duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7``, :mod:`ilctool.io.trajectory_csv`):
  the nominal trajectory's durations and number of pieces, coefficients in trajectory time, no
  comment line (Crazyswarm's ``uav_trajectory.py`` reads it with
  ``numpy.loadtxt(delimiter=',', skiprows=1)``). Upload it in place of the nominal one and start
  it with the same timescale ``S`` (and the same ``relative`` choice): phase 0 is the
  trajectory's start, the pass lasts ``S T`` as before.
* ``setpoints``: the exact shaped path sampled over the pass, columns
  ``t,x,y,z,vx,vy,vz,ax,ay,az``, ``t`` wall time at the timescale from 0 (the pass's start) to
  ``S T`` inclusive (``n + 1`` rows, ``n = round(S T rate)``), in the trajectory's own
  coordinates (a relative start adds the vehicle's start position minus row 0); velocities and
  accelerations exact.

``nominal_only`` renders the nominal trajectory alone, in the same form.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ilctool.core.paths.nominal import AXES, NominalPath
from ilctool.core.paths.shaped_trajectory import check_offsets, shaped_path_error, shaped_trajectory
from ilctool.core.paths.trajectory import AXES as TRAJECTORY_AXES
from ilctool.core.paths.trajectory import MAX_ORDER, MAX_PIECES, PolynomialTrajectory
from ilctool.core.types import Corrections
from ilctool.errors import CorrectionsError, MismatchError
from ilctool.io.outputs import atomic_write_text
from ilctool.io.setpoints import SETPOINT_COLUMNS
from ilctool.io.trajectory_csv import trajectory_csv

if TYPE_CHECKING:
    from ilctool.core.paths.trajectory import PolynomialTrajectory

__all__ = ["TrajectoryExport", "is_trajectory_nominal", "nominal_trajectory",
           "render_trajectory_export", "write_trajectory_export", "DEFAULT_TOL_M"]
#: Largest distance between the exported pieces and the shaped path before a warning, m.
DEFAULT_TOL_M = 1e-3
#: Most rows of a ``setpoints`` export.
MAX_ROWS = 10_000_000


@dataclass(frozen=True)
class TrajectoryExport:
    """What :func:`render_trajectory_export` made.

    Attributes
    ----------
    text : str
        The file's content.
    kind : str
        ``crazyflie`` or ``setpoints``.
    pieces : int
        Pieces of the trajectory (its durations are the nominal's).
    duration_s : float
        ``T``, trajectory time, s.
    timescale : float
        ``S`` the offsets were learned at (start the trajectory with it).
    deviation_m : float
        ``crazyflie``: largest distance between the pieces and the exact shaped path, m (0 for
        ``setpoints`` and the nominal alone).
    warnings : tuple of str
        Doubts about the result (a deviation above the tolerance).
    """

    text: str
    kind: str
    pieces: int
    duration_s: float
    timescale: float
    deviation_m: float
    warnings: tuple[str, ...] = ()


def is_trajectory_nominal(corr: Corrections) -> bool:
    """Whether ``corr`` shapes one pass of a polynomial trajectory (its nominal path has a
    ``trajectory`` record)."""
    return isinstance((corr.nominal or {}).get("trajectory"), Mapping)


def nominal_trajectory(corr: Corrections, name: str) -> PolynomialTrajectory:
    """The nominal trajectory of a corrections file, at its timescale, offset 0 (module
    docstring).

    Raises
    ------
    CorrectionsError
        No nominal trajectory in the file, or a malformed one (one line naming ``name``).
    MismatchError
        Corrections that are not setpoint offsets ``x, y, z``.
    """
    record = (corr.nominal or {}).get("trajectory")
    if not isinstance(record, Mapping) or "coefficients" not in record:
        raise CorrectionsError(f"{name}: corrections hold no nominal trajectory with its "
                               "coefficients (not setpoint offsets of one pass of a polynomial "
                               "trajectory: update with --nominal TRAJ.csv)")
    if tuple(corr.inputs) != AXES:
        raise MismatchError(f"{name}: corrections have inputs {', '.join(corr.inputs)}; a "
                            f"trajectory export needs setpoint offsets {', '.join(AXES)}")
    durations, coefficients = record.get("durations_s"), record["coefficients"]
    width = len(TRAJECTORY_AXES) * (MAX_ORDER + 1)
    # bounded before numpy allocates: one row of at most 4 x 16 numbers a piece (CSV layout)
    if (not isinstance(durations, list | tuple) or not 1 <= len(durations) <= MAX_PIECES
            or not isinstance(coefficients, list | tuple)
            or len(coefficients) != len(durations)
            or not all(isinstance(row, list | tuple) and 0 < len(row) <= width
                       and len(row) % len(TRAJECTORY_AXES) == 0 for row in coefficients)):
        raise CorrectionsError(f"{name}: nominal trajectory: durations_s and coefficients must "
                               f"list the same 1 to {MAX_PIECES} pieces, a row of x, y, z, yaw "
                               "coefficients each")
    try:
        coef = np.array(coefficients, dtype=np.float64)
        return PolynomialTrajectory(
            np.array(durations, dtype=np.float64),
            coef.reshape(coef.shape[0], len(TRAJECTORY_AXES), -1),
            float(record.get("timescale", 1.0)))
    except (TypeError, ValueError) as err:  # TrajectoryError among them
        raise CorrectionsError(f"{name}: nominal trajectory: {err}") from None


def _setpoints_text(nominal: PolynomialTrajectory, corr: Corrections | None,
                    rate_hz: float) -> str:
    if isinstance(rate_hz, bool) or not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise CorrectionsError(f"setpoint rate must be a positive number of Hz, got {rate_hz!r}")
    period = nominal.wall_duration
    n = int(round(period * rate_hz))
    if n < 2 or n + 1 > MAX_ROWS:
        raise CorrectionsError(f"a pass of {period:g} s at {rate_hz:g} Hz gives {n + 1} rows; "
                               f"need 3 to {MAX_ROWS}")
    t = np.arange(n + 1) * (period / n)
    cols = [t[:, None]]
    for d in range(3):
        cols.append(nominal.evaluate(t, d)[:, :3])
    if corr is not None:
        # the offsets as the Fourier series of a period S T: exact derivatives
        v = NominalPath(period, corr.r0, corr.r, corr.s)
        theta = 2.0 * math.pi * t / period
        for d in range(3):
            cols[d + 1] = cols[d + 1] + v.evaluate(theta, d)
    table = np.hstack(cols)
    lines = [",".join(SETPOINT_COLUMNS)]
    lines += [",".join(repr(float(x)) for x in row) for row in table]
    return "\n".join(lines) + "\n"


def render_trajectory_export(kind: str, nominal: PolynomialTrajectory,
                             corrections: Corrections | None = None, *,
                             nominal_only: bool = False, rate_hz: float = 100.0,
                             tol_m: float = DEFAULT_TOL_M) -> TrajectoryExport:
    """The ``crazyflie`` or ``setpoints`` export of ``nominal + v_hat(corrections)`` (module
    docstring).

    Raises
    ------
    CorrectionsError
        Unknown kind, a bad rate or tolerance.
    MismatchError
        Offsets learned for another pass (``omega`` not ``2 pi / (S T)``).
    """
    if kind not in ("crazyflie", "setpoints"):
        raise CorrectionsError(f"unknown trajectory export {kind!r}; choose crazyflie or "
                               "setpoints")
    if not (math.isfinite(tol_m) and tol_m > 0.0):
        raise CorrectionsError(f"export tolerance must be positive, got {tol_m!r}")
    corr = None if nominal_only else corrections
    if corr is not None:
        check_offsets(nominal, corr.omega, corr.r0, corr.r, corr.s)
    def made(text: str, deviation: float = 0.0,
             warnings: tuple[str, ...] = ()) -> TrajectoryExport:
        return TrajectoryExport(text, kind, nominal.n_pieces, nominal.duration,
                                nominal.timescale, deviation, warnings)

    if kind == "setpoints":
        return made(_setpoints_text(nominal, corr, rate_hz))
    if corr is None:
        return made(trajectory_csv(nominal))
    shaped = shaped_trajectory(nominal, corr.omega, corr.r0, corr.r, corr.s)
    deviation = shaped_path_error(shaped, nominal, corr.omega, corr.r0, corr.r, corr.s)
    warnings: tuple[str, ...] = ()
    if not deviation <= tol_m:
        warnings = (f"the shaped trajectory's pieces deviate from the shaped path by up to "
                    f"{deviation * 1e3:.3g} mm (more than {tol_m * 1e3:g} mm): the offsets "
                    f"change faster than {nominal.n_pieces} pieces of order {nominal.order} "
                    "follow (a lower --order in update keeps them smoother)",)
    return made(trajectory_csv(shaped), deviation, warnings)


def write_trajectory_export(target: str | os.PathLike[str], kind: str,
                            nominal: PolynomialTrajectory,
                            corrections: Corrections | None = None, *,
                            nominal_only: bool = False, rate_hz: float = 100.0,
                            tol_m: float = DEFAULT_TOL_M,
                            force: bool = False) -> tuple[Path, TrajectoryExport]:
    """Render (:func:`render_trajectory_export`) and write atomically; nothing is written on
    error."""
    export = render_trajectory_export(kind, nominal, corrections, nominal_only=nominal_only,
                                      rate_hz=rate_hz, tol_m=tol_m)
    return atomic_write_text(target, export.text, force=force), export
