"""Write a :class:`~ilctool.io.signals.Recording` as a flight log real tools open.

Formats (:data:`FORMATS`):

``mcap``
    One ``.mcap`` file in the ROS 2 profile, written by the vectorised writer of this module:
    profile ``ros2``; one schema per type (name ``pkg/msg/Type``, encoding ``ros2msg``, data =
    the concatenated ``.msg`` definition as rosbag2 stores it); channels with message encoding
    ``cdr`` and metadata ``offered_qos_profiles`` (rosbag2's YAML, reliable / volatile /
    keep-last); zstd-compressed chunks (1 MiB uncompressed) each followed by its message index
    records; the recording metadata as MCAP metadata records; a summary section (schemas,
    channels, statistics, metadata indexes, chunk indexes) with summary offsets and CRCs.
``rosbag2``
    A ROS 2 bag directory with sqlite3 storage, written with ``rosbags.rosbag2.Writer``
    (metadata version 8); metadata records go to ``custom_data`` (name -> JSON object).
``rosbag2-mcap``
    The same with rosbag2's mcap storage plugin.
``rosbag1``
    A ROS 1 ``.bag`` (version 2.0, lz4 chunks) written with ``rosbags.rosbag1.Writer``; ROS 1
    has no metadata records, so the simulator also writes the ``/ilc/metadata`` String topic.

Messages are serialised per topic in one vectorised step (:func:`ilctool.io.readers.encode`)
and written in log-time order. Every format is written into a temporary path beside the target
and renamed into place at the end, so a failed write never leaves a partial log, and an existing
log is replaced only with ``force=True``.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ilctool._version import package_version
from ilctool.errors import IlcError, LogFormatError, OutputExistsError
from ilctool.io.outputs import staged_output
from ilctool.io.ros.definitions import MD5, RIHS01, msgdef
from ilctool.io.ros.encode import ENCODABLE, encode
from ilctool.io.ros.payloads import Payloads
from ilctool.io.signals import Recording

__all__ = ["FORMATS", "QOS_PROFILES_YAML", "write_log", "write_mcap"]

#: ``offered_qos_profiles`` channel metadata as rosbag2 (Humble) writes it: one publisher,
#: keep-last 10, reliable, volatile, automatic liveliness, infinite durations.
QOS_PROFILES_YAML = (
    "- history: 1\n"
    "  depth: 10\n"
    "  reliability: 1\n"
    "  durability: 2\n"
    "  deadline:\n"
    "    sec: 9223372036\n"
    "    nsec: 854775807\n"
    "  lifespan:\n"
    "    sec: 9223372036\n"
    "    nsec: 854775807\n"
    "  liveliness: 1\n"
    "  liveliness_lease_duration:\n"
    "    sec: 9223372036\n"
    "    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false"
)

_MAGIC = b"\x89MCAP0\r\n"
_CHUNK_BYTES = 1 << 20

# MCAP opcodes
_HEADER, _FOOTER, _SCHEMA, _CHANNEL, _MESSAGE, _CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
_MESSAGE_INDEX, _CHUNK_INDEX, _STATISTICS, _METADATA = 0x07, 0x08, 0x0B, 0x0C
_METADATA_INDEX, _SUMMARY_OFFSET, _DATA_END = 0x0D, 0x0E, 0x0F

#: packed header of a Message record: opcode, record length, channel id, sequence, log time,
#: publish time (31 bytes, followed by the payload).
_MSG_HEADER = np.dtype(
    [("op", "u1"), ("len", "<u8"), ("channel", "<u2"), ("seq", "<u4"), ("log", "<u8"),
     ("pub", "<u8")]
)
_MSG_HEADER_BYTES = _MSG_HEADER.itemsize  # 31


@dataclass(frozen=True, eq=False)
class _Encoded:
    """One topic, serialised."""

    topic: str
    msgtype: str
    log_time_ns: np.ndarray  # (n,) int64
    payloads: Payloads


# ---------------------------------------------------------------------------------------------
# MCAP
# ---------------------------------------------------------------------------------------------


def _u16(v: int) -> bytes:
    return struct.pack("<H", v)


def _u32(v: int) -> bytes:
    return struct.pack("<I", v)


def _u64(v: int) -> bytes:
    return struct.pack("<Q", v)


def _str(text: str) -> bytes:
    raw = text.encode("utf-8")
    return _u32(len(raw)) + raw


def _strmap(items: Mapping[str, str]) -> bytes:
    body = b"".join(_str(str(k)) + _str(str(v)) for k, v in sorted(items.items()))
    return _u32(len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


class _Out:
    """A file being written, tracking the offset of each record written."""

    def __init__(self, fh) -> None:  # noqa: ANN001 - a binary file object
        self.fh = fh
        self.pos = 0

    def write(self, data: bytes) -> int:
        start = self.pos
        self.fh.write(data)
        self.pos += len(data)
        return start


def _chunk_records(
    encs: Sequence[_Encoded], chan: np.ndarray, src: np.ndarray, row: np.ndarray,
    log_t: np.ndarray, seq: np.ndarray, rec_len: np.ndarray,
) -> np.ndarray:
    """The uncompressed records of one chunk (messages given in chunk order)."""
    m = chan.shape[0]
    starts = np.zeros(m, dtype=np.int64)
    np.cumsum(rec_len[:-1], out=starts[1:])
    total = int(starts[-1] + rec_len[-1])
    out = np.empty(total, dtype=np.uint8)
    hdr = np.empty(m, dtype=_MSG_HEADER)
    hdr["op"] = _MESSAGE
    hdr["len"] = rec_len - 9
    hdr["channel"] = chan
    hdr["seq"] = seq
    hdr["log"] = log_t
    hdr["pub"] = log_t
    hview = hdr.view(np.uint8).reshape(m, _MSG_HEADER_BYTES)
    topics = np.unique(src)
    if topics.shape[0] == 1 and np.all(rec_len == rec_len[0]):
        # one fixed-size topic: the chunk is a plain (m, record) matrix
        enc = encs[int(topics[0])]
        width = int(rec_len[0])
        mat = out.reshape(m, width)
        mat[:, :_MSG_HEADER_BYTES] = hview
        mat[:, _MSG_HEADER_BYTES:] = enc.payloads.mat[row, : width - _MSG_HEADER_BYTES]
        return out
    out[starts[:, None] + np.arange(_MSG_HEADER_BYTES)] = hview
    for ti in topics:
        sel = np.flatnonzero(src == ti)
        enc = encs[int(ti)]
        lens = enc.payloads.lens[row[sel]]
        width = int(lens.max()) if lens.shape[0] else 0
        if width == 0:
            continue
        if np.all(lens == width):
            dst = (starts[sel] + _MSG_HEADER_BYTES)[:, None] + np.arange(width)
            out[dst] = enc.payloads.mat[row[sel], :width]
        else:
            for i, r in zip(sel.tolist(), row[sel].tolist(), strict=True):
                a = int(starts[i]) + _MSG_HEADER_BYTES
                length = int(enc.payloads.lens[r])
                out[a : a + length] = enc.payloads.mat[r, :length]
    return out


def _write_mcap(
    path: Path,
    encs: Sequence[_Encoded],
    metadata: Mapping[str, Mapping[str, str]],
    *,
    chunk_bytes: int = _CHUNK_BYTES,
    compression: str = "zstd",
    zstd_level: int = 3,
) -> None:
    if compression == "zstd":
        import zstandard

        compressor = zstandard.ZstdCompressor(level=zstd_level)
        compress: Callable[[bytes], bytes] = compressor.compress
    elif compression == "":
        compress = bytes
    else:
        raise ValueError(f"unsupported MCAP compression {compression!r}")

    # schema ids per type, channel ids per topic (1-based; 0 means "no schema")
    schema_ids: dict[str, int] = {}
    for e in encs:
        schema_ids.setdefault(e.msgtype, len(schema_ids) + 1)
    schema_recs = [
        _record(_SCHEMA, _u16(sid) + _str(mt) + _str("ros2msg")
                + _u32(len(d := msgdef(mt, 2).encode())) + d)
        for mt, sid in schema_ids.items()
    ]
    channel_recs = [
        _record(_CHANNEL, _u16(ci + 1) + _u16(schema_ids[e.msgtype]) + _str(e.topic) + _str("cdr")
                + _strmap({"offered_qos_profiles": QOS_PROFILES_YAML}))
        for ci, e in enumerate(encs)
    ]

    # all messages in log-time order (ties: topic order, then as given)
    counts = [len(e.log_time_ns) for e in encs]
    total = int(sum(counts))
    if total:
        log_t = np.concatenate([np.asarray(e.log_time_ns, dtype=np.int64) for e in encs])
        src = np.repeat(np.arange(len(encs)), counts)
        row = np.concatenate([np.arange(c) for c in counts])
        rec_len = np.concatenate([e.payloads.lens for e in encs]) + _MSG_HEADER_BYTES
        order = np.argsort(log_t, kind="stable")
        log_t, src, row, rec_len = log_t[order], src[order], row[order], rec_len[order]
        seq = row % 2**32
        chan = src + 1
        before = np.cumsum(rec_len) - rec_len
        chunk_of = before // chunk_bytes
        bounds = np.flatnonzero(np.diff(chunk_of)) + 1
        edges = [0, *bounds.tolist(), total]
    else:
        edges = [0]

    with path.open("wb") as fh:
        out = _Out(fh)
        out.write(_MAGIC)
        out.write(_record(_HEADER, _str("ros2") + _str(f"ilctool {package_version()}")))
        for rec in schema_recs + channel_recs:
            out.write(rec)
        chunk_indexes: list[bytes] = []
        channel_counts = np.zeros(len(encs) + 1, dtype=np.int64)
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            c_chan, c_t = chan[a:b], log_t[a:b]
            records = _chunk_records(encs, c_chan, src[a:b], row[a:b], c_t, seq[a:b],
                                     rec_len[a:b])
            raw = records.tobytes()
            packed = compress(raw)
            t0, t1 = int(c_t.min()), int(c_t.max())
            body = (_u64(t0) + _u64(t1) + _u64(len(raw)) + _u32(zlib.crc32(raw))
                    + _str(compression) + _u64(len(packed)))
            chunk_start = out.write(struct.pack("<BQ", _CHUNK, len(body) + len(packed)) + body)
            out.write(packed)
            chunk_len = out.pos - chunk_start
            starts = np.zeros(b - a, dtype=np.int64)
            np.cumsum(rec_len[a : b - 1], out=starts[1:])
            index_offsets: dict[int, int] = {}
            index_start = out.pos
            for cid in np.unique(c_chan).tolist():
                sel = c_chan == cid
                pairs = np.empty((int(sel.sum()), 2), dtype="<u8")
                pairs[:, 0] = c_t[sel]
                pairs[:, 1] = starts[sel]
                arr = pairs.tobytes()
                index_offsets[cid] = out.write(
                    _record(_MESSAGE_INDEX, _u16(cid) + _u32(len(arr)) + arr)
                )
                channel_counts[cid] += pairs.shape[0]
            offsets_map = b"".join(_u16(k) + _u64(v) for k, v in sorted(index_offsets.items()))
            chunk_indexes.append(_record(
                _CHUNK_INDEX,
                _u64(t0) + _u64(t1) + _u64(chunk_start) + _u64(chunk_len)
                + _u32(len(offsets_map)) + offsets_map + _u64(out.pos - index_start)
                + _str(compression) + _u64(len(packed)) + _u64(len(raw)),
            ))
        metadata_indexes: list[bytes] = []
        for name, values in metadata.items():
            rec = _record(_METADATA, _str(str(name)) + _strmap({str(k): str(v)
                                                                for k, v in values.items()}))
            off = out.write(rec)
            metadata_indexes.append(_record(_METADATA_INDEX, _u64(off) + _u64(len(rec))
                                            + _str(str(name))))
        out.write(_record(_DATA_END, _u32(0)))

        # summary section
        summary_start = out.pos
        crc = 0
        groups: list[tuple[int, int, int]] = []

        def emit(op: int, recs: Sequence[bytes]) -> None:
            nonlocal crc
            if not recs:
                return
            start = out.pos
            for r in recs:
                out.write(r)
                crc = zlib.crc32(r, crc)
            groups.append((op, start, out.pos - start))

        stat_map = b"".join(_u16(cid) + _u64(int(channel_counts[cid]))
                            for cid in range(1, len(encs) + 1))
        stats = _record(
            _STATISTICS,
            _u64(total) + _u16(len(schema_ids)) + _u32(len(encs)) + _u32(0)
            + _u32(len(metadata_indexes)) + _u32(len(chunk_indexes))
            + _u64(int(log_t.min()) if total else 0) + _u64(int(log_t.max()) if total else 0)
            + _u32(len(stat_map)) + stat_map,
        )
        emit(_SCHEMA, schema_recs)
        emit(_CHANNEL, channel_recs)
        emit(_STATISTICS, [stats])
        emit(_METADATA_INDEX, metadata_indexes)
        emit(_CHUNK_INDEX, chunk_indexes)
        offsets_start = out.pos
        offset_recs = [_record(_SUMMARY_OFFSET, struct.pack("<BQQ", op, start, length))
                       for op, start, length in groups]
        for r in offset_recs:
            out.write(r)
            crc = zlib.crc32(r, crc)
        footer_head = struct.pack("<BQ", _FOOTER, 20) + _u64(summary_start) + _u64(offsets_start)
        crc = zlib.crc32(footer_head, crc)
        out.write(footer_head + _u32(crc))
        out.write(_MAGIC)


# ---------------------------------------------------------------------------------------------
# rosbag2 and rosbag1 through rosbags
# ---------------------------------------------------------------------------------------------


def _merged(encs: Sequence[_Encoded]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    counts = [len(e.log_time_ns) for e in encs]
    if not sum(counts):
        z = np.zeros(0, dtype=np.int64)
        return z, z, z
    log_t = np.concatenate([np.asarray(e.log_time_ns, dtype=np.int64) for e in encs])
    src = np.repeat(np.arange(len(encs)), counts)
    row = np.concatenate([np.arange(c) for c in counts])
    order = np.argsort(log_t, kind="stable")
    return log_t[order], src[order], row[order]


def _qos() -> list:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    inf = QosTime(9223372036, 854775807)
    return [Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE, inf,
                inf, QosLiveliness.AUTOMATIC, inf, False)]


def _write_rosbag2(
    path: Path, encs: Sequence[_Encoded], metadata: Mapping[str, Mapping[str, str]],
    storage: str,
) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.SQLITE3 if storage == "sqlite3" else StoragePlugin.MCAP
    qos = _qos()
    writer = Writer(path, version=8, storage_plugin=plugin)
    for name, values in metadata.items():
        writer.set_custom_data(str(name), json.dumps({str(k): str(v) for k, v in values.items()},
                                                     sort_keys=True))
    with writer:
        conns = [
            writer.add_connection(e.topic, e.msgtype, msgdef=msgdef(e.msgtype, 2),
                                  rihs01=RIHS01[e.msgtype], offered_qos_profiles=qos)
            for e in encs
        ]
        _write_all(writer, conns, encs)


def _write_all(writer, conns: Sequence, encs: Sequence[_Encoded]) -> None:  # noqa: ANN001
    log_t, src, row = _merged(encs)
    for t, s, r in zip(log_t.tolist(), src.tolist(), row.tolist(), strict=True):
        p = encs[s].payloads
        writer.write(conns[s], t, p.mat[r, : int(p.lens[r])].tobytes())


def _write_rosbag1(path: Path, encs: Sequence[_Encoded], metadata: Mapping) -> None:
    from rosbags.rosbag1 import Writer

    writer = Writer(path)
    writer.set_compression(Writer.CompressionFormat.LZ4)
    with writer:
        conns = [
            writer.add_connection(e.topic, e.msgtype, msgdef=msgdef(e.msgtype, 1),
                                  md5sum=MD5[e.msgtype])
            for e in encs
        ]
        _write_all(writer, conns, encs)


#: format name -> writer(path, encoded topics, metadata); ``ros1`` says which wire format.
FORMATS: dict[str, tuple[Callable[..., None], bool]] = {
    "mcap": (_write_mcap, False),
    "rosbag2": (lambda p, e, m: _write_rosbag2(p, e, m, "sqlite3"), False),
    "rosbag2-mcap": (lambda p, e, m: _write_rosbag2(p, e, m, "mcap"), False),
    "rosbag1": (_write_rosbag1, True),
}


# ---------------------------------------------------------------------------------------------
# Public entry points
# ---------------------------------------------------------------------------------------------


def _encode(recording: Recording, *, ros1: bool) -> list[_Encoded]:
    seen: set[str] = set()
    encs = []
    for td in recording.topics:
        if td.topic in seen:
            raise LogFormatError(f"cannot write log: topic {td.topic} given twice")
        seen.add(td.topic)
        if td.msgtype not in ENCODABLE:
            raise LogFormatError(
                f"cannot write topic {td.topic}: unsupported message type {td.msgtype!r} "
                f"(writable: {', '.join(ENCODABLE)})"
            )
        log_t = np.asarray(td.log_time_ns)
        if log_t.ndim != 1 or not np.issubdtype(log_t.dtype, np.integer):
            raise LogFormatError(f"cannot write topic {td.topic}: log_time_ns must be a 1-d "
                                 "integer array")
        log_t = log_t.astype(np.int64)
        if log_t.shape[0] and (log_t.min() < 0 or (ros1 and log_t.max() >= 2**32 * 10**9)):
            raise LogFormatError(f"cannot write topic {td.topic}: log times out of range")
        try:
            payloads = encode(td, ros1=ros1)
        except (ValueError, TypeError, KeyError) as err:
            raise LogFormatError(f"cannot write topic {td.topic}: {err}") from None
        encs.append(_Encoded(td.topic, td.msgtype, log_t, payloads))
    return encs


def _atomic(target: Path, force: bool, label: str, write: Callable[[Path], None]) -> Path:
    """Run ``write(tmp)`` on a scratch path beside ``target`` and publish the result.

    The final step is :func:`ilctool.io.outputs.staged_output`'s: exclusive without ``force``
    (a concurrent writer loses instead of replacing the winner's log), never replacing a
    directory tree, and the scratch directory removed on any exit.
    """
    with staged_output(target, force=force) as tmp:
        try:
            write(tmp)
        except IlcError:
            raise
        except Exception as err:  # rosbags WriterError, OSError, ...
            raise LogFormatError(f"{target.name}: writing the {label} log failed: {err}") from err
    return target


def write_log(
    path: Path | str, recording: Recording, fmt: str = "mcap", *, force: bool = False,
) -> Path:
    """Write ``recording`` as a log of format ``fmt``; return the path written.

    Parameters
    ----------
    path : path-like
        Target file (``mcap``, ``rosbag1``) or bag directory (``rosbag2``, ``rosbag2-mcap``).
    recording : Recording
        Topics (see :class:`~ilctool.io.signals.TopicData` for the value layout per type;
        :func:`ilctool.io.readers.encode` for the few types that use ``labels``) and
        metadata records.
    fmt : {"mcap", "rosbag2", "rosbag2-mcap", "rosbag1"}
    force : bool
        Replace an existing target.

    Raises
    ------
    LogFormatError
        Unknown format, or a topic that cannot be written (type, shapes, stamps).
    OutputExistsError
        ``path`` exists and ``force`` is false.
    """
    if fmt not in FORMATS:
        raise LogFormatError(f"unknown log format {fmt!r}; choose one of: "
                             + ", ".join(sorted(FORMATS)))
    target = Path(path)
    if (target.exists() or target.is_symlink()) and not force:
        raise OutputExistsError(f"{target}: exists (use --force to overwrite)")
    write, ros1 = FORMATS[fmt]
    encs = _encode(recording, ros1=ros1)
    metadata = {str(k): dict(v) for k, v in recording.metadata.items()}
    return _atomic(target, force, fmt, lambda tmp: write(tmp, encs, metadata))


def write_mcap(path: Path | str, recording: Recording, *, force: bool = False,
               chunk_bytes: int = _CHUNK_BYTES, compression: str = "zstd") -> Path:
    """:func:`write_log` for MCAP with a chosen chunk size and compression (``""``: none)."""
    if compression not in ("zstd", ""):
        raise LogFormatError(f"unsupported MCAP compression {compression!r}; use 'zstd' or ''")
    encs = _encode(recording, ros1=False)
    metadata = {str(k): dict(v) for k, v in recording.metadata.items()}
    return _atomic(Path(path), force, "mcap", lambda tmp: _write_mcap(
        tmp, encs, metadata, chunk_bytes=chunk_bytes, compression=compression))
