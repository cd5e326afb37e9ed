"""The shaped trajectory: nominal polynomial pieces plus setpoint offsets over the pass."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ilctool.core.paths.shaped_trajectory import (
    shaped_path_error,
    shaped_positions,
    shaped_trajectory,
)
from ilctool.core.paths.trajectory import PolynomialTrajectory
from ilctool.errors import CorrectionsError, MismatchError


def smooth_nominal(timescale: float = 1.5) -> PolynomialTrajectory:
    """One cubic-in-time polynomial cut into 5 pieces at uneven durations: C-infinity."""
    d = np.array([0.6, 1.1, 0.8, 1.3, 0.7])
    knots = np.concatenate([[0.0], np.cumsum(d)])
    base = np.zeros((4, 8))
    base[0, 1:4] = [0.3, -0.1, 0.02]
    base[1, 2] = 0.05
    base[2, 0] = 1.0
    base[3, 1] = 0.01
    coef = np.zeros((5, 4, 8))
    for i, t0 in enumerate(knots[:-1]):
        for a in range(4):  # re-expand sum c_k tau^k about t0 (binomial)
            for k in range(8):
                for j in range(k + 1):
                    coef[i, a, j] += base[a, k] * math.comb(k, j) * t0 ** (k - j)
    return PolynomialTrajectory(d, coef, timescale)


def test_polynomial_offsets_are_recovered_exactly() -> None:
    """Zero offsets: the nominal pieces come back (a polynomial at the same durations)."""
    nom = smooth_nominal()
    w = 2 * math.pi / nom.wall_duration
    z = np.zeros((2, 3))
    shaped = shaped_trajectory(nom, w, np.zeros(3), z, z)
    t = np.linspace(0, nom.wall_duration, 401)
    np.testing.assert_allclose(shaped.evaluate(t), nom.evaluate(t), atol=1e-10)
    assert shaped.timescale == nom.timescale
    np.testing.assert_array_equal(shaped.durations, nom.durations)


def test_constant_offset_shifts_and_harmonic_is_followed() -> None:
    nom = smooth_nominal().with_offset([3.0, 0.0, 0.0])
    w = -2 * math.pi / nom.wall_duration  # the sign of omega does not matter: theta = |w| t
    r = np.array([[0.01, -0.02, 0.005]])
    s = np.array([[0.0, 0.01, 0.0]])
    shaped = shaped_trajectory(nom, w, [0.1, 0.0, -0.05], np.zeros((1, 3)), np.zeros((1, 3)))
    t = np.linspace(0, nom.wall_duration, 101)
    # offset of the nominal is not part of the result
    np.testing.assert_allclose(shaped.position(t),
                               nom.with_offset(np.zeros(3)).position(t) + [0.1, 0.0, -0.05],
                               atol=1e-10)
    shaped = shaped_trajectory(nom, w, np.zeros(3), r, s)
    err = shaped_path_error(shaped, nom, w, np.zeros(3), r, s)
    assert err < 1e-5
    th = 2 * math.pi * t / nom.wall_duration
    want = (nom.with_offset(np.zeros(3)).position(t) + np.outer(np.cos(th), r[0])
            + np.outer(np.sin(th), s[0]))
    np.testing.assert_allclose(shaped_positions(nom.with_offset(np.zeros(3)), np.zeros(3), r, s,
                                                t), want, atol=1e-12)


def test_offsets_of_another_pass_or_malformed_are_refused() -> None:
    nom = smooth_nominal()
    z = np.zeros((1, 3))
    with pytest.raises(MismatchError, match="timescale 1.5"):
        shaped_trajectory(nom, 1.0, np.zeros(3), z, z)
    w = 2 * math.pi / nom.wall_duration
    with pytest.raises(CorrectionsError, match="r0"):
        shaped_trajectory(nom, w, np.zeros(2), z, z)
    with pytest.raises(CorrectionsError, match="finite"):
        shaped_trajectory(nom, w, [0.0, math.nan, 0.0], z, z)
