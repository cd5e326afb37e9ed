"""A ULog whose data section is larger than the memory budget allows pyulog to load.

pyulog parses the whole data section into memory (about 1.75 x its bytes); before it runs, the
reader refuses a data section over ``parsed_bytes`` (M / 4 of ``ILCTOOL_MAX_MEMORY``) in one
line naming the limit and the variable. Each case runs ``ilctool inspect`` in a subprocess under
a 1 GiB address-space cap and a 30 s bound (:mod:`tests.hostile._run`).
"""

from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import numpy as np

from tests.hostile._run import assert_one_line_error, run_capped

GiB = 1 << 30
FORMAT = b"a:uint64_t timestamp;float x;"


def _msg(kind: bytes, body: bytes) -> bytes:
    return struct.pack("<H", len(body)) + kind + body


def ulog_with_data(path: Path, n: int) -> Path:
    """A valid ULog: one topic ``a`` (timestamp, x) with ``n`` samples at 100 Hz."""
    head = b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 0)
    head += _msg(b"B", bytes(40)) + _msg(b"F", FORMAT)
    head += _msg(b"A", struct.pack("<BH", 0, 7) + b"a")
    rows = np.zeros(n, dtype=[("size", "<u2"), ("kind", "u1"), ("id", "<u2"), ("t", "<u8"),
                              ("x", "<f4")])
    rows["size"], rows["kind"], rows["id"] = 14, ord("D"), 7
    rows["t"] = 1_000_000 + 10_000 * np.arange(n, dtype=np.uint64)
    rows["x"] = np.arange(n, dtype=np.float32)
    path.write_bytes(head + rows.tobytes())
    return path


def test_a_sparse_3_gib_ulog_is_refused_before_pyulog_reads_it(tmp_path: Path) -> None:
    # a definitions section, then 3 GiB of zeros (a sparse file: no disk used): pyulog would
    # walk every zero byte resynchronising, in Python, holding what it reads
    path = tmp_path / "huge.ulg"
    path.write_bytes(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 0) + _msg(b"B", bytes(40))
                     + _msg(b"F", FORMAT) + _msg(b"A", struct.pack("<BH", 0, 7) + b"a"))
    with path.open("r+b") as fh:
        fh.truncate(3 * GiB)
    t0 = time.perf_counter()
    proc = run_capped(["inspect", path, "--json"], tmp_path, env={"ILCTOOL_MAX_MEMORY": ""})
    line = assert_one_line_error(proc, "huge.ulg: the ULog data section", "3 GiB exceeds the "
                                 "parsed_bytes limit of 512 MiB", "ILCTOOL_MAX_MEMORY above 2 GiB")
    assert time.perf_counter() - t0 < 30, line


def test_the_budget_follows_the_environment(tmp_path: Path) -> None:
    # 150,000 samples: a 2.4 MiB data section, over 8M / 4 = 2 MiB, under 2G / 4
    path = ulog_with_data(tmp_path / "a.ulg", 150_000)
    proc = run_capped(["inspect", path, "--json"], tmp_path, env={"ILCTOOL_MAX_MEMORY": "8M"})
    assert_one_line_error(proc, "a.ulg: the ULog data section", "2.432 MiB exceeds the "
                          "parsed_bytes limit of 2 MiB", "set ILCTOOL_MAX_MEMORY above 8 MiB")
    proc = run_capped(["inspect", path, "--json"], tmp_path, env={"ILCTOOL_MAX_MEMORY": "2G"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    topics = {t["topic"]: t["count"] for t in json.loads(proc.stdout)["topics"]}
    assert topics == {"a": 150_000}
