"""fit_arrays/fit_log beyond the paper's case: frames of a circle against its rotating-frame
fit, --order auto on a circle, periodic laps selection, the records, and bad options."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.errors import FitError, SegmentationError
from ilctool.sim.paths import Figure8Path
from ilctool.workflows.fit import fit_arrays

R, OMEGA = 0.3, 4.146


def circle_flight(seed: int = 0, noise: float = 0.002) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
    """Reference on a counter-clockwise circle (12 rounds); measured = reference + a
    rotating-frame error with harmonics 0..2 + white noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 12 * 2 * np.pi / OMEGA, 0.005)
    th = OMEGA * t
    ref = np.column_stack([R * np.cos(th), R * np.sin(th), np.ones_like(t)])
    u = 0.02 + 0.03 * np.cos(th) + 0.01 * np.sin(2 * th)
    v = -0.01 + 0.02 * np.sin(th) + 0.008 * np.cos(2 * th)
    w = 0.005 + 0.01 * np.cos(th)
    c, s = np.cos(th), np.sin(th)
    err = np.column_stack([c * u - s * v, s * u + c * v, w])
    return t, ref, ref + err + rng.normal(0.0, noise, ref.shape)


def test_paper_case_is_unchanged_and_recorded() -> None:
    t, ref, meas = circle_flight()
    fit = fit_arrays(t, meas, ref, order=2)
    auto = fit_arrays(t, meas, ref, order=2, path_kind="auto", frame="rotating")
    for name in ("a0", "a", "b", "a0_se", "a_se", "b_se", "rms", "peak"):
        np.testing.assert_array_equal(getattr(fit, name), getattr(auto, name))
    assert fit.frame == "rotating" and fit.outputs == ("u", "v", "w")
    assert fit.phase is not None and fit.phase["kind"] == "circle"
    assert fit.phase["omega"] == pytest.approx(OMEGA, rel=1e-6)
    assert fit.order_choice is None
    np.testing.assert_allclose(fit.a0, [0.02, -0.01, 0.005], atol=1e-3)


def test_circle_in_the_path_and_inertial_frames() -> None:
    t, ref, meas = circle_flight()
    rot = fit_arrays(t, meas, ref, order=3)
    path = fit_arrays(t, meas, ref, order=3, frame="path")
    assert path.outputs == ("along", "cross", "normal")
    # counter-clockwise: along = v, cross = -u, normal = w (same samples, same phase)
    for name in ("a0", "a", "b"):
        r, p = getattr(rot, name), getattr(path, name)
        np.testing.assert_allclose(p[..., 0], r[..., 1], atol=1e-12)
        np.testing.assert_allclose(p[..., 1], -r[..., 0], atol=1e-12)
        np.testing.assert_allclose(p[..., 2], r[..., 2], atol=1e-12)
    assert path.peak_horizontal == pytest.approx(rot.peak_horizontal, rel=1e-12)
    inertial = fit_arrays(t, meas, ref, order=3, frame="inertial")
    assert inertial.outputs == ("x", "y", "z") and inertial.frame == "inertial"
    # x = u cos - v sin: its first harmonic is u0 cos - v0 sin, plus 0.005 + 0.004 sin from
    # the second harmonics of u and v.
    np.testing.assert_allclose(inertial.a[0, 0], 0.02, atol=2e-3)
    np.testing.assert_allclose(inertial.b[0, 0], 0.019, atol=2e-3)
    np.testing.assert_allclose(inertial.a0[2], 0.005, atol=1e-3)


def test_order_auto_on_a_circle() -> None:
    t, ref, meas = circle_flight(seed=3)
    fit = fit_arrays(t, meas, ref, order="auto", circles=4, settle=1)
    assert fit.order == 2
    assert fit.order_choice is not None
    assert fit.order_choice["per_output"] == {"u": 2, "v": 2, "w": 1}
    assert fit.order_choice["laps"] == 4


def test_periodic_laps_are_selected_like_circles() -> None:
    path, period = Figure8Path(1.0), 5.0
    t = np.arange(0.0, 40.0, 0.01)
    th = 2 * np.pi * (t - 2.0) / period
    ref = path.position(th)
    ref[t < 2.0] = path.position(np.array([0.0]))[0]
    ref[t > 37.0] = path.position(np.array([2 * np.pi * 35.0 / period]))[0]
    lag = path.position(th - 0.3)
    lag[t < 2.0] = ref[t < 2.0]
    lag[t > 37.0] = ref[t > 37.0]
    fit = fit_arrays(t, lag, ref, path_kind="periodic", order=2, circles=3, settle=2)
    assert fit.circles == (4, 5, 6)
    assert fit.phase is not None and fit.phase["laps"] == 7
    assert fit.source["path"]["period_s"] == pytest.approx(period, rel=1e-6)
    window = fit.source["window_s"]
    assert window[0] == pytest.approx(2.0 + 4 * period, abs=0.05)
    with pytest.raises(SegmentationError, match=r"only 5 complete lap\(s\) after skipping 2 "
                                                r"settling lap\(s\)"):
        fit_arrays(t, lag, ref, path_kind="periodic", circles=6, settle=2)
    fit = fit_arrays(t, lag, ref, path_kind="periodic", window=(10.0, 30.0))
    assert fit.circles == (2, 3, 4)  # laps start at 2 + 5k s: 12, 17, 22 (27..32 is out)


def test_bad_options() -> None:
    t, ref, meas = circle_flight()
    with pytest.raises(SegmentationError, match="path must be one of"):
        fit_arrays(t, meas, ref, path_kind="spiral")
    with pytest.raises(SegmentationError, match="frame must be one of"):
        fit_arrays(t, meas, ref, frame="body")
    with pytest.raises(SegmentationError, match="p and q"):
        fit_arrays(t, meas, ref, frame="inertial", outputs=("u", "v", "w", "p", "q"))
    with pytest.raises(FitError, match="order must be"):
        fit_arrays(t, meas, ref, order=-1)
    with pytest.raises(FitError, match="order must be"):
        fit_arrays(t, meas, ref, order="many")
    # a random walk is refused with the reason, also under --path auto (both reasons)
    walk = np.cumsum(np.random.default_rng(1).normal(0, 0.01, ref.shape), axis=0)
    with pytest.raises(SegmentationError, match=r"^arrays: no circular reference: .*; no "
                                                r"periodic reference: .*does not repeat"):
        fit_arrays(t, walk, walk, path_kind="auto")
