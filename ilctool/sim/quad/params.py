r"""The bundled quad and its cascaded position controller, as Crazyflie and PX4 fly them.

Per inertial axis (gains ``kp, kv, ki`` horizontal for x and y, vertical for z), at the control
rate (100 Hz, also the motion-capture rate):

.. math::

    v_{sp} = f_v \dot r + k_p (r - p_m), \qquad
    I \mathrel{+}= k_i (v_{sp} - \hat v) \Delta t, \qquad
    a_{cmd} = f_a \ddot r + k_v (v_{sp} - \hat v) + I

(``r`` the position setpoint, ``dot r`` and ``ddot r`` its velocity and acceleration
feed-forward with weights ``f_v, f_a``; ``p_m`` the motion-capture position; ``hat v`` the
on-board estimate of the velocity, IMU-aided, taken as exact). The thrust vector
``f = a_cmd + g e_z`` gives the collective thrust ``|f|`` (bounded) and the roll and pitch
commands that point the body z axis along ``f`` (tilt bounded, keeping the vertical part, as PX4
does); the integrator is bounded (anti-windup). Commands take effect ``command_delay_s`` later;
roll and pitch follow them through the attitude loop's first-order lag ``tilt_time_constant_s``;
yaw stays 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from ilctool.errors import SimulationError

__all__ = ["QuadParameters"]


@dataclass(frozen=True)
class QuadParameters:
    """Vehicle and controller of the bundled quad (SI; mass-normalised thrust, m/s^2).

    Attributes
    ----------
    control_hz : int
        Position/velocity controller and motion-capture rate, Hz.
    kp_xy, kp_z : float
        Position gains, 1/s (m/s of velocity setpoint per m of error).
    kv_xy, kv_z : float
        Velocity gains, 1/s (m/s^2 per m/s).
    ki_xy, ki_z : float
        Velocity-integral gains, 1/s^2.
    ff_velocity, ff_acceleration : float
        Feed-forward weights of the setpoint's velocity and acceleration (1: full, as PX4 and
        the Crazyflie's full-state setpoints use them; 0: position only).
    tilt_time_constant_s : float
        Nominal attitude-loop lag, s (a scenario's ``[tilt_lag]`` replaces it).
    command_delay_s : float
        Nominal command delay, s, a multiple of the control period (``[delay]`` replaces it).
    max_tilt_deg : float
        Tilt limit of the thrust direction, deg.
    thrust_min_m_s2, thrust_max_m_s2 : float
        Bounds of the commanded collective thrust, m/s^2.
    integrator_limit_m_s2 : float
        Bound of each integrator state, m/s^2.
    g_m_s2 : float
        Gravity, m/s^2.
    """

    control_hz: int = 100
    kp_xy: float = 2.0
    kp_z: float = 2.0
    kv_xy: float = 4.0
    kv_z: float = 5.0
    ki_xy: float = 1.0
    ki_z: float = 2.0
    ff_velocity: float = 1.0
    ff_acceleration: float = 0.0
    tilt_time_constant_s: float = 0.05
    command_delay_s: float = 0.02
    max_tilt_deg: float = 35.0
    thrust_min_m_s2: float = 2.0
    thrust_max_m_s2: float = 20.0
    integrator_limit_m_s2: float = 4.0
    g_m_s2: float = 9.81

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(
                    value):
                raise SimulationError(f"quad: {f.name} must be a finite number, got {value!r}")
            if value < 0.0:
                raise SimulationError(f"quad: {f.name} must be >= 0, got {value!r}")
        if int(self.control_hz) != self.control_hz or not 10 <= self.control_hz <= 2000:
            raise SimulationError(f"quad: control_hz must be an integer in [10, 2000], got "
                                  f"{self.control_hz!r}")
        if not 0.0 < self.max_tilt_deg < 80.0:
            raise SimulationError(f"quad: max_tilt_deg must lie in (0, 80), got "
                                  f"{self.max_tilt_deg}")
        if not self.thrust_min_m_s2 < self.g_m_s2 < self.thrust_max_m_s2:
            raise SimulationError("quad: thrust bounds must bracket gravity")

    @classmethod
    def crazyflie(cls) -> QuadParameters:
        """The defaults: gains of the Crazyflie's PID position controller (position P 2 1/s,
        velocity PI 25 deg / (m/s) ~ 4 m/s^2 per m/s), velocity feed-forward only."""
        return cls()

    @classmethod
    def px4(cls) -> QuadParameters:
        """PX4 multicopter position control defaults (``MPC_XY_P`` 0.95, ``MPC_XY_VEL_P_ACC``
        1.8, ``MPC_XY_VEL_I_ACC`` 0.4, ``MPC_Z_P`` 1, ``MPC_Z_VEL_P_ACC`` 4,
        ``MPC_Z_VEL_I_ACC`` 2; velocity and acceleration feed-forward of
        ``trajectory_setpoint``)."""
        return cls(kp_xy=0.95, kv_xy=1.8, ki_xy=0.4, kp_z=1.0, kv_z=4.0, ki_z=2.0,
                   ff_velocity=1.0, ff_acceleration=1.0)

    @property
    def dt_s(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_hz

    def delay_steps(self, delay_s: float) -> int:
        """``delay_s`` in control periods (it must be a multiple of the period)."""
        steps = delay_s * self.control_hz
        n = int(round(steps))
        if abs(steps - n) > 1e-6:
            raise SimulationError(f"quad: command delay {delay_s:g} s is not a multiple of the "
                                  f"control period {self.dt_s:g} s")
        return n

    def gains(self) -> tuple[tuple[float, float, float], ...]:
        """``(kp, kv, ki)`` per axis x, y, z."""
        h = (self.kp_xy, self.kv_xy, self.ki_xy)
        return (h, h, (self.kp_z, self.kv_z, self.ki_z))
