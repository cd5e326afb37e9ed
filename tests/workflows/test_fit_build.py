"""The one FourierFit builder: frame, phase and se_method always set, the error statistics of
the samples fitted, and no other place of the workflows constructing a FourierFit."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from ilctool.core.fourier import fit_series
from ilctool.workflows.fit_build import build_fit, horizontal_peak

WORKFLOWS = Path(__file__).resolve().parents[2] / "ilctool" / "workflows"


def _series(n_laps: int = 3, per_lap: int = 200, seed: int = 0):
    rng = np.random.default_rng(seed)
    theta = np.tile(np.linspace(0.0, 2 * np.pi, per_lap, endpoint=False), n_laps)
    groups = np.repeat(np.arange(n_laps), per_lap)
    y = np.column_stack([0.1 + 0.3 * np.cos(theta), -0.2 * np.sin(theta), 0.05 + 0 * theta])
    return theta, y + rng.normal(0.0, 1e-3, y.shape), groups


def test_the_builder_records_frame_phase_se_method_and_the_sample_statistics() -> None:
    theta, y, groups = _series()
    coef = fit_series(theta, y, 1, groups=groups)
    phase = {"kind": "periodic", "period_s": 2.0, "t0_s": 0.0}
    fit = build_fit(coef, y, outputs=("x", "y", "z"), omega=np.pi, circles=(0, 1, 2),
                    frame="inertial", phase=phase, source={"file": "arrays"},
                    warnings=["a note"])
    assert fit.frame == "inertial" and fit.phase == phase
    assert fit.se_method == coef.se_method == "circle-spread"
    assert fit.order == 1 and fit.circles == (0, 1, 2) and fit.warnings == ("a note",)
    assert np.allclose(fit.rms, np.sqrt(np.mean(y**2, axis=0)))
    assert np.allclose(fit.peak, np.abs(y).max(axis=0))
    assert fit.peak_horizontal == pytest.approx(np.hypot(y[:, 0], y[:, 1]).max())
    assert np.allclose(fit.a[0], [0.3, 0.0, 0.0], atol=2e-3)
    assert "se_lags" not in fit.source
    # one lap: Newey-West, its bandwidth recorded in the source
    one = fit_series(theta[:200], y[:200], 1, single_se="newey-west")
    fit1 = build_fit(one, y[:200], outputs=("u", "v", "w"), omega=1.0, circles=(0,),
                     frame="rotating", phase={"kind": "circle"}, source={},
                     peak_horizontal=None)
    assert fit1.se_method == "newey-west" and fit1.source["se_lags"] == one.se_lags
    assert fit1.peak_horizontal is None  # given, not computed


def test_horizontal_peak_of_each_frame() -> None:
    values = np.array([[3.0, 4.0, 9.0], [0.0, 1.0, -20.0]])
    assert horizontal_peak(values, ("u", "v", "w")) == 5.0
    assert horizontal_peak(values, ("x", "y", "z")) == 5.0
    assert horizontal_peak(values[:, [1, 0]], ("v", "u")) == 5.0
    assert horizontal_peak(values, ("along", "cross", "normal")) is None
    assert horizontal_peak(values[:, :2], ("p", "q")) is None


def test_the_workflows_construct_no_fourier_fit_but_through_the_builder() -> None:
    for path in sorted(WORKFLOWS.glob("*.py")):
        if path.name == "fit_build.py":
            continue
        name = path.name
        tree = ast.parse(path.read_text())
        calls = [node.lineno for node in ast.walk(tree) if isinstance(node, ast.Call)
                 and getattr(node.func, "id", getattr(node.func, "attr", None)) == "FourierFit"]
        assert calls == [], f"{name} constructs a FourierFit at lines {calls}: use build_fit"
