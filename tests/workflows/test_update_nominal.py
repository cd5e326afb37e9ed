"""Setpoint-offset learning on one-pass flights: shaped trajectory, error against the nominal."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilctool.core.fourier import evaluate_series
from ilctool.core.paths.circles import Track
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.types import Corrections
from ilctool.io.trajectory_csv import read_trajectory_csv
from ilctool.workflows.fit_nominal import NominalTrajectory
from ilctool.workflows.update_nominal import (
    nominal_record,
    pass_error_tracks,
    shaped_trajectory,
)

FIGURE8 = Path(__file__).resolve().parents[1] / "data" / "crazyswarm2" / "figure8.csv"
pytestmark = pytest.mark.skipif(not FIGURE8.exists(), reason="crazyswarm2 data absent")


def _corrections(omega: float) -> Corrections:
    r = np.array([[0.02, -0.01, 0.0], [0.0, 0.015, 0.003]])
    s = np.array([[-0.01, 0.02, 0.001], [0.005, 0.0, 0.0]])
    return Corrections(iteration=1, order=2, omega=omega, inputs=("x", "y", "z"),
                       r0=np.array([0.01, 0.0, -0.02]), r=r, s=s, gamma=0.5, method="pinv")


def test_shaped_trajectory_is_nominal_plus_offsets() -> None:
    spec = NominalTrajectory(read_trajectory_csv(FIGURE8).with_timescale(2.0), relative=True)
    corr = _corrections(2 * np.pi / spec.period_s)
    shaped = shaped_trajectory(spec, corr)
    t = np.linspace(0.0, spec.period_s, 3001)
    theta = 2 * np.pi * t / spec.period_s
    want = spec.trajectory.position(t) + evaluate_series(theta, corr.r0, corr.r, corr.s)
    assert np.max(np.abs(shaped.position(t) - want)) < 2e-5  # 20 um: 10 C2 pieces of order 7
    np.testing.assert_allclose(shaped.durations, spec.trajectory.durations)


def test_error_against_the_nominal_of_a_shaped_relative_flight() -> None:
    # the flight flew nominal + v_hat, started relative at P; it tracks with a known error:
    # the error against the nominal is v_hat + e_true, its constant not learnable (a0 = 0)
    traj = read_trajectory_csv(FIGURE8).with_timescale(2.0)
    spec = NominalTrajectory(traj, relative=True)
    corr = _corrections(2 * np.pi / spec.period_s)
    shaped = shaped_trajectory(spec, corr)
    start = np.array([0.3, -0.2, 1.0])
    t_s = 2.5
    t = np.arange(0.0, t_s + spec.period_s + 1.5, 0.004)
    flown = shaped.position(t - t_s) - shaped.position(0.0) + start
    theta = 2 * np.pi * (t - t_s) / spec.period_s
    e_a, e_b = np.array([[0.01, 0.0, 0.002]]), np.array([[0.0, -0.02, 0.0]])
    measured = flown + evaluate_series(theta, np.array([0.005, 0.0, 0.0]), e_a, e_b)
    fit = pass_error_tracks(Track("reference", t, flown), Track("measured", t, measured), spec,
                            previous=corr, order=2)
    np.testing.assert_allclose(fit.a0, 0.0, atol=1e-12)
    np.testing.assert_allclose(fit.a[0], corr.r[0] + e_a[0], atol=5e-5)
    np.testing.assert_allclose(fit.b[0], corr.s[0] + e_b[0], atol=5e-5)
    np.testing.assert_allclose(fit.a[1], corr.r[1], atol=5e-5)
    np.testing.assert_allclose(fit.b[1], corr.s[1], atol=5e-5)
    (found,) = (fit.phase or {})["passes"]
    assert found["t_start_s"] == pytest.approx(t_s, abs=1e-4)


def test_nominal_record_is_the_trajectory_in_the_pass_phase() -> None:
    spec = NominalTrajectory(read_trajectory_csv(FIGURE8).with_timescale(2.0), file="f8.csv",
                             sha256="c" * 64)
    doc = nominal_record(spec)
    path = NominalPath.from_dict(doc)
    assert path.period_s == pytest.approx(spec.period_s)
    t = np.linspace(0.0, spec.period_s, 500, endpoint=False)
    err = np.max(np.abs(path.evaluate(path.phase_at(t)) - spec.trajectory.position(t)))
    assert err < 1e-5  # the closed figure-eight starts and ends at rest: 1 um at order 64
    assert doc["trajectory"]["sha256"] == "c" * 64 and doc["trajectory"]["timescale"] == 2.0


def test_corrections_file_gives_the_shaped_trajectory(tmp_path: Path) -> None:
    from dataclasses import replace

    from ilctool.errors import CorrectionsError, MismatchError
    from ilctool.io.files import write_corrections
    from ilctool.workflows.update_nominal import corrections_trajectory

    spec = NominalTrajectory(read_trajectory_csv(FIGURE8).with_timescale(2.0), relative=True,
                             file="figure8.csv", sha256="d" * 64)
    corr = replace(_corrections(2 * np.pi / spec.period_s), nominal=nominal_record(spec),
                   frame="inertial")
    path = write_corrections(tmp_path / "corr.json", corr)
    shaped = corrections_trajectory(path)
    assert shaped.relative and shaped.file == "corr.json"
    t = np.linspace(0.0, spec.period_s, 400)
    np.testing.assert_allclose(shaped.trajectory.position(t),
                               shaped_trajectory(spec, corr).position(t), atol=1e-12)
    with pytest.raises(MismatchError, match="timescale"):
        corrections_trajectory(path, timescale=1.0)
    bare = write_corrections(tmp_path / "bare.json", replace(corr, nominal={}))
    with pytest.raises(CorrectionsError, match="give the trajectory CSV"):
        corrections_trajectory(bare)
