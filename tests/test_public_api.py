"""The library a python-control user expects: models to and from state space, the learner,
fits and identification from objects in memory, checked arguments, doctests that run."""

from __future__ import annotations

import doctest
import importlib

import control
import numpy as np
import pytest

import ilctool
from ilctool.core.harmonic import harmonic_matrix
from ilctool.core.types import ClosedLoopModel, HarmonicModel, complex_to_harmonic
from ilctool.errors import ModelError


def _random_stable_ss(rng: np.random.Generator, n: int, m: int, p: int) -> control.StateSpace:
    A = rng.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + rng.uniform(0.2, 2.0)) * np.eye(n)
    return control.ss(A, rng.normal(size=(n, m)), rng.normal(size=(p, n)), np.zeros((p, m)))


@pytest.mark.parametrize("seed", range(8))
def test_from_ss_harmonic_equals_python_control_frequency_response(seed):
    rng = np.random.default_rng(seed)
    n, m, p = rng.integers(2, 7), rng.integers(1, 4), rng.integers(1, 4)
    sys = _random_stable_ss(rng, n, m, p)
    omega = float(rng.uniform(0.3, 5.0)) * rng.choice([-1.0, 1.0])
    model = ClosedLoopModel.from_ss(sys, omega)
    for k in range(4):
        # python-control: the response at s = j k omega (independent of our solver)
        expected = np.asarray(sys(1j * k * omega)).reshape(p, m)
        assert np.allclose(model.harmonic(k), expected, rtol=1e-10, atol=1e-12)
        # and the learning law's real J_k is that response in the paper's layout
        if k:
            assert np.allclose(harmonic_matrix(model, k), complex_to_harmonic(expected),
                               rtol=1e-9, atol=1e-11)


def test_to_ss_round_trip_and_labels():
    model = ilctool.rig_model()
    sys = model.to_ss()
    assert isinstance(sys, control.StateSpace)
    assert tuple(sys.input_labels) == model.inputs and tuple(sys.output_labels) == model.outputs
    back = ClosedLoopModel.from_ss(sys, model.omega)
    assert back.states == model.states and back.inputs == model.inputs
    assert np.array_equal(back.A_cl, model.A_cl) and np.array_equal(back.C, model.C)


def test_from_frequency_response_matches_the_state_space_model():
    rng = np.random.default_rng(3)
    sys = _random_stable_ss(rng, 4, 2, 2)
    omega = 1.3
    hm = HarmonicModel.from_frequency_response(sys, omega, 3, inputs=["r1", "r2"],
                                               outputs=["e1", "e2"])
    cl = ClosedLoopModel.from_ss(sys, omega, inputs=["r1", "r2"], outputs=["e1", "e2"])
    assert np.allclose(hm.J0, harmonic_matrix(cl, 0), rtol=1e-10)
    for k in range(1, 4):
        assert np.allclose(hm.J[k - 1], harmonic_matrix(cl, k), rtol=1e-9, atol=1e-12)


def test_state_space_inputs_are_checked():
    with pytest.raises(TypeError, match="sys must be a state-space system"):
        ClosedLoopModel.from_ss("not a system", 1.0)
    sys = control.ss([[-1.0]], [[1.0]], [[1.0]], [[0.5]])
    with pytest.raises(ModelError, match="non-zero D"):
        ClosedLoopModel.from_ss(sys, 1.0)
    with pytest.raises(ModelError, match="discrete-time"):
        ClosedLoopModel.from_ss(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], dt=0.1), 1.0)
    with pytest.raises(ValueError, match="k must be a non-negative integer"):
        ilctool.rig_model().harmonic(-1)
    with pytest.raises(ModelError, match="shape"):
        HarmonicModel.from_frequency_response(lambda s: np.ones((2, 2)), 1.0, 1,
                                              inputs=["a"], outputs=["b"])
    with pytest.raises(TypeError, match="params must be RigParameters"):
        ilctool.rig_model({"radius_m": 1.0})


def test_learner_reproduces_ilctool_learn_to_1e_9():
    """The learn loop in memory and the same loop written with the public names."""
    cfg = ilctool.LearnConfig(iterations=3, scenario="paper", noise_floor=False, gamma=0.3)
    run = ilctool.run_learning(cfg, None)
    learner = ilctool.Learner(ilctool.rig_model(), gamma=0.3)
    for i in range(cfg.iterations + 1):
        flight = ilctool.simulate(scenario="paper", circles=cfg.settle + cfg.measure,
                                  corrections=learner.corrections, seed=cfg.seed + i)
        fit = ilctool.fit_flight(flight, settle=cfg.settle, circles=cfg.measure)
        assert np.allclose(fit.vector(), run.fits[i].vector(), rtol=0, atol=1e-9)
        if i < cfg.iterations:
            corr = learner.step(fit)
            assert np.allclose(corr.harmonic_vector(1), run.corrections[i].harmonic_vector(1),
                               rtol=0, atol=1e-9)
            assert np.allclose(corr.r0, run.corrections[i].r0, rtol=0, atol=1e-9)
    assert [s.verdict for s in learner.history] == [r.verdict for r in run.records[:-1]]
    assert run.fits[-1].norm() < 0.6 * run.fits[0].norm()


def test_learner_auto_is_the_kalman_law_and_checks_its_arguments():
    learner = ilctool.Learner(ilctool.rig_model(), gamma="auto")
    assert learner.settings.law == "kalman" and learner.settings.gamma == 1.0
    with pytest.raises(TypeError, match="model must be"):
        ilctool.Learner("model.json")
    with pytest.raises(ValueError, match="gamma"):
        ilctool.Learner(ilctool.rig_model(), gamma=1.5)
    with pytest.raises(ValueError, match="gamma"):
        ilctool.Learner(ilctool.rig_model(), gamma="fast")
    with pytest.raises(ValueError, match="method must be one of"):
        ilctool.Learner(ilctool.rig_model(), method="newton")
    with pytest.raises(TypeError, match="fit must be a FourierFit"):
        learner.step({"a0": [0.0]})


def test_update_names_a_wrong_argument():
    flight = ilctool.simulate(scenario="none", circles=3)
    fit = ilctool.fit_flight(flight, settle=1, circles=2)
    with pytest.raises(TypeError, match="model must be a ClosedLoopModel or HarmonicModel"):
        ilctool.update(fit, "model.json")
    with pytest.raises(TypeError, match="flight must be what ilctool.simulate returns"):
        ilctool.fit_flight(fit)


def test_identify_experiments_from_objects_in_memory():
    """The excitation set flown without noise: J_1 identified from fits in memory is the
    rig model's within what the nonlinear rig's flights allow."""
    from ilctool.sim.rig.excitation import excitation_set

    model = ilctool.rig_model()
    corrections = excitation_set(order=1)
    fits = [ilctool.fit_flight(ilctool.simulate(scenario="none", circles=3, corrections=c),
                               settle=1, circles=2) for c in corrections]
    identified = ilctool.identify_experiments(corrections, fits, no_effect=["alpha_dot"])
    J1 = identified.model.J[0]
    J1_model = harmonic_matrix(model, 1)
    assert identified.model.inputs == model.inputs
    # measured today: 4.5 % (J_0) and 14.5 % (J_1), the nonlinear rig about zero corrections
    assert np.linalg.norm(J1 - J1_model) < 0.25 * np.linalg.norm(J1_model)
    J0_model = harmonic_matrix(model, 0)
    assert np.linalg.norm(identified.model.J0 - J0_model) < 0.1 * np.linalg.norm(J0_model)
    with pytest.raises(ValueError, match="pair up"):
        ilctool.identify_experiments(corrections, fits[:-1])
    with pytest.raises(TypeError, match=r"fits\[0\] must be a FourierFit"):
        ilctool.identify_experiments(corrections[:1], ["fit.json"])


@pytest.mark.parametrize("module", ["ilctool.core.types", "ilctool.rig.lqr",
                                    "ilctool.workflows.learner", "ilctool.workflows.simulate"])
def test_docstring_examples_run(module):
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.failed == 0 and result.attempted > 0


def test_a_moved_name_still_imports_with_a_deprecation_warning():
    from ilctool.core import types

    with pytest.warns(DeprecationWarning, match="moved to ilctool.core.types"):
        from ilctool.core.harmonic import complex_to_harmonic as old
    assert old is types.complex_to_harmonic
