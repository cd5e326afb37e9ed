"""The local worker processes of a batch: a small pool on pipes, forked from this process.

A batch on this machine needs none of a Dask cluster's machinery (a scheduler, nannies, a
dashboard, their event loops and ticks): :class:`LocalPool` forks ``n`` worker processes that
each run one task at a time, :func:`~ilctool.workflows.batch_task.process_logs` (the very task
a Dask worker runs), and send back its rows over a pipe. Forking a process that has the task's
modules imported costs milliseconds, where a fresh interpreter costs its imports again.

Fork safety
-----------
A process forked while another thread holds a lock (the import lock, a logging handler's lock,
an allocator's) inherits the lock held and may deadlock in the child. The pool forks only
while this process runs one thread (:func:`single_threaded`, which counts the threads of the
operating system, not only Python's); otherwise (a program with threads, e.g. a Dask client
in the same process) its workers are fresh interpreters (``spawn``), slower to start but safe.
pyarrow (pandas imports it) starts its allocator's background thread when imported unless told
not to (:mod:`ilctool.threads`, as the command line does): otherwise the batch leaves pandas to
each worker, after the fork (:func:`~ilctool.workflows.batch_task.import_task_modules`).

Failures
--------
A worker that dies (killed, out of memory, a crash in a native library) is replaced (forked
too while this process is still single-threaded, else spawned); its task
comes back to the caller as failed (:class:`WorkerDied`) and the caller decides (the batch
does each log of a failed chunk again on its own, see :mod:`ilctool.workflows.batch`). When
this process ends, the workers see their pipe close and exit after their current task.
"""

from __future__ import annotations

import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from multiprocessing.connection import Connection, wait
from typing import Any

from ilctool.errors import WorkerError

__all__ = ["LocalPool", "PoolTask", "WorkerDied", "WorkerStartError", "single_threaded"]

#: Seconds a worker gets to exit once told to (its pipe closed), then it is terminated.
SHUTDOWN_TIMEOUT_S = 5.0
#: Tasks handed to a worker ahead of its current one while the queue is long (a worker never
#: waits for this process to be scheduled again between two tasks on a busy machine).
PREFETCH = 2


class WorkerDied(WorkerError):
    """The worker process running a task ended before it sent the task's result."""


class WorkerStartError(WorkerError):
    """A worker process ended before it was ready for its first task (it cannot start: a
    ``spawn`` worker that cannot import the program's main module, ...)."""


def single_threaded() -> bool:
    """Whether this process runs one thread only (operating-system threads: a native library's
    threads count too), so that forking it is safe."""
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:  # pragma: no cover - no /proc: trust Python's own count only
        import threading

        return threading.active_count() == 1


@dataclass
class PoolTask:
    """A task handed to the pool: its key (the caller's) and its own positional arguments
    (the pool's fixed ones follow them)."""

    key: Any
    args: tuple[Any, ...]


def _serve(conn: Connection, inherited: Sequence[Connection], function: Callable[..., Any],
           fixed: tuple[Any, ...], preload: Callable[[], None] | None) -> None:
    """A worker's loop: receive ``(number, args)``, send ``(number, True, result)`` or
    ``(number, False, message)``, until the pipe closes or ``None`` comes."""
    # Ctrl-C reaches the whole process group: the parent ends the workers, a worker does not
    # print its own traceback
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for other in inherited:  # the parent's pipe ends, copied by the fork
        other.close()
    if preload is not None:
        preload()
    conn.send((0, True, None))  # started: a death from now on is a task's
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        number, args = message
        try:
            reply = (number, True, function(*args, *fixed))
        except Exception as err:  # noqa: BLE001 - reported to the parent as the task's failure
            reply = (number, False, f"{type(err).__name__}: {err}")
        try:
            conn.send(reply)
        except (BrokenPipeError, OSError):
            return


@dataclass
class _Worker:
    process: Any
    conn: Connection
    tasks: deque[tuple[int, PoolTask]] = field(default_factory=deque)
    started: bool = False


class LocalPool:
    """``n`` worker processes, each calling ``function(*task.args, *fixed)`` for one task at a
    time.

    Parameters
    ----------
    n : int
        Worker processes (at least 1).
    function : callable
        The task, a module-level function (picklable by name for ``spawn`` workers).
    fixed : tuple
        Arguments every task ends with (sent to each worker once, not with every task).
    preload : callable, optional
        Called in each worker before its first task (imports a fork must not inherit).

    Use as a context manager; :meth:`run` yields each task's outcome as it completes.
    """

    def __init__(self, n: int, function: Callable[..., Any], fixed: tuple[Any, ...] = (),
                 preload: Callable[[], None] | None = None) -> None:
        self.n = max(1, int(n))
        self.function = function
        self.fixed = fixed
        self.preload = preload
        self.method = "fork" if single_threaded() else "spawn"
        self._context: Any = multiprocessing.get_context(self.method)
        self._workers: list[_Worker] = []
        self._queue: deque[PoolTask] = deque()
        self._number = 0

    def __enter__(self) -> LocalPool:
        for _ in range(self.n):
            self._start()
        return self

    def __exit__(self, kind: object, *exc: object) -> None:
        # an error or Ctrl-C here: the workers' tasks are not waited for
        self.close(wait=kind is None)

    def _start(self) -> _Worker:
        if self.method == "fork" and not single_threaded():
            # a thread appeared since (a caller's): fresh interpreters from now on
            self.method = "spawn"
            self._context = multiprocessing.get_context("spawn")
        mine, theirs = self._context.Pipe(duplex=True)
        # a forked worker closes its copies of this process's pipe ends (its own and the
        # other workers'): else a worker would never see its pipe close when this process
        # dies
        inherited = [w.conn for w in self._workers] + [mine] if self.method == "fork" else []
        process = self._context.Process(
            target=_serve, args=(theirs, inherited, self.function, self.fixed, self.preload),
            name="ilctool-batch-worker", daemon=True)
        process.start()
        theirs.close()
        worker = _Worker(process, mine)
        self._workers.append(worker)
        return worker

    def close(self, wait: bool = True) -> None:
        """Tell every worker to exit, wait a little (``wait``; else not at all), terminate
        those still running."""
        workers, self._workers = self._workers, []
        for w in workers:
            try:
                w.conn.send(None)
            except OSError:
                pass
            w.conn.close()
        for w in workers:
            w.process.join(SHUTDOWN_TIMEOUT_S if wait else 0)
            if w.process.is_alive():
                w.process.terminate()
                w.process.join(SHUTDOWN_TIMEOUT_S)
            if w.process.is_alive():  # pragma: no cover - ignored SIGTERM
                w.process.kill()
                w.process.join()

    def run(self, tasks: Sequence[PoolTask]) -> Iterator[tuple[PoolTask, Any]]:
        """Run ``tasks`` (in their order as workers free up) and yield ``(task, result)`` as
        each completes; ``result`` is the function's return value, or a :class:`WorkerDied`
        or :class:`RuntimeError` (the task raised) instance. Tasks given to :meth:`add` while
        iterating run too.

        Raises
        ------
        WorkerStartError
            A worker died before it was ready for a task.
        """
        self._queue.extend(tasks)
        while self._queue or any(w.tasks for w in self._workers):
            self._hand_out()
            watched = [w.conn for w in self._workers if w.tasks or not w.started]
            ready = wait(watched + [w.process.sentinel for w in self._workers])
            for w in list(self._workers):
                if w.conn in ready or w.process.sentinel in ready:
                    yield from self._collect(w)

    def add(self, task: PoolTask) -> None:
        """Queue ``task`` behind the others (from inside :meth:`run`'s loop)."""
        self._queue.append(task)

    def _hand_out(self) -> None:
        depth = PREFETCH if len(self._queue) > len(self._workers) else 1
        for w in sorted(self._workers, key=lambda w: len(w.tasks)):
            while self._queue and len(w.tasks) < depth:
                task = self._queue.popleft()
                self._number += 1
                w.tasks.append((self._number, task))
                try:
                    w.conn.send((self._number, task.args))
                except OSError:
                    break  # it died: its sentinel says so on the next wait

    def _collect(self, w: _Worker) -> Iterator[tuple[PoolTask, Any]]:
        while True:
            try:
                if not w.conn.poll():
                    if w.process.is_alive():
                        return
                    raise EOFError
                number, ok, value = w.conn.recv()
            except (EOFError, OSError):
                yield from self._died(w)
                return
            if number == 0:
                w.started = True
                continue
            expected, task = w.tasks.popleft()
            if number != expected:  # pragma: no cover - a worker answers in order
                raise RuntimeError(f"worker answered task {number}, expected {expected}")
            yield task, (value if ok else RuntimeError(value))

    def _died(self, w: _Worker) -> Iterator[tuple[PoolTask, Any]]:
        """The worker ended: its current task (if any) failed, the tasks queued behind it go
        back to the queue, and a new worker takes its place."""
        w.process.join()
        code = w.process.exitcode
        how = f"exit code {code}"
        if code is not None and code < 0:
            try:
                how = f"killed by {signal.Signals(-code).name}"
            except ValueError:
                how = f"killed by signal {-code}"
        w.conn.close()
        self._workers.remove(w)
        if not w.started:
            raise WorkerStartError(f"a worker process ended before its first task ({how}; "
                                   f"started by {self.method})")
        tasks = [task for _, task in w.tasks]
        w.tasks.clear()
        self._queue.extendleft(reversed(tasks[1:]))
        self._start()
        if tasks:
            yield tasks[0], WorkerDied(f"the worker process died ({how})")
