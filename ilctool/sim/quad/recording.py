"""A flight of the bundled quad as a log (:class:`~ilctool.io.signals.Recording`).

Topics (``topics="crazyswarm2"``, the default: what a Crazyswarm2 Crazyflie records; the
``crazyswarm2`` topic preset reads it):

==========================  =======================================  ==========================
topic                       type                                     content (100 Hz)
==========================  =======================================  ==========================
``/cf1/pose``               ``geometry_msgs/msg/PoseStamped``        motion capture: position,
                                                                     roll/pitch (yaw 0)
``/cf1/cmd_full_state``     ``crazyflie_interfaces/msg/FullState``   the setpoint flown: x, y,
                                                                     z, identity attitude, v,
                                                                     zero rates, a
``/ilc/iteration``          ``std_msgs/msg/Int32``                   learning iteration
``/ilc/metadata``           ``std_msgs/msg/String``                  JSON of the metadata
==========================  =======================================  ==========================

With ``topics="ilctool"`` the pose and setpoint go to ``/vehicle/pose`` and
``/vehicle/reference`` (PoseStamped, the ``ilctool`` preset) instead. Header stamps are the time
of validity (frame ``world``); messages are logged at their stamp.

Metadata records (decimal strings):

* ``ilctool.path``: ``period_s`` (T), ``phase0_s`` (time of phase 0 of the first lap, s after
  the log's first stamp; lap ``i`` starts at ``phase0_s + i T``), ``laps``, ``phase``
  (``time``: ``theta = 2 pi (t - t0) / T``), ``frame`` (``inertial``), ``rate_hz``;
* ``ilctool.run``: ``vehicle`` (``quad``), ``source`` (``SetpointTable``, ``NominalPath``,
  ``path:<class>`` of :mod:`ilctool.sim.paths` or ``trajectory``), ``scenario``,
  ``scenario_source``, ``seed``, ``iteration``, ``setpoints_sha256``, ``version``.

A flight of one pass of a trajectory (:class:`~ilctool.sim.quad.schedule.PassSource`) has the
record ``ilctool.trajectory`` instead of ``ilctool.path``: ``file`` and ``sha256`` (the
trajectory CSV flown), ``pieces``, ``duration_s`` (``T``, trajectory time), ``timescale``
(``S``), ``pass_s`` (``S T``), ``start_s`` (wall time the pass began, s after the log's first
stamp: phase 0), ``relative`` (``true``/``false``), ``offset_x``, ``offset_y``, ``offset_z``
(m, the shift added to the trajectory), ``hover_before_s``, ``hover_after_s``, ``frame``
(``inertial``), ``rate_hz``. The reference topic holds what was sent (the trajectory flown,
with any correction it carries), the pose topic what motion capture measured.
"""

from __future__ import annotations

import json

import numpy as np

from ilctool._version import package_version
from ilctool.io.signals import METADATA_TOPIC, Recording, TopicData, as_metadata
from ilctool.sim.quad.run import QuadResult
from ilctool.sim.quad.schedule import PassSource, PathSource
from ilctool.sim.rig.recording import euler_to_quaternion

__all__ = ["quad_recording", "quad_metadata", "QUAD_TOPICS", "TOPIC_SETS"]

#: Topic names per topic set: (measured, reference).
TOPIC_SETS: dict[str, tuple[str, str]] = {
    "crazyswarm2": ("/cf1/pose", "/cf1/cmd_full_state"),
    "ilctool": ("/vehicle/pose", "/vehicle/reference"),
}
#: Message type per topic.
QUAD_TOPICS: dict[str, str] = {
    "/cf1/pose": "geometry_msgs/msg/PoseStamped",
    "/cf1/cmd_full_state": "crazyflie_interfaces/msg/FullState",
    "/vehicle/pose": "geometry_msgs/msg/PoseStamped",
    "/vehicle/reference": "geometry_msgs/msg/PoseStamped",
    "/ilc/iteration": "std_msgs/msg/Int32",
    METADATA_TOPIC: "std_msgs/msg/String",
}


def quad_metadata(result: QuadResult) -> dict[str, dict[str, str]]:
    """The ``ilctool.path`` (``ilctool.trajectory`` for a pass) and ``ilctool.run`` metadata
    records of a flight."""
    cfg = result.config
    s = result.schedule
    src = cfg.source
    if isinstance(src, PassSource):
        traj = src.trajectory
        first: tuple[str, dict[str, str]] = ("ilctool.trajectory", as_metadata({
            "file": src.name, "sha256": src.sha256, "pieces": int(traj.n_pieces),
            "duration_s": float(traj.duration), "timescale": float(traj.timescale),
            "pass_s": float(traj.wall_duration), "start_s": float(s.approach_s),
            "relative": "true" if src.relative else "false",
            "offset_x": float(traj.offset[0]), "offset_y": float(traj.offset[1]),
            "offset_z": float(traj.offset[2]), "hover_before_s": float(s.approach_s),
            "hover_after_s": float(src.hover_after_s), "frame": "inertial",
            "rate_hz": float(cfg.params.control_hz)}))
    else:
        first = ("ilctool.path", as_metadata({
            "period_s": float(s.period_s), "phase0_s": float(s.approach_s),
            "laps": float(cfg.laps), "phase": "time", "frame": "inertial",
            "rate_hz": float(cfg.params.control_hz)}))
    kind = ("path:" + type(src.path).__name__ if isinstance(src, PathSource)
            else "trajectory" if isinstance(src, PassSource) else type(src).__name__)
    run = as_metadata({"vehicle": "quad", "source": kind, "scenario": result.scenario.name,
                       "scenario_source": result.scenario.source, "seed": int(cfg.seed),
                       "iteration": int(cfg.iteration),
                       "setpoints_sha256": cfg.setpoints_sha256, "version": package_version()})
    return {first[0]: first[1], "ilctool.run": run}


def quad_recording(result: QuadResult, topics: str = "crazyswarm2") -> Recording:
    """The log of a flight of the quad (module docstring).

    Raises
    ------
    ValueError
        Unknown ``topics``.
    """
    if topics not in TOPIC_SETS:
        raise ValueError(f"unknown topic set {topics!r}; choose one of {', '.join(TOPIC_SETS)}")
    measured, reference = TOPIC_SETS[topics]
    cfg = result.config
    s = result.schedule
    t_ns = np.int64(cfg.start_time_ns) + np.rint(s.t_s * 1e9).astype(np.int64)
    n = t_ns.shape[0]
    att = result.attitude_measured
    quat = euler_to_quaternion(np.zeros(n), att[:, 1], att[:, 0])
    pose = np.column_stack((result.position_measured, quat))
    ident = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    if topics == "crazyswarm2":
        ref_values = np.column_stack((s.position, ident, s.velocity, np.zeros((n, 3)),
                                      s.acceleration))
    else:
        ref_values = np.column_stack((s.position, ident))
    meta = quad_metadata(result)
    data = [
        TopicData(measured, QUAD_TOPICS[measured], t_ns, pose, header_stamp_ns=t_ns),
        TopicData(reference, QUAD_TOPICS[reference], t_ns, ref_values, header_stamp_ns=t_ns),
        TopicData("/ilc/iteration", QUAD_TOPICS["/ilc/iteration"], t_ns,
                  np.full((n, 1), float(cfg.iteration))),
        TopicData(METADATA_TOPIC, QUAD_TOPICS[METADATA_TOPIC], t_ns[:1].copy(),
                  strings=(json.dumps(meta, sort_keys=True),)),
    ]
    return Recording(topics=data, metadata=meta)
