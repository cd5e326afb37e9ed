r"""The supervised update: a learning law under the convergence monitor.

One call per iteration (:func:`supervised_update`), on plain values, in three parts:

- the explicit filter state of the flight (:class:`FlightState`): what it measured, the noise
  pooled over the flights so far and the prior (prediction, covariance, step scale) the flown
  corrections carry;
- the monitor's decision (:mod:`ilctool.core.learning.monitor`): its verdict on the flight
  against what the previous update predicted and, after a divergence with
  ``on_divergence="rollback"``, the best corrections flown so far;
- the law (:func:`law_for`): ``fixed`` (``-gamma J^+ y`` on the measurement) or ``kalman``
  (``--gamma auto``: ``-gamma J^+ x^+`` on the filtered estimate of
  :mod:`ilctool.core.learning.kalman`, which also learns the error of the model's ``J_k``), and
  the filter state it carries on.

What the next update needs (prediction, filter state, the monitor's record) goes into the
corrections. Pure numerics: no files; the history of flown corrections is passed in as
:class:`~ilctool.core.learning.monitor.Candidate` values.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ilctool.core.learning.kalman import (
    DEFAULT_PROCESS_NOISE,
    MIN_SE,
    correct,
    correct_joint,
    corrected_jacobian,
    inflate,
    jacobian_basis,
    measurement_covariance,
    model_covariance,
    model_digest,
    parameter_covariance,
    pooled_covariance,
    predict_joint,
    predicted_covariance,
    rescaled_covariance,
)
from ilctool.core.learning.monitor import (
    DEFAULT_ALPHA,
    ROLLBACK_STEP_FACTOR,
    Assessment,
    Candidate,
    assess,
    choose_rollback,
    harmonics_record,
    noise_pool,
    record_harmonics,
)
from ilctool.core.learning.pinv import METHODS, check_gamma, update_from_jacobians
from ilctool.core.types import Corrections, FilterState
from ilctool.errors import CorrectionsError, SolverError

__all__ = [
    "DEFAULT_MODEL_DRIFT",
    "DEFAULT_MODEL_UNCERTAINTY",
    "LAWS",
    "ON_DIVERGENCE",
    "FlightState",
    "LawSettings",
    "SupervisedResult",
    "law_for",
    "prior_of",
    "supervised_update",
]

#: Relative uncertainty assumed for every model's J_k entries (see :func:`supervised_update`):
#: the simulated rig's J_1 differs from its 13-state model's by 25-75 % (wind drag, pendulum
#: length, rate lag), and from one identified about another operating point by about 25 %.
DEFAULT_MODEL_UNCERTAINTY = 0.25
#: Drift per iteration of the error of the model's J_k that the learned correction follows,
#: as a fraction of its prior standard deviation (the rig is nonlinear: J_k about the
#: corrections being flown changes as they converge; on the bundled rig J_1 at zero
#: corrections and at the converged ones differ by half). Measured on the bundled rig: 0.8
#: (0.2 |J| with the default model uncertainty) better than 0 and 0.4 (and without the fresh
#: term of ``model_uncertainty`` a seed in six diverged or crashed).
DEFAULT_MODEL_DRIFT = 0.8

#: Learning laws: ``fixed`` acts on the measured error with a fixed gamma (paper Eq. 25);
#: ``kalman`` acts on the Kalman estimate of the repeatable error (``--gamma auto``).
LAWS = ("fixed", "kalman")
#: What the monitor does with a flight whose error grew against the prediction.
ON_DIVERGENCE = ("warn", "rollback")


@dataclass(frozen=True)
class LawSettings:
    """How the next corrections are computed: the learning law, its method and the monitor.

    Parameters
    ----------
    gamma : float
        Learning rate, 0 < gamma <= 1 (with ``law="kalman"`` the rate on the estimate; 1 is
        what ``--gamma auto`` uses).
    law : {"fixed", "kalman"}
        ``fixed``: gamma on the measured error (paper Eq. 25); ``kalman``: gamma on the Kalman
        estimate of the repeatable error (:data:`LAWS`).
    method : {"pinv", "cvxpy"}
        The paper's pseudo-inverse or the cvxpy-regularised, constrained law
        (:data:`ilctool.core.learning.pinv.METHODS`).
    method_options : mapping
        Of the method: ``rcond``; ``lambda``, ``smoothness``, ``bounds``, ``trust_region``,
        ``output_weights`` for cvxpy.
    process_noise : float or None
        q of the Kalman law, m per iteration; default that of the previous corrections, else
        :data:`~ilctool.core.learning.kalman.DEFAULT_PROCESS_NOISE`.
    model_uncertainty : float
        rho, relative standard error assumed for every entry of ``J_k`` on top of the
        model's own standard errors (:func:`supervised_update`).
    alpha : float
        False-alarm probability of the monitor.
    on_divergence : {"warn", "rollback"}
    learn_model : bool
        With the ``kalman`` law, also learn the error of the model's ``J_k``.
    model_drift : float or None
        How fast that learned correction may change (default :data:`DEFAULT_MODEL_DRIFT`).

    Raises
    ------
    TypeError
        ``gamma`` is not a number, ``method_options`` not a mapping.
    CorrectionsError
        A value outside its range or choices (a ``ValueError``).
    """

    gamma: float = 1.0
    law: str = "fixed"
    method: str = "pinv"
    method_options: Mapping[str, Any] = field(default_factory=dict)
    process_noise: float | None = None
    model_uncertainty: float = DEFAULT_MODEL_UNCERTAINTY
    alpha: float = DEFAULT_ALPHA
    on_divergence: str = "warn"
    learn_model: bool = True
    model_drift: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.gamma, bool) or not isinstance(self.gamma, int | float | np.floating):
            raise TypeError(f"gamma must be a number, got {type(self.gamma).__name__}")
        check_gamma(self.gamma)
        choices = (("law", self.law, LAWS), ("method", self.method, tuple(METHODS)),
                   ("on_divergence", self.on_divergence, ON_DIVERGENCE))
        for name, value, allowed in choices:
            if value not in allowed:
                raise CorrectionsError(f"{name} must be one of {', '.join(allowed)}, "
                                       f"got {value!r}")
        if not isinstance(self.method_options, Mapping):
            raise TypeError("method_options must be a mapping")

    @classmethod
    def from_gamma(cls, gamma: float | str, **options: Any) -> LawSettings:
        """Settings from a gamma as the command line takes it: a number (the fixed law), or
        ``"auto"`` (the Kalman law at gamma 1)."""
        if isinstance(gamma, str):
            if gamma.strip().lower() != "auto":
                raise CorrectionsError(f"gamma must be a number in (0, 1] or 'auto', "
                                       f"got {gamma!r}")
            return cls(gamma=1.0, law="kalman", **options)
        return cls(gamma=gamma, **options)


@dataclass(frozen=True, eq=False)
class SupervisedResult:
    """A monitored update.

    Attributes
    ----------
    corrections : Corrections
        What to write: a new step, or (``action == "rollback"``) the best corrections so far.
    assessment : Assessment
        The monitor's verdict on the flight the fit measured.
    action : str
        ``step`` (normal update), ``adapt`` (Kalman prior widened after an inconsistency) or
        ``rollback``.
    update : UpdateResult or None
        The update law's record (None on a rollback).
    rollback_to : Candidate or None
    estimates : list of HarmonicPosterior
        The filter's posterior per harmonic for the flown corrections.
    """

    corrections: Corrections
    assessment: Assessment
    action: str
    update: Any
    rollback_to: Candidate | None
    estimates: list[Any]

    def note(self) -> str | None:
        """A note when the model differs from the one the flown corrections' learned model
        correction belongs to (it starts again from zero), else None."""
        if not self.corrections.monitor.get("model_changed"):
            return None
        return ("the model differs from the one the Kalman law learned its correction of J "
                "with (previous corrections): that correction starts again from zero")

    def message(self) -> str | None:
        """What the user should be told (None when the flight was as predicted)."""
        text = self.assessment.message(self.corrections.iteration - 1)
        if text is None:
            return None
        if self.action == "rollback" and self.rollback_to is not None:
            ref = self.rollback_to.reference.get("file") or "corrections"
            text += (f"; rolled back to {ref} (iteration {self.rollback_to.corrections.iteration},"
                     f" measured {self.rollback_to.measured_norm:.4g} m), step scale now "
                     f"{self.corrections.filter.step_scale if self.corrections.filter else 1:g}")
        elif self.action == "adapt":
            text += "; the Kalman estimate follows this measurement where it moved"
        else:
            text += ("; consider --on-divergence rollback or a smaller --gamma"
                     if self.corrections.constraints.get("law") == "fixed" else "")
        return text


def prior_of(previous: Corrections | None, fit: Any,
             process_noise: float) -> tuple[list[np.ndarray], list[np.ndarray]] | None:
    """Predicted error per harmonic and its covariance from the flown corrections.

    Files written without a filter state (older ones, or fixed-gamma updates before this
    module) still carry ``predicted``; their covariance is taken as that of the new fit plus
    the process noise (the prediction came from a measurement of the same rig).
    """
    if previous is None or not previous.predicted:
        return None
    pred = previous.predicted
    if tuple(pred.get("outputs", ())) != tuple(fit.outputs) or len(pred["a"]) != fit.order:
        return None
    x = record_harmonics(pred, fit.order)
    if previous.filter is not None:
        P = [np.asarray(c, dtype=float) for c in previous.filter.covariance]
        if [c.shape for c in P] == [(v.size, v.size) for v in x]:
            return x, P
    P = [measurement_covariance(fit, k) + process_noise**2 * np.eye(v.size)
         for k, v in enumerate(x)]
    return x, P


def _entry_se(J: np.ndarray, J_se: np.ndarray | None, rho: float) -> np.ndarray:
    """Standard error of each entry of J: the model's own and rho |J|, combined."""
    var = (rho * np.asarray(J, dtype=float)) ** 2
    if J_se is not None:
        var = var + np.asarray(J_se, dtype=float) ** 2
    return np.asarray(np.sqrt(var))


def _block_diag(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    n, m = len(A), len(B)
    out = np.zeros((n + m, n + m))
    out[:n, :n] = A
    out[n:, n:] = B
    return out


def _theta(e: Any) -> np.ndarray:
    if e.parameters is None:
        raise ValueError("estimate without model parameters")
    return np.asarray(e.parameters, dtype=float)


def _joint(e: Any) -> np.ndarray:
    if e.joint_covariance is None:
        raise ValueError("estimate without a joint covariance")
    return np.asarray(e.joint_covariance, dtype=float)


def _joint_prior(previous: Corrections | None, x_minus: Sequence[np.ndarray],
                 P_minus: Sequence[np.ndarray], bases: Sequence[np.ndarray],
                 theta_cov: Sequence[np.ndarray], pool_prev: Sequence[np.ndarray] | None,
                 R: Sequence[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Prior ``(z, P_z)`` of the joint state per harmonic: the model correction and its
    covariance from ``previous``'s filter when it carries them for this model's basis (the
    error block replaced by ``P_minus``, already re-expressed for the pooled noise and
    widened; the cross-covariance re-expressed alike), else zero with ``theta_cov``."""
    filt = previous.filter if previous is not None else None
    out = []
    for k, (x, P, B, T) in enumerate(zip(x_minus, P_minus, bases, theta_cov, strict=True)):
        n, nt = len(x), len(B)
        th, PJ = None, None
        if filt is not None and filt.parameters is not None and filt.joint_covariance \
                is not None and len(filt.parameters) == len(x_minus):
            th, PJ = filt.parameters[k], filt.joint_covariance[k]
        if th is None or PJ is None or th.shape != (nt,) or PJ.shape != (n + nt, n + nt):
            out.append((np.concatenate([x, np.zeros(nt)]), _block_diag(P, T)))
            continue
        Pz = np.array(PJ, dtype=float)
        if pool_prev is not None:
            d = np.sqrt(np.maximum(np.diag(R[k]), MIN_SE**2)
                        / np.maximum(np.diag(pool_prev[k]), MIN_SE**2))
            Pz[:n, n:] *= d[:, None]
            Pz[n:, :n] *= d[None, :]
        Pz[:n, :n] = P
        out.append((np.concatenate([x, th]), 0.5 * (Pz + Pz.T)))
    return out


def _finite(corr: Corrections) -> None:
    """Refuse a result that is not finite (one line): inputs that hold values too large to
    compute with (a fit, or a filter state carried by the previous corrections) overflow."""
    def numbers(value: Any) -> list[float]:
        if isinstance(value, Mapping):
            return [x for v in value.values() for x in numbers(v)]
        if isinstance(value, (list, tuple)):
            return [x for v in value for x in numbers(v)]
        if isinstance(value, np.ndarray):
            return list(value.astype(float).ravel().tolist())
        return [float(value)] if isinstance(value, (int, float)) else []

    arrays = [corr.r0, corr.r, corr.s, *(numbers(x) for x in (corr.predicted, corr.monitor))]
    if corr.filter is not None:
        arrays += [*corr.filter.covariance, *(corr.filter.parameters or ()),
                   *(corr.filter.joint_covariance or ())]
    if not all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays):
        raise SolverError("the update is not finite: the fit or the previous corrections' "
                          "filter state hold values too large to compute with")


@dataclass(frozen=True, eq=False)
class FlightState:
    """The explicit filter state a step starts from: the flown corrections, what the flight
    measured and the prior the flown corrections carry, re-expressed for this flight.

    Attributes
    ----------
    flown : Corrections
        The corrections the flight flew (zero for the first).
    process_noise, step_scale : float
        q of the Kalman law, m per iteration; the step scale (halved by rollbacks).
    measured : list of arrays
        The measured error coefficients ``y_k`` per harmonic, m.
    noise : list of arrays
        This flight's measurement covariance ``R_k`` (its own standard errors), m^2.
    pooled : list of arrays
        The measurement covariance pooled over the flights so far (what the filter weighs
        the flight by); ``pooled_flights`` of them, ``pooled_before`` the pool of the flights
        before (None: none).
    prior : (list, list) or None
        Predicted error ``x^-_k`` and its covariance ``P^-_k`` (None: no prediction).
    estimated_before : float or None
        Norm of the error estimated for the flight before, m.
    """

    flown: Corrections
    process_noise: float
    step_scale: float
    measured: list[np.ndarray]
    noise: list[np.ndarray]
    pooled: list[np.ndarray]
    pooled_before: list[np.ndarray] | None
    pooled_flights: int
    prior: tuple[list[np.ndarray], list[np.ndarray]] | None
    estimated_before: float | None

    @classmethod
    def of(cls, fit: Any, previous: Corrections | None, settings: LawSettings,
           inputs: Sequence[str], omega: float) -> FlightState:
        """The state of a flight of ``fit`` that flew ``previous``."""
        N = fit.order
        filt = previous.filter if previous is not None else None
        q = (settings.process_noise if settings.process_noise is not None else
             filt.process_noise if filt is not None else DEFAULT_PROCESS_NOISE)
        scale = filt.step_scale if previous is not None and filt else 1.0
        flown = previous if previous is not None else Corrections.zero(N, omega, inputs)
        measured = [fit.harmonic_error(k) for k in range(N + 1)]
        R_fit = [measurement_covariance(fit, k) for k in range(N + 1)]
        pool_prev, pooled_flights = noise_pool(previous)
        if pool_prev is None or [c.shape for c in pool_prev] != [r.shape for r in R_fit]:
            pool_prev, pooled_flights = None, 0
        R = pooled_covariance(R_fit, pool_prev, pooled_flights)
        prior = prior_of(previous, fit, q)
        if prior is not None and pool_prev is not None:
            prior = (prior[0], [rescaled_covariance(P, old, new)
                                for P, old, new in zip(prior[1], pool_prev, R, strict=True)])
        before = None
        if previous is not None and "estimate" in previous.monitor:
            est = previous.monitor["estimate"]
            before = float(np.linalg.norm(np.concatenate(
                [np.ravel(est["a0"]), np.ravel(est["a"]), np.ravel(est["b"])])))
        return cls(flown=flown, process_noise=q, step_scale=scale, measured=measured,
                   noise=R_fit, pooled=R, pooled_before=pool_prev,
                   pooled_flights=pooled_flights + 1, prior=prior, estimated_before=before)

    def assess(self, alpha: float) -> Assessment:
        """The monitor's verdict on the flight: judged by its own standard errors (a test
        against this flight's spread, as the verdicts were calibrated), while the filter
        weighs it by the pooled noise."""
        prior = self.prior
        S = None if prior is None else [P + Rk for P, Rk in zip(prior[1], self.noise,
                                                                 strict=True)]
        noise = float(np.sqrt(sum(np.trace(Rk) for Rk in self.noise)))
        return assess(self.measured, None if prior is None else prior[0], S, alpha,
                      self.estimated_before, noise)


class _Law:
    """A learning law over a :class:`FlightState`: the filter's estimates of the repeatable
    error, the ``J_k`` a step takes, and the filter state the corrections carry on. The
    ``fixed`` law acts on the measurement (its estimates are the measurement, ``K = I``); the
    ``kalman`` law (:class:`_KalmanLaw`) on the Kalman estimate."""

    def __init__(self, jacobians: Sequence[np.ndarray], se: list[np.ndarray | None],
                 settings: LawSettings, order: int) -> None:
        self.jacobians = jacobians
        self.used = [np.asarray(J, dtype=float) for J in jacobians[: order + 1]]
        self.se = se
        self.settings = settings

    def record(self, previous: Corrections | None) -> dict[str, Any]:
        """What the monitor's record says of the model (its digest)."""
        return {"model_digest": model_digest(self.used)}

    def estimates(self, state: FlightState, assessment: Assessment,
                  previous: Corrections | None) -> list[Any]:
        return [correct(None, y, R, k)
                for k, (y, R) in enumerate(zip(state.measured, state.pooled, strict=True))]

    def step_jacobians(self, estimates: list[Any]) -> Sequence[np.ndarray]:
        return self.jacobians

    def rollback_filter(self, state: FlightState, target: Candidate,
                        estimates: list[Any]) -> Any:
        """The filter state of a rollback to ``target``: its own, with a halved step."""
        back = tuple(predicted_covariance(c, state.process_noise) for c in target.covariance)
        return FilterState(covariance=back, process_noise=state.process_noise,
                           step_scale=state.step_scale * ROLLBACK_STEP_FACTOR)

    def next_filter(self, state: FlightState, estimates: list[Any], result: Any) -> Any:
        """The filter state after a step: the prior of the next flight."""
        rho = self.settings.model_uncertainty
        return FilterState(covariance=tuple(
            predicted_covariance(e.covariance, state.process_noise,
                                 _entry_se(result.steps[k].J, self.se[k], rho),
                                 result.steps[k].delta)
            for k, e in enumerate(estimates)), process_noise=state.process_noise,
            step_scale=state.step_scale)


class _KalmanLaw(_Law):
    """The Kalman law on the model's ``J_k`` as they are (``learn_model=False``)."""

    def estimates(self, state: FlightState, assessment: Assessment,
                  previous: Corrections | None) -> list[Any]:
        if state.prior is None:
            return super().estimates(state, assessment, previous)
        x, P = state.prior
        P_minus = self._widened(state, assessment)
        return [correct((x[k], P_minus[k]), state.measured[k], state.pooled[k], k)
                for k in range(len(x))]

    @staticmethod
    def _widened(state: FlightState, assessment: Assessment) -> list[np.ndarray]:
        """The prior covariance, widened where an inconsistent flight moved."""
        assert state.prior is not None
        x, P = state.prior
        return [inflate(Pk, state.measured[k] - x[k], state.pooled[k])
                if assessment.inconsistent else Pk for k, Pk in enumerate(P)]


class _JointKalmanLaw(_KalmanLaw):
    """The Kalman law that also learns the error of the model's ``J_k`` from the flights
    (:func:`~ilctool.core.learning.kalman.correct_joint`)."""

    def __init__(self, jacobians: Sequence[np.ndarray], se: list[np.ndarray | None],
                 settings: LawSettings, order: int) -> None:
        super().__init__(jacobians, se, settings, order)
        Js = self.used
        self.bases = [jacobian_basis(J, k) for k, J in enumerate(Js)]
        self.theta0 = [parameter_covariance(B, _entry_se(J, se[k], settings.model_uncertainty))
                       for k, (B, J) in enumerate(zip(self.bases, Js, strict=True))]
        drift = (DEFAULT_MODEL_DRIFT if settings.model_drift is None
                 else float(settings.model_drift))
        self.theta_q = [drift**2 * T for T in self.theta0]
        self.model_changed = False
        self._corrected: list[np.ndarray] = []

    def record(self, previous: Corrections | None) -> dict[str, Any]:
        rec = super().record(previous)
        # a correction learned for another model (say, before a new identification) does
        # not apply to this one: it starts again from zero (files without a digest are
        # trusted)
        self.model_changed = previous is not None and previous.monitor.get(
            "model_digest", rec["model_digest"]) != rec["model_digest"]
        return rec

    def estimates(self, state: FlightState, assessment: Assessment,
                  previous: Corrections | None) -> list[Any]:
        if state.prior is None:  # the measurement as it is, the model as the prior says
            return [replace(e, parameters=np.zeros(len(self.bases[k])),
                            joint_covariance=_block_diag(e.covariance, self.theta0[k]))
                    for k, e in enumerate(_Law.estimates(self, state, assessment, previous))]
        zP = _joint_prior(None if self.model_changed else previous, state.prior[0],
                          self._widened(state, assessment), self.bases, self.theta0,
                          state.pooled_before, state.pooled)
        return [correct_joint(zP[k], state.measured[k], state.pooled[k], k)
                for k in range(len(zP))]

    def model_record(self, estimates: list[Any]) -> dict[str, Any]:
        """The learned correction of each J_k, relative to J_k (the monitor's record)."""
        self._corrected = [corrected_jacobian(J, self.bases[k], _theta(estimates[k]))
                           for k, J in enumerate(self.used)]
        rec: dict[str, Any] = {"model_correction": [
            float(np.linalg.norm(Jh - J0)) / max(float(np.linalg.norm(J0)), 1e-300)
            for Jh, J0 in zip(self._corrected, self.jacobians, strict=False)]}
        if self.model_changed:
            rec["model_changed"] = True
        return rec

    def step_jacobians(self, estimates: list[Any]) -> Sequence[np.ndarray]:
        return self._corrected

    def rollback_filter(self, state: FlightState, target: Candidate,
                        estimates: list[Any]) -> Any:
        # what the flights taught about the model stays (the step that diverged is the most
        # informative about it)
        filt = super().rollback_filter(state, target, estimates)
        return replace(filt, parameters=tuple(_theta(e) for e in estimates),
                       joint_covariance=tuple(
                           _block_diag(c, _joint(e)[len(c):, len(c):])
                           for c, e in zip(filt.covariance, estimates, strict=True)))

    def next_filter(self, state: FlightState, estimates: list[Any], result: Any) -> Any:
        q, rho = state.process_noise, self.settings.model_uncertainty
        nxt = [predict_joint(e.estimate, _theta(e), _joint(e), self.jacobians[k], self.bases[k],
                             result.steps[k].delta, q, self.theta_q[k])
               for k, e in enumerate(estimates)]
        # the step's effect is also uncertain afresh each time (the rig is nonlinear: no one
        # J explains a large step), so a large step teaches the persistent part less
        for k, (_, P) in enumerate(nxt):
            n = len(estimates[k].estimate)
            P[:n, :n] += model_covariance(_entry_se(self.jacobians[k], self.se[k], rho),
                                          result.steps[k].delta)
        return FilterState(covariance=tuple(P[:len(e.estimate), :len(e.estimate)]
                                            for (_, P), e in zip(nxt, estimates, strict=True)),
                           process_noise=q, step_scale=state.step_scale,
                           parameters=tuple(_theta(e) for e in estimates),
                           joint_covariance=tuple(P for _, P in nxt))


def law_for(settings: LawSettings, jacobians: Sequence[np.ndarray], order: int,
            jacobian_se: Sequence[np.ndarray | None] | None = None) -> _Law:
    """The law strategy of ``settings`` over the model's ``[J_0, ..., J_N]`` (and their
    standard errors): ``fixed``, ``kalman`` with the model's ``J_k`` as given, or ``kalman``
    learning their error (``learn_model``)."""
    se: list[np.ndarray | None] = (list(jacobian_se) if jacobian_se is not None
                                   else [None] * (order + 1))
    if settings.law != "kalman":
        return _Law(jacobians, se, settings, order)
    if settings.learn_model and len(jacobians[: order + 1]) == order + 1:
        return _JointKalmanLaw(jacobians, se, settings, order)
    return _KalmanLaw(jacobians, se, settings, order)


def _monitor_record(assessment: Assessment, state: FlightState, current: Candidate,
                    settings: LawSettings, outputs: Sequence[str]) -> dict[str, Any]:
    """The monitor's record written into the corrections: the verdict, the law, the estimate
    of the flown corrections' error and the pooled noise (what the next update reads)."""
    return {
        **assessment.as_dict(), "law": settings.law, "alpha": settings.alpha,
        "flown_iteration": state.flown.iteration,
        "estimate": harmonics_record(current.estimate, outputs),
        "estimate_covariance": [np.asarray(c).tolist() for c in current.covariance],
        "noise": {"covariance": [np.asarray(r).tolist() for r in state.pooled],
                  "flights": state.pooled_flights},
    }


@np.errstate(over="ignore", invalid="ignore")   # an overflow is refused by _finite, in one line
def supervised_update(
    fit: Any,
    jacobians: Sequence[np.ndarray],
    *,
    inputs: Sequence[str],
    omega: float,
    previous: Corrections | None = None,
    history: Sequence[Candidate] = (),
    settings: LawSettings | None = None,
    provenance: Mapping[str, Any] | None = None,
    jacobian_se: Sequence[np.ndarray | None] | None = None,
) -> SupervisedResult:
    r"""Monitor the last flight, then update: fixed-gamma or Kalman law, or roll back.

    Three parts: the explicit filter state the flown corrections carry, re-expressed for the
    flight (:class:`FlightState`); the monitor's decision on it (its verdict; a rollback to the
    best corrections so far, :func:`~ilctool.core.learning.monitor.choose_rollback`); the law
    (:func:`law_for`): its estimates, its step (:func:`~ilctool.core.learning.pinv.
    update_from_jacobians` on them) and the filter state it carries on.

    Parameters
    ----------
    fit : FourierFit
        The flight's error coefficients.
    jacobians : sequence of arrays
        ``[J_0, ..., J_N]`` of the model.
    inputs, omega, provenance
        As :func:`ilctool.core.learning.pinv.update_from_jacobians`.
    previous : Corrections or None
        The corrections flown (their ``predicted`` and ``filter`` are the prior).
    history : sequence of Candidate
        Earlier flown corrections with their measurements, oldest first (for a rollback).
    settings : LawSettings, optional
        The law, its method and the monitor (default ``LawSettings()``: the fixed law at
        gamma 1). ``fixed`` steps ``-gamma J^+ y`` on the measurement; ``kalman`` steps
        ``-gamma J^+ x^+`` on the filtered estimate; both are multiplied by the step scale of
        ``previous`` (halved by rollbacks). ``model_uncertainty`` (rho) widens the prediction
        of a step's effect to :math:`\sqrt{J^{se\,2} + (\rho J)^2}` per entry, so a large
        step leaves a wide prior and the next gain near one. ``learn_model``: with the
        ``kalman`` law, also estimate the error of the model's ``J_k`` from the flights
        (:func:`~ilctool.core.learning.kalman.correct_joint`); the estimate travels in the
        corrections file (``filter.parameters``); its covariance grows by ``model_drift**2`` times
        its prior covariance per iteration.
    jacobian_se : sequence of arrays or None
        Standard errors of the entries of each ``J_k`` (identified models), or None.
    """
    s = LawSettings() if settings is None else settings
    if not isinstance(s, LawSettings):
        raise TypeError(f"settings must be LawSettings, got {type(s).__name__}")
    N = fit.order
    state = FlightState.of(fit, previous, s, inputs, omega)
    assessment = state.assess(s.alpha)
    law = law_for(s, jacobians, N, jacobian_se)
    model_rec = law.record(previous)
    estimates = law.estimates(state, assessment, previous)
    current = Candidate(corrections=state.flown, measured_norm=assessment.measured_norm,
                        estimate=[e.estimate for e in estimates],
                        covariance=[e.covariance for e in estimates],
                        reference=dict((provenance or {}).get("previous") or {}))
    record = _monitor_record(assessment, state, current, s, fit.outputs)
    record.update(model_rec)
    if isinstance(law, _JointKalmanLaw):
        record.update(law.model_record(estimates))
    # only history that fits this update (a --history directory may hold other runs' files)
    history = [c for c in history
               if c.corrections.inputs == tuple(inputs) and c.corrections.order == N
               and [np.shape(e) for e in c.estimate] == [m.shape for m in state.measured]]
    target = choose_rollback(assessment, current, history,
                             flown_was_rollback=state.flown.monitor.get("action") == "rollback",
                             on_divergence=s.on_divergence)
    if target is not None:
        t = target.corrections
        record.update(action="rollback", rollback_to={**target.reference,
                                                      "iteration": t.iteration})
        corr = Corrections(
            iteration=state.flown.iteration + 1, order=t.order, omega=t.omega, inputs=t.inputs,
            r0=t.r0, r=t.r, s=t.s, gamma=0.0, method="rollback",
            predicted=harmonics_record(target.estimate, fit.outputs),
            constraints={"method": "rollback", "law": s.law}, provenance=dict(provenance or {}),
            filter=law.rollback_filter(state, target, estimates), monitor=record)
        return SupervisedResult(corr, assessment, "rollback", None, target, estimates)

    action = ("adapt" if s.law == "kalman" and state.prior is not None
              and assessment.inconsistent else "step")
    record["action"] = action
    result = update_from_jacobians(
        fit, law.step_jacobians(estimates), inputs=inputs, omega=omega, previous=previous,
        gamma=s.gamma * state.step_scale, method=s.method, options=dict(s.method_options),
        provenance=provenance, errors=[e.estimate for e in estimates])
    corr = replace(result.corrections,
                   constraints={**result.corrections.constraints, "law": s.law},
                   filter=law.next_filter(state, estimates, result), monitor=record)
    _finite(corr)
    return SupervisedResult(corr, assessment, action, result, None, estimates)
