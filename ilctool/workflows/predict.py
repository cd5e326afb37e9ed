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
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool.core.fourier import fit_series
from ilctool.core.identification.reference_id import predicted_error
from ilctool.core.paths.frames import path_axes, plane_normal
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.series import FourierSeries
from ilctool.core.types import HarmonicModel, harmonic_to_complex
from ilctool.errors import IlcError, ModelError
from ilctool.io.files import read_model
from ilctool.io.outputs import atomic_write_text, check_outputs
from ilctool.sim.paths import PATH_KINDS
from ilctool.workflows.fit_nominal import is_trajectory_file
from ilctool.workflows.fit_options import LAPS, resolve_laps
from ilctool.workflows.setpoint_learning import PeriodicFlight, nominal_of, read_flight
from ilctool.workflows.setpoint_model import is_setpoint_model, model_at
from ilctool.workflows.verdicts import MIN_AMPLITUDE_M, model_warnings

if TYPE_CHECKING:
    from ilctool.workflows.fit_options import FitOptions, LogFiles

__all__ = ["Prediction", "predict", "load_path", "model_offset", "is_named_path", "AXES",
           "PredictRequest", "PredictReport", "predict_file"]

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
    G = np.array([np.diag(harmonic_to_complex(harmonic.J[k])) for k in range(n)]).reshape(n, 3)
    a, b = predicted_error(path.a, path.b, G)
    theta = 2 * math.pi * np.arange(samples) / samples
    err = NominalPath(path.period_s, np.zeros(3), a, b)
    d = model_offset(model)
    pred = err.evaluate(theta) - err.a0 + d
    out = Prediction(path, a, b, theta, pred, _to_path_frame(pred, theta, path), offset=d)
    if flight is None:
        return out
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


def is_named_path(target: str) -> bool:
    """Whether ``target`` names a path of :mod:`ilctool.sim.paths` (``circle``, ``figure8``,
    ...) rather than a file."""
    return target in PATH_KINDS


#: The axes of a prediction's rows: inertial, then the path frame.
AXES: tuple[str, ...] = ("x", "y", "z", "along", "cross", "normal")


@dataclass(frozen=True)
class PredictRequest:
    """What ``ilctool predict`` was asked.

    Attributes
    ----------
    target : str
        A log, a setpoint table (.csv), a trajectory CSV (at ``files.timescale``) or a named
        path.
    model_path : Path
        The setpoint-offset model.
    files : LogFiles
        The topic map; ``nominal_file``: a trajectory whose one pass ``target`` (a log) flew.
    laps : FitOptions
        A log's laps (``settle``, ``circles``, ``settle_time``; ``None``: the topic map's
        ``[defaults]``), ``window``, ``stamp``, ``fmt``, ``path_kind``.
    speed_m_s : float, optional
        A named path's mean speed, m/s.
    output : Path, optional
        Also write the prediction as JSON (``ilctool.prediction/1``).
    force : bool
    """

    target: str
    model_path: Path
    files: LogFiles
    laps: FitOptions
    speed_m_s: float | None = None
    output: Path | None = None
    force: bool = False


@dataclass(frozen=True)
class PredictReport:
    """A prediction and what ``predict`` prints of it.

    Attributes
    ----------
    path : NominalPath
        The path predicted on.
    prediction : Prediction
    rms_rows : tuple of (str, array, array)
        ``(label, inertial rms (3,), path-frame rms (3,))``, m: ``predicted``, and
        ``measured`` for a log.
    mean_rows : tuple of (str, array)
        ``(label, mean over the lap in the path frame (3,))``, m.
    warnings : tuple of str
        The model's warnings for this path (harmonics outside what was identified, ...).
    output : Path, optional
        The JSON document written.
    """

    path: NominalPath
    prediction: Prediction
    rms_rows: tuple[tuple[str, np.ndarray, np.ndarray], ...]
    mean_rows: tuple[tuple[str, np.ndarray], ...]
    warnings: tuple[str, ...]
    output: Path | None = None


def predict_file(request: PredictRequest) -> PredictReport:
    """Read the model and the path of ``request.target`` and predict its error (the output
    checked first; a trajectory target, a one-pass log of ``files.nominal_file``, a named
    path, a setpoint table or a log), with the model's warnings; write the JSON document when
    asked.

    Raises
    ------
    OutputExistsError, OutputError, MismatchError, IlcError
        One line naming the file (``MismatchError``: not a setpoint-offset model).
    """
    files, target = request.files, request.target
    if request.output is not None:
        check_outputs([request.output], inputs=[target, request.model_path, files.topics_file],
                      force=request.force)
    model = read_model(request.model_path)
    name = Path(request.model_path).name
    if not is_setpoint_model(model):
        from ilctool.errors import MismatchError

        raise MismatchError(f"{name}: not a setpoint-offset model (inputs "
                            f"{', '.join(model.inputs)})")
    flight: PeriodicFlight | None
    trajectory = (None if files.nominal_file is None and is_trajectory_file(target)
                  else files.trajectory(shaped=True))
    if files.nominal_file is None and is_trajectory_file(target):  # the trajectory itself
        from ilctool.workflows.fit_nominal import load_trajectory
        from ilctool.workflows.update_nominal import nominal_record

        spec = load_trajectory(target, timescale=files.timescale or 1.0,
                               relative=files.relative)
        path, flight = NominalPath.from_dict(nominal_record(spec)), None
    elif trajectory is not None:  # a one-pass log of it: its pass is the lap
        from ilctool.workflows.nominal_flight import read_pass_flight

        flight = read_pass_flight(target, trajectory, topic_map=files.topic_map(),
                                  stamp=request.laps.stamp, fmt=request.laps.fmt,
                                  window=request.laps.window)
        path = nominal_of(flight)
    else:
        tmap = files.topic_map()
        lap = request.laps
        settle, circles, settle_s = resolve_laps(tmap, LAPS, settle=lap.settle,
                                                 circles=lap.circles,
                                                 settle_time=lap.settle_time)
        read = {"topic_map": tmap, "stamp": lap.stamp, "fmt": lap.fmt, "settle": settle,
                "circles": None if circles in (None, "all") else int(circles),
                "window": lap.window, "settle_s": settle_s, "path_kind": lap.path_kind}
        path, flight = load_path(target, speed_m_s=request.speed_m_s, read_options=read)
    pred = predict(model, path, flight)  # type: ignore[arg-type]
    rows = [("predicted", _rms(pred.inertial), _rms(pred.path_frame))]
    if pred.measured_inertial is not None and pred.measured_path is not None:
        rows.append(("measured", _rms(pred.measured_inertial), _rms(pred.measured_path)))
    means = [("predicted", np.mean(pred.path_frame, axis=0))]
    if pred.measured_path is not None:
        means.append(("measured", np.mean(pred.measured_path, axis=0)))
    # the harmonics the path holds (the rest predict nothing whatever the model says there)
    amplitude = np.hypot(np.asarray(path.a), np.asarray(path.b)).max(axis=1)
    held = [k for k in range(1, path.order + 1) if amplitude[k - 1] >= MIN_AMPLITUDE_M]
    warnings = tuple(model_warnings(model, name, path.omega, path.order, held))
    report = PredictReport(path, pred, tuple(rows), tuple(means), warnings)
    if request.output is None:
        return report
    _write(request, report)
    return replace(report, output=request.output)


def _write(request: PredictRequest, report: PredictReport) -> None:
    """The prediction as a JSON document (``-o``)."""
    import json

    assert request.output is not None
    path, pred = report.path, report.prediction
    doc: dict[str, Any] = {
        "format": "ilctool.prediction/1", "model": Path(request.model_path).name,
        "path": {"target": Path(request.target).name, "period_s": float(path.period_s),
                 "harmonics": int(path.order)},
        "rms_m": {label: dict(zip(AXES, [float(v) for v in (*a, *b)], strict=True))
                  for label, a, b in report.rms_rows},
        "mean_m": {label: dict(zip(AXES[3:], [float(v) for v in mean], strict=True))
                   for label, mean in report.mean_rows},
        "warnings": list(report.warnings)}
    if pred.measured_spread is not None:
        doc["lap_spread_m"] = dict(zip(AXES[3:], [float(v) for v in pred.measured_spread],
                                       strict=True))
    atomic_write_text(request.output, json.dumps(doc, indent=2, sort_keys=True) + "\n",
                      force=request.force)
