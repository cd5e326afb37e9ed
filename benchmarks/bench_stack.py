"""Learning on a flight stack: RMS error against the nominal path per iteration on the quad.

For each path (circle, figure-eight, Lissajous at 1 m/s) the user's loop runs through files
(:func:`ilctool.workflows.stack_learn.learn_quad`, what ``ilctool learn --vehicle quad`` runs):
flight 0 flies the nominal path, ``identify --method reference`` makes the model from that
first flight only, then ``update`` -> ``export --format setpoints`` -> the quad flies the table,
``--iterations`` times, in scenario ``default`` (tilt lag, delay, thrust mismatch, wind, drag,
turbulence, motion-capture noise). The floor is the error learning cannot remove: the same
loop learned on noise-free flights (scenario ``default`` without motion-capture noise and
turbulence: same plant, wind, lags; 8 updates) and its last corrections flown in ``default``
(:func:`~ilctool.workflows.stack_learn.noise_floor`).

Done when, per path: RMS falls >= 10x within 5 iterations and ends within 1.5x of the floor.

Usage::

    python benchmarks/bench_stack.py [--paths circle,figure8,lissajous] [--iterations 5]
                                     [--gamma 1.0] [--laps 5]

Prints the curves and a final JSON line.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # benchmarks.path_runs
from benchmarks.path_runs import main_over_paths, rms_curve  # noqa: E402


def run(path: str, work: Path, iterations: int, gamma: float, laps: float) -> dict[str, object]:
    from ilctool.workflows.stack_learn import learn_quad, noise_floor

    t0 = time.perf_counter()
    run_ = learn_quad(path, work / path, iterations=iterations, gamma=gamma, laps=laps)
    floor, _ = noise_floor(path, work / f"{path}_floor", model_path=run_.model,
                           order=run_.order, gamma=gamma, laps=laps)
    rms = run_.rms
    drop = rms[0] / min(rms[1:6]) if len(rms) > 1 else float("nan")
    return {"path": path, "order": run_.order, "rms_m": rms, "floor_m": floor,
            "drop": drop, "final_over_floor": rms[-1] / floor,
            "ok": bool(drop >= 10 and rms[-1] <= 1.5 * floor),
            "wall_s": time.perf_counter() - t0}


def _describe(r: dict[str, Any]) -> str:
    return (f"rms [cm] {rms_curve(r['rms_m'], 2)}; floor {r['floor_m'] * 100:.2f} cm; drop "
            f"{r['drop']:.1f}x; final {r['final_over_floor']:.2f}x floor")


def main() -> None:
    main_over_paths("stack", __doc__ or "", run, iterations=5, describe=_describe)


if __name__ == "__main__":
    main()
