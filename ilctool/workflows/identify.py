"""From flight logs to identification data: experiments (fit + correction flown) and state data.

The glue between the log readers, :mod:`ilctool.workflows.fit` and the pure identification code
(:mod:`ilctool.core.identification.estimation`, :mod:`ilctool.rig.identify`); no command-line code.

Which correction did a log fly?
-------------------------------
For each iteration segment of a log (a log may hold several: the ``/ilc/iteration`` topic
changes), in this order:

1. an explicit assignment (``LOG=CORR.json`` on the command line, ``flown`` here);
2. the ``corrections_sha256`` of the log's ``ilctool.run`` metadata matching one of the given
   corrections files (only for a log with one iteration: the hash names one file);
3. the applied correction logged on ``/ilc/correction``: its samples over the fitted circles are
   fitted as a Fourier series in the circle's phase (exact for a correction of the fit's order);
   the flight system evaluates it at the middle of each hold interval (``hold_phase="middle"``,
   as ilctool's simulator does), which the fit undoes;
4. a log with no correction topic, no hash and iteration 0 (or none) flew no correction.

Otherwise :class:`~ilctool.errors.IdentificationError` says what is missing.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.fourier import fit_series
from ilctool.core.identification.estimation import Experiment, JacobianEstimate, estimate_jacobians
from ilctool.core.paths.circles import circle_phase
from ilctool.core.types import OMEGA_RTOL, Corrections, FourierFit, HarmonicModel
from ilctool.errors import IdentificationError, SegmentationError, TopicError
from ilctool.io.files import read_corrections, sha256_file
from ilctool.io.readers import open_log
from ilctool.io.topics import TopicMap
from ilctool.rig.identify import StateSegment
from ilctool.rig.parameters import INPUT_NAMES
from ilctool.workflows._options import merged
from ilctool.workflows.fit import describe_log, fit_log
from ilctool.workflows.identify_options import (
    CORRECTION_TOPIC,
    HOLD_PHASES,
    EstimationOptions,
    ExperimentOptions,
    IdentifyOptions,
)
from ilctool.workflows.log_tracks import choose_topic_map

__all__ = [
    "EstimationOptions",
    "ExperimentOptions",
    "HOLD_PHASES",
    "IdentifyOptions",
    "Identified",
    "identify",
    "identify_experiments",
    "CORRECTION_TOPIC",
    "STATE_TOPIC",
    "COMMAND_TOPIC",
    "LoadedCorrections",
    "load_corrections_files",
    "experiments_from_logs",
    "state_segments_from_logs",
    "StateData",
    "ZERO",
]

log = logging.getLogger(__name__)

#: Topics of the simulator's log contract used here (and CORRECTION_TOPIC).
STATE_TOPIC = "/vehicle/state"
COMMAND_TOPIC = "/vehicle/command"
#: Value of ``flown`` meaning "this log flew no correction".
ZERO = "zero"
@dataclass(frozen=True, eq=False)
class LoadedCorrections:
    """A corrections file and its hash."""

    path: Path
    sha256: str
    corrections: Corrections


def load_corrections_files(paths: Sequence[str | os.PathLike[str]]
                           ) -> dict[str, LoadedCorrections]:
    """Read corrections files, keyed by their sha256."""
    out: dict[str, LoadedCorrections] = {}
    for p in paths:
        path = Path(p)
        corr = read_corrections(path)
        sha = sha256_file(path)
        out[sha] = LoadedCorrections(path, sha, corr)
    return out


# ------------------------------------------------------------------------------------------
# reading helpers
# ------------------------------------------------------------------------------------------
def _reference_phase(reader: Any, tmap: TopicMap, topics: Mapping[str, str | None],
                     t0_ns: int, cx: float, cy: float, stamp: str
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Reference stamps (s since the log start) and their unwrapped circle phase."""
    spec = tmap.reference
    sig = reader.read(topics["reference"], stamp=stamp, child_frame=spec.child_frame)
    xyz = np.column_stack([sig.column(f) for f in spec.fields[:3]])
    t = (sig.t_ns - np.int64(t0_ns)).astype(float) * 1e-9
    order = np.argsort(t, kind="stable")
    t, xyz = t[order], xyz[order]
    return t, circle_phase(t, xyz[:, :2], cx, cy)


def _phase_at(t: np.ndarray, t_ref: np.ndarray, theta_ref: np.ndarray, what: str) -> np.ndarray:
    if t.size and (t.min() < t_ref[0] - 0.1 or t.max() > t_ref[-1] + 0.1):
        raise IdentificationError(f"{what}: samples outside the reference's time span")
    return np.interp(t, t_ref, theta_ref)


def _corrections_from_topic(reader: Any, name: str, fit: FourierFit, inputs: Sequence[str] | None,
                            tmap: TopicMap, topics: Mapping[str, str | None], stamp: str,
                            hold_phase: str, topic: str) -> Corrections:
    """Fit the logged applied correction over the fit's window."""
    src = fit.source
    t0_ns = int(src["log_start_ns"])
    w0, w1 = (int(v) for v in src["window_ns"])
    sig = reader.read(topic)
    t_all = (sig.t_ns - np.int64(t0_ns)).astype(float) * 1e-9
    sel = (sig.t_ns >= w0) & (sig.t_ns < w1)
    if np.count_nonzero(sel) < 2 * fit.order + 2:
        raise IdentificationError(
            f"{name}: only {np.count_nonzero(sel)} samples of {topic} inside the fitted circles")
    fields = tuple(sig.fields)
    names = tuple(inputs) if inputs is not None else fields
    missing = [n for n in names if n not in fields]
    if missing:
        raise IdentificationError(f"{name}: {topic} has no column(s) {missing}; it has "
                                  f"{list(fields)}")
    values = np.column_stack([sig.column(n) for n in names])[sel]
    circle = src["circle"]
    t_ref, th_ref = _reference_phase(reader, tmap, topics, t0_ns, circle["cx"], circle["cy"],
                                     stamp)
    t = t_all[sel]
    theta = _phase_at(t, t_ref, th_ref, f"{name}: {topic}")
    if hold_phase == "middle":
        dt = float(np.median(np.diff(t_all))) if t_all.size > 1 else 0.0
        theta = theta + 0.5 * fit.omega * dt
    coef = fit_series(theta, values, fit.order)
    scale = max(float(np.max(np.abs(values))), 1e-12)
    worst = float(np.max(coef.residual_rms))
    if worst > 1e-3 * scale + 1e-9:
        log.info("%s: %s is not exactly a series of order %d in the phase (residual %.3g): "
                 "higher harmonics or a change inside the window", name, topic, fit.order, worst)
    return Corrections(iteration=int(src.get("iteration") or 0), order=fit.order,
                       omega=fit.omega, inputs=names, r0=coef.a0, r=coef.a, s=coef.b,
                       method="from-log", provenance={"log": name, "topic": topic})


@dataclass(frozen=True)
class _LogInfo:
    name: str
    segments: tuple[Any, ...]
    metadata: dict[str, dict[str, str]]
    topics_present: tuple[str, ...]


def _describe(path: Path, topic_map: TopicMap | None, stamp: str) -> _LogInfo:
    desc = describe_log(path, topic_map, stamp=stamp)
    if desc.circle is None:
        raise IdentificationError(f"{path.name}: {desc.circle_problem or 'no circle found'}")
    return _LogInfo(path.name, desc.iterations, desc.metadata,
                    tuple(i.topic for i in desc.topics))


# ------------------------------------------------------------------------------------------
# experiments
# ------------------------------------------------------------------------------------------
def experiments_from_logs(
    logs: Sequence[str | os.PathLike[str]],
    *,
    corrections: Mapping[str, LoadedCorrections] | None = None,
    flown: Mapping[str, str | Corrections] | None = None,
    options: ExperimentOptions | None = None,
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> tuple[list[Experiment], list[str]]:
    """Experiments (fit + the correction it flew) from every iteration segment of the logs.

    Parameters
    ----------
    logs : sequence of paths
    corrections : mapping sha256 -> LoadedCorrections
        Candidate corrections files (module docstring, rule 2).
    flown : mapping log path (as given) -> corrections file path, Corrections or ``"zero"``
        Explicit assignments (rule 1).
    options : ExperimentOptions, optional
        How each iteration segment is fitted (as by :func:`ilctool.workflows.fit.fit_log`)
        and its correction read; default :class:`ExperimentOptions`.
    progress : callable, optional
        Called with a one-line description of each experiment read.
    **changes
        Fields of :class:`ExperimentOptions` overriding those of ``options`` (``order=2``,
        ``circles=3``, ``settle=1``, ...).

    Returns
    -------
    experiments : list of Experiment
    how : list of str
        For each experiment, how its correction was determined.

    Raises
    ------
    TypeError
        An unknown keyword argument or an option of the wrong type.
    IdentificationError
        A log whose correction cannot be determined, or no usable segment at all.
    LogFormatError, TopicError, SegmentationError, FitError
        From reading and fitting the logs.
    """
    opts = merged(ExperimentOptions, options, changes, "experiments_from_logs")
    topic_map, stamp, correction_topic = opts.topic_map, opts.stamp, opts.correction_topic
    hold_phase = opts.hold_phase
    corrections = dict(corrections or {})
    flown = dict(flown or {})
    for loaded in corrections.values():
        _refuse_setpoint_offsets(loaded.corrections, loaded.path.name)
    for given in flown.values():  # before any log is read
        if isinstance(given, Corrections):
            _refuse_setpoint_offsets(given, "given corrections")
        elif given != ZERO:
            _refuse_setpoint_offsets(read_corrections(given), Path(given).name)
    experiments: list[Experiment] = []
    how: list[str] = []
    for raw in logs:
        path = Path(raw)
        info = _describe(path, topic_map, stamp)
        segs = [s for s in info.segments if s.circles] or list(info.segments)
        multi = len(segs) > 1
        run = info.metadata.get("ilctool.run", {})
        sha = run.get("corrections_sha256", "")
        explicit = flown.get(str(raw), flown.get(str(path)))
        got = 0
        for seg in segs:
            label = path.name if not multi else f"{path.name}[iteration {seg.iteration}]"
            try:
                fit = fit_log(path, order=opts.order, circles=opts.circles,
                              settle=opts.settle, topic_map=topic_map, outputs=opts.outputs,
                              iteration=seg.iteration, stamp=stamp)
            except SegmentationError as err:
                if multi:
                    log.warning("warning: %s: skipped (%s)", label, err)
                    continue
                raise
            if explicit is not None:
                if isinstance(explicit, Corrections):
                    corr, text = explicit, "given"
                elif explicit == ZERO:
                    corr, text = None, "given: zero"
                else:
                    corr = read_corrections(explicit)
                    text = f"given: {Path(explicit).name}"
            elif sha and not multi and sha in corrections:
                corr = corrections[sha].corrections
                text = f"sha256 matches {corrections[sha].path.name}"
            elif correction_topic in info.topics_present:
                with open_log(path) as reader:
                    tmap, topics = choose_topic_map(topic_map, list(info.topics_present),
                                                    path.name)
                    inputs = None
                    if corrections:
                        inputs = next(iter(corrections.values())).corrections.inputs
                    corr = _corrections_from_topic(reader, label, fit, inputs, tmap, topics,
                                                   stamp, hold_phase, correction_topic)
                text = f"fitted from {correction_topic}"
            elif not sha and (seg.iteration in (None, 0)):
                corr, text = None, "none flown (iteration 0, no correction logged)"
            else:
                known = ", ".join(c.path.name for c in corrections.values()) or "none given"
                raise IdentificationError(
                    f"{label}: cannot tell which corrections it flew: its corrections_sha256 "
                    f"{sha[:12] or '(empty)'} matches no --corrections file ({known}) and it "
                    f"has no {correction_topic} topic; give LOG=CORR.json")
            if corr is None:
                inputs = (next(iter(corrections.values())).corrections.inputs if corrections
                          else _inputs_guess(experiments))
                corr = Corrections.zero(fit.order, fit.omega, inputs)
            if corr.order < fit.order:
                corr = _pad(corr, fit.order)
            experiments.append(Experiment(corr, fit, label))
            how.append(text)
            got += 1
            if progress is not None:
                progress(f"{label}: {len(fit.circles)} circles, correction {text}")
        if got == 0:
            raise IdentificationError(f"{path.name}: no iteration segment with enough circles")
    return experiments, how


def _refuse_setpoint_offsets(corr: Corrections, name: str) -> None:
    """Correction experiments are fits of the rig's error against the log's own reference;
    setpoint offsets change that reference (the error is measured against the nominal path,
    :mod:`ilctool.workflows.setpoint_learning`), and a few update iterations do not excite ``G`` on
    each axis apart. Refused in one line, pointing at the method that works."""
    if corr.nominal:
        raise IdentificationError(
            f"{name}: setpoint-offset corrections (inputs {', '.join(corr.inputs)} of a nominal "
            "path): --method experiments does not identify them; use --method reference on "
            "the flights (the closed loop's G from the path's own harmonics)")


@dataclass(frozen=True, eq=False)
class Identified:
    """An identified harmonic-form model, the estimate it came from and how each experiment's
    correction was determined."""

    model: HarmonicModel
    estimate: JacobianEstimate
    how: tuple[str, ...]


def identify(
    logs: Sequence[str | os.PathLike[str]],
    corrections: Sequence[str | os.PathLike[str]] = (),
    *,
    flown: Mapping[str, str | Corrections] | None = None,
    options: IdentifyOptions | None = None,
    provenance: Mapping[str, Any] | None = None,
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> Identified:
    r"""The closed loop's harmonic response :math:`J_k` from correction experiments.

    Each log (each iteration segment of a log) is fitted and paired with the correction it
    flew (module docstring); :func:`~ilctool.core.identification.estimation.estimate_jacobians`
    solves the least-squares problem for ``J_0 .. J_N`` with standard errors.

    Parameters
    ----------
    logs : sequence of paths
        The flights (e.g. :func:`ilctool.workflows.simulate.fly_excitation`'s logs).
    corrections : sequence of paths
        The corrections files the logs may have flown (matched by sha256).
    flown : mapping, optional
        As for :func:`experiments_from_logs`.
    options : IdentifyOptions, optional
        How the logs are read (:class:`ExperimentOptions`) and the estimate solved
        (:class:`EstimationOptions`); default :class:`IdentifyOptions`.
    provenance : mapping, optional
        Recorded in the model.
    progress : callable, optional
        Called with a one-line description of each experiment read.
    **changes
        Fields of :class:`IdentifyOptions` overriding those of ``options`` (``order=2``,
        ``no_effect=["alpha_dot"]``, ...).

    Returns
    -------
    Identified
        ``model`` is the :class:`~ilctool.core.types.HarmonicModel` (method
        ``correction-experiments``) that :func:`ilctool.workflows.update.update` takes.

    Raises
    ------
    TypeError
        An unknown keyword argument or an option of the wrong type.
    IdentificationError
        Too few or too similar experiments, a correction that cannot be determined.
    """
    opts = merged(IdentifyOptions, options, changes, "identify")
    experiments, how = experiments_from_logs(
        logs, corrections=load_corrections_files(corrections), flown=flown,
        options=opts.reading(), progress=progress)
    est = opts.estimation()
    estimate = estimate_jacobians(experiments, opts.order, no_effect=est.no_effect,
                                  structured=est.structured,
                                  cross_harmonics=est.cross_harmonics)
    info: dict[str, Any] = {**estimate.summary(), "how": how}
    if estimate.full is not None:
        info["full"] = estimate.full.tolist()
    model = estimate.to_model(parameters={"identification": info}, provenance=provenance)
    return Identified(model=model, estimate=estimate, how=tuple(how))


def _inputs_guess(experiments: Sequence[Experiment]) -> tuple[str, ...]:
    if experiments:
        return tuple(experiments[0].corrections.inputs)
    return INPUT_NAMES


def _pad(corr: Corrections, order: int) -> Corrections:
    m = corr.n_inputs
    r = np.zeros((order, m))
    s = np.zeros((order, m))
    r[:corr.order] = corr.r
    s[:corr.order] = corr.s
    return Corrections(iteration=corr.iteration, order=order, omega=corr.omega,
                       inputs=corr.inputs, r0=corr.r0, r=r, s=s, gamma=corr.gamma,
                       method=corr.method, provenance=dict(corr.provenance))


# ------------------------------------------------------------------------------------------
# state data
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class StateData:
    """Uniformly sampled state and input segments of several logs, ready for
    :func:`ilctool.rig.identify.identify_state_space`."""

    segments: tuple[Any, ...]
    sample_s: float
    omega: float
    states: tuple[str, ...]
    inputs: tuple[str, ...]


def _align(t_a: np.ndarray, t_b: np.ndarray, tol: float, what: str) -> np.ndarray:
    """Index into ``t_b`` of the sample matching each ``t_a`` (within ``tol``)."""
    idx = np.clip(np.searchsorted(t_b, t_a), 1, max(len(t_b) - 1, 1))
    left = idx - 1
    pick = np.where(np.abs(t_b[left] - t_a) <= np.abs(t_b[idx] - t_a), left, idx)
    bad = np.abs(t_b[pick] - t_a) > tol
    if np.any(bad):
        raise IdentificationError(f"{what}: {int(bad.sum())} samples have no partner within "
                                  f"{tol * 1e3:.1f} ms")
    return pick


def state_segments_from_logs(
    logs: Sequence[str | os.PathLike[str]],
    *,
    input_kind: str = "closed-loop",
    state_topic: str = STATE_TOPIC,
    command_topic: str = COMMAND_TOPIC,
    correction_topic: str = CORRECTION_TOPIC,
    topic_map: TopicMap | None = None,
    skip_s: float = 0.0,
    stamp: str = "header",
    progress: Callable[[str], None] | None = None,
) -> StateData:
    """Logged estimated state and inputs of each log, split into uniformly sampled segments.

    The state topic is a ``Float64MultiArray`` whose labels name the states (a ``theta``
    column is dropped: the phase comes from the reference, as for the fits). The input is the
    applied correction (``closed-loop``) or the total command (``open-loop``, with the
    correction for the feedback fit). Only samples inside the detected circle (after
    ``skip_s`` seconds of it) are used; gaps longer than 1.5 sample periods split segments.

    Raises
    ------
    TopicError
        A topic is missing (the message lists those present).
    IdentificationError
        Logs that disagree on states, inputs, sample period or circle rate (by more than
        2 %), misaligned stamps, too little data.
    """
    segments = []
    states: tuple[str, ...] | None = None
    inputs: tuple[str, ...] | None = None
    periods, omegas = [], []
    for raw in logs:
        path = Path(raw)
        name = path.name
        desc = describe_log(path, topic_map, stamp=stamp)
        if desc.circle is None:
            raise IdentificationError(f"{name}: {desc.circle_problem or 'no circle found'}")
        circle = desc.circle
        omegas.append(circle.omega)
        present = [i.topic for i in desc.topics]
        needed = [state_topic, correction_topic] + (
            [command_topic] if input_kind == "open-loop" else [])
        for topic in needed:
            if topic not in present:
                raise TopicError(f"{name}: no topic {topic} (state-space identification needs "
                                 f"{', '.join(needed)}); topics: {', '.join(present)}")
        with open_log(path) as reader:
            tmap, topics = choose_topic_map(topic_map, present, name)
            xs = reader.read(state_topic)
            cs = reader.read(correction_topic)
            us = reader.read(command_topic) if input_kind == "open-loop" else cs
            t0_ns = desc.start_ns
            t_ref, th_ref = _reference_phase(reader, tmap, topics, t0_ns, circle.cx, circle.cy,
                                             stamp)
        fields = [f for f in xs.fields if f != "theta"]
        if states is None:
            states = tuple(fields)
        elif tuple(fields) != states:
            raise IdentificationError(f"{name}: state columns {fields} differ from the other "
                                      f"logs' {list(states)}")
        if inputs is None:
            inputs = tuple(cs.fields)
        if tuple(cs.fields) != inputs or tuple(us.fields) != inputs:
            raise IdentificationError(f"{name}: input columns {list(us.fields)} / "
                                      f"{list(cs.fields)} differ from {list(inputs)}")
        t = (xs.t_ns - np.int64(t0_ns)).astype(float) * 1e-9
        if t.size < 3:
            raise IdentificationError(f"{name}: only {t.size} samples on {state_topic}")
        dt = np.diff(t)
        if np.any(dt <= 0):
            raise IdentificationError(f"{name}: {state_topic} stamps are not increasing")
        T = float(np.median(dt))
        periods.append(T)
        x = np.column_stack([xs.column(f) for f in fields])
        tu = (us.t_ns - np.int64(t0_ns)).astype(float) * 1e-9
        tc = (cs.t_ns - np.int64(t0_ns)).astype(float) * 1e-9
        iu = _align(t, tu, 0.25 * T, f"{name}: {us.topic} vs {state_topic}")
        ic = _align(t, tc, 0.25 * T, f"{name}: {cs.topic} vs {state_topic}")
        u = us.values[iu]
        corr = cs.values[ic]
        keep = (t >= circle.t_start + skip_s) & (t <= circle.t_end)
        theta = np.interp(t, t_ref, th_ref)
        breaks = np.flatnonzero(np.diff(t) > 1.5 * T) + 1
        bounds = [0, *breaks.tolist(), len(t)]
        for j, (a, b) in enumerate(zip(bounds, bounds[1:], strict=False)):
            sl = np.arange(a, b)[keep[a:b]]
            if sl.size < 3:
                continue
            label = name if len(bounds) == 2 else f"{name}[{j}]"
            segments.append(StateSegment(x=x[sl], u=u[sl], theta=theta[sl],
                                         correction=corr[sl], label=label))
        if progress is not None:
            progress(f"{name}: {int(keep.sum())} state samples at {1 / T:.3g} Hz")
    if not segments or states is None or inputs is None:
        raise IdentificationError("no usable state samples in the logs")
    T = float(np.median(periods))
    if max(periods) - min(periods) > 1e-3 * T:
        raise IdentificationError(f"logs have different sample periods {sorted(set(periods))}")
    omega = float(np.mean(omegas))
    if any(np.sign(w) != np.sign(omega) or abs(w - omega) > OMEGA_RTOL * abs(omega)
           for w in omegas):
        raise IdentificationError(
            f"logs fly different circle rates {sorted(round(w, 4) for w in omegas)} rad/s: "
            "one linear model describes one circle")
    return StateData(tuple(segments), T, omega, states, inputs)



def identify_experiments(corrections: Sequence[Corrections], fits: Sequence[FourierFit], *,
                         order: int | None = None, options: EstimationOptions | None = None,
                         provenance: Mapping[str, Any] | None = None,
                         **changes: Any) -> Identified:
    r"""The closed loop's harmonic response :math:`J_k` from experiments held in memory.

    Experiment ``i`` flew ``corrections[i]`` and measured ``fits[i]``;
    :func:`~ilctool.core.identification.estimation.estimate_jacobians` solves the least-squares
    problem for ``J_0 .. J_N`` with standard errors, as :func:`identify` does for logs.

    Parameters
    ----------
    corrections : sequence of Corrections
        What each flight flew (known exactly; e.g.
        :func:`ilctool.sim.rig.excitation.excitation_set`).
    fits : sequence of FourierFit
        The error each flight left, in the same order.
    order : int, optional
        N; default the lowest order of the fits.
    options : EstimationOptions, optional
        How the estimate is solved; default :class:`EstimationOptions`.
    provenance : mapping, optional
        Recorded in the model.
    **changes
        Fields of :class:`EstimationOptions` overriding those of ``options``
        (``no_effect=["alpha_dot"]``, ``structured=True``, ``cross_harmonics=True``).

    Returns
    -------
    Identified
        ``model`` is the :class:`~ilctool.core.types.HarmonicModel` that
        :class:`ilctool.workflows.learner.Learner` and :func:`ilctool.workflows.update.update`
        take.

    Raises
    ------
    TypeError
        An element is not Corrections / FourierFit, an unknown keyword argument or an option
        of the wrong type.
    ValueError
        ``corrections`` and ``fits`` differ in length.
    IdentificationError
        Too few or too similar experiments.
    """
    est = merged(EstimationOptions, options, changes, "identify_experiments")
    corrections, fits = list(corrections), list(fits)
    if len(corrections) != len(fits):
        raise ValueError(f"corrections and fits must pair up: {len(corrections)} corrections, "
                         f"{len(fits)} fits")
    for i, (c, f) in enumerate(zip(corrections, fits, strict=True)):
        if not isinstance(c, Corrections):
            raise TypeError(f"corrections[{i}] must be Corrections, got {type(c).__name__}")
        if not isinstance(f, FourierFit):
            raise TypeError(f"fits[{i}] must be a FourierFit, got {type(f).__name__}")
    experiments = [Experiment(corrections=c, fit=f, label=f"experiment {i}")
                   for i, (c, f) in enumerate(zip(corrections, fits, strict=True))]
    estimate = estimate_jacobians(experiments, order, no_effect=est.no_effect,
                                  structured=est.structured,
                                  cross_harmonics=est.cross_harmonics)
    how = tuple("given" for _ in experiments)
    model = estimate.to_model(parameters={"identification": {**estimate.summary(),
                                                             "how": list(how)}},
                              provenance=provenance)
    return Identified(model=model, estimate=estimate, how=how)
