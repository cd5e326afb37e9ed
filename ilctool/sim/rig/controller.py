r"""The flight controller of the simulated rig (50 Hz), as on the real system.

Every control period the controller

1. feeds the motion-capture samples that arrived since the last period to the estimator
   (:mod:`ilctool.sim.rig.estimator`), which predicts the rotating-frame deviation ``x~`` at the
   time the new command will take effect (compensating the loop latency);
2. computes the command of paper Eq. 15 plus the learned feed-forward,

   .. math:: v = \bar v + K \tilde x + \hat v(\theta),

   with ``K`` in the paper's sign (``v~ = K x~``) and ``v_hat`` the active
   :class:`~ilctool.core.types.Corrections` evaluated at the phase of the middle of the hold
   interval (a zero-order hold delays a sinusoid by half its interval; sampling at the middle
   cancels that delay);
3. hands ``v = (a, mu_dot, nu_dot, alpha_dot)`` to the vehicle, which holds it for one period and
   converts it to body rates continuously (:mod:`ilctool.sim.rig.plant`).

The active correction may change at circle boundaries (:class:`CorrectionSchedule`): that is how
one log holds several learning iterations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ilctool.core.types import Corrections
from ilctool.errors import MismatchError, SimulationError
from ilctool.rig.parameters import INPUT_NAMES
from ilctool.sim.rig.estimator import LatencyPredictor, PredictorDesign

__all__ = ["CorrectionSchedule", "CorrectionEvaluator", "Controller"]


class CorrectionEvaluator:
    r"""Fast scalar evaluation of one :class:`Corrections` (plain floats, no allocation).

    ``evaluator(theta)`` returns ``v_hat(theta)`` as a tuple, identical to
    ``corrections.evaluate(theta)``; ``None`` stands for no correction (zeros, iteration 0).
    """

    def __init__(self, corrections: Corrections | None, n_inputs: int = len(INPUT_NAMES)) -> None:
        self.corrections = corrections
        if corrections is None:
            self.iteration = 0
            self._r0: tuple[float, ...] = (0.0,) * n_inputs
            self._terms: tuple[tuple[int, tuple[float, ...], tuple[float, ...]], ...] = ()
            return
        self.iteration = int(corrections.iteration)
        self._r0 = tuple(float(v) for v in corrections.r0)
        self._terms = tuple(
            (k + 1, tuple(float(v) for v in corrections.r[k]),
             tuple(float(v) for v in corrections.s[k]))
            for k in range(corrections.order)
            if np.any(corrections.r[k]) or np.any(corrections.s[k]))

    def __call__(self, theta: float) -> tuple[float, ...]:
        out = list(self._r0)
        for k, rk, sk in self._terms:
            c, s = math.cos(k * theta), math.sin(k * theta)
            for j in range(len(out)):
                out[j] += rk[j] * c + sk[j] * s
        return tuple(out)


@dataclass(frozen=True)
class CorrectionSchedule:
    """Which corrections are active from which circle on.

    Attributes
    ----------
    entries : tuple of (int, Corrections or None)
        ``(start_circle, corrections)`` pairs with strictly increasing start circles, the first
        at circle 0. Circle ``c`` begins at ``t = c * 2 pi / |Omega|`` (phase ``2 pi c``).
    """

    entries: tuple[tuple[int, Corrections | None], ...]

    def __post_init__(self) -> None:
        entries = tuple((int(c), corr) for c, corr in self.entries)
        if not entries:
            entries = ((0, None),)
        starts = [c for c, _ in entries]
        if starts[0] != 0:
            entries = ((0, None),) + entries
            starts = [0] + starts
        if any(b <= a for a, b in zip(starts, starts[1:], strict=False)):
            raise SimulationError(
                f"corrections schedule: start circles must increase from 0, got {starts}")
        for _, corr in entries:
            if corr is not None and not isinstance(corr, Corrections):
                raise SimulationError(
                    f"corrections schedule: expected Corrections, got {type(corr).__name__}")
        object.__setattr__(self, "entries", entries)

    @classmethod
    def of(cls, corrections: Corrections | None | Sequence[tuple[int, Corrections | None]]
           | CorrectionSchedule) -> CorrectionSchedule:
        """A schedule from one :class:`Corrections` (or ``None``) or a list of pairs."""
        if corrections is None or isinstance(corrections, Corrections):
            return cls(((0, corrections),))
        if isinstance(corrections, CorrectionSchedule):
            return corrections
        return cls(tuple(corrections))

    def check(self, omega: float, inputs: Sequence[str] = INPUT_NAMES) -> None:
        """Raise :class:`MismatchError` if a correction does not fit the circle or the inputs."""
        for start, corr in self.entries:
            if corr is None:
                continue
            if tuple(corr.inputs) != tuple(inputs):
                raise MismatchError(
                    f"corrections (from circle {start}) have inputs {list(corr.inputs)}, the rig "
                    f"takes {list(inputs)}")
            if not math.isclose(corr.omega, omega, rel_tol=1e-6, abs_tol=1e-9):
                raise MismatchError(
                    f"corrections (from circle {start}) are for omega {corr.omega:.6g} rad/s, the "
                    f"simulated circle has {omega:.6g} rad/s")

    def starts(self) -> tuple[int, ...]:
        return tuple(c for c, _ in self.entries)


class Controller:
    """The 50 Hz controller: estimator, LQR feedback and learned feed-forward.

    Parameters
    ----------
    K : (4, 13) array
        Feedback gain in the paper's sign, ``v~ = K x~``.
    x_bar, v_bar : arrays (13,), (4,)
        Nominal state and input (absolute values).
    design : PredictorDesign
        The estimator.
    schedule : CorrectionSchedule
    omega : float
        Circle rate, rad/s (phase ``theta = omega (t - t0)``).
    period_s : float
        Control period (hold interval), s.

    Attributes
    ----------
    predictor : LatencyPredictor
    """

    def __init__(self, K: np.ndarray, x_bar: np.ndarray, v_bar: np.ndarray,
                 design: PredictorDesign, schedule: CorrectionSchedule, omega: float,
                 period_s: float) -> None:
        self.K = np.array(K, dtype=float)
        self.x_bar = np.array(x_bar, dtype=float)
        self.v_bar = tuple(float(v) for v in v_bar)
        self.predictor = LatencyPredictor(design)
        n = design.n_states
        self._n = n
        # the estimator's product extended by the feedback rows K x_pred
        self._advance = np.vstack((design.advance, self.K @ design.advance[n:]))
        self.omega = float(omega)
        self.period_s = float(period_s)
        self.circle_s = 2.0 * math.pi / abs(self.omega)
        self._starts = schedule.starts()
        self._evaluators = [CorrectionEvaluator(c, len(self.v_bar)) for _, c in schedule.entries]

    def evaluator_at(self, t_s: float) -> CorrectionEvaluator:
        """The correction active for a hold interval starting at ``t_s``."""
        circle = math.floor(t_s / self.circle_s + 1e-9)
        idx = 0
        for i, start in enumerate(self._starts):
            if circle >= start:
                idx = i
        return self._evaluators[idx]

    def feedforward(self, t_apply_s: float) -> tuple[tuple[float, ...], tuple[float, ...], int]:
        """Command without feedback (``v_bar + v_hat``) for the interval from ``t_apply_s``.

        Returns ``(v, v_hat, iteration)``.
        """
        ev = self.evaluator_at(t_apply_s)
        vh = ev(self.omega * (t_apply_s + 0.5 * self.period_s))
        return tuple(a + b for a, b in zip(self.v_bar, vh, strict=True)), vh, ev.iteration

    def command(self, t_apply_s: float, past_inputs: np.ndarray,
                measurements: np.ndarray | Sequence[Sequence[float]],
                future_inputs: np.ndarray
                ) -> tuple[tuple[float, ...], np.ndarray, tuple[float, ...], int]:
        """One control period.

        Parameters
        ----------
        t_apply_s : float
            Time from which the new command is held, s.
        past_inputs : (m, 4) array
            Input deviations ``v - v_bar`` over the sample intervals the new measurements close.
        measurements : (m, 8) array or sequence of m sequences of 8 floats
            New rotating-frame measurement deviations ``y~`` (oldest first).
        future_inputs : (d, 4) array
            Input deviations over the latency window, from the newest sample to ``t_apply_s``.

        Returns
        -------
        v : tuple of 4 floats
            The command ``(a, mu_dot, nu_dot, alpha_dot)``.
        x_est : (13,) array
            The predicted deviation ``x~`` at ``t_apply_s``.
        v_hat : tuple of 4 floats
            The feed-forward part.
        iteration : int
            The learning iteration of the active correction.
        """
        pred = self.predictor
        # array methods, not np.ravel: this runs every control period and np.ravel's dispatch
        # cost about as much as the product below
        z = np.concatenate((pred.x, np.asarray(past_inputs, dtype=float).ravel(),
                            np.asarray(measurements, dtype=float).ravel(),
                            np.asarray(future_inputs, dtype=float).ravel()))
        out = self._advance @ z  # [x_new; x_pred; K x_pred]
        n = self._n
        pred.x = out[:n]
        x_est = out[n:2 * n]
        f0, f1, f2, f3 = out[2 * n:].tolist()
        ev = self.evaluator_at(t_apply_s)
        h0, h1, h2, h3 = vh = ev(self.omega * (t_apply_s + 0.5 * self.period_s))
        b0, b1, b2, b3 = self.v_bar
        return (b0 + f0 + h0, b1 + f1 + h1, b2 + f2 + h2, b3 + f3 + h3), x_est, vh, ev.iteration

