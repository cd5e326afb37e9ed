"""The noise-aware law and the monitor on setpoint offsets, through the real entry point on
bundled-quad logs: ``simulate --vehicle quad`` -> ``identify --method reference`` -> ``update
--gamma auto`` -> ``export`` -> fly the table; a wrong model caught and rolled back."""

from __future__ import annotations

import contextlib
import io
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.io.files import read_corrections
from ilctool.io.setpoints import read_setpoints

RMS = re.compile(r"error against the nominal path: rms ([0-9.e-]+) m")


def run(capsys, *args: str | Path) -> tuple[int, str, str]:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main([str(a) for a in args])
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def ok(capsys, *args: str | Path) -> str:  # noqa: ANN001
    code, out, err = run(capsys, *args)
    assert code == 0, err
    return out


def rms_of(text: str) -> float:
    m = RMS.search(text)
    assert m, text
    return float(m.group(1))


def fly(capsys, corr: Path, seed: int, d: Path, name: str) -> Path:  # noqa: ANN001
    """Export ``corr`` as a setpoint table and fly it on the quad (as a user would)."""
    ok(capsys, "export", corr, "--format", "setpoints", "-o", d / f"{name}.csv")
    ok(capsys, "simulate", "--vehicle", "quad", "--setpoints", d / f"{name}.csv", "--seed",
       str(seed), "-o", d / f"{name}.mcap")
    return d / f"{name}.mcap"


def update(capsys, log: Path, model: Path, out: Path, *extra: str | Path) -> str:  # noqa: ANN001
    return ok(capsys, "update", log, "--model", model, "--settle", "1", "-o", out, *extra)


def coefficients(path: Path) -> np.ndarray:
    c = read_corrections(path)
    return np.concatenate([np.ravel(c.r0), np.ravel(c.r), np.ravel(c.s)])


@pytest.fixture(scope="module")
def flight0(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Flight 0 on the nominal circle (1 m at 1 m/s, scenario default) and the model
    identified from it alone."""
    d = tmp_path_factory.mktemp("quad")
    for args in (("simulate", "--vehicle", "quad", "--path", "circle", "-o", d / "f0.mcap"),
                 ("identify", "--method", "reference", d / "f0.mcap", "--settle", "1", "-o",
                  d / "model.json")):
        with pytest.raises(SystemExit) as exc:
            main([str(a) for a in args])
        assert not exc.value.code
    return d / "f0.mcap", d / "model.json"


@pytest.fixture(scope="module")
def auto_loop(flight0: tuple[Path, Path], tmp_path_factory: pytest.TempPathFactory
              ) -> tuple[Path, list[float], list[str]]:
    """Three iterations of ``update --gamma auto`` -> export -> fly from flight 0 (a1..a4),
    and ``update --gamma 1`` on flight 0 (g1): the directory, RMS per flight, outputs."""
    d = tmp_path_factory.mktemp("auto")
    f0, model = flight0
    outs: list[str] = []

    def cli(*args: str | Path) -> str:  # capsys is function-scoped: capture by hand
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf), pytest.raises(SystemExit) as exc:
            main([str(a) for a in args])
        assert not exc.value.code, buf.getvalue()
        return buf.getvalue()

    cli("update", f0, "--model", model, "--settle", "1", "-o", d / "g1.json", "--gamma", "1")
    outs.append(cli("update", f0, "--model", model, "--settle", "1", "-o", d / "a1.json",
                    "--gamma", "auto"))
    for i in range(1, 4):
        cli("export", d / f"a{i}.json", "--format", "setpoints", "-o", d / f"f{i}.csv")
        cli("simulate", "--vehicle", "quad", "--setpoints", d / f"f{i}.csv", "--seed", str(i),
            "-o", d / f"f{i}.mcap")
        outs.append(cli("update", d / f"f{i}.mcap", "--model", model, "--settle", "1",
                        "--previous", d / f"a{i}.json", "--gamma", "auto",
                        "-o", d / f"a{i + 1}.json"))
    return d, [rms_of(o) for o in outs], outs


def test_auto_first_step_is_gamma_one_then_error_falls(
        auto_loop: tuple[Path, list[float], list[str]]) -> None:
    d, rms, outs = auto_loop
    assert "law kalman" in outs[0]
    # no prior yet: the Kalman step is the gamma = 1 step
    np.testing.assert_allclose(coefficients(d / "a1.json"), coefficients(d / "g1.json"),
                               rtol=0, atol=1e-12)
    a1 = read_corrections(d / "a1.json")
    assert a1.filter is not None and a1.nominal and a1.frame == "inertial"
    assert a1.constraints["law"] == "kalman" and a1.monitor["verdict"] == "unchecked"
    for out in outs[1:]:
        assert "monitor: " in out and "diverged" not in out
    assert rms[1] < rms[0] / 10 and max(rms[1:]) < rms[0] / 8, rms  # 13.7 cm -> < 1.5 cm


def test_auto_is_reproducible_settles_and_keeps_the_limit(
        capsys, auto_loop: tuple[Path, list[float], list[str]],  # noqa: ANN001
        flight0: tuple[Path, Path]) -> None:
    d, _, _ = auto_loop
    model = flight0[1]
    # stateless and reproducible: the same files give the same corrections file
    update(capsys, d / "f3.mcap", model, d / "again.json", "--previous", d / "a3.json",
           "--gamma", "auto")
    assert json.loads((d / "again.json").read_text()) == json.loads((d / "a4.json").read_text())
    # settled: the filtered step is smaller than gamma = 1's on the same measurement
    update(capsys, d / "f3.mcap", model, d / "g4.json", "--previous", d / "a3.json",
           "--gamma", "1")
    before = coefficients(d / "a3.json")
    assert (np.linalg.norm(coefficients(d / "a4.json") - before)
            < np.linalg.norm(coefficients(d / "g4.json") - before))
    # --limit still holds with the Kalman law: refused in one line, nothing written
    code, _, err = run(capsys, "update", d / "f3.mcap", "--model", model, "--settle", "1",
                       "--previous", d / "a3.json", "--gamma", "auto", "--limit", "x=0.01",
                       "-o", d / "bad.json")
    assert code == 1 and err.startswith("error:") and "limit" in err
    assert len(err.strip().splitlines()) == 1 and not (d / "bad.json").exists()


def wrong_model(model: Path, out: Path) -> Path:
    """The identified model with 1.2 s of extra delay on every axis: J_1 turned by about 70
    degrees at 1 rad/s, which makes the gamma = 1 step grow the error (|1 - e^{-j 70}| = 1.15;
    a halved step contracts, |1 - 0.5 e^{-j 70}| = 0.95)."""
    doc = json.loads(model.read_text())
    for axis in "xyz":
        doc["parameters"]["reference_fit"][axis]["delay_s"] = 1.2
    out.write_text(json.dumps(doc))
    return out


def test_wrong_model_is_caught_and_rolled_back(capsys, tmp_path: Path,  # noqa: ANN001
                                               flight0: tuple[Path, Path]) -> None:
    f0, model = flight0
    shutil.copy(f0, tmp_path / "f0.mcap")
    wrong = wrong_model(model, tmp_path / "wrong.json")
    law = ("--gamma", "auto", "--on-divergence", "rollback")
    rms = [rms_of(update(capsys, tmp_path / "f0.mcap", wrong, tmp_path / "w1.json", *law))]
    # the error grows; the monitor says so within two flights (the first one's chi-square is
    # near the threshold: the wide prior after a large step covers part of the growth)
    for i in (1, 2):
        log = fly(capsys, tmp_path / f"w{i}.json", i, tmp_path, f"f{i}")
        code, out, err = run(capsys, "update", log, "--model", wrong, "--settle", "1",
                             "--previous", tmp_path / f"w{i}.json", *law,
                             "-o", tmp_path / f"w{i + 1}.json")
        assert code == 0, err
        rms.append(rms_of(out))
        assert rms[-1] > 1.1 * rms[-2]  # the wrong model made the error grow
        if "monitor: diverged" in out:
            break
    assert "action rollback" in out, rms
    assert "rolled back" in err and "rollback to the best corrections so far" in out
    back = tmp_path / f"w{i + 1}.json"
    rolled = read_corrections(back)
    assert rolled.monitor["action"] == "rollback" and rolled.filter is not None
    assert rolled.filter.step_scale == 0.5
    assert not np.any(coefficients(back))  # the best so far: flight 0's
    assert rolled.nominal == read_corrections(tmp_path / "w1.json").nominal
    # --history DIR finds the same best corrections
    update(capsys, tmp_path / f"f{i}.mcap", wrong, tmp_path / "h.json", "--previous",
           tmp_path / f"w{i}.json", *law, "--history", tmp_path)
    np.testing.assert_array_equal(coefficients(tmp_path / "h.json"), 0.0)
    # the rolled-back table is the nominal path, and flying it is not worse than the best
    ok(capsys, "export", back, "--format", "setpoints", "--nominal", "-o",
       tmp_path / "nominal.csv")
    again = fly(capsys, back, i + 1, tmp_path, "again")
    np.testing.assert_allclose(read_setpoints(tmp_path / "again.csv").position,
                               read_setpoints(tmp_path / "nominal.csv").position, atol=1e-12)
    out = update(capsys, again, wrong, tmp_path / "next.json", "--previous", back, *law)
    assert rms_of(out) < 1.05 * rms[0] and "action rollback" not in out


def test_mismatched_files_are_one_line_errors(capsys, tmp_path: Path,  # noqa: ANN001
                                              flight0: tuple[Path, Path]) -> None:
    f0, model = flight0
    update(capsys, f0, model, tmp_path / "c1.json", "--gamma", "auto")
    ok(capsys, "model", "-o", tmp_path / "rig.json")
    for extra, what in ((("--order", "2"), "order"), (("--model", tmp_path / "rig.json"), "")):
        args = ["update", f0, "--model", model, "--settle", "1", "--previous",
                tmp_path / "c1.json", "--gamma", "auto", "--on-divergence", "rollback",
                "-o", tmp_path / "bad.json"]
        if extra[0] == "--model":
            args[3] = extra[1]
        else:
            args += list(extra)
        code, _, err = run(capsys, *args)
        assert code == 1 and err.startswith("error:") and what in err, err
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad.json").exists()
    # correction experiments with setpoint offsets: refused in one line, nothing written
    for args in ((f"{f0}={tmp_path / 'c1.json'}",), (f0, "--corrections", tmp_path / "c1.json")):
        code, _, err = run(capsys, "identify", "--method", "experiments", *args, "--settle", "1",
                           "-o", tmp_path / "bad.json")
        assert code == 1 and err.startswith("error: c1.json: setpoint-offset corrections"), err
        assert "--method reference" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "bad.json").exists()
