"""The fused fast plant step against the reference implementation in ilctool.rig.physics."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilctool.errors import CrashError
from ilctool.rig import physics as ph
from ilctool.rig.parameters import RigParameters
from ilctool.sim.rig.plant import PlantConfig, make_stepper, plant_config
from ilctool.sim.scenarios import load_scenario

PARAMS = RigParameters()


def perturbed_state(rng: np.random.Generator, scale: float = 0.05) -> list[float]:
    X = ph.nominal_plant_state(PARAMS, float(rng.uniform(0, 6.28)))
    return (X + rng.normal(0.0, scale, 16)).tolist()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_deriv_equals_physics_with_drag_and_wind(seed):
    rng = np.random.default_rng(seed)
    cfg = PlantConfig(PARAMS, pendulum_length_m=0.61, rate_time_constant_s=0.03, thrust_gain=0.97,
                      wind_m_s=(1.0, -2.0, 0.3), drag_1_s=(0.3, 0.3, 0.1))
    _, deriv = make_stepper(cfg)
    X = perturbed_state(rng)
    v = [11.0 + rng.normal(), *rng.normal(0, 0.3, 3)]
    gust = rng.normal(0, 0.2, 3).tolist()
    th = float(rng.uniform(-10, 10))
    drag = np.array(cfg.drag_1_s) * (np.array(cfg.wind_m_s) - np.array(X[3:6])) + gust
    ref = ph.plant_derivative_v(X, th, v, RigParameters(rate_time_constant_s=0.03), drag,
                                thrust_gain=0.97, pendulum_length_m=0.61)
    np.testing.assert_allclose(deriv(X, th, v, gust), ref, rtol=1e-12, atol=1e-12)


def test_step_equals_physics_plant_step_without_drag():
    rng = np.random.default_rng(3)
    cfg = PlantConfig(PARAMS, pendulum_length_m=PARAMS.pendulum_length_m,
                      rate_time_constant_s=PARAMS.rate_time_constant_s)
    step, _ = make_stepper(cfg)
    for _ in range(10):
        X = perturbed_state(rng)
        v = [10.5, 0.2, -0.1, 0.05]
        t = float(rng.uniform(0, 5))
        ours = step(X, t, 0.005, v, (0.0, 0.0, 0.0))
        ref = ph.plant_step_v(X, PARAMS.omega * t, 0.005, v, PARAMS)
        np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-13)


def test_step_with_state_dependent_drag_is_rk4_of_deriv():
    # the drag depends on the velocity of each RK4 stage: compare with the generic RK4 driver
    cfg = PlantConfig(PARAMS, pendulum_length_m=0.6, rate_time_constant_s=0.02,
                      wind_m_s=(2.0, 0.0, 0.0), drag_1_s=(0.4, 0.4, 0.1))
    step, deriv = make_stepper(cfg, t0_s=0.5)
    X = perturbed_state(np.random.default_rng(9))
    v, gust, t, h = (11.0, 0.1, 0.2, 0.0), (0.05, -0.02, 0.01), 1.3, 0.01

    def f(tt, XX):
        return np.array(deriv(XX.tolist(), PARAMS.omega * (tt - 0.5), v, gust))

    ref = ph.rk4_step_t(f, t, np.array(X), h)
    np.testing.assert_allclose(step(X, t, h, v, gust), ref, rtol=1e-12, atol=1e-13)


def test_nominal_state_is_an_orbit_of_the_plant():
    # On the nominal circle with the nominal input the plant stays on the circle (no drift),
    # apart from the rate lag, which the nominal rates already satisfy at t = 0.
    cfg = plant_config(PARAMS, load_scenario("none"))
    step, _ = make_stepper(cfg)
    X = ph.nominal_plant_state(PARAMS, 0.0).tolist()
    v = (float(np.hypot(9.81, PARAMS.omega**2 * PARAMS.radius_m)), 0.0, 0.0, 0.0)
    for i in range(40):
        X = step(X, i * 0.005, 0.005, v, (0.0, 0.0, 0.0))
    ref = ph.nominal_plant_state(PARAMS, PARAMS.omega * 0.2)
    # positions within a few mm: the lagging rates fall behind the rotating nominal rates
    assert np.abs(np.array(X[:3]) - ref[:3]).max() < 5e-3


def test_flat_pendulum_raises_crash():
    cfg = PlantConfig(PARAMS, pendulum_length_m=0.59, rate_time_constant_s=0.02)
    _, deriv = make_stepper(cfg)
    X = ph.nominal_plant_state(PARAMS, 0.0).tolist()
    X[12], X[13] = 0.5, 0.4  # r^2 + s^2 > L^2
    with pytest.raises(CrashError, match="pendulum lies flat"):
        deriv(X, 0.0, (11.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_plant_config_from_scenario_overrides_only_what_it_names():
    paper = load_scenario("paper")
    cfg = plant_config(PARAMS, paper)
    assert cfg.pendulum_length_m == paper.pendulum.length_m
    assert cfg.rate_time_constant_s == paper.rate_lag.time_constant_s
    assert cfg.thrust_gain == paper.thrust.gain
    assert cfg.drag_1_s == (paper.wind.drag_horizontal_1_s, paper.wind.drag_horizontal_1_s,
                            paper.wind.drag_vertical_1_s)
    none = plant_config(PARAMS, load_scenario("none"))
    assert none.pendulum_length_m == PARAMS.pendulum_length_m
    assert none.rate_time_constant_s == PARAMS.rate_time_constant_s
    assert none.thrust_gain == 1.0 and none.drag_1_s == (0.0, 0.0, 0.0)
