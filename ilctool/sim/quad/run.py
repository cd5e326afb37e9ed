r"""Fly the bundled quad: the closed loop of :mod:`~ilctool.sim.quad.params` on a schedule.

Plant (inertial frame, z up, mass-normalised), between two control ticks:

.. math::

    \ddot p = g_T T_c \, n(\phi, \vartheta) - g e_z + D (w - \dot p) + d_k, \qquad
    n = (\cos\phi \sin\vartheta, -\sin\phi, \cos\phi \cos\vartheta)

with the commanded thrust ``T_c`` (delayed), the thrust gain ``g_T`` (``[thrust]``), roll and pitch
following their delayed commands through the first-order tilt lag (solved exactly over the step),
the wind ``w`` and drag ``D`` (``[wind]``) and the turbulence ``d_k`` held over the step
(``[turbulence]``). Position and velocity are integrated by one RK4 step per control period
(scalar Python floats, about 15 us a step: several hundred times real time). Motion capture
samples the position at every tick with noise (``[noise]``); the controller flies on it.

The flight starts in equilibrium hover at the schedule's first point (integrators holding the
thrust mismatch and the wind), so all that follows is the response to the setpoint.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ilctool.core.paths.nominal import NominalPath
from ilctool.errors import CrashError, SimulationError
from ilctool.io.setpoints import SetpointTable
from ilctool.sim.disturbances import draw_noise
from ilctool.sim.quad.params import QuadParameters
from ilctool.sim.quad.scenarios import QuadScenario, load_quad_scenario
from ilctool.sim.quad.schedule import PassSource, PathSource, Schedule, Source, schedule

__all__ = ["QuadConfig", "QuadResult", "simulate_quad", "effective_lags", "CRASH_DISTANCE_M"]

#: A flight whose position leaves its setpoint by more than this has crashed, m.
CRASH_DISTANCE_M = 5.0


@dataclass(frozen=True)
class QuadConfig:
    """What the quad flies.

    Attributes
    ----------
    source : SetpointTable, NominalPath, PathSource or PassSource
        One period of the path, row 0 = phase 0, looped after the approach; or one pass of a
        trajectory between two hovers (``laps`` then does not apply).
    laps : float
        Periods flown after the approach.
    scenario : QuadScenario or str
        A bundled name (``none``, ``noise-only``, ``default``) or a TOML file.
    params : QuadParameters
    seed : int
        Seed of the noise and turbulence.
    approach_s : float or None
        Duration of the approach (default ``max(2 s, T / 2)``).
    iteration : int
        Learning iteration recorded in the log.
    setpoints_sha256 : str
        Recorded in the log metadata (the CLI passes the hash of the table file).
    start_time_ns : int
        Stamp of ``t = 0`` in the log, ns since the epoch.
    """

    source: Source
    laps: float = 5.0
    scenario: QuadScenario | str = "default"
    params: QuadParameters = field(default_factory=QuadParameters)
    seed: int = 0
    approach_s: float | None = None
    iteration: int = 0
    setpoints_sha256: str = ""
    start_time_ns: int = 1_700_000_000_000_000_000


@dataclass(frozen=True, eq=False)
class QuadResult:
    """A finished flight (arrays at the control ticks, ``t_s`` from the start).

    Attributes
    ----------
    config : QuadConfig
    scenario : QuadScenario
    schedule : Schedule
        The setpoints sent (the reference role of the log).
    position : (n, 3) array
        True position, m.
    position_measured : (n, 3) array
        Motion capture, m.
    attitude : (n, 2) array
        True roll and pitch, rad (yaw 0).
    attitude_measured : (n, 2) array
    command : (n, 3) array
        Commanded acceleration ``a_cmd``, m/s^2.
    """

    config: QuadConfig
    scenario: QuadScenario
    schedule: Schedule
    position: np.ndarray
    position_measured: np.ndarray
    attitude: np.ndarray
    attitude_measured: np.ndarray
    command: np.ndarray

    @property
    def t_s(self) -> np.ndarray:
        return self.schedule.t_s

    @property
    def duration_s(self) -> float:
        return float(self.schedule.t_s[-1])

    def lap_mask(self, skip_laps: float = 1.0) -> np.ndarray:
        """Ticks from ``skip_laps`` periods after phase 0 of the first lap on."""
        s = self.schedule
        return s.t_s >= s.approach_s + skip_laps * s.period_s - 1e-9

    def error(self) -> np.ndarray:
        """Measured minus setpoint position, (n, 3), m."""
        return self.position_measured - self.schedule.position

    def rms_error_m(self, skip_laps: float = 1.0) -> float:
        """RMS over the laps after ``skip_laps`` of the 3-D position error, m."""
        e = self.error()[self.lap_mask(skip_laps)]
        return float(np.sqrt(np.mean(np.sum(e * e, axis=1)))) if e.shape[0] else float("nan")

    def peak_error_m(self, skip_laps: float = 1.0) -> float:
        """Largest 3-D position error after ``skip_laps`` laps, m."""
        e = self.error()[self.lap_mask(skip_laps)]
        return float(np.max(np.linalg.norm(e, axis=1))) if e.shape[0] else float("nan")


def effective_lags(params: QuadParameters, scenario: QuadScenario) -> tuple[float, int]:
    """The plant's tilt time constant (s) and command delay (control periods)."""
    tau = scenario.tilt_lag.time_constant_s
    delay = scenario.delay.command_s
    tau = params.tilt_time_constant_s if tau is None else tau
    delay = params.command_delay_s if delay is None else delay
    return float(tau), params.delay_steps(float(delay))


def _command(f: list[float], p: QuadParameters, tan_max: float) -> tuple[float, float, float]:
    """Thrust vector -> (roll, pitch, collective thrust), tilt and thrust bounded."""
    fx, fy, fz = f
    fz = max(fz, p.thrust_min_m_s2 * 0.5)
    h = math.hypot(fx, fy)
    h_max = fz * tan_max
    if h > h_max:
        fx, fy = fx * h_max / h, fy * h_max / h
    thrust = min(max(math.sqrt(fx * fx + fy * fy + fz * fz), p.thrust_min_m_s2),
                 p.thrust_max_m_s2)
    return math.atan2(-fy, math.hypot(fx, fz)), math.atan2(fx, fz), thrust


def simulate_quad(config: QuadConfig,
                  progress: Callable[[int], None] | None = None) -> QuadResult:
    """Fly ``config`` and return the arrays of the flight.

    Raises
    ------
    SimulationError
        Bad configuration (delay not a multiple of the control period, ...).
    CrashError
        The vehicle left its setpoint by more than :data:`CRASH_DISTANCE_M` or diverged.
    """
    p = config.params
    scen = load_quad_scenario(config.scenario)
    if not isinstance(config.source, SetpointTable | NominalPath | PathSource | PassSource):
        raise SimulationError("quad: source must be a SetpointTable, a NominalPath, a "
                              "PathSource or a PassSource")
    dt = p.dt_s
    sched = schedule(config.source, config.laps, dt_s=dt, approach_s=config.approach_s)
    n = sched.t_s.shape[0]
    tau, delay = effective_lags(p, scen)
    draws = draw_noise(config.seed, n, n, dt, scen.noise, scen.turbulence)
    g = p.g_m_s2
    g_t = scen.thrust.gain
    kh, kv_drag = scen.wind.drag_horizontal_1_s, scen.wind.drag_vertical_1_s
    drag = (kh, kh, kv_drag)
    wind = scen.wind.velocity_m_s
    push = [drag[i] * wind[i] for i in range(3)]  # D w
    tan_max = math.tan(math.radians(p.max_tilt_deg))
    decay = math.exp(-dt / tau) if tau > 0 else 0.0
    decay_half = math.exp(-0.5 * dt / tau) if tau > 0 else 0.0
    gains = p.gains()
    lim = p.integrator_limit_m_s2
    fv, fa = p.ff_velocity, p.ff_acceleration

    # equilibrium hover: g_T T n = g e_z - D w
    f_eq = [-push[0] / g_t, -push[1] / g_t, (g - push[2]) / g_t]
    integ = [f_eq[0], f_eq[1], f_eq[2] - g]
    if any(abs(v) > lim for v in integ):
        raise SimulationError("quad: the wind and thrust mismatch need more than the integrator "
                              f"limit of {lim:g} m/s^2 to hover")
    cmd_eq = _command(f_eq, p, tan_max)
    roll, pitch = cmd_eq[0], cmd_eq[1]
    buffer = [cmd_eq] * (delay + 1)
    pos = [float(v) for v in sched.position[0]]
    vel = [0.0, 0.0, 0.0]

    r_all = sched.position.tolist()
    rd_all = sched.velocity.tolist()
    rdd_all = sched.acceleration.tolist()
    noise = draws.position.tolist()
    gust = draws.gust.tolist()
    out_pos = np.empty((n, 3))
    out_meas = np.empty((n, 3))
    out_att = np.empty((n, 2))
    out_cmd = np.empty((n, 3))
    head = 0
    every = max(1, n // 100)
    for k in range(n):
        pm = [pos[i] + noise[k][i] for i in range(3)]
        out_pos[k] = pos
        out_meas[k] = pm
        out_att[k] = (roll, pitch)
        r, rd, rdd = r_all[k], rd_all[k], rdd_all[k]
        f = [0.0, 0.0, 0.0]
        for i in range(3):
            kp, kvel, ki = gains[i]
            ev = fv * rd[i] + kp * (r[i] - pm[i]) - vel[i]
            ii = integ[i] + ki * ev * dt
            integ[i] = ii = min(max(ii, -lim), lim)
            a_cmd = fa * rdd[i] + kvel * ev + ii
            out_cmd[k, i] = a_cmd
            f[i] = a_cmd
        f[2] += g
        buffer[head] = _command(f, p, tan_max)
        head = (head + 1) % (delay + 1)
        roll_c, pitch_c, thrust = buffer[head]  # the command of `delay` ticks ago
        a_t = g_t * thrust
        gk = gust[k]
        # roll/pitch at s = 0, dt/2, dt (exact first-order lag), thrust direction there
        r0_, p0_ = roll, pitch
        r1_ = roll_c + (r0_ - roll_c) * decay_half
        p1_ = pitch_c + (p0_ - pitch_c) * decay_half
        r2_ = roll_c + (r0_ - roll_c) * decay
        p2_ = pitch_c + (p0_ - pitch_c) * decay
        forces = []
        for ra, pa in ((r0_, p0_), (r1_, p1_), (r2_, p2_)):
            cr = math.cos(ra)
            nvec = (cr * math.sin(pa), -math.sin(ra), cr * math.cos(pa))
            forces.append([a_t * nvec[0] + push[0] + gk[0],
                           a_t * nvec[1] + push[1] + gk[1],
                           a_t * nvec[2] - g + push[2] + gk[2]])
        h = dt
        for i in range(3):
            d = drag[i]
            v0 = vel[i]
            k1v = forces[0][i] - d * v0
            k2v = forces[1][i] - d * (v0 + 0.5 * h * k1v)
            k3v = forces[1][i] - d * (v0 + 0.5 * h * k2v)
            k4v = forces[2][i] - d * (v0 + h * k3v)
            # dp/dt = v: the velocity stages give the position increment
            pos[i] += h / 6.0 * (v0 + 2.0 * (v0 + 0.5 * h * k1v) + 2.0 * (v0 + 0.5 * h * k2v)
                                 + (v0 + h * k3v))
            vel[i] = v0 + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        roll, pitch = r2_, p2_
        err = math.dist(pos, r)
        if not err < CRASH_DISTANCE_M:
            raise CrashError(f"quad: the vehicle left its setpoint by {err:.3g} m at t = "
                             f"{sched.t_s[k]:.2f} s (scenario {scen.name})")
        if progress is not None and (k + 1) % every == 0:
            progress(every)
    att_meas = out_att + draws.attitude[:, :2]
    for arr in (out_pos, out_meas, out_att, out_cmd, att_meas):
        arr.setflags(write=False)
    return QuadResult(config, scen, sched, out_pos, out_meas, out_att, att_meas, out_cmd)
