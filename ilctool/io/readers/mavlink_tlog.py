"""MAVLink telemetry logs (``.tlog``, written by the ground station), via pymavlink.

A tlog is a sequence of records: an 8-byte big-endian unix time (us, when the ground station
received it) and one MAVLink v1 (``0xFE``) or v2 (``0xFD``) frame. pymavlink decodes each frame
(CRC, fields; the ``ardupilotmega`` dialect, which includes ``common``); the records are walked
here, as the frame header gives their length, with a bounded resynchronisation over damage
(pymavlink's own tlog index steps through garbage one Python iteration per byte). Topics are
the MAVLink message names; ``log_time_ns`` is the record time, ``t_ns`` (``stamp="header"``)
the message's ``time_boot_ms`` / ``time_usec`` where it has one. Converted (NED -> z-up,
columns ``x y z vx vy vz``): ``LOCAL_POSITION_NED`` (measured) and ``POSITION_TARGET_LOCAL_NED``
(the target; rows in ``MAV_FRAME_LOCAL_NED`` whose ``type_mask`` does not ignore the position).
Other messages read as their scalar numeric fields.

Bounds (:mod:`ilctool.io.limits`): the file is read whole (at most ``parsed_bytes``); more
records than ``index_entries`` or more than ``loop_items`` resynchronisations over damaged
bytes (a file of garbage) are a :class:`~ilctool.errors.ResourceLimitError`.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import LogFormatError
from ilctool.io import limits
from ilctool.io.frames import ned_to_zup
from ilctool.io.readers.ardupilot import POSITION_FIELDS
from ilctool.io.readers.base import (
    LogReader,
    Stamp,
    check_stamp,
    finish_signal,
    guarded,
    missing_topic,
)
from ilctool.io.readers.registry import read_head
from ilctool.io.signals import Signal, TopicInfo

__all__ = ["TlogReader"]

_V1, _V2 = 0xFE, 0xFD
_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13
_MAV_FRAME_LOCAL_NED = 1
#: POSITION_TARGET_LOCAL_NED type_mask bits that ignore x, y, z.
_IGNORE_POSITION = 0b111


def _frame_length(data: bytes | memoryview, pos: int) -> int | None:
    """Bytes of the MAVLink frame starting at ``pos`` (``None`` if no v1/v2 frame starts
    there)."""
    if pos + 3 > len(data):
        return None
    marker = data[pos]
    payload = data[pos + 1]
    if marker == _V1:
        return 6 + payload + 2
    if marker == _V2:
        signed = data[pos + 2] & _IFLAG_SIGNED
        return 10 + payload + 2 + (_SIGNATURE_LEN if signed else 0)
    return None


def _msgid(data: bytes | memoryview, pos: int) -> int:
    if data[pos] == _V1:
        return int(data[pos + 5])
    return int(data[pos + 7]) | (int(data[pos + 8]) << 8) | (int(data[pos + 9]) << 16)


class TlogReader(LogReader):
    """An open MAVLink telemetry log (``.tlog``): records walked here, frames decoded by
    pymavlink.

    The file is read whole (at most ``parsed_bytes``); a record whose frame does not start
    right after its 8-byte stamp starts a resynchronisation to the next ``0xFE``/``0xFD`` that
    begins a frame whose CRC pymavlink accepts; more than ``loop_items`` such steps is a
    :class:`~ilctool.errors.ResourceLimitError` (a file of garbage).
    """

    format = "tlog"

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)
        name = self.path.name
        head = read_head(self.path, 18)
        if len(head) < 8 + 8 or head[8] not in (_V1, _V2):
            what = ("truncated MAVLink telemetry log" if len(head) < 16
                    else f"not a MAVLink telemetry log (byte 8 is 0x{head[8]:02x}, not the "
                         "start of a MAVLink v1/v2 frame, 0xFE/0xFD)")
            raise LogFormatError(f"{name}: {what}")
        size = os.stat(self.path).st_size
        lim = limits.current()
        limits.check(f"{name}: the tlog (read whole)", size, lim.parsed_bytes, "parsed_bytes")
        try:
            from pymavlink.dialects.v20 import ardupilotmega as dialect
        except ImportError as err:  # pragma: no cover - pymavlink is a dependency
            raise LogFormatError(f"{name}: reading tlogs needs pymavlink ({err})") from None
        self._mav = dialect.MAVLink(None)  # decode() keeps no state between frames
        with self.path.open("rb") as fh:
            self._data = fh.read()
        self._index = self._walk(lim)
        if not self._index:
            raise LogFormatError(f"{name}: no MAVLink message decodes in the tlog")
        self._cache: dict[str, tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]] = {}

    def _decode(self, pos: int, length: int) -> Any:
        """The pymavlink message of the frame at ``pos``, or ``None`` (bad CRC, unknown id)."""
        try:
            return self._mav.decode(bytearray(self._data[pos : pos + length]))
        except Exception:  # pymavlink: MAVError, struct.error, ... on a damaged frame
            return None

    def _walk(self, lim: limits.Limits) -> dict[str, list[tuple[int, int]]]:
        """Message name -> ``[(record start, frame length)]``. The first frame of each message
        id must pass pymavlink's decoding (CRC) to count; the others are checked when read."""
        data = self._data
        n = len(data)
        out: dict[str, list[tuple[int, int]]] = {}
        names: dict[int, str] = {}  # message ids a frame of which passed pymavlink's CRC
        pos, records, resyncs = 0, 0, 0
        while pos + 8 + 8 <= n:
            length = _frame_length(data, pos + 8)
            if length is not None and pos + 8 + length <= n:
                mid = _msgid(data, pos + 8)
                name = names.get(mid)
                if name is None:
                    msg = self._decode(pos + 8, length)
                    if msg is not None and msg.get_type() != "BAD_DATA":
                        name = names[mid] = msg.get_type()
                if name is not None:
                    out.setdefault(name, []).append((pos, length))
                    records += 1
                    if records > lim.index_entries:
                        raise limits.exceeded(f"{self.path.name}: tlog records", records,
                                              lim.index_entries, "index_entries",
                                              nbytes=False)
                    pos += 8 + length
                    continue
            # damage: the next place a frame marker could follow an 8-byte stamp
            resyncs += 1
            if resyncs > lim.loop_items:
                raise limits.exceeded(f"{self.path.name}: resynchronisations over damaged "
                                      "tlog bytes", resyncs, lim.loop_items, "loop_items",
                                      nbytes=False)
            nxt = [i for i in (data.find(b"\xfe", pos + 9), data.find(b"\xfd", pos + 9))
                   if i >= 0]
            if not nxt:
                break
            pos = min(nxt) - 8
        return out

    def _messages(self, name: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray,
                                            np.ndarray]:
        """``(columns, values, record ns, boot ns or record ns)`` of MAVLink message ``name``."""
        hit = self._cache.get(name)
        if hit is not None:
            return hit
        entries = self._index[name]
        cols: tuple[str, ...] | None = None
        rows: list[list[float]] = []
        log_ns: list[int] = []
        hdr_ns: list[int] = []
        for pos, length in entries:
            msg = self._decode(pos + 8, length)
            if msg is None or msg.get_type() != name:
                continue  # a frame of this id with a bad CRC
            if cols is None:
                cols = tuple(f for f in msg.get_fieldnames()
                             if isinstance(getattr(msg, f), int | float))
            (us,) = struct.unpack_from(">Q", self._data, pos)
            rec = us * 1000
            log_ns.append(rec)
            if "time_boot_ms" in cols:
                hdr_ns.append(int(msg.time_boot_ms) * 1_000_000)
            elif "time_usec" in cols:
                hdr_ns.append(int(msg.time_usec) * 1000)
            else:
                hdr_ns.append(rec)
            rows.append([float(getattr(msg, c)) for c in cols])
        cols = cols or ()
        out = (cols, np.asarray(rows, dtype=np.float64).reshape(len(rows), len(cols)),
               np.asarray(log_ns, dtype=np.int64), np.asarray(hdr_ns, dtype=np.int64))
        self._cache[name] = out
        return out

    @guarded
    def topics(self) -> list[TopicInfo]:
        out = []
        for name, entries in self._index.items():
            first = struct.unpack_from(">Q", self._data, entries[0][0])[0] * 1000
            last = struct.unpack_from(">Q", self._data, entries[-1][0])[0] * 1000
            out.append(TopicInfo(name, f"mavlink/{name}", len(entries), min(first, last),
                                 max(first, last)))
        return sorted(out, key=lambda i: i.topic)

    @guarded
    def read(
        self,
        topic: str,
        *,
        start_ns: int | None = None,
        end_ns: int | None = None,
        stamp: Stamp = "header",
        child_frame: str | None = None,
    ) -> Signal:
        stamp = check_stamp(stamp)
        if topic not in self._index:
            raise missing_topic(self.path, topic, list(self._index))
        cols, values, log_ns, hdr_ns = self._messages(topic)
        msgtype = f"mavlink/{topic}"
        if topic == "LOCAL_POSITION_NED":
            ned = values[:, [cols.index(c) for c in ("x", "y", "z", "vx", "vy", "vz")]]
            vals = np.column_stack([ned_to_zup(ned[:, :3]), ned_to_zup(ned[:, 3:])])
            return finish_signal(topic, msgtype, POSITION_FIELDS, log_ns, hdr_ns, vals,
                                 stamp=stamp, start_ns=start_ns, end_ns=end_ns)
        if topic == "POSITION_TARGET_LOCAL_NED":
            mask = values[:, cols.index("type_mask")].astype(np.int64)
            frame = values[:, cols.index("coordinate_frame")].astype(np.int64)
            keep = ((mask & _IGNORE_POSITION) == 0) & (frame == _MAV_FRAME_LOCAL_NED)
            ned = values[:, [cols.index(c) for c in ("x", "y", "z", "vx", "vy", "vz")]][keep]
            vals = np.column_stack([ned_to_zup(ned[:, :3]), ned_to_zup(ned[:, 3:])])
            return finish_signal(topic, msgtype, POSITION_FIELDS, log_ns[keep], hdr_ns[keep],
                                 vals, stamp=stamp, start_ns=start_ns, end_ns=end_ns)
        return finish_signal(topic, msgtype, cols, log_ns, hdr_ns, values, stamp=stamp,
                             start_ns=start_ns, end_ns=end_ns)

    def close(self) -> None:
        self._data = b""
        self._cache = {}
