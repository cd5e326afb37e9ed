r"""LQR feedback for the rig and its closed-loop model (paper Eqs. 13-16).

The controller of the bundled rig is the infinite-horizon LQR of the linearized rotating-frame
dynamics (:mod:`ilctool.rig.linearize`),

.. math::

    \tilde v = K \tilde x \quad\text{minimising}\quad
    \int_0^\infty \tilde x^T Q \tilde x + \tilde v^T R \tilde v \; dt,

with diagonal ``Q`` (13 states) and ``R`` (4 inputs); note the paper's sign convention
``v~ = K x~`` (python-control returns ``u = -K x``; :func:`design_lqr` negates). The closed loop
is ``A_cl = A + B K`` (Eq. 16); :func:`rig_model` packs it as a
:class:`~ilctool.core.types.ClosedLoopModel` whose input matrix is ``B`` (the correction
``v_hat`` enters where ``v~`` does).

The yaw ``alpha`` must be weighted: it is a decoupled integrator (``alpha' = alpha_dot``) that
nothing else observes, so with ``Q[alpha] = 0`` its eigenvalue 0 is neither stabilised nor
penalised and the Riccati equation has no stabilizing solution.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool._version import package_version
from ilctool.core.types import ClosedLoopModel
from ilctool.errors import ModelError
from ilctool.rig.linearize import linearize_analytic, linearize_numeric
from ilctool.rig.parameters import (
    INPUT_NAMES,
    N_INPUTS,
    N_STATES,
    OUTPUT_NAMES,
    STATE_NAMES,
    RigParameters,
    nominal,
)

__all__ = ["LqrWeights", "DEFAULT_Q", "DEFAULT_R", "design_lqr", "rig_gain", "rig_model",
           "output_matrix"]

#: Default state weights (Bryson's rule: 1 / acceptable deviation^2). Positions 0.1 m,
#: velocities 0.5 m/s, yaw 0.5 rad, thrust angles 0.2 rad, pendulum offsets 0.05 m, pendulum
#: rates 0.5 m/s.
DEFAULT_Q: tuple[float, ...] = (100.0, 100.0, 100.0, 4.0, 4.0, 4.0, 4.0, 25.0, 25.0,
                                400.0, 400.0, 4.0, 4.0)
#: Default input weights: thrust 2 m/s^2, thrust-angle rates 0.5 rad/s, yaw rate 1 rad/s.
#: For the default rig this gives closed-loop poles with real parts <= -2 /s, damping >= 0.48,
#: |pole| <= 7.4 /s and, with the 20 ms rate lag, about 40 ms of input-delay margin.
DEFAULT_R: tuple[float, ...] = (0.25, 4.0, 4.0, 1.0)


def _weights(values: Sequence[float], names: tuple[str, ...], what: str,
             positive: bool) -> tuple[float, ...]:
    vals = tuple(float(v) for v in values)
    if len(vals) != len(names):
        raise ModelError(f"lqr: {what} needs {len(names)} weights ({', '.join(names)}), "
                         f"got {len(vals)}")
    for name, v in zip(names, vals, strict=True):
        if not math.isfinite(v) or v < 0 or (positive and v == 0):
            need = "positive" if positive else "non-negative"
            raise ModelError(f"lqr: weight {what}[{name}] must be finite and {need}, got {v}")
    return vals


@dataclass(frozen=True)
class LqrWeights:
    """Diagonal LQR weights in :data:`STATE_NAMES` / :data:`INPUT_NAMES` order.

    Parameters
    ----------
    q : 13 floats
        State weights, 1/(unit of the state)^2, non-negative. ``q[alpha]`` must be positive for
        a stabilizing solution (see module docstring).
    r : 4 floats
        Input weights, 1/(unit of the input)^2, positive.
    """

    q: tuple[float, ...] = DEFAULT_Q
    r: tuple[float, ...] = DEFAULT_R

    def __post_init__(self) -> None:
        object.__setattr__(self, "q", _weights(self.q, STATE_NAMES, "q", positive=False))
        object.__setattr__(self, "r", _weights(self.r, INPUT_NAMES, "r", positive=True))

    def with_overrides(self, q: Mapping[str, float] | None = None,
                       r: Mapping[str, float] | None = None) -> LqrWeights:
        """Copy with some weights replaced by name, e.g. ``with_overrides(q={"alpha": 1.0})``.

        Raises
        ------
        ModelError
            On an unknown name; the message lists the valid ones.
        """
        qs, rs = list(self.q), list(self.r)
        for values, names, target, what in ((q, STATE_NAMES, qs, "state"),
                                            (r, INPUT_NAMES, rs, "input")):
            for name, w in (values or {}).items():
                if name not in names:
                    raise ModelError(f"lqr: unknown {what} {name!r} for a weight; valid: "
                                     f"{', '.join(names)}")
                target[names.index(name)] = w
        return LqrWeights(tuple(qs), tuple(rs))

    @property
    def Q(self) -> np.ndarray:
        """(13, 13) diagonal state weight."""
        return np.diag(self.q)

    @property
    def R(self) -> np.ndarray:
        """(4, 4) diagonal input weight."""
        return np.diag(self.r)

    def as_dict(self) -> dict[str, dict[str, float]]:
        """``{"q": {state: weight}, "r": {input: weight}}`` (JSON-serialisable)."""
        return {"q": dict(zip(STATE_NAMES, self.q, strict=True)),
                "r": dict(zip(INPUT_NAMES, self.r, strict=True))}


_DEFAULT_WEIGHTS = LqrWeights()
_DEFAULT_RIG = RigParameters()


def design_lqr(A: np.ndarray, B: np.ndarray, weights: LqrWeights = _DEFAULT_WEIGHTS) -> np.ndarray:
    """Infinite-horizon LQR gain in the paper's convention ``v~ = K x~``.

    Uses :func:`control.lqr` (which returns ``u = -K x``) and negates its gain.

    Parameters
    ----------
    A : (13, 13) array
    B : (13, 4) array
    weights : LqrWeights

    Returns
    -------
    K : (4, 13) ndarray
        With ``A + B K`` Hurwitz.

    Raises
    ------
    ModelError
        If the Riccati equation has no stabilizing solution (for instance ``q[alpha] = 0``) or
        the closed loop is not Hurwitz.
    """
    import control

    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    if A.shape != (N_STATES, N_STATES) or B.shape != (N_STATES, N_INPUTS):
        raise ModelError(f"lqr: need A (13, 13) and B (13, 4), got {A.shape} and {B.shape}")
    zero = [n for n, w in zip(STATE_NAMES, weights.q, strict=True) if w == 0]
    hint = (f"; zero weight on {', '.join(zero)} (alpha, a decoupled integrator, must be "
            "weighted)") if zero else ""
    try:
        K_pc, _, _ = control.lqr(A, B, weights.Q, weights.R)
    except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
        raise ModelError(f"lqr: no stabilizing Riccati solution ({exc}){hint}") from None
    K = -np.asarray(K_pc, dtype=np.float64)
    poles = np.linalg.eigvals(A + B @ K)
    if not np.all(poles.real < -1e-9):
        raise ModelError(f"lqr: closed loop is not Hurwitz (slowest pole real part "
                         f"{poles.real.max():.3g} 1/s){hint}")
    return K


def output_matrix(outputs: Sequence[str]) -> np.ndarray:
    """(p, 13) matrix selecting the named states as outputs.

    Raises
    ------
    ModelError
        On an empty list, duplicates or an unknown name (the message lists the valid names).
    """
    names = tuple(outputs)
    if not names:
        raise ModelError("model: no outputs given")
    if len(set(names)) != len(names):
        raise ModelError(f"model: duplicate outputs in {list(names)}")
    C = np.zeros((len(names), N_STATES))
    for row, name in enumerate(names):
        if name not in STATE_NAMES:
            raise ModelError(f"model: unknown output {name!r}; valid: {', '.join(STATE_NAMES)}")
        C[row, STATE_NAMES.index(name)] = 1.0
    return C


def _linearize(params: RigParameters, linearization: str) -> tuple[np.ndarray, np.ndarray]:
    if linearization == "analytic":
        return linearize_analytic(params)
    if linearization == "numeric":
        return linearize_numeric(params)
    raise ModelError(f"model: linearization must be 'analytic' or 'numeric', got "
                     f"{linearization!r}")


def rig_gain(params: RigParameters = _DEFAULT_RIG, weights: LqrWeights = _DEFAULT_WEIGHTS,
             linearization: str = "analytic") -> np.ndarray:
    """The LQR gain ``K`` (4, 13) the rig's controller uses: ``v = v_bar + K (x - x_bar)``.

    The same gain :func:`rig_model` puts in the model file, so the simulator and the model agree.
    """
    A, B = _linearize(params, linearization)
    return design_lqr(A, B, weights)


def rig_model(params: RigParameters | None = None, weights: LqrWeights | None = None,
              outputs: Sequence[str] = OUTPUT_NAMES, *, linearization: str = "analytic",
              provenance: Mapping[str, Any] | None = None) -> ClosedLoopModel:
    """Closed-loop model of the bundled rig under its LQR feedback (what ``ilctool model``
    writes).

    Parameters
    ----------
    params : RigParameters, optional
        Rig and circle (default the paper's); ``omega`` of the model is ``params.omega``.
    weights : LqrWeights, optional
        The LQR weights (default the controller the simulator flies).
    outputs : sequence of str
        Any of :data:`STATE_NAMES`; default ``("u", "v", "w")`` (position errors, m).
    linearization : {"analytic", "numeric"}
    provenance : mapping, optional
        Extra provenance entries (e.g. the command line).

    Returns
    -------
    ClosedLoopModel
        ``A_cl = A + B K``, ``B``, ``C``, names, ``A`` and ``K``; ``parameters`` holds the rig
        parameters, the weights and the nominal values (JSON-serialisable).

    Raises
    ------
    TypeError
        ``params`` or ``weights`` of another type.
    ModelError
        On bad outputs, a circle the rig cannot fly, or no stabilizing LQR.

    Examples
    --------
    >>> import ilctool
    >>> model = ilctool.rig_model()
    >>> model.inputs, model.outputs, round(model.omega, 4)
    (('a', 'mu_dot', 'nu_dot', 'alpha_dot'), ('u', 'v', 'w'), 4.1463)
    """
    params = _DEFAULT_RIG if params is None else params
    weights = _DEFAULT_WEIGHTS if weights is None else weights
    if not isinstance(params, RigParameters):
        raise TypeError(f"params must be RigParameters, got {type(params).__name__}")
    if not isinstance(weights, LqrWeights):
        raise TypeError(f"weights must be LqrWeights, got {type(weights).__name__}")
    C = output_matrix(outputs)
    nom = nominal(params)
    A, B = _linearize(params, linearization)
    K = design_lqr(A, B, weights)
    A_cl = A + B @ K
    poles = np.linalg.eigvals(A_cl)
    parameters = {
        "rig": params.as_dict(),
        "lqr": weights.as_dict(),
        "nominal": nom.as_dict(),
        "linearization": linearization,
        "yaw": "alpha is the inertial yaw; nominal alpha = 0, alpha_dot = 0",
        "slowest_pole_real_1_s": float(poles.real.max()),
    }
    prov = {"tool": "ilctool model", "version": package_version()}
    prov.update(dict(provenance or {}))
    return ClosedLoopModel(A_cl=A_cl, B=B, C=C, omega=params.omega, states=STATE_NAMES,
                           inputs=INPUT_NAMES, outputs=tuple(outputs), A=A, K=K,
                           parameters=parameters, provenance=prov)
