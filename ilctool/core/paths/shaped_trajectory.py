r"""The shaped trajectory: a nominal polynomial trajectory plus setpoint offsets over its pass.

Learning on flights that each fly one pass of an uploaded trajectory
(:class:`~ilctool.core.paths.trajectory.PolynomialTrajectory`, ``T`` s of trajectory time started
at a timescale ``S``) corrects the setpoint by offsets in the pass's phase
``theta = 2 pi t / (S T)`` (``t`` wall time since the pass began; :mod:`ilctool.core.paths.passes`),

.. math:: \hat v(\theta) = r_0 + \sum_{k=1}^{N} r_k \cos k\theta + s_k \sin k\theta

(inputs ``x, y, z``, m, inertial frame). The flight side flies the *shaped* trajectory
``p(tau) + v_hat(2 pi tau / T)`` in trajectory time ``tau = t / S``: :func:`shaped_trajectory`
fits it with polynomials at the nominal trajectory's own durations and order
(:func:`~ilctool.core.paths.trajectory.fit_trajectory`; position, velocity and acceleration
continuous at the knots), so it is uploaded in place of the nominal one and started with the same
timescale: phase 0 is the trajectory's start, the duration is the same, and the offsets hold for the
timescale ``S`` they were learned at (their phase is in trajectory time, the response they
compensate is not). Yaw is the nominal trajectory's. Started relative, the firmware shifts the
trajectory to begin where the vehicle is, so the offset at phase 0, ``v_hat(0)``, cancels.

:func:`shaped_path_error` is the largest distance between the fitted pieces and the exact shaped
path on a fine grid.

Pure numerics, no I/O.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ilctool.core.paths.trajectory import (
    MAX_PIECES,
    PolynomialTrajectory,
    fit_trajectory,
)
from ilctool.core.series import FourierSeries
from ilctool.errors import CorrectionsError, MismatchError, TrajectoryError

__all__ = ["offsets", "shaped_positions", "shaped_trajectory", "shaped_path_error",
           "check_offsets", "SAMPLES_PER_PIECE", "CHECK_PER_PIECE", "OMEGA_RTOL"]

#: Samples of the shaped path per piece fitted (8 coefficients per axis and piece).
SAMPLES_PER_PIECE = 96
#: Points per piece at which :func:`shaped_path_error` compares pieces and path.
CHECK_PER_PIECE = 257
#: Relative tolerance between the offsets' ``omega`` and ``2 pi / (S T)``.
OMEGA_RTOL = 1e-6


def check_offsets(nominal: PolynomialTrajectory, omega: float, r0: Any, r: Any, s: Any,
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The offset coefficients as arrays, checked against the nominal trajectory's pass.

    Raises
    ------
    MismatchError
        ``|omega|`` is not ``2 pi / (S T)``: the offsets were learned for another pass (another
        trajectory or timescale).
    CorrectionsError
        Coefficients of the wrong shape or not finite.
    """
    want = 2.0 * math.pi / nominal.wall_duration
    if not math.isclose(abs(float(omega)), want, rel_tol=OMEGA_RTOL):
        raise MismatchError(f"offsets omega {float(omega):.9g} rad/s is not the pass's 2 pi / "
                            f"(S T) = {want:.9g} rad/s (timescale {nominal.timescale:g}, "
                            f"{nominal.duration:g} s)")
    r0_a = np.asarray(r0, dtype=np.float64)
    r_a = np.asarray(r, dtype=np.float64)
    s_a = np.asarray(s, dtype=np.float64)
    if r0_a.shape != (3,) or r_a.ndim != 2 or r_a.shape[1:] != (3,) or s_a.shape != r_a.shape:
        raise CorrectionsError(f"setpoint offsets must be r0 (3,), r and s (N, 3); got "
                               f"{r0_a.shape}, {r_a.shape}, {s_a.shape}")
    if not (np.all(np.isfinite(r0_a)) and np.all(np.isfinite(r_a))
            and np.all(np.isfinite(s_a))):
        raise CorrectionsError("setpoint offsets must be finite")
    return r0_a, r_a, s_a


def offsets(nominal: PolynomialTrajectory, r0: np.ndarray, r: np.ndarray, s: np.ndarray,
            t_s: np.ndarray) -> np.ndarray:
    """``v_hat`` at wall times ``t_s`` since the pass began (phase ``2 pi t / (S T)``), (n, 3),
    m."""
    theta = 2.0 * math.pi * np.asarray(t_s, dtype=np.float64) / nominal.wall_duration
    return FourierSeries(r0, r, s).evaluate(theta)


def shaped_positions(nominal: PolynomialTrajectory, r0: np.ndarray, r: np.ndarray,
                     s: np.ndarray, t_s: np.ndarray) -> np.ndarray:
    """The exact shaped path ``p(t) + v_hat`` (x, y, z; m; the nominal's offset included) at
    wall times ``t_s`` in ``[0, S T]``, (n, 3)."""
    return np.asarray(nominal.position(t_s) + offsets(nominal, r0, r, s, t_s))


def _grid(nominal: PolynomialTrajectory, per_piece: int) -> np.ndarray:
    """Wall times: ``per_piece`` uniform points in every piece, both ends included."""
    knots = nominal.knots * nominal.timescale
    u = np.linspace(0.0, 1.0, per_piece)
    t = (knots[:-1, None] + np.diff(knots)[:, None] * u[None, :]).reshape(-1)
    return np.unique(t)


def shaped_trajectory(nominal: PolynomialTrajectory, omega: float, r0: Any, r: Any, s: Any,
                      *, continuity: int = 3) -> PolynomialTrajectory:
    """The shaped trajectory: ``nominal + v_hat`` as pieces at the nominal's durations.

    Parameters
    ----------
    nominal : PolynomialTrajectory
        The trajectory wanted, with the timescale ``S`` it is flown at; its offset is left out
        of the result (the flight side starts the result as it starts the nominal one).
    omega : float
        The offsets' fundamental, rad/s: ``2 pi / (S T)``.
    r0, r, s : array_like
        Offset coefficients, (3,), (N, 3), (N, 3), m.
    continuity : int
        Derivatives continuous at the knots (3: position, velocity, acceleration).

    Returns
    -------
    PolynomialTrajectory
        Same durations, order, timescale; offset 0.

    Raises
    ------
    MismatchError, CorrectionsError
        Offsets of another pass, malformed coefficients (:func:`check_offsets`).
    TrajectoryError
        Too many pieces to fit.
    """
    r0_a, r_a, s_a = check_offsets(nominal, omega, r0, r, s)
    base = nominal.with_offset(np.zeros(3))
    if base.n_pieces * SAMPLES_PER_PIECE > MAX_PIECES * 10:
        raise TrajectoryError(f"trajectory: {base.n_pieces} pieces are too many to shape")
    t = _grid(base, SAMPLES_PER_PIECE)
    values = base.evaluate(t, 0)
    values[:, :3] += offsets(base, r0_a, r_a, s_a, t)
    return fit_trajectory(t, values, base.durations, order=max(base.order, continuity),
                          continuity=continuity, timescale=base.timescale)


def shaped_path_error(shaped: PolynomialTrajectory, nominal: PolynomialTrajectory,
                      omega: float, r0: Any, r: Any, s: Any) -> float:
    """Largest distance (m) between ``shaped`` and the exact ``nominal + v_hat`` (both without
    offset), at :data:`CHECK_PER_PIECE` points a piece."""
    r0_a, r_a, s_a = check_offsets(nominal, omega, r0, r, s)
    base = nominal.with_offset(np.zeros(3))
    t = _grid(base, CHECK_PER_PIECE)
    want = shaped_positions(base, r0_a, r_a, s_a, t)
    got = shaped.with_offset(np.zeros(3)).position(t)
    return float(np.max(np.linalg.norm(got - want, axis=1)))
