"""NominalPath: exact derivatives, sampled paths, setpoint offsets, dictionary form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilctool.core.paths.nominal import NominalPath
from ilctool.errors import CorrectionsError


def figure8(period: float = 8.0) -> NominalPath:
    """x = 1.3 sin(theta), y = 0.4 sin(2 theta), z = 1 + 0.1 cos(theta)."""
    a = np.zeros((2, 3))
    b = np.zeros((2, 3))
    b[0, 0] = 1.3
    b[1, 1] = 0.4
    a[0, 2] = 0.1
    return NominalPath(period, [0.0, 0.0, 1.0], a, b)


def test_derivatives_are_the_closed_form() -> None:
    path = figure8()
    w = 2 * math.pi / 8.0
    t = np.linspace(0.0, 8.0, 37)
    th = w * t
    expected = [
        np.column_stack((1.3 * np.sin(th), 0.4 * np.sin(2 * th), 1 + 0.1 * np.cos(th))),
        np.column_stack((1.3 * w * np.cos(th), 0.8 * w * np.cos(2 * th),
                         -0.1 * w * np.sin(th))),
        np.column_stack((-1.3 * w**2 * np.sin(th), -1.6 * w**2 * np.sin(2 * th),
                         -0.1 * w**2 * np.cos(th))),
        np.column_stack((-1.3 * w**3 * np.cos(th), -3.2 * w**3 * np.cos(2 * th),
                         0.1 * w**3 * np.sin(th))),
    ]
    for m, exp in enumerate(expected):
        np.testing.assert_allclose(path.evaluate(th, m), exp, atol=1e-12)
    p, v, a = path.state(t)
    np.testing.assert_allclose(v, expected[1], atol=1e-12)
    np.testing.assert_allclose(a, expected[2], atol=1e-12)


@pytest.mark.parametrize("n", [33, 64])
def test_from_samples_recovers_a_finite_series(n: int) -> None:
    path = figure8()
    th = 2 * math.pi * np.arange(n) / n
    back = NominalPath.from_samples(path.evaluate(th), 8.0)
    assert back.order == n // 2
    np.testing.assert_allclose(back.a0, path.a0, atol=1e-12)
    np.testing.assert_allclose(back.a[:2], path.a, atol=1e-12)
    np.testing.assert_allclose(back.b[:2], path.b, atol=1e-12)
    np.testing.assert_allclose(back.a[2:], 0.0, atol=1e-12)
    fine = np.linspace(0, 2 * math.pi, 101)
    np.testing.assert_allclose(back.evaluate(fine, 2), path.evaluate(fine, 2), atol=1e-10)


def test_from_samples_interpolates_with_a_nyquist_term() -> None:
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(16, 3))
    path = NominalPath.from_samples(pts, 2.0)
    np.testing.assert_allclose(path.evaluate(2 * math.pi * np.arange(16) / 16), pts, atol=1e-12)
    with pytest.raises(CorrectionsError, match="order"):
        NominalPath.from_samples(pts, 2.0, order=9)


def test_shaped_adds_the_offsets() -> None:
    path = figure8()
    r0 = [0.01, -0.02, 0.03]
    r = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.05, 0.0, -0.01]])
    s = np.array([[0.02, 0.01, 0.0], [0.0, 0.0, 0.0], [0.0, 0.03, 0.0]])
    shaped = path.shaped(r0, r, s)
    assert shaped.order == 3 and shaped.period_s == path.period_s
    th = np.linspace(0, 2 * math.pi, 50)
    k = np.arange(1, 4)
    v_hat = (np.asarray(r0) + np.cos(np.outer(th, k)) @ r + np.sin(np.outer(th, k)) @ s)
    np.testing.assert_allclose(shaped.evaluate(th) - path.evaluate(th), v_hat, atol=1e-13)


def test_dict_round_trip_and_bad_values() -> None:
    path = figure8()
    back = NominalPath.from_dict(path.as_dict())
    np.testing.assert_array_equal(back.a, path.a)
    np.testing.assert_array_equal(back.b, path.b)
    assert back.period_s == path.period_s and back.phase == "time"
    with pytest.raises(CorrectionsError, match="period"):
        NominalPath(0.0, [0, 0, 0], np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(CorrectionsError, match="finite"):
        NominalPath(1.0, [0, 0, float("nan")], np.zeros((1, 3)), np.zeros((1, 3)))
    with pytest.raises(CorrectionsError, match="shape"):
        NominalPath(1.0, [0, 0, 0], np.zeros((1, 3)), np.zeros((2, 3)))
    with pytest.raises(CorrectionsError, match="frame"):
        NominalPath(1.0, [0, 0, 0], np.zeros((1, 3)), np.zeros((1, 3)), frame="path")
    with pytest.raises(CorrectionsError, match="missing"):
        NominalPath.from_dict({"a": [], "b": []})
    with pytest.raises(CorrectionsError):
        path.shaped([0, 0], np.zeros((1, 3)), np.zeros((1, 3)))


def test_from_function_is_exact_for_a_lissajous_and_refuses_a_corner() -> None:
    def lissajous(th: np.ndarray) -> np.ndarray:
        return np.column_stack((0.6 * np.sin(3 * th + math.pi / 2), 0.6 * np.sin(2 * th),
                                np.ones_like(th)))
    path = NominalPath.from_function(lissajous, 9.0, samples=64)
    fine = np.linspace(0.0, 2 * math.pi, 77)
    np.testing.assert_allclose(path.evaluate(fine), lissajous(fine), atol=1e-12)
    np.testing.assert_allclose(path.evaluate(fine, 1)[:, 1],
                               0.6 * 2 * (2 * math.pi / 9.0) * np.cos(2 * fine), atol=1e-12)

    def square(th: np.ndarray) -> np.ndarray:  # corners: no finite series fits
        return np.column_stack((np.sign(np.cos(th)), np.zeros_like(th), np.zeros_like(th)))
    with pytest.raises(CorrectionsError, match="more samples"):
        NominalPath.from_function(square, 4.0, samples=256)
