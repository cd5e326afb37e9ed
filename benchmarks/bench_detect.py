"""Periodic-path detection on long logs: time against log length, and against one fit.

A user who flies a periodic path for ten minutes brings a long reference; detecting its period,
laps and shape (:func:`ilctool.core.paths.periodic.detect_periodic`, what ``ilctool fit --path
auto`` and ``inspect`` run) must stay a few seconds. The reference: the simulator's figure-eight
(:class:`ilctool.sim.paths.Figure8Path`, 7.38 s period) sampled at 200 Hz with 0.3 mm of
seeded noise, at ``--durations`` seconds. Measured in the same run:

- the detection's wall time per duration (best of ``--repeat``), and the ratio of the longest
  to the shortest against the ratio of their lengths (the period search runs on at most
  :data:`~ilctool.core.paths.period.MAX_SEARCH_SAMPLES` samples, so the detection grows more slowly
  than the log);
- the baseline: one least-squares Fourier fit of the detection's order (24) to every sample of
  the longest log (``numpy.linalg.lstsq`` on cos/sin columns), the least any detection of the
  shape does; the detection takes a bounded number of such fits.

Usage::

    python benchmarks/bench_detect.py [--durations 60 600] [--repeat 2]

Target: the 10-minute log in at most 30 single fits of the whole log. Prints lines and a final
JSON line.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from ilctool.core.paths.circles import Track
from ilctool.core.paths.periodic import detect_periodic
from ilctool.sim.paths import Figure8Path

RATE_HZ = 200.0
NOISE_M = 3e-4
ORDER = 24
TARGET_FITS = 30.0


def reference(duration_s: float, seed: int = 0) -> Track:
    """The figure-eight's setpoint for ``duration_s`` at 200 Hz, with seeded noise."""
    path = Figure8Path()
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    xyz = path.position(2 * np.pi * t / 7.38)
    xyz = xyz + np.random.default_rng(seed).normal(scale=NOISE_M, size=xyz.shape)
    return Track("reference", t, xyz)


def one_fit(track: Track, period: float) -> float:
    """Wall time of one lstsq Fourier fit of order ORDER to every sample, s."""
    t0 = time.perf_counter()
    theta = 2 * np.pi * track.t_s / period
    k = np.arange(1, ORDER + 1)
    X = np.hstack([np.ones((theta.size, 1)), np.cos(np.outer(theta, k)),
                   np.sin(np.outer(theta, k))])
    np.linalg.lstsq(X, track.values, rcond=None)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--durations", type=float, nargs="+", default=[60.0, 600.0])
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    durations = sorted(args.durations)
    detect_periodic(reference(30.0))   # imports and caches out of the timing
    rows = []
    for d in durations:
        track = reference(d)
        best, found = float("inf"), None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            found = detect_periodic(track)
            best = min(best, time.perf_counter() - t0)
        assert found is not None
        rows.append({"duration_s": d, "samples": int(track.t_s.size), "detect_s": best,
                     "laps": found.laps, "period_s": found.period_s})
        print(f"{d:7.0f} s log, {track.t_s.size:7d} samples: detection {best:6.2f} s, "
              f"{found.laps} laps, period {found.period_s:.6f} s (true 7.38)")
    longest = reference(durations[-1])
    fit_s = min(one_fit(longest, 7.38) for _ in range(args.repeat))
    fits = rows[-1]["detect_s"] / fit_s
    growth = rows[-1]["detect_s"] / rows[0]["detect_s"]
    print(f"one fit of order {ORDER} to the {durations[-1]:.0f} s log: {fit_s:.3f} s; the "
          f"detection took {fits:.1f} of them (target <= {TARGET_FITS:g}: "
          f"{'met' if fits <= TARGET_FITS else 'NOT met'})")
    print(f"detection time grew {growth:.1f}x for {durations[-1] / durations[0]:.0f}x the log")
    print(json.dumps({"rows": rows, "one_fit_s": fit_s, "detection_in_fits": fits,
                      "growth": growth, "load_average": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()
