r"""The setpoint a flight of the quad follows: an approach, then one period looped.

A periodic source (a :class:`~ilctool.io.setpoints.SetpointTable`, a
:class:`~ilctool.core.paths.nominal.NominalPath`, or a :class:`PathSource`: a path of
:mod:`ilctool.sim.paths` flown with a period) gives position ``P(tau)``, velocity ``P'(tau)`` and
acceleration ``P''(tau)`` at table time ``tau`` (s from phase 0, periodic with ``T``). A table is
interpolated between its rows by the quintic Hermite polynomial of the rows' position, velocity
and acceleration (C2; exactly the row at a row's time); a path is evaluated exactly (a
:class:`~ilctool.sim.paths.TablePath` through its spline's derivatives).

The flight starts hovering at rest on the path and speeds up along it: over the approach
``0 <= t < T_a`` the table time runs at the rate ``sigma(u) = 10u^3 - 15u^4 + 6u^5``
(``u = t / T_a``, from 0 to 1, with zero slope at both ends), so it starts at
``tau = -T_a / 2`` (the take-off point ``P(-T_a / 2)``) and reaches phase 0 at full speed at
``t = T_a``; from then on ``tau = t - T_a`` and the source is looped from row 0. The setpoint sent
is ``r = P(tau)``, ``dot r = P'(tau) dtau/dt``,
``ddot r = P''(tau) (dtau/dt)^2 + P'(tau) d^2tau/dt^2``, continuous in all three.

A :class:`PassSource` is flown once instead (a Crazyflie high-level commander trajectory,
:class:`~ilctool.core.paths.trajectory.PolynomialTrajectory`, started with its timescale ``S`` and
offset): the vehicle hovers at the trajectory's start for ``hover_before_s``, flies one pass
(``S T`` seconds of wall time, ``T`` the trajectory's duration) and hovers at its end for
``hover_after_s``: ``r(t) = p(t - t_start)`` with ``t_start = hover_before_s``, the start and end
held outside the pass with zero derivatives, as the firmware's planner does. There
``tau = t - t_start`` (wall time since the pass began), the schedule's "period" is the pass
(``S T``) and its "approach" the hover before it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ilctool.core.paths.nominal import NominalPath
from ilctool.errors import SimulationError
from ilctool.io.setpoints import SetpointTable
from ilctool.sim.paths import Path

if TYPE_CHECKING:
    from ilctool.core.paths.trajectory import PolynomialTrajectory

__all__ = ["Schedule", "PathSource", "PassSource", "Source", "schedule", "periodic_state",
           "pass_schedule", "DEFAULT_HOVER_S"]

#: Hover before and after a pass of a trajectory unless told otherwise, s.
DEFAULT_HOVER_S = 2.0


@dataclass(frozen=True, eq=False)
class PathSource:
    """A path of :mod:`ilctool.sim.paths` flown with period ``period_s`` (s), phase 0 at
    ``t = 0`` of the table time: ``theta = 2 pi tau / T``."""

    path: Path
    period_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period_s) and self.period_s > 0):
            raise SimulationError(f"quad: path period must be positive, got {self.period_s!r}")


@dataclass(frozen=True, eq=False)
class PassSource:
    """One pass of a piecewise-polynomial trajectory, hovering before and after (module
    docstring).

    Attributes
    ----------
    trajectory : PolynomialTrajectory
        What is flown, with its timescale and offset (a relative start's shift).
    hover_before_s, hover_after_s : float
        Hover at the start before the pass and at the end after it, s (>= 0).
    name, sha256 : str
        The trajectory file flown and its hash (recorded in the log's metadata).
    relative : bool
        Whether the trajectory was started relative to the vehicle's position (its offset is
        that shift); recorded in the metadata.
    """

    trajectory: PolynomialTrajectory
    hover_before_s: float = DEFAULT_HOVER_S
    hover_after_s: float = DEFAULT_HOVER_S
    name: str = ""
    sha256: str = ""
    relative: bool = False

    def __post_init__(self) -> None:
        for what in ("hover_before_s", "hover_after_s"):
            value = getattr(self, what)
            if not (math.isfinite(value) and 0.0 <= value <= 3600.0):
                raise SimulationError(f"quad: {what} must lie in [0, 3600] s, got {value!r}")

    @property
    def period_s(self) -> float:
        """The pass: ``S T``, s."""
        return float(self.trajectory.wall_duration)


#: What a flight of the quad can fly: a periodic source looped, or a pass.
Source = SetpointTable | NominalPath | PathSource | PassSource

# Quintic Hermite on s in [0, 1]: P(s) = sum_j s^j (M @ [p0, h v0, h^2 a0, p1, h v1, h^2 a1])_j
_HERMITE5 = np.array([
    [1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
    [-10.0, -6.0, -1.5, 10.0, -4.0, 0.5],
    [15.0, 8.0, 1.5, -15.0, 7.0, -1.0],
    [-6.0, -3.0, -0.5, 6.0, -3.0, 0.5],
])


@dataclass(frozen=True, eq=False)
class Schedule:
    """Setpoints at the control ticks of a flight.

    Attributes
    ----------
    t_s : (n,) array
        Tick times from the start of the flight, s.
    position, velocity, acceleration : (n, 3) arrays
        The setpoint sent (m, m/s, m/s^2).
    tau_s : (n,) array
        Table time, s (negative during the approach; phase ``2 pi tau / T``).
    approach_s : float
        ``T_a``: the time of phase 0 of the first lap, s from the start.
    period_s : float
        ``T``.
    """

    t_s: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    tau_s: np.ndarray
    approach_s: float
    period_s: float


def _table_state(table: SetpointTable,
                 tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = len(table)
    h = table.dt
    x = np.mod(tau, table.period_s) / h
    i = np.floor(x).astype(np.int64)
    s = x - i
    # ticks that land on a row (up to rounding) give that row exactly
    on_row = np.abs(s - np.rint(s)) < 1e-9
    i = np.where(on_row, i + np.rint(s).astype(np.int64), i) % n
    s = np.where(on_row, 0.0, s)
    j = (i + 1) % n
    p, v, a = table.position, table.velocity, table.acceleration
    basis = np.stack((p[i], h * v[i], h * h * a[i], p[j], h * v[j], h * h * a[j]))  # (6, m, 3)
    c = np.einsum("kj,jmx->kmx", _HERMITE5, basis)  # (6 powers, m, 3)
    pos = np.zeros_like(p[i])
    vel = np.zeros_like(pos)
    acc = np.zeros_like(pos)
    for k in range(5, -1, -1):
        pos = pos * s[:, None] + c[k]
        if k >= 1:
            vel = vel * s[:, None] + k * c[k]
        if k >= 2:
            acc = acc * s[:, None] + k * (k - 1) * c[k]
    pos = np.where(on_row[:, None], p[i], pos)
    vel = np.where(on_row[:, None], v[i], vel / h)
    acc = np.where(on_row[:, None], a[i], acc / (h * h))
    return pos, vel, acc


def periodic_state(source: Source,
                   tau_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P, P', P''`` of a periodic source at table times ``tau_s`` (each (n, 3))."""
    tau = np.asarray(tau_s, dtype=np.float64)
    if isinstance(source, PassSource):
        raise SimulationError("quad: a pass of a trajectory is not periodic")
    if isinstance(source, NominalPath):
        return source.state(tau)
    if isinstance(source, PathSource):
        theta = 2.0 * math.pi * tau / source.period_s
        return source.path.state(theta, source.period_s)
    return _table_state(source, tau)


def schedule(source: Source, laps: float, *, dt_s: float,
             approach_s: float | None = None) -> Schedule:
    """The setpoints of a flight: the approach, then ``laps`` periods (module docstring).

    Parameters
    ----------
    source : SetpointTable, NominalPath or PathSource
    laps : float
        Periods flown after the approach (> 0).
    dt_s : float
        Control period, s.
    approach_s : float, optional
        ``T_a``, rounded to a whole number of control periods; default ``max(2 s, T / 2)``.
    """
    if isinstance(source, PassSource):
        return pass_schedule(source, dt_s=dt_s)
    period = source.period_s
    if not (math.isfinite(laps) and laps > 0):
        raise SimulationError(f"quad: laps must be positive, got {laps!r}")
    if approach_s is None:
        approach_s = max(2.0, 0.5 * period)
    if not (math.isfinite(approach_s) and approach_s > 0):
        raise SimulationError(f"quad: approach must be positive, got {approach_s!r}")
    k_a = max(1, int(round(approach_s / dt_s)))
    t_a = k_a * dt_s
    n = k_a + int(math.ceil(laps * period / dt_s - 1e-9)) + 1
    if n > 50_000_000:
        raise SimulationError(f"quad: {n} control periods is too long a flight")
    k = np.arange(n)
    t = k * dt_s
    tau = (k - k_a) * dt_s
    rate = np.ones(n)
    drate = np.zeros(n)
    u = t[:k_a] / t_a
    rate[:k_a] = u**3 * (10.0 + u * (-15.0 + 6.0 * u))
    drate[:k_a] = u**2 * (30.0 + u * (-60.0 + 30.0 * u)) / t_a
    tau[:k_a] = -t_a * (0.5 - u**4 * (2.5 + u * (-3.0 + u)))
    p, v, a = periodic_state(source, tau)
    vel = v * rate[:, None]
    acc = a * (rate**2)[:, None] + v * drate[:, None]
    return Schedule(t, p, vel, acc, tau, t_a, period)


def pass_schedule(source: PassSource, *, dt_s: float) -> Schedule:
    """The setpoints of one pass of a trajectory: hover, the pass, hover (module docstring).

    The pass starts at the tick nearest ``hover_before_s``; the flight ends at the first tick
    at or after ``hover_before_s + S T + hover_after_s``.
    """
    k_a = int(round(source.hover_before_s / dt_s))
    t_a = k_a * dt_s
    total = t_a + source.period_s + source.hover_after_s
    n = int(math.ceil(total / dt_s - 1e-9)) + 1
    if n > 50_000_000:
        raise SimulationError(f"quad: {n} control periods is too long a flight")
    t = np.arange(n) * dt_s
    tau = t - t_a
    traj = source.trajectory
    p, v, a = traj.position(tau), traj.velocity(tau), traj.acceleration(tau)
    return Schedule(t, p, v, a, tau, t_a, source.period_s)
