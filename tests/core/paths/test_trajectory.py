"""Piecewise polynomial trajectories against closed forms (numpy.polynomial)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import polynomial as npoly

from ilctool.core.paths.trajectory import PolynomialTrajectory, fit_trajectory
from ilctool.errors import TrajectoryError


def _random_trajectory(seed: int, pieces: int = 4, order: int = 7) -> PolynomialTrajectory:
    rng = np.random.default_rng(seed)
    durations = rng.uniform(0.3, 2.0, pieces)
    coefficients = rng.normal(size=(pieces, 4, order + 1))
    return PolynomialTrajectory(durations, coefficients)


def test_evaluation_matches_numpy_polynomial_per_piece() -> None:
    traj = _random_trajectory(0)
    S = 1.7
    scaled = traj.with_timescale(S).with_offset(np.array([0.1, -0.2, 0.3]))
    rng = np.random.default_rng(1)
    tau = rng.uniform(0.0, traj.duration, 300)
    piece = np.searchsorted(traj.knots, tau, side="right") - 1
    expected = np.empty((tau.size, 4, 3))
    for j, (tj, i) in enumerate(zip(tau, piece, strict=True)):
        local = tj - traj.knots[i]
        for a in range(4):
            c = traj.coefficients[i, a]
            expected[j, a] = [npoly.polyval(local, c), npoly.polyval(local, npoly.polyder(c)),
                              npoly.polyval(local, npoly.polyder(c, 2))]
    got = [scaled.evaluate(S * tau, m) for m in range(3)]
    offset4 = np.array([0.1, -0.2, 0.3, 0.0])
    np.testing.assert_allclose(got[0], expected[:, :, 0] + offset4, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(got[1], expected[:, :, 1] / S, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(got[2], expected[:, :, 2] / S**2, rtol=1e-12, atol=1e-10)
    np.testing.assert_allclose(scaled.velocity(S * tau), got[1][:, :3])
    np.testing.assert_allclose(scaled.yaw(S * tau), got[0][:, 3])
    assert scaled.wall_duration == pytest.approx(S * traj.duration)


def test_velocity_is_the_derivative_of_position() -> None:
    traj = _random_trajectory(2).with_timescale(2.0)
    t = np.linspace(0.05, traj.wall_duration - 0.05, 50)
    h = 1e-5
    numeric = (traj.position(t + h) - traj.position(t - h)) / (2 * h)
    # the random pieces are not continuous: skip points within h of a knot
    far = np.min(np.abs(t[:, None] / 2.0 - traj.knots[None, :]), axis=1) > 1e-3
    np.testing.assert_allclose(traj.velocity(t)[far], numeric[far], rtol=1e-6, atol=1e-6)
    numeric2 = (traj.velocity(t + h) - traj.velocity(t - h)) / (2 * h)
    np.testing.assert_allclose(traj.acceleration(t)[far], numeric2[far], rtol=1e-6, atol=1e-5)


def test_outside_the_trajectory_holds_start_and_end() -> None:
    traj = _random_trajectory(3).with_timescale(0.5)
    before, after = traj.evaluate(np.array([-1.0, 1e6]), 0)
    np.testing.assert_allclose(before, traj.evaluate(0.0))
    np.testing.assert_allclose(after, traj.evaluate(traj.wall_duration))
    assert np.all(traj.evaluate(np.array([-1.0, 1e6]), 1) == 0.0)


def test_fit_of_a_global_polynomial_is_exact() -> None:
    rng = np.random.default_rng(4)
    g = rng.normal(size=(4, 8))  # one degree-7 polynomial per axis over the whole trajectory
    S = 2.0
    durations = np.array([0.7, 1.3, 0.4, 2.1])
    t = np.linspace(0.0, S * durations.sum(), 400)
    path = np.stack([npoly.polyval(t / S, g[a]) for a in range(4)], axis=1)
    for continuity in (0, 3, 5):
        fitted = fit_trajectory(t, path, durations, continuity=continuity, timescale=S)
        np.testing.assert_allclose(fitted.evaluate(t), path, atol=1e-9)
        v = np.stack([npoly.polyval(t / S, npoly.polyder(g[a])) / S for a in range(4)], axis=1)
        np.testing.assert_allclose(fitted.evaluate(t, 1), v, atol=1e-8)
    assert fitted.timescale == S
    np.testing.assert_allclose(fitted.durations, durations)


def test_fit_recovers_a_c2_piecewise_trajectory_and_keeps_c2() -> None:
    # a C2 spline: fitted once (continuity 3) from dense samples, then refitted from its own
    # samples: the second fit must reproduce the first exactly
    rng = np.random.default_rng(5)
    durations = rng.uniform(0.5, 1.5, 6)
    t = np.linspace(0.0, durations.sum(), 900)
    wiggle = np.column_stack([np.sin(3 * t), np.cos(2 * t), 0.1 * t**2, 0 * t])
    spline = fit_trajectory(t, wiggle, durations)
    knots = spline.knots[1:-1]
    for m in range(3):  # continuity at the knots
        left, right = spline.evaluate(knots - 1e-12, m), spline.evaluate(knots + 1e-12, m)
        np.testing.assert_allclose(left, right, atol=1e-6)
    refit = fit_trajectory(t, spline.evaluate(t), durations)
    np.testing.assert_allclose(refit.coefficients, spline.coefficients, rtol=1e-7, atol=1e-7)
    assert np.max(np.abs(spline.evaluate(t) - wiggle)) < 1e-3  # sin 3t, pieces of ~1 s


def test_fit_with_a_starved_piece_keeps_continuity() -> None:
    durations = np.array([1.0, 1.0, 1.0])
    t = np.concatenate([np.linspace(0, 1, 50), [1.5], np.linspace(2, 3, 50)])
    y = np.column_stack([t, t**2, np.ones_like(t)])
    fitted = fit_trajectory(t, y, durations)
    for m in range(3):
        k = fitted.knots[1:-1]
        np.testing.assert_allclose(fitted.evaluate(k - 1e-12, m), fitted.evaluate(k + 1e-12, m),
                                   atol=1e-6)
    np.testing.assert_allclose(fitted.position(t), y, atol=1e-9)  # degree 2 fits exactly


@pytest.mark.parametrize("kwargs, match", [
    ({"durations": [1.0, 0.0]}, "duration of piece 1"),
    ({"durations": [1.0, np.nan]}, "duration of piece 1"),
    ({"durations": []}, "1 to"),
    ({"coefficients": np.zeros((2, 3, 8))}, "shape"),
    ({"coefficients": np.full((2, 4, 8), np.inf)}, "finite"),
    ({"timescale": 0.0}, "timescale"),
    ({"timescale": True}, "timescale"),
    ({"offset": [0.0, 1.0]}, "offset"),
])
def test_bad_trajectories_are_refused(kwargs: dict, match: str) -> None:
    args = {"durations": [1.0, 2.0], "coefficients": np.zeros((2, 4, 8))}
    args.update(kwargs)
    with pytest.raises(TrajectoryError, match=match):
        PolynomialTrajectory(**args)


def test_fit_refuses_bad_input() -> None:
    d = np.array([1.0, 1.0])
    t = np.linspace(0, 2, 20)
    y = np.zeros((20, 3))
    with pytest.raises(TrajectoryError, match="lie in"):
        fit_trajectory(t + 1.0, y, d)
    with pytest.raises(TrajectoryError, match="continuity"):
        fit_trajectory(t, y, d, order=3, continuity=4)
    with pytest.raises(TrajectoryError, match="samples"):
        fit_trajectory(t, y[:5], d)
    with pytest.raises(TrajectoryError, match="finite"):
        fit_trajectory(t, np.full((20, 3), np.nan), d)
