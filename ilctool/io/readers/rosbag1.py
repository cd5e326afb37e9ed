"""ROS 1 bags (format 2.0), parsed directly and decoded vectorised.

The bag index is read on open: the bag header gives the index position; connection and chunk
info records follow there; each chunk record is followed by one index data record per
connection, whose ``(time, offset)`` entries become numpy arrays in one ``np.frombuffer``. A
read visits only the chunks holding the topic inside the time window, decompresses each alone
(none / lz4 / bz2), locates the message data records through the index offsets and decodes all
payloads of the chunk at once in the ROS 1 wire format (:mod:`ilctool.io.ros.decode`).

ROS 1 bags have no metadata records: :meth:`Rosbag1Reader.metadata` parses the JSON object of
the ``/ilc/metadata`` String topic the simulator writes (``{"ilctool.circle": {...}, ...}``).
Unindexed bags (recording interrupted; ``rosbag reindex`` repairs them) are refused.
"""

from __future__ import annotations

import os
from collections.abc import Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import LogFormatError
from ilctool.io import compression, limits
from ilctool.io.readers.base import (
    Batch,
    BatchedReader,
    guarded,
    metadata_from_json,
    topic_connections,
)
from ilctool.io.ros.definitions import normalize_msgtype
from ilctool.io.ros.fallback import deserializer
from ilctool.io.ros.payloads import Payloads, gather_rows, payload_matrix
from ilctool.io.signals import METADATA_TOPIC, TopicInfo

__all__ = ["Rosbag1Reader", "MAGIC"]

MAGIC = b"#ROSBAG V2.0\n"
#: The String topic holding the recording metadata as JSON.

_OP_MSG, _OP_BAG, _OP_INDEX, _OP_CHUNK, _OP_CHUNK_INFO, _OP_CONN = 2, 3, 4, 5, 6, 7
_INDEX_ENTRY = np.dtype([("sec", "<u4"), ("nsec", "<u4"), ("offset", "<u4")])


class _Bad(ValueError):
    pass


def _fields(raw: bytes) -> dict[bytes, bytes]:
    out = {}
    pos = 0
    while pos < len(raw):
        if pos + 4 > len(raw):
            raise _Bad("record header truncated")
        n = int.from_bytes(raw[pos : pos + 4], "little")
        pos += 4
        if pos + n > len(raw):
            raise _Bad("record header field truncated")
        name, sep, value = raw[pos : pos + n].partition(b"=")
        if not sep:
            raise _Bad("record header field without '='")
        out[name] = value
        pos += n
    return out


def _u32(fields: dict[bytes, bytes], name: bytes) -> int:
    v = fields.get(name)
    if v is None or len(v) != 4:
        raise _Bad(f"record header lacks {name.decode()}")
    return int.from_bytes(v, "little")


def _u64(fields: dict[bytes, bytes], name: bytes) -> int:
    v = fields.get(name)
    if v is None or len(v) != 8:
        raise _Bad(f"record header lacks {name.decode()}")
    return int.from_bytes(v, "little")


def _text(v: bytes | None) -> str:
    if v is None:
        return ""
    try:
        return v.decode("utf-8")
    except UnicodeDecodeError:
        raise _Bad("text field is not valid UTF-8") from None


@dataclass
class _Conn:
    id: int
    topic: str
    msgtype: str
    msgdef: str


@dataclass
class _ChunkRef:
    pos: int
    start: int
    end: int
    compression: str = "none"
    size: int = 0
    data_pos: int = 0
    data_len: int = 0
    index: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


class Rosbag1Reader(BatchedReader):
    """Reader for ROS 1 ``.bag`` files; see the module docstring."""

    format = "rosbag1"
    ros1 = True
    corrupt_label = "corrupt ROS 1 bag"
    corrupt_errors = (_Bad, compression.DecompressError)
    unreadable_label = "not a readable ROS 1 bag"

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)
        self._fd: int | None = None
        self.conns: dict[int, _Conn] = {}
        self.chunks: list[_ChunkRef] = []
        self._topics: list[TopicInfo] | None = None
        try:
            self._fd = os.open(self.path, os.O_RDONLY)
            self._size = os.fstat(self._fd).st_size
        except OSError as err:
            raise LogFormatError(f"{self.path.name}: cannot open: {err.strerror}") from None
        self._open_or_fail()

    def close(self) -> None:
        fd, self._fd = self._fd, None
        if fd is not None:
            os.close(fd)

    def _read(self, offset: int, n: int) -> bytes:
        if offset < 0 or n < 0 or offset + n > self._size:
            raise _Bad(f"offset {offset}+{n} outside the file ({self._size} bytes)")
        if self._fd is None:
            raise LogFormatError(f"{self.path.name}: reader is closed")
        data = os.pread(self._fd, n, offset) if n else b""
        if len(data) != n:
            raise _Bad("file shorter than its index says")
        return data

    def _record(self, pos: int, *, with_data: bool = True) -> tuple[dict[bytes, bytes], int, int]:
        """Header fields, data position and data length of the record at ``pos``."""
        hlen = int.from_bytes(self._read(pos, 4), "little")
        fields = _fields(self._read(pos + 4, hlen))
        dlen = int.from_bytes(self._read(pos + 4 + hlen, 4), "little")
        dpos = pos + 8 + hlen
        if dpos + dlen > self._size:
            raise _Bad("record runs past the end of the file")
        return fields, dpos, dlen

    def _open(self) -> None:
        if self._size == 0:
            raise LogFormatError(f"{self.path.name}: empty file")
        head = self._read(0, min(self._size, len(MAGIC)))
        if head != MAGIC:
            if MAGIC.startswith(head):
                raise LogFormatError(f"{self.path.name}: truncated ROS 1 bag")
            raise LogFormatError(f"{self.path.name}: not a ROS 1 bag (starts with {head[:8]!r})")
        if self._size < len(MAGIC) + 8:
            raise LogFormatError(f"{self.path.name}: truncated ROS 1 bag")
        fields, _, _ = self._record(len(MAGIC))
        if fields.get(b"op") != bytes([_OP_BAG]):
            raise _Bad("first record is not the bag header")
        index_pos = _u64(fields, b"index_pos")
        conn_count = _u32(fields, b"conn_count")
        chunk_count = _u32(fields, b"chunk_count")
        if index_pos == 0:
            raise LogFormatError(f"{self.path.name}: bag is not indexed (recording interrupted?"
                                 " 'rosbag reindex' repairs it)")
        if not len(MAGIC) < index_pos <= self._size:
            raise _Bad("index position outside the file")
        lim = limits.current()
        limits.check("connections declared by the bag header", conn_count, lim.table_rows,
                     "table_rows", nbytes=False)
        limits.check("chunks declared by the bag header", chunk_count, lim.table_rows,
                     "table_rows", nbytes=False)
        pos = index_pos
        for _ in range(conn_count):
            f, dpos, dlen = self._record(pos)
            if f.get(b"op") != bytes([_OP_CONN]):
                raise _Bad("expected a connection record in the index")
            cid = _u32(f, b"conn")
            info = _fields(self._read(dpos, dlen))
            self.conns[cid] = _Conn(cid, _text(f.get(b"topic") or info.get(b"topic")),
                                    normalize_msgtype(_text(info.get(b"type"))),
                                    _text(info.get(b"message_definition")))
            pos = dpos + dlen
        by_pos: dict[int, _ChunkRef] = {}  # repeated chunk infos: each chunk once
        for _ in range(chunk_count):
            f, dpos, dlen = self._record(pos)
            if f.get(b"op") != bytes([_OP_CHUNK_INFO]):
                raise _Bad("expected a chunk info record in the index")
            if _u32(f, b"ver") != 1:
                raise _Bad("unsupported chunk info version")
            t0, t1 = _u64(f, b"start_time"), _u64(f, b"end_time")
            cpos = _u64(f, b"chunk_pos")
            if not len(MAGIC) < cpos < index_pos:
                raise _Bad("chunk info points outside the data section")
            by_pos.setdefault(cpos, _ChunkRef(cpos, _time(t0), _time(t1)))
            pos = dpos + dlen
        self.chunks = sorted(by_pos.values(), key=lambda c: c.pos)
        entries = 0
        for i, chunk in enumerate(self.chunks):
            self._chunk_index(chunk)
            nxt = self.chunks[i + 1].pos if i + 1 < len(self.chunks) else index_pos
            if chunk.data_pos + chunk.data_len > nxt:
                raise _Bad("chunks overlap")
            entries += sum(int(t.shape[0]) for t, _ in chunk.index.values())
            limits.check("messages indexed by the bag", entries, lim.index_entries,
                         "index_entries", nbytes=False)
        self.chunks.sort(key=lambda c: (c.start, c.pos))

    def _chunk_index(self, chunk: _ChunkRef) -> None:
        f, dpos, dlen = self._record(chunk.pos)
        if f.get(b"op") != bytes([_OP_CHUNK]):
            raise _Bad("chunk info does not point at a chunk")
        chunk.compression = _text(f.get(b"compression"))
        chunk.size = _u32(f, b"size")
        chunk.data_pos, chunk.data_len = dpos, dlen
        pos = dpos + dlen
        while pos < self._size:
            hlen = int.from_bytes(self._read(pos, 4), "little")
            head = _fields(self._read(pos + 4, hlen))
            if head.get(b"op") != bytes([_OP_INDEX]):
                break
            _, ipos, ilen = self._record(pos)
            if _u32(head, b"ver") != 1:
                raise _Bad("unsupported index data version")
            cid, count = _u32(head, b"conn"), _u32(head, b"count")
            if ilen != count * 12:
                raise _Bad("index data of the wrong size")
            if count > chunk.size // 8:  # a message data record takes at least 8 bytes
                raise _Bad("index data lists more messages than its chunk can hold")
            entries = np.frombuffer(self._read(ipos, ilen), dtype=_INDEX_ENTRY)
            times = entries["sec"].astype(np.int64) * 1_000_000_000 + entries["nsec"]
            offs = entries["offset"].astype(np.int64)
            if cid in chunk.index:
                t_old, o_old = chunk.index[cid]
                times, offs = np.concatenate([t_old, times]), np.concatenate([o_old, offs])
            chunk.index[cid] = (times, offs)
            pos = ipos + ilen

    def _chunk_data(self, chunk: _ChunkRef) -> np.ndarray:
        what = f"a chunk of {chunk.size} uncompressed bytes"
        limits.check(what, chunk.size, limits.current().unit_bytes, "unit_bytes")
        raw = self._read(chunk.data_pos, chunk.data_len)
        if chunk.compression == "none":
            out = raw
        elif chunk.compression == "lz4":
            out = compression.lz4_exact(raw, chunk.size, what)
        elif chunk.compression == "bz2":
            out = compression.bz2_exact(raw, chunk.size, what)
        else:
            raise _Bad(f"unsupported chunk compression {chunk.compression!r}")
        if len(out) != chunk.size:
            raise _Bad("chunk decompressed to the wrong size")
        return np.frombuffer(out, dtype=np.uint8)

    # -- public ------------------------------------------------------------------------------
    @guarded
    def topics(self) -> list[TopicInfo]:
        if self._topics is None:
            acc: dict[str, list[Any]] = {}
            for c in self.conns.values():
                acc.setdefault(c.topic, [c.msgtype, 0, None, None])
            for chunk in self.chunks:  # one pass over the index: linear, not conns x chunks
                for cid, (times, _) in chunk.index.items():
                    conn = self.conns.get(cid)
                    if conn is None or not times.shape[0]:
                        continue
                    a = acc[conn.topic]
                    a[1] += int(times.shape[0])
                    lo, hi = int(times.min()), int(times.max())
                    a[2] = lo if a[2] is None else min(a[2], lo)
                    a[3] = hi if a[3] is None else max(a[3], hi)
            self._topics = sorted((TopicInfo(k, *v) for k, v in acc.items()),
                                  key=lambda i: i.topic)
        return list(self._topics)

    def _conns_of(self, topic: str) -> list[_Conn]:
        return topic_connections(self.path, topic, self.conns.values())

    def _source(self, topic: str) -> tuple[str, list[_Conn]]:
        conns = self._conns_of(topic)
        return conns[0].msgtype, conns

    def _batches(
        self, source: list[_Conn], start_ns: int | None, end_ns: int | None,
    ) -> tuple[None, Generator[Batch, None, None]]:
        return None, self._chunk_batches(source, start_ns, end_ns)

    def _chunk_batches(
        self, conns: list[_Conn], start_ns: int | None, end_ns: int | None,
    ) -> Generator[Batch, None, None]:
        ids = sorted(c.id for c in conns)
        for chunk in self.chunks:
            if start_ns is not None and chunk.end < start_ns:
                continue
            if end_ns is not None and chunk.start >= end_ns:
                continue
            buf = None
            for cid in ids:
                entry = chunk.index.get(cid)
                if entry is None or entry[0].shape[0] == 0:
                    continue
                times, offs = entry
                sel = np.ones(times.shape[0], dtype=bool)
                if start_ns is not None:
                    sel &= times >= start_ns
                if end_ns is not None:
                    sel &= times < end_ns
                if not sel.any():
                    continue
                if buf is None:
                    buf = self._chunk_data(chunk)
                yield (times[sel], self._locate(buf, offs[sel], cid),
                       self._deserializer(conns[0]))

    @staticmethod
    def _locate(buf: np.ndarray, offs: np.ndarray, cid: int) -> Payloads:
        size = buf.shape[0]
        if np.any(offs + 4 > size):
            raise _Bad("index points outside its chunk")
        hlen = gather_rows(buf, offs, 4).view("<u4")[:, 0].astype(np.int64)
        dlen_at = offs + 4 + hlen
        if np.any(dlen_at + 4 > size):
            raise _Bad("message record runs past its chunk")
        dlen = gather_rows(buf, dlen_at, 4).view("<u4")[:, 0].astype(np.int64)
        start = dlen_at + 4
        if np.any(start + dlen > size):
            raise _Bad("message data runs past its chunk")
        _check_headers(buf, offs, hlen, cid)
        return Payloads(payload_matrix(buf, start, dlen), dlen)

    def _deserializer(self, conn: _Conn):
        state: dict[str, Any] = {}

        def call(raw: bytes) -> Any:
            if "f" not in state:
                state["f"] = deserializer(conn.msgtype, conn.msgdef or None, ros1=True)
            return state["f"](raw)

        return call

    @guarded
    def metadata(self) -> dict[str, dict[str, str]]:
        if not any(c.topic == METADATA_TOPIC and c.msgtype == "std_msgs/msg/String"
                   for c in self.conns.values()):
            return {}
        strings = self.read_strings(METADATA_TOPIC)
        return metadata_from_json(strings[0][1]) if strings else {}


def _check_headers(buf: np.ndarray, offs: np.ndarray, hlen: np.ndarray, cid: int) -> None:
    """Check that the indexed records are message data records of connection ``cid``.

    The first record's header is parsed in full; the others must share its length and carry
    ``op`` and ``conn`` at the same places (vectorised). Records with other header lengths are
    parsed one by one.
    """
    first = _fields(gather_rows(buf, offs[:1] + 4, int(hlen[0]))[0].tobytes())
    if first.get(b"op") != bytes([_OP_MSG]) or _u32(first, b"conn") != cid:
        raise _Bad("index does not point at message data records of its connection")
    same = hlen == hlen[0]
    if same.all():
        heads = gather_rows(buf, offs + 4, int(hlen[0]))
        row = heads[0].tobytes()
        for token in (b"op=" + bytes([_OP_MSG]), b"conn=" + cid.to_bytes(4, "little")):
            at = row.find(token)
            want = np.frombuffer(token, dtype=np.uint8)
            if at < 0 or np.any(heads[:, at : at + len(token)] != want):
                raise _Bad("index does not point at message data records of its connection")
        return
    for o, h in zip(offs[~same].tolist(), hlen[~same].tolist(), strict=True):
        f = _fields(buf[o + 4 : o + 4 + h].tobytes())
        if f.get(b"op") != bytes([_OP_MSG]) or _u32(f, b"conn") != cid:
            raise _Bad("index does not point at message data records of its connection")


def _time(packed: int) -> int:
    """A ROS 1 ``time`` field (uint32 sec, uint32 nsec, little-endian u64) -> ns."""
    return (packed & 0xFFFFFFFF) * 1_000_000_000 + (packed >> 32)
