"""Error frames: inertial interpolation, the path frame against closed forms (horizontal and
vertical paths), and the circle's rotating frame re-expressed (the segmentation's own error)."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.paths.circles import Track
from ilctool.core.paths.frames import (
    FRAME_OUTPUTS,
    circle_tangent,
    inertial_error,
    path_axes,
    plane_normal,
    rotating_to_inertial,
    to_path_frame,
)
from ilctool.core.paths.segmentation import SegmentOptions, segment
from ilctool.core.series import FourierSeries
from ilctool.errors import SegmentationError
from ilctool.sim.paths import CirclePath, Figure8Path, LissajousPath, Path


def model_of(path: Path, order: int = 6) -> FourierSeries:
    """Exact Fourier coefficients of a path by FFT of 64 samples (its harmonics are <= 3)."""
    th = 2 * np.pi * np.arange(64) / 64
    F = np.fft.rfft(path.position(th), axis=0) / 64
    return FourierSeries(F[0].real, 2 * F[1:order + 1].real, -2 * F[1:order + 1].imag)


def test_inertial_error_interpolates_the_reference() -> None:
    tr = np.arange(0.0, 10.0, 0.1)
    ref = Track("ref", tr, np.column_stack([tr, 2 * tr, np.ones_like(tr)]))
    tm = np.arange(0.05, 9.0, 0.037)
    meas = Track("meas", tm, np.column_stack([tm + 0.01, 2 * tm, np.full_like(tm, 0.9)]))
    t, e = inertial_error(meas, ref, 1.0, 5.0)
    assert t[0] >= 1.0 and t[-1] < 5.0
    np.testing.assert_allclose(e, np.tile([0.01, 0.0, -0.1], (t.size, 1)), atol=1e-12)
    with pytest.raises(SegmentationError, match="no samples"):
        inertial_error(meas, ref, 9.5, 9.9)


def test_path_frame_of_a_horizontal_circle_is_v_minus_u_w() -> None:
    m = model_of(CirclePath(0.5, (0.2, 0.1, 1.0)))
    np.testing.assert_allclose(plane_normal(m), [0, 0, 1], atol=1e-12)
    th = np.linspace(0, 2 * np.pi, 50)
    e = np.random.default_rng(0).normal(size=(th.size, 3))
    pf = to_path_frame(e, th, m)
    c, s = np.cos(th), np.sin(th)
    u = c * e[:, 0] + s * e[:, 1]
    v = -s * e[:, 0] + c * e[:, 1]
    np.testing.assert_allclose(pf, np.column_stack([v, -u, e[:, 2]]), atol=1e-12)


def test_path_frame_of_a_vertical_figure_eight() -> None:
    path = Figure8Path(1.0, (0.0, 0.3, 1.5), plane="xz")
    m = model_of(path)
    n = plane_normal(m)
    np.testing.assert_allclose(n, [0, 1, 0], atol=1e-12)
    th = np.linspace(0, 2 * np.pi, 73)
    axes = path_axes(m.evaluate(th, 1), n)
    tan = path.derivative(th, 1)
    tan /= np.linalg.norm(tan, axis=1)[:, None]
    np.testing.assert_allclose(axes[:, 0], tan, atol=1e-12)
    np.testing.assert_allclose(axes[:, 2], np.tile([0, 1, 0], (th.size, 1)), atol=1e-12)
    # orthonormal, right-handed
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", axes, axes),
                               np.broadcast_to(np.eye(3), axes.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(axes), 1.0, atol=1e-12)
    # an error out of the plane is all "normal"
    pf = to_path_frame(np.tile([0.0, 0.02, 0.0], (th.size, 1)), th, m)
    np.testing.assert_allclose(pf, np.tile([0, 0, 0.02], (th.size, 1)), atol=1e-12)


def test_non_planar_path_uses_the_vertical() -> None:
    class Tilted(Path):
        def derivative(self, theta: np.ndarray, n: int = 0) -> np.ndarray:
            base = LissajousPath(0.6, 0.6, 3, 2, np.pi / 2).derivative(theta, n)
            base[:, 2] = 0.3 * np.sin(theta + n * np.pi / 2) + (1.0 if n == 0 else 0.0)
            return base

    m = model_of(Tilted())
    assert plane_normal(m) is None
    th = np.linspace(0, 2 * np.pi, 40)
    axes = path_axes(m.evaluate(th, 1), None)
    assert np.all(axes[:, 1, 2] == pytest.approx(0.0, abs=1e-12))  # cross is horizontal
    assert np.all(axes[:, 2, 2] > 0)
    with pytest.raises(SegmentationError, match="moves vertically"):
        path_axes(np.array([[0.0, 0.0, 1.0]]), None)
    with pytest.raises(SegmentationError, match="stands still"):
        path_axes(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), None)


def test_rotating_to_inertial_round_trips_the_segmentation_error() -> None:
    """The circle's error from core.segmentation, back in x, y, z, is measured - reference."""
    R, omega = 0.3, 4.146
    t = np.arange(0.0, 12.0, 0.005)
    th = omega * t
    ref = np.column_stack([R * np.cos(th), R * np.sin(th), np.ones_like(t)])
    err = np.column_stack([0.01 * np.cos(2 * th), 0.02 * np.ones_like(t), 0.005 * np.sin(th)])
    seg = segment(Track("ref", t, ref), Track("meas", t, ref + err),
                  options=SegmentOptions(circles=3, settle=1))
    back = rotating_to_inertial(seg.error)
    sel = (t >= seg.selection.t_start) & (t < seg.selection.t_end)
    np.testing.assert_allclose(back, err[sel], atol=1e-9)
    np.testing.assert_allclose(circle_tangent(np.array([0.0]), -1.0), [[0, -1, 0]])
    assert FRAME_OUTPUTS["rotating"] == seg.error.outputs
