"""Identification of J_k from correction experiments, refinement, robust convergence."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ilctool.core.harmonic import harmonic_matrices
from ilctool.core.identification.estimation import (
    Experiment,
    coefficient_names,
    correction_vector,
    estimate_jacobians,
    prediction_nrmse,
)
from ilctool.core.identification.excitation import excitation_design
from ilctool.core.identification.refinement import broyden_update, refine_jacobians, rls_update
from ilctool.core.learning.convergence import (
    convergence_radii,
    full_convergence_radius,
    iteration_matrix,
    iterations_to_reduce,
    relative_difference,
    spectral_radius,
)
from ilctool.core.learning.pinv import update_from_jacobians
from ilctool.core.types import Corrections, FourierFit, complex_to_harmonic
from ilctool.errors import IdentificationError
from tests.core.conftest import random_model


class LinearLoop:
    """A loop whose steady error is exactly ``e = d + F c`` (F: full maneuver Jacobian)."""

    def __init__(self, full: np.ndarray, d: np.ndarray, p: int, m: int, order: int,
                 omega: float, outputs, inputs) -> None:
        self.full, self.d, self.p, self.m, self.order = full, d, p, m, order
        self.omega, self.outputs, self.inputs = omega, tuple(outputs), tuple(inputs)

    @classmethod
    def from_model(cls, model, order: int, rng: np.random.Generator) -> LinearLoop:
        Js = harmonic_matrices(model, order)
        p, m = model.n_outputs, model.n_inputs
        full = np.zeros((p * (2 * order + 1), m * (2 * order + 1)))
        r = c = 0
        for J in Js:
            full[r:r + J.shape[0], c:c + J.shape[1]] = J
            r, c = r + J.shape[0], c + J.shape[1]
        d = rng.normal(size=full.shape[0])
        return cls(full, d, p, m, order, model.omega, model.outputs, model.inputs)

    def fly(self, corr: Corrections, rng: np.random.Generator, sigma: float = 0.0
            ) -> FourierFit:
        c = np.concatenate([correction_vector(corr, k) for k in range(self.order + 1)])
        e = self.d + self.full @ c + sigma * rng.normal(size=self.d.size)
        p, N = self.p, self.order
        a0 = e[:p]
        a = np.array([e[p + 2 * p * (k - 1): p + 2 * p * (k - 1) + p] for k in range(1, N + 1)])
        b = np.array([e[2 * p * k: 2 * p * k + p] for k in range(1, N + 1)])
        se = np.full(p, sigma)
        return FourierFit(order=N, omega=self.omega, outputs=self.outputs, a0=a0,
                          a=a.reshape(N, p), b=b.reshape(N, p), a0_se=se,
                          a_se=np.tile(se, (N, 1)), b_se=np.tile(se, (N, 1)))

    def experiments(self, corrs, rng, sigma=0.0):
        return [Experiment(c, self.fly(c, rng, sigma), f"e{i}") for i, c in enumerate(corrs)]


@pytest.fixture
def loop():
    rng = np.random.default_rng(3)
    model = random_model(rng, 5, 2, 3, omega=2.5)
    return model, LinearLoop.from_model(model, 2, rng)


# ------------------------------------------------------------------------------ estimation
@pytest.mark.parametrize("design", ["separate", "combined"])
@pytest.mark.parametrize("structured", [False, True])
def test_noise_free_experiments_recover_the_model_exactly(loop, design, structured):
    model, lin = loop
    corrs = excitation_design(2, model.inputs, [0.7, 1.3], model.omega, design=design)
    est = estimate_jacobians(lin.experiments(corrs, np.random.default_rng(0)),
                             structured=structured)
    for J_est, J_true in zip(est.jacobians(), harmonic_matrices(model, 2), strict=True):
        np.testing.assert_allclose(J_est, J_true, atol=1e-10)
    np.testing.assert_allclose(np.concatenate([h.offset for h in est.harmonics]), lin.d,
                               atol=1e-10)
    hm = est.to_model()
    assert hm.order == 2 and hm.method == "correction-experiments"
    np.testing.assert_allclose(hm.J0, est.harmonics[0].J)


def test_against_python_control_steady_state_of_a_simulated_loop():
    """Fly a random LTI loop with python-control, fit its steady error, identify J_1."""
    import control

    from ilctool.core.fourier import fit_series

    rng = np.random.default_rng(11)
    model = random_model(rng, 4, 2, 2, omega=3.0, margin=1.5)
    sys = control.ss(model.A_cl, model.B, model.C, 0)
    W = model.omega
    period = 2 * np.pi / W
    t = np.arange(0, 12 * period, period / 200)
    exps = []
    for corr in excitation_design(1, model.inputs, 0.5, W):
        u = corr.evaluate(W * t).T
        resp = control.forced_response(sys, T=t, U=u)
        keep = t >= 8 * period - 1e-9                          # transient gone (margin 1.5/s)
        th = W * t[keep]
        coef = fit_series(th, resp.outputs.T[keep], 1,
                          groups=np.floor(t[keep] / period + 1e-9).astype(int))
        fit = FourierFit(order=1, omega=W, outputs=model.outputs, a0=coef.a0, a=coef.a,
                         b=coef.b, a0_se=coef.a0_se, a_se=coef.a_se, b_se=coef.b_se)
        exps.append(Experiment(corr, fit))
    est = estimate_jacobians(exps)
    G = control.evalfr(sys, 1j * W)
    np.testing.assert_allclose(est.harmonics[1].J, complex_to_harmonic(G), atol=2e-4)
    np.testing.assert_allclose(est.harmonics[0].J, control.dcgain(sys), atol=2e-4)


def test_standard_errors_are_calibrated(loop):
    """Over many noisy replications the errors / SE have unit RMS."""
    model, lin = loop
    rng = np.random.default_rng(7)
    corrs = excitation_design(2, model.inputs, 1.0, model.omega) * 3
    z = []
    for _ in range(30):
        est = estimate_jacobians(lin.experiments(corrs, rng, sigma=0.02))
        for h, J in zip(est.harmonics, harmonic_matrices(model, 2), strict=True):
            z.append(((h.J - J) / h.J_se).ravel())
            assert h.se_source in ("fits", "fits+residuals")
            assert h.chi2_dof is not None and 0.2 < h.chi2_dof < 3
    rms = float(np.sqrt(np.mean(np.concatenate(z) ** 2)))
    assert 0.8 < rms < 1.2


def test_structured_estimate_has_smaller_errors(loop):
    model, lin = loop
    rng = np.random.default_rng(9)
    corrs = excitation_design(2, model.inputs, 1.0, model.omega) * 2
    err_g, err_s = [], []
    for _ in range(20):
        exps = lin.experiments(corrs, rng, sigma=0.05)
        J1 = harmonic_matrices(model, 1)[1]
        err_g.append(relative_difference(estimate_jacobians(exps).harmonics[1].J, J1))
        err_s.append(relative_difference(
            estimate_jacobians(exps, structured=True).harmonics[1].J, J1))
    assert np.mean(err_s) < np.mean(err_g)


def test_cross_harmonic_coupling_is_identified_and_otherwise_biases(loop):
    model, lin = loop
    rng = np.random.default_rng(4)
    coupled = lin.full.copy()
    coupling = 0.5 * rng.normal(size=coupled.shape)
    blocks = np.zeros_like(coupled, dtype=bool)
    r = c = 0
    for k in range(3):
        h, w = (3, 2) if k == 0 else (6, 4)
        blocks[r:r + h, c:c + w] = True
        r, c = r + h, c + w
    coupled[~blocks] += coupling[~blocks]
    lin2 = LinearLoop(coupled, lin.d, 3, 2, 2, lin.omega, lin.outputs, lin.inputs)
    exps = lin2.experiments(excitation_design(2, model.inputs, 1.0, model.omega), rng)
    est = estimate_jacobians(exps, cross_harmonics=True)
    np.testing.assert_allclose(est.full, coupled, atol=1e-10)
    for J_est, J_true in zip(est.jacobians(), harmonic_matrices(model, 2), strict=True):
        np.testing.assert_allclose(J_est, J_true, atol=1e-10)
    assert all(h.cross_coupling > 0.1 for h in est.harmonics)
    # the combined design perturbs all harmonics at once: without the cross terms J_k is biased
    comb = lin2.experiments(excitation_design(2, model.inputs, 1.0, model.omega,
                                              design="combined"), rng)
    biased = estimate_jacobians(comb)
    assert relative_difference(biased.harmonics[1].J, harmonic_matrices(model, 1)[1]) > 0.05
    with pytest.raises(IdentificationError, match="all harmonics jointly.*need at least 11"):
        estimate_jacobians(comb, cross_harmonics=True)
    with pytest.raises(IdentificationError, match="cannot be combined"):
        estimate_jacobians(exps, cross_harmonics=True, structured=True)


def test_no_effect_channels_get_zero_columns_and_need_no_excitation(loop):
    model, lin = loop
    rng = np.random.default_rng(2)
    corrs = excitation_design(1, model.inputs, [1.0, 0.0], model.omega)
    assert len(corrs) == 1 + 3                           # baseline + r0, r_1, s_1 of v0
    with pytest.raises(IdentificationError, match="harmonic 0: 2 distinct"):
        estimate_jacobians(lin.experiments(corrs, rng), order=1)
    varied = [Corrections(iteration=i, order=0, omega=model.omega, inputs=model.inputs,
                          r0=[float(i), 0.0], r=np.zeros((0, 2)), s=np.zeros((0, 2)))
              for i in range(4)]
    with pytest.raises(IdentificationError, match="rank 1 of 2.*never varied: r0\\[v1\\]"):
        estimate_jacobians(lin.experiments(varied, rng), order=0)
    est = estimate_jacobians(lin.experiments(corrs, rng), 1, no_effect=["v1"])
    J0, J1 = est.jacobians()
    assert J0.shape == (3, 2) and J1.shape == (6, 4)
    np.testing.assert_array_equal(J0[:, 1], 0.0)
    np.testing.assert_array_equal(J1[:, [1, 3]], 0.0)
    Jt = harmonic_matrices(model, 1)
    np.testing.assert_allclose(J1[:, [0, 2]], Jt[1][:, [0, 2]], atol=1e-10)
    assert est.inputs == model.inputs and est.no_effect == ("v1",)
    with pytest.raises(IdentificationError, match="not among"):
        estimate_jacobians(lin.experiments(corrs, rng), 1, no_effect=["nope"])


# ------------------------------------------------------------------------- degenerate data
def test_too_few_distinct_experiments_is_a_clear_error(loop):
    model, lin = loop
    rng = np.random.default_rng(0)
    corrs = excitation_design(1, model.inputs, 1.0, model.omega)[:4]
    exps = lin.experiments(corrs + corrs, rng)                # duplicates are not distinct
    with pytest.raises(IdentificationError, match=r"harmonic 1: 2 distinct experiment\(s\) "
                                                  r"\(of 8\), need at least 5"):
        estimate_jacobians(exps)
    with pytest.raises(IdentificationError, match="no experiments"):
        estimate_jacobians([])


def test_collinear_excitation_names_the_rank_and_the_coefficients(loop):
    model, lin = loop
    rng = np.random.default_rng(0)
    W = model.omega
    base = Corrections.zero(1, W, model.inputs)
    corrs = [base]
    # every experiment moves s_1[v0] and r_1[v1] together: one direction for two coefficients
    for a in (1.0, 2.0, -1.0, 0.5, 3.0, -2.0):
        corrs.append(Corrections(iteration=1, order=1, omega=W, inputs=model.inputs,
                                 r0=rng.normal(size=2), r=[[rng.normal(), a]],
                                 s=[[a, rng.normal()]]))
    exps = lin.experiments(corrs, rng)
    with pytest.raises(IdentificationError) as info:
        estimate_jacobians(exps)
    text = str(info.value)
    assert "harmonic 1: collinear excitation" in text and "only 3 of the 4" in text
    assert "s_1[v0]" in text and "r_1[v1]" in text


def test_mismatched_experiments_are_refused(loop):
    model, lin = loop
    rng = np.random.default_rng(0)
    corrs = excitation_design(1, model.inputs, 1.0, model.omega)
    exps = lin.experiments(corrs, rng)
    other = Corrections.zero(1, model.omega, ("x", "y"))
    with pytest.raises(IdentificationError, match="inputs"):
        estimate_jacobians(exps + [Experiment(other, exps[0].fit, "odd")])
    fast = FourierFit(order=1, omega=2 * model.omega, outputs=model.outputs,
                      a0=np.zeros(3), a=np.zeros((1, 3)), b=np.zeros((1, 3)),
                      a0_se=np.zeros(3), a_se=np.zeros((1, 3)), b_se=np.zeros((1, 3)))
    with pytest.raises(IdentificationError, match="circle rate"):
        estimate_jacobians(exps + [Experiment(corrs[0], fast, "fast")])
    with pytest.raises(IdentificationError, match="order 3 requested"):
        estimate_jacobians(exps, order=3)


# ---------------------------------------------------------------------------- design
def test_excitation_design_sets():
    inputs = ("a", "b", "c")
    sep = excitation_design(2, inputs, {"a": 1.0, "b": 2.0, "c": 3.0}, 4.0)
    assert len(sep) == 1 + 3 * 5
    assert not any(np.any(v) for v in (sep[0].r0, sep[0].r, sep[0].s))
    for corr in sep[1:]:
        vec = np.concatenate([correction_vector(corr, k) for k in range(3)])
        assert np.count_nonzero(vec) == 1
        assert len(corr.provenance["excitation"]["perturbed"]) == 1
    comb = excitation_design(2, inputs, 1.0, 4.0, design="combined")
    assert len(comb) == 1 + 2 * 3
    base = Corrections(iteration=4, order=1, omega=4.0, inputs=inputs, r0=[1, 2, 3],
                       r=[[0, 0, 1]], s=[[1, 0, 0]])
    shifted = excitation_design(1, inputs, 0.5, 4.0, base=base)
    np.testing.assert_allclose(shifted[0].r0, base.r0)
    np.testing.assert_allclose(shifted[1].r0, [1.5, 2, 3])
    assert [c.iteration for c in shifted] == list(range(len(shifted)))
    for bad in (-1.0, 0.0, [1.0, 2.0], {"a": 1.0}):
        with pytest.raises(IdentificationError):
            excitation_design(1, inputs, bad, 4.0)
    with pytest.raises(IdentificationError, match="design"):
        excitation_design(1, inputs, 1.0, 4.0, design="random")
    assert coefficient_names(1, ("a",)) == ["s_1[a]", "r_1[a]"]


# ----------------------------------------------------------------------------- refinement
@settings(max_examples=40, deadline=None)
@given(st.integers(min_value=0, max_value=2**31 - 1))
def test_broyden_is_the_smallest_secant_change(seed):
    rng = np.random.default_rng(seed)
    J = rng.normal(size=(4, 3))
    dc, de = rng.normal(size=3), rng.normal(size=4)
    w = rng.uniform(0.5, 2.0, size=3)
    Jn = broyden_update(J, dc, de, weights=w)
    np.testing.assert_allclose(Jn @ dc, de, atol=1e-9)
    # any other secant matrix J + D with D dc = de - J dc is at least as far (W^-1/2 norm)
    other = Jn + np.outer(rng.normal(size=4), _orth(rng.normal(size=3), dc))
    np.testing.assert_allclose(other @ dc, de, atol=1e-8)
    dist = lambda X: np.linalg.norm((X - J) / np.sqrt(w))  # noqa: E731
    assert dist(Jn) <= dist(other) + 1e-12
    np.testing.assert_array_equal(broyden_update(J, np.zeros(3), de), J)


def _orth(v: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``v`` minus its component along ``u``."""
    return v - (v @ u) / (u @ u) * u


def test_rls_converges_to_least_squares_and_keeps_unexcited_directions():
    rng = np.random.default_rng(1)
    J_true = rng.normal(size=(4, 3))
    J0 = J_true + rng.normal(size=(4, 3))
    J, P = J0.copy(), 1e6 * np.eye(3)
    for _ in range(40):
        dc = rng.normal(size=3)
        J, P = rls_update(J, P, dc, J_true @ dc + 1e-6 * rng.normal(size=4), noise_var=1e-6)
    np.testing.assert_allclose(J, J_true, atol=1e-5)
    # a single pair along e_0 with a diagonal prior changes only column 0
    J, P = rls_update(J0, np.eye(3), np.array([1.0, 0, 0]), J_true[:, 0], noise_var=1e-9)
    np.testing.assert_allclose(J[:, 1:], J0[:, 1:])
    np.testing.assert_allclose(J[:, 0], J_true[:, 0], atol=1e-6)
    with pytest.raises(IdentificationError, match="forgetting"):
        rls_update(J0, P, np.ones(3), np.ones(4), forgetting=1.5)


def test_refinement_from_a_learning_history_improves_a_wrong_model(loop):
    model, lin = loop
    rng = np.random.default_rng(5)
    true = harmonic_matrices(model, 1)
    lin1 = LinearLoop(lin.full[:9, :6], lin.d[:9], 3, 2, 1, lin.omega, lin.outputs, lin.inputs)
    wrong = [J * 1.6 + 0.3 * rng.normal(size=J.shape) for J in true]
    history, corr = [], Corrections.zero(1, model.omega, model.inputs)
    for _ in range(8):
        fit = lin1.fly(corr, rng, 1e-4)
        history.append(Experiment(corr, fit))
        corr = update_from_jacobians(fit, wrong, inputs=model.inputs, omega=model.omega,
                                     previous=corr, gamma=0.5).corrections
    for method in ("rls", "broyden"):
        ref = refine_jacobians(wrong, history, method=method)
        for k in range(2):
            assert relative_difference(ref.jacobians[k], true[k]) < \
                relative_difference(wrong[k], true[k])
        assert ref.pairs_used == (7, 7)
        assert (ref.jacobians_se is not None) == (method == "rls")
    with pytest.raises(IdentificationError, match="at least 2"):
        refine_jacobians(wrong, history[:1])
    with pytest.raises(IdentificationError, match="refinement method"):
        refine_jacobians(wrong, history, method="magic")


# ------------------------------------------------------------------- robust convergence
def test_radius_of_an_exact_model_is_one_minus_gamma_and_tall_j_keeps_one():
    rng = np.random.default_rng(0)
    J = rng.normal(size=(4, 6))
    assert spectral_radius(iteration_matrix(J, J, 0.3)) == pytest.approx(0.7)
    tall = rng.normal(size=(6, 4))
    assert spectral_radius(iteration_matrix(tall, tall, 0.3)) == pytest.approx(1.0)
    assert convergence_radii([J, J], [J, 2 * J], 0.5) == pytest.approx([0.5, 0.75])
    assert iterations_to_reduce(0.5) == pytest.approx(np.log(10) / np.log(2))
    assert iterations_to_reduce(1.0) == np.inf
    with pytest.raises(IdentificationError, match="shape"):
        iteration_matrix(J, tall, 0.3)


@pytest.mark.parametrize("scale", [0.2, 0.9])
def test_radius_predicts_the_learning_iteration(scale):
    """The error of a linear loop learned with a wrong model shrinks (or grows) like rho."""
    rng = np.random.default_rng(8)
    model = random_model(rng, 5, 3, 2, omega=2.0)          # wide J_k: the error can vanish
    lin = LinearLoop.from_model(model, 1, rng)
    true = harmonic_matrices(model, 1)
    wrong = [J @ (np.eye(J.shape[1]) + scale * rng.normal(size=(J.shape[1],) * 2))
             for J in true]
    gamma = 0.5
    rho = full_convergence_radius(lin.full, wrong, gamma)
    assert rho == pytest.approx(max(convergence_radii(true, wrong, gamma)))
    assert (rho < 1) == (scale < 0.5)
    corr = Corrections.zero(1, model.omega, model.inputs)
    norms = []
    for _ in range(80):
        fit = lin.fly(corr, rng)
        norms.append(np.linalg.norm(np.r_[fit.a0, fit.a.ravel(), fit.b.ravel()]))
        corr = update_from_jacobians(fit, wrong, inputs=model.inputs, omega=model.omega,
                                     previous=corr, gamma=gamma).corrections
    assert (norms[-1] / norms[-21]) ** (1 / 20) == pytest.approx(rho, rel=0.05)


def test_prediction_nrmse(loop):
    model, lin = loop
    exps = lin.experiments(excitation_design(1, model.inputs, 1.0, model.omega),
                           np.random.default_rng(0))
    Js = harmonic_matrices(model, 1)
    assert prediction_nrmse(Js, exps) == pytest.approx([0.0, 0.0], abs=1e-9)
    assert prediction_nrmse([0 * J for J in Js], exps) == pytest.approx([1.0, 1.0])
    same = [exps[0], exps[0]]
    assert prediction_nrmse(Js, same) == [None, None]


@settings(max_examples=30, deadline=None)
@given(st.integers(min_value=0, max_value=2**31 - 1), st.integers(1, 3), st.integers(1, 3),
       st.integers(0, 2))
def test_random_designs_recover_random_jacobians(seed, p, m, order):
    """Any well-conditioned random set of >= q + 1 experiments determines J_k exactly."""
    rng = np.random.default_rng(seed)
    model = random_model(rng, 4, m, p, omega=1.7)
    lin = LinearLoop.from_model(model, order, rng)
    n = 2 * m + 3
    corrs = [Corrections(iteration=i, order=order, omega=model.omega, inputs=model.inputs,
                         r0=rng.normal(size=m), r=rng.normal(size=(order, m)),
                         s=rng.normal(size=(order, m))) for i in range(n)]
    est = estimate_jacobians(lin.experiments(corrs, rng))
    for J_est, J_true in zip(est.jacobians(), harmonic_matrices(model, order), strict=True):
        np.testing.assert_allclose(J_est, J_true, atol=1e-6 * max(1, np.abs(J_true).max()))
