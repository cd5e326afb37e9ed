"""Periodic reference detection on synthetic flights with known truth: period, on-path interval,
laps, phase, alignment to a nominal path, and the refusals (helix, random walk, hover)."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.paths.circles import Track
from ilctool.core.paths.periodic import (
    PeriodicOptions,
    align_phase,
    detect_periodic,
    lap_table,
)
from ilctool.core.paths.segmentation import iteration_segments, select_circles
from ilctool.errors import SegmentationError
from ilctool.sim.paths import CirclePath, Figure8Path, LissajousPath, Path

DT = 0.01


def flight(path: Path, period: float, t_on: float, t_off: float, *, rate_hz: float = 100.0,
           end: float | None = None, noise: float = 0.0, seed: int = 0) -> Track:
    """Take-off to the path's start point, the path from t_on to t_off, hover, landing."""
    end = t_off + 4.0 if end is None else end
    t = np.arange(0.0, end, 1.0 / rate_hz)
    th = 2 * np.pi * (t - t_on) / period
    r = path.position(th)
    start = path.position(np.array([0.0]))[0]
    stop = path.position(np.array([2 * np.pi * (t_off - t_on) / period]))[0]
    before, after = t < t_on, t > t_off
    # take-off: climb from the ground under the start point during the first 60 % of the wait
    climb = np.clip(t / (0.6 * t_on), 0.0, 1.0)
    r[before] = start
    r[before, 2] = start[2] * climb[before]
    # after: straight move to (0.5, 1.5) (off every path here), then down
    s = np.clip((t - t_off) / 1.0, 0.0, 1.0)[after, None]
    r[after] = stop + s * (np.array([0.5, 1.5, stop[2]]) - stop)
    land = np.clip((t - t_off - 2.0) / 1.5, 0.0, 1.0)[after]
    r[after, 2] = stop[2] * (1 - land)
    if noise:
        r = r + np.random.default_rng(seed).normal(0.0, noise, r.shape)
    return Track("reference topic /ref", t, r)


CASES = [
    (CirclePath(1.0), 6.28),
    (Figure8Path(1.3), 7.38),
    (Figure8Path(1.0, (0.0, 0.0, 1.5), plane="xz"), 5.0),
    (LissajousPath(0.6, 0.6, 3, 2, np.pi / 2), 9.17),
]


@pytest.mark.parametrize("path, period", CASES, ids=["circle", "figure8", "figure8-xz",
                                                     "lissajous"])
def test_period_interval_laps_phase(path: Path, period: float) -> None:
    t_on, t_off = 5.5, 35.7
    ref = flight(path, period, t_on, t_off)
    p = detect_periodic(ref)
    assert p.period_s == pytest.approx(period, rel=1e-5)
    # The ends are found to within the on-path tolerance over the speed (~1 % of the
    # extent at ~1 m/s: 20-30 ms).
    assert p.t_start == pytest.approx(t_on, abs=0.04)
    assert p.t_end == pytest.approx(t_off, abs=0.06)
    assert p.laps == int((t_off - t_on) // period)
    np.testing.assert_allclose(np.diff(p.bounds), p.period_s, rtol=1e-12)
    assert p.t0_s == p.bounds[0] == p.t_start
    # The phase is 2 pi (t - t0)/T, so the model at the phase is the path at its own phase.
    t = np.linspace(p.t_start, p.t_end, 500)
    th_true = 2 * np.pi * (t - t_on) / period
    np.testing.assert_allclose(p.model.evaluate(p.phase(t)), path.position(th_true),
                               atol=2e-3)
    assert p.residual_rms < 1e-3
    np.testing.assert_allclose(p.drift_m, 0.0, atol=1e-3)


def test_noisy_reference_and_another_rate() -> None:
    """3 mm noise, 200 Hz: period still well under 0.1 %, laps right."""
    ref = flight(Figure8Path(1.0, plane="xz"), 4.3, 3.0, 30.0, rate_hz=200.0, noise=0.003,
                 seed=4)
    p = detect_periodic(ref)
    assert p.period_s == pytest.approx(4.3, rel=2e-4)
    assert p.laps == 6
    assert p.t_start == pytest.approx(3.0, abs=0.1)


def test_a_logged_setpoint_with_timing_wander() -> None:
    """The NanoBench setpoint's timing wanders by ~0.1 s (it was logged with variable
    latency): the detected period is the mean one, the interval the whole path."""
    period, t_on, t_off = 7.4, 5.5, 35.7
    ref = flight(Figure8Path(1.3), period, t_on, t_off)
    t = ref.t_s
    wander = 0.1 * np.sin(2 * np.pi * t / 11.0) * (t > t_on)
    on = (t >= t_on) & (t <= t_off)
    th = 2 * np.pi * (t[on] - t_on - wander[on]) / period
    values = ref.values.copy()
    values[on] = Figure8Path(1.3).position(th)
    p = detect_periodic(Track(ref.name, t, values))
    assert p.period_s == pytest.approx(period, rel=5e-3)
    assert p.laps == 4
    assert p.t_start == pytest.approx(t_on, abs=0.05)
    assert p.t_end == pytest.approx(t_off, abs=0.1)


def test_helix_is_refused_with_its_drift() -> None:
    t = np.arange(0.0, 40.0, DT)
    th = 2 * np.pi * (t - 5.0) / 5.0
    on = (t >= 5.0) & (t <= 32.0)
    r = np.column_stack([np.cos(th), np.sin(th), 1.0 + 0.31 * th / (2 * np.pi)])
    r[t < 5.0] = r[on][0]
    r[t > 32.0] = r[on][-1]
    with pytest.raises(SegmentationError,
                       match=r"^no periodic reference: reference topic /ref drifts 0\.3[01]\d* "
                             r"m per lap in z \(") as err:
        detect_periodic(Track("reference topic /ref", t, r))
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("seed", range(4))
def test_random_walk_is_refused(seed: int) -> None:
    t = np.arange(0.0, 40.0, DT)
    r = np.cumsum(np.random.default_rng(seed).normal(0.0, 0.01, (t.size, 3)), axis=0)
    with pytest.raises(SegmentationError, match="^no periodic reference: rw does not repeat "
                                                "itself"):
        detect_periodic(Track("rw", t, r))


def test_hover_short_and_line_cases() -> None:
    t = np.arange(0.0, 20.0, DT)
    with pytest.raises(SegmentationError, match="does not move"):
        detect_periodic(Track("hover", t, np.tile([0.0, 0.0, 1.0], (t.size, 1))))
    # One and a bit laps: not enough to see it repeat.
    short = flight(CirclePath(1.0), 8.0, 3.0, 13.0)
    with pytest.raises(SegmentationError, match="no periodic reference"):
        detect_periodic(short)
    # Back and forth on a line is periodic (a circle detector would call it a line).
    line = flight(LissajousPath(1.0, 1e-9, 1, 1, 0.0), 3.0, 2.0, 20.0)
    p = detect_periodic(line)
    assert p.period_s == pytest.approx(3.0, rel=1e-5)
    assert p.laps == 6
    # Too few laps for the options.
    with pytest.raises(SegmentationError, match=r"holds 6 complete lap\(s\).*need 8"):
        detect_periodic(line, PeriodicOptions(min_laps=8))


def test_bad_options() -> None:
    with pytest.raises(SegmentationError, match="tol_rel"):
        PeriodicOptions(tol_rel=0.0)
    with pytest.raises(SegmentationError, match="min_laps"):
        PeriodicOptions(min_laps=0)
    with pytest.raises(SegmentationError, match="max_period_s"):
        PeriodicOptions(min_period_s=5.0, max_period_s=1.0)


def test_align_phase_to_the_nominal_path() -> None:
    nominal = Figure8Path(1.3)
    period, t_on = 7.4, 5.5
    # The flight enters the path a quarter lap in: its own phase origin is off by pi/2.
    shifted = Figure8Path(1.3)
    ref = flight(_Shift(shifted, np.pi / 2), period, t_on, 35.7)
    p = detect_periodic(ref)
    assert p.t0_s == pytest.approx(t_on, abs=0.04)
    a = align_phase(p, nominal)
    # nominal phase 0 is reached a quarter lap before t_on + T, i.e. at t_on + 3T/4.
    assert a.t0_s == pytest.approx(t_on + 0.75 * period, abs=1e-3)
    assert a.alignment_rms is not None and a.alignment_rms < 1e-3
    t = np.linspace(a.t_start, a.t_end, 300)
    np.testing.assert_allclose(a.model.evaluate(a.phase(t)), nominal.position(a.phase(t)),
                               atol=2e-3)
    assert a.laps == int((35.7 - a.t0_s) // period)
    assert a.describe()["aligned"] is True
    with pytest.raises(SegmentationError, match="does not follow the nominal path"):
        align_phase(p, CirclePath(0.2, (3.0, 3.0, 0.0)))


class _Shift(Path):
    def __init__(self, path: Path, phi: float) -> None:
        self.path, self.phi = path, phi

    def derivative(self, theta: np.ndarray, n: int = 0) -> np.ndarray:
        return self.path.derivative(np.asarray(theta) + self.phi, n)


def test_lap_table_feeds_the_circle_selection() -> None:
    ref = flight(Figure8Path(1.3), 7.4, 5.5, 35.7)
    p = detect_periodic(ref)
    table = lap_table(p, ref)
    assert table.count == p.laps == 4
    segs = iteration_segments(table, None, 3)
    sel = select_circles(table, segs, circles=2, settle=1)
    assert sel.circles == (2, 3)
    assert sel.t_start == pytest.approx(p.bounds[2])
    assert sel.t_end == pytest.approx(p.bounds[4])
    np.testing.assert_array_equal(p.lap_of(np.array([p.bounds[1] + 0.1, 0.0, 40.0])),
                                  [1, -1, 4])


def test_a_circle_of_fewer_than_1_5_rounds_and_a_later_start() -> None:
    from ilctool.core.paths.circles import estimate_circle
    from ilctool.core.paths.periodic import periodic_from_circle, start_later

    period = 12.566
    ref = flight(CirclePath(), period, 5.0, 5.0 + 1.19 * period)
    with pytest.raises(SegmentationError, match="no periodic reference"):
        detect_periodic(ref)  # does not repeat itself over 1.5 periods
    p = periodic_from_circle(ref, estimate_circle(ref))
    assert p.period_s == pytest.approx(period, rel=1e-4) and p.laps == 1
    assert p.t0_s == pytest.approx(5.0, abs=0.02)
    # the phase is the circle's: the model at the phase reproduces the reference
    on = (ref.t_s >= p.t_start) & (ref.t_s <= p.t_end)
    err = ref.values[on] - p.model.evaluate(p.phase(ref.t_s[on]))
    assert np.max(np.abs(err)) < 1e-3
    # laps starting 2 s later: one lap still fits in 1.19 rounds, same phase at the same time
    q = start_later(p, 2.0)
    assert q.laps == 1 and q.bounds[0] == pytest.approx(p.t0_s + 2.0)
    t = ref.t_s[on]
    np.testing.assert_allclose(q.model.evaluate(q.phase(t)), p.model.evaluate(p.phase(t)),
                               atol=1e-9)
    assert start_later(p, 3.0).laps == 0
    with pytest.raises(SegmentationError, match="settle time"):
        start_later(p, -1.0)
