"""Batches of serialised ROS messages as one ``(n, W)`` uint8 matrix, and the decoding errors.

Messages are handled in batches, never as one Python object per message: row ``i`` of
:attr:`Payloads.mat` holds ``lens[i]`` payload bytes. :func:`payload_matrix` builds the matrix
from records located in a decompressed chunk (a zero-copy strided view when the records are
evenly spaced); its size is bounded by ``unit_bytes`` of :mod:`ilctool.io.limits`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ilctool.io import limits

__all__ = [
    "CdrError",
    "FrameError",
    "InconsistentError",
    "Payloads",
    "encapsulation",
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
    lim = limits.current().unit_bytes
    if n * width > lim:
        raise limits.exceeded(f"a batch of {n} payloads of up to {width} bytes", n * width, lim,
                              "unit_bytes")
    return gather_rows(buf, starts, width)



def encapsulation(payloads: Payloads, ros1: bool) -> bool:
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

