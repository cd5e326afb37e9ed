"""``ilctool batch``: on an existing cluster (--scheduler) and killed half-way then resumed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from click.testing import CliRunner

from ilctool.cli.main import cli
from ilctool.sim.archive import write_archive
from tests.subprocess_env import env_without_threads

pytestmark = pytest.mark.timeout(600)


@pytest.fixture(scope="module")
def scheduler():
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:
        yield cluster.scheduler_address


@pytest.fixture(scope="module")
def archive(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli_archive")
    good, bad = write_archive(root / "logs", 3, formats=("mcap", "rosbag1"),
                              corrupt=("truncated", "garbage"))
    return root, good, bad


def test_fit_on_scheduler(archive, scheduler, tmp_path):
    root, good, bad = archive
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["batch", "fit", str(root / "logs" / "*"), "--out", str(out),
                                   "--scheduler", scheduler])
    # two bad logs: exit 1, the summary written all the same
    assert res.exit_code == 1, res.output
    assert "5 logs, 5 rows: 3 done, 0 up to date, 2 errors" in res.stdout
    assert "error: bad_garbage.bag: not a ROS 1 bag" in res.stderr
    assert "batch fit" in res.stderr  # the progress bar
    table = pd.read_csv(out / "summary.csv")
    assert list(table["status"]) == ["error", "error", "ok", "ok", "ok"]  # sorted names
    res = CliRunner().invoke(cli, ["batch", "fit", str(root / "logs" / "flight*"),
                                   "--out", str(out), "--scheduler", scheduler])
    assert res.exit_code == 0, res.output
    assert "3 logs, 3 rows: 0 done, 3 up to date, 0 errors" in res.stdout
    for log in good:
        ref = tmp_path / f"{log.stem}.json"
        assert CliRunner().invoke(cli, ["fit", str(log), "-o", str(ref)]).exit_code == 0
        assert (out / f"{log.stem}.fit.json").read_bytes() == ref.read_bytes()


def test_usage_and_one_line_errors(archive, tmp_path):
    root, good, _ = archive
    runner = CliRunner()
    res = runner.invoke(cli, ["batch", "fit", str(tmp_path / "none*"), "--out",
                              str(tmp_path / "o")])
    assert res.exit_code == 2 and "no log matched" in res.output
    res = runner.invoke(cli, ["batch", "fit", str(good[0]), "--out", str(tmp_path / "o"),
                              "--workers", "1", "--scheduler", "tcp://127.0.0.1:1"])
    assert res.exit_code == 2 and "not both" in res.output
    res = runner.invoke(cli, ["batch", "fit", str(good[0]), "--out", str(tmp_path / "o"),
                              "--vehicles", "cf1", "--preset", "crazyswarm2"])
    assert res.exit_code == 2
    bad_model = tmp_path / "model.json"
    bad_model.write_text("{}")
    from ilctool.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(["batch", "update", str(good[0]), "--out", str(tmp_path / "o"), "--model",
              str(bad_model), "--workers", "0"])
    assert exc.value.code == 1
    assert not (tmp_path / "o").exists()


def test_unreachable_scheduler_is_one_line(archive, tmp_path, capsys):
    from ilctool.cli.main import main

    root, good, _ = archive
    with pytest.raises(SystemExit) as exc:
        main(["batch", "fit", str(good[0]), "--out", str(tmp_path / "o"), "--scheduler",
              "tcp://127.0.0.1:9"])
    assert exc.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: tcp://127.0.0.1:9: cannot connect to the Dask scheduler")


def _fits(out):
    """The fit outputs (not the hidden scratch files of writes in progress)."""
    return [p for p in out.glob("*.fit.json") if not p.name.startswith(".")]


def test_killed_half_way_resumes(archive, tmp_path):
    """Kill the batch (its process group: client, local cluster, workers) after a few outputs;
    the outputs present are whole, and the re-run redoes none of them."""
    root, good, _ = archive
    logs = tmp_path / "many"
    logs.mkdir()
    for i in range(40):  # the same flights under many names: 40 logs to fit
        src = good[i % len(good)]
        (logs / f"log{i:02d}{src.suffix}").symlink_to(src)
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ilctool", "-q", "batch", "fit", str(logs / "*"), "--out",
           str(out), "--workers", "1"]
    proc = subprocess.Popen(cmd, start_new_session=True, env=env_without_threads(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 240
    try:
        while len(list(_fits(out))) < 3:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no outputs appeared"
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    time.sleep(0.5)
    done = {p.name: p.stat().st_mtime_ns for p in _fits(out)}
    assert 3 <= len(done) < 40, len(done)
    assert not (out / "summary.csv").exists()
    import json

    for name in done:  # whole files only (atomic writes)
        assert json.loads((out / name).read_text())["format"] == "ilctool.fit/1"
    res = subprocess.run(cmd[:3] + cmd[4:-2] + ["--workers", "2"], env=env_without_threads(),
                         capture_output=True, text=True, timeout=400)
    assert res.returncode == 0, res.stderr
    table = pd.read_csv(out / "summary.csv")
    assert len(table) == 40 and set(table["status"]) == {"ok", "skipped"}
    skipped = set(table.loc[table["status"] == "skipped", "output"])
    assert skipped == set(done), (sorted(skipped ^ set(done)), table.to_string())
    assert {p.name: p.stat().st_mtime_ns for p in _fits(out)
            if p.name in done} == done
    assert len(list(_fits(out))) == 40
