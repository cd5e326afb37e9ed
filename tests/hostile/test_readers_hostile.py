"""Hostile and broken logs: every reader stays within 1 GiB of address space and 30 s.

Each case builds a small crafted file with a generator below (nothing is taken from a
reviewer's files), then runs ``python -m ilctool inspect FILE`` in a subprocess under
``RLIMIT_AS = 1 GiB`` with a 30 s timeout. The expected outcome is exit 1 with exactly one line
on stderr (matching a pattern), or, where the file is valid but crafted to be slow, exit 0 with
the right result. The classes: zstd / lz4 / bz2 frames that declare more
than their record, repeated chunk / message indexes, summary-less zero chunks, huge valid
chunks (read-ahead), topics() over many channels x chunks, TFMessages with a huge transform
count, ULog nested formats and truncated definitions, rosbag2 views / row counts / FILE and
MESSAGE compression / YAML aliases.
"""

from __future__ import annotations

import json
import os
import re
import resource
import sqlite3
import subprocess
import sys
import zlib
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from ilctool.io.ros.definitions import msgdef
from ilctool.io.ros.encode import encode
from ilctool.io.signals import TopicData
from ilctool.threads import limit_blas_threads

GiB = 1 << 30
POSE = "geometry_msgs/msg/PoseStamped"
TF = "tf2_msgs/msg/TFMessage"


def _limit_memory() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (GiB, GiB))


def run_inspect(path: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    """``python -m ilctool inspect PATH`` under a 1 GiB address-space cap and a 30 s bound."""
    env = {k: v for k, v in os.environ.items() if k != "ILCTOOL_MAX_MEMORY"}
    limit_blas_threads(env, override=True)
    return subprocess.run(
        [sys.executable, "-m", "ilctool", "inspect", str(path), *extra],
        capture_output=True, text=True, timeout=30, preexec_fn=_limit_memory, env=env,
        check=False,
    )


def assert_one_line_error(proc: subprocess.CompletedProcess[str], pattern: str) -> None:
    """Exit 1 and one ``error:`` line matching ``pattern`` - or, for damage met while reading
    the reference topic (which ``inspect`` reports instead of a circle), exit 0 with the
    problem, matching ``pattern``, as ``circle_problem`` of the JSON description."""
    lines = proc.stderr.strip().splitlines()
    if proc.returncode == 0 and proc.stdout.lstrip().startswith("{"):
        problem = json.loads(proc.stdout).get("circle_problem") or ""
        assert re.search(pattern, problem), problem
        return
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert len(lines) == 1, proc.stderr[-3000:]
    assert lines[0].startswith("error: "), lines
    assert re.search(pattern, lines[0]), lines[0]


# ---------------------------------------------------------------------------------------------
# generators: zstd frames of zeros (RLE blocks), poses, MCAP, ROS 1, ULog, rosbag2
# ---------------------------------------------------------------------------------------------


def zstd_zeros(n: int, *, declare: int | None = None, with_size: bool = True) -> bytes:
    """A valid zstd frame of ``n`` zero bytes made of RLE blocks (about 4 bytes per 128 KiB),
    whose header declares ``declare`` (default ``n``) bytes, or no size at all."""
    block = 1 << 17
    if with_size:
        head = b"\x28\xb5\x2f\xfd" + bytes([0xE0]) + (n if declare is None else declare).to_bytes(
            8, "little")  # FCS 8 bytes, single segment
    else:
        head = b"\x28\xb5\x2f\xfd" + bytes([0x00, 0x38])  # no FCS, 128 KiB window
    parts = [head]
    left = n
    while True:
        size = min(block, left)
        left -= size
        last = 1 if left == 0 else 0
        parts.append(((size << 3) | (1 << 1) | last).to_bytes(3, "little") + b"\x00")
        if last:
            return b"".join(parts)


def pose_rows(n: int, t0: int = 1_000_000_000) -> list[bytes]:
    """``n`` CDR PoseStamped payloads at 100 Hz (a hover, no circle)."""
    t = t0 + 10_000_000 * np.arange(n, dtype=np.int64)
    vals = np.zeros((n, 7))
    vals[:, 2] = 1.0
    vals[:, 6] = 1.0
    return encode(TopicData("/p", POSE, t, vals)).rows()


def _u16(x: int) -> bytes:
    return x.to_bytes(2, "little")


def _u32(x: int) -> bytes:
    return x.to_bytes(4, "little")


def _u64(x: int) -> bytes:
    return x.to_bytes(8, "little")


def _s(x: str) -> bytes:
    return _u32(len(x.encode())) + x.encode()


def _rec(op: int, body: bytes) -> bytes:
    return bytes([op]) + _u64(len(body)) + body


def mcap_schema_channel(topics: list[tuple[int, str, str]]) -> bytes:
    """Schema (one per type) and channel records for ``(channel id, topic, type)``."""
    out, sids = b"", {}
    for _, _, mt in topics:
        if mt not in sids:
            sids[mt] = len(sids) + 1
            text = msgdef(mt, 2).encode()
            out += _rec(0x03, _u16(sids[mt]) + _s(mt) + _s("ros2msg") + _u32(len(text)) + text)
    for cid, topic, mt in topics:
        out += _rec(0x04, _u16(cid) + _u16(sids[mt]) + _s(topic) + _s("cdr") + _u32(0))
    return out


def mcap_message(cid: int, t: int, payload: bytes) -> bytes:
    return _rec(0x05, _u16(cid) + _u32(0) + _u64(t) + _u64(t) + payload)


def build_mcap(
    path: Path,
    topics: list[tuple[int, str, str]],
    chunks: list[dict],
    *,
    summary: bool = True,
    chunk_index_copies: int = 1,
) -> Path:
    """An MCAP file. Each chunk dict: ``messages`` [(cid, t, payload)], optional
    ``compression`` ("" or "zstd"), ``data`` (compressed records replacing the real ones),
    ``usize`` (declared uncompressed size), ``index_copies`` (repeat each message-index entry).
    """
    out = bytearray(b"\x89MCAP0\r\n" + _rec(0x01, _s("ros2") + _s("hostile")))
    out += mcap_schema_channel(topics)
    chunk_indexes = b""
    for spec in chunks:
        records, offsets = b"", {}
        for cid, t, payload in spec.get("messages", []):
            offsets.setdefault(cid, []).append((t, len(records)))
            records += mcap_message(cid, t, payload)
        comp = spec.get("compression", "")
        data = spec.get("data")
        if data is None:
            data = records if comp == "" else _zstd(records)
        usize = spec.get("usize", len(records))
        times = [t for _, t, _ in spec.get("messages", [])] or [0]
        crc = zlib.crc32(records) if "data" not in spec else 0
        body = (_u64(min(times)) + _u64(max(times)) + _u64(usize) + _u32(crc) + _s(comp)
                + _u64(len(data)) + data)
        chunk_at = len(out)
        out += _rec(0x06, body)
        chunk_len = len(out) - chunk_at
        index_offsets = b""
        for cid, entries in offsets.items():
            index_offsets += _u16(cid) + _u64(len(out))
            copies = spec.get("index_copies", 1)
            pairs = b"".join(_u64(t) + _u64(o) for t, o in entries) * copies
            out += _rec(0x07, _u16(cid) + _u32(len(pairs)) + pairs)
        chunk_indexes += _rec(0x08, _u64(min(times)) + _u64(max(times)) + _u64(chunk_at)
                              + _u64(chunk_len) + _u32(len(index_offsets)) + index_offsets
                              + _u64(len(out) - chunk_at - chunk_len) + _s(comp)
                              + _u64(len(data)) + _u64(usize))
    out += _rec(0x0F, _u32(0))
    summary_start = 0
    if summary:
        summary_start = len(out)
        out += mcap_schema_channel(topics)
        out += chunk_indexes * chunk_index_copies
    out += _rec(0x02, _u64(summary_start) + _u64(0) + _u32(0))
    out += b"\x89MCAP0\r\n"
    path.write_bytes(bytes(out))
    return path


def _zstd(data: bytes) -> bytes:
    import zstandard

    return zstandard.ZstdCompressor().compress(data)


REF_TOPICS = [(1, "/vehicle/pose", POSE), (2, "/vehicle/reference", POSE)]


def pose_messages(n: int) -> list[tuple[int, int, bytes]]:
    rows = pose_rows(n)
    return [(cid, 1_000_000_000 + 10_000_000 * i, rows[i]) for i in range(n) for cid in (1, 2)]


def ros1_bag(path: Path, chunks: list[tuple[list[tuple[int, int, bytes]], str, int | None]],
             conns: list[tuple[int, str]], *, chunk_info_copies: int = 1,
             raw: bytes | None = None) -> Path:
    """A ROS 1 bag of PoseStamped. ``chunks``: (messages [(conn, t_ns, payload)], compression
    "none" / "bz2", declared size or None); ``raw`` replaces the (compressed) chunk data."""
    import bz2

    def header(**fields: bytes) -> bytes:
        body = b"".join(_u32(len(k) + 1 + len(v)) + k.encode() + b"=" + v
                        for k, v in fields.items())
        return _u32(len(body)) + body

    def record(data: bytes, **fields: bytes) -> bytes:
        return header(**fields) + _u32(len(data)) + data

    mt = "geometry_msgs/PoseStamped"
    text = msgdef(POSE, 1).encode()

    def conn_record(cid: int, topic: str) -> bytes:
        info = header(topic=topic.encode(), type=mt.encode(), md5sum=b"0" * 32,
                      message_definition=text)[4:]
        return record(info, op=b"\x07", conn=_u32(cid), topic=topic.encode())

    out = bytearray(b"#ROSBAG V2.0\n")
    bag_header_at = len(out)
    out += record(b" " * 4000, op=b"\x03", index_pos=_u64(0), conn_count=_u32(0),
                  chunk_count=_u32(0))
    infos = []
    for messages, comp, declared in chunks:
        body, index = bytearray(), {}
        used = {cid for cid, _, _ in messages}
        for cid, topic in conns:
            if cid in used:
                body += conn_record(cid, topic)
        for cid, t, payload in messages:
            index.setdefault(cid, []).append((t, len(body)))
            stamp = _u32(t // 1_000_000_000) + _u32(t % 1_000_000_000)
            body += record(payload, op=b"\x02", conn=_u32(cid), time=stamp)
        data = bytes(body) if comp == "none" else bz2.compress(bytes(body))
        if raw is not None:
            data = raw
        size = len(body) if declared is None else declared
        chunk_at = len(out)
        out += record(data, op=b"\x05", compression=comp.encode(), size=_u32(size))
        for cid, entries in index.items():
            entries_raw = b"".join(_u32(t // 1_000_000_000) + _u32(t % 1_000_000_000) + _u32(o)
                                   for t, o in entries)
            out += record(entries_raw, op=b"\x04", ver=_u32(1), conn=_u32(cid),
                          count=_u32(len(entries)))
        ts = [t for _, t, _ in messages] or [0]
        infos.append((chunk_at, min(ts), max(ts), {c: len(e) for c, e in index.items()}))
    index_pos = len(out)
    for cid, topic in conns:
        out += conn_record(cid, topic)
    for chunk_at, t0, t1, counts in infos * chunk_info_copies:
        data = b"".join(_u32(c) + _u32(n) for c, n in counts.items())
        out += record(data, op=b"\x06", ver=_u32(1), chunk_pos=_u64(chunk_at),
                      start_time=_u32(t0 // 10**9) + _u32(t0 % 10**9),
                      end_time=_u32(t1 // 10**9) + _u32(t1 % 10**9), count=_u32(len(counts)))
    head = record(b" " * 4000, op=b"\x03", index_pos=_u64(index_pos),
                  conn_count=_u32(len(conns)), chunk_count=_u32(len(infos) * chunk_info_copies))
    out[bag_header_at : bag_header_at + len(head)] = head
    path.write_bytes(bytes(out))
    return path


def ros1_pose_messages(n: int, conns: tuple[int, ...] = (0, 1)) -> list[tuple[int, int, bytes]]:
    t = 1_000_000_000 + 10_000_000 * np.arange(n, dtype=np.int64)
    vals = np.zeros((n, 7))
    vals[:, 6] = 1.0
    rows = encode(TopicData("/p", POSE, t, vals), ros1=True).rows()
    return [(c, int(t[i]), rows[i]) for i in range(n) for c in conns]


ROS1_CONNS = [(0, "/vehicle/pose"), (1, "/vehicle/reference")]


def ulog_file(path: Path, formats: list[str], tail: bytes = b"") -> Path:
    """A ULog: header, flag bits, the format messages, then ``tail`` (raw messages)."""
    out = b"ULog\x01\x12\x35\x01" + _u64(0)
    flags = bytes(40)
    out += _u16(len(flags)) + b"B" + flags
    for f in formats:
        out += _u16(len(f)) + b"F" + f.encode()
    path.write_bytes(out + tail)
    return path


def rosbag2_dir(path: Path, *, files: list[str], compression_mode: str = "",
                extra_yaml: str = "") -> Path:
    path.mkdir()
    fmt = "zstd" if compression_mode else ""
    (path / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n"
        "  version: 5\n"
        "  storage_identifier: sqlite3\n"
        f"  relative_file_paths: [{', '.join(files)}]\n"
        f"  compression_mode: '{compression_mode}'\n"
        f"  compression_format: '{fmt}'\n"
        "  topics_with_message_count: []\n" + extra_yaml
    )
    return path


def sqlite_bag(db: Path, rows: dict[str, list[tuple[int, bytes]]], *,
               messages_sql: str | None = None, topics_sql: str | None = None) -> None:
    con = sqlite3.connect(db)
    if topics_sql:
        con.execute(topics_sql)
    else:
        con.execute("CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT, type TEXT, "
                    "serialization_format TEXT, offered_qos_profiles TEXT)")
    if messages_sql:
        con.execute(messages_sql)
    else:
        con.execute("CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER, "
                    "timestamp INTEGER, data BLOB)")
    if not topics_sql:
        for i, topic in enumerate(rows, start=1):
            con.execute("INSERT INTO topics VALUES (?, ?, ?, 'cdr', '')", (i, topic, POSE))
            if not messages_sql:
                con.executemany("INSERT INTO messages(topic_id, timestamp, data) VALUES (?,?,?)",
                                [(i, t, b) for t, b in rows[topic]])
    con.commit()
    con.close()


def pose_table(n: int) -> dict[str, list[tuple[int, bytes]]]:
    rows = pose_rows(n)
    t = [1_000_000_000 + 10_000_000 * i for i in range(n)]
    return {"/vehicle/pose": list(zip(t, rows, strict=True)),
            "/vehicle/reference": list(zip(t, rows, strict=True))}


# ---------------------------------------------------------------------------------------------
# the cases
# ---------------------------------------------------------------------------------------------


def case_mcap_zstd_frame_declares_more(tmp: Path) -> Path:
    """The zstd frame states 3 GiB, the chunk record its true 8 KiB size."""
    msgs = pose_messages(50)
    records = b"".join(mcap_message(c, t, p) for c, t, p in msgs)
    return build_mcap(tmp / "frame.mcap", REF_TOPICS, [
        {"messages": msgs, "compression": "zstd", "data": zstd_zeros(3 * GiB),
         "usize": len(records)}])


def case_mcap_lz4_frame_declares_more(tmp: Path) -> Path:
    """An lz4 frame that states (and holds) 256 MiB, in a chunk record stating 8 KiB."""
    import lz4.frame

    msgs = pose_messages(50)
    records = b"".join(mcap_message(c, t, p) for c, t, p in msgs)
    comp = lz4.frame.LZ4FrameCompressor()
    data = comp.begin(256 << 20) + b"".join(comp.compress(bytes(16 << 20)) for _ in range(16))
    return build_mcap(tmp / "lz4.mcap", REF_TOPICS, [
        {"messages": msgs, "compression": "lz4", "data": data + comp.flush(),
         "usize": len(records)}])


def case_mcap_repeated_chunk_index(tmp: Path) -> Path:
    """One chunk indexed 80 times by repeated chunk-index records."""
    return build_mcap(tmp / "chunkidx.mcap", REF_TOPICS,
                      [{"messages": pose_messages(3000), "compression": "zstd"}],
                      chunk_index_copies=80)


def case_mcap_repeated_message_index(tmp: Path) -> Path:
    """A message index listing one 512 KiB message 4000 times."""
    big = pose_rows(1)[0] + bytes(512 << 10)
    msgs = [(1, 1_000_000_000, pose_rows(1)[0]), (2, 1_000_000_000, big)]
    return build_mcap(tmp / "msgidx.mcap", REF_TOPICS,
                      [{"messages": msgs, "compression": "zstd", "index_copies": 4000}])


def case_mcap_summaryless_zero_chunk(tmp: Path) -> Path:
    """No summary; one chunk of 1 GiB of zeros (37 KB compressed) to scan."""
    return build_mcap(tmp / "zeros.mcap", REF_TOPICS, [
        {"compression": "zstd", "data": zstd_zeros(GiB), "usize": GiB}], summary=False)


def case_mcap_summaryless_small_zero_chunk(tmp: Path) -> Path:
    """No summary; a chunk of 64 MiB of zeros: 7 M records of 9 bytes if walked."""
    return build_mcap(tmp / "zeros64.mcap", REF_TOPICS, [
        {"compression": "zstd", "data": zstd_zeros(64 << 20), "usize": 64 << 20}],
        summary=False)


def case_mcap_six_huge_chunks(tmp: Path) -> Path:
    """Six chunks of 1 GiB each (valid frames), indexed, holding the reference topic."""
    msgs = pose_messages(2)
    return build_mcap(tmp / "huge.mcap", REF_TOPICS, [
        {"messages": msgs, "compression": "zstd", "data": zstd_zeros(GiB), "usize": GiB}
        for _ in range(6)])


def case_mcap_many_channels_and_chunks(tmp: Path) -> Path:
    """4000 channels, 4000 chunks (one message each): topics() must be linear."""
    row = pose_rows(1)[0]
    topics = [(i, f"/t{i}", POSE) for i in range(1, 4001)]
    chunks = [{"messages": [(i, 1_000_000_000 + i, row)]} for i in range(1, 4001)]
    return build_mcap(tmp / "wide.mcap", topics, chunks)


def case_tf_two_million_transforms(tmp: Path) -> Path:
    """A valid TFMessage of 200 000 transforms (17 MB, zstd-compressed to a few KB): over the
    per-message walk budget (2e6 transforms would be over the chunk budget already)."""
    return build_mcap(tmp / "tf.mcap", [(1, "/tf", TF)],
                      [{"messages": [(1, 5, tf_message(200_000))], "compression": "zstd"}])


def tf_message(k: int) -> bytes:
    """A CDR TFMessage of ``k`` identical transforms (child frame ``a``), built by repeating
    the encoder's bytes of the second transform (from there on, alignment repeats)."""
    def enc(m: int) -> bytes:
        return encode(TopicData("/tf", TF, np.array([5]), np.zeros((1, 7 * m)),
                                labels=("a",) * m)).row(0)

    one, three = enc(1), enc(3)
    first = one[8:]
    unit = three[len(one) : len(one) + (len(three) - len(one)) // 2]
    assert three[8:] == first + unit * 2
    return one[:4] + _u32(k) + first + unit * (k - 1)


def case_ros1_repeated_chunk_info(tmp: Path) -> Path:
    """20 chunk-info records pointing at one bz2 chunk."""
    return ros1_bag(tmp / "info.bag", [(ros1_pose_messages(3000), "bz2", None)], ROS1_CONNS,
                    chunk_info_copies=20)


def case_ros1_bz2_declares_more(tmp: Path) -> Path:
    """A bz2 chunk of 64 MiB of zeros whose chunk header declares the 8 KiB of its records."""
    import bz2

    msgs = ros1_pose_messages(50)
    dec = bz2.BZ2Compressor(1)
    raw = b"".join(dec.compress(bytes(16 << 20)) for _ in range(4)) + dec.flush()
    return ros1_bag(tmp / "bomb.bag", [(msgs, "bz2", None)], ROS1_CONNS, raw=raw)


def case_ros1_huge_declared_chunk(tmp: Path) -> Path:
    """A chunk header declaring 2 GiB."""
    return ros1_bag(tmp / "huge.bag", [(ros1_pose_messages(10), "bz2", 2 * GiB)], ROS1_CONNS)


def case_ros1_many_conns_and_chunks(tmp: Path) -> Path:
    """3000 connections x 3000 chunks: topics() must not loop over their product."""
    n = 3000
    row = ros1_pose_messages(1, (0,))[0][2]
    conns = [(i, f"/t{i}") for i in range(n)]
    chunks = [([(i, 1_000_000_000 + i, row)], "none", None) for i in range(n)]
    return ros1_bag(tmp / "wide.bag", chunks, conns[:1] + conns[1:])


def case_ulog_nested_arrays(tmp: Path) -> Path:
    """Formats nesting arrays of arrays (10^9 flattened fields in a couple of hundred bytes)."""
    return ulog_file(tmp / "nested.ulg", [
        "a:uint64_t timestamp;b[1000] x;", "b:c[1000] y;", "c:uint8_t[1000] z;"],
        tail=_u16(8) + b"A" + b"\x00" + _u16(0) + b"a\x00\x00\x00\x00")


def case_ulog_recursive_format(tmp: Path) -> Path:
    return ulog_file(tmp / "recursive.ulg", ["a:uint64_t timestamp;a inner;"])


def case_ulog_truncated_definitions(tmp: Path) -> Path:
    """A damaged (type 0) message cut short in the definitions: pyulog 1.3.0 loops for ever."""
    return ulog_file(tmp / "cut.ulg", ["a:uint64_t timestamp;float x;"],
                     tail=_u16(5000) + b"\x00" + bytes(4999))  # resync lands on itself


def case_rosbag2_recursive_view(tmp: Path) -> Path:
    bag = rosbag2_dir(tmp / "view", files=["b_0.db3"])
    sqlite_bag(bag / "b_0.db3", pose_table(5), messages_sql=(
        "CREATE VIEW messages AS WITH RECURSIVE r(id, topic_id, timestamp, data) AS "
        "(SELECT 1, 1, 0, x'00' UNION ALL SELECT id + 1, 1, timestamp + 1, data FROM r) "
        "SELECT * FROM r"))
    return bag


def case_rosbag2_topics_view(tmp: Path) -> Path:
    bag = rosbag2_dir(tmp / "topics", files=["b_0.db3"])
    sqlite_bag(bag / "b_0.db3", {}, topics_sql=(
        "CREATE VIEW topics AS WITH RECURSIVE r(id) AS (SELECT 1 UNION ALL SELECT id + 1 "
        "FROM r WHERE id < 5000000) SELECT id, 't' || id AS name, "
        "'geometry_msgs/msg/PoseStamped' AS type, 'cdr' AS serialization_format, "
        "'' AS offered_qos_profiles FROM r"))
    return bag


def case_rosbag2_file_mode_bomb(tmp: Path) -> Path:
    """``compression_mode: file``: a storage file whose frame declares 8.5 GB."""
    bag = rosbag2_dir(tmp / "filebomb", files=["b_0.db3.zstd"], compression_mode="file")
    (bag / "b_0.db3.zstd").write_bytes(zstd_zeros(8_500_000_000))
    return bag


def case_rosbag2_file_mode_bomb_undeclared(tmp: Path) -> Path:
    """The same without a declared size: bounded while streaming, before the disk fills."""
    bag = rosbag2_dir(tmp / "filebomb2", files=["b_0.db3.zstd"], compression_mode="file")
    (bag / "b_0.db3.zstd").write_bytes(zstd_zeros(4 * GiB, with_size=False))
    return bag


def case_rosbag2_message_mode_bomb(tmp: Path) -> Path:
    """``compression_mode: message``: two 1 GiB frames among valid ones."""
    bag = rosbag2_dir(tmp / "msgbomb", files=["b_0.db3"], compression_mode="message")
    table = pose_table(20)
    table = {k: [(t, _zstd(b)) for t, b in v] for k, v in table.items()}
    ref = table["/vehicle/reference"]
    ref[3] = (ref[3][0], zstd_zeros(GiB))
    ref[4] = (ref[4][0], zstd_zeros(GiB))
    sqlite_bag(bag / "b_0.db3", table)
    return bag


def case_rosbag2_yaml_alias_bomb(tmp: Path) -> Path:
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for i in range(1, 20):
        refs = ", ".join([f"*a{i - 1}"] * 10)
        lines.append(f"a{i}: &a{i} [{refs}]")
    bag = rosbag2_dir(tmp / "yaml", files=["b_0.db3"],
                      extra_yaml="  custom_data:\n" + "".join(f"    {x}\n" for x in lines))
    sqlite_bag(bag / "b_0.db3", pose_table(5))
    return bag


#: case -> pattern of the one-line error, or None for a valid file read correctly.
CASES: dict[str, tuple[Callable[[Path], Path], str | None]] = {
    "mcap_zstd_frame_declares_more": (case_mcap_zstd_frame_declares_more, r"zstd frame declares"),
    "mcap_lz4_frame_declares_more": (case_mcap_lz4_frame_declares_more, r"lz4 frame declares"),
    "mcap_repeated_chunk_index": (case_mcap_repeated_chunk_index, None),
    "mcap_repeated_message_index": (case_mcap_repeated_message_index, None),
    "mcap_summaryless_zero_chunk": (case_mcap_summaryless_zero_chunk, r"unit_bytes.*ILCTOOL_MAX"),
    "mcap_summaryless_small_zero_chunk": (case_mcap_summaryless_small_zero_chunk,
                                          r"opcode 0x00"),
    "mcap_six_huge_chunks": (case_mcap_six_huge_chunks, r"unit_bytes"),
    "mcap_many_channels_and_chunks": (case_mcap_many_channels_and_chunks, None),
    "tf_two_million_transforms": (case_tf_two_million_transforms, r"loop_items"),
    "ros1_repeated_chunk_info": (case_ros1_repeated_chunk_info, None),
    "ros1_bz2_declares_more": (case_ros1_bz2_declares_more, r"more than"),
    "ros1_huge_declared_chunk": (case_ros1_huge_declared_chunk, r"unit_bytes"),
    "ros1_many_conns_and_chunks": (case_ros1_many_conns_and_chunks, None),
    "ulog_nested_arrays": (case_ulog_nested_arrays, r"table_rows"),
    "ulog_recursive_format": (case_ulog_recursive_format, r"contains itself"),
    "ulog_truncated_definitions": (case_ulog_truncated_definitions, r"truncated ULog"),
    "rosbag2_recursive_view": (case_rosbag2_recursive_view, r"messages is a view"),
    "rosbag2_topics_view": (case_rosbag2_topics_view, r"topics is a view"),
    "rosbag2_file_mode_bomb": (case_rosbag2_file_mode_bomb, r"expansion_bytes"),
    "rosbag2_file_mode_bomb_undeclared": (case_rosbag2_file_mode_bomb_undeclared,
                                          r"expansion_bytes"),
    "rosbag2_message_mode_bomb": (case_rosbag2_message_mode_bomb, r"unit_bytes"),
    "rosbag2_yaml_alias_bomb": (case_rosbag2_yaml_alias_bomb, r"aliases"),
}

_TF_TOPICS = '[measured]\ntopic = "/tf"\nchild_frame = "a"\n[reference]\ntopic = "/tf"\n' \
             'child_frame = "a"\n'


@pytest.mark.parametrize("name", list(CASES))
def test_hostile_log(name: str, tmp_path: Path) -> None:
    build, pattern = CASES[name]
    path = build(tmp_path)
    extra: tuple[str, ...] = ("--json",)
    if name.startswith("tf_"):
        (tmp_path / "tf.toml").write_text(_TF_TOPICS)
        extra = ("--json", "--topics", str(tmp_path / "tf.toml"))
    proc = run_inspect(path, *extra)
    if pattern is not None:
        assert_one_line_error(proc, pattern)
        return
    assert proc.returncode == 0, proc.stderr[-3000:]
    desc = json.loads(proc.stdout)
    counts = {t["topic"]: t["count"] for t in desc["topics"]}
    expected = {"mcap_repeated_chunk_index": {"/vehicle/pose": 3000, "/vehicle/reference": 3000},
                "mcap_repeated_message_index": {"/vehicle/pose": 1, "/vehicle/reference": 1},
                "ros1_repeated_chunk_info": {"/vehicle/pose": 3000, "/vehicle/reference": 3000}}
    if name in expected:
        assert counts == expected[name]
    else:
        assert len(counts) in (3000, 4000) and set(counts.values()) == {1}


def test_limit_is_raised_by_the_environment(tmp_path: Path) -> None:
    """ILCTOOL_MAX_MEMORY sets the budgets: a 5000-transform TFMessage is refused under 64M
    and decodes under the default."""
    from ilctool.io import limits

    os.environ.pop(limits.ENV, None)
    assert limits.current().max_memory == limits.DEFAULT_MAX_MEMORY
    assert limits.parse_size("4G") == 4 * GiB and limits.parse_size("512MiB") == 512 << 20
    with pytest.raises(Exception, match="not a size"):
        limits.parse_size("lots")
    from ilctool.io.readers import open_log

    path = build_mcap(tmp_path / "tf.mcap", [(1, "/tf", TF)],
                      [{"messages": [(1, 5, tf_message(5000))], "compression": "zstd"}])
    os.environ[limits.ENV] = "64M"  # loop_items = 4096
    try:
        with open_log(path) as log, pytest.raises(MemoryError, match="loop_items.*ILCTOOL_MAX"):
            log.read("/tf")
        os.environ[limits.ENV] = "2G"
        with open_log(path) as log:
            assert log.read("/tf", child_frame="a").values.shape == (5000, 7)
    finally:
        os.environ.pop(limits.ENV)
