"""Fourier series fit: closed forms, numpy FFT, statistical coverage of the standard errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from ilctool.core.fourier import design_matrix, evaluate_series, fit_series, pack, unpack
from ilctool.errors import FitError


def test_design_matrix_columns():
    th = np.array([0.0, np.pi / 2])
    X = design_matrix(th, 2)
    np.testing.assert_allclose(X[0], [1, 1, 0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(X[1], [1, 0, 1, -1, 0], atol=1e-15)


def test_pack_unpack_roundtrip():
    rng = np.random.default_rng(1)
    a0, a, b = rng.normal(size=3), rng.normal(size=(2, 3)), rng.normal(size=(2, 3))
    r0, ra, rb = unpack(pack(a0, a, b))
    np.testing.assert_array_equal(r0, a0)
    np.testing.assert_array_equal(ra, a)
    np.testing.assert_array_equal(rb, b)


def test_matches_numpy_fft_on_uniform_grid():
    rng = np.random.default_rng(2)
    n = 64
    th = 2 * np.pi * np.arange(n) / n
    y = rng.normal(size=n)
    fit = fit_series(th, y, order=3)
    F = np.fft.rfft(y) / n
    assert fit.a0[0] == pytest.approx(F[0].real, abs=1e-12)
    for k in range(1, 4):
        assert fit.a[k - 1, 0] == pytest.approx(2 * F[k].real, abs=1e-12)
        assert fit.b[k - 1, 0] == pytest.approx(-2 * F[k].imag, abs=1e-12)


@settings(max_examples=50, deadline=None)
@given(order=st.integers(0, 4), p=st.integers(1, 3), seed=st.integers(0, 2**32 - 1))
def test_exact_recovery_uneven_partial_coverage(order, p, seed):
    rng = np.random.default_rng(seed)
    a0, a, b = rng.normal(size=p), rng.normal(size=(order, p)), rng.normal(size=(order, p))
    # 1.7 periods, random uneven spacing: no FFT would do this.
    th = np.sort(rng.uniform(0.3, 0.3 + 1.7 * 2 * np.pi, size=20 * (2 * order + 1)))
    y = evaluate_series(th, a0, a, b)
    fit = fit_series(th, y, order)
    np.testing.assert_allclose(fit.a0, a0, atol=1e-9)
    np.testing.assert_allclose(fit.a, a, atol=1e-9)
    np.testing.assert_allclose(fit.b, b, atol=1e-9)
    assert np.all(fit.residual_rms < 1e-9)


def _noisy_circles(rng, a0, a, b, n_circles, noise, circle_sigma):
    ths, ys, gs = [], [], []
    for c in range(n_circles):
        n = int(rng.integers(60, 120))
        th = 2 * np.pi * c + np.sort(rng.uniform(0, 2 * np.pi, size=n))
        # A per-circle random offset of every coefficient (non-repeated error) plus white noise.
        da0 = a0 + circle_sigma * rng.normal(size=a0.shape)
        da = a + circle_sigma * rng.normal(size=a.shape)
        db = b + circle_sigma * rng.normal(size=b.shape)
        ys.append(evaluate_series(th, da0, da, db) + noise * rng.normal(size=(n, a0.size)))
        ths.append(th)
        gs.append(np.full(n, c))
    return np.concatenate(ths), np.concatenate(ys), np.concatenate(gs)


@pytest.mark.parametrize("n_circles", [3, 6])
def test_standard_errors_have_nominal_coverage(n_circles):
    """|estimate - truth| / se follows Student's t with M-1 degrees of freedom."""
    rng = np.random.default_rng(1234 + n_circles)
    a0, a, b = np.array([0.2, -0.1]), np.array([[0.3, 0.05]]), np.array([[-0.4, 0.1]])
    t_crit = stats.t.ppf(0.975, n_circles - 1)
    hits = total = 0
    for _ in range(300):
        th, y, g = _noisy_circles(rng, a0, a, b, n_circles, noise=0.02, circle_sigma=0.01)
        fit = fit_series(th, y, 1, groups=g)
        assert fit.n_groups == n_circles
        for est, se, true in ((fit.a0, fit.a0_se, a0), (fit.a, fit.a_se, a), (fit.b, fit.b_se, b)):
            hits += int(np.sum(np.abs(est - true) <= t_crit * se))
            total += est.size
    coverage = hits / total
    assert 0.93 <= coverage <= 0.97, coverage


def test_single_circle_standard_errors_coverage():
    rng = np.random.default_rng(99)
    a0, a, b = np.array([0.1]), np.array([[0.2]]), np.array([[0.3]])
    hits = total = 0
    for _ in range(400):
        th = np.sort(rng.uniform(0, 2 * np.pi, 80))
        y = evaluate_series(th, a0, a, b) + 0.05 * rng.normal(size=(80, 1))
        fit = fit_series(th, y, 1)
        for est, se, true in ((fit.a0, fit.a0_se, a0), (fit.a, fit.a_se, a), (fit.b, fit.b_se, b)):
            hits += int(np.sum(np.abs(est - true) <= 1.96 * se))
            total += est.size
    assert 0.93 <= hits / total <= 0.97


def test_poor_phase_coverage_is_an_error():
    th = np.linspace(0, 0.01, 50)  # a sliver of phase cannot separate cos and sin
    with pytest.raises(FitError, match="phase coverage"):
        fit_series(th, np.sin(th), 1)


def test_too_few_samples_and_nan():
    with pytest.raises(FitError, match="samples cannot determine"):
        fit_series(np.array([0.0, 1.0]), np.array([1.0, 2.0]), 1)
    with pytest.raises(FitError, match="NaN"):
        fit_series(np.linspace(0, 6, 30), np.full(30, np.nan), 1)
    with pytest.raises(FitError, match="samples but y"):
        fit_series(np.linspace(0, 6, 30), np.zeros(29), 1)


def test_single_circle_newey_west_accounts_for_autocorrelation():
    """AR(1) residuals (correlation 0.9 per sample): the white-noise least-squares errors are
    far too small, the Newey-West ones close to honest; the methods are recorded."""
    from ilctool.core.fourier import hac_lags

    rng = np.random.default_rng(5)
    a0, a, b = np.array([0.1]), np.array([[0.2]]), np.array([[0.3]])
    rho, n = 0.9, 600
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    hits = {"least-squares": 0, "newey-west": 0}
    total = 0
    for _ in range(150):
        e = np.empty(n)
        e[0] = rng.normal()
        for i in range(1, n):
            e[i] = rho * e[i - 1] + np.sqrt(1 - rho**2) * rng.normal()
        y = evaluate_series(th, a0, a, b) + 0.05 * e[:, None]
        for method in hits:
            fit = fit_series(th, y, 1, single_se=method)
            assert fit.se_method == method and fit.n_groups == 1
            assert (fit.se_lags is not None) == (method == "newey-west")
            est = np.r_[fit.a0 - a0, fit.a[0] - a[0], fit.b[0] - b[0]]
            se = np.r_[fit.a0_se, fit.a_se[0], fit.b_se[0]]
            hits[method] += int(np.sum(np.abs(est) <= 1.96 * se))
        total += 3
    assert hits["least-squares"] / total < 0.5
    assert hits["newey-west"] / total > 0.8
    # the bandwidth follows the correlation time (1/e at lag ~9.5): about 3 x that
    assert 20 <= hac_lags(e) <= 40
    with pytest.raises(FitError, match="single_se"):
        fit_series(th, y, 1, single_se="bootstrap")


def test_circle_spread_is_recorded():
    th = np.tile(np.linspace(0, 2 * np.pi, 50, endpoint=False), 3)
    g = np.repeat([0, 1, 2], 50)
    y = np.sin(th) + 0.01 * np.random.default_rng(0).normal(size=th.size)
    fit = fit_series(th, y, 1, groups=g, single_se="newey-west")
    assert fit.se_method == "circle-spread" and fit.se_lags is None
