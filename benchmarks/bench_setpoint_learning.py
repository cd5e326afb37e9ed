"""Learning on a flight stack: RMS error against the nominal path per iteration on the quad.

For each path (circle, figure-eight, Lissajous at 1 m/s) the user's loop runs through files
(:func:`ilctool.workflows.learn_quad.learn_quad`, what ``ilctool learn --vehicle quad`` runs):
flight 0 flies the nominal path, ``identify --method reference`` makes the model from that
first flight only, then ``update`` -> ``export --format setpoints`` -> the quad flies the table,
``--iterations`` times, in scenario ``default`` (tilt lag, delay, thrust mismatch, wind, drag,
turbulence, motion-capture noise). The floor is the error learning cannot remove: the same
loop learned on noise-free flights (scenario ``default`` without motion-capture noise and
turbulence: same plant, wind, lags; 8 updates) and its last corrections flown in ``default``
(:func:`~ilctool.workflows.learn_quad.noise_floor`).

Done when, per path: RMS falls >= 10x within 5 iterations and ends within 1.5x of the floor.
Every law of ``--gammas`` runs on the same flights' seeds (a number: the fixed law; ``auto``:
the Kalman law, ``--gamma auto``); the floor (learned at gamma = 1 without noise) is shared.

Usage::

    python benchmarks/bench_setpoint_learning.py [--paths circle,figure8,lissajous] [--iterations 5]
                                     [--gammas 1,auto] [--laps 5] [--seed 0]

Prints the curves and a final JSON line. (Not :func:`benchmarks.path_runs.main_over_paths`:
several laws per path share one floor.)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks.path_runs
from benchmarks.path_runs import rms_curve  # noqa: E402


def run(path: str, work: Path, iterations: int, gamma: str, laps: float, seed: int,
        floor: float | None) -> dict[str, object]:
    """One law on one path; ``floor`` None: measure it (with the run's model)."""
    from ilctool.workflows.learn_quad import learn_quad, noise_floor

    law, g = ("kalman", 1.0) if gamma == "auto" else ("fixed", float(gamma))
    t0 = time.perf_counter()
    run_ = learn_quad(path, work / f"{path}_{gamma}", iterations=iterations, gamma=g, law=law,
                      laps=laps, seed=seed)
    if floor is None:
        floor, _ = noise_floor(path, work / f"{path}_floor", model_path=run_.model,
                               order=run_.order, laps=laps)
    rms = run_.rms
    drop = rms[0] / min(rms[1:6]) if len(rms) > 1 else float("nan")
    return {"path": path, "gamma": gamma, "order": run_.order, "rms_m": rms, "floor_m": floor,
            "drop": drop, "final_over_floor": rms[-1] / floor,
            "mean_3_on_over_floor": (sum(rms[3:]) / len(rms[3:]) / floor
                                     if len(rms) > 3 else float("nan")),
            "diverged": [it.iteration for it in run_.iterations if it.verdict == "diverged"],
            "ok": bool(drop >= 10 and rms[-1] <= 1.5 * floor),
            "wall_s": time.perf_counter() - t0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paths", default="circle,figure8,lissajous")
    ap.add_argument("--iterations", type=int, default=5)
    ap.add_argument("--gammas", default="1,auto",
                    help="comma-separated: numbers (fixed law) and/or auto (Kalman law)")
    ap.add_argument("--laps", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.paths.split(","):
            floor = None
            for gamma in args.gammas.split(","):
                r = run(path, Path(tmp), args.iterations, gamma, args.laps, args.seed, floor)
                floor = r["floor_m"]  # type: ignore[assignment]
                results.append(r)
                curve = rms_curve(r["rms_m"], 2)  # type: ignore[arg-type]
                print(f"{path:>10} (order {r['order']}) gamma {gamma:>4}: rms [cm] {curve}; "
                      f"floor {r['floor_m'] * 100:.2f} cm; drop {r['drop']:.1f}x; final "  # type: ignore[operator]
                      f"{r['final_over_floor']:.2f}x, mean of iterations 3.. "
                      f"{r['mean_3_on_over_floor']:.2f}x floor; diverged {r['diverged']}; "
                      f"{'ok' if r['ok'] else 'NOT MET'} ({r['wall_s']:.0f} s)", flush=True)
    print(json.dumps({"benchmark": "stack", "gammas": args.gammas, "results": results}))


if __name__ == "__main__":
    main()
