"""The path model of a real periodic flight (NanoBench figure-eight and Lissajous 3:2) is the
least-squares Fourier series of its setpoint over the complete laps alone, in the detected
phase; the period agrees with an independent estimate (numpy, over 6..35.5 s).

Measured: figure-eight T 7.38260 s against 7.38139 s (0.016 %; 0.018 % before the model and
period were taken from the laps and the interval's ends alone), Lissajous 9.16643 s against
9.16584 s (0.006 %; 0.008 % before).
"""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.paths.circles import Track
from ilctool.core.paths.periodic import align_phase, detect_periodic
from tests.test_nanobench_periodic import (
    FIGURE8,
    LAPS,
    LISSAJOUS,
    STARTS,
    independent_period,
    load,
)


def _series(t: np.ndarray, r: np.ndarray, t0: float, period: float,
            order: int) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares coefficients [a0, a_1..a_N, b_1..b_N] (rows) and the design matrix."""
    th = 2 * np.pi * (t - t0) / period
    k = np.arange(1, order + 1)
    X = np.column_stack([np.ones(th.size), np.cos(np.outer(th, k)), np.sin(np.outer(th, k))])
    coef, *_ = np.linalg.lstsq(X, r, rcond=None)
    return coef, X


@pytest.mark.parametrize("name, lo, hi", [(FIGURE8, 5.0, 10.0), (LISSAJOUS, 5.0, 12.0)])
def test_model_is_the_series_of_the_complete_laps(name: str, lo: float, hi: float) -> None:
    t, ref, _ = load(name)
    p = detect_periodic(Track(name, t, ref))
    assert p.laps == LAPS[name] and p.t0_s == pytest.approx(STARTS[name], abs=0.1)
    assert p.period_s == pytest.approx(independent_period(t, ref, lo, hi), rel=3e-4)
    sel = (t >= p.bounds[0] - 1e-9) & (t < p.bounds[-1] - 1e-9)
    # the incomplete last lap and the exit are not part of it
    assert t[sel][-1] < p.bounds[-1] < p.t_end
    n = p.model.order
    coef, X = _series(t[sel], ref[sel], p.t0_s, p.period_s, n)
    np.testing.assert_allclose(p.model.a0, coef[0], atol=1e-9)
    np.testing.assert_allclose(p.model.a, coef[1:n + 1], atol=1e-9)
    np.testing.assert_allclose(p.model.b, coef[n + 1:], atol=1e-9)
    rms = np.sqrt(np.mean(np.sum((ref[sel] - X @ coef) ** 2, axis=1)))
    assert p.residual_rms == pytest.approx(rms, rel=1e-6)
    # a model of the laps with the samples after them (the incomplete lap) is another one:
    # the laps-only fit is what is tested, not a coincidence of both
    more = (t >= p.bounds[0] - 1e-9) & (t <= p.t_end + 1e-9)
    other, _ = _series(t[more], ref[more], p.t0_s, p.period_s, n)
    assert np.max(np.abs(other - coef)) > 1e-5


@pytest.mark.parametrize("name", [FIGURE8, LISSAJOUS])
def test_alignment_to_the_flights_own_shape_moves_nothing(name: str) -> None:
    """Aligned to the independent series of its own laps, the phase origin stays (the stack's
    alignment of a flight to the path it flew, which is this shape)."""
    t, ref, _ = load(name)
    p = detect_periodic(Track(name, t, ref))
    sel = (t >= p.bounds[0] - 1e-9) & (t < p.bounds[-1] - 1e-9)
    n = 12
    coef, _ = _series(t[sel], ref[sel], p.t0_s, p.period_s, n)

    def shape(theta: np.ndarray) -> np.ndarray:
        k = np.arange(1, n + 1)
        th = np.asarray(theta).reshape(-1)
        return (coef[0] + np.cos(np.outer(th, k)) @ coef[1:n + 1]
                + np.sin(np.outer(th, k)) @ coef[n + 1:])

    aligned = align_phase(p, shape)
    offset = (aligned.t0_s - p.t0_s + p.period_s / 2) % p.period_s - p.period_s / 2
    assert abs(offset) < 1e-3  # s; measured below 0.1 ms
