"""A ULog whose data section is larger than pyulog may load whole (``parsed_bytes``).

pyulog parses what it loads into memory (about 1.75 x the bytes). A data section over
``parsed_bytes`` (M / 4 of ``ILCTOOL_MAX_MEMORY``) is indexed in bounded chunks instead, and
pyulog loads only the topic read (``message_name_filter_list``), itself refused over
``parsed_bytes`` in one line naming the limit and the variable: memory follows the topics
read, not the file. The command-line cases run ``ilctool inspect`` in a subprocess under a
1 GiB address-space cap and a 30 s bound (:mod:`tests.hostile._run`).
"""

from __future__ import annotations

import json
import os
import struct
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from ilctool.io import limits
from ilctool.io.readers import open_log
from tests.hostile._run import assert_one_line_error, run_capped

GiB = 1 << 30


def _msg(kind: bytes, body: bytes) -> bytes:
    return struct.pack("<H", len(body)) + kind + body


def ulog_bytes(topics: dict[str, tuple[int, int]]) -> bytes:
    """A valid ULog: per topic ``name -> (n samples, floats per sample)`` a format
    ``uint64_t timestamp; float x[k]`` (``float x`` for k = 1), samples at 100 Hz from 1 s,
    ``x[j]`` = sample index + j; the topics' data one after the other."""
    out = b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 0) + _msg(b"B", bytes(40))
    for name, (_, k) in topics.items():
        field = "float x;" if k == 1 else f"float[{k}] x;"
        out += _msg(b"F", f"{name}:uint64_t timestamp;{field}".encode())
    for msg_id, name in enumerate(topics):
        out += _msg(b"A", struct.pack("<BH", 0, msg_id) + name.encode())
    for msg_id, (n, k) in enumerate(topics.values()):
        rows = np.zeros(n, dtype=[("size", "<u2"), ("kind", "u1"), ("id", "<u2"),
                                  ("t", "<u8"), ("x", "<f4", (k,))])
        rows["size"], rows["kind"], rows["id"] = 2 + 8 + 4 * k, ord("D"), msg_id
        rows["t"] = 1_000_000 + 10_000 * np.arange(n, dtype=np.uint64)
        rows["x"] = np.arange(n, dtype=np.float32)[:, None] + np.arange(k, dtype=np.float32)
        out += rows.tobytes()
    return out


@pytest.fixture
def budget(monkeypatch: pytest.MonkeyPatch):
    def set_to(text: str) -> None:
        monkeypatch.setenv(limits.ENV, text)
    return set_to


def test_a_sparse_3_gib_ulog_is_refused_at_once(tmp_path: Path) -> None:
    # definitions, then 3 GiB of zeros (a sparse file: no disk used). Before: pyulog walked
    # every zero byte resynchronising, in Python (30 s timeout); now the index stops at the
    # first damaged message
    path = tmp_path / "huge.ulg"
    path.write_bytes(ulog_bytes({"a": (0, 1)}))
    with path.open("r+b") as fh:
        fh.truncate(3 * GiB)
    t0 = time.perf_counter()
    proc = run_capped(["inspect", path, "--json"], tmp_path, env={limits.ENV: ""})
    assert_one_line_error(proc, "huge.ulg: ULog holds no data messages")
    assert time.perf_counter() - t0 < 30


def test_over_budget_the_topics_are_indexed_and_loaded_one_by_one(tmp_path: Path,
                                                                 budget) -> None:
    # 40,000 samples of a (12 bytes) and of b (808 bytes): a 33 MB data section, over
    # 32M / 4 = 8 MiB: indexed; reading a loads 0.5 MB, b (32 MB) is refused
    path = tmp_path / "two.ulg"
    path.write_bytes(ulog_bytes({"a": (40_000, 1), "b": (40_000, 200)}))
    assert os.path.getsize(path) > 33e6
    proc = run_capped(["inspect", path, "--json"], tmp_path, env={limits.ENV: "32M"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    topics = {t["topic"]: (t["count"], t["rate_hz"]) for t in json.loads(proc.stdout)["topics"]}
    assert topics == {"a": (40_000, pytest.approx(100.0)), "b": (40_000, pytest.approx(100.0))}
    budget("32M")
    tracemalloc.start()
    with open_log(path) as log:
        assert [i.count for i in log.topics()] == [40_000, 40_000]
        sig = log.read("a")
        _, peak = tracemalloc.get_traced_memory()
        with pytest.raises(MemoryError) as err:
            log.read("b")
    tracemalloc.stop()
    assert str(err.value) == (
        "two.ulg: topic b of the ULog (pyulog loads it whole): 30.82 MiB exceeds the "
        "parsed_bytes limit of 8 MiB (set ILCTOOL_MAX_MEMORY above 32 MiB to raise it)")
    np.testing.assert_array_equal(sig.values[:, 0], np.arange(40_000))
    assert sig.t_ns[0] == 1_000_000_000 and sig.t_ns[-1] == 1_000_000_000 + 399_990_000_000
    assert peak < 8e6, peak  # 3.5 MB measured; the file is 33 MB, pyulog loading it all 33 MB
    # the same topic read whole under the default budget: the same samples
    budget("2G")
    with open_log(path) as log:
        whole = log.read("a")
    np.testing.assert_array_equal(whole.values, sig.values)
    np.testing.assert_array_equal(whole.t_ns, sig.t_ns)
