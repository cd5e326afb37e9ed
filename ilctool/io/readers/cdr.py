"""Vectorised (de)serialisation of the ROS messages ilctool reads and writes.

Messages are handled in batches as a ``(n, W)`` uint8 matrix (one payload per row, ``lens``
giving each row's length), never as one Python object per message:

- **Decoding** walks a message layout over all rows at once with a :class:`Cursor`: every field
  read is one numpy slice (or one fancy gather when string lengths, and so the offsets, differ
  between rows). Two wire formats share the walker: ROS 2 CDR (4-byte encapsulation header,
  alignment of each primitive to its size relative to the end of that header, strings with a
  NUL counted in their length, little- or big-endian) and ROS 1 (no alignment, no header,
  ``uint32 seq`` first in ``std_msgs/Header``, strings without NUL, ``time`` as two uint32).
  A payload that does not fit its layout raises :class:`CdrError`; callers then retry with a
  per-message decoder (:func:`decode_objects` on rosbags messages) so that odd but valid
  messages are still read correctly, and truly corrupt ones end as a ``LogFormatError``.
- **Layouts from the log's definition** (:func:`fixed_layout`, :func:`decode_px4`): types
  whose field order varies between releases (``px4_msgs``) are laid out from the ``.msg``
  text the log stores when it has no variable-length part, and read with one slice per field.
- **Encoding** builds a byte template per topic (constant parts such as ``frame_id`` written
  once) and writes the variable columns (stamps, floats) into it with one numpy assignment each.

Message definitions (:func:`msgdef`) are the concatenated ``.msg`` texts rosbag2 stores (the
top-level definition, then each dependency once after a line of 80 ``=`` and ``MSG: pkg/Type``),
with the type hashes (RIHS01 for ROS 2, MD5 for ROS 1) hard-coded so that writing a log loads
no type store.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.io.signals import FIELDS, TopicData

__all__ = [
    "CdrError",
    "FrameError",
    "InconsistentError",
    "Cursor",
    "Decoded",
    "FixedLayout",
    "Payloads",
    "DECODABLE",
    "ENCODABLE",
    "MD5",
    "PX4_DECODABLE",
    "RIHS01",
    "decode",
    "decode_batch",
    "decode_objects",
    "decode_px4",
    "decode_strings",
    "deserializer",
    "encode",
    "fixed_layout",
    "msgdef",
    "normalize_msgtype",
    "gather_rows",
    "payload_matrix",
]


class CdrError(ValueError):
    """A payload does not match the layout of its message type (internal; readers translate)."""


class InconsistentError(CdrError):
    """Payloads decode, but the topic's data is inconsistent (sizes, labels, child frames).

    Retrying per message would not help; readers report it as it is.
    """


class FrameError(InconsistentError):
    """The requested TF child frame is missing, or several exist and none was chosen."""


# ---------------------------------------------------------------------------------------------
# Message definitions
# ---------------------------------------------------------------------------------------------

_SEP = "=" * 80 + "\n"

#: Sub-message texts shared by ROS 1 and ROS 2 (ROS 2 names without ``/msg/``).
_COMMON: dict[str, str] = {
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/Transform": (
        "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"
    ),
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\ngeometry_msgs/Pose pose\n",
    "geometry_msgs/PointStamped": "std_msgs/Header header\ngeometry_msgs/Point point\n",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "nav_msgs/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n"
    ),
    "trajectory_msgs/MultiDOFJointTrajectory": (
        "std_msgs/Header header\nstring[] joint_names\n"
        "trajectory_msgs/MultiDOFJointTrajectoryPoint[] points\n"
    ),
    "std_msgs/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/MultiArrayLayout": "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n",
    "std_msgs/Float64MultiArray": "std_msgs/MultiArrayLayout layout\nfloat64[] data\n",
    "std_msgs/Int32": "int32 data\n",
    "std_msgs/Float64": "float64 data\n",
    "std_msgs/String": "string data\n",
    # Crazyswarm2 (crazyflie_interfaces/msg/FullState.msg): the full-state setpoint of
    # ``cmd_full_state``; ``twist.angular`` carries the body rates.
    "crazyflie_interfaces/FullState": (
        "std_msgs/Header header\ngeometry_msgs/Pose pose\ngeometry_msgs/Twist twist\n"
        "geometry_msgs/Vector3 acc\n"
    ),
}

_ROS2: dict[str, str] = {
    **_COMMON,
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
    "trajectory_msgs/MultiDOFJointTrajectoryPoint": (
        "geometry_msgs/Transform[] transforms\ngeometry_msgs/Twist[] velocities\n"
        "geometry_msgs/Twist[] accelerations\nbuiltin_interfaces/Duration time_from_start\n"
    ),
}

_ROS1: dict[str, str] = {
    **_COMMON,
    "std_msgs/Header": "uint32 seq\ntime stamp\nstring frame_id\n",
    "trajectory_msgs/MultiDOFJointTrajectoryPoint": (
        "geometry_msgs/Transform[] transforms\ngeometry_msgs/Twist[] velocities\n"
        "geometry_msgs/Twist[] accelerations\nduration time_from_start\n"
    ),
}

#: ROS 2 type hashes (``type_description_hash``), as ``rosbags`` computes them (Humble store).
RIHS01: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped":
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    "geometry_msgs/msg/PointStamped":
        "RIHS01_4c0296af86e01e562e9e0405d138a01537247580076c58ea38d7923ac1045897",
    "geometry_msgs/msg/TransformStamped":
        "RIHS01_0a241f87d04668d94099cbb5ba11691d5ad32c2f29682e4eb5653424bd275206",
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "nav_msgs/msg/Odometry":
        "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "trajectory_msgs/msg/MultiDOFJointTrajectory":
        "RIHS01_3a18fd095292a65cfde8833c72985a30af981f3ec44494655c6267262b443a4a",
    "std_msgs/msg/Float64MultiArray":
        "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
    "std_msgs/msg/Int32":
        "RIHS01_b6578ded3c58c626cfe8d1a6fb6e04f706f97e9f03d2727c9ff4e74b1cef0deb",
    "std_msgs/msg/Float64":
        "RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a",
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    "crazyflie_interfaces/msg/FullState":
        "RIHS01_bd2e17994c6bec891c6ea8232010a47ecd291bc282ef452814229fd9297ba56f",
}

#: ROS 1 MD5 sums of the same types.
MD5: dict[str, str] = {
    "geometry_msgs/msg/PoseStamped": "d3812c3cbc69362b77dc0b19b345f8f5",
    "geometry_msgs/msg/PointStamped": "c63aecb41bfdfd6b7e1fac37c7cbe7bf",
    "geometry_msgs/msg/TransformStamped": "b5764a33bfeb3588febc2682852579b0",
    "tf2_msgs/msg/TFMessage": "94810edda583a504dfda3829e70d7eec",
    "nav_msgs/msg/Odometry": "cd5e73d190d741a2f92e81eda573aca7",
    "trajectory_msgs/msg/MultiDOFJointTrajectory": "ef145a45a5f47b77b7f5cdde4b16c942",
    "std_msgs/msg/Float64MultiArray": "4b7d974086d4060e7db4613a7e6c3ba4",
    "std_msgs/msg/Int32": "da5909fbe378aeaf85e547e830cc1bb7",
    "std_msgs/msg/Float64": "fdb28210bfa9d7c91146260178d9a584",
    "std_msgs/msg/String": "992ce8a1687cec8c8bd883ec73ca41d1",
    "crazyflie_interfaces/msg/FullState": "710c46575863b90cc689d2b26fefeb38",
}

_PRIMITIVE_PREFIXES = ("bool", "byte", "char", "int", "uint", "float", "string", "time",
                       "duration")


def normalize_msgtype(name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    parts = name.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return name.strip()


def _short(msgtype: str) -> str:
    parts = msgtype.split("/")
    return f"{parts[0]}/{parts[-1]}" if len(parts) == 3 else msgtype


def _deps(text: str) -> list[str]:
    out = []
    for line in text.splitlines():
        typ = line.split()[0].split("[")[0]
        if "/" in typ and not typ.startswith(_PRIMITIVE_PREFIXES):
            out.append(typ)
    return out


def msgdef(msgtype: str, ros_version: int = 2) -> str:
    """The concatenated message definition text of ``msgtype`` as rosbag2 / ROS 1 store it.

    Dependencies follow in depth-first order of first use, each once, after a separator line of
    80 ``=`` and ``MSG: pkg/Type``.
    """
    table = _ROS2 if ros_version == 2 else _ROS1
    top = _short(normalize_msgtype(msgtype))
    if top not in table:
        raise KeyError(msgtype)
    seen: list[str] = []

    def visit(name: str) -> None:
        for dep in _deps(table[name]):
            if dep not in seen:
                seen.append(dep)
                visit(dep)

    visit(top)
    parts = [table[top]]
    parts += [f"{_SEP}MSG: {dep}\n{table[dep]}" for dep in seen]
    return "".join(parts)


# ---------------------------------------------------------------------------------------------
# Batches of payloads
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Payloads:
    """``n`` serialised messages: row ``i`` of ``mat`` holds ``lens[i]`` payload bytes."""

    mat: np.ndarray  # (n, W) uint8, W >= lens.max()
    lens: np.ndarray  # (n,) int64

    def __len__(self) -> int:
        return int(self.lens.shape[0])

    def row(self, i: int) -> bytes:
        return self.mat[i, : int(self.lens[i])].tobytes()

    def rows(self) -> list[bytes]:
        return [self.row(i) for i in range(len(self))]

    @classmethod
    def from_bytes(cls, items: Sequence[bytes | memoryview]) -> Payloads:
        """Pack separate payloads (e.g. rows of an SQL query) into one batch."""
        lens = np.fromiter(map(len, items), dtype=np.int64, count=len(items))
        if len(items) == 0:
            return cls(np.zeros((0, 0), np.uint8), lens)
        flat = np.frombuffer(b"".join(items), dtype=np.uint8)
        starts = np.zeros(len(items), dtype=np.int64)
        np.cumsum(lens[:-1], out=starts[1:])
        return cls(payload_matrix(flat, starts, lens), lens)


def gather_rows(buf: np.ndarray, starts: np.ndarray, width: int) -> np.ndarray:
    """``buf[starts[i] : starts[i] + width]`` for all ``i`` as a contiguous ``(n, width)`` array.

    Row-wise copies through a sliding-window view (one memcpy per row, far faster than an
    element-wise fancy gather). ``buf`` is zero-padded when the last rows would run past it.
    """
    n = int(starts.shape[0])
    if n == 0 or width == 0:
        return np.zeros((n, width), dtype=np.uint8)
    need = int(starts.max()) + width
    if need > buf.shape[0]:
        padded = np.zeros(need, dtype=np.uint8)
        padded[: buf.shape[0]] = buf
        buf = padded
    return np.lib.stride_tricks.sliding_window_view(buf, width)[starts]


def payload_matrix(buf: np.ndarray, starts: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """The ``(n, W)`` payload matrix of ``buf[starts[i]:starts[i] + lens[i]]``.

    Equal lengths at equal spacing (a chunk holding one topic) become a zero-copy strided view;
    anything else one row-wise gather of the longest length (rows shorter than ``W`` then hold
    unrelated bytes after their payload: readers bound every read by ``lens``). Callers
    guarantee that every ``[start, start + len)`` lies inside ``buf``.
    """
    n = int(starts.shape[0])
    if n == 0:
        return np.zeros((0, 0), np.uint8)
    starts = np.asarray(starts, dtype=np.int64)
    lens = np.asarray(lens, dtype=np.int64)
    width = int(lens.max())
    if width == 0:
        return np.zeros((n, 0), np.uint8)
    if n > 1 and np.all(lens == width):
        steps = np.diff(starts)
        step = int(steps[0])
        if step >= width and np.all(steps == step):
            base = buf[int(starts[0]) :]
            return np.lib.stride_tricks.as_strided(
                base, shape=(n, width), strides=(step * base.strides[0], base.strides[0]),
                writeable=False,
            )
    return gather_rows(buf, starts, width)


# ---------------------------------------------------------------------------------------------
# Decoding
# ---------------------------------------------------------------------------------------------


class Cursor:
    """Reads one field of every row at a time; see the module docstring for the wire formats.

    ``off`` stays a Python int while all rows agree on the position (the common case: slices),
    and becomes an ``(n,)`` array once string or sequence lengths differ (gathers).
    """

    def __init__(
        self, mat: np.ndarray, lens: np.ndarray, *, ros1: bool, big_endian: bool = False,
        off: int | np.ndarray | None = None,
    ) -> None:
        self.mat = mat
        self.lens = np.asarray(lens, dtype=np.int64)
        self.n = int(self.lens.shape[0])
        self.ros1 = ros1
        self.big_endian = big_endian
        self.endian = ">" if big_endian else "<"
        self.base = 0 if ros1 else 4
        self.off: int | np.ndarray = self.base if off is None else off
        self._minlen = int(self.lens.min()) if self.n else 0

    def rows(self, idx: np.ndarray) -> Cursor:
        """A cursor over the rows ``idx`` at their current positions."""
        off = self.off if isinstance(self.off, int) else self.off[idx]
        return Cursor(self.mat[idx], self.lens[idx], ros1=self.ros1, big_endian=self.big_endian,
                      off=off)

    def align(self, size: int) -> None:
        if self.ros1 or size <= 1:
            return
        b = self.base
        self.off = b + (self.off - b + size - 1) // size * size

    def _check(self, width: int | np.ndarray) -> None:
        end = self.off + width
        if isinstance(end, int):
            if end > self._minlen:
                raise CdrError("payload too short for its message type")
        elif np.any(end > self.lens):
            raise CdrError("payload too short for its message type")

    def take(self, width: int) -> np.ndarray:
        """The next ``width`` bytes of every row, ``(n, width)`` contiguous uint8."""
        self._check(width)
        off = self.off
        if isinstance(off, int):
            out = np.ascontiguousarray(self.mat[:, off : off + width])
            self.off = off + width
        else:
            out = self._gather(off, width)
            self.off = off + width
        return out

    def _gather(self, off: np.ndarray, width: int) -> np.ndarray:
        mat = np.ascontiguousarray(self.mat)
        row_width = mat.shape[1]
        flat = mat.reshape(-1)
        return gather_rows(flat, np.arange(self.n, dtype=np.int64) * row_width + off, width)

    def scalars(self, kind: str, count: int = 1) -> np.ndarray:
        """``count`` primitives of kind ``"u4"``, ``"i4"`` or ``"f8"`` -> ``(n, count)``."""
        size = int(kind[1:])
        self.align(size)
        raw = self.take(size * count)
        return raw.view(self.endian + kind).reshape(self.n, count)

    def u32(self) -> np.ndarray:
        return self.scalars("u4")[:, 0].astype(np.int64)

    def i32(self) -> np.ndarray:
        return self.scalars("i4")[:, 0].astype(np.int64)

    def f64(self, count: int) -> np.ndarray:
        return self.scalars("f8", count).astype(np.float64, copy=False)

    def skip_f64(self, count: int) -> None:
        self.align(8)
        self._check(8 * count)
        self.off = self.off + 8 * count

    def string(self, keep: bool = False) -> np.ndarray | None:
        """Read a string; ``keep`` returns it as an ``(n,)`` numpy bytes (``S``) array."""
        length = self.u32()
        if self.n == 0:
            return np.zeros(0, dtype="S1") if keep else None
        self._check(length)
        out = None
        if keep:
            width = int(length.max())
            if width == 0:
                out = np.zeros(self.n, dtype="S1")
            else:
                if isinstance(self.off, int) and np.all(length == width):
                    raw = np.ascontiguousarray(self.mat[:, self.off : self.off + width])
                else:
                    off = np.broadcast_to(np.asarray(self.off), (self.n,))
                    raw = self._gather(off, width)
                    raw = np.where(np.arange(width) < length[:, None], raw, 0).astype(np.uint8)
                out = raw.view(f"S{width}")[:, 0]  # numpy S strips trailing NULs
        if isinstance(self.off, int) and np.all(length == length[0]):
            self.off = self.off + int(length[0])
        else:
            self.off = self.off + length
        return out

    def count(self, min_elem_bytes: int = 1) -> np.ndarray:
        """A sequence length, checked against the bytes left in each row."""
        c = self.u32()
        if self.n and np.any(c * min_elem_bytes > self.lens - self.off):
            raise CdrError("sequence longer than its payload")
        return c


def _groups(values: np.ndarray) -> list[tuple[int, np.ndarray]]:
    """``(value, row indices)`` for each distinct value (order of first appearance)."""
    if values.shape[0] == 0:
        return []
    first = values[0]
    if np.all(values == first):
        return [(int(first), np.arange(values.shape[0]))]
    uniq = np.unique(values)
    return [(int(u), np.flatnonzero(values == u)) for u in uniq]


def _stamp(c: Cursor) -> np.ndarray:
    if c.ros1:
        sec = c.u32()
    else:
        sec = c.i32()
    nsec = c.u32()
    return sec * 1_000_000_000 + nsec


def _header(c: Cursor, keep_frame: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    if c.ros1:
        c.u32()  # seq
    t = _stamp(c)
    frame = c.string(keep=keep_frame)
    return t, frame


@dataclass(frozen=True, eq=False)
class Decoded:
    """A decoded batch: ``rows`` says which input rows produced a sample (``None``: all)."""

    header_ns: np.ndarray | None
    values: np.ndarray
    fields: tuple[str, ...]
    rows: np.ndarray | None = None


def _frames_error(topic: str, frames: Sequence[str], child_frame: str | None) -> CdrError:
    listing = ", ".join(sorted(frames)) or "(none)"
    if child_frame is None:
        return FrameError(
            f"topic {topic} carries several child frames ({listing}); choose one with "
            "child_frame"
        )
    return FrameError(
        f"topic {topic} has no child frame {child_frame!r}; child frames: {listing}"
    )


def _select_frames(
    topic: str, child: np.ndarray, child_frame: str | None,
) -> np.ndarray:
    """Mask of transforms whose child frame is ``child_frame`` (or the only one present)."""
    names = np.unique(child)
    if child_frame is None:
        if names.shape[0] > 1:
            raise _frames_error(topic, [x.decode(errors="replace") for x in names], None)
        return np.ones(child.shape[0], dtype=bool)
    target = child_frame.encode()
    mask = child == target
    if not mask.any() and child.shape[0]:
        raise _frames_error(topic, [x.decode(errors="replace") for x in names], child_frame)
    return mask


def _dec_pose(c: Cursor, k: int) -> tuple[np.ndarray, np.ndarray]:
    t, _ = _header(c)
    return t, c.f64(k)


def _dec_transform_stamped(c: Cursor) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t, _ = _header(c)
    child = c.string(keep=True)
    assert child is not None
    return t, child, c.f64(7)


def _dec_tf(c: Cursor, topic: str, child_frame: str | None) -> Decoded:
    counts = c.count(8 + 4 + 4 + 56)
    ts, vals, childs, rows = [], [], [], []
    for m, idx in _groups(counts):
        sub = c.rows(idx) if idx.shape[0] != c.n else c
        for _ in range(m):
            t, child, v = _dec_transform_stamped(sub)
            ts.append(t)
            vals.append(v)
            childs.append(child)
            rows.append(idx)
    if not ts:
        return Decoded(np.zeros(0, np.int64), np.zeros((0, 7)), FIELDS["tf2_msgs/msg/TFMessage"],
                       np.zeros(0, np.int64))
    t_all = np.concatenate(ts)
    width = max(x.itemsize for x in childs)
    child_all = np.concatenate([x.astype(f"S{width}") for x in childs])
    v_all = np.concatenate(vals)
    r_all = np.concatenate(rows)
    mask = _select_frames(topic, child_all, child_frame)
    t_all, v_all, r_all = t_all[mask], v_all[mask], r_all[mask]
    order = np.argsort(r_all, kind="stable")
    return Decoded(t_all[order], v_all[order], FIELDS["tf2_msgs/msg/TFMessage"], r_all[order])


def _dec_odometry(c: Cursor) -> tuple[np.ndarray, np.ndarray]:
    t, _ = _header(c)
    c.string()
    pose = c.f64(7)
    c.skip_f64(36)
    twist = c.f64(6)
    return t, np.concatenate([pose, twist], axis=1)


def _dec_multidof(c: Cursor) -> Decoded:
    t, _ = _header(c)
    names = c.count(4)
    n = c.n
    out_v = np.full((n, 7), np.nan)
    keep = np.zeros(n, dtype=bool)
    for m, idx in _groups(names):
        sub = c.rows(idx) if idx.shape[0] != n else c
        for _ in range(m):
            sub.string()
        points = sub.count(4 * 3 + 8)
        for p, idx2 in _groups(points):
            if p == 0:
                continue
            sub2 = sub.rows(idx2) if idx2.shape[0] != sub.n else sub
            transforms = sub2.count(56)
            ok = transforms > 0
            if not ok.any():
                continue
            sel = np.flatnonzero(ok)
            sub3 = sub2.rows(sel) if sel.shape[0] != sub2.n else sub2
            rows = idx[idx2[sel]]
            out_v[rows] = sub3.f64(7)
            keep[rows] = True
    r = np.flatnonzero(keep)
    return Decoded(t[r], out_v[r], FIELDS["trajectory_msgs/msg/MultiDOFJointTrajectory"], r)


def _label_fields(label: str, k: int) -> tuple[str, ...]:
    names = tuple(x.strip() for x in label.split(",")) if label else ()
    if len(names) == k and all(names) and len(set(names)) == k:
        return names
    return tuple(f"c{i}" for i in range(k))


def _dec_multiarray(c: Cursor, topic: str) -> Decoded:
    dims = c.count(4 + 4 + 4)
    n = c.n
    labels = np.zeros(n, dtype="S1")
    label_parts: list[tuple[np.ndarray, np.ndarray]] = []
    after: list[tuple[np.ndarray, Cursor]] = []
    for d, idx in _groups(dims):
        sub = c.rows(idx) if idx.shape[0] != n else c
        lab = None
        for j in range(d):
            s = sub.string(keep=(j == 0))
            if j == 0:
                lab = s
            sub.u32()
            sub.u32()
        if lab is not None:
            label_parts.append((idx, lab))
        after.append((idx, sub))
    if label_parts:
        width = max(x[1].itemsize for x in label_parts)
        labels = np.zeros(n, dtype=f"S{width}")
        for idx, lab in label_parts:
            labels[idx] = lab
    uniq = np.unique(labels)
    if uniq.shape[0] > 1:
        shown = ", ".join(repr(x.decode(errors="replace")) for x in uniq[:4])
        raise InconsistentError(
            f"topic {topic}: Float64MultiArray labels change within the log ({shown})"
        )
    sizes: list[tuple[np.ndarray, Cursor, np.ndarray]] = []
    for idx, sub in after:
        sub.u32()  # data_offset
        k = sub.count(8)
        sizes.append((idx, sub, k))
    ks = np.unique(np.concatenate([k for _, _, k in sizes])) if sizes else np.zeros(0, np.int64)
    if ks.shape[0] > 1:
        raise InconsistentError(
            f"topic {topic}: Float64MultiArray sizes vary ({int(ks.min())} to {int(ks.max())} "
            "values)"
        )
    k = int(ks[0]) if ks.shape[0] else 0
    values = np.empty((n, k))
    for idx, sub, _ in sizes:
        values[idx] = sub.f64(k)
    label = uniq[0].decode(errors="replace") if uniq.shape[0] else ""
    return Decoded(None, values, _label_fields(label, k))


#: Standard ROS message types both the vectorised decoder and :func:`encode` handle.
_STANDARD_TYPES: tuple[str, ...] = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PointStamped",
    "geometry_msgs/msg/TransformStamped",
    "tf2_msgs/msg/TFMessage",
    "nav_msgs/msg/Odometry",
    "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "std_msgs/msg/Float64MultiArray",
    "std_msgs/msg/Int32",
    "std_msgs/msg/Float64",
)

#: Message types the vectorised decoder understands.
DECODABLE: tuple[str, ...] = (*_STANDARD_TYPES, "crazyflie_interfaces/msg/FullState")


def _encapsulation(payloads: Payloads, ros1: bool) -> bool:
    """Check the CDR encapsulation header of every row; return True for big-endian."""
    if ros1:
        return False
    if len(payloads) == 0:
        return False
    if payloads.mat.shape[1] < 4 or int(payloads.lens.min()) < 4:
        raise CdrError("payload shorter than the CDR encapsulation header")
    kind = payloads.mat[:, 0].astype(np.int64) * 256 + payloads.mat[:, 1]
    k0 = int(kind[0])
    if not np.all(kind == k0):
        raise CdrError("mixed CDR encapsulations")
    if k0 not in (0, 1):
        raise CdrError(f"unsupported CDR encapsulation 0x{k0:04x}")
    return k0 == 0


def decode(
    msgtype: str,
    payloads: Payloads,
    *,
    ros1: bool = False,
    topic: str = "",
    child_frame: str | None = None,
) -> Decoded:
    """Decode a batch of ``msgtype`` payloads into the ``FIELDS`` columns, vectorised.

    Raises
    ------
    CdrError
        A payload does not fit the layout (corrupt, or a layout this decoder does not handle:
        the caller should retry per message with :func:`decode_objects`), or the topic's data
        is inconsistent (changing array sizes or labels, ambiguous child frames).
    KeyError
        ``msgtype`` is not in :data:`DECODABLE`.
    """
    msgtype = normalize_msgtype(msgtype)
    if msgtype not in DECODABLE:
        raise KeyError(msgtype)
    big = _encapsulation(payloads, ros1)
    c = Cursor(payloads.mat, payloads.lens, ros1=ros1, big_endian=big)
    if msgtype == "geometry_msgs/msg/PoseStamped":
        t, v = _dec_pose(c, 7)
        return Decoded(t, v, FIELDS[msgtype])
    if msgtype == "geometry_msgs/msg/PointStamped":
        t, v = _dec_pose(c, 3)
        return Decoded(t, v, FIELDS[msgtype])
    if msgtype == "geometry_msgs/msg/TransformStamped":
        t, child, v = _dec_transform_stamped(c)
        mask = _select_frames(topic, child, child_frame)
        if mask.all():
            return Decoded(t, v, FIELDS[msgtype])
        r = np.flatnonzero(mask)
        return Decoded(t[r], v[r], FIELDS[msgtype], r)
    if msgtype == "tf2_msgs/msg/TFMessage":
        return _dec_tf(c, topic, child_frame)
    if msgtype == "nav_msgs/msg/Odometry":
        t, v = _dec_odometry(c)
        return Decoded(t, v, FIELDS[msgtype])
    if msgtype == "trajectory_msgs/msg/MultiDOFJointTrajectory":
        return _dec_multidof(c)
    if msgtype == "std_msgs/msg/Float64MultiArray":
        return _dec_multiarray(c, topic)
    if msgtype == "crazyflie_interfaces/msg/FullState":
        t, v = _dec_pose(c, 16)  # header, then pose (7), twist (6), acc (3): fixed layout
        return Decoded(t, v, FIELDS[msgtype])
    if msgtype == "std_msgs/msg/Int32":
        return Decoded(None, c.i32().astype(np.float64)[:, None], FIELDS[msgtype])
    # std_msgs/msg/Float64
    return Decoded(None, c.f64(1), FIELDS[msgtype])


# ---------------------------------------------------------------------------------------------
# Definition-driven fixed layouts (px4_msgs)
# ---------------------------------------------------------------------------------------------

#: ``.msg`` primitive -> its size in CDR (bytes, also its alignment).
_PRIMITIVE_SIZES: dict[str, int] = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "int16": 2, "uint16": 2,
    "int32": 4, "uint32": 4, "int64": 8, "uint64": 8, "float32": 4, "float64": 8,
}

#: Numeric primitives -> numpy kind without byte order (``bool`` / ``byte`` / ``char`` are
#: left out on purpose: their Python values are not plain integers).
_NUMPY_KINDS: dict[str, str] = {
    "int8": "i1", "uint8": "u1", "int16": "i2", "uint16": "u2", "int32": "i4", "uint32": "u4",
    "int64": "i8", "uint64": "u8", "float32": "f4", "float64": "f8",
}

_IDENT = r"[A-Za-z][A-Za-z0-9_]*"
_TYPE = rf"{_IDENT}(?:/{_IDENT}){{0,2}}"
_CONSTANT_RE = re.compile(rf"^{_TYPE}\s+{_IDENT}\s*=.*$")
_FIELD_RE = re.compile(
    rf"^(?P<type>{_TYPE})(?:\[(?P<count>[0-9]*)\])?\s+(?P<name>{_IDENT})(?:\s+(?P<default>.*))?$"
)
_SECTION_RE = re.compile(rf"^MSG:\s*(?P<name>{_TYPE})\s*$")
_MAX_DEPTH = 16


class _NoLayout(Exception):
    """The definition has a part :func:`fixed_layout` does not lay out (strings, sequences…)."""


@dataclass(frozen=True, eq=False)
class FixedLayout:
    """The CDR layout of a message type without variable-length parts.

    Offsets are relative to the end of the 4-byte encapsulation header (CDR aligns every
    primitive to its size relative to that point, fixed arrays to their element size, nested
    messages contribute their primitives in order, with no padding of their own).

    Attributes
    ----------
    size : int
        Bytes of a serialised message after the header, without trailing padding.
    fields : dict
        Dotted field path of every primitive (``"position"``, ``"pose.position.x"``, elements
        of arrays of messages as ``"points.0.x"``) -> ``(offset, primitive, shape)`` with
        ``primitive`` the ``.msg`` type (``"float32"``) and ``shape`` ``()`` for a scalar,
        ``(N,)`` for ``type[N]``.
    """

    size: int
    fields: dict[str, tuple[int, str, tuple[int, ...]]]


def _sections(definition: str, msgtype: str) -> dict[str, list[str]]:
    """Type name -> its definition lines (comments stripped), the top-level type first."""
    out: dict[str, list[str]] = {}
    current = normalize_msgtype(msgtype)
    lines: list[str] = []
    expect_name = False
    for raw in definition.splitlines():
        line = raw.split("#", 1)[0].strip()
        if line and set(line) == {"="}:
            out.setdefault(current, lines)
            lines, expect_name = [], True
            continue
        if not line:
            continue
        if expect_name:
            m = _SECTION_RE.match(line)
            if m is None:
                raise _NoLayout(f"separator not followed by 'MSG: pkg/Type' ({line!r})")
            current, expect_name = normalize_msgtype(m["name"]), False
            if current in out:
                raise _NoLayout(f"type {current} defined twice")
            continue
        lines.append(line)
    if expect_name:
        raise _NoLayout("definition ends with a separator")
    out.setdefault(current, lines)
    return out


def _resolve(typ: str, owner: str) -> str:
    parts = typ.split("/")
    if len(parts) == 1:
        return f"{owner.split('/')[0]}/msg/{typ}"
    return normalize_msgtype(typ)


def _lay_out(
    sections: dict[str, list[str]], name: str, prefix: str, off: int,
    fields: dict[str, tuple[int, str, tuple[int, ...]]], depth: int,
) -> int:
    if depth > _MAX_DEPTH:
        raise _NoLayout("message types nested too deeply (recursive definition?)")
    if name not in sections:
        raise _NoLayout(f"no definition of {name}")
    members = 0
    for line in sections[name]:
        if _CONSTANT_RE.match(line):
            continue
        m = _FIELD_RE.match(line)
        if m is None:
            raise _NoLayout(f"line {line!r} of {name}")
        typ, count_text, field = m["type"], m["count"], prefix + m["name"]
        if count_text == "":
            raise _NoLayout(f"{name}: sequence {field}")  # unbounded sequence
        count = 1 if count_text is None else int(count_text)
        members += 1
        size = _PRIMITIVE_SIZES.get(typ)
        if size is not None:
            off += -off % size
            fields[field] = (off, typ, () if count_text is None else (count,))
            off += size * count
            continue
        if "/" not in typ and typ in ("string", "wstring", "time", "duration"):
            raise _NoLayout(f"{name}: {typ} field {field}")
        nested = _resolve(typ, name)
        for j in range(count):
            sub = f"{field}.{j}." if count_text is not None else f"{field}."
            off = _lay_out(sections, nested, sub, off, fields, depth + 1)
    if members == 0:
        raise _NoLayout(f"{name} has no fields")  # ROS 2 adds a placeholder member
    return off


@functools.lru_cache(maxsize=64)
def fixed_layout(msgtype: str, definition: str) -> FixedLayout | None:
    """The :class:`FixedLayout` of ``msgtype`` from its ``.msg`` definition text, if it has one.

    ``definition`` is the text a log stores (MCAP ``ros2msg`` schema, rosbag2 message
    definition): the type's fields, then each nested type after a line of ``=`` and
    ``MSG: pkg/Type``. Returns ``None`` for anything without a fixed layout or not understood
    here (strings, sequences, bounded types, nested types the text does not define).
    """
    try:
        sections = _sections(definition, msgtype)
        fields: dict[str, tuple[int, str, tuple[int, ...]]] = {}
        size = _lay_out(sections, normalize_msgtype(msgtype), "", 0, fields, 0)
    except _NoLayout:
        return None
    return FixedLayout(size, fields)


#: px4_msgs types decoded from their layout: message type -> (stamp field (microseconds),
#: position parts, velocity parts, heading field); parts are 3 scalars or one ``[3]`` array.
_PX4_SPEC: dict[str, tuple[str, tuple[str, ...], tuple[str, ...], str]] = {
    "px4_msgs/msg/VehicleLocalPosition": ("timestamp", ("x", "y", "z"), ("vx", "vy", "vz"),
                                          "heading"),
    "px4_msgs/msg/TrajectorySetpoint": ("timestamp", ("position",), ("velocity",), "yaw"),
}

#: Types :func:`decode_px4` reads (given the log's definition).
PX4_DECODABLE: tuple[str, ...] = tuple(_PX4_SPEC)

_INT64_MAX = np.iinfo(np.int64).max
_INT64_MIN = np.iinfo(np.int64).min


def decode_px4(msgtype: str, payloads: Payloads, definition: str) -> Decoded:
    """Decode ``px4_msgs`` ``VehicleLocalPosition`` / ``TrajectorySetpoint`` vectorised.

    The CDR layout comes from ``definition`` (:func:`fixed_layout`), so every release's field
    order works. Values as :func:`decode_objects` gives them: positions and velocities NED ->
    z-up (:func:`~ilctool.io.readers.base.ned_to_zup`), heading / yaw with
    :func:`~ilctool.io.readers.base.ned_yaw_to_zup`, ``t = timestamp * 1000`` ns.

    Raises
    ------
    CdrError
        No fixed layout, fields of unexpected types, an encapsulation other than plain CDR
        (one byte order for the whole batch), a payload whose length is not what the
        per-message decoder accepts (the layout's size plus 0-3 padding bytes), a stamp out of
        the int64 nanosecond range. Callers fall back to the per-message path, which then
        decides (and reports a corrupt payload).
    """
    from ilctool.io.readers.base import ned_to_zup, ned_yaw_to_zup

    msgtype = normalize_msgtype(msgtype)
    if msgtype not in _PX4_SPEC:
        raise CdrError(f"no layout decoder for {msgtype}")
    layout = fixed_layout(msgtype, definition)
    if layout is None:
        raise CdrError(f"the definition of {msgtype} has no fixed layout")
    stamp_name, pos_names, vel_names, yaw_name = _PX4_SPEC[msgtype]
    big = _encapsulation(payloads, False)
    lens = payloads.lens
    base = 4
    if len(payloads) and (int(lens.min()) < base + layout.size
                          or int(lens.max()) > base + layout.size + 3):
        raise CdrError(f"payload size off the {layout.size + base}-byte layout of {msgtype}")
    order = ">" if big else "<"
    mat = payloads.mat
    n = len(payloads)

    def column(name: str, kinds: str, shape: tuple[int, ...]) -> np.ndarray:
        """Field ``name`` of every row as ``(n, max(1, *shape))``, of a numpy kind in kinds."""
        if name not in layout.fields:
            raise CdrError(f"{msgtype} definition lacks field {name}")
        off, typ, got = layout.fields[name]
        kind = _NUMPY_KINDS.get(typ, "?")
        if kind[0] not in kinds or got != shape:
            raise CdrError(f"{msgtype}.{name} is {typ}{list(got) if got else ''}")
        count = shape[0] if shape else 1
        width = int(kind[1:]) * count
        raw = np.ascontiguousarray(mat[:, base + off : base + off + width])
        return raw.view(order + kind).reshape(n, count)

    def vector(names: tuple[str, ...]) -> np.ndarray:
        shape = () if len(names) == 3 else (3,)  # three scalars, or one float[3]
        return np.concatenate([column(x, "f", shape).astype(np.float64) for x in names],
                              axis=1)

    stamp_us = column(stamp_name, "iu", ())[:, 0]
    if n and (int(stamp_us.max()) > _INT64_MAX // 1000
              or int(stamp_us.min()) < -(-_INT64_MIN // 1000)):
        raise CdrError(f"{msgtype}.{stamp_name} out of range")
    t_ns = stamp_us.astype(np.int64) * 1000
    yaw = column(yaw_name, "f", ())[:, 0].astype(np.float64)
    values = np.empty((n, 7), dtype=np.float64)
    values[:, 0:3] = ned_to_zup(vector(pos_names))
    values[:, 3:6] = ned_to_zup(vector(vel_names))
    values[:, 6] = ned_yaw_to_zup(yaw)
    return Decoded(t_ns, values, FIELDS[msgtype])


# ---------------------------------------------------------------------------------------------
# Per-message fallback on deserialised objects (rosbags messages)
# ---------------------------------------------------------------------------------------------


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
    from ilctool.io.readers.base import ned_to_zup, ned_yaw_to_zup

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
    to z-up, see :mod:`ilctool.io.readers.base`).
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
        mask = _select_frames(topic, child_arr, child_frame)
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
        return Decoded(None, vals, _label_fields(label, k))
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


# ---------------------------------------------------------------------------------------------
# Encoding
# ---------------------------------------------------------------------------------------------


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
    *_STANDARD_TYPES, "std_msgs/msg/String", "crazyflie_interfaces/msg/FullState",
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


def decode_batch(
    msgtype: str,
    payloads: Payloads,
    *,
    ros1: bool,
    topic: str,
    child_frame: str | None = None,
    deserialize: Callable[[bytes], Any] | None = None,
    definition: str | None = None,
) -> Decoded:
    """:func:`decode`, falling back to per-message ``deserialize`` + :func:`decode_objects`.

    The fallback runs when the vectorised walker cannot handle the batch (a type it does not
    know, mixed or big-endian encapsulations it refuses, a payload off its layout). Payloads no
    decoder accepts raise :class:`CdrError` naming the topic and the message.

    :data:`PX4_DECODABLE` types are decoded by :func:`decode_px4` from the log's message
    definition: ``definition``, else a ``definition`` attribute of ``deserialize`` (the
    readers' deserialisers carry the schema text they would build their type store from).
    Without one, or when the definition has no fixed layout, they take the fallback.
    """
    name = normalize_msgtype(msgtype)
    if definition is None:
        definition = getattr(deserialize, "definition", None)
    try:
        if name in PX4_DECODABLE and not ros1:
            if not definition:
                raise CdrError(f"no message definition for {name}")
            return decode_px4(name, payloads, definition)
        return decode(name, payloads, ros1=ros1, topic=topic, child_frame=child_frame)
    except InconsistentError:
        raise
    except (CdrError, KeyError) as err:
        if deserialize is None or name not in OBJECT_DECODABLE:
            if isinstance(err, KeyError):
                raise CdrError(
                    f"topic {topic}: cannot read message type {name} (readable: "
                    + ", ".join(OBJECT_DECODABLE) + ")"
                ) from None
            raise CdrError(f"topic {topic}: {err}") from None
        first_error = err
    objs = []
    for i in range(len(payloads)):
        try:
            objs.append(deserialize(payloads.row(i)))
        except Exception as err:  # rosbags raises assorted errors on garbage
            raise CdrError(
                f"topic {topic}: message {i} of the batch does not decode as {name} "
                f"({first_error}; {type(err).__name__}: {err})"
            ) from None
    try:
        return decode_objects(name, objs, topic=topic, child_frame=child_frame)
    except InconsistentError:
        raise
    except Exception as err:
        raise CdrError(f"topic {topic}: messages do not decode as {name} ({err})") from None


def decode_strings(payloads: Payloads, *, ros1: bool, topic: str = "") -> list[str]:
    """The texts of a batch of ``std_msgs/msg/String`` payloads (UTF-8)."""
    out = []
    for i in range(len(payloads)):
        raw = payloads.row(i)
        if ros1:
            body, order = raw, "<"
        else:
            if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
                raise CdrError(f"topic {topic}: message {i} has no CDR encapsulation header")
            body, order = raw[4:], ("<" if raw[1] == 1 else ">")
        if len(body) < 4:
            raise CdrError(f"topic {topic}: message {i} is too short for a String")
        length = int(np.frombuffer(body[:4], dtype=order + "u4")[0])
        if 4 + length > len(body):
            raise CdrError(f"topic {topic}: message {i} is too short for its string")
        text = body[4 : 4 + length]
        if not ros1 and text.endswith(b"\x00"):
            text = text[:-1]
        try:
            out.append(text.decode("utf-8"))
        except UnicodeDecodeError:
            raise CdrError(f"topic {topic}: message {i} is not valid UTF-8") from None
    return out
