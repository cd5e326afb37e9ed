"""The record layer of MCAP files: opcodes, bounds-checked reads, chunk decompression.

Shared by :mod:`ilctool.io.readers.mcap_reader` (the reader) and its summary-less scan; no file
access here: every function works on bytes already read.
"""

from __future__ import annotations

import builtins
import zlib
from dataclasses import dataclass, field

import numpy as np

from ilctool.io import compression as compression_
from ilctool.io import limits

__all__ = ["Bad", "Buf", "CHANNEL", "CHUNK", "CHUNK_INDEX", "Channel", "Chunk", "DATA_END",
           "FOOTER", "HEADER", "MESSAGE", "MESSAGE_INDEX", "METADATA", "METADATA_INDEX",
           "MIN_CHUNK", "SCAN_WINDOW", "STATISTICS", "SCHEMA", "decompress_chunk",
           "read_channel", "read_chunk", "read_schema", "schema_text"]

# opcodes
HEADER, FOOTER, SCHEMA, CHANNEL, MESSAGE, CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
MESSAGE_INDEX, CHUNK_INDEX, STATISTICS, METADATA = 0x07, 0x08, 0x0B, 0x0C
METADATA_INDEX, DATA_END = 0x0D, 0x0F

#: Bytes read at a time when a summary-less file is scanned.
SCAN_WINDOW = 1 << 20
#: Smallest chunk record (opcode, length, times, sizes, CRC, empty compression, records).
MIN_CHUNK = 9 + 8 + 8 + 8 + 4 + 4 + 8


class Bad(ValueError):
    """Structural problem in the file (becomes LogFormatError)."""


class Buf:
    """Bounds-checked little-endian reads from a bytes object."""

    __slots__ = ("data", "pos", "end")

    def __init__(self, data: bytes, pos: int = 0, end: int | None = None) -> None:
        self.data = data
        self.pos = pos
        self.end = len(data) if end is None else end

    def _need(self, n: int) -> int:
        p = self.pos
        if n < 0 or p + n > self.end:
            raise Bad("record truncated")
        self.pos = p + n
        return p

    def u8(self) -> int:
        return self.data[self._need(1)]

    def u16(self) -> int:
        p = self._need(2)
        return int.from_bytes(self.data[p : p + 2], "little")

    def u32(self) -> int:
        p = self._need(4)
        return int.from_bytes(self.data[p : p + 4], "little")

    def u64(self) -> int:
        p = self._need(8)
        return int.from_bytes(self.data[p : p + 8], "little")

    def raw(self, n: int) -> bytes:
        p = self._need(n)
        return self.data[p : p + n]

    def str(self) -> str:
        try:
            return self.raw(self.u32()).decode("utf-8")
        except UnicodeDecodeError:
            raise Bad("string is not valid UTF-8") from None

    def bytes32(self) -> bytes:
        return self.raw(self.u32())

    def idmap(self) -> dict[int, int]:
        """A ``uint16 -> uint64`` map (channel id to offset or count), length-prefixed."""
        size = self.u32()
        sub = Buf(self.data, self.pos, self._need(size) + size)
        out = {}
        while sub.pos < sub.end:
            key = sub.u16()
            out[key] = sub.u64()
        return out

    def strmap(self) -> dict[builtins.str, builtins.str]:
        size = self.u32()
        sub = Buf(self.data, self.pos, self._need(size) + size)
        out: dict[builtins.str, builtins.str] = {}
        while sub.pos < sub.end:
            key = sub.str()
            out[key] = sub.str()
        return out


@dataclass
class Channel:
    id: int
    topic: str
    msgtype: str
    encoding: str
    schema_encoding: str
    schema_data: str


@dataclass
class Chunk:
    start: int
    end: int
    offset: int  # of the chunk record (indexed) or of the loose-message run (scan)
    length: int
    compression: str
    uncompressed_size: int
    index_offsets: dict[int, int] = field(default_factory=dict)  # channel -> message index
    memory_index: dict[int, tuple[np.ndarray, np.ndarray]] | None = None  # scan mode
    loose: bool = False  # a run of messages outside chunks, stored raw in the file


def decompress_chunk(data: bytes, compression: str, size: int) -> bytes:
    """A chunk's records: checked against its declared size and ``unit_bytes`` first."""
    what = f"a chunk of {size} uncompressed bytes"
    if compression == "":
        limits.check(what, size, limits.current().unit_bytes, "unit_bytes")
        out = data
    elif compression == "zstd":
        out = compression_.zstd_exact(data, size, what)
    elif compression == "lz4":
        out = compression_.lz4_exact(data, size, what)
    else:
        raise Bad(f"unsupported chunk compression {compression!r}")
    if len(out) != size:
        raise Bad(f"chunk decompressed to {len(out)} bytes, expected {size}")
    return out


def read_schema(rec: Buf) -> tuple[int, tuple[str, str, str]]:
    """The body of a Schema record: ``(id, (name, encoding, text))``, the text UTF-8."""
    sid = rec.u16()
    return sid, (rec.str(), rec.str(), schema_text(rec.bytes32()))


def read_channel(rec: Buf) -> tuple[int, int, str, str]:
    """The body of a Channel record up to its metadata: ``(id, schema id, topic, message
    encoding)``."""
    cid, sid = rec.u16(), rec.u16()
    return cid, sid, rec.str(), rec.str()


def read_chunk(rec: Buf) -> tuple[int, int, str, int, bytes]:
    """The body of a Chunk record (after opcode and length), its records decompressed.

    Returns
    -------
    (start_ns, end_ns, compression, uncompressed_size, records) : tuple
        The message time span the record declares (ns), its compression, the declared size of
        its records (bytes) and the records, checked against that size and the CRC-32 (when
        nonzero).

    Raises
    ------
    Bad
        A truncated record, an unsupported compression, a size or CRC mismatch.
    """
    start, end, size = rec.u64(), rec.u64(), rec.u64()
    crc = rec.u32()
    compression = rec.str()
    raw = decompress_chunk(rec.raw(rec.u64()), compression, size)
    if crc and zlib.crc32(raw) != crc:
        raise Bad("chunk CRC mismatch")
    return start, end, compression, size, raw




def schema_text(raw: bytes) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise Bad("schema text is not valid UTF-8") from None
