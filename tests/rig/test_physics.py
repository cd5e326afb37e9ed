"""Inertial plant, rotating-frame dynamics and the conversions between them (SPEC 3.2-3.4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import expm

from ilctool.errors import CrashError
from ilctool.rig.parameters import RigParameters, nominal
from ilctool.rig.physics import (
    N_PLANT,
    PLANT_STATE,
    body_rates_from_rotating,
    euler_zyx_matrix,
    inertial_to_rotating,
    nominal_plant_state,
    pendulum_fallen,
    pendulum_tilt_deg,
    pendulum_zeta,
    plant_derivative,
    plant_derivative_v,
    plant_step_v,
    reference_position,
    rk4_step,
    rk4_step_t,
    rotating_derivative,
    rotating_to_inertial,
    thrust_direction,
)

P = RigParameters()
I = {name: i for i, name in enumerate(PLANT_STATE)}


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def random_plant_state(rng: np.random.Generator) -> np.ndarray:
    X = np.zeros(N_PLANT)
    X[0:3] = rng.normal(0, 0.5, 3) + [0, 0, 1]
    X[3:6] = rng.normal(0, 1.0, 3)
    X[6] = rng.uniform(-math.pi, math.pi)
    X[7:9] = rng.uniform(-0.6, 0.6, 2)
    X[9:12] = rng.normal(0, 1.0, 3)
    X[12:14] = rng.uniform(-0.2, 0.2, 2)
    X[14:16] = rng.normal(0, 0.5, 2)
    return X


def pendulum_energy(X, L=P.pendulum_length_m, g=P.g_m_s2):
    r, s, rd, sd = X[12], X[13], X[14], X[15]
    zeta = pendulum_zeta(r, s, L)
    zd = -(r * rd + s * sd) / zeta
    return 0.5 * (rd * rd + sd * sd + zd * zd) + g * zeta


# ------------------------------------------------------------------------- helpers and sanity

def test_rotation_matrix_and_thrust_direction():
    R = euler_zyx_matrix(0.3, -0.4, 0.2)
    c, s = math.cos, math.sin
    Rz = np.array([[c(0.3), -s(0.3), 0], [s(0.3), c(0.3), 0], [0, 0, 1]])
    Ry = np.array([[c(-0.4), 0, s(-0.4)], [0, 1, 0], [-s(-0.4), 0, c(-0.4)]])
    Rx = np.array([[1, 0, 0], [0, c(0.2), -s(0.2)], [0, s(0.2), c(0.2)]])
    np.testing.assert_allclose(R, Rz @ Ry @ Rx, atol=1e-15)
    np.testing.assert_allclose(thrust_direction(0.3, -0.4, 0.2), R[:, 2], atol=1e-15)


def test_rk4_is_fourth_order_on_a_linear_system():
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    x0 = np.array([1.0, 0.0])
    exact = expm(A * 2.0) @ x0
    errs = []
    for n in (50, 100):
        x = x0
        for _ in range(n):
            x = rk4_step(lambda y: A @ y, x, 2.0 / n)
        errs.append(np.abs(x - exact).max())
    assert errs[1] < 1e-6
    assert 12 < errs[0] / errs[1] < 20  # 2^4 = 16
    # time-varying form: x' = cos t, x(0) = 0 -> sin t
    x, t = np.zeros(1), 0.0
    for _ in range(100):
        x = rk4_step_t(lambda tt, y: np.array([math.cos(tt)]), t, x, 0.02)
        t += 0.02
    assert x[0] == pytest.approx(math.sin(2.0), abs=1e-9)


def test_reference_position():
    p = RigParameters(center_xy_m=(1.0, -2.0), height_m=1.5)
    assert reference_position(0.5, p) == pytest.approx(
        (1.0 + 0.3 * math.cos(0.5), -2.0 + 0.3 * math.sin(0.5), 1.5))
    x, y, z = reference_position(np.array([0.0, math.pi / 2]), p)
    np.testing.assert_allclose(x, [1.3, 1.0], atol=1e-15)
    np.testing.assert_allclose(y, [-2.0, -1.7], atol=1e-15)
    np.testing.assert_array_equal(z, [1.5, 1.5])


def test_pendulum_helpers():
    L = 0.59
    assert pendulum_zeta(0.3, 0.4, 1.0) == pytest.approx(math.sqrt(0.75))
    with pytest.raises(CrashError, match="flat"):
        pendulum_zeta(0.6, 0.0, L)
    h = L * math.sin(math.radians(50))
    assert not pendulum_fallen(0.999 * h, 0.0, L)
    assert pendulum_fallen(0.0, 1.001 * h, L)
    assert pendulum_fallen(0.2, 0.2, L, limit_deg=20)
    assert pendulum_tilt_deg(0.0, L * math.sin(math.radians(30)), L) == pytest.approx(30)
    assert pendulum_tilt_deg(1.0, 0.0, L) == 90.0


# ------------------------------------------------------------------------------- inertial plant

def test_translation_thrust_clipping_gain_and_disturbance():
    X = np.zeros(N_PLANT)
    X[I["beta"]] = 0.3
    X[I["alpha"]] = 0.2
    n = np.array(thrust_direction(0.2, 0.3, 0.0))
    for cmd, used in ((12.0, 12.0), (0.5, P.thrust_min_m_s2), (50.0, P.thrust_max_m_s2)):
        d = plant_derivative(X, cmd, (0, 0, 0), P, (0.1, -0.2, 0.3), thrust_gain=0.9)
        np.testing.assert_allclose(d[3:6], 0.9 * used * n + [0.1, -0.2, 0.3 - 9.81], atol=1e-14)


def test_rate_lag():
    X = np.zeros(N_PLANT)
    X[9:12] = [0.1, 0.2, 0.3]
    d = plant_derivative(X, 9.81, (1.0, 0.0, -1.0), P)
    np.testing.assert_allclose(d[9:12], (np.array([1.0, 0.0, -1.0]) - [0.1, 0.2, 0.3]) / 0.02)


def test_euler_kinematics_match_rotation_exponential():
    """Integrating the corrected ZYX kinematics from constant body rates reproduces
    R(t) = R0 expm([w]x t); the misprinted paper Eq. 3 does not."""
    w = np.array([0.7, -0.5, 0.9])
    X = np.zeros(N_PLANT)
    X[6:9] = [0.4, 0.3, -0.2]
    X[9:12] = w
    R0 = euler_zyx_matrix(*X[6:9])
    T, n = 1.5, 300

    def f(Y):
        d = plant_derivative(Y, 9.81, w, P)
        d[:6] = 0.0           # attitude only; rates stay at the command (no lag)
        d[12:] = 0.0
        return d

    def f_misprinted(Y):
        a, b, g = Y[6:9]
        M = np.array([[math.cos(b) * math.cos(g), -math.sin(g), 0],
                      [math.cos(b) * math.sin(g), math.cos(g), 0],
                      [-math.sin(b), 0, 1]])
        d = np.zeros(N_PLANT)
        d[[8, 7, 6]] = np.linalg.solve(M, w)  # as printed: (gamma, beta, alpha)' = M^-1 w
        return d

    Y, Z = X.copy(), X.copy()
    for _ in range(n):
        Y = rk4_step(f, Y, T / n)
        Z = rk4_step(f_misprinted, Z, T / n)
    exact = R0 @ expm(_skew(w) * T)
    assert np.abs(euler_zyx_matrix(*Y[6:9]) - exact).max() < 1e-9
    assert np.abs(euler_zyx_matrix(*Z[6:9]) - exact).max() > 0.05


def test_free_pendulum_on_resting_base_conserves_energy():
    """Hovering base (thrust g, level, zero rates): the pendulum falls from near upright while
    its energy stays constant (RK4, until it passes 45 degrees)."""
    X = np.zeros(N_PLANT)
    X[2] = 1.0
    X[12:16] = [2e-3, -1e-3, 0.0, 4e-3]
    E0 = pendulum_energy(X)

    def f(Y):
        return plant_derivative(Y, P.g_m_s2, (0.0, 0.0, 0.0), P)

    dt, t, worst = 1e-3, 0.0, 0.0
    while pendulum_tilt_deg(X[12], X[13], P.pendulum_length_m) < 45.0:
        X = rk4_step(f, X, dt)
        t += dt
        worst = max(worst, abs(pendulum_energy(X) - E0) / E0)
        assert t < 10.0
    assert t > 1.0                  # several e-folds of the inverted pendulum
    assert worst < 1e-6
    np.testing.assert_allclose(X[:12], [0, 0, 1] + [0.0] * 9, atol=1e-12)  # base at rest


def test_pendulum_force_is_along_the_rod():
    """Newton with a rigid massless rod: the point mass accelerates as gravity plus a force along
    the rod, for any base acceleration (checks the explicit lambda form of SPEC 3.3)."""
    rng = np.random.default_rng(1)
    for _ in range(20):
        X = random_plant_state(rng)
        d = plant_derivative(X, rng.uniform(5, 20), rng.normal(size=3), P, rng.normal(size=3))
        r, s, rd, sd = X[12:16]
        L = P.pendulum_length_m
        zeta = pendulum_zeta(r, s, L)
        zd = -(r * rd + s * sd) / zeta
        rdd, sdd = d[14], d[15]
        zdd = -(r * rdd + s * sdd + rd**2 + sd**2 + zd**2) / zeta  # from r^2+s^2+zeta^2 = L^2
        mass_acc = np.array([rdd + d[3], sdd + d[4], zdd + d[5] + P.g_m_s2])
        rod = np.array([r, s, zeta])
        assert np.linalg.norm(np.cross(mass_acc, rod)) < 1e-10 * (1 + np.linalg.norm(mass_acc))


def test_pendulum_length_override_and_crash():
    X = np.zeros(N_PLANT)
    X[12] = 0.5
    d1 = plant_derivative(X, 9.81, (0, 0, 0), P)
    d2 = plant_derivative(X, 9.81, (0, 0, 0), P, pendulum_length_m=0.8)
    assert d1[14] != d2[14]
    X[12] = 0.6
    with pytest.raises(CrashError):
        plant_derivative(X, 9.81, (0, 0, 0), P)
    assert plant_derivative(X, 9.81, (0, 0, 0), P, pendulum_length_m=0.8).shape == (16,)


# ------------------------------------------------------------------ frames and body-rate inputs

def test_frame_conversions_round_trip():
    rng = np.random.default_rng(2)
    params = RigParameters(center_xy_m=(0.5, -1.0), height_m=1.2, omega_rad_s=-3.0)
    for _ in range(20):
        X = random_plant_state(rng)
        theta = rng.uniform(-10, 10)
        x = inertial_to_rotating(X, theta, params)
        v4 = (10.0, *rng.normal(size=3))
        Y = rotating_to_inertial(x, theta, params, v4)
        np.testing.assert_allclose(Y[:9], X[:9], atol=1e-12)
        np.testing.assert_allclose(Y[12:], X[12:], atol=1e-12)
        np.testing.assert_allclose(Y[9:12], body_rates_from_rotating(X, theta, -3.0, v4)[1:],
                                   atol=1e-12)


def test_nominal_plant_state_is_on_the_circle():
    nom = nominal(P)
    for theta in (0.0, 1.0, -2.5, 40.0):
        X = nominal_plant_state(P, theta)
        np.testing.assert_allclose(inertial_to_rotating(X, theta, P), nom.x_bar, atol=1e-14)
        np.testing.assert_allclose(X[:3], reference_position(theta, P), atol=1e-15)
        assert X[I["alpha"]] == 0.0   # yaw convention: constant inertial yaw 0
        speed = math.hypot(X[3], X[4])
        assert speed == pytest.approx(abs(P.omega) * P.radius_m, rel=1e-14)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), omega=st.floats(-6.0, 6.0).filter(lambda w: abs(w) > 0.3))
def test_rotating_dynamics_are_the_plant_seen_from_the_rotating_frame(seed, omega):
    """d/dt inertial_to_rotating(X(t), theta(t)) equals rotating_derivative(x, v) when the plant's
    actual body rates are those body_rates_from_rotating gives for v: this ties together the
    frames, Eqs. 5-12, the thrust-direction angles, the body-rate conversion and the yaw
    convention (alpha_dot is the inertial Euler yaw rate)."""
    rng = np.random.default_rng(seed)
    params = RigParameters(omega_rad_s=omega, center_xy_m=(0.2, 0.1))
    X = random_plant_state(rng)
    theta = rng.uniform(-5, 5)
    v4 = np.array([rng.uniform(5, 20), *rng.normal(size=3)])
    a, wx, wy, wz = body_rates_from_rotating(X, theta, omega, v4)
    assert a == v4[0]
    X[9:12] = (wx, wy, wz)
    Xd = plant_derivative(X, a, (wx, wy, wz), params)
    h = 1e-5
    xdot_fd = (inertial_to_rotating(X + h * Xd, theta + omega * h, params)
               - inertial_to_rotating(X - h * Xd, theta - omega * h, params)) / (2 * h)
    xdot = rotating_derivative(inertial_to_rotating(X, theta, params), v4, params)
    np.testing.assert_allclose(xdot_fd, xdot, atol=2e-7 * (1 + np.abs(xdot).max()))


def test_fused_derivative_and_step_equal_the_parts():
    rng = np.random.default_rng(3)
    for _ in range(10):
        X = random_plant_state(rng)
        theta = rng.uniform(-5, 5)
        v4 = (rng.uniform(2, 25), *rng.normal(size=3))
        dist = tuple(rng.normal(size=3))
        a, *w = body_rates_from_rotating(X, theta, P.omega, v4)
        sep = plant_derivative(X, a, w, P, dist, 0.95, 0.6)
        fused = plant_derivative_v(X, theta, v4, P, dist, 0.95, 0.6)
        np.testing.assert_allclose(fused, sep, rtol=1e-13, atol=1e-13)

        def f(t, Y, theta=theta, v4=v4, dist=dist):
            return plant_derivative_v(Y, theta + P.omega * t, v4, P, dist, 0.95, 0.6)

        step = plant_step_v(X, theta, 0.005, v4, P, dist, 0.95, 0.6)
        np.testing.assert_allclose(step, rk4_step_t(f, 0.0, X, 0.005), rtol=1e-13, atol=1e-13)


def test_open_loop_nominal_stays_on_the_circle():
    """Started on the nominal circle and driven open loop by the nominal body rates (lag
    pre-compensated: w_cmd = w_nom + tau dw_nom/dt), the plant follows the circle. The inverted
    pendulum is open-loop unstable (e-folding ~0.24 s), so the integration error of ~1e-8
    grows; measured: 1.5e-8 after 0.5 s, 2e-6 after 2 s (any state)."""
    nom = nominal(P)
    W, tau = P.omega, P.rate_time_constant_s

    def on_circle(t):
        return rotating_to_inertial(nom.x_bar, W * t, P, nom.v_bar)

    def f(t, X):
        h = 1e-4
        w_cmd = on_circle(t)[9:12] + tau * (on_circle(t + h)[9:12]
                                            - on_circle(t - h)[9:12]) / (2 * h)
        return plant_derivative(X, nom.a_bar, w_cmd, P)

    X, t, dt = on_circle(0.0), 0.0, 2e-3
    worst = []
    for _ in range(1000):
        X = rk4_step_t(f, t, X, dt)
        t += dt
        worst.append(np.abs(X - on_circle(t)).max())
    assert t == pytest.approx(2.0)
    assert max(worst[:250]) < 5e-8
    assert max(worst) < 1e-5
    assert np.abs(X[:3] - reference_position(W * t, P)).max() < 1e-6


def test_held_nominal_input_drifts_only_through_the_rate_lag():
    """Holding v_bar with the continuous body-rate conversion (what the on-board loop does),
    the only departure from the nominal comes from the rate lag (the nominal body rates vary
    with theta and the actual rates trail them): the deviation after 5 ms is proportional to
    the time constant, so the nominal is an exact equilibrium of the lag-free plant."""
    import dataclasses

    nom = nominal(P)
    devs = []
    for tau in (1e-3, 1e-4):
        params = dataclasses.replace(P, rate_time_constant_s=tau)
        X = rotating_to_inertial(nom.x_bar, 0.0, params, nom.v_bar)
        for i in range(50):
            X = plant_step_v(X, P.omega * i * 1e-4, 1e-4, nom.v_bar, params)
        devs.append(np.abs(inertial_to_rotating(X, P.omega * 50e-4, params) - nom.x_bar).max())
    assert 8.0 < devs[0] / devs[1] < 12.0
    assert devs[1] < 1e-5


def test_thrust_axis_and_body_rates_gives_the_thrust_direction_and_the_rates():
    # n against R_OV e_z; the rates against body_rates_from_rotating, which reaches the kernel
    # from the angles
    from ilctool.rig.physics import thrust_axis_and_body_rates

    rng = np.random.default_rng(5)
    for _ in range(20):
        al, be, ga = rng.uniform(-0.6, 0.6, 3)
        th, W = rng.uniform(-7, 7), rng.uniform(-5, 5)
        v4 = (11.0, *rng.normal(size=3))
        out = thrust_axis_and_body_rates(math.cos(al), math.sin(al), math.cos(be), math.sin(be),
                                         math.cos(ga), math.sin(ga),
                                         (math.cos(th), math.sin(th), W, *v4[1:]))
        np.testing.assert_allclose(out[:3], euler_zyx_matrix(al, be, ga)[:, 2], atol=1e-15)
        X = np.zeros(16)
        X[6:9] = al, be, ga
        assert out[3:] == body_rates_from_rotating(X, th, W, v4)[1:]


def test_old_twelve_float_thrust_axis_and_rates_warns_and_gives_the_same():
    from ilctool.rig import physics

    args = (0.9, 0.1, 0.95, -0.2, 0.97, 0.05, 0.6, 0.8, 4.1, 0.3, -0.2, 0.1)
    with pytest.warns(DeprecationWarning, match="thrust_axis_and_body_rates"):
        old = physics.thrust_axis_and_rates
    assert old(*args) == physics.thrust_axis_and_body_rates(*args[:6], args[6:])
    with pytest.raises(TypeError, match="12 floats"):
        old(*args[:11])
    with pytest.raises(AttributeError):
        physics.no_such_name  # noqa: B018
