r"""Fits of flights that fly an uploaded trajectory once: one pass, one iteration.

A Crazyflie/Crazyswarm user uploads a piecewise polynomial trajectory
(:mod:`ilctool.io.trajectory_csv`), starts it at a timescale ``S`` (often relative to where the
vehicle is), flies it once and lands. Such a log does not repeat itself, so its period cannot
be detected; it is the trajectory's ``S T``. Here the passes of the trajectory are found in the
log's reference (:func:`~ilctool.core.paths.passes.find_passes`), the phase is the trajectory's own
time, :math:`\theta = 2\pi (t - t_s)/(S T)`, and the tracking error ``measured - reference``
(inertial x, y, z, m) over the passes is fitted as the Fourier series every other fit uses
(:func:`~ilctool.core.fourier.fit_series`): with one pass its standard errors come from the
residuals, VAR(1)-prewhitened Newey-West (``se_method`` ``newey-west-prewhitened``: on one
short record the plain Bartlett sum is optimistic), with several from the pass-to-pass spread
(``circle-spread``, the passes counted as circles).

The fit's ``phase`` record has ``kind`` ``nominal``: the trajectory file's name and sha256, its
duration, the timescale, whether it was relative, the period ``S T`` and each pass (start,
measured timescale and duration, offset, rms distance of the reference from the trajectory).

>>> spec = load_trajectory("figure8.csv", timescale=2.0, relative=True)   # doctest: +SKIP
>>> fit = fit_nominal_log("log182", spec, order=4, topic_map=preset("crazyflie"))  # doctest: +SKIP
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ilctool.core.fourier import fit_series
from ilctool.core.order import DEFAULT_CAP, choose_order
from ilctool.core.paths.circles import Track, check_finite, check_gaps, check_stamps
from ilctool.core.paths.frames import inertial_error
from ilctool.core.paths.passes import PHASE_DEFINITION, PHASE_KIND, Pass, find_passes
from ilctool.core.paths.trajectory import PolynomialTrajectory
from ilctool.core.types import FourierFit
from ilctool.errors import (
    FitError,
    IlcError,
    LogFormatError,
    SegmentationError,
    TrajectoryError,
)
from ilctool.io.topics import TopicMap
from ilctool.io.trajectory_csv import COLUMNS, file_sha256, read_trajectory_csv
from ilctool.workflows.fit_build import build_fit
from ilctool.workflows.log_tracks import log_sha256, prefixed, read_role_tracks

__all__ = ["NominalTrajectory", "load_trajectory", "fit_nominal_tracks", "fit_nominal_log",
           "fit_nominal_arrays", "nominal_passes", "OUTPUTS", "is_trajectory_file"]

log = logging.getLogger(__name__)

#: Outputs of a nominal fit (inertial error, m).
OUTPUTS: tuple[str, str, str] = ("x", "y", "z")


@dataclass(frozen=True, eq=False)
class NominalTrajectory:
    """The trajectory a flight flew and how it was started.

    Attributes
    ----------
    trajectory : PolynomialTrajectory
        With the timescale given (``S``).
    relative : bool
        Started relative to the vehicle's position (the offset is found per pass).
    file : str
        The trajectory file's name (messages, provenance).
    sha256 : str
        Its sha256 (hex), or ``""`` for a trajectory built in memory.
    """

    trajectory: PolynomialTrajectory
    relative: bool = False
    file: str = "trajectory"
    sha256: str = ""

    @property
    def timescale(self) -> float:
        return self.trajectory.timescale

    @property
    def period_s(self) -> float:
        """``S T``: the time one pass takes, s."""
        return self.trajectory.wall_duration

    def record(self) -> dict[str, Any]:
        """The trajectory part of a fit's phase record."""
        return {"file": self.file, "sha256": self.sha256,
                "duration_s": self.trajectory.duration, "pieces": self.trajectory.n_pieces}


def is_trajectory_file(file: str | os.PathLike[str]) -> bool:
    """Whether ``file`` looks like a piecewise polynomial trajectory CSV (its first line that is
    not a comment has 33 cells and is not a setpoint-table header)."""
    try:
        with open(file, encoding="utf-8", errors="replace") as fh:
            for _ in range(100):
                line = fh.readline(64 * 1024)
                if not line:
                    return False
                line = line.strip()
                if line and not line.startswith("#"):
                    cells = line.split(",")
                    if cells and cells[-1].strip() == "":
                        cells.pop()
                    return len(cells) == len(COLUMNS)
    except OSError:
        return False
    return False


def load_trajectory(file: str | os.PathLike[str], *, timescale: float = 1.0,
                    relative: bool = False) -> NominalTrajectory:
    """Read a trajectory CSV and the way it was flown.

    Raises
    ------
    FileFormatError
        An unreadable or malformed trajectory file (one line naming it).
    TrajectoryError
        A non-positive timescale.
    """
    p = Path(file)
    traj = read_trajectory_csv(p)
    try:
        traj = traj.with_timescale(timescale)
    except TrajectoryError as err:
        raise TrajectoryError(f"--timescale: {err}".replace("trajectory: ", "")) from None
    return NominalTrajectory(traj, bool(relative), p.name, file_sha256(p))


def nominal_passes(reference: Track, spec: NominalTrajectory, *,
                   window: tuple[float, float] | None = None) -> tuple[Pass, ...]:
    """The passes of ``spec`` in ``reference`` (inside ``window``, s, when given).

    Raises
    ------
    TrajectoryError, LogFormatError
        No pass; bad stamps.
    """
    check_stamps(reference)
    t, r = reference.t_s, reference.values[:, :3]
    if window is not None:
        inside = (t >= window[0]) & (t <= window[1])
        t, r = t[inside], r[inside]
    return find_passes(t, r, spec.trajectory, relative=spec.relative, name=reference.name)


def phase_record(spec: NominalTrajectory, passes: tuple[Pass, ...]) -> dict[str, Any]:
    """The fit's ``phase`` record (module docstring)."""
    return {"kind": PHASE_KIND, "definition": PHASE_DEFINITION,
            "trajectory": spec.record(), "timescale": spec.timescale,
            "relative": spec.relative, "period_s": spec.period_s,
            "t0_s": passes[0].t_start, "laps": len(passes),
            "passes": [p.describe() for p in passes]}


def fit_nominal_tracks(reference: Track, measured: Track, spec: NominalTrajectory, *,
                       order: int | str = 1, window: tuple[float, float] | None = None,
                       max_gap_s: float = 0.25, order_cap: int = DEFAULT_CAP,
                       source: Mapping[str, Any] | None = None,
                       frame: str | None = None) -> FourierFit:
    """Find the passes and fit the error over them (module docstring).

    Parameters
    ----------
    reference, measured : Track
        The log's reference and measured positions (x, y, z, m), s on one clock.
    spec : NominalTrajectory
    order : int or "auto"
        Harmonics of the pass's fundamental ``2 pi / (S T)``.
    window : (float, float), optional
        Look for passes inside ``(t0, t1)`` only, s.
    max_gap_s : float
        Longest gap between samples inside a pass, s.
    order_cap : int
        Highest order ``"auto"`` tests.
    source : mapping, optional
        Completed with the window, samples, passes.
    frame : {"inertial"}, optional
        The error frame; only ``inertial`` (x, y, z).

    Raises
    ------
    TrajectoryError, LogFormatError, SegmentationError, FitError
        One line (the caller prefixes the file name).
    """
    if frame not in (None, "inertial"):
        raise SegmentationError(f"a pass of a trajectory is fitted in the inertial frame (x, y, "
                                f"z), not {frame!r}")
    if order != "auto" and (isinstance(order, bool) or not isinstance(order, (int, np.integer))
                            or order < 0):
        raise FitError(f"order must be a non-negative integer or 'auto', got {order!r}")
    passes = nominal_passes(reference, spec, window=window)
    check_stamps(measured)
    times, errors, groups = [], [], []
    for k, ps in enumerate(passes):
        t0, t1 = ps.t_start, ps.t_end
        for tr in (reference, measured):
            check_finite(tr, t0, t1, [0, 1, 2])
            check_gaps(tr, t0, t1, max_gap_s)
        t, e = inertial_error(measured, reference, t0, t1)
        times.append(t)
        errors.append(e)
        groups.append(np.full(t.size, k, dtype=np.int64))
    t = np.concatenate(times)
    y = np.concatenate(errors)
    lab = np.concatenate(groups)
    theta = np.concatenate([ps.phase(tt) for ps, tt in zip(passes, times, strict=True)])
    choice = None
    if order == "auto":
        choice = choose_order(theta, y, lab, OUTPUTS, cap=order_cap)
        n = choice.order
    else:
        n = int(order)
    # One pass: samples in time order, autocorrelated, a single short record -> prewhitened
    # Newey-West (the plain Bartlett sum covers 87 % at 95 % on such records); several: spread.
    coef = fit_series(theta, y, n, groups=lab, single_se="newey-west-prewhitened")
    src: dict[str, Any] = {**(source or {}), "samples": int(t.size),
                           "window_s": [passes[0].t_start, passes[-1].t_end],
                           "path": {"period_s": spec.period_s, "t0_s": passes[0].t_start,
                                    "laps": len(passes), "kind": PHASE_KIND}}
    return build_fit(coef, y, outputs=OUTPUTS, omega=passes[0].omega,
                     circles=range(len(passes)), frame="inertial",
                     phase=phase_record(spec, passes), source=src,
                     order_choice=None if choice is None else choice.describe())


def fit_nominal_log(path: str | os.PathLike[str], spec: NominalTrajectory, *,
                    order: int | str = 1, window: tuple[float, float] | None = None,
                    topic_map: TopicMap | None = None, stamp: str = "header",
                    fmt: str | None = None, max_gap_s: float = 0.25,
                    order_cap: int = DEFAULT_CAP, frame: str | None = None) -> FourierFit:
    """Read a log's reference and measured positions and fit its passes of ``spec``.

    Parameters as for :func:`fit_nominal_tracks`; ``topic_map``, ``stamp``, ``fmt`` as for
    :func:`~ilctool.workflows.fit.fit_log`. ``source`` records the file, sha256, format,
    preset, topics, stamp and the window (ns and s).

    Raises
    ------
    LogFormatError, TopicError, TrajectoryError, SegmentationError, FitError
        One line naming the file.
    """
    reference, measured, source, t0_ns = read_tracks(path, topic_map=topic_map, stamp=stamp,
                                                     fmt=fmt)
    name = Path(path).name
    try:
        fit = fit_nominal_tracks(reference, measured, spec, order=order, window=window,
                                 max_gap_s=max_gap_s, order_cap=order_cap, source=source,
                                 frame=frame)
    except IlcError as err:
        from ilctool.workflows.log_tracks import prefixed

        raise prefixed(err, name) from None
    w = fit.source["window_s"]
    src = dict(fit.source)
    src["window_ns"] = [int(t0_ns + round(w[0] * 1e9)), int(t0_ns + round(w[1] * 1e9))]
    src["log_start_ns"] = t0_ns
    return replace(fit, source=src)


def read_tracks(path: str | os.PathLike[str], *, topic_map: TopicMap | None = None,
                stamp: str = "header", fmt: str | None = None
                ) -> tuple[Track, Track, dict[str, Any], int]:
    """A log's reference and measured tracks (s since the log's start, one clock), its
    ``source`` record and the log's start, ns.

    Raises
    ------
    LogFormatError, TopicError
        One line naming the file.
    """
    p = Path(path)
    tracks = read_role_tracks(p, fmt, topic_map, stamp)
    name, reference, measured = tracks.name, tracks.reference, tracks.measured
    tmap, topics, fmt_name, t0_ns = tracks.topic_map, tracks.topics, tracks.format, tracks.t0_ns
    source = {"file": name, "sha256": log_sha256(p), "format": fmt_name, "preset": tmap.name,
              "topics": {k: v for k, v in topics.items() if v is not None and
                         k in ("measured", "reference")},
              "stamp": stamp, "iteration": None}
    return reference, measured, source, t0_ns


def fit_nominal_arrays(t_s: ArrayLike, measured_xyz: ArrayLike, reference_xyz: ArrayLike,
                       spec: NominalTrajectory, *, reference_t_s: ArrayLike | None = None,
                       order: int | str = 1, window: tuple[float, float] | None = None,
                       max_gap_s: float = 0.25, order_cap: int = DEFAULT_CAP,
                       name: str = "arrays") -> FourierFit:
    """:func:`fit_nominal_tracks` of plain arrays (times in s, positions (n, 3) in m).

    Raises
    ------
    LogFormatError, TrajectoryError, SegmentationError, FitError
        One line starting with ``name``.
    """
    try:
        t = np.asarray(t_s, dtype=np.float64)
        measured = Track(f"{name}: measured position", t,
                         np.asarray(measured_xyz, dtype=np.float64))
        reference = Track(f"{name}: reference position",
                          t if reference_t_s is None else np.asarray(reference_t_s, np.float64),
                          np.asarray(reference_xyz, dtype=np.float64))
        for tr in (measured, reference):
            if tr.values.ndim != 2 or tr.values.shape[1] != 3:
                raise LogFormatError(f"{tr.name}: needs 3 columns (x, y, z)")
        return fit_nominal_tracks(reference, measured, spec, order=order, window=window,
                                  max_gap_s=max_gap_s, order_cap=order_cap,
                                  source={"file": name})
    except (LogFormatError, TrajectoryError, SegmentationError, FitError) as err:
        if str(err).startswith(name):
            raise
        raise prefixed(err, name) from None


def describe_passes(path: str | os.PathLike[str], spec: NominalTrajectory, *,
                    topic_map: TopicMap | None = None, stamp: str = "header",
                    fmt: str | None = None) -> dict[str, Any]:
    """What ``ilctool inspect --nominal TRAJ.csv`` shows: the passes of ``spec`` found in the
    log's reference, or why there is none (``problem``), with the trajectory and timescale.

    Raises
    ------
    LogFormatError, TopicError
        An unreadable log or one without the reference's topic (a log without a pass is
        described, not refused).
    """
    reference, _, _, _ = read_tracks(path, topic_map=topic_map, stamp=stamp, fmt=fmt)
    out: dict[str, Any] = {"trajectory": spec.record(), "timescale": spec.timescale,
                           "relative": spec.relative, "period_s": spec.period_s}
    try:
        out["passes"] = [p.describe() for p in nominal_passes(reference, spec)]
    except (TrajectoryError, LogFormatError) as err:
        out["passes"] = []
        out["problem"] = str(err)
    return out


def passes_text(described: Mapping[str, Any]) -> list[str]:
    """Lines of :func:`describe_passes` for ``inspect``'s printout."""
    traj = described["trajectory"]
    head = (f"nominal:   {traj['file']} ({traj['pieces']} pieces, {traj['duration_s']:.4f} s) "
            f"x timescale {described['timescale']:g} = {described['period_s']:.4f} s a pass"
            + (", relative" if described["relative"] else ""))
    lines = [head]
    if described.get("problem"):
        lines.append(f"passes:    none: {described['problem']}")
        return lines
    for k, p in enumerate(described["passes"]):
        offset = ", ".join(f"{v:+.3f}" for v in p["offset_m"])
        lines.append(f"pass {k}:    {p['t_start_s']:.3f}..{p['t_end_s']:.3f} s, measured "
                     f"{p['measured_duration_s']:.4f} s (timescale {p['measured_timescale']:.5f}),"
                     f" offset ({offset}) m, reference {p['rms_m'] * 1e3:.2f} mm rms from the "
                     f"trajectory, {p['samples']} samples")
    lines.append(f"           (ilctool fit --nominal {traj['file']} fits the error over the "
                 "pass(es))")
    return lines
