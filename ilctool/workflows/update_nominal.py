r"""Setpoint-offset learning from flights that fly an uploaded trajectory once.

The flight side uploads the nominal trajectory (iteration 0) or the shaped one (nominal plus the
learned offsets ``v_hat(theta)``, ``ilctool export``), starts it at the timescale ``S`` and flies
it once. :func:`pass_error_fit` turns such a log into what
:func:`ilctool.workflows.setpoint_learning.update_setpoints` learns from:

- the pass: the log's reference aligned to the trajectory the flight flew (the shaped one when
  previous corrections are given, rebuilt at the nominal's piece durations by
  :func:`~ilctool.core.paths.trajectory.fit_trajectory`;
  :func:`~ilctool.core.paths.passes.find_passes`);
- the error against the **nominal** trajectory, evaluated exactly at the pass's phase
  :math:`\theta = 2\pi (t - t_s)/(S T)`: ``measured(t) - p((t - t_s)/S) - o``. Without
  ``relative``, ``o`` is the trajectory's own offset. A relative flight places the path where
  the vehicle starts, so a constant offset has no effect on it and cannot be learned: ``o`` is
  the least-squares offset of the measured path from the nominal, fitted with the harmonics
  (the constant harmonic of the error is zero by construction, and so stays its correction);
- the fit (outputs ``x, y, z``, inertial, phase record ``nominal``) and the nominal path the
  corrections file carries: the trajectory as a Fourier series in that phase
  (:class:`~ilctool.core.paths.nominal.NominalPath`, what ``export --format setpoints`` shapes)
  with a ``trajectory`` record (file, sha256, timescale, relative, durations) that says which
  trajectory the offsets shape, checked by the next update.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.fourier import fit_series
from ilctool.core.paths.circles import Track, check_finite, check_gaps, check_stamps
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.paths.passes import Pass, find_passes
from ilctool.core.paths.shaped_trajectory import shaped_trajectory as shape
from ilctool.core.paths.trajectory import PolynomialTrajectory
from ilctool.core.types import OMEGA_RTOL, Corrections, FourierFit
from ilctool.errors import CorrectionsError, IlcError, MismatchError, TrajectoryError
from ilctool.io.files import read_corrections
from ilctool.io.trajectory_csv import file_sha256
from ilctool.workflows.fit_build import build_fit
from ilctool.workflows.fit_nominal import OUTPUTS, NominalTrajectory, phase_record, read_tracks
from ilctool.workflows.log_tracks import prefixed

__all__ = ["pass_error_fit", "pass_error_tracks", "nominal_record", "corrections_trajectory",
           "shaped_trajectory", "one_pass", "NOMINAL_SAMPLES", "NOMINAL_ORDER"]

#: Samples of one pass the corrections' nominal path is interpolated from.
NOMINAL_SAMPLES = 2048
#: Harmonics of the corrections' nominal path.
NOMINAL_ORDER = 64


def nominal_record(spec: NominalTrajectory) -> dict[str, Any]:
    """The corrections file's ``nominal``: the trajectory as a Fourier series in the pass's phase
    plus its ``trajectory`` record (module docstring)."""
    traj = spec.trajectory.with_offset(np.zeros(3))
    n = NOMINAL_SAMPLES
    t = spec.period_s * np.arange(n) / n
    path = NominalPath.from_samples(traj.position(t), spec.period_s, order=NOMINAL_ORDER)
    coef = np.asarray(spec.trajectory.coefficients)
    return {**path.as_dict(), "trajectory": {
        **spec.record(), "timescale": spec.timescale, "relative": spec.relative,
        "durations_s": [float(d) for d in spec.trajectory.durations],
        "coefficients": coef.reshape(coef.shape[0], -1).tolist()}}


def corrections_trajectory(file: str | os.PathLike[str], *, timescale: float | None = None,
                           relative: bool = False) -> NominalTrajectory:
    """The trajectory a corrections file of a trajectory flown once shapes, shaped by its
    offsets: what a flight of its export flies (``--nominal CORR.json`` of ``fit``,
    ``inspect``). Its name and sha256 are the corrections file's.

    Parameters
    ----------
    timescale : float, optional
        Must be the record's when given (``None``: the record's).
    relative : bool
        Also relative when the record is not.

    Raises
    ------
    FileFormatError, CorrectionsError, MismatchError
        Not a corrections file of a trajectory flown once (no ``nominal.trajectory`` with
        its coefficients), or another timescale.
    """
    p = Path(file)
    corr = read_corrections(p)
    record = dict(corr.nominal or {}).get("trajectory")
    if not isinstance(record, Mapping) or "coefficients" not in record:
        raise CorrectionsError(f"{p.name}: not the corrections of a trajectory flown once (no "
                               "nominal trajectory with its coefficients): give the trajectory "
                               "CSV")
    try:
        durations = np.asarray(record["durations_s"], dtype=np.float64)
        coef = np.asarray(record["coefficients"], dtype=np.float64)
        order = coef.shape[1] // 4 - 1 if coef.ndim == 2 else -1
        nominal = PolynomialTrajectory(durations, coef.reshape(coef.shape[0], 4, order + 1),
                                       float(record["timescale"]))
    except (KeyError, TypeError, ValueError, IndexError, IlcError) as exc:
        raise CorrectionsError(f"{p.name}: malformed nominal trajectory ({exc})") from None
    if timescale is not None and abs(timescale - nominal.timescale) > 1e-9 * timescale:
        raise MismatchError(f"{p.name}: shapes {record.get('file')} at timescale "
                            f"{nominal.timescale:g}, not {timescale:g}")
    spec = NominalTrajectory(nominal, bool(record.get("relative")) or relative,
                             str(record.get("file", p.name)), str(record.get("sha256", "")))
    _check_previous(corr, spec, p.name)
    return NominalTrajectory(shaped_trajectory(spec, corr), spec.relative, p.name,
                             file_sha256(p))


def _check_previous(previous: Corrections, spec: NominalTrajectory, name: str) -> None:
    record = dict(previous.nominal or {}).get("trajectory")
    if not isinstance(record, Mapping):
        raise MismatchError(f"{name}: corrections are not of a trajectory flown once (their "
                            "nominal path has no trajectory record); fly and update with the "
                            "same --nominal TRAJ.csv")
    if spec.sha256 and record.get("sha256") != spec.sha256:
        raise MismatchError(f"{name}: corrections shape {record.get('file')} (sha256 "
                            f"{str(record.get('sha256'))[:12]}...), not {spec.file}")
    if abs(float(record.get("timescale", 0.0)) - spec.timescale) > 1e-9 * spec.timescale:
        raise MismatchError(f"{name}: corrections are for timescale {record.get('timescale')}, "
                            f"the flight's --timescale is {spec.timescale:g}")
    omega = 2 * np.pi / spec.period_s
    if abs(previous.omega - omega) > OMEGA_RTOL * omega:
        raise MismatchError(f"{name}: corrections at {previous.omega:.5f} rad/s, the pass at "
                            f"{omega:.5f} rad/s")


def shaped_trajectory(spec: NominalTrajectory, corrections: Corrections) -> PolynomialTrajectory:
    """The nominal trajectory plus the offsets ``v_hat(theta)``, refitted at the nominal's piece
    durations (:func:`ilctool.core.paths.shaped_trajectory.shaped_trajectory`, what ``export
    --format crazyflie`` writes): what a flight of the corrections flew."""
    traj = spec.trajectory
    shaped = shape(traj, corrections.omega, corrections.r0, corrections.r, corrections.s)
    return shaped.with_offset(np.asarray(traj.offset))


def one_pass(passes: tuple[Pass, ...], name: str) -> Pass:
    """The one pass an update (or a one-lap flight) learns from; several are refused."""
    if len(passes) != 1:
        starts = ", ".join(f"{p.t_start:.2f}" for p in passes)
        raise TrajectoryError(f"{name}: {len(passes)} passes of the trajectory (at {starts} s); "
                              "an update learns from one: choose it with --window T0:T1")
    return passes[0]


def pass_error_tracks(reference: Track, measured: Track, spec: NominalTrajectory, *,
                      previous: Corrections | None, order: int,
                      window: tuple[float, float] | None = None, max_gap_s: float = 0.25,
                      source: Mapping[str, Any] | None = None) -> FourierFit:
    """The error fit of one pass against the nominal trajectory, from tracks (module
    docstring; ``previous``: the corrections the flight flew, already checked against
    ``spec``).

    Raises
    ------
    LogFormatError, TrajectoryError, FitError
        One line (the caller prefixes the file name).
    """
    flown = spec.trajectory if previous is None else shaped_trajectory(spec, previous)
    check_stamps(reference)
    check_stamps(measured)
    t_r, r = reference.t_s, reference.values[:, :3]
    if window is not None:
        keep = (t_r >= window[0]) & (t_r <= window[1])
        t_r, r = t_r[keep], r[keep]
    found = one_pass(find_passes(t_r, r, flown, relative=spec.relative, name=reference.name),
                      reference.name)
    t0, t1 = found.t_start, found.t_end
    check_finite(measured, t0, t1, [0, 1, 2])
    check_gaps(measured, t0, t1, max_gap_s)
    sel = (measured.t_s >= t0) & (measured.t_s < t1)
    t = measured.t_s[sel]
    theta = found.phase(t)
    nominal = spec.trajectory.with_offset(np.zeros(3)).position(t - t0)
    deviation = measured.values[sel][:, :3] - nominal
    # the nominal where the flight put it: the trajectory's offset, or (relative) the
    # least-squares one, fitted with the harmonics (the constant cannot be learned on a
    # relative flight: its a0 is 0)
    offset = np.asarray(spec.trajectory.offset)
    coef = fit_series(theta, deviation - offset, order, single_se="newey-west-prewhitened")
    if spec.relative:
        offset = offset + coef.a0
        coef = replace(coef, a0=np.zeros(3))
    err = deviation - offset
    phase = phase_record(spec, (found,))
    phase["error_offset_m"] = [float(v) for v in offset]
    src = {**(source or {}), "samples": int(t.size), "window_s": [t0, t1], "frame": "inertial",
           "path": {"period_s": spec.period_s, "t0_s": t0, "laps": 1, "kind": "nominal"}}
    return build_fit(coef, err, outputs=OUTPUTS, omega=found.omega, circles=(0,),
                     frame="inertial", phase=phase, source=src)


def pass_error_fit(log_path: str | os.PathLike[str], spec: NominalTrajectory, *,
                   previous: Corrections | None, previous_name: str = "previous",
                   order: int, topic_map: Any = None, stamp: str = "header",
                   fmt: str | None = None, window: tuple[float, float] | None = None,
                   max_gap_s: float = 0.25) -> tuple[FourierFit, dict[str, Any], str, str]:
    """The error fit of a one-pass log against the nominal trajectory (module docstring).

    Returns
    -------
    fit : FourierFit
        Outputs x, y, z (m), inertial frame, omega ``2 pi / (S T)``, phase ``nominal``.
    nominal : dict
        The corrections file's ``nominal`` (:func:`nominal_record`).
    name, sha256 : str
        The log's file name and hash (provenance).

    Raises
    ------
    LogFormatError, TopicError, TrajectoryError, MismatchError, FitError
        One line naming the file.
    """
    if previous is not None:
        _check_previous(previous, spec, previous_name)
    reference, measured, source, _ = read_tracks(log_path, topic_map=topic_map, stamp=stamp,
                                                 fmt=fmt)
    name = Path(log_path).name
    try:
        fit = pass_error_tracks(reference, measured, spec, previous=previous, order=order,
                                window=window, max_gap_s=max_gap_s, source=source)
    except IlcError as exc:
        raise prefixed(exc, name) from None
    return fit, nominal_record(spec), name, str(source["sha256"])

