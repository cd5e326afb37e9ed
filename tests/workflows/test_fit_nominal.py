"""Fits of one-pass flights of a polynomial trajectory: passes, phase, coefficients, SE coverage."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from ilctool.core.paths.circles import Track
from ilctool.core.paths.passes import find_passes
from ilctool.core.paths.trajectory import PolynomialTrajectory
from ilctool.errors import SegmentationError, TrajectoryError
from ilctool.io.trajectory_csv import read_trajectory_csv
from ilctool.workflows.fit_nominal import (
    NominalTrajectory,
    fit_nominal_arrays,
    fit_nominal_tracks,
)

FIGURE8 = Path(__file__).resolve().parents[1] / "data" / "crazyswarm2" / "figure8.csv"


def _figure8(timescale: float) -> PolynomialTrajectory:
    if FIGURE8.exists():
        return read_trajectory_csv(FIGURE8).with_timescale(timescale)
    # a closed C2 figure-eight of 10 pieces (the vendored one's shape), should the file be gone
    from ilctool.core.paths.trajectory import fit_trajectory

    tau = np.linspace(0.0, 7.283185, 2000)
    w = 2 * np.pi / tau[-1]
    path = np.column_stack([np.sin(w * tau), 0.5 * np.sin(2 * w * tau), 0 * tau])
    return fit_trajectory(tau, path, np.full(10, 0.7283185), timescale=timescale)


def _flight(traj: PolynomialTrajectory, t_start: float, offset: np.ndarray, rate: float,
            before: float = 2.0, after: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A reference: hover at the start, one pass from ``t_start``, hover at the end."""
    t = np.arange(0.0, t_start + traj.wall_duration + after, 1.0 / rate)
    ref = traj.with_offset(offset).position(t - t_start)  # held before and after the pass
    return t, ref


def _truth(theta: np.ndarray, a0: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.tile(a0, (theta.size, 1))
    for k in range(1, a.shape[0] + 1):
        out += a[k - 1] * np.cos(k * theta)[:, None] + b[k - 1] * np.sin(k * theta)[:, None]
    return out


def test_pass_found_with_start_offset_and_timescale() -> None:
    traj = _figure8(2.0)
    offset = np.array([0.4, -0.7, 1.0])
    t, ref = _flight(traj, 5.4321, offset, 250.0)
    ref = np.round(ref * 1000) / 1000  # int16 mm, as the uSD logs store it
    (found,) = find_passes(t, ref, traj, relative=True)
    assert found.t_start == pytest.approx(5.4321, abs=2e-3)
    assert found.measured_duration_s == pytest.approx(2.0 * traj.duration, rel=1e-3)
    np.testing.assert_allclose(found.offset_m, offset, atol=2e-3)
    assert found.rms_m < 1e-3
    # without --relative the trajectory's own (zero) offset cannot match
    with pytest.raises(TrajectoryError, match="no pass of the trajectory"):
        find_passes(t, ref, traj, relative=False)
    # nor at the wrong timescale
    with pytest.raises(TrajectoryError, match="check --timescale"):
        find_passes(t, ref, traj.with_timescale(1.0), relative=True)


def test_two_passes_in_one_log() -> None:
    traj = _figure8(1.0)
    t = np.arange(0.0, 25.0, 0.01)
    ref = (traj.position(t - 2.0) + traj.position(t - 13.0)
           - traj.position(np.full_like(t, -1.0)))  # start point held between
    passes = find_passes(t, ref, traj)
    assert [round(p.t_start, 3) for p in passes] == [2.0, 13.0]
    assert find_passes(t, ref, traj, max_passes=1)[0].t_start == pytest.approx(2.0, abs=1e-4)


def test_one_pass_fit_recovers_the_error_and_its_phase() -> None:
    traj = _figure8(2.0)
    offset = np.array([0.1, 0.2, 0.8])
    t_start = 3.25
    t, ref = _flight(traj, t_start, offset, 200.0)
    period = traj.wall_duration
    a0 = np.array([0.01, -0.02, 0.005])
    a = np.array([[0.03, 0.01, 0.0], [0.0, -0.015, 0.002]])
    b = np.array([[-0.02, 0.04, 0.001], [0.01, 0.0, 0.0]])
    theta = 2 * np.pi * (t - t_start) / period
    meas = ref + _truth(theta, a0, a, b)
    spec = NominalTrajectory(traj, relative=True)
    fit = fit_nominal_arrays(t, meas, ref, spec, order=2)
    np.testing.assert_allclose(fit.a0, a0, atol=1e-6)
    np.testing.assert_allclose(fit.a, a, atol=1e-6)
    np.testing.assert_allclose(fit.b, b, atol=1e-6)
    assert fit.omega == pytest.approx(2 * np.pi / period)
    assert fit.se_method == "newey-west-prewhitened"
    phase = fit.phase or {}
    assert phase["kind"] == "nominal" and phase["timescale"] == 2.0
    assert phase["passes"][0]["t_start_s"] == pytest.approx(t_start, abs=1e-6)
    assert fit.outputs == ("x", "y", "z") and fit.frame == "inertial"


def test_standard_errors_cover_the_truth_on_one_pass_flights() -> None:
    # 200 seeded one-pass flights: known error + AR(1) noise (correlation time 50 ms, 5 mm):
    # |est - truth| < 1.96 SE should hold for about 95 % of the coefficients
    traj = _figure8(1.0)
    period = traj.wall_duration
    rng = np.random.default_rng(12345)
    rate = 100.0
    phi = math.exp(-1.0 / (rate * 0.05))
    hits, total = 0, 0
    spec = NominalTrajectory(traj)
    for _ in range(200):
        t_start = rng.uniform(1.0, 2.0)
        t, ref = _flight(traj, t_start, np.zeros(3), rate, after=1.0)
        a0 = rng.normal(0, 0.02, 3)
        a, b = rng.normal(0, 0.02, (2, 3)), rng.normal(0, 0.02, (2, 3))
        theta = 2 * np.pi * (t - t_start) / period
        white = rng.normal(0.0, 0.005 * math.sqrt(1 - phi**2), (t.size, 3))
        white[0] = rng.normal(0.0, 0.005, 3)  # stationary from the start
        noise = lfilter([1.0], [1.0, -phi], white, axis=0)
        fit = fit_nominal_arrays(t, ref + _truth(theta, a0, a, b) + noise, ref, spec, order=2)
        est = np.concatenate([fit.a0, fit.a.ravel(), fit.b.ravel()])
        se = np.concatenate([fit.a0_se, fit.a_se.ravel(), fit.b_se.ravel()])
        truth = np.concatenate([a0, a.ravel(), b.ravel()])
        hits += int(np.sum(np.abs(est - truth) < 1.96 * se))
        total += est.size
    coverage = hits / total
    assert 0.92 <= coverage <= 0.98, coverage


def test_fit_file_round_trip_validates_the_nominal_phase(tmp_path: Path) -> None:
    from ilctool.io.files import read_fit, write_fit

    traj = _figure8(1.0)
    t, ref = _flight(traj, 1.5, np.zeros(3), 100.0)
    meas = ref + 0.01 * np.sin(2 * np.pi * (t - 1.5) / traj.wall_duration)[:, None]
    spec = NominalTrajectory(traj, file="figure8.csv", sha256="ab" * 32)
    fit = fit_nominal_arrays(t, meas, ref, spec, order=1)
    back = read_fit(write_fit(tmp_path / "fit.json", fit))
    assert back.phase is not None and back.phase["kind"] == "nominal"
    assert back.phase["trajectory"]["sha256"] == "ab" * 32
    assert back.se_method == "newey-west-prewhitened"
    np.testing.assert_allclose(back.b[0], [0.01, 0.01, 0.01], atol=1e-9)


def test_bad_inputs_are_one_line_errors() -> None:
    traj = _figure8(1.0)
    t, ref = _flight(traj, 1.0, np.zeros(3), 100.0)
    spec = NominalTrajectory(traj)
    with pytest.raises(TrajectoryError, match="^short: .*shorter than one pass"):
        fit_nominal_arrays(t[:300], ref[:300], ref[:300], spec, name="short")
    tr = Track("r", t, ref)
    with pytest.raises(SegmentationError, match="inertial frame"):
        fit_nominal_tracks(tr, tr, spec, frame="path")
