r"""``ilctool predict``: the error a path will have before it is flown, from a setpoint model.

:func:`predict` applies ``G(j k w) - 1`` of a setpoint-offset model
(:func:`ilctool.workflows.setpoint_model.model_at`) to the harmonics of a path; :func:`load_path`
reads the path from a named path, a setpoint table or a log (whose measured error is then returned
beside the prediction, lap by lap).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import HarmonicModel
from ilctool.errors import IlcError
from ilctool.workflows.setpoint_learning import PeriodicFlight, nominal_of, read_flight
from ilctool.workflows.setpoint_model import model_at

__all__ = ["Prediction", "predict", "load_path", "model_offset"]

#: Largest constant error a model file may declare, m (bounds untrusted input).
MAX_OFFSET_M = 100.0


@dataclass(frozen=True, eq=False)
class Prediction:
    """The steady error of a path from a model, and (for a log) the error it measured.

    Attributes
    ----------
    path : NominalPath
        The setpoint path.
    a, b : (N, 3) arrays
        Predicted error coefficients, inertial x, y, z, m.
    theta : (n,) array
        Phase grid of one period, rad.
    inertial : (n, 3) array
        Predicted error on the grid, m.
    path_frame : (n, 3) array
        The same in the path frame (along-track, cross-track, normal), m.
    measured_inertial, measured_path : (n, 3) arrays or None
        For a log: the measured error (mean lap, position minus setpoint) on the same grid.
    measured_spread : (3,) arrays or None
        Standard deviation over laps of the per-lap RMS of the along/cross/normal error, m.
    offset : (3,) array
        The model's constant error ``d`` (:func:`model_offset`) included in ``inertial`` and
        ``path_frame``, m.
    """

    path: NominalPath
    a: np.ndarray
    b: np.ndarray
    theta: np.ndarray
    inertial: np.ndarray
    path_frame: np.ndarray
    measured_inertial: np.ndarray | None = None
    measured_path: np.ndarray | None = None
    measured_spread: np.ndarray | None = None
    offset: np.ndarray | None = None


def model_offset(model: HarmonicModel) -> np.ndarray:
    """The constant error ``d`` (x, y, z, m) a reference-identified model records
    (``parameters["offset_m"]``); zeros for a model without one.

    Raises
    ------
    ModelError
        Not three finite numbers within :data:`MAX_OFFSET_M`.
    """
    from ilctool.errors import ModelError

    doc = model.parameters.get("offset_m")
    if doc is None:
        return np.zeros(3)
    try:
        d = np.array([float(doc[a]) for a in ("x", "y", "z")])
    except (KeyError, TypeError, ValueError):
        raise ModelError("model: offset_m needs numbers x, y, z (m)") from None
    if not (np.all(np.isfinite(d)) and np.all(np.abs(d) <= MAX_OFFSET_M)):
        raise ModelError(f"model: offset_m out of range ({', '.join(f'{v:g}' for v in d)} m)")
    return d


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=0))


def _to_path_frame(err: np.ndarray, theta: np.ndarray, path: NominalPath) -> np.ndarray:
    from ilctool.core.paths.frames import path_axes, plane_normal
    from ilctool.core.series import FourierSeries

    model = FourierSeries(np.array(path.a0), np.array(path.a), np.array(path.b))
    axes = path_axes(path.evaluate(theta, 1), plane_normal(model))
    return np.einsum("nij,nj->ni", axes, err)


def predict(model: HarmonicModel, path: NominalPath, flight: PeriodicFlight | None = None, *,
            samples: int = 720, order: int = 8) -> Prediction:
    r"""The error ``(G(j k w) - 1) R_k + d`` of setpoint path ``path`` before it is flown
    (``d`` the model's constant error, :func:`model_offset`).

    Parameters
    ----------
    model : HarmonicModel
        A setpoint-offset model (:func:`model_at` evaluates it at the path's harmonics).
    path : NominalPath
        The setpoints sent, one period.
    flight : PeriodicFlight, optional
        A flight of that path: its measured error (position minus setpoint, lap by lap) is
        returned beside the prediction.
    samples : int
        Phase grid of one period.
    order : int
        Harmonics of the measured error kept.
    """
    n = path.order
    harmonic = model_at(model, path.omega, n)
    from ilctool.core.identification.reference_id import predicted_error
    from ilctool.core.types import harmonic_to_complex

    G = np.array([np.diag(harmonic_to_complex(harmonic.J[k])) for k in range(n)]).reshape(n, 3)
    a, b = predicted_error(path.a, path.b, G)
    theta = 2 * math.pi * np.arange(samples) / samples
    err = NominalPath(path.period_s, np.zeros(3), a, b)
    d = model_offset(model)
    pred = err.evaluate(theta) - err.a0 + d
    out = Prediction(path, a, b, theta, pred, _to_path_frame(pred, theta, path), offset=d)
    if flight is None:
        return out
    from ilctool.core.fourier import fit_series

    lab = flight.lap_labels(flight.t_meas)
    lab_r = flight.lap_labels(flight.t_ref)
    sel = lab >= 0
    th = flight.path.phase(flight.t_meas[sel])
    ref_at = nominal_of(flight).evaluate(th)
    e = flight.measured[sel] - ref_at
    coef = fit_series(th, e, order, groups=lab[sel])
    mean = coef.evaluate(theta)
    per_lap = []
    for lap in np.unique(lab[sel]):
        s = lab[sel] == lap
        per_lap.append(_rms(_to_path_frame(e[s], th[s], path)))
    del lab_r
    spread = np.std(np.array(per_lap), axis=0, ddof=1) if len(per_lap) > 1 else None
    return replace(out, measured_inertial=mean,
                   measured_path=_to_path_frame(mean, theta, path), measured_spread=spread)


def load_path(target: str, *, speed_m_s: float | None = None,
              read_options: Mapping[str, Any] | None = None
              ) -> tuple[NominalPath, PeriodicFlight | None]:
    """The setpoint path named by ``target``: a named path of :mod:`ilctool.sim.paths`
    (period at ``speed_m_s``), a setpoint table CSV (``t,x,y,...``), or a log (its reference
    as flown, and the flight).

    Raises
    ------
    IlcError
        Unreadable file or log; one line.
    """
    from ilctool.sim.paths import PATH_KINDS

    if target in PATH_KINDS:
        from ilctool.workflows.quad import path_source

        src = path_source(target, speed_m_s=speed_m_s)
        return NominalPath.from_function(src.path.position, src.period_s), None
    if target.lower().endswith(".csv"):
        from ilctool.io.setpoints import read_setpoints

        try:
            table = read_setpoints(target)
        except IlcError:
            table = None
        if table is not None:
            return NominalPath.from_samples(table.position, table.period_s), None
    flight = read_flight(target, **dict(read_options or {}))
    return nominal_of(flight), flight
