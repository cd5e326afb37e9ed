r"""The simulated vehicle: nonlinear inertial plant with its on-board rate loop, integrated fast.

This is :func:`ilctool.rig.physics.plant_derivative_v` (16-state inertial plant, rotating-frame
input converted to body rates at every evaluation, as the on-board ~1 kHz loop does) fused with the
repeatable disturbances (thrust gain, wind and linear drag, a different pendulum length and rate
lag) and the held turbulence acceleration, and written as one classical Runge-Kutta step on plain
Python floats: the simulator calls it a few thousand times per simulated second, and numpy's
per-call overhead would dominate. ``tests/sim/rig/test_plant.py`` checks it against the reference
implementation in :mod:`ilctool.rig.physics`.

What is shared and what is not: the body-rate conversion (the intricate part) is
:func:`ilctool.rig.physics.thrust_axis_and_body_rates`, called at every stage. The remaining ten
lines of each stage (point-mass and pendulum accelerations, Euler kinematics, rate lag; the module
docstring of :mod:`ilctool.rig.physics`) are written out here again on purpose, with the drag
folded in and ``1/L^2`` precomputed: as a call they would cost another call per stage, and the
four stages of the step are unrolled because the same step as a loop over lists
(:func:`ilctool.rig.physics.plant_step_v`) takes about 1.6x as long.

The values a stage needs travel as a few tuples built once per step or stage: the stage state
without the positions (``PLANT_STATE[3:]``), the rotating frame and the angular input in it
``(cos theta, sin theta, Omega, mu_dot, nu_dot, alpha_dot)`` at the stage's time, and the held
``(thrust, gust)``. Packing them costs the step about 3 % against passing every float as its
own argument, under 1 % of a flight (``benchmarks/bench_sim.py --baseline``).

.. math::

    d = D\,(w - \dot p) + d_{gust}, \qquad
    \dot X = f(X, \; \mathrm{rates}(X, \theta(t), v), \; g_T a, \; d, \; L_{plant}),
    \qquad \theta(t) = \Omega (t - t_0)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ilctool.errors import CrashError
from ilctool.rig.parameters import RigParameters
from ilctool.rig.physics import thrust_axis_and_body_rates

__all__ = ["PlantConfig", "make_stepper", "plant_config"]


@dataclass(frozen=True)
class PlantConfig:
    """Everything about the simulated plant that may differ from the controller's model.

    Attributes
    ----------
    params : RigParameters
        The rig (the controller's parameters; the fields below override the plant's).
    pendulum_length_m : float
        The plant's pendulum length, m.
    rate_time_constant_s : float
        The plant's body-rate lag, s.
    thrust_gain : float
        Actual / commanded thrust.
    wind_m_s : (3,) tuple
        Wind velocity, m/s.
    drag_1_s : (3,) tuple
        Linear drag coefficients per inertial axis, 1/s.
    """

    params: RigParameters
    pendulum_length_m: float
    rate_time_constant_s: float
    thrust_gain: float = 1.0
    wind_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drag_1_s: tuple[float, float, float] = (0.0, 0.0, 0.0)


def plant_config(params: RigParameters, scenario) -> PlantConfig:
    """The :class:`PlantConfig` of a :class:`~ilctool.sim.scenarios.Scenario` on ``params``."""
    w = scenario.wind
    return PlantConfig(
        params=params,
        pendulum_length_m=(params.pendulum_length_m if scenario.pendulum.length_m is None
                           else scenario.pendulum.length_m),
        rate_time_constant_s=(params.rate_time_constant_s
                              if scenario.rate_lag.time_constant_s is None
                              else scenario.rate_lag.time_constant_s),
        thrust_gain=scenario.thrust.gain,
        wind_m_s=w.velocity_m_s,
        drag_1_s=(w.drag_horizontal_1_s, w.drag_horizontal_1_s, w.drag_vertical_1_s),
    )


def make_stepper(cfg: PlantConfig, *, t0_s: float = 0.0
                 ) -> tuple[Callable[..., list[float]], Callable[..., tuple[float, ...]]]:
    """Build the RK4 step and the derivative of the configured plant.

    Returns
    -------
    step : callable
        ``step(X, t, h, v, gust) -> X_next`` with ``X`` the 16 plant states (:data:`PLANT_STATE`
        order, a list of floats), ``t`` the time at the start of the step (s), ``h`` the step
        (s), ``v = (a, mu_dot, nu_dot, alpha_dot)`` the held rotating-frame command and
        ``gust`` a held inertial acceleration (3 floats, m/s^2). With ``dense`` a tuple of
        fractions ``f`` in (0, 1) it returns ``(X_next, [X(t + f h), ...])`` from the third-order
        continuous extension of RK4 (no extra evaluation).
    deriv : callable
        ``deriv(X, theta, v, gust) -> (16,) tuple``, the fused derivative at phase ``theta``.

    Raises (from ``step``)
    ----------------------
    CrashError
        If the pendulum lies flat (``r^2 + s^2 >= L^2``) at any stage.
    """
    p = cfg.params
    W = p.omega
    g = p.g_m_s2
    amin, amax = p.thrust_min_m_s2, p.thrust_max_m_s2
    gain = cfg.thrust_gain
    inv_tau = 1.0 / cfg.rate_time_constant_s
    L = cfg.pendulum_length_m
    L2 = L * L
    inv_L2 = 1.0 / L2
    kx, ky, kz = cfg.drag_1_s
    wvx, wvy, wvz = cfg.wind_m_s
    cos, sin, sqrt = math.cos, math.sin, math.sqrt
    rates = thrust_axis_and_body_rates

    def thrust(a: float) -> float:
        # the actual mass-normalized thrust of a command: clipped to the limits, then scaled
        if a < amin:
            return amin * gain
        if a > amax:
            return amax * gain
        return a * gain

    def rhs(S: Sequence[float], frame_input: tuple[float, ...],
            u: tuple[float, Sequence[float]]) -> tuple[float, ...]:
        # Accelerations of the 11 non-trivial states at one stage. S is the stage state without
        # the positions (PLANT_STATE[3:]), frame_input = (cos theta, sin theta, Omega, mu_dot,
        # nu_dot, alpha_dot) at the stage's time (as thrust_axis_and_body_rates takes it) and
        # u = (actual thrust, see ``thrust``; gust), held over the step. Below the rate
        # conversion: the equations of ilctool.rig.physics._derivative, inlined (see the module
        # docstring).
        (xd, yd, zd, al, be, ga, wx, wy, wz, r, s, rd, sd) = S
        a, (gx, gy, gz) = u
        cb = cos(be)
        sb = sin(be)
        cg = cos(ga)
        sg = sin(ga)
        nx, ny, nz, cwx, cwy, cwz = rates(cos(al), sin(al), cb, sb, cg, sg, frame_input)
        xdd = a * nx + kx * (wvx - xd) + gx
        ydd = a * ny + ky * (wvy - yd) + gy
        zddg = a * nz + kz * (wvz - zd) + gz
        t_ = sg * wy + cg * wz
        z2 = L2 - r * r - s * s
        if z2 <= 0.0:
            raise CrashError(f"pendulum lies flat (r={r:.3f} m, s={s:.3f} m, L={L:.3f} m)")
        zeta = sqrt(z2)
        zetad = -(r * rd + s * sd) / zeta
        lam = (r * xdd + s * ydd + zeta * zddg - rd * rd - sd * sd - zetad * zetad) * inv_L2
        return (xdd, ydd, zddg - g,
                t_ / cb, cg * wy - sg * wz, wx + sb / cb * t_,
                (cwx - wx) * inv_tau, (cwy - wy) * inv_tau, (cwz - wz) * inv_tau,
                lam * r - xdd, lam * s - ydd)

    dense_memo: list[tuple[Any, float, list[tuple[float, float, float]]]] = [((), 0.0, [])]

    def step(X, t, h, v, gust, dense=()):
        # Classical RK4, unrolled on plain floats (a loop over the stages is ~1.6x slower, see the
        # module docstring). A*, B*, C*, D* hold the stage derivatives k1..k4 (suffix = state
        # index); the position derivatives of a stage are that stage's velocities.
        (x, y, z, xd, yd, zd, al, be, ga, wx, wy, wz, r, s, rd, sd) = X
        a, mud, nud, ald = v
        # u of rhs, held over the step (the thrust clipped and scaled: ``thrust``, inlined)
        u = ((amin if a < amin else amax if a > amax else a) * gain, gust)
        hh = 0.5 * h
        th = W * (t - t0_s)
        f0 = (cos(th), sin(th), W, mud, nud, ald)  # frame_input of rhs at t, t + h/2, t + h
        th += W * hh
        fm = (cos(th), sin(th), W, mud, nud, ald)
        th += W * hh
        f1 = (cos(th), sin(th), W, mud, nud, ald)
        (A3, A4, A5, A6, A7, A8, A9, A10, A11, A14, A15) = rhs(X[3:], f0, u)
        B0, B1, B2 = xd + hh * A3, yd + hh * A4, zd + hh * A5
        B12, B13 = rd + hh * A14, sd + hh * A15
        (B3, B4, B5, B6, B7, B8, B9, B10, B11, B14, B15) = rhs(
            (B0, B1, B2, al + hh * A6, be + hh * A7, ga + hh * A8, wx + hh * A9, wy + hh * A10,
             wz + hh * A11, r + hh * rd, s + hh * sd, B12, B13), fm, u)
        C0, C1, C2 = xd + hh * B3, yd + hh * B4, zd + hh * B5
        C12, C13 = rd + hh * B14, sd + hh * B15
        (C3, C4, C5, C6, C7, C8, C9, C10, C11, C14, C15) = rhs(
            (C0, C1, C2, al + hh * B6, be + hh * B7, ga + hh * B8, wx + hh * B9, wy + hh * B10,
             wz + hh * B11, r + hh * B12, s + hh * B13, C12, C13), fm, u)
        D0, D1, D2 = xd + h * C3, yd + h * C4, zd + h * C5
        D12, D13 = rd + h * C14, sd + h * C15
        (D3, D4, D5, D6, D7, D8, D9, D10, D11, D14, D15) = rhs(
            (D0, D1, D2, al + h * C6, be + h * C7, ga + h * C8, wx + h * C9, wy + h * C10,
             wz + h * C11, r + h * C12, s + h * C13, D12, D13), f1, u)
        h6 = h / 6.0
        X1 = [x + h6 * (xd + 2.0 * (B0 + C0) + D0),
              y + h6 * (yd + 2.0 * (B1 + C1) + D1),
              z + h6 * (zd + 2.0 * (B2 + C2) + D2),
              xd + h6 * (A3 + 2.0 * (B3 + C3) + D3),
              yd + h6 * (A4 + 2.0 * (B4 + C4) + D4),
              zd + h6 * (A5 + 2.0 * (B5 + C5) + D5),
              al + h6 * (A6 + 2.0 * (B6 + C6) + D6),
              be + h6 * (A7 + 2.0 * (B7 + C7) + D7),
              ga + h6 * (A8 + 2.0 * (B8 + C8) + D8),
              wx + h6 * (A9 + 2.0 * (B9 + C9) + D9),
              wy + h6 * (A10 + 2.0 * (B10 + C10) + D10),
              wz + h6 * (A11 + 2.0 * (B11 + C11) + D11),
              r + h6 * (rd + 2.0 * (B12 + C12) + D12),
              s + h6 * (sd + 2.0 * (B13 + C13) + D13),
              rd + h6 * (A14 + 2.0 * (B14 + C14) + D14),
              sd + h6 * (A15 + 2.0 * (B15 + C15) + D15)]
        if not dense:
            return X1
        # continuous extension of RK4 (third order) at fractions f of the step:
        # X(t + f h) = X + h (b1 k1 + b2 (k2 + k3) + b4 k4),
        # b1 = f - 3 f^2 / 2 + 2 f^3 / 3, b2 = f^2 - 2 f^3 / 3, b4 = 2 f^3 / 3 - f^2 / 2
        memo = dense_memo[0]  # (fractions, h, their weights (p, q, o)) of the last call
        if memo[1] != h or memo[0] != dense:  # (a list never equals the tuple kept)
            weights = []
            for f in dense:
                f2, f3 = f * f, f * f * f
                weights.append((h * (f - 1.5 * f2 + f3 / 1.5), h * (f2 - f3 / 1.5),
                                h * (f3 / 1.5 - 0.5 * f2)))
            memo = dense_memo[0] = (tuple(dense), h, weights)
        out = []
        for p, q, o in memo[2]:
            out.append([x + p * xd + q * (B0 + C0) + o * D0,
                        y + p * yd + q * (B1 + C1) + o * D1,
                        z + p * zd + q * (B2 + C2) + o * D2,
                        xd + p * A3 + q * (B3 + C3) + o * D3,
                        yd + p * A4 + q * (B4 + C4) + o * D4,
                        zd + p * A5 + q * (B5 + C5) + o * D5,
                        al + p * A6 + q * (B6 + C6) + o * D6,
                        be + p * A7 + q * (B7 + C7) + o * D7,
                        ga + p * A8 + q * (B8 + C8) + o * D8,
                        wx + p * A9 + q * (B9 + C9) + o * D9,
                        wy + p * A10 + q * (B10 + C10) + o * D10,
                        wz + p * A11 + q * (B11 + C11) + o * D11,
                        r + p * rd + q * (B12 + C12) + o * D12,
                        s + p * sd + q * (B13 + C13) + o * D13,
                        rd + p * A14 + q * (B14 + C14) + o * D14,
                        sd + p * A15 + q * (B15 + C15) + o * D15])
        return X1, out

    def deriv(X: Sequence[float], th: float, v: Sequence[float],
              gust: Sequence[float]) -> tuple[float, ...]:
        (_, _, _, xd, yd, zd, al, be, ga, wx, wy, wz, r, s, rd, sd) = X
        a, mud, nud, ald_cmd = v
        (xdd, ydd, zdd, ald, bed, gad, wxd, wyd, wzd, rdd, sdd) = rhs(
            X[3:], (math.cos(th), math.sin(th), W, mud, nud, ald_cmd), (thrust(a), gust))
        return (xd, yd, zd, xdd, ydd, zdd, ald, bed, gad, wxd, wyd, wzd, rd, sd, rdd, sdd)

    return step, deriv
