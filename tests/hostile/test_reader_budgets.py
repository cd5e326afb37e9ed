"""Logs and files that expand or declare more than the budgets: refused at once, in one line.

Every generator writes at most about 100 MB (most a few KB) that stand for GiB of messages,
files or rows; the command runs under the caps of :mod:`tests.hostile._run` (1 GiB address
space, 30 s).
"""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.hostile._run import assert_one_line_error, run_capped
from tests.hostile.test_readers_hostile import (
    POSE,
    _rec,
    _s,
    _u32,
    _u64,
    mcap_schema_channel,
    pose_table,
    rosbag2_dir,
    sqlite_bag,
    zstd_zeros,
)

GiB = 1 << 30
MiB = 1 << 20


def inspect(path: Path, cwd: Path, **env: str) -> subprocess.CompletedProcess[str]:
    return run_capped(["inspect", str(path), "--json"], cwd, env=env or None)


# ------------------------------------------------------------------------------------------
# MCAP
# ------------------------------------------------------------------------------------------
def dense_summaryless_mcap(path: Path, n_messages: int = 2 * 10**7) -> Path:
    """No summary; chunks (zstd) of empty-payload messages, ``n_messages`` in all."""
    import zstandard

    msg = _rec(0x05, struct.pack("<HI", 1, 0) + _u64(5) + _u64(5))
    per_chunk = 4 * 10**6  # 124 MB of records per chunk, under unit_bytes
    records = msg * per_chunk
    data = zstandard.ZstdCompressor(level=1).compress(records)
    chunk = _rec(0x06, _u64(5) + _u64(5) + _u64(len(records)) + _u32(0) + _s("zstd")
                 + _u64(len(data)) + data)
    out = bytearray(b"\x89MCAP0\r\n" + _rec(0x01, _s("ros2") + _s("hostile")))
    out += mcap_schema_channel([(1, "/vehicle/pose", POSE)])
    out += chunk * (n_messages // per_chunk)
    out += _rec(0x0F, _u32(0)) + _rec(0x02, _u64(0) + _u64(0) + _u32(0)) + b"\x89MCAP0\r\n"
    path.write_bytes(bytes(out))
    return path


def test_a_dense_summaryless_mcap_is_refused_at_the_record_budget(tmp_path):
    path = dense_summaryless_mcap(tmp_path / "dense.mcap")
    assert path.stat().st_size < 4 * MiB
    assert_one_line_error(inspect(path, tmp_path), "records of a summary-less MCAP",
                          "scan_records")


# ------------------------------------------------------------------------------------------
# rosbag2
# ------------------------------------------------------------------------------------------
def test_a_bag_listing_one_file_5000_times_is_refused(tmp_path):
    bag = rosbag2_dir(tmp_path / "many", files=["b_0.db3"] * 5000)
    sqlite_bag(bag / "b_0.db3", pose_table(5))
    assert_one_line_error(inspect(bag, tmp_path), "storage files listed", "file_count")
    bag = rosbag2_dir(tmp_path / "twice", files=["b_0.db3", "b_0.db3"])
    sqlite_bag(bag / "b_0.db3", pose_table(5))
    assert_one_line_error(inspect(bag, tmp_path), "more than once", "b_0.db3")


def test_message_mode_blobs_of_100_mib_each_are_refused(tmp_path):
    bag = rosbag2_dir(tmp_path / "blobs", files=["b_0.db3"], compression_mode="message")
    table = {k: [(t, zstd_zeros(100 * MiB)) for t, _ in v] for k, v in pose_table(40).items()}
    sqlite_bag(bag / "b_0.db3", table)
    assert sum(p.stat().st_size for p in bag.iterdir()) < 4 * MiB
    assert_one_line_error(inspect(bag, tmp_path), "decompressed messages", "inflight_bytes")


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    return int(proc.stdout)


def test_file_mode_expansion_is_bounded_and_its_directory_always_removed(tmp_path):
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    stale = tmp / f"ilctool-rosbag2-{_dead_pid()}-killed"  # left by a killed reader
    stale.mkdir()
    (stale / "b_0.db3").write_bytes(b"\0" * 4096)
    bag = rosbag2_dir(tmp_path / "expand", files=["b_0.db3.zstd"], compression_mode="file")
    (bag / "b_0.db3.zstd").write_bytes(zstd_zeros(6 * GiB, with_size=False))
    assert (bag / "b_0.db3.zstd").stat().st_size < MiB
    proc = inspect(bag, tmp_path, TMPDIR=str(tmp))
    assert_one_line_error(proc, "expansion_bytes")
    assert list(tmp.iterdir()) == []  # neither this run's directory nor the stale one


# ------------------------------------------------------------------------------------------
# ULog
# ------------------------------------------------------------------------------------------
def _msg(kind: bytes, body: bytes) -> bytes:
    return struct.pack("<H", len(body)) + kind + body


def flooded_ulog(path: Path, n_logging: int = 8 * 10**6) -> Path:
    """A valid ULog (one topic, 200 samples) followed by ``n_logging`` logging messages."""
    out = b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 0) + _msg(b"B", bytes(40))
    out += _msg(b"F", b"vehicle_local_position:uint64_t timestamp;float x;")
    out += _msg(b"A", struct.pack("<BH", 0, 0) + b"vehicle_local_position")
    for i in range(200):
        out += _msg(b"D", struct.pack("<HQf", 0, 1_000_000 + 10_000 * i, 0.0))
    rows = np.zeros(n_logging, dtype=[("size", "<u2"), ("kind", "u1"), ("level", "u1"),
                                      ("t", "<u8"), ("text", "S2")])
    rows["size"], rows["kind"], rows["level"], rows["text"] = 11, ord("L"), ord("6"), b"hi"
    rows["t"] = 2_000_000
    path.write_bytes(out + rows.tobytes())
    return path


def test_a_ulog_flooded_with_logging_messages_is_refused(tmp_path):
    path = flooded_ulog(tmp_path / "flood.ulg")
    assert 90 * MiB < path.stat().st_size < 110 * MiB
    assert_one_line_error(inspect(path, tmp_path), "logging and info messages", "loop_items")


# ------------------------------------------------------------------------------------------
# fits, corrections, exports
# ------------------------------------------------------------------------------------------
def _big_order(src: Path, dst: Path, order: int, keys: tuple[str, ...]) -> Path:
    doc = json.loads(src.read_text())
    width = len(doc[keys[0]][0])
    doc["order"] = order
    for key in keys:
        doc[key] = [[0.0] * width] * order
    dst.write_text(json.dumps(doc))
    return dst


def test_fit_and_corrections_of_order_200000_are_refused(tmp_path, valid_dir):
    fit = _big_order(valid_dir / "fit.json", tmp_path / "fit.json", 200_000,
                     ("a", "b", "a_se", "b_se"))
    proc = run_capped(["update", "--fit", str(fit), "--model", str(valid_dir / "model.json"),
                       "-o", "c.json"], tmp_path)
    assert_one_line_error(proc, "fit.json: order", "series_order")
    corr = _big_order(valid_dir / "corr.json", tmp_path / "corr.json", 200_000, ("r", "s"))
    proc = run_capped(["export", str(corr), "--format", "ros2-params", "-o", "p.yaml"],
                      tmp_path)
    assert_one_line_error(proc, "corr.json: order", "series_order")
    assert not (tmp_path / "c.json").exists() and not (tmp_path / "p.yaml").exists()


def test_report_on_an_order_1000_fit_is_refused(tmp_path, valid_dir):
    run = tmp_path / "run"
    run.mkdir()
    _big_order(valid_dir / "fit.json", run / "fit.json", 1000, ("a", "b", "a_se", "b_se"))
    proc = run_capped(["report", str(run), "-o", str(tmp_path / "r.png")], tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert "series_order" in proc.stderr or "no fit file" in proc.stderr, proc.stderr
    assert not (tmp_path / "r.png").exists()


def test_export_rows_are_bounded_before_the_table_is_allocated(tmp_path):
    from ilctool.core.paths.nominal import NominalPath
    from ilctool.core.types import Corrections
    from ilctool.io.files import write_corrections

    period = 99_999.0
    nominal = NominalPath(period, np.array([0.0, 0.0, 1.0]), np.array([[1.0, 0.0, 0.0]]),
                          np.array([[0.0, 1.0, 0.0]]))
    write_corrections(tmp_path / "long.json", Corrections(
        iteration=0, order=1, omega=2 * math.pi / period, inputs=("x", "y", "z"),
        r0=np.zeros(3), r=np.zeros((1, 3)), s=np.zeros((1, 3)), gamma=0.3, method="pinv",
        nominal=nominal.as_dict()))
    proc = run_capped(["export", "long.json", "--format", "setpoints", "-o", "sp.csv"],
                      tmp_path)
    assert_one_line_error(proc, "rows", "export_rows")
    assert not (tmp_path / "sp.csv").exists()
    assert os.listdir(tmp_path) == ["long.json"]


# ------------------------------------------------------------------------------------------
# batch patterns
# ------------------------------------------------------------------------------------------
def test_a_batch_pattern_never_walks_a_symlink_loop(tmp_path, sim_log):
    deep = tmp_path / "logs" / "day1"
    deep.mkdir(parents=True)
    os.symlink(sim_log, deep / "a.mcap")
    for k in range(3):  # three links back up: 3^depth paths if links were followed
        os.symlink("..", deep / f"loop{k}")
    proc = run_capped(["batch", "inspect", "logs/**/*.mcap", "--out", "out", "--workers", "0"],
                      tmp_path, timeout_s=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    import csv

    with open(tmp_path / "out" / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [Path(r["log"]).name for r in rows] == ["a.mcap"]
