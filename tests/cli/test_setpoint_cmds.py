"""The user's loop on a flight stack through the real entry point: identify --method reference,
update LOG (setpoint offsets), export, predict; mismatches are one-line errors."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from ilctool.io.setpoints import read_setpoints
from ilctool.workflows.quad import fly_quad, load_setpoints, path_source, quad_config


def run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ilctool", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def test_user_loop_and_errors(tmp_path: Path) -> None:
    fly_quad(quad_config(path_source("circle"), laps=4, scenario="default"), tmp_path / "f0.mcap")
    r = run("identify", "--method", "reference", "f0.mcap", "--frame", "inertial", "--settle",
            "1", "-o", "model.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "   x   1" in r.stdout and "   y   1" in r.stdout
    r = run("update", "f0.mcap", "--model", "model.json", "--frame", "inertial", "--settle", "1",
            "-o", "corr1.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "error against the nominal path" in r.stdout
    for args in (("--format", "setpoints", "-o", "path1.csv"),
                 ("--format", "setpoints", "--nominal", "-o", "nominal.csv"),
                 ("--format", "crazyflie", "-o", "cf1.csv")):
        r = run("export", "corr1.json", *args, cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    shaped, nominal = read_setpoints(tmp_path / "path1.csv"), read_setpoints(tmp_path /
                                                                             "nominal.csv")
    offset = np.max(np.abs(shaped.position - nominal.position))
    assert 0.01 < offset < 0.2  # the correction moved the path, by centimetres
    table, sha = load_setpoints(tmp_path / "path1.csv")
    fly_quad(quad_config(table, laps=4, scenario="default", seed=1, iteration=1,
                         setpoints_sha256=sha), tmp_path / "f1.mcap")
    r = run("update", "f1.mcap", "--model", "model.json", "--previous", "corr1.json",
            "--settle", "1", "-o", "corr2.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = run("predict", "--model", "model.json", "f0.mcap", "--settle", "1", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    pred = [float(v) for v in r.stdout.splitlines()[2].split()[1:]]
    meas = [float(v) for v in r.stdout.splitlines()[3].split()[1:]]
    assert abs(pred[3] - meas[3]) < 0.1 * meas[3]  # along-track, the model's own flight
    # one-line errors, nothing written
    r = run("update", "f1.mcap", "--model", "model.json", "--previous", "corr1.json",
            "--settle", "1", "--limit", "x=0.01", "-o", "bad.json", cwd=tmp_path)
    assert r.returncode == 1 and r.stderr.startswith("error:") and "limit" in r.stderr
    r = run("update", "f1.mcap", "--model", "model.json", "--previous", "corr1.json",
            "--order", "2", "--settle", "1", "-o", "bad.json", cwd=tmp_path)
    assert r.returncode == 1 and "order" in r.stderr and len(r.stderr.splitlines()) == 1
    r = run("model", "-o", "rig.json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    r = run("update", "f1.mcap", "--model", "rig.json", "--previous", "corr1.json",
            "-o", "bad.json", cwd=tmp_path)
    assert r.returncode == 1 and r.stderr.startswith("error:")
    assert not (tmp_path / "bad.json").exists()
