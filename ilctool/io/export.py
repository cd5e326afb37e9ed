"""Export corrections for flight software: ROS 2 parameter YAML, setpoint tables, Crazyflie.

Corrections of the pendulum rig's inputs go out as ROS 2 parameters (:data:`EXPORTS`). For a
position-controlled vehicle the correction is a setpoint offset added to a nominal path, and
what the flight side needs is the *shaped path* itself (:data:`PATH_EXPORTS`,
:func:`render_path_export`): ``setpoints`` (the CSV table ``t,x,y,z,vx,vy,vz,ax,ay,az`` of one
period, :mod:`ilctool.io.setpoints`; ``frame="ned"``: the same table in NED for PX4 offboard
``TrajectorySetpoint`` or ArduPilot Guided ``SET_POSITION_TARGET_LOCAL_NED``) or ``crazyflie``
(the high-level commander's piecewise-polynomial CSV). ``nominal=True`` renders the nominal
path alone, in the same phase.

ROS 2 parameters:

The YAML holds one node's ``ros__parameters`` with scalars ``iteration``, ``order``,
``omega`` (rad/s), ``gamma``, the ``inputs`` name list, and one flat float list per input channel
in the order ``[r0, r_1, s_1, r_2, s_2, ..., r_N, s_N]``, so that a flight node evaluates

    v_hat_i(theta) = c[0] + sum_k c[2k-1] cos(k theta) + c[2k] sin(k theta).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import TYPE_CHECKING

from ilctool.core.types import Corrections
from ilctool.errors import CorrectionsError
from ilctool.io.outputs import atomic_write_text
from ilctool.io.setpoints import crazyflie_csv, setpoints_csv, shaped_path

if TYPE_CHECKING:
    from ilctool.core.paths.nominal import NominalPath

__all__ = ["EXPORTS", "PATH_EXPORTS", "channel_coefficients", "export_path", "render_path_export",
           "ros2_params_yaml", "write_export", "write_path_export"]

_NODE_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_/]*$")


def channel_coefficients(corr: Corrections) -> dict[str, list[float]]:
    """Per input channel, ``[r0, r_1, s_1, ..., r_N, s_N]``."""
    out: dict[str, list[float]] = {}
    for i, name in enumerate(corr.inputs):
        coeffs = [float(corr.r0[i])]
        for k in range(corr.order):
            coeffs += [float(corr.r[k, i]), float(corr.s[k, i])]
        out[name] = coeffs
    return out


def ros2_params_yaml(corr: Corrections, node: str = "ilc_corrections") -> str:
    """The corrections as a ROS 2 parameters file for node ``node``."""
    if not _NODE_RE.match(node):
        raise CorrectionsError(f"invalid ROS 2 node name {node!r}")
    for name in corr.inputs:
        if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", name):
            raise CorrectionsError(f"input name {name!r} is not a valid ROS 2 parameter name")
    lines = [
        "# ilctool corrections as ROS 2 parameters.",
        "# Per input channel: [r0, r_1, s_1, ..., r_N, s_N];",
        "# v_hat(theta) = c[0] + sum_k c[2k-1] cos(k theta) + c[2k] sin(k theta), theta in rad.",
        f"{node}:",
        "  ros__parameters:",
        f"    iteration: {corr.iteration}",
        f"    order: {corr.order}",
        f"    omega: {corr.omega!r}",
        f"    gamma: {corr.gamma!r}",
        f"    method: \"{corr.method}\"",
        "    inputs: [" + ", ".join(f'"{n}"' for n in corr.inputs) + "]",
    ]
    for name, coeffs in channel_coefficients(corr).items():
        lines.append(f"    {name}: [" + ", ".join(repr(c) for c in coeffs) + "]")
    return "\n".join(lines) + "\n"


#: Export formats by name: (function producing text, file suffix).
EXPORTS = {"ros2-params": (ros2_params_yaml, ".yaml")}


def export_path(kind: str, corrections_path: str | os.PathLike[str]) -> Path:
    """Where :func:`write_export` puts ``kind``: beside the corrections file, the format's suffix.

    Raises
    ------
    CorrectionsError
        Unknown export, or a corrections file name that already has the export's suffix (the
        export would replace the corrections file itself).
    """
    try:
        _, suffix = EXPORTS[kind]
    except KeyError:
        raise CorrectionsError(f"unknown export {kind!r}; choose one of: "
                               f"{', '.join(EXPORTS)}") from None
    source = Path(corrections_path)
    target = source.with_suffix(suffix)
    if target == source:
        raise CorrectionsError(f"{source}: the {kind} export would overwrite the corrections "
                               f"file; give the corrections another suffix than {suffix}")
    return target


def write_export(corr: Corrections, kind: str, corrections_path: str | os.PathLike[str], *,
                 force: bool = False) -> Path:
    """Write an export next to the corrections file (see :func:`export_path`)."""
    target = export_path(kind, corrections_path)
    render, _ = EXPORTS[kind]
    return atomic_write_text(target, render(corr), force=force)


#: Path exports by name: file suffix. Rendered by :func:`render_path_export`.
PATH_EXPORTS: dict[str, str] = {"setpoints": ".csv", "crazyflie": ".csv"}


def render_path_export(kind: str, nominal: NominalPath, corrections: Corrections | None = None,
                       *, nominal_only: bool = False, rate_hz: float = 100.0,
                       tol_m: float = 1e-4, frame: str = "enu") -> str:
    """The text of a path export of the shaped path ``nominal + v_hat(corrections)``.

    Parameters
    ----------
    kind : {"setpoints", "crazyflie"}
    nominal : NominalPath
        The path the user wants (what the corrections file stores).
    corrections : Corrections, optional
        Setpoint offsets, inputs ``x, y, z`` in metres, ``omega = 2 pi / T``.
    nominal_only : bool
        Render the nominal path alone (``--nominal``), ignoring ``corrections``.
    rate_hz : float
        Table rate of ``setpoints``, Hz.
    tol_m : float
        Largest position error of the ``crazyflie`` pieces against the path, m.
    frame : {"enu", "ned"}
        Frame of the ``setpoints`` table (:func:`~ilctool.io.setpoints.setpoints_csv`).

    Raises
    ------
    CorrectionsError
        Unknown kind, bad rate, a path the Crazyflie cannot hold, ``frame="ned"`` for
        ``crazyflie``.
    MismatchError
        Corrections that are not setpoint offsets of this path.
    """
    if kind not in PATH_EXPORTS:
        raise CorrectionsError(f"unknown path export {kind!r}; choose one of: "
                               f"{', '.join(PATH_EXPORTS)}")
    if kind != "setpoints" and frame != "enu":
        raise CorrectionsError(f"--frame {frame} applies to --format setpoints, not {kind} "
                               "(the Crazyflie commander takes its own z-up frame)")
    path = nominal if nominal_only else shaped_path(nominal, corrections)
    if kind == "setpoints":
        return setpoints_csv(path, rate_hz, frame)
    return crazyflie_csv(path, tol_m=tol_m)


def write_path_export(target: str | os.PathLike[str], kind: str, nominal: NominalPath,
                      corrections: Corrections | None = None, *, nominal_only: bool = False,
                      rate_hz: float = 100.0, tol_m: float = 1e-4, force: bool = False,
                      frame: str = "enu") -> Path:
    """Render (:func:`render_path_export`) and write atomically; nothing is written on error."""
    text = render_path_export(kind, nominal, corrections, nominal_only=nominal_only,
                              rate_hz=rate_hz, tol_m=tol_m, frame=frame)
    return atomic_write_text(target, text, force=force)
