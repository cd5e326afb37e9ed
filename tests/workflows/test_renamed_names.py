"""Renamed classes keep their old names for one release, with a DeprecationWarning."""

from __future__ import annotations

import importlib

import pytest


@pytest.mark.parametrize(("module", "old", "new"), [
    ("ilctool.workflows.setpoint_learning", "Flight", "PeriodicFlight"),
    ("ilctool.workflows.law_study", "Flight", "StudyFlight"),
    ("ilctool.core.learning.kalman", "HarmonicEstimate", "HarmonicPosterior"),
])
def test_old_name_warns_and_is_the_new_class(module: str, old: str, new: str) -> None:
    mod = importlib.import_module(module)
    with pytest.warns(DeprecationWarning, match=f"{old} is renamed {new}"):
        cls = getattr(mod, old)
    assert cls is getattr(mod, new)
    assert old not in mod.__all__ and new in mod.__all__


def test_unknown_name_is_an_attribute_error() -> None:
    mod = importlib.import_module("ilctool.workflows.setpoint_learning")
    with pytest.raises(AttributeError):
        mod.NoSuchName  # noqa: B018


def test_the_other_classes_keep_their_names() -> None:
    import ilctool
    from ilctool.core.identification.estimation import HarmonicEstimate
    from ilctool.workflows.simulate import Flight

    assert ilctool.Flight is Flight
    assert HarmonicEstimate.__module__ == "ilctool.core.identification.estimation"


@pytest.mark.parametrize(("old", "home"), [
    ("history_for", "ilctool.io.corrections_history"),
    ("history_from_chain", "ilctool.io.corrections_history"),
    ("MAX_HISTORY_FILES", "ilctool.io.corrections_history"),
    ("jacobian_standard_errors", "ilctool.workflows.learner"),
])
def test_the_monitored_module_hands_out_what_moved_from_it(old: str, home: str) -> None:
    mod = importlib.import_module("ilctool.workflows.monitored")
    with pytest.warns(DeprecationWarning, match=f"monitored.{old} moved to {home}.{old}"):
        value = getattr(mod, old)
    assert value is getattr(importlib.import_module(home), old)
    assert mod.__all__ == ["monitored_update"]
