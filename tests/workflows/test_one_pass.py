"""Learning across one-pass flights of a polynomial trajectory on the bundled quad."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.io.files import read_corrections, read_fit, read_model
from ilctool.io.readers import open_log
from ilctool.io.trajectory_csv import file_sha256, read_trajectory_csv
from ilctool.sim.quad.linear import frequency_response
from ilctool.workflows.fit_nominal import load_trajectory
from ilctool.workflows.one_pass import OnePassOptions, learn_one_pass
from ilctool.workflows.quad import fly_quad, quad_config, trajectory_source
from ilctool.workflows.setpoint_model import model_response

FIGURE8 = Path(__file__).resolve().parents[1] / "data" / "crazyswarm2" / "figure8.csv"


def run(capsys, *args: str) -> tuple[int, str, str]:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def test_loop_reduces_the_error_through_the_files(tmp_path: Path) -> None:
    """3 flights at 50 Hz with motion-capture noise: each flies the previous export."""
    learned = learn_one_pass(OnePassOptions(FIGURE8, tmp_path, iterations=2, timescale=1.0,
                                            scenario="noise-only", control_hz=50, seed=4))
    rms = learned.rms
    assert rms[0] > 0.15  # the written speed (1.2 m/s) lags by decimetres
    assert rms[2] < rms[0] / 8 and rms[1] < rms[0] / 2
    flights = learned.flights
    assert [f.trajectory.name for f in flights] == ["figure8.csv", "shaped1.csv",
                                                    "shaped2.csv"]
    # every shaped trajectory loads as Crazyswarm loads it, at the nominal's durations
    nominal = read_trajectory_csv(FIGURE8)
    for f in flights[1:]:
        data = np.loadtxt(f.trajectory, delimiter=",", skiprows=1, usecols=range(33), ndmin=2)
        np.testing.assert_array_equal(data[:, 0], nominal.durations)
    # flight i's log names the trajectory it flew; corr<i> carries the nominal trajectory
    with open_log(flights[2].log) as log:
        rec = log.metadata()["ilctool.trajectory"]
    assert rec["file"] == "shaped2.csv" and rec["sha256"] == file_sha256(flights[2].trajectory)
    corr = read_corrections(tmp_path / "corr2.json")
    record = corr.nominal["trajectory"]
    assert record["file"] == "figure8.csv" and record["sha256"] == file_sha256(FIGURE8)
    np.testing.assert_array_equal(record["durations_s"], nominal.durations)
    assert corr.omega == pytest.approx(2 * math.pi / nominal.duration)
    assert corr.iteration == 2 and corr.order == 10
    fit = read_fit(flights[1].fit)
    assert fit.phase is not None and fit.phase["kind"] == "nominal"
    assert read_model(learned.model).inputs == ("x", "y", "z")


def test_relative_starts_learn_where_the_quad_hovers(tmp_path: Path) -> None:
    """Started relative from 0,0,1 (figure8.csv starts at 0,0,0): the shaped trajectory is
    shifted there by the flight as by the firmware, and the error still falls."""
    learned = learn_one_pass(OnePassOptions(FIGURE8, tmp_path, iterations=1, timescale=1.0,
                                            relative=True, scenario="none", control_hz=50))
    assert learned.rms[1] < learned.rms[0] / 4
    with open_log(learned.flights[1].log) as log:
        rec = log.metadata()["ilctool.trajectory"]
    assert rec["relative"] == "true" and rec["file"] == "shaped1.csv"
    start = np.array([float(rec[f"offset_{a}"]) for a in "xyz"])
    shaped = read_trajectory_csv(learned.flights[1].trajectory)
    np.testing.assert_allclose(start + shaped.start_position(), [0.0, 0.0, 1.0], atol=1e-12)
    assert read_corrections(tmp_path / "corr1.json").nominal["trajectory"]["relative"] is True


def test_error_is_measured_against_the_nominal_not_the_shaped_reference(tmp_path: Path) -> None:
    """Flying the export of a constant 5 cm offset with no disturbances: the error the next
    update sees is the offset plus the tracking error of the shaped trajectory."""
    from ilctool.core.types import Corrections
    from ilctool.io.files import write_corrections
    from ilctool.workflows.export import ExportOptions, run_export
    from ilctool.workflows.fit_nominal import fit_nominal_log
    from ilctool.workflows.update_nominal import nominal_record, pass_error_fit

    nominal = load_trajectory(FIGURE8, timescale=4.0)
    corr = Corrections(iteration=1, order=2, omega=2 * math.pi / nominal.period_s,
                       inputs=("x", "y", "z"), r0=[0.05, 0.0, 0.0], r=np.zeros((2, 3)),
                       s=np.zeros((2, 3)), nominal=nominal_record(nominal), frame="inertial")
    path = write_corrections(tmp_path / "corr1.json", corr)
    shifted = run_export(ExportOptions(path, "crazyflie", tmp_path / "shaped1.csv")).written
    fly_quad(quad_config(trajectory_source(shifted, timescale=4.0), scenario="none"),
             tmp_path / "f.mcap")
    against_nominal, _, _, _ = pass_error_fit(tmp_path / "f.mcap", nominal, previous=corr,
                                              order=2)
    tracking = fit_nominal_log(tmp_path / "f.mcap", load_trajectory(shifted, timescale=4.0),
                               order=2)
    assert against_nominal.a0[0] - tracking.a0[0] == pytest.approx(0.05, abs=1e-4)
    np.testing.assert_allclose(against_nominal.a, tracking.a, atol=1e-4)


def test_model_the_loop_identifies_matches_the_quads_response(tmp_path: Path) -> None:
    """The model of flight 0 (its pass as a one-lap flight, identify --method reference) is
    within 10 % of the linear closed loop at harmonics 1-3 of 2 pi / (S T), where figure8.csv
    has most of its content."""
    learned = learn_one_pass(OnePassOptions(FIGURE8, tmp_path, iterations=0, timescale=1.0,
                                            scenario="none"))
    model = read_model(learned.model)
    fit = model_response(model)
    assert fit is not None
    w = 2 * math.pi / load_trajectory(FIGURE8, timescale=1.0).period_s
    k = np.arange(1, 4)
    truth = frequency_response(k * w, scenario="none")[:, 0]
    rel = np.abs(fit[0].response(k * w) - truth) / np.abs(truth)
    assert float(np.max(rel)) < 0.10, rel
    assert learned.rms[0] > 0.15 and len(learned.flights) == 1


def test_cli_learns_one_pass(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    code, text, err = run(capsys, "learn", "--vehicle", "quad", "--nominal", str(FIGURE8),
                          "--passes", "1", "--timescale", "1", "--iterations", "1",
                          "--scenario", "none", "--out", str(tmp_path / "run"))
    assert code == 0, err
    assert "one pass per flight" in text and "shaped1.csv" in text and "x flight 0" in text
    assert (tmp_path / "run" / "shaped1.csv").exists()
    code, _, err = run(capsys, "learn", "--vehicle", "quad", "--nominal", str(FIGURE8),
                       "--out", str(tmp_path / "run"))
    assert code == 1 and "not empty" in err


@pytest.mark.parametrize(("args", "match"), [
    (["--nominal", str(FIGURE8)], "--nominal applies to --vehicle quad"),
    (["--vehicle", "quad", "--timescale", "2"], "apply to --nominal"),
    (["--vehicle", "quad", "--nominal", str(FIGURE8), "--passes", "2"], "--passes"),
])
def test_cli_usage_errors(tmp_path: Path, capsys, args: list[str],  # noqa: ANN001
                          match: str) -> None:
    code, _, err = run(capsys, "learn", "--out", str(tmp_path / "o"), *args)
    assert code == 2 and match in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("changes", "error", "match"), [
    ({"iterations": -1}, "CorrectionsError", "iterations must be"),
    ({"iterations": 1.5}, "CorrectionsError", "iterations must be"),
    ({"order": -2}, "CorrectionsError", "order must be"),
    ({"timescale": 0.0}, "TrajectoryError", "timescale must be a positive number"),
    ({"timescale": math.inf}, "TrajectoryError", "timescale must be a positive number"),
    ({"start_m": (0.0, 1.0)}, "TrajectoryError", "start_m must be three"),
    ({"seed": 1.0}, "TypeError", "seed must be an integer"),
    ({"control_hz": 50.5}, "TypeError", "control_hz must be an integer"),
    ({"gamma": 1.5}, "CorrectionsError", "gamma"),
    ({"law": "newton"}, "CorrectionsError", "law must be one of"),
    ({"on_divergence": "stop"}, "CorrectionsError", "on_divergence must be one of"),
])
def test_options_are_checked_when_made(tmp_path: Path, changes: dict[str, object], error: str,
                                       match: str) -> None:
    import ilctool.errors

    kind = getattr(ilctool.errors, error, None) or TypeError
    with pytest.raises(kind, match=match):
        OnePassOptions(FIGURE8, tmp_path, **changes)  # type: ignore[arg-type]


def test_the_older_call_warns_and_takes_the_same_settings(tmp_path: Path) -> None:
    from ilctool.errors import OutputExistsError

    (tmp_path / "kept.txt").write_text("x", encoding="utf-8")
    with pytest.warns(DeprecationWarning, match="OnePassOptions"), \
            pytest.raises(OutputExistsError, match="not empty"):
        learn_one_pass(FIGURE8, tmp_path, iterations=0)  # type: ignore[call-arg]
    with pytest.raises(OutputExistsError, match="not empty"):
        learn_one_pass(OnePassOptions(FIGURE8, tmp_path, iterations=0))
    with pytest.raises(TypeError, match="hold the output directory"):
        learn_one_pass(OnePassOptions(FIGURE8, tmp_path), tmp_path)
    with pytest.raises(TypeError, match="takes a OnePassOptions"):
        learn_one_pass(FIGURE8)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kept.txt"]
