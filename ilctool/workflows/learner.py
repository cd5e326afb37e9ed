"""The learner: a model, a learning law and the convergence monitor, stepped fit by fit.

One object holds what an iteration of learning needs between flights: the model, the law's
settings (:class:`LawSettings`), the corrections last computed (to be flown next) and every
flown correction with what it measured (the monitor's history, from which a rollback chooses).
``ilctool learn`` drives one; a notebook drives one the same way::

    learner = Learner(model, gamma="auto")
    for flight in flights:
        corrections = learner.step(fit_of(flight))

:meth:`Learner.advance` is the one learning step of ilctool, whatever the corrections are:
rig inputs (``ilctool learn``, ``ilctool update``) or setpoint offsets of a nominal path
(``ilctool update`` with a setpoint-offset model, ``learn --vehicle quad``, ``batch update``;
:meth:`Learner.for_setpoints`). It is the fixed-gamma law (``gamma`` a number) or the Kalman
law (``gamma="auto"``), ``pinv`` or ``cvxpy``, over the filter state the flown corrections
carry (:func:`ilctool.core.learning.supervised.supervised_update`), with the monitor's verdict
on the flight the fit measured and, for a divergence with ``on_divergence="rollback"``, the
best corrections so far; then the hard limits. An update over files
(:func:`ilctool.workflows.update.update_files`,
:func:`ilctool.workflows.setpoint_learning.update_setpoints`) is a learner of one step whose
previous corrections and history are read from the files.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from dataclasses import fields as dataclass_fields
from typing import TYPE_CHECKING, Any, TypeVar

from ilctool.core.learning.monitor import Candidate
from ilctool.core.learning.pinv import check_limits, model_jacobians
from ilctool.core.learning.supervised import LawSettings, SupervisedResult, supervised_update
from ilctool.core.types import ClosedLoopModel, Corrections, FourierFit, HarmonicModel
from ilctool.errors import MismatchError
from ilctool.workflows.setpoint_model import (
    OFFSET_INPUTS,
    is_setpoint_model,
    model_at,
    offset_limits,
)

if TYPE_CHECKING:
    from ilctool.core.paths.nominal import NominalPath

__all__ = ["LAW_KEYWORDS", "LawSettings", "LearnerStep", "Learner", "SetpointTarget",
           "jacobian_standard_errors", "law_settings", "request_and_settings"]

#: Keyword arguments naming a field of :class:`LawSettings` where functions take the law as
#: keywords (``options`` is ``method_options``; ``alpha=None`` is the default).
LAW_KEYWORDS = frozenset({"gamma", "law", "method", "options", "method_options",
                          "process_noise", "model_uncertainty", "alpha", "on_divergence",
                          "learn_model", "model_drift"})

R = TypeVar("R")

#: What a learner tells the user: ``report(kind, text)``, kind ``warning`` or ``note``.
Report = Callable[[str, str], None]


def jacobian_standard_errors(model: ClosedLoopModel | HarmonicModel, order: int
                             ) -> list[Any] | None:
    """``[J0_se, J_se[0], ...]`` of an identified model carrying them, else None."""
    if not isinstance(model, HarmonicModel) or model.J_se is None:
        return None
    j0 = model.J0_se
    return [j0] + [model.J_se[k] for k in range(order)]


def law_settings(settings: LawSettings | None, keywords: Mapping[str, Any], *,
                 gamma: float = 0.3) -> LawSettings:
    """``settings``, or the :class:`LawSettings` of law keywords (:data:`LAW_KEYWORDS`;
    ``gamma`` the default rate).

    Raises
    ------
    TypeError
        Both ``settings`` and keywords, or a keyword that names no setting.
    """
    if settings is not None:
        if keywords:
            raise TypeError("give the law's options in settings or as keywords, not both")
        if not isinstance(settings, LawSettings):
            raise TypeError(f"settings must be LawSettings, got {type(settings).__name__}")
        return settings
    unknown = sorted(set(keywords) - LAW_KEYWORDS)
    if unknown:
        raise TypeError(f"unexpected keyword argument(s): {', '.join(unknown)}")
    kw = dict(keywords)
    if "options" in kw:
        kw["method_options"] = dict(kw.pop("options") or {})
    if kw.get("alpha", 0) is None:
        del kw["alpha"]
    kw.setdefault("gamma", gamma)
    return LawSettings(**kw)


def request_and_settings(cls: type[R], request: R | None, settings: LawSettings | None,
                         fields: Mapping[str, Any], *, gamma: float) -> tuple[R, LawSettings]:
    """The options dataclass ``cls`` and the law of a function that takes either or their
    fields as keywords: ``request`` (or ``cls`` of the keywords naming its fields) and
    :func:`law_settings` of ``settings`` (or of the remaining keywords).

    Raises
    ------
    TypeError
        ``request`` and keywords naming its fields; as :func:`law_settings`.
    """
    names = {f.name for f in dataclass_fields(cls)}  # type: ignore[arg-type]
    own = {k: v for k, v in fields.items() if k in names}
    rest = {k: v for k, v in fields.items() if k not in names}
    if request is None:
        request = cls(**own)
    elif own:
        raise TypeError(f"give {', '.join(sorted(own))} in the {cls.__name__} or as "
                        "keywords, not both")
    elif not isinstance(request, cls):
        raise TypeError(f"request must be {cls.__name__}, got {type(request).__name__}")
    return request, law_settings(settings, rest, gamma=gamma)


@dataclass(frozen=True)
class SetpointTarget:
    """What setpoint-offset corrections are offsets of.

    Attributes
    ----------
    nominal : mapping
        The nominal path's record (:meth:`~ilctool.core.paths.nominal.NominalPath.as_dict`;
        a trajectory flown once adds its own), written into every corrections.
    frame : str
        The frame of the offsets (``inertial``).
    """

    nominal: Mapping[str, Any]
    frame: str = "inertial"

    def __post_init__(self) -> None:
        if not isinstance(self.nominal, Mapping):
            raise TypeError("nominal must be a nominal path's record (a mapping)")

    def apply(self, corrections: Corrections) -> Corrections:
        """``corrections`` as offsets of this path, in this frame."""
        return replace(corrections, nominal=dict(self.nominal), frame=self.frame)


@dataclass(frozen=True, eq=False)
class LearnerStep:
    """One :meth:`Learner.advance`: the fit it learned from and what came of it.

    Attributes
    ----------
    fit : FourierFit
        The error of the flight with :attr:`flown`.
    flown : Corrections or None
        The corrections that flight flew (None: none, the first flight).
    corrections : Corrections
        The next corrections (a rollback's are earlier ones).
    verdict : str
        The monitor's verdict on the flight: ``unchecked`` (nothing was predicted for it),
        ``ok``, ``inconsistent`` or ``diverged``
        (:class:`ilctool.core.learning.monitor.Assessment`).
    action : str
        ``step``, ``adapt`` or ``rollback``.
    message, note : str or None
        What to tell the user (a warning; a note on a changed model).
    supervised : SupervisedResult or None
        The law's and the monitor's full record (its corrections are :attr:`corrections`).
    peaks : dict
        Peak of :math:`|\\hat v(\\theta)|` per input channel of :attr:`corrections`.
    """

    fit: FourierFit
    flown: Corrections | None
    corrections: Corrections
    verdict: str
    action: str
    message: str | None
    note: str | None
    supervised: SupervisedResult | None = None
    peaks: dict[str, float] = field(default_factory=dict)


class Learner:
    """Iterative learning over fits: model + law + monitor, one :meth:`step` per flight.

    Parameters
    ----------
    model : ClosedLoopModel or HarmonicModel
        The closed loop (the rig's, :func:`ilctool.rig_model`; or identified; for setpoint
        offsets its harmonic form at the nominal path's rate, :meth:`for_setpoints`); its
        outputs are the fits' and its inputs the corrections'.
    gamma : float or "auto"
        Learning rate in (0, 1], or ``"auto"`` for the Kalman law.
    method : {"pinv", "cvxpy"}
    settings : LawSettings, optional
        Every setting of the law and the monitor at once; when given, ``gamma`` and
        ``method`` are its own. Without it, keyword arguments (``process_noise=...``,
        ``on_divergence=...``) are fields of :class:`LawSettings`.
    previous : Corrections, optional
        Corrections already flown before the first fit given to :meth:`step`.
    history : sequence of Candidate
        Corrections flown before ``previous``, with what they measured, oldest first (a
        rollback's choice; read from files by :mod:`ilctool.io.corrections_history`).
    limits : mapping, optional
        Hard amplitude limits per input channel: a step whose corrections exceed one is
        refused (:class:`~ilctool.errors.LimitError`; the learner stays where it was).
    target : SetpointTarget, optional
        The corrections are setpoint offsets of this nominal path.
    report : callable, optional
        ``report(kind, text)`` is told each step's warning and note before the limits are
        checked.

    Examples
    --------
    >>> import ilctool
    >>> learner = ilctool.Learner(ilctool.rig_model(), gamma=0.3)
    >>> learner.settings.law, learner.corrections is None
    ('fixed', True)
    """

    def __init__(self, model: ClosedLoopModel | HarmonicModel, gamma: float | str = 0.3,
                 method: str = "pinv", *, settings: LawSettings | None = None,
                 previous: Corrections | None = None, history: Sequence[Candidate] = (),
                 limits: Mapping[str, float] | None = None, target: SetpointTarget | None = None,
                 report: Report | None = None, **options: Any) -> None:
        if not isinstance(model, ClosedLoopModel | HarmonicModel):
            raise TypeError(f"model must be a ClosedLoopModel or HarmonicModel, got "
                            f"{type(model).__name__}")
        if previous is not None and not isinstance(previous, Corrections):
            raise TypeError(f"previous must be Corrections, got {type(previous).__name__}")
        if target is not None and not isinstance(target, SetpointTarget):
            raise TypeError(f"target must be a SetpointTarget, got {type(target).__name__}")
        if settings is None:
            settings = LawSettings.from_gamma(gamma, method=method, **options)
        elif not isinstance(settings, LawSettings):
            raise TypeError(f"settings must be LawSettings, got {type(settings).__name__}")
        elif options:
            raise TypeError("give the law's options in settings or as keywords, not both")
        self.model = model
        self.settings = settings
        self.limits = {k: float(v) for k, v in (limits or {}).items()}
        self.target = target
        self._report = report
        self._corrections = previous
        self._flown: list[Candidate] = list(history)
        self._steps: list[LearnerStep] = []

    @classmethod
    def for_setpoints(cls, model: HarmonicModel, nominal: NominalPath, order: int, *,
                      frame: str = "inertial", nominal_record: Mapping[str, Any] | None = None,
                      **options: Any) -> Learner:
        """A learner of setpoint offsets of ``nominal`` with a setpoint-offset model (the
        setpoint -> position response ``G(j k w)`` of
        :mod:`ilctool.workflows.setpoint_model`, taken at the path's rate and ``order``).

        ``nominal_record`` is what the corrections record of the path (default
        ``nominal.as_dict()``); ``options`` are those of the constructor; hard limits default
        to :data:`~ilctool.workflows.setpoint_model.DEFAULT_OFFSET_LIMIT_M` per axis.
        """
        if not is_setpoint_model(model):
            raise MismatchError(f"model inputs ({', '.join(model.inputs)}) are not setpoint "
                                f"offsets ({', '.join(OFFSET_INPUTS)})")
        limits = offset_limits(options.pop("limits", None))
        record = nominal.as_dict() if nominal_record is None else nominal_record
        return cls(model_at(model, nominal.omega, order), limits=limits,
                   target=SetpointTarget(record, frame), **options)

    @property
    def corrections(self) -> Corrections | None:
        """The corrections to fly next (None before the first step without ``previous``)."""
        return self._corrections

    @property
    def history(self) -> tuple[LearnerStep, ...]:
        """Every step so far, oldest first."""
        return tuple(self._steps)

    @property
    def flown(self) -> tuple[Candidate, ...]:
        """The monitor's history: each flown correction with what it measured."""
        return tuple(self._flown)

    def step(self, fit: FourierFit, *, provenance: Mapping[str, Any] | None = None,
             reference: Mapping[str, Any] | None = None) -> Corrections:
        """Learn from the fit of the flight that flew :attr:`corrections`; return the next
        (:meth:`advance`'s corrections)."""
        return self.advance(fit, provenance=provenance, reference=reference).corrections

    def advance(self, fit: FourierFit, *, provenance: Mapping[str, Any] | None = None,
                reference: Mapping[str, Any] | None = None) -> LearnerStep:
        """Learn from the fit of the flight that flew :attr:`corrections`.

        Parameters
        ----------
        fit : FourierFit
            The flight's error (outputs those of the model).
        provenance : mapping, optional
            Recorded in the corrections returned.
        reference : mapping, optional
            How the flown corrections are known in files (``file``, ``sha256``), recorded in
            the monitor's history for a rollback's message.

        Returns
        -------
        LearnerStep
            Also the last of :attr:`history`; its corrections are :attr:`corrections`.

        Raises
        ------
        TypeError
            ``fit`` is not a FourierFit.
        MismatchError, CorrectionsError, SolverError
            The fit does not belong to the model; the law cannot be computed.
        LimitError
            The corrections exceed a hard limit (nothing changes).
        """
        if not isinstance(fit, FourierFit):
            raise TypeError(f"fit must be a FourierFit, got {type(fit).__name__}")
        model, flown = self.model, self._corrections
        if tuple(fit.outputs) != tuple(model.outputs):
            raise MismatchError(f"fit outputs ({', '.join(fit.outputs)}) differ from model "
                                f"outputs ({', '.join(model.outputs)})")
        sup = supervised_update(
            fit, model_jacobians(model, fit.order), inputs=model.inputs, omega=model.omega,
            previous=flown, history=self._flown, settings=self.settings,
            provenance=dict(provenance or {}),
            jacobian_se=jacobian_standard_errors(model, fit.order))
        if self.target is not None:
            corr = self.target.apply(sup.corrections)
            sup = replace(sup, corrections=corr, update=(
                None if sup.update is None else replace(sup.update, corrections=corr)))
        message, note = sup.message(), sup.note()
        if self._report is not None:
            if message:
                self._report("warning", message)
            if note:
                self._report("note", note)
        peaks = check_limits(sup.corrections, self.limits)
        zero = Corrections.zero(fit.order, model.omega, model.inputs)
        self._flown.append(Candidate(
            corrections=(flown if flown is not None else
                         zero if self.target is None else self.target.apply(zero)),
            measured_norm=sup.assessment.measured_norm,
            estimate=[e.estimate for e in sup.estimates],
            covariance=[e.covariance for e in sup.estimates],
            reference=dict(reference or {})))
        done = LearnerStep(fit=fit, flown=flown, corrections=sup.corrections,
                           verdict=str(sup.assessment.verdict), action=str(sup.action),
                           message=message, note=note, supervised=sup, peaks=peaks)
        self._steps.append(done)
        self._corrections = sup.corrections
        return done
