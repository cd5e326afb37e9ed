"""Quad simulator speed: simulated seconds per wall second, log writing included.

The flight: ``ilctool simulate --vehicle quad`` on a figure-eight setpoint table (period 8 s,
1.3 m x 0.4 m, 100 Hz), 5 laps after the 4 s approach (44 s simulated), scenario ``default``
(every disturbance: tilt lag, delay, thrust, wind and drag, turbulence, noise), written as an
MCAP log. Timed per repetition, on one core: ``simulate_quad`` + ``quad_recording`` +
``write_log(..., "mcap")``. The baseline, measured in the same run the same way: the pendulum
rig's default flight (``ilctool simulate``: 8 circles, 12.1 s, scenario ``paper``). Imports and
the rig's one-off controller design are not timed (one warm-up flight each).

Usage::

    python benchmarks/bench_quad.py [--repeat 7] [--laps 5]

Prints one line per repetition and a final JSON line. Target: >= 50x real time.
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
    ap.add_argument("--laps", type=float, default=5.0)
    args = ap.parse_args()

    import numpy as np

    from ilctool.core.paths.nominal import NominalPath
    from ilctool.io.setpoints import setpoint_table
    from ilctool.io.writers import write_log
    from ilctool.sim.quad.recording import quad_recording
    from ilctool.sim.quad.run import QuadConfig, simulate_quad
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    a = np.zeros((2, 3))
    b = np.zeros((2, 3))
    b[0, 0], b[1, 1] = 1.3, 0.4
    table = setpoint_table(NominalPath(8.0, [0.0, 0.0, 1.0], a, b), 100.0)
    quad_cfg = QuadConfig(table, laps=args.laps, scenario="default")
    rig_cfg = SimConfig(scenario="paper", circles=8.0)

    def quad(out: Path) -> float:
        result = simulate_quad(quad_cfg)
        write_log(out, quad_recording(result), "mcap", force=True)
        return result.duration_s

    def rig(out: Path) -> float:
        result = simulate(rig_cfg)
        write_log(out, to_recording(result), "mcap", force=True)
        return result.duration_s

    rows: dict[str, list[float]] = {"quad": [], "rig": []}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.mcap"
        sim_s = {"quad": quad(out), "rig": rig(out)}  # warm-up (imports, rig LQR design)
        for i in range(args.repeat):
            for name, fly in (("quad", quad), ("rig", rig)):
                t0 = time.perf_counter()
                fly(out)
                wall = time.perf_counter() - t0
                rows[name].append(wall)
            print(f"run {i}: quad {rows['quad'][-1] * 1e3:6.1f} ms "
                  f"({sim_s['quad'] / rows['quad'][-1]:5.0f}x), rig "
                  f"{rows['rig'][-1] * 1e3:6.1f} ms ({sim_s['rig'] / rows['rig'][-1]:5.0f}x)")
    best = {k: min(v) for k, v in rows.items()}
    median = {k: sorted(v)[len(v) // 2] for k, v in rows.items()}
    x = {k: sim_s[k] / best[k] for k in best}
    summary = {
        "benchmark": "quad",
        "quad_simulated_s": sim_s["quad"],
        "rig_simulated_s": sim_s["rig"],
        "quad_best_realtime_x": x["quad"],
        "quad_median_realtime_x": sim_s["quad"] / median["quad"],
        "rig_best_realtime_x": x["rig"],
        "rig_median_realtime_x": sim_s["rig"] / median["rig"],
        "quad_over_rig": x["quad"] / x["rig"],
        "target_realtime_x": 50.0,
        "python": platform.python_version(),
        "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }
    print(f"quad: {sim_s['quad']:.1f} s simulated, best {best['quad'] * 1e3:.0f} ms = "
          f"{x['quad']:.0f}x real time (median {summary['quad_median_realtime_x']:.0f}x); rig "
          f"baseline {x['rig']:.0f}x; quad / rig {summary['quad_over_rig']:.1f}")
    print(json.dumps(summary, sort_keys=True))


if __name__ == "__main__":
    main()
