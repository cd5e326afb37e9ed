"""PX4 ULog reader (via pyulog).

Topic names are the uORB names; a second or later instance of a multi-instance topic is
``name_<instance>`` (``sensor_baro_1``). Message types are reported as their ROS 2 twins,
``px4_msgs/msg/<CamelCase>``. Timestamps are PX4 boot time in microseconds, returned in
nanoseconds.

Converted topics (NED -> z-up, :data:`~ilctool.io.frames.NED_TO_ZUP`; headings with
:func:`~ilctool.io.frames.ned_yaw_to_zup`), columns per
:data:`~ilctool.io.signals.FIELDS`:

============================== ================================ ===============================
topic                          columns                          header stamp (``stamp="header"``)
============================== ================================ ===============================
vehicle_local_position         x y z vx vy vz heading           ``timestamp_sample`` (validity)
trajectory_setpoint            x y z vx vy vz yaw               ``timestamp``
vehicle_local_position_setpoint x y z vx vy vz yaw              ``timestamp``
============================== ================================ ===============================

Messages with ``timestamp`` 0 (published before PX4's clock ran, e.g. an initial
``parameter_update``) are left out of counts and reads.

Any other topic reads as its raw numeric fields (pyulog names such as ``position[0]``), in the
units and frame PX4 logged them, with ``timestamp`` as both stamps. ``stamp="log"`` always uses
``timestamp`` (the time the message was published).

A truncated ULog (power lost while logging) is common: the data up to the damage is returned.
An empty, foreign or unparseable file is a :class:`~ilctool.errors.LogFormatError`.

Before pyulog runs, the definitions section is walked here (:func:`check_definitions`) the way
pyulog 1.3.0 walks it: a message whose resynchronisation would move pyulog backwards (it then
loops for ever), too many resynchronisation steps, a section larger than ``text_bytes``, or
message formats that flatten to more than ``table_rows`` fields (nested arrays, recursive
formats) are refused first (:mod:`ilctool.io.limits`), and so is a data section holding more
than ``loop_items`` of the messages pyulog keeps one Python object of each (logging, tagged
logging, info, parameters, dropouts: a log flooded with logging messages). pyulog parses what
it loads whole into memory (about 1.75 x the bytes): a data section over ``parsed_bytes`` is
indexed instead and each topic loaded alone when read (:class:`UlogReader`).
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import IlcError, LogFormatError
from ilctool.io import limits
from ilctool.io.frames import ned_to_zup, ned_yaw_to_zup
from ilctool.io.readers.base import (
    LogReader,
    Stamp,
    check_stamp,
    finish_signal,
    missing_topic,
)
from ilctool.io.readers.registry import read_head
from ilctool.io.readers.ulog_index import DataIndex, count_object_messages, index_data
from ilctool.io.signals import FIELDS, Signal, TopicInfo

__all__ = ["UlogReader", "CONVERTED", "Definitions", "check_definitions", "ulog_msgtype"]

#: ULog file magic (the first 7 of the 16 header bytes).
ULOG_MAGIC = b"ULog\x01\x12\x35"


# uORB name -> (msgtype, [(column, candidate ULog field names)], heading column or None,
#               header-stamp field). Candidates cover the field renames across PX4 versions.
_XYZ_VEL = (
    ("x", ("x", "position[0]")),
    ("y", ("y", "position[1]")),
    ("z", ("z", "position[2]")),
    ("vx", ("vx", "velocity[0]")),
    ("vy", ("vy", "velocity[1]")),
    ("vz", ("vz", "velocity[2]")),
)
CONVERTED: Mapping[str, tuple[str, tuple[tuple[str, tuple[str, ...]], ...], str]] = {
    "vehicle_local_position": (
        "px4_msgs/msg/VehicleLocalPosition", _XYZ_VEL + (("heading", ("heading",)),),
        "timestamp_sample",
    ),
    "trajectory_setpoint": (
        "px4_msgs/msg/TrajectorySetpoint", _XYZ_VEL + (("yaw", ("yaw",)),), "timestamp",
    ),
    "vehicle_local_position_setpoint": (
        "px4_msgs/msg/VehicleLocalPositionSetpoint", _XYZ_VEL + (("yaw", ("yaw",)),),
        "timestamp",
    ),
}


def ulog_msgtype(name: str) -> str:
    """``px4_msgs/msg/<CamelCase>`` for a uORB topic name (``vehicle_status`` -> VehicleStatus)."""
    if name in CONVERTED:
        return CONVERTED[name][0]
    return "px4_msgs/msg/" + "".join(part.capitalize() for part in name.split("_") if part)


#: ULog message types read in the definitions section (flag bits, format, info, multi-info,
#: parameter, parameter default) and those that end it (add logged message, logging, tagged).
_DEFINITION_TYPES = frozenset(b"BFIMPQ")
_SECTION_END = frozenset(b"ALC")
#: Field types pyulog reads as numbers (any other type names a nested format).
_BASE_TYPES = frozenset(("int8_t", "uint8_t", "int16_t", "uint16_t", "int32_t", "uint32_t",
                         "int64_t", "uint64_t", "float", "double", "bool", "char"))
def _format_fields(body: bytes) -> tuple[str, list[tuple[str, int, str]]] | None:
    """``(name, [(type, array size or 0, field name)])`` of a format message, ``None`` if
    malformed."""
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError:
        return None
    name, sep, rest = text.partition(":")
    if not sep:
        return None
    fields = []
    for item in rest.split(";"):
        if not item:
            continue
        typ, _, field = item.partition(" ")
        base, br, tail = typ.partition("[")
        count = 0
        if br:
            digits = tail.partition("]")[0]
            if not digits.isdigit():
                return None
            count = int(digits)
        fields.append((base, count, field.strip()))
    return name, fields


def _flat_sizes(formats: dict[str, list[tuple[str, int, str]]], cap: int) -> int:
    """The largest number of fields a format flattens to (pyulog expands nested arrays)."""
    memo: dict[str, int] = {}

    def flat(name: str, stack: tuple[str, ...]) -> int:
        if name in memo:
            return memo[name]
        if name in stack:
            raise LogFormatError(f"ULog format {name} contains itself")
        total = 0
        for typ, count, _ in formats.get(name, []):
            one = 1 if typ in _BASE_TYPES else flat(typ, (*stack, name))
            total += one * max(count, 1)
            if total > cap:
                break
        memo[name] = total
        return total

    return max((flat(n, ()) for n in formats), default=0)


@dataclass(frozen=True)
class Definitions:
    """What :func:`check_definitions` read: where the data section starts (the file size if
    there is none) and the message formats (``name -> [(type, array size or 0, field)]``)."""

    data_start: int
    formats: dict[str, list[tuple[str, int, str]]]


def check_definitions(path: Path, size: int) -> Definitions:
    """Walk the ULog definitions section as pyulog 1.3.0 does and refuse what would hang it.

    Returns
    -------
    Definitions

    Raises
    ------
    LogFormatError
        A resynchronisation that would move backwards (pyulog's endless loop on a truncated,
        damaged message), or a format that contains itself.
    ResourceLimitError
        The section is larger than ``text_bytes``, needs more than ``2 x loop_items``
        resynchronisation steps, or a format flattens to more than ``table_rows`` fields.
    """
    lim = limits.current()
    name = path.name
    with path.open("rb") as fh:
        data = fh.read(min(size, lim.text_bytes + 16))
    pos, end, steps = 16, len(data), 0
    formats: dict[str, list[tuple[str, int, str]]] = {}
    while pos + 3 <= size:
        if pos + 3 > end:
            limits.check(f"{name}: the ULog definitions section", pos, lim.text_bytes,
                         "text_bytes")
            break
        msg_size, msg_type = struct.unpack_from("<HB", data, pos)
        if msg_type in _SECTION_END:
            break
        avail = min(msg_size, size - pos - 3)
        if pos + 3 + avail > end:
            limits.check(f"{name}: the ULog definitions section", pos + 3 + avail,
                         lim.text_bytes, "text_bytes")
        if msg_type in _DEFINITION_TYPES:
            if msg_type == ord("F") and avail == msg_size:
                parsed = _format_fields(data[pos + 3 : pos + 3 + msg_size])
                if parsed is not None:
                    formats[parsed[0]] = parsed[1]
            pos += 3 + avail
            continue
        if msg_type == 0 or msg_size == 0 or msg_size > 10000:  # pyulog resyncs by one byte
            new = pos + 1 + avail - msg_size
            if new <= pos:
                raise LogFormatError(f"{name}: truncated ULog: damaged message at byte {pos} "
                                     "of the definitions section")
            steps += 1
            if steps > 2 * lim.loop_items:
                raise limits.exceeded(f"{name}: resynchronisation steps in the ULog "
                                      "definitions", steps, 2 * lim.loop_items,
                                      "2 x loop_items", nbytes=False)
            pos = new
        else:
            pos += 3 + avail
    widest = _flat_sizes(formats, lim.table_rows)
    limits.check(f"{name}: fields of a ULog message format (nested arrays)", widest,
                 lim.table_rows, "table_rows", nbytes=False)
    return Definitions(min(pos, size), formats)


def _pyulog(path: Path, names: Sequence[str] | None = None, *,
            header_only: bool = False) -> Any:
    """``pyulog.ULog`` of ``path``: every topic, only the uORB topics ``names``
    (``message_name_filter_list``), or the definitions only; its errors as one line."""
    try:
        import pyulog
    except ImportError as err:  # pragma: no cover - pyulog is a dependency
        raise LogFormatError(f"{path.name}: reading ULog needs pyulog ({err})") from None
    try:
        # pyulog prints "File corruption detected" to stdout; keep the CLI output clean.
        with contextlib.redirect_stdout(io.StringIO()):
            return pyulog.ULog(str(path), message_name_filter_list=None if names is None
                               else list(names), parse_header_only=header_only)
    except IlcError:
        raise
    except Exception as err:  # pyulog raises anything from struct.error to IndexError
        raise LogFormatError(f"{path.name}: unreadable ULog ({type(err).__name__}: {err})") \
            from None


def _topic_data(ulog: Any) -> dict[str, Any]:
    """Topic (``name`` or ``name_<instance>``) -> pyulog data of the topics with samples."""
    out: dict[str, Any] = {}
    for d in ulog.data_list:
        ts = d.data.get("timestamp")
        if ts is not None and len(ts):
            out[d.name if d.multi_id == 0 else f"{d.name}_{d.multi_id}"] = d
    return out


def _us_to_ns(us: np.ndarray) -> np.ndarray:
    return np.asarray(us, dtype=np.int64) * 1000


class UlogReader(LogReader):
    """An open PX4 ULog file.

    A data section up to ``parsed_bytes`` (:mod:`ilctool.io.limits`) is parsed once, in
    full, by pyulog when opened. A larger one is indexed instead
    (:func:`~ilctool.io.readers.ulog_index.index_data`, bounded memory) and pyulog loads only
    the uORB topic a :meth:`read` asks for (``message_name_filter_list``), each at most
    ``parsed_bytes``: memory follows the topics read, not the file.
    """

    format = "ulog"

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)
        name = self.path.name
        head = read_head(self.path)
        if not head.startswith(ULOG_MAGIC[: len(head)]) or len(head) < 16:
            what = "truncated ULog header" if head.startswith(ULOG_MAGIC[: len(head)]) else (
                f"not a PX4 ULog file (starts with {head[:8]!r})")
            raise LogFormatError(f"{name}: {what}")
        size = os.stat(self.path).st_size
        defs = check_definitions(self.path, size)
        self._index: DataIndex | None = None
        if size - defs.data_start <= limits.current().parsed_bytes:
            count_object_messages(self.path, defs.data_start, size)
            self._ulog = _pyulog(self.path)
            self.corrupt = bool(getattr(self._ulog, "file_corruption", False))
            self._data: dict[str, Any] = _topic_data(self._ulog)
            present = list(self._data)
        else:
            self._index = index_data(self.path, defs.data_start, size, defs.formats)
            self._ulog = _pyulog(self.path, header_only=True)
            self.corrupt = self._index.corrupt
            self._data = {}
            present = list(self._index.topics)
        if not present:
            raise LogFormatError(
                f"{name}: ULog holds no data messages (empty or truncated after its definitions)"
            )

    def _load(self, topic: str) -> Any:
        """The pyulog data of ``topic``; in the indexed mode loaded now (its uORB name only,
        refused over ``parsed_bytes``)."""
        d = self._data.get(topic)
        if d is not None or self._index is None:
            if d is None:
                raise missing_topic(self.path, topic, list(self._data))
            return d
        t = self._index.topics.get(topic)
        if t is None:
            raise missing_topic(self.path, topic, list(self._index.topics))
        limits.check(f"{self.path.name}: topic {t.name} of the ULog (pyulog loads it whole)",
                     self._index.name_bytes(t.name), limits.current().parsed_bytes,
                     "parsed_bytes")
        self._data.update(_topic_data(_pyulog(self.path, [t.name])))
        d = self._data.get(topic)
        if d is None:
            raise LogFormatError(f"{self.path.name}: topic {topic}: pyulog found no samples")
        return d

    # -- interface -------------------------------------------------------------------------
    def topics(self) -> list[TopicInfo]:
        if self._index is not None:
            return sorted((TopicInfo(topic, ulog_msgtype(t.name), t.count,
                                     *((t.first_us * 1000, t.last_us * 1000) if t.count else ()))
                           for topic, t in self._index.topics.items()),
                          key=lambda i: i.topic)
        out = []
        for topic, d in self._data.items():
            ts = _us_to_ns(d.data["timestamp"])
            ts = ts[ts != 0]
            if ts.size:
                out.append(TopicInfo(topic, ulog_msgtype(d.name), int(ts.size),
                                     int(ts.min()), int(ts.max())))
            else:
                out.append(TopicInfo(topic, ulog_msgtype(d.name), 0))
        return sorted(out, key=lambda i: i.topic)

    def metadata(self) -> dict[str, dict[str, str]]:
        info = getattr(self._ulog, "msg_info_dict", {}) or {}
        meta: dict[str, dict[str, str]] = {}
        if info:
            meta["ulog.info"] = {str(k): str(v) for k, v in info.items()}
        return meta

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
        d = self._load(topic)
        keep = np.asarray(d.data["timestamp"]) != 0  # 0: published before the clock ran
        data = {k: np.asarray(v)[keep] for k, v in d.data.items()}
        log_ns = _us_to_ns(data["timestamp"])
        spec = CONVERTED.get(d.name)
        try:
            with np.errstate(invalid="ignore", over="ignore"):
                return self._read(topic, d, data, log_ns, spec, stamp, start_ns, end_ns)
        except IlcError:
            raise
        except (ValueError, TypeError, OverflowError) as err:
            raise LogFormatError(f"{self.path.name}: bad data in topic {topic} ({err})") from None

    def _read(self, topic: str, d: Any, data: Mapping[str, np.ndarray], log_ns: np.ndarray,
              spec: Any, stamp: Stamp, start_ns: int | None, end_ns: int | None) -> Signal:
        if spec is None:
            return self._read_raw(topic, d, data, log_ns, stamp, start_ns, end_ns)
        msgtype, columns, header_field = spec
        cols = []
        for _col, candidates in columns:
            key = next((c for c in candidates if c in data), None)
            cols.append(np.full(log_ns.shape, np.nan) if key is None
                        else np.asarray(data[key], dtype=np.float64))
        vals = np.column_stack(cols)
        vals[:, 0:3] = ned_to_zup(vals[:, 0:3])
        vals[:, 3:6] = ned_to_zup(vals[:, 3:6])
        vals[:, 6] = ned_yaw_to_zup(vals[:, 6])
        hdr = _us_to_ns(data[header_field]) if header_field in data else None
        if hdr is not None and np.any(hdr == 0):
            hdr = np.where(hdr == 0, log_ns, hdr)
        fields = FIELDS.get(msgtype, tuple(c for c, _ in columns))
        return finish_signal(topic, msgtype, fields, log_ns, hdr, vals, stamp=stamp,
                             start_ns=start_ns, end_ns=end_ns)

    def _read_raw(self, topic: str, d: Any, data: Mapping[str, np.ndarray], log_ns: np.ndarray,
                  stamp: Stamp, start_ns: int | None, end_ns: int | None) -> Signal:
        names = [k for k in data if k != "timestamp" and not re.match(r"_padding", k)]
        cols = [np.asarray(data[k], dtype=np.float64) for k in names]
        vals = np.column_stack(cols) if cols else np.empty((log_ns.size, 0))
        return finish_signal(topic, ulog_msgtype(d.name), names, log_ns, None, vals,
                             stamp=stamp, start_ns=start_ns, end_ns=end_ns)

    def close(self) -> None:
        self._data = {}
