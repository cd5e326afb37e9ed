"""Outputs that cannot be lost, checked on the real command line (capped child processes).

Races for one output, ``--force`` on a directory tree, symlinks, an output that is an input,
scratch files left by a killed writer.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ilctool.io.outputs import SCRATCH_PREFIX, STALE_SCRATCH_S
from tests.hostile._run import assert_one_line_error, popen_capped, run_capped


@pytest.fixture
def work(tmp_path, valid_dir) -> Path:
    for name in ("model.json", "fit.json", "corr.json"):
        shutil.copy(valid_dir / name, tmp_path / name)
    return tmp_path


def snapshot(directory: Path) -> dict[str, bytes | str]:
    """Every entry under ``directory``: file bytes, or the target of a symlink."""
    out: dict[str, bytes | str] = {}
    for p in sorted(directory.rglob("*")):
        rel = str(p.relative_to(directory))
        if p.is_symlink():
            out[rel] = "-> " + os.readlink(p)
        elif p.is_file():
            out[rel] = p.read_bytes()
        else:
            out[rel] = "dir"
    return out


UPDATE = ["update", "--fit", "fit.json", "--model", "model.json", "-o", "same.json"]


def test_concurrent_updates_of_one_output_have_exactly_one_winner(work):
    n = 8  # processes on a 2-core machine; the 20-way race runs in threads in tests/io
    procs = [popen_capped(UPDATE, work) for _ in range(n)]
    results = []
    for proc in procs:
        out, err = proc.communicate(timeout=120)
        results.append((proc.returncode, err))
    winners = [r for r in results if r[0] == 0]
    assert len(winners) == 1, results
    for code, err in results:
        if code != 0:
            lines = err.strip().splitlines()
            assert code == 1 and len(lines) == 1 and "already exists" in lines[0], err
    doc = json.loads((work / "same.json").read_text())
    assert doc["format"] == "ilctool.corrections/1"
    assert not [p for p in work.iterdir() if p.name.startswith(SCRATCH_PREFIX)]


def test_force_never_deletes_a_directory_tree(work):
    tree = work / "results"
    (tree / "run1").mkdir(parents=True)
    (tree / "run1" / "history.json").write_text("{}")
    (tree / "notes.txt").write_text("keep me")
    (tree / "metadata.yaml").write_text("looks like a bag, but holds a subdirectory")
    before = snapshot(tree)
    proc = run_capped(["simulate", "-o", "results", "--force", "--circles", "0.5",
                       "--scenario", "none"], work)
    assert_one_line_error(proc, "results", "never a directory tree")
    assert snapshot(tree) == before
    for argv in (["update", "--fit", "fit.json", "--model", "model.json", "-o", "results",
                  "--force"],
                 ["model", "-o", "results", "--force"]):
        proc = run_capped(argv, work)
        assert proc.returncode == 2 and "is a directory" in proc.stderr  # click's own check
        assert "Traceback" not in proc.stderr
        assert snapshot(tree) == before


def test_force_replaces_a_rosbag2_bag_but_not_a_tree(work):
    import numpy as np

    from ilctool.io.signals import Recording, TopicData
    from ilctool.io.writers import write_log

    t = np.arange(5, dtype=np.int64) * 10_000_000
    write_log(work / "bag", Recording([TopicData("/p", "geometry_msgs/msg/PointStamped", t,
                                                 np.zeros((5, 3)))]), "rosbag2")
    proc = run_capped(["simulate", "-o", "bag", "--format", "rosbag2", "--circles", "0.5",
                       "--scenario", "none", "--force"], work, timeout_s=60)
    assert proc.returncode == 0, proc.stderr
    (work / "bag" / "mine").mkdir()
    before = snapshot(work / "bag")
    proc = run_capped(["simulate", "-o", "bag", "--format", "rosbag2", "--circles", "0.5",
                       "--scenario", "none", "--force"], work)
    assert_one_line_error(proc, "bag", "never a directory tree")
    assert snapshot(work / "bag") == before


@pytest.mark.parametrize("dangling", [True, False])
def test_a_symlink_output_counts_as_existing(work, dangling):
    (work / "kept.json").write_text("precious")
    os.symlink("nowhere.json" if dangling else "kept.json", work / "link.json")
    before = snapshot(work)
    proc = run_capped(["update", "--fit", "fit.json", "--model", "model.json", "-o",
                       "link.json"], work)
    assert_one_line_error(proc, "link.json", "already exists")
    assert snapshot(work) == before
    assert not (work / "nowhere.json").exists()


@pytest.mark.parametrize("alias", ["same", "symlink", "hardlink", "relative"])
def test_an_output_equal_to_an_input_is_refused_even_with_force(work, sim_log, alias):
    log = work / "log.mcap"
    shutil.copy(sim_log, log)
    out = {"same": "log.mcap", "symlink": "alias.mcap", "hardlink": "hard.mcap",
           "relative": "./sub/../log.mcap"}[alias]
    (work / "sub").mkdir()
    if alias == "symlink":
        os.symlink("log.mcap", work / "alias.mcap")
    if alias == "hardlink":
        os.link(log, work / "hard.mcap")
    before = log.read_bytes()
    proc = run_capped(["fit", "log.mcap", "-o", out, "--force"], work)
    assert_one_line_error(proc, "the input", "log.mcap")
    assert log.read_bytes() == before


def test_two_equal_outputs_are_refused(work, sim_log):
    proc = run_capped(["update", sim_log, "--model", "model.json", "-o", "c.json",
                       "--save-fit", "./c.json"], work)
    assert_one_line_error(proc, "c.json", "two outputs")
    assert not (work / "c.json").exists()


def test_an_output_holding_an_input_is_refused(work):
    (work / "run").mkdir()
    (work / "run" / "fit.json").write_bytes((work / "fit.json").read_bytes())
    proc = run_capped(["report", "run", "-o", "run", "--force"], work)
    assert proc.returncode in (1, 2) and "Traceback" not in proc.stderr
    from ilctool.errors import OutputError
    from ilctool.io.outputs import check_outputs

    with pytest.raises(OutputError, match="holds the input"):
        check_outputs([work / "run"], inputs=[work / "run" / "fit.json"], force=True)
    assert (work / "run" / "fit.json").read_bytes() == (work / "fit.json").read_bytes()


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_stale_scratch_of_a_killed_writer_is_removed_by_the_next_run(work):
    dead = _dead_pid()
    old = time.time() - 2 * STALE_SCRATCH_S
    stale_dir = work / f"{SCRATCH_PREFIX}{dead}-0000abcd-log.mcap"
    (stale_dir / "log.mcap").mkdir(parents=True)
    (stale_dir / "log.mcap" / "chunk").write_bytes(b"\0" * 4096)
    stale_file = work / f"{SCRATCH_PREFIX}{dead}-0000abce-fit.json"
    stale_file.write_text("partial")
    young = work / f"{SCRATCH_PREFIX}{dead}-0000abcf-x.json"  # may still be in use elsewhere
    young.write_text("recent")
    alive = work / f"{SCRATCH_PREFIX}{os.getpid()}-0000abd0-y.json"  # this test process runs
    alive.write_text("live")
    for p in (stale_dir, stale_file, alive):
        os.utime(p, (old, old))
    proc = run_capped(["model", "-o", "m2.json"], work)
    assert proc.returncode == 0, proc.stderr
    assert not stale_dir.exists() and not stale_file.exists()
    assert young.exists() and alive.exists()
    assert (work / "m2.json").is_file()


def test_a_terminated_writer_leaves_no_scratch(work):
    """SIGTERM while the model is being written: no output, no scratch left."""
    script = (
        "import os, signal, sys\n"
        "import ilctool.io.outputs as o\n"
        "real = o.publish\n"
        "def slow(tmp, target, *, force=False):\n"
        "    print('scratch', tmp, flush=True); signal.pause()\n"
        "o.publish = slow\n"
        "from ilctool.cli.main import main\n"
        "main(['model', '-o', 'm3.json'])\n"
    )
    from tests.hostile._run import child_env_for

    proc = subprocess.Popen([sys.executable, "-c", script], cwd=work, env=child_env_for(None),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()
    assert line.startswith("scratch "), proc.stderr.read() if proc.stderr else line
    scratch = Path(work / Path(line.split()[1]).name)
    assert scratch.exists() and scratch.name.startswith(SCRATCH_PREFIX)
    proc.terminate()
    proc.wait(timeout=30)
    assert proc.returncode == 128 + 15
    assert not scratch.exists() and not (work / "m3.json").exists()
