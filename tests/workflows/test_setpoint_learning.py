"""workflows.stack: the user's loop on the bundled quad through files, and one-line errors."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ilctool.errors import IlcError
from ilctool.io.files import read_corrections, write_model
from ilctool.workflows import setpoint_learning as stack
from ilctool.workflows import setpoint_model as stack_model
from ilctool.workflows.quad import fly_quad, load_setpoints, path_source, quad_config

NANOBENCH = Path(__file__).resolve().parents[1] / "data" / "nanobench"  # vendored, BSD-3


def test_quad_figure8_loop_through_files(tmp_path: Path) -> None:
    fly_quad(quad_config(path_source("figure8"), laps=4, scenario="none"), tmp_path / "f0.mcap")
    f0 = stack.read_flight(tmp_path / "f0.mcap")
    model, points, _ = stack_model.identify_reference([f0])
    assert {(p.axis, p.k) for p in points} == {(0, 1), (1, 2)}
    write_model(tmp_path / "m.json", model)
    prev = None
    rms = []
    for it in range(2):
        out, fit, _ = stack.update_setpoints(tmp_path / f"c{it + 1}.json",
                                             log_path=tmp_path / f"f{it}.mcap",
                                             model_path=tmp_path / "m.json",
                                             previous_path=prev, order=2, gamma=1.0)
        rms.append(float(np.sqrt(np.sum(fit.rms ** 2))))
        corr = read_corrections(tmp_path / f"c{it + 1}.json")
        assert corr.frame == "inertial" and corr.nominal["period_s"] == pytest.approx(
            f0.period_s)
        stack.export_corrections(tmp_path / f"c{it + 1}.json", "setpoints",
                                 tmp_path / f"p{it + 1}.csv")
        table, sha = load_setpoints(tmp_path / f"p{it + 1}.csv")
        fly_quad(quad_config(table, laps=4, scenario="none", iteration=it + 1,
                             setpoints_sha256=sha), tmp_path / f"f{it + 1}.mcap")
        prev = tmp_path / f"c{it + 1}.json"
    last = stack.error_fit(stack.read_flight(tmp_path / "f2.mcap"),
                           stack._nominal_from(corr, "c2"), 2,
                           flown=stack._nominal_from(corr, "c2").shaped(corr.r0, corr.r, corr.s))
    final = float(np.sqrt(np.sum(last.rms ** 2)))
    assert rms[0] > 0.15 and final < rms[0] / 10
    with pytest.raises(IlcError, match="exceed"):
        stack.update_setpoints(tmp_path / "bad.json", log_path=tmp_path / "f2.mcap",
                               model_path=tmp_path / "m.json", previous_path=prev, order=2,
                               limits={"x": 0.01})
    with pytest.raises(IlcError, match="order"):
        stack.update_setpoints(tmp_path / "bad.json", log_path=tmp_path / "f2.mcap",
                               model_path=tmp_path / "m.json", previous_path=prev, order=3)
    # another period in the previous corrections, another frame in the model: one line each
    doc = json.loads((tmp_path / "c2.json").read_text())
    doc["nominal"]["period_s"] *= 1.5
    (tmp_path / "c_other.json").write_text(json.dumps(doc))
    with pytest.raises(IlcError, match="period"):
        stack.update_setpoints(tmp_path / "bad.json", log_path=tmp_path / "f2.mcap",
                               model_path=tmp_path / "m.json",
                               previous_path=tmp_path / "c_other.json", order=2)
    write_model(tmp_path / "m_path.json",
                replace(model, parameters={**model.parameters, "frame": "path"}))
    with pytest.raises(IlcError, match="frame"):
        stack.update_setpoints(tmp_path / "bad.json", log_path=tmp_path / "f2.mcap",
                               model_path=tmp_path / "m_path.json", previous_path=prev, order=2)
    assert not (tmp_path / "bad.json").exists()


@pytest.mark.skipif(not NANOBENCH.exists(), reason="NanoBench data not present")
def test_nanobench_fast_model_predicts_slow_along_track() -> None:
    from ilctool.io.topics import preset

    read = {"topic_map": preset("nanobench"), "settle": 0}
    fast = stack.read_flight(NANOBENCH / "B2_circle_fast_rep3.csv.gz", **read)
    slow = stack.read_flight(NANOBENCH / "B2_circle_slow_rep2.csv.gz", **read)
    model, points, _ = stack_model.identify_reference([fast])
    # lap-to-lap spread of G at 1 rad/s from 4 laps: x 0.06, y 0.02 (measured)
    assert all(p.se < 0.1 for p in points)
    from ilctool.workflows.predict import predict

    pred = predict(model, stack.nominal_of(slow), slow)
    along_pred = float(np.sqrt(np.mean(pred.path_frame[:, 0] ** 2)))
    along_meas = float(np.sqrt(np.mean(pred.measured_path[:, 0] ** 2)))
    # one speed only fixes G at 1 rad/s; at 0.5 rad/s the prediction is within 20 %
    assert abs(along_pred - along_meas) < 0.2 * along_meas
