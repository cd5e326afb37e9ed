"""``ilctool transfer`` through the real entry point: the file it writes is one ``export`` and
``update --previous`` take (the next update flies on the bundled quad), refusals are one line."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from ilctool.io import files
from tests.transfer_helpers import figure8, learned_corrections, model_with

ORDER = 2


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ilctool", *args], capture_output=True,
                          text=True, timeout=180)


@pytest.fixture
def learned(tmp_path):
    D = np.zeros((ORDER + 1, 3), dtype=complex)
    D[1, 0] = 0.01 - 0.02j
    D[2, 1] = 0.005j
    a = learned_corrections(tmp_path / "slow.json", figure8(12.0), D)
    b = learned_corrections(tmp_path / "medium.json", figure8(9.0), 1.5 * D)
    files.write_model(tmp_path / "model.json", model_with([0.4, 1.5]))
    return tmp_path, a, b


def test_transfer_then_export_then_update_previous(learned):
    from ilctool.workflows.quad import fly_quad, load_setpoints, quad_config

    d, a, b = learned
    out = d / "fast.json"
    res = run("transfer", str(a), str(b), "--model", str(d / "model.json"), "--timescale",
              "0.6", "-o", str(out))
    assert res.returncode == 0, res.stderr
    assert "disturbance degree 1 over 2 speed(s)" in res.stdout
    # 7.2 s: 20 % above the learned speeds, said on stderr and in the file
    warnings = [line for line in res.stderr.splitlines() if line]
    assert warnings and all(line.startswith("warning: ") for line in warnings)
    assert any("above the learned speeds" in line for line in warnings)
    doc = files.read_corrections(out)
    assert doc.provenance["warnings"] and doc.iteration == 0
    res = run("export", str(out), "--format", "setpoints", "-o", str(d / "fast.csv"))
    assert res.returncode == 0, res.stderr
    # fly the exported table on the bundled quad and learn from that flight
    table, sha = load_setpoints(d / "fast.csv")
    assert table.period_s == pytest.approx(7.2, rel=1e-6)
    fly_quad(quad_config(table, laps=3, scenario="none", setpoints_sha256=sha),
             d / "flight.mcap")
    res = run("update", str(d / "flight.mcap"), "--model", str(d / "model.json"), "--previous",
              str(out), "--order", str(ORDER), "--gamma", "auto", "--settle", "1", "--circles", "2",
              "-o", str(d / "corr1.json"))
    assert res.returncode == 0, res.stderr
    nxt = files.read_corrections(d / "corr1.json")
    assert nxt.iteration == 1 and nxt.filter is not None
    assert nxt.provenance["previous"]["sha256"] == files.sha256_file(out)


def test_fleet_prior_and_its_refusals(learned):
    d, a, _ = learned
    D = np.zeros((ORDER + 1, 3), dtype=complex)
    D[1, 0] = 0.012
    c = learned_corrections(d / "cf2.json", figure8(12.0), D)
    res = run("transfer", str(a), str(c), "--fleet", "--model", str(d / "model.json"), "-o",
              str(d / "prior.json"))
    assert res.returncode == 0, res.stderr
    assert "fleet prior of 2 vehicles" in res.stdout
    assert files.read_corrections(d / "prior.json").filter is not None
    res = run("transfer", str(a), str(c), "--fleet", "--speed", "1", "-o", str(d / "p.json"))
    assert res.returncode == 1 and res.stderr.startswith("error: --fleet")
    assert not (d / "p.json").exists()


@pytest.mark.parametrize("case", ["nominal", "no-response", "no-model", "missing"])
def test_refusals_are_one_line(learned, case):
    d, a, _ = learned
    model = d / "model.json"
    corrs = [str(a)]
    if case == "nominal":
        circle = figure8(9.0)
        circle = type(circle)(9.0, circle.a0, np.array([[1.0, 0, 0], [0, 0, 0]]),
                              np.array([[0, 1.0, 0], [0, 0, 0]]))
        corrs.append(str(learned_corrections(d / "circle.json", circle,
                                             np.zeros((ORDER + 1, 3), dtype=complex))))
    if case == "no-response":
        model = d / "bare.json"
        files.write_model(model, model_with([0.4], reference_fit=False))
    args = ["transfer", *corrs, "--speed", "1.0", "-o", str(d / "out.json")]
    if case == "missing":
        args[1] = str(d / "nothere.json")
    if case != "no-model":
        args += ["--model", str(model)]
    res = run(*args)
    assert res.returncode == 1, res.stdout
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    expected = {"nominal": "circle.json: its nominal path differs",
                "no-response": "bare.json: no frequency response",
                "no-model": "--model is required", "missing": "nothere.json: no such file"}
    assert expected[case] in lines[0]
    assert not (d / "out.json").exists()
