r"""The learning law: next correction coefficients from the measured error coefficients.

Per harmonic k (paper Eq. 25), with :math:`e_k = [a_k; b_k]` the measured error coefficients and
:math:`c_k = [s_k; r_k]` the correction coefficients (:math:`e_0 = a_0`, :math:`c_0 = r_0`):

.. math::  c_k^{i} = c_k^{i-1} + \delta_k, \qquad \delta_k = -\gamma\, J_k^{+} e_k^{i-1},

and the model predicts the next error :math:`e_k^{i} = e_k^{i-1} + J_k \delta_k`. For a
right-invertible :math:`J_k` this is :math:`(1-\gamma) e_k^{i-1}` (Eq. 28); for a tall one the
part of the error outside the range of :math:`J_k` is left untouched (Eq. 35); for a wide one the
pseudo-inverse gives the minimum-norm correction. The pseudo-inverse truncates singular values
below ``rcond`` times the largest one, so a rank-deficient or ill-conditioned :math:`J_k` (the
paper: "existence of the inverse is not given") does not blow up the correction.

Update methods are a dispatch table (:data:`METHODS`); each takes the harmonic matrices, the
errors, the previous correction and the options, and returns the changes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.types import (
    OMEGA_RTOL,
    ClosedLoopModel,
    Corrections,
    FourierFit,
    HarmonicModel,
)
from ilctool.errors import CorrectionsError, LimitError, MismatchError

__all__ = [
    "DEFAULT_RCOND",
    "DEFAULT_GAMMA",
    "OMEGA_RTOL",
    "METHODS",
    "HarmonicStep",
    "UpdateResult",
    "check_gamma",
    "check_compatible",
    "check_limits",
    "model_jacobians",
    "DEFAULT_HARD_LIMITS",
    "prediction_warning",
    "pinv_step",
    "law_update",
    "update_from_jacobians",
]

#: Relative singular-value cut-off of the pseudo-inverse (numpy's ``rcond``): singular values
#: below ``DEFAULT_RCOND * sigma_max`` are treated as zero.
DEFAULT_RCOND = 1e-6
#: The paper's learning rate.
DEFAULT_GAMMA = 0.3
#: Hard amplitude limits on the correction v_hat(theta) per rig input channel (thrust in m/s^2,
#: rates in rad/s). An update that would exceed one is refused. Channels not named are unlimited.
#: The paper scenario's converged correction peaks at about 3.5 m/s^2 and 3.3 rad/s: the stiff
#: LQR loop has a small harmonic gain (singular values of J_1 of 0.02-0.14 m per unit input).
DEFAULT_HARD_LIMITS: Mapping[str, float] = {"a": 6.0, "mu_dot": 6.0, "nu_dot": 6.0,
                                             "alpha_dot": 6.0}
#: Measured error this many times larger than predicted (and beyond noise) triggers a warning.
GROWTH_FACTOR = 1.5


@dataclass(frozen=True, eq=False)
class HarmonicStep:
    """What the update did for one harmonic.

    Attributes
    ----------
    k : int
    J : array
        ``J_k`` used (p x m for k = 0, else 2p x 2m).
    error : array
        Measured error coefficients ``e_k`` (p or 2p), units of the outputs.
    delta : array
        Change of the correction coefficients (m or 2m, ``[s; r]`` order).
    predicted : array
        Predicted next error ``e_k + J_k delta``.
    rank : int
        Numerical rank of ``J_k`` at the ``rcond`` used.
    condition : float
        Ratio of largest to smallest singular value of ``J_k`` (inf if singular).
    """

    k: int
    J: np.ndarray
    error: np.ndarray
    delta: np.ndarray
    predicted: np.ndarray
    rank: int
    condition: float


@dataclass(frozen=True, eq=False)
class UpdateResult:
    """New corrections plus the per-harmonic record of the update."""

    corrections: Corrections
    steps: tuple[HarmonicStep, ...]
    info: Mapping[str, Any]


def check_gamma(gamma: float) -> float:
    """Validate the learning rate: ``0 < gamma <= 1``."""
    g = float(gamma)
    if not (0.0 < g <= 1.0):
        raise CorrectionsError(f"gamma must satisfy 0 < gamma <= 1, got {gamma}")
    return g


def pinv_step(J: np.ndarray, e: np.ndarray, gamma: float, rcond: float = DEFAULT_RCOND
              ) -> np.ndarray:
    """``delta = -gamma * pinv(J, rcond) @ e`` (paper Eq. 25)."""
    step: np.ndarray = np.linalg.pinv(J, rcond=rcond) @ np.asarray(e, dtype=float)
    return np.asarray(-check_gamma(gamma) * step)


def _rank_condition(J: np.ndarray, rcond: float) -> tuple[int, float]:
    sv = np.linalg.svd(J, compute_uv=False)
    if sv.size == 0 or sv[0] == 0.0:
        return 0, float("inf")
    rank = int(np.sum(sv > rcond * sv[0]))  # sv holds min(J.shape) values, descending
    return rank, float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


def _pinv_method(Js: Sequence[np.ndarray], errors: Sequence[np.ndarray], gamma: float,
                 previous: Corrections, options: Mapping[str, Any]
                 ) -> tuple[list[np.ndarray], dict[str, Any]]:
    rcond = float(options.get("rcond", DEFAULT_RCOND))
    deltas = [pinv_step(J, e, gamma, rcond) for J, e in zip(Js, errors, strict=True)]
    return deltas, {"rcond": rcond}


UpdateMethod = Callable[
    [Sequence[np.ndarray], Sequence[np.ndarray], float, Corrections, Mapping[str, Any]],
    tuple[list[np.ndarray], dict[str, Any]],
]

def _cvxpy_method(Js: Sequence[np.ndarray], errors: Sequence[np.ndarray], gamma: float,
                  previous: Corrections, options: Mapping[str, Any]
                  ) -> tuple[list[np.ndarray], dict[str, Any]]:
    """The regularised, constrained law of :mod:`ilctool.core.learning.regularized` (imports
    cvxpy)."""
    from ilctool.core.learning.regularized import solve_regularized

    return solve_regularized(Js, errors, gamma, previous, options)


#: Update laws by name. Each returns the per-harmonic changes and a JSON-able info mapping that
#: is written into the corrections file as ``constraints``.
METHODS: dict[str, UpdateMethod] = {"pinv": _pinv_method, "cvxpy": _cvxpy_method}


def _get_method(name: str) -> UpdateMethod:
    try:
        return METHODS[name]
    except KeyError:
        raise CorrectionsError(
            f"unknown update method {name!r}; choose one of: {', '.join(sorted(METHODS))}"
        ) from None


def check_compatible(fit: FourierFit, *, outputs: Sequence[str] | None, inputs: Sequence[str],
                     omega: float, previous: Corrections | None = None,
                     omega_rtol: float = OMEGA_RTOL) -> None:
    """Check that a fit, a model (its names and omega) and previous corrections belong together.

    Raises
    ------
    MismatchError
        Naming exactly what differs: outputs, inputs, order or omega.
    """
    if outputs is not None and tuple(fit.outputs) != tuple(outputs):
        raise MismatchError(f"fit outputs ({', '.join(fit.outputs)}) differ from model outputs "
                            f"({', '.join(outputs)})")
    if np.sign(fit.omega) != np.sign(omega) or abs(fit.omega - omega) > omega_rtol * abs(omega):
        raise MismatchError(f"fit omega {fit.omega:.6g} rad/s differs from model omega "
                            f"{omega:.6g} rad/s (tolerance {omega_rtol:.0%})")
    if previous is None:
        return
    if tuple(previous.inputs) != tuple(inputs):
        raise MismatchError(f"previous corrections inputs ({', '.join(previous.inputs)}) differ "
                            f"from model inputs ({', '.join(inputs)})")
    if previous.order != fit.order:
        raise MismatchError(f"previous corrections have order {previous.order} but the fit has "
                            f"order {fit.order}")
    if (np.sign(previous.omega) != np.sign(omega)
            or abs(previous.omega - omega) > omega_rtol * abs(omega)):
        raise MismatchError(f"previous corrections omega {previous.omega:.6g} rad/s differs "
                            f"from model omega {omega:.6g} rad/s")


def update_from_jacobians(
    fit: FourierFit,
    jacobians: Sequence[np.ndarray],
    *,
    inputs: Sequence[str],
    omega: float,
    previous: Corrections | None = None,
    gamma: float = DEFAULT_GAMMA,
    method: str = "pinv",
    options: Mapping[str, Any] | None = None,
    provenance: Mapping[str, Any] | None = None,
    errors: Sequence[np.ndarray] | None = None,
) -> UpdateResult:
    """Next corrections from a fit and the harmonic matrices ``[J_0, ..., J_N]``.

    Parameters
    ----------
    fit : FourierFit
        Error coefficients of the last iteration (p outputs, order N).
    jacobians : sequence of arrays
        ``J_0`` (p x m) and ``J_k`` (2p x 2m) for k = 1..N.
    inputs : sequence of str
        The m correction channel names.
    omega : float
        rad/s of the model the matrices belong to.
    previous : Corrections, optional
        The correction flown in the last iteration; zero if omitted.
    gamma : float
        Learning rate, 0 < gamma <= 1.
    method : str
        A key of :data:`METHODS`.
    options : mapping
        Method options (``rcond`` for pinv; weights, bounds for cvxpy).
    provenance : mapping
        Recorded in the corrections (sha256 of inputs).
    errors : sequence of arrays, optional
        Error coefficients per harmonic to act on instead of the fit's own (the Kalman
        estimate of :mod:`ilctool.core.learning.kalman`); the prediction is then made from them.
    """
    gamma = check_gamma(gamma)
    opts = dict(options or {})
    solve = _get_method(method)
    N, p, m = fit.order, fit.n_outputs, len(inputs)
    if len(jacobians) < N + 1:
        raise MismatchError(f"model gives {len(jacobians)} harmonic matrices, the fit needs "
                            f"{N + 1} (order {N})")
    Js = [np.asarray(J, dtype=float) for J in jacobians[: N + 1]]
    for k, J in enumerate(Js):
        expected = (p, m) if k == 0 else (2 * p, 2 * m)
        if J.shape != expected:
            raise MismatchError(f"J_{k} has shape {J.shape}, expected {expected} for {p} "
                                f"outputs and {m} inputs")
    if previous is None:
        previous = Corrections.zero(N, omega, inputs)
    # Output names are the model's business (law_update() checks them); J only fixes their count.
    check_compatible(fit, outputs=None, inputs=inputs, omega=omega, previous=previous)

    if errors is None:
        errors = [fit.harmonic_error(k) for k in range(N + 1)]
    else:
        errors = [np.asarray(e, dtype=float) for e in errors]
        if [e.shape for e in errors] != [fit.harmonic_error(k).shape for k in range(N + 1)]:
            raise MismatchError("filtered errors do not match the fit's harmonics")
    deltas, info = solve(Js, errors, gamma, previous, opts)
    rcond = float(opts.get("rcond", DEFAULT_RCOND))
    steps = []
    for k, (J, e, d) in enumerate(zip(Js, errors, deltas, strict=True)):
        rank, cond = _rank_condition(J, rcond)
        steps.append(HarmonicStep(k=k, J=J, error=e, delta=np.asarray(d), predicted=e + J @ d,
                                  rank=rank, condition=cond))

    r0 = previous.r0 + deltas[0]
    s = np.array(previous.s, dtype=float)
    r = np.array(previous.r, dtype=float)
    for k in range(1, N + 1):
        s[k - 1] += deltas[k][:m]
        r[k - 1] += deltas[k][m:]
    predicted = {
        "outputs": list(fit.outputs),
        "a0": steps[0].predicted.tolist(),
        "a": [st.predicted[:p].tolist() for st in steps[1:]],
        "b": [st.predicted[p:].tolist() for st in steps[1:]],
    }
    corrections = Corrections(
        iteration=previous.iteration + 1, order=N, omega=omega, inputs=tuple(inputs),
        r0=r0, r=r, s=s, gamma=gamma, method=method, predicted=predicted,
        constraints={"method": method, **info}, provenance=dict(provenance or {}),
    )
    return UpdateResult(corrections=corrections, steps=tuple(steps), info=info)


def model_jacobians(model: ClosedLoopModel | HarmonicModel, order: int) -> list[np.ndarray]:
    """``[J_0, ..., J_N]`` of a state-space model (Eq. 24) or a harmonic-form model."""
    if isinstance(model, HarmonicModel):
        return model.jacobians(order)
    return harmonic_matrices(model, order)


def law_update(fit: FourierFit, model: ClosedLoopModel | HarmonicModel,
               previous: Corrections | None = None, *, gamma: float = DEFAULT_GAMMA,
               method: str = "pinv", options: Mapping[str, Any] | None = None,
               provenance: Mapping[str, Any] | None = None) -> UpdateResult:
    """The law alone (no monitor, no limits): next corrections from a fit and a closed-loop
    model, state-space or harmonic form (see :func:`update_from_jacobians`).

    One learning step as the commands take it, under the monitor, is
    :func:`ilctool.workflows.update.update` (or :meth:`ilctool.Learner.step`).
    """
    if tuple(fit.outputs) != tuple(model.outputs):
        raise MismatchError(f"fit outputs ({', '.join(fit.outputs)}) differ from model outputs "
                            f"({', '.join(model.outputs)})")
    Js = model_jacobians(model, fit.order)
    return update_from_jacobians(fit, Js, inputs=model.inputs, omega=model.omega,
                                 previous=previous, gamma=gamma, method=method,
                                 options=options, provenance=provenance)


def check_limits(corrections: Corrections, limits: Mapping[str, float],
                 n_phase: int = 720) -> dict[str, float]:
    """Peak of ``|v_hat(theta)|`` per channel; :class:`LimitError` if one exceeds its limit.

    The peak is evaluated on ``n_phase`` phases over one period. Returns the peaks by name.
    """
    theta = 2 * np.pi * np.arange(n_phase) / n_phase
    peaks = np.max(np.abs(corrections.evaluate(theta)), axis=0)
    result = {name: float(v) for name, v in zip(corrections.inputs, peaks, strict=True)}
    over = [f"{name} peak {result[name]:.4g} > limit {float(limits[name]):.4g}"
            for name in corrections.inputs if name in limits and result[name] > limits[name]]
    if over:
        raise LimitError("refusing the update, the correction would exceed hard limits: "
                         + "; ".join(over) + " (lower --gamma, use --method cvxpy with --bound, "
                         "or raise --limit)")
    return result


def prediction_warning(fit: FourierFit, previous: Corrections | None) -> str | None:
    """A warning when the measured error grew against what the last update predicted.

    Compares the norm of all measured error coefficients with the norm the previous corrections
    predicted for them; more than :data:`GROWTH_FACTOR` times larger, and larger than the
    prediction by more than three standard errors, suggests divergence or model mismatch.
    """
    if previous is None or not previous.predicted:
        return None
    pred = previous.predicted
    if tuple(pred.get("outputs", ())) != tuple(fit.outputs) or len(pred["a"]) != fit.order:
        return None
    predicted = np.concatenate([np.asarray(pred["a0"], float), np.ravel(pred["a"]),
                                np.ravel(pred["b"])])
    se = np.linalg.norm(np.concatenate([fit.a0_se, np.ravel(fit.a_se), np.ravel(fit.b_se)]))
    now, then = fit.norm(), float(np.linalg.norm(predicted))
    if now > GROWTH_FACTOR * then and now - then > 3 * se:
        return (f"measured error {now:.4g} is {now / max(then, 1e-300):.1f}x the {then:.4g} "
                f"predicted by iteration {previous.iteration}: divergence or model mismatch; "
                "consider a smaller --gamma")
    return None


#: Old names, kept for one release.
_DEPRECATED: dict[str, str | tuple[str, str]] = {"update": "law_update"}
__getattr__ = deprecated_names(__name__, globals(), _DEPRECATED)
