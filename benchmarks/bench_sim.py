"""Simulator speed: simulated seconds per wall second for the default flight, log writing included.

The default flight is what ``ilctool simulate -o x.mcap`` flies: 8 circles (12.1 s) of the
``paper`` scenario on the default rig, written as an MCAP log. Timed per repetition, on one core:
``simulate`` (controller design, noise draws, the closed loop, result arrays) + ``to_recording``
+ ``write_log(..., "mcap")``. The first flight of the process pays for the controller design
(LQR and observer, cached afterwards, as in a learning run); both it and the best of the rest
are reported. Imports are not timed.

Usage::

    python benchmarks/bench_sim.py [--repeat 7] [--circles 8] [--integration-hz HZ]

Prints one line per repetition and a final JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--circles", type=float, default=8.0)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--integration-hz", type=int, default=None)
    args = ap.parse_args()

    import control  # noqa: F401  (the lazy imports of the first flight are not timed)
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401
    import scipy.signal  # noqa: F401

    from ilctool.io.writers import write_log
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    cfg = SimConfig(scenario=args.scenario, circles=args.circles,
                    integration_hz=args.integration_hz)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.mcap"
        for i in range(args.repeat):
            t0 = time.perf_counter()
            result = simulate(cfg)
            t1 = time.perf_counter()
            rec = to_recording(result)
            t2 = time.perf_counter()
            write_log(out, rec, "mcap", force=True)
            t3 = time.perf_counter()
            row = {"simulate_s": t1 - t0, "recording_s": t2 - t1, "write_s": t3 - t2,
                   "total_s": t3 - t0, "realtime_x": result.duration_s / (t3 - t0)}
            rows.append(row)
            print(f"run {i}: simulate {row['simulate_s'] * 1e3:6.1f} ms, recording "
                  f"{row['recording_s'] * 1e3:4.1f} ms, write {row['write_s'] * 1e3:5.1f} ms, "
                  f"total {row['total_s'] * 1e3:6.1f} ms -> {row['realtime_x']:5.1f}x real time")
        size = out.stat().st_size
    best = min(rows[1:] or rows, key=lambda r: r["total_s"])
    median = sorted(r["total_s"] for r in rows[1:] or rows)[len(rows[1:] or rows) // 2]
    summary = {
        "benchmark": "sim",
        "scenario": args.scenario,
        "circles": args.circles,
        "simulated_s": result.duration_s,
        "integration_hz": args.integration_hz or "auto (100)",
        "log_bytes": size,
        "first_total_s": rows[0]["total_s"],
        "first_realtime_x": rows[0]["realtime_x"],
        "best_total_s": best["total_s"],
        "best_realtime_x": best["realtime_x"],
        "median_realtime_x": result.duration_s / median,
        "best_breakdown_s": {k: best[k] for k in ("simulate_s", "recording_s", "write_s")},
        "python": platform.python_version(),
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }
    print(f"default flight: {result.duration_s:.2f} s simulated; best {best['total_s'] * 1e3:.1f}"
          f" ms wall = {best['realtime_x']:.0f}x real time (median "
          f"{summary['median_realtime_x']:.0f}x, first run {rows[0]['realtime_x']:.0f}x), "
          f"log {size / 1e3:.0f} kB")
    print(json.dumps(summary, sort_keys=True))


if __name__ == "__main__":
    main()
