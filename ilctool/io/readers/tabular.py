"""CSV and Parquet logs: one table, in a long or a wide column layout.

Long layout (one row per sample; what :func:`write_table` writes)
-----------------------------------------------------------------
=============== ======== =====================================================================
column          required meaning
=============== ======== =====================================================================
``topic``       yes      topic name of the row, e.g. ``/vehicle/pose``
``t_ns``        one of   sample (header) stamp, integer ns
``t_s``         these    ... or float seconds (``t_ns`` wins when both exist)
``log_time_ns`` no       record time, integer ns (or ``log_t_s``, float s); default: the stamp
``msgtype``     no       ROS type of the topic (``geometry_msgs/msg/PoseStamped``); default:
                         guessed from the fields the topic fills (below)
``text``        no       payload of ``std_msgs/msg/String`` rows (JSON metadata, ...)
anything else   no       a numeric field (``x``, ``y``, ``z``, ``qx``, ..., ``data``); a topic's
                         fields are the columns it fills (an empty cell is "not a field of this
                         topic"), in file order, or the ``FIELDS`` layout of its ``msgtype``
=============== ======== =====================================================================

Wide layout (no ``topic`` column)
---------------------------------
A time column (``t_ns`` or ``t_s``) and columns named ``<topic>.<field>`` (split at the last
dot), e.g. ``t_s, /vehicle/pose.x, /vehicle/pose.y, /vehicle/pose.z, /vehicle/reference.x, ...``.
A topic has a sample in every row where any of its columns is filled; topics sampled at
different rates leave the other cells empty.

Guessed message types: fields ``x y z qx qy qz qw`` -> ``geometry_msgs/msg/PoseStamped``;
``x y z`` -> ``geometry_msgs/msg/PointStamped``; ``data`` -> ``std_msgs/msg/Float64``; filled
``text`` -> ``std_msgs/msg/String``; anything else ``ilctool/msg/Columns``. Values are taken as
SI in the z-up frame (no conversion). Parquet files may carry the log's metadata records as
JSON under the schema metadata key ``ilctool.metadata``.

Any other layout (a table map)
------------------------------
A table with its own column names (``t, px, py, pz, sp_x, ...``) is read through the
``[table]`` section of a topic map (:class:`~ilctool.io.topics.TableSpec`, :func:`open_table`):
the named time column in its unit (s, ms, us, ns; epoch times fine) must not go backwards, and
each role becomes a topic named after the role holding its columns, over the rows where any of
them is filled.

Times outside the int64 range of nanoseconds (``|t| >= 2**63`` ns) are errors, never wrapped.
CSV files may be compressed (``.csv.gz``, ``.csv.zst``, ``.csv.bz2``, ``.csv.lz4``: recognised
by their magic bytes), decompressed as a stream of at most ``table_text_bytes``
(:mod:`ilctool.io.limits`); a cut (truncated) member or frame is an error. The text is streamed
once, bounded (line length, columns, rows x columns), before it is parsed; a header of any
length and a UTF-8 byte-order mark are read, duplicate column names refused.

Both readers load the table once when opened (pandas, pyarrow; imported lazily). Anything that
fails to parse is a :class:`~ilctool.errors.LogFormatError` naming the file.
"""

from __future__ import annotations

import csv
import io
import json
import os
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import IlcError, LogFormatError
from ilctool.io import limits
from ilctool.io.compression import DecompressedStream, DecompressError, sniff_codec
from ilctool.io.inputs import check_input
from ilctool.io.readers.base import (
    LogReader,
    Stamp,
    check_stamp,
    finish_signal,
    missing_topic,
)
from ilctool.io.readers.registry import detect_format
from ilctool.io.signals import FIELDS, Recording, Signal, TopicInfo
from ilctool.io.topics import TableSpec

__all__ = ["CsvReader", "ParquetReader", "TabularReader", "write_table", "open_table",
           "column_listing", "METADATA_KEY"]

#: Parquet schema-metadata key holding the log's metadata records (JSON object of objects).
METADATA_KEY = b"ilctool.metadata"

GENERIC_MSGTYPE = "ilctool/msg/Columns"
STRING_MSGTYPE = "std_msgs/msg/String"
_RESERVED = ("topic", "t_ns", "t_s", "log_time_ns", "log_t_s", "msgtype", "text")
_GUESS: tuple[tuple[frozenset[str], str], ...] = (
    (frozenset(FIELDS["geometry_msgs/msg/PoseStamped"]), "geometry_msgs/msg/PoseStamped"),
    (frozenset(FIELDS["geometry_msgs/msg/PointStamped"]), "geometry_msgs/msg/PointStamped"),
    (frozenset(("data",)), "std_msgs/msg/Float64"),
)


class _Topic:
    """Parsed samples of one topic."""

    __slots__ = ("msgtype", "fields", "t_ns", "log_ns", "values", "texts")

    def __init__(self, msgtype: str, fields: tuple[str, ...], t_ns: np.ndarray,
                 log_ns: np.ndarray, values: np.ndarray, texts: list[str] | None) -> None:
        self.msgtype = msgtype
        self.fields = fields
        self.t_ns = t_ns
        self.log_ns = log_ns
        self.values = values
        self.texts = texts


class TabularReader(LogReader):
    """Common part of :class:`CsvReader` and :class:`ParquetReader` (layouts: module docs)."""

    format = ""
    _what = "table"

    def __init__(self, path: Path | str, table: TableSpec | None = None) -> None:
        super().__init__(path)
        name = self.path.name
        if not self.path.is_file():
            raise LogFormatError(f"{name}: no such file" if not self.path.exists()
                                 else f"{name}: not a file")
        self._meta: dict[str, dict[str, str]] = {}
        self._table = table
        try:
            if self.path.stat().st_size == 0:
                raise self._fail("empty file")
            frame = self._load()
            self._topics = self._parse(frame)
        except IlcError:
            raise
        except Exception as err:  # pandas/pyarrow raise many types; translate at the boundary
            raise LogFormatError(
                f"{name}: unreadable {self._what} ({type(err).__name__}: {_one_line(err)})"
            ) from None

    # -- loading -----------------------------------------------------------------------------
    def _load(self) -> Any:  # pragma: no cover - abstract
        raise NotImplementedError

    def _wanted(self, names: Sequence[str]) -> list[str] | None:
        """The columns a table map reads (``None``: all; a map needs few of a wide table).

        Raises
        ------
        LogFormatError
            A column the map names is missing (the message lists every column of the table).
        """
        if self._table is None:
            return None
        header = [str(c).strip() for c in names]
        wanted = list(dict.fromkeys([self._table.time] + [c for _, fields in self._table.columns
                                                          for c in fields]))
        missing = [c for c in wanted if c not in header]
        if missing:
            which = ", ".join(repr(c) for c in missing)
            raise self._fail(f"no column(s) {which} (the table has {len(header)} column(s): "
                             f"{column_listing(header)})")
        return [n for n in names if str(n).strip() in wanted]

    def _fail(self, problem: str) -> LogFormatError:
        return LogFormatError(f"{self.path.name}: {problem}")

    def _int_column(self, frame: Any, ns_col: str, s_col: str) -> np.ndarray | None:
        if ns_col in frame.columns:
            return self._time_ns(frame, ns_col, 1)
        if s_col in frame.columns:
            return self._time_ns(frame, s_col, 1_000_000_000)
        return None

    def _time_ns(self, frame: Any, col: str, ns_per_unit: int) -> np.ndarray:
        """Column ``col`` (in units of ``ns_per_unit`` ns) as int64 nanoseconds.

        Integer columns convert exactly; float columns (epoch seconds) to the nearest ns of
        their float value. Anything outside the int64 range of nanoseconds (|t| < 2**63 ns,
        about 292 years from 1970) is an error, not a wrap.
        """
        import pandas as pd

        series = frame[col]
        if series.isna().any():
            raise self._fail(f"column {col} has empty cells")
        limit = (2**63 - 1) // ns_per_unit
        if pd.api.types.is_integer_dtype(series.dtype):
            arr = series.to_numpy()
            lo, hi = int(arr.min()), int(arr.max())  # Python ints: no wrap for uint64
            if hi > limit or lo < -limit:
                bad = hi if hi > limit else lo
                raise self._fail(f"time column {col!r} holds {bad}, outside the range of "
                                 "int64 nanoseconds (|t| < 2**63 ns)")
            return arr.astype(np.int64) * np.int64(ns_per_unit)
        if pd.api.types.is_bool_dtype(series.dtype):
            raise self._fail(f"time column {col!r} holds booleans, not times")
        num = pd.to_numeric(series, errors="coerce")
        if num.isna().any():
            first = str(series[num.isna()].iloc[0])[:20]
            raise self._fail(f"column {col} has empty, non-numeric values ({first!r})")
        arr = num.to_numpy(dtype=np.float64)
        if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) >= float(limit)):
            bad = arr[~(np.isfinite(arr) & (np.abs(arr) < float(limit)))][0]
            raise self._fail(f"time column {col!r} holds {bad!r}, outside the range of int64 "
                             "nanoseconds (|t| < 2**63 ns)")
        if ns_per_unit == 1:
            if not np.all(arr == np.round(arr)):
                raise self._fail(f"time column {col!r} must hold integer nanoseconds")
            return arr.astype(np.int64)
        whole = np.floor(arr)
        return (whole.astype(np.int64) * np.int64(ns_per_unit)
                + np.round((arr - whole) * ns_per_unit).astype(np.int64))

    def _numeric(self, frame: Any, col: str) -> np.ndarray:
        import pandas as pd

        series = frame[col]
        if pd.api.types.is_bool_dtype(series.dtype) or pd.api.types.is_numeric_dtype(series.dtype):
            return series.to_numpy(dtype=np.float64, na_value=np.nan)
        num = pd.to_numeric(series, errors="coerce")
        bad = num.isna() & series.notna() & (series.astype(str).str.strip() != "")
        if bad.any():
            raise self._fail(f"column {col!r} holds a non-numeric value "
                             f"({str(series[bad].iloc[0])[:20]!r})")
        return num.to_numpy(dtype=np.float64, na_value=np.nan)

    def _parse(self, frame: Any) -> dict[str, _Topic]:
        frame.columns = [str(c).strip() for c in frame.columns]
        if len(set(frame.columns)) != len(frame.columns):
            raise self._fail("duplicate column names")
        if self._table is not None:
            return self._parse_table(frame, self._table)
        t_ns = self._int_column(frame, "t_ns", "t_s")
        if t_ns is None:
            raise self._fail(f"no time column t_ns or t_s (columns: {column_listing(frame.columns)}"
                             "); for a table in its own layout, use a topic map with a [table] "
                             "section (--topics, e.g. --preset nanobench)")
        if t_ns.size == 0:
            raise self._fail("no rows")
        log_ns = self._int_column(frame, "log_time_ns", "log_t_s")
        log_ns = t_ns if log_ns is None else log_ns
        if "topic" in frame.columns:
            return self._parse_long(frame, t_ns, log_ns)
        return self._parse_wide(frame, t_ns, log_ns)

    def _parse_table(self, frame: Any, table: TableSpec) -> dict[str, _Topic]:
        """One topic per role of a table map: the rows where any of its columns is filled."""
        cols = list(frame.columns)
        wanted = [table.time] + [c for _, fields in table.columns for c in fields]
        missing = [c for c in dict.fromkeys(wanted) if c not in frame.columns]
        if missing:
            which = ", ".join(repr(c) for c in missing)
            raise self._fail(f"no column(s) {which} (the table has {len(cols)} column(s): "
                             f"{column_listing(cols)})")
        if len(frame) == 0:
            raise self._fail("no rows")
        t_ns = self._time_ns(frame, table.time, table.ns_per_unit)
        back = np.flatnonzero(np.diff(t_ns) < 0)
        if back.size:
            i = int(back[0]) + 1
            raise self._fail(f"time column {table.time!r} is not monotonic: row {i + 2} goes "
                             f"back {(t_ns[i - 1] - t_ns[i]) * 1e-9:.6g} s "
                             f"({back.size} such row(s))")
        out: dict[str, _Topic] = {}
        for role, fields in table.columns:
            numeric = {c: self._numeric(frame, c) for c in fields}
            filled = np.zeros(t_ns.size, dtype=bool)
            for arr in numeric.values():
                filled |= ~np.isnan(arr)
            rows = np.flatnonzero(filled)
            if rows.size == 0:
                raise self._fail(f"the columns of role {role} ({', '.join(fields)}) are all empty")
            out[role] = _Topic(GENERIC_MSGTYPE, tuple(fields), t_ns[rows], t_ns[rows],
                               np.column_stack([numeric[c][rows] for c in fields]), None)
        return out

    def _parse_long(self, frame: Any, t_ns: np.ndarray, log_ns: np.ndarray) -> dict[str, _Topic]:
        topic_col = frame["topic"]
        if topic_col.isna().any():
            raise self._fail("column topic has empty cells")
        topic_col = topic_col.astype(str)
        field_cols = [c for c in frame.columns if c not in _RESERVED]
        numeric = {c: self._numeric(frame, c) for c in field_cols}
        texts = frame["text"] if "text" in frame.columns else None
        msgtypes = frame["msgtype"] if "msgtype" in frame.columns else None
        out: dict[str, _Topic] = {}
        for topic, rows in topic_col.groupby(topic_col, sort=False).indices.items():
            rows = np.asarray(rows)
            given = None
            if msgtypes is not None:
                vals = msgtypes.iloc[rows].dropna()
                given = str(vals.iloc[0]) if len(vals) else None
            tx = None
            if texts is not None:
                tcol = texts.iloc[rows]
                if tcol.notna().any():
                    tx = ["" if v != v else str(v) for v in tcol.tolist()]  # NaN -> ""
            if tx is not None and (given is None or given == STRING_MSGTYPE):
                out[topic] = _Topic(STRING_MSGTYPE, (), t_ns[rows], log_ns[rows],
                                    np.empty((rows.size, 0)), tx)
                continue
            filled = [c for c in field_cols if np.any(~np.isnan(numeric[c][rows]))]
            out[topic] = self._make_topic(topic, given, filled, numeric, rows, t_ns, log_ns)
        return out

    def _parse_wide(self, frame: Any, t_ns: np.ndarray, log_ns: np.ndarray) -> dict[str, _Topic]:
        groups: dict[str, list[tuple[str, str]]] = {}
        for c in frame.columns:
            if c in _RESERVED:
                continue
            topic, dot, fld = c.rpartition(".")
            if not dot or not topic or not fld:
                raise self._fail(f"column {c!r} is neither <topic>.<field> nor a known column "
                                 "(a long-layout table needs a 'topic' column)")
            groups.setdefault(topic, []).append((fld, c))
        if not groups:
            raise self._fail("no data columns")
        out: dict[str, _Topic] = {}
        for topic, cols in groups.items():
            numeric = {fld: self._numeric(frame, c) for fld, c in cols}
            if len(numeric) != len(cols):
                raise self._fail(f"topic {topic} has a field twice")
            filled = np.zeros(t_ns.size, dtype=bool)
            for arr in numeric.values():
                filled |= ~np.isnan(arr)
            rows = np.flatnonzero(filled)
            if rows.size == 0:
                continue
            out[topic] = self._make_topic(topic, None, [f for f, _ in cols], numeric, rows,
                                          t_ns, log_ns)
        return out

    def _make_topic(self, topic: str, given: str | None, filled: Sequence[str],
                    numeric: dict[str, np.ndarray], rows: np.ndarray, t_ns: np.ndarray,
                    log_ns: np.ndarray) -> _Topic:
        if given is not None and given in FIELDS:
            fields = tuple(FIELDS[given])
            missing = [f for f in fields if f not in numeric]
            if missing:
                raise self._fail(f"topic {topic} ({given}) lacks column(s) {', '.join(missing)}")
            msgtype = given
        else:
            fields = tuple(filled)
            msgtype = given or next((m for s, m in _GUESS if s == frozenset(fields)),
                                    GENERIC_MSGTYPE)
            if msgtype in FIELDS and set(FIELDS[msgtype]) == set(fields):
                fields = tuple(FIELDS[msgtype])
        values = (np.column_stack([numeric[f][rows] for f in fields]) if fields
                  else np.empty((rows.size, 0)))
        return _Topic(msgtype, fields, t_ns[rows], log_ns[rows], values, None)

    # -- interface -------------------------------------------------------------------------
    def topics(self) -> list[TopicInfo]:
        out = [TopicInfo(name, t.msgtype, int(t.log_ns.size), int(t.log_ns.min()),
                         int(t.log_ns.max())) for name, t in self._topics.items()]
        return sorted(out, key=lambda i: i.topic)

    def metadata(self) -> dict[str, dict[str, str]]:
        return {k: dict(v) for k, v in self._meta.items()}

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
        t = self._topics.get(topic)
        if t is None:
            raise missing_topic(self.path, topic, list(self._topics))
        if t.texts is not None:
            raise LogFormatError(f"{self.path.name}: topic {topic} is a {STRING_MSGTYPE} topic "
                                 "(text, no numeric fields)")
        return finish_signal(topic, t.msgtype, t.fields, t.log_ns, t.t_ns, t.values,
                             stamp=stamp, start_ns=start_ns, end_ns=end_ns)

    def read_strings(self, topic: str) -> list[tuple[int, str]]:
        t = self._topics.get(topic)
        if t is None:
            raise missing_topic(self.path, topic, list(self._topics))
        if t.texts is None:
            raise LogFormatError(f"{self.path.name}: topic {topic} has no text column values")
        order = np.argsort(t.log_ns, kind="stable")
        return [(int(t.log_ns[i]), t.texts[i]) for i in order]

    def close(self) -> None:
        """Nothing to release: the table was read when the log was opened."""


class CsvReader(TabularReader):
    """A CSV log (comma separated, header row, UTF-8; layouts in the module docstring)."""

    format = "csv"
    _what = "CSV log"

    def _load(self) -> Any:
        import pandas as pd

        names = self._scan()
        dups = sorted({c for c in names if names.count(c) > 1})
        if dups:  # pandas would silently rename them x.1, x.2
            raise self._fail(f"duplicate column names {', '.join(dups[:10])}")
        usecols = self._wanted(names) if names else None
        try:
            with warnings.catch_warnings(), _open_text(self.path) as fh:
                # a row with more cells than the header: pandas only warns and drops data
                warnings.simplefilter("error", pd.errors.ParserWarning)
                return pd.read_csv(
                    fh, dtype={"topic": str, "msgtype": str, "text": str}, usecols=usecols,
                    encoding="utf-8-sig", low_memory=False, skipinitialspace=True,
                    index_col=False,
                )
        except pd.errors.EmptyDataError:
            raise self._fail("empty file (no header row)") from None

    def _scan(self) -> list[str]:
        """Stream the whole (decompressed) text once, bounded, before pandas sees it: its
        size (``table_text_bytes``), each line's length (``line_bytes``), the columns of the
        header (``table_columns``) and rows x columns (``table_cells``). Returns the header's
        column names (a UTF-8 byte-order mark dropped; ``[]`` for an empty file)."""
        lim = limits.current()
        step = max(1, min(1 << 20, lim.line_bytes))
        name = self.path.name
        header = b""
        n_cols = rows = line = 0
        with _open_text(self.path) as fh:
            while True:
                piece = fh.read(step)
                if not piece:
                    break
                if not n_cols:  # still in the header (blank lines before it skipped)
                    if b"\x00" in piece:
                        raise self._fail("not a CSV file (binary content)")
                    header = (header + piece).lstrip(b"\r\n")
                    if header.startswith(b"\xef\xbb\xbf") and len(header) > 3:
                        header = header[3:].lstrip(b"\r\n")
                    cut = header.find(b"\n")
                    if cut < 0:
                        limits.check(f"{name}: the header line", len(header), lim.line_bytes,
                                     "line_bytes")
                        continue
                    piece, header = header[cut + 1:], header[:cut]
                    limits.check(f"{name}: the header line", len(header), lim.line_bytes,
                                 "line_bytes")
                    n_cols = header.count(b",") + 1
                    limits.check(f"{name}: columns", n_cols, lim.table_columns,
                                 "table_columns", nbytes=False)
                breaks = piece.count(b"\n")
                if breaks:  # the lines inside a piece are shorter than a step
                    limits.check(f"{name}: a line", line + piece.find(b"\n"), lim.line_bytes,
                                 "line_bytes")
                    line = len(piece) - piece.rfind(b"\n") - 1
                else:
                    line += len(piece)
                    limits.check(f"{name}: a line", line, lim.line_bytes, "line_bytes")
                rows += breaks
                limits.check(f"{name}: rows x columns", (rows + 1) * n_cols,
                             lim.table_cells, "table_cells", nbytes=False)
        if not n_cols and header.strip():
            n_cols = header.count(b",") + 1
            limits.check(f"{name}: columns", n_cols, lim.table_columns, "table_columns",
                         nbytes=False)
        if not header.strip():
            return []
        text = header.decode("utf-8", errors="replace").rstrip("\r")
        return [c.strip() for c in next(csv.reader([text]), [])]


class ParquetReader(TabularReader):
    """A Parquet log (layouts in the module docstring).

    What the footer declares is checked before a page is read: its own size
    (``text_bytes``), the columns (``table_columns``), duplicate names, rows x columns read
    (``table_cells``) and the row groups' uncompressed bytes (``parsed_bytes``).
    """

    format = "parquet"
    _what = "Parquet log"

    def _footer(self) -> Any:
        import pyarrow.parquet as pq

        lim = limits.current()
        with self.path.open("rb") as fh:
            size = fh.seek(0, os.SEEK_END)
            if size < 12:
                raise self._fail("unreadable Parquet log (truncated: no footer)")
            fh.seek(size - 8)
            tail = fh.read(8)
        if tail[4:] != b"PAR1":
            raise self._fail("unreadable Parquet log (no PAR1 footer: truncated?)")
        footer = int.from_bytes(tail[:4], "little")
        limits.check(f"{self.path.name}: Parquet footer", footer, lim.text_bytes, "text_bytes")
        meta = pq.read_metadata(self.path)
        limits.check(f"{self.path.name}: columns", meta.num_columns, lim.table_columns,
                     "table_columns", nbytes=False)
        return meta

    def _load(self) -> Any:
        import pyarrow.parquet as pq

        meta = self._footer()
        names = list(meta.schema.names)
        dups = sorted({c for c in names if names.count(c) > 1})
        if dups:
            raise self._fail(f"duplicate column names {', '.join(dups[:10])}")
        columns = self._wanted(names)
        lim = limits.current()
        limits.check(f"{self.path.name}: rows x columns", meta.num_rows * len(columns or names),
                     lim.table_cells, "table_cells", nbytes=False)
        declared = sum(meta.row_group(i).total_byte_size for i in range(meta.num_row_groups))
        limits.check(f"{self.path.name}: uncompressed row groups", declared,
                     lim.parsed_bytes, "parsed_bytes")
        table = pq.read_table(self.path, columns=columns)
        raw = (table.schema.metadata or {}).get(METADATA_KEY)
        if raw is not None:
            try:
                meta = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError):
                raise self._fail("metadata ilctool.metadata is not JSON") from None
            if not isinstance(meta, dict) or not all(isinstance(v, dict) for v in meta.values()):
                raise self._fail("metadata ilctool.metadata is not an object of objects")
            self._meta = {str(k): {str(a): str(b) for a, b in v.items()} for k, v in meta.items()}
        return table.to_pandas()


@contextmanager
def _open_text(path: Path) -> Iterator[Any]:
    """A binary stream of a CSV file, decompressed (gzip, zstd, bz2, lz4: by magic bytes),
    at most ``table_text_bytes`` long (:class:`~ilctool.io.compression.DecompressedStream`)."""
    cap = limits.current().table_text_bytes
    with path.open("rb") as raw:
        codec = sniff_codec(raw.read(4))
        raw.seek(0)
        if codec is None:
            size = os.fstat(raw.fileno()).st_size
            limits.check(f"{path.name}: CSV text", size, cap, "table_text_bytes")
            yield raw
            return
        try:
            with io.BufferedReader(DecompressedStream(raw, codec, f"{path.name}: CSV text", cap),
                                   buffer_size=1 << 20) as fh:
                yield fh
        except DecompressError as err:
            raise LogFormatError(f"{path.name}: {err}") from None


def open_table(path: Path | str, table: TableSpec, fmt: str | None = None) -> TabularReader:
    """Open a CSV or Parquet log through the ``[table]`` section of a topic map.

    Raises
    ------
    LogFormatError
        The log is not a table, or is unreadable (see :class:`TabularReader`).
    """
    p = check_input(path, what="log", error=LogFormatError)
    name = fmt or detect_format(p)
    readers: dict[str, type[TabularReader]] = {"csv": CsvReader, "parquet": ParquetReader}
    if name not in readers:
        raise LogFormatError(f"{p.name}: a topic map with a [table] section reads CSV or "
                             f"Parquet tables, not {name}")
    return readers[name](p, table=table)


def column_listing(columns: Sequence[Any], limit: int = 60) -> str:
    """``"a, b, c"``: every column name, or the first ``limit`` and how many were left out."""
    names = [str(c) for c in columns]
    if not names:
        return "(none)"
    if len(names) <= limit:
        return ", ".join(names)
    return ", ".join(names[:limit]) + f", ... ({len(names) - limit} more)"


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text[:160]


def write_table(path: Path | str, recording: Recording, fmt: str = "csv") -> Path:
    """Write a :class:`~ilctool.io.signals.Recording` as a long-layout CSV or Parquet table.

    Columns: ``topic, msgtype, t_ns, log_time_ns``, the union of all field names (PoseStamped
    ``x y z qx qy qz qw``, PointStamped ``x y z``, Int32 ``data``, Float64MultiArray its
    labels), and ``text`` for String topics. Floats are written with full precision. Parquet
    also stores ``recording.metadata`` under :data:`METADATA_KEY`; CSV has no place for it.

    Parameters
    ----------
    path : path
        Output file (overwritten).
    recording : Recording
    fmt : {"csv", "parquet"}

    Returns
    -------
    Path
    """
    import pandas as pd

    if fmt not in ("csv", "parquet"):
        raise LogFormatError(f"write_table: format must be csv or parquet, not {fmt!r}")
    columns: list[str] = []
    parts = []
    for td in recording.topics:
        n = len(td)
        log_ns = np.asarray(td.log_time_ns, dtype=np.int64).reshape(-1)
        hdr = log_ns if td.header_stamp_ns is None else np.asarray(td.header_stamp_ns,
                                                                   dtype=np.int64)
        data: dict[str, Any] = {"topic": [td.topic] * n, "msgtype": [td.msgtype] * n,
                                "t_ns": hdr, "log_time_ns": log_ns}
        if td.msgtype == STRING_MSGTYPE:
            data["text"] = list(td.strings)
        else:
            vals = np.asarray(td.values, dtype=np.float64)
            if vals.ndim != 2 or vals.shape[0] != n:
                raise LogFormatError(f"write_table: topic {td.topic} has {n} stamps but values "
                                     f"of shape {vals.shape}")
            names = (td.labels if td.labels else FIELDS.get(td.msgtype)
                     or tuple(f"c{i}" for i in range(vals.shape[1])))
            for j, name in enumerate(names):
                data[name] = vals[:, j]
                if name not in columns:
                    columns.append(name)
        parts.append(pd.DataFrame(data))
    frame = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame(
        {"topic": [], "msgtype": [], "t_ns": [], "log_time_ns": []})
    ordered = ["topic", "msgtype", "t_ns", "log_time_ns"] + columns
    if "text" in frame.columns:
        ordered.append("text")
    frame = frame.reindex(columns=[c for c in ordered if c in frame.columns])
    frame = frame.sort_values(["log_time_ns"], kind="stable").reset_index(drop=True)
    p = Path(path)
    if fmt == "csv":
        frame.to_csv(p, index=False)
    else:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pandas(frame, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[METADATA_KEY] = json.dumps({k: dict(v) for k, v in recording.metadata.items()},
                                        sort_keys=True).encode("utf-8")
        pq.write_table(table.replace_schema_metadata(meta), p)
    return p
