r"""State estimation on the simulated rig: motion capture in, latency-compensated state out.

The controller sees the vehicle only through motion capture: position and attitude of the vehicle
and the position of the pendulum, sampled at 200 Hz, noisy, and old by the time they arrive. As
on the real rig (paper Sec. II, "a Luenberger observer projecting the state forward"), the state
the feedback uses is made in two steps, both on the rotating-frame linear model
``x~' = A x~ + B v~`` about the nominal circle (deviations from the nominal state and input):

1. **Filter** (on the measurement time line): a steady-state Kalman/Luenberger observer of the
   model discretised at the sample period ``T`` (exact zero-order hold), with a measurement
   update at every motion-capture sample,

   .. math::

      \hat x_{i+1} = (I - L C)(\Phi \hat x_i + \Gamma \tilde v_i) + L \tilde y_{i+1},

   where ``y~`` are the measured rotating-frame coordinates (positions, ``alpha, mu, nu`` and the
   pendulum ``p, q``) minus their nominal values and ``v~_i`` the input the vehicle received over
   ``[t_i, t_{i+1})`` (the flight computer knows what it sent, and when it takes effect).
2. **Predict** over the latency ``d T`` (from the newest sample to the time the next command takes
   effect) with the commands already sent:
   :math:`x_{pred} = \Phi^d \hat x + \sum_{j<d} \Phi^{d-1-j} \Gamma \tilde v_j`.

Both steps are linear, so they are precomputed as two stacked matrices (:class:`PredictorDesign`)
and cost one small matrix-vector product each per control period.

:func:`measured_rotating` converts one motion-capture sample to the rotating-frame measurement.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ilctool.errors import SimulationError

__all__ = [
    "MEASURED_STATES",
    "MEASURED_INDEX",
    "PredictorDesign",
    "design_predictor",
    "LatencyPredictor",
    "measured_rotating",
]

#: Rotating-frame states that motion capture measures (directly or through the attitude).
MEASURED_STATES: tuple[str, ...] = ("u", "v", "w", "alpha", "mu", "nu", "p", "q")
#: Their indices in the state order of SPEC 2 (Eq. 13).
MEASURED_INDEX: tuple[int, ...] = (0, 1, 2, 6, 7, 8, 9, 10)


@dataclass(frozen=True, eq=False)
class PredictorDesign:
    """Precomputed matrices of the filter-then-predict estimator.

    Attributes
    ----------
    sample_s : float
        Motion-capture sample period ``T``, s.
    samples_per_update : int
        ``m``: samples processed per control period.
    latency_samples : int
        ``d``: prediction horizon in samples (total latency ``d T``).
    Phi, Gamma : arrays (n, n), (n, k)
        Zero-order-hold discretisation of ``(A, B)`` at ``T``.
    C : (ny, n) array
        Selects the measured states.
    L : (n, ny) array
        Steady-state Kalman gain (measurement-update form).
    update : (n, n + m k + m ny) array
        ``x_new = update @ [x, v~_0 .. v~_{m-1}, y~_1 .. y~_m]``.
    predict : (n, n + d k) array
        ``x_pred = predict @ [x, v~_0 .. v~_{d-1}]``.
    advance : (2 n, n + m k + m ny + d k) array
        Both in one product: ``[x_new; x_pred] = advance @ [x, v~ past, y~, v~ future]``.
    """

    sample_s: float
    samples_per_update: int
    latency_samples: int
    Phi: np.ndarray
    Gamma: np.ndarray
    C: np.ndarray
    L: np.ndarray
    update: np.ndarray
    predict: np.ndarray
    advance: np.ndarray

    @property
    def n_states(self) -> int:
        return self.Phi.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.Gamma.shape[1]

    @property
    def n_measured(self) -> int:
        return self.C.shape[0]


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    from scipy.linalg import expm

    n, k = B.shape
    M = np.zeros((n + k, n + k))
    M[:n, :n] = A * T
    M[:n, n:] = B * T
    E = expm(M)
    return E[:n, :n], E[:n, n:]


def design_predictor(
    A: np.ndarray,
    B: np.ndarray,
    *,
    sample_s: float = 0.005,
    samples_per_update: int = 4,
    latency_samples: int = 6,
    measured: Sequence[int] = MEASURED_INDEX,
    measurement_std: Sequence[float] = (5e-4, 5e-4, 5e-4, 3.5e-3, 3.5e-3, 3.5e-3, 1e-3, 1e-3),
    process_std: Sequence[float] | None = None,
) -> PredictorDesign:
    r"""Design the estimator of the rig's linear model.

    Parameters
    ----------
    A, B : arrays (n, n), (n, k)
        Open-loop rotating-frame model (paper Eq. 14).
    sample_s : float
        Motion-capture sample period ``T``, s.
    samples_per_update : int
        Samples per control period (200 Hz / 50 Hz = 4).
    latency_samples : int
        Total latency in samples (30 ms at 200 Hz = 6).
    measured : sequence of int
        Indices of the measured states (default :data:`MEASURED_INDEX`).
    measurement_std : sequence of float
        Standard deviation assumed for each measured state (design value, independent of the
        simulated noise: the rig's observer is tuned once).
    process_std : sequence of float, optional
        Standard deviation of the white process noise per state, per sqrt(s), entering as
        ``Q = diag(process_std^2) T``. Default: 0.3 m/s^2 on the vehicle and pendulum
        accelerations, 0.1 rad/s on the angles, 1e-3 elsewhere. For the default rig the slowest
        observer pole is then about -47 1/s: fast against the closed loop (a slower pendulum
        observer, 0.1 m/s^2, costs so much phase that the ``paper`` flight loses the pendulum),
        yet slow enough that motion-capture noise moves the vehicle by millimetres only (the LQR
        gain on the pendulum offset is large, about 200 m/s^2 per m).

    Returns
    -------
    PredictorDesign

    Raises
    ------
    SimulationError
        If the Riccati equation has no stabilising solution (e.g. an unobservable unstable mode).
    """
    from scipy.linalg import solve_discrete_are

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, k = B.shape
    idx = list(measured)
    ny = len(idx)
    T = float(sample_s)
    m = int(samples_per_update)
    d = int(latency_samples)
    if m < 1 or d < 0 or T <= 0:
        raise SimulationError(f"estimator: bad timing (T={T}, m={m}, d={d})")
    Phi, Gamma = _zoh(A, B, T)
    C = np.zeros((ny, n))
    C[np.arange(ny), idx] = 1.0
    if process_std is None:
        q = np.full(n, 1e-3)
        if n == 13:
            q[[3, 4, 5, 11, 12]] = 0.3
            q[[6, 7, 8]] = 0.1
    else:
        q = np.asarray(process_std, dtype=float)
    Q = np.diag(q**2) * T
    R = np.diag(np.asarray(measurement_std, dtype=float) ** 2)
    try:
        P = solve_discrete_are(Phi.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SimulationError(f"estimator: no stabilising observer gain ({exc})") from None
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    ILC = np.eye(n) - L @ C
    F = ILC @ Phi
    G = ILC @ Gamma
    update = np.zeros((n, n + m * k + m * ny))
    Fp = np.eye(n)
    for i in range(m - 1, -1, -1):  # F^(m-1-i) for i = m-1 .. 0
        update[:, n + i * k:n + (i + 1) * k] = Fp @ G
        update[:, n + m * k + i * ny:n + m * k + (i + 1) * ny] = Fp @ L
        Fp = F @ Fp
    update[:, :n] = Fp
    predict = np.zeros((n, n + d * k))
    Pp = np.eye(n)
    for j in range(d - 1, -1, -1):
        predict[:, n + j * k:n + (j + 1) * k] = Pp @ Gamma
        Pp = Phi @ Pp
    predict[:, :n] = Pp
    advance = np.zeros((2 * n, update.shape[1] + d * k))
    advance[:n, :update.shape[1]] = update
    advance[n:, :update.shape[1]] = Pp @ update
    advance[n:, update.shape[1]:] = predict[:, n:]
    for arr in (Phi, Gamma, C, L, update, predict, advance):
        arr.setflags(write=False)
    return PredictorDesign(sample_s=T, samples_per_update=m, latency_samples=d, Phi=Phi,
                           Gamma=Gamma, C=C, L=L, update=update, predict=predict,
                           advance=advance)


class LatencyPredictor:
    """Running estimator: the filtered estimate at the newest sample, and its prediction.

    Parameters
    ----------
    design : PredictorDesign
    x0 : (n,) array, optional
        Initial deviation estimate (default zero: on the nominal circle).
    """

    def __init__(self, design: PredictorDesign, x0: np.ndarray | None = None) -> None:
        self.design = design
        self.x = np.zeros(design.n_states) if x0 is None else np.array(x0, dtype=float)
        self._n = design.n_states

    def update(self, inputs: np.ndarray, measurements: np.ndarray) -> np.ndarray:
        """Advance the filtered estimate by one control period.

        Parameters
        ----------
        inputs : (m, k) array
            ``v~`` over each of the ``m`` sample intervals, oldest first.
        measurements : (m, ny) array
            ``y~`` at the end of each interval, oldest first.

        Returns
        -------
        (n,) array
            The filtered estimate at the newest sample (also kept in :attr:`x`).
        """
        z = np.concatenate((self.x, np.ravel(inputs), np.ravel(measurements)))
        self.x = self.design.update @ z
        return self.x

    def predict(self, inputs: np.ndarray) -> np.ndarray:
        """Project the filtered estimate ``d`` samples forward with the inputs ``(d, k)``."""
        return self.design.predict @ np.concatenate((self.x, np.ravel(inputs)))

    def advance(self, past_inputs: np.ndarray, measurements: np.ndarray,
                future_inputs: np.ndarray) -> np.ndarray:
        """:meth:`update` then :meth:`predict` in one matrix product; returns the prediction."""
        z = np.concatenate((self.x, np.ravel(past_inputs), np.ravel(measurements),
                            np.ravel(future_inputs)))
        out = self.design.advance @ z
        n = self._n
        self.x = out[:n]
        return out[n:]


def measured_rotating(
    pose: Sequence[float],
    pendulum_rs: Sequence[float],
    theta: float,
    center_xy: tuple[float, float],
    height_m: float,
) -> tuple[float, float, float, float, float, float, float, float]:
    r"""Rotating-frame coordinates of one motion-capture sample (absolute values).

    Parameters
    ----------
    pose : (6,) sequence
        Measured ``(x, y, z, alpha, beta, gamma)``: position (m) and ZYX Euler angles (rad).
    pendulum_rs : (2,) sequence
        Measured pendulum offset ``(r, s)`` from its base, m.
    theta : float
        Phase of the rotating frame at the sample's time of validity, rad.
    center_xy, height_m
        Circle centre and height, m.

    Returns
    -------
    (u, v, w, alpha, mu, nu, p, q) : tuple of float
        As :func:`ilctool.rig.physics.inertial_to_rotating` for these states:
        ``[u, v] = Rz(-theta)[x - cx, y - cy]``, ``w = z - z0``, ``(mu, nu)`` the angles of the
        thrust direction in the rotating frame, ``[p, q] = Rz(-theta)[r, s]``.
    """
    x, y, z, al, be, ga = pose
    r, s = pendulum_rs
    ct, st = math.cos(theta), math.sin(theta)
    dx, dy = x - center_xy[0], y - center_xy[1]
    ca, sa, cb, sb, cg, sg = (math.cos(al), math.sin(al), math.cos(be), math.sin(be),
                              math.cos(ga), math.sin(ga))
    sbcg = sb * cg
    nx, ny, nz = ca * sbcg + sa * sg, sa * sbcg - ca * sg, cb * cg
    lx = ct * nx + st * ny
    ly = ct * ny - st * nx
    return (ct * dx + st * dy, ct * dy - st * dx, z - height_m, al,
            math.atan2(lx, nz), math.atan2(-ly, math.sqrt(lx * lx + nz * nz)),
            ct * r + st * s, ct * s - st * r)
