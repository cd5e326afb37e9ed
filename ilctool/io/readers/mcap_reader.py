"""MCAP logs with ROS 2 (CDR) messages, read through the summary and decoded vectorised.

Indexed files (a summary with chunk indexes: what ``ros2 bag record``, the mcap writers and
:mod:`ilctool.io.writers` produce) are read without scanning: the summary gives the schemas,
channels, statistics, metadata indexes and chunk indexes; :meth:`McapReader.read` visits only the
chunks that hold the topic inside the time window, reads the topic's message index record after
each chunk, decompresses that chunk alone (bounded memory), locates the message records through
the index with numpy, and decodes all payloads of the chunk at once
(:mod:`ilctool.io.ros.decode`). Files without a summary or chunk indexes are scanned once on
open, record by record (bounded memory whatever the file's size: a 1 MiB window, one chunk of
at most ``unit_bytes``, the index), to build the same index in memory; attachments and other
records are skipped unread.

Every problem (bad magic, missing footer, offsets outside the file, CRC mismatch, payloads that
do not decode) ends as a :class:`~ilctool.errors.LogFormatError` naming the file.
"""

from __future__ import annotations

import array
import os
import struct
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import LogFormatError
from ilctool.io import compression as compression_
from ilctool.io import limits
from ilctool.io.readers.base import Batch, BatchedReader, guarded, topic_connections
from ilctool.io.readers.mcap_records import (
    CHANNEL,
    CHUNK,
    CHUNK_INDEX,
    DATA_END,
    FOOTER,
    HEADER,
    MESSAGE,
    MESSAGE_INDEX,
    METADATA,
    METADATA_INDEX,
    MIN_CHUNK,
    SCAN_WINDOW,
    SCHEMA,
    STATISTICS,
    Bad,
    Buf,
    Channel,
    Chunk,
    read_channel,
    read_chunk,
    read_schema,
)
from ilctool.io.ros.definitions import normalize_msgtype
from ilctool.io.ros.fallback import deserializer
from ilctool.io.ros.payloads import Payloads, gather_rows, payload_matrix
from ilctool.io.signals import TopicInfo

__all__ = ["McapReader", "MAGIC"]

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_BYTES = 1 + 8 + 20
#: Channel id and log time at the start of a message record's body (sequence skipped).
_CID_TIME = struct.Struct("<H4xQ")
_MSG_HEAD = 31  # opcode, length, channel id, sequence, log time, publish time

class McapReader(BatchedReader):
    """Reader for ``.mcap`` files (ROS 2 profile, CDR messages); see the module docstring."""

    format = "mcap"
    corrupt_label = "corrupt MCAP file"
    corrupt_errors = (Bad, compression_.DecompressError)
    unreadable_label = "not a readable MCAP file"
    untyped_label = "(no schema)"

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)
        self._fh = None
        self.channels: dict[int, Channel] = {}
        self.chunks: list[Chunk] = []
        self._counts: dict[int, int] | None = None
        self._meta_offsets: list[tuple[int, int]] = []
        self._meta_records: dict[str, dict[str, str]] | None = None
        self._topics: list[TopicInfo] | None = None
        self._deserializers: dict[int, object] = {}
        try:
            self._fh = open(self.path, "rb")  # noqa: SIM115 - closed in close()
            self._size = os.fstat(self._fh.fileno()).st_size
        except OSError as err:
            raise LogFormatError(f"{self.path.name}: cannot open: {err.strerror}") from None
        self._open_or_fail()

    # -- low level ---------------------------------------------------------------------------
    def _read(self, offset: int, n: int) -> bytes:
        if offset < 0 or n < 0 or offset + n > self._size:
            raise Bad(f"offset {offset}+{n} outside the file ({self._size} bytes)")
        if self._fh is None:
            raise LogFormatError(f"{self.path.name}: reader is closed")
        data = os.pread(self._fh.fileno(), n, offset) if n else b""
        while 0 < len(data) < n:  # pread may return short reads on some systems
            more = os.pread(self._fh.fileno(), n - len(data), offset + len(data))
            if not more:
                break
            data += more
        if len(data) != n:
            raise Bad("file shorter than its index says")
        return data

    def close(self) -> None:
        fh, self._fh = self._fh, None
        if fh is not None:
            fh.close()

    # -- opening -----------------------------------------------------------------------------
    def _open(self) -> None:
        size = self._size
        if size == 0:
            raise LogFormatError(f"{self.path.name}: empty file")
        head = self._read(0, min(size, 8 + 9))
        if not head.startswith(MAGIC[: len(head)]) or len(head) < 8:
            if MAGIC.startswith(head):
                raise LogFormatError(f"{self.path.name}: truncated MCAP file ({size} bytes)")
            raise LogFormatError(f"{self.path.name}: not an MCAP file (starts with {head[:8]!r})")
        if len(head) < 17 or head[8] != HEADER:
            raise LogFormatError(f"{self.path.name}: truncated MCAP file (no header record)")
        hlen = int.from_bytes(head[9:17], "little")
        header = Buf(self._read(17, hlen))
        self.profile = header.str()
        self.library = header.str()
        self._data_start = 17 + hlen
        if size < self._data_start + _FOOTER_BYTES + 8 or self._read(size - 8, 8) != MAGIC:
            raise LogFormatError(
                f"{self.path.name}: truncated MCAP file (no footer; the recording may have been "
                "interrupted)"
            )
        foot = Buf(self._read(size - 8 - _FOOTER_BYTES, _FOOTER_BYTES))
        if foot.u8() != FOOTER or foot.u64() != 20:
            raise Bad("invalid footer record")
        summary_start = foot.u64()
        self._footer_start = size - 8 - _FOOTER_BYTES
        if summary_start and self._data_start <= summary_start <= self._footer_start:
            if self._read_summary(summary_start):
                return
        self._scan()

    def _read_summary(self, start: int) -> bool:
        """Parse the summary section; False if it lacks what indexed reading needs."""
        limits.check("the MCAP summary section", self._footer_start - start,
                     limits.current().max_memory // 8, "max_memory / 8")
        data = self._read(start, self._footer_start - start)
        buf = Buf(data)
        schemas: dict[int, tuple[str, str, str]] = {}
        channels: list[tuple[int, int, str, str]] = []
        chunks: list[Chunk] = []
        counts: dict[int, int] | None = None
        message_count = None
        while buf.pos < buf.end:
            op = buf.u8()
            length = buf.u64()
            rec = Buf(data, buf.pos, buf._need(length) + length)
            if op == SCHEMA:
                sid, schema = read_schema(rec)
                schemas[sid] = schema
            elif op == CHANNEL:
                channels.append(read_channel(rec))
            elif op == CHUNK_INDEX:
                t0, t1, off, clen = rec.u64(), rec.u64(), rec.u64(), rec.u64()
                offsets = rec.idmap()
                rec.u64()  # message index length
                comp = rec.str()
                rec.u64()  # compressed size
                usize = rec.u64()
                if off + clen > self._footer_start or off < self._data_start:
                    raise Bad("chunk index points outside the data section")
                chunks.append(Chunk(t0, t1, off, clen, comp, usize, offsets))
            elif op == STATISTICS:
                message_count = rec.u64()
                rec.u16()
                for _ in range(4):
                    rec.u32()
                rec.u64()
                rec.u64()
                counts = rec.idmap()
            elif op == METADATA_INDEX:
                off, mlen = rec.u64(), rec.u64()
                self._meta_offsets.append((off, mlen))
        if not channels or (not chunks and message_count):
            self._meta_offsets.clear()
            return False
        chunks = self._checked_chunks(chunks, start)
        for cid, sid, topic, enc in channels:
            name, senc, sdata = schemas.get(sid, ("", "", ""))
            self.channels[cid] = Channel(cid, topic, normalize_msgtype(name), enc, senc,
                                          sdata)
        self.chunks = sorted(chunks, key=lambda c: (c.start, c.offset))
        self._counts = counts
        return True

    def _checked_chunks(self, chunks: list[Chunk], summary_start: int) -> list[Chunk]:
        """Chunk indexes de-duplicated (same offset) and checked to be disjoint records whose
        message indexes lie between the chunk and the next one, so that no chunk or message
        index is read twice and their number is bounded by the size of the data section."""
        by_offset: dict[int, Chunk] = {}
        for c in chunks:
            seen = by_offset.get(c.offset)
            if seen is None:
                by_offset[c.offset] = c
            elif (seen.length, seen.uncompressed_size) != (c.length, c.uncompressed_size):
                raise Bad("two chunk indexes of one chunk disagree")
        out = sorted(by_offset.values(), key=lambda c: c.offset)
        for i, c in enumerate(out):
            nxt = out[i + 1].offset if i + 1 < len(out) else summary_start
            if c.length < MIN_CHUNK or c.offset + c.length > nxt:
                raise Bad("chunk indexes describe overlapping chunks")
            for off in c.index_offsets.values():
                if not c.offset + c.length <= off < nxt:
                    raise Bad("message index outside the space after its chunk")
        return out

    def _scan(self) -> None:
        """Build schemas, channels and message indexes by walking the data section record by
        record (bounded memory: a window, one record, the index)."""
        end = self._footer_start
        pos = self._data_start
        schemas: dict[int, tuple[str, str, str]] = {}
        chans: dict[int, tuple[int, str, str]] = {}
        meta: dict[str, dict[str, str]] = {}
        loose: dict[int, list[tuple[int, int]]] = {}
        loose_start = None
        loose_end = None
        chunks: list[Chunk] = []

        def flush_loose() -> None:
            nonlocal loose_start, loose_end, loose
            if loose_start is None:
                return
            index = {cid: (np.array([t for t, _ in v], dtype=np.int64),
                           np.array([o - loose_start for _, o in v], dtype=np.int64))
                     for cid, v in loose.items()}
            times = np.concatenate([x[0] for x in index.values()])
            chunks.append(Chunk(int(times.min()), int(times.max()), loose_start,
                                 loose_end - loose_start, "", loose_end - loose_start,
                                 memory_index=index, loose=True))
            loose, loose_start, loose_end = {}, None, None

        def visit(data: bytes, base: int, start: int, stop: int, in_chunk: Chunk | None) -> None:
            nonlocal loose_start, loose_end
            p = start
            index: dict[int, Any] = {}
            if in_chunk is not None and in_chunk.memory_index is not None:
                index = in_chunk.memory_index
            while p < stop:
                if p + 9 > stop:
                    raise Bad("record truncated")
                op = data[p]
                length = int.from_bytes(data[p + 1 : p + 9], "little")
                if p + 9 + length > stop:
                    raise Bad("record truncated")
                if op == 0:
                    raise Bad(f"invalid record opcode 0x00 at byte {base + p}")
                budget[0] -= 1
                if budget[0] < 0:
                    raise limits.exceeded("records of a summary-less MCAP", lim.scan_records + 1,
                                          lim.scan_records, "scan_records", nbytes=False)
                if op == MESSAGE and in_chunk is not None and length >= 22:
                    # the hot path of a dense chunk: channel and log time, nothing built
                    cid, t = msg_head(data, p + 9)
                    entry: Any = index.get(cid)
                    if entry is None:
                        # 8 bytes per entry (a list of ints holds ~70): made numpy after the chunk
                        entry = index[cid] = (array.array("q"), array.array("q"))
                    entry[0].append(t)
                    entry[1].append(p)
                    p += 9 + length
                    continue
                rec = Buf(data, p + 9, p + 9 + length)
                if op == SCHEMA:
                    sid, schema = read_schema(rec)
                    schemas[sid] = schema
                elif op == CHANNEL:
                    cid, sid, topic, encoding = read_channel(rec)
                    chans[cid] = (sid, topic, encoding)
                elif op == MESSAGE:
                    cid = rec.u16()
                    rec.u32()
                    t = rec.u64()
                    if in_chunk is not None:
                        assert in_chunk.memory_index is not None
                        in_chunk.memory_index.setdefault(cid, ([], []))  # type: ignore[arg-type]
                        ts, offs = in_chunk.memory_index[cid]
                        ts.append(t)  # type: ignore[attr-defined]
                        offs.append(p)  # type: ignore[attr-defined]
                    else:
                        if loose_start is None:
                            loose_start = base + p
                        loose.setdefault(cid, []).append((t, base + p))
                        loose_end = base + p + 9 + length
                elif op == CHUNK and in_chunk is None:
                    flush_loose()
                    t0, t1, comp, usize, raw = read_chunk(rec)
                    chunk = Chunk(t0, t1, base + p, 9 + length, comp, usize, memory_index={})
                    visit(raw, 0, 0, len(raw), chunk)
                    assert chunk.memory_index is not None
                    chunk.memory_index = {
                        cid: (np.asarray(v[0], dtype=np.int64), np.asarray(v[1], dtype=np.int64))
                        for cid, v in chunk.memory_index.items()
                    }
                    if chunk.memory_index:
                        chunks.append(chunk)
                elif op == METADATA and in_chunk is None:
                    name = rec.str()
                    meta[name] = rec.strmap()
                elif op in (DATA_END, FOOTER) and in_chunk is None:
                    return
                p += 9 + length

        msg_head = _CID_TIME.unpack_from
        lim = limits.current()
        # every record of a summary-less file is walked by this Python loop: scan_records
        budget = [lim.scan_records]
        window, window_at = b"", pos

        def view(at: int, n: int) -> bytes:
            """Bytes ``at..at+n`` of the file, through a window of :data:`SCAN_WINDOW`."""
            nonlocal window, window_at
            if n > SCAN_WINDOW:
                return self._read(at, n)
            if at < window_at or at + n > window_at + len(window):
                window, window_at = self._read(at, min(SCAN_WINDOW, end - at)), at
            return window[at - window_at : at - window_at + n]

        # One top-level record at a time: memory is the window, one record (a chunk is at most
        # unit_bytes) and the index being built, whatever the file's size.
        while pos < end:
            off = pos - window_at
            head = (window[off : off + 23] if 0 <= off and off + 23 <= len(window)
                    else view(pos, min(9 + 14, end - pos)))
            if len(head) < 9:
                raise Bad("record truncated")
            op = head[0]
            length = int.from_bytes(head[1:9], "little")
            if pos + 9 + length > end:
                raise Bad("record truncated")
            if op == 0:
                raise Bad(f"invalid record opcode 0x00 at byte {pos}")
            if op in (DATA_END, FOOTER):
                break
            if op == MESSAGE:  # outside chunks: index it from its head, the payload stays
                if length < 14:
                    raise Bad("record truncated")
                budget[0] -= 1
                if budget[0] < 0:
                    raise limits.exceeded("records of a summary-less MCAP", lim.scan_records + 1,
                                          lim.scan_records, "scan_records", nbytes=False)
                if loose_start is None:
                    loose_start = pos
                loose.setdefault(int.from_bytes(head[9:11], "little"), []).append(
                    (int.from_bytes(head[15:23], "little"), pos))
                loose_end = pos + 9 + length
                if loose_end - loose_start > lim.unit_bytes // 4:
                    flush_loose()  # a run read back whole by read(): keep it small
            else:
                flush_loose()  # a run holds messages only (not an attachment between them)
                if op in (SCHEMA, CHANNEL, CHUNK, METADATA):
                    limits.check("an MCAP record", 9 + length, lim.unit_bytes, "unit_bytes")
                    record = view(pos, 9 + length)
                    visit(record, pos, 0, len(record), None)
                else:  # message indexes, attachments, ...: skipped unread
                    budget[0] -= 1
                    if budget[0] < 0:
                        raise limits.exceeded("records of a summary-less MCAP",
                                              lim.scan_records + 1, lim.scan_records,
                                              "scan_records", nbytes=False)
            pos += 9 + length
        flush_loose()
        for cid, (sid, topic, enc) in chans.items():
            name, senc, sdata = schemas.get(sid, ("", "", ""))
            self.channels[cid] = Channel(cid, topic, normalize_msgtype(name), enc, senc,
                                          sdata)
        self.chunks = sorted(chunks, key=lambda c: (c.start, c.offset))
        counts: dict[int, int] = {}
        for c in self.chunks:
            assert c.memory_index is not None
            for cid, (ts, _) in c.memory_index.items():
                counts[cid] = counts.get(cid, 0) + int(ts.shape[0])
        self._counts = counts
        self._meta_records = meta

    # -- indexes -----------------------------------------------------------------------------
    def _message_index(self, chunk: Chunk, cid: int) -> tuple[np.ndarray, np.ndarray]:
        """(log times, record offsets inside the uncompressed chunk) of channel ``cid``."""
        if chunk.memory_index is not None:
            return chunk.memory_index.get(cid, (np.zeros(0, np.int64), np.zeros(0, np.int64)))
        off = chunk.index_offsets.get(cid)
        if off is None:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        head = Buf(self._read(off, 15))
        if head.u8() != MESSAGE_INDEX:
            raise Bad("message index offset does not point at a message index")
        length = head.u64()
        if head.u16() != cid or length < 6:
            raise Bad("message index of the wrong channel")
        size = head.u32()
        if size % 16 or size + 6 > length:
            raise Bad("malformed message index")
        if size // 16 > chunk.uncompressed_size // _MSG_HEAD:
            raise Bad("message index lists more messages than its chunk can hold")
        pairs = np.frombuffer(self._read(off + 15, size), dtype="<u8").reshape(-1, 2)
        if pairs.shape[0] and pairs.max() >= 2**63:
            raise Bad("message index values out of range")
        times, offs = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
        if offs.shape[0] > 1 and not np.all(offs[1:] > offs[:-1]):
            uniq, first = np.unique(offs, return_index=True)
            if uniq.shape[0] != offs.shape[0]:  # repeated entries: keep each record once
                keep = np.sort(first)
                times, offs = times[keep], offs[keep]
        return times, offs

    def _chunk_data(self, chunk: Chunk) -> np.ndarray:
        if chunk.loose:
            return np.frombuffer(self._read(chunk.offset, chunk.length), dtype=np.uint8)
        data = self._read(chunk.offset, chunk.length)
        rec = Buf(data)
        if rec.u8() != CHUNK:
            raise Bad("chunk index does not point at a chunk")
        length = rec.u64()
        if length + 9 != chunk.length:
            raise Bad("chunk length differs from its index")
        return np.frombuffer(read_chunk(rec)[4], dtype=np.uint8)

    def _channels_of(self, topic: str) -> list[Channel]:
        chans = topic_connections(self.path, topic, self.channels.values())
        for c in chans:
            if c.encoding != "cdr":
                raise LogFormatError(f"{self.path.name}: topic {topic} uses message encoding "
                                     f"{c.encoding!r}; only ROS 2 'cdr' is supported")
        return chans

    # -- public ------------------------------------------------------------------------------
    @guarded
    def topics(self) -> list[TopicInfo]:
        if self._topics is None:
            infos = []
            by_channel: dict[int, list[Chunk]] = {}  # one pass: linear in the index size
            for c in self.chunks:
                ids = c.memory_index if c.memory_index is not None else c.index_offsets
                for cid in ids:
                    by_channel.setdefault(cid, []).append(c)
            counts = self._counts
            if counts is None:
                counts = {cid: sum(int(self._message_index(c, cid)[0].shape[0]) for c in cs)
                          for cid, cs in by_channel.items()}
                self._counts = counts
            for ch in self.channels.values():
                start, end = self._span(ch.id, by_channel.get(ch.id, []))
                infos.append(TopicInfo(ch.topic, ch.msgtype, int(counts.get(ch.id, 0)), start,
                                       end))
            self._topics = sorted(infos, key=lambda i: i.topic)
        return list(self._topics)

    def _span(self, cid: int, chunks: list[Chunk]) -> tuple[int | None, int | None]:
        """First and last log time of channel ``cid`` from the message indexes of the chunks
        that can hold them (those overlapping the earliest end / latest start)."""
        if not chunks:
            return None, None
        min_end = min(c.end for c in chunks)
        max_start = max(c.start for c in chunks)
        lo = [self._message_index(c, cid)[0] for c in chunks if c.start <= min_end]
        hi = [self._message_index(c, cid)[0] for c in chunks if c.end >= max_start]
        lo = [x for x in lo if x.shape[0]]
        hi = [x for x in hi if x.shape[0]]
        if not lo or not hi:
            return None, None
        return int(min(x.min() for x in lo)), int(max(x.max() for x in hi))

    @guarded
    def metadata(self) -> dict[str, dict[str, str]]:
        if self._meta_records is None:
            records: dict[str, dict[str, str]] = {}
            for off, length in self._meta_offsets:
                rec = Buf(self._read(off, length))
                if rec.u8() != METADATA:
                    raise Bad("metadata index does not point at a metadata record")
                rec.u64()
                name = rec.str()
                records[name] = rec.strmap()
            self._meta_records = records
        return {k: dict(v) for k, v in self._meta_records.items()}

    def _plan(
        self, chans: list[Channel], start_ns: int | None, end_ns: int | None,
    ) -> list[tuple[Chunk, list[tuple[int, np.ndarray, np.ndarray]]]]:
        """The chunks to read and, per chunk, (channel, record offsets, log times) wanted."""
        ids = sorted({c.id for c in chans})
        plan: list[tuple[Chunk, list[tuple[int, np.ndarray, np.ndarray]]]] = []
        for chunk in self.chunks:
            if start_ns is not None and chunk.end < start_ns:
                continue
            if end_ns is not None and chunk.start >= end_ns:
                continue
            wanted = []
            for cid in ids:
                times, offs = self._message_index(chunk, cid)
                if times.shape[0] == 0:
                    continue
                sel = np.ones(times.shape[0], dtype=bool)
                if start_ns is not None:
                    sel &= times >= start_ns
                if end_ns is not None:
                    sel &= times < end_ns
                if sel.any():
                    wanted.append((cid, offs[sel], times[sel]))
            if wanted:
                plan.append((chunk, wanted))
        return plan

    def _payload_batches(
        self, plan: list[tuple[Chunk, list[tuple[int, np.ndarray, np.ndarray]]]],
    ) -> Iterator[tuple[np.ndarray, Payloads]]:
        """Yield (log times, payloads) per chunk and channel of ``plan``.

        Chunks are read and decompressed by a small thread pool a few chunks ahead of the
        decoding (zstd, zlib and file reads release the GIL), so memory stays bounded to a few
        chunks: at most 3 ahead, and no more than ``inflight_bytes`` of the largest of them.
        """
        if len(plan) <= 1:
            for chunk, wanted in plan:
                buf = self._chunk_data(chunk)
                for cid, offs, times in wanted:
                    yield self._locate(buf, offs, cid, times)
            return
        from concurrent.futures import ThreadPoolExecutor

        biggest = max(max(c.uncompressed_size for c, _ in plan), 1)
        ahead = max(1, min(3, limits.current().inflight_bytes // biggest))
        with ThreadPoolExecutor(max_workers=2) as pool:
            futures = [pool.submit(self._chunk_data, c) for c, _ in plan[:ahead]]
            for i, (_, wanted) in enumerate(plan):
                buf = futures[i].result()
                futures[i] = None  # type: ignore[call-overload]
                if i + ahead < len(plan):
                    futures.append(pool.submit(self._chunk_data, plan[i + ahead][0]))
                for cid, offs, times in wanted:
                    yield self._locate(buf, offs, cid, times)
                del buf

    def _locate(self, buf: np.ndarray, offs: np.ndarray, cid: int, times: np.ndarray):
        """(log times, payloads) of the message records at ``offs`` of a chunk."""
        size = buf.shape[0]
        if np.any(offs < 0) or np.any(offs + _MSG_HEAD > size):
            raise Bad("message index points outside its chunk")
        fast = self._locate_uniform(buf, offs, cid, times)
        if fast is not None:
            return fast
        head = gather_rows(buf, offs, _MSG_HEAD)

        def field(a: int, b: int, kind: str) -> np.ndarray:
            return np.ascontiguousarray(head[:, a:b]).view(kind)[:, 0]

        if np.any(head[:, 0] != MESSAGE):
            raise Bad("message index does not point at message records")
        length = field(1, 9, "<u8")
        if np.any(length < 22) or np.any(length > size):
            raise Bad("message record of impossible length")
        length = length.astype(np.int64)
        if np.any(offs + 9 + length > size):
            raise Bad("message record runs past its chunk")
        if np.any(field(9, 11, "<u2") != cid):
            raise Bad("message index points at another channel's messages")
        log_t = field(15, 23, "<u8")
        if np.any(log_t >= 2**63):
            raise Bad("message log time out of range")
        lens = length - 22
        mat = payload_matrix(buf, offs + _MSG_HEAD, lens)
        return log_t.astype(np.int64), Payloads(mat, lens)

    @staticmethod
    def _locate_uniform(buf: np.ndarray, offs: np.ndarray, cid: int, times: np.ndarray):
        """Fast path when all records have the first one's length: one row-wise gather of
        whole records, then byte-level checks of opcode, length, channel and log time (against
        the message index). ``None`` when the records differ (the general path then runs)."""
        o0 = int(offs[0])
        length = int.from_bytes(buf[o0 + 1 : o0 + 9].tobytes(), "little")
        if length < 22 or length > buf.shape[0]:
            return None
        width = 9 + length
        if np.any(offs + width > buf.shape[0]):
            return None
        rec = gather_rows(buf, offs, width)
        expect = np.empty((offs.shape[0], 23), dtype=np.uint8)
        expect[:, 0] = MESSAGE
        expect[:, 1:9] = np.frombuffer(length.to_bytes(8, "little"), dtype=np.uint8)
        expect[:, 9:11] = np.frombuffer(cid.to_bytes(2, "little"), dtype=np.uint8)
        expect[:, 11:15] = rec[:, 11:15]  # sequence: anything
        expect[:, 15:23] = times.astype("<u8").view(np.uint8).reshape(-1, 8)
        if not np.array_equal(rec[:, :23], expect):
            return None
        lens = np.full(offs.shape[0], length - 22, dtype=np.int64)
        return times.astype(np.int64), Payloads(rec[:, _MSG_HEAD:], lens)

    def _deserializer(self, ch: Channel):
        if ch.id not in self._deserializers:
            definition = ch.schema_data if ch.schema_encoding == "ros2msg" else None
            try:
                self._deserializers[ch.id] = deserializer(ch.msgtype, definition, ros1=False)
            except Exception:
                self._deserializers[ch.id] = None
        return self._deserializers[ch.id]

    def _source(self, topic: str) -> tuple[str, list[Channel]]:
        chans = self._channels_of(topic)
        return chans[0].msgtype, chans

    def _batches(
        self, source: list[Channel], start_ns: int | None, end_ns: int | None,
    ) -> tuple[int, Generator[Batch, None, None]]:
        plan = self._plan(source, start_ns, end_ns)
        capacity = sum(len(o) for _, w in plan for _, o, _ in w)
        lim = limits.current().index_entries
        limits.check(f"topic {source[0].topic}: messages to read", capacity, lim,
                     "index_entries", nbytes=False)
        return capacity, ((log_t, payloads, _lazy(self, source[0]))
                          for log_t, payloads in self._payload_batches(plan))


def _lazy(reader: McapReader, ch: Channel):
    """A deserialiser built on first use (loading rosbags only if the fallback runs)."""
    state: dict[str, object] = {}

    def call(raw: bytes):
        if "f" not in state:
            state["f"] = reader._deserializer(ch)
        f = state["f"]
        if f is None:
            raise ValueError(f"no message definition for {ch.msgtype}")
        return f(raw)  # type: ignore[operator]

    # the schema text, for ros.dispatch.decode_batch's definition-driven layouts (px4_msgs)
    definition = ch.schema_data if ch.schema_encoding == "ros2msg" else None
    call.definition = definition  # type: ignore[attr-defined]
    return call
