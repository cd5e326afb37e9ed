"""Robust on-circle detection (ilctool.core.paths.circles) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.paths.circles import (
    DETECT_POINTS,
    Track,
    circle_phase,
    drop_duplicate_samples,
    estimate_circle,
    tolerance_floor,
)
from ilctool.core.paths.segmentation import circle_table
from ilctool.errors import SegmentationError

R, OMEGA, CX, CY, Z0 = 1.0, 1.0, 0.2, -0.4, 1.0


def setpoint(t0=5.0, t1=35.0, rate=100.0, before=5.0, after=6.0):
    """A take-off at the centre, a jump onto the circle at t0, the circle until t1, then a
    straight run-off along the tangent and a landing: what a real setpoint looks like."""
    t = np.arange(t0 - before, t1 + after, 1.0 / rate)
    th = OMEGA * (t - t0)
    xyz = np.column_stack([CX + R * np.cos(th), CY + R * np.sin(th), np.full(t.size, Z0)])
    pre = t < t0
    xyz[pre] = [CX, CY, 0.0]
    xyz[pre, 2] = np.clip((t[pre] - (t0 - before)) / 2.0, 0, 1) * Z0
    post = t > t1
    th1 = OMEGA * (t1 - t0)
    tangent = np.array([-np.sin(th1), np.cos(th1), 0.0]) * R * OMEGA
    end = np.array([CX + R * np.cos(th1), CY + R * np.sin(th1), Z0])
    xyz[post] = end + (t[post] - t1)[:, None] * tangent
    return t, xyz


def test_exclusions_reported_and_laps_counted():
    t, xyz = setpoint()
    c = estimate_circle(Track("sp", t, xyz))
    # the first 6 cm of the run-off are within the tolerance: micrometres of bias
    assert (c.cx, c.cy, c.radius, c.z0) == pytest.approx((CX, CY, R, Z0), abs=1e-5)
    assert c.omega == pytest.approx(OMEGA, rel=1e-4)
    assert c.t_start == pytest.approx(5.0, abs=0.011)
    # the run-off leaves the circle by d = s^2 / (2R): beyond the 2 mm tolerance after 6.3 cm
    assert c.t_end == pytest.approx(35.0 + np.sqrt(2 * R * c.tolerance_m) / (R * OMEGA),
                                    abs=0.011)
    assert (c.t_first, c.t_last) == (t[0], t[-1])
    table = circle_table(Track("sp", t, xyz), c)
    assert table.count == int(30.0 * OMEGA / (2 * np.pi)) == 4
    np.testing.assert_allclose(np.diff(table.bounds), 2 * np.pi / OMEGA, atol=0.011)


def test_tolerance_floor_in_millimetres():
    assert tolerance_floor(1.0) == pytest.approx(2e-3)
    assert tolerance_floor(0.3) == pytest.approx(1.3e-3)
    assert tolerance_floor(0.01) == pytest.approx(5e-4)  # at most 5 % of R


def test_repeated_samples_and_sub_millimetre_sags_stay_on_the_circle():
    t, xyz = setpoint()
    rng = np.random.default_rng(4)
    on = (t >= 5.0) & (t <= 35.0)
    idx = np.flatnonzero(on)
    held = rng.choice(idx[1:], size=idx.size // 5, replace=False)
    xyz2 = xyz.copy()
    for i in np.sort(held):  # sample-and-hold: the previous value repeated
        xyz2[i] = xyz2[i - 1]
    sag = rng.choice(idx[5:-5], size=30, replace=False)
    for i in sag:
        d = xyz2[i, :2] - [CX, CY]
        xyz2[i, :2] -= d / np.linalg.norm(d) * rng.uniform(1e-4, 9e-4)
    c = estimate_circle(Track("sp", t, xyz2))
    assert c.t_start == pytest.approx(5.0, abs=0.011) and c.t_end < 35.1
    assert c.repeated >= held.size * 0.9
    assert c.radius == pytest.approx(R, abs=1e-4)
    assert circle_table(Track("sp", t, xyz2), c).count == 4


def test_short_excursions_are_bridged_long_ones_split():
    t, xyz = setpoint()
    sag = (t > 20.0) & (t < 20.15)  # 0.15 s dropout: chord 1 cm inside the circle
    xyz2 = xyz.copy()
    xyz2[sag, :2] = [CX, CY] + (xyz2[sag, :2] - [CX, CY]) * 0.99
    c = estimate_circle(Track("sp", t, xyz2))
    assert c.sags == 1 and c.t_start == pytest.approx(5.0, abs=0.011)
    assert c.t_end > 35.0
    c0 = estimate_circle(Track("sp", t, xyz2), max_sag_s=0.1)  # not bridged: longest run
    assert c0.t_start == pytest.approx(5.0, abs=0.011)
    assert c0.t_end == pytest.approx(20.0, abs=0.011)


def test_long_reference_is_detected_on_a_strided_subset():
    n = 40 * DETECT_POINTS
    t = np.arange(n) * 0.02
    th = 4.146 * t
    xyz = np.column_stack([0.3 * np.cos(th), 0.3 * np.sin(th), np.ones(n)])
    c = estimate_circle(Track("long", t, xyz))
    assert c.radius == pytest.approx(0.3, abs=1e-12) and c.omega == pytest.approx(4.146, rel=1e-9)
    assert c.n_samples == n


def test_figure_eight_is_not_a_circle():
    t = np.arange(0, 40, 0.01)
    s = 0.5 * t
    xyz = np.column_stack([1.3 * np.sin(s), 0.65 * np.sin(2 * s), np.ones_like(t)])
    with pytest.raises(SegmentationError,
                       match="figure-eight, Lissajous or other path is not a circle"):
        estimate_circle(Track("fig8", t, xyz))


def test_less_than_a_round_is_still_a_circle_when_nothing_else_is_flown():
    # a short flight: half a round of the circle between a take-off and a landing of 1 m each
    t, xyz = setpoint(t0=5.0, t1=5.0 + np.pi, before=3.0, after=1.0)
    circle = estimate_circle(Track("half", t, xyz))
    assert circle.radius == pytest.approx(R, rel=0.05)
    assert 0.45 < abs(circle.omega) * (circle.t_end - circle.t_start) / (2 * np.pi) < 0.55


def test_circle_phase_matches_numpy_unwrap():
    rng = np.random.default_rng(7)
    for _ in range(100):
        a = np.cumsum(rng.normal(0, 1.5, rng.integers(2, 400)))
        xy = 2.0 * np.column_stack([np.cos(a), np.sin(a)]) + [1.0, -1.0]
        np.testing.assert_allclose(circle_phase(None, xy, 1.0, -1.0),
                                   np.unwrap(np.arctan2(xy[:, 1] + 1.0, xy[:, 0] - 1.0)),
                                   atol=1e-9)


def test_drop_duplicate_samples():
    t = np.array([0.0, 1.0, 1.0, 2.0, 2.0, 3.0])
    v = np.array([[0.0], [1.0], [1.0], [2.0], [5.0], [np.nan]])
    out = drop_duplicate_samples(Track("d", t, v))
    np.testing.assert_array_equal(out.t_s, [0.0, 1.0, 2.0, 2.0, 3.0])  # 2.0 twice: differ
    same = Track("s", np.arange(3.0), np.zeros((3, 1)))
    assert drop_duplicate_samples(same) is same
