"""Linearization about the nominal circle: numeric and analytic Jacobians agree."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilctool.rig.linearize import linearize_analytic, linearize_numeric
from ilctool.rig.parameters import INPUT_NAMES, STATE_NAMES, RigParameters, nominal
from ilctool.rig.physics import rotating_derivative

S = {n: i for i, n in enumerate(STATE_NAMES)}
U = {n: i for i, n in enumerate(INPUT_NAMES)}


def test_default_rig_numeric_equals_analytic():
    params = RigParameters()
    An, Bn = linearize_numeric(params)
    Aa, Ba = linearize_analytic(params)
    assert An.shape == (13, 13) and Bn.shape == (13, 4)
    np.testing.assert_allclose(An, Aa, atol=1e-6)
    np.testing.assert_allclose(Bn, Ba, atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(R=st.floats(0.1, 1.0), extra=st.floats(0.05, 1.0), omega=st.floats(1.0, 6.0),
       ccw=st.booleans())
def test_numeric_equals_analytic_for_any_circle(R, extra, omega, ccw):
    params = RigParameters(radius_m=R, pendulum_length_m=R + extra,
                           omega_rad_s=omega if ccw else -omega)
    An, Bn = linearize_numeric(params)
    Aa, Ba = linearize_analytic(params)
    scale = 1.0 + np.abs(Aa).max()
    np.testing.assert_allclose(An, Aa, atol=1e-6 * scale)
    np.testing.assert_allclose(Bn, Ba, atol=1e-6 * scale)


def test_structure_of_the_linear_model():
    params = RigParameters()
    A, B = linearize_analytic(params)
    W = params.omega
    # yaw is a decoupled integrator of alpha_dot
    assert not A[:, S["alpha"]].any() and not A[S["alpha"]].any()
    assert B[S["alpha"]].tolist() == [0, 0, 0, 1] and B[:, U["alpha_dot"]].sum() == 1
    # Coriolis and centrifugal terms of the rotating frame
    assert A[S["u_dot"], S["v_dot"]] == pytest.approx(2 * W)
    assert A[S["v_dot"], S["u_dot"]] == pytest.approx(-2 * W)
    assert A[S["u_dot"], S["u"]] == pytest.approx(W**2)
    # open-loop spectrum: the vehicle's +-j Omega pair (a double integrator seen from the
    # rotating frame) twice, five integrators, and the unstable inverted pendulum
    ev = np.linalg.eigvals(A)
    assert np.sum(np.abs(ev) < 1e-6) == 5
    assert np.sum(np.abs(np.abs(ev.imag) - abs(W)) < 1e-5) >= 4
    assert ev.real.max() > 3.0


def test_linear_model_predicts_small_perturbations():
    """x~' = A x~ + B v~ matches the nonlinear rotating dynamics to second order."""
    params = RigParameters()
    nom = nominal(params)
    A, B = linearize_analytic(params)
    rng = np.random.default_rng(4)
    dx, dv = rng.normal(size=13), rng.normal(size=4)
    errs = []
    for eps in (1e-3, 5e-4):
        f = rotating_derivative(nom.x_bar + eps * dx, nom.v_bar + eps * dv, params)
        errs.append(np.abs(f - eps * (A @ dx + B @ dv)).max())
    assert 3.0 < errs[0] / errs[1] < 5.0   # quadratic remainder
