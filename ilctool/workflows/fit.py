"""From a flight log to a Fourier fit: reader -> signals -> circles -> rotating-frame error -> fit.

The glue between :mod:`ilctool.io.readers` and the numerical core
(:mod:`ilctool.core.paths.segmentation`, :mod:`ilctool.core.fourier`); no command-line code.

>>> fit = fit_log("flight.mcap", order=1, circles=3, settle=2)    # doctest: +SKIP
>>> info = describe_log("flight.mcap")                            # doctest: +SKIP
>>> fit = fit_arrays(t_s, measured_xyz, reference_xyz, order=1)   # doctest: +SKIP

Reading and checking
--------------------
The reference (and the iteration signal) is read in full: it defines the circles. The
measurement and the pendulum, the bulk of a log, are read only over the selected circles plus
:data:`~ilctool.workflows.log_tracks.READ_MARGIN_S`. Stamps are checked (duplicated, backwards)
over what is read; NaN samples and gaps longer than ``max_gap_s`` only inside the fitted
window, so a take-off with NaN setpoints (PX4) or a dropout before the circles used does not
spoil a log. Times, clocks and the choice of topic map are :mod:`ilctool.workflows.log_tracks`'
(times count from the log's start, which is also the origin of ``window``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ilctool.core.paths.circles import (
    Circle,
    Track,
    check_stamps,
    drop_duplicate_samples,
    estimate_circle,
)
from ilctool.core.paths.segmentation import (
    IterationSegment,
    Plan,
    SegmentOptions,
    circle_table,
    iteration_segments,
)
from ilctool.core.types import FourierFit
from ilctool.errors import FitError, LogFormatError, SegmentationError, TopicError
from ilctool.io.signals import TopicInfo
from ilctool.io.topics import TopicMap
from ilctool.workflows.fit_options import DEFAULT_MAX_GAP_S, LOG_FIELDS, FitOptions
from ilctool.workflows.fit_periodic import (
    LapTracks,
    PeriodicDescription,
    PeriodicPlan,
    describe_periodic,
    fit_plan,
    plan_path,
)
from ilctool.workflows.log_tracks import (
    READ_MARGIN_S,
    check_clock,
    choose_topic_map,
    first_record_ns,
    last_record_ns,
    log_metadata,
    meta_int,
    meta_length,
    open_reader,
    prefixed,
    read_signal,
    role_track,
    sha256_in_background,
    signal_track,
    stamp_clock_ns,
)

__all__ = ["fit_log", "fit_arrays", "describe_log", "LogDescription", "DEFAULT_MAX_GAP_S",
           "FitOptions", "FourierFit"]

log = logging.getLogger(__name__)


# ---------- fit ------------------------------------------------------------------------
def fit_log(path: Path | str, options: FitOptions | None = None, **kwargs: Any) -> FourierFit:
    r"""Fit the repeated rotating-frame error of one iteration of a log as a Fourier series.

    Parameters
    ----------
    path : path
        The log (any format :func:`~ilctool.io.readers.open_log` reads).
    options : FitOptions, optional
        How the log is read and fitted (default :class:`FitOptions`: the paper's N = 1 over
        the last 3 of the complete circles after 2, rotating frame u, v, w).
    **kwargs
        Fields of :class:`~ilctool.workflows.fit_options.FitOptions` replacing those of
        ``options``: ``order``, ``circles``, ``settle``, ``settle_time``, ``window``,
        ``outputs``, ``max_gap_s``, ``min_radius_m``, ``pendulum_length_m``, ``path_kind``,
        ``frame``, ``order_cap``, ``nominal``, ``topic_map``, ``stamp``, ``fmt``,
        ``iteration``.

    Returns
    -------
    FourierFit
        ``omega`` is the estimated signed circle rate (rad/s; ``2 pi / T`` for a periodic
        path); ``frame``, ``phase`` and (``order="auto"``) ``order_choice`` are recorded;
        ``circles`` the indices of the circles averaged; ``rms``, ``peak`` per output and
        ``peak_horizontal`` (:math:`\max\sqrt{\tilde u^2 + \tilde v^2}`) over those circles;
        ``source`` the file name, sha256, format, topics, stamp, time window, iteration and
        circle (or path).

    Raises
    ------
    TypeError, ValueError
        A keyword that is no option, or an option of the wrong type (naming it).
    LogFormatError, TopicError, SegmentationError, FitError
        One-line messages naming the file.
    """
    p = Path(path)
    name = p.name
    opts = FitOptions.merged("fit_log", options, kwargs).with_laps()
    outputs = opts.outputs
    try:
        seg_options = opts.segment_options()
    except (SegmentationError, FitError) as err:
        raise prefixed(err, name) from None
    stamp = opts.stamp
    need_pendulum = "p" in outputs or "q" in outputs
    sha256 = sha256_in_background(p)  # overlaps the reading (hashing releases the GIL)
    with open_reader(p, opts.fmt, opts.topic_map) as reader:
        infos = reader.topics()
        required = ("measured", "reference") + (("pendulum",) if need_pendulum else ())
        tmap, topics = choose_topic_map(opts.topic_map, [i.topic for i in infos], name,
                                        required)
        if not need_pendulum:
            topics["pendulum"] = None
        elif topics["pendulum"] is None:  # a map without the role: required, yet not found
            raise TopicError(f"{name}: outputs p and q need the pendulum's topic; topic map "
                             f"{tmap.name} has no pendulum role")
        t0_ns = first_record_ns(infos)
        meta = log_metadata(reader)
        ref_sig = read_signal(reader, tmap, topics["reference"], "reference",  # type: ignore[arg-type]
                               stamp)
        clock_ns = stamp_clock_ns(ref_sig, stamp)
        reference = role_track(reader, tmap, ref_sig, "reference", t0_ns, clock_ns)
        it_track = None
        if topics["iteration"] is not None:
            it_sig = read_signal(reader, tmap, topics["iteration"], "iteration", stamp)
            check_clock(it_sig, ref_sig, name, "iteration")
            it_track = role_track(reader, tmap, it_sig, "iteration", t0_ns, clock_ns)
        if need_pendulum and seg_options.pendulum_length_m is None:
            length = meta_length(meta)
            if length is not None:
                seg_options = replace(seg_options, pendulum_length_m=length)
        default_iteration = meta_int(meta, "ilctool.run", "iteration")
        try:
            log.debug("finding the circles of %s", name)
            plan = plan_path(reference, iteration=it_track, options=seg_options,
                             default_iteration=default_iteration, path=opts.path_kind,
                             nominal=opts.nominal)
        except (LogFormatError, SegmentationError) as exc:
            raise prefixed(exc, name) from None
        # The measurement (the bulk of a log) is read for the selected circles only; the margin
        # covers the delivery latency between header stamps and record times.
        # (Times are in the reference's clock, counted from the log's start: the record-time
        # window is the same span.)
        margin_s = READ_MARGIN_S + seg_options.max_gap_s
        lo_ns = t0_ns + int(np.floor((plan.selection.t_start - margin_s) * 1e9))
        hi_ns = t0_ns + int(np.ceil((plan.selection.t_end + margin_s) * 1e9))
        meas_sig = read_signal(reader, tmap, topics["measured"], "measured",  # type: ignore[arg-type]
                                stamp, lo_ns, hi_ns)
        check_clock(meas_sig, ref_sig, name, "measured")
        measured = role_track(reader, tmap, meas_sig, "measured", t0_ns, clock_ns)
        pendulum = None
        if need_pendulum:
            pend_sig = read_signal(reader, tmap, topics["pendulum"], "pendulum",  # type: ignore[arg-type]
                                    stamp, lo_ns, hi_ns)
            check_clock(pend_sig, ref_sig, name, "pendulum")
            pendulum = role_track(reader, tmap, pend_sig, "pendulum", t0_ns, clock_ns)
        fmt_name = reader.format
    log.debug("fitting %s", name)
    sel = plan.selection
    to_ns = lambda t: int(t0_ns + round(t * 1e9))  # noqa: E731
    window = opts.window
    source: dict[str, Any] = {
        "file": name,
        "sha256": sha256(),
        "format": fmt_name,
        "preset": tmap.name,
        "topics": {k: v for k, v in topics.items() if v is not None},
        "stamp": stamp,
        "window_ns": [to_ns(sel.t_start), to_ns(sel.t_end)],
        "window_s": [sel.t_start, sel.t_end],
        "log_start_ns": t0_ns,
        "iteration": sel.iteration,
        "settle": opts.settle if window is None else None,
        **({"settle_time_s": opts.settle_time} if opts.settle_time and window is None
           else {}),
    }
    return _fit(name, plan, LapTracks(reference, measured, pendulum, it_track), seg_options,
                source, opts)


def _fit(name: str, plan: Plan | PeriodicPlan, tracks: LapTracks, segment_options: SegmentOptions,
         source: dict[str, Any], options: FitOptions) -> FourierFit:
    """Steps 4-5 (:func:`~ilctool.workflows.fit_periodic.fit_plan`), errors prefixed."""
    try:
        return fit_plan(plan, tracks, segment_options, source=source, frame=options.frame,
                        order=options.order, order_cap=options.order_cap)
    except (LogFormatError, SegmentationError, FitError) as exc:
        raise prefixed(exc, name) from None


def fit_arrays(t_s: ArrayLike, measured_xyz: ArrayLike, reference_xyz: ArrayLike,
               options: FitOptions | None = None, *, reference_t_s: ArrayLike | None = None,
               pendulum_pq: ArrayLike | None = None, name: str = "arrays",
               **kwargs: Any) -> FourierFit:
    r"""Fit the repeated rotating-frame error of plain arrays, as :func:`fit_log` fits a log.

    The same segmentation (circle of the reference, complete circles, ``settle`` skipped, the
    last ``circles`` averaged, or every complete circle inside ``window``) and the same fit;
    one iteration.

    Parameters
    ----------
    t_s : (n,) array
        Sample times of the measurement, s (any origin; ``window`` counts in it).
    measured_xyz : (n, 3) array
        Measured position, m, z up.
    reference_xyz : (n, 3) or (n_r, 3) array
        Reference position on the circle, m; on ``t_s``, or on ``reference_t_s``.
    options : FitOptions, optional
        As for :func:`fit_log`, but for the fields that read a log
        (:data:`~ilctool.workflows.fit_options.LOG_FIELDS`: ``topic_map``, ``stamp``,
        ``fmt``, ``iteration``), which must keep their defaults.
    reference_t_s : (n_r,) array, optional
        Times of the reference samples, s (default ``t_s``).
    pendulum_pq : (n, 2) array, optional
        Pendulum position ``p, q`` relative to its base on ``t_s``, m; needed for the outputs
        ``p`` and ``q``.
    name : str
        What to call the data in messages and in ``source["file"]``.
    **kwargs
        Fields of :class:`~ilctool.workflows.fit_options.FitOptions` (but
        :data:`~ilctool.workflows.fit_options.LOG_FIELDS`) replacing those of ``options``.

    Returns
    -------
    FourierFit
        As from :func:`fit_log`; ``source`` holds ``name``, the window, samples and circle.

    Raises
    ------
    TypeError, ValueError
        A keyword that is no option of arrays, an option of the wrong type, or ``options``
        that say how to read a log (naming them).
    LogFormatError, SegmentationError, FitError
        One-line messages starting with ``name``.
    """
    opts = FitOptions.merged("fit_arrays", options, kwargs, exclude=LOG_FIELDS).with_laps()
    default = FitOptions()
    log_only = [f for f in LOG_FIELDS if getattr(opts, f) != getattr(default, f)]
    if log_only:
        raise ValueError(f"fit_arrays() options {', '.join(log_only)} say how to read a log; "
                         "arrays have none (fit_log reads logs)")
    try:
        seg_options = opts.segment_options()
        t = np.asarray(t_s, dtype=np.float64)
        measured = Track("measured position", t, np.asarray(measured_xyz, dtype=np.float64))
        reference = Track("reference position", t if reference_t_s is None else
                          np.asarray(reference_t_s, dtype=np.float64),
                          np.asarray(reference_xyz, dtype=np.float64))
        pendulum = None
        if pendulum_pq is not None:
            pendulum = Track("pendulum position", t, np.asarray(pendulum_pq, dtype=np.float64))
        for tr in (measured, reference):
            if tr.values.shape[1] != 3:
                raise LogFormatError(f"{tr.name}: needs 3 columns (x, y, z), got "
                                     f"{tr.values.shape[1]}")
        plan = plan_path(reference, iteration=None, options=seg_options, default_iteration=None,
                         path=opts.path_kind, nominal=opts.nominal)
    except (LogFormatError, SegmentationError, FitError) as exc:
        raise prefixed(exc, name) from None
    sel = plan.selection
    source: dict[str, Any] = {"file": name, "window_s": [sel.t_start, sel.t_end],
                              "iteration": sel.iteration,
                              "settle": opts.settle if opts.window is None else None}
    return _fit(name, plan, LapTracks(reference, measured, pendulum), seg_options, source,
                opts)


# ---------- describe (inspect) ---------------------------------------------------------
@dataclass(frozen=True)
class LogDescription:
    """What ``ilctool inspect`` shows of a log.

    Attributes
    ----------
    file, format : str
    start_ns, end_ns : int
        Earliest and latest record time of any topic, ns.
    topics : tuple of TopicInfo
    metadata : dict
        Metadata records (plus the ``/ilc/metadata`` String topic's JSON).
    preset : str or None
        Name of the topic map used (``None`` if no preset's topics are present).
    roles : dict
        role -> topic found (or ``None``).
    circle : Circle or None
        The detected circle, times in s since the log start.
    complete_circles : int
        Number of complete circles.
    circle_problem : str or None
        Why no circle was detected (``"no circular reference detected: ..."``).
    iterations : tuple of IterationSegment
        Iteration segments (s since the log start) with their complete circles.
    laps : tuple of (float, float)
        ``(start, end)`` of each complete circle, s since the log start.
    periodic : PeriodicDescription or None
        The periodic path (or why there is none) when asked for (``path_kind``).
    """

    file: str
    format: str
    start_ns: int
    end_ns: int
    topics: tuple[TopicInfo, ...]
    metadata: dict[str, dict[str, str]]
    preset: str | None
    roles: dict[str, str | None]
    circle: Circle | None
    complete_circles: int
    circle_problem: str | None
    iterations: tuple[IterationSegment, ...]
    laps: tuple[tuple[float, float], ...] = ()
    periodic: PeriodicDescription | None = None

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable view (``inspect --json``)."""
        def finite(v: float) -> float | None:
            return float(v) if np.isfinite(v) else None

        return {
            "file": self.file, "format": self.format, "start_ns": self.start_ns,
            "end_ns": self.end_ns, "duration_s": self.duration_s,
            "topics": [{"topic": i.topic, "msgtype": i.msgtype, "count": i.count,
                        "rate_hz": i.rate_hz} for i in self.topics],
            "metadata": self.metadata, "preset": self.preset, "roles": self.roles,
            "circle": None if self.circle is None else {
                "cx": self.circle.cx, "cy": self.circle.cy, "z0": self.circle.z0,
                "radius": self.circle.radius, "omega": self.circle.omega,
                "period_s": self.circle.period_s, "t_start_s": self.circle.t_start,
                "t_end_s": self.circle.t_end, "complete_circles": self.complete_circles,
                "laps_s": [list(lap) for lap in self.laps],
                "tolerance_m": self.circle.tolerance_m, "radial_rms_m": self.circle.radial_rms,
                "sags_bridged": self.circle.sags, "repeated_samples": self.circle.repeated,
                "excluded_s": [[finite(self.circle.t_first), self.circle.t_start],
                               [self.circle.t_end, finite(self.circle.t_last)]]},
            "circle_problem": self.circle_problem,
            "periodic": None if self.periodic is None else self.periodic.to_dict(),
            "iterations": [{"iteration": s.iteration, "start_s": finite(s.start),
                            "end_s": finite(s.end), "circles": list(s.circles)}
                           for s in self.iterations],
        }


def describe_log(path: Path | str, topic_map: TopicMap | None = None, *,
                 fmt: str | None = None, stamp: str = "header",
                 min_radius_m: float = 0.05, path_kind: str = "circle") -> LogDescription:
    """Describe a log: topics, metadata, the detected circle and the iterations (and, for
    ``path_kind`` ``"periodic"``, or ``"auto"`` without a complete circle, the periodic path).

    Unlike :func:`fit_log` this does not fail on a log without a circle or without the
    topics of a preset: it reports what it found (``circle_problem`` says why there is no
    circle). Unreadable logs still raise :class:`LogFormatError`.
    """
    p = Path(path)
    with open_reader(p, fmt, topic_map) as reader:
        infos = tuple(reader.topics())
        meta = log_metadata(reader)
        present = [i.topic for i in infos]
        tmap: TopicMap | None
        try:
            tmap, roles = choose_topic_map(topic_map, present, p.name)
        except TopicError as err:
            tmap, roles = None, {}
            problem: str | None = f"no circular reference detected: {err}"
        circle = None
        ref: Track | None = None
        periodic: PeriodicDescription | None = None
        complete = 0
        laps: tuple[tuple[float, float], ...] = ()
        segs: tuple[IterationSegment, ...] = ()
        it_track: Track | None = None
        if tmap is not None:
            problem = None
            t0_ns = first_record_ns(infos)
            spec = tmap.reference
            try:
                sig = reader.read(roles["reference"], stamp=stamp,  # type: ignore[arg-type]
                                  child_frame=spec.child_frame)
                clock_ns = stamp_clock_ns(sig, stamp)
                ref = drop_duplicate_samples(signal_track(sig, spec.fields[:3], t0_ns, "reference",
                                                    clock_ns))
                check_stamps(ref)
                circle = estimate_circle(ref, min_radius_m=min_radius_m)
                table = circle_table(ref, circle)
                complete = table.count
                laps = tuple(table.span(k) for k in range(table.count))
                if roles.get("iteration") and tmap.iteration is not None:
                    isig = reader.read(roles["iteration"], stamp=stamp)  # type: ignore[arg-type]
                    check_clock(isig, sig, p.name, "iteration")
                    it_track = signal_track(isig, tmap.iteration.fields[:1], t0_ns, "iteration",
                                      clock_ns)
                    if len(it_track):
                        check_stamps(it_track)
                segs = iteration_segments(table, it_track,
                                          meta_int(meta, "ilctool.run", "iteration"))
            except (SegmentationError, LogFormatError, TopicError) as err:
                if circle is None:
                    text = str(err).removeprefix("no circular reference: ")
                    problem = f"no circular reference detected: {text}"
                else:
                    problem = f"circle found but: {err}"
            if ref is not None and (path_kind == "periodic" or (path_kind == "auto"
                                                                and complete == 0)):
                periodic = describe_periodic(ref, it_track,
                                             meta_int(meta, "ilctool.run", "iteration"))
    return LogDescription(
        file=p.name, format=reader.format, start_ns=first_record_ns(infos),
        end_ns=last_record_ns(infos), topics=infos, metadata=meta,
        preset=None if tmap is None else tmap.name,
        roles=dict(roles), circle=circle, complete_circles=complete, circle_problem=problem,
        laps=laps, iterations=segs, periodic=periodic,
    )
