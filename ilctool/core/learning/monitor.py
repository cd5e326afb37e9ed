r"""Convergence monitoring: did the last update do what it predicted?

Every update predicts the repeatable error of the next flight, :math:`\hat x^-_k` per harmonic,
with a covariance :math:`P^-_k` (:mod:`ilctool.core.learning.kalman`; written into the corrections
file as ``predicted`` and ``filter``). The next fit measures :math:`y_k` with covariance
:math:`R_k`. If the model is right and the rig unchanged, the innovation :math:`\nu_k = y_k - \hat
x^-_k` is zero-mean with covariance :math:`S_k = P^-_k + R_k`, so its normalised square

.. math::  \chi^2 = \sum_k \nu_k^T S_k^{-1} \nu_k

follows a chi-square law with as many degrees of freedom as coefficients. The monitor calls the
flight *inconsistent* when :math:`\chi^2` exceeds the ``1 - alpha`` quantile (error measured in
units of its standard errors), and *diverged* when, in addition, the measured error is larger
than both the predicted one and the error estimated for the flight before,
:math:`\|y\| > \|\hat x^-\|` and :math:`\|y\| > \|\hat x^+_{prev}\| + g \sqrt{\mathrm{tr} R}`
(:data:`GROWTH_SIGMAS` g; :math:`\sqrt{\mathrm{tr} R}` is the size of the noise on
:math:`\|y\|`): the update made the error grow (a diverging law, a changed rig, a wrong
model). An error that shrinks, only more slowly than predicted (a model that is somewhat off),
is inconsistent but not diverged.

What to do about it (:func:`ilctool.core.learning.supervised.supervised_update` acts on it):

* the Kalman law widens its prior after any inconsistency where the innovation contradicts it
  (:func:`~ilctool.core.learning.kalman.inflate`; the step on those coefficients is then the
  ``gamma = 1`` step), so it follows a changed rig at once; it also learns the error of the
  model's ``J_k`` (:func:`~ilctool.core.learning.kalman.correct_joint`, ``learn_model``), which a
  rollback keeps (the step that diverged is the most informative about the model);
* with ``on_divergence="rollback"`` a divergence makes the update write the best corrections
  flown so far (smallest measured error) instead of a new step, and halves the step scale of
  later updates (:data:`ROLLBACK_STEP_FACTOR`). When the flight was itself a rollback (the best
  corrections re-flown) and still diverged, the rig has changed: there is nothing better to go
  back to, so the update learns from the measurement.

Pure decision logic: no files; the history of flown corrections is passed in as
:class:`Candidate` values.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.core.types import Corrections

__all__ = [
    "DEFAULT_ALPHA",
    "GROWTH_SIGMAS",
    "ON_DIVERGENCE",
    "ROLLBACK_STEP_FACTOR",
    "Assessment",
    "Candidate",
    "assess",
    "candidate_from_record",
    "harmonics_record",
    "noise_pool",
    "chi2_threshold",
    "choose_rollback",
    "record_harmonics",
]

#: False-alarm probability of the chi-square test per update.
DEFAULT_ALPHA = 1e-3
#: What ``--on-divergence`` accepts: only report it, or go back to the best corrections.
ON_DIVERGENCE = ("warn", "rollback")
#: How far (in units of the noise on the norm, sqrt(tr R)) the error must exceed the estimate of
#: the flight before to count as grown.
GROWTH_SIGMAS = 3.0
#: Factor on the step scale after a rollback.
ROLLBACK_STEP_FACTOR = 0.5


def chi2_threshold(dof: int, alpha: float = DEFAULT_ALPHA) -> float:
    """The ``1 - alpha`` quantile of the chi-square law with ``dof`` degrees of freedom."""
    from scipy.stats import chi2

    return float(chi2.ppf(1.0 - alpha, dof))


@dataclass(frozen=True)
class Assessment:
    """The monitor's verdict on one flight.

    Attributes
    ----------
    verdict : str
        ``unchecked`` (no prediction to compare with), ``ok``, ``inconsistent`` (chi-square test
        failed, error not larger than predicted) or ``diverged``.
    statistic : float or None
        :math:`\\chi^2` of the innovations.
    dof : int
        Degrees of freedom (number of coefficients).
    threshold : float
        Quantile the statistic is compared with.
    measured_norm, predicted_norm : float
        Norms of all measured and predicted error coefficients, m (predicted None if unchecked).
    worst_z : float
        Largest innovation of one coefficient in units of its standard deviation
        :math:`\\sqrt{S_{jj}}`.
    """

    verdict: str
    statistic: float | None
    dof: int
    threshold: float
    measured_norm: float
    predicted_norm: float | None
    worst_z: float | None

    @property
    def diverged(self) -> bool:
        return self.verdict == "diverged"

    @property
    def inconsistent(self) -> bool:
        return self.verdict in ("inconsistent", "diverged")

    def as_dict(self) -> dict[str, Any]:
        return {"verdict": self.verdict, "statistic": self.statistic, "dof": self.dof,
                "threshold": self.threshold, "measured_norm": self.measured_norm,
                "predicted_norm": self.predicted_norm, "worst_z": self.worst_z}

    def message(self, iteration: int) -> str | None:
        """One line for the user when the error grew against the prediction, else None (an
        error that shrinks more slowly than predicted is recorded, not reported)."""
        if not self.diverged or self.statistic is None or self.predicted_norm is None:
            return None
        what = "the error grew: divergence, a changed rig or a wrong model"
        return (f"iteration {iteration}: measured error {self.measured_norm:.4g} m against "
                f"{self.predicted_norm:.4g} m predicted, chi2 {self.statistic:.1f} > "
                f"{self.threshold:.1f} ({self.dof} coefficients, worst {self.worst_z:.1f} "
                f"standard errors): {what}")


def assess(measured: Sequence[np.ndarray], predicted: Sequence[np.ndarray] | None,
           innovation_covs: Sequence[np.ndarray] | None,
           alpha: float = DEFAULT_ALPHA, before: float | None = None,
           noise: float = 0.0) -> Assessment:
    r"""Compare measured and predicted error coefficients (see the module docstring).

    Parameters
    ----------
    measured : sequence of arrays
        :math:`y_k` per harmonic, m.
    predicted : sequence of arrays or None
        :math:`\hat x^-_k`; None when the previous update made no prediction.
    innovation_covs : sequence of arrays or None
        :math:`S_k = P^-_k + R_k`, m^2.
    alpha : float
        False-alarm probability, 0 < alpha < 1.
    before : float or None
        Norm of the error estimated for the flight before (None: unknown, only the prediction
        counts).
    noise : float
        :math:`\sqrt{\mathrm{tr} R}`, m: the growth over ``before`` must exceed
        :data:`GROWTH_SIGMAS` times it.
    """
    y = np.concatenate([np.ravel(v) for v in measured])
    now = float(np.linalg.norm(y))
    dof = int(y.size)
    threshold = chi2_threshold(dof, alpha)
    if predicted is None or innovation_covs is None:
        return Assessment("unchecked", None, dof, threshold, now, None, None)
    stat = 0.0
    worst = 0.0
    for yk, xk, Sk in zip(measured, predicted, innovation_covs, strict=True):
        nu = np.asarray(yk, float) - np.asarray(xk, float)
        S = np.asarray(Sk, float)
        stat += float(nu @ np.linalg.solve(S, nu))
        worst = max(worst, float(np.max(np.abs(nu) / np.sqrt(np.diag(S)))))
    then = float(np.linalg.norm(np.concatenate([np.ravel(v) for v in predicted])))
    if stat <= threshold:
        verdict = "ok"
    elif now > then and (before is None or now > before + GROWTH_SIGMAS * noise):
        verdict = "diverged"
    else:
        verdict = "inconsistent"
    return Assessment(verdict, stat, dof, threshold, now, then, worst)


@dataclass(frozen=True, eq=False)
class Candidate:
    """Corrections flown once, with what was measured when flying them.

    Attributes
    ----------
    corrections : Corrections
        What was flown.
    measured_norm : float
        Norm of the error coefficients measured with them, m.
    estimate : sequence of arrays
        Repeatable error estimated for them per harmonic (the filter's posterior), m.
    covariance : sequence of arrays
        Its covariance per harmonic, m^2.
    reference : mapping
        Where they came from (file name, sha256), recorded by a rollback.
    """

    corrections: Corrections
    measured_norm: float
    estimate: Sequence[np.ndarray]
    covariance: Sequence[np.ndarray]
    reference: dict[str, Any]


def _same(a: Corrections, b: Corrections) -> bool:
    return (a.order == b.order and a.inputs == b.inputs and np.array_equal(a.r0, b.r0)
            and np.array_equal(a.r, b.r) and np.array_equal(a.s, b.s))


def choose_rollback(assessment: Assessment, current: Candidate,
                    history: Sequence[Candidate], *, flown_was_rollback: bool,
                    on_divergence: str) -> Candidate | None:
    """The corrections to go back to, or None to keep learning from the measurement.

    Only after a divergence with ``on_divergence == "rollback"``, not right after a rollback
    (then the rig itself has changed), and only to corrections measured better than the
    current ones. The latest measurement of a set of corrections counts (a rollback re-flies
    them, and the re-flight says how good they are now).
    """
    if on_divergence not in ON_DIVERGENCE:
        raise ValueError(f"on_divergence must be one of {ON_DIVERGENCE}, got {on_divergence!r}")
    if on_divergence != "rollback" or not assessment.diverged or flown_was_rollback:
        return None
    latest: list[Candidate] = []
    for cand in [*history, current]:  # oldest first: later measurements replace earlier ones
        latest = [c for c in latest if not _same(c.corrections, cand.corrections)] + [cand]
    best = min(latest, key=lambda c: c.measured_norm)
    if _same(best.corrections, current.corrections):
        return None
    return best


def record_harmonics(record: Any, order: int) -> list[np.ndarray]:
    """Per-harmonic vectors ``[a0, [a_1; b_1], ...]`` of a ``predicted`` or ``estimate``
    record (``a0``, ``a``, ``b`` lists)."""
    a0 = np.asarray(record["a0"], dtype=float)
    a = np.asarray(record["a"], dtype=float).reshape(order, a0.size)
    b = np.asarray(record["b"], dtype=float).reshape(order, a0.size)
    return [a0] + [np.concatenate([a[k], b[k]]) for k in range(order)]


def candidate_from_record(flown: Corrections, record: Any,
                          reference: dict[str, Any]) -> Candidate | None:
    """The :class:`Candidate` a corrections file's ``monitor`` record describes (it measured
    ``flown``, the corrections it was computed from); None if the record lacks an estimate."""
    try:
        est = record["estimate"]
        order = len(est["a"])
        estimate = record_harmonics(est, order)
        cov = [np.asarray(c, dtype=float) for c in record["estimate_covariance"]]
        norm = float(record["measured_norm"])
    except (KeyError, TypeError, ValueError):
        return None
    if order != flown.order or len(cov) != order + 1 or any(
            c.shape != (v.size, v.size) for c, v in zip(cov, estimate, strict=True)):
        return None
    return Candidate(corrections=flown, measured_norm=norm, estimate=estimate, covariance=cov,
                     reference=dict(reference))


def harmonics_record(vectors: Sequence[np.ndarray], outputs: Sequence[str]) -> dict[str, Any]:
    """A ``predicted`` or ``estimate`` record of per-harmonic vectors (the inverse of
    :func:`record_harmonics`)."""
    p = len(outputs)
    return {"outputs": list(outputs), "a0": np.asarray(vectors[0]).tolist(),
            "a": [np.asarray(v)[:p].tolist() for v in vectors[1:]],
            "b": [np.asarray(v)[p:].tolist() for v in vectors[1:]]}


def noise_pool(previous: Corrections | None) -> tuple[list[np.ndarray] | None, int]:
    """The measurement covariance pooled over earlier flights (:func:`~ilctool.core.learning.kalman.
    pooled_covariance`), recorded by the update that wrote ``previous``, and how many flights
    it holds; (None, 0) when there is none (first update, older files)."""
    if previous is None:
        return None, 0
    noise = previous.monitor.get("noise")
    if not isinstance(noise, Mapping):
        return None, 0
    try:
        cov = [np.asarray(c, dtype=float) for c in noise["covariance"]]
        flights = int(noise["flights"])
    except (KeyError, TypeError, ValueError):
        return None, 0
    if flights < 1 or any(c.ndim != 2 or c.shape[0] != c.shape[1] or not np.all(np.isfinite(c))
                          for c in cov):
        return None, 0
    return cov, flights
