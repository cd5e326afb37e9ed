r"""From a fit (or a log) and a model to the next corrections: one learning step.

:func:`update` is the step in memory: one :meth:`~ilctool.workflows.learner.Learner.advance`
of a learner that flew the previous corrections, that is the learning law
(:math:`\delta_k = -\gamma J_k^{+} e_k`, Eq. 25, or the regularised cvxpy law; with
``law="kalman"`` on the Kalman estimate of the repeatable error,
:mod:`ilctool.core.learning.kalman`), the convergence monitor (measured error against what the
previous update predicted, in units of the standard errors, :mod:`ilctool.core.learning.monitor`;
optionally a rollback to the best corrections so far, found in files by
:mod:`ilctool.io.corrections_history`) and the hard amplitude limits; given a second model taken
as the truth, the robust convergence report
(:func:`~ilctool.core.learning.convergence.convergence_radii`). :func:`update_files` is the same
step over files (:class:`UpdateRequest`): fit the log (or read the fit), read the model and the
previous corrections, record their sha256 in the provenance, then write the corrections file,
its exports and, optionally, the fit. Everything that can fail on bad input runs before the
first file is written.

>>> step = update(fit, model, previous, settings=LawSettings(gamma=0.3))  # doctest: +SKIP
>>> step.corrections.r0, step.peaks                                       # doctest: +SKIP
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from ilctool.core.learning.convergence import convergence_radii
from ilctool.core.learning.monitor import Candidate
from ilctool.core.learning.pinv import (
    DEFAULT_GAMMA,
    DEFAULT_HARD_LIMITS,
    DEFAULT_RCOND,
    HarmonicStep,
    UpdateResult,
    model_jacobians,
)
from ilctool.core.learning.regularized import DEFAULT_LAMBDA
from ilctool.core.learning.supervised import LawSettings, SupervisedResult
from ilctool.core.types import OMEGA_RTOL, ClosedLoopModel, Corrections, FourierFit, HarmonicModel
from ilctool.errors import IlcError, MismatchError
from ilctool.io.corrections_history import history_for
from ilctool.io.export import EXPORTS, export_path
from ilctool.io.files import (
    read_corrections,
    read_fit,
    read_model,
    sha256_file,
    write_corrections,
    write_fit,
)
from ilctool.io.outputs import atomic_write_text, check_outputs
from ilctool.workflows.learner import Learner, LearnerStep, law_settings, request_and_settings
from ilctool.workflows.verdicts import (
    model_warnings,
    order_warnings,
    outcome_warnings,
    previous_warning,
    with_warnings,
)

__all__ = ["DEFAULT_GAMMA", "DEFAULT_HARD_LIMITS", "DEFAULT_LAMBDA", "DEFAULT_RCOND",
           "EXPORT_KINDS", "Convergence", "UpdateOutcome",
           "UpdateFiles", "UpdateRequest", "UpdateResult", "check_flown", "convergence", "file_ref",
           "hard_limits", "outcome_of", "report_to_log", "update", "update_files"]

log = logging.getLogger(__name__)

Model = ClosedLoopModel | HarmonicModel
#: Formats :func:`update_files` exports corrections in (:data:`ilctool.io.export.EXPORTS`).
EXPORT_KINDS: tuple[str, ...] = tuple(sorted(EXPORTS))


@dataclass(frozen=True)
class Convergence:
    r"""The robust convergence condition against a model taken as the truth.

    Attributes
    ----------
    label : str
        What the reference model is (a file name, "its state-space form").
    radii : tuple of float
        :math:`\rho(I - \gamma J_{ref,k} J_{model,k}^{+})` per harmonic k = 0..N.
    """

    label: str
    radii: tuple[float, ...]

    @property
    def verdict(self) -> str:
        """``converges`` (all radii < 1), ``diverges`` (one > 1), or the Eq. 35 case (= 1)."""
        worst = max(self.radii)
        if worst < 1 - 1e-9:
            return "converges"
        if worst <= 1 + 1e-9:
            return "leaves the error outside the range of J_k untouched (Eq. 35)"
        return "diverges"

    def text(self) -> str:
        """One line: the radii per harmonic and the verdict."""
        return (f"robust convergence vs {self.label}: rho(I - gamma J_ref pinv(J_model)) = "
                + ", ".join(f"k={k} {r:.3f}" for k, r in enumerate(self.radii))
                + f" ({self.verdict} if that model is the truth)")


@dataclass(frozen=True, eq=False)
class UpdateOutcome:
    """One learning step: the new corrections and what was checked on the way.

    Attributes
    ----------
    result : UpdateResult or None
        The per-harmonic record of the learning law (None after a rollback: no step).
    peaks : dict
        Peak of :math:`|\\hat v(\\theta)|` per input channel of the new corrections.
    warning : str or None
        The monitor's message when the flight was not as predicted (the error grew, or
        differs from the prediction), else None.
    convergence : Convergence or None
        The robust convergence report, when a reference model was given.
    supervised : SupervisedResult or None
        The monitor's verdict and action
        (:func:`ilctool.core.learning.supervised.supervised_update`).
    """

    result: UpdateResult | None
    peaks: dict[str, float]
    warning: str | None
    convergence: Convergence | None
    supervised: SupervisedResult | None = None

    @property
    def corrections(self) -> Corrections:
        if self.supervised is not None:
            return self.supervised.corrections
        assert self.result is not None
        return self.result.corrections

    @property
    def steps(self) -> tuple[HarmonicStep, ...]:
        return () if self.result is None else self.result.steps


def hard_limits(model: Model, limits: Mapping[str, float] | None = None) -> dict[str, float]:
    """The hard limits for the model's inputs: :data:`DEFAULT_HARD_LIMITS` of the channels the
    model has, overridden by ``limits``."""
    hard = {k: v for k, v in DEFAULT_HARD_LIMITS.items() if k in model.inputs}
    hard.update({k: float(v) for k, v in (limits or {}).items()})
    return hard


def convergence(model: Model, reference: Model, order: int, gamma: float,
                rcond: float = DEFAULT_RCOND, label: str = "the reference model") -> Convergence:
    r"""Spectral radii of :math:`I - \gamma J_{ref} J_{model}^{+}` per harmonic.

    Raises
    ------
    MismatchError
        The two models have other inputs, outputs or circle rates.
    """
    if tuple(reference.inputs) != tuple(model.inputs) or (
            tuple(reference.outputs) != tuple(model.outputs)):
        raise MismatchError(f"reference model {label} has other inputs/outputs than the model")
    if abs(reference.omega - model.omega) > OMEGA_RTOL * abs(model.omega):
        raise MismatchError(f"reference model {label} has omega {reference.omega:.6g} rad/s, "
                            f"the model {model.omega:.6g} rad/s")
    radii = convergence_radii(model_jacobians(reference, order), model_jacobians(model, order),
                              gamma, rcond)
    return Convergence(label=label, radii=tuple(float(r) for r in radii))


def update(fit: FourierFit, model: Model, previous: Corrections | None = None, *,
           settings: LawSettings | None = None, limits: Mapping[str, float] | None = None,
           reference: Model | None = None, reference_label: str = "the reference model",
           provenance: Mapping[str, Any] | None = None, history: Sequence[Candidate] = (),
           **law: Any) -> UpdateOutcome:
    r"""One learning step in memory: the next corrections from a fit and a model.

    The step of a :class:`~ilctool.workflows.learner.Learner` that flew ``previous``
    (:meth:`~ilctool.workflows.learner.Learner.advance`), its warnings logged.

    Parameters
    ----------
    fit : FourierFit
        Error coefficients of the last iteration (outputs those of the model).
    model : ClosedLoopModel or HarmonicModel
    previous : Corrections, optional
        The corrections flown in the last iteration; zero if omitted.
    settings : LawSettings, optional
        The law (``fixed`` gamma on the measured error or ``kalman`` on the Kalman estimate of
        the repeatable error, its state travelling in the corrections), its method (``pinv``,
        Eq. 25, or the regularised ``cvxpy``) and the monitor. Without it, keyword arguments
        ``gamma`` (default :data:`DEFAULT_GAMMA`), ``method``, ``options`` (the method's),
        ``law``, ``process_noise``, ``model_uncertainty``, ``alpha``, ``on_divergence`` are
        its fields (:func:`~ilctool.workflows.learner.law_settings`).
    limits : mapping, optional
        Hard amplitude limits per input channel, over :data:`DEFAULT_HARD_LIMITS`.
    reference : model, optional
        A second model taken as the truth: report the robust convergence condition.
    provenance : mapping, optional
        Recorded in the corrections.
    history : sequence of Candidate
        Corrections flown before, with their measurements (for ``on_divergence="rollback"``;
        :func:`ilctool.io.corrections_history.history_from_chain`).

    Returns
    -------
    UpdateOutcome

    Raises
    ------
    MismatchError, CorrectionsError, SolverError
        The fit, model and previous corrections do not belong together; bad options.
    LimitError
        The new correction exceeds a hard limit (nothing to write).
    """
    if not isinstance(fit, FourierFit):
        raise TypeError(f"fit must be a FourierFit, got {type(fit).__name__}")
    if not isinstance(model, ClosedLoopModel | HarmonicModel):
        raise TypeError(f"model must be a ClosedLoopModel or HarmonicModel (ilctool.load reads "
                        f"a model file), got {type(model).__name__}")
    if previous is not None and not isinstance(previous, Corrections):
        raise TypeError(f"previous must be Corrections or None, got {type(previous).__name__}")
    s = law_settings(settings, law, gamma=DEFAULT_GAMMA)
    learner = Learner(model, settings=s, previous=previous, history=history,
                      limits=hard_limits(model, limits), report=report_to_log)
    conv = None
    step = learner.advance(fit, provenance=provenance)
    if reference is not None:
        conv = convergence(model, reference, fit.order, s.gamma, _rcond(s), reference_label)
    return outcome_of(step, conv)


def report_to_log(kind: str, text: str) -> None:
    """A learner's warning or note, logged as ``ilctool update`` shows them (stderr)."""
    log.warning("%s: %s", kind, text)


def outcome_of(step: LearnerStep, conv: Convergence | None = None) -> UpdateOutcome:
    """The :class:`UpdateOutcome` of a learner's step."""
    sup = step.supervised
    return UpdateOutcome(result=None if sup is None else sup.update, peaks=step.peaks,
                         warning=step.message, convergence=conv, supervised=sup)


def _rcond(settings: LawSettings) -> float:
    return float(settings.method_options.get("rcond", DEFAULT_RCOND))


@dataclass(frozen=True, eq=False)
class UpdateFiles:
    """What :func:`update_files` computed and wrote."""

    outcome: UpdateOutcome
    fit: FourierFit
    corrections_path: Path
    fit_path: Path | None
    exports: tuple[Path, ...]


def file_ref(path: str | os.PathLike[str]) -> dict[str, str]:
    """A file as provenance names it: its name and sha256."""
    return {"file": Path(path).name, "sha256": sha256_file(path)}


def _reference_model(model: Model, model_path: str | os.PathLike[str],
                     reference_path: str | os.PathLike[str] | None
                     ) -> tuple[Model | None, str]:
    """The model to check robust convergence against: the ``reference_path`` one, or the
    state-space form beside a harmonic form in the model's own file."""
    if reference_path is not None:
        return read_model(reference_path), Path(reference_path).name
    if isinstance(model, HarmonicModel):
        try:
            return read_model(model_path, form="state-space"), "its state-space form"
        except IlcError:
            return None, ""
    return None, ""


@dataclass(frozen=True)
class UpdateRequest:
    """The files of one update over files (:func:`update_files`, ``ilctool update``).

    Attributes
    ----------
    model_path : path
        Closed-loop model file; ``model`` is its content when already read.
    fit_path, log_path : path
        Exactly one: the fit file, or a log fitted here (with ``fit_options``, keyword
        arguments of :func:`ilctool.workflows.fit.fit_log`; the outputs are the model's).
    previous_path : path, optional
        The corrections flown in the last iteration.
    limits : mapping, optional
        Hard amplitude limits per input channel, as for :func:`update`.
    reference_path : path, optional
        A model taken as the truth for the convergence report (default: the state-space form
        beside a harmonic model in ``model_path``, if there is one).
    save_fit : path, optional
        With ``log_path``: also write the fit file.
    exports : sequence of str
        Export formats (:data:`ilctool.io.export.EXPORTS`) written beside the output.
    force : bool
        Overwrite existing outputs.
    history_dir : path, optional
        Directory of earlier corrections files to roll back to (default: the chain of
        ``previous_path`` files, read only for ``on_divergence="rollback"``).
    check_iteration : bool
        Refuse a fit whose flight did not fly ``previous_path`` (:func:`check_flown`).

    Raises
    ------
    ValueError
        Not exactly one of ``fit_path`` and ``log_path``; ``save_fit`` without ``log_path``.
    """

    model_path: str | os.PathLike[str]
    fit_path: str | os.PathLike[str] | None = None
    log_path: str | os.PathLike[str] | None = None
    fit_options: Mapping[str, Any] | None = None
    previous_path: str | os.PathLike[str] | None = None
    model: Model | None = None
    limits: Mapping[str, float] | None = None
    reference_path: str | os.PathLike[str] | None = None
    save_fit: str | os.PathLike[str] | None = None
    exports: Sequence[str] = ()
    force: bool = False
    history_dir: str | os.PathLike[str] | None = None
    check_iteration: bool = True

    def __post_init__(self) -> None:
        if (self.log_path is None) == (self.fit_path is None):
            raise ValueError("give exactly one of fit_path and log_path")
        if self.save_fit is not None and self.log_path is None:
            raise ValueError("save_fit needs log_path")


def update_files(output: str | os.PathLike[str], request: UpdateRequest | None = None, *,
                 settings: LawSettings | None = None, **fields: Any) -> UpdateFiles:
    """One learning step over files (``ilctool update``).

    Fit the log (or read the fit), read the model and the previous corrections, record their
    sha256 in the provenance, take the step of :func:`update`, then write the corrections
    file, its exports and, optionally, the fit. Everything that can fail on bad input runs
    before the first file is written.

    Parameters
    ----------
    output : path
        Corrections file to write.
    request : UpdateRequest, optional
        The files; without it, keyword arguments are its fields.
    settings : LawSettings, optional
        The law and the monitor; without it, law keywords (``gamma``, ``method``,
        ``options``, ``law``, ``process_noise``, ``alpha``, ``on_divergence``) are its fields.

    Raises
    ------
    OutputExistsError
        An output exists and not ``force`` (checked before anything is read).
    OutputError
        An output is one of the inputs (or holds one), whatever ``force`` says.
    MismatchError
        The fit's iteration is not the previous corrections' (with ``check_iteration``).
    IlcError
        As for :func:`update` and the readers; nothing is written then.
    """
    r, s = request_and_settings(UpdateRequest, request, settings, fields, gamma=DEFAULT_GAMMA)
    export_paths = {kind: export_path(kind, output) for kind in r.exports}
    check_outputs([p for p in (output, r.save_fit, *export_paths.values()) if p],
                  force=r.force, inputs=[r.log_path, r.fit_path, r.model_path,
                                         r.previous_path, r.reference_path, r.history_dir])
    model = read_model(r.model_path) if r.model is None else r.model
    if r.log_path is not None:
        from ilctool.workflows.fit import fit_log

        fit = fit_log(Path(r.log_path),
                      **{**dict(r.fit_options or {}), "outputs": tuple(model.outputs)})
        fit_ref: dict[str, Any] = {"file": Path(r.log_path).name,
                                   "sha256": fit.source.get("sha256"), "kind": "log"}
    else:
        assert r.fit_path is not None
        fit = read_fit(r.fit_path)
        fit_ref = file_ref(r.fit_path)
    previous = read_corrections(r.previous_path) if r.previous_path else None
    if r.check_iteration:
        check_flown(fit, previous,
                    fit_name=str(r.fit_path if r.fit_path is not None else r.log_path),
                    previous_name=None if r.previous_path is None else str(r.previous_path))
    provenance = {
        "tool": "ilctool update",
        "fit": fit_ref,
        "model": file_ref(r.model_path),
        "previous": None if r.previous_path is None else file_ref(r.previous_path),
    }
    history = history_for(r.previous_path, r.history_dir, s.on_divergence)
    outcome = update(fit, model, previous, settings=s, limits=r.limits, provenance=provenance,
                     history=history)
    reference, label = _reference_model(model, r.model_path, r.reference_path)
    if reference is not None:
        outcome = replace(outcome, convergence=convergence(model, reference, fit.order, s.gamma,
                                                           _rcond(s), label))
    outcome = with_warnings(outcome, _file_warnings(
        fit, model, Path(r.model_path).name, r.previous_path, r.log_path, r.fit_options,
        outcome))
    rendered = {path: EXPORTS[kind][0](outcome.corrections)
                for kind, path in export_paths.items()}
    fit_written = write_fit(r.save_fit, fit, force=r.force) if r.save_fit else None
    written = write_corrections(output, outcome.corrections, force=r.force)
    exported = tuple(atomic_write_text(path, text, force=r.force)
                     for path, text in rendered.items())
    return UpdateFiles(outcome=outcome, fit=fit, corrections_path=written, fit_path=fit_written,
                       exports=exported)


def _file_warnings(fit: FourierFit, model: Model, model_name: str,
                   previous_path: str | os.PathLike[str] | None,
                   log_path: str | os.PathLike[str] | None,
                   fit_options: Mapping[str, Any] | None, outcome: UpdateOutcome) -> list[str]:
    """What :func:`update_files` found questionable (:mod:`ilctool.workflows.verdicts`): the
    model, error left above the order (a log refitted at a higher order), the fit's own
    warnings, ``--previous`` for a log without an iteration, the monitor's advice."""
    notes = model_warnings(model, model_name, fit.omega, fit.order)
    if log_path is not None and (fit_options or {}).get("order", fit.order) != "auto":
        from ilctool.workflows.fit import fit_log

        try:
            higher = fit_log(Path(log_path), **{**dict(fit_options or {}),
                                                "outputs": tuple(model.outputs),
                                                "order": fit.order + 3})
        except IlcError:  # too few samples for the higher order: nothing to say
            higher = None
        if higher is not None:
            notes += order_warnings(higher, fit.order)
    notes += list(fit.warnings)
    if previous_path is not None:
        note = previous_warning(fit.source, Path(previous_path).name)
        if note is not None:
            notes.append(note)
    return notes + outcome_warnings(outcome)


def check_flown(fit: FourierFit, previous: Corrections | None, *, fit_name: str = "fit",
                previous_name: str | None = None) -> None:
    """Refuse to learn from a flight that did not fly ``previous``.

    The corrections of iteration i (``previous.iteration``) are flown in iteration i, and a
    fit records the iteration of its flight (``source.iteration``, from the log's iteration
    topic). If both are known they must agree; without ``previous`` (start from zero) the
    flight must be iteration 0. A fit without a recorded iteration (a log without an iteration
    topic) is not checked.

    Raises
    ------
    MismatchError
        The iterations disagree; the message names both.
    """
    it = fit.source.get("iteration")
    if not isinstance(it, int) or isinstance(it, bool):
        return
    hint = "give the matching files, or --force-iteration to update anyway"
    if previous is None:
        if it != 0:
            raise MismatchError(
                f"{fit_name}: fit of iteration {it} (flown with the corrections of iteration "
                f"{it}) but no --previous corrections (iteration 0); {hint}")
        return
    if it != previous.iteration:
        raise MismatchError(
            f"{fit_name}: fit of iteration {it} but --previous {previous_name or 'corrections'} "
            f"is iteration {previous.iteration} (flown in iteration {previous.iteration}); "
            f"{hint}")
