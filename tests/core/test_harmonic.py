"""J_k against python-control's frequency response and against simulated periodic steady states."""

from __future__ import annotations

import control
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from ilctool.core.harmonic import (
    check_stable,
    dc_matrix,
    harmonic_matrices,
    harmonic_matrix,
)
from ilctool.core.types import ClosedLoopModel, complex_to_harmonic, harmonic_to_complex
from ilctool.errors import ModelError
from tests.core.conftest import random_model


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6), m=st.integers(1, 3),
       p=st.integers(1, 3), k=st.integers(1, 4), sign=st.sampled_from([-1.0, 1.0]))
def test_jk_equals_python_control_frequency_response(seed, n, m, p, k, sign):
    rng = np.random.default_rng(seed)
    model = random_model(rng, n, m, p, omega=sign * rng.uniform(0.5, 5.0))
    w = k * model.omega
    sys = control.ss(model.A_cl, model.B, model.C, np.zeros((p, m)))
    # python-control evaluates G(s) at s = j w (negative w gives the conjugate response).
    G = np.asarray(sys(1j * w)).reshape(p, m)
    J = harmonic_matrix(model, k)
    # C a_k - j C b_k = G(j k w) (r_k - j s_k), for every [s; r]
    sr = rng.normal(size=2 * m)
    s, r = sr[:m], sr[m:]
    ab = J @ sr
    np.testing.assert_allclose(ab[:p] - 1j * ab[p:], G @ (r - 1j * s), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(J, complex_to_harmonic(G), rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(harmonic_to_complex(J), G, rtol=1e-8, atol=1e-10)


def test_j0_is_python_control_dc_gain():
    rng = np.random.default_rng(3)
    model = random_model(rng, 5, 2, 3)
    sys = control.ss(model.A_cl, model.B, model.C, np.zeros((3, 2)))
    np.testing.assert_allclose(dc_matrix(model), control.dcgain(sys), rtol=1e-10)
    np.testing.assert_allclose(harmonic_matrix(model, 0), dc_matrix(model))


def test_jk_matches_simulated_periodic_steady_state():
    """Integrate the ODE under a known correction and fit the steady output: it equals J_k c."""
    rng = np.random.default_rng(4)
    model = random_model(rng, 4, 2, 2, omega=3.0, margin=1.0)
    k = 2
    s, r = np.array([0.3, -0.2]), np.array([0.1, 0.5])
    w = k * model.omega

    def f(t, x):
        v = r * np.cos(w * t) + s * np.sin(w * t)
        return model.A_cl @ x + model.B @ v

    period = 2 * np.pi / abs(model.omega)
    t_eval = np.linspace(20 * period, 21 * period, 400, endpoint=False)
    sol = solve_ivp(f, (0, t_eval[-1]), np.zeros(4), t_eval=t_eval, rtol=1e-10, atol=1e-12)
    y = model.C @ sol.y
    th = model.omega * t_eval
    a = 2 * np.mean(y * np.cos(k * th), axis=1)
    b = 2 * np.mean(y * np.sin(k * th), axis=1)
    np.testing.assert_allclose(np.concatenate([a, b]), harmonic_matrix(model, k) @ np.r_[s, r],
                               atol=1e-6)


def test_unstable_model_is_a_clear_error():
    model = ClosedLoopModel(A_cl=[[0.1]], B=[[1.0]], C=[[1.0]], omega=1.0, states=["x"],
                            inputs=["v"], outputs=["y"])
    with pytest.raises(ModelError, match="not stable"):
        check_stable(model)
    with pytest.raises(ModelError, match="not stable"):
        harmonic_matrices(model, 1)


def test_singular_block_matrix_is_a_clear_error():
    # Eigenvalues at +-j omega: the periodic steady state at harmonic 1 does not exist.
    model = ClosedLoopModel(A_cl=[[0.0, 1.0], [-4.0, 0.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]],
                            omega=2.0, states=["x", "xd"], inputs=["v"], outputs=["y"])
    with pytest.raises(ModelError, match="singular"):
        harmonic_matrix(model, 1, check=False)
