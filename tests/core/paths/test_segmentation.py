"""Circle geometry, phase, complete circles, iterations and the rotating-frame error."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilctool.core.fourier import fit_series
from ilctool.core.paths.circles import (
    Track,
    check_finite,
    check_gaps,
    check_stamps,
    estimate_circle,
    fit_circle,
)
from ilctool.core.paths.segmentation import (
    SegmentOptions,
    circle_table,
    iteration_segments,
    nominal_p_bar,
    rotating_error,
    segment,
    select_circles,
)
from ilctool.errors import LogFormatError, SegmentationError


def circle_track(omega=4.146, radius=0.3, centre=(1.0, -2.0), z0=1.5, phase0=0.3,
                 duration=10.0, rate=50.0, t_start=0.0, name="ref"):
    t = t_start + np.arange(0.0, duration, 1.0 / rate)
    th = omega * (t - t_start) + phase0
    xyz = np.column_stack([centre[0] + radius * np.cos(th), centre[1] + radius * np.sin(th),
                           np.full(t.shape, z0)])
    return Track(name, t, xyz)


def measured_track(ref_omega, radius, centre, z0, phase0, t, u, v, w, t_start=0.0):
    th = ref_omega * (t - t_start) + phase0
    c, s = np.cos(th), np.sin(th)
    x = centre[0] + (radius + u) * c - v * s
    y = centre[1] + (radius + u) * s + v * c
    return Track("meas", t, np.column_stack([x, y, z0 + w]))


# --- circle geometry ------------------------------------------------------------------------
def test_fit_circle_exact_and_noisy():
    th = np.linspace(0, 2 * np.pi, 100, endpoint=False)
    cx, cy, R = fit_circle(3 + 0.5 * np.cos(th), -1 + 0.5 * np.sin(th))
    assert (cx, cy, R) == pytest.approx((3, -1, 0.5), abs=1e-12)
    rng = np.random.default_rng(0)
    x = 3 + 0.5 * np.cos(th) + rng.normal(0, 1e-3, th.size)
    y = -1 + 0.5 * np.sin(th) + rng.normal(0, 1e-3, th.size)
    assert fit_circle(x, y) == pytest.approx((3, -1, 0.5), abs=1e-3)
    # A quarter arc still determines the circle exactly.
    arc = np.linspace(0, np.pi / 2, 20)
    assert fit_circle(np.cos(arc), np.sin(arc)) == pytest.approx((0, 0, 1), abs=1e-10)


@pytest.mark.parametrize("x, y, what", [
    ([1.0, 1.0, 1.0, 1.0], [2.0, 2.0, 2.0, 2.0], "does not move"),
    ([0.0, 1.0, 2.0, 3.0], [0.0, 1.0, 2.0, 3.0], "line"),
    ([0.0, 1.0], [0.0, 1.0], "cannot define"),
])
def test_fit_circle_degenerate(x, y, what):
    with pytest.raises(SegmentationError, match=what):
        fit_circle(np.array(x), np.array(y))


@pytest.mark.parametrize("omega", [4.146, -4.146, 0.7, -12.0])
def test_estimate_circle_both_directions(omega):
    ref = circle_track(omega=omega, duration=4 * 2 * np.pi / abs(omega))
    c = estimate_circle(ref)
    assert (c.cx, c.cy, c.z0, c.radius) == pytest.approx((1.0, -2.0, 1.5, 0.3), abs=1e-12)
    assert c.omega == pytest.approx(omega, rel=1e-12)
    assert c.theta_start == pytest.approx(0.3)
    table = circle_table(ref, c)
    assert table.count == 3  # the last round is not complete at the last sample
    assert np.diff(table.bounds) == pytest.approx(2 * np.pi / abs(omega), rel=1e-9)


def test_estimate_circle_ignores_takeoff_and_hover_before():
    ref = circle_track(duration=12.0, t_start=5.0)
    t_pre = np.arange(0.0, 5.0, 0.02)
    start = ref.values[0]
    takeoff = np.column_stack([np.full(t_pre.size, start[0]), np.full(t_pre.size, start[1]),
                               np.minimum(t_pre / 3.0, 1.0) * start[2]])
    hover_centre = np.tile([1.0, -2.0, 1.5], (100, 1))  # hovering at the centre afterwards
    t_post = ref.t_s[-1] + 0.02 * (1 + np.arange(100))
    track = Track("ref", np.concatenate([t_pre, ref.t_s, t_post]),
                  np.vstack([takeoff, ref.values, hover_centre]))
    c = estimate_circle(track)
    assert (c.cx, c.cy, c.radius, c.z0) == pytest.approx((1.0, -2.0, 0.3, 1.5), abs=1e-9)
    assert c.omega == pytest.approx(4.146, rel=1e-9)
    assert c.t_start == pytest.approx(5.0, abs=0.05)
    assert c.t_end == pytest.approx(ref.t_s[-1], abs=0.05)


def test_no_circle_hover_line_and_arc():
    t = np.arange(0, 20, 0.02)
    rng = np.random.default_rng(1)
    hover = Track("hover", t, np.column_stack([rng.normal(0, 0.01, t.size),
                                               rng.normal(0, 0.01, t.size),
                                               np.full(t.size, 2.0)]))
    with pytest.raises(SegmentationError, match="no circular reference"):
        estimate_circle(hover)
    still = Track("still", t, np.tile([0.3, 0.2, 1.0], (t.size, 1)))
    with pytest.raises(SegmentationError, match="no circular reference.*does not move"):
        estimate_circle(still)
    line = Track("line", t, np.column_stack([t, 2 * t, np.ones_like(t)]))
    with pytest.raises(SegmentationError, match="no circular reference"):
        estimate_circle(line)
    # swinging back and forth on a 60 degree arc: round, but the phase does not advance
    th = np.radians(30) * np.sin(t)
    arc = Track("arc", t, np.column_stack([np.cos(th), np.sin(th), np.ones_like(t)]))
    with pytest.raises(SegmentationError, match="does not advance"):
        estimate_circle(arc)
    tiny = circle_track(radius=0.01)
    with pytest.raises(SegmentationError, match="below 0.05 m"):
        estimate_circle(tiny)
    assert estimate_circle(tiny, min_radius_m=0.005).radius == pytest.approx(0.01)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cx=st.floats(-50, 50), cy=st.floats(-50, 50), radius=st.floats(0.1, 5.0),
       omega=st.floats(0.3, 8.0), sign=st.sampled_from([-1.0, 1.0]),
       phase0=st.floats(-np.pi, np.pi), z0=st.floats(-3, 30), turns=st.floats(2.2, 6.0),
       rate=st.floats(30.0, 200.0))
def test_property_circle_recovered(cx, cy, radius, omega, sign, phase0, z0, turns, rate):
    w = sign * omega
    period = 2 * np.pi / omega
    if rate * period < 8:  # fewer than 8 samples per round cannot be unwrapped safely
        rate = 8 / period
    ref = circle_track(omega=w, radius=radius, centre=(cx, cy), z0=z0, phase0=phase0,
                       duration=turns * period, rate=rate)
    c = estimate_circle(ref)
    tol = 1e-7 * (1 + abs(cx) + abs(cy))
    assert c.cx == pytest.approx(cx, abs=tol) and c.cy == pytest.approx(cy, abs=tol)
    assert c.radius == pytest.approx(radius, rel=1e-6, abs=tol)
    assert c.omega == pytest.approx(w, rel=1e-6)
    assert c.z0 == pytest.approx(z0)
    table = circle_table(ref, c)
    last = ref.t_s[-1]
    assert table.count == int(np.floor(abs(w) * last / (2 * np.pi) + 1e-9))
    # The phase is the angle of the reference about the centre: the reference sits at u=R, v=0.
    th = table.theta_ref
    assert np.allclose(np.cos(th), (table.t_ref * 0 + ref.values[:, 0] - cx) / radius, atol=1e-6)
    assert np.allclose(th - th[0], w * (table.t_ref - table.t_ref[0]), atol=1e-6)


# --- sample checks --------------------------------------------------------------------------
def test_check_stamps():
    check_stamps(Track("ok", [0.0, 1.0, 2.0], np.zeros((3, 3))))
    with pytest.raises(LogFormatError, match="2 duplicated stamp"):
        check_stamps(Track("dup", [0.0, 1.0, 1.0, 2.0, 2.0], np.zeros((5, 3))))
    with pytest.raises(LogFormatError, match="backwards stamp.*t=0.5"):
        check_stamps(Track("back", [0.0, 1.0, 0.5, 2.0], np.zeros((4, 3))))
    with pytest.raises(LogFormatError, match="non-finite"):
        check_stamps(Track("nan", [0.0, np.nan], np.zeros((2, 3))))
    with pytest.raises(LogFormatError, match="no samples"):
        check_stamps(Track("empty", np.zeros(0), np.zeros((0, 3))))


def test_check_gaps_and_finite():
    t = np.concatenate([np.arange(0, 5, 0.01), np.arange(5.5, 10, 0.01)])
    tr = Track("g", t, np.zeros((t.size, 3)))
    check_gaps(tr, 0.0, 4.9, 0.1)
    check_gaps(tr, 5.6, 9.9, 0.1)
    with pytest.raises(LogFormatError, match=r"gap of 0.51\d s at t=4.99"):
        check_gaps(tr, 1.0, 9.0, 0.25)
    with pytest.raises(LogFormatError, match="gap"):  # starts late
        check_gaps(tr, -1.0, 2.0, 0.25)
    vals = np.zeros((t.size, 3))
    vals[700, 1] = np.nan
    tr = Track("n", t, vals)
    check_finite(tr, 0.0, 5.0)
    with pytest.raises(LogFormatError, match="1 sample.*NaN.*first at t=7.5"):
        check_finite(tr, 6.0, 9.0)
    check_finite(tr, 6.0, 9.0, columns=[0, 2])


# --- iterations and selection --------------------------------------------------------------
def _table(n_rounds=12.5, omega=4.0):
    ref = circle_track(omega=omega, duration=n_rounds * 2 * np.pi / omega, phase0=0.0)
    c = estimate_circle(ref)
    return ref, c, circle_table(ref, c)


def test_iteration_split_and_settle():
    ref, c, table = _table()
    P = c.period_s
    assert table.count == 12
    it = Track("it", ref.t_s, np.where(ref.t_s < 4.5 * P, 0, np.where(ref.t_s < 9.2 * P, 1, 2)))
    segs = iteration_segments(table, it)
    assert [s.iteration for s in segs] == [0, 1, 2]
    assert segs[0].circles == (0, 1, 2, 3)
    assert segs[1].circles == (5, 6, 7, 8)  # circle 4 straddles the change
    assert segs[2].circles == (10, 11)
    sel = select_circles(table, segs, circles=2, settle=2, iteration=1)
    assert sel.circles == (7, 8) and sel.iteration == 1
    assert sel.t_start == pytest.approx(7 * P, rel=1e-6)
    assert sel.t_end == pytest.approx(9 * P, rel=1e-6)
    assert select_circles(table, segs, circles=2, settle=0).circles == (10, 11)
    with pytest.raises(SegmentationError, match=r"only 0 complete circle\(s\) of iteration 2 "
                                                r"after skipping 2 .*2 complete.*asked for 1"):
        select_circles(table, segs, circles=1, settle=2)
    with pytest.raises(SegmentationError, match="iteration 7 is not in the log; iterations "
                                                "present: 0, 1, 2"):
        select_circles(table, segs, iteration=7)
    # no iteration topic: one segment, the default number
    (one,) = iteration_segments(table, None, default=4)
    assert one.iteration == 4 and one.circles == tuple(range(12))
    assert select_circles(table, (one,), circles=3, settle=2).circles == (9, 10, 11)


def test_iteration_topic_published_only_on_change():
    """One sample per change (a latched topic): each iteration keeps its own circles."""
    ref, c, table = _table()
    P = c.period_s
    dense = Track("it", ref.t_s, np.where(ref.t_s < 4.5 * P, 0, np.where(ref.t_s < 9.2 * P, 1, 2)))
    sparse = Track("it", [0.0, 4.5 * P, 9.2 * P], [0, 1, 2])
    expected = [(0, (0, 1, 2, 3)), (1, (5, 6, 7, 8)), (2, (10, 11))]
    for it in (dense, sparse):
        segs = iteration_segments(table, it)
        assert [(s.iteration, s.circles) for s in segs] == expected
    # a change published just after a circle boundary still gives that circle to the new value
    late = Track("it", [0.0, 5 * P + 0.01], [0, 1])
    assert iteration_segments(table, late)[1].circles[0] == 5


def test_window_selection():
    ref, c, table = _table()
    P = c.period_s
    (seg,) = iteration_segments(table, None)
    sel = select_circles(table, (seg,), window=(2.5 * P, 6.1 * P))
    assert sel.circles == (3, 4, 5)
    with pytest.raises(SegmentationError, match="no complete circle inside the window"):
        select_circles(table, (seg,), window=(2.5 * P, 3.1 * P))
    it = Track("it", ref.t_s, (ref.t_s > 5.5 * P).astype(float))
    segs = iteration_segments(table, it)
    with pytest.raises(SegmentationError, match="spans the change to iteration 1"):
        select_circles(table, segs, window=(2 * P, 8 * P))


# --- rotating-frame error ------------------------------------------------------------------
def test_rotating_error_closed_form():
    omega, R, centre, z0, ph = -3.0, 0.4, (0.2, 0.1), 1.1, 1.0
    ref = circle_track(omega=omega, radius=R, centre=centre, z0=z0, phase0=ph, duration=20.0)
    c = estimate_circle(ref)
    table = circle_table(ref, c)
    (seg,) = iteration_segments(table, None)
    sel = select_circles(table, (seg,), circles=4, settle=1)
    t = np.arange(0, 20, 1 / 200.0) + 0.001
    th = omega * t + ph
    u, v, w = 0.05 * np.cos(th) + 0.01, -0.03 * np.sin(2 * th), 0.02 + 0 * t
    meas = measured_track(omega, R, centre, z0, ph, t, u, v, w)
    p_true, q_true = -0.1 + 0.02 * np.sin(th), 0.01 * np.cos(th)
    pend = Track("pend", t, np.column_stack([np.cos(th) * p_true - np.sin(th) * q_true,
                                             np.sin(th) * p_true + np.cos(th) * q_true]))
    err = rotating_error(table, c, sel, meas, pendulum=pend, outputs=("u", "v", "w", "p", "q"),
                         p_bar=-0.1)
    inside = (t >= sel.t_start) & (t < sel.t_end)
    assert np.array_equal(err.t_s, t[inside])
    assert np.allclose(err.values[:, 0], u[inside], atol=1e-9)
    assert np.allclose(err.values[:, 1], v[inside], atol=1e-9)
    assert np.allclose(err.values[:, 2], w[inside], atol=1e-12)
    assert np.allclose(err.values[:, 3], (p_true + 0.1)[inside], atol=1e-12)
    assert np.allclose(err.values[:, 4], q_true[inside], atol=1e-12)
    assert np.allclose(err.theta, th[inside], atol=1e-9)
    assert sorted(set(err.groups.tolist())) == list(sel.circles)
    # p_bar from the mean when not given
    err2 = rotating_error(table, c, sel, meas, pendulum=pend, outputs=("p",))
    assert err2.p_bar == pytest.approx(np.mean(p_true[inside]))
    with pytest.raises(SegmentationError, match="pendulum"):
        rotating_error(table, c, sel, meas, outputs=("q",))


def test_nominal_p_bar():
    L, R = 0.59, 0.3
    omega = np.sqrt(9.81 / np.sqrt(L**2 - R**2 / 4))  # SPEC 3.5: chosen so that p_bar = -R/2
    assert omega == pytest.approx(4.146, abs=1e-3)
    p = nominal_p_bar(omega, R, L)
    assert p == pytest.approx(-R / 2, abs=1e-12)
    assert omega**2 * (R + p) + 9.81 * p / np.sqrt(L**2 - p**2) == pytest.approx(0, abs=1e-12)
    with pytest.raises(SegmentationError):
        nominal_p_bar(omega, R, 0.2)


def test_options_validation():
    for bad in ({"circles": 0}, {"settle": -1}, {"window": (3.0, 1.0)}, {"outputs": ("x",)},
                {"outputs": ("u", "u")}, {"max_gap_s": 0.0}, {"circles": 1.5},
                # wrong types are the same one-line error, not a TypeError/ValueError
                {"circles": "a"}, {"circles": None}, {"circles": True}, {"settle": float("nan")},
                {"window": (0.0,)}, {"window": (0.0, "x")}, {"max_gap_s": "a"},
                {"min_radius_m": None}):
        with pytest.raises(SegmentationError):
            SegmentOptions(**bad)
    ok = SegmentOptions(circles=3.0, settle=np.int64(0), window=(1, 2.5))
    assert ok.window == (1.0, 2.5) and ok.circles == 3


# --- the whole chain, statistically --------------------------------------------------------
def _synthetic(seed, n_rounds=9.4, noise=0.003, omega=4.146, order=1):
    rng = np.random.default_rng(seed)
    a0, a, b = rng.normal(0, 0.05, 3), rng.normal(0, 0.05, (order, 3)), rng.normal(0, 0.05,
                                                                                    (order, 3))
    ref = circle_track(omega=omega, duration=n_rounds * 2 * np.pi / abs(omega), phase0=0.4)
    t = np.arange(0, ref.t_s[-1], 1 / 200.0) + rng.uniform(0, 1e-3)
    th = omega * t + 0.4
    y = np.tile(a0, (t.size, 1))
    for k in range(1, order + 1):
        y += np.cos(k * th)[:, None] * a[k - 1] + np.sin(k * th)[:, None] * b[k - 1]
    meas = measured_track(omega, 0.3, (1.0, -2.0), 1.5, 0.4, t, y[:, 0], y[:, 1], y[:, 2])
    noisy = Track("meas", t, meas.values + rng.normal(0, noise, meas.values.shape))
    return ref, noisy, (a0, a, b)


@pytest.mark.parametrize("omega", [4.146, -4.146])
def test_segment_fit_within_standard_errors(omega):
    """Over many seeds the standardised errors (fit - truth) / se follow Student's t with
    M - 1 degrees of freedom: the standard errors are calibrated, not just small."""
    from scipy import stats

    M = 6
    z = []
    for seed in range(40):
        ref, meas, (a0, a, b) = _synthetic(seed, omega=omega)
        seg = segment(ref, meas, options=SegmentOptions(circles=M, settle=1))
        assert len(seg.selection.circles) == M
        e = seg.error
        f = fit_series(e.theta, e.values, 1, e.groups)
        z.extend(((f.a0 - a0) / f.a0_se).tolist())
        z.extend(((f.a - a) / f.a_se).ravel().tolist())
        z.extend(((f.b - b) / f.b_se).ravel().tolist())
    z = np.array(z)
    q = stats.t.ppf(0.95, M - 1)
    inside = np.mean(np.abs(z) < q)
    # 360 values: the binomial 99.9% band around 0.90 is about +-0.05.
    assert 0.85 < inside < 0.95
    assert stats.kstest(z, stats.t(M - 1).cdf).pvalue > 1e-3


def test_segment_higher_order():
    ref, meas, (a0, a, b) = _synthetic(3, order=3, noise=0.0005)
    seg = segment(ref, meas, options=SegmentOptions(circles=4, settle=2))
    e = seg.error
    f = fit_series(e.theta, e.values, 3, e.groups)
    assert np.allclose(f.a0, a0, atol=5e-4)
    assert np.allclose(f.a, a, atol=5e-4) and np.allclose(f.b, b, atol=5e-4)


def test_segment_bad_samples():
    ref, meas, _ = _synthetic(0)
    vals = meas.values.copy()
    vals[-300, 0] = np.nan  # inside the last circles
    with pytest.raises(LogFormatError, match="meas: 1 sample.*NaN"):
        segment(ref, Track("meas", meas.t_s, vals))
    vals = meas.values.copy()
    vals[10, 0] = np.nan  # in a settling circle: not used, not an error
    segment(ref, Track("meas", meas.t_s, vals))
    keep = (meas.t_s < 10.0) | (meas.t_s > 10.4)
    with pytest.raises(LogFormatError, match="gap of 0.40"):
        segment(ref, Track("meas", meas.t_s[keep], meas.values[keep]),
                options=SegmentOptions(circles=5, settle=0))
    segment(ref, Track("meas", meas.t_s[keep], meas.values[keep]),
            options=SegmentOptions(circles=5, settle=0, max_gap_s=0.5))
    t = meas.t_s.copy()
    t[100] = t[99]
    with pytest.raises(LogFormatError, match="duplicated"):
        segment(ref, Track("meas", t, meas.values))
    rvals = ref.values.copy()
    rvals[-100, 2] = np.nan
    with pytest.raises(LogFormatError, match="ref: 1 sample.*NaN"):
        segment(Track("ref", ref.t_s, rvals), meas)
    msg = r"only 7 complete circle\(s\) after skipping 2 settling circle\(s\) \(9 complete\); asked"
    with pytest.raises(SegmentationError, match=msg):
        segment(ref, meas, options=SegmentOptions(circles=9, settle=2))
    with pytest.raises(SegmentationError, match="pendulum"):
        segment(ref, meas, options=SegmentOptions(outputs=("u", "p")))


def test_sparse_reference_refused():
    ref = circle_track(omega=8.0, rate=4.0, duration=10.0)  # 2 rad a sample
    with pytest.raises((LogFormatError, SegmentationError)):
        circle_table(ref, estimate_circle(ref))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cx=st.floats(-20, 20), cy=st.floats(-20, 20), radius=st.floats(0.2, 3.0),
       omega=st.floats(1.0, 8.0), sign=st.sampled_from([-1.0, 1.0]),
       phase0=st.floats(-np.pi, np.pi), coef=st.lists(st.floats(-0.1, 0.1), min_size=9,
                                                      max_size=9),
       offset=st.floats(0.0, 0.004))
def test_property_noise_free_error_recovered(cx, cy, radius, omega, sign, phase0, coef, offset):
    """Any circle, direction and phase: a noise-free error series comes back exactly."""
    w = sign * omega
    period = 2 * np.pi / omega
    ref = circle_track(omega=w, radius=radius, centre=(cx, cy), z0=1.0, phase0=phase0,
                       duration=6.2 * period, rate=max(50.0, 20 / period))
    a0, a, b = np.array(coef[:3]), np.array(coef[3:6]), np.array(coef[6:])
    t = np.arange(0, ref.t_s[-1], 1 / 200.0) + offset
    th = w * t + phase0
    y = a0 + np.cos(th)[:, None] * a + np.sin(th)[:, None] * b
    meas = measured_track(w, radius, (cx, cy), 1.0, phase0, t, y[:, 0], y[:, 1], y[:, 2])
    seg = segment(ref, meas, options=SegmentOptions(circles=3, settle=1))
    assert seg.selection.circles == (3, 4, 5)
    e = seg.error
    f = fit_series(e.theta, e.values, 1, e.groups)
    tol = 1e-8 * (1 + abs(cx) + abs(cy))
    assert np.allclose(f.a0, a0, atol=tol) and np.allclose(f.a[0], a, atol=tol)
    assert np.allclose(f.b[0], b, atol=tol)

