"""Many logs at once: fit, update or inspect an archive or a fleet, on local processes or Dask.

>>> result = run_batch(["archive/a.mcap", "archive/b.bag"], "out", BatchSettings("fit"),
...                    workers=2)                                     # doctest: +SKIP
>>> result.counts                                                     # doctest: +SKIP
{'ok': 2, 'skipped': 0, 'error': 0}

Tasks
-----
One task per chunk of logs (:func:`chunk_sizes`: up to :data:`MAX_CHUNK` logs, the last tasks
one log each), :func:`process_logs`: it receives the logs' paths and output names, the output
directory and the :class:`BatchSettings` (all small), runs :func:`process_log` on each log and
returns each log's :class:`BatchRow` rows (one per vehicle). Every output is written by the
task, atomically (:mod:`ilctool.io.files`), so a killed batch leaves whole files or none;
nothing large travels back. The same task runs on local worker processes (``workers=N``,
:class:`~ilctool.workflows.batch_pool.LocalPool`: forked from this process once the task's
modules are imported, so a worker starts in milliseconds), on an existing Dask cluster
(``scheduler="tcp://host:8786"`` or ``client=``; the workers must see the logs and the output
directory under the same paths), or in this process (``workers=0``, for debugging; and any
local batch of fewer than :data:`IN_PROCESS_BELOW` logs, where worker processes cost more than
they save). A chunk whose worker died is done again one log per task: only a log that kills
its worker is an error row (``task failed: ...``).

Outputs
-------
Per log ``L`` with output name ``NAME`` (:func:`output_names`), and per vehicle ``V`` when the
log holds several (``NAME.V``):

============ ===================================================================================
kind         files in the output directory
============ ===================================================================================
``fit``      ``NAME.fit.json``: what ``ilctool fit L`` writes (byte for byte)
``update``   ``NAME.fit.json`` (outputs of the model) and ``NAME.corrections.json``: what
             ``ilctool update L --model M [--previous P]`` writes, ``P`` being
             ``PREVIOUS/NAME.corrections.json`` (the per-log ``--previous`` convention: the
             output directory of the batch that computed the corrections the logs flew)
``inspect``  ``NAME.inspect.json``: ``{"sha256", "vehicle", "stamp", "path", "description"}`` with
             the description of ``ilctool inspect --json``
============ ===================================================================================

plus ``summary.parquet`` and ``summary.csv`` (:data:`SUMMARY_COLUMNS`, one row per log and
vehicle). A log that cannot be done (unreadable, a missing topic, no circle, ...) is a row with
status ``error`` and its one-line message; the others go on.

Resuming
--------
An output is *up to date* when it records the sha256 of the log it came from (``source.sha256``
of a fit, ``provenance.fit.sha256`` of corrections, ``sha256`` of an inspect file) and the
settings that matter (order, outputs, circles, settle, iteration, stamp, topic map; the model's
and the previous corrections' sha256 for an update). Re-running a batch skips up-to-date
outputs (status ``skipped``, the row filled from the output), so an interrupted batch resumes
where it stopped. An existing output that is not up to date is an error row unless
``force``; ``force`` redoes everything.

Vehicles
--------
``vehicles="auto"`` looks for several vehicles in each log (:mod:`ilctool.io.vehicles`): two or
more give one output per vehicle; otherwise the log is done as a single-vehicle log (the preset
auto-detected as ``ilctool fit`` does). A tuple of names asks for those vehicles in every log
(each a row, an error where the log lacks it); ``None`` never splits a log.
"""
import hashlib
import io
import logging
import os
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from ilctool.core.paths.segmentation import SegmentOptions
from ilctool.errors import FileFormatError, IlcError, LogFormatError, OutputError, OutputExistsError
from ilctool.io.files import read_model
from ilctool.io.inputs import check_input, glob_paths
from ilctool.io.outputs import (
    atomic_write_bytes,
    atomic_write_text,
    check_outputs,
    locked_directory,
    remove_scratch,
    resumable,
    scratch_path,
)
from ilctool.workflows.batch_pool import LocalPool, PoolTask, WorkerDied
from ilctool.workflows.batch_task import (
    SUMMARY_COLUMNS,
    BatchRow,
    BatchSettings,
    error_message,
    import_task_modules,
    process_log,
    process_logs,
    safe_name,
)

__all__ = ["IN_PROCESS_BELOW", "LOCAL_CLUSTER_CONFIG", "MAX_CHUNK", "SCHEDULER_TIMEOUT_S",
           "SUMMARY_NAME", "TASKS_PER_WORKER", "BatchResult", "BatchRow", "BatchSettings",
           "NoLogMatchedError", "SchedulerError", "chunk_sizes", "default_workers",
           "expand_logs", "output_names", "run_batch", "run_batch_patterns", "write_summary"]

log = logging.getLogger(__name__)

#: Seconds to wait for an existing scheduler (``--scheduler``) to answer.
SCHEDULER_TIMEOUT_S = 10
#: A local batch of fewer logs runs in this process whatever ``workers`` says: a forked
#: worker's start (its first calls of the readers, ~50 ms of CPU) costs about what it saves on
#: a few logs of ~30 ms each (8 logs: 0.79-0.93 s in this process, 0.71-0.84 s on 2 workers;
#: benchmarks/README.md, whole-process batch).
IN_PROCESS_BELOW = 8


class SchedulerError(IlcError, ConnectionError):
    """The Dask scheduler given cannot be reached."""


class NoLogMatchedError(IlcError, FileNotFoundError):
    """No log matched the patterns of a batch (:func:`run_batch_patterns`)."""


#: Tasks per worker that :func:`chunk_sizes` aims at while logs remain (balance).
TASKS_PER_WORKER = 4
#: Most logs in one task.
MAX_CHUNK = 16
#: Dask settings of a local Dask cluster (:func:`_local_cluster`: what ``_on_dask`` starts when
#: given neither a scheduler nor a client, and what benchmarks/bench_batch.py measures; an
#: existing cluster keeps its own): no statistical profiler sampling every
#: worker's stack every 10 ms, and the event-loop watchdog, system monitor and memory monitor
#: ticking less often (their CPU in every process, ~3 % each idle, competes with the fits on a
#: small machine).
LOCAL_CLUSTER_CONFIG: dict[str, Any] = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
}

#: File stem of the summary tables.
SUMMARY_NAME = "summary"
#: Suffixes dropped from a log's file name to make its output name.
_LOG_SUFFIXES = frozenset({".mcap", ".bag", ".ulg", ".csv", ".parquet", ".db3", ".bin", ".tlog"})



@dataclass(frozen=True)
class BatchResult:
    """The rows of a batch (in the order of the logs) and the summary files written."""

    rows: tuple[BatchRow, ...]
    summary_parquet: Path
    summary_csv: Path
    seconds: float = 0.0
    counts: dict[str, int] = field(default_factory=dict)
    #: Logs of the batch (a log with several vehicles has several rows).
    logs: int = 0

    def frame(self) -> Any:
        """The summary as a :class:`pandas.DataFrame`."""
        return _frame(self.rows)


# ------------------------------------------------------------------------------------------
# logs and names
# ------------------------------------------------------------------------------------------
def expand_logs(patterns: Iterable[str], exclude: Path | str | None = None
                ) -> tuple[list[Path], list[str]]:
    """The logs matched by shell-style patterns (``**`` recursive), and the patterns that
    matched nothing.

    A pattern that names an existing path is that path. A directory matched by a pattern is a
    log only if it is a ROS 2 bag (holds ``metadata.yaml``), and then the files inside it are
    not logs of their own. Hidden names and paths inside ``exclude`` (the output directory)
    are left out; duplicates are kept once, in the order first matched.
    """
    ex = _abs(exclude) if exclude is not None else None
    found: dict[Path, None] = {}
    empty: list[str] = []
    for pattern in patterns:
        p = Path(pattern)
        if p.exists():
            hits = [p]
        else:
            hits = [h for h in map(Path, glob_paths(pattern))
                    if not h.name.startswith(".") and (h.is_file() or _is_bag(h))]
        if not hits:
            empty.append(pattern)
        for h in hits:
            r = _abs(h)
            if ex is not None and (r == ex or ex in r.parents):
                continue
            found.setdefault(r, None)
    paths = list(found)
    bags = {p for p in paths if p.is_dir()}
    return [p for p in paths if not any(d in bags for d in p.parents)], empty


def _abs(path: Path | str) -> Path:
    """The absolute path, symbolic links kept (a link is a log of its own name)."""
    return Path(os.path.abspath(path))


def _is_bag(path: Path) -> bool:
    return path.is_dir() and (path / "metadata.yaml").is_file()


def _stem(path: Path) -> str:
    return path.stem if path.suffix.lower() in _LOG_SUFFIXES and not path.is_dir() \
        else path.name


def output_names(logs: Sequence[Path | str]) -> list[str]:
    """Output names of logs: stable (from the path only) and distinct.

    A log's name is its file name without the log suffix (``flight03.mcap`` -> ``flight03``;
    a bag directory keeps its name). Logs whose names collide get the full file name
    (``flight.mcap``, ``flight.bag``), then as many parent directories as needed
    (``day1__flight.mcap``). Characters other than letters, digits and ``_.+-`` become ``_``.
    """
    paths = [_abs(p) for p in logs]

    def name(p: Path, level: int) -> str:
        if level == 0:
            return safe_name(_stem(p))
        parts = p.parts[1:][-level:] if level <= len(p.parts) - 1 else p.parts[1:]
        return "__".join(safe_name(x) for x in parts)

    levels = [0] * len(paths)
    for _ in range(64):
        names = [name(p, lv) for p, lv in zip(paths, levels, strict=True)]
        groups: dict[str, list[int]] = {}
        for i, n in enumerate(names):
            groups.setdefault(n, []).append(i)
        clash = [i for g in groups.values() if len(g) > 1 for i in g]
        if not clash:
            return names
        for i in clash:
            levels[i] += 1
    # sanitising merged different paths: make them distinct with a hash of the path
    return [f"{n}-{hashlib.sha256(str(p).encode()).hexdigest()[:8]}"
            for n, p in zip(names, paths, strict=True)]



# ------------------------------------------------------------------------------------------
# the batch
# ------------------------------------------------------------------------------------------
def _frame(rows: Sequence[BatchRow]) -> Any:
    import pandas as pd

    frame = pd.DataFrame([asdict(r) for r in rows], columns=list(SUMMARY_COLUMNS))
    return frame.astype({"laps": "int64", "seconds": "float64"})


def write_summary(rows: Sequence[BatchRow], out_dir: Path | str) -> tuple[Path, Path]:
    """Write ``summary.parquet`` and ``summary.csv`` (atomically, replacing older ones)."""
    frame = _frame(rows)
    out = Path(out_dir)
    buf = io.BytesIO()
    frame.to_parquet(buf, index=False)
    parquet = atomic_write_bytes(out / f"{SUMMARY_NAME}.parquet", buf.getvalue(), force=True)
    csv = atomic_write_text(out / f"{SUMMARY_NAME}.csv", frame.to_csv(index=False), force=True)
    return parquet, csv


def _check(settings: BatchSettings) -> None:
    """Refuse, before any task runs, what would fail every log (model, previous directory)."""
    SegmentOptions(circles=settings.circles, settle=settings.settle, window=settings.window,
                   iteration=settings.iteration, outputs=settings.outputs,
                   max_gap_s=settings.max_gap_s, min_radius_m=settings.min_radius_m,
                   pendulum_length_m=settings.pendulum_length_m)
    if settings.kind == "update":
        assert settings.model is not None
        read_model(settings.model)
        if settings.previous is not None and not Path(settings.previous).is_dir():
            raise FileFormatError(f"{settings.previous}: no such directory of previous "
                                  "corrections")
        if settings.prior is not None and not Path(settings.prior).is_file():
            raise FileFormatError(f"{settings.prior}: no such prior corrections file")


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _absolute(settings: BatchSettings) -> BatchSettings:
    from dataclasses import replace

    changes: dict[str, Any] = {}
    for key in ("model", "previous", "prior"):
        value = getattr(settings, key)
        if value is not None:
            changes[key] = str(_abs(value))
    return replace(settings, **changes)


def run_batch(
    logs: Sequence[Path | str],
    out_dir: Path | str,
    settings: BatchSettings,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    progress: Callable[[int, int, list[BatchRow]], None] | None = None,
    in_process_below: int | None = None,
) -> BatchResult:
    """Do ``settings.kind`` to every log, in tasks of a few logs each, and write the summary.

    Parameters
    ----------
    logs : sequence of path
        The logs (files or bag directories); see :func:`expand_logs` for patterns.
    out_dir : path
        Output directory (created).
    settings : BatchSettings
    workers : int, optional
        Local worker processes (:func:`_on_pool`); default the cores available; ``0`` runs
        the tasks in this process, one after the other, as does a local batch of fewer than
        ``in_process_below`` logs.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``) instead of a local
        cluster. The workers must see the logs and ``out_dir`` under the same paths.
    client : distributed.Client, optional
        An existing client to submit to (neither created nor closed here).
    in_process_below : int, optional
        Default :data:`IN_PROCESS_BELOW`.
    progress : callable, optional
        ``progress(done, total, rows)`` after each log.

    Returns
    -------
    BatchResult
        Rows in the order of ``logs`` (a log's vehicles in the order found).

    Raises
    ------
    IlcError
        What would fail every log: an unreadable model, a missing ``previous`` directory, an
        unwritable output directory. Bad logs are rows, never exceptions.
    """
    t0 = time.perf_counter()
    paths = [_abs(p) for p in logs]
    for p in paths:
        check_input(p, what="log", error=LogFormatError)
    names = output_names(paths)
    out = _abs(out_dir)
    settings = _absolute(settings)
    sources = [str(p) for p in paths] + [v for v in (settings.model, settings.previous)
                                         if v is not None]
    for src in sources[len(paths):]:
        check_input(src, what="batch input")
    check_outputs([out / f"{SUMMARY_NAME}.csv", out / f"{SUMMARY_NAME}.parquet"],
                  inputs=sources, force=True)
    _check(settings)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"{out}: cannot create the output directory "
                          f"({err.strerror or err})") from None
    with locked_directory(out):
        _check_summary(out, settings.force)
        claims = scratch_path(out / "claims", directory=True)
        try:
            from dataclasses import replace

            settings = replace(settings, inputs=_near(sources, out), claims=str(claims))
            rows = _run(paths, names, out, settings, progress, workers=workers,
                        scheduler=scheduler, client=client, in_process_below=in_process_below)
        finally:
            remove_scratch(claims)
        # the batch ran to its end: its summary stays even when a row is an error (the
        # command then exits 1) and says which
        with resumable():
            parquet, csv = write_summary(rows, out)
    counts = {k: sum(r.status == k for r in rows) for k in ("ok", "skipped", "error")}
    return BatchResult(rows=rows, summary_parquet=parquet, summary_csv=csv,
                       seconds=time.perf_counter() - t0, counts=counts, logs=len(paths))


def run_batch_patterns(
    patterns: Sequence[str],
    out_dir: Path | str,
    settings: BatchSettings,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: Callable[[int, int, list[BatchRow]], None] | None = None,
    unmatched: Callable[[str], None] | None = None,
) -> BatchResult:
    """:func:`run_batch` on the logs matched by shell-style patterns (:func:`expand_logs`,
    the output directory left out): ``ilctool batch``.

    Parameters
    ----------
    patterns : sequence of str
    out_dir, settings, workers, scheduler
        As :func:`run_batch`.
    progress : callable, optional
        ``progress(done, total, rows)``: once with ``done == 0`` when the logs are known, then
        after each log.
    unmatched : callable, optional
        ``unmatched(pattern)`` for each pattern that matched nothing.

    Raises
    ------
    NoLogMatchedError
        No pattern matched a log.
    """
    logs, empty = expand_logs(patterns, exclude=out_dir)
    for pattern in empty:
        if unmatched is not None:
            unmatched(pattern)
    if not logs:
        raise NoLogMatchedError("no log matched " + " ".join(patterns))
    if progress is not None:
        progress(0, len(logs), [])
    return run_batch(logs, out_dir, settings, workers=workers, scheduler=scheduler,
                     progress=progress)


def _run(paths: Sequence[Path], names: Sequence[str], out: Path, settings: BatchSettings,
         progress: Callable[[int, int, list[BatchRow]], None] | None, *, workers: int | None,
         scheduler: str | None, client: Any,
         in_process_below: int | None = None) -> tuple[BatchRow, ...]:
    results: list[list[BatchRow] | None] = [None] * len(paths)

    def done(i: int, rows: list[BatchRow]) -> None:
        results[i] = rows
        if progress is not None:
            progress(sum(r is not None for r in results), len(paths), rows)

    local = client is None and scheduler is None
    below = IN_PROCESS_BELOW if in_process_below is None else in_process_below
    if local and (workers == 0 or len(paths) < below):
        # worker processes (their start, their first calls of the readers) cost more than
        # they save on few logs
        for i, (p, n) in enumerate(zip(paths, names, strict=True)):
            done(i, process_log(str(p), n, str(out), settings))
    elif local:
        _on_pool(paths, names, out, settings, done,
                 default_workers() if workers is None else max(1, workers))
    else:
        _on_dask(paths, names, out, settings, done, workers=workers, scheduler=scheduler,
                 client=client)
    return tuple(r for group in results for r in (group or ()))


def _near(sources: Sequence[str], out: Path) -> tuple[str, ...]:
    """The inputs a task could write over: inside ``out``, or holding it."""
    ro = os.path.realpath(out).rstrip(os.sep) + os.sep
    near = []
    for src in sources:
        rs = os.path.realpath(src).rstrip(os.sep) + os.sep
        if rs.startswith(ro) or ro.startswith(rs):
            near.append(src)
    return tuple(near)


def _check_summary(out: Path, force: bool) -> None:
    """Refuse (unless ``force``) a ``summary.csv``/``summary.parquet`` in ``out`` that a batch
    did not write: a symlink, or a table without the batch's columns (the user's own)."""
    if force:
        return
    for suffix in (".csv", ".parquet"):
        target = out / f"{SUMMARY_NAME}{suffix}"
        if not os.path.lexists(target):
            continue
        if not _our_summary(target):
            raise OutputExistsError(f"{target}: exists and is not a summary a batch wrote "
                                    "(use --force to overwrite)")


def _our_summary(path: Path) -> bool:
    """Whether ``path`` is a regular file holding a batch summary (by its columns)."""
    if path.is_symlink() or not path.is_file():
        return False
    header = ",".join(SUMMARY_COLUMNS)
    try:
        with open(path, "rb") as fh:
            if path.suffix == ".csv":
                return fh.readline(len(header) + 2).rstrip(b"\r\n") == header.encode()
            fh.seek(0, os.SEEK_END)
            size = fh.tell()
            fh.seek(max(0, size - (1 << 20)))
            tail = fh.read()
    except OSError:
        return False
    # a parquet footer names its columns in its schema
    return tail.endswith(b"PAR1") and all(c.encode() in tail for c in SUMMARY_COLUMNS)


def chunk_sizes(n_logs: int, n_workers: int) -> list[int]:
    """Logs per task: guided self-scheduling, large chunks first and single logs last.

    Each task takes ``ceil(remaining / (TASKS_PER_WORKER * n_workers))`` logs, at most
    :data:`MAX_CHUNK`: few scheduler round trips (about 30 tasks for 200 logs on 2 workers
    instead of 200), every worker busy to the end (the last tasks are one log each), and the
    progress bar moving at least every :data:`MAX_CHUNK` logs.
    """
    sizes = []
    remaining = n_logs
    per = TASKS_PER_WORKER * max(1, n_workers)
    while remaining > 0:
        k = min(MAX_CHUNK, -(-remaining // per))
        sizes.append(k)
        remaining -= k
    return sizes


def _local_cluster(n: int) -> Any:
    """A :class:`distributed.LocalCluster` of ``n`` one-thread worker processes, quiet and
    without the per-worker statistical profiler (:data:`LOCAL_CLUSTER_CONFIG`)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                            dashboard_address=":0", silence_logs=logging.ERROR)


def _chunks(n_logs: int, n_workers: int) -> list[list[int]]:
    """The logs' indices in tasks (:func:`chunk_sizes`)."""
    chunks: list[list[int]] = []
    start = 0
    for k in chunk_sizes(n_logs, n_workers):
        chunks.append(list(range(start, start + k)))
        start += k
    return chunks


def _failed_row(path: Path, name: str, err: BaseException) -> list[BatchRow]:
    """The row of a log whose task failed on its own (its worker died, or the task raised)."""
    return [BatchRow(log=str(path), output=name, message=f"task failed: {error_message(err)}")]


#: Worker deaths a log may cause (alone in its task) before it is an error row: a worker can
#: also die of something else (the machine out of memory, a signal), as on Dask (its
#: ``distributed.scheduler.allowed-failures``).
DEATHS_PER_LOG = 3


def _on_pool(paths: Sequence[Path], names: Sequence[str], out: Path, settings: BatchSettings,
             done: Callable[[int, list[BatchRow]], None], n_workers: int) -> None:
    """:func:`process_logs` over chunks of the logs on ``n_workers`` local processes
    (:class:`~ilctool.workflows.batch_pool.LocalPool`, forked once the task's modules are
    imported here). A chunk whose worker died is done again one log per task, and a log alone
    in its task is tried up to :data:`DEATHS_PER_LOG` times: only a log that kills its worker
    every time is an error row."""
    import_task_modules(settings)
    items = [(str(p), name) for p, name in zip(paths, names, strict=True)]
    # a task's key: its logs' indices and the worker deaths it caused so far
    tasks = [PoolTask((group, 0), ([items[i] for i in group],))
             for group in _chunks(len(items), n_workers)]
    summary_ready = False
    with LocalPool(n_workers, process_logs, (str(out), settings)) as pool:
        for task, result in pool.run(tasks):
            group, deaths = task.key
            if isinstance(result, BaseException):
                if len(group) > 1:
                    for i in group:
                        pool.add(PoolTask(([i], 0), ([items[i]],)))
                    continue
                if isinstance(result, WorkerDied) and deaths + 1 < DEATHS_PER_LOG:
                    pool.add(PoolTask((group, deaths + 1), task.args))
                    continue
                i = group[0]
                if isinstance(result, WorkerDied):
                    result = [[BatchRow(log=str(paths[i]), output=names[i],
                                        message=f"task failed: {result} {deaths + 1} times "
                                                "on this log")]]
                else:
                    result = [_failed_row(paths[i], names[i], result)]
            for i, rows in zip(group, result, strict=True):
                done(i, rows)
            if not summary_ready:
                # what the summary needs, imported while the workers fit if not before the
                # fork (import_task_modules)
                import_summary_modules()
                summary_ready = True


def import_summary_modules() -> None:
    """Import what :func:`write_summary` needs (pandas, pyarrow's parquet writer)."""
    import pandas  # noqa: F401
    import pyarrow.parquet  # noqa: F401


def _on_dask(paths: Sequence[Path], names: Sequence[str], out: Path, settings: BatchSettings,
             done: Callable[[int, list[BatchRow]], None], *, workers: int | None,
             scheduler: str | None, client: Any) -> None:
    """Submit :func:`process_logs` over chunks of the logs (:func:`chunk_sizes`) and hand each
    log's rows to ``done``. A chunk whose task failed (a worker died) is resubmitted one log
    per task, so only the log that kills a worker is an error row."""
    import contextlib

    from distributed import Client, as_completed

    with contextlib.ExitStack() as stack:
        if client is None:
            if scheduler is not None:
                try:
                    client = stack.enter_context(Client(scheduler,
                                                        timeout=SCHEDULER_TIMEOUT_S))
                except (OSError, ValueError, TypeError) as err:
                    raise SchedulerError(f"{scheduler}: cannot connect to the Dask scheduler "
                                         f"({error_message(err)})") from None
            else:
                n = default_workers() if workers is None else max(1, workers)
                cluster = stack.enter_context(_local_cluster(n))
                client = stack.enter_context(Client(cluster))
        n_workers = len(client.scheduler_info().get("workers", {}))
        items = [(str(p), name) for p, name in zip(paths, names, strict=True)]
        chunks = _chunks(len(items), n_workers)

        def submit(group: list[int]) -> Any:
            return client.submit(process_logs, [items[i] for i in group], str(out), settings,
                                 pure=False)

        futures = {}
        for group in chunks:
            futures[submit(group)] = group
        pending = as_completed(list(futures))
        for fut in pending:
            group = futures.pop(fut)
            try:
                results = fut.result()
            except Exception as err:  # noqa: BLE001 - a worker died on a log (KilledWorker)
                if len(group) > 1:
                    for i in group:
                        retry = submit([i])
                        futures[retry] = [i]
                        pending.add(retry)
                    continue
                results = [_failed_row(paths[group[0]], names[group[0]], err)]
            for i, rows in zip(group, results, strict=True):
                done(i, rows)
            fut.release()
