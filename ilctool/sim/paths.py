r"""Nominal periodic paths with exact derivatives: circle, figure-eight, Lissajous, a table.

Each path is a closed curve :math:`r(\theta)` of its phase :math:`\theta` (rad, period
:math:`2\pi`), in the inertial frame of SPEC 2 (m, z up). Flown with period T, the phase is
:math:`\theta = 2\pi (t - t_0)/T` (SPEC 9), so with :math:`\dot\theta = \omega = 2\pi/T`

.. math::  p = r(\theta), \quad v = \omega\, r'(\theta), \quad a = \omega^2 r''(\theta).

:meth:`Path.state` returns the three; :meth:`Path.derivative` the phase derivatives
:math:`d^n r / d\theta^n` themselves (closed forms, no finite differences; a table is a periodic
cubic spline, whose derivatives are those of the spline).

=============  ===============================================================================
``circle``     :math:`c + R(\cos\theta, \pm\sin\theta, 0)` (counter-clockwise for ``+``)
``figure8``    :math:`c + Q\,(A\sin\theta,\ \tfrac{A}{2}\sin 2\theta,\ 0)`; ``plane="xz"``
               rotates it into the vertical x-z plane (:math:`Q` = rotation about x by 90 deg)
``lissajous``  :math:`c + (A_x \sin(a\theta + \varphi),\ A_y \sin(b\theta),\ 0)`, integers a, b
``table``      the rows ``t, x, y, z`` of one period of a CSV file, t from 0, phase
               :math:`2\pi t / T`
=============  ===============================================================================

The pendulum rig keeps circles (SPEC 3); a position-controlled vehicle flies any of these.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilctool.errors import SimulationError

__all__ = ["Path", "CirclePath", "Figure8Path", "LissajousPath", "TablePath", "make_path",
           "PATH_KINDS"]

#: Names :func:`make_path` accepts (besides a CSV file).
PATH_KINDS: tuple[str, ...] = ("circle", "figure8", "lissajous")

#: Most rows a path table may hold.
MAX_TABLE_ROWS = 1_000_000


class Path:
    """A closed curve of its phase (abstract: subclasses give :meth:`derivative`)."""

    def derivative(self, theta: np.ndarray, n: int = 0) -> np.ndarray:
        r""":math:`d^n r / d\theta^n` at phases ``theta`` (rad), shape (m, 3), m/rad^n."""
        raise NotImplementedError

    def position(self, theta: np.ndarray) -> np.ndarray:
        """Positions at phases ``theta`` (rad), (m, 3) in m."""
        return self.derivative(theta, 0)

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        """Same as :meth:`position` (so a path is the ``nominal`` of
        :func:`~ilctool.core.paths.periodic.align_phase`)."""
        return self.position(theta)

    def state(self, theta: np.ndarray, period_s: float) -> tuple[np.ndarray, np.ndarray,
                                                                  np.ndarray]:
        """Position (m), velocity (m/s) and acceleration (m/s^2) at ``theta`` flown with
        period ``period_s`` (s), each (m, 3)."""
        if not (np.isfinite(period_s) and period_s > 0):
            raise SimulationError(f"path period must be a positive number of seconds, "
                                  f"got {period_s!r}")
        w = 2 * np.pi / period_s
        return (self.derivative(theta, 0), w * self.derivative(theta, 1),
                w * w * self.derivative(theta, 2))

    def length(self, samples: int = 20000) -> float:
        """Length of one lap, m (trapezoid on ``|r'(theta)|``)."""
        th = 2 * np.pi * np.arange(samples) / samples
        return float(np.mean(np.linalg.norm(self.derivative(th, 1), axis=1)) * 2 * np.pi)

    def period_for_speed(self, speed_m_s: float) -> float:
        """The period (s) that flies the path at mean speed ``speed_m_s`` (m/s)."""
        if not (np.isfinite(speed_m_s) and speed_m_s > 0):
            raise SimulationError(f"speed must be positive, got {speed_m_s!r}")
        return self.length() / speed_m_s


def _theta(theta: np.ndarray) -> np.ndarray:
    return np.asarray(theta, dtype=np.float64).reshape(-1)


def _trig(arg: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``d^n/dx^n`` of ``(sin x, cos x)`` at ``arg`` (without the chain-rule factor)."""
    s = np.sin(arg + n * np.pi / 2)
    c = np.cos(arg + n * np.pi / 2)
    return s, c


def _check_center(center: Any) -> np.ndarray:
    c = np.asarray(center, dtype=np.float64).reshape(-1)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise SimulationError(f"path centre must be three finite numbers, got {center!r}")
    return c


def _positive(value: float, what: str) -> float:
    v = float(value)
    if not (np.isfinite(v) and v > 0):
        raise SimulationError(f"{what} must be positive, got {value!r}")
    return v


@dataclass(frozen=True)
class CirclePath(Path):
    """Horizontal circle of radius ``radius`` (m) about ``center`` (m), ``direction`` +1
    counter-clockwise seen from above, -1 clockwise; phase 0 at ``center + (R, 0, 0)``."""

    radius: float = 1.0
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    direction: int = 1

    def __post_init__(self) -> None:
        _positive(self.radius, "circle radius")
        _check_center(self.center)
        if self.direction not in (1, -1):
            raise SimulationError(f"circle direction must be +1 or -1, got {self.direction!r}")

    def derivative(self, theta: np.ndarray, n: int = 0) -> np.ndarray:
        th = _theta(theta)
        s, c = _trig(th, n)
        out = np.column_stack([self.radius * c, self.direction * self.radius * s,
                               np.zeros_like(th)])
        return out + _check_center(self.center) if n == 0 else out


#: Rotations of the planar figure-eight into its plane.
_PLANES: dict[str, np.ndarray] = {
    "xy": np.eye(3),
    "xz": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # Rx(+90 deg)
}


@dataclass(frozen=True)
class Figure8Path(Path):
    r"""Figure-eight (Gerono lemniscate) :math:`(A\sin\theta, \tfrac{A}{2}\sin 2\theta)`,
    ``scale`` A (m, half the long axis), in the ``plane`` ``"xy"`` (horizontal) or ``"xz"``
    (vertical: the short axis along z), about ``center`` (m). Phase 0 at the crossing."""

    scale: float = 1.0
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)
    plane: str = "xy"

    def __post_init__(self) -> None:
        _positive(self.scale, "figure-eight scale")
        _check_center(self.center)
        if self.plane not in _PLANES:
            raise SimulationError(f"figure-eight plane must be one of {', '.join(_PLANES)}, "
                                  f"got {self.plane!r}")

    def derivative(self, theta: np.ndarray, n: int = 0) -> np.ndarray:
        th = _theta(theta)
        s1, _ = _trig(th, n)
        s2, _ = _trig(2 * th, n)
        A = self.scale
        local = np.column_stack([A * s1, 0.5 * A * (2.0**n) * s2, np.zeros_like(th)])
        out = local @ _PLANES[self.plane].T
        return out + _check_center(self.center) if n == 0 else out


@dataclass(frozen=True)
class LissajousPath(Path):
    r"""Lissajous curve :math:`(A_x\sin(a\theta + \varphi), A_y\sin(b\theta), 0)` about
    ``center`` (m); ``a``, ``b`` positive integers (the ratio a:b), ``phase_rad`` :math:`\varphi`.
    NanoBench's "3:2, amplitudes 0.6 m, phase 90 deg" is ``LissajousPath(0.6, 0.6, 3, 2,
    pi/2)``."""

    amplitude_x: float = 0.6
    amplitude_y: float = 0.6
    a: int = 3
    b: int = 2
    phase_rad: float = float(np.pi / 2)
    center: tuple[float, float, float] = (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        _positive(self.amplitude_x, "Lissajous amplitude x")
        _positive(self.amplitude_y, "Lissajous amplitude y")
        for name in ("a", "b"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise SimulationError(f"Lissajous {name} must be a positive integer, got {v!r}")
        if not np.isfinite(self.phase_rad):
            raise SimulationError("Lissajous phase must be finite")
        _check_center(self.center)

    def derivative(self, theta: np.ndarray, n: int = 0) -> np.ndarray:
        th = _theta(theta)
        sx, _ = _trig(self.a * th + self.phase_rad, n)
        sy, _ = _trig(self.b * th, n)
        out = np.column_stack([self.amplitude_x * float(self.a) ** n * sx,
                               self.amplitude_y * float(self.b) ** n * sy, np.zeros_like(th)])
        return out + _check_center(self.center) if n == 0 else out


@dataclass(frozen=True, eq=False)
class TablePath(Path):
    r"""One period of a path given as rows ``t, x, y, z`` (t in s from 0, increasing).

    The period is ``t[-1] - t[0]`` when the last row repeats the first (closed table), else
    ``t[-1] + (t[1] - t[0])`` (the row after the last is row 0 again, as in a setpoint table,
    SPEC 9). The curve is the periodic cubic spline through the rows at phases
    :math:`2\pi t / T`.
    """

    t_s: np.ndarray
    xyz: np.ndarray
    name: str = "table"
    period_s: float = field(init=False)

    def __post_init__(self) -> None:
        from scipy.interpolate import CubicSpline

        t = np.asarray(self.t_s, dtype=np.float64).reshape(-1)
        xyz = np.asarray(self.xyz, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape != (t.size, 3):
            raise SimulationError(f"{self.name}: a path table needs columns t,x,y,z")
        if t.size < 4:
            raise SimulationError(f"{self.name}: a path table needs at least 4 rows, "
                                  f"got {t.size}")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(xyz))):
            raise SimulationError(f"{self.name}: the path table holds NaN or infinite values")
        if np.any(np.diff(t) <= 0):
            raise SimulationError(f"{self.name}: t must be strictly increasing")
        t = t - t[0]
        closed = bool(np.allclose(xyz[-1], xyz[0], rtol=0, atol=1e-9))
        if closed:
            period = float(t[-1])
            tt, pts = t, xyz.copy()
            pts[-1] = pts[0]
        else:
            period = float(t[-1] + t[1])
            tt, pts = np.append(t, period), np.vstack([xyz, xyz[:1]])
        object.__setattr__(self, "period_s", period)
        object.__setattr__(self, "_spline",
                           CubicSpline(2 * np.pi * tt / period, pts, bc_type="periodic"))

    @classmethod
    def from_csv(cls, path: str | os.PathLike[str]) -> TablePath:
        """Read ``t,x,y,z`` rows (a header row naming them first; extra columns ignored).

        Raises
        ------
        SimulationError
            Unreadable file, missing columns, too many rows, bad values.
        """
        name = os.fspath(path)
        try:
            with open(name, encoding="utf-8") as fh:
                header = fh.readline().strip().split(",")
                cols = [h.strip().lower() for h in header]
                try:
                    idx = [cols.index(c) for c in ("t", "x", "y", "z")]
                except ValueError:
                    raise SimulationError(f"{name}: a path table needs columns t,x,y,z; "
                                          f"its header is {','.join(header)}") from None
                rows: list[list[float]] = []
                for line_no, line in enumerate(fh, start=2):
                    if not line.strip():
                        continue
                    if len(rows) >= MAX_TABLE_ROWS:
                        raise SimulationError(f"{name}: more than {MAX_TABLE_ROWS} rows")
                    parts = line.split(",")
                    try:
                        rows.append([float(parts[i]) for i in idx])
                    except (ValueError, IndexError):
                        raise SimulationError(f"{name}: line {line_no}: not numbers in "
                                              "t,x,y,z") from None
        except OSError as err:
            raise SimulationError(f"{name}: cannot read ({err.strerror})") from None
        except UnicodeDecodeError:
            raise SimulationError(f"{name}: not a text CSV file") from None
        arr = np.asarray(rows, dtype=np.float64).reshape(-1, 4)
        return cls(arr[:, 0], arr[:, 1:], name=os.path.basename(name))

    def derivative(self, theta: np.ndarray, n: int = 0) -> np.ndarray:
        th = np.mod(_theta(theta), 2 * np.pi)
        spline = self._spline  # type: ignore[attr-defined]
        return np.asarray(spline(th, n)) if n <= 3 else np.zeros((th.size, 3))


def make_path(kind: str, **params: Any) -> Path:
    """A path by name (:data:`PATH_KINDS`) with its parameters, or from a CSV file
    (``kind`` ending in ``.csv``).

    Raises
    ------
    SimulationError
        Unknown kind or bad parameters.
    """
    if kind.lower().endswith(".csv"):
        return TablePath.from_csv(kind)
    classes: dict[str, type[Path]] = {"circle": CirclePath, "figure8": Figure8Path,
                                      "lissajous": LissajousPath}
    cls = classes.get(kind)
    if cls is None:
        raise SimulationError(f"unknown path {kind!r}: one of {', '.join(PATH_KINDS)} or a "
                              "FILE.csv with columns t,x,y,z")
    try:
        return cls(**params)
    except TypeError as err:
        raise SimulationError(f"path {kind}: {err}") from None
