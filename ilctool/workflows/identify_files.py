r"""From flight logs to a model file, by any identification method (``ilctool identify``).

:func:`identify_to_file` is the whole command: it guards the output, flies the excitation set
first when asked (:func:`ilctool.workflows.simulate.fly_excitation`), and identifies by an
experiment method (:func:`identify_files`) or the setpoint reference
(:func:`identify_reference_file`).

:func:`identify_files` reads the logs (:mod:`ilctool.workflows.identify`), identifies the
closed loop's harmonic response :math:`J_k` by one of :data:`METHODS`, compares it with a
reference model when one is given (:func:`comparison`) and writes the model file:

- ``experiments``: least squares on flights with different, known corrections
  (:func:`ilctool.workflows.identify.identify`);
- ``state-space``: least squares on the logged state and inputs
  (:func:`ilctool.rig.identify.identify_state_space`), cross-checked against the logs read
  as correction experiments (prediction NRMSE of the error changes);
- ``rls`` / ``broyden``: refinement of a prior model from consecutive iterations of a learning
  history (:func:`ilctool.core.identification.refinement.refine_jacobians`).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.identification.estimation import JacobianEstimate, prediction_nrmse
from ilctool.core.learning.convergence import (
    convergence_radii,
    full_convergence_radius,
    iterations_to_reduce,
    relative_difference,
)
from ilctool.core.types import ClosedLoopModel, Corrections, HarmonicModel
from ilctool.errors import IdentificationError, IlcError
from ilctool.io.files import read_corrections, read_model, sha256_file, write_model
from ilctool.io.outputs import check_outputs
from ilctool.rig.identify import StateSpaceOptions
from ilctool.workflows._options import check_path, merged
from ilctool.workflows.identify import ZERO, experiments_from_logs, load_corrections_files
from ilctool.workflows.identify_options import (
    DEFAULT_GAMMA,
    METHODS,
    FileIdentifyOptions,
    IdentifyOptions,
)
from ilctool.workflows.identify_reference import (
    POOLS,
    ReferenceOptions,
    ReferenceOutcome,
    identify_reference_file,
)
from ilctool.workflows.setpoint_model import DEFAULT_HARMONICS
from ilctool.workflows.simulate import (
    DESIGNS,
    FORMATS,
    NO_EFFECT,
    RIG_INPUTS,
    ExcitationOptions,
    fly_excitation,
)

__all__ = ["METHODS", "POOLS", "DEFAULT_GAMMA", "DEFAULT_HARMONICS", "DESIGNS", "FORMATS",
           "RIG_INPUTS", "ExcitationOptions", "ExcitationPlan", "FileIdentifyOptions",
           "IdentifyOutcome", "IdentifyRequest", "ReferenceOptions", "ReferenceOutcome",
           "comparison", "convergence_verdict", "identify_files", "identify_reference_file",
           "identify_to_file"]

log = logging.getLogger(__name__)



def comparison(identified: Sequence[np.ndarray], reference: Sequence[np.ndarray], gamma: float,
               full: np.ndarray | None = None) -> dict[str, Any]:
    """Identified vs reference J_k: relative difference and the robust convergence radii.

    ``rho_reference_true``: spectral radius of ``I - gamma J_ref pinv(J_id)`` (learning with the
    identified model if the reference were the truth); ``rho_identified_true``: of
    ``I - gamma J_id pinv(J_ref)`` (learning with the reference model if the identified one is
    the truth). With the full maneuver Jacobian (``full``), also the radius over all harmonics
    with their coupling for each model.
    """
    out: dict[str, Any] = {
        "gamma": gamma,
        "relative_difference": [relative_difference(a, b)
                                for a, b in zip(identified, reference, strict=True)],
        "rho_reference_true": convergence_radii(reference, identified, gamma),
        "rho_identified_true": convergence_radii(identified, reference, gamma),
        "rho_identified_self": convergence_radii(identified, identified, gamma),
    }
    if full is not None:
        out["rho_full_with_identified"] = full_convergence_radius(full, identified, gamma)
        out["rho_full_with_reference"] = full_convergence_radius(full, reference, gamma)
    return out


@dataclass(frozen=True, eq=False)
class IdentifyOutcome:
    """What :func:`identify_files` identified and wrote.

    Attributes
    ----------
    harmonic : HarmonicModel
        The identified harmonic form (as written).
    state_model : ClosedLoopModel or None
        The state-space form (``state-space`` method).
    state_fit : object or None
        The :class:`~ilctool.rig.identify.StateSpaceFit` (``state-space`` method).
    estimate : JacobianEstimate or None
        The least-squares estimate (``experiments`` method).
    comparison : dict or None
        :func:`comparison` with the reference model.
    cross_check : list or None
        ``state-space``: prediction NRMSE per harmonic on the logs as correction experiments.
    path : Path
        The model file written.
    jacobians_se : list
        Standard errors of each ``J_k`` (``None`` where unknown).
    logs : tuple of str
        The logs read (with the excitation set's, when it was flown first).
    flights : tuple of ExcitationFlight
        The excitation set flown first (:func:`identify_to_file`).
    """

    harmonic: HarmonicModel
    state_model: ClosedLoopModel | None
    state_fit: Any
    estimate: JacobianEstimate | None
    comparison: dict[str, Any] | None
    cross_check: list[float | None] | None
    path: Path
    jacobians_se: list[np.ndarray | None] = field(default_factory=list)
    logs: tuple[str, ...] = ()
    flights: tuple[Any, ...] = ()


_IDENTIFY_FIELDS = tuple(f.name for f in fields(IdentifyOptions))


def _cross_check(harmonic: HarmonicModel, logs: Sequence[str | os.PathLike[str]],
                 options: FileIdentifyOptions, flown: Mapping[str, str | Corrections],
                 corr_paths: Sequence[str | os.PathLike[str]]) -> list[float | None] | None:
    """Prediction NRMSE of the state-space J_k on the logs read as correction experiments
    (None when the logs cannot be read as such or do not vary)."""
    try:
        experiments, _ = experiments_from_logs(
            logs, corrections=load_corrections_files(corr_paths), flown=flown,
            options=options.reading())
    except IlcError as err:
        log.info("no harmonic cross-check: %s", err)
        return None
    if len(experiments) < 2 or tuple(experiments[0].fit.outputs) != tuple(harmonic.outputs):
        return None
    return prediction_nrmse(harmonic.jacobians(options.order), experiments)


def identify_files(
    output: str | os.PathLike[str],
    logs: Sequence[str | os.PathLike[str]],
    *,
    corrections: Sequence[str | os.PathLike[str]] = (),
    flown: Mapping[str, str | Corrections] | None = None,
    options: FileIdentifyOptions | None = None,
    force: bool = False,
    progress: Callable[[str], None] | None = None,
    **changes: Any,
) -> IdentifyOutcome:
    """Identify the closed loop from the logs by ``options.method`` and write the model file.

    Parameters
    ----------
    output : path
        The model file to write.
    logs : sequence of paths
        The flights.
    corrections : sequence of paths
        Corrections files the logs may have flown (matched by sha256).
    flown : mapping, optional
        Explicit assignments, as for
        :func:`~ilctool.workflows.identify.experiments_from_logs`.
    options : FileIdentifyOptions, optional
        The options of ``ilctool identify`` (see :data:`METHODS` and the module docstring);
        ``prior_path`` is needed by ``rls`` and ``broyden``.
    force : bool
        Replace an existing ``output``.
    progress : callable, optional
        Called with a one-line description of each log read.
    **changes
        Fields of :class:`FileIdentifyOptions` overriding those of ``options``.

    Raises
    ------
    TypeError
        An unknown keyword argument or an option of the wrong type.
    OutputExistsError
        ``output`` exists and not ``force`` (checked first).
    OutputError
        ``output`` is one of the input files, whatever ``force`` says (checked first).
    IdentificationError
        Unknown method, no prior for a refinement, a reference model with other inputs or
        outputs, and the failures of the identification itself.
    """
    opts = merged(FileIdentifyOptions, options, changes, "identify_files")
    method, order, prior_path = opts.method, opts.order, opts.prior_path
    reference_path = opts.reference_path
    check_outputs([output], force=force, inputs=[
        *logs, *corrections, prior_path, reference_path,
        *(v for v in (flown or {}).values() if isinstance(v, (str, os.PathLike)) and v != ZERO)])
    if method in ("rls", "broyden") and prior_path is None:
        raise IdentificationError(f"method {method} needs a prior model")
    flown = dict(flown or {})
    provenance: dict[str, Any] = {
        "tool": "ilctool identify", "method": method,
        "logs": [{"file": Path(p).name, "sha256": sha256_file(p)} for p in logs
                 if Path(p).exists()],
    }

    estimate: JacobianEstimate | None = None
    state_model: ClosedLoopModel | None = None
    state_fit: Any = None
    check: list[float | None] | None = None
    parameters: dict[str, Any] = {}
    if method == "state-space":
        from ilctool.rig.identify import identify_state_space
        from ilctool.workflows.identify import state_segments_from_logs

        data = state_segments_from_logs(logs, input_kind=opts.input_kind,
                                        topic_map=opts.topic_map, progress=progress)
        state_fit = identify_state_space(
            data.segments, data.sample_s, states=data.states, inputs=data.inputs,
            outputs=opts.outputs, omega=data.omega, provenance=provenance,
            options=StateSpaceOptions(input_kind=opts.input_kind,
                                      disturbance_order=opts.disturbance_order,
                                      harmonic_order=order, hold_phase=opts.hold_phase,
                                      no_effect=opts.no_effect))
        report = state_fit.report()
        parameters["identification"] = report
        harmonic = state_fit.harmonic
        state_model = state_fit.model
        check = _cross_check(harmonic, logs, opts, flown, corrections)
        if check is not None:
            report["harmonic_prediction_nrmse"] = check
    elif method == "experiments":
        from ilctool.workflows.identify import identify

        ident = identify(logs, corrections, flown=flown,
                         options=IdentifyOptions(**{name: getattr(opts, name)
                                                    for name in _IDENTIFY_FIELDS}),
                         provenance=provenance, progress=progress)
        estimate, harmonic = ident.estimate, ident.model
        parameters["identification"] = dict(harmonic.parameters["identification"])
    else:
        from ilctool.core.identification.refinement import refine_jacobians
        from ilctool.core.learning.pinv import model_jacobians
        from ilctool.workflows.identify import experiments_from_logs, load_corrections_files

        assert prior_path is not None
        experiments, how = experiments_from_logs(
            logs, corrections=load_corrections_files(corrections), flown=flown,
            options=opts.reading(), progress=progress)
        prior = read_model(prior_path)
        Js = model_jacobians(prior, order)
        se = None
        if isinstance(prior, HarmonicModel) and prior.J_se is not None and \
                prior.J0_se is not None:
            se = [np.array(prior.J0_se)] + [np.array(prior.J_se[k]) for k in range(order)]
        ref = refine_jacobians(Js, experiments, method=method, jacobians_se=se,
                               forgetting=opts.forgetting)
        m, p = len(prior.inputs), len(prior.outputs)
        J_se = None if ref.jacobians_se is None else np.array(ref.jacobians_se[1:]).reshape(
            order, 2 * p, 2 * m)
        parameters["identification"] = {
            "method": method, "prior": Path(prior_path).name,
            "pairs_used": list(ref.pairs_used), "how": how, **dict(ref.info)}
        harmonic = HarmonicModel(
            omega=prior.omega, inputs=prior.inputs, outputs=prior.outputs,
            J0=ref.jacobians[0], J=np.array(ref.jacobians[1:]).reshape(order, 2 * p, 2 * m),
            J0_se=None if ref.jacobians_se is None else ref.jacobians_se[0], J_se=J_se,
            method=method, provenance=provenance)

    Js_id = harmonic.jacobians(harmonic.order)
    se_id: list[np.ndarray | None] = [None] * len(Js_id)
    if harmonic.J_se is not None and harmonic.J0_se is not None:
        se_id = [np.array(harmonic.J0_se), *(np.array(s) for s in harmonic.J_se)]
    cmp = None
    if reference_path is not None:
        from ilctool.core.learning.pinv import model_jacobians

        reference = read_model(reference_path)
        if tuple(reference.inputs) != tuple(harmonic.inputs) or \
                tuple(reference.outputs) != tuple(harmonic.outputs):
            raise IdentificationError(
                f"reference model {Path(reference_path).name} has inputs "
                f"{list(reference.inputs)} and outputs {list(reference.outputs)}, the "
                f"identified {list(harmonic.inputs)} and {list(harmonic.outputs)}")
        Js_ref = model_jacobians(reference, harmonic.order)
        full = estimate.full if estimate is not None else None
        cmp = comparison(Js_id, Js_ref, opts.gamma, full)
        cmp["reference"] = {"file": Path(reference_path).name,
                            "sha256": sha256_file(reference_path)}
        parameters["comparison"] = cmp

    harmonic = HarmonicModel(
        omega=harmonic.omega, inputs=harmonic.inputs, outputs=harmonic.outputs,
        J0=harmonic.J0, J=harmonic.J, J0_se=harmonic.J0_se, J_se=harmonic.J_se,
        method=harmonic.method if method != "experiments" else "correction-experiments",
        parameters=parameters, provenance=provenance)
    if state_model is not None:
        state_model = ClosedLoopModel(
            A_cl=state_model.A_cl, B=state_model.B, C=state_model.C, omega=state_model.omega,
            states=state_model.states, inputs=state_model.inputs, outputs=state_model.outputs,
            A=state_model.A, K=state_model.K, parameters=parameters, provenance=provenance)
        path = write_model(output, state_model, harmonic=harmonic, force=force)
    else:
        path = write_model(output, harmonic, force=force)
    return IdentifyOutcome(harmonic=harmonic, state_model=state_model, state_fit=state_fit,
                           estimate=estimate, comparison=cmp, cross_check=check, path=path,
                           jacobians_se=se_id, logs=tuple(str(p) for p in logs))


def convergence_verdict(rho: float) -> str:
    """What a convergence radius means for learning: ``does not converge`` or how many
    iterations divide the error by ten."""
    if rho >= 1.0:
        return "does not converge"
    return f"error /10 in {iterations_to_reduce(rho):.1f} iterations"


# ------------------------------------------------------------------------------------------
# the whole command
# ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ExcitationPlan:
    """The excitation set to fly before identifying (``--fly-excitation``).

    Parameters
    ----------
    directory : path
        Where the corrections files and logs go (as given: it is named in the progress).
    flight : ExcitationOptions
        The perturbation set and the flights (its ``base`` is read from ``about``; the inputs
        the identification assumes without effect are flown with amplitude 0).
    about : path, optional
        Corrections to perturb about (the operating point; default zero corrections).
    inert_default : bool
        No ``no_effect`` was given: the rig's channels that move no error
        (:data:`~ilctool.workflows.simulate.NO_EFFECT`) are neither excited nor identified,
        unless ``flight.amplitudes`` names them.
    """

    directory: str | os.PathLike[str]
    flight: ExcitationOptions = field(default_factory=ExcitationOptions)
    about: str | os.PathLike[str] | None = None
    inert_default: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.flight, ExcitationOptions):
            raise TypeError(f"flight must be ExcitationOptions, got "
                            f"{type(self.flight).__name__}")
        check_path(self, "directory")
        check_path(self, "about")


@dataclass(frozen=True)
class IdentifyRequest:
    """Everything ``ilctool identify`` does, as one checked value.

    Parameters
    ----------
    output : path
        The model file to write.
    logs : tuple of str
        The logs (``--method reference`` with a trajectory: ``LOG=S`` items as given).
    corrections : tuple of str
        Corrections files the logs may have flown.
    flown : mapping log -> corrections file or ``"zero"``
        Explicit assignments.
    options : FileIdentifyOptions
        The experiment method and its options (unused by ``--method reference``).
    reference : ReferenceOptions, optional
        Given: identify by ``--method reference`` instead.
    excitation : ExcitationPlan, optional
        Fly the excitation set first and identify from its logs too.
    guard : tuple of str
        Further files read (a topic map file): ``output`` must not be one of them.
    force : bool
        Replace existing files.
    """

    output: str | os.PathLike[str]
    logs: tuple[str, ...] = ()
    corrections: tuple[str, ...] = ()
    flown: Mapping[str, str] = field(default_factory=dict)
    options: FileIdentifyOptions = field(default_factory=FileIdentifyOptions)
    reference: ReferenceOptions | None = None
    excitation: ExcitationPlan | None = None
    guard: tuple[str | os.PathLike[str] | None, ...] = ()
    force: bool = False

    def __post_init__(self) -> None:
        for name, kind in (("options", FileIdentifyOptions), ("reference", ReferenceOptions),
                           ("excitation", ExcitationPlan)):
            value = getattr(self, name)
            if value is not None and not isinstance(value, kind):
                raise TypeError(f"{name} must be {kind.__name__}, got {type(value).__name__}")
        object.__setattr__(self, "logs", tuple(str(p) for p in self.logs))
        object.__setattr__(self, "corrections", tuple(str(p) for p in self.corrections))

    def inputs(self) -> list[str | os.PathLike[str] | None]:
        """Every file the command reads (what ``output`` must not replace)."""
        opts, plan = self.options, self.excitation
        ref = self.reference.reference_path if self.reference is not None else None
        return [*self.logs, *(part for item in self.logs for part in item.split("=")),
                *self.flown.values(), *self.corrections, opts.prior_path, opts.reference_path,
                ref, *self.guard, *((plan.directory, plan.about) if plan is not None else ())]


def _fly(plan: ExcitationPlan, options: FileIdentifyOptions, force: bool,
         say: Callable[[str], None]) -> tuple[list[Any], FileIdentifyOptions]:
    """Fly the excitation set of ``plan``; the options with the no-effect inputs it chose."""
    amplitudes = dict(plan.flight.amplitudes or {})
    if plan.inert_default:  # the rig's channels that move nothing, unless excited
        options = replace(options, no_effect=tuple(n for n in NO_EFFECT if n not in amplitudes))
        if options.no_effect:
            say(f"not exciting {', '.join(options.no_effect)}: no effect on the rig's errors "
                "(--no-effect none excites every channel)")
    base = None if plan.about is None else read_corrections(plan.about)
    flight = plan.flight
    say(f"flying the excitation set ({flight.design}, order {flight.order}"
        f"{'' if base is None else f', about {plan.about}'}) in {plan.directory} ...")
    flights = fly_excitation(
        plan.directory, force=force,
        options=replace(flight, base=base, amplitudes={
            **amplitudes, **{n: 0.0 for n in options.no_effect}}),
        progress=lambda f: say(f"  flew {f.log.name}: {', '.join(f.perturbed) or 'baseline'}"))
    return flights, options


def identify_to_file(request: IdentifyRequest, *,
                     progress: Callable[[str], None] | None = None
                     ) -> IdentifyOutcome | ReferenceOutcome:
    """``ilctool identify``: guard the output, fly the excitation set if asked, identify by
    the request's method and write the model file.

    Parameters
    ----------
    request : IdentifyRequest
    progress : callable, optional
        Called with one line per step (the flights flown, each log read).

    Returns
    -------
    IdentifyOutcome or ReferenceOutcome
        The latter for ``--method reference`` (``request.reference``).

    Raises
    ------
    OutputExistsError, OutputError
        The output exists (without ``force``) or is an input (before any work).
    IlcError
        From flying, reading and identifying.
    """
    def say(text: str) -> None:
        if progress is not None:
            progress(text)

    check_outputs([request.output], force=request.force, inputs=request.inputs())
    if request.reference is not None:
        return identify_reference_file(request.output, request.logs, options=request.reference,
                                       force=request.force)
    logs, corrections = list(request.logs), list(request.corrections)
    options = request.options
    flights: list[Any] = []
    if request.excitation is not None:
        flights, options = _fly(request.excitation, options, request.force, say)
        logs += [str(f.log) for f in flights]
        corrections += [str(f.corrections) for f in flights]
    done = identify_files(request.output, logs, corrections=corrections,
                          flown=dict(request.flown), options=options, force=request.force,
                          progress=say)
    return replace(done, flights=tuple(flights))
