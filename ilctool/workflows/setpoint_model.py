"""Models of setpoint-offset learning: ``G(j k w)`` from the reference of ordinary flights.

The closed loop of a position-controlled vehicle, from setpoint to position, per axis
(:mod:`ilctool.core.identification.reference_id`): :func:`identify_reference` measures it at the
harmonics a flown reference contains and fits a small parametric response, :func:`model_at`
evaluates that model at another fundamental and order (so every harmonic an update or a prediction
needs has a value), and :func:`is_setpoint_model` / :func:`auto_order` / :func:`model_frame` read
what a model file says. The flights come from
:func:`ilctool.workflows.setpoint_learning.read_flight`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ilctool.core.identification.reference_id import (
    DEFAULT_MIN_AMPLITUDE_M,
    DEFAULT_MIN_AMPLITUDE_REL,
    MAX_HARMONICS,
    SecondOrderDelay,
    fit_response,
    lap_harmonics,
    lap_means,
    offset_jacobians,
    pool_points,
    response_points,
    static_offset,
)
from ilctool.core.paths.nominal import AXES as OFFSET_INPUTS  # a setpoint-offset model's, m
from ilctool.core.types import OMEGA_RTOL, HarmonicModel
from ilctool.errors import MismatchError, ModelError

if TYPE_CHECKING:
    from ilctool.core.identification.reference_id import ResponsePoint, SecondOrderDelay
    from ilctool.core.paths.periodic import PeriodicPath

__all__ = ["FRAMES", "OFFSET_INPUTS", "DEFAULT_HARMONICS", "DEFAULT_OFFSET_LIMIT_M", "POOLS",
           "METHOD", "identify_reference", "is_setpoint_model", "auto_order", "model_at",
           "model_response", "model_frame", "offset_limits"]

#: Frames setpoint offsets may be learned in (the path frame rotates with the phase, so an
#: offset there is not a fixed linear map of the inertial response: not supported).
FRAMES: tuple[str, ...] = ("inertial",)
#: Harmonics a reference-identified model file carries.
DEFAULT_HARMONICS = 24
#: Hard limit on each setpoint offset unless ``--limit`` says otherwise, m.
DEFAULT_OFFSET_LIMIT_M = 1.0
#: How the axes share a parametric fit (:func:`identify_reference`).
POOLS: tuple[str, ...] = ("horizontal", "each")
#: ``HarmonicModel.method`` of a model identified from the reference.
METHOD = "reference"


def is_setpoint_model(model: Any) -> bool:
    """Whether a model's inputs are setpoint offsets ``x, y, z``."""
    return tuple(getattr(model, "inputs", ())) == OFFSET_INPUTS


def model_frame(model: HarmonicModel) -> str:
    """The frame a setpoint-offset model's inputs and outputs are in (``inertial``)."""
    return str(model.parameters.get("frame", "inertial"))


def model_response(model: HarmonicModel) -> list[SecondOrderDelay] | None:
    """The parametric fit per axis of a reference-identified model (``None`` if it has none)."""
    fits = model.parameters.get("reference_fit")
    if fits is None:
        return None
    try:
        return [SecondOrderDelay.from_dict(fits[a]) for a in OFFSET_INPUTS]
    except (KeyError, TypeError):
        raise ModelError("model: reference_fit needs entries x, y, z") from None


def auto_order(model: HarmonicModel) -> int:
    """``--order auto`` for a setpoint-offset model: the highest harmonic at which its
    reference identification measured ``G`` (1 if it has no such record)."""
    points = model.parameters.get("points") or []
    try:
        return max([int(p["k"]) for p in points] or [1])
    except (KeyError, TypeError, ValueError):
        return 1


def model_at(model: HarmonicModel, omega: float, order: int) -> HarmonicModel:
    """The harmonic form of a setpoint-offset model at fundamental ``omega`` up to ``order``.

    A model with a parametric fit is evaluated there; one without must already be at ``omega``
    (within :data:`~ilctool.core.types.OMEGA_RTOL`) with enough harmonics.

    Raises
    ------
    MismatchError
        Another fundamental and no parametric fit.
    ModelError
        Too few harmonics.
    """
    fits = model_response(model)
    if fits is None:
        if abs(abs(model.omega) - abs(omega)) > OMEGA_RTOL * abs(omega):
            raise MismatchError(f"model omega {model.omega:.6g} rad/s differs from the path's "
                                f"{omega:.6g} rad/s and the model has no parametric fit")
        if model.order < order:
            raise ModelError(f"model: harmonic form has order {model.order}, the fit needs "
                             f"{order}")
        return model
    if not 0 <= order <= MAX_HARMONICS:
        raise ModelError(f"model: order {order} outside 0..{MAX_HARMONICS}")
    k = np.arange(order + 1)
    G = np.column_stack([f.response(k * abs(omega)) for f in fits])
    G[0] = 1.0
    J0, J = offset_jacobians(G)
    return replace(model, omega=float(omega), J0=J0, J=J, J0_se=None, J_se=None)


class LappedFlight(Protocol):
    """What identification reads of a flight (:class:`ilctool.workflows.setpoint_learning.Flight`
    is one): the reference and measured tracks (s, m), the periodic path and the laps used."""

    @property
    def name(self) -> str: ...

    @property
    def sha256(self) -> str: ...

    @property
    def t_ref(self) -> np.ndarray: ...

    @property
    def reference(self) -> np.ndarray: ...

    @property
    def t_meas(self) -> np.ndarray: ...

    @property
    def measured(self) -> np.ndarray: ...

    @property
    def path(self) -> PeriodicPath: ...

    @property
    def laps(self) -> tuple[int, ...]: ...

    @property
    def period_s(self) -> float: ...

    def lap_labels(self, t: np.ndarray, path: PeriodicPath | None = None) -> np.ndarray: ...


def identify_reference(flights: Sequence[LappedFlight], *, harmonics: int = DEFAULT_HARMONICS,
                       order: int = 8, frame: str = "inertial", pool: str = "horizontal",
                       min_amplitude_rel: float | None = None,
                       min_amplitude_m: float | None = None
                       ) -> tuple[HarmonicModel, list[ResponsePoint], list[SecondOrderDelay]]:
    r"""``G(j k w)`` per axis from the reference of ordinary flights, and its parametric fit.

    Parameters
    ----------
    flights : sequence of LappedFlight
        Several logs, speeds and paths may be pooled.
    harmonics : int
        Harmonics the written model carries (at the first flight's fundamental).
    order : int
        Harmonics of each lap fitted when looking for the ones the reference contains.
    frame : str
        ``inertial`` (:data:`FRAMES`).
    pool : {"horizontal", "each"}
        ``horizontal``: x and y share one fit from the points of both (a multirotor's
        horizontal loops are alike, and a figure-eight then gives two frequencies); ``each``:
        one fit per axis.

    Returns
    -------
    model : HarmonicModel
        Inputs and outputs ``x, y, z``; ``parameters`` hold the frame, the measured points
        (with standard errors), the fit per axis (``reference_fit``) and the constant error
        no setpoint causes (``offset_m``: x, y, z, se, laps; used by ``predict`` only, the
        learning law's ``J_0`` stays 1).
    points : list of ResponsePoint
        Measured ``G`` values (pooled over logs at the same frequency).
    fits : list of SecondOrderDelay
        Per axis x, y, z. An axis (group) no reference moved (z of a flat path) takes the fit
        of all points (recorded as ``"borrowed": true``).

    Raises
    ------
    ModelError
        No flight, no harmonic to fit, an unknown frame.
    """
    if frame not in FRAMES:
        raise ModelError(f"setpoint offsets are learned in the {' or '.join(FRAMES)} frame, "
                         f"not {frame!r}")
    if pool not in POOLS:
        raise ModelError(f"pool must be one of {', '.join(POOLS)}, got {pool!r}")
    if not flights:
        raise ModelError("reference identification: no flight")
    points: list[ResponsePoint] = []
    means_r, means_p = [], []
    for f in flights:
        lab_r = f.lap_labels(f.t_ref)
        lab_m = f.lap_labels(f.t_meas)
        R = lap_harmonics(f.path.phase(f.t_ref[lab_r >= 0]), f.reference[lab_r >= 0],
                          lab_r[lab_r >= 0], order)
        P = lap_harmonics(f.path.phase(f.t_meas[lab_m >= 0]), f.measured[lab_m >= 0],
                          lab_m[lab_m >= 0], order)
        n = min(R.shape[0], P.shape[0])
        if n == 0:
            raise ModelError(f"{f.name}: no complete lap with enough samples")
        means_r.append(lap_means(f.path.phase(f.t_ref[lab_r >= 0]), f.reference[lab_r >= 0],
                                 lab_r[lab_r >= 0], order)[:n])
        means_p.append(lap_means(f.path.phase(f.t_meas[lab_m >= 0]), f.measured[lab_m >= 0],
                                 lab_m[lab_m >= 0], order)[:n])
        points += response_points(
            R[:n], P[:n], f.path.omega, source=f.name,
            min_amplitude_rel=(DEFAULT_MIN_AMPLITUDE_REL if min_amplitude_rel is None
                               else min_amplitude_rel),
            min_amplitude_m=(DEFAULT_MIN_AMPLITUDE_M if min_amplitude_m is None
                             else min_amplitude_m))
    pooled = pool_points(points)
    if not pooled:
        raise ModelError("reference identification: the references contain no harmonic above "
                         "the amplitude threshold")
    everything = fit_response(pooled)
    groups = ((0, 1), (2,)) if pool == "horizontal" else ((0,), (1,), (2,))
    by_axis: dict[int, tuple[SecondOrderDelay, bool]] = {}
    for group in groups:
        mine = [p for p in pooled if p.axis in group]
        fit = fit_response(mine) if mine else everything
        for axis in group:
            by_axis[axis] = (fit, not mine)
    fits = [by_axis[a][0] for a in range(3)]
    fit_docs: dict[str, Any] = {name: {**by_axis[a][0].as_dict(), "borrowed": by_axis[a][1],
                                       "pool": pool}
                                for a, name in enumerate(OFFSET_INPUTS)}
    d, d_se = static_offset(np.concatenate(means_r), np.concatenate(means_p))
    offset_doc = {"x": float(d[0]), "y": float(d[1]), "z": float(d[2]),
                  "se": [None if not np.isfinite(v) else float(v) for v in d_se],
                  "laps": int(sum(m.shape[0] for m in means_r))}
    omega = flights[0].path.omega
    k = np.arange(harmonics + 1)
    G = np.column_stack([f.response(k * omega) for f in fits])
    G[0] = 1.0
    J0, J = offset_jacobians(G)
    model = HarmonicModel(
        omega=omega, inputs=OFFSET_INPUTS, outputs=OFFSET_INPUTS, J0=J0, J=J, method=METHOD,
        parameters={"kind": "setpoint-offsets", "frame": frame, "reference_fit": fit_docs,
                    "points": [p.as_dict() for p in pooled], "offset_m": offset_doc},
        provenance={"tool": "ilctool identify --method reference",
                    "logs": [{"file": f.name, "sha256": f.sha256, "period_s": f.period_s,
                              "laps": list(f.laps)} for f in flights]})
    return model, pooled, fits


def offset_limits(limits: Mapping[str, float] | None = None) -> dict[str, float]:
    """Hard limits of setpoint offsets per axis, m: :data:`DEFAULT_OFFSET_LIMIT_M` each unless
    ``limits`` says otherwise."""
    hard = {a: DEFAULT_OFFSET_LIMIT_M for a in OFFSET_INPUTS}
    hard.update({k: float(v) for k, v in (limits or {}).items()})
    return hard
