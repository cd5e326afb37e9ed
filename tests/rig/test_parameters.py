"""Rig parameters and the nominal circle (SPEC 3.4, 3.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilctool.errors import ModelError
from ilctool.rig.parameters import (
    INPUT_NAMES,
    OUTPUT_NAMES,
    STATE_NAMES,
    RigParameters,
    default_omega,
    nominal,
    nominal_pendulum_offset,
)
from ilctool.rig.physics import rotating_derivative


def test_names_follow_spec():
    assert STATE_NAMES == ("u", "v", "w", "u_dot", "v_dot", "w_dot", "alpha", "mu", "nu", "p",
                           "q", "p_dot", "q_dot")
    assert INPUT_NAMES == ("a", "mu_dot", "nu_dot", "alpha_dot")
    assert OUTPUT_NAMES == ("u", "v", "w")


def test_spec_3_5_numbers():
    params = RigParameters()
    nom = nominal(params)
    assert params.omega == pytest.approx(4.146, abs=5e-4)
    assert params.period_s == pytest.approx(1.515, abs=5e-4)
    assert math.degrees(nom.mu_bar) == pytest.approx(-27.7, abs=0.05)
    assert nom.a_bar == pytest.approx(11.08, abs=5e-3)
    assert nom.p_bar == pytest.approx(-0.15, abs=1e-12)
    assert nom.nu_bar == 0.0 and nom.q_bar == 0.0
    # closed forms of Eqs. 8-12
    assert nom.a_bar == pytest.approx(math.hypot(9.81, params.omega**2 * 0.3), rel=1e-15)
    assert math.tan(nom.mu_bar) == pytest.approx(-params.omega**2 * 0.3 / 9.81, rel=1e-14)


def test_nominal_state_and_input_layout():
    nom = nominal(RigParameters())
    expected = dict.fromkeys(STATE_NAMES, 0.0)
    expected.update(u=0.3, mu=nom.mu_bar, p=nom.p_bar)
    np.testing.assert_array_equal(nom.x_bar, [expected[n] for n in STATE_NAMES])
    np.testing.assert_array_equal(nom.v_bar, [nom.a_bar, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        nom.x_bar[0] = 1.0  # read-only


def test_nominal_is_equilibrium_of_rotating_dynamics():
    params = RigParameters()
    nom = nominal(params)
    res = rotating_derivative(nom.x_bar, nom.v_bar, params)
    assert np.abs(res).max() < 1e-12


def test_explicit_rate_and_sign():
    ccw = RigParameters(omega_rad_s=3.5)
    cw = RigParameters(omega_rad_s=-3.5)
    assert ccw.omega == 3.5 and cw.omega == -3.5
    # the nominal does not depend on the direction of turn
    assert nominal(ccw).p_bar == pytest.approx(nominal(cw).p_bar, abs=1e-15)
    assert nominal(ccw).mu_bar == nominal(cw).mu_bar
    d = ccw.as_dict()
    assert d["omega_rad_s"] == 3.5 and d["omega_from_default"] is False
    assert RigParameters().as_dict()["omega_from_default"] is True


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"radius_m": 0.0}, "radius_m must be positive"),
    ({"radius_m": -1.0}, "radius_m must be positive"),
    ({"pendulum_length_m": 0.3}, "must exceed radius_m"),
    ({"g_m_s2": 0.0}, "g_m_s2 must be positive"),
    ({"omega_rad_s": 0.0}, "non-zero"),
    ({"omega_rad_s": float("nan")}, "finite"),
    ({"radius_m": "wide"}, "must be a number"),
    ({"thrust_min_m_s2": 31.0}, "thrust_min_m_s2 < thrust_max_m_s2"),
    ({"rate_time_constant_s": 0.0}, "rate_time_constant_s must be positive"),
    ({"center_xy_m": (1.0,)}, "pair"),
    ({"height_m": float("inf")}, "finite"),
])
def test_bad_parameters_raise_model_error(kwargs, match):
    with pytest.raises(ModelError, match=match):
        RigParameters(**kwargs)


def test_unflyable_circles_are_rejected():
    with pytest.raises(ModelError, match="thrust"):
        nominal(RigParameters(radius_m=1.0, pendulum_length_m=3.0, omega_rad_s=10.0))
    # a fast circle with a short pendulum tilts it past the cup limit
    fast = RigParameters(radius_m=0.5, pendulum_length_m=0.55, omega_rad_s=20.0,
                         thrust_max_m_s2=500.0)
    with pytest.raises(ModelError, match="tilt"):
        nominal(fast)
    assert nominal(fast, check_limits=False).p_bar < -0.55 * math.sin(math.radians(50))


@settings(max_examples=60, deadline=None)
@given(R=st.floats(0.05, 1.5), extra=st.floats(0.02, 2.0), omega=st.floats(0.5, 8.0),
       ccw=st.booleans())
def test_nominal_is_equilibrium_for_any_circle(R, extra, omega, ccw):
    params = RigParameters(radius_m=R, pendulum_length_m=R + extra,
                           omega_rad_s=omega if ccw else -omega)
    nom = nominal(params, check_limits=False)
    assert -R < nom.p_bar < 0
    res = rotating_derivative(nom.x_bar, nom.v_bar, params)
    scale = nom.a_bar + omega**2 * params.pendulum_length_m
    assert np.abs(res).max() <= 1e-11 * scale


@settings(max_examples=40, deadline=None)
@given(R=st.floats(0.05, 1.0), extra=st.floats(0.02, 1.0))
def test_default_rate_puts_pendulum_at_minus_half_radius(R, extra):
    L = R + extra
    omega = default_omega(9.81, L, R)
    assert nominal_pendulum_offset(omega, R, L) == pytest.approx(-R / 2, rel=1e-10)
