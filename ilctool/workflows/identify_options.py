"""The options of the identification workflows, as frozen dataclasses checked when made.

:class:`ExperimentOptions` (how logs are read as correction experiments),
:class:`EstimationOptions` (how the ``J_k`` are solved for), :class:`IdentifyOptions` (both,
for :func:`ilctool.workflows.identify.identify`) and :class:`FileIdentifyOptions` (with each
method's own, for :func:`ilctool.workflows.identify_files.identify_files`). Every field is
also a keyword argument of those functions.
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Sequence
from dataclasses import dataclass, fields

from ilctool.core.learning.pinv import DEFAULT_GAMMA, check_gamma
from ilctool.errors import IdentificationError
from ilctool.io.topics import TopicMap
from ilctool.rig.identify import INPUT_KINDS
from ilctool.workflows._options import check_int, check_names, check_path

__all__ = ["CORRECTION_TOPIC", "DEFAULT_GAMMA", "HOLD_PHASES", "METHODS", "EstimationOptions",
           "ExperimentOptions", "FileIdentifyOptions", "IdentifyOptions"]

#: Topic of the applied correction in the simulator's log contract.
CORRECTION_TOPIC = "/ilc/correction"
#: Where in its hold interval the flight system evaluates the correction.
HOLD_PHASES = ("middle", "start")
#: Identification methods of :func:`~ilctool.workflows.identify_files.identify_files`.
METHODS = ("experiments", "state-space", "rls", "broyden")


def _check_choice(owner: object, name: str, choices: Sequence[str]) -> None:
    value = getattr(owner, name)
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, got {value!r}")
    if value not in choices:
        raise IdentificationError(f"{name} must be one of {', '.join(choices)}, got {value!r}")


def _check_flags(owner: object, *names: str) -> None:
    for name in names:
        if not isinstance(getattr(owner, name), bool):
            raise TypeError(f"{name} must be True or False, got {getattr(owner, name)!r}")


@dataclass(frozen=True)
class ExperimentOptions:
    """How logs are read as correction experiments (:func:`experiments_from_logs`), checked
    when made.

    Parameters
    ----------
    order : int
        Harmonics fitted, N.
    circles : int
        The last complete circles averaged per iteration segment.
    settle : int
        Complete circles skipped after its start.
    outputs : sequence of str
        Error signals, from ``u, v, w, p, q``.
    topic_map : TopicMap, optional
        How the logs name their topics (``None``: detected).
    hold_phase : {"middle", "start"}
        Where in its hold interval the flight system evaluated the correction.
    stamp : str
        Which stamp orders the samples (as for :func:`ilctool.workflows.fit.fit_log`).
    correction_topic : str
        Topic of the applied correction (module docstring, rule 3).

    Raises
    ------
    TypeError
        A value of the wrong type (the message names the field).
    ValueError
        A value out of range; :class:`~ilctool.errors.IdentificationError` for a choice.
    """

    order: int = 1
    circles: int = 3
    settle: int = 2
    outputs: tuple[str, ...] = ("u", "v", "w")
    topic_map: TopicMap | None = None
    hold_phase: str = "middle"
    stamp: str = "header"
    correction_topic: str = CORRECTION_TOPIC

    def __post_init__(self) -> None:
        check_int(self, "order", 0)
        check_int(self, "circles", 1)
        check_int(self, "settle", 0)
        check_names(self, "outputs")
        if self.topic_map is not None and not isinstance(self.topic_map, TopicMap):
            raise TypeError(f"topic_map must be a TopicMap, got {type(self.topic_map).__name__}")
        _check_choice(self, "hold_phase", HOLD_PHASES)
        for name in ("stamp", "correction_topic"):
            if not isinstance(getattr(self, name), str):
                raise TypeError(f"{name} must be a string, got {getattr(self, name)!r}")

    def reading(self) -> ExperimentOptions:
        """Only these fields (of an options object that adds more)."""
        return ExperimentOptions(**{f.name: getattr(self, f.name)
                                    for f in fields(ExperimentOptions)})


@dataclass(frozen=True)
class EstimationOptions:
    """How :func:`~ilctool.core.identification.estimation.estimate_jacobians` solves for the
    ``J_k``, checked when made.

    Parameters
    ----------
    no_effect : sequence of str
        Input channels assumed not to affect the outputs (zero columns of ``J_k``).
    structured : bool
        Impose the LTI structure of ``J_k`` (half the unknowns).
    cross_harmonics : bool
        Regress each harmonic on all harmonics' corrections (the full maneuver Jacobian).

    Raises
    ------
    TypeError
        A value of the wrong type (the message names the field).
    """

    no_effect: tuple[str, ...] = ()
    structured: bool = False
    cross_harmonics: bool = False

    def __post_init__(self) -> None:
        check_names(self, "no_effect")
        _check_flags(self, "structured", "cross_harmonics")


@dataclass(frozen=True)
class IdentifyOptions(ExperimentOptions):
    """The options of :func:`identify`: those of :class:`ExperimentOptions` (reading the logs)
    and of :class:`EstimationOptions` (``no_effect``, ``structured``, ``cross_harmonics``)."""

    no_effect: tuple[str, ...] = ()
    structured: bool = False
    cross_harmonics: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        EstimationOptions.__post_init__(self)  # type: ignore[arg-type]

    def estimation(self) -> EstimationOptions:
        """The estimation fields."""
        return EstimationOptions(no_effect=self.no_effect, structured=self.structured,
                                 cross_harmonics=self.cross_harmonics)


@dataclass(frozen=True)
class FileIdentifyOptions(IdentifyOptions):
    """The options of :func:`identify_files`: those of
    :class:`~ilctool.workflows.identify.IdentifyOptions` and the method's own.

    Parameters
    ----------
    method : {"experiments", "state-space", "rls", "broyden"}
        :data:`METHODS` (module docstring).
    input_kind : {"closed-loop", "open-loop"}
        ``state-space``: regress on the correction or on the total command.
    disturbance_order : int
        ``state-space``: harmonics of the periodic disturbance regressors.
    prior_path : path, optional
        ``rls``, ``broyden``: the model to refine (needed by them).
    forgetting : float
        ``rls``: forgetting factor, in (0, 1].
    reference_path : path, optional
        A model to compare the identified one with (:func:`comparison`).
    gamma : float
        Learning rate of the comparison's convergence radii, in (0, 1].

    Raises
    ------
    TypeError
        A value of the wrong type (the message names the field).
    IdentificationError, CorrectionsError
        A method or input kind not among the choices, a value out of range (``ValueError``).
    """

    method: str = "experiments"
    input_kind: str = "closed-loop"
    disturbance_order: int = 1
    prior_path: str | os.PathLike[str] | None = None
    forgetting: float = 1.0
    reference_path: str | os.PathLike[str] | None = None
    gamma: float = DEFAULT_GAMMA

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.method not in METHODS:
            raise IdentificationError(f"unknown identification method {self.method!r}; choose "
                                      f"one of: {', '.join(METHODS)}")
        if self.input_kind not in INPUT_KINDS:
            raise IdentificationError(f"unknown input kind {self.input_kind!r}; choose one of "
                                      f"{', '.join(INPUT_KINDS)}")
        check_int(self, "disturbance_order", 0)
        check_path(self, "prior_path")
        check_path(self, "reference_path")
        for name in ("forgetting", "gamma"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise TypeError(f"{name} must be a number, got {value!r}")
        if not 0.0 < self.forgetting <= 1.0:
            raise IdentificationError(f"forgetting must satisfy 0 < forgetting <= 1, got "
                                      f"{self.forgetting}")
        check_gamma(self.gamma)
