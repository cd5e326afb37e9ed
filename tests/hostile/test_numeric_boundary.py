"""One numeric boundary: absurd or non-finite values in a file are one line naming the file and
the field, numpy's warnings never reach the terminal, and what we write we can read back.

The command-line cases run capped child processes (:mod:`tests.hostile._run`); the property
test (hypothesis, derandomised) writes random valid fits, corrections and setpoint exports and
reads each back with ilctool's own readers.
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.hostile._run import assert_one_line_error, run_capped


def _edit(src: Path, dst: Path, change) -> Path:  # noqa: ANN001 - a callable on the document
    doc = json.loads(src.read_text())
    change(doc)
    dst.write_text(json.dumps(doc))
    return dst


def _set(path: str, value: object):  # noqa: ANN202
    def change(doc: dict) -> None:
        *keys, last = path.split(".")
        node = doc
        for k in keys:
            node = node[k]
        node[last] = value
    return change


@pytest.fixture(scope="module")
def kalman(tmp_path_factory, valid_dir) -> Path:
    """Corrections of the Kalman law (with a filter state) from the valid fit and model."""
    d = tmp_path_factory.mktemp("k")
    proc = run_capped(["update", "--fit", str(valid_dir / "fit.json"), "--model",
                       str(valid_dir / "model.json"), "--law", "kalman", "-o", "k1.json"], d)
    assert proc.returncode == 0, proc.stderr
    return d / "k1.json"


def _scale_covariance(value: float):  # noqa: ANN202
    def change(doc: dict) -> None:
        cov = doc["filter"]["covariance"]
        doc["filter"]["covariance"] = [(np.eye(len(c)) * value).tolist() for c in cov]
    return change


FIT_CASES = {
    "a0_1e300": (_set("a0", [1e300, 0.0, 0.0]), "a0 holds 1e+300"),
    "iteration_1e300": (_set("source.iteration", 1e300), "source.iteration is 1e+300"),
    "negative_se": (_set("a0_se", [-1.0, 0.001, 0.001]), "a0_se holds -1"),
}


@pytest.mark.parametrize("name", list(FIT_CASES))
def test_an_absurd_fit_is_one_line_naming_the_field(tmp_path, valid_dir, name):
    change, needle = FIT_CASES[name]
    fit = _edit(valid_dir / "fit.json", tmp_path / "bad.json", change)
    proc = run_capped(["update", "--fit", str(fit), "--model", str(valid_dir / "model.json"),
                       "-o", "c.json"], tmp_path)
    assert_one_line_error(proc, "bad.json: ", needle)
    assert not (tmp_path / "c.json").exists()


CORR_CASES = {
    "negative_variance": (lambda d: d["filter"]["covariance"][0][0].__setitem__(0, -1.0),
                          "filter.covariance[0] has a negative variance"),
    "covariance_1e300": (_scale_covariance(1e300), "filter.covariance[0] holds 1e+300"),
    "not_symmetric": (lambda d: d["filter"]["covariance"][1][0].__setitem__(1, 0.5),
                      "filter.covariance[1] is not symmetric"),
    "indefinite": (lambda d: d["filter"].__setitem__("covariance", [
        [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]] + d["filter"]["covariance"][1:]),
        "filter.covariance[0] is not positive semi-definite"),
    "r_1e300": (_set("r", [[1e300] * 4]), "r holds 1e+300"),
    "iteration_float": (_set("iteration", 2.5), "iteration is 2.5"),
}


@pytest.mark.parametrize("name", list(CORR_CASES))
def test_an_absurd_filter_state_is_one_line_not_a_traceback(tmp_path, valid_dir, kalman,
                                                             name):
    change, needle = CORR_CASES[name]
    doc = json.loads(kalman.read_text())
    change(doc)
    (tmp_path / "prev.json").write_text(json.dumps(doc))
    proc = run_capped(["update", "--fit", str(valid_dir / "fit.json"), "--model",
                       str(valid_dir / "model.json"), "--law", "kalman", "--previous",
                       "prev.json", "--force-iteration", "-o", "c.json"], tmp_path)
    assert_one_line_error(proc, "prev.json: ", needle)
    assert "warning" not in proc.stderr.lower()
    assert not (tmp_path / "c.json").exists()


def _offsets_corrections(path: Path, offset: float, period: float = 10.0) -> Path:
    from ilctool.core.paths.nominal import NominalPath
    from ilctool.core.types import Corrections
    from ilctool.io.files import corrections_to_dict, dumps

    nominal = NominalPath(period, np.array([0.0, 0.0, 1.0]), np.array([[0.3, 0.0, 0.0]]),
                          np.array([[0.0, 0.3, 0.0]]))
    corr = Corrections(iteration=1, order=1, omega=2 * math.pi / period,
                       inputs=("x", "y", "z"), r0=np.zeros(3), r=np.zeros((1, 3)),
                       s=np.zeros((1, 3)), gamma=0.3, method="pinv", nominal=nominal.as_dict())
    doc = corrections_to_dict(corr)
    doc["r"] = [[offset] * 3]
    path.write_text(dumps(doc))
    return path


def test_export_refuses_offsets_of_1_7e308_instead_of_writing_inf(tmp_path):
    _offsets_corrections(tmp_path / "corr.json", 1.7e308)
    proc = run_capped(["export", "corr.json", "--format", "setpoints", "-o", "sp.csv"],
                      tmp_path)
    assert_one_line_error(proc, "corr.json: r holds 1.7e+308")
    assert not (tmp_path / "sp.csv").exists()


def test_fit_refuses_an_iteration_topic_out_of_range(tmp_path):
    from dataclasses import replace

    from ilctool.io.writers import write_log
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    rec = to_recording(simulate(SimConfig(scenario="none", circles=2.5)))
    topics = [replace(t, values=np.full_like(t.values, 2_000_000_000))
              if t.topic == "/ilc/iteration" else t for t in rec.topics]
    write_log(tmp_path / "log.mcap", replace(rec, topics=topics))
    proc = run_capped(["fit", "log.mcap", "--settle", "0", "--circles", "all", "-o", "f.json"],
                      tmp_path)
    assert_one_line_error(proc, "log.mcap: ", "iteration 2e+09 is not an iteration number")
    assert not (tmp_path / "f.json").exists()


def test_numerical_failures_are_worded_in_one_line():
    from ilctool.cli.main import _FP_WARNINGS
    from ilctool.io.numbers import FP_WARNINGS, numeric_failure
    from ilctool.workflows.batch_task import error_message

    assert _FP_WARNINGS == FP_WARNINGS
    assert error_message(np.linalg.LinAlgError("Singular matrix")).startswith(
        "numerical failure: a linear system could not be solved")

    assert numeric_failure(RuntimeWarning("overflow encountered in multiply")).startswith(
        "numerical failure: a computation left the range of floating point")
    assert numeric_failure(np.linalg.LinAlgError("Singular matrix")).startswith(
        "numerical failure: a linear system could not be solved")
    assert numeric_failure(ValueError("not numeric")) is None


def test_warnings_are_errors_inside_a_command_and_restored_after(monkeypatch, capsys):
    import warnings

    from ilctool.cli import main as cli_main

    def overflowing(*args: object, **kwargs: object) -> None:
        np.exp(np.array([1e4]))  # RuntimeWarning: overflow encountered in exp

    monkeypatch.setattr(cli_main.cli, "main", overflowing)
    with pytest.raises(SystemExit) as code:
        cli_main.main(["model"])
    assert code.value.code == 1
    err = capsys.readouterr().err
    assert err.startswith("error: numerical failure") and "overflow" in err
    assert len(err.strip().splitlines()) == 1
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        np.exp(np.array([1e4]))
    assert caught  # outside a command numpy warns as usual


# ------------------------------------------------------------------------------------------
# what we write we read back
# ------------------------------------------------------------------------------------------
_value = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False, allow_infinity=False)


@st.composite
def _documents(draw):  # noqa: ANN202 - hypothesis strategy
    from ilctool.core.types import Corrections, FilterState, FourierFit

    order = draw(st.integers(1, 6))
    p = draw(st.integers(1, 4))
    omega = draw(st.floats(0.1, 20.0))
    outputs = tuple(f"y{i}" for i in range(p))

    def mat(rows: int, cols: int) -> np.ndarray:
        return np.array(draw(st.lists(st.lists(_value, min_size=cols, max_size=cols),
                                      min_size=rows, max_size=rows)), dtype=float)

    se = np.abs(mat(1 + 2 * order, p)) + 1e-6
    fit = FourierFit(order=order, omega=omega, outputs=outputs, a0=mat(1, p)[0],
                     a=mat(order, p), b=mat(order, p), a0_se=se[0], a_se=se[1:order + 1],
                     b_se=se[order + 1:], circles=(0, 1, 2),
                     source={"file": "x.mcap", "sha256": "0" * 64,
                             "iteration": draw(st.integers(0, 10**9))})
    cov = []
    for k in range(order + 1):
        n = 3 if k == 0 else 6
        root = mat(n, n)
        cov.append(root @ root.T + 1e-9 * np.eye(n))
    corr = Corrections(iteration=draw(st.integers(0, 10**9)), order=order, omega=omega,
                       inputs=("x", "y", "z"), r0=mat(1, 3)[0] / 10, r=mat(order, 3) / 10,
                       s=mat(order, 3) / 10, gamma=draw(st.floats(0.05, 1.0)),
                       method="pinv",
                       filter=FilterState(covariance=tuple(cov), process_noise=1e-3,
                                          step_scale=1.0))
    return fit, corr


@settings(max_examples=25, derandomize=True, deadline=None)
@given(_documents())
def test_random_valid_files_read_back_as_written(docs) -> None:  # noqa: ANN001
    from ilctool.core.paths.nominal import NominalPath
    from ilctool.io.files import read_corrections, read_fit, write_corrections, write_fit
    from ilctool.io.setpoints import read_setpoints, setpoint_table, write_setpoints

    fit, corr = docs
    with tempfile.TemporaryDirectory() as d:
        out = Path(d)
        back = read_fit(write_fit(out / "fit.json", fit))
        for key in ("a0", "a", "b", "a0_se", "a_se", "b_se"):
            np.testing.assert_array_equal(getattr(back, key), getattr(fit, key))
        assert back.source["iteration"] == fit.source["iteration"]
        again = read_corrections(write_corrections(out / "corr.json", corr))
        for key in ("r0", "r", "s"):
            np.testing.assert_array_equal(getattr(again, key), getattr(corr, key))
        assert again.iteration == corr.iteration and again.filter is not None
        assert corr.filter is not None
        for c0, c1 in zip(corr.filter.covariance, again.filter.covariance, strict=True):
            np.testing.assert_array_equal(c0, c1)
        period = 2 * math.pi / corr.omega
        nominal = NominalPath(period, np.array([0.0, 0.0, 1.0]),
                              np.vstack([[0.3, 0.0, 0.0], np.zeros((corr.order - 1, 3))]),
                              np.vstack([[0.0, 0.3, 0.0], np.zeros((corr.order - 1, 3))]))
        table = read_setpoints(write_setpoints(out / "sp.csv", nominal, rate_hz=50.0))
        expected = setpoint_table(nominal, 50.0)
        np.testing.assert_allclose(table.position, expected.position, rtol=0, atol=1e-12)
        assert np.all(np.isfinite(table.as_array()))


_LOG_FORMATS = ("mcap", "rosbag2", "rosbag1", "csv", "parquet")


@settings(max_examples=10, derandomize=True, deadline=None)
@given(n=st.integers(1, 40), seed=st.integers(0, 2**32 - 1),
       scale=st.sampled_from([1e-6, 1.0, 1e3]))
def test_random_valid_logs_read_back_in_every_format(n, seed, scale) -> None:  # noqa: ANN001
    from ilctool.io.readers import open_log
    from ilctool.io.readers.tabular import write_table
    from ilctool.io.signals import Recording, TopicData
    from ilctool.io.writers import write_log

    rng = np.random.default_rng(seed)
    t_ns = np.sort(rng.choice(10**12, size=n, replace=False)).astype(np.int64) + 10**9
    pose = rng.normal(scale=scale, size=(n, 7))
    point = rng.normal(scale=scale, size=(n, 3))
    rec = Recording([TopicData("/p", "geometry_msgs/msg/PoseStamped", t_ns, pose),
                     TopicData("/q", "geometry_msgs/msg/PointStamped", t_ns, point)])
    with tempfile.TemporaryDirectory() as d:
        for fmt in _LOG_FORMATS:
            path = Path(d) / f"log_{fmt}"
            if fmt in ("csv", "parquet"):
                write_table(path.with_suffix(f".{fmt}"), rec, fmt)
                path = path.with_suffix(f".{fmt}")
            else:
                path = write_log(path.with_suffix(".mcap" if fmt == "mcap" else ".bag")
                                 if fmt != "rosbag2" else path, rec, fmt)
            with open_log(path) as log:
                got_p, got_q = log.read("/p"), log.read("/q")
            np.testing.assert_array_equal(got_p.values, pose, err_msg=fmt)
            np.testing.assert_array_equal(got_q.values, point, err_msg=fmt)
            np.testing.assert_array_equal(got_p.t_ns, t_ns, err_msg=fmt)


@pytest.mark.parametrize(("column", "value", "needle"), [
    (1, 1e300, "a position, velocity or acceleration of 1e+300"),
    (0, 1e300, "t reaches 1e+300 s"),
])
def test_a_setpoint_table_of_absurd_values_is_refused(tmp_path, sim_log, column, value,
                                                      needle):
    rows = np.zeros((4, 10))
    rows[:, 0] = np.arange(4) * (value / 3 if column == 0 else 0.1)
    if column:
        rows[:, column] = value
    text = "t,x,y,z,vx,vy,vz,ax,ay,az\n" + "".join(
        ",".join(repr(float(v)) for v in row) + "\n" for row in rows)
    (tmp_path / "sp.csv").write_text(text)
    proc = run_capped(["fit", str(sim_log), "--path", "periodic", "--nominal", "sp.csv",
                       "-o", "f.json"], tmp_path)
    assert_one_line_error(proc, "sp.csv: ", needle)


def test_a_model_entry_of_1e300_is_refused_naming_the_matrix(tmp_path, valid_dir):
    def change(doc: dict) -> None:
        doc["A_cl"][0][0] = 1e300

    model = _edit(valid_dir / "model.json", tmp_path / "model.json", change)
    proc = run_capped(["update", "--fit", str(valid_dir / "fit.json"), "--model", str(model),
                       "-o", "c.json"], tmp_path)
    assert_one_line_error(proc, "model.json: A_cl holds 1e+300")
