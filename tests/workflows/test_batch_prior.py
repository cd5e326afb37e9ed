"""``batch update --prior``: a log with no corrections of its own in ``--previous`` flew the
prior (a new vehicle of a fleet flying ``ilctool transfer --fleet``'s pooled corrections)."""

from __future__ import annotations

import pytest

from ilctool.errors import FileFormatError
from ilctool.io.files import read_corrections, sha256_file, write_model
from ilctool.model.lqr import rig_model
from ilctool.workflows.batch import run_batch
from ilctool.workflows.batch_task import BatchSettings
from ilctool.workflows.update import update_files
from tests.batch_helpers import write_archive


def test_prior_for_logs_without_previous_corrections(tmp_path):
    import shutil

    # one flight, two vehicles' names (the rig's simulator is the slow part)
    good, _ = write_archive(tmp_path / "logs", 1, formats=("mcap",), corrupt=(), circles=3.6)
    good.append(shutil.copy(good[0], tmp_path / "logs" / "flight001.mcap"))
    model = tmp_path / "model.json"
    write_model(model, rig_model())
    prev = tmp_path / "prev"
    prev.mkdir()
    # flight000 has corrections of its own; flight001 (a new vehicle) has none
    short = {"settle": 1, "circles": 2}
    update_files(prev / "flight000.corrections.json", model_path=model, log_path=good[0],
                 fit_options=short)
    prior = tmp_path / "prior.json"
    update_files(prior, model_path=model, log_path=good[1], gamma=0.1, fit_options=short)
    settings = BatchSettings("update", model=str(model), previous=str(prev), prior=str(prior),
                             check_iteration=False, settle=1, circles=2)
    result = run_batch(good, tmp_path / "out", settings, workers=0)
    assert [r.status for r in result.rows] == ["ok", "ok"], [r.message for r in result.rows]
    own = read_corrections(tmp_path / "out" / "flight000.corrections.json")
    new = read_corrections(tmp_path / "out" / "flight001.corrections.json")
    assert own.provenance["previous"]["sha256"] == sha256_file(prev / "flight000.corrections.json")
    assert new.provenance["previous"]["sha256"] == sha256_file(prior)
    # without --prior the new vehicle is an error row, as before
    plain = run_batch(good, tmp_path / "plain", BatchSettings(
        "update", model=str(model), previous=str(prev), check_iteration=False, settle=1,
        circles=2), workers=0)
    assert [r.status for r in plain.rows] == ["ok", "error"]
    with pytest.raises(FileFormatError, match="no such prior"):
        run_batch(good, tmp_path / "x", BatchSettings("update", model=str(model),
                                                      prior=str(tmp_path / "none.json")),
                  workers=0)
