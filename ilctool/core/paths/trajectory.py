r"""Piecewise polynomial trajectories: the paths Crazyflie and Crazyswarm users upload and fly.

A :class:`PolynomialTrajectory` is a sequence of pieces; piece ``i`` lasts ``d_i`` seconds of
*trajectory time* and holds, per axis (x, y, z in m; yaw in rad), a polynomial in the time since
the piece began:

.. math::

    p_i(\tau) = \sum_{k=0}^{n} c_{i,k} \, (\tau - \tau_i)^k,
    \qquad \tau_i = \sum_{j<i} d_j \le \tau < \tau_{i+1}

(the layout of Crazyswarm's ``figure8.csv`` and of the Crazyflie firmware's ``poly4d`` pieces,
order ``n = 7``). A flight starts the trajectory with a *timescale* ``S > 0``: trajectory time
``tau`` is flown at wall time ``t = S tau`` since the start (Crazyswarm's
``startTrajectory(timescale=S)``), so at wall time ``t``

.. math::

    r(t) = p(t / S) + o, \qquad \dot r(t) = p'(t / S) / S, \qquad \ddot r(t) = p''(t / S) / S^2

with ``o`` the *offset* (m, x, y, z) of a trajectory started relative to the vehicle's position
(``relative=True`` in Crazyswarm: the vehicle's start position minus the trajectory's start).
Before ``t = 0`` the trajectory holds its start, after ``t = S T`` its end (``T = sum d_i``),
derivatives zero: what the firmware's planner sends once a trajectory has finished.

:func:`fit_trajectory` is the inverse: piecewise polynomials at given durations fitted to a
sampled path by least squares, with position, velocity and acceleration continuous at the knots
(the continuity constraints are eliminated exactly; a piece with too few samples gets the
minimum-norm coefficients that keep them). A path that is itself piecewise polynomial at those
durations, of at most the fitted order and of that continuity, is recovered exactly (to rounding).

Pure numerics, no I/O: :mod:`ilctool.io.trajectory_csv` reads and writes the CSV form.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilctool.errors import TrajectoryError

__all__ = [
    "AXES",
    "ORDER",
    "MAX_ORDER",
    "MAX_PIECES",
    "MAX_FIT_PIECES",
    "PolynomialTrajectory",
    "fit_trajectory",
]

#: Axes of a trajectory, in the order of the CSV columns: x, y, z (m, inertial, z up), yaw (rad).
AXES: tuple[str, str, str, str] = ("x", "y", "z", "yaw")
#: The order of a Crazyflie ``poly4d`` piece (8 coefficients per axis).
ORDER = 7
#: Largest polynomial order a trajectory may have.
MAX_ORDER = 15
#: Largest number of pieces a trajectory may have (bounds what a file can make us allocate).
MAX_PIECES = 100_000
#: Largest number of pieces :func:`fit_trajectory` fits (the Crazyflie's trajectory memory holds
#: about 31 pieces of order 7).
MAX_FIT_PIECES = 1_000
#: Largest design matrix :func:`fit_trajectory` builds (samples x free coefficients).
MAX_FIT_ELEMENTS = 40_000_000


def _positive(value: Any, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if isinstance(value, bool) or not (math.isfinite(number) and number > 0.0):
        raise TrajectoryError(f"trajectory: {what} must be a positive number, got {value!r}")
    return number


def _derivative_coefficients(coefficients: np.ndarray, m: int) -> np.ndarray:
    """Coefficients (ascending powers) of the ``m``-th derivative along the last axis."""
    K = coefficients.shape[-1]
    if m >= K:
        return np.zeros(coefficients.shape[:-1] + (1,))
    k = np.arange(m, K)
    factor = np.ones(K - m)
    for j in range(m):  # k (k-1) ... (k-m+1)
        factor *= k - j
    return np.asarray(coefficients[..., m:] * factor)


@dataclass(frozen=True, eq=False)
class PolynomialTrajectory:
    """A piecewise polynomial trajectory in x, y, z, yaw (see the module docstring).

    Attributes
    ----------
    durations : (P,) array
        Duration of each piece in trajectory time, s; each positive and finite.
    coefficients : (P, 4, n + 1) array
        ``coefficients[i, a, k]``: coefficient of ``(tau - tau_i)^k`` of axis ``a`` (x, y, z in m,
        yaw in rad; per ``s^k`` of trajectory time) in piece ``i``.
    timescale : float
        ``S > 0``: trajectory time ``tau`` is flown at wall time ``S tau``. 1.0 flies it as
        written; 2.0 twice as slowly.
    offset : (3,) array
        Added to x, y, z (m): the shift of a trajectory flown relative to the start position.

    Raises
    ------
    TrajectoryError
        No pieces or more than :data:`MAX_PIECES`, a non-positive or non-finite duration,
        coefficients of the wrong shape or not finite, an order above :data:`MAX_ORDER`, a
        non-positive timescale, a malformed offset.
    """

    durations: np.ndarray
    coefficients: np.ndarray
    timescale: float = 1.0
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        try:
            durations = np.array(self.durations, dtype=np.float64)
            coefficients = np.array(self.coefficients, dtype=np.float64)
            offset = np.array(self.offset, dtype=np.float64)
        except (TypeError, ValueError):
            raise TrajectoryError("trajectory: durations, coefficients and offset must be "
                                  "numbers") from None
        if durations.ndim != 1 or not 1 <= durations.size <= MAX_PIECES:
            raise TrajectoryError(f"trajectory: durations must be a 1-D array of 1 to "
                                  f"{MAX_PIECES} pieces, got shape {durations.shape}")
        if not (np.all(np.isfinite(durations)) and np.all(durations > 0.0)):
            bad = int(np.flatnonzero(~(np.isfinite(durations) & (durations > 0.0)))[0])
            raise TrajectoryError(f"trajectory: the duration of piece {bad} must be a positive "
                                  f"number, got {durations[bad]!r}")
        P = durations.size
        if (coefficients.ndim != 3 or coefficients.shape[:2] != (P, len(AXES))
                or not 1 <= coefficients.shape[2] <= MAX_ORDER + 1):
            raise TrajectoryError(f"trajectory: coefficients must have shape ({P}, {len(AXES)}, "
                                  f"order + 1) with order <= {MAX_ORDER}, got "
                                  f"{coefficients.shape}")
        if not np.all(np.isfinite(coefficients)):
            raise TrajectoryError("trajectory: coefficients must be finite")
        if offset.shape != (3,) or not np.all(np.isfinite(offset)):
            raise TrajectoryError(f"trajectory: offset must be 3 finite numbers (x, y, z, m), "
                                  f"got shape {offset.shape}")
        for arr in (durations, coefficients, offset):
            arr.setflags(write=False)
        set_(self, "durations", durations)
        set_(self, "coefficients", coefficients)
        set_(self, "offset", offset)
        set_(self, "timescale", _positive(self.timescale, "timescale"))
        knots = np.concatenate([[0.0], np.cumsum(durations)])
        knots.setflags(write=False)
        set_(self, "_knots", knots)

    # -----------------------------------------------------------------------------------------
    @property
    def order(self) -> int:
        """``n``, the polynomial order of the pieces."""
        return int(self.coefficients.shape[2]) - 1

    @property
    def n_pieces(self) -> int:
        """``P``, the number of pieces."""
        return int(self.durations.size)

    @property
    def knots(self) -> np.ndarray:
        """(P + 1,) trajectory times the pieces start at, and the end ``T``, s."""
        knots: np.ndarray = self._knots  # type: ignore[attr-defined]
        return knots

    @property
    def duration(self) -> float:
        """``T``, the trajectory's duration in trajectory time, s."""
        return float(self.knots[-1])

    @property
    def wall_duration(self) -> float:
        """``S T``, the time a flight takes to fly the trajectory once, s."""
        return self.timescale * self.duration

    def with_timescale(self, timescale: float) -> PolynomialTrajectory:
        """The same trajectory flown at another timescale."""
        return PolynomialTrajectory(self.durations, self.coefficients, timescale, self.offset)

    def with_offset(self, offset: np.ndarray) -> PolynomialTrajectory:
        """The same trajectory shifted by ``offset`` (m, x, y, z; replaces the current one)."""
        return PolynomialTrajectory(self.durations, self.coefficients, self.timescale, offset)

    # -----------------------------------------------------------------------------------------
    def evaluate(self, t_s: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        """The ``derivative``-th time derivative of (x, y, z, yaw) at wall times ``t_s``.

        Parameters
        ----------
        t_s : array_like
            Wall times since the trajectory's start, s (any shape).
        derivative : int
            0 (position, m and rad, offset included), 1 (m/s, rad/s), 2 (m/s^2, rad/s^2), ...

        Returns
        -------
        ndarray, shape ``t_s.shape + (4,)``
            Columns x, y, z, yaw. Outside ``[0, S T]`` the start or end is held (derivatives 0).
        """
        if isinstance(derivative, bool) or not isinstance(derivative, int) or derivative < 0:
            raise TrajectoryError(f"trajectory: derivative must be a non-negative integer, got "
                                  f"{derivative!r}")
        t = np.asarray(t_s, dtype=np.float64)
        tau = t.reshape(-1) / self.timescale
        knots = self.knots
        inside = (tau >= 0.0) & (tau <= knots[-1])
        tau_c = np.clip(tau, 0.0, knots[-1])
        piece = np.clip(np.searchsorted(knots, tau_c, side="right") - 1, 0, self.n_pieces - 1)
        local = tau_c - knots[piece]
        coef = _derivative_coefficients(self.coefficients, derivative)  # (P, 4, K - m)
        out = np.zeros((tau.size, len(AXES)))
        rows = coef[piece]  # (n, 4, K - m)
        for k in range(rows.shape[2] - 1, -1, -1):  # Horner
            out = out * local[:, None] + rows[:, :, k]
        if derivative == 0:
            out[:, :3] += self.offset
        else:
            out[~inside] = 0.0
            out /= self.timescale ** derivative
        return out.reshape(t.shape + (len(AXES),))

    def position(self, t_s: np.ndarray | float) -> np.ndarray:
        """x, y, z at wall times ``t_s`` (m), shape ``t_s.shape + (3,)``; offset included."""
        return self.evaluate(t_s, 0)[..., :3]

    def velocity(self, t_s: np.ndarray | float) -> np.ndarray:
        """dx/dt, dy/dt, dz/dt at wall times ``t_s`` (m/s), shape ``t_s.shape + (3,)``."""
        return self.evaluate(t_s, 1)[..., :3]

    def acceleration(self, t_s: np.ndarray | float) -> np.ndarray:
        """Second derivatives of x, y, z at wall times ``t_s`` (m/s^2), ``t_s.shape + (3,)``."""
        return self.evaluate(t_s, 2)[..., :3]

    def yaw(self, t_s: np.ndarray | float) -> np.ndarray:
        """Yaw at wall times ``t_s`` (rad), shape ``t_s.shape``."""
        return self.evaluate(t_s, 0)[..., 3]

    def start_position(self) -> np.ndarray:
        """x, y, z at the start (m, offset included), shape (3,)."""
        return self.position(0.0)

    def sample(self, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
        """Wall times (s) from 0 to ``S T`` at ``rate_hz`` (end included) and positions there.

        Returns
        -------
        t_s : (n,) array
        positions : (n, 3) array, m
        """
        rate = _positive(rate_hz, "rate_hz")
        n = int(math.floor(self.wall_duration * rate)) + 1
        if n > 10_000_000:
            raise TrajectoryError(f"trajectory: sampling {self.wall_duration:g} s at "
                                  f"{rate:g} Hz needs {n} samples (at most 10000000)")
        t = np.arange(n) / rate
        return t, self.position(t)


def _continuity_map(durations: np.ndarray, n_coef: int, continuity: int) -> np.ndarray:
    """``M`` with ``gamma = M z``: normalised coefficients of all pieces from the free ones.

    Piece ``i`` is written in its normalised time ``u = (tau - tau_i) / d_i`` as
    ``sum_k gamma_{i,k} u^k``. Piece 0 is free; in piece ``i >= 1`` the first ``continuity``
    coefficients follow from the end of piece ``i - 1`` (equal derivatives 0 .. continuity - 1
    in trajectory time), the rest are free.
    """
    P, K, c = durations.size, n_coef, continuity
    n_free = K + (P - 1) * (K - c)
    M = np.zeros((P * K, n_free))
    M[:K, :K] = np.eye(K)
    col = K
    for i in range(1, P):
        prev = M[(i - 1) * K:i * K]
        for m in range(c):
            # d^m/dtau^m at the end of piece i-1 = sum_k gamma_k k!/(k-m)! / d_{i-1}^m, and at
            # the start of piece i = gamma'_m m! / d_i^m
            falling = np.array([math.perm(kk, m) for kk in range(K)], dtype=np.float64)
            scale = (durations[i] / durations[i - 1]) ** m / math.factorial(m)
            M[i * K + m] = scale * (falling @ prev)
        for m in range(c, K):
            M[i * K + m, col] = 1.0
            col += 1
    return M


def fit_trajectory(
    t_s: np.ndarray,
    samples: np.ndarray,
    durations: np.ndarray,
    *,
    order: int = ORDER,
    continuity: int = 3,
    timescale: float = 1.0,
) -> PolynomialTrajectory:
    """Least-squares piecewise polynomials at given durations through a sampled path.

    Parameters
    ----------
    t_s : (n,) array
        Wall times of the samples since the trajectory's start, s, within ``[0, S T]``.
    samples : (n, 3) or (n, 4) array
        x, y, z (m) and optionally yaw (rad); without yaw the fitted yaw is 0.
    durations : (P,) array
        Piece durations in trajectory time, s (``T = sum``), 1 to :data:`MAX_FIT_PIECES`.
    order : int
        Polynomial order of the pieces, 0 .. :data:`MAX_ORDER` (7 for a Crazyflie).
    continuity : int
        Number of derivatives continuous at the knots, 0 .. ``order``: 3 makes position,
        velocity and acceleration continuous, 0 leaves the pieces independent.
    timescale : float
        ``S``: the wall time of trajectory time ``tau`` is ``S tau``; the returned trajectory
        carries it.

    Returns
    -------
    PolynomialTrajectory
        Offset 0. Where the samples determine the coefficients this is the constrained
        least-squares solution; where they do not (a piece with too few samples) the
        minimum-norm one of its normalised coefficients.

    Raises
    ------
    TrajectoryError
        Shapes that disagree, non-finite values, samples outside ``[0, S T]``, an order or a
        continuity out of range, too many pieces or too large a problem.
    """
    S = _positive(timescale, "timescale")
    if isinstance(order, bool) or not isinstance(order, int) or not 0 <= order <= MAX_ORDER:
        raise TrajectoryError(f"trajectory fit: order must be an integer in 0..{MAX_ORDER}, got "
                              f"{order!r}")
    if (isinstance(continuity, bool) or not isinstance(continuity, int)
            or not 0 <= continuity <= order):
        raise TrajectoryError(f"trajectory fit: continuity must be an integer in 0..{order}, "
                              f"got {continuity!r}")
    d = np.asarray(durations, dtype=np.float64)
    if d.ndim != 1 or not 1 <= d.size <= MAX_FIT_PIECES:
        raise TrajectoryError(f"trajectory fit: durations must be 1 to {MAX_FIT_PIECES} pieces, "
                              f"got shape {d.shape}")
    if not (np.all(np.isfinite(d)) and np.all(d > 0.0)):
        raise TrajectoryError("trajectory fit: durations must be positive and finite")
    t = np.asarray(t_s, dtype=np.float64)
    y = np.asarray(samples, dtype=np.float64)
    if t.ndim != 1 or y.ndim != 2 or y.shape[0] != t.size or y.shape[1] not in (3, 4):
        raise TrajectoryError(f"trajectory fit: need times (n,) and samples (n, 3) or (n, 4), "
                              f"got {t.shape} and {y.shape}")
    if t.size == 0 or not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise TrajectoryError("trajectory fit: need at least one sample, all finite")
    knots = np.concatenate([[0.0], np.cumsum(d)])
    tau = t / S
    tol = 1e-9 * max(1.0, knots[-1])
    if tau.min() < -tol or tau.max() > knots[-1] + tol:
        raise TrajectoryError(f"trajectory fit: sample times must lie in [0, {S * knots[-1]:g}] "
                              f"s, got [{t.min():g}, {t.max():g}]")
    K = order + 1
    P = d.size
    n_free = K + (P - 1) * (K - continuity)
    if t.size * n_free > MAX_FIT_ELEMENTS:
        raise TrajectoryError(f"trajectory fit: {t.size} samples x {n_free} coefficients is "
                              f"more than {MAX_FIT_ELEMENTS} (fewer samples or pieces)")
    tau = np.clip(tau, 0.0, knots[-1])
    piece = np.clip(np.searchsorted(knots, tau, side="right") - 1, 0, P - 1)
    u = (tau - knots[piece]) / d[piece]
    M = _continuity_map(d, K, continuity)
    powers = u[:, None] ** np.arange(K)  # (n, K) in normalised time: well conditioned on [0, 1]
    # row j of A M = powers_j @ M[rows of piece_j]
    A = np.einsum("nk,nkf->nf", powers, M.reshape(P, K, n_free)[piece])
    col_scale = np.linalg.norm(A, axis=0)
    col_scale[col_scale == 0.0] = 1.0
    z, *_ = np.linalg.lstsq(A / col_scale, y, rcond=None)
    gamma = (M @ (z / col_scale[:, None])).reshape(P, K, y.shape[1])  # normalised coefficients
    coef = np.zeros((P, len(AXES), K))
    # gamma_k u^k = gamma_k / d^k (tau - tau_i)^k
    coef[:, :y.shape[1], :] = np.transpose(gamma, (0, 2, 1)) / d[:, None, None] ** np.arange(K)
    return PolynomialTrajectory(d, coef, S)
