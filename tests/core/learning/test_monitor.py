"""Convergence monitoring (ilctool.core.learning.monitor) and the supervised update
(ilctool.core.learning.supervised)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.learning.monitor import (
    Candidate,
    assess,
    candidate_from_record,
    chi2_threshold,
    choose_rollback,
)
from ilctool.core.learning.pinv import update_from_jacobians
from ilctool.core.learning.supervised import LawSettings, supervised_update
from ilctool.core.types import Corrections, FourierFit
from tests.core.conftest import random_model


def test_threshold_is_the_chi2_quantile():
    assert chi2_threshold(9, 1e-3) == pytest.approx(27.877, abs=1e-3)


def test_consistent_innovations_rarely_alarm():
    """Innovations drawn from S itself: the alarm rate is alpha."""
    rng = np.random.default_rng(1)
    S = [np.diag([1e-4, 4e-4, 1e-4]), np.diag(np.full(6, 2e-4))]
    L = [np.linalg.cholesky(s) for s in S]
    alarms = 0
    n = 4000
    for _ in range(n):
        pred = [rng.normal(size=3), rng.normal(size=6)]
        meas = [p + l @ rng.normal(size=p.size) for p, l in zip(pred, L, strict=True)]
        alarms += assess(meas, pred, S, alpha=0.01).inconsistent
    assert alarms / n == pytest.approx(0.01, abs=0.006)


def test_verdicts():
    S = [np.eye(2) * 1e-6]
    grown = assess([np.array([0.1, 0.0])], [np.array([0.01, 0.0])], S, before=0.05)
    assert grown.verdict == "diverged" and grown.diverged
    assert grown.statistic == pytest.approx(0.09**2 / 1e-6)
    assert grown.worst_z == pytest.approx(90.0)
    assert "grew" in grown.message(3)
    slower = assess([np.array([0.04, 0.0])], [np.array([0.01, 0.0])], S, before=0.05)
    assert slower.verdict == "inconsistent" and not slower.diverged
    assert slower.message(2) is None  # shrinking, only more slowly: recorded, not reported
    ok = assess([np.array([0.0105, 0.0])], [np.array([0.01, 0.0])], S)
    assert ok.verdict == "ok" and ok.message(1) is None
    first = assess([np.array([0.1, 0.0])], None, None)
    assert first.verdict == "unchecked" and first.statistic is None
    assert chi2.sf(grown.statistic, grown.dof) < 1e-3


def _corr(value, it=1):
    return Corrections(iteration=it, order=0, omega=2.0, inputs=("x",), r0=[value],
                       r=np.zeros((0, 1)), s=np.zeros((0, 1)))


def _cand(value, norm, it):
    return Candidate(_corr(value, it), norm, [np.zeros(1)], [np.eye(1)], {"file": f"c{it}"})


def test_rollback_goes_to_the_best_measured_and_not_twice():
    diverged = assess([np.array([1.0])], [np.array([0.0])], [np.eye(1) * 1e-4], before=0.1)
    history = [_cand(0.0, 1.0, 0), _cand(0.5, 0.1, 1), _cand(0.8, 0.3, 2)]
    current = _cand(1.2, 0.9, 3)
    best = choose_rollback(diverged, current, history, flown_was_rollback=False,
                           on_divergence="rollback")
    assert best is history[1]
    assert choose_rollback(diverged, current, history, flown_was_rollback=False,
                           on_divergence="warn") is None
    assert choose_rollback(diverged, current, history, flown_was_rollback=True,
                           on_divergence="rollback") is None
    # a re-flight of the same corrections replaces their earlier measurement
    refl = [*history, _cand(0.5, 0.95, 4)]
    assert choose_rollback(diverged, current, refl, flown_was_rollback=False,
                           on_divergence="rollback").corrections.r0[0] == 0.8
    ok = assess([np.array([1.0])], [np.array([1.0])], [np.eye(1)])
    assert choose_rollback(ok, current, history, flown_was_rollback=False,
                           on_divergence="rollback") is None


def _model_fit(rng, model, order, scale=0.05, se=1e-3):
    p = model.n_outputs
    return FourierFit(order=order, omega=model.omega, outputs=model.outputs,
                      a0=rng.normal(size=p) * scale, a=rng.normal(size=(order, p)) * scale,
                      b=rng.normal(size=(order, p)) * scale, a0_se=np.full(p, se),
                      a_se=np.full((order, p), se), b_se=np.full((order, p), se))


def _linear_flight(rng, Js, d, corr, se):
    """The error the linear plant J c + d leaves, measured with noise of standard error se."""
    e = [d[k] + Js[k] @ corr.harmonic_vector(k) for k in range(len(Js))]
    e = [v + se * rng.normal(size=v.size) for v in e]
    p = e[0].size
    N = len(Js) - 1
    return FourierFit(order=N, omega=corr.omega, outputs=tuple(f"y{i}" for i in range(p)),
                      a0=e[0], a=[v[:p] for v in e[1:]], b=[v[p:] for v in e[1:]],
                      a0_se=np.full(p, se), a_se=np.full((N, p), se),
                      b_se=np.full((N, p), se))


def test_first_kalman_step_is_the_gamma_one_step():
    rng = np.random.default_rng(5)
    model = random_model(rng, n=4, m=2, p=2)
    Js = harmonic_matrices(model, 2)
    fit = _model_fit(rng, model, 2)
    kal = supervised_update(fit, Js, inputs=model.inputs, omega=model.omega,
                            settings=LawSettings(law="kalman"))
    ref = update_from_jacobians(fit, Js, inputs=model.inputs, omega=model.omega, gamma=1.0)
    np.testing.assert_allclose(kal.corrections.r0, ref.corrections.r0)
    np.testing.assert_allclose(kal.corrections.r, ref.corrections.r)
    assert kal.assessment.verdict == "unchecked" and kal.action == "step"
    assert kal.corrections.filter is not None
    assert len(kal.corrections.filter.covariance) == 3


def test_kalman_law_averages_noise_and_follows_a_change():
    """Linear plant with a known J: the Kalman law ends closer to the truth than gamma = 1, and
    a jump of the disturbance is flagged and followed at once."""
    rng = np.random.default_rng(11)
    J = [np.array([[1.0, 0.3], [0.2, 0.8]])]
    se = 0.01
    res = {}
    for law in ("fixed", "kalman"):
        d = [np.array([0.3, -0.2])]
        prev, errs, verdicts = None, [], []
        for i in range(30):
            if i == 15:
                d = [np.array([0.5, 0.1])]
            corr = prev if prev is not None else Corrections.zero(0, 1.0, ("x", "y"))
            true = d[0] + J[0] @ corr.r0
            errs.append(float(np.linalg.norm(true)))
            fit = _linear_flight(rng, J, d, corr, se)
            out = supervised_update(fit, J, inputs=("x", "y"), omega=1.0, previous=prev,
                                    settings=LawSettings(law=law, gamma=1.0))
            verdicts.append(out.assessment.verdict)
            prev = out.corrections
        res[law] = (np.array(errs), verdicts)
    fixed, kal = res["fixed"][0], res["kalman"][0]
    assert kal[3:15].mean() < 0.6 * fixed[3:15].mean()
    assert res["kalman"][1][15] == "diverged"
    assert kal[17] < 3 * se
    assert sum(v != "ok" for v in res["kalman"][1][1:15]) <= 1


def test_noise_is_pooled_over_the_flights_so_the_gain_is_the_running_mean():
    """Standard errors of 3 circles scatter by their 2-dof law around the true se; the update
    pools them over the chain (record ``noise``), so with an exact model and no process noise
    or model uncertainty the gain is the running mean's 1/(i+1), not each flight's se."""
    rng = np.random.default_rng(4)
    J = [np.array([[1.0]])]
    se, d = 0.01, [np.array([0.2])]
    prev, fitted, steps = None, [], 0
    for i in range(12):
        corr = prev if prev is not None else Corrections.zero(0, 1.0, ("x",))
        fit = _linear_flight(rng, J, d, corr, se)
        se_hat = se * np.sqrt(rng.chisquare(2) / 2)  # what 3 circles estimate
        fit = FourierFit(order=0, omega=1.0, outputs=fit.outputs, a0=fit.a0, a=fit.a, b=fit.b,
                         a0_se=[se_hat], a_se=fit.a_se, b_se=fit.b_se)
        fitted.append(se_hat**2)
        out = supervised_update(fit, J, inputs=("x",), omega=1.0, previous=prev,
                                # the monitor judges by each flight's own se
                                settings=LawSettings(law="kalman", gamma=1.0, process_noise=0.0,
                                                     model_uncertainty=0.0, alpha=1e-12))
        noise = out.corrections.monitor["noise"]
        assert noise["flights"] == i + 1
        np.testing.assert_allclose(noise["covariance"][0], [[np.mean(fitted)]], rtol=1e-9)
        # the prior is re-expressed for the refined pooled R: exactly 1/(i+1)
        if i >= 1:
            np.testing.assert_allclose(out.estimates[0].gain, [[1 / (i + 1)]], rtol=1e-9)
            steps += 1
        prev = out.corrections
    assert steps == 11


def test_wrong_model_is_rolled_back_to_the_best():
    """J of the model 2.5 times too small: gamma = 1 overshoots to -1.5 e. The monitor catches
    it, the rollback writes the best corrections and halves the step, which then converges."""
    rng = np.random.default_rng(2)
    J_true = [np.array([[1.0]])]
    J_model = [np.array([[0.4]])]
    d = [np.array([0.2])]
    prev, history, errs, actions = None, [], [], []
    for _ in range(8):
        corr = prev if prev is not None else Corrections.zero(0, 1.0, ("x",))
        errs.append(abs(float(d[0][0] + J_true[0][0, 0] * corr.r0[0])))
        fit = _linear_flight(rng, J_true, d, corr, 1e-3)
        out = supervised_update(fit, J_model, inputs=("x",), omega=1.0, previous=prev,
                                history=history,
                                settings=LawSettings(law="kalman", on_divergence="rollback"))
        history.append(Candidate(corr, out.assessment.measured_norm,
                                 [e.estimate for e in out.estimates],
                                 [e.covariance for e in out.estimates], {}))
        actions.append(out.action)
        prev = out.corrections
    assert actions[1] == "rollback"
    assert prev.filter.step_scale == 0.5
    assert errs[2] == pytest.approx(errs[0], abs=5e-3)     # the best (zero) re-flown
    assert max(errs[2:]) <= errs[0] + 5e-3
    assert errs[-1] < 0.01


def test_monitor_record_describes_the_flown_corrections():
    rng = np.random.default_rng(4)
    J = [np.array([[1.0, 0.0], [0.0, 2.0]])]
    fit = _linear_flight(rng, J, [np.array([0.1, 0.2])], Corrections.zero(0, 1.0, ("x", "y")),
                         1e-3)
    out = supervised_update(fit, J, inputs=("x", "y"), omega=1.0,
                            settings=LawSettings(law="kalman"))
    cand = candidate_from_record(Corrections.zero(0, 1.0, ("x", "y")), out.corrections.monitor,
                                 {"file": "c0.json"})
    assert cand is not None
    np.testing.assert_allclose(cand.estimate[0], fit.a0)
    assert cand.measured_norm == pytest.approx(np.linalg.norm(fit.a0))
    assert candidate_from_record(Corrections.zero(0, 1.0, ("x", "y")), {}, {}) is None


def test_records_that_do_not_fit_are_not_candidates():
    """A monitor record with a covariance of the wrong shape, or history of another run
    (other inputs), is ignored rather than rolled back to."""
    zero = Corrections.zero(0, 1.0, ("x", "y"))
    bad = {"estimate": {"outputs": ["u", "v"], "a0": [0.1, 0.2], "a": [], "b": []},
           "estimate_covariance": [[[1.0]]], "measured_norm": 0.2}
    assert candidate_from_record(zero, bad, {}) is None
    other = Candidate(Corrections.zero(0, 1.0, ("p", "q")), 0.0, [np.zeros(2)], [np.eye(2)], {})
    J = [np.eye(2)]
    first = supervised_update(_linear_flight(np.random.default_rng(0), J, [np.array([0.1, 0.1])],
                                             zero, 1e-3), J, inputs=("x", "y"), omega=1.0)
    grown = _linear_flight(np.random.default_rng(1), J, [np.array([1.0, 1.0])],
                           first.corrections, 1e-3)
    out = supervised_update(grown, J, inputs=("x", "y"), omega=1.0, previous=first.corrections,
                            history=[other], settings=LawSettings(on_divergence="rollback"))
    assert out.assessment.diverged and out.action == "step"


def test_kalman_law_learns_a_model_that_is_off():
    """Order 1, the model 40 % too large (and its harmonic response turned by 20 degrees): the
    error contracts by about 0.4 per iteration with the model as given; learning J from the
    flights contracts faster, the learned J_1 approaches the plant's, and the state travels in
    the corrections' filter."""
    import json
    import tempfile
    from pathlib import Path

    from ilctool.core.learning.kalman import corrected_jacobian, jacobian_basis
    from ilctool.core.types import complex_to_harmonic, harmonic_to_complex
    from ilctool.io.files import corrections_to_dict, read_corrections

    G = np.array([[1.0 + 0.5j, 0.2], [0.1j, 0.8 - 0.3j]])
    J_true = [np.array([[1.0, 0.2], [0.1, 0.9]]), complex_to_harmonic(G)]
    J_model = [1.4 * J_true[0], complex_to_harmonic(1.4 * np.exp(0.35j) * G)]
    d = [np.array([0.1, -0.2]), np.array([0.3, -0.1, 0.2, 0.15])]
    res = {}
    for learn in (False, True):
        rng = np.random.default_rng(8)
        prev, errs = None, []
        for _ in range(6):
            corr = prev if prev is not None else Corrections.zero(1, 1.0, ("x", "y"))
            errs.append(float(np.linalg.norm(np.concatenate(
                [d[k] + J_true[k] @ corr.harmonic_vector(k) for k in range(2)]))))
            fit = _linear_flight(rng, J_true, d, corr, 1e-3)
            out = supervised_update(fit, J_model, inputs=("x", "y"), omega=1.0, previous=prev,
                                    settings=LawSettings(law="kalman", learn_model=learn))
            prev = out.corrections
        res[learn] = (errs, prev)
    assert res[True][0][0] == res[False][0][0]
    assert res[True][0][1] == pytest.approx(res[False][0][1], rel=1e-12)  # gamma 1's first step
    # measured: 0.045, 0.011, 0.0039 m against 0.070, 0.028, 0.011 m with the model as given
    assert all(a < 0.7 * b for a, b in zip(res[True][0][2:5], res[False][0][2:5], strict=True))
    assert res[True][0][4] < 0.5 * res[False][0][4]
    filt = res[True][1].filter
    assert res[False][1].filter.parameters is None
    assert [t.size for t in filt.parameters] == [4, 8]
    J1 = corrected_jacobian(J_model[1], jacobian_basis(J_model[1], 1), filt.parameters[1])
    assert (np.linalg.norm(harmonic_to_complex(J1) - G)
            < 0.5 * np.linalg.norm(harmonic_to_complex(J_model[1]) - G))
    # a corrections file keeps the state
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "c.json"
        path.write_text(json.dumps(corrections_to_dict(res[True][1])))
        back = read_corrections(path).filter
    for a, b in zip(back.joint_covariance, filt.joint_covariance, strict=True):
        np.testing.assert_array_equal(a, b)


def test_a_new_model_restarts_the_learned_correction():
    """The learned correction of J belongs to the model it was learned for (its digest is in
    the monitor record): an update with another model (a newly identified one) starts it from
    zero, exactly as from corrections whose filter carries none, and says so; the same model
    keeps it."""
    from dataclasses import replace

    from ilctool.core.learning.kalman import model_digest
    from ilctool.core.types import FilterState, complex_to_harmonic

    G = np.array([[1.0 + 0.5j, 0.2], [0.1j, 0.8 - 0.3j]])
    J_true = [np.array([[1.0, 0.2], [0.1, 0.9]]), complex_to_harmonic(G)]
    J_a = [1.4 * J_true[0], complex_to_harmonic(1.4 * np.exp(0.35j) * G)]
    J_b = [1.1 * J_true[0], complex_to_harmonic(1.1 * np.exp(0.1j) * G)]
    d = [np.array([0.1, -0.2]), np.array([0.3, -0.1, 0.2, 0.15])]
    rng = np.random.default_rng(3)
    prev = None
    for _ in range(3):
        corr = prev if prev is not None else Corrections.zero(1, 1.0, ("x", "y"))
        fit = _linear_flight(rng, J_true, d, corr, 1e-3)
        prev = supervised_update(fit, J_a, inputs=("x", "y"), omega=1.0, previous=prev,
                                 settings=LawSettings(law="kalman")).corrections
    assert prev.monitor["model_digest"] == model_digest(J_a)
    assert max(float(np.max(np.abs(t))) for t in prev.filter.parameters) > 0.0
    fit = _linear_flight(rng, J_true, d, prev, 1e-3)
    same = supervised_update(fit, J_a, inputs=("x", "y"), omega=1.0, previous=prev,
                             settings=LawSettings(law="kalman"))
    assert "model_changed" not in same.corrections.monitor and same.note() is None
    switched = supervised_update(fit, J_b, inputs=("x", "y"), omega=1.0, previous=prev,
                                 settings=LawSettings(law="kalman"))
    assert switched.corrections.monitor["model_changed"] is True
    assert "starts again from zero" in switched.note()
    f = prev.filter
    forgotten = replace(prev, filter=FilterState(covariance=f.covariance,
                                                 process_noise=f.process_noise,
                                                 step_scale=f.step_scale))
    fresh = supervised_update(fit, J_b, inputs=("x", "y"), omega=1.0, previous=forgotten,
                              settings=LawSettings(law="kalman"))
    for name in ("r0", "r", "s"):
        np.testing.assert_array_equal(getattr(switched.corrections, name),
                                      getattr(fresh.corrections, name))
    for a, b in zip(switched.corrections.filter.parameters, fresh.corrections.filter.parameters,
                    strict=True):
        np.testing.assert_array_equal(a, b)


def test_model_digest_is_the_model_not_its_rounding():
    from ilctool.core.learning.kalman import model_digest
    from ilctool.core.types import complex_to_harmonic, harmonic_to_complex

    rng = np.random.default_rng(11)
    Js = [rng.normal(size=(3, 4)), rng.normal(size=(6, 8))]
    assert model_digest(Js) == model_digest([J * (1.0 + 1e-14) for J in Js])
    assert model_digest(Js) == model_digest([J.tolist() for J in Js])
    turned = [Js[0], complex_to_harmonic(harmonic_to_complex(Js[1]) * np.exp(0.01j))]
    assert model_digest(Js) != model_digest(turned)          # same singular values, other J
    assert model_digest(Js) != model_digest([Js[0], 1.001 * Js[1]])
    assert model_digest(Js) != model_digest(Js[:1])
    assert model_digest([np.zeros((2, 2))]) != model_digest([np.zeros((2, 3))])
