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

Both readers load the table once when opened (pandas, pyarrow; imported lazily). Anything that
fails to parse is a :class:`~ilctool.errors.LogFormatError` naming the file.
"""

from __future__ import annotations

import csv
import json
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import IlcError, LogFormatError
from ilctool.io.readers.base import (
    LogReader,
    Stamp,
    check_stamp,
    finish_signal,
    missing_topic,
)
from ilctool.io.signals import FIELDS, Recording, Signal, TopicInfo

__all__ = ["CsvReader", "ParquetReader", "TabularReader", "write_table", "METADATA_KEY"]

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

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)
        name = self.path.name
        if not self.path.is_file():
            raise LogFormatError(f"{name}: no such file" if not self.path.exists()
                                 else f"{name}: not a file")
        self._meta: dict[str, dict[str, str]] = {}
        try:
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

    def _fail(self, problem: str) -> LogFormatError:
        return LogFormatError(f"{self.path.name}: {problem}")

    def _int_column(self, frame: Any, ns_col: str, s_col: str) -> np.ndarray | None:
        import pandas as pd

        if ns_col in frame.columns:
            col = frame[ns_col]
            if col.isna().any():
                raise self._fail(f"column {ns_col} has empty cells")
            if pd.api.types.is_integer_dtype(col.dtype):
                return col.to_numpy(dtype=np.int64)
            num = pd.to_numeric(col, errors="coerce")
            if num.isna().any():
                raise self._fail(f"column {ns_col} holds non-numeric values")
            arr = num.to_numpy(dtype=np.float64)
            if not np.all(arr == np.round(arr)) or np.any(np.abs(arr) > 9.2e18):
                raise self._fail(f"column {ns_col} must hold integer nanoseconds")
            return arr.astype(np.int64)
        if s_col in frame.columns:
            num = pd.to_numeric(frame[s_col], errors="coerce")
            arr = num.to_numpy(dtype=np.float64)
            if not np.all(np.isfinite(arr)) or np.any(np.abs(arr) > 9.2e9):
                raise self._fail(f"column {s_col} has empty, non-numeric or huge values")
            return np.round(arr * 1e9).astype(np.int64)
        return None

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
        t_ns = self._int_column(frame, "t_ns", "t_s")
        if t_ns is None:
            cols = ", ".join(list(frame.columns)[:8]) or "(none)"
            raise self._fail(f"no time column t_ns or t_s (columns: {cols})")
        if t_ns.size == 0:
            raise self._fail("no rows")
        log_ns = self._int_column(frame, "log_time_ns", "log_t_s")
        log_ns = t_ns if log_ns is None else log_ns
        if "topic" in frame.columns:
            return self._parse_long(frame, t_ns, log_ns)
        return self._parse_wide(frame, t_ns, log_ns)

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

        if self.path.stat().st_size == 0:
            raise self._fail("empty file")
        with self.path.open("rb") as fh:
            head = fh.read(4096)
        if b"\x00" in head:
            raise self._fail("not a CSV file (binary content)")
        first = head.decode("utf-8", errors="replace").lstrip("\r\n").splitlines()
        if first:
            names = [c.strip() for c in next(csv.reader([first[0]]), [])]
            dups = sorted({c for c in names if names.count(c) > 1})
            if dups:  # pandas would silently rename them x.1, x.2
                raise self._fail(f"duplicate column names {', '.join(dups)}")
        try:
            with warnings.catch_warnings():
                # a row with more cells than the header: pandas only warns and drops data
                warnings.simplefilter("error", pd.errors.ParserWarning)
                return pd.read_csv(
                    self.path, dtype={"topic": str, "msgtype": str, "text": str},
                    encoding="utf-8", low_memory=False, skipinitialspace=True, index_col=False,
                )
        except pd.errors.EmptyDataError:
            raise self._fail("empty file (no header row)") from None


class ParquetReader(TabularReader):
    """A Parquet log (layouts in the module docstring)."""

    format = "parquet"
    _what = "Parquet log"

    def _load(self) -> Any:
        import pyarrow.parquet as pq

        if self.path.stat().st_size == 0:
            raise self._fail("empty file")
        table = pq.read_table(self.path)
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
