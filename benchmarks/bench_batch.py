"""Batch fitting throughput on Dask: logs/s of ``run_batch(client=...)`` with 1 and 2 Dask
workers, same run (``ilctool batch --scheduler``; local batches run on forked processes and are
measured whole by ``bench_batch_process.py``).

The archive (``--logs`` simulator flights of ``--circles`` circles of the ``paper`` scenario,
formats MCAP, ROS 1 bag, ROS 2 bag (sqlite3), CSV and Parquet in turn, plus the 5 corrupt kinds
of ``ilctool/sim/archive.py``: truncated, garbage, no reference topic, empty, too short) is
generated once into ``--cache`` and reused. For each worker count a
:class:`distributed.LocalCluster` of processes (one thread each, quietened as
``ilctool.workflows.batch.LOCAL_CLUSTER_CONFIG`` says) is started and warmed up (a
batch of 2 logs, so imports are not timed); then ``run_batch`` fits the whole archive into a
fresh directory, ``--repeat`` times, worker counts interleaved; the best time per count is
reported. The outputs of every run are checked byte for byte against the first run's, and the
counts against the archive (``--logs`` fits, 5 error rows).

The machine is shared: as a ceiling for what the cores give, the same tasks
(:func:`ilctool.workflows.batch.process_log`, log by log) also run on a plain
:class:`concurrent.futures.ProcessPoolExecutor` of the same sizes in the same run. Each run
also prints the CPU time per log (user + sys of this process, which holds the scheduler, the
client and the nannies, plus the worker processes; for the pool: its processes), a figure
that other jobs on the machine disturb much less than wall time; their difference is Dask's
overhead per log. Distributed's INFO lines are silenced (warnings and errors only), as in
``ilctool batch``.

Usage::

    python benchmarks/bench_batch.py [--logs 200] [--circles 20] [--repeat 2]
        [--workers 1,2] [--cache ~/.cache/ilctool/bench_batch]

Prints one line per run and a final JSON line.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import shutil
import tempfile
import time
from pathlib import Path

from ilctool.sim.archive import CORRUPT_KINDS, write_archive


def archive(cache: Path, n: int, circles: float) -> list[Path]:
    """The cached archive's logs (generated on first use)."""
    root = cache / f"logs{n}_c{circles:g}"
    if not (root / "complete.json").exists():
        tmp = Path(tempfile.mkdtemp(prefix=".gen.", dir=cache))
        t0 = time.perf_counter()
        print(f"generating {n} logs + {len(CORRUPT_KINDS)} corrupt into {root} ...",
              flush=True)
        write_archive(tmp, n, circles=circles)
        (tmp / "complete.json").write_text(json.dumps({"logs": n, "circles": circles}))
        shutil.rmtree(root, ignore_errors=True)
        tmp.rename(root)
        print(f"generated in {time.perf_counter() - t0:.1f} s", flush=True)
    return sorted(p for p in root.iterdir() if p.name != "complete.json")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--logs", type=int, default=200)
    ap.add_argument("--circles", type=float, default=20.0)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--cache", type=Path,
                    default=Path.home() / ".cache" / "ilctool" / "bench_batch")
    args = ap.parse_args()
    counts = [int(w) for w in args.workers.split(",")]

    from concurrent.futures import ProcessPoolExecutor

    import psutil
    from distributed import Client

    from ilctool.workflows.batch import _local_cluster, output_names, run_batch
    from ilctool.workflows.batch_task import BatchSettings, process_log

    # the level LocalCluster restores when it closes (its silence_logs lasts while it runs)
    logging.getLogger("distributed").setLevel(logging.WARNING)

    def cpu_s(pids: list[int]) -> float:
        return sum(sum(psutil.Process(p).cpu_times()[:2]) for p in pids)

    args.cache.mkdir(parents=True, exist_ok=True)
    logs = archive(args.cache, args.logs, args.circles)
    size = sum(f.stat().st_size for p in logs for f in ([p] if p.is_file() else p.iterdir()))
    print(f"{len(logs)} logs, {size / 1e6:.0f} MB; {len(os.sched_getaffinity(0))} cores, "
          f"load average {os.getloadavg()[0]:.1f}")
    settings = BatchSettings("fit")
    clusters = {}
    clients = {}
    best: dict[int, float] = {}
    pool_best: dict[int, float] = {}
    cpu_best: dict[int, float] = {}
    pool_cpu_best: dict[int, float] = {}
    pools = {}
    names = output_names(logs)
    reference: dict[str, bytes] | None = None
    scratch = Path(tempfile.mkdtemp(prefix="bench_batch."))
    try:
        for n in counts:
            clusters[n] = _local_cluster(n)  # a local Dask cluster, one thread a worker
            clients[n] = Client(clusters[n])
            run_batch(logs[:2], scratch / f"warm{n}", settings, client=clients[n])
            pools[n] = ProcessPoolExecutor(max_workers=n)
            list(pools[n].map(process_log, [str(p) for p in logs[:2]], names[:2],
                              [str(scratch / f"pwarm{n}")] * 2, [settings] * 2))
        for rep in range(args.repeat):
            for n in counts:
                out = scratch / f"run{n}_{rep}"
                pids = [os.getpid(), *clients[n].run(os.getpid).values()]
                c0 = cpu_s(pids)
                t0 = time.perf_counter()
                result = run_batch(logs, out, settings, client=clients[n])
                dt = time.perf_counter() - t0
                cpu = (cpu_s(pids) - c0) / len(logs)
                cpu_best[n] = min(cpu_best.get(n, float("inf")), cpu)
                assert result.counts == {"ok": args.logs, "skipped": 0,
                                         "error": len(CORRUPT_KINDS)}, result.counts
                files = {p.name: p.read_bytes() for p in out.glob("*.fit.json")}
                if reference is None:
                    reference = files
                assert files == reference, "outputs differ between runs"
                best[n] = min(best.get(n, float("inf")), dt)
                print(f"workers {n}: {len(logs)} logs in {dt:.2f} s = "
                      f"{len(logs) / dt:.1f} logs/s, CPU {cpu * 1e3:.0f} ms per log "
                      f"(load {os.getloadavg()[0]:.1f})", flush=True)
                shutil.rmtree(out)
                out = scratch / f"pool{n}_{rep}"
                ppids = [p.pid for p in pools[n]._processes.values()]
                c0 = cpu_s(ppids)
                t0 = time.perf_counter()
                rows = list(pools[n].map(process_log, [str(p) for p in logs], names,
                                         [str(out)] * len(logs), [settings] * len(logs)))
                dt = time.perf_counter() - t0
                assert sum(len(r) for r in rows) == len(logs)
                pool_best[n] = min(pool_best.get(n, float("inf")), dt)
                pcpu = (cpu_s(ppids) - c0) / len(logs)
                pool_cpu_best[n] = min(pool_cpu_best.get(n, float("inf")), pcpu)
                print(f"  plain process pool {n}: {len(logs) / dt:.1f} logs/s, CPU "
                      f"{pcpu * 1e3:.0f} ms per log (load {os.getloadavg()[0]:.1f})",
                      flush=True)
                shutil.rmtree(out)
    finally:
        for pool in pools.values():
            pool.shutdown()
        for n in counts:
            if n in clients:
                clients[n].close()
                clusters[n].close()
        shutil.rmtree(scratch, ignore_errors=True)
    rates = {n: len(logs) / best[n] for n in counts}
    pool_rates = {n: len(logs) / pool_best[n] for n in counts}
    speedup = rates[counts[-1]] / rates[counts[0]] if len(counts) > 1 else 1.0
    pool_speedup = pool_rates[counts[-1]] / pool_rates[counts[0]] if len(counts) > 1 else 1.0
    for n in counts:
        print(f"best, {n} worker(s): {rates[n]:.1f} logs/s, CPU {cpu_best[n] * 1e3:.0f} ms per "
              f"log (plain process pool {pool_rates[n]:.1f} logs/s, "
              f"{pool_cpu_best[n] * 1e3:.0f} ms per log)")
    print(f"speed-up {counts[-1]} vs {counts[0]} workers: {speedup:.2f}x (target >= 1.7x on "
          f"2 cores); plain process pool: {pool_speedup:.2f}x")
    print(json.dumps({"logs": len(logs), "corrupt": len(CORRUPT_KINDS), "circles": args.circles,
                      "logs_per_s": {str(n): rates[n] for n in counts},
                      "best_s": {str(n): best[n] for n in counts}, "speedup": speedup,
                      "pool_logs_per_s": {str(n): pool_rates[n] for n in counts},
                      "pool_speedup": pool_speedup,
                      "cpu_ms_per_log": {str(n): cpu_best[n] * 1e3 for n in counts},
                      "pool_cpu_ms_per_log": {str(n): pool_cpu_best[n] * 1e3 for n in counts},
                      "cores": len(os.sched_getaffinity(0)), "python": platform.python_version(),
                      "load_average": os.getloadavg()[0]}))


if __name__ == "__main__":
    main()
