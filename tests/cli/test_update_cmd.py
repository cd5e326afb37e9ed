"""``ilctool update`` end to end through the real entry point."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from ilctool.core.harmonic import harmonic_matrices
from ilctool.io import files
from tests.core.conftest import random_model
from tests.io.test_files import make_fit


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ilctool", *args], capture_output=True,
                          text=True, timeout=120)


@pytest.fixture
def setup(tmp_path):
    model = random_model(np.random.default_rng(5), 5, 2, 3, omega=4.1)
    fit = make_fit(model, order=1, seed=6)
    files.write_model(tmp_path / "model.json", model)
    files.write_fit(tmp_path / "fit.json", fit)
    return tmp_path, model, fit


def test_update_writes_minus_gamma_pinv_j_e(setup):
    d, model, fit = setup
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
              "--gamma", "0.5", "-o", str(d / "corr.json"))
    assert res.returncode == 0, res.stderr
    assert "harmonic" in res.stdout and "predicted" in res.stdout
    corr = files.read_corrections(d / "corr.json")
    J0, J1 = harmonic_matrices(model, 1)
    np.testing.assert_allclose(corr.r0, -0.5 * np.linalg.pinv(J0, rcond=1e-6) @ fit.a0)
    np.testing.assert_allclose(np.r_[corr.s[0], corr.r[0]],
                               -0.5 * np.linalg.pinv(J1, rcond=1e-6) @ np.r_[fit.a[0], fit.b[0]])
    assert corr.iteration == 1
    prov = json.loads((d / "corr.json").read_text())["provenance"]
    assert prov["fit"]["sha256"] == files.sha256_file(d / "fit.json")
    # second iteration from the first
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
              "--previous", str(d / "corr.json"), "-o", str(d / "corr2.json"))
    assert res.returncode == 0, res.stderr
    assert files.read_corrections(d / "corr2.json").iteration == 2


def test_update_refuses_overwrite(setup):
    d, *_ = setup
    (d / "corr.json").write_text("keep")
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
              "-o", str(d / "corr.json"))
    assert res.returncode == 1
    assert "already exists" in res.stderr and "Traceback" not in res.stderr
    assert (d / "corr.json").read_text() == "keep"


@pytest.mark.parametrize("break_file, message", [
    ("missing_key", "not a valid fit file"),
    ("wrong_shape", "a has shape"),
    ("wrong_tag", "format tag"),
    ("nan", "NaN"),
])
def test_bad_fit_files_give_one_line(setup, break_file, message):
    d, *_ = setup
    doc = json.loads((d / "fit.json").read_text())
    if break_file == "missing_key":
        doc.pop("a0")
    elif break_file == "wrong_shape":
        doc["a"] = [[1.0, 2.0]]
    elif break_file == "wrong_tag":
        doc["format"] = "ilctool.model/1"
    text = json.dumps(doc)
    if break_file == "nan":
        text = text.replace('"omega": ', '"omega": NaN, "x": ', 1)
    (d / "bad.json").write_text(text)
    res = run("update", "--fit", str(d / "bad.json"), "--model", str(d / "model.json"),
              "-o", str(d / "out.json"))
    assert res.returncode == 1, res.stdout
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0] and "bad.json" in lines[0], res.stderr
    assert not (d / "out.json").exists()


def test_mismatched_files(setup, tmp_path):
    d, model, fit = setup
    other = random_model(np.random.default_rng(1), 5, 2, 3, omega=2.0)
    files.write_model(d / "other.json", other)
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "other.json"),
              "-o", str(d / "out.json"))
    assert res.returncode == 1 and "omega" in res.stderr
    assert not (d / "out.json").exists()


def test_usage_error_exit_2(setup):
    d, *_ = setup
    res = run("update", "--fit", str(d / "fit.json"))
    assert res.returncode == 2 and "--model" in res.stderr


def test_verbose_shows_traceback(setup):
    d, *_ = setup
    res = run("-v", "update", "--fit", str(d / "nope.json"), "--model", str(d / "model.json"),
              "-o", str(d / "o.json"))
    assert res.returncode != 0 and "Traceback" in res.stderr


def test_cvxpy_with_bound_and_ros2_export(setup):
    d, model, fit = setup
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
              "--method", "cvxpy", "--bound", "v0=0.05", "--export", "ros2-params",
              "--limit", "v0=1", "-o", str(d / "corr.json"))
    assert res.returncode == 0, res.stderr
    corr = files.read_corrections(d / "corr.json")
    assert corr.method == "cvxpy" and "bound:v0" in corr.constraints["active"]
    yaml_text = (d / "corr.yaml").read_text()
    assert "ros__parameters:" in yaml_text
    line = next(ln for ln in yaml_text.splitlines() if ln.strip().startswith("v0:"))
    coeffs = [float(x) for x in line.split("[")[1].rstrip("]").split(",")]
    assert coeffs == [corr.r0[0], corr.r[0, 0], corr.s[0, 0]]


def test_existing_export_refused_before_any_write(setup):
    d, *_ = setup
    (d / "corr.yaml").write_text("keep")
    args = ("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
            "--export", "ros2-params")
    res = run(*args, "-o", str(d / "corr.json"))
    assert res.returncode == 1 and "corr.yaml: already exists" in res.stderr
    assert not (d / "corr.json").exists() and (d / "corr.yaml").read_text() == "keep"
    res = run(*args, "-o", str(d / "c.yaml"))
    assert res.returncode == 1 and "would overwrite the corrections" in res.stderr
    assert not (d / "c.yaml").exists()


def test_hard_limit_refuses_and_writes_nothing(setup):
    d, *_ = setup
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
              "--gamma", "1", "--limit", "v0=0.0001", "-o", str(d / "corr.json"))
    assert res.returncode == 1 and "hard limits" in res.stderr
    assert not (d / "corr.json").exists()


def test_bad_name_value_option(setup):
    d, *_ = setup
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
              "--method", "cvxpy", "--bound", "thrust=1", "-o", str(d / "corr.json"))
    assert res.returncode == 2 and "v0" in res.stderr


def test_update_directly_from_a_log(tmp_path):
    """fit + update in one step on a simulator log equals fit, then update."""
    from ilctool.io.writers import write_log
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, controller_model, simulate

    log = tmp_path / "f.mcap"
    write_log(log, to_recording(simulate(SimConfig(circles=5))))
    from ilctool.rig.parameters import RigParameters

    files.write_model(tmp_path / "m.json", controller_model(RigParameters()))
    one = run("update", str(log), "--model", str(tmp_path / "m.json"), "--save-fit",
              str(tmp_path / "fit.json"), "-o", str(tmp_path / "c1.json"))
    assert one.returncode == 0, one.stderr
    two = run("update", "--fit", str(tmp_path / "fit.json"), "--model", str(tmp_path / "m.json"),
              "-o", str(tmp_path / "c2.json"))
    assert two.returncode == 0, two.stderr
    c1 = files.read_corrections(tmp_path / "c1.json")
    c2 = files.read_corrections(tmp_path / "c2.json")
    np.testing.assert_array_equal(c1.r, c2.r)
    np.testing.assert_array_equal(c1.r0, c2.r0)
    assert c1.provenance["fit"]["kind"] == "log"
    both = run("update", str(log), "--fit", str(tmp_path / "fit.json"), "--model",
               str(tmp_path / "m.json"), "-o", str(tmp_path / "c3.json"))
    assert both.returncode == 2 and "either LOG or --fit" in both.stderr


def test_reference_model_convergence_report(setup):
    d, model, fit = setup
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
              "--reference-model", str(d / "model.json"), "-o", str(d / "c.json"))
    assert res.returncode == 0, res.stderr
    # J_ref = J_model, tall (3 outputs, 2 inputs): eigenvalues 1 - gamma and 1 (Eq. 35)
    assert "k=0 1.000, k=1 1.000 (leaves the error outside the range" in res.stdout
    square = random_model(np.random.default_rng(12), 5, 3, 3, omega=4.1)
    files.write_model(d / "square.json", square)
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "square.json"),
              "--reference-model", str(d / "square.json"), "-o", str(d / "c1.json"))
    assert res.returncode == 0, res.stderr
    # square, invertible: every eigenvalue is 1 - gamma (Eq. 28)
    assert "k=0 0.700, k=1 0.700 (converges" in res.stdout
    other = random_model(np.random.default_rng(11), 5, 2, 3, omega=2.0)
    files.write_model(d / "other.json", other)
    res = run("update", "--fit", str(d / "fit.json"), "--model", str(d / "model.json"),
              "--reference-model", str(d / "other.json"), "-o", str(d / "c2.json"))
    assert res.returncode == 1 and "reference model" in res.stderr
    assert not (d / "c2.json").exists(), "no output on a failed update"
