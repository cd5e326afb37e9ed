"""The vectorised encoder of the ROS messages ilctool writes (CDR little-endian, or ROS 1).

A byte template is built per topic (constant parts such as ``frame_id`` written once) and the
variable columns (stamps, floats) are written into it with one numpy assignment each.
"""

from __future__ import annotations

import numpy as np

from ilctool.io.ros.definitions import STANDARD_TYPES
from ilctool.io.ros.payloads import Payloads
from ilctool.io.signals import TopicData

__all__ = ["ENCODABLE", "encode", "expected_columns"]


class _Layout:
    """A byte template: constant parts written once, named variable fields filled per batch."""

    def __init__(self, ros1: bool) -> None:
        self.ros1 = ros1
        self.buf = bytearray() if ros1 else bytearray(b"\x00\x01\x00\x00")
        self.base = 0 if ros1 else 4
        self.vars: list[tuple[str, int, str, int]] = []

    def align(self, size: int) -> None:
        if not self.ros1:
            self.buf += b"\x00" * ((-(len(self.buf) - self.base)) % size)

    def var(self, name: str, kind: str, count: int = 1) -> None:
        size = int(kind[1:])
        self.align(size)
        self.vars.append((name, len(self.buf), kind, count))
        self.buf += b"\x00" * (size * count)

    def const(self, kind: str, value: int | float) -> None:
        self.align(int(kind[1:]))
        self.buf += np.array([value], dtype="<" + kind).tobytes()

    def zeros(self, kind: str, count: int) -> None:
        self.align(int(kind[1:]))
        self.buf += b"\x00" * (int(kind[1:]) * count)

    def string(self, text: str) -> None:
        raw = text.encode("utf-8")
        if self.ros1:
            self.const("u4", len(raw))
            self.buf += raw
        else:
            self.const("u4", len(raw) + 1)
            self.buf += raw + b"\x00"

    def header(self, frame_id: str) -> None:
        if self.ros1:
            self.var("seq", "u4")
            self.var("sec", "u4")
        else:
            self.var("sec", "i4")
        self.var("nsec", "u4")
        self.string(frame_id)

    def build(self, n: int, columns: dict[str, np.ndarray]) -> Payloads:
        width = len(self.buf)
        mat = np.empty((n, width), dtype=np.uint8)
        mat[:] = np.frombuffer(bytes(self.buf), dtype=np.uint8)
        for name, off, kind, count in self.vars:
            col = np.ascontiguousarray(
                np.asarray(columns[name]).reshape(n, count), dtype="<" + kind
            )
            nbytes = int(kind[1:]) * count
            mat[:, off : off + nbytes] = col.view(np.uint8).reshape(n, nbytes)
        return Payloads(mat, np.full(n, width, dtype=np.int64))


#: Message types :func:`encode` writes.
ENCODABLE: tuple[str, ...] = (
    *STANDARD_TYPES, "std_msgs/msg/String", "crazyflie_interfaces/msg/FullState",
)

_VALUE_COLUMNS: dict[str, int] = {
    "geometry_msgs/msg/PoseStamped": 7,
    "geometry_msgs/msg/PointStamped": 3,
    "geometry_msgs/msg/TransformStamped": 7,
    "nav_msgs/msg/Odometry": 13,
    "std_msgs/msg/Int32": 1,
    "std_msgs/msg/Float64": 1,
    "crazyflie_interfaces/msg/FullState": 16,
}


def _split_stamp(t_ns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t_ns, dtype=np.int64)
    sec = np.floor_divide(t, 1_000_000_000)
    return sec, t - sec * 1_000_000_000


def _frames(td: TopicData, default: str) -> tuple[str, ...]:
    return tuple(td.labels) if td.labels else (default,)


def expected_columns(td: TopicData) -> int | None:
    """The number of value columns ``td`` must have (``None``: any, Float64MultiArray)."""
    mt = td.msgtype
    if mt in _VALUE_COLUMNS:
        return _VALUE_COLUMNS[mt]
    if mt in ("tf2_msgs/msg/TFMessage", "trajectory_msgs/msg/MultiDOFJointTrajectory"):
        return 7 * len(_frames(td, "child"))
    return None


def encode(td: TopicData, *, ros1: bool = False) -> Payloads:
    """Serialise all messages of one topic (CDR little-endian, or ROS 1).

    Values follow ``FIELDS``; a few types use ``labels`` for names the columns cannot hold:
    TransformStamped / Odometry: ``labels[0]`` = child frame (default ``"child"`` /
    ``"base_link"``); TFMessage: one child frame per transform, values ``n x 7m``;
    MultiDOFJointTrajectory: joint names, one point with one transform per joint (``n x 7m``);
    Float64MultiArray: column names, written comma-joined as ``layout.dim[0].label`` with
    ``size = stride = k``. Raises ``ValueError`` for shapes that do not fit the type.
    """
    mt = td.msgtype
    n = len(td)
    if mt == "std_msgs/msg/String":
        if len(td.strings) != n:
            raise ValueError(f"topic {td.topic}: {len(td.strings)} strings for {n} messages")
        items = []
        for s in td.strings:
            raw = s.encode("utf-8")
            if ros1:
                items.append(np.array([len(raw)], "<u4").tobytes() + raw)
            else:
                items.append(b"\x00\x01\x00\x00" + np.array([len(raw) + 1], "<u4").tobytes()
                             + raw + b"\x00")
        return Payloads.from_bytes(items)
    if mt not in ENCODABLE:
        raise ValueError(f"topic {td.topic}: cannot write message type {mt!r}; writable: "
                         + ", ".join(ENCODABLE))
    if td.values is None:
        raise ValueError(f"topic {td.topic}: no values")
    values = np.asarray(td.values, dtype=np.float64)
    if values.ndim == 1:
        values = values[:, None]
    want = expected_columns(td)
    if values.ndim != 2 or values.shape[0] != n or (want is not None and values.shape[1] != want):
        raise ValueError(
            f"topic {td.topic}: values of shape {values.shape} do not fit {mt} with {n} messages"
            + (f" (need {n} x {want})" if want is not None else "")
        )
    stamps = td.header_stamp_ns if td.header_stamp_ns is not None else td.log_time_ns
    sec, nsec = _split_stamp(stamps)
    if np.asarray(stamps).shape[0] != n:
        raise ValueError(f"topic {td.topic}: header stamps and log times differ in length")
    cols: dict[str, np.ndarray] = {"sec": sec, "nsec": nsec, "seq": np.arange(n) % 2**32}
    lay = _Layout(ros1)
    if mt in ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PointStamped",
              "crazyflie_interfaces/msg/FullState"):
        lay.header(td.frame_id)
        lay.var("v", "f8", values.shape[1])
        cols["v"] = values
    elif mt == "geometry_msgs/msg/TransformStamped":
        lay.header(td.frame_id)
        lay.string(_frames(td, "child")[0])
        lay.var("v", "f8", 7)
        cols["v"] = values
    elif mt == "tf2_msgs/msg/TFMessage":
        frames = _frames(td, "child")
        lay.const("u4", len(frames))
        for j, frame in enumerate(frames):
            lay.header(td.frame_id)  # every transform repeats the stamp columns
            lay.string(frame)
            lay.var(f"v{j}", "f8", 7)
            cols[f"v{j}"] = values[:, 7 * j : 7 * j + 7]
    elif mt == "nav_msgs/msg/Odometry":
        lay.header(td.frame_id)
        lay.string(_frames(td, "base_link")[0])
        lay.var("pose", "f8", 7)
        lay.zeros("f8", 36)
        lay.var("twist", "f8", 6)
        lay.zeros("f8", 36)
        cols["pose"], cols["twist"] = values[:, :7], values[:, 7:]
    elif mt == "trajectory_msgs/msg/MultiDOFJointTrajectory":
        names = _frames(td, "joint")
        lay.header(td.frame_id)
        lay.const("u4", len(names))
        for name in names:
            lay.string(name)
        lay.const("u4", 1)  # one point
        lay.const("u4", len(names))  # one transform per joint
        for j in range(len(names)):
            lay.var(f"v{j}", "f8", 7)
            cols[f"v{j}"] = values[:, 7 * j : 7 * j + 7]
        lay.const("u4", 0)  # velocities
        lay.const("u4", 0)  # accelerations
        lay.const("i4", 0)  # time_from_start
        lay.const("i4" if ros1 else "u4", 0)
    elif mt == "std_msgs/msg/Float64MultiArray":
        k = values.shape[1]
        if td.labels and len(td.labels) != k:
            raise ValueError(f"topic {td.topic}: {len(td.labels)} labels for {k} columns")
        lay.const("u4", 1)
        lay.string(",".join(td.labels))
        lay.const("u4", k)
        lay.const("u4", k)
        lay.const("u4", 0)  # data_offset
        lay.const("u4", k)
        lay.var("v", "f8", k)
        cols["v"] = values
    elif mt == "std_msgs/msg/Int32":
        if not np.all(np.isfinite(values)) or np.any(np.abs(values) >= 2**31):
            raise ValueError(f"topic {td.topic}: Int32 values out of range")
        lay.var("v", "i4")
        cols["v"] = np.rint(values).astype(np.int64)
    else:  # std_msgs/msg/Float64
        lay.var("v", "f8")
        cols["v"] = values
    return lay.build(n, cols)
