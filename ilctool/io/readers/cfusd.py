"""Crazyflie micro-SD card deck logs (Bitcraze's ``usddeck`` binary format, versions 1 and 2).

The uSD deck of a Crazyflie writes one file per logging session (``log00``, ``log01``, ...; no
suffix: the format is detected from its first bytes, ``0xBC`` and the version). Layout, all
little-endian, as the firmware's deck driver writes it:

- ``0xBC``, u16 version (1 or 2), u16 number of block types;
- per block type: u16 id (``0xFFFF``: the fixed-frequency block, named ``fixedFrequency``; any
  other: an event trigger), its NUL-terminated name, u16 number of variables, then per variable
  a NUL-terminated ``name(T)``: an event's own payload variables first (bare names, ``x(f)``),
  then the log variables (``group.name(T)``, ``stateEstimateZ.x(h)``); ``T`` is one of
  ``B b H h I i f e`` (u8, i8, u16, i16, u32, i32, float32, float16);
- records, one after another: u16 block id, the on-board timestamp (version 1: u32 ms,
  version 2: u64 us), then the variables packed in declared order (no padding);
- a u32 CRC-32 (zlib's, over every byte before it), written when logging stops cleanly.

Topics
------
Each log group of the fixed-frequency block is a topic named after the group, its variables
the fields (``stateEstimateZ``: ``x, y, z, vx, ...``). An event block ``E`` is the topic ``E``
(its payload variables, and any variable without a group) and one topic ``E/G`` per log group
``G`` it records. Names that clash, a variable listed twice, or two blocks of one id or name are
a :class:`~ilctool.errors.LogFormatError`. Blocks without records are not listed. The message
type is ``cfusd/<block name>``.

Time: the record timestamp (the on-board clock: ms since boot in version 1, us in version 2;
Bitcraze's decoder calls it ``timestamp``, in ms) is both the log time and the sample stamp, in
ns. Every topic of one block shares its timestamps; all blocks share one clock.

Units: the fixed-point groups the firmware compresses to int16 (:data:`SCALED`:
``stateEstimateZ`` and ``ctrltargetZ`` positions in mm, velocities mm/s, accelerations
mm/s^2, ``stateEstimateZ`` angular rates mrad/s) are returned in SI (m, m/s, m/s^2, rad/s).
Every other variable is returned as logged (the Crazyflie logs SI floats: ``stateEstimate.x``
in m), as float64. The frame is the Crazyflie's world frame (z up): no conversion.

Integrity
---------
The firmware writes the CRC only when logging stops (``usd.logging`` set to 0, or a clean
shutdown); Bitcraze's decoder prints a warning when it does not match and decodes anyway. This
reader refuses such a file (format ``cfusd``): a CRC mismatch means the file is truncated, was
not closed (power lost while logging) or is corrupt, and a learning step computed from it would
fly its damage. A file whose CRC matches must also walk exactly: every record of a declared
block, the last ending where the CRC begins. Format ``cfusd-unclosed`` (``--format
cfusd-unclosed``) reads a log that was not closed: when the CRC does not match it returns the
complete records up to the first undeclared block id or the end of the file (a cut final record
is dropped) and says so in its metadata record ``cfusd`` (``crc``, ``dropped_bytes``).

Bounds (:mod:`ilctool.io.limits`): the file is read whole, at most ``parsed_bytes``; the header's
declared counts are checked against the bytes present and, summed over the blocks, against
``table_rows``, before any loop; a name is at most :data:`MAX_NAME_BYTES`. The record walk
jumps over runs of records of one block in vectorised steps, so its Python work grows with the
number of block changes, not of records (a fixed-frequency log is one run: 0.4 M records in
about 0.05 s; alternating blocks cost about 1.5 us a record); each block is then decoded in one
numpy gather.
"""

from __future__ import annotations

import re
import struct
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import ClassVar, TypeVar

import numpy as np

from ilctool.errors import LogFormatError
from ilctool.io import limits
from ilctool.io.readers.base import (
    LogReader,
    Stamp,
    check_stamp,
    finish_signal,
    guarded,
    missing_topic,
)
from ilctool.io.signals import Signal, TopicInfo

__all__ = ["CfusdReader", "CfusdUnclosedReader", "FIXED_FREQUENCY_ID", "MAGIC", "MAX_NAME_BYTES",
           "SCALED", "TYPE_CODES"]

#: The first byte of every uSD deck log.
MAGIC = 0xBC
#: Block id of the fixed-frequency block.
FIXED_FREQUENCY_ID = 0xFFFF
#: Longest block or variable name accepted, bytes (firmware names are a few tens of bytes).
MAX_NAME_BYTES = 1024
#: Variable type character -> numpy dtype (little-endian).
TYPE_CODES: Mapping[str, str] = {"B": "u1", "b": "i1", "H": "<u2", "h": "<i2", "I": "<u4",
                                 "i": "<i4", "f": "<f4", "e": "<f2"}
#: Timestamp dtype and ns per unit, by version.
_STAMPS: Mapping[int, tuple[str, int]] = {1: ("<u4", 1_000_000), 2: ("<u8", 1_000)}

_MM = ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
#: group -> {variable: divisor to SI} of the int16 fixed-point groups (mm, mm/s, mm/s^2,
#: mrad/s: 1000).
SCALED: Mapping[str, Mapping[str, float]] = {
    "stateEstimateZ": {**dict.fromkeys(_MM, 1000.0),
                       **dict.fromkeys(("rateRoll", "ratePitch", "rateYaw"), 1000.0)},
    "ctrltargetZ": dict.fromkeys(_MM, 1000.0),
}

_T = TypeVar("_T", int, str)
#: A name: printable ASCII without spaces, at least one character.
_PRINTABLE = re.compile(rb"[\x21-\x7e]+")
_VARIABLE = re.compile(r"^(?P<name>[^()]+)\((?P<type>[BbHhIife])\)$")
#: Fewest header bytes a block type takes (id, a one-character name and its NUL, the count),
#: and a variable (``x(f)`` and its NUL).
_MIN_BLOCK_BYTES = 6
_MIN_VARIABLE_BYTES = 5


@dataclass(frozen=True)
class _Block:
    """One block type of the header: id, name, variables ``(name, type character)``."""

    block_id: int
    name: str
    variables: tuple[tuple[str, str], ...]

    def record_dtype(self, stamp_dtype: str) -> np.dtype:
        """The packed record layout: ``id``, ``t``, then ``v0, v1, ...`` in declared order."""
        return np.dtype([("id", "<u2"), ("t", stamp_dtype)]
                        + [(f"v{i}", TYPE_CODES[t]) for i, (_, t) in enumerate(self.variables)])


@dataclass(frozen=True)
class _Topic:
    """A topic: its block, the variables' indices in the block, field names, SI divisors."""

    block: int
    msgtype: str
    columns: tuple[int, ...]
    fields: tuple[str, ...]
    scale: tuple[float, ...]


@dataclass
class _Walk:
    """Records found by the walk: per block id its runs ``(start, count)``; where it stopped."""

    runs: dict[int, list[tuple[int, int]]] = field(default_factory=dict)
    stop: int = 0
    bad_id: int | None = None


def _cstring(buf: bytes, pos: int, fail: str, what: str) -> tuple[str, int]:
    """The NUL-terminated ASCII name at ``pos`` and the position after its NUL."""
    end = buf.find(b"\0", pos, pos + MAX_NAME_BYTES + 1)
    if end < 0:
        if len(buf) - pos <= MAX_NAME_BYTES:
            raise LogFormatError(f"{fail}: truncated header (a {what} is cut off)")
        raise LogFormatError(f"{fail}: a {what} at byte {pos} is longer than {MAX_NAME_BYTES} "
                             "bytes")
    raw = buf[pos:end]
    if _PRINTABLE.fullmatch(raw) is None:
        raise LogFormatError(f"{fail}: the {what} at byte {pos} is not a printable ASCII name "
                             f"({raw[:20]!r})")
    return raw.decode("ascii"), end + 1


def _u16(buf: bytes, pos: int, fail: str, what: str) -> int:
    if pos + 2 > len(buf):
        raise LogFormatError(f"{fail}: truncated header (the {what} is cut off)")
    return int(struct.unpack_from("<H", buf, pos)[0])


def _first_repeat(values: Sequence[_T]) -> _T | None:
    """The first value of ``values`` that an earlier one equals, or ``None``."""
    seen: set[_T] = set()
    for v in values:
        if v in seen:
            return v
        seen.add(v)
    return None


def _parse_header(buf: bytes, fail: str) -> tuple[int, tuple[_Block, ...], int]:
    """``(version, blocks, header size in bytes)`` of a uSD deck log (module docstring)."""
    if buf[0] != MAGIC:
        raise LogFormatError(f"{fail}: not a Crazyflie uSD deck log (starts with {buf[:8]!r})")
    version = _u16(buf, 1, fail, "version")
    if version not in _STAMPS:
        raise LogFormatError(f"{fail}: unsupported uSD deck log version {version} "
                             f"(supported: {', '.join(map(str, _STAMPS))})")
    count = _u16(buf, 3, fail, "number of block types")
    if count == 0:
        raise LogFormatError(f"{fail}: the header declares no block types")
    pos = 5
    if pos + count * _MIN_BLOCK_BYTES > len(buf):
        raise LogFormatError(f"{fail}: truncated header (declares {count} block types, the file "
                             f"holds at most {(len(buf) - pos) // _MIN_BLOCK_BYTES})")
    lim = limits.current()
    limits.check(f"{fail}: block types declared", count, lim.table_rows, "table_rows",
                 nbytes=False)
    blocks: list[_Block] = []
    total = 0
    for _ in range(count):
        block_id = _u16(buf, pos, fail, "block id")
        name, pos = _cstring(buf, pos + 2, fail, "block name")
        nvars = _u16(buf, pos, fail, f"variable count of block {name}")
        pos += 2
        if pos + nvars * _MIN_VARIABLE_BYTES > len(buf):
            raise LogFormatError(f"{fail}: truncated header (block {name} declares {nvars} "
                                 f"variables, the file holds at most "
                                 f"{(len(buf) - pos) // _MIN_VARIABLE_BYTES})")
        total += nvars
        limits.check(f"{fail}: variables declared", total, lim.table_rows, "table_rows",
                     nbytes=False)
        variables = []
        for _ in range(nvars):
            text, pos = _cstring(buf, pos, fail, f"variable name of block {name}")
            m = _VARIABLE.match(text)
            if m is None:
                raise LogFormatError(f"{fail}: variable {text[:60]!r} of block {name} is not "
                                     f"'name(T)' with T one of {''.join(TYPE_CODES)}")
            variables.append((m["name"], m["type"]))
        blocks.append(_Block(block_id, name, tuple(variables)))
    dup_id = _first_repeat([b.block_id for b in blocks])
    if dup_id is not None:
        raise LogFormatError(f"{fail}: two block types have the id {dup_id}")
    dup_name = _first_repeat([b.name for b in blocks])
    if dup_name is not None:
        raise LogFormatError(f"{fail}: two block types have the name {dup_name!r}")
    return version, tuple(blocks), pos


def _topics(blocks: Sequence[_Block], fail: str) -> dict[str, _Topic]:
    """Topic name -> :class:`_Topic` (naming rules: module docstring)."""
    out: dict[str, _Topic] = {}
    owner: dict[str, tuple[int, str | None]] = {}
    for k, block in enumerate(blocks):
        fixed = block.block_id == FIXED_FREQUENCY_ID
        groups: dict[str | None, list[tuple[int, str, float]]] = {}
        for i, (name, _) in enumerate(block.variables):
            prefix, dot, rest = name.partition(".")
            key, fld = (prefix, rest) if dot and prefix and rest else (None, name)
            divisor = SCALED.get(key or "", {}).get(fld, 1.0)
            groups.setdefault(key, []).append((i, fld, divisor))
        for group, cols in groups.items():
            topic = block.name if group is None else (group if fixed else f"{block.name}/{group}")
            if topic in owner:
                raise LogFormatError(f"{fail}: topic name {topic!r} is given by two blocks or "
                                     "groups")
            owner[topic] = (k, group)
            names = [c[1] for c in cols]
            dup = _first_repeat(names)
            if dup is not None:
                raise LogFormatError(f"{fail}: block {block.name} lists variable "
                                     f"{dup if group is None else group + '.' + dup} twice")
            out[topic] = _Topic(k, f"cfusd/{block.name}", tuple(c[0] for c in cols),
                                tuple(names), tuple(c[2] for c in cols))
    return out


def _ids_at(u8: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """The u16 block ids at byte offsets ``starts``."""
    return u8[starts].astype(np.uint16) | (u8[starts + 1].astype(np.uint16) << 8)


def _run_length(u8: np.ndarray, pos: int, end: int, size: int, block_id: int, done: int) -> int:
    """How many records of ``size`` bytes starting at ``pos`` follow one another with the id
    ``block_id`` before ``end``, the first ``done`` known to: probed in growing vectorised
    steps."""
    most = (end - pos) // size
    step = 256
    while done < most:
        hi = min(most, done + step)
        starts = pos + size * np.arange(done, hi, dtype=np.int64)
        other = np.flatnonzero(_ids_at(u8, starts) != block_id)
        if other.size:
            return done + int(other[0])
        done, step = hi, step * 4
    return most


#: Records of one block the walk counts one by one before it probes the rest of a run in
#: vectorised steps.
_SHORT_RUN = 16


def _walk(buf: bytes, u8: np.ndarray, pos: int, end: int, sizes: Mapping[int, int]) -> _Walk:
    """Follow the records from ``pos`` to ``end``: stop at ``end``, at a record cut by ``end``,
    or at an undeclared block id (``bad_id``)."""
    walk = _Walk(runs={k: [] for k in sizes})
    runs = walk.runs
    size_of = [0] * 0x10000  # block id -> record size, 0: undeclared (faster than a dict)
    for block_id, size in sizes.items():
        size_of[block_id] = size
    while end - pos >= 2:
        block_id = buf[pos] | (buf[pos + 1] << 8)
        size = size_of[block_id]
        if not size:
            walk.bad_id = block_id
            break
        nxt = pos + size
        if nxt > end:
            break
        count = 1
        while (count < _SHORT_RUN and nxt + size <= end
               and buf[nxt] | (buf[nxt + 1] << 8) == block_id):
            count += 1
            nxt += size
        if count == _SHORT_RUN:
            count = _run_length(u8, pos, end, size, block_id, count)
            nxt = pos + count * size
        runs[block_id].append((pos, count))
        pos = nxt
    walk.stop = pos
    return walk


def _gather(buf: bytes, u8: np.ndarray, runs: Sequence[tuple[int, int]],
            dtype: np.dtype) -> np.ndarray:
    """The records of one block (its runs ``(start, count)``) as a structured array."""
    if len(runs) == 1:
        start, count = runs[0]
        return np.frombuffer(buf, dtype=dtype, count=count, offset=start)
    size = dtype.itemsize
    first = np.array([r[0] for r in runs], dtype=np.int64)
    counts = np.array([r[1] for r in runs], dtype=np.int64)
    before = np.concatenate(([0], np.cumsum(counts)[:-1]))
    starts = np.repeat(first - size * before, counts) + size * np.arange(int(counts.sum()),
                                                                         dtype=np.int64)
    rows = np.lib.stride_tricks.sliding_window_view(u8, size)[starts]
    return np.ascontiguousarray(rows).view(dtype).reshape(-1)


class CfusdReader(LogReader):
    """An open Crazyflie uSD deck log (format: module docstring), decoded when opened."""

    format = "cfusd"
    #: Refuse a file whose CRC does not match (``cfusd``); else read its complete records.
    require_crc: ClassVar[bool] = True

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)
        self._records: dict[int, np.ndarray] = {}
        self._t_ns: dict[int, np.ndarray] = {}
        self._meta: dict[str, str] = {}
        self._load()

    @guarded
    def _load(self) -> None:
        name = self.path.name
        if not self.path.is_file():
            raise LogFormatError(f"{name}: no such file" if not self.path.exists()
                                 else f"{name}: not a file")
        size = self.path.stat().st_size
        if size == 0:
            raise LogFormatError(f"{name}: empty file")
        limits.check(f"{name}: the uSD deck log (read whole)", size,
                     limits.current().parsed_bytes, "parsed_bytes")
        buf = self.path.read_bytes()
        version, blocks, header_end = _parse_header(buf, name)
        self._blocks = blocks
        self._topic_map = _topics(blocks, name)
        stamp_dtype, ns_per_unit = _STAMPS[version]
        dtypes = {b.block_id: b.record_dtype(stamp_dtype) for b in blocks}
        sizes = {k: d.itemsize for k, d in dtypes.items()}
        u8 = np.frombuffer(buf, dtype=np.uint8)
        crc_ok = (len(buf) >= header_end + 4
                  and zlib.crc32(memoryview(buf)[:-4]) == struct.unpack_from("<I", buf,
                                                                             len(buf) - 4)[0])
        if crc_ok:
            walk = _walk(buf, u8, header_end, len(buf) - 4, sizes)
            if walk.bad_id is not None or walk.stop != len(buf) - 4:
                what = (f"block id {walk.bad_id:#06x} is not declared" if walk.bad_id is not None
                        else "a record runs into the CRC")
                raise LogFormatError(f"{name}: corrupt uSD deck log: at byte {walk.stop} {what}")
        elif self.require_crc:
            raise LogFormatError(
                f"{name}: the CRC-32 at the end of the uSD deck log does not match: truncated, "
                "not closed (logging stopped by power loss?) or corrupt; --format "
                "cfusd-unclosed reads the complete records of a log that was not closed")
        else:
            walk = _walk(buf, u8, header_end, len(buf), sizes)
        self._meta = {"version": str(version), "crc": "ok" if crc_ok else "mismatch",
                      "records": str(sum(c for runs in walk.runs.values() for _, c in runs))}
        if not crc_ok:
            self._meta["dropped_bytes"] = str(len(buf) - walk.stop)
        limit_ns = np.iinfo(np.int64).max // ns_per_unit
        for block_id, runs in walk.runs.items():
            if not runs:
                continue
            rec = _gather(buf, u8, runs, dtypes[block_id])
            if int(rec["t"].max()) > limit_ns:
                raise LogFormatError(f"{name}: a timestamp of block {block_id:#06x} is out of "
                                     "range")
            self._records[block_id] = rec
            self._t_ns[block_id] = rec["t"].astype(np.int64) * ns_per_unit
        if not self._records:
            raise LogFormatError(f"{name}: the uSD deck log holds no records (only its header)")

    def _present(self) -> dict[str, _Topic]:
        """The topics whose block has records."""
        ids = {k: b.block_id for k, b in enumerate(self._blocks)}
        return {t: spec for t, spec in self._topic_map.items() if ids[spec.block] in self._records}

    # -- interface -------------------------------------------------------------------------
    def topics(self) -> list[TopicInfo]:
        out = []
        for topic, spec in self._present().items():
            t = self._t_ns[self._blocks[spec.block].block_id]
            out.append(TopicInfo(topic, spec.msgtype, int(t.size), int(t.min()), int(t.max())))
        return sorted(out, key=lambda i: i.topic)

    def metadata(self) -> dict[str, dict[str, str]]:
        return {"cfusd": dict(self._meta)}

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
        present = self._present()
        spec = present.get(topic)
        if spec is None:
            raise missing_topic(self.path, topic, list(present))
        block_id = self._blocks[spec.block].block_id
        rec = self._records[block_id]
        t_ns = self._t_ns[block_id]
        values = np.empty((t_ns.size, len(spec.columns)), dtype=np.float64)
        for j, (col, divisor) in enumerate(zip(spec.columns, spec.scale, strict=True)):
            values[:, j] = rec[f"v{col}"]
            if divisor != 1.0:
                values[:, j] /= divisor
        return finish_signal(topic, spec.msgtype, spec.fields, t_ns, None, values, stamp=stamp,
                             start_ns=start_ns, end_ns=end_ns)

    def close(self) -> None:
        self._records = {}
        self._t_ns = {}


class CfusdUnclosedReader(CfusdReader):
    """A uSD deck log that may not have been closed: format ``cfusd-unclosed`` (module doc)."""

    format = "cfusd-unclosed"
    require_crc = False
