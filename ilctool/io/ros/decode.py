"""The vectorised decoder of the standard ROS messages ilctool reads.

A batch (:class:`~ilctool.io.ros.payloads.Payloads`) is decoded by walking the message layout
over all rows at once with a :class:`Cursor`: every field read is one numpy slice (or one fancy
gather when string lengths, and so the offsets, differ between rows). Two wire formats share the
walker: ROS 2 CDR (4-byte encapsulation header, alignment of each primitive to its size relative
to the end of that header, strings with a NUL counted in their length, little- or big-endian)
and ROS 1 (no alignment, no header, ``uint32 seq`` first in ``std_msgs/Header``, strings without
NUL, ``time`` as two uint32). A payload that does not fit its layout raises
:class:`~ilctool.io.ros.payloads.CdrError`; :func:`~ilctool.io.ros.dispatch.decode_batch` then
retries per message (:mod:`~ilctool.io.ros.fallback`).

Sequences whose elements are walked one step per element (TF transforms, joint names, array
dimensions) are bounded by ``loop_items`` of :mod:`ilctool.io.limits` before the walk.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ilctool.io import limits
from ilctool.io.ros.definitions import STANDARD_TYPES, normalize_msgtype
from ilctool.io.ros.payloads import (
    CdrError,
    FrameError,
    InconsistentError,
    Payloads,
    encapsulation,
    gather_rows,
)
from ilctool.io.signals import FIELDS

__all__ = ["DECODABLE", "Cursor", "Decoded", "decode", "label_fields", "select_frames"]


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


def _walked_groups(values: np.ndarray, what: str) -> list[tuple[int, np.ndarray]]:
    """:func:`_groups` of a declared element count whose elements are walked one by one.

    The walk costs one cursor step per element of each distinct count; their sum is bounded
    by ``loop_items`` (:mod:`ilctool.io.limits`) before it starts.
    """
    groups = _groups(values)
    lim = limits.current().loop_items
    steps = sum(m for m, _ in groups)
    if steps > lim:
        raise limits.exceeded(f"{what} declared per message", steps, lim, "loop_items",
                              nbytes=False)
    return groups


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


def select_frames(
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
    for m, idx in _walked_groups(counts, "TFMessage transforms"):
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
    mask = select_frames(topic, child_all, child_frame)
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
    for m, idx in _walked_groups(names, "MultiDOFJointTrajectory joint names"):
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


def label_fields(label: str, k: int) -> tuple[str, ...]:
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
    for d, idx in _walked_groups(dims, "Float64MultiArray dimensions"):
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
        sizes.append((idx, sub, sub.count(8)))
    ks = (np.unique(np.concatenate([kk for _, _, kk in sizes])) if sizes
          else np.zeros(0, np.int64))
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
    return Decoded(None, values, label_fields(label, k))


#: Message types the vectorised decoder understands.
DECODABLE: tuple[str, ...] = (*STANDARD_TYPES, "crazyflie_interfaces/msg/FullState")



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
    big = encapsulation(payloads, ros1)
    c = Cursor(payloads.mat, payloads.lens, ros1=ros1, big_endian=big)
    if msgtype == "geometry_msgs/msg/PoseStamped":
        t, v = _dec_pose(c, 7)
        return Decoded(t, v, FIELDS[msgtype])
    if msgtype == "geometry_msgs/msg/PointStamped":
        t, v = _dec_pose(c, 3)
        return Decoded(t, v, FIELDS[msgtype])
    if msgtype == "geometry_msgs/msg/TransformStamped":
        t, child, v = _dec_transform_stamped(c)
        mask = select_frames(topic, child, child_frame)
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

