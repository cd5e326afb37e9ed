"""FourierSeries: closed-form derivatives, the shift identity, evaluation against a direct sum,
and the types that are or hold one (fit results, path models, nominal paths, error fits)."""

from __future__ import annotations

import doctest
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import ilctool.core.series as series_module
from ilctool.core.fourier import SeriesFit, fit_series
from ilctool.core.paths.nominal import NominalPath
from ilctool.core.series import FourierSeries
from ilctool.core.types import Corrections, FourierFit
from ilctool.errors import FitError


def random_series(rng: np.random.Generator, order: int, p: int) -> FourierSeries:
    return FourierSeries(rng.normal(size=p), rng.normal(size=(order, p)),
                         rng.normal(size=(order, p)))


def direct_sum(s: FourierSeries, theta: np.ndarray, m: int = 0, w: float = 1.0) -> np.ndarray:
    """d^m/dt^m of the series by the textbook sum: d^m cos(k th) / d th^m = k^m cos(k th +
    m pi/2), likewise for sin, times (d th / dt)^m = w^m."""
    out = np.zeros((theta.size, s.n_outputs)) + (s.a0 if m == 0 else 0.0)
    for k in range(1, s.order + 1):
        arg = k * theta + m * np.pi / 2
        out += (k * w) ** m * (np.cos(arg)[:, None] * s.a[k - 1] + np.sin(arg)[:, None]
                               * s.b[k - 1])
    return out


# -------------------------------------------------------------------------------- closed forms
def test_derivatives_of_a_known_trig_polynomial():
    # y = 1 + 3 sin t + 2 cos 2t
    y = FourierSeries([1.0], [[0.0], [2.0]], [[3.0], [0.0]])
    t = np.linspace(-4.0, 9.0, 101)
    closed = [1 + 3 * np.sin(t) + 2 * np.cos(2 * t),
              3 * np.cos(t) - 4 * np.sin(2 * t),
              -3 * np.sin(t) - 8 * np.cos(2 * t),
              -3 * np.cos(t) + 16 * np.sin(2 * t),
              3 * np.sin(t) + 32 * np.cos(2 * t)]
    for m, want in enumerate(closed):
        np.testing.assert_allclose(y.evaluate(t, m)[:, 0], want, rtol=0, atol=1e-12)
        # the same in time with theta = w t: a factor w^m
        w = -2.5
        np.testing.assert_allclose(y.evaluate(t, m, phase_rate=w)[:, 0], w**m * want,
                                   rtol=0, atol=1e-10)


def test_circle_position_velocity_acceleration():
    R, w = 0.7, 2 * np.pi / 3.0
    circle = FourierSeries([0.1, -0.2, 1.0], [[R, 0.0, 0.0]], [[0.0, R, 0.0]])
    t = np.linspace(0.0, 3.0, 31)
    th = w * t
    np.testing.assert_allclose(circle.evaluate(th),
                               np.column_stack([0.1 + R * np.cos(th), -0.2 + R * np.sin(th),
                                                np.ones_like(th)]), atol=1e-15)
    v = circle.evaluate(th, 1, phase_rate=w)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), R * w, rtol=1e-14)
    acc = circle.evaluate(th, 2, phase_rate=w)
    pos = circle.evaluate(th) - circle.a0
    np.testing.assert_allclose(acc, -(w**2) * pos, atol=1e-14)  # centripetal


@settings(max_examples=40, deadline=None, derandomize=True)
@given(order=st.integers(0, 30), p=st.integers(1, 4), m=st.integers(0, 4),
       w=st.floats(-5.0, 5.0), seed=st.integers(0, 2**32 - 1))
def test_evaluate_equals_a_direct_numpy_sum(order, p, m, w, seed):
    rng = np.random.default_rng(seed)
    s = random_series(rng, order, p)
    theta = rng.uniform(-50.0, 50.0, size=37)
    scale = max(1.0, (order * abs(w)) ** m)
    np.testing.assert_allclose(s.evaluate(theta, m, phase_rate=w), direct_sum(s, theta, m, w),
                               rtol=0, atol=1e-11 * scale * max(order, 1))


def test_evaluate_keeps_the_shape_of_theta_and_blocks_long_inputs(monkeypatch):
    rng = np.random.default_rng(4)
    s = random_series(rng, 7, 2)
    theta = rng.uniform(0, 2 * np.pi, size=(5, 9))
    out = s.evaluate(theta)
    assert out.shape == (5, 9, 2)
    np.testing.assert_allclose(out.reshape(-1, 2), direct_sum(s, theta.reshape(-1)), atol=1e-13)
    assert s.evaluate(0.3).shape == (2,)
    monkeypatch.setattr(series_module, "EVALUATE_BLOCK", 20)  # blocks of 2 samples
    np.testing.assert_allclose(s.evaluate(theta), out, rtol=0, atol=1e-14)


def test_complex_coefficients_are_the_same_series():
    rng = np.random.default_rng(5)
    s = random_series(rng, 5, 3)
    c = s.complex_coefficients()
    theta = rng.uniform(0, 2 * np.pi, size=50)
    e = np.exp(1j * np.outer(theta, np.arange(s.order + 1)))
    np.testing.assert_allclose((e @ c).real, s.evaluate(theta), atol=1e-13)


# ------------------------------------------------------------------------------------- shift
@settings(max_examples=40, deadline=None, derandomize=True)
@given(order=st.integers(0, 12), phi=st.floats(-10.0, 10.0), seed=st.integers(0, 2**32 - 1))
def test_shift_identity(order, phi, seed):
    rng = np.random.default_rng(seed)
    s = random_series(rng, order, 3)
    theta = rng.uniform(-7, 7, size=25)
    moved = s.shifted(phi)
    # y'(theta + phi) = y(theta), for the series and each derivative
    for m in range(3):
        np.testing.assert_allclose(moved.evaluate(theta + phi, m), s.evaluate(theta, m),
                                   atol=1e-11 * max(order, 1) ** (m + 1))
    # shifts compose, and the norm of each harmonic is kept
    np.testing.assert_allclose(moved.shifted(-phi).vector(), s.vector(), atol=1e-12)
    np.testing.assert_allclose(moved.a**2 + moved.b**2, s.a**2 + s.b**2, atol=1e-12)


def test_shift_by_a_quarter_turn_turns_cos_into_sin():
    z = FourierSeries([0.0], [[1.0], [0.0]], [[0.0], [1.0]]).shifted(np.pi / 2)
    # cos(t - pi/2) = sin t, sin 2(t - pi/2) = -sin 2t
    np.testing.assert_allclose(z.a[:, 0], [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(z.b[:, 0], [1.0, -1.0], atol=1e-15)
    assert z.a0_se is None


# --------------------------------------------------------------------- vector, norms, addition
def test_harmonic_vector_and_norms():
    s = FourierSeries([0.1, 0.2], [[1.0, 2.0], [5.0, 6.0]], [[3.0, 4.0], [7.0, 8.0]])
    np.testing.assert_array_equal(s.harmonic(0), [0.1, 0.2])
    np.testing.assert_array_equal(s.harmonic(2), [5.0, 6.0, 7.0, 8.0])
    np.testing.assert_array_equal(s.vector(), [0.1, 0.2, 1, 2, 3, 4, 5, 6, 7, 8])
    assert s.norm() == pytest.approx(math.sqrt(0.05 + sum(k * k for k in range(1, 9))))
    norms = s.coefficient_norms()
    assert norms["a0"] == pytest.approx(math.hypot(0.1, 0.2))
    assert norms["a"] == pytest.approx([math.hypot(1, 2), math.hypot(5, 6)])
    assert norms["b"] == pytest.approx([math.hypot(3, 4), math.hypot(7, 8)])
    with pytest.raises(FitError, match="harmonic 3 outside 0..2"):
        s.harmonic(3)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(order=st.integers(0, 10), seed=st.integers(0, 2**32 - 1))
def test_parseval_on_a_uniform_grid(order, seed):
    rng = np.random.default_rng(seed)
    s = random_series(rng, order, 2)
    theta = 2 * np.pi * np.arange(4 * order + 8) / (4 * order + 8)
    mean_square = np.mean(np.sum(s.evaluate(theta) ** 2, axis=1))
    want = np.sum(s.a0**2) + 0.5 * (np.sum(s.a**2) + np.sum(s.b**2))
    assert mean_square == pytest.approx(want, rel=1e-12)


def test_addition_pads_the_lower_order():
    rng = np.random.default_rng(6)
    p, q = random_series(rng, 2, 3), random_series(rng, 5, 3)
    theta = rng.uniform(0, 2 * np.pi, size=40)
    total = p + q
    assert total.order == 5
    np.testing.assert_allclose(total.evaluate(theta), p.evaluate(theta) + q.evaluate(theta),
                               atol=1e-13)
    with pytest.raises(FitError, match="cannot add 1 components to 3"):
        p + random_series(rng, 1, 1)


# ---------------------------------------------------------------------------------- checking
def test_arrays_are_checked_and_frozen():
    s = FourierSeries([1.0, 2.0], [], [])
    assert s.order == 0 and s.a.shape == (0, 2)
    assert not s.a0.flags.writeable
    with pytest.raises(FitError, match=r"b has shape \(1, 3\), expected \(2, 3\)"):
        FourierSeries(np.zeros(3), np.zeros((2, 3)), np.zeros((1, 3)))
    with pytest.raises(FitError, match="a0 must be a"):
        FourierSeries(0.5, [[1.0]], [[1.0]])
    with pytest.raises(FitError, match="NaN or infinite"):
        FourierSeries([np.nan], [[1.0]], [[1.0]])
    with pytest.raises(FitError, match="together or none"):
        FourierSeries([0.0], [[1.0]], [[1.0]], a0_se=[0.1])
    with pytest.raises(FitError, match="negative standard errors"):
        FourierSeries([0.0], [[1.0]], [[1.0]], [0.1], [[-0.1]], [[0.1]])
    ok = FourierSeries([0.0], [[1.0]], [[1.0]], [np.inf], [[0.1]], [[0.1]])
    assert ok.a0_se is not None and np.isinf(ok.a0_se[0])
    with pytest.raises(FitError, match="derivative must be a non-negative integer"):
        s.evaluate([0.0], -1)
    with pytest.raises(FitError, match="phase_rate must be finite"):
        s.evaluate([0.0], 1, phase_rate=math.inf)


# ---------------------------------------------------------------- the types that are or hold one
def test_fit_series_returns_the_series_with_its_diagnostics():
    rng = np.random.default_rng(7)
    truth = random_series(rng, 3, 2)
    theta = np.sort(rng.uniform(0, 4 * np.pi, size=300))
    fit = fit_series(theta, truth.evaluate(theta), 3)
    assert isinstance(fit, SeriesFit) and isinstance(fit, FourierSeries)
    np.testing.assert_allclose(fit.vector(), truth.vector(), atol=1e-10)
    np.testing.assert_allclose(fit.evaluate(theta), truth.evaluate(theta), atol=1e-10)
    assert fit.a0_se is not None and fit.n_samples == 300 and fit.n_groups == 1
    assert fit.se_method == "least-squares" and not fit.residual_rms.flags.writeable
    with pytest.raises(FitError, match="standard errors"):
        SeriesFit(a0=[0.0], a=[[0.0]], b=[[0.0]], n_samples=1, n_groups=1, residual_rms=[0.0])


def test_error_fit_holds_the_series():
    fit = FourierFit(order=1, omega=2.0, outputs=("u", "v"), a0=[0.1, 0.2], a=[[0.3, 0.4]],
                     b=[[0.5, 0.6]], a0_se=[0.01, 0.01], a_se=[[0.01, 0.01]],
                     b_se=[[0.01, 0.01]])
    assert fit.series.a0 is fit.a0 and fit.series.b_se is fit.b_se
    np.testing.assert_array_equal(fit.vector(), fit.series.vector())
    assert fit.norm() == fit.series.norm()
    theta = np.linspace(0, 2 * np.pi, 9)
    np.testing.assert_array_equal(fit.evaluate(theta), fit.series.evaluate(theta))
    np.testing.assert_array_equal(fit.harmonic_error(1), [0.3, 0.4, 0.5, 0.6])
    with pytest.raises(FitError, match="fit: harmonic 2 outside 0..1"):
        fit.harmonic_error(2)


def test_nominal_path_evaluates_in_time_through_its_series():
    rng = np.random.default_rng(8)
    s = random_series(rng, 4, 3)
    path = NominalPath(2.5, s.a0, s.a, s.b)
    theta = rng.uniform(0, 2 * np.pi, size=20)
    for m in range(4):
        np.testing.assert_array_equal(path.evaluate(theta, m),
                                      path.series.evaluate(theta, m, phase_rate=path.omega))
        np.testing.assert_allclose(path.evaluate(theta, m), direct_sum(s, theta, m, path.omega),
                                   atol=1e-11 * path.omega**m * 4**m)
    shaped = path.shaped(np.ones(3), np.ones((6, 3)), np.zeros((6, 3)))
    np.testing.assert_allclose(shaped.evaluate(theta), (path.series + FourierSeries(
        np.ones(3), np.ones((6, 3)), np.zeros((6, 3)))).evaluate(theta), atol=1e-15)


def test_corrections_evaluate_is_the_series():
    rng = np.random.default_rng(9)
    s = random_series(rng, 3, 4)
    corr = Corrections(iteration=1, order=3, omega=1.0, inputs=("a", "b", "c", "d"),
                       r0=s.a0, r=s.a, s=s.b)
    theta = rng.uniform(0, 2 * np.pi, size=(3, 4))
    np.testing.assert_allclose(corr.evaluate(theta).reshape(-1, 4),
                               direct_sum(s, theta.reshape(-1)), atol=1e-13)


# ------------------------------------------------------------------------------- old names
def test_old_names_warn_and_are_the_new_types():
    import ilctool.core.fourier as fourier
    import ilctool.core.paths.period as period

    with pytest.warns(DeprecationWarning, match="PathModel is ilctool.core.series.FourierSeries"):
        assert period.PathModel is FourierSeries
    with pytest.warns(DeprecationWarning, match="SeriesCoefficients is"):
        assert fourier.SeriesCoefficients is SeriesFit
    model = FourierSeries([0.0, 0.0, 1.0], [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    theta = np.linspace(0, 6, 7)
    with pytest.warns(DeprecationWarning, match="evaluate"):
        np.testing.assert_array_equal(model.position(theta), model.evaluate(theta))
    with pytest.warns(DeprecationWarning, match="evaluate"):
        np.testing.assert_array_equal(model.derivative(theta, 2), model.evaluate(theta, 2))
    with pytest.raises(AttributeError):
        period.NoSuchName  # noqa: B018


def test_docstring_examples_run():
    result = doctest.testmod(series_module)
    assert result.failed == 0 and result.attempted >= 10
