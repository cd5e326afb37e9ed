r"""The truth of the bundled quad: its linear closed loop from setpoint to position, per axis.

Linearised about level hover, each inertial axis is a single-input loop sampled at the control
rate (the simulator integrates exactly this with zero-order-held commands):

* plant, horizontal axes: ``dot p = v``, ``dot v = g_T alpha - D v``,
  ``dot alpha = (u - alpha) / tau`` (tilt lag ``tau``; ``alpha`` the acceleration the tilt gives;
  ``tau = 0``: ``alpha = u``); vertical: ``dot v = g_T u - D_v v`` (thrust acts at once);
  ``u_k = a_{k - d}`` (the command delay, ``d`` periods), held over each period. Discretised
  exactly: ``P(z)``, ``V(z)`` from ``u`` to the sampled position and velocity.
* controller: ``a = f_a ddot r + C(z) (f_v dot r + k_p (r - p) - v)``,
  ``C(z) = k_v + k_i dt z / (z - 1)``.

For a setpoint ``r_k = R e^{j w k dt}`` with its exact derivatives (``dot r = j w r``,
``ddot r = -w^2 r``), the sampled position is ``G(j w) r_k`` with

.. math::

    G(jw) = \frac{z^{-d} P(z) \left(-f_a w^2 + C(z) (j f_v w + k_p)\right)}
                 {1 + z^{-d} C(z) \left(k_p P(z) + V(z)\right)}, \qquad z = e^{j w\, dt}

(``G(0) = 1``: the integrators remove constant offsets such as a steady wind). So a periodic
setpoint ``r(theta)`` with Fourier coefficients ``c_k`` is flown in steady state as
``sum_k G(j k w) c_k e^{j k theta}`` (:func:`steady_response`), and its steady error is that minus
``r`` (:func:`steady_error`). Exact for the linearised loop; the nonlinear simulator departs from
it by the tilt geometry (second order in the tilt), the bounds, and the drag's coupling to the
equilibrium tilt in a wind.
"""

from __future__ import annotations

import math

import numpy as np

from ilctool.core.paths.nominal import NominalPath
from ilctool.sim.quad.params import QuadParameters
from ilctool.sim.quad.run import effective_lags
from ilctool.sim.quad.scenarios import QuadScenario, load_quad_scenario

__all__ = ["frequency_response", "steady_response", "steady_error", "closed_loop_poles"]


def _plant(params: QuadParameters, scenario: QuadScenario, axis: int
           ) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation (Ad, Bd) of one axis; states (p, v[, alpha])."""
    from scipy.linalg import expm

    tau, _ = effective_lags(params, scenario)
    g_t = scenario.thrust.gain
    wind = scenario.wind
    d = wind.drag_vertical_1_s if axis == 2 else wind.drag_horizontal_1_s
    if axis == 2 or tau == 0.0:
        a = np.array([[0.0, 1.0], [0.0, -d]])
        b = np.array([[0.0], [g_t]])
    else:
        a = np.array([[0.0, 1.0, 0.0], [0.0, -d, g_t], [0.0, 0.0, -1.0 / tau]])
        b = np.array([[0.0], [0.0], [1.0 / tau]])
    n = a.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = a
    m[:n, n:] = b
    e = expm(m * params.dt_s)
    return e[:n, :n], e[:n, n:]


def frequency_response(omega: np.ndarray | float, params: QuadParameters | None = None,
                       scenario: QuadScenario | str = "none") -> np.ndarray:
    """``G(j w)`` from setpoint to sampled position per axis (module docstring).

    Parameters
    ----------
    omega : array_like, shape (n,)
        Angular frequencies, rad/s (>= 0, below the Nyquist frequency ``pi control_hz``).
    params : QuadParameters, optional
    scenario : QuadScenario or str
        The plant (thrust gain, drag, tilt lag, delay; noise and wind velocity do not enter).

    Returns
    -------
    (n, 3) complex array
        Columns x, y, z.
    """
    params = params or QuadParameters()
    scen = load_quad_scenario(scenario)
    w = np.atleast_1d(np.asarray(omega, dtype=np.float64))
    dt = params.dt_s
    _, delay = effective_lags(params, scen)
    out = np.empty((w.shape[0], 3), dtype=complex)
    fv, fa = params.ff_velocity, params.ff_acceleration
    for axis, (kp, kv, ki) in enumerate(params.gains()):
        ad, bd = _plant(params, scen, axis)
        eye = np.eye(ad.shape[0])
        for i, wi in enumerate(w):
            z = complex(math.cos(wi * dt), math.sin(wi * dt))
            if abs(wi) < 1e-12:
                out[i, axis] = 1.0
                continue
            x = np.linalg.solve(z * eye - ad, bd[:, 0])
            pz, vz = x[0], x[1]
            cz = kv + ki * dt * z / (z - 1.0)
            zd = z ** (-delay)
            num = zd * pz * (-fa * wi * wi + cz * (1j * fv * wi + kp))
            den = 1.0 + zd * cz * (kp * pz + vz)
            out[i, axis] = num / den
    return out


def steady_response(path: NominalPath, params: QuadParameters | None = None,
                    scenario: QuadScenario | str = "none") -> NominalPath:
    """The periodic path the linear closed loop flies in steady state for setpoint ``path``."""
    if path.order == 0:
        return path
    k = np.arange(1, path.order + 1)
    g = frequency_response(k * path.omega, params, scenario)
    c = (path.a - 1j * path.b) * g
    return NominalPath(path.period_s, path.a0, c.real, -c.imag, path.frame, path.phase)


def steady_error(path: NominalPath, params: QuadParameters | None = None,
                 scenario: QuadScenario | str = "none") -> NominalPath:
    """Steady position minus setpoint as a series in the same phase (``a0`` = 0), m."""
    resp = steady_response(path, params, scenario)
    return NominalPath(path.period_s, np.zeros(3), resp.a - path.a, resp.b - path.b,
                       path.frame, path.phase)


def closed_loop_poles(params: QuadParameters | None = None,
                      scenario: QuadScenario | str = "none") -> list[np.ndarray]:
    """Poles (z-plane) of each axis's linear closed loop; all inside the unit circle = stable."""
    params = params or QuadParameters()
    scen = load_quad_scenario(scenario)
    _, delay = effective_lags(params, scen)
    dt = params.dt_s
    poles = []
    for axis, (kp, kv, ki) in enumerate(params.gains()):
        ad, bd = _plant(params, scen, axis)
        n = ad.shape[0]
        # state: plant (n), integrator, delayed commands u_{k-d..k-1} (d)
        size = n + 1 + delay
        a = np.zeros((size, size))
        # a_k = kv e + I_k, I_k = I_{k-1} + ki dt e, e = -kp p - v (no setpoint)
        gain = np.zeros(size)
        gain[0] = -kp * (kv + ki * dt)
        gain[1] = -(kv + ki * dt)
        gain[n] = 1.0  # I_{k-1}
        row_i = np.zeros(size)
        row_i[0] = -kp * ki * dt
        row_i[1] = -ki * dt
        row_i[n] = 1.0
        if delay == 0:
            a[:n] = np.hstack((ad, np.zeros((n, 1 + delay)))) + np.outer(bd[:, 0], gain)
        else:
            a[:n, :n] = ad
            a[:n, n + 1] = bd[:, 0]  # oldest command u_{k-d}
            for j in range(delay - 1):
                a[n + 1 + j, n + 2 + j] = 1.0
            a[n + delay] = gain
        a[n] = row_i
        poles.append(np.linalg.eigvals(a))
    return poles
