r"""Fly an exported setpoint table on rotorpy, a multirotor simulator no one here wrote.

rotorpy (PyPI ``rotorpy``, MIT; optional extra ``ilctool[rotorpy]``) simulates a multirotor with
rotor dynamics and aerodynamic drag under its own geometric (SE(3)) controller, which already
uses the trajectory's velocity and acceleration as feed-forward. :class:`TableTrajectory` is
its trajectory interface (``update(t)`` -> flat outputs ``x, x_dot, x_ddot, x_dddot, x_ddddot,
yaw, yaw_dot, yaw_ddot``) over one period of a ``setpoints`` table, looped from row 0 (phase 0):
the table's positions as their trigonometric interpolant
(:meth:`~ilctool.core.paths.nominal.NominalPath.from_samples`), so every derivative is exact.
:func:`fly_rotorpy` flies it (the vehicle starts on row 0 with its velocity, so the laps after
the first are settled) and writes a CSV log ``t,px,py,pz,rx,ry,rz`` (measured position and
the setpoint flown) with :data:`TOPIC_MAP_TOML`, the ``[table]`` topic map that reads it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.paths.nominal import NominalPath

__all__ = ["TableTrajectory", "fly_rotorpy", "TOPIC_MAP_TOML", "write_topic_map"]

#: Topic map of the CSV logs :func:`fly_rotorpy` writes.
TOPIC_MAP_TOML = """[table]
time = "t"
time_unit = "s"

[measured]
fields = ["px", "py", "pz"]

[reference]
fields = ["rx", "ry", "rz"]
"""


class TableTrajectory:
    """rotorpy's trajectory interface over one period of a setpoint table, looped.

    Parameters
    ----------
    positions : (n, 3) array
        Table rows ``x, y, z`` at ``t_i = i T / n``, m.
    period_s : float
        ``T``, s.
    """

    def __init__(self, positions: np.ndarray, period_s: float) -> None:
        self.path = NominalPath.from_samples(np.asarray(positions, dtype=np.float64), period_s)

    def update(self, t: float) -> dict[str, Any]:
        """Flat outputs at time ``t`` (s from phase 0)."""
        th = self.path.phase_at(t)
        d = [self.path.evaluate(th, m)[0] for m in range(5)]
        return {"x": d[0], "x_dot": d[1], "x_ddot": d[2], "x_dddot": d[3], "x_ddddot": d[4],
                "yaw": 0.0, "yaw_dot": 0.0, "yaw_ddot": 0.0}


def write_topic_map(target: str | os.PathLike[str]) -> Path:
    """Write :data:`TOPIC_MAP_TOML` (for ``--topics``)."""
    p = Path(target)
    p.write_text(TOPIC_MAP_TOML)
    return p


def fly_rotorpy(positions: np.ndarray, period_s: float, output: str | os.PathLike[str], *,
                laps: float = 5.0, wind_m_s: tuple[float, float, float] = (1.0, 0.6, 0.0),
                rate_hz: float = 100.0) -> Path:
    """Fly the table on rotorpy's Crazyflie with constant wind; write the CSV log.

    Raises
    ------
    ImportError
        rotorpy is not installed (``pip install 'ilctool[rotorpy]'``).
    """
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor
    from rotorpy.wind.default_winds import ConstantWind

    traj = TableTrajectory(positions, period_s)
    start = traj.update(0.0)
    hover = float(np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"])))
    x0 = {"x": np.array(start["x"]), "v": np.array(start["x_dot"]),
          "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
          "rotor_speeds": np.full(4, hover)}
    sim = Environment(vehicle=Multirotor(quad_params, initial_state=x0),
                      controller=SE3Control(quad_params), trajectory=traj,
                      wind_profile=ConstantWind(*wind_m_s), sim_rate=rate_hz)
    res = sim.run(t_final=laps * period_s, use_mocap=False, terminate=False, plot=False,
                  animate_bool=False, verbose=False)
    t = np.asarray(res["time"])
    data = np.column_stack([t, res["state"]["x"], res["flat"]["x"]])
    out = Path(output)
    np.savetxt(out, data, delimiter=",", header="t,px,py,pz,rx,ry,rz", comments="",
               fmt="%.9f")
    return out
