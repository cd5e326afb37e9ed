"""fit, inspect, identify and update with --nominal TRAJ.csv on the real one-pass logs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main

DATA = Path(__file__).resolve().parents[1] / "data" / "crazyswarm2"
FIGURE8 = str(DATA / "figure8.csv")
pytestmark = pytest.mark.skipif(not (DATA / "log201").exists(), reason="crazyswarm2 data absent")
ONE_PASS = ["--preset", "crazyflie", "--nominal", FIGURE8, "--relative"]


@pytest.fixture
def run(capsys: pytest.CaptureFixture[str]):  # noqa: ANN201
    """``run(args) -> (exit code, stdout, or the stderr of a refusal)``, through the command
    line's error boundary (:func:`ilctool.cli.main.main`)."""
    def call(args: list[str]) -> tuple[int, str]:
        with pytest.raises(SystemExit) as info:
            main(args)
        out = capsys.readouterr()
        code = int(info.value.code or 0)
        return code, (out.out if code == 0 else out.err)

    return call


def test_fit_and_inspect_a_pass(run, tmp_path: Path) -> None:  # noqa: ANN001
    out = tmp_path / "fit.json"
    code, text = run(["fit", str(DATA / "log201"), *ONE_PASS, "--timescale", "2", "--order",
                       "3", "-o", str(out)])
    assert code == 0, text
    assert "1 pass(es) of figure8.csv" in text and "newey-west" in text.lower()
    doc = json.loads(out.read_text())
    assert doc["phase"]["kind"] == "nominal" and doc["outputs"] == ["x", "y", "z"]
    code, text = run(["inspect", str(DATA / "log201"), *ONE_PASS, "--timescale", "2",
                       "--json"])
    assert code == 0, text
    (found,) = json.loads(text)["nominal"]["passes"]
    assert found["t_start_s"] == pytest.approx(doc["phase"]["passes"][0]["t_start_s"])


@pytest.mark.parametrize("log, timescale, message", [
    ("log202", "2", "shorter than one pass"),  # a 9.2 s log cannot hold 14.6 s
    ("log201", "1", "no pass of the trajectory"),  # flown at 2: no match at 1
])
def test_fit_refusals_are_one_line(run, tmp_path: Path,  # noqa: ANN001
                                   log: str, timescale: str,
                                   message: str) -> None:
    out = tmp_path / "fit.json"
    code, text = run(["fit", str(DATA / log), *ONE_PASS, "--timescale", timescale, "-o",
                       str(out)])
    assert code == 1 and message in text and text.count("\n") == 1, text
    assert not out.exists()


def test_timescale_without_a_trajectory_or_not_positive_is_refused(  # noqa: ANN201
        run, tmp_path: Path):  # noqa: ANN001
    code, text = run(["fit", str(DATA / "log201"), "--preset", "crazyflie", "--timescale",
                      "2", "-o", str(tmp_path / "f.json")])
    assert code == 2 and "--nominal TRAJ.csv" in text
    code, text = run(["fit", str(DATA / "log201"), *ONE_PASS, "--timescale", "0", "-o",
                      str(tmp_path / "f.json")])
    assert code == 2 and "--timescale" in text and not (tmp_path / "f.json").exists()
    code, text = run(["fit", str(DATA / "log201"), *ONE_PASS, "--timescale", "2",
                      "--circles", "2", "-o", str(tmp_path / "f.json")])
    assert code == 2 and "--circles is not used by ilctool fit --nominal" in text


def test_identify_then_update_twice(run, tmp_path: Path) -> None:  # noqa: ANN001
    from ilctool.io.files import read_corrections, read_fit, read_model
    from ilctool.workflows.setpoint_model import model_at

    model = tmp_path / "model.json"
    code, text = run(["identify", "--method", "reference", f"{DATA / 'log182'}=2",
                      f"{DATA / 'log201'}=2", f"{DATA / 'log202'}=1", *ONE_PASS,
                      "--harmonics", "6", "-o", str(model)])
    assert code == 0, text
    corr1 = tmp_path / "corr1.json"
    code, text = run(["update", str(DATA / "log201"), *ONE_PASS, "--timescale", "2",
                       "--model", str(model), "--order", "3", "--gamma", "1", "-o",
                       str(corr1)])
    assert code == 0, text
    assert "error against the nominal path" in text and "over the pass" in text
    c1 = read_corrections(corr1)
    assert c1.iteration == 1 and c1.nominal["trajectory"]["timescale"] == 2.0
    # the corrections file as --nominal of fit: the passes of the trajectory it shapes
    code, text = run(["fit", str(DATA / "log201"), "--preset", "crazyflie", "--nominal",
                      str(corr1), "--order", "2", "-o", str(tmp_path / "fit_c1.json")])
    assert code == 0 and "1 pass(es) of corr1.json" in text, text
    code, text = run(["update", str(DATA / "log201"), "--preset", "crazyflie", "--nominal",
                      str(corr1), "--model", str(model), "-o", str(tmp_path / "no.json")])
    assert code == 2 and "--previous" in text
    # the next flight at the same timescale (log182 flew the nominal, not corr1: the update
    # runs all the same, and the monitor says the error did not shrink as predicted)
    corr2, fit2 = tmp_path / "corr2.json", tmp_path / "fit2.json"
    code, text = run(["update", str(DATA / "log182"), *ONE_PASS, "--timescale", "2",
                       "--max-gap", "2", "--model", str(model), "--order", "3",
                       "--previous", str(corr1), "--gamma", "0.5", "--save-fit", str(fit2),
                       "-o", str(corr2)])
    assert code == 0, text
    c2, fit = read_corrections(corr2), read_fit(fit2)
    assert c2.iteration == 2 and c2.provenance["previous"]["file"] == "corr1.json"
    # the pinv law by hand: c2_k = c1_k - gamma pinv(J_k) e_k, J_k of the model at the pass
    h = model_at(read_model(model), fit.omega, 3)
    for k in range(1, 4):
        e = np.concatenate([fit.a[k - 1], fit.b[k - 1]])
        c = np.concatenate([c1.s[k - 1], c1.r[k - 1]])  # J_k maps [s_k; r_k] -> [a_k; b_k]
        want = c - 0.5 * np.linalg.pinv(h.J[k - 1]) @ e
        np.testing.assert_allclose(np.concatenate([c2.s[k - 1], c2.r[k - 1]]), want,
                                   atol=1e-12)
    assert np.all(c2.r0 == c1.r0)  # relative: the constant is not learned
    # corrections of timescale 2 do not go with a flight at timescale 1
    code, text = run(["update", str(DATA / "log202"), *ONE_PASS, "--timescale", "1",
                       "--model", str(model), "--order", "3", "--previous", str(corr1),
                       "-o", str(tmp_path / "corr3.json")])
    assert code == 1 and "timescale" in text and not (tmp_path / "corr3.json").exists()


def test_batch_fit_of_passes_and_predict(run, tmp_path: Path) -> None:  # noqa: ANN001
    out = tmp_path / "fits"
    code, text = run(["-q", "batch", "fit", str(DATA / "log201"), *ONE_PASS, "--timescale",
                      "2", "--order", "2", "--workers", "0", "--out", str(out)])
    assert code == 0, text
    doc = json.loads((out / "log201.fit.json").read_text())
    assert doc["phase"]["kind"] == "nominal" and doc["order"] == 2
    code, text = run(["-q", "batch", "fit", str(DATA / "log201"), *ONE_PASS, "--timescale",
                      "2", "--order", "2", "--workers", "0", "--out", str(out)])
    assert code == 0 and ",skipped," in (out / "summary.csv").read_text()  # up to date
    # a trajectory as the path predict evaluates a model on
    model = tmp_path / "model.json"
    assert run(["identify", "--method", "reference", str(DATA / "log201"), *ONE_PASS,
                "--timescale", "2", "--harmonics", "4", "-o", str(model)])[0] == 0
    code, text = run(["predict", "--model", str(model), FIGURE8, "--timescale", "2"])
    assert code == 0 and "period 14.57 s" in text, text
    # batch update learns from each log's pass as ilctool update LOG --nominal does
    code, text = run(["-q", "batch", "update", str(DATA / "log201"), *ONE_PASS, "--timescale",
                      "2", "--model", str(model), "--order", "2", "--workers", "0", "--out",
                      str(tmp_path / "iter1")])
    assert code == 0, text
    single = tmp_path / "single.json"
    assert run(["update", str(DATA / "log201"), *ONE_PASS, "--timescale", "2", "--model",
                str(model), "--order", "2", "-o", str(single)])[0] == 0
    batch = json.loads((tmp_path / "iter1" / "log201.corrections.json").read_text())
    assert batch["nominal"] == json.loads(single.read_text())["nominal"]
    assert batch["r"] == json.loads(single.read_text())["r"]
