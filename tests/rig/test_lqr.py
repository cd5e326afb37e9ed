"""LQR design and the rig's closed-loop model."""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest

from ilctool.core.types import ClosedLoopModel
from ilctool.errors import ModelError
from ilctool.rig.linearize import linearize_analytic, linearize_numeric
from ilctool.rig.lqr import (
    DEFAULT_Q,
    DEFAULT_R,
    LqrWeights,
    design_lqr,
    output_matrix,
    rig_gain,
    rig_model,
)
from ilctool.rig.parameters import INPUT_NAMES, STATE_NAMES, RigParameters, nominal
from ilctool.rig.physics import inertial_to_rotating, plant_step_v, rotating_to_inertial

ALPHA = STATE_NAMES.index("alpha")


def test_default_closed_loop_is_hurwitz_and_well_damped():
    A, B = linearize_analytic(RigParameters())
    K = design_lqr(A, B)
    poles = np.linalg.eigvals(A + B @ K)
    assert poles.real.max() < -1.5
    assert (-poles.real / np.abs(poles)).min() > 0.45   # damping ratio
    assert np.abs(poles).max() < 10.0


def test_sign_convention_is_the_papers():
    A, B = linearize_analytic(RigParameters())
    w = LqrWeights()
    K = design_lqr(A, B, w)
    K_pc, S, E = control.lqr(A, B, w.Q, w.R)
    np.testing.assert_allclose(K, -K_pc)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(A + B @ K)),
                               np.sort_complex(E), atol=1e-8)
    # the Riccati solution: K = -R^-1 B^T S
    np.testing.assert_allclose(K, -np.linalg.solve(w.R, B.T @ S), atol=1e-8)


def test_yaw_gain_is_the_scalar_integrator_lqr():
    """Yaw is decoupled, so its gain is the LQR of x' = u: k = -sqrt(q/r), nothing else."""
    A, B = linearize_analytic(RigParameters())
    w = LqrWeights().with_overrides(q={"alpha": 9.0}, r={"alpha_dot": 4.0})
    K = design_lqr(A, B, w)
    assert K[3, ALPHA] == pytest.approx(-1.5)
    assert np.abs(np.delete(K[3], ALPHA)).max() < 1e-9
    assert np.abs(np.delete(K[:, ALPHA], 3)).max() < 1e-9


def test_unweighted_yaw_has_no_stabilizing_solution():
    """SPEC 3.4: without a weight on alpha its integrator mode (eigenvalue 0) is neither
    stabilised nor penalised. python-control either fails outright or returns a gain that leaves
    the pole at 0; design_lqr turns both into a ModelError naming alpha."""
    A, B = linearize_analytic(RigParameters())
    for r in (DEFAULT_R, (0.25, 1.0, 1.0, 1.0)):
        w = LqrWeights(r=r).with_overrides(q={"alpha": 0.0})
        try:
            K_pc, _, _ = control.lqr(A, B, w.Q, w.R)
        except np.linalg.LinAlgError:
            pass
        else:
            assert np.linalg.eigvals(A - B @ K_pc).real.max() > -1e-8
        with pytest.raises(ModelError, match="alpha"):
            design_lqr(A, B, w)


def test_weights_validation_and_overrides():
    w = LqrWeights()
    assert w.q == DEFAULT_Q and w.r == DEFAULT_R
    w2 = w.with_overrides(q={"p": 800, "u": 1}, r={"a": 0.5})
    assert w2.q[STATE_NAMES.index("p")] == 800.0 and w2.q[0] == 1.0 and w2.r[0] == 0.5
    assert w.q == DEFAULT_Q   # unchanged
    d = w2.as_dict()
    assert d["q"]["p"] == 800.0 and d["r"]["a"] == 0.5 and list(d["q"]) == list(STATE_NAMES)
    with pytest.raises(ModelError, match="valid: u, v, w"):
        w.with_overrides(q={"beta": 1.0})
    with pytest.raises(ModelError, match="valid: a, mu_dot"):
        w.with_overrides(r={"thrust": 1.0})
    with pytest.raises(ModelError, match="needs 13"):
        LqrWeights(q=(1.0,) * 12)
    with pytest.raises(ModelError, match="non-negative"):
        LqrWeights().with_overrides(q={"u": -1.0})
    with pytest.raises(ModelError, match="positive"):
        LqrWeights().with_overrides(r={"a": 0.0})
    with pytest.raises(ModelError, match="finite"):
        LqrWeights().with_overrides(r={"a": float("nan")})
    with pytest.raises(ModelError, match="A .13, 13."):
        design_lqr(np.eye(3), np.ones((3, 1)))


def test_rig_model_contents():
    params = RigParameters(radius_m=0.4, omega_rad_s=-3.8, pendulum_length_m=0.7)
    model = rig_model(params)
    assert isinstance(model, ClosedLoopModel)
    assert model.omega == -3.8
    assert model.states == STATE_NAMES and model.inputs == INPUT_NAMES
    assert model.outputs == ("u", "v", "w")
    np.testing.assert_array_equal(model.C, np.eye(13)[:3])
    A, B = linearize_analytic(params)
    np.testing.assert_allclose(model.A, A)
    np.testing.assert_allclose(model.B, B)
    np.testing.assert_allclose(model.A_cl, A + B @ model.K)
    np.testing.assert_allclose(model.K, rig_gain(params))
    assert np.linalg.eigvals(model.A_cl).real.max() < 0
    doc = json.loads(json.dumps(dict(model.parameters)))
    assert doc["rig"]["radius_m"] == 0.4 and doc["rig"]["omega_rad_s"] == -3.8
    assert doc["lqr"]["q"]["alpha"] == DEFAULT_Q[ALPHA]
    assert doc["nominal"]["a_bar_m_s2"] == pytest.approx(nominal(params).a_bar)
    assert model.provenance["tool"] == "ilctool model" and "version" in model.provenance


def test_rig_model_outputs_and_linearization_choice():
    model = rig_model(outputs=("p", "q_dot", "u"))
    assert model.outputs == ("p", "q_dot", "u")
    assert model.C[0, STATE_NAMES.index("p")] == 1 and model.C[1, 12] == 1 and model.C[2, 0] == 1
    num = rig_model(linearization="numeric")
    ana = rig_model()
    np.testing.assert_allclose(num.A_cl, ana.A_cl, atol=1e-5)
    An, _ = linearize_numeric(RigParameters())
    np.testing.assert_allclose(num.A, An)
    with pytest.raises(ModelError, match="unknown output 'zz'; valid: u, v"):
        rig_model(outputs=("u", "zz"))
    with pytest.raises(ModelError, match="duplicate"):
        output_matrix(("u", "u"))
    with pytest.raises(ModelError, match="no outputs"):
        output_matrix(())
    with pytest.raises(ModelError, match="linearization"):
        rig_model(linearization="guess")


def _fly(params, T=6.0, dt=1e-3, hold=0.02):
    """Nonlinear plant under the LQR at 50 Hz (input held, body rates converted continuously),
    started 10 cm off the circle with a tilted pendulum."""
    nom = nominal(params)
    K = rig_gain(params)
    W = params.omega
    x0 = np.array(nom.x_bar)
    x0[[0, 1, 2, 9]] += (0.1, -0.1, -0.1, 0.02)
    X = rotating_to_inertial(x0, 0.0, params, nom.v_bar)
    v = np.array(nom.v_bar)
    steps_per_hold = round(hold / dt)
    for i in range(round(T / dt)):
        if i % steps_per_hold == 0:
            x = inertial_to_rotating(X, W * i * dt, params)
            v = nom.v_bar + K @ (x - nom.x_bar)
        X = plant_step_v(X, W * i * dt, dt, v, params)
    return inertial_to_rotating(X, W * T, params) - nom.x_bar


def test_lqr_stabilises_the_nonlinear_plant():
    """With a fast rate loop (2 ms) the flown circle converges to the nominal (the steady offset
    is O(tau)); with the default 20 ms lag an offset of about 2 cm remains: the trailing body
    rates are the repeatable 'unmodelled rate lag' error."""
    fast = dataclasses.replace(RigParameters(), rate_time_constant_s=0.002)
    e = _fly(fast)
    assert np.abs(e[:3]).max() < 3e-3 and np.abs(e).max() < 5e-3
    e = _fly(RigParameters(), dt=4e-3)
    assert 5e-3 < np.abs(e[:3]).max() < 0.03
    assert math.hypot(e[9], e[10]) < 0.02
