r"""Parameters and nominal circle of the bundled rig: a quadrocopter balancing an inverted pendulum.

The rig flies a horizontal circle of radius ``R`` about ``center_xy_m`` at height ``height_m`` with
signed rate ``Omega`` (SPEC 2, 3.4, 3.5). In the frame rotating with the reference point the
nominal motion is an equilibrium (paper Eqs. 8-12):

.. math::

    \bar\mu = \arctan(-\Omega^2 R / g), \quad \bar\nu = 0, \quad
    \bar a = \sqrt{g^2 + (\Omega^2 R)^2}, \quad \bar q = 0,

and :math:`\bar p` is the root in ``(-R, 0)`` of
:math:`\Omega^2 (R + p) + g p / \sqrt{L^2 - p^2} = 0`.

Yaw convention (contract for the simulator and controller)
----------------------------------------------------------
The yaw ``alpha`` is **the inertial ZYX Euler yaw angle of the vehicle**, the same number in the
inertial plant state and in the rotating-frame state; it is *not* measured relative to the rotating
frame. As in the paper ("we chose a constant yaw angle alpha = 0"), the nominal yaw is constant,
``alpha_bar = 0``, and the nominal yaw-rate input is ``alpha_dot_bar = 0``. The input
``alpha_dot`` is the inertial Euler yaw rate (used as is in the body-rate conversion of SPEC 3.4).
Yaw does not enter the translational or pendulum dynamics (only the thrust direction ``n`` does), so
in the linear model ``alpha`` is a decoupled integrator of ``alpha_dot``; it stays near 0 and never
needs unwrapping.

State, input and output names follow SPEC 2 (Eq. 13).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ilctool.core.paths.segmentation import nominal_p_bar
from ilctool.errors import ModelError

__all__ = [
    "INPUT_UNITS",
    "RigParameters",
    "Nominal",
    "nominal",
    "default_omega",
    "nominal_pendulum_offset",
    "STATE_NAMES",
    "INPUT_NAMES",
    "OUTPUT_NAMES",
    "N_STATES",
    "N_INPUTS",
    "PENDULUM_LIMIT_DEG",
]

#: Rotating-frame state, SPEC 2 / paper Eq. 13 (absolute values; ``w`` is height above ``z0``).
STATE_NAMES: tuple[str, ...] = (
    "u", "v", "w", "u_dot", "v_dot", "w_dot", "alpha", "mu", "nu", "p", "q", "p_dot", "q_dot",
)
#: Transformed inputs ``v = (a, mu_dot, nu_dot, alpha_dot)``: m/s^2, rad/s, rad/s, rad/s.
INPUT_NAMES: tuple[str, ...] = ("a", "mu_dot", "nu_dot", "alpha_dot")
#: Unit of each input (for labels).
INPUT_UNITS: dict[str, str] = {"a": "m/s^2", "mu_dot": "rad/s", "nu_dot": "rad/s",
                               "alpha_dot": "rad/s"}
#: Default outputs: the rotating-frame position errors, m.
OUTPUT_NAMES: tuple[str, ...] = ("u", "v", "w")
N_STATES = len(STATE_NAMES)
N_INPUTS = len(INPUT_NAMES)
#: A pendulum tilted further than this from the vertical falls off its cup (ICRA 2011), degrees.
PENDULUM_LIMIT_DEG = 50.0


def _finite(value: Any, name: str) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ModelError(f"rig: {name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ModelError(f"rig: {name} must be finite, got {out}")
    return out


def default_omega(g_m_s2: float, pendulum_length_m: float, radius_m: float) -> float:
    r"""Circle rate of SPEC 3.5 that puts the nominal pendulum at ``p_bar = -R/2``.

    .. math:: \Omega = \sqrt{g / \sqrt{L^2 - R^2/4}}

    Returns
    -------
    float
        rad/s, positive (counter-clockwise). About 4.146 rad/s for L = 0.59 m, R = 0.3 m.
    """
    return math.sqrt(g_m_s2 / math.sqrt(pendulum_length_m**2 - radius_m**2 / 4.0))


@dataclass(frozen=True)
class RigParameters:
    """Physical parameters of the rig and its circle (SI units, SPEC 3.5 defaults).

    Parameters
    ----------
    g_m_s2 : float
        Gravitational acceleration, m/s^2.
    pendulum_length_m : float
        L, distance from the pendulum's base to its centre of mass, m. Must exceed the radius.
    radius_m : float
        R > 0, circle radius, m.
    omega_rad_s : float or None
        Signed circle rate, rad/s (positive = counter-clockwise seen from above). ``None`` picks
        :func:`default_omega`, so that ``p_bar = -R/2``.
    center_xy_m : (float, float)
        Circle centre (cx, cy) in the inertial frame, m.
    height_m : float
        Circle height z0, m.
    thrust_min_m_s2, thrust_max_m_s2 : float
        Bounds of the mass-normalized collective thrust, m/s^2 (Hummingbird: 1.6 .. 30.4).
    rate_time_constant_s : float
        Time constant of the first-order lag with which the vehicle tracks commanded body rates, s.

    Raises
    ------
    ModelError
        On non-finite values, ``R <= 0``, ``L <= R``, ``g <= 0``, ``omega == 0``, bad thrust bounds
        or a non-positive time constant.
    """

    g_m_s2: float = 9.81
    pendulum_length_m: float = 0.59
    radius_m: float = 0.3
    omega_rad_s: float | None = None
    center_xy_m: tuple[float, float] = (0.0, 0.0)
    height_m: float = 1.0
    thrust_min_m_s2: float = 1.6
    thrust_max_m_s2: float = 30.4
    rate_time_constant_s: float = 0.02
    _omega: float = field(init=False, repr=False, compare=False, default=0.0)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        for name in ("g_m_s2", "pendulum_length_m", "radius_m", "height_m", "thrust_min_m_s2",
                     "thrust_max_m_s2", "rate_time_constant_s"):
            set_(self, name, _finite(getattr(self, name), name))
        if self.g_m_s2 <= 0:
            raise ModelError(f"rig: g_m_s2 must be positive, got {self.g_m_s2}")
        if self.radius_m <= 0:
            raise ModelError(f"rig: radius_m must be positive, got {self.radius_m}")
        if self.pendulum_length_m <= self.radius_m:
            raise ModelError(
                f"rig: pendulum_length_m ({self.pendulum_length_m}) must exceed radius_m "
                f"({self.radius_m}); the nominal pendulum offset lies in (-R, 0)")
        if not 0.0 <= self.thrust_min_m_s2 < self.thrust_max_m_s2:
            raise ModelError(
                f"rig: need 0 <= thrust_min_m_s2 < thrust_max_m_s2, got "
                f"{self.thrust_min_m_s2} and {self.thrust_max_m_s2}")
        if self.rate_time_constant_s <= 0:
            raise ModelError(
                f"rig: rate_time_constant_s must be positive, got {self.rate_time_constant_s}")
        try:
            cx, cy = self.center_xy_m
        except (TypeError, ValueError):
            raise ModelError(
                f"rig: center_xy_m must be a pair (cx, cy), got {self.center_xy_m!r}") from None
        set_(self, "center_xy_m", (_finite(cx, "center x"), _finite(cy, "center y")))
        if self.omega_rad_s is None:
            omega = default_omega(self.g_m_s2, self.pendulum_length_m, self.radius_m)
        else:
            omega = _finite(self.omega_rad_s, "omega_rad_s")
            if omega == 0.0:
                raise ModelError("rig: omega_rad_s must be non-zero (the circle must turn)")
            set_(self, "omega_rad_s", omega)
        set_(self, "_omega", omega)

    @property
    def omega(self) -> float:
        """Resolved signed circle rate Omega, rad/s."""
        return self._omega

    @property
    def period_s(self) -> float:
        """Duration of one round, ``2 pi / |Omega|``, s."""
        return 2.0 * math.pi / abs(self._omega)

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable parameters, with the resolved ``omega_rad_s``."""
        d = asdict(self)
        d.pop("_omega")
        d["omega_rad_s"] = self._omega
        d["omega_from_default"] = self.omega_rad_s is None
        d["center_xy_m"] = list(self.center_xy_m)
        return d


@dataclass(frozen=True, eq=False)
class Nominal:
    """The nominal circle as an equilibrium of the rotating-frame dynamics.

    Attributes
    ----------
    omega : float
        Signed circle rate, rad/s.
    mu_bar, nu_bar : float
        Nominal thrust-direction angles, rad (``nu_bar = 0``; ``mu_bar < 0`` tilts toward the
        centre).
    a_bar : float
        Nominal mass-normalized thrust, m/s^2.
    p_bar, q_bar : float
        Nominal pendulum offset in the rotating frame, m (``q_bar = 0``).
    zeta_bar : float
        Nominal pendulum height above its base, ``sqrt(L^2 - p_bar^2)``, m.
    x_bar : (13,) array
        Absolute nominal state in :data:`STATE_NAMES` order: ``u = R``, ``v = w = 0``, zero
        velocities, ``alpha = 0`` (inertial yaw, see module docstring), ``mu_bar``, ``nu_bar``,
        ``p_bar``, ``q_bar``, zero pendulum rates.
    v_bar : (4,) array
        Nominal input ``(a_bar, 0, 0, 0)`` in :data:`INPUT_NAMES` order (``alpha_dot_bar = 0``).
    """

    omega: float
    mu_bar: float
    nu_bar: float
    a_bar: float
    p_bar: float
    q_bar: float
    zeta_bar: float
    x_bar: np.ndarray
    v_bar: np.ndarray

    def as_dict(self) -> dict[str, float]:
        """Scalar nominal values (JSON-serialisable)."""
        return {"omega_rad_s": self.omega, "mu_bar_rad": self.mu_bar, "nu_bar_rad": self.nu_bar,
                "a_bar_m_s2": self.a_bar, "p_bar_m": self.p_bar, "q_bar_m": self.q_bar,
                "zeta_bar_m": self.zeta_bar}


def nominal_pendulum_offset(omega: float, radius_m: float, pendulum_length_m: float,
                            g_m_s2: float = 9.81) -> float:
    r"""Nominal pendulum offset ``p_bar``: the root in ``(-R, 0)`` of

    .. math:: f(p) = \Omega^2 (R + p) + g p / \sqrt{L^2 - p^2}

    (paper Eq. 12), m; computed by :func:`ilctool.core.paths.segmentation.nominal_p_bar`, the one
    home of it (``f`` is strictly increasing with ``f(-R) < 0 < f(0)``: a unique root).
    """
    return nominal_p_bar(omega, radius_m, pendulum_length_m, g_m_s2)


def nominal(params: RigParameters, *, check_limits: bool = True) -> Nominal:
    """Nominal circle of ``params`` (paper Eqs. 8-12).

    Parameters
    ----------
    params : RigParameters
    check_limits : bool
        Raise if the nominal thrust lies outside the thrust bounds or the nominal pendulum tilt
        exceeds :data:`PENDULUM_LIMIT_DEG` (the rig could not fly that circle).

    Raises
    ------
    ModelError
        If ``check_limits`` and the circle is not flyable.
    """
    g, R, L, omega = params.g_m_s2, params.radius_m, params.pendulum_length_m, params.omega
    centripetal = omega * omega * R
    mu_bar = math.atan(-centripetal / g)
    a_bar = math.hypot(g, centripetal)
    p_bar = nominal_pendulum_offset(omega, R, L, g)
    zeta_bar = math.sqrt(L * L - p_bar * p_bar)
    if check_limits:
        if not params.thrust_min_m_s2 <= a_bar <= params.thrust_max_m_s2:
            raise ModelError(
                f"rig: the circle needs thrust {a_bar:.2f} m/s^2, outside the bounds "
                f"[{params.thrust_min_m_s2}, {params.thrust_max_m_s2}]; lower the rate or radius")
        tilt = math.degrees(math.asin(-p_bar / L))
        if tilt > PENDULUM_LIMIT_DEG:
            raise ModelError(
                f"rig: the nominal pendulum tilt {tilt:.1f} deg exceeds the "
                f"{PENDULUM_LIMIT_DEG:.0f} deg limit; lower the rate or radius")
    x_bar = np.zeros(N_STATES)
    x_bar[STATE_NAMES.index("u")] = R
    x_bar[STATE_NAMES.index("mu")] = mu_bar
    x_bar[STATE_NAMES.index("p")] = p_bar
    v_bar = np.array([a_bar, 0.0, 0.0, 0.0])
    x_bar.setflags(write=False)
    v_bar.setflags(write=False)
    return Nominal(omega=omega, mu_bar=mu_bar, nu_bar=0.0, a_bar=a_bar, p_bar=p_bar, q_bar=0.0,
                   zeta_bar=zeta_bar, x_bar=x_bar, v_bar=v_bar)
