"""Turn a simulated flight into the :class:`~ilctool.io.signals.Recording` a log writer takes.

The topics, types, rates and metadata are the simulator's log contract (SPEC 6):

=======================  ====================================  =======  ==========================
topic                    type                                  rate     content
=======================  ====================================  =======  ==========================
``/vehicle/pose``        ``geometry_msgs/msg/PoseStamped``     200 Hz   motion capture, z-up
``/vehicle/reference``   ``geometry_msgs/msg/PoseStamped``     50 Hz    reference, yaw = theta
``/pendulum/position``   ``geometry_msgs/msg/PointStamped``    200 Hz   ``(r, s, zeta)``, m
``/vehicle/state``       ``std_msgs/msg/Float64MultiArray``    50 Hz    estimated state + theta
``/vehicle/command``     ``std_msgs/msg/Float64MultiArray``    50 Hz    ``v`` total
``/ilc/correction``      ``std_msgs/msg/Float64MultiArray``    50 Hz    ``v_hat`` applied
``/ilc/iteration``       ``std_msgs/msg/Int32``                50 Hz    active iteration
``/ilc/metadata``        ``std_msgs/msg/String``               once     JSON of the metadata
=======================  ====================================  =======  ==========================

Header stamps are the time of validity of the data (frame ``world``). The reference covers the
whole flight, ``t = 0 .. t_end`` every 20 ms, so it brackets every pose. Motion-capture messages are
logged when they arrive (``latency_measurement_s`` after their stamp); the controller's messages
are logged at the time their command takes effect, which is also their time of validity, because
``Float64MultiArray`` and ``Int32`` carry no header and readers stamp them with the log time.

Metadata records: ``ilctool.circle`` (``cx, cy, z0, radius, omega``) and ``ilctool.run``
(``scenario, seed, iteration, corrections_sha256, version``, plus ``circles``, ``schedule``,
``pendulum_length_m`` and ``scenario_source``), all values decimal strings.
"""

from __future__ import annotations

import json

import numpy as np

from ilctool._version import package_version
from ilctool.io.signals import METADATA_TOPIC, Recording, TopicData, as_metadata
from ilctool.rig.parameters import INPUT_NAMES, STATE_NAMES
from ilctool.sim.rig.run import CONTROL_HZ, SAMPLE_HZ, SimResult

__all__ = ["to_recording", "run_metadata", "TOPICS", "STATE_LABELS", "INPUT_LABELS",
           "euler_to_quaternion"]

#: Topic name -> message type of a simulator log.
TOPICS: dict[str, str] = {
    "/vehicle/pose": "geometry_msgs/msg/PoseStamped",
    "/vehicle/reference": "geometry_msgs/msg/PoseStamped",
    "/pendulum/position": "geometry_msgs/msg/PointStamped",
    "/vehicle/state": "std_msgs/msg/Float64MultiArray",
    "/vehicle/command": "std_msgs/msg/Float64MultiArray",
    "/ilc/correction": "std_msgs/msg/Float64MultiArray",
    "/ilc/iteration": "std_msgs/msg/Int32",
    METADATA_TOPIC: "std_msgs/msg/String",
}
#: Column names of ``/vehicle/state``.
STATE_LABELS: tuple[str, ...] = STATE_NAMES + ("theta",)
#: Column names of ``/vehicle/command`` and ``/ilc/correction``.
INPUT_LABELS: tuple[str, ...] = INPUT_NAMES


def euler_to_quaternion(alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(qx, qy, qz, qw)`` of ``R = Rz(alpha) Ry(beta) Rx(gamma)``, (n, 4)."""
    ca, sa = np.cos(0.5 * np.asarray(alpha)), np.sin(0.5 * np.asarray(alpha))
    cb, sb = np.cos(0.5 * np.asarray(beta)), np.sin(0.5 * np.asarray(beta))
    cg, sg = np.cos(0.5 * np.asarray(gamma)), np.sin(0.5 * np.asarray(gamma))
    return np.column_stack((
        ca * cb * sg - sa * sb * cg,
        ca * sb * cg + sa * cb * sg,
        sa * cb * cg - ca * sb * sg,
        ca * cb * cg + sa * sb * sg,
    ))


def run_metadata(result: SimResult) -> dict[str, dict[str, str]]:
    """The ``ilctool.circle`` and ``ilctool.run`` metadata records of a flight."""
    p = result.params
    cfg = result.config
    circle = as_metadata({"cx": float(p.center_xy_m[0]), "cy": float(p.center_xy_m[1]),
                          "z0": float(p.height_m), "radius": float(p.radius_m),
                          "omega": float(p.omega)})
    its = result.iteration
    changes = [0] + [int(i) for i in np.flatnonzero(np.diff(its)) + 1] if len(its) else []
    schedule = ",".join(f"{result.t_control_s[i]:.6f}:{int(its[i])}" for i in changes)
    run = as_metadata({
        "scenario": result.scenario.name,
        "scenario_source": result.scenario.source,
        "seed": int(cfg.seed),
        "iteration": int(its[0]) if len(its) else 0,
        "corrections_sha256": cfg.corrections_sha256,
        "version": package_version(),
        "circles": float(cfg.circles),
        "schedule": schedule,
        "pendulum_length_m": float(p.pendulum_length_m),
    })
    return {"ilctool.circle": circle, "ilctool.run": run}


def _ns(t_s: np.ndarray, start_ns: int) -> np.ndarray:
    return np.int64(start_ns) + np.rint(np.asarray(t_s) * 1e9).astype(np.int64)


def to_recording(result: SimResult) -> Recording:
    """The log of a simulated flight (see the module docstring for the contract).

    Parameters
    ----------
    result : SimResult

    Returns
    -------
    Recording
    """
    cfg = result.config
    start = int(cfg.start_time_ns)
    t_pose = _ns(result.t_s, start)
    t_pose_log = t_pose + np.int64(round(cfg.latency_measurement_s * 1e9))
    t_ctl = _ns(result.t_control_s, start)
    pm = result.pose_measured
    pose = np.column_stack((pm[:, :3], euler_to_quaternion(pm[:, 3], pm[:, 4], pm[:, 5])))
    # the reference at 50 Hz over the whole flight, [0, t_end] (brackets every pose sample)
    every = SAMPLE_HZ // CONTROL_HZ
    t_ref = t_pose[::every]
    half = 0.5 * result.theta[::every]
    n_r = len(t_ref)
    reference = np.column_stack((result.reference[::every], np.zeros(n_r), np.zeros(n_r),
                                 np.sin(half), np.cos(half)))
    state = np.column_stack((result.estimate, result.theta_control))
    meta = run_metadata(result)
    topics = [
        TopicData("/vehicle/pose", TOPICS["/vehicle/pose"], t_pose_log, pose,
                  header_stamp_ns=t_pose),
        TopicData("/vehicle/reference", TOPICS["/vehicle/reference"], t_ref, reference,
                  header_stamp_ns=t_ref),
        TopicData("/pendulum/position", TOPICS["/pendulum/position"], t_pose_log,
                  np.array(result.pendulum_measured), header_stamp_ns=t_pose),
        TopicData("/vehicle/state", TOPICS["/vehicle/state"], t_ctl, state,
                  labels=STATE_LABELS),
        TopicData("/vehicle/command", TOPICS["/vehicle/command"], t_ctl,
                  np.array(result.command), labels=INPUT_LABELS),
        TopicData("/ilc/correction", TOPICS["/ilc/correction"], t_ctl,
                  np.array(result.correction), labels=INPUT_LABELS),
        TopicData("/ilc/iteration", TOPICS["/ilc/iteration"], t_ctl,
                  result.iteration.astype(np.float64)[:, None]),
        TopicData(METADATA_TOPIC, TOPICS[METADATA_TOPIC], np.array([start], dtype=np.int64),
                  strings=(json.dumps(meta, sort_keys=True),)),
    ]
    return Recording(topics=topics, metadata=meta)

