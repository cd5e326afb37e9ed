"""Monitored update over files: the learner's step with the history read from corrections files.

:class:`~ilctool.workflows.learner.Learner` is the step (the law over the filter state the
flown corrections carry, the monitor's decision); :mod:`ilctool.io.corrections_history` finds
the history a rollback chooses from in files (``--history DIR``, or the chain of
``--previous`` files). :func:`monitored_update` is one learner step on values; the history's
readers, once here, are found at their old names for one release.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from ilctool._moved import deprecated_names
from ilctool.core.learning.monitor import Candidate
from ilctool.core.learning.supervised import LawSettings, SupervisedResult
from ilctool.core.types import ClosedLoopModel, Corrections, FourierFit, HarmonicModel
from ilctool.workflows.learner import Learner

__all__ = ["monitored_update"]


def monitored_update(fit: FourierFit, model: ClosedLoopModel | HarmonicModel,
                     previous: Corrections | None = None, *,
                     history: Sequence[Candidate] = (), settings: LawSettings | None = None,
                     provenance: Mapping[str, Any] | None = None) -> SupervisedResult:
    """One step of a :class:`~ilctool.workflows.learner.Learner` of ``model`` that flew
    ``previous``: the law's and the monitor's record
    (:func:`~ilctool.core.learning.supervised.supervised_update` with the model's ``J_k`` and
    their standard errors, for an identified model); checks the fit's outputs against the
    model's.

    ``settings`` default: ``LawSettings(gamma=0.3)``, the paper's fixed law."""
    learner = Learner(model, settings=LawSettings(gamma=0.3) if settings is None else settings,
                      previous=previous, history=history)
    step = learner.advance(fit, provenance=provenance)
    assert step.supervised is not None
    return step.supervised


__getattr__ = deprecated_names(__name__, globals(), {
    **{name: f"ilctool.io.corrections_history:{name}" for name in (
        "MAX_CHAIN", "MAX_HISTORY_FILES", "history_for", "history_from_chain",
        "history_from_dir")},
    "jacobian_standard_errors": "ilctool.workflows.learner:jacobian_standard_errors"})
