"""Whole-process ``ilctool fit`` on a long log, against the naive rosbags loop of the same run.

Writes (into a temporary directory) a ``--hours`` long MCAP as the simulator's logs are laid
out: ``/vehicle/pose`` PoseStamped at 200 Hz (the measurement: the circle plus a repeating
error and noise) and ``/vehicle/reference`` PoseStamped at 50 Hz on a circle of R 0.3 m at
4.146 rad/s, with :func:`ilctool.io.writers.write_log` (1 hour: 720,000 + 180,000 messages).
Then times in the same run:

(a) ``ilctool fit LOG -o fit.json`` as a fresh process (interpreter start, imports, reading,
    circle detection on the whole reference, the fit of the last 3 circles, writing the fit;
    best of ``--repeats``), wall time and CPU time (user + sys of the process, all threads:
    the steadier figure on a shared machine). ilctool's bytecode is compiled first, as
    ``pip install`` does (an editable checkout under ``PYTHONDONTWRITEBYTECODE=1`` would
    otherwise recompile every module in every run, ~40 ms); ``--no-compile`` skips that;
(b) the naive rosbags loop a user would write to get the two topics into arrays
    (``AnyReader.messages`` + ``deserialize``), on the first ``--naive-messages`` messages and
    scaled to the whole log;
(c) in process, the parts of (a): reading the reference, ``plan_circles`` on it (circle
    detection and complete circles), reading the measurement window.

Prints human-readable lines and, last, one JSON line with all figures.

Run: ``python benchmarks/bench_fit.py [--hours 1] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import compileall
import itertools
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from ilctool.io.signals import Recording, TopicData
from ilctool.io.writers import write_log

POSE = "geometry_msgs/msg/PoseStamped"
OMEGA = 4.146
RADIUS = 0.3


def make_recording(hours: float, seed: int = 0) -> Recording:
    """Pose at 200 Hz and reference at 50 Hz on the circle for ``hours`` hours."""
    rng = np.random.default_rng(seed)
    t0 = 1_700_000_000_000_000_000
    n = int(round(hours * 3600 * 200))
    t_pose = t0 + 5_000_000 * np.arange(n, dtype=np.int64)
    t_ref = t_pose[::4]
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (1, 1))

    def circle(t_ns: np.ndarray, err: float) -> np.ndarray:
        th = OMEGA * (t_ns - t0) * 1e-9
        r = RADIUS + err * np.cos(th)
        xyz = np.column_stack([r * np.cos(th), r * np.sin(th), 1.0 + err * np.sin(th)])
        return np.hstack([xyz, np.repeat(quat, t_ns.size, axis=0)])

    pose = circle(t_pose, 0.02)
    pose[:, :3] += rng.normal(0, 2e-3, size=(n, 3))
    return Recording([
        TopicData("/vehicle/pose", POSE, t_pose + 3_000_000, pose, header_stamp_ns=t_pose),
        TopicData("/vehicle/reference", POSE, t_ref, circle(t_ref, 0.0), header_stamp_ns=t_ref),
    ])


def naive_rosbags(path: Path, limit: int) -> tuple[int, float]:
    """Both topics into arrays the way a user would (first ``limit`` messages)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    rows: dict[str, list[tuple[float, ...]]] = {"/vehicle/pose": [], "/vehicle/reference": []}
    start = time.perf_counter()
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        conns = [c for c in reader.connections if c.topic in rows]
        for conn, _, raw in itertools.islice(reader.messages(connections=conns), limit):
            m = reader.deserialize(raw, conn.msgtype)
            p = m.pose.position
            rows[conn.topic].append((m.header.stamp.sec * 10**9 + m.header.stamp.nanosec,
                                     p.x, p.y, p.z))
    arrays = {k: np.array(v) for k, v in rows.items()}
    return sum(len(a) for a in arrays.values()), time.perf_counter() - start


def whole_process(path: Path, out: Path, repeats: int) -> tuple[float, float, str]:
    """Best wall time and best CPU time (user + sys of the child, all threads) of the process."""
    exe = Path(sys.executable).with_name("ilctool")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-c",
                                          "from ilctool.cli.main import main; main()"]
    best, best_cpu, text = float("inf"), float("inf"), ""
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        res = subprocess.run(cmd + ["fit", str(path), "-o", str(out), "--force"],
                             capture_output=True, text=True, check=False)
        elapsed = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        if res.returncode != 0:
            raise SystemExit(f"ilctool fit failed: {res.stderr.strip()}")
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        best, best_cpu, text = min(best, elapsed), min(best_cpu, cpu), res.stdout
    return best, best_cpu, text


def parts(path: Path) -> dict[str, float]:
    """In-process times of reading the reference, planning the circles, reading the window."""
    from ilctool.core.paths.circles import Track
    from ilctool.core.paths.segmentation import SegmentOptions, plan_circles
    from ilctool.io.readers import open_log

    out: dict[str, float] = {}
    with open_log(path) as log:
        start = time.perf_counter()
        ref = log.read("/vehicle/reference")
        out["read_reference_s"] = time.perf_counter() - start
        t0 = int(ref.t_ns[0])
        track = Track("reference", (ref.t_ns - t0) * 1e-9, ref.values[:, :3])
        start = time.perf_counter()
        plan = plan_circles(track, options=SegmentOptions())
        out["plan_circles_s"] = time.perf_counter() - start
        lo = t0 + int((plan.selection.t_start - 2.25) * 1e9)
        hi = t0 + int((plan.selection.t_end + 2.25) * 1e9)
        start = time.perf_counter()
        log.read("/vehicle/pose", start_ns=lo, end_ns=hi)
        out["read_window_s"] = time.perf_counter() - start
        start = time.perf_counter()
        log.read("/vehicle/pose")
        out["read_all_pose_s"] = time.perf_counter() - start
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--naive-messages", type=int, default=100_000)
    ap.add_argument("--no-compile", action="store_true",
                    help="do not compile ilctool's bytecode before timing")
    args = ap.parse_args()
    if not args.no_compile:
        import ilctool

        compileall.compile_dir(Path(ilctool.__file__).parent, quiet=1)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "long.mcap"
        rec = make_recording(args.hours)
        write_log(path, rec, fmt="mcap")
        n_msgs = sum(len(td) for td in rec.topics)
        size_mb = path.stat().st_size / 1e6
        print(f"log: {args.hours:g} h, {n_msgs} messages, {size_mb:.0f} MB")
        fit_s, fit_cpu, text = whole_process(path, Path(tmp) / "fit.json", args.repeats)
        print(f"(a) ilctool fit, whole process: {fit_s:.3f} s wall, {fit_cpu:.3f} s CPU "
              f"(best of {args.repeats}; load average {os.getloadavg()[0]:.1f}; bytecode "
              f"{'not ' if args.no_compile else ''}precompiled)")
        print("    " + text.splitlines()[0])
        cpu0 = time.process_time()
        n_naive, naive_s = naive_rosbags(path, args.naive_messages)
        naive_cpu = (time.process_time() - cpu0) / n_naive * n_msgs
        naive_all = naive_s / n_naive * n_msgs
        print(f"(b) naive rosbags loop: {n_naive} messages in {naive_s:.2f} s -> "
              f"{naive_all:.1f} s for the whole log")
        p = parts(path)
        print("(c) in process: read reference {read_reference_s:.3f} s, plan_circles "
              "{plan_circles_s:.3f} s, read the 3-circle window {read_window_s:.3f} s "
              "(reading every pose: {read_all_pose_s:.3f} s)".format(**p))
        ratio = naive_all / fit_s
        print(f"ratio naive rosbags / ilctool fit: {ratio:.0f} x; target whole process "
              f"<= 0.6 s: {'met' if fit_s <= 0.6 else 'NOT met'}")
        print(json.dumps({
            "hours": args.hours, "messages": n_msgs, "file_mb": size_mb,
            "fit_whole_process_s": fit_s, "fit_whole_process_cpu_s": fit_cpu,
            "naive_rosbags_s": naive_all, "naive_rosbags_cpu_s": naive_cpu,
            "load_average": os.getloadavg()[0], "precompiled": not args.no_compile,
            "naive_messages": n_naive, "ratio": ratio, **p,
            "python": platform.python_version(), "cpus": os.cpu_count(),
        }, sort_keys=True))


if __name__ == "__main__":
    main()
