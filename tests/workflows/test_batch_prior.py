"""``batch update --prior``: a log with no corrections of its own in ``--previous`` flew the
prior (a new vehicle of a fleet flying ``ilctool transfer --fleet``'s pooled corrections); with a
setpoint-offset model the update is ``ilctool update LOG``'s of the stack (error against the
nominal path)."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from ilctool.errors import FileFormatError
from ilctool.io.files import read_corrections, sha256_file, write_model
from ilctool.workflows.batch import run_batch
from ilctool.workflows.batch_task import BatchSettings
from ilctool.workflows.quad import fly_quad, load_setpoints, quad_config
from ilctool.workflows.setpoint_learning import export_corrections
from ilctool.workflows.transfer import fleet_prior
from tests.transfer_helpers import figure8, learned_corrections, model_with


def test_new_vehicles_fly_the_fleet_prior(tmp_path):
    model = tmp_path / "model.json"
    write_model(model, model_with([0.4, 2.0]))
    D = np.zeros((3, 3), dtype=complex)
    vehicles = [learned_corrections(tmp_path / f"cf{i}.json", figure8(7.0), D + 0.01 * i)
                for i in range(2)]
    prior = tmp_path / "prior.json"
    fleet_prior(vehicles, prior, model_path=model)
    table, sha = load_setpoints(export_corrections(prior, "setpoints", tmp_path / "prior.csv"))
    logs = tmp_path / "logs"
    logs.mkdir()
    fly_quad(quad_config(table, laps=3, scenario="none", setpoints_sha256=sha), logs / "cf1.mcap")
    shutil.copy(logs / "cf1.mcap", logs / "cf9.mcap")  # the same flight, another vehicle's name
    # cf1 has corrections of its own; cf9, a new vehicle, has none
    prev = tmp_path / "prev"
    prev.mkdir()
    shutil.copy(vehicles[1], prev / "cf1.corrections.json")
    common = {"model": str(model), "previous": str(prev), "order": 2, "settle": 1, "circles": 2,
              "gamma": 1.0}
    settings = BatchSettings("update", prior=str(prior), **common)  # type: ignore[arg-type]
    result = run_batch([logs / "cf1.mcap", logs / "cf9.mcap"], tmp_path / "out", settings,
                       workers=0)
    assert [r.status for r in result.rows] == ["ok", "ok"], [r.message for r in result.rows]
    own = read_corrections(tmp_path / "out" / "cf1.corrections.json")
    new = read_corrections(tmp_path / "out" / "cf9.corrections.json")
    assert own.provenance["previous"]["sha256"] == sha256_file(prev / "cf1.corrections.json")
    assert new.provenance["previous"]["sha256"] == sha256_file(prior)
    assert new.iteration == 1 and new.nominal == read_corrections(prior).nominal
    again = run_batch([logs / "cf9.mcap"], tmp_path / "out", settings, workers=0)
    assert [r.status for r in again.rows] == ["skipped"]
    # without --prior the new vehicle is an error row
    plain = run_batch([logs / "cf9.mcap"], tmp_path / "plain",
                      BatchSettings("update", **common), workers=0)  # type: ignore[arg-type]
    assert [r.status for r in plain.rows] == ["error"]
    assert "no previous corrections" in plain.rows[0].message
    with pytest.raises(FileFormatError, match="no such prior"):
        run_batch([logs / "cf9.mcap"], tmp_path / "x",
                  BatchSettings("update", model=str(model), prior=str(tmp_path / "none.json")),
                  workers=0)
