"""Honest verdicts: what a fit, a model or an update found questionable, as one-line warnings.

Each function returns the warnings' text (no ``warning:`` prefix); the commands print them as
``warning: ...`` lines on stderr and the workflows write them into the file's ``warnings``
list (:mod:`ilctool.io.files`). Nothing here refuses anything: a warning says what looks
wrong, by how much, and what to do.

- :func:`reference_fit_reasons`, :func:`model_verdict`: a setpoint-offset model whose
  parametric fit does not explain its own measured points (weighted rms, chi-square per
  degree of freedom, parameters at their bounds) is ``verdict: poor``.
- :func:`model_warnings`: an update or a prediction with a poor model, or with a model used
  at frequencies it was not identified at.
- :func:`order_warnings`: error left in significant harmonics above the order corrected.
- :func:`drift_warnings`: error that drifts lap to lap beyond its standard error.
- :func:`closure_warnings`: a reference that does not close at the lap period (a helix).
- :func:`previous_warning`: ``--previous`` for a log that cannot show it flew them.
- :func:`monitor_advice`: what to do after the monitor's verdict.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ilctool.core.fourier import mean_standard_error

__all__ = ["POOR_RMS", "SIGNIFICANT_Z", "DRIFT_SE", "CLOSURE_M", "FREQUENCY_MARGIN",
           "reference_fit_reasons", "model_verdict", "model_warnings", "order_warnings",
           "drift_warnings", "drift_from_samples", "closure_warnings", "previous_warning",
           "monitor_advice", "outcome_warnings", "with_warnings"]

#: Weighted rms above which a parametric fit does not explain its points (1: residuals at
#: their standard errors).
POOR_RMS = 3.0
#: |coefficient| / SE above which a harmonic's error is significant.
SIGNIFICANT_Z = 4.0
#: Smallest harmonic amplitude worth a warning, m (below, a correction would not show).
MIN_AMPLITUDE_M = 0.01
#: A lap-to-lap drift of the mean error beyond this many standard errors is a warning.
DRIFT_SE = 3.0
#: Smallest drift of the mean error over the laps worth a warning, m.
MIN_DRIFT_M = 0.005
#: A reference that moves more than this per lap does not close, m.
CLOSURE_M = 0.01
#: Frequencies within this factor of the measured ones count as identified.
FREQUENCY_MARGIN = 1.25

#: Bounds of :func:`ilctool.core.identification.reference_id.fit_response` (wn, zeta, delay), to
#: tell a parameter the optimiser pushed to a bound.
_BOUNDS = {"wn": (1e-3, 1e4), "zeta": (0.02, 20.0), "delay_s": (0.0, 30.0)}


def reference_fit_reasons(fit: Mapping[str, Any], omegas: Sequence[float]) -> list[str]:
    """Why a parametric fit of ``G`` (``SecondOrderDelay.as_dict()``) does not explain the
    measured points at ``omegas`` (rad/s); empty when it does."""
    reasons: list[str] = []
    rms = float(fit.get("rms", 0.0))
    points = int(fit.get("points", len(omegas)))
    fixed = tuple(fit.get("fixed", ()))
    params = 4 - ("lead" in fixed)
    dof = 2 * points - params
    if rms > POOR_RMS:
        chi = f", chi-square per dof {rms * rms * 2 * points / dof:.1f}" if dof > 0 else ""
        reasons.append(f"weighted rms {rms:.1f} (residuals {rms:.1f}x their standard "
                       f"errors{chi})")
    for name, (lo, hi) in _BOUNDS.items():
        value = fit.get(name)
        if value is None or not math.isfinite(float(value)):
            continue
        v = float(value)
        if (lo > 0 and v <= lo * 1.05) or v >= hi * 0.95:
            reasons.append(f"{name} {v:.3g} at its bound")
    wn = fit.get("wn")
    if omegas and wn is not None and float(wn) > 50.0 * max(omegas):
        reasons.append(f"wn {float(wn):.3g} rad/s is {float(wn) / max(omegas):.0f}x the "
                       f"highest measured frequency ({max(omegas):.3g} rad/s): the data do "
                       "not determine it")
    return reasons


def model_verdict(parameters: Mapping[str, Any]) -> tuple[str, list[str]]:
    """``("poor" | "ok", reasons)`` of a setpoint-offset model's ``parameters``
    (``reference_fit`` per axis and the measured ``points``)."""
    fits = parameters.get("reference_fit") or {}
    points = parameters.get("points") or []
    reasons: list[str] = []
    seen: dict[str, str] = {}
    for axis, fit in fits.items():
        if not isinstance(fit, Mapping) or fit.get("borrowed"):
            continue
        group = ("x", "y") if fit.get("pool") == "horizontal" and axis in ("x", "y") else (axis,)
        omegas = [abs(float(p["omega"])) for p in points
                  if isinstance(p, Mapping) and "omega" in p and p.get("axis") in group]
        why = "; ".join(reference_fit_reasons(fit, omegas))
        if why:
            # x and y share one fit when pooled: say it once
            if why in seen.values():
                continue
            seen[axis] = why
    for axis, why in seen.items():
        reasons.append(f"fit {axis}: {why}")
    return ("poor" if reasons else "ok"), reasons


def model_warnings(model: Any, name: str, omega: float, order: int,
                   harmonics: Sequence[int] | None = None) -> list[str]:
    """Warnings of using a model (``name``: its file) for a flight at ``omega`` rad/s at
    harmonics ``1..order`` (or those of ``harmonics``): a model that does not explain its
    data (``verdict: poor``); frequencies it was not identified at."""
    out: list[str] = []
    params = getattr(model, "parameters", {}) or {}
    verdict = params.get("verdict")
    if not isinstance(verdict, Mapping) and params.get("reference_fit"):
        # a model written before verdicts were recorded is judged the same way
        judged, reasons = model_verdict(params)
        verdict = {"verdict": judged, "reasons": reasons}
    if isinstance(verdict, Mapping) and verdict.get("verdict") == "poor":
        out.append(f"{name}: verdict: poor ("
                   + "; ".join(verdict.get("reasons", [])) + "): the model does not explain "
                   "its own data, its corrections and predictions may be wrong; identify again "
                   "from more laps or speeds")
    points = params.get("points") or []
    omegas = [abs(float(p["omega"])) for p in points if isinstance(p, Mapping) and "omega" in p]
    if omegas and order >= 1 and math.isfinite(omega) and omega != 0:
        lo, hi = min(omegas), max(omegas)
        ks = list(harmonics) if harmonics is not None else list(range(1, order + 1))
        outside = [(k, k * abs(omega)) for k in ks
                   if k * abs(omega) < lo / FREQUENCY_MARGIN
                   or k * abs(omega) > hi * FREQUENCY_MARGIN]
        if outside:
            listed = ", ".join(f"k={k} {w:.3g}" for k, w in outside)
            at = f"{lo:.3g}" if f"{lo:.3g}" == f"{hi:.3g}" else f"{lo:.3g}..{hi:.3g}"
            out.append(f"{name} was identified at {at} rad/s; this flight needs "
                       f"it at {listed} rad/s: outside what was measured, the model is its "
                       "fit's extrapolation (identify from flights at these speeds)")
    return out


def order_warnings(fit: Any, order: int) -> list[str]:
    """The harmonics above ``order`` of ``fit`` (a :class:`~ilctool.core.types.FourierFit`
    of a higher order) that hold significant error: |coefficient| > :data:`SIGNIFICANT_Z`
    standard errors and an amplitude of at least :data:`MIN_AMPLITUDE_M`."""
    found = []
    for k in range(order + 1, fit.order + 1):
        parts = []
        for j, o in enumerate(fit.outputs):
            a, b = float(fit.a[k - 1, j]), float(fit.b[k - 1, j])
            sa, sb = float(fit.a_se[k - 1, j]), float(fit.b_se[k - 1, j])
            z = max(abs(a) / sa if sa > 0 else math.inf, abs(b) / sb if sb > 0 else math.inf)
            if z > SIGNIFICANT_Z and math.hypot(a, b) >= MIN_AMPLITUDE_M:
                parts.append(f"{o} a{k} {a:+.3f}, b{k} {b:+.3f}")
        if parts:
            found.append(f"k={k} (" + "; ".join(parts) + ")")
    if not found:
        return []
    return [f"order {order} leaves significant error in the harmonics above it: "
            + ", ".join(found) + " m; these are not corrected: use --order auto (or --order "
            f"{fit.order})"]


def drift_warnings(lap_means: np.ndarray, laps: Sequence[int], outputs: Sequence[str],
                   lap_se: np.ndarray, unit: str = "lap") -> list[str]:
    """The outputs whose mean error drifts monotonically over the averaged laps by more than
    :data:`DRIFT_SE` standard errors of that drift (and :data:`MIN_DRIFT_M`): a flight still
    settling (an integrator winding up) averaged as if it repeated; with the laps that look
    steady (the longest tail whose steps are within the noise of a step).

    ``lap_means``: (n_laps, n_outputs), m, in the order of ``laps``; ``lap_se``: the same
    shape, the noise of each lap's mean from the samples inside that lap
    (:func:`~ilctool.core.fourier.mean_standard_error`), so the test does not judge the drift
    by the spread of the very means that drift.
    """
    m = np.asarray(lap_means, dtype=float)
    se_lap = np.asarray(lap_se, dtype=float)
    n = m.shape[0]
    if n < 3:
        return []
    out = []
    for j, o in enumerate(outputs):
        col = m[:, j]
        steps = np.diff(col)
        se = float(math.hypot(se_lap[0, j], se_lap[-1, j]))
        total = float(col[-1] - col[0])
        if not (np.all(steps > 0) or np.all(steps < 0)):
            continue
        if not se > 0 or abs(total) <= DRIFT_SE * se or abs(total) < MIN_DRIFT_M:
            continue
        step_noise = np.hypot(se_lap[1:, j], se_lap[:-1, j])
        start = n - 1
        while start > 0 and abs(steps[start - 1]) <= DRIFT_SE * step_noise[start - 1]:
            start -= 1
        values = ", ".join(f"{1e3 * v:+.1f}" for v in col)
        steady = (f"{unit}s {laps[start]}..{laps[-1]} look steady"
                  if n - start >= 2 else f"no {unit}s look steady yet: fly longer")
        out.append(f"mean {o} error drifts {unit} to {unit}: {values} mm over {unit}s "
                   f"{laps[0]}..{laps[-1]} ({abs(total) / se:.1f}x the standard error "
                   f"{1e3 * se:.1f} mm of that change): the flight is still settling, not "
                   f"periodic; {steady} (--settle or --window)")
    return out


def drift_from_samples(values: np.ndarray, residuals: np.ndarray, groups: np.ndarray,
                       outputs: Sequence[str], unit: str = "lap") -> list[str]:
    """:func:`drift_warnings` of the error samples ``values`` (n, p) labelled by lap
    ``groups`` (n,), the noise of each lap's mean from ``residuals`` (the samples less the
    fitted series, time-ordered)."""
    g = np.asarray(groups)
    laps = [int(c) for c in np.unique(g) if c >= 0]
    if len(laps) < 3:
        return []
    v = np.asarray(values, dtype=float)
    r = np.asarray(residuals, dtype=float)
    means = np.array([np.mean(v[g == c], axis=0) for c in laps])
    se = np.array([mean_standard_error(r[g == c]) for c in laps])
    return drift_warnings(means, laps, outputs, se, unit)


def closure_warnings(per_lap_m: Sequence[float] | np.ndarray, period_s: float,
                     unit: str = "lap") -> list[str]:
    """A reference that moves ``per_lap_m`` (x, y, z, m) from one lap's start to the next
    by more than :data:`CLOSURE_M`: it does not close at the lap period."""
    d = np.asarray(per_lap_m, dtype=float)
    if d.size == 0 or not np.all(np.isfinite(d)) or float(np.max(np.abs(d))) <= CLOSURE_M:
        return []
    moved = ", ".join(f"{a} {v:+.3f}" for a, v in zip("xyz", d, strict=False)
                      if abs(v) > CLOSURE_M)
    return [f"the reference does not close at the {period_s:.4g} s {unit} period: it moves "
            f"{moved} m per {unit} (a helix?); corrections learned per {unit} assume it repeats"]


def previous_warning(fit_source: Mapping[str, Any], previous_name: str) -> str | None:
    """``--previous`` for a log that records no iteration: nothing shows it flew them."""
    it = fit_source.get("iteration")
    if isinstance(it, int) and not isinstance(it, bool):
        return None
    return (f"--previous {previous_name}: {fit_source.get('file', 'the log')} records no "
            "iteration, so nothing shows it flew those corrections; make sure it did (an "
            "update from a flight without them learns the wrong step)")


def outcome_warnings(outcome: Any) -> list[str]:
    """The monitor's advice on an :class:`~ilctool.workflows.update.UpdateOutcome`."""
    sup = getattr(outcome, "supervised", None)
    if sup is None:
        return []
    advice = monitor_advice(sup.assessment.verdict, sup.action)
    return [] if advice is None else [advice]


def monitor_advice(verdict: str | None, action: str | None) -> str | None:
    """What to do after the monitor's verdict on the flight learned from."""
    if verdict in (None, "ok", "unchecked"):
        return None
    if verdict == "diverged":
        if action == "rollback":
            return ("monitor: diverged; rolled back to the best corrections so far with a "
                    "halved step: fly those next")
        return ("monitor: diverged (the error grew against the prediction); next: fly the "
                "previous corrections again, or update with --on-divergence rollback; if it "
                "repeats, identify the model again about the current corrections "
                "(identify --fly-excitation --about)")
    if action == "adapt":
        return ("monitor: inconsistent; the Kalman law widened its uncertainty and stepped; "
                "if the next flights stay inconsistent, identify the model again about the "
                "current corrections")
    return ("monitor: inconsistent (the error differs from the prediction more than the "
            "noise explains: the model is off here); next: a smaller --gamma, or --gamma auto "
            "(the Kalman law adapts), or identify the model again about the current "
            "corrections")


def with_warnings(outcome: Any, warnings: Sequence[str]) -> Any:
    """``outcome`` (an :class:`~ilctool.workflows.update.UpdateOutcome`) whose corrections
    carry ``warnings`` (added to theirs)."""
    from dataclasses import replace

    if not warnings:
        return outcome
    corr = outcome.corrections
    corr = replace(corr, warnings=tuple(corr.warnings) + tuple(warnings))
    return replace(
        outcome,
        result=None if outcome.result is None else replace(outcome.result, corrections=corr),
        supervised=(None if outcome.supervised is None
                    else replace(outcome.supervised, corrections=corr)))
