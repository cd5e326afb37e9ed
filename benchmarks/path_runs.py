"""The command line shared by the per-path learning benchmarks (``bench_setpoint_learning.py``,
``bench_rotorpy.py``): for each path of ``--paths`` one learning run in a temporary directory,
one line per path (its RMS curve, the benchmark's own figures, the verdict) and a final JSON line
of every result.
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

__all__ = ["main_over_paths", "rms_curve"]

#: ``run(path, work_dir, iterations, gamma, laps)`` -> its result: at least ``order``, ``rms_m``,
#: ``ok`` and ``wall_s``.
Run = Callable[[str, Path, int, float, float], dict[str, Any]]


def rms_curve(rms_m: Sequence[float], digits: int) -> str:
    """RMS values per iteration, in cm with ``digits`` decimals, two spaces apart."""
    return "  ".join(f"{v * 100:.{digits}f}" for v in rms_m)


def main_over_paths(benchmark: str, doc: str, run: Run, *, iterations: int,
                    describe: Callable[[dict[str, Any]], str]) -> None:
    """Parse ``--paths --iterations --gamma --laps``, run each path, print its line
    ``<path> (order N): <describe(result)>; ok|NOT MET (<wall> s)`` and the JSON line
    ``{"benchmark": benchmark, "gamma": ..., "results": [...]}``."""
    ap = argparse.ArgumentParser(description=doc.splitlines()[0])
    ap.add_argument("--paths", default="circle,figure8,lissajous")
    ap.add_argument("--iterations", type=int, default=iterations)
    ap.add_argument("--gamma", type=float, default=1.0)
    ap.add_argument("--laps", type=float, default=5.0)
    args = ap.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for path in args.paths.split(","):
            r = run(path, Path(tmp), args.iterations, args.gamma, args.laps)
            results.append(r)
            print(f"{path:>10} (order {r['order']}): {describe(r)}; "
                  f"{'ok' if r['ok'] else 'NOT MET'} ({r['wall_s']:.0f} s)")
    print(json.dumps({"benchmark": benchmark, "gamma": args.gamma, "results": results}))
