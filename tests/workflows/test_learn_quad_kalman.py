"""``learn --vehicle quad`` with the Kalman law and the monitor: the loop through the user's
files marks a diverged iteration and rolls back, as the rig's learn does."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ilctool.cli.learn_cmd import _mark
from ilctool.cli.main import main
from ilctool.io.files import read_corrections
from ilctool.workflows.learn_quad import learn_quad


def test_learn_quad_auto_through_the_cli(capsys, tmp_path: Path) -> None:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main(["learn", "--vehicle", "quad", "--path", "circle", "--gamma", "auto",
              "--iterations", "2", "--no-noise-floor", "--out", str(tmp_path / "run")])
    out = capsys.readouterr().out
    assert not exc.value.code, out
    assert "gamma auto (kalman)" in out and "monitor" in out.splitlines()[1]
    rms = [float(line.split()[1]) for line in out.splitlines()[2:5]]
    assert rms[1] < rms[0] / 10 and rms[2] < rms[0] / 10, rms
    corr = read_corrections(tmp_path / "run" / "corr2.json")
    assert corr.constraints["law"] == "kalman" and corr.filter is not None and corr.nominal


def test_wrong_model_marked_and_rolled_back(tmp_path: Path) -> None:
    first = learn_quad("circle", tmp_path / "id", iterations=0)
    doc = json.loads(first.model.read_text())
    for axis in "xyz":  # J_1 turned by ~70 degrees at 1 rad/s: gamma = 1 grows the error
        doc["parameters"]["reference_fit"][axis]["delay_s"] = 1.2
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(doc))
    run = learn_quad("circle", tmp_path / "run", iterations=4, model_path=wrong, law="kalman",
                     on_divergence="rollback")
    recs = run.iterations
    assert recs[1].rms_m > 1.1 * recs[0].rms_m  # the first (full) step made it worse
    # flagged within two flights (the first one's chi-square is near the threshold)
    flagged = next(r for r in recs if r.verdict == "diverged")
    assert flagged.iteration <= 2 and flagged.action == "rollback"
    assert all(r.rms_m > 1.1 * recs[0].rms_m for r in recs[1:flagged.iteration + 1])
    assert "DIVERGED rollback" in _mark(flagged) and _mark(recs[0]) == ""
    after = recs[flagged.iteration + 1]
    assert after.corrections is not None
    rolled = read_corrections(after.corrections)
    assert rolled.monitor["action"] == "rollback" and not rolled.r.any() and not rolled.s.any()
    # never worse than the best so far (flight 0's) after the rollback
    assert max(r.rms_m for r in recs[flagged.iteration + 1:]) < 1.05 * recs[0].rms_m
