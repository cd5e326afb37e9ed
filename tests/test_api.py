"""The public library API: ``from ilctool import ...`` alone, from arrays to an update.

The library guide's examples (``docs/api.md``) are run as they stand, and the same code is
checked here against closed forms (the fitted coefficients) and an independent computation of
the update ``delta_k = -gamma pinv(J_k) e_k`` (paper Eq. 25).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import ilctool
from ilctool import (
    Corrections,
    FileFormatError,
    FourierFit,
    HarmonicModel,
    fit_arrays,
    load,
    save,
    update,
)

README = Path(__file__).resolve().parents[1] / "README.md"
LIBRARY = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def _example_data() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    # (the README example's data) eight rounds of R = 0.3 m at 2 rad/s, 200 Hz, a known
    # rotating-frame error: u radial, v tangential, w vertical
    omega, R = 2.0, 0.3
    t = np.arange(0.0, 8 * 2 * np.pi / omega, 0.005)
    theta = omega * t
    reference = np.column_stack([R * np.cos(theta), R * np.sin(theta), np.ones_like(t)])
    u = 0.010 + 0.020 * np.cos(theta)
    v = -0.015 * np.sin(theta)
    w = 0.003 + 0.004 * np.sin(theta)
    measured = reference + np.column_stack(
        [u * np.cos(theta) - v * np.sin(theta), u * np.sin(theta) + v * np.cos(theta), w])
    return t, measured, reference


def test_fit_from_arrays_recovers_the_error_coefficients():
    t, measured, reference = _example_data()
    fit = fit_arrays(t, measured, reference, order=1, circles=3, settle=2)
    assert isinstance(fit, FourierFit)
    assert fit.omega == pytest.approx(2.0, rel=1e-9)
    assert fit.circles == (4, 5, 6)  # the last 3 of the 7 complete circles
    np.testing.assert_allclose(fit.a0, [0.010, 0.0, 0.003], atol=1e-9)
    np.testing.assert_allclose(fit.a[0], [0.020, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(fit.b[0], [0.0, -0.015, 0.004], atol=1e-9)
    assert fit.peak_horizontal == pytest.approx(np.max(np.hypot(
        0.010 + 0.020 * np.cos(2 * t), 0.015 * np.sin(2 * t))), rel=1e-3)


def test_update_from_arrays_matches_an_independent_pinv_step():
    t, measured, reference = _example_data()
    fit = fit_arrays(t, measured, reference, order=1, circles=3, settle=2)
    rng = np.random.default_rng(0)
    J0, J1 = rng.normal(size=(3, 2)), rng.normal(size=(6, 4))
    model = HarmonicModel(omega=fit.omega, inputs=("a", "mu_dot"), outputs=fit.outputs,
                          J0=J0, J=J1[None])
    gamma = 0.5
    step = update(fit, model, gamma=gamma)
    # independent: e_0 = a0, e_1 = [a_1; b_1]; delta_k = -gamma pinv(J_k) e_k; c_1 = [s_1; r_1]
    d0 = -gamma * np.linalg.pinv(J0) @ fit.a0
    d1 = -gamma * np.linalg.pinv(J1) @ np.concatenate([fit.a[0], fit.b[0]])
    corr = step.corrections
    assert isinstance(corr, Corrections) and corr.iteration == 1
    np.testing.assert_allclose(corr.r0, d0, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(corr.s[0], d1[:2], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(corr.r[0], d1[2:], rtol=1e-12, atol=1e-15)
    # the prediction e_k + J_k delta_k, and the peaks of v_hat(theta) = r0 + r1 cos + s1 sin
    np.testing.assert_allclose(corr.predicted["a0"], fit.a0 + J0 @ d0, atol=1e-15)
    theta = np.linspace(0, 2 * np.pi, 100_001)
    v_hat = d0[None] + np.outer(np.cos(theta), d1[2:]) + np.outer(np.sin(theta), d1[:2])
    assert step.peaks["a"] == pytest.approx(np.max(np.abs(v_hat[:, 0])), rel=1e-4)
    assert step.peaks["mu_dot"] == pytest.approx(np.max(np.abs(v_hat[:, 1])), rel=1e-4)
    assert step.warning is None and step.convergence is None


def test_update_reports_robust_convergence_against_a_reference_model():
    t, measured, reference = _example_data()
    fit = fit_arrays(t, measured, reference, order=1, circles=3, settle=2)
    rng = np.random.default_rng(1)
    J0, J1 = rng.normal(size=(3, 3)), rng.normal(size=(6, 6))
    model = HarmonicModel(omega=fit.omega, inputs=("a", "mu_dot", "nu_dot"),
                          outputs=fit.outputs, J0=J0, J=J1[None])
    truth = HarmonicModel(omega=fit.omega, inputs=model.inputs, outputs=model.outputs,
                          J0=1.1 * J0, J=0.9 * J1[None])
    step = update(fit, model, gamma=0.3, reference=truth, limits={"a": 10.0})
    # J_ref pinv(J) = 1.1 I and 0.9 I: rho(I - gamma c I) = |1 - 0.3 c|
    np.testing.assert_allclose(step.convergence.radii, [1 - 0.33, 1 - 0.27], atol=1e-9)
    assert step.convergence.verdict == "converges"


def test_load_and_save_dispatch_on_the_format_tag(tmp_path):
    t, measured, reference = _example_data()
    fit = fit_arrays(t, measured, reference, order=1)
    save(tmp_path / "fit.json", fit)
    back = load(tmp_path / "fit.json")
    assert isinstance(back, FourierFit)
    np.testing.assert_array_equal(back.a, fit.a)
    model = HarmonicModel(omega=2.0, inputs=("a",), outputs=("u", "v", "w"),
                          J0=np.ones((3, 1)), J=np.ones((1, 6, 2)))
    save(tmp_path / "model.json", model)
    loaded = load(tmp_path / "model.json")
    assert isinstance(loaded, HarmonicModel)
    np.testing.assert_array_equal(loaded.J, model.J)
    (tmp_path / "odd.json").write_text(json.dumps({"format": "ilctool.recipe/1"}))
    with pytest.raises(FileFormatError, match="ilctool.model/1, ilctool.fit/1, "
                                              "ilctool.corrections/1, ilctool.history/1"):
        load(tmp_path / "odd.json")
    with pytest.raises(FileFormatError, match="no such file"):
        load(tmp_path / "missing.json")
    with pytest.raises(TypeError, match="FourierFit"):
        save(tmp_path / "x.json", {"format": "ilctool.fit/1"})  # type: ignore[arg-type]


def test_every_public_name_resolves_and_import_stays_light():
    code = ("import sys, ilctool\n"
            "heavy = [m for m in ('numpy', 'scipy', 'pandas', 'cvxpy', 'control', "
            "'matplotlib') if m in sys.modules]\n"
            "print(heavy)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert res.stdout.strip() == "[]"
    for name in ilctool.__all__:
        assert getattr(ilctool, name) is not None, name
    with pytest.raises(AttributeError, match="no attribute 'fit_everything'"):
        ilctool.fit_everything  # noqa: B018


def test_readme_library_example_runs(tmp_path, monkeypatch):
    section = LIBRARY.read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", section, re.S)
    assert blocks, "the library guide has a python example"
    monkeypatch.chdir(tmp_path)
    exec(compile(blocks[1], "README.md", "exec"), {})  # noqa: S102
    assert load(tmp_path / "corr1.json").iteration == 1


def test_readme_notebook_example_simulates_identifies_learns_and_plots(tmp_path, monkeypatch):
    """The first example, with objects only: the numbers the README states."""
    import matplotlib

    matplotlib.use("Agg")
    section = LIBRARY.read_text(encoding="utf-8")
    code = re.findall(r"```python\n(.*?)```", section, re.S)[0]
    assert len(code.strip().splitlines()) <= 32
    monkeypatch.chdir(tmp_path)
    names: dict[str, object] = {}
    exec(compile(code, "README.md", "exec"), names)  # noqa: S102
    errors = names["errors"]
    assert isinstance(errors, list) and len(errors) == 6
    assert f"{errors[0]:.3f}" == "0.554" and f"{errors[-1]:.3f}" == "0.020"
    learner = names["learner"]
    assert isinstance(learner, ilctool.Learner) and len(learner.history) == 6
    assert (tmp_path / "learning.png").stat().st_size > 10_000
