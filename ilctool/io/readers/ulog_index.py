"""An index of a ULog data section, read in bounded chunks: topics, counts, times, bytes.

For a ULog whose data section is larger than pyulog may load whole (``parsed_bytes``),
:class:`~ilctool.io.readers.ulog.UlogReader` lists the topics from this index and lets pyulog
load only the topic read (``message_name_filter_list``), so memory follows the topics read,
not the file.

The walk follows the message chain of the data section (``uint16 size, uint8 type``, then
``size`` bytes): ``A`` (add logged message: ``uint8 multi_id, uint16 msg_id, name``) names a
subscription, ``R`` removes it, ``D`` (``uint16 msg_id``, then the message) is counted for its
subscription with its ``timestamp`` (read at the offset its format gives). It reads
:data:`CHUNK_BYTES` at a time (memory is bounded whatever the file's size) and stops at the
first damaged message (a type pyulog does not know, size 0 or over 10,000, or a cut message):
the counts are then those before the damage (pyulog may recover more past it when it loads a
topic). At most ``index_entries`` data messages are walked and ``table_rows`` subscriptions
kept (:mod:`ilctool.io.limits`).
"""

from __future__ import annotations

import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ilctool.errors import LogFormatError
from ilctool.io import limits

__all__ = ["CHUNK_BYTES", "DataIndex", "TopicIndex", "count_object_messages", "index_data",
           "struct_size"]

#: Bytes read from the file at a time.
CHUNK_BYTES = 1 << 20
#: Bytes of the ULog base types.
BASE_SIZES: Mapping[str, int] = {
    "int8_t": 1, "uint8_t": 1, "bool": 1, "char": 1, "int16_t": 2, "uint16_t": 2,
    "int32_t": 4, "uint32_t": 4, "float": 4, "int64_t": 8, "uint64_t": 8, "double": 8,
}
#: Message types of the data section pyulog reads (any other is damage).
_DATA_TYPES = frozenset(b"ADRILMCPQSO")
_MAX_MESSAGE = 10000  # pyulog treats a larger message as damage

#: Message types pyulog keeps one Python object of each (logging, tagged logging, info,
#: parameters, dropouts): a flood of them costs hundreds of bytes each.
_OBJECT_TYPES = frozenset(b"LCIMPQO")

#: A format: its fields as ``(type, array size or 0, field name)``.
Format = Sequence[tuple[str, int, str]]


@dataclass
class TopicIndex:
    """One subscription's data messages: uORB name, instance, how many (``timestamp`` != 0),
    their bytes and first/last ``timestamp`` (us, 0 when none)."""

    name: str
    multi_id: int
    count: int = 0
    nbytes: int = 0
    first_us: int = 0
    last_us: int = 0


@dataclass(frozen=True)
class DataIndex:
    """The topics of a data section (``name`` or ``name_<instance>``) and whether the walk
    stopped at damage."""

    topics: dict[str, TopicIndex]
    corrupt: bool

    def name_bytes(self, name: str) -> int:
        """Bytes of the data messages of every instance of uORB topic ``name``."""
        return sum(t.nbytes for t in self.topics.values() if t.name == name)


def struct_size(formats: Mapping[str, Format], name: str, _stack: tuple[str, ...] = ()) -> int:
    """Bytes of one message of format ``name`` (nested formats expanded).

    Raises
    ------
    LogFormatError
        An unknown nested type, or a format that contains itself.
    """
    if name in _stack:
        raise LogFormatError(f"ULog format {name} contains itself")
    fields = formats.get(name)
    if fields is None:
        raise LogFormatError(f"ULog format {name} is not defined")
    return sum((BASE_SIZES[t] if t in BASE_SIZES else struct_size(formats, t, (*_stack, name)))
               * max(n, 1) for t, n, _ in fields)


def _timestamp_offset(formats: Mapping[str, Format], name: str) -> int | None:
    """Offset of the ``timestamp`` field in a message of format ``name`` (None: none)."""
    offset = 0
    for typ, count, field in formats.get(name, ()):
        if field == "timestamp":
            return offset if typ == "uint64_t" and count == 0 else None
        try:
            one = BASE_SIZES[typ] if typ in BASE_SIZES else struct_size(formats, typ)
        except LogFormatError:
            return None
        offset += one * max(count, 1)
    return None


def index_data(path: Path, start: int, size: int, formats: Mapping[str, Format]) -> DataIndex:
    """Walk the data section of the ULog ``path`` (bytes ``start..size``); see the module doc.

    Raises
    ------
    ResourceLimitError
        More than ``index_entries`` data messages or ``table_rows`` subscriptions.
    """
    lim = limits.current()
    subs: dict[int, tuple[TopicIndex, int | None]] = {}
    topics: dict[str, TopicIndex] = {}
    unpack_hdr = struct.Struct("<HB").unpack_from
    unpack_id = struct.Struct("<H").unpack_from
    unpack_ts = struct.Struct("<Q").unpack_from
    D, A, R = ord("D"), ord("A"), ord("R")
    messages, objects, corrupt = 0, 0, False
    with path.open("rb") as fh:
        fh.seek(start)
        buf, pos, left = b"", 0, max(size - start, 0)
        while True:
            if len(buf) - pos < 3 + 0xFFFF and left:
                more = fh.read(min(CHUNK_BYTES, left))
                left = len(more) and left - len(more)
                buf, pos = buf[pos:] + more, 0
            if len(buf) - pos < 3:
                break
            msg_size, kind = unpack_hdr(buf, pos)
            end = pos + 3 + msg_size
            if kind not in _DATA_TYPES or msg_size == 0 or msg_size > _MAX_MESSAGE:
                corrupt = True
                break
            if end > len(buf):  # the file ends inside the message: a cut log
                break
            if kind == D and msg_size >= 2:
                messages += 1
                if messages > lim.index_entries:
                    raise limits.exceeded(f"{path.name}: data messages of the ULog", None,
                                          lim.index_entries, "index_entries", nbytes=False)
                sub = subs.get(unpack_id(buf, pos + 3)[0])
                if sub is not None:
                    t, ts_off = sub
                    t.nbytes += msg_size - 2
                    ts = 1
                    if ts_off is not None and ts_off + 8 <= msg_size - 2:
                        ts = unpack_ts(buf, pos + 5 + ts_off)[0]
                    if ts:
                        if not t.count:
                            t.first_us = ts
                        t.count += 1
                        t.last_us = ts
            elif kind == A and msg_size > 3:
                multi_id, msg_id = struct.unpack_from("<BH", buf, pos + 3)
                name = buf[pos + 6:end].decode("utf-8", "replace")
                topic = name if multi_id == 0 else f"{name}_{multi_id}"
                t = topics.get(topic) or topics.setdefault(topic, TopicIndex(name, multi_id))
                limits.check(f"{path.name}: ULog subscriptions", len(topics), lim.table_rows,
                             "table_rows", nbytes=False)
                subs[msg_id] = (t, _timestamp_offset(formats, name))
            elif kind == R and msg_size >= 2:
                subs.pop(unpack_id(buf, pos + 3)[0], None)
            elif kind in _OBJECT_TYPES:
                objects += 1
                if objects > lim.loop_items:
                    raise limits.exceeded(f"{path.name}: logging and info messages of the "
                                          "ULog", objects, lim.loop_items, "loop_items",
                                          nbytes=False)
            pos = end
    return DataIndex({k: v for k, v in topics.items() if v.nbytes}, corrupt)


def count_object_messages(path: Path, start: int, size: int) -> int:
    """Walk the data section of ``path`` (bytes ``start..size``) counting the messages pyulog
    makes one object of each (logging, tagged logging, info, parameters, dropouts).

    Raises
    ------
    ResourceLimitError
        More than ``loop_items`` of them (a log flooded with logging messages: pyulog would
        hold hundreds of bytes per message).
    """
    cap = limits.current().loop_items
    unpack_hdr = struct.Struct("<HB").unpack_from
    count = 0
    with path.open("rb") as fh:
        fh.seek(start)
        buf, pos, left = b"", 0, max(size - start, 0)
        while True:
            if len(buf) - pos < 3 + 0xFFFF and left:
                more = fh.read(min(CHUNK_BYTES, left))
                left = len(more) and left - len(more)
                buf, pos = buf[pos:] + more, 0
            if len(buf) - pos < 3:
                return count
            msg_size, kind = unpack_hdr(buf, pos)
            if kind not in _DATA_TYPES or msg_size == 0 or msg_size > _MAX_MESSAGE:
                return count  # damage: pyulog stops (or resynchronises) here as well
            if kind in _OBJECT_TYPES:
                count += 1
                if count > cap:
                    raise limits.exceeded(f"{path.name}: logging and info messages of the "
                                          "ULog", count, cap, "loop_items", nbytes=False)
            pos += 3 + msg_size
