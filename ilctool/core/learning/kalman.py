r"""Kalman estimate of the repeatable error across learning iterations, per harmonic.

The fit of iteration i measures, per harmonic k, the error coefficients
:math:`y_k^i` (``a0`` for k = 0, ``[a_k; b_k]`` for k >= 1) with standard errors from the spread
between circles. The measurement is the repeatable error :math:`x_k^i` that the flown correction
leaves plus the non-repeatable part of this flight (noise, turbulence):

.. math::  y_k^i = x_k^i + n_k^i, \qquad n_k^i \sim \mathcal N(0, R_k^i),
           \quad R_k^i = \operatorname{diag}(\mathrm{se}^2).

Between iterations the correction changes by :math:`\delta_k^i`; the model predicts the change
of the repeatable error, and the rig may drift slowly (battery, wind):

.. math::  x_k^{i+1} = x_k^i + J_k \delta_k^i + w_k^i, \qquad
           w_k^i \sim \mathcal N(0, Q_k + \Sigma_k(\delta_k^i)),

with :math:`Q_k = q^2 I` (``process_noise`` q, m per iteration) and, when the model comes with
standard errors of its entries (``J_se``, identified models), the uncertainty of the predicted
change, entries taken independent:
:math:`\Sigma_k(\delta)_{jj} = \sum_l (J^{se}_{k,jl})^2 \delta_l^2`.

One iteration of the filter, prior :math:`(\hat x^-, P^-)` for the flown correction:

.. math::

    S = P^- + R, \qquad K = P^- S^{-1}, \qquad \nu = y - \hat x^-,

    \hat x^+ = \hat x^- + K \nu, \qquad P^+ = (I - K) P^- (I - K)^T + K R K^T

(Joseph form), then the update law acts on :math:`\hat x^+` instead of :math:`y` and the prior
of the next iteration is :math:`\hat x^- = \hat x^+ + J_k \delta_k`,
:math:`P^- = P^+ + Q_k + \Sigma_k(\delta_k)`. Without a prior (the first update, or a reset) the
filter takes the measurement as it is: :math:`\hat x^+ = y, P^+ = R` (``K = I``), so the first
step is that of ``gamma = 1``; as evidence accumulates :math:`K` shrinks towards the running mean
(``q = 0``: :math:`K = 1/(i+1)` for equal noise) or a steady gain set by ``q``. The innovation
:math:`\nu` with its covariance :math:`S` is what :mod:`ilctool.core.learning.monitor` tests.

When the monitor finds the innovation inconsistent with :math:`S` (the rig changed, or the model
predicted the change of the error badly), the prior is widened where it was wrong
(:func:`inflate`): :math:`P^- \leftarrow P^- + \mathrm{diag}(\max(\nu_j^2 - S_{jj}, 0))`, so
:math:`S_{jj} \ge \nu_j^2` and the gain goes to about one on the coefficients that moved, while
the others keep their average.

**Learning the model's error** (:func:`correct_joint`, :func:`predict_joint`). A model's
:math:`J_k` is off the rig's operating point by tens of percent (the 13-state model of the
bundled rig: 25-35 %), a persistent bias the term :math:`\Sigma_k(\delta)` only widens the
prior for, leaving a slow mode that no step size removes. The filter can estimate it: with the
correction :math:`J_k + \Delta J(\theta_k)`, :math:`\Delta J(\theta) = \sum_j \theta_j B_j`
(:func:`jacobian_basis`: the structure of a harmonic response, :math:`G = G_r + j G_i` per
entry, or every entry), the state :math:`z = (x, \theta)` evolves linearly for the known step,

.. math::  x^{i+1} = x^i + (J_k + \Delta J(\theta)) \delta + w, \quad \theta^{i+1} = \theta^i,
           \qquad F = \begin{bmatrix} I & D(\delta) \\ 0 & I \end{bmatrix},
           \quad D(\delta)_{:, j} = B_j \delta,

and the fit measures :math:`H z = x`: an ordinary Kalman filter (no linearisation; the
:math:`\delta` of the step is known when the prior is formed). The prior of :math:`\theta` is
zero with the model's uncertainty (:func:`parameter_covariance` of ``J_se`` and a relative
:math:`\rho`), so the filter learns J where the steps excited it, in proportion to how
informative each step was against the noise (a step small against the fit's standard errors
moves :math:`\theta` by little), and the model stays the prior elsewhere. The innovation
:math:`\nu` is then the residual of the regression :math:`\Delta e = J \Delta c`: it is the
recursive least-squares update of :mod:`ilctool.core.identification.refinement` with the noise of
both fits and the estimate of the error counted correctly.

Pure numerics: arrays in, arrays out; the state travels in the corrections file
(:class:`~ilctool.core.types.FilterState`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.core.types import FourierFit, complex_to_harmonic, harmonic_to_complex

__all__ = [
    "DEFAULT_PROCESS_NOISE",
    "MIN_SE",
    "HarmonicPosterior",
    "corrected_jacobian",
    "correct",
    "correct_joint",
    "inflate",
    "jacobian_basis",
    "measurement_covariance",
    "model_covariance",
    "model_digest",
    "parameter_covariance",
    "predict",
    "predict_joint",
    "pooled_covariance",
    "predicted_covariance",
    "rescaled_covariance",
]

#: Default process noise q: standard deviation of the change of each repeatable error
#: coefficient from one iteration to the next, m. Small against the rig's coefficient standard
#: errors (a few mm; the bundled quad's: about 1 mm), so a steady rig is averaged over many
#: iterations; the monitor widens the filter when the rig changes faster than that. Measured
#: (benchmarks/bench_learning_laws.py, 6 seeds): 0.25 mm gives the quad 1.12x its oracle where
#: 0.5 mm gave 1.15x, the rig unchanged.
DEFAULT_PROCESS_NOISE = 2.5e-4
#: Floor on a coefficient's standard error, m (a noise-free fit has se = 0: keep S invertible).
MIN_SE = 1e-5


@dataclass(frozen=True, eq=False)
class HarmonicPosterior:
    """Result of the measurement update of one harmonic.

    Attributes
    ----------
    k : int
    estimate : array
        Posterior :math:`\\hat x^+` (p for k = 0, else 2p), m.
    covariance : array
        Posterior :math:`P^+`, m^2.
    innovation : array or None
        :math:`\\nu = y - \\hat x^-` (None without a prior).
    innovation_cov : array or None
        :math:`S = P^- + R`.
    gain : array
        Kalman gain K of the error coefficients (identity without a prior).
    parameters : array or None
        Posterior of the model correction :math:`\\hat\\theta^+` (:func:`correct_joint`;
        None for the error-only filter).
    joint_covariance : array or None
        Posterior covariance of :math:`(x, \\theta)` (:func:`correct_joint`), m^2 and
        m^2/unit^2.
    """

    k: int
    estimate: np.ndarray
    covariance: np.ndarray
    innovation: np.ndarray | None
    innovation_cov: np.ndarray | None
    gain: np.ndarray
    parameters: np.ndarray | None = None
    joint_covariance: np.ndarray | None = None


def measurement_covariance(fit: FourierFit, k: int, min_se: float = MIN_SE) -> np.ndarray:
    r"""``R_k``: diagonal covariance of harmonic ``k`` of a fit, m^2.

    The standard errors of a fit of a few circles are themselves uncertain (three circles: two
    degrees of freedom each), and an underestimated one would make the filter and the monitor
    overconfident. For k >= 1 the cosine and sine coefficient of an output see the same noise,
    so their variances are pooled, :math:`R = \mathrm{diag}(\bar s^2, \bar s^2)` with
    :math:`\bar s^2_j = (a^{se\,2}_{kj} + b^{se\,2}_{kj}) / 2`; k = 0 uses ``a0_se``.
    Standard errors are floored at ``min_se``. The order is that of
    :meth:`~ilctool.core.types.FourierFit.harmonic_error`.
    """
    if k == 0:
        var = np.asarray(fit.a0_se, dtype=float) ** 2
    else:
        pooled = 0.5 * (np.asarray(fit.a_se[k - 1]) ** 2 + np.asarray(fit.b_se[k - 1]) ** 2)
        var = np.concatenate([pooled, pooled])
    return np.diag(np.maximum(var, min_se**2))


def pooled_covariance(R: Sequence[np.ndarray], previous: Sequence[np.ndarray] | None,
                      flights: int) -> list[np.ndarray]:
    r"""Measurement covariance pooled over the flights of a learning run, per harmonic.

    The standard errors of one fit of M circles come from M - 1 degrees of freedom per
    coefficient (three circles: two, doubled by pooling cosine and sine), so from flight to
    flight :math:`\hat R` varies by a factor of several even when the noise does not
    (:math:`\chi^2_4 / 4` has a 90 % range of 0.18-2.4), and the Kalman gain
    :math:`K = P (P + \hat R)^{-1}` with it: a flight whose noise happens to look small takes
    most of the weight, one whose noise looks large is ignored (measured on the bundled rig:
    gains jumping between 0.04 and 0.8 where the running mean gives 1/7-1/10). The rig's noise
    (turbulence, motion-capture noise) is the same from one flight to the next, so the best
    estimate of it is the mean over all flights measured so far,

    .. math::  \bar R^{(n+1)} = \frac{n \bar R^{(n)} + \hat R}{n + 1},

    with ``flights`` = n the number of fits pooled in ``previous`` (0 or ``previous`` None: the
    fit's own ``R``). With :math:`\bar R` equal for every flight and no process noise, the
    filter is exactly the running mean of the measurements (gain 1/(i+1)).
    """
    if previous is None or flights <= 0 or [np.shape(p) for p in previous] != [
            np.shape(r) for r in R]:
        return [np.asarray(r, dtype=float).copy() for r in R]
    n = float(flights)
    return [(n * np.asarray(p, dtype=float) + np.asarray(r, dtype=float)) / (n + 1.0)
            for p, r in zip(previous, R, strict=True)]


def rescaled_covariance(P: np.ndarray, R_old: np.ndarray, R_new: np.ndarray) -> np.ndarray:
    r"""A covariance computed with the pooled noise ``R_old``, re-expressed for ``R_new``:
    :math:`D P D` with :math:`D = \mathrm{diag}(\sqrt{R^{new}_{jj} / R^{old}_{jj}})`.

    The pooled :math:`\bar R` is an estimate of one noise level, the same for every flight;
    when a new flight refines it, the prior built from the earlier estimate is scaled as if
    the filter had used the new one from the start. With no process noise and an exact
    model this is exact (the posterior of the running mean is :math:`\bar R / n`), so the gain
    is 1/(i+1) whatever the flights' own standard errors were."""
    d = np.sqrt(np.maximum(np.diag(np.asarray(R_new, dtype=float)), MIN_SE**2)
                / np.maximum(np.diag(np.asarray(R_old, dtype=float)), MIN_SE**2))
    P = np.asarray(P, dtype=float) * np.outer(d, d)
    return np.asarray(0.5 * (P + P.T))


def model_covariance(J_se: np.ndarray, delta: np.ndarray) -> np.ndarray:
    r"""Covariance of :math:`J_k \delta` from independent entry errors of :math:`J_k`:
    :math:`\Sigma_{jj} = \sum_l (J^{se}_{jl} \delta_l)^2`, off-diagonal zero."""
    se = np.asarray(J_se, dtype=float)
    d = np.asarray(delta, dtype=float)
    return np.diag((se**2) @ (d**2))


def model_digest(jacobians: Sequence[np.ndarray], digits: int = 6) -> str:
    r"""Fingerprint of the model whose error :math:`\theta` is learned: sha256 of every
    ``J_k`` (shapes, and entries rounded to ``digits`` significant digits of the ``J_k``'s
    largest entry, so the same model computed on another machine, equal to 1e-15 or so, gives
    the same digest but for an entry that falls on a rounding boundary, which only restarts the
    correction). A learned correction belongs to the model it was learned for: an update with
    another model (a newly identified one) starts it again from zero."""
    import hashlib

    h = hashlib.sha256()
    for J in jacobians:
        arr = np.asarray(J, dtype=float)
        scale = float(np.max(np.abs(arr), initial=0.0))
        q = np.zeros(arr.shape, dtype=np.int64) if scale == 0.0 or not np.isfinite(scale) \
            else np.rint(arr / scale * 10.0**digits).astype(np.int64)
        h.update(repr(arr.shape).encode())
        h.update(f"{scale:.{digits - 1}e}".encode())
        h.update(q.tobytes())
    return h.hexdigest()


def correct(prior: tuple[np.ndarray, np.ndarray] | None, y: np.ndarray, R: np.ndarray,
            k: int = 0) -> HarmonicPosterior:
    r"""Measurement update of one harmonic (see the module docstring).

    Parameters
    ----------
    prior : (x_minus, P_minus) or None
        Predicted repeatable error of the flown correction and its covariance; None: no prior
        (the measurement is taken as it is, ``K = I``).
    y : array
        Measured coefficients (the fit), m.
    R : array
        Their covariance, m^2.
    k : int
        Harmonic number (recorded only).
    """
    y = np.asarray(y, dtype=float)
    R = np.asarray(R, dtype=float)
    n = y.size
    if prior is None:
        return HarmonicPosterior(k=k, estimate=y.copy(), covariance=R.copy(), innovation=None,
                                innovation_cov=None, gain=np.eye(n))
    x_minus = np.asarray(prior[0], dtype=float)
    P_minus = np.asarray(prior[1], dtype=float)
    S = P_minus + R
    # K = P S^-1, via a solve on the symmetric S: K^T = S^-1 P.
    K = np.linalg.solve(S, P_minus).T
    nu = y - x_minus
    x_plus = x_minus + K @ nu
    IK = np.eye(n) - K
    P_plus = IK @ P_minus @ IK.T + K @ R @ K.T
    return HarmonicPosterior(k=k, estimate=x_plus, covariance=0.5 * (P_plus + P_plus.T),
                            innovation=nu, innovation_cov=S, gain=K)


def predicted_covariance(P_plus: np.ndarray, process_noise: float,
                         J_se: np.ndarray | None = None,
                         delta: np.ndarray | None = None) -> np.ndarray:
    r"""Prior covariance of the next iteration: :math:`P^+ + q^2 I + \Sigma(\delta)`.

    The change :math:`\delta` is known exactly once applied, so the error of the estimate
    carries over unchanged. This holds for any law: one acting on the raw measurement predicts
    :math:`y + J\delta` with ``P_plus = R``.
    """
    P = np.asarray(P_plus, dtype=float) + float(process_noise) ** 2 * np.eye(len(P_plus))
    if J_se is not None and delta is not None:
        P = P + model_covariance(J_se, delta)
    return np.asarray(0.5 * (P + P.T))


def inflate(P_minus: np.ndarray, innovation: np.ndarray, R: np.ndarray) -> np.ndarray:
    r"""Widen a prior that an innovation contradicts:
    :math:`P^- + \mathrm{diag}(\max(\nu_j^2 - (P^-_{jj} + R_{jj}), 0))` (see the module
    docstring)."""
    P = np.asarray(P_minus, dtype=float)
    nu = np.asarray(innovation, dtype=float)
    excess = np.maximum(nu**2 - (np.diag(P) + np.diag(np.asarray(R, dtype=float))), 0.0)
    return np.asarray(P + np.diag(excess))


def predict(estimate: np.ndarray, J: np.ndarray, delta: np.ndarray) -> np.ndarray:
    r"""Predicted repeatable error after the correction changes by ``delta``:
    :math:`\hat x^- = \hat x^+ + J \delta`."""
    change: np.ndarray = np.asarray(J, dtype=float) @ np.asarray(delta, dtype=float)
    return np.asarray(np.asarray(estimate, dtype=float) + change)


def jacobian_basis(J: np.ndarray, k: int, structured: bool | None = None) -> np.ndarray:
    r"""Basis :math:`B_j` (n_theta x rows x cols) of the corrections of ``J_k`` to learn.

    For k >= 1 and a ``J_k`` of the structured form of a harmonic response
    (:func:`~ilctool.core.harmonic.complex_to_harmonic`; ``structured`` None: detected), one
    basis matrix for the real and one for the imaginary part of every entry of :math:`G`
    (2 p m parameters: a step then informs the whole response it excites); otherwise (k = 0,
    or a general identified ``J_k``) every entry (rows x cols parameters)."""
    J = np.asarray(J, dtype=float)
    rows, cols = J.shape
    if structured is None:
        structured = (k >= 1 and rows % 2 == 0 and cols % 2 == 0 and bool(np.allclose(
            complex_to_harmonic(harmonic_to_complex(J)), J, rtol=0.0,
            atol=1e-9 * max(float(np.max(np.abs(J), initial=0.0)), 1e-300))))
    if structured and k >= 1:
        p, m = rows // 2, cols // 2
        out = []
        for j in range(p):
            for col in range(m):
                for unit in (1.0, 1j):
                    G = np.zeros((p, m), dtype=complex)
                    G[j, col] = unit
                    out.append(complex_to_harmonic(G))
        return np.array(out)
    basis = np.zeros((rows * cols, rows, cols))
    idx = np.arange(rows * cols)
    basis[idx, idx // cols, idx % cols] = 1.0
    return basis


def parameter_covariance(basis: np.ndarray, entry_se: np.ndarray) -> np.ndarray:
    r"""Prior covariance of :math:`\theta`, diagonal: the variance of :math:`\theta_j` is the
    mean of ``entry_se``:math:`^2` over the entries :math:`B_j` touches (weighted by
    :math:`B_j^2`)."""
    B2 = np.asarray(basis, dtype=float) ** 2
    se2 = np.asarray(entry_se, dtype=float) ** 2
    w = B2.sum(axis=(1, 2))
    var = np.einsum("jab,ab->j", B2, se2) / np.where(w > 0, w, 1.0)
    return np.diag(var)


def corrected_jacobian(J: np.ndarray, basis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    r""":math:`J_k + \Delta J(\theta) = J_k + \sum_j \theta_j B_j`."""
    delta_J: np.ndarray = np.einsum("j,jab->ab", np.asarray(theta, dtype=float),
                                    np.asarray(basis, dtype=float))
    return np.asarray(np.asarray(J, dtype=float) + delta_J)


def correct_joint(prior: tuple[np.ndarray, np.ndarray], y: np.ndarray, R: np.ndarray,
                  k: int = 0) -> HarmonicPosterior:
    r"""Measurement update of the joint state :math:`z = (x, \theta)` of one harmonic.

    ``prior`` is :math:`(\hat z^-, P_z^-)` (n + n_theta); the fit measures
    :math:`y = H z + n`, :math:`H = [I\ 0]`:
    :math:`S = P^-_{xx} + R`, :math:`K = P^-_{z x} S^{-1}`, :math:`\hat z^+ = \hat z^- + K \nu`,
    :math:`P^+ = (I - K H) P^- (I - K H)^T + K R K^T` (Joseph form). The result's ``estimate``,
    ``covariance`` and ``gain`` are those of the error part (as :func:`correct`),
    ``parameters`` and ``joint_covariance`` the rest."""
    y = np.asarray(y, dtype=float)
    R = np.asarray(R, dtype=float)
    z = np.asarray(prior[0], dtype=float)
    P = np.asarray(prior[1], dtype=float)
    n, N = y.size, z.size
    S = P[:n, :n] + R
    K = np.linalg.solve(S, P[:n, :]).T            # N x n, K^T = S^-1 P_xz
    nu = y - z[:n]
    z_plus = z + K @ nu
    IKH = np.eye(N)
    IKH[:, :n] -= K
    P_plus = IKH @ P @ IKH.T + K @ R @ K.T
    P_plus = 0.5 * (P_plus + P_plus.T)
    return HarmonicPosterior(k=k, estimate=z_plus[:n], covariance=P_plus[:n, :n].copy(),
                            innovation=nu, innovation_cov=S, gain=K[:n], parameters=z_plus[n:],
                            joint_covariance=P_plus)


def predict_joint(estimate: np.ndarray, theta: np.ndarray, joint_covariance: np.ndarray,
                  J: np.ndarray, basis: np.ndarray, delta: np.ndarray, process_noise: float,
                  parameter_noise: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    r"""Prior of the next iteration for the joint state (see the module docstring):
    :math:`\hat x^- = \hat x^+ + (J + \Delta J(\hat\theta)) \delta`,
    :math:`P^- = F P^+ F^T + \mathrm{diag}(q^2 I, Q_\theta)` (``parameter_noise``:
    :math:`Q_\theta`, default zero). Returns :math:`(\hat x^-, P_z^-)`; :math:`\theta` is
    carried over."""
    x = np.asarray(estimate, dtype=float)
    n = x.size
    d = np.asarray(delta, dtype=float)
    B = np.asarray(basis, dtype=float)
    D = np.einsum("jab,b->aj", B, d)                # n x n_theta
    F = np.eye(n + B.shape[0])
    F[:n, n:] = D
    P = F @ np.asarray(joint_covariance, dtype=float) @ F.T
    P[:n, :n] += float(process_noise) ** 2 * np.eye(n)
    if parameter_noise is not None:
        P[n:, n:] += np.asarray(parameter_noise, dtype=float)
    x_minus = x + corrected_jacobian(J, B, theta) @ d
    return x_minus, 0.5 * (P + P.T)


__getattr__ = deprecated_names(__name__, globals(), {"HarmonicEstimate": "HarmonicPosterior"})
