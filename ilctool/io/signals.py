"""Format-neutral containers between log files and the numerical core.

Readers turn one topic of a log into a :class:`Signal` (int64 nanosecond stamps plus a float
array with named columns). Writers take a :class:`Recording` (a list of :class:`TopicData` plus
metadata) and serialise it into MCAP, ROS 2 or ROS 1 bags; the simulator produces Recordings.

Column layouts per message type (``FIELDS``) are the contract between writers, readers and the
segmentation code: a PoseStamped always reads back as ``x, y, z, qx, qy, qz, qw``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilctool.errors import TopicError

__all__ = ["FIELDS", "METADATA_TOPIC", "Signal", "TopicInfo", "TopicData", "Recording",
           "as_metadata"]

#: String topic carrying a log's metadata records as JSON, for formats without native metadata
#: records (ROS 1 bags); the simulator writes it in every format.
METADATA_TOPIC = "/ilc/metadata"

#: Column names of the float array a reader returns for each supported message type.
#: Array-valued types (Float64MultiArray) take their column names from the message layout labels
#: (``layout.dim[0].label`` holds comma-separated names) or ``c0, c1, ...``.
FIELDS: Mapping[str, tuple[str, ...]] = {
    "geometry_msgs/msg/PoseStamped": ("x", "y", "z", "qx", "qy", "qz", "qw"),
    "geometry_msgs/msg/PointStamped": ("x", "y", "z"),
    "geometry_msgs/msg/TransformStamped": ("x", "y", "z", "qx", "qy", "qz", "qw"),
    "tf2_msgs/msg/TFMessage": ("x", "y", "z", "qx", "qy", "qz", "qw"),
    "nav_msgs/msg/Odometry": ("x", "y", "z", "qx", "qy", "qz", "qw",
                              "vx", "vy", "vz", "wx", "wy", "wz"),
    "trajectory_msgs/msg/MultiDOFJointTrajectory": ("x", "y", "z", "qx", "qy", "qz", "qw"),
    "std_msgs/msg/Int32": ("data",),
    "std_msgs/msg/Float64": ("data",),
    # Crazyswarm2's full-state setpoint (``/cfN/cmd_full_state``): pose, twist (linear
    # velocity, body rates), acceleration.
    "crazyflie_interfaces/msg/FullState": ("x", "y", "z", "qx", "qy", "qz", "qw",
                                           "vx", "vy", "vz", "wx", "wy", "wz",
                                           "ax", "ay", "az"),
    # PX4 uORB topics (ULog) and their ROS 2 px4_msgs twins: NED, converted to z-up by readers.
    "px4_msgs/msg/VehicleLocalPosition": ("x", "y", "z", "vx", "vy", "vz", "heading"),
    "px4_msgs/msg/TrajectorySetpoint": ("x", "y", "z", "vx", "vy", "vz", "yaw"),
}


@dataclass(frozen=True, eq=False)
class Signal:
    """One topic of a log as arrays.

    Attributes
    ----------
    topic : str
        Topic (channel) name.
    msgtype : str
        ROS-style type name ``pkg/msg/Type`` (PX4: ``px4_msgs/msg/...``).
    t_ns : (n,) int64 array
        The sample stamps, ns: header stamp when the message has one, else log time.
    log_time_ns : (n,) int64 array
        The time the message was recorded, ns.
    fields : tuple of str
        Column names of ``values``.
    values : (n, len(fields)) float64 array
        Samples, SI units, z-up frame (readers convert NED).
    """

    topic: str
    msgtype: str
    t_ns: np.ndarray
    log_time_ns: np.ndarray
    fields: tuple[str, ...]
    values: np.ndarray

    def __len__(self) -> int:
        return int(self.t_ns.shape[0])

    def column(self, name: str) -> np.ndarray:
        """The column called ``name`` (KeyError-style :class:`TopicError` lists the fields)."""
        try:
            return self.values[:, self.fields.index(name)]
        except ValueError:
            raise TopicError(
                f"topic {self.topic} has no field {name!r}; fields: {', '.join(self.fields)}"
            ) from None


@dataclass(frozen=True)
class TopicInfo:
    """What ``inspect`` shows of a topic: name, type, message count and time span (ns)."""

    topic: str
    msgtype: str
    count: int
    start_ns: int | None = None
    end_ns: int | None = None

    @property
    def rate_hz(self) -> float | None:
        if self.count < 2 or self.start_ns is None or self.end_ns is None:
            return None
        span = (self.end_ns - self.start_ns) * 1e-9
        return (self.count - 1) / span if span > 0 else None


@dataclass(frozen=True, eq=False)
class TopicData:
    """One topic to be written to a log.

    Attributes
    ----------
    topic : str
    msgtype : str
        One of the writable types: ``geometry_msgs/msg/PoseStamped`` (values: n x 7,
        ``x y z qx qy qz qw``), ``geometry_msgs/msg/PointStamped`` (n x 3),
        ``std_msgs/msg/Float64MultiArray`` (n x k, column names in ``labels``),
        ``std_msgs/msg/Int32`` (n x 1), ``std_msgs/msg/String`` (``strings``),
        ``crazyflie_interfaces/msg/FullState`` (n x 16, ``x y z qx qy qz qw vx vy vz wx wy wz
        ax ay az``); all types of :data:`ilctool.io.ros.encode.ENCODABLE`, columns per
        :data:`FIELDS`.
    log_time_ns : (n,) int64 array
        Record time of each message.
    header_stamp_ns : (n,) int64 array or None
        Header stamp (types with a header); defaults to ``log_time_ns``.
    values : (n, k) float64 array, or None for String topics
    labels : tuple of str
        Column names for Float64MultiArray.
    strings : tuple of str
        Payloads for String topics.
    frame_id : str
        Header frame id.
    """

    topic: str
    msgtype: str
    log_time_ns: np.ndarray
    values: np.ndarray | None = None
    header_stamp_ns: np.ndarray | None = None
    labels: tuple[str, ...] = ()
    strings: tuple[str, ...] = ()
    frame_id: str = "world"

    def __len__(self) -> int:
        return int(np.asarray(self.log_time_ns).shape[0])


@dataclass(frozen=True, eq=False)
class Recording:
    """Everything a writer puts in one log: topics plus string metadata.

    ``metadata`` maps a metadata record name (MCAP metadata record; rosbag2 ``custom_data``;
    ROS 1: the ``/ilc/metadata`` String topic) to a flat str -> str mapping. The simulator stores
    the circle parameters under ``"ilctool.circle"`` (``cx, cy, z0, radius, omega`` as decimal
    strings) and its run settings under ``"ilctool.run"``.
    """

    topics: Sequence[TopicData]
    metadata: Mapping[str, Mapping[str, str]] = field(default_factory=dict)

    def topic(self, name: str) -> TopicData:
        for t in self.topics:
            if t.topic == name:
                return t
        raise KeyError(name)


def as_metadata(values: Mapping[str, Any]) -> dict[str, str]:
    """Flatten values to the str -> str mapping that log metadata records hold (floats exact)."""
    return {str(k): (repr(float(v)) if isinstance(v, float) else str(v)) for k, v in values.items()}
