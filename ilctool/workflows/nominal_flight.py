"""A one-pass log of an uploaded trajectory as a
:class:`~ilctool.workflows.setpoint_learning.PeriodicFlight`.

What reads flights (``identify --method reference``, ``predict``) reads a flight of a
trajectory flown once unchanged: its pass is its one lap, its phase the trajectory's own time
(:mod:`ilctool.workflows.fit_nominal`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.paths.circles import check_stamps
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.paths.passes import find_passes
from ilctool.core.paths.periodic import PeriodicPath
from ilctool.core.series import FourierSeries
from ilctool.errors import IlcError
from ilctool.workflows.fit_nominal import NominalTrajectory, read_tracks
from ilctool.workflows.log_tracks import prefixed
from ilctool.workflows.setpoint_learning import PeriodicFlight
from ilctool.workflows.update_nominal import nominal_record, one_pass

__all__ = ["read_pass_flight"]


def read_pass_flight(log_path: str | os.PathLike[str], spec: NominalTrajectory, *,
                     topic_map: Any = None, stamp: str = "header", fmt: str | None = None,
                     window: tuple[float, float] | None = None) -> PeriodicFlight:
    """A one-pass log as a :class:`~ilctool.workflows.setpoint_learning.PeriodicFlight` of one
    lap: the pass of ``spec`` found in the reference is the lap (its phase the trajectory's own
    time), so what reads flights (``identify --method reference``, ``predict``) reads it unchanged.

    Raises
    ------
    LogFormatError, TopicError, TrajectoryError
        One line naming the file.
    """
    reference, measured, source, _ = read_tracks(log_path, topic_map=topic_map, stamp=stamp,
                                                 fmt=fmt)
    name = Path(log_path).name
    try:
        check_stamps(reference)
        t_r, r = reference.t_s, reference.values[:, :3]
        if window is not None:
            keep = (t_r >= window[0]) & (t_r <= window[1])
            t_r, r = t_r[keep], r[keep]
        found = one_pass(find_passes(t_r, r, spec.trajectory, relative=spec.relative,
                                      name=reference.name), name)
    except IlcError as exc:
        raise prefixed(exc, name) from None
    nominal = NominalPath.from_dict(nominal_record(spec))
    offset = np.asarray(found.offset_m)
    extent = float(np.max(np.ptp(spec.trajectory.position(
        np.linspace(0.0, spec.period_s, 512)), axis=0)))
    path = PeriodicPath(
        name=f"{name}: reference", period_s=spec.period_s, t0_s=found.t_start,
        t_start=found.t_start, t_end=found.t_end,
        bounds=np.array([found.t_start, found.t_end]),
        model=FourierSeries(nominal.a0 + offset, np.array(nominal.a), np.array(nominal.b)),
        residual_rms=found.rms_m, drift_m=np.zeros(3), extent_m=extent,
        tolerance_m=max(0.1 * extent, 0.02), coarse_period_s=spec.period_s,
        sample_interval_s=float(np.median(np.diff(t_r))))
    ok_r = np.all(np.isfinite(reference.values[:, :3]), axis=1)
    ok_m = np.all(np.isfinite(measured.values[:, :3]), axis=1)
    return PeriodicFlight(name=name, sha256=str(source["sha256"]), t_ref=reference.t_s[ok_r],
                  reference=reference.values[ok_r][:, :3], t_meas=measured.t_s[ok_m],
                  measured=measured.values[ok_m][:, :3], path=path, laps=(0,),
                  source={k: v for k, v in source.items() if k != "iteration"})
