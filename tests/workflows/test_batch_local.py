"""A local batch starts worker processes only when the work pays for them (few logs run in
this process), its outputs are those of the batch in this process byte for byte, and its pool
of workers survives a worker's death and dies with the batch."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from ilctool.sim.archive import write_archive
from ilctool.workflows import batch
from ilctool.workflows.batch import run_batch
from ilctool.workflows.batch_task import BatchSettings
from tests.subprocess_env import env_without_threads

pytestmark = pytest.mark.timeout(300)
ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    good, bad = write_archive(tmp_path_factory.mktemp("local") / "logs", 6, circles=6.0,
                              corrupt=("garbage",))
    return good + bad


def _outputs(directory: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(directory.glob("*.fit.json"))}


def test_few_logs_run_in_this_process(logs, tmp_path, monkeypatch):
    def no_workers(*args: object) -> None:
        raise AssertionError("worker processes were started for a few logs")

    monkeypatch.setattr(batch, "_on_pool", no_workers)
    result = run_batch(logs, tmp_path / "a", BatchSettings("fit"), workers=2)
    assert result.counts == {"ok": 6, "skipped": 0, "error": 1}


def test_the_workers_give_the_outputs_of_this_process(logs, tmp_path):
    ref = run_batch(logs, tmp_path / "ref", BatchSettings("fit"), workers=0)
    got = run_batch(logs, tmp_path / "two", BatchSettings("fit"), workers=2,
                    in_process_below=0)
    assert [(r.log, r.status, r.message) for r in got.rows] == \
        [(r.log, r.status, r.message) for r in ref.rows]
    assert _outputs(tmp_path / "two") == _outputs(tmp_path / "ref")
    assert len(_outputs(tmp_path / "ref")) == 6


# ------------------------------------------------------------------------------------------
# the local pool: workers that die, a parent that dies, threads in this process
# ------------------------------------------------------------------------------------------
def _script(body: str, *args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """Run ``body`` in a fresh interpreter (one thread: the pool forks), ``sys.argv[1:]`` =
    ``args``."""
    return subprocess.run([sys.executable, "-c", textwrap.dedent(body), *args],
                          env=env_without_threads(), capture_output=True, text=True,
                          timeout=timeout, cwd=str(ROOT))


def test_a_worker_killed_mid_batch_loses_no_log(logs, tmp_path):
    """SIGKILL a worker once the first log is done: its chunk is done again log by log, every
    row and output is what the batch in this process gives."""
    import multiprocessing

    ref = run_batch(logs, tmp_path / "ref", BatchSettings("fit"), workers=0)
    killed: list[int] = []

    def kill_one(done: int, total: int, rows: list) -> None:
        if not killed:
            victim = next(p for p in multiprocessing.active_children()
                          if p.name == "ilctool-batch-worker")
            os.kill(victim.pid, signal.SIGKILL)
            killed.append(victim.pid)

    got = run_batch(logs, tmp_path / "two", BatchSettings("fit"), workers=2,
                    in_process_below=0, progress=kill_one)
    assert killed
    assert [(r.log, r.status, r.message) for r in got.rows] == \
        [(r.log, r.status, r.message) for r in ref.rows]
    assert _outputs(tmp_path / "two") == _outputs(tmp_path / "ref")


def test_a_log_that_kills_its_worker_is_one_error_row(logs, tmp_path):
    """A log whose task kills its worker every time (here: a fit replaced, before the fork, by
    one that kills its process on one log) is an error row after 3 tries; the others are
    done. The new workers are forked too (they kill themselves on it: pandas imported, this
    process stays single-threaded)."""
    victim = logs[2]
    res = _script("""
        import json, os, signal, sys
        from ilctool.workflows import batch, batch_task, batch_pool
        real = batch_task._do_fit
        def fit_or_die(job, out, s):
            if job.log.name == sys.argv[1]:
                os.kill(os.getpid(), signal.SIGKILL)
            return real(job, out, s)
        batch_task._do_fit = fit_or_die
        logs = sys.argv[3:]
        result = batch.run_batch(logs, sys.argv[2], batch_task.BatchSettings("fit"),
                                 workers=2, in_process_below=0)
        print(json.dumps([[r.log, r.status, r.message] for r in result.rows]))
    """, victim.name, str(tmp_path / "out"), *map(str, logs))
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    assert [r[0] for r in rows] == [str(p) for p in logs]
    assert rows[2] == [str(victim), "error",
                       "task failed: the worker process died (killed by SIGKILL) 3 times on "
                       "this log"]
    assert [r[1] for i, r in enumerate(rows) if i != 2] == ["ok"] * 5 + ["error"]


def test_workers_exit_when_the_batch_process_dies(logs, tmp_path):
    """The batch process killed (SIGKILL, no clean-up): its workers see their pipe close and
    exit; none is left running."""
    psutil = pytest.importorskip("psutil")
    res = _script("""
        import multiprocessing, os, signal, sys
        from ilctool.workflows import batch, batch_task
        def die(done, total, rows):
            pids = [p.pid for p in multiprocessing.active_children()]
            print(" ".join(map(str, pids)), flush=True)
            os.kill(os.getpid(), signal.SIGKILL)
        batch.run_batch(sys.argv[2:], sys.argv[1], batch_task.BatchSettings("fit"), workers=2,
                        in_process_below=0, progress=die)
    """, str(tmp_path / "out"), *map(str, logs))
    assert res.returncode == -signal.SIGKILL
    pids = [int(p) for p in res.stdout.split()]
    assert len(pids) == 2
    deadline = time.monotonic() + 60
    alive = pids
    while alive and time.monotonic() < deadline:
        alive = [p for p in pids if psutil.pid_exists(p)
                 and psutil.Process(p).status() != psutil.STATUS_ZOMBIE]
        time.sleep(0.1)
    assert not alive


def test_task_modules_start_no_thread():
    """What is imported before the fork starts no thread (else the pool would not fork),
    pandas and pyarrow among them with the command's environment."""
    res = _script("""
        from ilctool.workflows.batch_pool import single_threaded
        from ilctool.workflows.batch_task import BatchSettings, import_task_modules
        import ilctool.cli.main, ilctool.workflows.batch
        for kind in ("fit", "update", "inspect"):
            import_task_modules(BatchSettings(kind, model="m.json" if kind == "update" else None))
        import sys
        print(single_threaded(), "pandas" in sys.modules)
    """)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["True", "True"]


def test_with_a_thread_running_the_workers_are_fresh_interpreters():
    """A thread in this process: the pool does not fork (a lock held by the thread would stay
    held in the child) but spawns; the tasks give the same results."""
    import threading

    from ilctool.workflows.batch_pool import LocalPool, PoolTask, WorkerDied

    stop = threading.Event()
    thread = threading.Thread(target=stop.wait, daemon=True)
    thread.start()
    try:
        with LocalPool(2, divmod, (7,)) as pool:
            assert pool.method == "spawn"
            got = {task.key: result for task, result in
                   pool.run([PoolTask(i, (100 + i,)) for i in range(5)])}
    finally:
        stop.set()
        thread.join()
    assert got == {i: divmod(100 + i, 7) for i in range(5)}
    assert not isinstance(got[0], WorkerDied)


def test_an_error_in_the_batch_process_ends_its_workers_at_once(logs, tmp_path):
    """An exception in the batch's own process (here its progress callback; Ctrl-C alike):
    the workers are ended without waiting for their tasks, no summary is written."""
    import multiprocessing

    class Stop(Exception):
        pass

    def stop(done: int, total: int, rows: list) -> None:
        raise Stop

    t0 = time.monotonic()
    with pytest.raises(Stop):
        run_batch(logs, tmp_path / "out", BatchSettings("fit"), workers=2, in_process_below=0,
                  progress=stop)
    assert time.monotonic() - t0 < 60
    assert not [p for p in multiprocessing.active_children()
                if p.name == "ilctool-batch-worker"]
    assert not (tmp_path / "out" / "summary.csv").exists()
