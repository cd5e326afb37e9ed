"""Crazyflie uSD deck logs for tests: a writer and a decoder, both written with ``struct``.

They follow the layout of Bitcraze's firmware deck driver (``0xBC``, u16 version, u16 number of
block types; per block u16 id, NUL-terminated name, u16 variable count, NUL-terminated
``name(T)`` per variable; records u16 id, u32 ms (v1) or u64 us (v2) timestamp, packed values;
u32 zlib CRC-32 of everything before it). Neither uses ilctool's reader, so tests can check the
reader against them.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["Block", "Record", "usd_log", "decode_usd", "STRUCT_CODES", "FIXED_ID"]

#: Type characters: they are ``struct`` format codes too.
STRUCT_CODES = "BbHhIife"
#: Id of the fixed-frequency block.
FIXED_ID = 0xFFFF


@dataclass(frozen=True)
class Block:
    """A block type: id, name and ``(variable name, type character)`` pairs."""

    block_id: int
    name: str
    variables: tuple[tuple[str, str], ...]

    @property
    def fmt(self) -> str:
        return "<" + "".join(t for _, t in self.variables)


@dataclass(frozen=True)
class Record:
    """One record: block id, timestamp (ms in v1, us in v2) and the values in declared order."""

    block_id: int
    stamp: int
    values: tuple[float | int, ...]


def header_bytes(blocks: Sequence[Block], version: int = 2) -> bytes:
    """The header of a log holding ``blocks``."""
    out = bytearray(b"\xbc" + struct.pack("<HH", version, len(blocks)))
    for b in blocks:
        out += struct.pack("<H", b.block_id) + b.name.encode() + b"\0"
        out += struct.pack("<H", len(b.variables))
        for name, typ in b.variables:
            out += f"{name}({typ})".encode() + b"\0"
    return bytes(out)


def record_bytes(block: Block, record: Record, version: int = 2) -> bytes:
    """One record of ``block``."""
    stamp = struct.pack("<HI" if version == 1 else "<HQ", record.block_id, record.stamp)
    return stamp + struct.pack(block.fmt, *record.values)


def usd_log(blocks: Sequence[Block], records: Sequence[Record], version: int = 2,
            crc: bool = True) -> bytes:
    """The bytes of a uSD deck log; ``crc=False`` leaves the CRC off (a log never closed)."""
    by_id = {b.block_id: b for b in blocks}
    body = header_bytes(blocks, version) + b"".join(
        record_bytes(by_id[r.block_id], r, version) for r in records)
    return body + struct.pack("<I", zlib.crc32(body)) if crc else body


def decode_usd(data: bytes) -> tuple[int, list[Block], list[Record]]:
    """``(version, blocks, records)`` of a closed log, walked record by record with ``struct``.

    Raises ``ValueError`` on a bad magic, CRC or record (the tests' files are valid).
    """
    if data[0] != 0xBC:
        raise ValueError("magic")
    if zlib.crc32(data[:-4]) != struct.unpack("<I", data[-4:])[0]:
        raise ValueError("crc")
    version, count = struct.unpack_from("<HH", data, 1)
    pos = 5
    blocks = []
    for _ in range(count):
        (block_id,) = struct.unpack_from("<H", data, pos)
        end = data.index(b"\0", pos + 2)
        name = data[pos + 2 : end].decode()
        (nvars,) = struct.unpack_from("<H", data, end + 1)
        pos = end + 3
        variables = []
        for _ in range(nvars):
            end = data.index(b"\0", pos)
            text = data[pos:end].decode()
            variables.append((text[:-3], text[-2]))
            pos = end + 1
        blocks.append(Block(block_id, name, tuple(variables)))
    by_id = {b.block_id: b for b in blocks}
    head = "<HI" if version == 1 else "<HQ"
    head_size = struct.calcsize(head)
    records = []
    while pos < len(data) - 4:
        block_id, stamp = struct.unpack_from(head, data, pos)
        block = by_id[block_id]
        values = struct.unpack_from(block.fmt, data, pos + head_size)
        records.append(Record(block_id, stamp, values))
        pos += head_size + struct.calcsize(block.fmt)
    if pos != len(data) - 4:
        raise ValueError("a record runs into the CRC")
    return version, blocks, records
