r"""Error frames: the tracking error expressed in the frame a fit is made in.

Pure numpy, no I/O. Three frames (SPEC 9):

``rotating`` (outputs ``u, v, w``)
    The circle's rotating frame of the paper (Eqs. 5 and 7); computed by
    :func:`ilctool.core.paths.segmentation.rotating_error` (this module only re-expresses it).
``inertial`` (outputs ``x, y, z``)
    :math:`e = r - r_{ref}`, the reference interpolated linearly onto the measurement stamps.
``path`` (outputs ``along, cross, normal``)
    The inertial error projected on axes that follow the reference's own tangent
    :math:`\hat t = r'(\theta)/\lVert r'(\theta)\rVert` (from the path model, so it is smooth
    even where a logged setpoint repeats samples). For a planar path with plane normal
    :math:`\hat n` (oriented with :math:`n_z \ge 0`; for a horizontal path :math:`\hat n = e_z`)

    .. math::  e_{along} = \hat t \cdot e, \quad e_{cross} = (\hat n \times \hat t)\cdot e,
               \quad e_{normal} = \hat n \cdot e ,

    so for a horizontal path ``cross`` is to the left of the track and ``normal`` is the
    vertical error. A path that is not planar uses :math:`\hat n = e_z` made perpendicular
    to :math:`\hat t` (it must then never move vertically).

For a circle flown counter-clockwise the path frame is ``(v, -u, w)`` of the rotating frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ilctool.core.paths.circles import Track
from ilctool.core.paths.segmentation import RotatingError
from ilctool.core.series import FourierSeries
from ilctool.errors import SegmentationError

__all__ = [
    "FRAMES",
    "FRAME_OUTPUTS",
    "FrameError",
    "inertial_error",
    "plane_normal",
    "path_axes",
    "to_path_frame",
    "rotating_to_inertial",
    "circle_tangent",
]

#: Frame names, the default first for circles.
FRAMES: tuple[str, ...] = ("rotating", "inertial", "path")

#: The outputs of each frame, in order.
FRAME_OUTPUTS: dict[str, tuple[str, ...]] = {
    "rotating": ("u", "v", "w"),
    "inertial": ("x", "y", "z"),
    "path": ("along", "cross", "normal"),
}

#: Largest ratio of the smallest to the largest spread of a path for it to count as planar.
PLANAR_RATIO = 0.02


@dataclass(frozen=True, eq=False)
class FrameError:
    """The error over the selected laps in one frame.

    Attributes
    ----------
    frame : str
        One of :data:`FRAMES`.
    t_s : (n,) array
        Measurement stamps, s.
    theta : (n,) array
        Phase at those stamps, rad.
    groups : (n,) int array
        Lap (or circle) of each sample.
    outputs : tuple of str
        Column names (:data:`FRAME_OUTPUTS` of the frame).
    values : (n, 3) array
        The error, m.
    """

    frame: str
    t_s: np.ndarray
    theta: np.ndarray
    groups: np.ndarray
    outputs: tuple[str, ...]
    values: np.ndarray


def inertial_error(measured: Track, reference: Track, t0: float, t1: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(t, e)``: measurement stamps in ``[t0, t1)`` and ``e = r - r_ref`` there (n, 3), m.

    The reference is interpolated linearly (per axis) onto the measurement stamps.

    Raises
    ------
    SegmentationError
        No measurement sample in the window.
    """
    sel = (measured.t_s >= t0) & (measured.t_s < t1)
    t = measured.t_s[sel]
    if t.size == 0:
        raise SegmentationError(f"{measured.name}: no samples in the window {t0:.3f}..{t1:.3f} s")
    ok = np.all(np.isfinite(reference.values[:, :3]), axis=1)
    tr, rr = reference.t_s[ok], reference.values[ok][:, :3]
    ref = np.column_stack([np.interp(t, tr, rr[:, c]) for c in range(3)])
    return t, measured.values[sel][:, :3] - ref


def plane_normal(model: FourierSeries, samples: int = 720) -> np.ndarray | None:
    """Unit normal of the plane the path lies in (``n_z >= 0``), or ``None`` if not planar."""
    th = 2 * np.pi * np.arange(samples) / samples
    r = model.evaluate(th)
    r = r - r.mean(axis=0)
    _, sv, vt = np.linalg.svd(r, full_matrices=False)
    if not sv[0] > 0 or sv[-1] > PLANAR_RATIO * sv[0]:
        return None
    n = vt[-1]
    if n[2] < 0 or (n[2] == 0 and (n[1] < 0 or (n[1] == 0 and n[0] < 0))):
        n = -n
    return np.asarray(n / np.linalg.norm(n))


def path_axes(tangent: np.ndarray, normal: np.ndarray | None) -> np.ndarray:
    r"""Rows ``(along, cross, normal)`` of the path frame at each sample, (n, 3, 3).

    Parameters
    ----------
    tangent : (n, 3) array
        Direction of motion (any length > 0).
    normal : (3,) array or None
        Plane normal (:func:`plane_normal`); ``None``: :math:`e_z` made perpendicular to the
        tangent.

    Raises
    ------
    SegmentationError
        The reference stands still (no tangent), or a non-planar path moves vertically.
    """
    tan = np.asarray(tangent, dtype=np.float64)
    speed = np.linalg.norm(tan, axis=1)
    if not np.all(speed > 1e-9 * max(float(np.max(speed, initial=0.0)), 1e-300)):
        raise SegmentationError("path frame: the reference stands still on the path "
                                "(no tangent); use --frame inertial")
    t_hat = tan / speed[:, None]
    if normal is not None:
        n_hat = np.broadcast_to(np.asarray(normal, dtype=np.float64), t_hat.shape)
        # Remove what the tangent has along the normal (zero for an exactly planar path).
        n_hat = n_hat - np.sum(n_hat * t_hat, axis=1)[:, None] * t_hat
    else:
        ez = np.broadcast_to(np.array([0.0, 0.0, 1.0]), t_hat.shape)
        n_hat = ez - t_hat[:, 2:3] * t_hat
    size = np.linalg.norm(n_hat, axis=1)
    if np.any(size < 0.1):
        raise SegmentationError("path frame: the path is not planar and moves vertically, so "
                                "cross-track is undefined there; use --frame inertial")
    n_hat = n_hat / size[:, None]
    c_hat = np.cross(n_hat, t_hat)
    return np.stack([t_hat, c_hat, n_hat], axis=1)


def to_path_frame(error_xyz: np.ndarray, theta: np.ndarray, model: FourierSeries) -> np.ndarray:
    """The inertial error ``(n, 3)`` at phases ``theta`` in the path frame of ``model``, m."""
    axes = path_axes(model.evaluate(theta, 1), plane_normal(model))
    return np.asarray(np.einsum("nij,nj->ni", axes, np.asarray(error_xyz, dtype=np.float64)))


def rotating_to_inertial(error: RotatingError) -> np.ndarray:
    r"""The inertial error ``(n, 3)`` from a rotating-frame one (outputs ``u, v, w``):
    :math:`[x, y] = R_z(\theta)[u, v]`, :math:`z = w`, m.

    Raises
    ------
    SegmentationError
        ``u``, ``v`` or ``w`` missing.
    """
    try:
        iu, iv, iw = (error.outputs.index(o) for o in ("u", "v", "w"))
    except ValueError:
        raise SegmentationError("the inertial and path frames need the outputs u, v, w of the "
                                "circle") from None
    c, s = np.cos(error.theta), np.sin(error.theta)
    u, v = error.values[:, iu], error.values[:, iv]
    return np.column_stack([c * u - s * v, s * u + c * v, error.values[:, iw]])


def circle_tangent(theta: np.ndarray, omega: float) -> np.ndarray:
    r"""Direction of motion on a circle at its angle phase ``theta``:
    :math:`\operatorname{sign}(\Omega)(-\sin\theta, \cos\theta, 0)`, (n, 3)."""
    th = np.asarray(theta, dtype=np.float64)
    sgn = 1.0 if omega > 0 else -1.0
    return np.asarray(sgn * np.column_stack([-np.sin(th), np.cos(th), np.zeros_like(th)]))
