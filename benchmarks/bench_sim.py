"""Simulator speed: simulated seconds per wall second for the default flight, log writing included.

The default flight is what ``ilctool simulate -o x.mcap`` flies: 8 circles (12.1 s) of the
``paper`` scenario on the default rig, written as an MCAP log. Timed per repetition, on one core:
``simulate`` (controller design, noise draws, the closed loop, result arrays) + ``to_recording``
+ ``write_log(..., "mcap")``. The first flight of the process pays for the controller design
(LQR and observer, cached afterwards, as in a learning run); both it and the best of the rest
are reported. Imports are not timed.

Two ratios, each against a baseline measured in the same run:

* always, the plant kernel: the simulator's unrolled RK4 step
  (:func:`ilctool.sim.rig.plant.make_stepper`) against the reference step on lists,
  :func:`ilctool.rig.physics.plant_step_v`, on the same states and inputs (best of 5 rounds);
* with ``--baseline DIR`` (a directory holding another version of the ``ilctool`` package, e.g.
  ``git archive main ilctool | tar -x -C DIR``), the whole flight of this checkout against that
  version: each of ``--rounds`` rounds flies ``--repeat`` flights in a fresh process of each
  version, in alternating order, and the ratio is the baseline's best wall time over this
  checkout's (above 1: this checkout is faster); the same for the RK4 step alone (the kernel
  benchmark above, run in each of those processes), the steadier figure on a loaded machine.

Usage::

    python benchmarks/bench_sim.py [--repeat 7] [--circles 8] [--integration-hz HZ]
                                   [--baseline DIR] [--rounds 3]

Prints human-readable lines and a final JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def fly(repeat: int, circles: float, scenario: str, integration_hz: int | None,
        verbose: bool) -> dict[str, Any]:
    """Time ``repeat`` default flights in this process; the summary of :func:`main`'s JSON."""
    import control  # noqa: F401  (the lazy imports of the first flight are not timed)
    import scipy.linalg  # noqa: F401
    import scipy.optimize  # noqa: F401
    import scipy.signal  # noqa: F401

    from ilctool.io.writers import write_log
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    cfg = SimConfig(scenario=scenario, circles=circles, integration_hz=integration_hz)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.mcap"
        for i in range(repeat):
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
            if verbose:
                print(f"run {i}: simulate {row['simulate_s'] * 1e3:6.1f} ms, recording "
                      f"{row['recording_s'] * 1e3:4.1f} ms, write {row['write_s'] * 1e3:5.1f} "
                      f"ms, total {row['total_s'] * 1e3:6.1f} ms -> {row['realtime_x']:5.1f}x "
                      "real time")
        size = out.stat().st_size
    rest = rows[1:] or rows
    best = min(rest, key=lambda r: r["total_s"])
    median = sorted(r["total_s"] for r in rest)[len(rest) // 2]
    return {
        "simulated_s": result.duration_s,
        "log_bytes": size,
        "first_total_s": rows[0]["total_s"],
        "first_realtime_x": rows[0]["realtime_x"],
        "best_total_s": best["total_s"],
        "best_realtime_x": best["realtime_x"],
        "median_total_s": median,
        "median_realtime_x": result.duration_s / median,
        "best_breakdown_s": {k: best[k] for k in ("simulate_s", "recording_s", "write_s")},
    }


def kernel_ratio(steps: int = 2000, rounds: int = 5) -> dict[str, float]:
    """Best time per step of the simulator's RK4 step and of the reference step on lists, us."""
    import numpy as np

    from ilctool.rig import physics as ph
    from ilctool.rig.parameters import RigParameters
    from ilctool.sim.rig.plant import PlantConfig, make_stepper

    params = RigParameters()
    step, _ = make_stepper(PlantConfig(params, pendulum_length_m=params.pendulum_length_m,
                                       rate_time_constant_s=params.rate_time_constant_s))
    rng = np.random.default_rng(0)
    states = [(ph.nominal_plant_state(params, th) + rng.normal(0.0, 0.02, 16)).tolist()
              for th in rng.uniform(0.0, 6.28, steps)]
    v = (10.5, 0.2, -0.1, 0.05)
    gust = (0.0, 0.0, 0.0)
    h, W = 0.01, params.omega
    fast, loop = [], []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for i, X in enumerate(states):
            step(X, i * h, h, v, gust)
        t1 = time.perf_counter()
        for i, X in enumerate(states):
            ph.plant_step_v(X, W * i * h, h, v, params)
        t2 = time.perf_counter()
        fast.append((t1 - t0) / steps)
        loop.append((t2 - t1) / steps)
    return {"step_us": min(fast) * 1e6, "reference_step_us": min(loop) * 1e6,
            "ratio": min(loop) / min(fast)}


def _worker_run(path: Path, args: argparse.Namespace) -> dict[str, Any]:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--repeat",
           str(args.repeat), "--circles", str(args.circles), "--scenario", args.scenario]
    if args.integration_hz is not None:
        cmd += ["--integration-hz", str(args.integration_hz)]
    env = dict(os.environ, PYTHONPATH=str(path))
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True)
    out: dict[str, Any] = json.loads(res.stdout.splitlines()[-1])
    return out


def compare(args: argparse.Namespace) -> dict[str, Any]:
    """This checkout against ``--baseline`` in fresh processes, interleaved; best of all."""
    base = Path(args.baseline).resolve()
    if not (base / "ilctool" / "__init__.py").is_file():
        raise SystemExit(f"--baseline {base}: no ilctool package in it")
    runs: dict[str, list[dict[str, Any]]] = {"this": [], "baseline": []}
    for k in range(args.rounds):
        order = [("this", REPO), ("baseline", base)]
        for name, path in order if k % 2 == 0 else order[::-1]:
            r = _worker_run(path, args)
            runs[name].append(r)
            print(f"round {k} {name:8s} ({r['ilctool']}): best {r['best_total_s'] * 1e3:6.1f} ms"
                  f" = {r['best_realtime_x']:5.1f}x, median {r['median_total_s'] * 1e3:6.1f} ms,"
                  f" RK4 step {r['kernel']['step_us']:.2f} us")
    best = {n: min(r["best_total_s"] for r in rs) for n, rs in runs.items()}
    median = {n: sorted(r["median_total_s"] for r in rs)[len(rs) // 2] for n, rs in runs.items()}
    step = {n: min(r["kernel"]["step_us"] for r in rs) for n, rs in runs.items()}
    return {"baseline": str(base), "rounds": args.rounds,
            "this_best_total_s": best["this"], "baseline_best_total_s": best["baseline"],
            "ratio_best": best["baseline"] / best["this"],
            "this_median_total_s": median["this"], "baseline_median_total_s": median["baseline"],
            "ratio_median": median["baseline"] / median["this"],
            "this_step_us": step["this"], "baseline_step_us": step["baseline"],
            "ratio_step": step["baseline"] / step["this"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--circles", type=float, default=8.0)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--integration-hz", type=int, default=None)
    ap.add_argument("--baseline", default=None,
                    help="directory holding another ilctool package to compare against")
    ap.add_argument("--rounds", type=int, default=3, help="--baseline: processes per version")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()

    if args.worker:
        import ilctool

        summary = fly(args.repeat, args.circles, args.scenario, args.integration_hz, False)
        summary["ilctool"] = str(Path(ilctool.__file__).resolve().parents[1])
        summary["kernel"] = kernel_ratio()
        print(json.dumps(summary, sort_keys=True))
        return

    flights = fly(args.repeat, args.circles, args.scenario, args.integration_hz, True)
    kernel = kernel_ratio()
    summary: dict[str, Any] = {
        "benchmark": "sim",
        "scenario": args.scenario,
        "circles": args.circles,
        "integration_hz": args.integration_hz or "auto (100)",
        **flights,
        "kernel": kernel,
        "python": platform.python_version(),
    }
    print(f"default flight: {flights['simulated_s']:.2f} s simulated; best "
          f"{flights['best_total_s'] * 1e3:.1f} ms wall = {flights['best_realtime_x']:.0f}x real "
          f"time (median {flights['median_realtime_x']:.0f}x, first run "
          f"{flights['first_realtime_x']:.0f}x), log {flights['log_bytes'] / 1e3:.0f} kB")
    print(f"plant kernel: RK4 step {kernel['step_us']:.1f} us, reference step on lists "
          f"{kernel['reference_step_us']:.1f} us: {kernel['ratio']:.2f}x")
    if args.baseline:
        summary["versus_baseline"] = vs = compare(args)
        print(f"against {vs['baseline']}: best {vs['this_best_total_s'] * 1e3:.1f} ms vs "
              f"{vs['baseline_best_total_s'] * 1e3:.1f} ms = {vs['ratio_best']:.3f}x, median "
              f"{vs['ratio_median']:.3f}x; RK4 step {vs['this_step_us']:.2f} us vs "
              f"{vs['baseline_step_us']:.2f} us = {vs['ratio_step']:.3f}x (above 1: this checkout "
              "is faster)")
    summary["load_average"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    print(json.dumps(summary, sort_keys=True))


if __name__ == "__main__":
    main()
