"""Transfer of learned setpoint offsets against closed forms (a known linear G and disturbance)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilctool.core.identification.reference_id import SecondOrderDelay
from ilctool.core.learning.transfer import (
    Learned,
    disturbance,
    fit_disturbance,
    from_real,
    phase_shift,
    pool_fleet,
    rotate,
    rotate_covariance,
    to_real,
    transfer_harmonics,
)
from ilctool.errors import MismatchError

ORDER = 3
FITS = (SecondOrderDelay(3.0, 0.7, 0.05, lead_s=0.3), SecondOrderDelay(3.0, 0.7, 0.05, lead_s=0.3),
        SecondOrderDelay(5.0, 0.9, 0.02))


def response(omega: np.ndarray) -> np.ndarray:
    w = np.asarray(omega, dtype=np.float64)
    return np.column_stack([f.response(w) for f in FITS])


def gains(omega: float) -> np.ndarray:
    G = response(np.arange(ORDER + 1) * omega)
    G[0] = 1.0
    return G


# a figure-eight-like nominal: x at k = 1, y at k = 2, a constant height, and a k = 3 touch
NOMINAL = np.array([[0.1, -0.2, 1.0], [1.0, 0.0, 0.0], [0.0, -0.5j, 0.0], [0.05 + 0.02j, 0, 0]],
                   dtype=complex)


def disturbance_at(omega: float, coefficients: list[np.ndarray]) -> np.ndarray:
    """``D_k(w) = sum_m c_m w^m`` (complex, (ORDER + 1, 3)), row 0 real."""
    D = sum(c * omega**m for m, c in enumerate(coefficients))
    D = np.asarray(D, dtype=complex)
    D[0] = D[0].real
    return D


def converged(omega: float, D: np.ndarray, sd: float = 1e-4) -> Learned:
    """Corrections that cancel the error exactly at ``omega``: ``(G-1) N + G C + D = 0``."""
    G = gains(omega)
    C = -((G - 1.0) * NOMINAL + D) / G
    cov = [sd**2 * np.eye(3)] + [sd**2 * np.eye(6)] * ORDER
    return Learned(omega=omega, nominal=NOMINAL, correction=C,
                   predicted=np.zeros_like(C), covariance=cov, label=f"w{omega}")


def exact(omega: float, D: np.ndarray) -> np.ndarray:
    G = gains(omega)
    return -((G - 1.0) * NOMINAL + D) / G


rng = np.random.default_rng(3)
D0 = (rng.normal(size=(ORDER + 1, 3)) + 1j * rng.normal(size=(ORDER + 1, 3))) * 0.02
D1 = (rng.normal(size=(ORDER + 1, 3)) + 1j * rng.normal(size=(ORDER + 1, 3))) * 0.01
D2 = (rng.normal(size=(ORDER + 1, 3)) + 1j * rng.normal(size=(ORDER + 1, 3))) * 0.005


def test_real_layout_round_trip():
    y = np.array([1 + 2j, -3j, 0.5])
    np.testing.assert_array_equal(to_real(y), [1, 0, 0.5, -2, 3, 0])
    np.testing.assert_allclose(from_real(to_real(y)), y)


def test_disturbance_is_what_the_correction_cancelled():
    D = disturbance_at(0.7, [D0, D1])
    np.testing.assert_allclose(disturbance(converged(0.7, D), response), D, atol=1e-12)
    # a predicted error left over adds to it: E = (G - 1) N + G C + D
    learned = converged(0.7, D)
    P = np.full((ORDER + 1, 3), 0.003 - 0.001j)
    P[0] = 0.003
    with_left = Learned(0.7, NOMINAL, learned.correction, P, learned.covariance)
    np.testing.assert_allclose(disturbance(with_left, response), D + P, atol=1e-12)


def test_one_speed_constant_disturbance_transfers_exactly():
    D = disturbance_at(0.5, [D0])
    out = transfer_harmonics([converged(0.5, D)], response, 1.0)
    np.testing.assert_allclose(out.correction, exact(1.0, D), atol=1e-12)
    np.testing.assert_allclose(out.predicted, 0.0, atol=1e-12)
    assert out.disturbance.degree == 0
    # the covariance is widened by the unknown speed dependence: (|w - w1| / w1)^2 |D|^2
    var = np.diag(out.covariance[1])
    expected = (1.0 * to_real(D[1])) ** 2 + 1e-8
    np.testing.assert_allclose(var, expected, rtol=1e-3)


def test_two_speeds_linear_disturbance_transfers_exactly():
    learned = [converged(w, disturbance_at(w, [D0, D1])) for w in (0.5, 0.75)]
    out = transfer_harmonics(learned, response, 1.1)
    np.testing.assert_allclose(out.correction, exact(1.1, disturbance_at(1.1, [D0, D1])),
                               atol=1e-12)
    assert out.disturbance.degree == 1 and out.disturbance.chi2_reduced is None
    # uncertainty of a straight line through two points extrapolated: larger than at either
    assert np.all(np.diag(out.covariance[2]) > 1e-8)


def test_three_speeds_quadratic_disturbance_transfers_exactly_and_one_speed_does_not():
    D = [D0, D1, D2]
    learned = [converged(w, disturbance_at(w, D)) for w in (0.5, 0.75, 0.9)]
    out = transfer_harmonics(learned, response, 1.2)
    np.testing.assert_allclose(out.correction, exact(1.2, disturbance_at(1.2, D)), atol=1e-11)
    one = transfer_harmonics(learned[:1], response, 1.2)
    assert np.max(np.abs(one.correction - exact(1.2, disturbance_at(1.2, D)))) > 1e-3


def test_residuals_of_a_disturbance_no_quadratic_follows_are_large():
    D3 = D2 * 4
    coeffs = [D0, D1, D2, D3]
    learned = [converged(w, disturbance_at(w, coeffs)) for w in (0.4, 0.6, 0.8, 1.0, 1.2)]
    fit = fit_disturbance(learned, response, 1.3)
    assert fit.degree == 2 and fit.residuals_large
    smooth = [converged(w, disturbance_at(w, coeffs[:3])) for w in (0.4, 0.6, 0.8, 1.0, 1.2)]
    assert not fit_disturbance(smooth, response, 1.3).residuals_large


def test_orders_must_agree():
    a = converged(0.5, disturbance_at(0.5, [D0]))
    b = Learned(0.7, NOMINAL, a.correction[:2], a.predicted[:2], a.covariance[:2])
    with pytest.raises(MismatchError, match="different orders"):
        fit_disturbance([a, b], response, 1.0)


def test_phase_shift_and_rotation_bring_a_shifted_path_back():
    phi = 1.234
    # the same path, its phase 0 at another point: other(theta) = ref(theta + phi)
    shifted = NOMINAL * np.exp(1j * np.arange(ORDER + 1) * phi)[:, None]
    found, misfit = phase_shift(NOMINAL, shifted)
    assert abs(found - phi) < 1e-6 and misfit < 1e-6
    np.testing.assert_allclose(rotate(shifted, found), NOMINAL, atol=1e-6)
    # the covariance of [a; b] rotates with the coefficients
    rng_ = np.random.default_rng(1)
    samples = rng_.normal(size=(20000, 6)) @ np.diag([1, 2, 3, 0.5, 1, 4])
    P = np.cov(samples, rowvar=False)
    rotated = np.array([to_real(rotate(np.vstack([np.zeros(3), from_real(s)]), phi)[1])
                        for s in samples])
    np.testing.assert_allclose(rotate_covariance(P, 1, phi), np.cov(rotated, rowvar=False),
                               atol=1e-9)
    other = NOMINAL.copy()
    other[1, 0] = 1.3
    assert phase_shift(NOMINAL, other)[1] > 0.1


def test_fleet_pools_the_mean_disturbance_and_its_spread():
    rng_ = np.random.default_rng(9)
    omega = 0.8
    Ds = [disturbance_at(omega, [D0 + 0.01 * (rng_.normal(size=D0.shape)
                                             + 1j * rng_.normal(size=D0.shape))])
          for _ in range(6)]
    out = pool_fleet([converged(omega, D) for D in Ds], response)
    mean = np.mean(Ds, axis=0)
    np.testing.assert_allclose(out.correction, exact(omega, mean), atol=1e-12)
    vecs = np.array([to_real(D[2]) for D in Ds])
    np.testing.assert_allclose(out.spread[2], np.cov(vecs, rowvar=False) * (1 + 1 / 6),
                               atol=1e-15)
    np.testing.assert_allclose(out.covariance[2], out.spread[2] + 1e-8 * np.eye(6), atol=1e-15)
    with pytest.raises(MismatchError, match="at least two"):
        pool_fleet([converged(omega, Ds[0])], response)
    with pytest.raises(MismatchError, match="different speeds"):
        pool_fleet([converged(omega, Ds[0]), converged(1.5 * omega, Ds[1])], response)


def test_transfer_with_the_wrong_model_errs_by_the_model_error_only():
    # truth G, model G * (1 + 5 %): the disturbance estimate absorbs the model error at w1
    D = disturbance_at(0.5, [D0])
    learned = converged(0.5, D)

    def wrong(omega: np.ndarray) -> np.ndarray:
        return response(omega) * 1.05

    out = transfer_harmonics([learned], wrong, 0.5)
    # at the learned speed itself the transfer gives back the learned correction
    np.testing.assert_allclose(out.correction[1:], learned.correction[1:], atol=1e-12)
    assert math.isfinite(float(np.abs(out.correction).sum()))
