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

Run: ``python benchmarks/bench_readers.py [--messages 1000000]``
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
from ilctool.io.ros.px4_releases import RELEASES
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


#: ``px4_msgs/msg/VehicleLocalPosition`` as PX4 main (``MESSAGE_VERSION = 2``) declares it.
PX4_VLP = "px4_msgs/msg/VehicleLocalPosition"
PX4_VLP_DEF = RELEASES["main"][0]


def write_px4_mcap(path: Path, n: int, seed: int = 0) -> Path:
    """``n`` VehicleLocalPosition messages (100 Hz) in an MCAP as ``ros2 bag record`` writes
    them (zstd chunks of 1 MiB): payloads serialised by rosbags (every 1000th message) and
    random positions, velocities and headings in between (the other fields zero)."""
    from mcap.writer import CompressionType, Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore
    from rosbags.typesys.store import Nodetype

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(PX4_VLP_DEF, PX4_VLP))
    cls = store.types[PX4_VLP]
    rng = np.random.default_rng(seed)
    t_us = 1_749_663_071_364_729 + 10_000 * np.arange(n, dtype=np.int64)
    kw = {}
    for name, (kind, detail) in store.fielddefs[PX4_VLP][1]:
        if kind == Nodetype.ARRAY:
            kw[name] = np.zeros(detail[1], dtype=np.float32)
        else:
            kw[name] = False if detail[0] == "bool" else 0
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start("ros2", "rosbag2")
        sid = w.register_schema(PX4_VLP, "ros2msg", PX4_VLP_DEF.encode())
        cid = w.register_channel("/fmu/out/vehicle_local_position_v2", "cdr", sid)
        for i in range(n):
            if i % 1000 == 0:
                vals = rng.normal(size=7).astype(np.float32)
                raw = bytearray(store.serialize_cdr(cls(**{
                    **kw, "timestamp": int(t_us[i]), "x": float(vals[0]), "y": float(vals[1]),
                    "z": float(vals[2]), "vx": float(vals[3]), "vy": float(vals[4]),
                    "vz": float(vals[5]), "heading": float(vals[6])}), PX4_VLP))
            else:  # same layout: stamp at 4, floats x..hagl_max after it, random
                raw[4:12] = int(t_us[i]).to_bytes(8, "little")
                raw[24:36] = rng.normal(size=3).astype("<f4").tobytes()  # x, y, z
                raw[56:68] = rng.normal(size=3).astype("<f4").tobytes()  # vx, vy, vz
                raw[104:108] = rng.normal(size=1).astype("<f4").tobytes()  # heading
            t_ns = int(t_us[i]) * 1000 + 3_000_000
            w.add_message(cid, log_time=t_ns, data=bytes(raw), publish_time=t_ns, sequence=i)
        w.finish()
    return path


def px4_slow(path: Path, limit: int) -> tuple[int, float]:
    """The per-message path ilctool took before the layout decoder: rosbags objects from the
    log's definition, :func:`~ilctool.io.readers.decode_objects` on the first ``limit``."""
    from mcap.reader import make_reader

    from ilctool.io.ros.fallback import decode_objects, deserializer

    start = time.perf_counter()
    deser = deserializer(PX4_VLP, PX4_VLP_DEF, ros1=False)
    with path.open("rb") as fh:
        raws = [m.data for _, _, m in itertools.islice(make_reader(fh).iter_messages(), limit)]
    decode_objects(PX4_VLP, [deser(r) for r in raws])
    return len(raws), time.perf_counter() - start


def main_px4(n: int, naive: int) -> int:
    results: dict[str, object] = {
        "python": platform.python_version(), "machine": platform.machine(),
        "cpus": os.cpu_count(), "px4_messages": n,
    }
    with tempfile.TemporaryDirectory(prefix="ilctool-bench-") as tmp:
        start = time.perf_counter()
        path = write_px4_mcap(Path(tmp) / "px4.mcap", n)
        size_mb = path.stat().st_size / 1e6
        print(f"wrote {n} {PX4_VLP} as MCAP: {size_mb:.1f} MB in "
              f"{time.perf_counter() - start:.1f} s")
        n_s, t_s = px4_slow(path, naive)
        n_o, t_o = ours(path, "/fmu/out/vehicle_local_position_v2")
        assert n_o == n
        r_s, r_o = rate(n_s, t_s), rate(n_o, t_o)
        print(f"per-message rosbags path (baseline): {r_s:12,.0f} msg/s  ({n_s} messages)")
        print(f"ilctool open_log().read (layout)  : {r_o:12,.0f} msg/s  ({n_o} messages, "
              f"{t_o:.3f} s); ratio {r_o / r_s:.0f} x")
        results.update(px4_mcap_mb=size_mb, px4_slow_msg_s=r_s, px4_ours_msg_s=r_o,
                       px4_ours_s=t_o, px4_ratio=r_o / r_s)
    print(json.dumps(results, sort_keys=True))
    return 0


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
    ap.add_argument("--px4", type=int, metavar="N", default=0,
                    help="instead: N px4_msgs VehicleLocalPosition in an MCAP, the layout "
                    "decoder against the per-message path (on --naive-messages)")
    args = ap.parse_args(argv)
    if args.px4:
        return main_px4(args.px4, args.naive_messages)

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
