r"""Learning on any flight stack: setpoint-offset corrections of a periodic path, over files.

A position-controlled vehicle (Crazyflie, PX4, ArduPilot, the bundled quad) flies the path it
is sent. What learning changes is that path: the corrections are setpoint offsets (inputs
``x, y, z``, m, inertial frame) in the phase of a *nominal path* (the path the user wants,
:class:`~ilctool.core.paths.nominal.NominalPath`), and the flight side flies the *shaped path*
``nominal + v_hat`` (``ilctool export``). The loop a user runs::

    ilctool identify --method reference flight0.csv -o model.json
    ilctool update flight0.csv --model model.json -o corr1.json
    ilctool export corr1.json --format setpoints -o path1.csv     # fly it, log flight1.csv
    ilctool update flight1.csv --model model.json --previous corr1.json -o corr2.json

Pieces:

* :func:`read_flight`: a log's measured and reference positions, its period and phase
  (:func:`~ilctool.core.paths.periodic.detect_periodic`) and the complete laps used (``settle``
  skipped, the last ``circles``, or those inside ``window``).
* :func:`error_fit`: the Fourier fit (outputs ``x, y, z``) of measured position minus the
  **nominal** path at the log's phase. With previous corrections the phase is aligned to the
  shaped path the log flew (:func:`~ilctool.core.paths.periodic.align_phase`), so the error is
  measured against the nominal path, not against the shaped setpoint the log holds. Without, the
  nominal path is the reference the log flew.
* :mod:`ilctool.workflows.setpoint_model`: the closed loop's ``G(j k w)`` per axis from
  ordinary flights (``identify_reference``) and that model's harmonic form at another
  fundamental and order (``model_at``).
* :func:`update_setpoints`: one learning step over files (:class:`SetpointUpdate`; the step of
  a :class:`~ilctool.workflows.learner.Learner` of offsets of the nominal path), the
  corrections file carrying the nominal path.
* :mod:`ilctool.workflows.predict`: the error a path will have before it is flown.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.core.fourier import fit_series
from ilctool.core.paths.circles import estimate_circle
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.paths.periodic import align_phase, detect_periodic, periodic_from_circle
from ilctool.core.paths.segmentation import short_flight_hint
from ilctool.core.types import OMEGA_RTOL, Corrections, FourierFit, HarmonicModel
from ilctool.errors import (
    CorrectionsError,
    IlcError,
    MismatchError,
    OutputExistsError,
    SegmentationError,
)
from ilctool.io.corrections_history import history_for
from ilctool.io.export import EXPORTS, PATH_EXPORTS, write_path_export
from ilctool.io.files import read_corrections, read_model, write_corrections, write_fit
from ilctool.io.outputs import atomic_write_text
from ilctool.workflows.fit_build import build_fit
from ilctool.workflows.learner import Learner, SetpointTarget, request_and_settings
from ilctool.workflows.log_tracks import log_sha256, prefixed, read_role_tracks
from ilctool.workflows.setpoint_model import (
    DEFAULT_HARMONICS,
    DEFAULT_OFFSET_LIMIT_M,
    FRAMES,
    OFFSET_INPUTS,
    auto_order,
    is_setpoint_model,
    model_at,
    model_frame,
    offset_limits,
)
from ilctool.workflows.update import file_ref, outcome_of, report_to_log
from ilctool.workflows.verdicts import (
    closure_warnings,
    drift_from_samples,
    model_warnings,
    order_warnings,
    outcome_warnings,
    with_warnings,
)

if TYPE_CHECKING:
    from ilctool.core.learning.supervised import LawSettings
    from ilctool.core.paths.periodic import PeriodicPath
    from ilctool.io.topics import TopicMap
    from ilctool.workflows.update import UpdateOutcome

__all__ = ["PeriodicFlight", "DEFAULT_OFFSET_LIMIT_M", "SetpointUpdate", "read_flight",
           "error_fit", "offset_limits", "update_setpoints", "nominal_of", "export_corrections",
           "NOMINAL_ORDER"]

log = logging.getLogger(__name__)



# ------------------------------------------------------------------------------------ flights
@dataclass(frozen=True, eq=False)
class PeriodicFlight:
    """What :func:`read_flight` read.

    Attributes
    ----------
    name, sha256 : str
        The log's file name and hash.
    t_ref, reference : (n,), (n, 3) arrays
        Reference stamps (s since the log's start) and positions, m.
    t_meas, measured : (m,), (m, 3) arrays
        Measured stamps and positions.
    path : PeriodicPath
        Period, phase origin and complete laps of the reference.
    laps : tuple of int
        Complete laps used.
    source : dict
        File, sha256, format, topics, stamp (for provenance).
    """

    name: str
    sha256: str
    t_ref: np.ndarray
    reference: np.ndarray
    t_meas: np.ndarray
    measured: np.ndarray
    path: PeriodicPath
    laps: tuple[int, ...]
    source: dict[str, Any]

    @property
    def period_s(self) -> float:
        return float(self.path.period_s)

    def lap_labels(self, t: np.ndarray, path: PeriodicPath | None = None) -> np.ndarray:
        """Lap of each stamp among :attr:`laps` (-1 outside them)."""
        lab = (path or self.path).lap_of(t)
        return np.where(np.isin(lab, self.laps), lab, -1)


def _choose_laps(path: PeriodicPath, settle: int, circles: int | None,
                 window: tuple[float, float] | None, name: str) -> tuple[int, ...]:
    if window is not None:
        laps = tuple(k for k in range(path.laps)
                     if path.span(k)[0] >= window[0] and path.span(k)[1] <= window[1])
        if not laps:
            raise SegmentationError(f"{name}: no complete lap of the {path.period_s:.4g} s path "
                                    f"inside the window {window[0]:g}:{window[1]:g} s "
                                    f"({path.laps} laps in the log)")
        return laps
    laps = tuple(range(settle, path.laps))
    if not laps or (circles is not None and len(laps) < circles):
        hint = short_flight_hint(path.laps, circles or 1, circles is None, unit="lap")
        asked = "" if circles is None else f"; asked for {circles}"
        raise SegmentationError(f"{name}: only {len(laps)} complete lap(s) of the "
                                f"{path.period_s:.4g} s path after skipping {settle} settling "
                                f"lap(s){asked}{hint}")
    return laps if circles is None else laps[-circles:]


def read_flight(path: str | os.PathLike[str], *, topic_map: TopicMap | None = None,
                stamp: str = "header", fmt: str | None = None, settle: int = 1,
                circles: int | None = None, window: tuple[float, float] | None = None,
                settle_s: float = 0.0, path_kind: str = "auto") -> PeriodicFlight:
    """Read a log's measured and reference positions and find its periodic path.

    Parameters
    ----------
    path : path
        The log (any format of :func:`~ilctool.io.readers.open_log`).
    topic_map : TopicMap, optional
        Roles -> topics (``None``: the first preset whose topics the log has).
    stamp, fmt
        As for :func:`~ilctool.workflows.fit.fit_log`.
    settle : int
        Complete laps skipped at the start.
    circles : int, optional
        Use the last ``circles`` complete laps (default all after ``settle``).
    window : (float, float), optional
        Use the complete laps inside ``(t0, t1)``, s since the log's start; the periodic path
        is detected from the reference samples inside it only.
    settle_s : float
        Seconds after the path begins before the first lap starts (the entry transient of a
        vehicle that steps onto its path from a hover; 0: laps start where the path does).
    path_kind : {"auto", "circle", "periodic"}
        ``circle``: refuse a reference that is not a circle
        (:func:`~ilctool.workflows.fit_periodic.detect_path`); any path's phase is
        ``2 pi (t - t0)/T`` here.

    Raises
    ------
    LogFormatError, TopicError, SegmentationError
        One line naming the file.
    """
    p = Path(path)
    tracks = read_role_tracks(p, fmt, topic_map, stamp)
    name, ref, meas = tracks.name, tracks.reference, tracks.measured
    tmap, topics, fmt_name = tracks.topic_map, tracks.topics, tracks.format
    track = replace(ref, name=f"{name}: reference")
    if window is not None:
        # the path is looked for inside the window only: a setpoint that is garbage outside
        # it (NanoBench B2_circle_medium_rep3 extrapolates it 8 m along a line after 31.3 s)
        # does not hide the laps inside
        inside = (ref.t_s >= window[0]) & (ref.t_s <= window[1])
        track = replace(track, t_s=ref.t_s[inside], values=ref.values[inside])
    if path_kind != "auto":
        from ilctool.workflows.fit_periodic import detect_path

        try:
            detect_path(track, path_kind)
        except IlcError as err:
            raise prefixed(err, name) from None
    try:
        try:
            periodic = detect_periodic(track)
        except SegmentationError as first:
            periodic = _circle_path(track, first)
    except IlcError as err:
        raise prefixed(err, name) from None
    if settle_s:
        from ilctool.core.paths.periodic import start_later

        try:
            periodic = start_later(periodic, settle_s)
        except IlcError as err:
            raise prefixed(err, name) from None
    laps = _choose_laps(periodic, settle, circles, window, name)
    ok_r = np.all(np.isfinite(ref.values), axis=1)
    ok_m = np.all(np.isfinite(meas.values), axis=1)
    source = {"file": name, "sha256": log_sha256(p), "format": fmt_name, "preset": tmap.name,
              "topics": {k: v for k, v in topics.items() if v is not None}, "stamp": stamp}
    return PeriodicFlight(name=name, sha256=str(source["sha256"]), t_ref=ref.t_s[ok_r],
                  reference=ref.values[ok_r], t_meas=meas.t_s[ok_m], measured=meas.values[ok_m],
                  path=periodic, laps=laps, source=source)


def _circle_path(track: Any, refused: Exception) -> PeriodicPath:
    """A reference :func:`~ilctool.core.paths.periodic.detect_periodic` refused, as a circle if it
    is one with a complete round (fewer than 1.5 rounds do not repeat themselves; a circle's
    geometry is enough); else the refusal."""
    try:
        return periodic_from_circle(track, estimate_circle(track))
    except IlcError:
        raise refused from None


#: Harmonics of the nominal path taken from a flight's reference (at most): as many as a
#: setpoint-offset model carries, so identify, update and predict count the same.
NOMINAL_ORDER = DEFAULT_HARMONICS


def nominal_of(flight: PeriodicFlight, order: int = NOMINAL_ORDER) -> NominalPath:
    """The reference a flight flew over its laps used, as a nominal path in their phase
    (least-squares series of order ``order``, capped at a quarter of the samples of a lap)."""
    lab = flight.lap_labels(flight.t_ref)
    sel = lab >= 0
    per_lap = int(np.sum(sel)) // max(len(flight.laps), 1)
    n = max(1, min(order, per_lap // 4))
    coef = fit_series(flight.path.phase(flight.t_ref[sel]), flight.reference[sel], n)
    return NominalPath(flight.period_s, coef.a0, coef.a, coef.b)


def _aligned(flight: PeriodicFlight, flown: NominalPath) -> PeriodicPath:
    """The flight's phase moved onto the phase of the path it flew (``flown``): the
    detection's path model (the reference over the complete laps,
    :func:`~ilctool.core.paths.periodic.detect_periodic`) aligned to it."""
    return align_phase(flight.path, flown.evaluate)


# --------------------------------------------------------------------------------------- fits
def error_fit(flight: PeriodicFlight, nominal: NominalPath, order: int,
              flown: NominalPath | None = None) -> FourierFit:
    r"""Fourier fit of measured position minus the nominal path at the flight's phase.

    Parameters
    ----------
    flight : PeriodicFlight
    nominal : NominalPath
        The path wanted; the error is ``p(t) - nominal(theta(t))``, outputs ``x, y, z``, m.
    order : int
        Harmonics fitted.
    flown : NominalPath, optional
        The path the log flew (the shaped path), if not ``nominal`` itself: the phase is
        aligned to it. ``None`` and a ``nominal`` that is the flight's own reference
        (:func:`nominal_of`) keep the flight's phase.

    Raises
    ------
    MismatchError
        The flight's period differs from the nominal path's.
    FitError
        Too few samples for the order.
    """
    if abs(flight.period_s - nominal.period_s) > OMEGA_RTOL * nominal.period_s:
        raise MismatchError(f"{flight.name}: period {flight.period_s:.4f} s differs from the "
                            f"nominal path's {nominal.period_s:.4f} s")
    path = _aligned(flight, flown) if flown is not None else flight.path
    lab = flight.lap_labels(flight.t_meas, path)
    # align_phase recounts the laps: use those of the aligned phase that lie within the laps
    # chosen (half a period of slack either side)
    if flown is not None:
        first = flight.path.span(flight.laps[0])[0] - 0.5 * path.period_s
        last = flight.path.span(flight.laps[-1])[1] + 0.5 * path.period_s
        inside = [k for k in range(path.laps)
                  if path.span(k)[0] >= first and path.span(k)[1] <= last]
        lap_all = path.lap_of(flight.t_meas)
        lab = np.where(np.isin(lap_all, inside), lap_all, -1)
    sel = lab >= 0
    if not np.any(sel):
        from ilctool.errors import SegmentationError

        raise SegmentationError(f"{flight.name}: no measured samples in the laps used")
    t = flight.t_meas[sel]
    theta = path.phase(t)
    err = flight.measured[sel] - nominal.evaluate(theta)
    coef = fit_series(theta, err, order, groups=lab[sel])
    circles = tuple(int(c) for c in np.unique(lab[sel]))
    source = {**flight.source, "samples": int(t.shape[0]), "frame": "inertial",
              "phase": {**path.describe(), "definition": "2 pi (t - t0) / period_s"},
              "window_s": [float(t[0]), float(t[-1])]}
    residuals = err - coef.evaluate(theta)
    notes = (drift_from_samples(err, residuals, lab[sel], OFFSET_INPUTS)
             if coef.se_method == "circle-spread" else [])
    notes += closure_warnings(path.drift_m, path.period_s)
    return build_fit(coef, err, outputs=OFFSET_INPUTS, omega=nominal.omega, circles=circles,
                     frame="inertial", phase=source["phase"], source=source, warnings=notes)


# ------------------------------------------------------------------------------------- update
def _nominal_from(corr: Corrections, name: str) -> NominalPath:
    if not corr.nominal:
        raise CorrectionsError(f"{name}: corrections hold no nominal path (not setpoint "
                               "offsets of a path; written by an update of another model?)")
    try:
        return NominalPath.from_dict(corr.nominal)
    except CorrectionsError as err:
        raise CorrectionsError(f"{name}: {err}") from None


@dataclass(frozen=True)
class SetpointUpdate:
    """The files and options of one setpoint-offset update (:func:`update_setpoints`).

    Attributes
    ----------
    log_path : path
        The flight of the last iteration.
    model_path, model
        The setpoint-offset model file (and its content when already read).
    previous_path : path, optional
        The corrections flown in that flight (its shaped path); none for the first flight.
    order : int or "auto"
        Harmonics of the error fitted and corrected (``auto``: those of the model,
        :func:`~ilctool.workflows.setpoint_model.auto_order`).
    frame : str
        Frame of the offsets: must be the model's and the previous corrections'.
    read_options : mapping, optional
        Keyword arguments of :func:`read_flight` (topic_map, stamp, fmt, settle, circles,
        window).
    limits : mapping, optional
        Largest offset per axis, m (default :data:`DEFAULT_OFFSET_LIMIT_M` each); an update
        whose shaped path would exceed one is refused (nothing is written).
    save_fit : path, optional
        Also write the error fit.
    force : bool
        Overwrite existing outputs.
    history_dir : path, optional
        Earlier corrections files to roll back into (default: the chain of ``previous_path``
        files, :func:`ilctool.io.corrections_history.history_for`).
    trajectory : NominalTrajectory, optional
        The flight flew this uploaded trajectory once (``--nominal TRAJ.csv``): the error is
        measured against it over its pass
        (:func:`ilctool.workflows.update_nominal.pass_error_fit`; ``read_options`` give the
        topic map, stamp, format and window), and the corrections' nominal path carries its
        record.
    max_gap_s : float
        With ``trajectory``: longest gap between measured samples inside the pass, s.
    """

    log_path: str | os.PathLike[str]
    model_path: str | os.PathLike[str]
    model: HarmonicModel | None = None
    previous_path: str | os.PathLike[str] | None = None
    order: int | str = 1
    frame: str = "inertial"
    read_options: Mapping[str, Any] | None = None
    limits: Mapping[str, float] | None = None
    save_fit: str | os.PathLike[str] | None = None
    force: bool = False
    history_dir: str | os.PathLike[str] | None = None
    trajectory: Any = None
    max_gap_s: float = 0.25


def update_setpoints(output: str | os.PathLike[str], request: SetpointUpdate | None = None, *,
                     settings: LawSettings | None = None, **fields: Any
                     ) -> tuple[UpdateOutcome, FourierFit, Path]:
    """One learning step of setpoint offsets over files (``ilctool update`` with such a model).

    The log's error is measured against the nominal path (the previous corrections' one, else
    the reference the log flew), a :class:`~ilctool.workflows.learner.Learner` of offsets of
    that path (:meth:`~ilctool.workflows.learner.Learner.for_setpoints`: fixed gamma or
    Kalman, the convergence monitor, a rollback, the limits) gives the next offsets, and the
    corrections file carries the nominal path and the frame beside the filter state and the
    monitor's record, so each call is stateless: everything the next one needs is in the
    files. Every check runs before a file is written.

    Parameters
    ----------
    output : path
        Corrections file to write.
    request : SetpointUpdate, optional
        The files and options; without it, keyword arguments are its fields.
    settings : LawSettings, optional
        The law and the monitor; without it, law keywords (``gamma``, default 0.3,
        ``method``, ``options``, ``law``, ``process_noise``, ``alpha``, ``on_divergence``)
        are its fields (:func:`~ilctool.workflows.learner.law_settings`).

    Returns
    -------
    (UpdateOutcome, FourierFit, Path)
        The step, the error fit it learned from, the corrections file written.

    Raises
    ------
    OutputExistsError, MismatchError, LimitError, IlcError
        One line; nothing is written.
    """
    r, s = request_and_settings(SetpointUpdate, request, settings, fields, gamma=0.3)
    for target in (output, r.save_fit):
        if target and Path(target).exists() and not r.force:
            raise OutputExistsError(f"{target}: already exists (use --force to overwrite)")
    model_name = Path(r.model_path).name
    model = r.model
    if model is None:
        read = read_model(r.model_path)
        if not isinstance(read, HarmonicModel):
            raise MismatchError(f"{model_name}: not a setpoint-offset model")
        model = read
    if not is_setpoint_model(model):
        raise MismatchError(f"{model_name}: model inputs ({', '.join(model.inputs)}) are not "
                            f"setpoint offsets ({', '.join(OFFSET_INPUTS)})")
    frame = r.frame
    if frame not in FRAMES:
        raise MismatchError(f"setpoint offsets are learned in the {' or '.join(FRAMES)} frame, "
                            f"not {frame!r}")
    if model_frame(model) != frame:
        raise MismatchError(f"{model_name}: model is in the {model_frame(model)} frame, the "
                            f"update in the {frame} frame")
    order = auto_order(model) if r.order == "auto" else int(r.order)
    previous = None
    if r.previous_path is not None:
        prev_name = Path(r.previous_path).name
        previous = read_corrections(r.previous_path)
        if tuple(previous.inputs) != OFFSET_INPUTS:
            raise MismatchError(f"{prev_name}: corrections inputs ({', '.join(previous.inputs)})"
                                f" differ from the model inputs ({', '.join(model.inputs)})")
        if (previous.frame or "inertial") != frame:
            raise MismatchError(f"{prev_name}: corrections are in the {previous.frame} frame, "
                                f"the update in the {frame} frame")
        _nominal_from(previous, prev_name)  # refused early: corrections of another kind
        if previous.order != order:
            raise MismatchError(f"{prev_name}: corrections have order {previous.order}, the "
                                f"update fits order {order}")
    if r.trajectory is not None:
        from ilctool.workflows.update_nominal import pass_error_fit

        opts = dict(r.read_options or {})
        fit, nominal_doc, flight_name, flight_sha = pass_error_fit(
            r.log_path, r.trajectory, previous=previous,
            previous_name=Path(r.previous_path or "").name, order=order,
            topic_map=opts.get("topic_map"), stamp=opts.get("stamp", "header"),
            fmt=opts.get("fmt"), window=opts.get("window"), max_gap_s=r.max_gap_s)
        nominal = NominalPath.from_dict(nominal_doc)
        flight: PeriodicFlight | None = None
    else:
        fit, nominal, flight_name, flight_sha, flight = _flight_fit(
            r.log_path, r.read_options, previous, r.previous_path, order)
        nominal_doc = nominal.as_dict()
    harmonic = model_at(model, nominal.omega, order)
    provenance = {"tool": "ilctool update", "fit": {"file": flight_name,
                                                   "sha256": flight_sha, "kind": "log"},
                  "model": file_ref(r.model_path),
                  "previous": None if r.previous_path is None else file_ref(r.previous_path)}
    # only corrections of this nominal path (a --history directory may hold other paths')
    history = [c for c in history_for(r.previous_path, r.history_dir, s.on_divergence)
               if c.corrections.nominal == nominal_doc]
    learner = Learner(harmonic, settings=s, previous=previous, history=history,
                      limits=offset_limits(r.limits), target=SetpointTarget(nominal_doc, frame),
                      report=report_to_log)
    outcome = outcome_of(learner.advance(fit, provenance=provenance))
    outcome = with_warnings(outcome, _update_warnings(flight, nominal, fit, model, model_name,
                                                      order, previous, outcome))
    if r.save_fit:
        write_fit(r.save_fit, fit, force=r.force)
    written = write_corrections(output, outcome.corrections, force=r.force)
    return outcome, fit, written


def _flight_fit(log_path: str | os.PathLike[str], read_options: Mapping[str, Any] | None,
                previous: Corrections | None, previous_path: str | os.PathLike[str] | None,
                order: int) -> tuple[FourierFit, NominalPath, str, str, PeriodicFlight]:
    """A periodic log's error fit against the nominal path (the previous corrections' one,
    else the reference it flew), the nominal path, the log's name and sha256, the flight."""
    flight = read_flight(log_path, **dict(read_options or {}))
    if previous is None:
        nominal = nominal_of(flight)
        fit = error_fit(flight, nominal, order)
    else:
        nominal = _nominal_from(previous, Path(previous_path or "").name)
        if abs(flight.period_s - nominal.period_s) > OMEGA_RTOL * nominal.period_s:
            raise MismatchError(f"{flight.name}: period {flight.period_s:.4f} s differs from "
                                f"the {nominal.period_s:.4f} s of {Path(previous_path or '').name}")
        flown = nominal.shaped(previous.r0, previous.r, previous.s)
        fit = error_fit(flight, nominal, order, flown=flown)
    return fit, nominal, flight.name, flight.sha256, flight


def _update_warnings(flight: PeriodicFlight | None, nominal: NominalPath, fit: FourierFit,
                     model: HarmonicModel, model_name: str, order: int,
                     previous: Corrections | None, outcome: UpdateOutcome) -> list[str]:
    """What a setpoint-offset update found questionable (:mod:`ilctool.workflows.verdicts`):
    its model, error left above its order (a periodic ``flight``; not for a pass of a
    trajectory), the error drifting over the laps, the monitor."""
    notes = model_warnings(model, model_name, nominal.omega, order)
    flown = None if previous is None else nominal.shaped(previous.r0, previous.r, previous.s)
    higher = min(order + 3, NOMINAL_ORDER)
    if flight is not None and higher > order:
        notes += order_warnings(error_fit(flight, nominal, higher, flown=flown), order)
    notes += list(fit.warnings)
    return notes + outcome_warnings(outcome)


def export_corrections(corrections_path: str | os.PathLike[str], kind: str,
                       output: str | os.PathLike[str], *, nominal_only: bool = False,
                       rate_hz: float = 100.0, force: bool = False, frame: str = "enu") -> Path:
    """``ilctool export``: a corrections file as a setpoint table (z-up ENU, or ``frame="ned"``
    for PX4 / ArduPilot local NED setpoints), Crazyflie trajectory (the shaped path) or ROS 2
    parameters.

    Raises
    ------
    OutputExistsError, CorrectionsError
        One line; nothing is written.
    """
    if Path(output).exists() and not force:
        raise OutputExistsError(f"{output}: already exists (use --force to overwrite)")
    corr = read_corrections(corrections_path)
    name = Path(corrections_path).name
    if kind in PATH_EXPORTS:
        nominal = _nominal_from(corr, name)
        return write_path_export(output, kind, nominal, corr, nominal_only=nominal_only,
                                 rate_hz=rate_hz, force=force, frame=frame)
    if kind in EXPORTS:
        from ilctool.errors import CorrectionsError

        if nominal_only:
            raise CorrectionsError(f"--nominal applies to {', '.join(PATH_EXPORTS)}, not {kind}")
        if frame != "enu":
            raise CorrectionsError(f"--frame {frame} applies to --format setpoints, not {kind}")
        return atomic_write_text(output, EXPORTS[kind][0](corr), force=force)
    raise CorrectionsError(f"unknown export {kind!r}; choose one of "
                           f"{', '.join([*PATH_EXPORTS, *EXPORTS])}")


__getattr__ = deprecated_names(__name__, globals(), {"Flight": "PeriodicFlight"})
