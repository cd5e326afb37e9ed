"""``ilctool simulate`` through the real entry point."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.core.types import Corrections
from ilctool.io import files
from ilctool.io.readers import open_log
from ilctool.rig.parameters import INPUT_NAMES, RigParameters
from ilctool.workflows.simulate import infer_format


def run(capsys, *args: str) -> tuple[int, str, str]:
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def test_help_has_an_example(capsys):
    code, out, _ = run(capsys, "simulate", "--help")
    assert code == 0
    assert "Examples:" in out and "ilctool simulate -o flight.mcap" in out
    for opt in ("--scenario", "--circles", "--radius", "--rate", "--corrections", "--seed",
                "--format", "--force"):
        assert opt in out


def test_simulate_writes_a_log_and_a_summary(tmp_path, capsys):
    out_path = tmp_path / "x.mcap"
    code, out, err = run(capsys, "simulate", "-o", str(out_path), "--scenario", "noise-only",
                         "--circles", "2", "--seed", "4")
    assert code == 0, err
    assert "Flew 2 circles" in out and "peak horizontal error" in out
    assert "peak height error" in out and str(out_path) in out and "mcap" in out
    assert "flying" in err  # the progress bar
    with open_log(out_path) as reader:
        assert reader.metadata()["ilctool.run"]["seed"] == "4"
        assert len(reader.read("/vehicle/pose")) == 4 * len(reader.read("/vehicle/state")) + 1


def test_quiet_has_no_progress_bar(tmp_path, capsys):
    code, _, err = run(capsys, "-q", "simulate", "-o", str(tmp_path / "q.bag"), "--scenario",
                       "none", "--circles", "1")
    assert code == 0 and "flying" not in err
    assert (tmp_path / "q.bag").read_bytes().startswith(b"#ROSBAG V2.0")  # .bag -> ROS 1
    with open_log(tmp_path / "q.bag") as reader:
        assert len(reader.read("/vehicle/pose")) > 100


def test_radius_rate_format_and_corrections(tmp_path, capsys):
    params = RigParameters(radius_m=0.4, omega_rad_s=3.5)
    corr = Corrections(iteration=2, order=0, omega=3.5, inputs=INPUT_NAMES,
                       r0=[0.1, 0.0, 0.0, 0.0], r=np.zeros((0, 4)), s=np.zeros((0, 4)))
    files.write_corrections(tmp_path / "corr.json", corr)
    bag = tmp_path / "bag"
    code, out, err = run(capsys, "simulate", "-o", str(bag), "--format", "rosbag2",
                         "--radius", "0.4", "--rate", "3.5", "--corrections",
                         str(tmp_path / "corr.json"), "--circles", "1.5", "--scenario", "none")
    assert code == 0, err
    assert "iteration 2" in out and "R = 0.4 m" in out
    with open_log(bag) as reader:
        meta = reader.metadata()
        corr_sig = reader.read("/ilc/correction")
    assert float(meta["ilctool.circle"]["radius"]) == params.radius_m
    assert float(meta["ilctool.circle"]["omega"]) == 3.5
    assert meta["ilctool.run"]["corrections_sha256"] == files.sha256_file(tmp_path / "corr.json")
    assert meta["ilctool.run"]["iteration"] == "2"
    np.testing.assert_allclose(corr_sig.column("a"), 0.1)


def test_refuses_to_overwrite_then_forces(tmp_path, capsys):
    target = tmp_path / "x.mcap"
    target.write_bytes(b"keep")
    code, _, err = run(capsys, "-q", "simulate", "-o", str(target), "--circles", "1")
    assert code == 1 and err.startswith("error: ") and "exists" in err and "--force" in err
    assert target.read_bytes() == b"keep"
    code, _, err = run(capsys, "-q", "simulate", "-o", str(target), "--circles", "1",
                       "--scenario", "none", "--force")
    assert code == 0, err
    assert target.read_bytes().startswith(b"\x89MCAP0\r\n")


def test_force_replaces_a_rosbag2_directory(tmp_path, capsys):
    bag = tmp_path / "bag"
    for _ in range(2):
        code, _, err = run(capsys, "-q", "simulate", "-o", str(bag), "--format", "rosbag2-mcap",
                           "--circles", "1", "--scenario", "none", "--force")
        assert code == 0, err
    assert any(bag.glob("*.mcap"))


@pytest.mark.parametrize("args, code, message", [
    (("--scenario", "windy"), 1, "error: unknown scenario 'windy'; known: none, noise-only, paper"),
    (("--scenario", "missing.toml"), 1, "error: scenario file missing.toml does not exist"),
    (("--format", "zip"), 2, "Invalid value for '--format'"),
    (("--circles", "0"), 2, "Invalid value for '--circles'"),
    (("--seed", "-1"), 2, "Invalid value for '--seed'"),
    (("--radius", "0.7"), 1, "error: rig: pendulum_length_m (0.59) must exceed radius_m (0.7)"),
    (("--corrections", "nope.json"), 1, "error: "),
])
def test_bad_input_gives_one_line(tmp_path, capsys, monkeypatch, args, code, message):
    monkeypatch.chdir(tmp_path)
    got, _, err = run(capsys, "-q", "simulate", "-o", "x.mcap", *args)
    assert got == code
    assert message in err
    if code == 1:
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert not Path("x.mcap").exists()


def test_mismatched_corrections_rate(tmp_path, capsys):
    corr = Corrections.zero(1, 3.0, INPUT_NAMES)
    files.write_corrections(tmp_path / "c.json", corr)
    code, _, err = run(capsys, "-q", "simulate", "-o", str(tmp_path / "x.mcap"),
                       "--corrections", str(tmp_path / "c.json"), "--circles", "1")
    assert code == 1 and "omega" in err and not (tmp_path / "x.mcap").exists()


def test_crash_is_one_line(tmp_path, capsys):
    toml = tmp_path / "storm.toml"
    toml.write_text("[rate_lag]\ntime_constant_s = 0.1\n", encoding="utf-8")
    code, _, err = run(capsys, "-q", "simulate", "-o", str(tmp_path / "x.mcap"), "--scenario",
                       str(toml))
    assert code == 1 and err.startswith("error: pendulum fell at t=")
    assert not (tmp_path / "x.mcap").exists()


def test_infer_format():
    assert infer_format("a.bag") == "rosbag1" and infer_format("a.BAG") == "rosbag1"
    assert infer_format("a.mcap") == "mcap" and infer_format("dir") == "mcap"


def test_console_script_runs():
    res = subprocess.run([sys.executable, "-m", "ilctool", "simulate", "--help"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and "Fly the simulated quadrocopter" in res.stdout


def test_the_workflow_reports_progress_and_checks_its_request(tmp_path):
    """simulate_to_file (what the command calls): the progress bar gets the flight's control
    periods and every step; a bad request is refused before anything is written."""
    from contextlib import contextmanager

    from ilctool.sim.rig.run import control_periods
    from ilctool.workflows.simulate import flight_config
    from ilctool.workflows.simulate_files import SimulateRequest, simulate_to_file

    seen: list[tuple[str, int]] = []
    steps: list[int] = []

    @contextmanager
    def bar(label, length):
        seen.append((label, length))
        yield steps.append

    done = simulate_to_file(SimulateRequest(output=tmp_path / "f.mcap", scenario="none",
                                            circles=1.0, seed=2), progress_bar=bar)
    total = control_periods(flight_config(scenario="none", circles=1.0))
    assert seen == [(f"flying 1 circle of scenario 'none' (seed 2) into {tmp_path / 'f.mcap'}",
                     total)]
    assert sum(steps) == total
    assert done.kind == "rig" and done.fmt == "mcap" and done.log == tmp_path / "f.mcap"
    with pytest.raises(ValueError, match="vehicle must be one of rig, quad"):
        SimulateRequest(output=tmp_path / "g.mcap", vehicle="boat")
    with pytest.raises(ValueError, match="fmt must be one of"):
        SimulateRequest(output=tmp_path / "g.mcap", fmt="csv")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.mcap"]
