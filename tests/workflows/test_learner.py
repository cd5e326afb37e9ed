"""The one learning step (workflows.learner): rig inputs and setpoint offsets, its options."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from ilctool.core.learning.supervised import LawSettings
from ilctool.core.types import FourierFit
from ilctool.errors import LimitError, MismatchError
from ilctool.io.files import corrections_to_dict, dumps
from ilctool.workflows.law_study import QUAD_AXES, quad_model, quad_nominal
from ilctool.workflows.learner import (
    Learner,
    SetpointTarget,
    law_settings,
    request_and_settings,
)
from ilctool.workflows.update import UpdateRequest, update


def _fit(rng: np.random.Generator, omega: float, outputs: tuple[str, ...] = QUAD_AXES,
         scale: float = 0.05) -> FourierFit:
    p = len(outputs)
    se = np.full(p, 1e-3)
    return FourierFit(order=1, omega=omega, outputs=outputs, a0=scale * rng.normal(size=p),
                      a=scale * rng.normal(size=(1, p)), b=scale * rng.normal(size=(1, p)),
                      a0_se=se, a_se=se[None], b_se=se[None])


def test_setpoint_learner_steps_minus_pinv_J_e_and_records_the_path() -> None:
    model, nominal = quad_model("none"), quad_nominal()
    learner = Learner.for_setpoints(model, nominal, 1, gamma=1.0)
    assert learner.limits == {"x": 1.0, "y": 1.0, "z": 1.0}  # m, the default offset limit
    fit = _fit(np.random.default_rng(0), nominal.omega)
    corr = learner.step(fit)
    # the corrections are offsets of the nominal path, in the inertial frame
    assert corr.nominal == nominal.as_dict() and corr.frame == "inertial"
    assert corr.inputs == QUAD_AXES and corr.iteration == 1
    # closed form of Eq. 25 at gamma 1 from zero: c_k = -pinv(J_k) e_k
    J0, J1 = model.jacobians(1)
    np.testing.assert_allclose(corr.r0, -np.linalg.pinv(J0) @ fit.a0, rtol=1e-12)
    e1 = np.concatenate([fit.a[0], fit.b[0]])
    c1 = -np.linalg.pinv(J1) @ e1
    np.testing.assert_allclose(corr.s[0], c1[:3], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(corr.r[0], c1[3:], rtol=1e-12, atol=1e-15)
    step = learner.history[-1]
    assert step.verdict == "unchecked" and step.action == "step"
    assert set(step.peaks) == set(QUAD_AXES) and step.supervised is not None
    # the flown zero corrections the monitor remembers are offsets of the same path
    assert learner.flown[0].corrections.nominal == nominal.as_dict()
    # the second step learns from the first corrections' prediction
    learner.step(_fit(np.random.default_rng(1), nominal.omega, scale=0.01))
    assert learner.history[-1].verdict != "unchecked"
    assert learner.corrections is not None and learner.corrections.iteration == 2


def test_setpoint_learner_refuses_a_model_of_other_inputs() -> None:
    from ilctool import rig_model

    with pytest.raises(MismatchError, match="not setpoint offsets"):
        Learner.for_setpoints(rig_model(), quad_nominal(), 1)  # type: ignore[arg-type]
    with pytest.raises(TypeError):
        SetpointTarget(nominal=[1, 2])  # type: ignore[arg-type]


def test_a_step_over_a_limit_is_refused_after_the_report_and_changes_nothing() -> None:
    model, nominal = quad_model("none"), quad_nominal()
    told: list[tuple[str, str]] = []
    learner = Learner.for_setpoints(model, nominal, 1, gamma=1.0, limits={"x": 1e-6},
                                    report=lambda kind, text: told.append((kind, text)))
    with pytest.raises(LimitError, match="x peak"):
        learner.step(_fit(np.random.default_rng(2), nominal.omega))
    assert learner.corrections is None and learner.history == () and learner.flown == ()
    # a flight that grew against the prediction is reported before the limit refuses
    ok = Learner.for_setpoints(model, nominal, 1, gamma=1.0,
                               report=lambda kind, text: told.append((kind, text)))
    ok.step(_fit(np.random.default_rng(3), nominal.omega, scale=0.01))
    tight = Learner(ok.model, settings=ok.settings, previous=ok.corrections,
                    limits={"x": 1e-6}, target=ok.target,
                    report=lambda kind, text: told.append((kind, text)))
    with pytest.raises(LimitError):
        tight.step(_fit(np.random.default_rng(4), nominal.omega, scale=0.5))
    assert told and told[-1][0] == "warning" and "predicted" in told[-1][1]


def test_law_keywords_and_settings() -> None:
    s = law_settings(None, {"gamma": 0.5, "options": {"rcond": 1e-3}, "alpha": None,
                            "law": "kalman"})
    assert s == LawSettings(gamma=0.5, law="kalman", method_options={"rcond": 1e-3})
    assert law_settings(None, {}).gamma == 0.3 and law_settings(None, {}, gamma=1.0).gamma == 1
    with pytest.raises(TypeError, match="not both"):
        law_settings(s, {"gamma": 0.5})
    with pytest.raises(TypeError, match="unexpected keyword"):
        law_settings(None, {"gama": 0.5})
    with pytest.raises(TypeError, match="LawSettings"):
        law_settings({"gamma": 1.0}, {})  # type: ignore[arg-type]
    req, law = request_and_settings(UpdateRequest, None, None,
                                    {"model_path": "m.json", "fit_path": "f.json",
                                     "gamma": 1.0}, gamma=0.3)
    assert req.fit_path == "f.json" and law.gamma == 1.0
    with pytest.raises(TypeError, match="not both"):
        request_and_settings(UpdateRequest, req, None, {"force": True}, gamma=0.3)
    with pytest.raises(ValueError, match="exactly one"):
        UpdateRequest(model_path="m.json")
    with pytest.raises(ValueError, match="save_fit needs log_path"):
        UpdateRequest(model_path="m.json", fit_path="f.json", save_fit="g.json")


def test_update_takes_the_law_as_settings_or_keywords_alike(caplog) -> None:
    from ilctool import rig_model

    model = rig_model()
    fit = _fit(np.random.default_rng(5), model.omega, tuple(model.outputs), scale=0.02)
    a = update(fit, model, gamma=0.5, law="kalman", options={"rcond": 1e-6})
    b = update(fit, model, settings=LawSettings(gamma=0.5, law="kalman",
                                                method_options={"rcond": 1e-6}))
    assert dumps(corrections_to_dict(a.corrections)) == dumps(corrections_to_dict(b.corrections))
    assert a.peaks == b.peaks and a.supervised is not None
    # a step that grew against the prediction is logged as ilctool update shows it
    with caplog.at_level(logging.WARNING):
        update(_fit(np.random.default_rng(6), model.omega, tuple(model.outputs), scale=0.1),
               model, a.corrections, gamma=0.5)
    assert any(r.getMessage().startswith("warning: ") for r in caplog.records)
