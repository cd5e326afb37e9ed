"""Controller pieces: fast correction evaluation, schedules, one control period by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilctool.core.types import Corrections
from ilctool.errors import MismatchError, SimulationError
from ilctool.rig.linearize import linearize_analytic
from ilctool.rig.lqr import rig_gain
from ilctool.rig.parameters import INPUT_NAMES, RigParameters, nominal
from ilctool.sim.rig.controller import Controller, CorrectionEvaluator, CorrectionSchedule
from ilctool.sim.rig.estimator import LatencyPredictor, design_predictor

PARAMS = RigParameters()


def random_corrections(rng: np.random.Generator, order: int, iteration: int = 1) -> Corrections:
    return Corrections(iteration=iteration, order=order, omega=PARAMS.omega, inputs=INPUT_NAMES,
                       r0=rng.normal(size=4), r=rng.normal(size=(order, 4)),
                       s=rng.normal(size=(order, 4)))


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), order=st.integers(0, 4), theta=st.floats(-50, 50))
def test_evaluator_equals_corrections_evaluate(seed, order, theta):
    corr = random_corrections(np.random.default_rng(seed), order)
    np.testing.assert_allclose(CorrectionEvaluator(corr)(theta), corr.evaluate(theta),
                               rtol=1e-12, atol=1e-12)


def test_no_correction_is_zero_at_iteration_0():
    ev = CorrectionEvaluator(None)
    assert ev(1.3) == (0.0, 0.0, 0.0, 0.0) and ev.iteration == 0


def test_schedule_normalisation_and_checks():
    c = random_corrections(np.random.default_rng(0), 1)
    assert CorrectionSchedule.of(None).entries == ((0, None),)
    assert CorrectionSchedule.of(c).entries == ((0, c),)
    assert CorrectionSchedule.of([(2, c)]).starts() == (0, 2)  # nothing before circle 2
    with pytest.raises(SimulationError, match="increase"):
        CorrectionSchedule(((0, c), (0, c)))
    with pytest.raises(SimulationError, match="expected Corrections"):
        CorrectionSchedule(((0, "corr.json"),))
    with pytest.raises(MismatchError, match="omega"):
        CorrectionSchedule.of(c).check(PARAMS.omega * 1.01)
    CorrectionSchedule.of(c).check(PARAMS.omega)


def _controller(schedule: CorrectionSchedule) -> tuple[Controller, np.ndarray]:
    A, B = linearize_analytic(PARAMS)
    K = rig_gain(PARAMS)
    nom = nominal(PARAMS)
    return Controller(K, nom.x_bar, nom.v_bar, design_predictor(A, B), schedule, PARAMS.omega,
                      0.02), K


def test_active_correction_switches_at_the_circle_boundary():
    rng = np.random.default_rng(1)
    c1, c2 = random_corrections(rng, 1, 1), random_corrections(rng, 1, 2)
    ctrl, _ = _controller(CorrectionSchedule(((0, c1), (3, c2))))
    boundary = 3 * 2 * math.pi / PARAMS.omega
    assert ctrl.evaluator_at(boundary - 1e-3).iteration == 1
    assert ctrl.evaluator_at(boundary).iteration == 2
    assert ctrl.evaluator_at(-1.0).iteration == 1  # run-in uses the first entry


def test_one_control_period_is_filter_predict_feedback_feedforward():
    rng = np.random.default_rng(2)
    corr = random_corrections(rng, 1)
    ctrl, K = _controller(CorrectionSchedule.of(corr))
    design = ctrl.predictor.design
    ref = LatencyPredictor(design, rng.normal(0, 0.01, 13))
    ctrl.predictor.x = ref.x.copy()
    past, meas, future = (rng.normal(0, 0.1, (4, 4)), rng.normal(0, 0.01, (4, 8)),
                          rng.normal(0, 0.1, (6, 4)))
    v, x_est, vh, it = ctrl.command(1.0, past, meas, future)
    ref.update(past, meas)
    x_ref = ref.predict(future)
    np.testing.assert_allclose(x_est, x_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ctrl.predictor.x, ref.x, rtol=1e-10, atol=1e-12)
    theta_mid = PARAMS.omega * (1.0 + 0.01)  # middle of the 20 ms hold
    np.testing.assert_allclose(vh, corr.evaluate(theta_mid), rtol=1e-12)
    expected = nominal(PARAMS).v_bar + K @ x_ref + corr.evaluate(theta_mid)
    np.testing.assert_allclose(v, expected, rtol=1e-10, atol=1e-10)
    assert it == 1
    ff, vh2, _ = ctrl.feedforward(1.0)
    np.testing.assert_allclose(ff, nominal(PARAMS).v_bar + corr.evaluate(theta_mid))
    np.testing.assert_allclose(vh2, vh)
