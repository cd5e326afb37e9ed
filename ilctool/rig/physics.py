r"""Nonlinear dynamics of the flying inverted pendulum: inertial plant and rotating-frame model.

Pure functions, no I/O. The inertial plant functions are written with :mod:`math` on Python
floats because the simulator evaluates them several thousand times per simulated second; they
accept sequences or numpy arrays and return numpy arrays (or tuples where noted).

Inertial plant (SPEC 3.2, 3.3)
------------------------------
State :data:`PLANT_STATE`, a 16-vector: position and velocity (m, m/s), ZYX Euler angles
``R_OV = Rz(alpha) Ry(beta) Rx(gamma)`` (rad), the *actual* body rates ``(wx, wy, wz)`` (rad/s),
which follow the commanded rates through a first-order lag of time constant
``params.rate_time_constant_s``, and the pendulum offset ``(r, s)`` of its centre of mass from its
base along inertial x and y, with rates (m, m/s).

.. math::

    [\ddot x, \ddot y, \ddot z] = R_{OV} [0, 0, a] - [0, 0, g] + d, \qquad
    \omega_{body} = E\,[\dot\gamma, \dot\beta, \dot\alpha], \qquad
    \dot\omega = (\omega_{cmd} - \omega)/\tau,

    \zeta = \sqrt{L^2 - r^2 - s^2},\quad
    \lambda = \frac{r\ddot x + s\ddot y + \zeta(\ddot z + g) - \dot r^2 - \dot s^2
    - \dot\zeta^2}{L^2},\quad \ddot r = \lambda r - \ddot x,\quad \ddot s = \lambda s - \ddot y,

with ``a = clip(a_cmd, a_min, a_max) * thrust_gain`` and ``d`` an additive inertial acceleration
disturbance (wind/drag are modelled by the simulator, which passes the resulting acceleration).
The Euler kinematics are the corrected ones of SPEC 3.2, not the misprinted paper Eq. 3:
``gamma_dot = wx + tan(b)(sg wy + cg wz)``, ``beta_dot = cg wy - sg wz``,
``alpha_dot = (sg wy + cg wz)/cb``.

Rotating frame (SPEC 3.4)
-------------------------
State :data:`~ilctool.rig.parameters.STATE_NAMES` (absolute values), input
``v = (a, mu_dot, nu_dot, alpha_dot)``. ``alpha`` is the inertial yaw (see the yaw convention in
:mod:`ilctool.rig.parameters`); ``alpha_dot`` is the inertial Euler yaw rate.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.errors import CrashError
from ilctool.rig.parameters import PENDULUM_LIMIT_DEG, RigParameters, nominal

__all__ = [
    "PLANT_STATE",
    "N_PLANT",
    "plant_derivative",
    "plant_derivative_v",
    "plant_step_v",
    "rotating_derivative",
    "inertial_to_rotating",
    "rotating_to_inertial",
    "nominal_plant_state",
    "body_rates_from_rotating",
    "reference_position",
    "euler_zyx_matrix",
    "thrust_direction",
    "thrust_axis_and_body_rates",
    "pendulum_zeta",
    "pendulum_tilt_deg",
    "pendulum_fallen",
    "rk4_step",
    "rk4_step_t",
]

#: Inertial plant state layout (16 entries).
PLANT_STATE: tuple[str, ...] = (
    "x", "y", "z", "x_dot", "y_dot", "z_dot", "alpha", "beta", "gamma", "wx", "wy", "wz",
    "r", "s", "r_dot", "s_dot",
)
N_PLANT = len(PLANT_STATE)

_sin = math.sin
_cos = math.cos
_sqrt = math.sqrt
_ZERO3 = (0.0, 0.0, 0.0)


def _floats(v: Sequence[float] | np.ndarray) -> Sequence[float]:
    """Python floats of a short vector (numpy scalars make :mod:`math` code much slower)."""
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def euler_zyx_matrix(alpha: float, beta: float, gamma: float) -> np.ndarray:
    """``R_OV = Rz(alpha) Ry(beta) Rx(gamma)``, mapping body coordinates to inertial ones."""
    ca, sa, cb, sb, cg, sg = (_cos(alpha), _sin(alpha), _cos(beta), _sin(beta), _cos(gamma),
                              _sin(gamma))
    return np.array([
        [ca * cb, ca * sb * sg - sa * cg, ca * sb * cg + sa * sg],
        [sa * cb, sa * sb * sg + ca * cg, sa * sb * cg - ca * sg],
        [-sb, cb * sg, cb * cg],
    ])


def thrust_direction(alpha: float, beta: float, gamma: float) -> tuple[float, float, float]:
    """Inertial thrust direction ``n = R_OV e_z`` (unit vector)."""
    ca, sa, cb, sb, cg, sg = (_cos(alpha), _sin(alpha), _cos(beta), _sin(beta), _cos(gamma),
                              _sin(gamma))
    return (ca * sb * cg + sa * sg, sa * sb * cg - ca * sg, cb * cg)


def pendulum_zeta(r: float, s: float, L: float) -> float:
    """Height of the pendulum's centre of mass above its base, ``sqrt(L^2 - r^2 - s^2)``, m.

    Raises
    ------
    CrashError
        If ``r^2 + s^2 >= L^2`` (the pendulum lies flat: no physical configuration).
    """
    z2 = L * L - r * r - s * s
    if z2 <= 0.0:
        raise CrashError(f"pendulum lies flat (r={r:.3f} m, s={s:.3f} m, L={L:.3f} m)")
    return _sqrt(z2)


def pendulum_tilt_deg(r: float, s: float, L: float) -> float:
    """Tilt of the pendulum from the vertical, degrees (90 when it lies flat or beyond)."""
    h = _sqrt(r * r + s * s) / L
    return 90.0 if h >= 1.0 else math.degrees(math.asin(h))


def pendulum_fallen(r: float, s: float, L: float, limit_deg: float = PENDULUM_LIMIT_DEG) -> bool:
    """Whether the pendulum tilts past ``limit_deg`` from the vertical (it falls off its cup)."""
    h = L * _sin(math.radians(limit_deg))
    return r * r + s * s > h * h


def _thrust(a: float, params: RigParameters, gain: float) -> float:
    """Actual mass-normalized thrust of a command: clipped to the rig's limits, then scaled."""
    if a < params.thrust_min_m_s2:
        a = params.thrust_min_m_s2
    elif a > params.thrust_max_m_s2:
        a = params.thrust_max_m_s2
    return a * gain


def plant_derivative(
    X: Sequence[float] | np.ndarray,
    thrust_cmd_m_s2: float,
    rate_cmd_rad_s: Sequence[float] | np.ndarray,
    params: RigParameters,
    accel_disturbance_m_s2: Sequence[float] | np.ndarray = _ZERO3,
    thrust_gain: float = 1.0,
    pendulum_length_m: float | None = None,
) -> np.ndarray:
    """Time derivative of the 16-state inertial plant (SPEC 3.2, 3.3; see module docstring).

    Parameters
    ----------
    X : (16,) sequence
        Plant state in :data:`PLANT_STATE` order.
    thrust_cmd_m_s2 : float
        Commanded mass-normalized thrust; clipped to ``[thrust_min, thrust_max]`` and then scaled
        by ``thrust_gain`` (a thrust-coefficient error), m/s^2.
    rate_cmd_rad_s : (3,) sequence
        Commanded body rates ``(wx, wy, wz)``, rad/s; the actual rates lag behind them.
    params : RigParameters
    accel_disturbance_m_s2 : (3,) sequence
        Additive inertial acceleration of the vehicle (wind, drag), m/s^2.
    thrust_gain : float
        Actual / commanded thrust.
    pendulum_length_m : float or None
        Overrides ``params.pendulum_length_m`` (model mismatch).

    Returns
    -------
    (16,) ndarray

    Raises
    ------
    CrashError
        If the pendulum lies flat (``r^2 + s^2 >= L^2``); use :func:`pendulum_fallen` for the
        earlier, physical cup limit.
    """
    X = _floats(X)
    cwx, cwy, cwz = _floats(rate_cmd_rad_s)
    al, be, ga = X[6], X[7], X[8]
    ca, sa, cb, sb, cg, sg = _cos(al), _sin(al), _cos(be), _sin(be), _cos(ga), _sin(ga)
    sbcg = sb * cg
    nx, ny, nz = ca * sbcg + sa * sg, sa * sbcg - ca * sg, cb * cg     # thrust_direction
    a = _thrust(thrust_cmd_m_s2, params, thrust_gain)
    return np.array(_derivative(X, (cb, sb, cg, sg), (nx, ny, nz, cwx, cwy, cwz), a,
                                _constants(params, pendulum_length_m),
                                _floats(accel_disturbance_m_s2)))


def body_rates_from_rotating(
    X16: Sequence[float] | np.ndarray,
    theta: float,
    omega: float,
    v4: Sequence[float] | np.ndarray,
) -> tuple[float, float, float, float]:
    r"""Convert the rotating-frame input ``v = (a, mu_dot, nu_dot, alpha_dot)`` to body rates.

    SPEC 3.4 "back to body rates", evaluated at the vehicle's current attitude (as the on-board
    inner loop does at ~1 kHz):

    .. math::

        \dot n = \Omega e_z \times n + R_z(\theta) \frac{d}{dt} n_{local}(\mu, \nu), \quad
        b = R_{OV}^T \dot n, \quad \omega_x = -b_y, \quad \omega_y = b_x, \quad
        \omega_z = (\cos\beta\,\dot\alpha - \sin\gamma\,\omega_y) / \cos\gamma,

    where ``n = R_OV e_z`` is the current thrust direction, ``(mu, nu)`` are its angles in the
    rotating frame at phase ``theta`` and ``alpha_dot`` is the inertial Euler yaw rate.

    Parameters
    ----------
    X16 : (16,) sequence
        Plant state (only the Euler angles are used).
    theta : float
        Phase of the rotating frame, rad.
    omega : float
        Rate of the rotating frame, rad/s (signed).
    v4 : (4,) sequence
        Total input ``(a, mu_dot, nu_dot, alpha_dot)``.

    Returns
    -------
    (thrust, wx, wy, wz) : tuple of float
        Commanded thrust (``a`` passed through, m/s^2) and body rates, rad/s.
    """
    X = _floats(X16)
    a, mud, nud, ald = _floats(v4)
    ca, sa, cb, sb, cg, sg = _cos(X[6]), _sin(X[6]), _cos(X[7]), _sin(X[7]), _cos(X[8]), _sin(X[8])
    _, _, _, wx, wy, wz = thrust_axis_and_body_rates(
        ca, sa, cb, sb, cg, sg, (_cos(theta), _sin(theta), omega, mud, nud, ald))
    return (a, wx, wy, wz)


def thrust_axis_and_body_rates(
    ca: float, sa: float, cb: float, sb: float, cg: float, sg: float,
    frame_input: Sequence[float],
) -> tuple[float, float, float, float, float, float]:
    r"""Thrust direction and commanded body rates: the plain-float kernel of
    :func:`body_rates_from_rotating`.

    The one implementation of the conversion of SPEC 3.4 "back to body rates" (see
    :func:`body_rates_from_rotating` for the maths). It takes the cosines and sines its callers
    already have, so that :func:`plant_derivative_v`, :func:`plant_step_v` and the simulator's
    RK4 step (:func:`ilctool.sim.rig.plant.make_stepper`) share it without repeating any
    trigonometry. Python floats in and out (numpy scalars make it several times slower). The
    attitude comes as six floats, not a tuple, because its callers use them too: packing them
    as well costs the simulator's step about 2 % more.

    Parameters
    ----------
    ca, sa, cb, sb, cg, sg : float
        Cosine and sine of the Euler angles ``alpha, beta, gamma`` of the vehicle.
    frame_input : (6,) sequence of float
        ``(cos theta, sin theta, omega, mu_dot, nu_dot, alpha_dot)``: the rotating frame (its
        phase's cosine and sine, its signed rate in rad/s) and the angular part of the
        rotating-frame input ``v`` in it, rad/s.

    Returns
    -------
    (nx, ny, nz, wx, wy, wz) : tuple of float
        Inertial thrust direction ``n = R_OV e_z`` (unit vector) and commanded body rates, rad/s.
    """
    ct, st, omega, mu_dot, nu_dot, alpha_dot = frame_input
    # n = R_OV e_z; (lx, ly, nz) = n in rotating coordinates = (smu cnu, -snu, cmu cnu)
    sbcg = sb * cg
    nx = ca * sbcg + sa * sg
    ny = sa * sbcg - ca * sg
    nz = cb * cg
    lx = ct * nx + st * ny
    ly = ct * ny - st * nx
    cnu = _sqrt(lx * lx + nz * nz)
    # d/dt n_local = (cmu cnu mud - smu snu nud, -cnu nud, -smu cnu mud - cmu snu nud)
    k = ly * nu_dot / cnu
    dlx = nz * mu_dot + lx * k
    dly = -cnu * nu_dot
    dlz = nz * k - lx * mu_dot
    # n_dot in inertial coordinates
    ndx = ct * dlx - st * dly - omega * ny
    ndy = st * dlx + ct * dly + omega * nx
    # b = R_OV^T n_dot (first two components)
    sbsg = sb * sg
    bx = cb * (ca * ndx + sa * ndy) - sb * dlz
    by = (ca * sbsg - sa * cg) * ndx + (sa * sbsg + ca * cg) * ndy + cb * sg * dlz
    return (nx, ny, nz, -by, bx, (cb * alpha_dot - sg * bx) / cg)


def _thrust_axis_and_rates(*args: float) -> tuple[float, float, float, float, float, float]:
    """The deprecated 12-float form ``(ca, sa, cb, sb, cg, sg, ct, st, omega, mu_dot, nu_dot,
    alpha_dot)`` of :func:`thrust_axis_and_body_rates` (returned by the module's
    ``__getattr__`` for the old name ``thrust_axis_and_rates``)."""
    if len(args) != 12:
        raise TypeError(f"thrust_axis_and_rates takes 12 floats, got {len(args)}")
    ca, sa, cb, sb, cg, sg = args[0:6]
    return thrust_axis_and_body_rates(ca, sa, cb, sb, cg, sg, args[6:12])


__getattr__ = deprecated_names(__name__, globals(), {"thrust_axis_and_rates": (
    "_thrust_axis_and_rates",
    "is deprecated: use thrust_axis_and_body_rates(ca, sa, cb, sb, cg, sg, (ct, st, omega, "
    "mu_dot, nu_dot, alpha_dot))")})


class _PlantConstants(NamedTuple):
    """The constants of the fused plant derivative (:func:`_fused`, :func:`_derivative`)."""

    #: Rate of the rotating frame used by the on-board body-rate conversion, rad/s (signed).
    omega_rad_s: float
    #: Gravity, m/s^2.
    g_m_s2: float
    #: Pendulum length, m.
    pendulum_length_m: float
    #: ``1 / tau`` of the rate loop's first-order lag, 1/s.
    inv_rate_time_constant_1_s: float


def _derivative(X: Sequence[float], euler_trig: Sequence[float],
                axis_and_rates: Sequence[float], a: float, k: _PlantConstants,
                d: Sequence[float]) -> tuple[float, ...]:
    """The 16 derivatives of the module docstring, given ``euler_trig = (cos beta, sin beta,
    cos gamma, sin gamma)``, the thrust direction ``n`` and the commanded rates ``(nx, ny, nz,
    wx, wy, wz)`` (as :func:`thrust_axis_and_body_rates` returns them), ``a`` (already clipped
    and scaled, m/s^2), the constants and the inertial acceleration disturbance ``d``, m/s^2."""
    (_, _, _, xd, yd, zd, _, _, _, wx, wy, wz, r, s, rd, sd) = X
    cb, sb, cg, sg = euler_trig
    nx, ny, nz, cwx, cwy, cwz = axis_and_rates
    _, g, L, itau = k
    dx, dy, dz = d
    xdd = a * nx + dx
    ydd = a * ny + dy
    zddg = a * nz + dz          # z'' + g
    t = sg * wy + cg * wz
    z2 = L * L - r * r - s * s
    if z2 <= 0.0:
        raise CrashError(f"pendulum lies flat (r={r:.3f} m, s={s:.3f} m, L={L:.3f} m)")
    zeta = _sqrt(z2)
    zetad = -(r * rd + s * sd) / zeta
    lam = (r * xdd + s * ydd + zeta * zddg - rd * rd - sd * sd - zetad * zetad) / (L * L)
    return (
        xd, yd, zd, xdd, ydd, zddg - g,
        t / cb, cg * wy - sg * wz, wx + sb / cb * t,
        (cwx - wx) * itau, (cwy - wy) * itau, (cwz - wz) * itau,
        rd, sd, lam * r - xdd, lam * s - ydd,
    )


def _fused(X: Sequence[float], theta: float, v: Sequence[float], k: _PlantConstants,
           d: Sequence[float]) -> tuple[float, ...]:
    """Plant derivative with continuous body-rate conversion at phase ``theta`` (rad), under the
    input ``v = (a, mu_dot, nu_dot, alpha_dot)`` with ``a`` already clipped and scaled."""
    al, be, ga = X[6], X[7], X[8]
    ca, sa, cb, sb, cg, sg = _cos(al), _sin(al), _cos(be), _sin(be), _cos(ga), _sin(ga)
    _, mud, nud, ald = v
    n_w = thrust_axis_and_body_rates(ca, sa, cb, sb, cg, sg,
                                     (_cos(theta), _sin(theta), k[0], mud, nud, ald))
    return _derivative(X, (cb, sb, cg, sg), n_w, v[0], k, d)


def _constants(params: RigParameters, pendulum_length_m: float | None,
               omega: float | None = None) -> _PlantConstants:
    """The :class:`_PlantConstants` of ``params``, with ``pendulum_length_m`` (m) overriding the
    rig's ``L`` and ``omega`` (rad/s) its rate."""
    L = params.pendulum_length_m if pendulum_length_m is None else pendulum_length_m
    W = params.omega if omega is None else omega
    return _PlantConstants(W, params.g_m_s2, L, 1.0 / params.rate_time_constant_s)


def _fused_args(v4, params, accel_disturbance_m_s2, thrust_gain, pendulum_length_m, omega):
    """``(v, constants, d)`` of :func:`_fused`: the input with its thrust clipped and scaled."""
    a, mud, nud, ald = _floats(v4)
    return ((_thrust(a, params, thrust_gain), mud, nud, ald),
            _constants(params, pendulum_length_m, omega), tuple(_floats(accel_disturbance_m_s2)))


def plant_derivative_v(
    X: Sequence[float] | np.ndarray,
    theta: float,
    v4: Sequence[float] | np.ndarray,
    params: RigParameters,
    accel_disturbance_m_s2: Sequence[float] | np.ndarray = _ZERO3,
    thrust_gain: float = 1.0,
    pendulum_length_m: float | None = None,
    omega: float | None = None,
) -> np.ndarray:
    """Plant derivative with the rotating-frame input converted to body rates continuously.

    Equal to ``plant_derivative(X, a, (wx, wy, wz), ...)`` with
    ``(a, wx, wy, wz) = body_rates_from_rotating(X, theta, omega, v4)``, in one faster call.
    ``omega`` (the rate used by the on-board conversion) defaults to ``params.omega``.
    """
    v, k, d = _fused_args(v4, params, accel_disturbance_m_s2, thrust_gain, pendulum_length_m,
                          omega)
    return np.array(_fused(_floats(X), theta, v, k, d))


def plant_step_v(
    X: Sequence[float] | np.ndarray,
    theta: float,
    dt: float,
    v4: Sequence[float] | np.ndarray,
    params: RigParameters,
    accel_disturbance_m_s2: Sequence[float] | np.ndarray = _ZERO3,
    thrust_gain: float = 1.0,
    pendulum_length_m: float | None = None,
    omega: float | None = None,
) -> list[float]:
    """One RK4 step of the plant under a held rotating-frame input ``v4``, converted to body
    rates continuously (at every stage) while the phase advances as ``theta + omega * t``.

    Plain floats throughout, about 1.5x faster than :func:`rk4_step_t` over
    :func:`plant_derivative_v`. The disturbance is held over the step. (The simulator's step,
    :func:`ilctool.sim.rig.plant.make_stepper`, is an unrolled form of this one with drag.)

    Parameters
    ----------
    X : (16,) sequence
        Plant state at the start of the step.
    theta : float
        Phase at the start of the step, rad.
    dt : float
        Step, s.
    v4, params, accel_disturbance_m_s2, thrust_gain, pendulum_length_m, omega
        As in :func:`plant_derivative_v`.

    Returns
    -------
    list of 16 float
        Plant state at the end of the step.
    """
    v, c, d = _fused_args(v4, params, accel_disturbance_m_s2, thrust_gain, pendulum_length_m,
                          omega)
    X = _floats(X)
    W = c.omega_rad_s
    h = 0.5 * dt
    k1 = _fused(X, theta, v, c, d)
    k2 = _fused([x + h * k for x, k in zip(X, k1, strict=True)], theta + W * h, v, c, d)
    k3 = _fused([x + h * k for x, k in zip(X, k2, strict=True)], theta + W * h, v, c, d)
    k4 = _fused([x + dt * k for x, k in zip(X, k3, strict=True)], theta + W * dt, v, c, d)
    c = dt / 6.0
    return [x + c * (p + 2.0 * (q + r) + s)
            for x, p, q, r, s in zip(X, k1, k2, k3, k4, strict=True)]


def rotating_derivative(
    x13: Sequence[float] | np.ndarray,
    v4: Sequence[float] | np.ndarray,
    params: RigParameters,
) -> np.ndarray:
    r"""Rotating-frame dynamics of SPEC 3.4 (paper Eqs. 5-12), absolute states.

    .. math::

        \ddot u = a n_x + \Omega^2 u + 2\Omega\dot v, \quad
        \ddot v = a n_y - 2\Omega\dot u + \Omega^2 v, \quad \ddot w = a n_z - g,

        \ddot p = 2\Omega\dot q + \Omega^2 p - a n_x + \lambda p, \quad
        \ddot q = -2\Omega\dot p + \Omega^2 q - a n_y + \lambda q,

    with ``n = (sin mu cos nu, -sin nu, cos mu cos nu)``,
    ``lambda = (a (p n_x + q n_y + zeta n_z) - V^2)/L^2`` and
    ``V^2 = (p' - Omega q)^2 + (q' + Omega p)^2 + zeta'^2``; ``alpha, mu, nu`` integrate
    ``alpha_dot, mu_dot, nu_dot``. No thrust saturation (this is the controller's model).
    """
    (u, v, _w, ud, vd, wd, _al, mu, nu, p, q, pd, qd) = _floats(x13)
    a, mud, nud, ald = _floats(v4)
    W = params.omega
    g = params.g_m_s2
    L = params.pendulum_length_m
    W2 = W * W
    cmu, smu, cnu, snu = _cos(mu), _sin(mu), _cos(nu), _sin(nu)
    nx, ny, nz = smu * cnu, -snu, cmu * cnu
    zeta = pendulum_zeta(p, q, L)
    zetad = -(p * pd + q * qd) / zeta
    e1 = pd - W * q
    e2 = qd + W * p
    lam = (a * (p * nx + q * ny + zeta * nz) - e1 * e1 - e2 * e2 - zetad * zetad) / (L * L)
    return np.array((
        ud, vd, wd,
        a * nx + W2 * u + 2.0 * W * vd,
        a * ny - 2.0 * W * ud + W2 * v,
        a * nz - g,
        ald, mud, nud,
        pd, qd,
        2.0 * W * qd + W2 * p - a * nx + lam * p,
        -2.0 * W * pd + W2 * q - a * ny + lam * q,
    ))


def inertial_to_rotating(
    X16: Sequence[float] | np.ndarray,
    theta: float,
    params: RigParameters,
) -> np.ndarray:
    r"""Rotating-frame state (13,) of a plant state at phase ``theta``.

    ``[u, v] = Rz(-theta) [x - cx, y - cy]``, ``w = z - z0``;
    ``[u', v'] = Rz(-theta) [x', y'] + Omega [v, -u]`` (velocity seen in the rotating frame);
    ``(mu, nu)`` are the angles of the thrust direction ``n = R_OV e_z`` in rotating coordinates,
    ``n_local = (sin mu cos nu, -sin nu, cos mu cos nu)``; ``alpha`` is the inertial yaw (copied);
    ``[p, q] = Rz(-theta) [r, s]`` and ``[p', q'] = Rz(-theta) [r', s'] + Omega [q, -p]``.
    ``Omega = params.omega``.
    """
    (x, y, z, xd, yd, zd, al, be, ga, _wx, _wy, _wz, r, s, rd, sd) = _floats(X16)
    W = params.omega
    cx, cy = params.center_xy_m
    ct, st = _cos(theta), _sin(theta)
    dx, dy = x - cx, y - cy
    u = ct * dx + st * dy
    v = ct * dy - st * dx
    p = ct * r + st * s
    q = ct * s - st * r
    nx, ny, nz = thrust_direction(al, be, ga)
    lx = ct * nx + st * ny
    ly = ct * ny - st * nx
    return np.array((
        u, v, z - params.height_m,
        ct * xd + st * yd + W * v, ct * yd - st * xd - W * u, zd,
        al, math.atan2(lx, nz), math.atan2(-ly, _sqrt(lx * lx + nz * nz)),
        p, q,
        ct * rd + st * sd + W * q, ct * sd - st * rd - W * p,
    ))


def rotating_to_inertial(
    x13: Sequence[float] | np.ndarray,
    theta: float,
    params: RigParameters,
    v4: Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """Plant state (16,) of a rotating-frame state at phase ``theta`` (inverse of
    :func:`inertial_to_rotating`).

    The Euler angles are those with yaw ``alpha`` whose thrust direction has the angles
    ``(mu, nu)``. The actual body rates are set to the conversion of ``v4`` (default: the nominal
    input of ``params``) by :func:`body_rates_from_rotating`, i.e. the rates the inner loop would
    command in that state.
    """
    (u, v, w, ud, vd, wd, al, mu, nu, p, q, pd, qd) = _floats(x13)
    W = params.omega
    cx, cy = params.center_xy_m
    ct, st = _cos(theta), _sin(theta)
    # velocity: Rz(theta) ([u', v'] - Omega [v, -u])
    a_ = ud - W * v
    b_ = vd + W * u
    c_ = pd - W * q
    d_ = qd + W * p
    nl = (_sin(mu) * _cos(nu), -_sin(nu), _cos(mu) * _cos(nu))
    nx, ny = ct * nl[0] - st * nl[1], st * nl[0] + ct * nl[1]
    # Rz(-alpha) n = (sin b cos g, -sin g, cos b cos g)
    ca, sa = _cos(al), _sin(al)
    mx, my = ca * nx + sa * ny, ca * ny - sa * nx
    mz = nl[2]
    beta = math.atan2(mx, mz)
    gamma = math.atan2(-my, _sqrt(mx * mx + mz * mz))
    X = [
        cx + ct * u - st * v, cy + st * u + ct * v, params.height_m + w,
        ct * a_ - st * b_, st * a_ + ct * b_, wd,
        al, beta, gamma, 0.0, 0.0, 0.0,
        ct * p - st * q, st * p + ct * q,
        ct * c_ - st * d_, st * c_ + ct * d_,
    ]
    if v4 is None:
        v4 = nominal(params, check_limits=False).v_bar
    _, wx, wy, wz = body_rates_from_rotating(X, theta, W, v4)
    X[9], X[10], X[11] = wx, wy, wz
    return np.array(X)


def nominal_plant_state(params: RigParameters, theta: float = 0.0) -> np.ndarray:
    """Plant state (16,) exactly on the nominal circle at phase ``theta``, with the nominal body
    rates as actual rates (yaw 0, see :mod:`ilctool.rig.parameters`)."""
    nom = nominal(params, check_limits=False)
    return rotating_to_inertial(nom.x_bar, theta, params, nom.v_bar)


def reference_position(theta: float | np.ndarray, params: RigParameters):
    """Reference point on the circle at phase ``theta``: ``(cx + R cos, cy + R sin, z0)``, m.

    Returns floats for a scalar ``theta``, arrays of ``theta``'s shape otherwise.
    """
    cx, cy = params.center_xy_m
    R = params.radius_m
    if np.ndim(theta) == 0:
        th = float(theta)
        return (cx + R * _cos(th), cy + R * _sin(th), params.height_m)
    ths = np.asarray(theta, dtype=np.float64)
    return (cx + R * np.cos(ths), cy + R * np.sin(ths), np.full(ths.shape, params.height_m))


def rk4_step(f: Callable[[np.ndarray], np.ndarray], X: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of ``X' = f(X)`` with step ``dt`` (returns a new array)."""
    X = np.asarray(X, dtype=np.float64)
    h = 0.5 * dt
    k1 = f(X)
    k2 = f(X + h * k1)
    k3 = f(X + h * k2)
    k4 = f(X + dt * k3)
    return X + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def rk4_step_t(f: Callable[[float, np.ndarray], np.ndarray], t: float, X: np.ndarray,
               dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of the time-varying ``X' = f(t, X)`` from ``t`` to
    ``t + dt``."""
    X = np.asarray(X, dtype=np.float64)
    h = 0.5 * dt
    k1 = f(t, X)
    k2 = f(t + h, X + h * k1)
    k3 = f(t + h, X + h * k2)
    k4 = f(t + dt, X + dt * k3)
    return X + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
