"""ROS 2 bag directories (``metadata.yaml`` + sqlite3 ``.db3`` or ``.mcap`` storage files).

``metadata.yaml`` (read with a safe YAML loader) gives the storage plugin, the storage files,
compression and ``custom_data``. Reading a topic:

- sqlite3 storage: one SQL query per storage file for the topic's rows inside the time window
  (``SELECT timestamp, data FROM messages WHERE topic_id = ? ...``, fetched in batches), then
  the vectorised CDR decoder of :mod:`ilctool.io.ros` on each batch;
- mcap storage: :class:`~ilctool.io.readers.mcap_reader.McapReader` on each file.

``compression_mode: message`` (each blob zstd-compressed) is decompressed per message, a topic
to at most ``inflight_bytes`` in all; ``compression_mode: file`` storage files are decompressed
into a temporary directory on open, all of a bag's files together within ``expansion_bytes``
and the free disk; the directory is removed on close (also when opening fails), and one left
by a killed process is removed by the next expansion. ``metadata.yaml`` may list at most
``file_count`` storage files, each once (:mod:`ilctool.io.limits`).
``custom_data`` values that are JSON objects (as :mod:`ilctool.io.writers` stores the metadata
records) become metadata records; other keys are gathered under ``"rosbag2.custom_data"``.
"""

from __future__ import annotations

import functools
import json
import os
import sqlite3
import tempfile
from collections.abc import Generator
from pathlib import Path, PurePath
from typing import Any

import numpy as np

from ilctool.errors import LogFormatError
from ilctool.io import compression, limits
from ilctool.io.inputs import check_input
from ilctool.io.readers.base import (
    Batch,
    BatchedReader,
    Stamp,
    check_stamp,
    finish_signal,
    guarded,
    missing_topic,
    split_records,
)
from ilctool.io.ros.definitions import normalize_msgtype
from ilctool.io.ros.fallback import deserializer
from ilctool.io.ros.payloads import Payloads
from ilctool.io.signals import FIELDS, Signal, TopicInfo

__all__ = ["Rosbag2Reader", "custom_data_records"]

#: Name prefix of the temporary directories ``compression_mode: file`` bags expand into
#: (followed by the pid of the reading process).
_TMP_PREFIX = "ilctool-rosbag2-"


def _remove_stale_expansions() -> None:
    """Remove expansion directories of processes that no longer run (a killed reader)."""
    import shutil

    base = tempfile.gettempdir()
    try:
        entries = [e for e in os.scandir(base) if e.name.startswith(_TMP_PREFIX)]
    except OSError:
        return
    for entry in entries[:1000]:
        pid = entry.name[len(_TMP_PREFIX):].partition("-")[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
            continue  # still running
        except ProcessLookupError:
            pass
        except (PermissionError, OverflowError, ValueError):
            continue
        if entry.is_dir(follow_symlinks=False):
            shutil.rmtree(entry.path, ignore_errors=True)


class _NotTable(ValueError):
    """A storage file whose topics / messages are not plain tables."""

_BATCH_ROWS = 200_000


def custom_data_records(custom: Any) -> dict[str, dict[str, str]]:
    """Metadata records from rosbag2 ``custom_data`` (name -> JSON object of strings)."""
    if not isinstance(custom, dict):
        return {}
    return split_records(custom, loose_name="rosbag2.custom_data", as_text=_as_text,
                         as_record=_json_object)


def _as_text(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value)


def _json_object(value: Any) -> Any:
    """The JSON value ``value`` holds if it is a string of valid JSON, else ``None``."""
    if not isinstance(value, str):
        return None
    try:
        return json.loads(value)
    except ValueError:
        return None


#: Deepest nesting accepted in metadata.yaml (rosbag2 writes 4 levels).
_YAML_DEPTH = 64


def _load_metadata(bag: str, path: Path) -> Any:
    """``metadata.yaml`` parsed safely: size-bounded (``text_bytes``), no anchors or aliases
    (rosbag2 writes none; expanding them is how a small file becomes gigabytes), bounded
    nesting; then loaded with the safe loader."""
    from ruamel.yaml import YAML
    from ruamel.yaml.error import YAMLError
    from ruamel.yaml.events import AliasEvent, CollectionEndEvent, CollectionStartEvent

    size = path.stat().st_size
    limits.check(f"{bag}: metadata.yaml", size, limits.current().text_bytes, "text_bytes")
    try:
        text = path.read_text(encoding="utf-8")
        yaml = YAML(typ="safe", pure=True)
        depth = 0
        for event in yaml.parse(text):
            if isinstance(event, AliasEvent) or getattr(event, "anchor", None) is not None:
                raise LogFormatError(f"{bag}: metadata.yaml uses YAML anchors or aliases, "
                                     "which rosbag2 never writes")
            if isinstance(event, CollectionStartEvent):
                depth += 1
                if depth > _YAML_DEPTH:
                    raise LogFormatError(f"{bag}: metadata.yaml nests deeper than "
                                         f"{_YAML_DEPTH} levels")
            elif isinstance(event, CollectionEndEvent):
                depth -= 1
        return yaml.load(text)
    except (YAMLError, UnicodeDecodeError, ValueError) as err:
        if isinstance(err, LogFormatError):
            raise
        raise LogFormatError(f"{bag}: metadata.yaml is not valid YAML "
                             f"({type(err).__name__})") from None


class _Sqlite:
    """One ``.db3`` storage file, opened read-only (URI ``mode=ro``, ``immutable``).

    Only real tables are queried (``topics``, ``messages``, ``message_definitions`` must be
    ``type = 'table'`` in ``sqlite_master``, not views nor virtual tables, whose queries could
    run for ever); the small tables are row-counted against ``table_rows`` before they are
    read, and no value longer than ``unit_bytes`` is returned (``SQLITE_LIMIT_LENGTH``).
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        uri = f"file:{path.as_posix()}?mode=ro&immutable=1"
        self.db = sqlite3.connect(uri, uri=True, check_same_thread=False)
        lim = limits.current()
        try:
            self.db.setlimit(sqlite3.SQLITE_LIMIT_LENGTH, min(lim.unit_bytes, 2**31 - 1))
            kinds: dict[str, tuple[str, str]] = {}
            for name, typ, sql in self.db.execute(
                "SELECT name, type, sql FROM sqlite_master WHERE name IN "
                "('topics', 'messages', 'message_definitions')"
            ):
                kinds[str(name)] = (str(typ), str(sql or ""))
            for name in ("topics", "messages", "message_definitions"):
                typ, sql = kinds.get(name, ("table", ""))
                if typ != "table" or sql.lstrip().upper().startswith("CREATE VIRTUAL"):
                    raise _NotTable(f"{path.name}: {name} is a {typ}, not a table")
            if "topics" not in kinds or "messages" not in kinds:
                raise _NotTable(f"{path.name}: no topics or messages table")
            self._check_rows("topics", lim.table_rows)
            rows = self.db.execute("SELECT id, name, type FROM topics").fetchall()
            self.topics = {str(name): (int(tid), str(typ)) for tid, name, typ in rows}
            self.msgdefs: dict[str, str] = {}
            if "message_definitions" in kinds:
                self._check_rows("message_definitions", lim.table_rows)
                for typ, enc, text in self.db.execute(
                    "SELECT topic_type, encoding, encoded_message_definition "
                    "FROM message_definitions"
                ):
                    if enc == "ros2msg":
                        self.msgdefs[str(typ)] = str(text)
        except BaseException:
            self.db.close()
            raise

    def _check_rows(self, table: str, bound: int) -> None:
        """Refuse ``table`` if it holds more than ``bound`` rows (counted up to bound + 1)."""
        (n,) = self.db.execute(
            f"SELECT COUNT(*) FROM (SELECT 1 FROM {table} LIMIT ?)", (bound + 1,)  # noqa: S608
        ).fetchone()
        limits.check(f"{self.path.name}: rows of table {table}", int(n), bound, "table_rows",
                     nbytes=False)

    @functools.cached_property
    def stats(self) -> dict[int, tuple[int, int, int]]:
        """topic id -> (count, first, last log time); one scan of the table, done on demand."""
        return {
            int(tid): (int(n), int(t0), int(t1))
            for tid, n, t0, t1 in self.db.execute(
                "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages "
                "GROUP BY topic_id"
            )
        }

    def rows(self, tid: int, start_ns: int | None, end_ns: int | None):
        query = "SELECT timestamp, data FROM messages WHERE topic_id = ?"
        args: list[int] = [tid]
        if start_ns is not None:
            query += " AND timestamp >= ?"
            args.append(int(start_ns))
        if end_ns is not None:
            query += " AND timestamp < ?"
            args.append(int(end_ns))
        # rowid order (a sequential scan); the reader sorts by log time afterwards
        cur = self.db.execute(query, args)
        while True:
            try:
                batch = cur.fetchmany(_BATCH_ROWS)
            except sqlite3.DataError as err:  # a blob over SQLITE_LIMIT_LENGTH
                lim = limits.current().unit_bytes
                raise limits.exceeded(f"{self.path.name}: a message ({err})", None, lim,
                                      "unit_bytes") from None
            if not batch:
                return
            yield batch

    def close(self) -> None:
        self.db.close()


class Rosbag2Reader(BatchedReader):
    """Reader for rosbag2 directories (formats ``rosbag2`` and ``rosbag2-mcap``).

    sqlite3 storage is read through :class:`~ilctool.io.readers.base.BatchedReader`; mcap
    storage delegates to one :class:`~ilctool.io.readers.mcap_reader.McapReader` per file.
    """

    format = "rosbag2"
    corrupt_label = "corrupt rosbag2 bag"
    corrupt_errors = (compression.DecompressError,)

    def __init__(self, path: Path | str) -> None:
        super().__init__(path)
        self._stores: list[Any] = []
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        self._topics: list[TopicInfo] | None = None
        self._open_or_fail()

    def _open(self) -> None:
        meta_path = self.path / "metadata.yaml"
        if not self.path.is_dir():
            raise LogFormatError(f"{self.path.name}: a rosbag2 bag is a directory")
        if not meta_path.is_file():
            raise LogFormatError(f"{self.path.name}: directory without metadata.yaml is not a "
                                 "rosbag2 bag")
        doc = _load_metadata(self.path.name, meta_path)
        info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
        if not isinstance(info, dict):
            raise LogFormatError(f"{self.path.name}: metadata.yaml lacks "
                                 "rosbag2_bagfile_information")
        storage = info.get("storage_identifier")
        if storage not in ("sqlite3", "mcap"):
            raise LogFormatError(f"{self.path.name}: unsupported rosbag2 storage {storage!r}")
        self.storage = storage
        self.format = "rosbag2" if storage == "sqlite3" else "rosbag2-mcap"
        self.compression_mode = str(info.get("compression_mode") or "").lower()
        if self.compression_mode == "none":
            self.compression_mode = ""
        fmt = str(info.get("compression_format") or "")
        if self.compression_mode and fmt != "zstd":
            raise LogFormatError(f"{self.path.name}: unsupported compression {fmt!r}")
        if self.compression_mode not in ("", "file", "message"):
            raise LogFormatError(f"{self.path.name}: unknown compression mode "
                                 f"{self.compression_mode!r}")
        if self.compression_mode == "message" and storage != "sqlite3":
            raise LogFormatError(f"{self.path.name}: per-message compression is only "
                                 "supported with sqlite3 storage")
        self._custom = custom_data_records(info.get("custom_data"))
        self._declared: dict[str, str] = {}
        for entry in info.get("topics_with_message_count") or []:
            tm = entry.get("topic_metadata", {}) if isinstance(entry, dict) else {}
            if isinstance(tm, dict) and "name" in tm:
                self._declared[str(tm["name"])] = normalize_msgtype(str(tm.get("type", "")))
                if tm.get("serialization_format", "cdr") != "cdr":
                    raise LogFormatError(f"{self.path.name}: topic {tm['name']} is not CDR")
        files = info.get("relative_file_paths") or []
        if not isinstance(files, list) or not files:
            raise LogFormatError(f"{self.path.name}: metadata.yaml lists no storage files")
        limits.check(f"{self.path.name}: storage files listed", len(files),
                     limits.current().file_count, "file_count", nbytes=False)
        paths = [self.path / PurePath(str(x)).name for x in files]
        names = [p.name for p in paths]
        dups = sorted({n for n in names if names.count(n) > 1})
        if dups:
            raise LogFormatError(f"{self.path.name}: metadata.yaml lists a storage file more "
                                 f"than once: {', '.join(dups[:5])}")
        for p in paths:
            check_input(p, what="rosbag2 storage file", error=LogFormatError,
                        directory_ok=False)
        missing = [p.name for p in paths if not p.is_file()]
        if missing:
            raise LogFormatError(f"{self.path.name}: storage files missing: {', '.join(missing)}")
        if self.compression_mode == "file":
            paths = self._decompress_files(paths)
        for p in paths:
            if storage == "sqlite3":
                self._stores.append(self._open_sqlite(p))
            else:
                from ilctool.io.readers.mcap_reader import McapReader

                self._stores.append(McapReader(p))

    def _open_sqlite(self, p: Path) -> _Sqlite:
        with p.open("rb") as fh:
            head = fh.read(16)
        if head != b"SQLite format 3\x00":
            raise LogFormatError(f"{self.path.name}: {p.name} is not an SQLite database")
        try:
            return _Sqlite(p)
        except _NotTable as err:
            raise LogFormatError(f"{self.path.name}: {err}; not a rosbag2 database") from None
        except sqlite3.Error as err:
            raise LogFormatError(f"{self.path.name}: {p.name}: corrupt database ({err})") from None

    def _decompress_files(self, paths: list[Path]) -> list[Path]:
        """Expand ``compression_mode: file`` storage files into a temporary directory, each
        bounded (:meth:`~ilctool.io.limits.Limits.expansion_for` its size) before writing."""
        _remove_stale_expansions()
        self._tmp = tempfile.TemporaryDirectory(prefix=f"{_TMP_PREFIX}{os.getpid()}-")
        lim = limits.current()
        out = []
        left = lim.expansion_bytes  # for all the files of the bag together
        for p in paths:
            dst = Path(self._tmp.name) / (p.stem if p.suffix == ".zstd" else p.name)
            with p.open("rb") as src, dst.open("wb") as fh:
                cap = min(left, lim.expansion_for(p.stat().st_size))
                st = os.statvfs(self._tmp.name)
                if st.f_bavail * st.f_frsize < cap:  # the disk fills before the budget
                    cap = max(0, st.f_bavail * st.f_frsize - (64 << 20))
                left -= compression.zstd_to_file(src, fh, p.stat().st_size,
                                                 f"{p.name} once decompressed", cap=cap)
            out.append(dst)
        return out

    def close(self) -> None:
        stores, self._stores = self._stores, []
        for s in stores:
            try:
                s.close()
            except Exception:  # noqa: S110 - closing a broken file must not raise
                pass
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    # -- public ------------------------------------------------------------------------------
    @guarded
    def topics(self) -> list[TopicInfo]:
        if self._topics is None:
            acc: dict[str, list[Any]] = {}
            for name, typ in self._declared.items():
                acc[name] = [typ, 0, None, None]
            for store in self._stores:
                items: list[tuple[str, str, int, int | None, int | None]]
                if isinstance(store, _Sqlite):
                    items = []
                    for name, (tid, typ) in store.topics.items():
                        n, t0, t1 = store.stats.get(tid, (0, None, None))
                        items.append((name, normalize_msgtype(typ), n, t0, t1))
                else:
                    items = [(i.topic, i.msgtype, i.count, i.start_ns, i.end_ns)
                             for i in store.topics()]
                for name, typ, n, t0, t1 in items:
                    a = acc.setdefault(name, [typ, 0, None, None])
                    a[1] += n
                    if t0 is not None:
                        a[2] = t0 if a[2] is None else min(a[2], t0)
                    if t1 is not None:
                        a[3] = t1 if a[3] is None else max(a[3], t1)
            self._topics = sorted(
                (TopicInfo(k, v[0], int(v[1]), v[2], v[3]) for k, v in acc.items()),
                key=lambda i: i.topic,
            )
        return list(self._topics)

    @guarded
    def metadata(self) -> dict[str, dict[str, str]]:
        records: dict[str, dict[str, str]] = {}
        for store in self._stores:
            if not isinstance(store, _Sqlite):
                for k, v in store.metadata().items():
                    if k != "rosbag2":  # rosbag2's own copy of metadata.yaml
                        records[k] = v
        records.update({k: dict(v) for k, v in self._custom.items()})
        return records

    def _msgtype(self, topic: str) -> str:
        """The topic's type from metadata.yaml or the storage files (no table scan)."""
        if topic in self._declared:
            return self._declared[topic]
        for store in self._stores:
            if isinstance(store, _Sqlite):
                if topic in store.topics:
                    return normalize_msgtype(store.topics[topic][1])
            elif topic in {c.topic for c in store.channels.values()}:
                return next(c.msgtype for c in store.channels.values() if c.topic == topic)
        raise missing_topic(self.path, topic, [i.topic for i in self.topics()])

    def _source(self, topic: str) -> tuple[str, tuple[str, str]]:
        msgtype = self._msgtype(topic)
        return msgtype, (topic, msgtype)

    def _batches(
        self, source: tuple[str, str], start_ns: int | None, end_ns: int | None,
    ) -> tuple[None, Generator[Batch, None, None]]:
        return None, self._sqlite_batches(*source, start_ns, end_ns)

    def _sqlite_batches(
        self, topic: str, msgtype: str, start_ns: int | None, end_ns: int | None,
    ) -> Generator[Batch, None, None]:
        lim = limits.current()
        total = expanded = 0
        for store in self._stores:
            entry = store.topics.get(topic)
            if entry is None:
                continue
            tid, typ = entry
            deserialize = _lazy_deserializer(msgtype, store.msgdefs.get(typ))
            for rows in store.rows(tid, start_ns, end_ns):
                total += len(rows)
                limits.check(f"topic {topic}: messages to read", total, lim.index_entries,
                             "index_entries", nbytes=False)
                stamps, raw = zip(*rows, strict=True)
                times = np.array(stamps, dtype=np.int64)
                blobs: list[bytes] = list(raw)
                if self.compression_mode == "message":
                    # expanded a message at a time: a batch is handed on every unit_bytes / 2
                    # of output, and a topic expands to at most inflight_bytes in all
                    start, pending, out = 0, 0, []
                    for i, blob in enumerate(blobs):
                        piece = compression.zstd_bounded(blob, f"topic {topic}: a compressed "
                                                               "message")
                        expanded += len(piece)
                        limits.check(f"topic {topic}: decompressed messages", expanded,
                                     lim.inflight_bytes, "inflight_bytes")
                        out.append(piece)
                        pending += len(piece)
                        if pending >= lim.unit_bytes // 2:
                            for a, b in _spans(out, lim.unit_bytes // 2):
                                yield (times[start + a:start + b], Payloads.from_bytes(out[a:b]),
                                       deserialize)
                            start, pending, out = i + 1, 0, []
                    blobs, times = out, times[start:]
                for a, b in _spans(blobs, lim.unit_bytes // 2):
                    yield (times[a:b], Payloads.from_bytes(blobs[a:b]), deserialize)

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
        if self.storage != "mcap":
            return super().read(topic, start_ns=start_ns, end_ns=end_ns, stamp=stamp,
                                child_frame=child_frame)
        check_stamp(stamp)
        return self._read_mcap(topic, self._msgtype(topic), start_ns, end_ns, stamp,
                               child_frame)

    def _read_mcap(self, topic: str, msgtype: str, start_ns: int | None, end_ns: int | None,
                   stamp: Stamp, child_frame: str | None) -> Signal:
        parts = []
        for store in self._stores:
            if any(i.topic == topic for i in store.topics()):
                parts.append(store.read(topic, start_ns=start_ns, end_ns=end_ns, stamp=stamp,
                                        child_frame=child_frame))
        if len(parts) == 1:
            return parts[0]
        if not parts:
            return finish_signal(topic, msgtype, FIELDS.get(msgtype, ()), np.zeros(0, np.int64),
                                 None, np.zeros((0, len(FIELDS.get(msgtype, ())))), stamp=stamp)
        if len({p.fields for p in parts}) > 1:
            raise LogFormatError(f"{self.path.name}: topic {topic}: columns differ between "
                                 "storage files")
        return finish_signal(
            topic, msgtype, parts[0].fields, np.concatenate([p.log_time_ns for p in parts]),
            np.concatenate([p.t_ns for p in parts]), np.concatenate([p.values for p in parts]),
            stamp="header",
        )

    @guarded
    def read_strings(self, topic: str) -> list[tuple[int, str]]:
        if self.storage != "mcap":
            return super().read_strings(topic)
        self._require_string(topic, self._msgtype(topic))
        out: list[tuple[int, str]] = []
        for store in self._stores:
            if any(i.topic == topic for i in store.topics()):
                out.extend(store.read_strings(topic))
        out.sort(key=lambda x: x[0])
        return out


def _spans(blobs: list[bytes], cap: int) -> list[tuple[int, int]]:
    """``[a, b)`` row ranges whose payload matrix (rows x longest payload) stays within ``cap``
    bytes (a row longer than ``cap`` gets a range of its own)."""
    n = len(blobs)
    longest = max((len(b) for b in blobs), default=0)
    if n * longest <= cap:
        return [(0, n)]
    out: list[tuple[int, int]] = []
    a, width = 0, 0
    for i, b in enumerate(blobs):
        w = max(width, len(b))
        if i > a and (i - a + 1) * w > cap:
            out.append((a, i))
            a, w = i, len(b)
        width = w
    out.append((a, n))
    return out


def _lazy_deserializer(msgtype: str, definition: str | None):
    state: dict[str, Any] = {}

    def call(raw: bytes) -> Any:
        if "f" not in state:
            state["f"] = deserializer(msgtype, definition, ros1=False)
        return state["f"](raw)

    call.definition = definition  # type: ignore[attr-defined]  # for ros.dispatch.decode_batch
    return call
