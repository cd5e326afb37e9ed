"""ilctool: offline frequency-domain iterative learning for periodic quadrocopter trajectories.

Implements the learning scheme of Hehn & D'Andrea (ECC 2013): the repeated tracking error of a
circular flight is fitted as a truncated Fourier series in the circle's phase, mapped through the
closed-loop harmonic response and corrected round after round.

The library API (the same workflows the ``ilctool`` commands run)::

    import ilctool
    fit = ilctool.fit_log("flight.mcap")                 # or ilctool.fit_arrays(t, xyz, ref)
    model = ilctool.load("model.json")
    step = ilctool.update(fit, model, previous=None, gamma=0.3)
    ilctool.save("corr1.json", step.corrections)

Names are loaded on first use (module ``__getattr__``), so ``import ilctool`` and
``ilctool --help`` import none of numpy's heavy neighbours.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ilctool._moved import install as _install_moved_modules
from ilctool.errors import (
    CorrectionsError,
    CrashError,
    FileFormatError,
    FitError,
    IdentificationError,
    IlcError,
    LimitError,
    LogFormatError,
    MismatchError,
    ModelError,
    OutputError,
    OutputExistsError,
    ResourceLimitError,
    ScenarioError,
    SegmentationError,
    SimulationError,
    SolverError,
    TopicError,
    TrajectoryError,
    WorkerError,
)

_install_moved_modules()

if TYPE_CHECKING:
    from ilctool.core.learning.pinv import UpdateResult
    from ilctool.core.learning.supervised import LawSettings
    from ilctool.core.types import ClosedLoopModel, Corrections, FourierFit, HarmonicModel
    from ilctool.io.topics import TopicMap
    from ilctool.rig.lqr import rig_model
    from ilctool.rig.parameters import RigParameters
    from ilctool.sim.rig.excitation import excitation_set
    from ilctool.workflows.documents import load, save
    from ilctool.workflows.fit import LogDescription, describe_log, fit_arrays, fit_log
    from ilctool.workflows.fit_options import FitOptions
    from ilctool.workflows.identify import Identified, identify, identify_experiments
    from ilctool.workflows.learn import LearnConfig, LearnResult, run_learning
    from ilctool.workflows.learner import Learner, LearnerStep
    from ilctool.workflows.simulate import Flight, fit_flight, fly_excitation, simulate
    from ilctool.workflows.transfer import TransferOutcome, pool_corrections, transfer_corrections
    from ilctool.workflows.update import Convergence, UpdateOutcome, update

#: Public name -> module that defines it (imported on first access).
_LAZY: dict[str, str] = {
    "fit_log": "ilctool.workflows.fit",
    "fit_arrays": "ilctool.workflows.fit",
    "FitOptions": "ilctool.workflows.fit_options",
    "describe_log": "ilctool.workflows.fit",
    "LogDescription": "ilctool.workflows.fit",
    "update": "ilctool.workflows.update",
    "UpdateOutcome": "ilctool.workflows.update",
    "Convergence": "ilctool.workflows.update",
    "identify": "ilctool.workflows.identify",
    "identify_experiments": "ilctool.workflows.identify",
    "rig_model": "ilctool.rig.lqr",
    "Learner": "ilctool.workflows.learner",
    "LawSettings": "ilctool.core.learning.supervised",
    "LearnerStep": "ilctool.workflows.learner",
    "fit_flight": "ilctool.workflows.simulate",
    "excitation_set": "ilctool.sim.rig.excitation",
    "transfer_corrections": "ilctool.workflows.transfer",
    "pool_corrections": "ilctool.workflows.transfer",
    "TransferOutcome": "ilctool.workflows.transfer",
    "Identified": "ilctool.workflows.identify",
    "simulate": "ilctool.workflows.simulate",
    "fly_excitation": "ilctool.workflows.simulate",
    "Flight": "ilctool.workflows.simulate",
    "run_learning": "ilctool.workflows.learn",
    "LearnConfig": "ilctool.workflows.learn",
    "LearnResult": "ilctool.workflows.learn",
    "load": "ilctool.workflows.documents",
    "save": "ilctool.workflows.documents",
    "FourierFit": "ilctool.core.types",
    "Corrections": "ilctool.core.types",
    "ClosedLoopModel": "ilctool.core.types",
    "HarmonicModel": "ilctool.core.types",
    "UpdateResult": "ilctool.core.learning.pinv",
    "TopicMap": "ilctool.io.topics",
    "RigParameters": "ilctool.rig.parameters",
}

__all__ = [
    "__version__",
    "fit_log",
    "fit_arrays",
    "FitOptions",
    "describe_log",
    "LogDescription",
    "update",
    "UpdateOutcome",
    "Convergence",
    "identify",
    "identify_experiments",
    "Identified",
    "rig_model",
    "Learner",
    "LawSettings",
    "LearnerStep",
    "fit_flight",
    "excitation_set",
    "transfer_corrections",
    "pool_corrections",
    "TransferOutcome",
    "simulate",
    "fly_excitation",
    "Flight",
    "run_learning",
    "LearnConfig",
    "LearnResult",
    "load",
    "save",
    "FourierFit",
    "Corrections",
    "ClosedLoopModel",
    "HarmonicModel",
    "UpdateResult",
    "TopicMap",
    "RigParameters",
    "IlcError",
    "CorrectionsError",
    "CrashError",
    "FileFormatError",
    "FitError",
    "IdentificationError",
    "LimitError",
    "LogFormatError",
    "MismatchError",
    "ModelError",
    "OutputError",
    "OutputExistsError",
    "ScenarioError",
    "SegmentationError",
    "SimulationError",
    "SolverError",
    "TopicError",
    "TrajectoryError",
    "WorkerError",
    "ResourceLimitError",
]


def __getattr__(name: str) -> Any:
    if name == "__version__":
        from ilctool._version import package_version

        globals()[name] = value = package_version()
        return value
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'ilctool' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later accesses skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
