"""rotorpy (optional extra) flies the exported table; its log goes back through update and the
error against the nominal path falls; the adapter's derivatives are the table's."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilctool.core.paths.nominal import NominalPath
from ilctool.io.files import read_corrections, write_model
from ilctool.io.setpoints import read_setpoints, setpoint_table
from ilctool.io.topics import load_topic_map
from ilctool.sim.rotorpy_bridge import TableTrajectory, fly_rotorpy, write_topic_map
from ilctool.workflows import setpoint_learning as stack
from ilctool.workflows import setpoint_model as stack_model
from ilctool.workflows.quad import path_source


def test_table_trajectory_derivatives_are_the_tables() -> None:
    src = path_source("figure8")
    table = setpoint_table(NominalPath.from_function(src.path.position, src.period_s))
    traj = TableTrajectory(table.position, table.period_s)
    for i in (0, 37, 301):
        flat = traj.update(float(table.t[i]) + table.period_s)  # looped: one period later
        np.testing.assert_allclose(flat["x"], table.position[i], atol=1e-9)
        np.testing.assert_allclose(flat["x_dot"], table.velocity[i], atol=1e-7)
        np.testing.assert_allclose(flat["x_ddot"], table.acceleration[i], atol=1e-6)


def test_rotorpy_circle_learning_cuts_the_error(tmp_path: Path) -> None:
    pytest.importorskip("rotorpy")
    src = path_source("circle")
    table = setpoint_table(NominalPath.from_function(src.path.position, src.period_s))
    fly_rotorpy(table.position, table.period_s, tmp_path / "f0.csv", laps=3)
    read = {"topic_map": load_topic_map(write_topic_map(tmp_path / "rp.toml")), "settle": 1}
    f0 = stack.read_flight(tmp_path / "f0.csv", **read)
    model, _, _ = stack_model.identify_reference([f0])
    write_model(tmp_path / "m.json", model)
    _, fit0, _ = stack.update_setpoints(tmp_path / "c1.json", log_path=tmp_path / "f0.csv",
                                        model_path=tmp_path / "m.json", order=1,
                                        read_options=read, gamma=1.0)
    stack.export_corrections(tmp_path / "c1.json", "setpoints", tmp_path / "p1.csv")
    t1 = read_setpoints(tmp_path / "p1.csv")
    fly_rotorpy(t1.position, t1.period_s, tmp_path / "f1.csv", laps=3)
    c = read_corrections(tmp_path / "c1.json")
    nominal = stack._nominal_from(c, "c1.json")
    fit1 = stack.error_fit(stack.read_flight(tmp_path / "f1.csv", **read), nominal, 1,
                           flown=nominal.shaped(c.r0, c.r, c.s))
    before = float(np.sqrt(np.sum(fit0.rms ** 2)))
    after = float(np.sqrt(np.sum(fit1.rms ** 2)))
    assert before > 0.02 and after < before / 10
