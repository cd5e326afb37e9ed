"""A summary-less MCAP is scanned record by record: memory stays bounded whatever its size.

Before, the scan read the whole data section into memory, refused over ``max_memory / 2`` (a
10 GB summary-less file needed ``ILCTOOL_MAX_MEMORY=20G``). Now it walks the top-level records
through a 1 MiB window, reads a chunk (at most ``unit_bytes``) or a schema, channel or metadata
record whole, indexes a loose message from its head, and skips attachments and message indexes
unread. The files here are built byte by byte (helpers of ``test_readers_hostile``).
"""

from __future__ import annotations

import json
import time
import tracemalloc
import zlib
from pathlib import Path

import numpy as np
import pytest

from ilctool.io import limits
from ilctool.io.readers import open_log
from ilctool.io.ros.encode import encode
from ilctool.io.signals import TopicData
from tests.hostile._run import run_capped
from tests.hostile.test_readers_hostile import (
    POSE,
    REF_TOPICS,
    _rec,
    _s,
    _u32,
    _u64,
    mcap_message,
    mcap_schema_channel,
)

GiB = 1 << 30
HEAD = b"\x89MCAP0\r\n" + _rec(0x01, _s("ros2") + _s("streaming"))
END = _rec(0x0F, _u32(0)) + _rec(0x02, _u64(0) + _u64(0) + _u32(0)) + b"\x89MCAP0\r\n"


def _poses(start: int, n: int) -> tuple[np.ndarray, list[bytes]]:
    """Samples ``start..start+n`` at 100 Hz: x = sample index; their CDR payloads."""
    i = np.arange(start, start + n)
    t = 1_000_000_000 + 10_000_000 * i
    vals = np.zeros((n, 7))
    vals[:, 0], vals[:, 6] = i, 1.0
    return t, encode(TopicData("/p", POSE, t, vals)).rows()


def _chunk(cid: int, start: int, n: int) -> bytes:
    t, rows = _poses(start, n)
    records = b"".join(mcap_message(cid, int(t[k]), rows[k]) for k in range(n))
    body = (_u64(int(t[0])) + _u64(int(t[-1])) + _u64(len(records)) + _u32(zlib.crc32(records))
            + _s("") + _u64(len(records)) + records)
    return _rec(0x06, body)


def _attachment(nbytes: int) -> bytes:
    data = bytes(nbytes)
    return _rec(0x09, _u64(0) + _u64(0) + _s("blob") + _s("application/octet-stream")
                + _u64(len(data)) + data + _u32(0))


def summaryless(path: Path, parts: int, per_part: int, attachment_bytes: int) -> Path:
    """``parts`` chunks of ``per_part`` poses on /vehicle/pose, each followed by as many loose
    /vehicle/reference messages and an attachment of ``attachment_bytes``; no summary."""
    out = bytearray(HEAD + mcap_schema_channel(REF_TOPICS))
    for p in range(parts):
        out += _chunk(1, p * per_part, per_part)
        t, rows = _poses(p * per_part, per_part)
        out += b"".join(mcap_message(2, int(t[k]), rows[k]) for k in range(per_part))
        out += _attachment(attachment_bytes)
    path.write_bytes(bytes(out + END))
    return path


def test_a_summaryless_file_over_half_the_budget_is_read(tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    # 10 x (3000 chunked poses, 3000 loose poses, a 2 MiB attachment): 25 MB, over
    # 16M / 2 = 8 MiB (refused before); loose runs over unit_bytes / 4 = 256 KiB are split
    path = summaryless(tmp_path / "big.mcap", 10, 3000, 2 << 20)
    assert path.stat().st_size > 24e6
    monkeypatch.setenv(limits.ENV, "16M")
    tracemalloc.start()
    with open_log(path) as log:
        counts = {i.topic: i.count for i in log.topics()}
        pose = log.read("/vehicle/pose", stamp="log")
        ref = log.read("/vehicle/reference", stamp="log")
        loose_runs = sum(1 for c in log.chunks if c.loose)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert counts == {"/vehicle/pose": 30_000, "/vehicle/reference": 30_000}
    for sig in (pose, ref):
        np.testing.assert_array_equal(sig.values[:, 0], np.arange(30_000))
        np.testing.assert_array_equal(sig.t_ns, 1_000_000_000 + 10_000_000 * np.arange(30_000))
    assert loose_runs >= 20  # two runs or more per part: none reaches over an attachment
    assert peak < 12e6, peak  # 7.2 MB measured; the file is 25 MB, the signals 2 x 1.7 MB


def test_a_3_gib_summaryless_file_is_inspected_under_1_gib(tmp_path: Path) -> None:
    # one chunk and loose messages, then a 3 GiB attachment of zeros (a sparse file: no disk
    # used). Before: refused (3 GiB > 2G / 2); now skipped unread, in a 1 GiB address space
    head = HEAD + mcap_schema_channel(REF_TOPICS) + _chunk(1, 0, 500)
    t, rows = _poses(0, 500)
    head += b"".join(mcap_message(2, int(t[k]), rows[k]) for k in range(500))
    size = 3 * GiB
    att_head = (_u64(0) + _u64(0) + _s("blob") + _s("application/octet-stream") + _u64(size))
    path = tmp_path / "sparse.mcap"
    with path.open("wb") as fh:
        fh.write(head + bytes([0x09]) + _u64(len(att_head) + size + 4) + att_head)
        fh.seek(size, 1)
        fh.write(_u32(0) + END)
    t0 = time.perf_counter()
    proc = run_capped(["inspect", path, "--json"], tmp_path, env={limits.ENV: ""})
    assert proc.returncode == 0, proc.stderr[-2000:]
    counts = {t["topic"]: t["count"] for t in json.loads(proc.stdout)["topics"]}
    assert counts == {"/vehicle/pose": 500, "/vehicle/reference": 500}
    assert time.perf_counter() - t0 < 30
