"""Safe outputs (ilctool.io.outputs): exclusive publishing, --force rules, input checks, scratch."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from ilctool.core.types import Corrections
from ilctool.errors import OutputError, OutputExistsError
from ilctool.io import files, outputs
from ilctool.io.outputs import SCRATCH_PREFIX


def corrections(iteration: int) -> Corrections:
    return Corrections(iteration=iteration, order=0, omega=2.0, inputs=("a",), r0=[0.1],
                       r=np.zeros((0, 1)), s=np.zeros((0, 1)), gamma=0.3, method="pinv")


def scratch_left(directory: Path) -> list[str]:
    return [p.name for p in directory.iterdir() if p.name.startswith(SCRATCH_PREFIX)]


def test_twenty_concurrent_writers_of_one_file_have_exactly_one_winner(tmp_path, monkeypatch):
    """All 20 pass the early check, then race at the final step: exactly one may publish."""
    n = 20
    target = tmp_path / "same.json"
    barrier = threading.Barrier(n)
    real = outputs.publish

    def publish_together(tmp, dst, *, force=False):
        barrier.wait(timeout=30)  # everyone has written its scratch file and checked
        return real(tmp, dst, force=force)

    monkeypatch.setattr(outputs, "publish", publish_together)
    results: list[object] = [None] * n

    def write(i: int) -> None:
        try:
            files.write_corrections(target, corrections(i))
            results[i] = "won"
        except OutputExistsError as exc:
            results[i] = exc

    threads = [threading.Thread(target=write, args=(i,)) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    winners = [i for i, r in enumerate(results) if r == "won"]
    assert len(winners) == 1, results
    assert all(isinstance(r, OutputExistsError) and "already exists" in str(r)
               for i, r in enumerate(results) if i not in winners)
    assert files.read_corrections(target).iteration == winners[0]  # the winner's file, whole
    assert scratch_left(tmp_path) == []


def test_exclusive_publish_refuses_what_appeared_after_the_check(tmp_path):
    target = tmp_path / "x.json"
    tmp = outputs.scratch_path(target)
    tmp.write_text("new")
    target.write_text("someone else's")  # appears between the early check and the publish
    with pytest.raises(OutputExistsError, match="already exists"):
        outputs.publish(tmp, target)
    assert target.read_text() == "someone else's"
    outputs.remove_scratch(tmp)
    assert scratch_left(tmp_path) == []


def test_exclusive_publish_of_a_directory(tmp_path):
    target = tmp_path / "bag"
    first = outputs.scratch_path(target, directory=True)
    (first / "metadata.yaml").write_text("a")
    outputs.publish(first, target)
    second = outputs.scratch_path(target, directory=True)
    (second / "metadata.yaml").write_text("b")
    with pytest.raises(OutputExistsError):
        outputs.publish(second, target)
    assert (target / "metadata.yaml").read_text() == "a"
    outputs.publish(second, target, force=True)  # a bag may be replaced with force
    assert (target / "metadata.yaml").read_text() == "b"
    assert scratch_left(tmp_path) == []


@pytest.mark.parametrize("dangling", [True, False])
def test_symlinks_count_as_existing(tmp_path, dangling):
    (tmp_path / "real.json").write_text("keep")
    link = tmp_path / "link.json"
    link.symlink_to("missing.json" if dangling else "real.json")
    assert outputs.output_exists(link)
    with pytest.raises(OutputExistsError):
        outputs.atomic_write_text(link, "new")
    assert os.readlink(link) == ("missing.json" if dangling else "real.json")
    assert (tmp_path / "real.json").read_text() == "keep"
    outputs.atomic_write_text(link, "new", force=True)  # force replaces the link, not its target
    assert not link.is_symlink() and link.read_text() == "new"
    assert (tmp_path / "real.json").read_text() == "keep"


def test_force_never_replaces_a_directory_tree(tmp_path):
    tree = tmp_path / "tree"
    (tree / "sub").mkdir(parents=True)
    (tree / "metadata.yaml").write_text("x")
    assert not outputs.is_log_directory(tree)
    for call in (lambda: outputs.atomic_write_text(tree, "x", force=True),
                 lambda: outputs.check_outputs([tree], force=True)):
        with pytest.raises(OutputExistsError, match="never a directory tree"):
            call()
    tmp = outputs.scratch_path(tree)
    with pytest.raises(OutputExistsError, match="never a directory tree"):
        outputs.publish(tmp, tree, force=True)
    outputs.remove_scratch(tmp)
    assert (tree / "sub").is_dir() and (tree / "metadata.yaml").read_text() == "x"


def test_is_log_directory(tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    assert not outputs.is_log_directory(bag)  # empty: no metadata.yaml
    (bag / "metadata.yaml").write_text("")
    (bag / "bag_0.db3").write_bytes(b"")
    assert outputs.is_log_directory(bag)
    (bag / "notes.txt").write_text("mine")
    assert not outputs.is_log_directory(bag)
    (bag / "notes.txt").unlink()
    (bag / "link.db3").symlink_to(tmp_path)
    assert not outputs.is_log_directory(bag)
    (tmp_path / "alias").symlink_to(bag)
    assert not outputs.is_log_directory(tmp_path / "alias")


def test_check_outputs_against_inputs(tmp_path):
    log = tmp_path / "log.mcap"
    log.write_bytes(b"log")
    (tmp_path / "hard.mcap").hardlink_to(log)
    (tmp_path / "soft.mcap").symlink_to(log)
    for out in (log, tmp_path / "hard.mcap", tmp_path / "soft.mcap",
                tmp_path / "d" / ".." / "log.mcap"):
        with pytest.raises(OutputError, match="the input"):
            outputs.check_outputs([out], inputs=[log], force=True)
    with pytest.raises(OutputError, match="holds the input"):
        outputs.check_outputs([tmp_path], inputs=[log], force=True)
    with pytest.raises(OutputError, match="two outputs"):
        outputs.check_outputs([tmp_path / "a.json", tmp_path / "." / "a.json"])
    assert outputs.check_outputs([tmp_path / "a.json", None], inputs=[log, None]) == [
        tmp_path / "a.json"]


def test_prepare_output_dir(tmp_path):
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputExistsError, match="not a directory"):
        outputs.prepare_output_dir(tmp_path / "file")
    with pytest.raises(OutputError, match="cannot create the directory"):
        outputs.prepare_output_dir(tmp_path / "file" / "run")
    run = outputs.prepare_output_dir(tmp_path / "a" / "run")
    assert run.is_dir()
    (run / "x").write_text("")
    with pytest.raises(OutputExistsError, match="not empty"):
        outputs.prepare_output_dir(run)
    assert outputs.prepare_output_dir(run, force=True) == run


def test_stale_scratch_cleanup_rules(tmp_path):
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    dead = proc.pid
    old = time.time() - 2 * outputs.STALE_SCRATCH_S
    names = {
        "stale": f"{SCRATCH_PREFIX}{dead}-aaaa-x.json",
        "young": f"{SCRATCH_PREFIX}{dead}-bbbb-x.json",
        "alive": f"{SCRATCH_PREFIX}1-cccc-x.json",         # pid 1 always runs
        "foreign": ".x.json.tmp",                            # not ours: never touched
        "garbled": f"{SCRATCH_PREFIX}notapid-x.json",
    }
    for key, name in names.items():
        (tmp_path / name).write_text(key)
        if key != "young":
            os.utime(tmp_path / name, (old, old))
    tree = tmp_path / f"{SCRATCH_PREFIX}{dead}-dddd-bag"
    (tree / "bag").mkdir(parents=True)
    (tree / "bag" / "f").write_text("")
    os.utime(tree, (old, old))
    removed = outputs.clean_stale_scratch(tmp_path)
    assert sorted(p.name for p in removed) == sorted([names["stale"], tree.name])
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        n for k, n in names.items() if k != "stale")


def test_scratch_is_removed_at_exit_and_on_failure(tmp_path):
    s = outputs.scratch_path(tmp_path / "x.json")
    assert s.name.startswith(f"{SCRATCH_PREFIX}{os.getpid()}-") and s.exists()
    outputs._remove_live_scratch()  # what atexit runs
    assert not s.exists()
    with pytest.raises(RuntimeError):
        with outputs.staged_output(tmp_path / "log") as work:
            work.write_text("partial")
            raise RuntimeError("writer failed")
    assert list(tmp_path.iterdir()) == []
    with outputs.staged_output(tmp_path / "log") as work:
        work.mkdir()
        (work / "metadata.yaml").write_text("")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log"]


def test_write_failure_maps_to_one_line(tmp_path, monkeypatch):
    real = os.fsync

    def full(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs.os, "fsync", full)
    with pytest.raises(OutputError, match="x.json: cannot write .No space left on device."):
        outputs.atomic_write_text(tmp_path / "x.json", "data")
    monkeypatch.setattr(outputs.os, "fsync", real)
    assert list(tmp_path.iterdir()) == []
