"""Filter-then-predict estimator: closed forms, recursion equivalence, convergence, frames."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ilctool.errors import SimulationError
from ilctool.rig import physics as ph
from ilctool.rig.linearize import linearize_analytic
from ilctool.rig.parameters import RigParameters
from ilctool.sim.rig.estimator import (
    MEASURED_INDEX,
    LatencyPredictor,
    design_predictor,
    measured_rotating,
)

PARAMS = RigParameters()

# A damped oscillator and an integrator: small, but with coupling and a non-trivial B.
A2 = np.array([[0.0, 1.0, 0.0], [-4.0, -0.4, 0.0], [1.0, 0.0, 0.0]])
B2 = np.array([[0.0], [1.0], [0.5]])


def small_design(**kw):
    kw.setdefault("measured", (0, 2))
    kw.setdefault("measurement_std", (0.01, 0.01))
    kw.setdefault("process_std", (0.01, 0.5, 0.01))
    return design_predictor(A2, B2, **kw)


def test_predict_matches_ode_solution_with_held_inputs():
    d = small_design(sample_s=0.01, latency_samples=5)
    x0 = np.array([0.3, -0.2, 0.1])
    u = np.array([[0.5], [-1.0], [2.0], [0.0], [1.5]])

    def f(t, x):
        return A2 @ x + B2[:, 0] * u[min(int(t / 0.01), 4), 0]

    x = x0
    for j in range(5):  # integrate interval by interval (the input jumps at the boundaries)
        x = solve_ivp(f, (j * 0.01, (j + 1) * 0.01), x, rtol=1e-12, atol=1e-14,
                      first_step=1e-4).y[:, -1]
    pred = LatencyPredictor(d, x0).predict(u)
    np.testing.assert_allclose(pred, x, rtol=1e-8, atol=1e-10)


def test_update_matrix_equals_the_sample_by_sample_recursion():
    d = small_design(samples_per_update=4)
    rng = np.random.default_rng(1)
    x = rng.normal(size=3)
    u = rng.normal(size=(4, 1))
    y = rng.normal(size=(4, 2))
    ref = x.copy()
    for i in range(4):
        xm = d.Phi @ ref + d.Gamma @ u[i]
        ref = xm + d.L @ (y[i] - d.C @ xm)
    est = LatencyPredictor(d, x)
    np.testing.assert_allclose(est.update(u, y), ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(est.x, ref)


def test_observer_of_the_rig_converges_to_the_true_linear_state():
    A, B = linearize_analytic(PARAMS)
    d = design_predictor(A, B)
    F = (np.eye(13) - d.L @ d.C) @ d.Phi
    assert np.abs(np.linalg.eigvals(F)).max() < np.exp(-0.005 * 20.0)  # faster than 20 /s
    rng = np.random.default_rng(4)
    x = rng.normal(0.0, 0.02, 13)
    est = LatencyPredictor(d)
    for _ in range(40):  # 0.8 s of noise-free measurements with random inputs
        u = rng.normal(0.0, 0.1, (4, 4))
        ys = []
        for i in range(4):
            x = d.Phi @ x + d.Gamma @ u[i]
            ys.append(x[list(MEASURED_INDEX)])
        est.update(u, np.array(ys))
    assert np.abs(est.x - x).max() < 1e-6 * max(1.0, np.abs(x).max())


def test_constant_velocity_prediction_is_exact():
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    d = design_predictor(A, B, sample_s=0.005, latency_samples=6, measured=(0,),
                         measurement_std=(1e-3,), process_std=(1e-3, 1.0))
    pred = LatencyPredictor(d, np.array([1.0, 2.0])).predict(np.zeros((6, 1)))
    np.testing.assert_allclose(pred, [1.0 + 2.0 * 0.03, 2.0], rtol=1e-12)


def test_unobservable_unstable_mode_is_reported():
    A = np.array([[0.0, 0.0], [0.0, 1.0]])
    B = np.array([[1.0], [1.0]])
    with pytest.raises(SimulationError, match="no stabilising observer gain"):
        design_predictor(A, B, measured=(0,), measurement_std=(0.01,), process_std=(0.1, 0.1))


def test_bad_timing_is_rejected():
    with pytest.raises(SimulationError, match="bad timing"):
        small_design(samples_per_update=0)


@settings(max_examples=60, deadline=None)
@given(theta=st.floats(-20, 20), seed=st.integers(0, 2**31 - 1))
def test_measured_rotating_matches_inertial_to_rotating(theta, seed):
    rng = np.random.default_rng(seed)
    params = RigParameters(center_xy_m=(0.4, -1.1), height_m=1.7)
    X = ph.nominal_plant_state(params, theta) + rng.normal(0.0, 0.1, 16)
    ours = measured_rotating(X[[0, 1, 2, 6, 7, 8]].tolist(), X[[12, 13]].tolist(), theta,
                             params.center_xy_m, params.height_m)
    ref = ph.inertial_to_rotating(X, theta, params)[list(MEASURED_INDEX)]
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)


def test_advance_equals_update_then_predict():
    d = small_design(samples_per_update=4, latency_samples=6)
    rng = np.random.default_rng(2)
    x0 = rng.normal(size=3)
    u, y, uf = rng.normal(size=(4, 1)), rng.normal(size=(4, 2)), rng.normal(size=(6, 1))
    a, b = LatencyPredictor(d, x0), LatencyPredictor(d, x0)
    a.update(u, y)
    ref = a.predict(uf)
    np.testing.assert_allclose(b.advance(u, y, uf), ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.x, a.x, rtol=1e-12, atol=1e-12)
