r"""Disturbances of the simulated rig: what makes the real flight differ from the controller model.

Two kinds, as on the real rig (paper Sec. II-D):

* **Repeatable** ones act the same way on every round and cause the paper's kind of error (a mean
  offset plus an error oscillating at ``Omega`` in the rotating frame): a thrust-coefficient error
  (:class:`ThrustGain`), a constant wind with linear drag (:class:`Wind`), a motion-capture frame
  that is offset or tilted (:class:`MocapFrame`), a pendulum longer or shorter than the
  controller believes (:class:`PendulumMismatch`) and a slower rate loop (:class:`RateLag`).
* **Non-repeatable** ones differ from round to round: measurement noise
  (:class:`MeasurementNoise`) and turbulence (:class:`Turbulence`). Their random sequences are
  drawn up front from ``np.random.default_rng`` seeded by the run's seed (:func:`draw_noise`), so
  a run is reproducible bit for bit.

All classes are frozen dataclasses with SI fields; constructing one with a bad value raises
:class:`~ilctool.errors.ScenarioError`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ilctool.errors import ScenarioError

__all__ = [
    "ThrustGain",
    "Wind",
    "MocapFrame",
    "PendulumMismatch",
    "RateLag",
    "MeasurementNoise",
    "Turbulence",
    "NoiseDraws",
    "draw_noise",
]


def _number(value: Any, name: str, *, minimum: float | None = None, positive: bool = False,
            maximum: float | None = None) -> float:
    if isinstance(value, bool):
        raise ScenarioError(f"scenario: {name} must be a number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"scenario: {name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ScenarioError(f"scenario: {name} must be finite, got {out}")
    if positive and out <= 0.0:
        raise ScenarioError(f"scenario: {name} must be positive, got {out}")
    if minimum is not None and out < minimum:
        raise ScenarioError(f"scenario: {name} must be >= {minimum}, got {out}")
    if maximum is not None and out > maximum:
        raise ScenarioError(f"scenario: {name} must be <= {maximum}, got {out}")
    return out


def _vector(value: Any, name: str, size: int) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence | np.ndarray):
        raise ScenarioError(f"scenario: {name} must be a list of {size} numbers, got {value!r}")
    if len(value) != size:
        raise ScenarioError(f"scenario: {name} must have {size} entries, got {len(value)}")
    return tuple(_number(v, f"{name}[{i}]") for i, v in enumerate(value))


@dataclass(frozen=True)
class ThrustGain:
    r"""Thrust-coefficient error: the rotors deliver ``gain`` times the commanded thrust.

    .. math:: a_{actual} = g_T \, \mathrm{clip}(a_{cmd}, a_{min}, a_{max})

    Repeatable; in the rotating frame it is a constant (harmonic 0) error, mostly in height ``w``.

    Attributes
    ----------
    gain : float
        ``g_T > 0``, actual / commanded thrust (1 = no error).
    """

    gain: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "gain", _number(self.gain, "thrust.gain", positive=True))

    @property
    def active(self) -> bool:
        return self.gain != 1.0


@dataclass(frozen=True)
class Wind:
    r"""Constant wind with linear (rotor) drag on the vehicle.

    .. math:: d = D\,(w - \dot p_{vehicle}),\qquad D = \mathrm{diag}(k_h, k_h, k_v)

    A constant wind is a constant inertial force, i.e. an error oscillating at ``Omega``
    (harmonic 1) in the rotating frame; the drag of the circular motion itself is constant in the
    rotating frame (harmonic 0). Both are repeatable.

    Attributes
    ----------
    velocity_m_s : (3,) tuple
        Wind velocity in the inertial frame, m/s.
    drag_horizontal_1_s, drag_vertical_1_s : float
        Mass-normalized linear drag coefficients ``k_h, k_v >= 0``, 1/s.
    """

    velocity_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_horizontal_1_s: float = 0.0
    drag_vertical_1_s: float = 0.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "velocity_m_s", _vector(self.velocity_m_s, "wind.velocity_m_s", 3))
        set_(self, "drag_horizontal_1_s",
             _number(self.drag_horizontal_1_s, "wind.drag_horizontal_1_s", minimum=0.0))
        set_(self, "drag_vertical_1_s",
             _number(self.drag_vertical_1_s, "wind.drag_vertical_1_s", minimum=0.0))

    @property
    def active(self) -> bool:
        return self.drag_horizontal_1_s > 0.0 or self.drag_vertical_1_s > 0.0


@dataclass(frozen=True)
class MocapFrame:
    r"""A motion-capture frame that is offset and tilted against the true (gravity-aligned) one.

    .. math:: p_{measured} = R_y(\vartheta_y) R_x(\vartheta_x)\, p_{true} + o

    The same rotation applies to the measured attitude and the pendulum's relative position. An
    offset alone is invisible in the measurements (the controller holds the *measured* position
    on the circle, so only the ground truth shows a constant inertial offset, i.e. harmonic 1 in
    the rotating frame); a tilt makes the controller's gravity direction wrong and is visible.

    Attributes
    ----------
    offset_m : (3,) tuple
        ``o``, m.
    tilt_rad : (2,) tuple
        ``(vartheta_x, vartheta_y)``: rotation of the measured frame about x, then y, rad.
    """

    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt_rad: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "offset_m", _vector(self.offset_m, "mocap.offset_m", 3))
        tilt = _vector(self.tilt_rad, "mocap.tilt_rad", 2)
        if any(abs(t) > math.radians(10.0) for t in tilt):
            raise ScenarioError(f"scenario: mocap tilt must stay within 10 deg, got {tilt} rad")
        set_(self, "tilt_rad", tilt)

    @property
    def active(self) -> bool:
        return any(self.offset_m) or any(self.tilt_rad)

    def rotation(self) -> tuple[tuple[float, float, float], ...]:
        """The 3 x 3 rotation ``Ry(vartheta_y) Rx(vartheta_x)`` as nested tuples (row major)."""
        tx, ty = self.tilt_rad
        cx, sx, cy, sy = math.cos(tx), math.sin(tx), math.cos(ty), math.sin(ty)
        return ((cy, sy * sx, sy * cx),
                (0.0, cx, -sx),
                (-sy, cy * sx, cy * cx))


@dataclass(frozen=True)
class PendulumMismatch:
    """The real pendulum's centre of mass is not where the controller's model puts it.

    Attributes
    ----------
    length_m : float or None
        Pendulum length of the *plant*, m (``None``: the same as the controller's). The
        controller keeps its nominal ``p_bar``, which is not the real equilibrium: a constant
        (harmonic 0) error in the rotating frame.
    """

    length_m: float | None = None

    def __post_init__(self) -> None:
        if self.length_m is not None:
            object.__setattr__(self, "length_m",
                               _number(self.length_m, "pendulum.length_m", positive=True))

    @property
    def active(self) -> bool:
        return self.length_m is not None


@dataclass(frozen=True)
class RateLag:
    """An inner rate loop slower than the rig parameters say.

    Attributes
    ----------
    time_constant_s : float or None
        Time constant of the plant's first-order body-rate lag, s (``None``: the rig's
        ``rate_time_constant_s``). The controller's model has no rate lag at all, so this only
        changes how much it misses.
    """

    time_constant_s: float | None = None

    def __post_init__(self) -> None:
        if self.time_constant_s is not None:
            object.__setattr__(
                self, "time_constant_s",
                _number(self.time_constant_s, "rate_lag.time_constant_s", positive=True,
                        maximum=0.2))

    @property
    def active(self) -> bool:
        return self.time_constant_s is not None


@dataclass(frozen=True)
class MeasurementNoise:
    """White Gaussian motion-capture noise, independent per sample and axis.

    Attributes
    ----------
    position_m : float
        Standard deviation of each measured vehicle position coordinate, m.
    attitude_rad : float
        Standard deviation of each measured ZYX Euler angle, rad.
    pendulum_m : float
        Standard deviation of each measured pendulum coordinate ``(r, s, zeta)``, m.
    """

    position_m: float = 0.0
    attitude_rad: float = 0.0
    pendulum_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("position_m", "attitude_rad", "pendulum_m"):
            object.__setattr__(self, name, _number(getattr(self, name), f"noise.{name}",
                                                   minimum=0.0, maximum=0.1))

    @property
    def active(self) -> bool:
        return self.position_m > 0.0 or self.attitude_rad > 0.0 or self.pendulum_m > 0.0


@dataclass(frozen=True)
class Turbulence:
    r"""Random gusts: a first-order Gauss-Markov acceleration on the vehicle, per inertial axis.

    .. math:: \dot d = -d/\tau + \sigma \sqrt{2/\tau}\,\xi(t)

    discretised exactly with the hold period the simulator uses (10 ms, independent of the
    integration step, so the realisation does not depend on it) and held over it; ``sigma`` is
    the stationary standard deviation (the first value is drawn from the stationary
    distribution).

    Attributes
    ----------
    std_m_s2 : float
        Horizontal standard deviation ``sigma``, m/s^2.
    vertical_ratio : float
        Vertical standard deviation as a fraction of ``sigma``.
    correlation_time_s : float
        ``tau``, s.
    """

    std_m_s2: float = 0.0
    vertical_ratio: float = 0.5
    correlation_time_s: float = 0.5

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "std_m_s2", _number(self.std_m_s2, "turbulence.std_m_s2", minimum=0.0,
                                       maximum=20.0))
        set_(self, "vertical_ratio", _number(self.vertical_ratio, "turbulence.vertical_ratio",
                                             minimum=0.0, maximum=10.0))
        set_(self, "correlation_time_s", _number(
            self.correlation_time_s, "turbulence.correlation_time_s", positive=True))

    @property
    def active(self) -> bool:
        return self.std_m_s2 > 0.0


@dataclass(frozen=True, eq=False)
class NoiseDraws:
    """The random sequences of one run, drawn before it starts.

    Attributes
    ----------
    position : (n, 3) array
        Additive vehicle-position noise per motion-capture sample, m.
    attitude : (n, 3) array
        Additive (alpha, beta, gamma) noise per sample, rad.
    pendulum : (n, 3) array
        Additive (r, s, zeta) noise per sample, m.
    gust : (n_steps, 3) array
        Turbulence acceleration held over each hold period, m/s^2.
    """

    position: np.ndarray
    attitude: np.ndarray
    pendulum: np.ndarray
    gust: np.ndarray


def draw_noise(seed: int, n_samples: int, n_steps: int, step_s: float,
               noise: MeasurementNoise, turbulence: Turbulence) -> NoiseDraws:
    """Draw all random sequences of a run from ``np.random.default_rng``.

    Measurement noise and turbulence come from independent child streams of
    ``np.random.SeedSequence(seed)``, so switching one on or off leaves the other unchanged, and
    the same seed always gives the same arrays.

    Parameters
    ----------
    seed : int
        Non-negative seed.
    n_samples : int
        Number of motion-capture samples.
    n_steps : int
        Number of turbulence hold periods.
    step_s : float
        Turbulence hold period, s (for the exact discretisation of the Gauss-Markov process).
    """
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ScenarioError(f"scenario: seed must be a non-negative integer, got {seed!r}")
    meas_seq, gust_seq = np.random.SeedSequence(int(seed)).spawn(2)
    meas = np.random.default_rng(meas_seq)
    # Always draw the same number of values so a noise level of zero changes nothing else.
    z = meas.standard_normal((3, n_samples, 3))
    position = z[0] * noise.position_m
    attitude = z[1] * noise.attitude_rad
    pendulum = z[2] * noise.pendulum_m
    gust = np.zeros((n_steps, 3))
    if turbulence.active and n_steps > 0:
        rng = np.random.default_rng(gust_seq)
        sig = np.array([1.0, 1.0, turbulence.vertical_ratio]) * turbulence.std_m_s2
        phi = math.exp(-step_s / turbulence.correlation_time_s)
        drive = rng.standard_normal((n_steps, 3)) * (sig * math.sqrt(1.0 - phi * phi))
        drive[0] = rng.standard_normal(3) * sig
        from scipy.signal import lfilter

        gust = lfilter([1.0], [1.0, -phi], drive, axis=0)
    for arr in (position, attitude, pendulum, gust):
        arr.setflags(write=False)
    return NoiseDraws(position=position, attitude=attitude, pendulum=pendulum, gust=gust)
