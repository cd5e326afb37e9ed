"""Whole-process batch speed: wall time of ``ilctool batch fit`` as a user runs it (a fresh
process: imports, workers' start, fits, summary), 1 against 2 workers, on archives of several
sizes.

The archive holds ``--distinct`` simulator flights (``paper`` scenario, ``--circles`` circles,
formats MCAP, ROS 1 bag, ROS 2 bag, CSV and Parquet in turn, :mod:`ilctool.sim.archive`),
generated once into ``--cache``; an archive of N logs is N symbolic links to them under
distinct names (every link is fitted: the batch does not know they are the same). For each
size and worker count, ``python -m ilctool -q batch fit 'DIR/*' -o OUT --workers W`` runs
``--repeat`` times into fresh directories, interleaved; the best wall time is kept (the code's
bytecode compiled first, as an installed package has it). With
``--baseline REPO`` the same runs use that checkout's code too (``PYTHONPATH=REPO``), so a
change is compared with the code before it on the same machine in the same run.

Usage::

    python benchmarks/bench_batch_process.py [--sizes 40,300] [--workers 1,2]
        [--repeat 2] [--baseline OTHER_CHECKOUT]

Prints one line per run (wall time, CPU time of the batch and its workers, the 1-minute load
average before and after: the machine may be shared) and a final JSON line (best seconds and
CPU seconds per size, worker count and code; ``speedup``: best 1-worker time over best
2-worker time; ``speedup_paired_median``: the median over repetitions of the 1-worker time over
the 2-worker time run right after it; the range of the load averages seen).
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's ilctool

from ilctool.sim.archive import write_archive  # noqa: E402


def distinct_logs(cache: Path, n: int, circles: float) -> list[Path]:
    """The cached distinct flights (generated on first use, no corrupt logs)."""
    root = cache / f"distinct{n}_c{circles:g}"
    if not (root / "complete.json").exists():
        tmp = Path(tempfile.mkdtemp(prefix=".gen.", dir=cache))
        write_archive(tmp, n, circles=circles, corrupt=())
        (tmp / "complete.json").write_text(json.dumps({"logs": n, "circles": circles}))
        shutil.rmtree(root, ignore_errors=True)
        tmp.rename(root)
    return sorted(p for p in root.iterdir() if p.name != "complete.json")


def linked_archive(directory: Path, sources: list[Path], n: int) -> Path:
    """``n`` links to ``sources`` in turn, named apart."""
    directory.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        src = sources[i % len(sources)]
        (directory / f"log{i:04d}{''.join(src.suffixes)}").symlink_to(src)
    return directory


def run_once(code: Path, logs: Path, out: Path, workers: int) -> tuple[float, float]:
    """Wall and CPU seconds (user + system of the batch and its worker processes) of one
    ``ilctool batch fit``."""
    env = {**os.environ, "PYTHONPATH": str(code), "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-m", "ilctool", "-q", "batch", "fit",
                          str(logs / "*"), "--out", str(out), "--workers", str(workers)],
                         env=env, capture_output=True, text=True, cwd=str(code))
    seconds = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if res.returncode != 0:
        raise SystemExit(f"batch failed ({res.returncode}): {res.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return seconds, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="40,300")
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--distinct", type=int, default=20)
    ap.add_argument("--circles", type=float, default=8.0)
    ap.add_argument("--baseline", type=Path, default=None)
    ap.add_argument("--this", type=Path, default=ROOT,
                    help="the code measured (default: this checkout)")
    ap.add_argument("--cache", type=Path,
                    default=Path.home() / ".cache" / "ilctool" / "bench_batch_process")
    args = ap.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    sources = distinct_logs(args.cache, args.distinct, args.circles)
    sizes = [int(s) for s in args.sizes.split(",")]
    counts = [int(w) for w in args.workers.split(",")]
    codes = {"this": args.this} | ({"baseline": args.baseline} if args.baseline else {})
    for code in codes.values():
        # as an installed package runs (pip writes the bytecode at install), whatever
        # PYTHONDONTWRITEBYTECODE says: else every run compiles ilctool again (~0.1 s)
        compileall.compile_dir(str(code / "ilctool"), quiet=1)
    best: dict[str, dict[str, dict[str, float]]] = {}
    cpu: dict[str, dict[str, dict[str, float]]] = {}
    # 1-worker over 2-worker time of each repetition (the two runs back to back: the load
    # changes less between them than over the whole benchmark)
    pairs: dict[str, dict[str, list[float]]] = {}
    loads: list[float] = []
    with tempfile.TemporaryDirectory(prefix="bench_batch_process.") as tmp:
        base = Path(tmp)
        archives = {n: linked_archive(base / f"logs{n}", sources, n) for n in sizes}
        for rep in range(args.repeat):
            for n in sizes:
                for label, code in codes.items():
                    this_rep: dict[int, float] = {}
                    for w in counts:
                        out = base / f"out_{label}_{n}_{w}_{rep}"
                        load = os.getloadavg()[0]
                        s, c = run_once(code, archives[n], out, w)
                        this_rep[w] = s
                        loads += [load, os.getloadavg()[0]]
                        shutil.rmtree(out, ignore_errors=True)
                        cell = best.setdefault(label, {}).setdefault(str(n), {})
                        cell[str(w)] = min(cell.get(str(w), float("inf")), s)
                        cpus = cpu.setdefault(label, {}).setdefault(str(n), {})
                        cpus[str(w)] = min(cpus.get(str(w), float("inf")), c)
                        print(f"{label:>8}  {n:4d} logs  workers {w}  {s:7.2f} s  "
                              f"({n / s:6.1f} logs/s)  cpu {c:6.2f} s  "
                              f"load {load:5.2f} -> {os.getloadavg()[0]:5.2f}", flush=True)
                    if 1 in this_rep and 2 in this_rep:
                        pairs.setdefault(label, {}).setdefault(str(n), []).append(
                            this_rep[1] / this_rep[2])
    speedup = {label: {n: (cells["1"] / cells["2"] if "1" in cells and "2" in cells else None)
                       for n, cells in by_n.items()} for label, by_n in best.items()}
    paired = {label: {n: statistics.median(r) for n, r in by_n.items()}
              for label, by_n in pairs.items()}
    print(json.dumps({"seconds": best, "cpu_seconds": cpu, "speedup": speedup,
                      "speedup_paired_median": paired,
                      "load_1min": [min(loads), max(loads)], "cpus": os.cpu_count()}))


if __name__ == "__main__":
    main()
