"""State-space least-squares identification of the closed loop."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.learning.convergence import relative_difference
from ilctool.core.types import ClosedLoopModel, Corrections
from ilctool.errors import IdentificationError
from ilctool.rig.identify import (
    StateSegment,
    StateSpaceOptions,
    continuous_to_discrete,
    discrete_harmonic_matrix,
    discrete_to_continuous,
    identify_state_space,
    nrmse,
)
from tests.core.conftest import random_model

T = 0.02


def _flight(model, corr: Corrections, rng, *, steps=1500, noise=0.05, x_bar=None,
            hold_phase="middle"):
    """Exact ZOH simulation of ``x' = A_cl x + B (v_hat + w)``: the correction held per period
    (evaluated mid-interval) plus random input excitation ``w``."""
    n, m = model.n_states, model.n_inputs
    Ad, Bd = continuous_to_discrete(model.A_cl, model.B, T)
    x_bar = np.zeros(n) if x_bar is None else x_bar
    x = np.zeros(n)
    xs, us, cs, th = [], [], [], []
    W = model.omega
    for t in range(steps):
        theta = W * t * T
        vh = corr.evaluate(theta + (0.5 * W * T if hold_phase == "middle" else 0.0))
        u = vh + noise * rng.normal(size=m)
        xs.append(x + x_bar)
        us.append(u)
        cs.append(vh)
        th.append(theta)
        x = Ad @ x + Bd @ u
    return np.array(xs), np.array(us), np.array(cs), np.array(th)


def _segments(model, rng, n_flights=4, **kw):
    segs = []
    for i in range(n_flights):
        corr = Corrections(iteration=i, order=1, omega=model.omega, inputs=model.inputs,
                           r0=rng.normal(size=model.n_inputs), r=rng.normal(size=(1, 2)),
                           s=rng.normal(size=(1, 2)))
        x, u, c, th = _flight(model, corr, rng, **kw)
        segs.append(StateSegment(x=x, u=u, theta=th, correction=c, label=f"f{i}"))
    return segs


def _names(model):
    return dict(states=model.states, inputs=model.inputs, outputs=model.outputs,
                omega=model.omega)


@pytest.fixture
def model():
    """A random stable loop whose outputs are its first two states."""
    m = random_model(np.random.default_rng(21), 4, 2, 2, omega=3.0, margin=1.0)
    return ClosedLoopModel(A_cl=m.A_cl, B=m.B, C=np.eye(4)[:2], omega=m.omega, states=m.states,
                           inputs=m.inputs, outputs=m.states[:2])


def test_zoh_conversions_round_trip_and_match_python_control(model):
    import control

    Ad, Bd = continuous_to_discrete(model.A_cl, model.B, T)
    sysd = control.c2d(control.ss(model.A_cl, model.B, model.C, 0), T, method="zoh")
    np.testing.assert_allclose(Ad, sysd.A, atol=1e-12)
    np.testing.assert_allclose(Bd, sysd.B, atol=1e-12)
    A, B = discrete_to_continuous(Ad, Bd, T)
    np.testing.assert_allclose(A, model.A_cl, atol=1e-9)
    np.testing.assert_allclose(B, model.B, atol=1e-9)
    with pytest.raises(IdentificationError, match="negative real axis"):
        discrete_to_continuous(np.diag([0.5, -0.2]), np.ones((2, 1)), T)
    with pytest.raises(IdentificationError, match="positive"):
        discrete_to_continuous(Ad, Bd, 0.0)


def test_discrete_harmonic_matrix_is_exact_for_the_sampled_loop_and_close_to_continuous(model):
    """A mid-interval-sampled held sinusoid: the response at the samples is exactly Eq. 24 of
    the discrete loop, and the continuous J_k to O((k omega T)^2)."""
    from ilctool.core.fourier import fit_series

    Ad, Bd = continuous_to_discrete(model.A_cl, model.B, T)
    rng = np.random.default_rng(0)
    corr = Corrections(iteration=1, order=1, omega=model.omega, inputs=model.inputs,
                       r0=[0.0, 0.0], r=[rng.normal(size=2)], s=[rng.normal(size=2)])
    x, _, _, th = _flight(model, corr, rng, steps=3000, noise=0.0)
    keep = slice(1500, None)
    y = x[keep] @ model.C.T
    coef = fit_series(th[keep], y, 1)
    J_d = discrete_harmonic_matrix(Ad, Bd, model.C, model.omega, T, 1, "middle")
    np.testing.assert_allclose(np.r_[coef.a[0], coef.b[0]], J_d @ corr.harmonic_vector(1),
                               atol=1e-9)
    J_c = harmonic_matrices(model, 1)[1]
    assert relative_difference(J_d, J_c) < 2 * (model.omega * T) ** 2
    # sampled at the start of the interval, the hold delays by half a period
    J_s = discrete_harmonic_matrix(Ad, Bd, model.C, model.omega, T, 1, "start")
    assert relative_difference(J_s, J_c) > 5 * relative_difference(J_d, J_c)
    np.testing.assert_allclose(discrete_harmonic_matrix(Ad, Bd, model.C, model.omega, T, 0),
                               harmonic_matrices(model, 0)[0], atol=1e-9)


def test_closed_loop_identification_recovers_the_loop(model):
    rng = np.random.default_rng(1)
    x_bar = np.array([1.0, -2.0, 0.5, 3.0])                # absolute states: affine term
    segs = _segments(model, rng, x_bar=x_bar)
    fit = identify_state_space(segs, T, **_names(model), harmonic_order=2)
    assert fit.model is not None and fit.continuous_problem is None
    np.testing.assert_allclose(fit.model.A_cl, model.A_cl, atol=0.05)
    np.testing.assert_allclose(fit.model.B, model.B, atol=0.05)
    for J_id, J in zip(fit.harmonic.jacobians(2), harmonic_matrices(model, 2), strict=True):
        assert relative_difference(J_id, J) < 0.03
    assert np.all(fit.one_step_nrmse < 0.05)
    assert np.all(fit.free_run_nrmse < 0.2)
    assert fit.harmonic.method == "state-space-id"
    rep = fit.report()
    assert set(rep["one_step_nrmse"]) == set(model.states)
    assert rep["slowest_pole_real_1_s"] == pytest.approx(
        np.max(np.linalg.eigvals(model.A_cl).real), abs=0.1)


def test_periodic_disturbance_regressors_remove_a_repeatable_disturbance(model):
    """A disturbance at the circle's frequency biases the fit unless it is modelled."""
    rng = np.random.default_rng(2)
    segs = _segments(model, rng)
    dist = np.outer(np.cos(segs[0].theta), [0.3, -0.2, 0.1, 0.4]) + \
        np.outer(np.sin(segs[0].theta), [0.1, 0.2, -0.3, 0.0])
    Ad, _ = continuous_to_discrete(model.A_cl, model.B, T)
    disturbed = []
    for seg in segs:                                       # add the driven periodic response
        extra = np.zeros_like(seg.x)
        for t in range(len(seg) - 1):
            extra[t + 1] = Ad @ extra[t] + T * dist[t]
        disturbed.append(StateSegment(x=seg.x + extra, u=seg.u, theta=seg.theta,
                                      correction=seg.correction, label=seg.label))
    good = identify_state_space(disturbed, T, **_names(model), disturbance_order=1)
    bad = identify_state_space(disturbed, T, **_names(model), disturbance_order=0)
    J = harmonic_matrices(model, 1)[1]
    assert relative_difference(good.harmonic.J[0], J) < 0.03
    assert relative_difference(bad.harmonic.J[0], J) > 2 * relative_difference(
        good.harmonic.J[0], J)


def test_open_loop_identification_fits_the_feedback(model):
    rng = np.random.default_rng(3)
    K = 0.3 * rng.normal(size=(2, 4))
    A_open = model.A_cl - model.B @ K                      # so that A_open + B K = A_cl
    segs = []
    for i in range(4):
        corr = Corrections(iteration=i, order=1, omega=model.omega, inputs=model.inputs,
                           r0=rng.normal(size=2), r=rng.normal(size=(1, 2)),
                           s=rng.normal(size=(1, 2)))
        # the flight system commands v = K x + v_hat; the correction (logged) carries a small
        # random excitation on top of the periodic part
        th = model.omega * T * np.arange(1500)
        c_exc = corr.evaluate(th + 0.5 * model.omega * T) + 0.05 * rng.normal(size=(1500, 2))
        x, u, c, th = _flight_logged(model, K, A_open, c_exc)
        segs.append(StateSegment(x=x, u=u, theta=th, correction=c, label=f"f{i}"))
    fit = identify_state_space(segs, T, **_names(model), input_kind="open-loop")
    np.testing.assert_allclose(fit.K, K, atol=1e-8)
    assert fit.model is not None and fit.model.K is not None
    np.testing.assert_allclose(fit.model.A_cl, model.A_cl, atol=0.05)
    assert np.nanmax(fit.feedback_nrmse) < 1e-6
    J = harmonic_matrices(model, 1)[1]
    assert relative_difference(fit.harmonic.J[0], J) < 0.03


def _flight_logged(model, K, A_open, corrections_samples):
    """Discrete loop v = K x + c_t held per period, from logged correction samples."""
    Ad, Bd = continuous_to_discrete(A_open, model.B, T)
    x = np.zeros(model.n_states)
    xs, us = [], []
    for c in corrections_samples:
        u = K @ x + c
        xs.append(x)
        us.append(u)
        x = Ad @ x + Bd @ u
    th = model.omega * T * np.arange(len(corrections_samples))
    return np.array(xs), np.array(us), np.array(corrections_samples), th


def test_a_single_periodic_correction_is_collinear_with_the_disturbance_terms(model):
    rng = np.random.default_rng(4)
    corr = Corrections(iteration=1, order=1, omega=model.omega, inputs=model.inputs,
                       r0=[0.0, 0.0], r=[[1.0, 0.5]], s=[[0.2, -1.0]])
    x, u, c, th = _flight(model, corr, rng, noise=0.0)
    # the input is a sinusoid at the circle's frequency: indistinguishable from the periodic
    # regressors, and the state is driven only by it
    with pytest.raises(IdentificationError, match="collinear"):
        identify_state_space([StateSegment(x=x + rng.normal(size=x.shape) * 1e-3, u=u,
                                           theta=th)], T, **_names(model))


def test_bad_data_is_a_clear_error(model):
    rng = np.random.default_rng(5)
    segs = _segments(model, rng, n_flights=1, steps=20)
    with pytest.raises(IdentificationError, match="too few samples"):
        identify_state_space(segs, T, **_names(model))
    with pytest.raises(IdentificationError, match="NaN"):
        StateSegment(x=np.full((3, 4), np.nan), u=np.zeros((3, 2)), theta=np.zeros(3))
    with pytest.raises(IdentificationError, match="one row per sample"):
        StateSegment(x=np.zeros((3, 4)), u=np.zeros((2, 2)), theta=np.zeros(3))
    segs = _segments(model, rng, n_flights=2)
    names = _names(model)
    with pytest.raises(IdentificationError, match="not states"):
        identify_state_space(segs, T, **{**names, "outputs": ("nope",)})
    with pytest.raises(IdentificationError, match="input kind"):
        identify_state_space(segs, T, **names, input_kind="magic")
    with pytest.raises(IdentificationError, match="open-loop identification needs"):
        identify_state_space([StateSegment(x=s.x, u=s.u, theta=s.theta) for s in segs], T,
                             **names, input_kind="open-loop")
    with pytest.raises(IdentificationError, match="no data"):
        identify_state_space([], T, **names)
    with pytest.raises(IdentificationError, match="identically zero"):
        zero_u = [StateSegment(x=s.x, u=np.c_[s.u[:, 0], 0 * s.u[:, 1]], theta=s.theta)
                  for s in segs]
        identify_state_space(zero_u, T, **names)
    # a channel without effect, left out of the regression
    blind = ClosedLoopModel(A_cl=model.A_cl, B=np.c_[model.B[:, 0], np.zeros(4)], C=model.C,
                            omega=model.omega, states=model.states, inputs=model.inputs,
                            outputs=model.outputs)
    fit = identify_state_space(_segments(blind, rng, n_flights=2), T, **names,
                               no_effect=("v1",))
    np.testing.assert_array_equal(fit.Bd[:, 1], 0.0)
    assert relative_difference(fit.harmonic.J[0], harmonic_matrices(blind, 1)[1]) < 0.05
    with pytest.raises(IdentificationError, match="some \\(not all\\)"):
        identify_state_space(segs, T, **names, no_effect=("v0", "v1"))
    # an unstable "loop" (random walk data) is refused
    walk = np.cumsum(rng.normal(size=(800, 4)), axis=0)
    with pytest.raises(IdentificationError, match="not stable|negative real"):
        identify_state_space([StateSegment(x=np.cumsum(walk, axis=0),
                                           u=rng.normal(size=(800, 2)),
                                           theta=np.arange(800) * 0.06)], T, **names)


def test_nrmse():
    a = np.c_[np.arange(10.0), np.ones(10)]
    out = nrmse(a, a + 0.1)
    assert out[0] == pytest.approx(0.1 / np.std(np.arange(10.0)))
    assert np.isnan(out[1])


def test_options_object_or_keywords_and_their_checks(model):
    segs = _segments(model, np.random.default_rng(8), n_flights=2)
    opts = StateSpaceOptions(harmonic_order=2, disturbance_order=0)
    by_object = identify_state_space(segs, T, **_names(model), options=opts)
    by_keywords = identify_state_space(segs, T, **_names(model), harmonic_order=2,
                                       disturbance_order=0)
    np.testing.assert_array_equal(by_object.Ad, by_keywords.Ad)
    np.testing.assert_array_equal(by_object.harmonic.J, by_keywords.harmonic.J)
    assert by_object.harmonic.order == 2 and by_object.disturbance_order == 0
    with pytest.raises(TypeError, match="unexpected keyword argument 'harmonics'"):
        identify_state_space(segs, T, **_names(model), harmonics=2)
    with pytest.raises(TypeError, match="harmonic_order must be an integer"):
        StateSpaceOptions(harmonic_order=1.5)
    with pytest.raises(IdentificationError, match="disturbance order must be >= 0"):
        identify_state_space(segs, T, **_names(model), disturbance_order=-1)
    with pytest.raises(IdentificationError, match="ridge must be >= 0"):
        StateSpaceOptions(ridge=-1.0)
    with pytest.raises(TypeError, match="no_effect must be a sequence"):
        StateSpaceOptions(no_effect="v1")
    with pytest.raises(TypeError, match="options must be StateSpaceOptions"):
        identify_state_space(segs, T, **_names(model), options={"harmonic_order": 2})
