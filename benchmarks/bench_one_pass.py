"""Learning across one-pass flights: RMS error against the nominal trajectory per flight.

The bundled quad flies Crazyswarm's ``figure8.csv`` once per flight (hover at its start, one
pass at timescale ``S``, hover), and the loop a lab runs goes through the files
(:func:`ilctool.workflows.one_pass.learn_one_pass`, what ``ilctool learn --vehicle quad
--nominal figure8.csv --passes 1`` runs): flight 0 flies the nominal trajectory and the
setpoint-offset model is identified from it (``identify --method reference --nominal``); then
each flight's error against the nominal trajectory over the pass is fitted (phase
``2 pi (t - t_start) / (S T)``, ``update --nominal``), the update writes the offsets,
``export --format crazyflie`` writes the shaped trajectory at the nominal's durations, and the
next flight flies that file at the same timescale. Scenario ``default`` (tilt lag,
delay, thrust mismatch, wind, drag, turbulence, motion-capture noise); flight ``i`` has seed
``seed + i``.

Done when: the RMS falls >= 10x within 5 flights (the best of flights 1-4 against flight 0).

The floor is the error learning cannot remove: the same loop learned on noise-free flights
(scenario ``default`` without motion-capture noise and turbulence: same plant, wind, lags;
8 updates), its last shaped trajectory flown in ``default`` itself
(:func:`ilctool.workflows.learn_quad.noise_free`).

Usage::

    python benchmarks/bench_one_pass.py [--timescales 1,2] [--iterations 5] [--gamma 1|auto]
                                        [--order 10] [--relative] [--seed 0]

Prints the curve per timescale (RMS per flight in cm, and its ratio to flight 0) and a final
JSON line.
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

FIGURE8 = Path(__file__).resolve().parents[1] / "tests" / "data" / "crazyswarm2" / "figure8.csv"


def run(work: Path, timescale: float, iterations: int, gamma: str, order: int,
        relative: bool, seed: int) -> dict[str, object]:
    """One learning run at ``timescale`` (``gamma`` a number: the fixed law; ``auto``: the
    Kalman law, ``--gamma auto``)."""
    from ilctool.workflows.one_pass import OnePassOptions, learn_one_pass

    law, g = ("kalman", 1.0) if gamma == "auto" else ("fixed", float(gamma))
    t0 = time.perf_counter()
    learned = learn_one_pass(OnePassOptions(
        FIGURE8, work / f"s{timescale:g}_{gamma}", iterations=iterations, timescale=timescale,
        relative=relative, order=order, gamma=g, law=law, seed=seed))
    rms = learned.rms
    ratios = [r / rms[0] for r in rms]
    best = min(rms[1:5]) if len(rms) > 1 else float("nan")
    floor = noise_floor(work / f"floor{timescale:g}", timescale, order, relative, seed)
    return {"timescale": timescale, "order": learned.order, "relative": relative,
            "rms_m": rms, "ratio": ratios, "drop_within_5": rms[0] / best, "floor_m": floor,
            "final_over_floor": rms[-1] / floor,
            "verdicts": [f.verdict for f in learned.flights],
            "ok": bool(rms[0] / best >= 10.0), "wall_s": time.perf_counter() - t0}


def noise_floor(work: Path, timescale: float, order: int, relative: bool, seed: int) -> float:
    """RMS (m) of a flight in ``default`` of the shaped trajectory learned without noise."""
    from ilctool.io.files import read_corrections
    from ilctool.workflows.fit_nominal import load_trajectory
    from ilctool.workflows.learn_quad import noise_free
    from ilctool.workflows.one_pass import OnePassOptions, learn_one_pass, rms_3d
    from ilctool.workflows.quad import fly_quad, quad_config, trajectory_source
    from ilctool.workflows.update_nominal import pass_error_fit

    clean = learn_one_pass(OnePassOptions(
        FIGURE8, work, iterations=8, timescale=timescale, relative=relative, order=order,
        gamma=1.0, scenario=noise_free("default"), seed=seed + 1000))
    last, corr = clean.flights[-1].trajectory, clean.flights[-1].corrections
    assert corr is not None
    src = trajectory_source(last, timescale=timescale, relative=relative)
    log = work / "floor.mcap"
    fly_quad(quad_config(src, scenario="default", seed=seed + 1500), log, force=True)
    nominal = load_trajectory(FIGURE8, timescale=timescale, relative=relative)
    fit, _, _, _ = pass_error_fit(log, nominal, previous=read_corrections(corr), order=order)
    return rms_3d(fit)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timescales", default="1,2")
    ap.add_argument("--iterations", type=int, default=5)
    ap.add_argument("--gamma", default="1", help="a number (fixed law) or auto (Kalman law)")
    ap.add_argument("--order", type=int, default=10)
    ap.add_argument("--relative", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for text in args.timescales.split(","):
            r = run(Path(tmp), float(text), args.iterations, args.gamma, args.order,
                    args.relative, args.seed)
            results.append(r)
            ratio = "  ".join(f"{v:.3f}" for v in r["ratio"])  # type: ignore[attr-defined]
            print(f"timescale {text:>4} gamma {args.gamma} (order {r['order']}"
                  f"{', relative' if args.relative else ''}): rms [cm] "
                  f"{rms_curve(r['rms_m'], 2)}; ratio to flight 0 {ratio}; "  # type: ignore[arg-type]
                  f"best of flights 1-4 {r['drop_within_5']:.1f}x; floor "
                  f"{r['floor_m'] * 100:.2f} cm, final {r['final_over_floor']:.2f}x it; "  # type: ignore[operator]
                  f"{'ok' if r['ok'] else 'NOT MET'} ({r['wall_s']:.0f} s)", flush=True)
    print(json.dumps({"benchmark": "one_pass", "gamma": args.gamma, "results": results}))


if __name__ == "__main__":
    main()
