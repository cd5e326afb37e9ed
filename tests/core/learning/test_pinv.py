"""The learning law: Eq. 25 and the convergence properties of Eqs. 26-35."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.learning.pinv import law_update, pinv_step, update_from_jacobians
from ilctool.core.types import Corrections, FourierFit, HarmonicModel
from ilctool.errors import CorrectionsError, MismatchError
from tests.core.conftest import random_model

gammas = st.floats(0.05, 1.0)
seeds = st.integers(0, 2**32 - 1)


def _full_rank(rng, rows, cols):
    U, _ = np.linalg.qr(rng.normal(size=(rows, rows)))
    V, _ = np.linalg.qr(rng.normal(size=(cols, cols)))
    S = np.zeros((rows, cols))
    r = min(rows, cols)
    S[:r, :r] = np.diag(rng.uniform(0.3, 3.0, r))
    return U @ S @ V.T


@settings(max_examples=50, deadline=None)
@given(seed=seeds, gamma=gammas, rows=st.integers(1, 4), extra=st.integers(0, 3))
def test_right_invertible_contracts_by_one_minus_gamma(seed, gamma, rows, extra):
    """Eq. 28: with J right-invertible (full row rank), e^i = (1 - gamma) e^(i-1) exactly."""
    rng = np.random.default_rng(seed)
    J = _full_rank(rng, rows, rows + extra)
    e = rng.normal(size=rows)
    c = np.zeros(rows + extra)
    for _ in range(5):
        d = pinv_step(J, e, gamma)
        c += d
        e_next = e + J @ d
        np.testing.assert_allclose(e_next, (1 - gamma) * e, rtol=1e-9, atol=1e-12)
        e = e_next


@settings(max_examples=50, deadline=None)
@given(seed=seeds, gamma=gammas, cols=st.integers(1, 3), extra=st.integers(1, 3))
def test_tall_j_eigenvalues(seed, gamma, cols, extra):
    """Eq. 35: eig(I - gamma J pinv(J)) are 1 - gamma (rank J times) and 1 (the rest)."""
    rng = np.random.default_rng(seed)
    rows = cols + extra
    J = _full_rank(rng, rows, cols)
    T = np.eye(rows) - gamma * J @ np.linalg.pinv(J)
    eig = np.sort(np.linalg.eigvals(T).real)
    expected = np.sort(np.r_[np.full(cols, 1 - gamma), np.ones(extra)])
    np.testing.assert_allclose(eig, expected, atol=1e-9)
    # and the iteration realises exactly that map
    e = rng.normal(size=rows)
    np.testing.assert_allclose(e + J @ pinv_step(J, e, gamma), T @ e, atol=1e-10)


@settings(max_examples=50, deadline=None)
@given(seed=seeds, rows=st.integers(1, 3), extra=st.integers(1, 3))
def test_wide_j_gives_min_norm_correction(seed, rows, extra):
    rng = np.random.default_rng(seed)
    J = _full_rank(rng, rows, rows + extra)
    e = rng.normal(size=rows)
    d = pinv_step(J, e, 1.0)
    np.testing.assert_allclose(J @ d, -e, atol=1e-10)  # cancels the error in one step
    # any other exact solution d + z, z in null(J), is longer
    null = np.linalg.svd(J)[2][rows:].T
    z = null @ rng.normal(size=null.shape[1])
    assert np.linalg.norm(d) <= np.linalg.norm(d + z) + 1e-12
    assert np.allclose(null.T @ d, 0, atol=1e-10)


def test_rank_deficient_j_does_not_crash_and_leaves_unreachable_error():
    J = np.array([[1.0, 2.0], [2.0, 4.0]])  # rank 1
    e = np.array([1.0, 0.0])
    d = pinv_step(J, e, 0.5)
    assert np.all(np.isfinite(d))
    e_next = e + J @ d
    u = np.array([1.0, 2.0]) / np.sqrt(5)
    assert u @ e_next == pytest.approx(0.5 * (u @ e))  # range component shrinks by 1-gamma
    w = np.array([2.0, -1.0]) / np.sqrt(5)
    assert w @ e_next == pytest.approx(w @ e)  # the rest stays


@pytest.mark.parametrize("gamma", [0.0, -0.1, 1.5, float("nan")])
def test_gamma_out_of_range(gamma):
    with pytest.raises(CorrectionsError, match="gamma"):
        pinv_step(np.eye(2), np.ones(2), gamma)


def _fit_for(model, order, rng):
    p = model.n_outputs
    z = np.zeros((order, p))
    return FourierFit(order=order, omega=model.omega, outputs=model.outputs,
                      a0=rng.normal(size=p), a=rng.normal(size=(order, p)),
                      b=rng.normal(size=(order, p)), a0_se=np.zeros(p), a_se=z, b_se=z)


def test_update_equals_minus_gamma_pinv_j_e_per_harmonic():
    rng = np.random.default_rng(7)
    model = random_model(rng, 6, 2, 3, omega=-4.0)
    fit = _fit_for(model, 2, rng)
    prev = Corrections(iteration=3, order=2, omega=model.omega, inputs=model.inputs,
                       r0=rng.normal(size=2), r=rng.normal(size=(2, 2)), s=rng.normal(size=(2, 2)))
    res = law_update(fit, model, prev, gamma=0.3)
    c = res.corrections
    Js = harmonic_matrices(model, 2)
    np.testing.assert_allclose(c.r0 - prev.r0, -0.3 * np.linalg.pinv(Js[0], rcond=1e-6) @ fit.a0)
    for k in (1, 2):
        e = np.r_[fit.a[k - 1], fit.b[k - 1]]
        d = -0.3 * np.linalg.pinv(Js[k], rcond=1e-6) @ e
        np.testing.assert_allclose(np.r_[c.s[k - 1], c.r[k - 1]] - prev.harmonic_vector(k), d)
        np.testing.assert_allclose(np.r_[c.predicted["a"][k - 1], c.predicted["b"][k - 1]],
                                   e + Js[k] @ d)
    assert c.iteration == 4 and c.method == "pinv" and c.gamma == 0.3


def test_learning_loop_on_the_true_linear_system_converges():
    """Closed loop of the law with the true J (square, invertible): error shrinks by (1-g)^i."""
    rng = np.random.default_rng(8)
    model = random_model(rng, 5, 3, 3, omega=2.0)
    Js = harmonic_matrices(model, 1)
    d0, d1 = rng.normal(size=3), rng.normal(size=6)  # repeatable disturbance coefficients
    corr = None
    for i in range(10):
        c0 = np.zeros(3) if corr is None else corr.r0
        c1 = np.zeros(6) if corr is None else corr.harmonic_vector(1)
        e0, e1 = d0 + Js[0] @ c0, d1 + Js[1] @ c1
        fit = FourierFit(order=1, omega=2.0, outputs=model.outputs, a0=e0, a=[e1[:3]],
                         b=[e1[3:]], a0_se=np.zeros(3), a_se=np.zeros((1, 3)),
                         b_se=np.zeros((1, 3)))
        np.testing.assert_allclose(np.linalg.norm(np.r_[e0, e1]),
                                   0.7**i * np.linalg.norm(np.r_[d0, d1]), rtol=1e-8)
        corr = law_update(fit, model, corr, gamma=0.3).corrections


def test_mismatches_are_named():
    rng = np.random.default_rng(9)
    model = random_model(rng, 4, 2, 2, omega=3.0)
    fit = _fit_for(model, 1, rng)
    bad_outputs = FourierFit(order=1, omega=3.0, outputs=("u", "v"), a0=fit.a0, a=fit.a, b=fit.b,
                             a0_se=fit.a0_se, a_se=fit.a_se, b_se=fit.b_se)
    with pytest.raises(MismatchError, match="fit outputs"):
        law_update(bad_outputs, model)
    bad_omega = FourierFit(order=1, omega=-3.0, outputs=model.outputs, a0=fit.a0, a=fit.a,
                           b=fit.b, a0_se=fit.a0_se, a_se=fit.a_se, b_se=fit.b_se)
    with pytest.raises(MismatchError, match="omega"):
        law_update(bad_omega, model)
    prev = Corrections.zero(2, 3.0, model.inputs)
    with pytest.raises(MismatchError, match="order"):
        law_update(fit, model, prev)
    prev = Corrections.zero(1, 3.0, ("a", "b"))
    with pytest.raises(MismatchError, match="inputs"):
        law_update(fit, model, prev)
    with pytest.raises(MismatchError, match="J_1 has shape"):
        update_from_jacobians(fit, [np.zeros((2, 2)), np.zeros((3, 4))], inputs=model.inputs,
                              omega=3.0)
    with pytest.raises(CorrectionsError, match="unknown update method"):
        law_update(fit, model, method="magic")


def test_unknown_method_lists_every_method_and_cvxpy_is_registered_without_import():
    import subprocess
    import sys

    code = ("import sys\n"
            "from ilctool.core.learning.pinv import METHODS\n"
            "print(sorted(METHODS), 'ilctool.core.learning.regularized' in sys.modules, "
            "'cvxpy' in sys.modules)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert res.stdout.strip() == "['cvxpy', 'pinv'] False False"
    zero = np.zeros((0, 1))
    fit = FourierFit(order=0, omega=3.0, outputs=("u",), a0=np.array([0.1]), a=zero, b=zero,
                     a0_se=np.zeros(1), a_se=zero, b_se=zero)
    model = HarmonicModel(omega=3.0, inputs=("a",), outputs=("u",), J0=np.eye(1),
                          J=np.zeros((0, 2, 2)))
    with pytest.raises(CorrectionsError, match=r"unknown update method 'magic'; choose one "
                                               r"of: cvxpy, pinv$"):
        law_update(fit, model, method="magic")
