"""The Kalman estimate of the repeatable error (ilctool.core.learning.kalman) against closed
forms."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilctool.core.learning.kalman import (
    MIN_SE,
    correct,
    measurement_covariance,
    model_covariance,
    pooled_covariance,
    predict,
    predicted_covariance,
)
from ilctool.core.types import FourierFit


def _fit(a0_se, a_se, b_se):
    p = len(a0_se)
    return FourierFit(order=1, omega=4.0, outputs=tuple("uvw"[:p]), a0=np.zeros(p),
                      a=np.zeros((1, p)), b=np.zeros((1, p)), a0_se=a0_se, a_se=[a_se],
                      b_se=[b_se])


def test_without_prior_the_measurement_is_taken_as_it_is():
    y, R = np.array([0.1, -0.2]), np.diag([1e-4, 4e-4])
    est = correct(None, y, R)
    np.testing.assert_array_equal(est.estimate, y)
    np.testing.assert_array_equal(est.covariance, R)
    np.testing.assert_array_equal(est.gain, np.eye(2))
    assert est.innovation is None


def test_constant_error_without_process_noise_is_the_running_mean():
    """q = 0 and equal noise: the filter is the running mean, gain 1/(i+1), variance r/(i+1)."""
    rng = np.random.default_rng(3)
    r = 0.01**2
    ys = 0.05 + 0.01 * rng.normal(size=12)
    est = correct(None, ys[:1], np.array([[r]]))
    for i in range(1, 12):
        prior = (est.estimate, predicted_covariance(est.covariance, 0.0))
        est = correct(prior, ys[i:i + 1], np.array([[r]]))
        np.testing.assert_allclose(est.gain, [[1 / (i + 1)]], rtol=1e-12)
        np.testing.assert_allclose(est.estimate, [ys[:i + 1].mean()], rtol=1e-12)
        np.testing.assert_allclose(est.covariance, [[r / (i + 1)]], rtol=1e-12)


def test_process_noise_gives_the_steady_state_gain_of_the_random_walk():
    """Scalar random walk: the prior variance converges to P = (Q + sqrt(Q^2 + 4 Q R)) / 2."""
    q, r = 0.002, 0.005**2
    est = correct(None, np.zeros(1), np.array([[r]]))
    for _ in range(200):
        P = predicted_covariance(est.covariance, q)
        est = correct((est.estimate, P), np.zeros(1), np.array([[r]]))
    Q = q * q
    P_ss = (Q + np.sqrt(Q * Q + 4 * Q * r)) / 2
    np.testing.assert_allclose(est.gain, [[P_ss / (P_ss + r)]], rtol=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 6))
def test_joseph_form_equals_the_information_form(seed, n):
    """P+ (Joseph) equals (P^-1 + R^-1)^-1 and x+ the information-weighted mean."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    P = A @ A.T + 0.1 * np.eye(n)
    R = np.diag(rng.uniform(0.1, 2.0, n))
    x, y = rng.normal(size=n), rng.normal(size=n)
    est = correct((x, P), y, R)
    info = np.linalg.inv(P) + np.linalg.inv(R)
    np.testing.assert_allclose(est.covariance, np.linalg.inv(info), rtol=1e-8, atol=1e-10)
    mean = np.linalg.solve(info, np.linalg.solve(P, x) + np.linalg.solve(R, y))
    np.testing.assert_allclose(est.estimate, mean, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(est.innovation_cov, P + R)


def test_measurement_covariance_pools_cosine_and_sine_and_floors():
    fit = _fit([0.001, 0.0, 0.003], [0.003, 0.0, 0.001], [0.001, 0.0, 0.007])
    np.testing.assert_allclose(np.diag(measurement_covariance(fit, 0)),
                               [1e-6, MIN_SE**2, 9e-6])
    pooled = [(9e-6 + 1e-6) / 2, MIN_SE**2, (1e-6 + 49e-6) / 2]
    np.testing.assert_allclose(np.diag(measurement_covariance(fit, 1)), pooled * 2)


def test_model_uncertainty_adds_the_variance_of_j_delta():
    """Monte Carlo: J with independent entry errors J_se, applied to a known delta."""
    rng = np.random.default_rng(0)
    J_se = rng.uniform(0.0, 0.1, size=(4, 3))
    delta = np.array([0.5, -1.0, 2.0])
    draws = (rng.normal(size=(100_000, 4, 3)) * J_se) @ delta
    Sigma = model_covariance(J_se, delta)
    np.testing.assert_allclose(np.diag(Sigma), draws.var(axis=0), rtol=0.03)
    P = predicted_covariance(np.eye(4) * 1e-4, 0.01, J_se, delta)
    np.testing.assert_allclose(P, np.eye(4) * (1e-4 + 1e-4) + Sigma)


def test_predict_adds_the_models_change():
    J = np.array([[1.0, 2.0], [0.0, 1.0]])
    np.testing.assert_allclose(predict([1.0, 1.0], J, [0.5, -1.0]), [-0.5, 0.0])


def test_inflate_makes_the_prior_cover_the_innovation():
    """After inflation S_jj >= nu_j^2: the coefficient that moved gets a gain near one, the
    others keep theirs."""
    from ilctool.core.learning.kalman import inflate

    P = np.diag([1e-6, 1e-6])
    R = np.diag([1e-4, 1e-4])
    nu = np.array([0.1, 0.001])
    Pi = inflate(P, nu, R)
    np.testing.assert_allclose(np.diag(Pi + R), [0.01, 1e-4 + 1e-6])
    est = correct((np.zeros(2), Pi), nu, R)
    assert est.gain[0, 0] == pytest.approx(1 - 1e-4 / 0.01)
    assert est.gain[1, 1] == pytest.approx(1e-6 / (1e-6 + 1e-4))


def test_model_uncertainty_widens_the_prior_after_a_large_step():
    """The same posterior, a large step: with J_se the next prior is wider, so the next gain
    is larger (the filter trusts the measurement more after an uncertain prediction)."""
    P = np.eye(2) * 1e-6
    R = np.eye(2) * 1e-4
    delta = np.array([1.0, -2.0])
    J_se = np.full((2, 2), 0.01)
    narrow = correct((np.zeros(2), predicted_covariance(P, 0.0)), np.ones(2), R)
    wide = correct((np.zeros(2), predicted_covariance(P, 0.0, J_se, delta)), np.ones(2), R)
    assert np.all(np.diag(wide.gain) > 5 * np.diag(narrow.gain))


def test_pooled_covariance_is_the_mean_over_the_flights():
    rng = np.random.default_rng(8)
    Rs = [[np.diag(rng.uniform(1e-6, 1e-4, size=n)) for n in (3, 6)] for _ in range(5)]
    pool = pooled_covariance(Rs[0], None, 0)
    for i in range(1, 5):
        pool = pooled_covariance(Rs[i], pool, i)
        for k in range(2):
            np.testing.assert_allclose(pool[k], np.mean([R[k] for R in Rs[:i + 1]], axis=0),
                                       rtol=1e-12)
    # shapes that do not fit (another run's record): start again from the fit's own
    fresh = pooled_covariance([np.eye(2)], pool, 5)
    np.testing.assert_array_equal(fresh[0], np.eye(2))


# ------------------------------------------------------------- the model's error, learned jointly

def test_basis_of_a_harmonic_response_is_its_real_and_imaginary_parts():
    from ilctool.core.learning.kalman import corrected_jacobian, jacobian_basis
    from ilctool.core.types import complex_to_harmonic, harmonic_to_complex

    rng = np.random.default_rng(0)
    G = rng.normal(size=(3, 2)) + 1j * rng.normal(size=(3, 2))
    J = complex_to_harmonic(G)
    B = jacobian_basis(J, 1)
    assert B.shape == (12, 6, 4)                      # 2 p m parameters
    theta = rng.normal(size=12)
    dJ = corrected_jacobian(J, B, theta) - J          # any theta stays a harmonic response
    np.testing.assert_allclose(complex_to_harmonic(harmonic_to_complex(dJ)), dJ, atol=1e-15)
    np.testing.assert_allclose(harmonic_to_complex(dJ), (theta[0::2] + 1j * theta[1::2])
                               .reshape(3, 2), atol=1e-15)
    # k = 0, or a general J_k: every entry
    assert jacobian_basis(J, 0).shape == (24, 6, 4)
    assert jacobian_basis(J + 1e-3 * rng.normal(size=J.shape), 1).shape == (24, 6, 4)


def test_parameter_prior_is_the_entries_variance():
    from ilctool.core.learning.kalman import jacobian_basis, parameter_covariance

    se = np.array([[0.1, 0.2], [0.3, 0.4]])
    P = parameter_covariance(jacobian_basis(np.ones((2, 2)), 0), se)
    np.testing.assert_allclose(np.diag(P), se.ravel() ** 2)


def test_joint_update_without_model_uncertainty_is_the_plain_update():
    from ilctool.core.learning.kalman import correct_joint

    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    P, R = A @ A.T, np.diag(rng.uniform(0.5, 2, size=4))
    x, y = rng.normal(size=4), rng.normal(size=4)
    Pz = np.zeros((7, 7))
    Pz[:4, :4] = P
    joint = correct_joint((np.r_[x, 0.1, 0.2, 0.3], Pz), y, R)
    plain = correct((x, P), y, R)
    np.testing.assert_allclose(joint.estimate, plain.estimate, rtol=1e-12)
    np.testing.assert_allclose(joint.covariance, plain.covariance, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(joint.parameters, [0.1, 0.2, 0.3])


def test_joint_filter_with_a_known_error_is_recursive_least_squares():
    """With the error before the step known exactly (P_xx = 0) and a prior shared by the rows
    of J, the learned correction is refinement.rls_update's (an independent formula)."""
    from ilctool.core.identification.refinement import rls_update
    from ilctool.core.learning.kalman import correct_joint, corrected_jacobian, jacobian_basis

    rng = np.random.default_rng(2)
    n, m, s2 = 3, 2, 0.01
    J = rng.normal(size=(n, m))
    Pc = np.diag([0.3, 0.5])                       # covariance of each row of J
    B = jacobian_basis(J, 0)
    Pz = np.zeros((n + n * m, n + n * m))
    Pz[n:, n:] = np.kron(np.eye(n), Pc)
    J_rls, P_rls, theta = J.copy(), Pc.copy(), np.zeros(n * m)
    x = rng.normal(size=n)
    for _ in range(3):
        dc, de = rng.normal(size=m), rng.normal(size=n)
        D = np.einsum("jab,b->aj", B, dc)
        F = np.eye(n + n * m)
        F[:n, n:] = D
        P = F @ Pz @ F.T
        z = np.r_[x + corrected_jacobian(J, B, theta) @ dc, theta]
        est = correct_joint((z, P), x + de, s2 * np.eye(n))
        theta = est.parameters
        Pz = est.joint_covariance.copy()
        Pz[:n, :] = 0.0
        Pz[:, :n] = 0.0                              # the next error known exactly again
        J_rls, P_rls = rls_update(J_rls, P_rls, dc, de, noise_var=s2)
    np.testing.assert_allclose(corrected_jacobian(J, B, theta), J_rls, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Pz[n:, n:], np.kron(np.eye(n), P_rls), rtol=1e-10, atol=1e-14)


def test_predict_joint_carries_the_correction_into_the_prediction():
    from ilctool.core.learning.kalman import jacobian_basis, predict_joint

    J = np.array([[1.0, 0.0], [0.0, 2.0]])
    B = jacobian_basis(J, 0)
    theta = np.array([0.5, 0.0, 0.0, -1.0])
    P = np.eye(6) * 0.01
    x, Pm = predict_joint(np.zeros(2), theta, P, J, B, np.array([1.0, 1.0]), 0.1, 0.02 * np.eye(4))
    np.testing.assert_allclose(x, [1.5, 1.0])
    F = np.eye(6)
    F[:2, 2:] = [[1, 1, 0, 0], [0, 0, 1, 1]]
    expect = F @ P @ F.T
    expect[:2, :2] += 0.01 * np.eye(2)
    expect[2:, 2:] += 0.02 * np.eye(4)
    np.testing.assert_allclose(Pm, expect)
