"""Disturbance value types and the seeded random draws."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilctool.errors import ScenarioError
from ilctool.sim.disturbances import (
    MeasurementNoise,
    MocapFrame,
    PendulumMismatch,
    RateLag,
    ThrustGain,
    Turbulence,
    Wind,
    draw_noise,
)


@pytest.mark.parametrize("make, match", [
    (lambda: ThrustGain(0.0), "thrust.gain must be positive"),
    (lambda: ThrustGain("x"), "thrust.gain must be a number"),
    (lambda: ThrustGain(True), "must be a number"),
    (lambda: Wind(velocity_m_s=(1.0, 2.0)), "must have 3 entries"),
    (lambda: Wind(velocity_m_s="abc"), "list of 3 numbers"),
    (lambda: Wind(drag_horizontal_1_s=-0.1), "must be >= 0"),
    (lambda: Wind(velocity_m_s=(float("nan"), 0, 0)), "must be finite"),
    (lambda: MocapFrame(tilt_rad=(0.5, 0.0)), "within 10 deg"),
    (lambda: PendulumMismatch(length_m=-1.0), "must be positive"),
    (lambda: RateLag(time_constant_s=1.0), "must be <= 0.2"),
    (lambda: MeasurementNoise(position_m=-1e-3), "must be >= 0"),
    (lambda: Turbulence(correlation_time_s=0.0), "must be positive"),
])
def test_bad_values_raise_scenario_error(make, match):
    with pytest.raises(ScenarioError, match=match):
        make()


def test_active_flags():
    assert not ThrustGain().active and ThrustGain(0.9).active
    assert not Wind(velocity_m_s=(3.0, 0.0, 0.0)).active  # no drag, no force
    assert Wind(drag_horizontal_1_s=0.2).active
    assert MocapFrame(offset_m=(0.1, 0, 0)).active and not MocapFrame().active
    assert PendulumMismatch(0.6).active and RateLag(0.03).active
    assert MeasurementNoise(pendulum_m=1e-3).active and Turbulence(0.1).active


def test_mocap_rotation_is_ry_times_rx():
    tx, ty = math.radians(2.0), math.radians(-3.0)
    R = np.array(MocapFrame(tilt_rad=(tx, ty)).rotation())
    Rx = np.array([[1, 0, 0], [0, math.cos(tx), -math.sin(tx)], [0, math.sin(tx), math.cos(tx)]])
    Ry = np.array([[math.cos(ty), 0, math.sin(ty)], [0, 1, 0], [-math.sin(ty), 0, math.cos(ty)]])
    np.testing.assert_allclose(R, Ry @ Rx, atol=1e-15)


def test_draws_are_deterministic_and_streams_independent():
    noise, turb = MeasurementNoise(1e-3, 1e-3, 1e-3), Turbulence(0.2)
    a = draw_noise(7, 100, 100, 0.005, noise, turb)
    b = draw_noise(7, 100, 100, 0.005, noise, turb)
    for name in ("position", "attitude", "pendulum", "gust"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        assert not getattr(a, name).flags.writeable
    c = draw_noise(8, 100, 100, 0.005, noise, turb)
    assert not np.array_equal(a.position, c.position) and not np.array_equal(a.gust, c.gust)
    # switching turbulence off leaves the measurement noise unchanged, and vice versa
    d = draw_noise(7, 100, 100, 0.005, noise, Turbulence())
    np.testing.assert_array_equal(a.position, d.position)
    assert not d.gust.any()
    e = draw_noise(7, 100, 100, 0.005, MeasurementNoise(), turb)
    np.testing.assert_array_equal(a.gust, e.gust)
    assert not e.position.any()


def test_noise_scales_with_its_standard_deviation():
    z = draw_noise(0, 20000, 1, 0.005, MeasurementNoise(2e-3, 1e-2, 5e-4), Turbulence())
    np.testing.assert_allclose(z.position.std(axis=0), 2e-3, rtol=0.03)
    np.testing.assert_allclose(z.attitude.std(axis=0), 1e-2, rtol=0.03)
    np.testing.assert_allclose(z.pendulum.std(axis=0), 5e-4, rtol=0.03)


def test_turbulence_is_a_stationary_gauss_markov_process():
    T, tau, sigma = 0.005, 0.3, 0.4
    g = draw_noise(3, 1, 400_000, T, MeasurementNoise(), Turbulence(sigma, 0.5, tau)).gust
    np.testing.assert_allclose(g.std(axis=0), [sigma, sigma, 0.5 * sigma], rtol=0.05)
    phi = math.exp(-T / tau)
    for axis in range(3):
        x = g[:, axis]
        rho = np.dot(x[:-1], x[1:]) / np.dot(x, x)
        assert abs(rho - phi) < 2e-3
        lag = int(tau / T)  # correlation e^-1 one correlation time later
        rho_tau = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
        assert abs(rho_tau - math.exp(-1.0)) < 0.08


@pytest.mark.parametrize("seed", [-1, 1.5, True])
def test_bad_seed(seed):
    with pytest.raises(ScenarioError, match="seed"):
        draw_noise(seed, 10, 10, 0.005, MeasurementNoise(), Turbulence())
