"""The NED <-> z-up frame conversions, the one home of them (PX4 and ArduPilot readers, NED
setpoint exports).

Values in ilctool are SI in the z-up inertial frame of SPEC 2. PX4 logs positions, velocities
and headings in NED (north, east, down; heading from north towards east). The map used is
NED -> ENU, ``(x, y, z) = (y_ned, x_ned, -z_ned)`` (east, north, up: the frame ROS / mavros
use for the same vehicle), and ``yaw = pi/2 - yaw_ned`` wrapped to ``(-pi, pi]``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["NED_TO_ZUP", "ned_to_zup", "ned_yaw_to_zup", "zup_to_ned"]

#: Rotation taking NED coordinates to the z-up frame: ``p_zup = NED_TO_ZUP @ p_ned``, i.e.
#: ``(x, y, z) = (y_ned, x_ned, -z_ned)`` (ENU). A proper rotation (determinant +1), so it also
#: maps velocities, and a counter-clockwise circle seen from above stays counter-clockwise.
NED_TO_ZUP: np.ndarray = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
NED_TO_ZUP.setflags(write=False)


def ned_to_zup(xyz_ned: ArrayLike) -> np.ndarray:
    """Convert ``(n, 3)`` NED vectors (positions in m or velocities in m/s) to z-up (ENU).

    Parameters
    ----------
    xyz_ned : (n, 3) array_like
        North, east, down components.

    Returns
    -------
    (n, 3) float64 array
        ``(east, north, up) = (y_ned, x_ned, -z_ned)``, i.e. ``xyz_ned @ NED_TO_ZUP.T``.
    """
    v = np.asarray(xyz_ned, dtype=np.float64)
    return v @ NED_TO_ZUP.T


def zup_to_ned(xyz_zup: ArrayLike) -> np.ndarray:
    """Convert ``(n, 3)`` z-up (ENU) vectors to NED, the inverse of :func:`ned_to_zup`.

    ``(north, east, down) = (y, x, -z)``, i.e. ``xyz_zup @ NED_TO_ZUP`` (the rotation's inverse
    is its transpose; this one is also its own inverse). For setpoints sent to a NED autopilot
    (PX4 ``TrajectorySetpoint``, MAVLink ``SET_POSITION_TARGET_LOCAL_NED``).
    """
    v = np.asarray(xyz_zup, dtype=np.float64)
    return v @ NED_TO_ZUP


def ned_yaw_to_zup(yaw_ned_rad: ArrayLike) -> np.ndarray:
    """Convert a NED heading (rad, from north, positive towards east) to a z-up yaw (from x, CCW).

    ``yaw = pi/2 - yaw_ned``, wrapped to ``(-pi, pi]``. NaN stays NaN.
    """
    yaw = np.pi / 2 - np.asarray(yaw_ned_rad, dtype=np.float64)
    return np.pi - np.mod(np.pi - yaw, 2 * np.pi)
