"""The identification workflows' options: frozen dataclasses checked when made, and the
keyword arguments of ``identify``, ``identify_experiments``, ``experiments_from_logs``,
``identify_files`` and ``fly_excitation`` checked into them (a wrong name or type is an error
naming it, before any work)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ilctool
from ilctool.errors import CorrectionsError, IdentificationError
from ilctool.workflows.identify import (
    EstimationOptions,
    ExperimentOptions,
    IdentifyOptions,
    experiments_from_logs,
)
from ilctool.workflows.identify_files import FileIdentifyOptions, identify_files
from ilctool.workflows.simulate import ExcitationOptions, fly_excitation


@pytest.mark.parametrize("cls, kw, error, match", [
    (ExperimentOptions, {"order": -1}, ValueError, "order must be >= 0"),
    (ExperimentOptions, {"circles": "3"}, TypeError, "circles must be an integer"),
    (ExperimentOptions, {"circles": 0}, ValueError, "circles must be >= 1"),
    (ExperimentOptions, {"settle": 1.5}, TypeError, "settle must be an integer"),
    (ExperimentOptions, {"outputs": "u,v,w"}, TypeError, "outputs must be a sequence"),
    (ExperimentOptions, {"hold_phase": "end"}, IdentificationError, "hold_phase must be one"),
    (ExperimentOptions, {"topic_map": {"pose": "/p"}}, TypeError, "topic_map must be"),
    (EstimationOptions, {"no_effect": "alpha_dot"}, TypeError, "no_effect must be"),
    (EstimationOptions, {"structured": 1}, TypeError, "structured must be True or False"),
    (IdentifyOptions, {"cross_harmonics": "yes"}, TypeError, "cross_harmonics must be"),
    (IdentifyOptions, {"order": True}, TypeError, "order must be an integer"),
    (FileIdentifyOptions, {"method": "newton"}, IdentificationError,
     "unknown identification method 'newton'"),
    (FileIdentifyOptions, {"input_kind": "half"}, IdentificationError, "unknown input kind"),
    (FileIdentifyOptions, {"gamma": 1.5}, CorrectionsError, "0 < gamma <= 1"),
    (FileIdentifyOptions, {"gamma": "0.3"}, TypeError, "gamma must be a number"),
    (FileIdentifyOptions, {"forgetting": 0.0}, IdentificationError, "forgetting"),
    (FileIdentifyOptions, {"prior_path": 3}, TypeError, "prior_path must be a path"),
    (ExcitationOptions, {"circles": -1.0}, ValueError, "circles must be > 0"),
    (ExcitationOptions, {"amplitudes": [1.0]}, TypeError, "amplitudes must be a mapping"),
    (ExcitationOptions, {"base": "corr.json"}, TypeError, "base must be Corrections"),
])
def test_a_bad_option_is_an_error_naming_it(cls, kw, error, match):
    with pytest.raises(error, match=match):
        cls(**kw)


def test_options_are_frozen_and_normalised():
    opts = IdentifyOptions(order=np.int64(2), outputs=["u", "v"], no_effect={"alpha_dot"})
    assert opts.order == 2 and type(opts.order) is int
    assert opts.outputs == ("u", "v") and opts.no_effect == ("alpha_dot",)
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.order = 3  # type: ignore[misc]
    # the reading fields alone, and the estimation fields alone
    assert opts.reading() == ExperimentOptions(order=2, outputs=("u", "v"))
    assert opts.estimation() == EstimationOptions(no_effect=("alpha_dot",))


def test_keyword_arguments_are_checked_before_any_work(tmp_path):
    with pytest.raises(TypeError, match="identify\\(\\) got an unexpected keyword argument "
                                        "'ordr'"):
        ilctool.identify([tmp_path / "missing.mcap"], ordr=2)
    with pytest.raises(TypeError, match="order must be an integer"):
        ilctool.identify([tmp_path / "missing.mcap"], order="2")
    with pytest.raises(TypeError, match="no_effect must be a sequence"):
        ilctool.identify_experiments([], [], no_effect="alpha_dot")
    with pytest.raises(TypeError, match="unexpected keyword argument 'order_'"):
        ilctool.identify_experiments([], [], order_=1)
    with pytest.raises(ValueError, match="circles must be >= 1"):
        experiments_from_logs([tmp_path / "missing.mcap"], circles=0)
    with pytest.raises(TypeError, match="options must be IdentifyOptions"):
        ilctool.identify([], options=ExperimentOptions())
    with pytest.raises(IdentificationError, match="unknown identification method"):
        identify_files(tmp_path / "m.json", [], method="newton")
    with pytest.raises(TypeError, match="fly_excitation\\(\\) got an unexpected keyword "
                                        "argument 'circle'"):
        ilctool.fly_excitation(tmp_path / "exc", circle=3.0)
    with pytest.raises(ValueError, match="circles must be > 0"):
        ilctool.fly_excitation(tmp_path / "exc", circles=0.0)
    assert not any(tmp_path.iterdir())


@pytest.fixture(scope="module")
def excitation(tmp_path_factory):
    """The excitation set without alpha_dot, flown noise-free (3 circles a flight)."""
    d = tmp_path_factory.mktemp("exc")
    flights = fly_excitation(d, options=ExcitationOptions(scenario="none", circles=3.0,
                                                          amplitudes={"alpha_dot": 0.0}))
    return [f.log for f in flights], [f.corrections for f in flights]


def test_an_options_object_and_keywords_are_the_same_identification(excitation):
    logs, corrections = excitation
    opts = IdentifyOptions(circles=2, settle=1, no_effect=("alpha_dot",))
    by_object = ilctool.identify(logs, corrections, options=opts)
    by_keywords = ilctool.identify(logs, corrections, circles=2, settle=1,
                                   no_effect=["alpha_dot"])
    np.testing.assert_array_equal(by_object.model.J, by_keywords.model.J)
    np.testing.assert_array_equal(by_object.model.J0, by_keywords.model.J0)
    assert by_object.how == by_keywords.how and all(h.startswith("sha256") for h in by_object.how)
    # a keyword overrides the field of the options object it names
    structured = ilctool.identify(logs, corrections, options=opts, structured=True)
    again = ilctool.identify(logs, corrections, options=dataclasses.replace(opts,
                                                                            structured=True))
    np.testing.assert_array_equal(structured.model.J, again.model.J)
    assert not np.array_equal(structured.model.J, by_object.model.J)
    np.testing.assert_array_equal(structured.model.J0[:, 3], 0.0)     # alpha_dot: no effect
