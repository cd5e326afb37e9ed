"""Shared fixtures for the log writer and ROS reader tests: one small recording holding every
writable message type, written once per session in every format."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import settings

from ilctool.io.signals import Recording, TopicData
from ilctool.io.writers import write_log

# every property test of the I/O layer is derandomized (a fixed, reproducible corpus)
settings.register_profile("ilctool-io", derandomize=True, deadline=None)
settings.load_profile("ilctool-io")

#: format -> file or directory name of the shared logs.
LOG_NAMES = {"mcap": "rec.mcap", "rosbag2": "rec_bag2", "rosbag2-mcap": "rec_bag2m",
             "rosbag1": "rec.bag"}
FORMATS = tuple(LOG_NAMES)

METADATA = {
    "ilctool.circle": {"cx": "0.25", "cy": "-0.5", "z0": "1.5", "radius": "1.0",
                       "omega": "2.0943951023931953"},
    "ilctool.run": {"scenario": "paper", "seed": "7", "iteration": "0"},
}

#: crazyflie_interfaces/msg/FullState.msg of Crazyswarm2 (IMRCLab/crazyswarm2): the fields of
#: its generated C/C++ types; the same text as crazyswarm's ROS 1 FullState.msg with the
#: ROS 2 header type.
FULL_STATE_MSG = ("std_msgs/Header header\ngeometry_msgs/Pose pose\ngeometry_msgs/Twist twist\n"
                  "geometry_msgs/Vector3 acc\n")

#: topic -> child frame to read (TF topics) or None.
CHILD = {"/tf": "cf1", "/tf_single": None}


def make_recording(n: int = 13, seed: int = 0) -> Recording:
    """Every writable type; uneven rates and stamps a little before the log time."""
    rng = np.random.default_rng(seed)
    t0 = 1_700_000_000_123_456_789

    def times(k: int, step_ns: int, phase: int) -> np.ndarray:
        return t0 + phase + step_ns * np.arange(k, dtype=np.int64)

    def td(topic: str, msgtype: str, k: int, cols: int, step: int, phase: int,
           labels: tuple[str, ...] = (), frame: str = "world") -> TopicData:
        lt = times(k, step, phase)
        return TopicData(topic, msgtype, lt, rng.normal(size=(k, cols)),
                         header_stamp_ns=lt - rng.integers(0, 30_000_000, size=k),
                         labels=labels, frame_id=frame)

    state_labels = ("u", "v", "w", "theta")
    topics = [
        td("/vehicle/pose", "geometry_msgs/msg/PoseStamped", n, 7, 5_000_000, 0),
        td("/vehicle/reference", "geometry_msgs/msg/PoseStamped", n // 2, 7, 20_000_000, 7),
        td("/pendulum/position", "geometry_msgs/msg/PointStamped", n, 3, 5_000_000, 11,
           frame="pendulum_base"),
        td("/tf_single", "geometry_msgs/msg/TransformStamped", n, 7, 5_000_000, 13,
           labels=("body",)),
        td("/tf", "tf2_msgs/msg/TFMessage", n, 14, 5_000_000, 17, labels=("cf1", "pendulum")),
        td("/odom", "nav_msgs/msg/Odometry", n, 13, 5_000_000, 19, labels=("base_link",)),
        td("/cmd_traj", "trajectory_msgs/msg/MultiDOFJointTrajectory", n, 7, 5_000_000, 23,
           labels=("cf1",)),
        td("/vehicle/state", "std_msgs/msg/Float64MultiArray", n, 4, 5_000_000, 29,
           labels=state_labels),
        TopicData("/ilc/iteration", "std_msgs/msg/Int32", times(n, 5_000_000, 31),
                  np.where(np.arange(n) < n // 2, 0.0, 1.0)[:, None] - 3.0),
        td("/scalar", "std_msgs/msg/Float64", n, 1, 5_000_000, 37),
        td("/cf1/cmd_full_state", "crazyflie_interfaces/msg/FullState", n, 16, 5_000_000, 43),
        TopicData("/ilc/metadata", "std_msgs/msg/String", times(1, 1, 1),
                  strings=(json.dumps(METADATA, sort_keys=True),)),
        TopicData("/notes", "std_msgs/msg/String", times(3, 1_000_000, 41),
                  strings=("", "héllo wörld", "x" * 17)),
    ]
    return Recording(topics, metadata=METADATA)


def expected_values(td: TopicData) -> np.ndarray:
    """The ``FIELDS`` columns a reader must return for ``td``."""
    if td.msgtype == "tf2_msgs/msg/TFMessage":
        j = td.labels.index(CHILD[td.topic])
        return td.values[:, 7 * j : 7 * j + 7]
    if td.msgtype == "trajectory_msgs/msg/MultiDOFJointTrajectory":
        return td.values[:, :7]
    return np.asarray(td.values, dtype=np.float64)


def has_header(msgtype: str) -> bool:
    return msgtype.split("/")[-1] not in ("Float64MultiArray", "Int32", "Float64", "String")


def values_of(msgtype: str, msg: Any, child: str | None = None) -> tuple[int | None, list]:
    """(header stamp ns, values) of a message deserialised by mcap_ros2 or rosbags.

    Written out field by field here, independently of ilctool's decoders.
    """

    def stamp(h: Any) -> int:
        nsec = h.stamp.nanosec if hasattr(h.stamp, "nanosec") else h.stamp.nsec
        return int(h.stamp.sec) * 10**9 + int(nsec)

    def pose(p: Any) -> list:
        return [p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y,
                p.orientation.z, p.orientation.w]

    def tr(t: Any) -> list:
        return [t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y,
                t.rotation.z, t.rotation.w]

    name = msgtype.split("/")[-1]
    if name == "PoseStamped":
        return stamp(msg.header), pose(msg.pose)
    if name == "PointStamped":
        return stamp(msg.header), [msg.point.x, msg.point.y, msg.point.z]
    if name == "TransformStamped":
        return stamp(msg.header), tr(msg.transform)
    if name == "TFMessage":
        t = next(x for x in msg.transforms if x.child_frame_id == child)
        return stamp(t.header), tr(t.transform)
    if name == "FullState":
        tw = msg.twist
        return stamp(msg.header), pose(msg.pose) + [
            tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z,
            msg.acc.x, msg.acc.y, msg.acc.z]
    if name == "Odometry":
        tw = msg.twist.twist
        return stamp(msg.header), pose(msg.pose.pose) + [
            tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z]
    if name == "MultiDOFJointTrajectory":
        return stamp(msg.header), tr(msg.points[0].transforms[0])
    if name == "Float64MultiArray":
        return None, [float(x) for x in msg.data]
    if name in ("Int32", "Float64"):
        return None, [float(msg.data)]
    if name == "String":
        return None, [msg.data]
    raise AssertionError(msgtype)


@pytest.fixture(scope="session")
def ros_recording() -> Recording:
    return make_recording()


@pytest.fixture(scope="session")
def ros_logs(tmp_path_factory: pytest.TempPathFactory, ros_recording: Recording) -> dict:
    """format -> path of ``ros_recording`` written in that format."""
    root = tmp_path_factory.mktemp("roslogs")
    return {fmt: write_log(root / name, ros_recording, fmt) for fmt, name in LOG_NAMES.items()}


def copy_log(src: Path, dst_dir: Path) -> Path:
    """Copy a log file or bag directory into ``dst_dir``."""
    import shutil

    dst = dst_dir / src.name
    if src.is_dir():
        shutil.copytree(src, dst)
    else:
        shutil.copyfile(src, dst)
    return dst
