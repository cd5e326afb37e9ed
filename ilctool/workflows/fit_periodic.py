r"""Any periodic path, any error frame, the order from the data: the parts of ``fit`` beyond
the paper's circle.

:func:`~ilctool.workflows.fit.fit_log` and :func:`~ilctool.workflows.fit.fit_arrays` call
these when asked for ``path="periodic"`` (or ``"auto"`` on a reference that is not a circle),
a frame other than the circle's rotating one, or ``order="auto"``; a circle in its rotating
frame at a given order takes the paper's way, unchanged.

- Path and phase: a circle keeps the angle phase of :mod:`ilctool.core.paths.segmentation`; any
  other closed path gets :func:`ilctool.core.paths.periodic.detect_periodic`'s
  :math:`\theta = 2\pi (t - t_0)/T` (optionally aligned to a nominal path), its complete laps
  chosen by the same ``circles`` / ``settle`` / ``window`` / ``iteration`` rules as circles.
- Frames (:mod:`ilctool.core.paths.frames`): ``rotating`` (circles only), ``inertial``, ``path``.
- Order: an integer, or ``"auto"`` (:func:`ilctool.core.order.choose_order`).

The fit records ``frame``, ``phase`` (kind, period, t0, laps) and, for ``--order auto``,
``order_choice`` (what was picked and why).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool.core.fourier import fit_series
from ilctool.core.order import DEFAULT_CAP, OrderChoice, choose_order
from ilctool.core.paths.circles import (
    Circle,
    Track,
    check_finite,
    check_gaps,
    check_stamps,
    drop_duplicate_samples,
    estimate_circle,
)
from ilctool.core.paths.frames import (
    FRAME_OUTPUTS,
    FRAMES,
    FrameError,
    circle_tangent,
    inertial_error,
    path_axes,
    rotating_to_inertial,
    to_path_frame,
)
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.paths.periodic import PeriodicPath, align_phase, detect_periodic, lap_table
from ilctool.core.paths.segmentation import (
    CircleTable,
    IterationSegment,
    Plan,
    SegmentOptions,
    Selection,
    circle_table,
    iteration_segments,
    segment,
    select_circles,
)
from ilctool.core.types import FourierFit
from ilctool.errors import CorrectionsError, FitError, IlcError, SegmentationError
from ilctool.io.setpoints import read_setpoints
from ilctool.workflows.fit_build import build_fit
from ilctool.workflows.verdicts import closure_warnings, drift_from_samples

if TYPE_CHECKING:
    from ilctool.core.paths.nominal import NominalPath

__all__ = ["PATHS", "PATH_REASONS", "PathDetection", "detect_path", "PeriodicPlan",
           "fit_warnings",
           "check_path_options", "plan_path", "LapTracks", "fit_plan", "fit_in_frame",
           "circle_phase_record", "is_paper_case", "load_nominal", "NOMINAL_PERIOD_RTOL",
           "PeriodicDescription", "describe_periodic"]

#: Largest relative difference between the log's period and a nominal path's.
NOMINAL_PERIOD_RTOL = 0.01

#: What ``path`` may be.
PATHS: tuple[str, ...] = ("auto", "circle", "periodic")


@dataclass(frozen=True, eq=False)
class PeriodicPlan:
    """The reference's part of a periodic segmentation: path, laps, iterations, selection
    (the periodic counterpart of :class:`~ilctool.core.paths.segmentation.Plan`)."""

    path: PeriodicPath
    table: CircleTable
    iterations: tuple[IterationSegment, ...]
    selection: Selection


def check_path_options(path: str, frame: str | None, order: int | str,
                       outputs: tuple[str, ...], nominal: NominalPath | None = None) -> None:
    """Refuse unknown path kinds, frames and orders, and outputs a frame cannot give.

    Raises
    ------
    SegmentationError, FitError
        One line saying what is allowed.
    """
    if path not in PATHS:
        raise SegmentationError(f"path must be one of {', '.join(PATHS)}, got {path!r}")
    if frame is not None and frame not in FRAMES:
        raise SegmentationError(f"frame must be one of {', '.join(FRAMES)}, got {frame!r}")
    if frame not in (None, "rotating") and any(o in ("p", "q") for o in outputs):
        raise SegmentationError("outputs p and q are the pendulum's in the rotating frame; "
                                f"the {frame} frame fits x, y, z errors only")
    if path == "periodic" and frame == "rotating":
        raise SegmentationError("the rotating frame is the circle's; use --frame inertial or "
                                "--frame path for a periodic path")
    if nominal is not None and path != "periodic":
        raise SegmentationError("a nominal path aligns the phase of a periodic path: use it "
                                "with --path periodic")
    if order != "auto" and (isinstance(order, bool) or not isinstance(order, (int, np.integer))
                            or order < 0):
        raise FitError(f"order must be a non-negative integer or 'auto', got {order!r}")


def is_paper_case(plan: Plan | PeriodicPlan, frame: str | None, order: int | str) -> bool:
    """Whether this is the paper's case (a circle, rotating frame, given order)."""
    return isinstance(plan, Plan) and frame in (None, "rotating") and order != "auto"


def _laps_message(err: SegmentationError) -> SegmentationError:
    """The circle selection's message with "lap" for "circle"."""
    return SegmentationError(str(err).replace("circle", "lap").replace("--laps", "--circles"))


#: Why :func:`detect_path` chose the path it did.
PATH_REASONS: tuple[str, ...] = ("circle", "asked-periodic", "not-a-circle", "no-complete-round")


@dataclass(frozen=True, eq=False)
class PathDetection:
    """Which path a reference is taken as, and why (:func:`detect_path`).

    Attributes
    ----------
    kind : {"circle", "periodic"}
    reason : str
        One of :data:`PATH_REASONS`: ``circle`` (a circle with a complete round),
        ``asked-periodic`` (``path="periodic"``), ``not-a-circle`` (the circle fit refused
        the reference), ``no-complete-round`` (a circle that never completes a round, such
        as a figure-eight seen from its centre).
    detail : str
        The one-line refusal of the circle (``""`` for a circle or when not asked).
    circle : Circle, optional
        The circle (``kind == "circle"``).
    table : CircleTable, optional
        Its complete circles.
    """

    kind: str
    reason: str
    detail: str = ""
    circle: Circle | None = None
    table: CircleTable | None = None


def detect_path(reference: Track, path: str = "auto", *,
                min_radius_m: float = 0.05) -> PathDetection:
    """The one detection of a reference's path: a circle, or a periodic path, with the
    reason (``path``: ``"circle"`` insists on a circle, ``"periodic"`` takes any periodic
    path, ``"auto"`` a circle when the reference is one with a complete round, else
    periodic).

    Raises
    ------
    LogFormatError
        Bad stamps.
    SegmentationError
        ``path="circle"`` and the reference is not a circle (the circle fit's reason).
    """
    if path not in PATHS:
        raise SegmentationError(f"path must be one of {', '.join(PATHS)}, got {path!r}")
    if path == "periodic":
        check_stamps(reference)
        return PathDetection("periodic", "asked-periodic")
    reference = drop_duplicate_samples(reference)
    check_stamps(reference)
    try:
        circle = estimate_circle(reference, min_radius_m=min_radius_m)
    except SegmentationError as err:
        if path == "circle":
            raise
        return PathDetection("periodic", "not-a-circle", str(err))
    table = circle_table(reference, circle)
    if table.count == 0 and path == "auto":
        return PathDetection("periodic", "no-complete-round",
                             "no complete circle: the reference never completes a round of "
                             f"its {circle.radius:.3g} m circle")
    return PathDetection("circle", "circle", "", circle, table)


def plan_path(reference: Track, *, iteration: Track | None, options: SegmentOptions,
              default_iteration: int | None, path: str,
              nominal: NominalPath | None = None) -> Plan | PeriodicPlan:
    """Find the circle (``path="circle"``), the periodic path (``"periodic"``), or the circle
    and, if the reference is not one, the periodic path (``"auto"``); then the laps,
    iterations and selection.

    The periodic phase starts at the first complete lap; given ``nominal`` (the path a
    corrections file or setpoint table describes, :func:`load_nominal`) it is the nominal
    path's own phase instead (:func:`~ilctool.core.paths.periodic.align_phase`), so coefficients
    of logs of the same path compare harmonic by harmonic.

    Raises
    ------
    LogFormatError, SegmentationError
        Bad stamps; no circle / no periodic path (for ``"auto"``: both reasons); too few
        complete laps; bad window or iteration; a nominal path of another period or shape.
    """
    detection = detect_path(reference, path, min_radius_m=options.min_radius_m)
    if detection.kind == "circle":
        assert detection.circle is not None and detection.table is not None
        for tr in [iteration] if iteration is not None and len(iteration) else []:
            check_stamps(tr)
        segs = iteration_segments(detection.table, iteration, default_iteration)
        selection = select_circles(detection.table, segs, circles=options.circles,
                                   settle=options.settle, iteration=options.iteration,
                                   window=options.window, settle_time_s=options.settle_time_s)
        return Plan(detection.circle, detection.table, segs, selection)
    circle_reason = detection.detail
    for tr in [reference] + ([iteration] if iteration is not None and len(iteration) else []):
        check_stamps(tr)
    try:
        found = detect_periodic(reference)
        if nominal is not None:
            if abs(found.period_s - nominal.period_s) > NOMINAL_PERIOD_RTOL * nominal.period_s:
                raise SegmentationError(
                    f"the reference's period {found.period_s:.4f} s is not the nominal path's "
                    f"{nominal.period_s:.4f} s")
            found = align_phase(found, nominal.evaluate)
    except SegmentationError as err:
        if circle_reason:
            raise SegmentationError(f"{circle_reason}; {err}") from None
        raise
    table = lap_table(found, reference)
    segs = iteration_segments(table, iteration, default_iteration)
    try:
        selection = select_circles(table, segs, circles=options.circles, settle=options.settle,
                                   iteration=options.iteration, window=options.window,
                                   settle_time_s=options.settle_time_s)
    except SegmentationError as err:
        raise _laps_message(err) from None
    return PeriodicPlan(found, table, segs, selection)


def load_nominal(file: str | os.PathLike[str]) -> NominalPath:
    """The path a corrections file (``.json``: its nominal path shaped by its setpoint
    offsets, the path the next flight flies) or a setpoint table (``.csv``, one period) describes.

    Raises
    ------
    FileFormatError, CorrectionsError
        Unreadable file; corrections without a nominal path (one line naming the file).
    """
    from pathlib import Path

    p = Path(file)
    if p.suffix.lower() == ".json":
        from ilctool.io.files import read_corrections
        from ilctool.io.setpoints import shaped_path

        corr = read_corrections(p)
        # Corrections.nominal: setpoint offsets of a path
        nominal: Mapping[str, Any] | None = getattr(corr, "nominal", None)
        if not nominal:
            raise CorrectionsError(f"{p.name}: corrections hold no nominal path (setpoint "
                                   "offsets of a path carry one)")
        try:
            return shaped_path(NominalPath.from_dict(nominal), corr)
        except IlcError as err:  # CorrectionsError, MismatchError
            raise type(err)(f"{p.name}: {err}") from None
    table = read_setpoints(p)
    try:
        return NominalPath.from_samples(table.position, table.period_s,
                                        order=min(len(table) // 2, 64))
    except CorrectionsError as err:
        raise CorrectionsError(f"{p.name}: {err}") from None


@dataclass(frozen=True, eq=False)
class PeriodicDescription:
    """What ``ilctool inspect --path periodic|auto`` shows of a reference: the periodic path
    (or why there is none), the span of the reference, s since the log's start, and the
    learning iterations with the complete laps of the path inside each
    (:func:`~ilctool.core.paths.segmentation.iteration_segments` over the laps, what
    ``fit --path periodic`` selects from; their ``circles`` are lap indices)."""

    path: PeriodicPath | None
    problem: str | None
    t_first: float
    t_last: float
    iterations: tuple[IterationSegment, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable view (``inspect --json``)."""
        p = self.path
        if p is None:
            return {"problem": self.problem}
        return {**p.describe(), "laps_s": [list(p.span(k)) for k in range(p.laps)],
                "drift_m": [float(v) for v in p.drift_m], "extent_m": p.extent_m,
                "tolerance_m": p.tolerance_m,
                "excluded_s": [[self.t_first, p.t_start], [p.t_end, self.t_last]],
                "iterations": [{"iteration": s.iteration,
                                "start_s": s.start if np.isfinite(s.start) else None,
                                "end_s": s.end if np.isfinite(s.end) else None,
                                "laps": list(s.circles)} for s in self.iterations]}


def describe_periodic(reference: Track, iteration: Track | None = None,
                      default_iteration: int | None = None) -> PeriodicDescription:
    """:func:`~ilctool.core.paths.periodic.detect_periodic` of ``reference``, a refusal kept as
    its one-line reason instead of raised; with the iteration segments of its laps
    (``iteration``: the iteration topic's track, ``default_iteration``: the number of a log
    without one, as for :func:`~ilctool.core.paths.segmentation.iteration_segments`)."""
    t = reference.t_s
    first, last = (float(t[0]), float(t[-1])) if t.size else (float("nan"), float("nan"))
    try:
        check_stamps(reference)
        found = detect_periodic(reference)
    except SegmentationError as err:
        return PeriodicDescription(None, f"no periodic reference: {err}".replace(
            "no periodic reference: no periodic reference: ", "no periodic reference: "),
            first, last)
    segs = iteration_segments(lap_table(found, reference), iteration, default_iteration)
    return PeriodicDescription(found, None, first, last, segs)


def circle_phase_record(circle: Circle) -> dict[str, Any]:
    """The phase record of a circle (the paper's angle phase)."""
    return {"kind": "circle", "definition": "theta = unwrap(atan2(y_ref - cy, x_ref - cx))",
            "omega": circle.omega, "period_s": circle.period_s, "cx": circle.cx,
            "cy": circle.cy}


def _error(plan: Plan | PeriodicPlan, reference: Track, measured: Track,
           pendulum: Track | None, iteration: Track | None, options: SegmentOptions,
           frame: str) -> tuple[FrameError, np.ndarray, float | None]:
    """The error in ``frame`` over the selection, its inertial form (n, 3) and ``p_bar``."""
    if isinstance(plan, Plan):
        if frame == "rotating":
            err = segment(reference, measured, pendulum=pendulum, iteration=iteration,
                          options=options, plan=plan).error
            xyz = (rotating_to_inertial(err) if all(o in err.outputs for o in "uvw")
                   else np.full((err.t_s.size, 3), np.nan))
            return (FrameError("rotating", err.t_s, err.theta, err.groups, err.outputs,
                               err.values), xyz, err.p_bar)
        full = segment(reference, measured, iteration=iteration, plan=plan,
                       options=replace(options, outputs=("u", "v", "w"))).error
        xyz = rotating_to_inertial(full)
        values = xyz
        if frame == "path":
            axes = path_axes(circle_tangent(full.theta, plan.circle.omega),
                             np.array([0.0, 0.0, 1.0]))
            values = np.einsum("nij,nj->ni", axes, xyz)
        return (FrameError(frame, full.t_s, full.theta, full.groups, FRAME_OUTPUTS[frame],
                           values), xyz, None)
    sel = plan.selection
    t0, t1 = sel.t_start, sel.t_end
    check_stamps(measured)
    for tr in (reference, measured):
        check_finite(tr, t0 - options.max_gap_s, t1 + options.max_gap_s, [0, 1, 2])
        check_gaps(tr, t0, t1, options.max_gap_s)
    t, xyz = inertial_error(measured, reference, t0, t1)
    theta = plan.path.phase(t)
    groups = np.searchsorted(plan.table.bounds, t, side="right") - 1
    values = xyz if frame == "inertial" else to_path_frame(xyz, theta, plan.path.model)
    return (FrameError(frame, t, theta, groups.astype(np.int64), FRAME_OUTPUTS[frame], values),
            xyz, None)


def fit_in_frame(plan: Plan | PeriodicPlan, reference: Track, measured: Track,
                 pendulum: Track | None, iteration: Track | None, options: SegmentOptions,
                 *, frame: str | None, order: int | str, order_cap: int = DEFAULT_CAP,
                 source: Mapping[str, Any]) -> FourierFit:
    """The error over the selected laps in ``frame``, its order and its Fourier fit.

    Parameters
    ----------
    plan : Plan or PeriodicPlan
        From :func:`plan_path`.
    reference, measured, pendulum, iteration : Track
        As for :func:`~ilctool.core.paths.segmentation.segment`.
    options : SegmentOptions
    frame : str or None
        ``None``: ``rotating`` for a circle, ``inertial`` for a periodic path.
    order : int or "auto"
    order_cap : int
        Highest order ``"auto"`` tests.
    source : mapping
        Completed with ``samples``, the circle or the path, and ``p_bar``.

    Raises
    ------
    LogFormatError, SegmentationError, FitError
        One line (the caller prefixes the file name).
    """
    if frame is None:
        frame = "rotating" if isinstance(plan, Plan) else "inertial"
    if frame == "rotating" and not isinstance(plan, Plan):
        raise SegmentationError("the reference is not a circle: the rotating frame is the "
                                "circle's; use --frame inertial or --frame path")
    choice: OrderChoice | None = None
    err, xyz, p_bar = _error(plan, reference, measured, pendulum, iteration, options, frame)
    if order == "auto":
        choice = choose_order(err.theta, err.values, err.groups, err.outputs, cap=order_cap)
        n = choice.order
    else:
        n = int(order)
    # One lap: its samples are in time order, autocorrelated -> Newey-West errors (as circles).
    coef = fit_series(err.theta, err.values, n, groups=err.groups, single_se="newey-west")
    y = err.values
    src: dict[str, Any] = {**source, "samples": int(y.shape[0])}
    if isinstance(plan, Plan):
        c = plan.circle
        src["circle"] = {"cx": c.cx, "cy": c.cy, "z0": c.z0, "radius": c.radius,
                         "omega": c.omega}
        omega, phase = c.omega, circle_phase_record(c)
    else:
        pp = plan.path
        src["path"] = {"period_s": pp.period_s, "t0_s": pp.t0_s, "laps": pp.laps,
                       "center": [float(v) for v in pp.model.a0], "extent_m": pp.extent_m}
        omega, phase = pp.omega, pp.describe()
    if p_bar is not None:
        src["p_bar"] = p_bar
    # the horizontal error is the inertial one's, whatever the frame fitted
    peak_h = (float(np.max(np.hypot(xyz[:, 0], xyz[:, 1]))) if np.all(np.isfinite(xyz))
              else None)
    notes = fit_warnings(plan, reference, err.values, err.theta, err.groups, err.outputs, coef)
    return build_fit(coef, y, outputs=err.outputs, omega=omega, circles=plan.selection.circles,
                     frame=frame, phase=phase, source=src, peak_horizontal=peak_h,
                     order_choice=None if choice is None else choice.describe(),
                     warnings=notes)


def fit_warnings(plan: Plan | PeriodicPlan, reference: Track, values: np.ndarray,
                 theta: np.ndarray, groups: np.ndarray, outputs: tuple[str, ...],
                 coef: Any) -> list[str]:
    """What a fit found questionable (:mod:`ilctool.workflows.verdicts`): the error's mean
    drifting over the laps averaged beyond its standard error, a reference that does not
    close at the lap period."""
    unit = "circle" if isinstance(plan, Plan) else "lap"
    residuals = values - coef.evaluate(theta)
    notes = (drift_from_samples(values, residuals, groups, outputs, unit)
             if coef.se_method == "circle-spread" else [])
    if isinstance(plan, PeriodicPlan):
        return notes + closure_warnings(plan.path.drift_m, plan.path.period_s)
    # a circle's reference must come back to its height after each round (not a helix)
    bounds = plan.table.bounds[[*plan.selection.circles, plan.selection.circles[-1] + 1]]
    z = np.interp(bounds, reference.t_s, reference.values[:, 2])
    per_lap = float(np.mean(np.diff(z))) if z.size > 1 else 0.0
    return notes + closure_warnings([0.0, 0.0, per_lap], plan.circle.period_s, unit)


@dataclass(frozen=True, eq=False)
class LapTracks:
    """The tracks a fit over laps reads, s on the reference's clock (as for
    :func:`~ilctool.core.paths.segmentation.segment`).

    Attributes
    ----------
    reference, measured : Track
        Positions (x, y, z), m.
    pendulum : Track, optional
        Pendulum ``p, q`` relative to its base, m (outputs ``p``, ``q``).
    iteration : Track, optional
        The iteration number signal.
    """

    reference: Track
    measured: Track
    pendulum: Track | None = None
    iteration: Track | None = None


def fit_plan(plan: Plan | PeriodicPlan, tracks: LapTracks, options: SegmentOptions, *,
             frame: str | None, order: int | str, order_cap: int = DEFAULT_CAP,
             source: Mapping[str, Any]) -> FourierFit:
    """Steps 4-5 of a fit: the paper's case (a circle, rotating frame, given order) as the
    paper does it, anything else by :func:`fit_in_frame` (``options.outputs``: the outputs
    of the paper's case).

    Raises
    ------
    LogFormatError, SegmentationError, FitError
        One line (the caller prefixes the file name).
    """
    ref, meas, pend, it = tracks.reference, tracks.measured, tracks.pendulum, tracks.iteration
    if not is_paper_case(plan, frame, order):
        return fit_in_frame(plan, ref, meas, pend, it, options, frame=frame, order=order,
                            order_cap=order_cap, source=source)
    assert isinstance(plan, Plan) and not isinstance(order, str)
    return _paper_fit(plan, tracks, options, order, source)


def _paper_fit(plan: Plan, tracks: LapTracks, options: SegmentOptions, order: int,
               source: Mapping[str, Any]) -> FourierFit:
    """The rotating-frame error over the selected circles, its Fourier fit, and the
    :class:`FourierFit`: coefficients, error statistics over the circles averaged, and
    ``source`` completed with the samples, the circle and ``p_bar``."""
    seg = segment(tracks.reference, tracks.measured, pendulum=tracks.pendulum,
                  iteration=tracks.iteration, options=options, plan=plan)
    err = seg.error
    # One circle: its samples are in time order, autocorrelated -> Newey-West errors.
    coef = fit_series(err.theta, err.values, order, groups=err.groups, single_se="newey-west")
    y = err.values
    outputs = options.outputs
    circle = seg.circle
    src = {**source, "samples": int(y.shape[0]),
           "circle": {"cx": circle.cx, "cy": circle.cy, "z0": circle.z0,
                      "radius": circle.radius, "omega": circle.omega}}
    if err.p_bar is not None:
        src["p_bar"] = err.p_bar
    notes = fit_warnings(plan, tracks.reference, y, err.theta, err.groups, outputs, coef)
    return build_fit(coef, y, outputs=outputs, omega=circle.omega,
                     circles=seg.selection.circles, frame="rotating",
                     phase=circle_phase_record(circle), source=src, warnings=notes)
