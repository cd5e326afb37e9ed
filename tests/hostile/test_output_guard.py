"""One output guard for every writer: never over or inside an input, never over a FIFO or a
device, exclusive without ``--force``, and a failed command leaves nothing of its own.

The command-line cases run capped child processes (:mod:`tests.hostile._run`); the rollback and
the batch internals run in this process.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from ilctool.errors import IlcError, OutputError, OutputExistsError
from ilctool.io import outputs
from ilctool.io.outputs import SCRATCH_PREFIX, atomic_write_text, check_outputs, transaction
from tests.hostile._run import assert_one_line_error, run_capped
from tests.hostile.test_files_hostile import snapshot


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    """A rosbag2 (sqlite3) of a short simulated flight."""
    from ilctool.io.writers import write_log
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    path = tmp_path_factory.mktemp("bag") / "inbag"
    write_log(path, to_recording(simulate(SimConfig(scenario="none", circles=2.5))), "rosbag2")
    return path


@pytest.mark.parametrize("target", ["metadata.yaml", "inbag.db3", "new.json"])
def test_fit_never_writes_inside_the_bag_it_reads(tmp_path, bag, target):
    work = tmp_path / "inbag"
    shutil.copytree(bag, work)
    before = snapshot(work)
    proc = run_capped(["fit", "inbag", "--settle", "0", "--circles", "all", "-o",
                       f"inbag/{target}", "--force"], tmp_path)
    assert_one_line_error(proc, f"inbag/{target}", "lies inside the input inbag")
    assert snapshot(work) == before


def test_export_never_replaces_its_input(tmp_path, valid_dir):
    corr = tmp_path / "corr1.json"
    shutil.copy(valid_dir / "corr.json", corr)
    before = corr.read_bytes()
    for args in (["-o", "corr1.json"], ["-o", "link.json"]):
        if args[1] == "link.json":
            (tmp_path / "link.json").symlink_to(corr)
        proc = run_capped(["export", "corr1.json", "--format", "ros2-params", *args, "--force"],
                          tmp_path)
        assert_one_line_error(proc, "the input corr1.json", "even with --force")
        assert corr.read_bytes() == before


def test_force_never_turns_a_fifo_into_a_file(tmp_path, valid_dir):
    shutil.copy(valid_dir / "corr.json", tmp_path / "corr.json")
    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "to_pipe").symlink_to(tmp_path / "pipe")
    for out in ("pipe", "to_pipe"):
        proc = run_capped(["export", "corr.json", "--format", "ros2-params", "-o", out,
                           "--force"], tmp_path, timeout_s=20)
        assert_one_line_error(proc, out, "is a FIFO", "even with --force")
        assert (tmp_path / "pipe").is_fifo()


def test_a_device_is_refused_before_any_write():
    # checked without writing: a regression here must not replace the machine's /dev/null
    for force in (False, True):
        with pytest.raises(OutputExistsError, match="is a character device"):
            check_outputs(["/dev/null"], force=force)


@pytest.mark.parametrize("role", ["log", "table", "model", "topics", "report"])
def test_a_fifo_as_input_is_refused_at_once(tmp_path, valid_dir, sim_log, role):
    shutil.copy(valid_dir / "model.json", tmp_path / "model.json")
    os.mkfifo(tmp_path / "pipe")
    (tmp_path / "table.toml").write_text('[table]\ntime = "t"\n[measured]\nfields = ["a", "b", '
                                         '"c"]\n[reference]\nfields = ["d", "e", "f"]\n')
    argv = {"log": ["fit", "pipe", "-o", "f.json"],
            "table": ["fit", "pipe", "--topics", "table.toml", "-o", "f.json"],
            "model": ["update", str(sim_log), "--model", "pipe", "-o", "c.json"],
            "topics": ["fit", str(sim_log), "--topics", "pipe", "-o", "f.json"],
            "report": ["report", str(tmp_path), "-o", "r.png"]}[role]
    if role == "report":
        (tmp_path / "history.json").unlink(missing_ok=True)
        os.mkfifo(tmp_path / "history.json")
    proc = run_capped(argv, tmp_path, timeout_s=20)
    assert_one_line_error(proc, "is a FIFO")


# ------------------------------------------------------------------------------------------
# a failed command leaves nothing it wrote
# ------------------------------------------------------------------------------------------
def test_a_failed_transaction_removes_its_files_and_restores_replaced_ones(tmp_path):
    old = tmp_path / "old.txt"
    old.write_text("the user's")
    with pytest.raises(IlcError), transaction():
        atomic_write_text(tmp_path / "sub" / "new.txt", "ours")
        atomic_write_text(old, "ours too", force=True)
        raise OutputError("the third write failed")
    assert old.read_text() == "the user's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.txt"]
    with transaction():
        atomic_write_text(old, "kept", force=True)
    assert old.read_text() == "kept"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(SCRATCH_PREFIX)]


def test_report_that_fails_half_way_leaves_no_figure(tmp_path, valid_dir, monkeypatch):
    from ilctool.cli.main import main
    from ilctool.report import path_figure

    shutil.copy(valid_dir / "fit.json", tmp_path / "fit.json")

    def second_figure_fails(*args: object, **kwargs: object) -> None:
        raise OutputError("disk full while writing the path figure")

    monkeypatch.setattr(path_figure, "render_path_report", second_figure_fails)
    with pytest.raises(SystemExit) as code:
        main(["report", str(tmp_path), "-o", str(tmp_path / "out" / "report.png")])
    assert code.value.code == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.json"]


# ------------------------------------------------------------------------------------------
# batch
# ------------------------------------------------------------------------------------------
def assert_batch_error(proc, *needles: str) -> None:
    """Exit 1, the batch's header line and then one ``error: ...`` line with the needles."""
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    assert len(lines) <= 2 and lines[-1].startswith("error: "), lines
    assert all(n in lines[-1] for n in needles), (needles, lines[-1])


def test_batch_keeps_a_summary_it_did_not_write(tmp_path, sim_log):
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copy(sim_log, logs / "a.mcap")
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.csv").write_text("the user's own table\n")
    args = ["batch", "inspect", "logs/a.mcap", "--out", "out", "--workers", "0"]
    proc = run_capped(args, tmp_path, timeout_s=60)
    assert_batch_error(proc, "summary.csv", "not a summary a batch wrote")
    assert (out / "summary.csv").read_text() == "the user's own table\n"
    # a summary that is one of the inputs (through a symlink) is refused even with --force
    (out / "summary.csv").unlink()
    (logs / "summary.csv").write_text("t,x\n")
    (out / "summary.csv").symlink_to(logs / "summary.csv")
    proc = run_capped([*args, "logs/summary.csv", "--force"], tmp_path, timeout_s=60)
    assert_batch_error(proc, "summary.csv", "the input", "even with --force")
    assert (logs / "summary.csv").read_text() == "t,x\n"


def test_a_second_batch_into_a_locked_directory_is_refused(tmp_path, sim_log):
    out = tmp_path / "out"
    out.mkdir()
    with outputs.locked_directory(out):
        proc = run_capped(["batch", "inspect", str(sim_log), "--out", "out", "--workers", "0"],
                          tmp_path, timeout_s=60)
    assert_batch_error(proc, "another ilctool process is writing into this directory")
    assert list(out.iterdir()) == []


def test_vehicles_that_sanitise_alike_get_distinct_names():
    from ilctool.workflows.batch_task import vehicle_names

    names = vehicle_names("log", ["a/b", "a_b", "cf1"])
    assert names["cf1"] == "log.cf1"
    assert len(set(names.values())) == 3
    assert names["a/b"].startswith("log.a_b-") and names["a_b"].startswith("log.a_b-")


def test_a_log_and_a_vehicle_with_one_output_name_are_not_both_written(tmp_path):
    from ilctool.sim.archive import flight, write_fleet_log, write_log_any
    from ilctool.workflows.batch import run_batch
    from ilctool.workflows.batch_task import BatchSettings

    fleet, _ = write_fleet_log(tmp_path / "a", [1, 2], circles=2.5)
    single = write_log_any(tmp_path / "a.cf1", flight(3, 2.5), "mcap")
    result = run_batch([fleet, single], tmp_path / "out", BatchSettings("inspect"), workers=0)
    rows = [r for r in result.rows if r.output == "a.cf1" or r.output == "a.cf1.inspect.json"]
    assert sorted(r.status for r in rows) == ["error", "ok"], rows
    assert "same output name" in next(r.message for r in rows if r.status == "error")
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(SCRATCH_PREFIX)]
