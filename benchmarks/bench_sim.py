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
  ``git archive main ilctool | tar -x -C DIR``), this checkout (the ``ilctool`` beside
  ``benchmarks/``) against that version, both loaded in this process (each keeps its own
  modules, swapped into ``sys.modules`` around each call): ``--rounds`` flights of each, in
  alternating order, and the RK4 step of each on the ``paper`` plant (2000 states, dense output
  as the default flight uses it). Timed in CPU time of the process, which other jobs on a
  shared machine disturb much less than wall time; the ratio is the baseline's time over this
  checkout's (above 1: this checkout is faster), for the best and the median.

Usage::

    python benchmarks/bench_sim.py [--repeat 7] [--circles 8] [--integration-hz HZ]
                                   [--baseline DIR] [--rounds 15]

Prints human-readable lines and a final JSON line.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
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


def _own_modules() -> dict[str, ModuleType]:
    return {k: m for k, m in sys.modules.items() if k == "ilctool" or k.startswith("ilctool.")}


class Version:
    """One version of the ``ilctool`` package loaded in this process beside others.

    Each version keeps its own module objects; :meth:`active` puts them into ``sys.modules``
    (the lazy imports inside functions then find the same version) and takes them out again.
    """

    def __init__(self, root: Path) -> None:
        self.root = root
        for name in _own_modules():
            del sys.modules[name]
        sys.path.insert(0, str(root))
        try:
            import ilctool.io.writers
            import ilctool.rig.physics
            import ilctool.sim.rig.plant
            import ilctool.sim.rig.recording
            import ilctool.sim.rig.run  # noqa: F401
        finally:
            sys.path.remove(str(root))
        self.modules = _own_modules()
        loaded = Path(self.modules["ilctool"].__file__ or "").resolve().parents[1]
        if loaded != root.resolve():
            raise SystemExit(f"{root}: imported ilctool from {loaded}")
        for name in self.modules:
            del sys.modules[name]

    @contextlib.contextmanager
    def active(self) -> Iterator[dict[str, ModuleType]]:
        for name in _own_modules():
            del sys.modules[name]
        sys.modules.update(self.modules)
        try:
            yield self.modules
        finally:
            self.modules.update(_own_modules())  # what its lazy imports loaded
            for name in _own_modules():
                del sys.modules[name]


def _one_flight(mods: dict[str, ModuleType], cfg_kw: dict[str, Any], out: Path) -> float:
    run, rec, writers = (mods["ilctool.sim.rig.run"], mods["ilctool.sim.rig.recording"],
                         mods["ilctool.io.writers"])
    t0 = time.process_time()
    result = run.simulate(run.SimConfig(**cfg_kw))
    writers.write_log(out, rec.to_recording(result), "mcap", force=True)
    return time.process_time() - t0


def _kernel_step(mods: dict[str, ModuleType], states: list[list[float]]) -> float:
    params = mods["ilctool.rig.parameters"].RigParameters()
    plant = mods["ilctool.sim.rig.plant"]
    step, _ = plant.make_stepper(plant.plant_config(params, mods["ilctool.sim.scenarios"]
                                                    .load_scenario("paper")))
    v, gust, h, dense = (10.5, 0.2, -0.1, 0.05), (0.01, 0.0, -0.02), 0.01, (0.5,)
    t0 = time.process_time()
    for i, X in enumerate(states):
        step(X, i * h, h, v, gust, dense)
    return (time.process_time() - t0) / len(states)


def compare(args: argparse.Namespace) -> dict[str, Any]:
    """This checkout against ``--baseline`` in this process, interleaved: CPU time per flight
    (``simulate`` + ``to_recording`` + ``write_log``) and per RK4 step, best and median."""
    import numpy as np

    base = Path(args.baseline).resolve()
    if not (base / "ilctool" / "__init__.py").is_file():
        raise SystemExit(f"--baseline {base}: no ilctool package in it")
    mine = _own_modules()
    versions = {"this": Version(REPO), "baseline": Version(base)}
    sys.modules.update(mine)
    cfg_kw = {"scenario": args.scenario, "circles": args.circles,
              "integration_hz": args.integration_hz}
    rng = np.random.default_rng(0)
    with versions["this"].active() as mods:
        ph, params = mods["ilctool.rig.physics"], mods["ilctool.rig.parameters"].RigParameters()
        states = [(ph.nominal_plant_state(params, th) + rng.normal(0.0, 0.02, 16)).tolist()
                  for th in rng.uniform(0.0, 6.28, 2000)]
    flights: dict[str, list[float]] = {n: [] for n in versions}
    steps: dict[str, list[float]] = {n: [] for n in versions}
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "bench.mcap"
        for ver in versions.values():  # warm-up: the controller design, lazy imports
            with ver.active() as mods:
                _one_flight(mods, cfg_kw, out)
        for k in range(args.rounds):
            order = list(versions) if k % 2 == 0 else list(versions)[::-1]
            for n in order:
                with versions[n].active() as mods:
                    flights[n].append(_one_flight(mods, cfg_kw, out))
                    steps[n].append(_kernel_step(mods, states))
    sys.modules.update(mine)

    def best(x: list[float]) -> float:
        return min(x)

    def median(x: list[float]) -> float:
        return sorted(x)[len(x) // 2]

    res: dict[str, Any] = {"baseline": str(base), "rounds": args.rounds}
    for what, data, unit in (("flight_cpu", flights, 1.0), ("step_cpu", steps, 1e6)):
        for stat, fn in (("best", best), ("median", median)):
            t, b = fn(data["this"]) * unit, fn(data["baseline"]) * unit
            res[f"{what}_{stat}"] = {"this": t, "baseline": b, "ratio": b / t}
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--circles", type=float, default=8.0)
    ap.add_argument("--scenario", default="paper")
    ap.add_argument("--integration-hz", type=int, default=None)
    ap.add_argument("--baseline", default=None,
                    help="directory holding another ilctool package to compare against")
    ap.add_argument("--rounds", type=int, default=15,
                    help="--baseline: flights (and kernel runs) per version")
    args = ap.parse_args()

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
        print(f"against {vs['baseline']}, CPU time, this / baseline (ratio above 1: this checkout "
              "is faster):")
        for key, label, unit in (("flight_cpu", "flight", "ms"), ("step_cpu", "RK4 step", "us")):
            scale = 1e3 if unit == "ms" else 1.0
            b, m = vs[f"{key}_best"], vs[f"{key}_median"]
            print(f"  {label:8s} best {b['this'] * scale:7.2f} / {b['baseline'] * scale:7.2f} "
                  f"{unit} = {b['ratio']:.3f}x; median {m['this'] * scale:7.2f} / "
                  f"{m['baseline'] * scale:7.2f} {unit} = {m['ratio']:.3f}x")
    summary["load_average"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    print(json.dumps(summary, sort_keys=True))


if __name__ == "__main__":
    main()
