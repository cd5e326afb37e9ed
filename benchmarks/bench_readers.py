"""Reader benchmark: ilctool's vectorised readers against the loops a user would write.

Writes a large MCAP (``--messages`` PoseStamped on ``/pose`` plus other traffic on three more
topics) with :func:`ilctool.io.writers.write_log` into a temporary directory, then times in the
same run:

(a) the naive ``mcap`` + ``mcap_ros2`` loop (``iter_decoded_messages``, one decoded Python
    object per message, values collected into a list),
(b) the naive ``rosbags`` loop (``AnyReader.messages`` + ``deserialize``),
(c) ``ilctool.io.readers.open_log(path).read("/pose")``.

The naive loops run on the first ``--naive-messages`` messages (they are slow) and are scaled
per message. Then the same for a rosbag2 (sqlite3) bag and a ROS 1 bag of ``--bag-messages``
poses, a time-window read, and the peak memory of a full read (tracemalloc, separate pass).

Prints human-readable lines and, last, one JSON line with all figures.

Run: ``/work/venv/bin/python benchmarks/bench_readers.py [--messages 1000000]``
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from ilctool.io.readers import open_log
from ilctool.io.signals import Recording, TopicData
from ilctool.io.writers import write_log

POSE = "geometry_msgs/msg/PoseStamped"


def make_recording(n_pose: int, seed: int = 0) -> Recording:
    """``n_pose`` poses at 200 Hz plus pendulum (200 Hz / 4), state and iteration (50 Hz)."""
    rng = np.random.default_rng(seed)
    t0 = 1_700_000_000_000_000_000
    t_pose = t0 + 5_000_000 * np.arange(n_pose, dtype=np.int64)
    t_slow = t_pose[::4] + 1_000
    k = t_slow.shape[0]
    return Recording([
        TopicData("/pose", POSE, t_pose, rng.normal(size=(n_pose, 7)),
                  header_stamp_ns=t_pose - 3_000_000),
        TopicData("/pendulum", "geometry_msgs/msg/PointStamped", t_slow,
                  rng.normal(size=(k, 3))),
        TopicData("/state", "std_msgs/msg/Float64MultiArray", t_slow, rng.normal(size=(k, 14)),
                  labels=tuple(f"s{i}" for i in range(14))),
        TopicData("/iteration", "std_msgs/msg/Int32", t_slow, np.zeros((k, 1))),
    ])


def naive_mcap_ros2(path: Path, limit: int) -> tuple[int, float]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    rows = []
    start = time.perf_counter()
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, _, _, m in itertools.islice(reader.iter_decoded_messages(topics=["/pose"]),
                                           limit):
            p, q = m.pose.position, m.pose.orientation
            rows.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                         p.x, p.y, p.z, q.x, q.y, q.z, q.w))
    np.array(rows)
    return len(rows), time.perf_counter() - start


def naive_rosbags(path: Path, limit: int, topic: str = "/pose") -> tuple[int, float]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    rows = []
    start = time.perf_counter()
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in itertools.islice(reader.messages(connections=conns), limit):
            m = reader.deserialize(raw, conn.msgtype)
            p, q = m.pose.position, m.pose.orientation
            rows.append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                         p.x, p.y, p.z, q.x, q.y, q.z, q.w))
    np.array(rows)
    return len(rows), time.perf_counter() - start


def ours(path: Path, topic: str = "/pose", repeats: int = 3, **kw) -> tuple[int, float]:
    best = float("inf")
    n = 0
    for _ in range(repeats):
        start = time.perf_counter()
        with open_log(path) as log:
            sig = log.read(topic, **kw)
        best = min(best, time.perf_counter() - start)
        n = len(sig)
    return n, best


def peak_memory(path: Path) -> tuple[float, float]:
    """(peak traced MB during a full read, MB of the returned arrays)."""
    tracemalloc.start()
    with open_log(path) as log:
        sig = log.read("/pose")
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    out = sig.values.nbytes + sig.t_ns.nbytes + sig.log_time_ns.nbytes
    return peak / 1e6, out / 1e6


def rate(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else float("inf")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--messages", type=int, default=1_000_000,
                    help="PoseStamped messages in the MCAP (default 1000000)")
    ap.add_argument("--naive-messages", type=int, default=100_000,
                    help="messages the naive loops decode (scaled per message)")
    ap.add_argument("--bag-messages", type=int, default=200_000,
                    help="PoseStamped messages in the rosbag2 / ROS 1 bags")
    args = ap.parse_args(argv)

    results: dict[str, object] = {
        "python": platform.python_version(), "machine": platform.machine(),
        "cpus": os.cpu_count(), "messages": args.messages,
    }
    with tempfile.TemporaryDirectory(prefix="ilctool-bench-") as tmp:
        root = Path(tmp)
        rec = make_recording(args.messages)
        start = time.perf_counter()
        mcap = write_log(root / "big.mcap", rec)
        write_s = time.perf_counter() - start
        total = sum(len(t) for t in rec.topics)
        size_mb = mcap.stat().st_size / 1e6
        print(f"wrote {total} messages ({args.messages} PoseStamped) as MCAP: {size_mb:.1f} MB "
              f"in {write_s:.2f} s ({rate(total, write_s):,.0f} msg/s)")
        results.update(mcap_write_s=write_s, mcap_mb=size_mb, mcap_total_messages=total)

        n_a, t_a = naive_mcap_ros2(mcap, args.naive_messages)
        n_b, t_b = naive_rosbags(mcap, args.naive_messages)
        n_c, t_c = ours(mcap)
        assert n_c == args.messages
        r_a, r_b, r_c = rate(n_a, t_a), rate(n_b, t_b), rate(n_c, t_c)
        faster = max(r_a, r_b)
        print(f"(a) mcap_ros2 iter_decoded_messages : {r_a:12,.0f} msg/s  ({n_a} messages)")
        print(f"(b) rosbags AnyReader.deserialize   : {r_b:12,.0f} msg/s  ({n_b} messages)")
        print(f"(c) ilctool open_log().read('/pose'): {r_c:12,.0f} msg/s  ({n_c} messages, "
              f"{t_c:.3f} s)")
        print(f"    ratio ours / faster naive       : {r_c / faster:12.1f} x  "
              f"(target >= 20 x, >= 1,000,000 msg/s)")
        results.update(naive_mcap_ros2_msg_s=r_a, naive_rosbags_msg_s=r_b, ours_mcap_msg_s=r_c,
                       ours_mcap_s=t_c, ratio_vs_faster_naive=r_c / faster)

        lo = int(rec.topics[0].log_time_ns[args.messages // 2])
        hi = int(rec.topics[0].log_time_ns[args.messages // 2 + args.messages // 10])
        n_w, t_w = ours(mcap, start_ns=lo, end_ns=hi)
        print(f"    10% time window                 : {n_w} messages in {t_w * 1e3:.1f} ms "
              f"({t_w / t_c * 100:.0f}% of the full read)")
        results.update(window_messages=n_w, window_s=t_w)

        peak_mb, out_mb = peak_memory(mcap)
        print(f"    peak traced memory of a full read: {peak_mb:.0f} MB for {out_mb:.0f} MB of "
              f"output arrays (file {size_mb:.0f} MB)")
        results.update(peak_traced_mb=peak_mb, output_mb=out_mb)
        del rec

        bag_rec = make_recording(args.bag_messages, seed=1)
        for fmt, name in (("rosbag2", "bag2"), ("rosbag1", "big.bag")):
            start = time.perf_counter()
            path = write_log(root / name, bag_rec, fmt)
            w_s = time.perf_counter() - start
            n_o, t_o = ours(path)
            n_n, t_n = naive_rosbags(path, args.naive_messages)
            r_o, r_n = rate(n_o, t_o), rate(n_n, t_n)
            print(f"{fmt:8s}: write {w_s:.2f} s; rosbags naive {r_n:10,.0f} msg/s; ilctool "
                  f"{r_o:12,.0f} msg/s ({n_o} messages, {t_o:.3f} s); ratio {r_o / r_n:.1f} x")
            results.update({f"{fmt}_write_s": w_s, f"{fmt}_naive_rosbags_msg_s": r_n,
                            f"{fmt}_ours_msg_s": r_o, f"{fmt}_ratio": r_o / r_n})
    print(json.dumps(results, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
