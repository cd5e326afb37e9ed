r"""The nominal path of a position-controlled vehicle: one period of a closed path in phase.

A :class:`NominalPath` is the path the user wants a vehicle (Crazyflie, PX4, ArduPilot, the
bundled quad) to fly, again and again. It is stored as a truncated Fourier series in the phase,
per inertial axis (x, y, z; m; z up):

.. math::

    p(\theta) = a_0 + \sum_{k=1}^{N} a_k \cos k\theta + b_k \sin k\theta,
    \qquad \theta = 2\pi \, (t - t_0) / T

where ``T`` is the period (s) and ``t_0`` the instant of phase 0 (the first row of the setpoint
table a flight loops; :data:`PHASE_DEFINITION`). Because the series is exact, velocity and
acceleration (and higher derivatives) are exact too:

.. math::

    \frac{d^m p}{dt^m} = \mathrm{Re} \sum_{k=1}^{N} (j k w)^m (a_k - j b_k) e^{j k \theta},
    \qquad w = 2\pi / T

Circles, figure-eights and Lissajous figures are finite Fourier series, so they are represented
exactly; a sampled path (one period, uniform in phase) becomes its trigonometric interpolant
(:meth:`NominalPath.from_samples`).

Setpoint-offset corrections (inputs ``x, y, z`` in metres, in the same frame and phase):

.. math:: \hat v(\theta) = r_0 + \sum_k r_k \cos k\theta + s_k \sin k\theta

shape the path the vehicle is sent: the *shaped* path is ``p + v_hat``
(:meth:`NominalPath.shaped`), again a :class:`NominalPath`. A learning update measures the error
against the nominal path, not against the shaped one.

Pure numerics; the dictionary form (:meth:`NominalPath.as_dict`, :meth:`NominalPath.from_dict`)
is what a corrections file stores.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.core.series import FourierSeries
from ilctool.errors import CorrectionsError

__all__ = ["NominalPath", "PHASE_DEFINITION", "AXES", "MAX_ORDER"]

#: The phase of a nominal path: ``theta = 2 pi (t - t0) / period_s``, ``t0`` the instant of
#: phase 0 (row 0 of its setpoint table; the start of a lap).
PHASE_DEFINITION = "time"
#: Axes of a nominal path (inertial frame, z up).
AXES: tuple[str, str, str] = ("x", "y", "z")
#: Largest Fourier order a nominal path may have (bounds what a file can make us allocate).
MAX_ORDER = 5000


def _coefficients(value: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CorrectionsError(f"nominal path: {what} must be numbers") from None
    if arr.shape != shape:
        raise CorrectionsError(f"nominal path: {what} must have shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise CorrectionsError(f"nominal path: {what} must be finite")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class NominalPath:
    r"""One period of a closed path as a Fourier series in phase (see the module docstring).

    Attributes
    ----------
    period_s : float
        ``T > 0``, s: the time of one lap.
    a0 : (3,) array
        Mean position, m (x, y, z).
    a, b : (N, 3) arrays
        Cosine and sine coefficients, m; row ``k-1`` is harmonic ``k``.
    frame : str
        Frame of the coordinates; ``"inertial"`` (x, y horizontal, z up, SI).
    phase : str
        Phase definition, :data:`PHASE_DEFINITION` (``theta = 2 pi (t - t0) / T``).

    Raises
    ------
    CorrectionsError
        Non-positive or non-finite period, wrongly shaped or non-finite coefficients, an order
        above :data:`MAX_ORDER`, an unknown frame or phase.
    """

    period_s: float
    a0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    frame: str = "inertial"
    phase: str = PHASE_DEFINITION

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        try:
            period = float(self.period_s)
        except (TypeError, ValueError):
            period = float("nan")
        if isinstance(self.period_s, bool) or not (math.isfinite(period) and period > 0.0):
            raise CorrectionsError(f"nominal path: period_s must be a positive number, got "
                                   f"{self.period_s!r}")
        set_(self, "period_s", period)
        a_shape = np.shape(self.a)
        order = a_shape[0] if len(a_shape) == 2 else -1
        if order < 0 or order > MAX_ORDER:
            raise CorrectionsError(f"nominal path: a must be an (N, 3) array with N <= "
                                   f"{MAX_ORDER}, got shape {a_shape}")
        set_(self, "a0", _coefficients(self.a0, (3,), "a0"))
        set_(self, "a", _coefficients(self.a, (order, 3), "a"))
        set_(self, "b", _coefficients(self.b, (order, 3), "b"))
        if self.frame != "inertial":
            raise CorrectionsError(f"nominal path: frame must be 'inertial', got {self.frame!r}")
        if self.phase != PHASE_DEFINITION:
            raise CorrectionsError(f"nominal path: phase must be {PHASE_DEFINITION!r}, got "
                                   f"{self.phase!r}")

    # -----------------------------------------------------------------------------------------
    @property
    def order(self) -> int:
        """N, the highest harmonic."""
        return int(self.a.shape[0])

    @property
    def series(self) -> FourierSeries:
        """The path as a :class:`~ilctool.core.series.FourierSeries` in its phase, sharing
        ``a0``, ``a``, ``b`` (m): what evaluates it."""
        return FourierSeries(self.a0, self.a, self.b)

    @property
    def omega(self) -> float:
        """Fundamental angular frequency ``w = 2 pi / T``, rad/s."""
        return 2.0 * math.pi / self.period_s

    def phase_at(self, t_s: np.ndarray | float) -> np.ndarray:
        """``theta = 2 pi t / T`` for times ``t_s`` measured from phase 0 (rad, not wrapped)."""
        return np.asarray(t_s, dtype=np.float64) * self.omega

    def evaluate(self, theta: np.ndarray | float, derivative: int = 0) -> np.ndarray:
        r"""The ``derivative``-th time derivative of the path at phases ``theta``.

        Parameters
        ----------
        theta : array_like, shape (n,)
            Phases, rad.
        derivative : int
            ``m >= 0``: 0 position (m), 1 velocity (m/s), 2 acceleration (m/s^2), 3 jerk, ...
            (derivatives with respect to time, ``d theta / dt = 2 pi / T``).

        Returns
        -------
        (n, 3) array
        """
        if isinstance(derivative, bool) or int(derivative) != derivative or derivative < 0:
            raise CorrectionsError(f"nominal path: derivative must be a non-negative integer, "
                                   f"got {derivative!r}")
        return self.series.evaluate(np.atleast_1d(np.asarray(theta, dtype=np.float64)),
                                    int(derivative), phase_rate=self.omega)

    def state(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity and acceleration at times ``t_s`` from phase 0, each (n, 3)."""
        th = self.phase_at(t_s)
        return self.evaluate(th, 0), self.evaluate(th, 1), self.evaluate(th, 2)

    # -----------------------------------------------------------------------------------------
    def shaped(self, r0: Any, r: Any, s: Any) -> NominalPath:
        r"""The path plus setpoint offsets ``v_hat(theta) = r0 + sum r_k cos + s_k sin``.

        Parameters
        ----------
        r0 : (3,) array_like
            Constant offset, m (x, y, z).
        r, s : (M, 3) array_like
            Cosine and sine offset coefficients, m; row ``k-1`` is harmonic ``k``. ``M`` may
            differ from :attr:`order`; the result has order ``max(N, M)``.

        Returns
        -------
        NominalPath
            Same period, frame and phase.
        """
        r_arr = np.asarray(r, dtype=np.float64)
        m = r_arr.shape[0] if r_arr.ndim == 2 else -1
        if m < 0:
            raise CorrectionsError(f"setpoint offsets: r must be an (M, 3) array, got shape "
                                   f"{r_arr.shape}")
        offsets = FourierSeries(_coefficients(r0, (3,), "offset r0"),
                                _coefficients(r_arr, (m, 3), "offset r"),
                                _coefficients(s, (m, 3), "offset s"))
        shaped = self.series + offsets
        return NominalPath(self.period_s, shaped.a0, shaped.a, shaped.b, self.frame, self.phase)

    # -----------------------------------------------------------------------------------------
    @classmethod
    def from_samples(cls, points: Any, period_s: float, order: int | None = None) -> NominalPath:
        r"""The trigonometric interpolant of one period sampled uniformly in phase.

        Parameters
        ----------
        points : (n, 3) array_like
            ``p(theta_i)`` at ``theta_i = 2 pi i / n``, i = 0..n-1 (row 0 at phase 0; the
            closing sample, phase 2 pi, is not repeated), m.
        period_s : float
            ``T``, s.
        order : int, optional
            Harmonics kept, at most ``n // 2`` (the default: the series passes through every
            sample; for even ``n`` the Nyquist harmonic keeps only its cosine, halved).

        Returns
        -------
        NominalPath
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 3:
            raise CorrectionsError(f"nominal path: samples must be an (n >= 3, 3) array, got "
                                   f"shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise CorrectionsError("nominal path: samples must be finite")
        n = pts.shape[0]
        top = n // 2
        if order is None:
            order = top
        if isinstance(order, bool) or int(order) != order or not 0 <= order <= top:
            raise CorrectionsError(f"nominal path: order must be an integer in [0, {top}] for "
                                   f"{n} samples, got {order!r}")
        if order > MAX_ORDER:
            raise CorrectionsError(f"nominal path: order {order} above {MAX_ORDER}")
        spec = np.fft.rfft(pts, axis=0) / n
        c = 2.0 * spec[1:int(order) + 1]
        if n % 2 == 0 and order == top:
            c[-1] *= 0.5
        return cls(period_s, spec[0].real, c.real, -c.imag)

    @classmethod
    def from_function(cls, position: Callable[[np.ndarray], Any], period_s: float, *,
                      samples: int = 1024, tol_m: float = 1e-6) -> NominalPath:
        r"""The Fourier series of a path given as a function of its phase.

        Samples ``position(theta)`` (an ``(n, 3)`` array for ``n`` phases, m; e.g. the
        ``position`` of a path of :mod:`ilctool.sim.paths`) at ``samples`` phases uniform in
        ``[0, 2 pi)``, keeps the trigonometric interpolant (:meth:`from_samples`) and checks it
        at the midpoints between samples.

        Raises
        ------
        CorrectionsError
            The series is off by more than ``tol_m`` at a midpoint (the path is not smooth
            enough for ``samples``; pass more).
        """
        if (isinstance(samples, bool) or int(samples) != samples
                or not 8 <= samples <= 2 * MAX_ORDER):
            raise CorrectionsError(f"nominal path: samples must be an integer in [8, "
                                   f"{2 * MAX_ORDER}], got {samples!r}")
        n = int(samples)
        theta = 2.0 * math.pi * np.arange(n) / n
        path = cls.from_samples(np.asarray(position(theta), dtype=np.float64), period_s,
                                order=(n - 1) // 2)
        mid = theta + math.pi / n
        worst = float(np.max(np.abs(path.evaluate(mid)
                                    - np.asarray(position(mid), dtype=np.float64))))
        if not worst <= tol_m:
            raise CorrectionsError(f"nominal path: {n} samples leave {worst:.3g} m between "
                                   f"samples (tolerance {tol_m:g} m); use more samples")
        return path

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> NominalPath:
        """Inverse of :meth:`as_dict`.

        Raises
        ------
        CorrectionsError
            Missing or malformed entries.
        """
        if not isinstance(data, Mapping):
            raise CorrectionsError("nominal path: expected a mapping")
        try:
            a = data["a"]
            b = data["b"]
            order = len(a)
            if order > MAX_ORDER:
                raise CorrectionsError(f"nominal path: order {order} above {MAX_ORDER}")
            return cls(period_s=data["period_s"], a0=data["a0"],
                       a=np.reshape(np.array(a, dtype=np.float64), (order, 3)),
                       b=np.reshape(np.array(b, dtype=np.float64), (len(b), 3)),
                       frame=data.get("frame", "inertial"),
                       phase=data.get("phase", PHASE_DEFINITION))
        except KeyError as exc:
            raise CorrectionsError(f"nominal path: missing {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise CorrectionsError(f"nominal path: malformed coefficients ({exc})") from None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``period_s``, ``a0`` (3), ``a``, ``b`` (N x 3 rows), ``frame``,
        ``phase``, ``axes``."""
        return {"period_s": self.period_s, "a0": self.a0.tolist(), "a": self.a.tolist(),
                "b": self.b.tolist(), "frame": self.frame, "phase": self.phase,
                "axes": list(AXES)}
