"""The learner: a model, a learning law and the convergence monitor, stepped fit by fit.

One object holds what an iteration of learning needs between flights: the model, the law's
settings (:class:`LawSettings`), the corrections last computed (to be flown next) and every
flown correction with what it measured (the monitor's history, from which a rollback chooses).
``ilctool learn`` drives one; a notebook drives one the same way::

    learner = Learner(model, gamma="auto")
    for flight in flights:
        corrections = learner.step(fit_of(flight))

Each :meth:`Learner.step` is the monitored update of
:func:`ilctool.workflows.monitored.monitored_update`: the fixed-gamma law (``gamma`` a number)
or the Kalman law (``gamma="auto"``), ``pinv`` or ``cvxpy``, with the monitor's verdict on the
flight the fit measured.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ilctool.core.learning.monitor import Candidate
from ilctool.core.learning.supervised import LawSettings
from ilctool.core.types import ClosedLoopModel, Corrections, FourierFit, HarmonicModel

__all__ = ["LearnerStep", "Learner"]


@dataclass(frozen=True, eq=False)
class LearnerStep:
    """One :meth:`Learner.step`: the fit it learned from and what came of it.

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
    """

    fit: FourierFit
    flown: Corrections | None
    corrections: Corrections
    verdict: str
    action: str
    message: str | None
    note: str | None


class Learner:
    """Iterative learning over fits: model + law + monitor, one :meth:`step` per flight.

    Parameters
    ----------
    model : ClosedLoopModel or HarmonicModel
        The closed loop (the rig's, :func:`ilctool.rig_model`; or identified); its outputs are
        the fits' and its inputs the corrections'.
    gamma : float or "auto"
        Learning rate in (0, 1], or ``"auto"`` for the Kalman law.
    method : {"pinv", "cvxpy"}
    settings : LawSettings, optional
        Every setting of the law and the monitor at once; when given, ``gamma`` and
        ``method`` are its own. Without it, keyword arguments (``process_noise=...``,
        ``on_divergence=...``) are fields of :class:`LawSettings`.
    previous : Corrections, optional
        Corrections already flown before the first fit given to :meth:`step`.

    Examples
    --------
    >>> import ilctool
    >>> learner = ilctool.Learner(ilctool.rig_model(), gamma=0.3)
    >>> learner.settings.law, learner.corrections is None
    ('fixed', True)
    """

    def __init__(self, model: ClosedLoopModel | HarmonicModel, gamma: float | str = 0.3,
                 method: str = "pinv", *, settings: LawSettings | None = None,
                 previous: Corrections | None = None, **options: Any) -> None:
        if not isinstance(model, ClosedLoopModel | HarmonicModel):
            raise TypeError(f"model must be a ClosedLoopModel or HarmonicModel, got "
                            f"{type(model).__name__}")
        if previous is not None and not isinstance(previous, Corrections):
            raise TypeError(f"previous must be Corrections, got {type(previous).__name__}")
        if settings is None:
            settings = LawSettings.from_gamma(gamma, method=method, **options)
        elif not isinstance(settings, LawSettings):
            raise TypeError(f"settings must be LawSettings, got {type(settings).__name__}")
        elif options:
            raise TypeError("give the law's options in settings or as keywords, not both")
        self.model = model
        self.settings = settings
        self._corrections = previous
        self._flown: list[Candidate] = []
        self._steps: list[LearnerStep] = []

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
        """Learn from the fit of the flight that flew :attr:`corrections`; return the next.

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
        Corrections
            The next corrections; also :attr:`corrections`.

        Raises
        ------
        TypeError
            ``fit`` is not a FourierFit.
        MismatchError, CorrectionsError, SolverError
            The fit does not belong to the model; the law cannot be computed.
        """
        from ilctool.workflows.monitored import monitored_update

        if not isinstance(fit, FourierFit):
            raise TypeError(f"fit must be a FourierFit, got {type(fit).__name__}")
        s = self.settings
        flown = self._corrections
        sup = monitored_update(fit, self.model, flown, history=self._flown, settings=s,
                               provenance=provenance)
        self._flown.append(Candidate(
            corrections=(flown if flown is not None else
                         Corrections.zero(fit.order, self.model.omega, self.model.inputs)),
            measured_norm=sup.assessment.measured_norm,
            estimate=[e.estimate for e in sup.estimates],
            covariance=[e.covariance for e in sup.estimates],
            reference=dict(reference or {})))
        self._steps.append(LearnerStep(
            fit=fit, flown=flown, corrections=sup.corrections,
            verdict=str(sup.assessment.verdict), action=str(sup.action),
            message=sup.message(), note=sup.note()))
        self._corrections = sup.corrections
        return sup.corrections
