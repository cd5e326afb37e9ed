"""ArduPilot DataFlash logs (``.bin``, written on board), via pymavlink; the ground station's
MAVLink ``.tlog`` is read by :mod:`ilctool.io.readers.mavlink_tlog`.

DataFlash (:class:`DataFlashReader`)
------------------------------------
pymavlink's ``DFReader_binary`` indexes the file (its compiled ``dfindexer``: an offset per
message) and reads the ``FMT`` layouts the log declares; ilctool unpacks the messages of a
type at once from that index with pymavlink's layout (``msg_struct``, ``msg_mults``), equal to
its ``DFMessage`` values (a type without a time column goes through pymavlink message by
message). Its clock is chosen from the formats (``TimeUS`` or ``TimeMS``) instead of by its
``init_clock``, which walks every message in Python looking for GPS time.

Every message type is a topic named as logged (``PSCN``, ``CTUN``, ``GPS``; instances of one
type share it), message type ``ardupilot/<NAME>``, its numeric columns as pymavlink returns
them (the format's fixed scalings such as ``c`` = centi applied; the ``FMTU`` multipliers are
not: units as logged).
Stamps: ``TimeUS`` (or ``TimeMS``), the autopilot's boot clock, for both ``t_ns`` and
``log_time_ns``; a type without either takes the time of the message before it.

Two derived topics hold the position controller's target and the vehicle's position, NED
converted to the z-up frame with :func:`~ilctool.io.frames.ned_to_zup`, columns
``x y z vx vy vz`` (m, m/s):

================ ==================================== =============================================
topic            made of (ArduPilot version)          columns used
================ ==================================== =============================================
``PSC/target``   PSCN, PSCE, PSCD (recent Copter,     ``TPN TPE TPD`` (target position relative to
``PSC/position`` AC_AttitudeControl/LogStructure.h)   the EKF origin, m), ``TVN TVE TVD``;
                                                      ``PN PE PD``, ``VN VE VD``
``NTUN/target``  NTUN with CTUN (Copter 3.x)          ``DPosX DPosY`` (north, east of home; cm
``NTUN/position``                                     unless ``FMTU`` says m) with ``DAlt`` (m, up);
                                                      ``PosX PosY`` with ``Alt``; velocities NaN
================ ==================================== =============================================

The three PSCx messages of one controller step are logged microseconds apart (one timestamp
each) and PSCD alone in altitude-only modes: a PSCN sample is kept when a PSCE and a PSCD lie
within :data:`PAIR_TOLERANCE_NS` of it, at the PSCN time. NTUN and CTUN are logged at their
own times (both about 10 Hz): the CTUN altitude is interpolated linearly at the NTUN times
between CTUN samples at most :data:`CTUN_MAX_GAP_NS` apart.

Bounds (:mod:`ilctool.io.limits`)
---------------------------------
pymavlink holds an offset per message, a Python int in a list
(:data:`INDEX_BYTES_PER_MESSAGE`): a DataFlash file whose ``0xA3 0x95`` headers (counted at C
speed before pymavlink runs) would make that index larger than ``parsed_bytes`` is refused
(512 MiB at the default budget: about 13 million messages, a log of some 500 MB). A format whose
declared length is not what its format string packs (pymavlink then recurses from message to
message), or an unsupported format character, is a one-line :class:`LogFormatError`; so is
anything else pymavlink raises on a damaged file (its exceptions range from ``struct.error``
to ``RecursionError`` and a bare ``Exception``). pymavlink and its indexer print diagnostics
("bad header ...") on stdout/stderr, from C: they are silenced at the file-descriptor level
while it runs.
"""

from __future__ import annotations

import contextlib
import io
import os
import struct
import sys
import threading
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import IlcError, LogFormatError
from ilctool.io import limits
from ilctool.io.frames import ned_to_zup
from ilctool.io.readers.base import (
    LogReader,
    Stamp,
    check_stamp,
    describe_error,
    finish_signal,
    guarded,
    missing_topic,
)
from ilctool.io.readers.registry import read_head
from ilctool.io.signals import Signal, TopicInfo

__all__ = ["DataFlashReader", "DATAFLASH_MAGIC", "PAIR_TOLERANCE_NS", "POSITION_FIELDS",
           "CTUN_MAX_GAP_NS", "INDEX_BYTES_PER_MESSAGE"]

#: The two bytes every DataFlash message starts with.
DATAFLASH_MAGIC = b"\xa3\x95"
#: Memory pymavlink's index takes per message, bytes: a Python int offset in a list (measured
#: on pymavlink 2.4.50: 8-byte pointer plus a 32-byte int).
INDEX_BYTES_PER_MESSAGE = 40
#: Largest time between the messages combined into one derived sample, ns (5 ms).
PAIR_TOLERANCE_NS = 5_000_000
#: Largest gap between the CTUN samples an NTUN sample's altitude is interpolated from, ns.
CTUN_MAX_GAP_NS = 250_000_000
#: Columns of the derived and converted position topics (z-up, m and m/s).
POSITION_FIELDS = ("x", "y", "z", "vx", "vy", "vz")

_STRING_FORMATS = frozenset("nNZa")
#: DataFlash format character -> numpy type of the same bytes (pymavlink's FORMAT_TO_STRUCT).
_NUMPY_CODES = {"a": "S64", "b": "<i1", "B": "<u1", "g": "<f2", "h": "<i2", "H": "<u2",
                "i": "<i4", "I": "<u4", "f": "<f4", "n": "S4", "N": "S16", "Z": "S64",
                "c": "<i2", "C": "<u2", "e": "<i4", "E": "<u4", "L": "<i4", "d": "<f8",
                "M": "<i1", "q": "<i8", "Q": "<u8"}
_PSC_TOPICS = {"PSC/target": ("TP", "TV"), "PSC/position": ("P", "V")}
_NTUN_TOPICS = {"NTUN/target": ("DPosX", "DPosY", "DAlt"),
                "NTUN/position": ("PosX", "PosY", "Alt")}
_LENGTH_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}

_QUIET_LOCK = threading.RLock()


class _Discard(io.TextIOBase):
    def write(self, s: str) -> int:
        return len(s)


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """Silence pymavlink's prints, Python's and its compiled indexer's ``fprintf(stderr)``
    (file descriptors 1 and 2 point at ``/dev/null`` meanwhile; one thread at a time)."""
    with _QUIET_LOCK:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        saved: list[tuple[int, int]] = []
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            for fd in (1, 2):
                try:
                    saved.append((fd, os.dup(fd)))
                except OSError:  # no such descriptor (a daemon): nothing to silence
                    continue
                os.dup2(null, fd)
            with contextlib.redirect_stdout(_Discard()), contextlib.redirect_stderr(_Discard()):
                yield
        finally:
            for fd, old in saved:
                os.dup2(old, fd)
                os.close(old)
            os.close(null)


def _pymavlink_error(name: str, err: BaseException, what: str) -> LogFormatError:
    return LogFormatError(f"{name}: unreadable {what}: {describe_error(err)}")


def _count_headers(path: Path, size: int, cap: int) -> int:
    """Occurrences of :data:`DATAFLASH_MAGIC` in the file (C-speed, 16 MiB at a time), stopping
    once over ``cap``."""
    count, tail = 0, b""
    with path.open("rb") as fh:
        while count <= cap:
            chunk = fh.read(16 << 20)
            if not chunk:
                break
            # a header split across two chunks: the 0xA3 ending one is carried to the next
            count += (tail + chunk).count(DATAFLASH_MAGIC)
            tail = chunk[-1:] if chunk.endswith(DATAFLASH_MAGIC[:1]) else b""
    return count


def _format_problem(formats: dict[int, Any], counts: Sequence[int] | None) -> str | None:
    """What is wrong with a format pymavlink read (length vs layout), or ``None``."""
    for mtype, fmt in sorted(formats.items()):
        if counts is not None and mtype < len(counts) and counts[mtype] == 0:
            continue
        try:
            packed = struct.calcsize(fmt.msg_struct)
        except struct.error:
            return f"FMT of message {fmt.name!r} has an invalid layout {fmt.format!r}"
        if fmt.len != 3 + packed:
            return (f"FMT of message {fmt.name!r} declares a length of {fmt.len} bytes, but its "
                    f"format {fmt.format!r} packs {3 + packed}")
    return None


def _time_ns(columns: Sequence[str], rows: np.ndarray, fallback_s: np.ndarray) -> np.ndarray:
    """Boot-clock stamps of the rows: ``TimeUS`` or ``TimeMS`` when the first column, else
    pymavlink's running timestamp (s)."""
    if columns and columns[0] == "TimeUS":
        return rows[:, 0].astype(np.int64) * 1000
    if columns and columns[0] == "TimeMS":
        return rows[:, 0].astype(np.int64) * 1_000_000
    return np.round(fallback_s * 1e9).astype(np.int64)


def _interp_within(t_ref: np.ndarray, t_src: np.ndarray, v_src: np.ndarray, max_gap_ns: int,
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``v_src`` (at sorted ``t_src``) linearly interpolated at ``t_ref``, and whether each
    ``t_ref`` lies between two source samples at most ``max_gap_ns`` apart."""
    if t_src.size < 2:
        return np.full(t_ref.shape, np.nan), np.zeros(t_ref.shape, bool)
    j = np.clip(np.searchsorted(t_src, t_ref, side="right"), 1, t_src.size - 1)
    inside = (t_ref >= t_src[0]) & (t_ref <= t_src[-1])
    ok = inside & (t_src[j] - t_src[j - 1] <= max_gap_ns)
    return np.interp(t_ref.astype(np.float64), t_src.astype(np.float64), v_src), ok


def _nearest(t_ref: np.ndarray, t_other: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index into sorted ``t_other`` of the nearest stamp to each of ``t_ref``, and whether it
    lies within :data:`PAIR_TOLERANCE_NS`."""
    if t_other.size == 0:
        return np.zeros(t_ref.shape, np.int64), np.zeros(t_ref.shape, bool)
    j = np.clip(np.searchsorted(t_other, t_ref), 1, max(t_other.size - 1, 1))
    j0 = np.maximum(j - 1, 0)
    j1 = np.minimum(j, t_other.size - 1)
    pick = np.where(np.abs(t_other[j0] - t_ref) <= np.abs(t_other[j1] - t_ref), j0, j1)
    return pick, np.abs(t_other[pick] - t_ref) <= PAIR_TOLERANCE_NS


class DataFlashReader(LogReader):
    """An open ArduPilot DataFlash log (``.bin``), read through pymavlink's ``DFReader``."""

    format = "dataflash"

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)
        name = self.path.name
        head = read_head(self.path, 3)
        if not head.startswith(DATAFLASH_MAGIC[: len(head)]) or len(head) < 3:
            what = ("truncated DataFlash log" if head.startswith(DATAFLASH_MAGIC[: len(head)])
                    else f"not an ArduPilot DataFlash log (starts with {head[:8]!r})")
            raise LogFormatError(f"{name}: {what}")
        size = os.stat(self.path).st_size
        lim = limits.current()
        budget = lim.parsed_bytes // INDEX_BYTES_PER_MESSAGE
        headers = _count_headers(self.path, size, budget)
        limits.check(f"{name}: pymavlink's index of the DataFlash messages ({headers:,} "
                     f"headers, {INDEX_BYTES_PER_MESSAGE} bytes each)",
                     headers * INDEX_BYTES_PER_MESSAGE, lim.parsed_bytes, "parsed_bytes")
        self._df = self._open_pymavlink()
        self._cache: dict[str, tuple[tuple[str, ...], np.ndarray, np.ndarray]] = {}
        self._types = {fmt.name: mtype for mtype, fmt in self._df.formats.items()
                       if fmt.name != "FMT" and self._df.counts[mtype] > 0}
        if not self._types:
            self.close()
            raise LogFormatError(f"{name}: DataFlash log holds no data messages (empty or "
                                 "truncated after its formats)")

    def _open_pymavlink(self) -> Any:
        try:
            from pymavlink import DFReader
        except ImportError as err:  # pragma: no cover - pymavlink is a dependency
            raise LogFormatError(f"{self.path.name}: reading DataFlash needs pymavlink "
                                 f"({err})") from None

        class _Reader(DFReader.DFReader_binary):
            """pymavlink's reader with the clock chosen from the formats: its own
            ``init_clock`` walks every message in Python looking for GPS time, which ilctool
            does not use (stamps are the boot clock)."""

            def init_clock(self) -> None:
                self._rewind(keep_messages=True)
                usec = any(f.columns[:1] == ["TimeUS"] for f in self.formats.values())
                if usec:
                    self.init_clock_usec()
                else:
                    self.init_clock_msec()
                self._rewind(keep_messages=True)

        if not DFReader.dfindexer.available:
            # the pure-Python indexer loops for ever on a format declaring length 0
            raise LogFormatError(f"{self.path.name}: pymavlink was installed without its "
                                 "compiled DataFlash indexer (dfindexer); reinstall "
                                 "pymavlink==2.4.50 from its wheel")
        df = _Reader.__new__(_Reader)
        try:
            with _quiet():
                init: Any = _Reader.__init__
                init(df, str(self.path), zero_time_base=True)
        except IlcError:
            raise
        except Exception as err:  # pymavlink raises anything on bad input, even Exception
            problem = _format_problem(getattr(df, "formats", {}), None)
            _close_df(df)
            if problem is not None:
                raise LogFormatError(f"{self.path.name}: {problem}") from None
            raise _pymavlink_error(self.path.name, err, "DataFlash log") from None
        problem = _format_problem(df.formats, df.counts)
        if problem is not None:
            _close_df(df)
            raise LogFormatError(f"{self.path.name}: {problem}")
        return df

    # -- raw messages --------------------------------------------------------------------------
    def _numeric_columns(self, name: str) -> list[str]:
        fmt = self._df.formats[self._types[name]]
        return [c for c, f in zip(fmt.columns, fmt.format, strict=False)
                if f not in _STRING_FORMATS]

    def _messages(self, name: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """``(columns, (n, k) values, (n,) boot ns)`` of message type ``name`` (cached)."""
        hit = self._cache.get(name)
        if hit is not None:
            return hit
        cols = self._numeric_columns(name)
        mtype = self._types[name]
        count = int(self._df.counts[mtype])
        body = int(self._df.formats[mtype].len)
        limits.check(f"{self.path.name}: the {count:,} messages of {name} unpacked",
                     count * (body + 8 * len(cols)), limits.current().parsed_bytes,
                     "parsed_bytes")
        fast = self._unpack_indexed(name, cols)
        if fast is not None:
            self._cache[name] = fast
            return fast
        rows: list[list[float]] = []
        stamps: list[float] = []
        df = self._df
        try:
            with _quiet():
                df._rewind()
                while len(rows) < count:
                    m = df.recv_match(type=name, strict=True)
                    if m is None:
                        break
                    rows.append([float(getattr(m, c)) for c in cols])
                    stamps.append(float(m._timestamp))
        except IlcError:
            raise
        except Exception as err:  # pymavlink raises anything on bad input
            raise _pymavlink_error(self.path.name, err, f"message {name}") from None
        values = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(cols))
        t_ns = _time_ns(cols, values, np.asarray(stamps, dtype=np.float64))
        out = (tuple(cols), values, t_ns)
        self._cache[name] = out
        return out

    def _unpack_indexed(self, name: str, cols: Sequence[str],
                        ) -> tuple[tuple[str, ...], np.ndarray, np.ndarray] | None:
        """The messages of ``name`` unpacked at once from pymavlink's index (its offsets per
        type) with the layout pymavlink derived from the FMT (``msg_struct``, the format's
        scalings ``msg_mults``), as ``DFMessage`` attributes give them; ``None`` when the type
        has no ``TimeUS``/``TimeMS`` first column (its stamps are pymavlink's running clock)
        or a layout this does not map. One message at a time through pymavlink costs about
        90 us; this, under 1 us."""
        fmt = self._df.formats[self._types[name]]
        if not cols or cols[0] not in ("TimeUS", "TimeMS") or len(fmt.columns) != len(fmt.format):
            return None
        fields: list[tuple[str, str]] = []
        for col, char in zip(fmt.columns, fmt.format, strict=True):
            code = _NUMPY_CODES.get(char)
            if code is None:
                return None
            fields.append((col if char not in _STRING_FORMATS else f"_skip{len(fields)}", code))
        try:
            dtype = np.dtype(fields)
        except (ValueError, TypeError):  # repeated or empty column names
            return None
        body = fmt.len - 3
        if dtype.itemsize != body:
            return None
        offsets = np.asarray(self._df.offsets[self._types[name]], dtype=np.int64) + 3
        data = np.frombuffer(self._df.data_map, dtype=np.uint8)
        try:
            offsets = offsets[offsets + body <= data.size]  # a message cut by the end of file
            packed = np.empty((offsets.size, body), dtype=np.uint8)
            step = max(1, (1 << 21) // max(body, 1))  # 2 Mi byte indices (16 MiB) at a time
            span = np.arange(body, dtype=np.int64)
            for i in range(0, offsets.size, step):
                packed[i : i + step] = data[offsets[i : i + step, None] + span]
        finally:
            del data  # no view of pymavlink's mmap may outlive this (close would fail)
        records = packed.view(dtype).reshape(-1)
        values = np.empty((records.size, len(cols)), dtype=np.float64)
        for j, col in enumerate(cols):
            i = fmt.colhash[col]
            v = records[col].astype(np.float64)
            mult = fmt.msg_mults[i]
            if mult is not None:  # as DFMessage: divide by 1/mult for the decimal scalings
                v = v / (1.0 / mult) if 0.0 < mult < 1.0 else v * mult
            values[:, j] = v
        unit = 1000 if cols[0] == "TimeUS" else 1_000_000
        return tuple(cols), values, records[cols[0]].astype(np.int64) * unit

    def _column(self, name: str, column: str) -> np.ndarray:
        cols, values, _ = self._messages(name)
        return values[:, cols.index(column)]

    def _length_scale(self, name: str, column: str, default: float) -> float:
        """Metres per logged unit of a position column (from ``FMTU`` units, else
        ``default``)."""
        fmt = self._df.formats[self._types[name]]
        units = getattr(fmt, "units", None)
        if units:
            unit = units[fmt.colhash[column]]
            if unit in _LENGTH_SCALE:
                return _LENGTH_SCALE[unit]
        return default

    # -- derived topics ------------------------------------------------------------------------
    def _derived(self) -> dict[str, str]:
        """Derived topic -> the message its count and span come from."""
        out: dict[str, str] = {}
        if all(f"PSC{a}" in self._types for a in "NED"):
            out.update(dict.fromkeys(_PSC_TOPICS, "PSCN"))
        if "NTUN" in self._types and "CTUN" in self._types:
            cols = set(self._numeric_columns("NTUN")) | set(self._numeric_columns("CTUN"))
            if all(c in cols for spec in _NTUN_TOPICS.values() for c in spec):
                out.update(dict.fromkeys(_NTUN_TOPICS, "NTUN"))
        return out

    def _read_psc(self, topic: str) -> tuple[np.ndarray, np.ndarray]:
        pos, vel = _PSC_TOPICS[topic]
        t_n = self._messages("PSCN")[2]
        keep = np.ones(t_n.shape, bool)
        ned = np.empty((t_n.size, 6))
        for i, axis in enumerate("NED"):
            msg = f"PSC{axis}"
            t_a = self._messages(msg)[2]
            order = np.argsort(t_a, kind="stable")
            pick, ok = _nearest(t_n, t_a[order])
            keep &= ok
            ned[:, i] = self._column(msg, f"{pos}{axis}")[order][pick]
            ned[:, 3 + i] = self._column(msg, f"{vel}{axis}")[order][pick]
        ned = ned[keep]
        return t_n[keep], np.column_stack([ned_to_zup(ned[:, :3]), ned_to_zup(ned[:, 3:])])

    def _read_ntun(self, topic: str) -> tuple[np.ndarray, np.ndarray]:
        north, east, alt = _NTUN_TOPICS[topic]
        t_n = self._messages("NTUN")[2]
        t_c = self._messages("CTUN")[2]
        order = np.argsort(t_c, kind="stable")
        up, ok = _interp_within(t_n, t_c[order], self._column("CTUN", alt)[order],
                                CTUN_MAX_GAP_NS)
        up = up * self._length_scale("CTUN", alt, 1.0)
        scale = self._length_scale("NTUN", north, 0.01)  # Copter 3.x: cm, no FMTU
        ned = np.column_stack([self._column("NTUN", north) * scale,
                               self._column("NTUN", east) * scale, -up])
        vals = np.column_stack([ned_to_zup(ned), np.full(ned.shape, np.nan)])
        return t_n[ok], vals[ok]

    # -- interface -----------------------------------------------------------------------------
    @guarded
    def topics(self) -> list[TopicInfo]:
        out = []
        spans: dict[str, tuple[int, int | None, int | None]] = {}
        for name, mtype in self._types.items():
            count = int(self._df.counts[mtype])
            first, last = self._span(name, mtype)
            spans[name] = (count, first, last)
            out.append(TopicInfo(name, f"ardupilot/{name}", count, first, last))
        for topic, source in self._derived().items():
            count, first, last = spans[source]
            out.append(TopicInfo(topic, f"ardupilot/{topic.split('/')[0]}", count, first, last))
        return sorted(out, key=lambda i: i.topic)

    def _span(self, name: str, mtype: int) -> tuple[int | None, int | None]:
        """Boot-clock stamps (ns) of the first and last message of a type, if it has a time
        column."""
        cols = self._numeric_columns(name)
        if not cols or cols[0] not in ("TimeUS", "TimeMS"):
            return None, None
        unit = 1000 if cols[0] == "TimeUS" else 1_000_000
        offsets = self._df.offsets[mtype]
        stamps = []
        try:
            with _quiet():
                for ofs in (offsets[0], offsets[-1]):
                    self._df.offset = ofs
                    m = self._df.recv_msg()
                    if m is not None and m.get_type() == name:
                        stamps.append(int(getattr(m, cols[0])) * unit)
        except IlcError:
            raise
        except Exception as err:  # pymavlink raises anything on bad input
            raise _pymavlink_error(self.path.name, err, f"message {name}") from None
        if len(stamps) != 2:
            return None, None
        return min(stamps), max(stamps)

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
        derived = self._derived()
        if topic in derived:
            t_ns, vals = (self._read_psc(topic) if topic in _PSC_TOPICS
                          else self._read_ntun(topic))
            return finish_signal(topic, f"ardupilot/{topic.split('/')[0]}", POSITION_FIELDS,
                                 t_ns, None, vals, stamp=stamp, start_ns=start_ns,
                                 end_ns=end_ns)
        if topic not in self._types:
            raise missing_topic(self.path, topic, [*self._types, *derived])
        cols, values, t_ns = self._messages(topic)
        return finish_signal(topic, f"ardupilot/{topic}", cols, t_ns, None, values,
                             stamp=stamp, start_ns=start_ns, end_ns=end_ns)

    def metadata(self) -> dict[str, dict[str, str]]:
        info: dict[str, str] = {}
        if "MSG" in self._types:
            with contextlib.suppress(IlcError):
                texts = self._text_messages("MSG", "Message", 8)
                if texts:
                    info["firmware"] = texts[0]
        return {"ardupilot": info} if info else {}

    def _text_messages(self, name: str, column: str, at_most: int) -> list[str]:
        out: list[str] = []
        try:
            with _quiet():
                self._df._rewind()
                while len(out) < at_most:
                    m = self._df.recv_match(type=name, strict=True)
                    if m is None:
                        break
                    out.append(str(getattr(m, column)))
        except Exception as err:  # pymavlink raises anything on bad input
            raise _pymavlink_error(self.path.name, err, f"message {name}") from None
        return out

    def close(self) -> None:
        df = getattr(self, "_df", None)
        if df is not None:
            _close_df(df)
            self._df = None
        self._cache = {}


def _close_df(df: Any) -> None:
    for attr in ("data_map", "filehandle"):
        handle = getattr(df, attr, None)
        if handle is not None:
            with contextlib.suppress(Exception):
                handle.close()
