"""cvxpy law: equals pinv when unconstrained, honours bounds and trust region, clear failures."""

from __future__ import annotations

import numpy as np
import pytest

from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.learning.pinv import (
    check_limits,
    law_update,
    prediction_warning,
    update_from_jacobians,
)
from ilctool.core.types import Corrections, FourierFit
from ilctool.errors import CorrectionsError, LimitError, SolverError
from tests.core.conftest import random_model


def _fit(model, order, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    p = model.n_outputs
    return FourierFit(order=order, omega=model.omega, outputs=model.outputs,
                      a0=scale * rng.normal(size=p), a=scale * rng.normal(size=(order, p)),
                      b=scale * rng.normal(size=(order, p)), a0_se=np.zeros(p),
                      a_se=np.zeros((order, p)), b_se=np.zeros((order, p)))


@pytest.mark.parametrize("shape", [(6, 3, 3), (6, 2, 3), (6, 4, 2)])
def test_unconstrained_small_lambda_equals_pinv(shape):
    n, m, p = shape
    model = random_model(np.random.default_rng(sum(shape)), n, m, p, omega=3.0)
    fit = _fit(model, 2, 1)
    a = law_update(fit, model, gamma=0.3).corrections
    b = law_update(fit, model, gamma=0.3, method="cvxpy").corrections  # default lambda 1e-6
    for name in ("r0", "r", "s"):
        np.testing.assert_allclose(getattr(b, name), getattr(a, name), atol=1e-4)
    assert b.constraints["active"] == [] and b.constraints["solver"] == "CLARABEL"


def test_rank_deficient_j_gives_min_norm_like_pinv():
    J0 = np.array([[1.0, 1.0], [1.0, 1.0]])
    e0 = np.array([1.0, 0.5])
    fit = FourierFit(order=0, omega=1.0, outputs=("y0", "y1"), a0=e0, a=np.zeros((0, 2)),
                     b=np.zeros((0, 2)), a0_se=np.zeros(2), a_se=np.zeros((0, 2)),
                     b_se=np.zeros((0, 2)))
    pinv = update_from_jacobians(fit, [J0], inputs=("v0", "v1"), omega=1.0, gamma=0.5)
    cvx = update_from_jacobians(fit, [J0], inputs=("v0", "v1"), omega=1.0, gamma=0.5,
                                method="cvxpy", )
    np.testing.assert_allclose(cvx.corrections.r0, pinv.corrections.r0, atol=1e-5)


def test_amplitude_bounds_hold_on_the_phase_grid_and_are_reported():
    model = random_model(np.random.default_rng(3), 6, 2, 3, omega=-4.0)
    fit = _fit(model, 1, 2, scale=5.0)
    res = law_update(fit, model, gamma=1.0, method="cvxpy", options={"bounds": {"v0": 0.2}})
    c = res.corrections
    theta = 2 * np.pi * np.arange(72) / 72
    assert np.max(np.abs(c.evaluate(theta)[:, 0])) <= 0.2 + 1e-6
    assert "bound:v0" in c.constraints["active"]
    unconstrained = law_update(fit, model, gamma=1.0).corrections
    assert np.max(np.abs(unconstrained.evaluate(theta)[:, 0])) > 0.2


def test_trust_region():
    model = random_model(np.random.default_rng(4), 5, 2, 2, omega=2.0)
    fit = _fit(model, 1, 3, scale=3.0)
    res = law_update(fit, model, gamma=1.0, method="cvxpy", options={"trust_region": 0.1})
    d = np.concatenate([s.delta for s in res.steps])
    assert np.linalg.norm(d) <= 0.1 + 1e-6
    assert res.corrections.constraints["active"] == ["trust_region"]


def test_infeasible_is_a_clear_error():
    model = random_model(np.random.default_rng(5), 4, 2, 2, omega=2.0)
    fit = _fit(model, 1, 4)
    prev = Corrections(iteration=1, order=1, omega=2.0, inputs=model.inputs, r0=[1.0, 0.0],
                       r=[[0.0, 0.0]], s=[[0.0, 0.0]])
    with pytest.raises(SolverError, match="infeasible"):
        law_update(fit, model, prev, method="cvxpy",
               options={"bounds": {"v0": 0.5}, "trust_region": 0.01})


def test_bad_options():
    model = random_model(np.random.default_rng(6), 4, 2, 2, omega=2.0)
    fit = _fit(model, 1, 5)
    with pytest.raises(CorrectionsError, match="unknown input"):
        law_update(fit, model, method="cvxpy", options={"bounds": {"thrust": 1.0}})
    with pytest.raises(CorrectionsError, match="positive"):
        law_update(fit, model, method="cvxpy", options={"bounds": {"v0": -1.0}})


def test_hard_limits_refuse():
    c = Corrections(iteration=1, order=1, omega=2.0, inputs=("a", "mu_dot"), r0=[1.0, 0.0],
                    r=[[2.0, 0.0]], s=[[0.0, 0.1]])
    peaks = check_limits(c, {"a": 3.5})
    assert peaks["a"] == pytest.approx(3.0) and peaks["mu_dot"] == pytest.approx(0.1)
    with pytest.raises(LimitError, match="a peak 3 > limit 2.5"):
        check_limits(c, {"a": 2.5})


def test_prediction_warning_on_growth():
    model = random_model(np.random.default_rng(7), 4, 2, 2, omega=2.0)
    fit = _fit(model, 1, 6)
    corr = law_update(fit, model, gamma=0.5).corrections
    # the same error measured again: twice the predicted norm (gamma 0.5, right-invertible J)
    msg = prediction_warning(fit, corr)
    assert msg is not None and "smaller --gamma" in msg
    good = FourierFit(order=1, omega=2.0, outputs=fit.outputs, a0=corr.predicted["a0"],
                      a=corr.predicted["a"], b=corr.predicted["b"], a0_se=fit.a0_se,
                      a_se=fit.a_se, b_se=fit.b_se)
    assert prediction_warning(good, corr) is None
    assert prediction_warning(fit, None) is None
    Js = harmonic_matrices(model, 1)
    assert len(Js) == 2
