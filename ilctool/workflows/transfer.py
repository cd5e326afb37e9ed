r"""``ilctool transfer``: learned setpoint offsets carried to a new speed, or pooled over a fleet.

Over files (:mod:`ilctool.core.learning.transfer` holds the mathematics):

* :func:`transfer`: corrections learned at one or more speeds of one path (``ilctool update``
  files with a nominal path) and a model with a frequency response (``identify --method
  reference``) give the corrections of the first flight at a new speed (``speed_m_s``, mean
  speed along the path; or ``timescale``, the period of the first learned corrections times
  ``S``, as Crazyswarm's ``timescale`` stretches a trajectory);
* :func:`fleet_prior`: corrections of several vehicles of one type on one path and speed give
  the pooled correction a new vehicle starts from, with the vehicle-to-vehicle spread as the
  prior covariance of its error.

:func:`run_transfer` is either, its options one :class:`TransferOptions` (what ``ilctool
transfer`` calls). Both write an ordinary corrections file (``export``, ``update --previous``,
the monitor and ``batch update --prior`` read it): iteration 0, method ``transfer``, the
nominal path at the new period, ``predicted`` the error expected (zero) and, when the learned
corrections carry a Kalman filter state (``--gamma auto``), a filter state whose covariance is
the transfer's uncertainty, so the next noise-aware update weighs the new flight against it.
The ``provenance`` holds the ``transfer`` block (learned files and speeds, model, the
disturbance fit) and ``warnings``.

>>> outcome = transfer(["corr_slow.json"], "corr_fast.json", model_path="model.json",
...                    speed_m_s=1.0)                                   # doctest: +SKIP
>>> outcome.warnings                                                    # doctest: +SKIP
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.learning.kalman import DEFAULT_PROCESS_NOISE
from ilctool.core.learning.monitor import record_harmonics
from ilctool.core.learning.transfer import (
    Learned,
    Response,
    TransferResult,
    distinct_speeds,
    phase_shift,
    pool_fleet,
    rotate,
    rotate_covariance,
    transfer_harmonics,
)
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import Corrections, FilterState, HarmonicModel
from ilctool.errors import CorrectionsError, MismatchError, ModelError
from ilctool.io.files import read_corrections, read_model, write_corrections
from ilctool.io.outputs import check_outputs
from ilctool.workflows.setpoint_model import OFFSET_INPUTS, is_setpoint_model, model_response
from ilctool.workflows.update import file_ref

__all__ = ["TransferOptions", "TransferOutcome", "run_transfer", "MAX_CORRECTIONS",
           "NOMINAL_TOL_M", "NOMINAL_TOL_REL", "transfer", "fleet_prior",
           "transfer_corrections", "pool_corrections", "path_speed", "learned_of",
           "response_of"]

log = logging.getLogger(__name__)

#: Most corrections files one transfer reads.
MAX_CORRECTIONS = 1000
#: Nominal paths of the learned corrections must agree (RMS over a lap, after aligning their
#: phases) within the larger of this, m ...
NOMINAL_TOL_M = 5e-3
#: ... and this fraction of the path's size (RMS distance from its mean position).
NOMINAL_TOL_REL = 0.01
#: A learned or identified range is left when the new frequency lies this far outside it.
RANGE_RTOL = 0.02
#: Harmonics of the nominal below this fraction of its largest count as absent (no warning
#: about their frequency):
#: :data:`ilctool.core.identification.reference_id.DEFAULT_MIN_AMPLITUDE_REL`.
CONTENT_REL = 0.05


@dataclass(frozen=True, eq=False)
class TransferOutcome:
    """What :func:`transfer` or :func:`fleet_prior` computed (and wrote).

    Attributes
    ----------
    corrections : Corrections
        The new corrections (``provenance['transfer']``, ``provenance['warnings']``).
    result : TransferResult
        The per-harmonic numbers (:mod:`ilctool.core.learning.transfer`).
    warnings : tuple of str
        Each also logged as ``warning: ...``.
    speed_m_s, period_s : float
        Mean speed along the path and period of the new corrections.
    written : Path or None
    """

    corrections: Corrections
    result: TransferResult
    warnings: tuple[str, ...]
    speed_m_s: float
    period_s: float
    written: Path | None = None


@dataclass(frozen=True)
class TransferOptions:
    """What :func:`run_transfer` reads and writes, checked when made (the combinations
    ``ilctool transfer`` accepts; its messages name the command's options).

    Attributes
    ----------
    corrections : sequence of path
        Corrections files: learned on one path at one or more speeds, or (``fleet``) one per
        vehicle on one path and speed. Held as a tuple.
    output : path
        Corrections file to write.
    model_path : path, optional
        Setpoint-offset model with a frequency response (``identify --method reference``);
        required but with ``fleet`` (there: ``G = 1`` without it).
    speed_m_s : float, optional
        New mean speed along the path, m/s (not with ``fleet``; checked positive on use).
    timescale : float, optional
        Or: the new period is the first file's period times this (> 1: slower).
    fleet : bool
        Pool the vehicles' corrections into a fleet prior (:func:`fleet_prior`) instead of
        carrying them to a new speed (:func:`transfer`).
    force : bool
        Overwrite ``output`` (never an input).

    Raises
    ------
    MismatchError
        ``fleet`` with a speed or timescale; without ``fleet``, no model, or not exactly one
        of ``speed_m_s`` and ``timescale``.
    """

    corrections: Sequence[str | os.PathLike[str]]
    output: str | os.PathLike[str]
    model_path: str | os.PathLike[str] | None = None
    speed_m_s: float | None = None
    timescale: float | None = None
    fleet: bool = False
    force: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "corrections", tuple(self.corrections))
        if self.fleet:
            if self.speed_m_s is not None or self.timescale is not None:
                raise MismatchError("--fleet pools vehicles at their own speed: no --speed or "
                                    "--timescale (transfer the prior afterwards)")
            return
        if self.model_path is None:
            raise MismatchError("transfer: --model is required (a setpoint-offset model with "
                                "a frequency response: identify --method reference)")
        if (self.speed_m_s is None) == (self.timescale is None):
            raise MismatchError("transfer: give one of --speed and --timescale")


# ------------------------------------------------------------------------------------ helpers
def path_speed(nominal: NominalPath, samples: int = 2048) -> float:
    """Mean speed along ``nominal`` flown at its period, m/s (length of a lap over ``T``)."""
    theta = 2.0 * math.pi * np.arange(samples) / samples
    return float(np.mean(np.linalg.norm(nominal.evaluate(theta, 1), axis=1)))


def _nominal_harmonics(nominal: NominalPath) -> np.ndarray:
    out = np.zeros((nominal.order + 1, 3), dtype=complex)
    out[0] = nominal.a0
    out[1:] = nominal.a - 1j * nominal.b
    return out


def response_of(model: HarmonicModel, name: str = "model") -> Response:
    """``G(j w)`` per axis of a setpoint-offset model with a parametric fit.

    Raises
    ------
    ModelError
        The model is not of setpoint offsets or has no frequency response (a harmonic form
        at one fundamental only).
    """
    if not is_setpoint_model(model):
        raise ModelError(f"{name}: model inputs ({', '.join(model.inputs)}) are not setpoint "
                         "offsets x, y, z")
    try:
        fits = model_response(model)
    except ModelError as err:
        raise ModelError(f"{name}: {err}") from None
    if fits is None:
        raise ModelError(f"{name}: no frequency response G(jw) (only J_k at "
                         f"{abs(model.omega):.4g} rad/s); identify one with identify --method "
                         "reference")

    def response(omega: np.ndarray) -> np.ndarray:
        w = np.asarray(omega, dtype=np.float64)
        return np.column_stack([f.response(w) for f in fits])

    return response


def _identified_range(model: HarmonicModel) -> tuple[float, float] | None:
    points = model.parameters.get("points") or []
    try:
        omegas = [float(p["omega"]) for p in points]
    except (KeyError, TypeError, ValueError):
        return None
    omegas = [w for w in omegas if math.isfinite(w) and w > 0]
    return (min(omegas), max(omegas)) if omegas else None


def _covariances(corr: Corrections, name: str, notes: list[str]) -> list[np.ndarray]:
    """The covariance of the corrections' predicted error per harmonic: the filter's, else the
    pooled measurement covariance of the update that wrote them, else zero (noted)."""
    sizes = [3] + [6] * corr.order
    if corr.filter is not None:
        covs = [np.asarray(c, dtype=np.float64) for c in corr.filter.covariance]
        if [c.shape for c in covs] == [(n, n) for n in sizes]:
            return covs
    noise = corr.monitor.get("noise") if isinstance(corr.monitor, dict) else None
    try:
        covs = [np.asarray(c, dtype=np.float64) for c in noise["covariance"]]  # type: ignore[index]
        if [c.shape for c in covs] == [(n, n) for n in sizes]:
            return covs
    except (KeyError, TypeError, ValueError):
        pass
    notes.append(f"{name}: no uncertainty recorded (no filter state or measurement noise); "
                 "its disturbance counts as exact")
    return [np.zeros((n, n)) for n in sizes]


def learned_of(corr: Corrections, name: str, notes: list[str] | None = None
               ) -> tuple[Learned, NominalPath]:
    """A corrections file's content as :class:`~ilctool.core.learning.transfer.Learned`, and its
    nominal path.

    Raises
    ------
    CorrectionsError
        Not setpoint offsets of a nominal path; a predicted error of other outputs or order.
    """
    if tuple(corr.inputs) != OFFSET_INPUTS:
        raise CorrectionsError(f"{name}: corrections inputs ({', '.join(corr.inputs)}) are not "
                               "setpoint offsets x, y, z")
    if (corr.frame or "inertial") != "inertial":
        raise CorrectionsError(f"{name}: corrections in the {corr.frame} frame (need inertial)")
    if not corr.nominal:
        raise CorrectionsError(f"{name}: corrections hold no nominal path (written by an "
                               "update with a setpoint-offset model?)")
    try:
        nominal = NominalPath.from_dict(corr.nominal)
    except CorrectionsError as err:
        raise CorrectionsError(f"{name}: {err}") from None
    N = corr.order
    C = np.zeros((N + 1, 3), dtype=complex)
    C[0] = corr.r0
    C[1:] = np.asarray(corr.r) - 1j * np.asarray(corr.s)
    P = np.zeros((N + 1, 3), dtype=complex)
    pred = corr.predicted
    if pred:
        if tuple(pred.get("outputs", OFFSET_INPUTS)) != OFFSET_INPUTS:
            raise CorrectionsError(f"{name}: predicted error of outputs "
                                   f"{', '.join(pred.get('outputs', ()))} (need x, y, z)")
        try:
            vecs = record_harmonics(pred, N)
        except (ValueError, TypeError, KeyError):
            raise CorrectionsError(f"{name}: predicted error does not have order {N}") from None
        P[0] = vecs[0]
        for k in range(1, N + 1):
            P[k] = vecs[k][:3] - 1j * vecs[k][3:]
    covs = _covariances(corr, name, notes if notes is not None else [])
    return (Learned(omega=nominal.omega, nominal=_nominal_harmonics(nominal), correction=C,
                    predicted=P, covariance=covs, label=name), nominal)


def _aligned(items: Sequence[tuple[Learned, NominalPath]]) -> tuple[list[Learned],
                                                                    list[dict[str, Any]]]:
    """Every learned corrections in the phase of the first one's nominal path.

    Raises
    ------
    MismatchError
        A nominal path that is not the first one's (after the best phase shift).
    """
    first, first_nom = items[0]
    ref = first.nominal
    size = math.sqrt(float(np.sum(np.abs(ref[1:]) ** 2)) / 2.0)
    tol = max(NOMINAL_TOL_M, NOMINAL_TOL_REL * size)
    out, notes = [first], [{"file": first.label, "phase_shift_rad": 0.0, "misfit_m": 0.0}]
    for learned, _ in items[1:]:
        phi, misfit = phase_shift(ref, learned.nominal)
        if not misfit <= tol:
            raise MismatchError(f"{learned.label}: its nominal path differs from "
                                f"{first.label}'s by {misfit * 1e3:.1f} mm RMS over a lap at "
                                f"the best phase alignment (tolerance {tol * 1e3:.1f} mm): not "
                                "the same path")
        cov = [rotate_covariance(P, k, phi) for k, P in enumerate(learned.covariance)]
        out.append(Learned(omega=learned.omega, nominal=ref,
                           correction=rotate(learned.correction, phi),
                           predicted=rotate(learned.predicted, phi), covariance=cov,
                           label=learned.label))
        notes.append({"file": learned.label, "phase_shift_rad": phi, "misfit_m": misfit})
    return out, notes


def _predicted_record(result: TransferResult) -> dict[str, Any]:
    E = np.asarray(result.predicted)
    return {"outputs": ["x", "y", "z"], "a0": E[0].real.tolist(),
            "a": E[1:].real.tolist(), "b": (-E[1:].imag).tolist()}


def _law_of(corrs: Sequence[Corrections]) -> str:
    return "kalman" if any(c.filter is not None for c in corrs) else "fixed"


def _process_noise(corrs: Sequence[Corrections]) -> float:
    qs = [c.filter.process_noise for c in corrs if c.filter is not None]
    return float(max(qs)) if qs else DEFAULT_PROCESS_NOISE


def _trajectory_at(corrs: Sequence[Corrections], period_s: float) -> dict[str, Any] | None:
    """The polynomial trajectory the first learned corrections shape (one pass a flight), at
    the timescale that flies it in ``period_s``: the pieces are the same, started with the new
    timescale (None for a periodic path)."""
    record = (corrs[0].nominal or {}).get("trajectory")
    old = (corrs[0].nominal or {}).get("period_s")
    if not isinstance(record, Mapping) or not isinstance(old, int | float) or old <= 0:
        return None
    out = dict(record)
    out["timescale"] = float(record.get("timescale", 1.0)) * period_s / float(old)
    return out


def _build(result: TransferResult, nominal: NominalPath, corrs: Sequence[Corrections],
           provenance: dict[str, Any]) -> Corrections:
    r0, r, s = result.rs()
    nominal_record = nominal.as_dict()
    trajectory = _trajectory_at(corrs, nominal.period_s)
    if trajectory is not None:
        nominal_record["trajectory"] = trajectory
    law = _law_of(corrs)
    filt = (FilterState(covariance=tuple(result.covariance), process_noise=_process_noise(corrs),
                        step_scale=1.0) if law == "kalman" else None)
    return Corrections(iteration=0, order=r.shape[0], omega=nominal.omega, inputs=("x", "y", "z"),
                       r0=r0, r=r, s=s, gamma=1.0, method="transfer",
                       predicted=_predicted_record(result),
                       constraints={"law": law, "method": "transfer"}, provenance=provenance,
                       filter=filt, nominal=nominal_record, frame="inertial")


def _sd_mm(covs: Sequence[np.ndarray]) -> float:
    """RMS over coefficients of the standard deviation, mm (a one-number uncertainty)."""
    diag = np.concatenate([np.diag(c) for c in covs])
    return float(np.sqrt(np.sum(np.maximum(diag, 0.0)))) * 1e3


def _percent_outside(value: float, lo: float, hi: float) -> str | None:
    if value > hi * (1 + RANGE_RTOL):
        return f"{(value / hi - 1) * 100:.0f} % above"
    if value < lo * (1 - RANGE_RTOL):
        return f"{(1 - value / lo) * 100:.0f} % below"
    return None


def _range_warnings(omega: float, speed: float, learned: Sequence[Learned],
                    speeds: Sequence[float], nominal: NominalPath, order: int,
                    identified: tuple[float, float] | None) -> list[str]:
    out = []
    lo, hi = min(abs(x.omega) for x in learned), max(abs(x.omega) for x in learned)
    where = _percent_outside(omega, lo, hi)
    if where is not None:
        learned_txt = (f"{min(speeds):.3g} m/s" if len(set(np.round(speeds, 6))) == 1
                       else f"{min(speeds):.3g}..{max(speeds):.3g} m/s")
        out.append(f"the new speed {speed:.3g} m/s (period {2 * math.pi / omega:.4g} s) lies "
                   f"{where} the learned speeds ({learned_txt}): the disturbance is "
                   + ("held fixed" if len(_distinct(speeds)) == 1 else "extrapolated"))
    if identified is None:
        out.append("the model records no identified frequencies: the range it holds for is "
                   "unknown")
        return out
    amp = np.hypot(nominal.a[:order], nominal.b[:order]).max(axis=1) if order else np.zeros(0)
    present = [k + 1 for k in range(order) if amp.size and amp[k] >= CONTENT_REL * amp.max()]
    worst = None
    for k in present:
        w = k * omega
        text = _percent_outside(w, *identified)
        if text is not None:
            gap = w / identified[1] if w > identified[1] else identified[0] / w
            if worst is None or gap > worst[0]:
                worst = (gap, k, w, text)
    if worst is not None:
        _, k, w, text = worst
        out.append(f"harmonic {k} of the new speed, {w:.3g} rad/s, lies {text} the frequencies "
                   f"the model was identified at ({identified[0]:.3g}..{identified[1]:.3g} "
                   "rad/s): its G there is an extrapolation")
    return out


def _distinct(values: Sequence[float]) -> list[float]:
    return distinct_speeds(values)


def _read_all(paths: Sequence[str | os.PathLike[str]]) -> list[tuple[Corrections, str]]:
    if not paths:
        raise MismatchError("transfer: no corrections files given")
    if len(paths) > MAX_CORRECTIONS:
        raise MismatchError(f"transfer: {len(paths)} corrections files (at most "
                            f"{MAX_CORRECTIONS})")
    return [(read_corrections(p), Path(p).name) for p in paths]


def _orders(items: Sequence[tuple[Corrections, str]]) -> None:
    first, name = items[0]
    for corr, other in items[1:]:
        if corr.order != first.order:
            raise MismatchError(f"{other}: corrections of order {corr.order}, {name} of order "
                                f"{first.order}")


# ------------------------------------------------------------------------------- in memory
def transfer_corrections(corrections: Sequence[tuple[Corrections, str]], model: HarmonicModel,
                         *, period_s: float, model_name: str = "model",
                         provenance: dict[str, Any] | None = None) -> TransferOutcome:
    """:func:`transfer` in memory: ``(corrections, name)`` pairs and a model to the new
    corrections at period ``period_s`` (s).

    Raises
    ------
    MismatchError, CorrectionsError, ModelError
        Other paths or orders, not setpoint offsets, a model without a frequency response.
    """
    if not (math.isfinite(period_s) and period_s > 0):
        raise MismatchError(f"transfer: the new period must be positive, got {period_s!r}")
    response = response_of(model, model_name)
    _orders(corrections)
    notes: list[str] = []
    learned_items = [learned_of(c, name, notes) for c, name in corrections]
    learned, alignment = _aligned(learned_items)
    nominal0 = learned_items[0][1]
    nominal = NominalPath(period_s, nominal0.a0, nominal0.a, nominal0.b)
    omega = nominal.omega
    result = transfer_harmonics(learned, response, omega)
    speeds = [path_speed(n) for _, n in learned_items]
    speed = path_speed(nominal)
    warnings = list(notes)
    warnings += _range_warnings(omega, speed, learned, speeds, nominal, corrections[0][0].order,
                                _identified_range(model))
    fit = result.disturbance
    if fit.residuals_large:
        warnings.append(f"the disturbance fit over {fit.speeds} speeds leaves residuals of "
                        f"{math.sqrt(fit.chi2_reduced or 0.0):.2g} standard errors (p "
                        f"{fit.p_value:.2g}): the disturbance does not follow a degree "
                        f"{fit.degree} polynomial in the speed; its uncertainty is scaled up")
    block = {
        "kind": "speed",
        "learned": [{"file": name, "period_s": n.period_s, "speed_m_s": v,
                     **{k: a[k] for k in ("phase_shift_rad", "misfit_m")}}
                    for (c, name), (_, n), v, a in zip(corrections, learned_items, speeds,
                                                       alignment, strict=True)],
        "period_s": period_s, "speed_m_s": speed, "omega": omega,
        "disturbance": {"degree": fit.degree, "speeds": fit.speeds,
                        "chi2_reduced": fit.chi2_reduced, "p_value": fit.p_value,
                        "sd_mm": _sd_mm(fit.covariance)},
        "covariance": [c.tolist() for c in result.covariance],
    }
    prov = {"tool": "ilctool transfer", **(provenance or {}), "previous": None,
            "transfer": block, "warnings": warnings}
    corr = _build(result, nominal, [c for c, _ in corrections], prov)
    for w in warnings:
        log.warning("warning: %s", w)
    return TransferOutcome(corrections=corr, result=result, warnings=tuple(warnings),
                           speed_m_s=speed, period_s=period_s)


def pool_corrections(corrections: Sequence[tuple[Corrections, str]],
                     model: HarmonicModel | None = None, *, model_name: str = "model",
                     provenance: dict[str, Any] | None = None) -> TransferOutcome:
    """:func:`fleet_prior` in memory. Without a model ``G = 1`` (the pooled correction is the
    mean of the vehicles' corrections less their predicted errors).

    Raises
    ------
    MismatchError, CorrectionsError, ModelError
        Fewer than two vehicles, other paths, speeds or orders.
    """
    if model is not None:
        response = response_of(model, model_name)
    else:
        def response(omega: np.ndarray) -> np.ndarray:
            return np.ones((np.asarray(omega).shape[0], 3), dtype=complex)
    _orders(corrections)
    notes: list[str] = []
    learned_items = [learned_of(c, name, notes) for c, name in corrections]
    learned, alignment = _aligned(learned_items)
    periods = [n.period_s for _, n in learned_items]
    if max(periods) - min(periods) > 1e-3 * min(periods):
        raise MismatchError(f"fleet: the corrections are at different periods "
                            f"({min(periods):.4g}..{max(periods):.4g} s); transfer them to one "
                            "speed first")
    result = pool_fleet(learned, response)
    nom0 = learned_items[0][1]
    nominal = NominalPath(float(np.mean(periods)), nom0.a0, nom0.a, nom0.b)
    warnings = list(notes)
    block = {"kind": "fleet", "vehicles": [{"file": name, **{k: a[k] for k in
                                                             ("phase_shift_rad", "misfit_m")}}
                                           for (_, name), a in zip(corrections, alignment,
                                                                   strict=True)],
             "period_s": nominal.period_s, "speed_m_s": path_speed(nominal),
             "spread_sd_mm": _sd_mm(result.spread),
             "covariance": [c.tolist() for c in result.covariance]}
    prov = {"tool": "ilctool transfer --fleet", **(provenance or {}), "previous": None,
            "transfer": block, "warnings": warnings}
    corr = _build(result, nominal, [c for c, _ in corrections], prov)
    if corr.filter is None:
        # a fleet prior is a prior: the filter state carries the spread whatever the law
        corr = _with_filter(corr, result, [c for c, _ in corrections])
    for w in warnings:
        log.warning("warning: %s", w)
    return TransferOutcome(corrections=corr, result=result, warnings=tuple(warnings),
                           speed_m_s=path_speed(nominal), period_s=nominal.period_s)


def _with_filter(corr: Corrections, result: TransferResult,
                 corrs: Sequence[Corrections]) -> Corrections:
    from dataclasses import replace

    return replace(corr, filter=FilterState(covariance=tuple(result.covariance),
                                            process_noise=_process_noise(corrs), step_scale=1.0),
                   constraints={**corr.constraints, "law": "kalman"})


# ---------------------------------------------------------------------------------- on files
def _target_period(first: Corrections, name: str, speed_m_s: float | None,
                   timescale: float | None) -> float:
    if (speed_m_s is None) == (timescale is None):
        raise MismatchError("transfer: give exactly one of a speed and a timescale")
    nominal = learned_of(first, name)[1]
    if speed_m_s is not None:
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise MismatchError(f"transfer: speed must be positive, got {speed_m_s!r} m/s")
        length = path_speed(nominal) * nominal.period_s
        if not length > 0:
            raise MismatchError(f"{name}: its nominal path stands still (no speed to scale)")
        return length / speed_m_s
    assert timescale is not None
    if not (math.isfinite(timescale) and timescale > 0):
        raise MismatchError(f"transfer: timescale must be positive, got {timescale!r}")
    return nominal.period_s * timescale


def _read_model(model_path: str | os.PathLike[str]) -> HarmonicModel:
    model = read_model(model_path)
    name = Path(model_path).name
    if not isinstance(model, HarmonicModel):
        raise ModelError(f"{name}: a state-space model of the rig has no setpoint-offset "
                         "frequency response; identify one with identify --method reference")
    return model


def transfer(corrections: Sequence[str | os.PathLike[str]], output: str | os.PathLike[str],
             *, model_path: str | os.PathLike[str], speed_m_s: float | None = None,
             timescale: float | None = None, force: bool = False) -> TransferOutcome:
    r"""Corrections for the first flight at a new speed from corrections learned at others.

    Parameters
    ----------
    corrections : sequence of path
        Corrections files learned on one path (``ilctool update`` with a setpoint-offset
        model), at one or more speeds; one order.
    output : path
        Corrections file to write.
    model_path : path
        A setpoint-offset model with a frequency response (``identify --method reference``).
    speed_m_s : float, optional
        Mean speed along the path at the new speed, m/s.
    timescale : float, optional
        Or: the new period is the first file's period times this (> 1 slower).
    force : bool
        Overwrite ``output``.

    Returns
    -------
    TransferOutcome

    Raises
    ------
    OutputExistsError, OutputError
        ``output`` exists (and not ``force``) or is an input.
    MismatchError, CorrectionsError, ModelError
        Other paths or orders, not setpoint offsets, a model without a frequency response;
        one line naming the file, nothing written.
    """
    check_outputs([output], force=force, inputs=[*corrections, model_path])
    model = _read_model(model_path)
    items = _read_all(corrections)
    period = _target_period(items[0][0], items[0][1], speed_m_s, timescale)
    outcome = transfer_corrections(
        items, model, period_s=period, model_name=Path(model_path).name,
        provenance={"model": file_ref(model_path),
                    "learned": [file_ref(p) for p in corrections]})
    written = write_corrections(output, outcome.corrections, force=force)
    return TransferOutcome(outcome.corrections, outcome.result, outcome.warnings,
                           outcome.speed_m_s, outcome.period_s, written)


def fleet_prior(corrections: Sequence[str | os.PathLike[str]], output: str | os.PathLike[str],
                *, model_path: str | os.PathLike[str] | None = None,
                force: bool = False) -> TransferOutcome:
    r"""The fleet prior: the pooled correction of vehicles of one type and the spread between
    them as the prior covariance of a new vehicle's error (:func:`pool_corrections`).

    Parameters
    ----------
    corrections : sequence of path
        One corrections file per vehicle, one path, speed and order.
    output : path
    model_path : path, optional
        Setpoint-offset model with a frequency response (default ``G = 1``).
    force : bool

    Raises
    ------
    OutputExistsError, MismatchError, CorrectionsError, ModelError
        One line; nothing written.
    """
    check_outputs([output], force=force,
                  inputs=[*corrections, *([] if model_path is None else [model_path])])
    model = None if model_path is None else _read_model(model_path)
    items = _read_all(corrections)
    outcome = pool_corrections(
        items, model, model_name="model" if model_path is None else Path(model_path).name,
        provenance={"model": None if model_path is None else file_ref(model_path),
                    "learned": [file_ref(p) for p in corrections]})
    written = write_corrections(output, outcome.corrections, force=force)
    return TransferOutcome(outcome.corrections, outcome.result, outcome.warnings,
                           outcome.speed_m_s, outcome.period_s, written)


def run_transfer(options: TransferOptions) -> TransferOutcome:
    """``ilctool transfer``: :func:`fleet_prior` with ``options.fleet``, else :func:`transfer`.

    Raises
    ------
    OutputExistsError, OutputError, MismatchError, CorrectionsError, ModelError
        As those; one line, nothing written.
    """
    if options.fleet:
        return fleet_prior(options.corrections, options.output, model_path=options.model_path,
                           force=options.force)
    assert options.model_path is not None  # TransferOptions requires it without fleet
    return transfer(options.corrections, options.output, model_path=options.model_path,
                    speed_m_s=options.speed_m_s, timescale=options.timescale,
                    force=options.force)
