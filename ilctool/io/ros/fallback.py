"""The per-message decoding path: rosbags deserialises each message, fields are picked here.

Slow (one Python object per message) but general: it reads what the vectorised decoder refuses
(odd but valid layouts) and px4_msgs types without a fixed layout.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ilctool.io.frames import ned_to_zup, ned_yaw_to_zup
from ilctool.io.ros.decode import DECODABLE, Decoded, label_fields, select_frames
from ilctool.io.ros.definitions import msgdef, normalize_msgtype
from ilctool.io.ros.payloads import InconsistentError
from ilctool.io.signals import FIELDS

__all__ = ["OBJECT_DECODABLE", "decode_objects", "deserializer"]


def _obj_stamp(header: Any) -> int:
    st = header.stamp
    nsec = getattr(st, "nanosec", None)
    if nsec is None:
        nsec = st.nsec
    return int(st.sec) * 1_000_000_000 + int(nsec)


def _obj_pose(p: Any) -> list[float]:
    return [p.position.x, p.position.y, p.position.z,
            p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w]


def _obj_transform(tr: Any) -> list[float]:
    return [tr.translation.x, tr.translation.y, tr.translation.z,
            tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w]


def _px4_row(msgtype: str, m: Any) -> list[float]:
    if msgtype == "px4_msgs/msg/VehicleLocalPosition":
        pos = ned_to_zup([[m.x, m.y, m.z]])[0]
        vel = ned_to_zup([[m.vx, m.vy, m.vz]])[0]
        yaw = float(ned_yaw_to_zup(np.array([m.heading]))[0])
    else:
        pos = ned_to_zup([list(m.position)])[0]
        vel = ned_to_zup([list(m.velocity)])[0]
        yaw = float(ned_yaw_to_zup(np.array([m.yaw]))[0])
    return [*pos, *vel, yaw]


#: Types :func:`decode_objects` understands (``DECODABLE`` plus PX4's ROS 2 messages).
OBJECT_DECODABLE: tuple[str, ...] = (
    *DECODABLE, "px4_msgs/msg/VehicleLocalPosition", "px4_msgs/msg/TrajectorySetpoint",
)


def decode_objects(
    msgtype: str,
    messages: Sequence[Any],
    *,
    topic: str = "",
    child_frame: str | None = None,
) -> Decoded:
    """Decode deserialised messages (rosbags objects) one by one: the slow, general path.

    Also handles ``px4_msgs`` ``VehicleLocalPosition`` / ``TrajectorySetpoint`` (NED converted
    to z-up, see :mod:`ilctool.io.frames`).
    """
    msgtype = normalize_msgtype(msgtype)
    n = len(messages)
    fields = FIELDS.get(msgtype, ())
    if msgtype in ("geometry_msgs/msg/PoseStamped",):
        t = [_obj_stamp(m.header) for m in messages]
        v = [_obj_pose(m.pose) for m in messages]
    elif msgtype == "geometry_msgs/msg/PointStamped":
        t = [_obj_stamp(m.header) for m in messages]
        v = [[m.point.x, m.point.y, m.point.z] for m in messages]
    elif msgtype in ("geometry_msgs/msg/TransformStamped", "tf2_msgs/msg/TFMessage"):
        rows_, t, v, child = [], [], [], []
        for i, m in enumerate(messages):
            for tr in (m.transforms if msgtype == "tf2_msgs/msg/TFMessage" else [m]):
                rows_.append(i)
                t.append(_obj_stamp(tr.header))
                v.append(_obj_transform(tr.transform))
                child.append(tr.child_frame_id.encode())
        child_arr = np.array(child, dtype=bytes) if child else np.zeros(0, "S1")
        mask = select_frames(topic, child_arr, child_frame)
        r = np.asarray(rows_, dtype=np.int64)[mask]
        return Decoded(np.asarray(t, dtype=np.int64)[mask],
                       np.asarray(v, dtype=np.float64).reshape(-1, 7)[mask], fields, r)
    elif msgtype == "nav_msgs/msg/Odometry":
        t = [_obj_stamp(m.header) for m in messages]
        v = [_obj_pose(m.pose.pose) + [m.twist.twist.linear.x, m.twist.twist.linear.y,
                                       m.twist.twist.linear.z, m.twist.twist.angular.x,
                                       m.twist.twist.angular.y, m.twist.twist.angular.z]
             for m in messages]
    elif msgtype == "trajectory_msgs/msg/MultiDOFJointTrajectory":
        rows_, t, v = [], [], []
        for i, m in enumerate(messages):
            if m.points and m.points[0].transforms:
                rows_.append(i)
                t.append(_obj_stamp(m.header))
                v.append(_obj_transform(m.points[0].transforms[0]))
        return Decoded(np.asarray(t, dtype=np.int64), np.asarray(v, np.float64).reshape(-1, 7),
                       fields, np.asarray(rows_, dtype=np.int64))
    elif msgtype == "std_msgs/msg/Float64MultiArray":
        labels = {(m.layout.dim[0].label if m.layout.dim else "") for m in messages}
        if len(labels) > 1:
            shown = ", ".join(repr(x) for x in sorted(labels)[:4])
            raise InconsistentError(
                f"topic {topic}: Float64MultiArray labels change within the log ({shown})"
            )
        sizes = {len(m.data) for m in messages}
        if len(sizes) > 1:
            raise InconsistentError(
                f"topic {topic}: Float64MultiArray sizes vary ({min(sizes)} to {max(sizes)} "
                "values)"
            )
        k = sizes.pop() if sizes else 0
        label = labels.pop() if labels else ""
        vals = np.asarray([np.asarray(m.data, dtype=np.float64) for m in messages],
                          dtype=np.float64).reshape(n, k)
        return Decoded(None, vals, label_fields(label, k))
    elif msgtype == "crazyflie_interfaces/msg/FullState":
        t = [_obj_stamp(m.header) for m in messages]
        v = [_obj_pose(m.pose) + [m.twist.linear.x, m.twist.linear.y, m.twist.linear.z,
                                  m.twist.angular.x, m.twist.angular.y, m.twist.angular.z,
                                  m.acc.x, m.acc.y, m.acc.z]
             for m in messages]
    elif msgtype in ("std_msgs/msg/Int32", "std_msgs/msg/Float64"):
        return Decoded(None, np.asarray([float(m.data) for m in messages],
                                        dtype=np.float64).reshape(n, 1), fields)
    elif msgtype in ("px4_msgs/msg/VehicleLocalPosition", "px4_msgs/msg/TrajectorySetpoint"):
        t = [int(m.timestamp) * 1000 for m in messages]  # PX4 stamps are microseconds
        v = [_px4_row(msgtype, m) for m in messages]
    else:
        raise KeyError(msgtype)
    return Decoded(np.asarray(t, dtype=np.int64).reshape(n),
                   np.asarray(v, dtype=np.float64).reshape(n, len(fields)), fields)



def deserializer(
    msgtype: str, definition: str | None, *, ros1: bool,
) -> Callable[[bytes], Any]:
    """A rosbags per-message deserialiser for ``msgtype``.

    Types come from ``definition`` (the log's schema text) if given, else from the ROS 1
    Noetic / ROS 2 Humble store, completed with :func:`msgdef` for the types it lacks
    (``crazyflie_interfaces/msg/FullState``, ROS 1 ``tf2_msgs/msg/TFMessage``).
    """
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    name = normalize_msgtype(msgtype)
    if definition:
        store = get_typestore(Stores.EMPTY)
        store.register(get_types_from_msg(definition, name))
    else:
        store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        if name not in store.fielddefs:
            try:
                text = msgdef(name, 1 if ros1 else 2)
            except KeyError:
                text = None
            if text is not None:
                store.register(get_types_from_msg(text, name))
    if ros1:
        return lambda raw: store.deserialize_ros1(raw, name)
    return lambda raw: store.deserialize_cdr(raw, name)
