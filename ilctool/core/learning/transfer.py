r"""Carry learned setpoint offsets to another speed of the same path, or to another vehicle.

A position-controlled vehicle flies the shaped path ``n + c`` (nominal path ``n``, setpoint
offsets ``c``, inertial axes x, y, z, m) in the phase ``theta = 2 pi (t - t0) / T`` of one lap.
Per axis and harmonic ``k`` write a series' complex harmonic ``Y_k = a_k - j b_k`` (``k = 0``:
``a_0``). With the closed loop's setpoint -> position response ``G(j w)`` per axis (``G(0) = 1``,
:mod:`ilctool.core.identification.reference_id`) and a repeatable disturbance ``D_k`` (what no
setpoint causes: a hover bias, wind through drag, whatever the linear model misses), the repeatable
error of a flight at fundamental ``w = 2 pi / T`` is

.. math::  E_k(w) = (G(jkw) - 1) N_k + G(jkw) C_k + D_k(w).

The nominal ``N_k`` is the same at every speed: a speed is a period, the path's shape in its
phase does not change.

**What the learning absorbed.** Corrections ``C_k(w_i)`` learned at ``w_i`` come with the error
the update that wrote them predicted for their flight, ``P_k(w_i)`` (``predicted``; about zero
once learning has converged) and its covariance. Solving the line above for the disturbance,

.. math::  \hat D_k(w_i) = P_k(w_i) - (G(jkw_i) - 1) N_k - G(jkw_i) C_k(w_i)

(:func:`disturbance`), with the covariance of ``P_k``: the model is taken as it is, so whatever
it misses at ``k w_i``, ``(G_true - G)(N_k + C_k)``, is part of ``hat D_k(w_i)``, and that part
changes with the speed.

**How it changes with the speed** (:func:`fit_disturbance`). One learned speed: ``D_k`` is held
fixed in the path's phase, with its covariance widened by ``(|w - w_1| / w_1)^2 |D_k|^2`` per
coefficient (a disturbance that changes in proportion to the speed; the data say nothing
about it). Two or more distinct speeds: per harmonic and real coefficient a polynomial in
``x = w / w_ref - 1`` (``w_ref`` the mean learned fundamental) of degree 1 (two speeds) or 2
(three or more), by generalised least squares with the covariances of the ``hat D_k(w_i)``;
its covariance at the new ``w`` is ``phi(x)^T Cov(beta) phi(x)``. With more speeds than
coefficients the residuals are tested (chi-square, :data:`RESIDUAL_ALPHA`); when they exceed
their standard errors the covariance is scaled by the reduced chi-square (Birge ratio).

**The correction at the new speed** (:func:`transfer_harmonics`) cancels the predicted error
through the model at the new frequencies:

.. math::  C_k(w) = -\frac{(G(jkw) - 1) N_k + \hat D_k(w)}{G(jkw)}, \qquad
           E_k(w) = D_k(w) - \hat D_k(w),

so the error expected is zero with the covariance of ``hat D_k(w)``: what a noise-aware update
(:mod:`ilctool.core.learning.kalman`) takes as its prior for the first flight there.

**A fleet** (:func:`pool_fleet`): vehicles of one type flying one path at one speed each learned
``C_k^{(j)}``; their disturbances ``hat D_k^{(j)}`` (same formula, one model) are pooled by
their mean, the pooled correction cancels it, and the prior covariance of a new vehicle's error
is the vehicle-to-vehicle spread of ``hat D`` (sample covariance, times ``1 + 1/n`` for a
vehicle not among the ``n``) plus the mean of their own covariances.

Covariances are per harmonic in the layout of the learning law, ``[a_k; b_k]`` (cosine first,
6 x 6; ``k = 0``: ``a_0``, 3 x 3), m^2. Phases of learned corrections whose nominal paths start
at other points of the path are aligned first (:func:`phase_shift`, :func:`rotate`). Pure
numerics (numpy; scipy.special for the chi-square test).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ilctool.errors import MismatchError, ModelError

__all__ = ["Learned", "DisturbanceFit", "TransferResult", "Response", "RESIDUAL_ALPHA",
           "MIN_VARIANCE", "SPEED_RTOL", "disturbance", "fit_disturbance", "transfer_harmonics",
           "pool_fleet", "phase_shift", "rotate", "rotate_covariance", "to_real", "from_real",
           "distinct_speeds"]

#: ``G(j w)`` per axis: angular frequencies (n,), rad/s -> (n, 3) complex.
Response = Callable[[np.ndarray], np.ndarray]
#: False-alarm rate of the residual test of the disturbance fit.
RESIDUAL_ALPHA = 0.01
#: Floor on the variance of each coefficient of a learned disturbance, m^2 (a noise-free
#: learned prediction has zero covariance: keep the least squares weighted).
MIN_VARIANCE = 1e-10
#: Fundamentals within this relative distance are one speed.
SPEED_RTOL = 1e-3


def to_real(Y: np.ndarray) -> np.ndarray:
    """Complex harmonic ``a - j b`` (3,) -> real ``[a; b]`` (6,)."""
    y = np.asarray(Y, dtype=complex)
    return np.concatenate([y.real, -y.imag])


def from_real(v: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_real`: ``[a; b]`` (2p,) -> ``a - j b`` (p,)."""
    x = np.asarray(v, dtype=np.float64)
    p = x.shape[0] // 2
    return x[:p] - 1j * x[p:]


@dataclass(frozen=True, eq=False)
class Learned:
    r"""Corrections learned at one speed, in the phase of their nominal path.

    Attributes
    ----------
    omega : float
        Fundamental ``w_i = 2 pi / T_i``, rad/s (> 0).
    nominal : (K + 1, 3) complex array
        ``N_k``, k = 0..K (row 0 the mean position, real), m.
    correction : (N + 1, 3) complex array
        ``C_k = r_k - j s_k`` (row 0 ``r_0``), m.
    predicted : (N + 1, 3) complex array
        ``P_k``, the error the update expected for their flight, m.
    covariance : sequence of arrays
        Per harmonic k = 0..N, the covariance of ``P_k`` in the layout ``[a_k; b_k]``
        (3 x 3 for k = 0, 6 x 6), m^2.
    label : str
        Where they came from (a file name).
    """

    omega: float
    nominal: np.ndarray
    correction: np.ndarray
    predicted: np.ndarray
    covariance: Sequence[np.ndarray]
    label: str = ""

    @property
    def order(self) -> int:
        return int(np.asarray(self.correction).shape[0]) - 1


@dataclass(frozen=True, eq=False)
class DisturbanceFit:
    """The disturbance at the new speed: estimate, covariance and how it was fitted.

    Attributes
    ----------
    estimate : (N + 1, 3) complex array
        ``hat D_k(w)``, m.
    covariance : list of arrays
        Per harmonic, ``[a; b]`` layout, m^2.
    degree : int
        Polynomial degree in the speed (0: one speed, held fixed).
    speeds : int
        Distinct learned fundamentals.
    chi2_reduced : float or None
        Reduced chi-square of the residuals over all harmonics (None: no residual freedom).
    p_value : float or None
        Probability of residuals at least as large if the fit and covariances were right.
    per_speed : (S, N + 1, 3) complex array
        ``hat D_k(w_i)`` of each learned corrections (after phase alignment), m.
    """

    estimate: np.ndarray
    covariance: list[np.ndarray]
    degree: int
    speeds: int
    chi2_reduced: float | None
    p_value: float | None
    per_speed: np.ndarray

    @property
    def residuals_large(self) -> bool:
        """The residual test rejects the fit at :data:`RESIDUAL_ALPHA`."""
        return self.p_value is not None and self.p_value < RESIDUAL_ALPHA


@dataclass(frozen=True, eq=False)
class TransferResult:
    """Corrections at the new speed (or the fleet's pooled ones) and their uncertainty.

    Attributes
    ----------
    omega : float
        Fundamental of the new speed, rad/s.
    correction : (N + 1, 3) complex array
        ``C_k(w)`` (row 0 ``r_0``), m.
    predicted : (N + 1, 3) complex array
        Expected error ``E_k`` with them (zero but where ``G`` vanishes), m.
    covariance : list of arrays
        Covariance of ``E_k`` per harmonic (``[a; b]`` layout), m^2.
    disturbance : DisturbanceFit
    spread : list of arrays
        Fleet: the vehicle-to-vehicle part of ``covariance`` (empty for a speed transfer).
    """

    omega: float
    correction: np.ndarray
    predicted: np.ndarray
    covariance: list[np.ndarray]
    disturbance: DisturbanceFit
    spread: list[np.ndarray] = field(default_factory=list)

    def rs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``r0`` (3,), ``r``, ``s`` (N, 3) of :attr:`correction`, m."""
        c = np.asarray(self.correction)
        return c[0].real.copy(), c[1:].real.copy(), -c[1:].imag.copy()


def _gains(response: Response, omega: float, order: int) -> np.ndarray:
    """``G(j k w)`` for k = 0..order, (order + 1, 3); row 0 is 1 (unit static gain)."""
    k = np.arange(order + 1, dtype=np.float64)
    G = np.asarray(response(k * abs(omega)), dtype=complex).reshape(order + 1, 3)
    G[0] = 1.0
    if not np.all(np.isfinite(G)):
        raise ModelError("model: response not finite at the path's harmonics")
    return G


def disturbance(learned: Learned, response: Response) -> np.ndarray:
    r"""``hat D_k(w_i) = P_k - (G(jkw_i) - 1) N_k - G(jkw_i) C_k``, k = 0..N, (N + 1, 3), m.

    ``N_k`` beyond the nominal's order is zero; ``C_k`` and ``P_k`` are given up to ``N``.
    """
    N = learned.order
    G = _gains(response, learned.omega, N)
    nom = _padded(learned.nominal, N)
    return np.asarray(np.asarray(learned.predicted, dtype=complex) - (G - 1.0) * nom
                      - G * np.asarray(learned.correction, dtype=complex))


def _padded(nominal: np.ndarray, order: int) -> np.ndarray:
    nom = np.zeros((order + 1, 3), dtype=complex)
    src = np.asarray(nominal, dtype=complex)
    n = min(order + 1, src.shape[0])
    nom[:n] = src[:n]
    return nom


def distinct_speeds(omegas: Sequence[float], rtol: float = SPEED_RTOL) -> list[float]:
    """The distinct fundamentals among ``omegas`` (within ``rtol``), ascending."""
    out: list[float] = []
    for w in sorted(float(abs(x)) for x in omegas):
        if not out or abs(w - out[-1]) > rtol * w:
            out.append(w)
    return out


def _harmonic_vector(D: np.ndarray, k: int) -> np.ndarray:
    return D[0].real.copy() if k == 0 else to_real(D[k])


def fit_disturbance(learned: Sequence[Learned], response: Response, omega: float
                    ) -> DisturbanceFit:
    r"""``hat D_k`` at fundamental ``omega`` from corrections learned at one or more speeds.

    Parameters
    ----------
    learned : sequence of Learned
        Same order and phase (align them first: :func:`rotate`).
    response : callable
        ``G(j w)`` per axis (:data:`Response`).
    omega : float
        Fundamental of the new speed, rad/s.

    Returns
    -------
    DisturbanceFit
        See the module docstring for the model and its covariance.

    Raises
    ------
    MismatchError
        No corrections, or corrections of different orders.
    """
    items = list(learned)
    if not items:
        raise MismatchError("transfer: no learned corrections")
    order = items[0].order
    if any(it.order != order for it in items):
        raise MismatchError("transfer: learned corrections of different orders "
                            f"({', '.join(str(it.order) for it in items)})")
    per = np.array([disturbance(it, response) for it in items]).reshape(len(items), order + 1, 3)
    speeds = distinct_speeds([it.omega for it in items])
    degree = min(len(speeds) - 1, 2)
    w_ref = float(np.mean(speeds))
    x = np.array([abs(it.omega) / w_ref - 1.0 for it in items])
    x_new = abs(omega) / w_ref - 1.0
    estimate = np.zeros((order + 1, 3), dtype=complex)
    covs: list[np.ndarray] = []
    chi2_total, dof_total = 0.0, 0
    fits: list[tuple[np.ndarray, np.ndarray]] = []
    for k in range(order + 1):
        n_k = 3 if k == 0 else 6
        ys = [_harmonic_vector(per[i], k) for i in range(len(items))]
        Ps = [_floored(np.asarray(it.covariance[k], dtype=np.float64), n_k) for it in items]
        if degree == 0:
            # one speed: the (inverse-variance) mean of what was learned there
            W = [np.linalg.inv(P) for P in Ps]
            cov_mean = np.linalg.inv(sum(W))
            mean = cov_mean @ sum(w @ y for w, y in zip(W, ys, strict=True))
            rel = abs(abs(omega) - speeds[0]) / speeds[0]
            cov = cov_mean + np.diag((rel * mean) ** 2)
            resid = [y - mean for y in ys]
            chi2_total += float(sum(r @ w @ r for r, w in zip(resid, W, strict=True)))
            dof_total += n_k * (len(items) - 1)
            fits.append((mean, cov))
            continue
        phi = np.vander(x, degree + 1, increasing=True)  # (S, q + 1)
        X = np.kron(phi, np.eye(n_k))  # (S n_k, (q + 1) n_k)
        W_all = _block_diag([np.linalg.inv(P) for P in Ps])
        Y = np.concatenate(ys)
        cov_beta = np.linalg.inv(X.T @ W_all @ X)
        beta = cov_beta @ X.T @ W_all @ Y
        r_all = Y - X @ beta
        chi2_total += float(r_all @ W_all @ r_all)
        dof_total += n_k * (len(items) - degree - 1)
        phi_new = np.kron(np.vander([x_new], degree + 1, increasing=True), np.eye(n_k))
        fits.append((phi_new @ beta, phi_new @ cov_beta @ phi_new.T))
    chi2_red = chi2_total / dof_total if dof_total > 0 else None
    p_value = _chi2_sf(chi2_total, dof_total) if dof_total > 0 else None
    scale = max(chi2_red, 1.0) if chi2_red is not None else 1.0
    for k, (mean, cov) in enumerate(fits):
        estimate[k] = mean if k == 0 else from_real(mean)
        covs.append(cov * scale)
    estimate[0] = estimate[0].real
    return DisturbanceFit(estimate=estimate, covariance=covs, degree=degree, speeds=len(speeds),
                          chi2_reduced=chi2_red, p_value=p_value, per_speed=per)


def _chi2_sf(x: float, dof: int) -> float:
    """``P(chi^2_dof >= x)``: the regularised upper incomplete gamma function (scipy.special;
    scipy.stats takes seconds to import)."""
    from scipy.special import gammaincc

    return float(gammaincc(0.5 * dof, 0.5 * max(x, 0.0)))


def _floored(P: np.ndarray, n: int) -> np.ndarray:
    if P.shape != (n, n) or not np.all(np.isfinite(P)):
        raise MismatchError(f"transfer: a covariance of shape {P.shape}, expected {(n, n)}")
    sym = 0.5 * (P + P.T)
    return np.asarray(sym + MIN_VARIANCE * np.eye(n))


def _block_diag(blocks: Sequence[np.ndarray]) -> np.ndarray:
    n = sum(b.shape[0] for b in blocks)
    out = np.zeros((n, n))
    i = 0
    for b in blocks:
        m = b.shape[0]
        out[i:i + m, i:i + m] = b
        i += m
    return out


def _cancel(nominal: np.ndarray, D: np.ndarray, G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The correction cancelling ``(G - 1) N + D`` through ``G``, and the error left (zero
    where ``|G|`` is not negligible)."""
    rhs = (G - 1.0) * nominal + D
    tiny = np.abs(G) < 1e-9
    C = np.where(tiny, 0.0, -rhs / np.where(tiny, 1.0, G))
    C[0] = C[0].real
    return C, rhs + G * C


def transfer_harmonics(learned: Sequence[Learned], response: Response, omega: float
                       ) -> TransferResult:
    r"""Corrections at fundamental ``omega`` from corrections learned at other speeds.

    ``C_k(w) = -((G(jkw) - 1) N_k + hat D_k(w)) / G(jkw)`` with ``hat D_k(w)`` of
    :func:`fit_disturbance` and the nominal of the first learned corrections.

    Raises
    ------
    MismatchError, ModelError
        As :func:`fit_disturbance`; a response that is not finite.
    """
    items = list(learned)
    fit = fit_disturbance(items, response, omega)
    order = items[0].order
    G = _gains(response, omega, order)
    C, left = _cancel(_padded(items[0].nominal, order), fit.estimate, G)
    return TransferResult(omega=float(abs(omega)), correction=C, predicted=left,
                          covariance=fit.covariance, disturbance=fit)


def pool_fleet(vehicles: Sequence[Learned], response: Response) -> TransferResult:
    r"""The pooled correction of vehicles of one type on one path at one speed, and the prior
    covariance of a new vehicle's error (module docstring).

    Raises
    ------
    MismatchError
        Fewer than two vehicles, other orders, or other speeds.
    """
    items = list(vehicles)
    if len(items) < 2:
        raise MismatchError("fleet: at least two vehicles' corrections are needed for a spread")
    if len(distinct_speeds([it.omega for it in items])) > 1:
        raise MismatchError("fleet: the vehicles' corrections are at different speeds "
                            f"({', '.join(f'{it.omega:.4g}' for it in items)} rad/s)")
    order = items[0].order
    if any(it.order != order for it in items):
        raise MismatchError("fleet: corrections of different orders")
    omega = float(np.mean([abs(it.omega) for it in items]))
    per = np.array([disturbance(it, response) for it in items]).reshape(len(items), order + 1, 3)
    n = len(items)
    mean = per.mean(axis=0)
    mean[0] = mean[0].real
    covs, spreads = [], []
    for k in range(order + 1):
        vecs = np.array([_harmonic_vector(per[i], k) for i in range(n)])
        spread = np.cov(vecs, rowvar=False, ddof=1) * (1.0 + 1.0 / n)
        own = np.mean([np.asarray(it.covariance[k], dtype=np.float64) for it in items], axis=0)
        spreads.append(spread)
        covs.append(spread + own)
    G = _gains(response, omega, order)
    C, left = _cancel(_padded(items[0].nominal, order), mean, G)
    fit = DisturbanceFit(estimate=mean, covariance=covs, degree=0, speeds=1, chi2_reduced=None,
                         p_value=None, per_speed=per)
    return TransferResult(omega=omega, correction=C, predicted=left, covariance=covs,
                          disturbance=fit, spread=spreads)


def phase_shift(reference: np.ndarray, other: np.ndarray, grid: int = 7200
                ) -> tuple[float, float]:
    r"""The phase ``phi`` with ``other(theta) = reference(theta + phi)``, and the RMS misfit.

    Parameters
    ----------
    reference, other : (K + 1, 3) complex arrays
        Nominal harmonics ``N_k`` (row 0 the mean, compared as it is), m.
    grid : int
        Phases tried over a lap before the refinement.

    Returns
    -------
    phi : float
        rad, in [0, 2 pi) (``N^other_k = N^ref_k e^{j k phi}``).
    misfit : float
        RMS over the lap of ``other(theta) - reference(theta + phi)`` (Parseval), m.
    """
    a = np.asarray(reference, dtype=complex)
    b = np.asarray(other, dtype=complex)
    K = max(a.shape[0], b.shape[0])
    A = _padded(a, K - 1)
    B = _padded(b, K - 1)
    k = np.arange(1, K, dtype=np.float64)

    def misfit(phi: np.ndarray) -> np.ndarray:
        # mean square over a lap: |a0 diff|^2 + sum_k |Y_k|^2 / 2, in blocks of phases so
        # memory stays bounded for high orders
        out = np.empty(phi.shape[0])
        block = max(1, 2_000_000 // (3 * max(K - 1, 1)))
        for i in range(0, phi.shape[0], block):
            rot = np.exp(1j * np.outer(phi[i:i + block], k))  # (n, K - 1)
            diff = B[None, 1:, :] - A[None, 1:, :] * rot[:, :, None]
            out[i:i + block] = np.sqrt(np.sum(np.abs(B[0] - A[0]) ** 2)
                                       + 0.5 * np.sum(np.abs(diff) ** 2, axis=(1, 2)))
        return out

    if K <= 1:
        return 0.0, float(misfit(np.zeros(1))[0])
    phis = 2.0 * math.pi * np.arange(grid) / grid
    best = float(phis[int(np.argmin(misfit(phis)))])
    step = 2.0 * math.pi / grid
    for _ in range(4):  # refine on finer grids around the best
        fine = best + np.linspace(-step, step, 41)
        best = float(fine[int(np.argmin(misfit(fine)))])
        step /= 20.0
    return best % (2.0 * math.pi), float(misfit(np.array([best]))[0])


def rotate(Y: np.ndarray, phi: float) -> np.ndarray:
    r"""``Y_k e^{-j k phi}``: harmonics of a series in the phase of ``other`` (``other(theta) =
    reference(theta + phi)``, :func:`phase_shift`) expressed in the reference's phase, so
    ``rotate(N^other, phi) = N^ref``. Row 0 unchanged."""
    y = np.asarray(Y, dtype=complex)
    k = np.arange(y.shape[0], dtype=np.float64)
    return np.asarray(y * np.exp(-1j * k * phi)[:, None])


def rotate_covariance(P: np.ndarray, k: int, phi: float) -> np.ndarray:
    """Covariance of ``[a_k; b_k]`` after :func:`rotate` by ``phi`` (k = 0: unchanged)."""
    M = np.asarray(P, dtype=np.float64)
    if k == 0:
        return M
    p = M.shape[0] // 2
    c, s = math.cos(k * phi), math.sin(k * phi)
    eye = np.eye(p)
    R = np.block([[c * eye, -s * eye], [s * eye, c * eye]])
    return np.asarray(R @ M @ R.T)
