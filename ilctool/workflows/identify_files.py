r"""From flight logs to a model file, by any identification method (``ilctool identify``).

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
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.identification.estimation import JacobianEstimate
from ilctool.core.learning.convergence import (
    convergence_radii,
    full_convergence_radius,
    relative_difference,
)
from ilctool.core.types import ClosedLoopModel, Corrections, HarmonicModel
from ilctool.errors import IdentificationError, IlcError
from ilctool.io.topics import TopicMap

__all__ = ["METHODS", "IdentifyOutcome", "comparison", "identify_files"]

log = logging.getLogger(__name__)

#: Identification methods of :func:`identify_files`.
METHODS = ("experiments", "state-space", "rls", "broyden")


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
    """

    harmonic: HarmonicModel
    state_model: ClosedLoopModel | None
    state_fit: Any
    estimate: JacobianEstimate | None
    comparison: dict[str, Any] | None
    cross_check: list[float | None] | None
    path: Path
    jacobians_se: list[np.ndarray | None] = field(default_factory=list)


def _cross_check(harmonic: HarmonicModel, logs: Sequence[str | os.PathLike[str]], order: int,
                 circles: int, settle: int, tmap: TopicMap | None, outputs: Sequence[str],
                 hold_phase: str, flown: Mapping[str, str | Corrections],
                 corr_paths: Sequence[str | os.PathLike[str]]) -> list[float | None] | None:
    """Prediction NRMSE of the state-space J_k on the logs read as correction experiments
    (None when the logs cannot be read as such or do not vary)."""
    from ilctool.core.identification.estimation import prediction_nrmse
    from ilctool.workflows.identify import experiments_from_logs, load_corrections_files

    try:
        experiments, _ = experiments_from_logs(
            logs, order=order, circles=circles, settle=settle,
            corrections=load_corrections_files(corr_paths), flown=flown, topic_map=tmap,
            outputs=outputs, hold_phase=hold_phase)
    except IlcError as err:
        log.info("no harmonic cross-check: %s", err)
        return None
    if len(experiments) < 2 or tuple(experiments[0].fit.outputs) != tuple(harmonic.outputs):
        return None
    return prediction_nrmse(harmonic.jacobians(order), experiments)


def identify_files(
    output: str | os.PathLike[str],
    logs: Sequence[str | os.PathLike[str]],
    *,
    method: str = "experiments",
    corrections: Sequence[str | os.PathLike[str]] = (),
    flown: Mapping[str, str | Corrections] | None = None,
    order: int = 1,
    circles: int = 3,
    settle: int = 2,
    outputs: Sequence[str] = ("u", "v", "w"),
    topic_map: TopicMap | None = None,
    hold_phase: str = "middle",
    no_effect: Sequence[str] = (),
    structured: bool = False,
    cross_harmonics: bool = False,
    input_kind: str = "closed-loop",
    disturbance_order: int = 1,
    prior_path: str | os.PathLike[str] | None = None,
    forgetting: float = 1.0,
    reference_path: str | os.PathLike[str] | None = None,
    gamma: float = 0.3,
    force: bool = False,
    progress: Callable[[str], None] | None = None,
) -> IdentifyOutcome:
    """Identify the closed loop from the logs by ``method`` and write the model file.

    The options are those of ``ilctool identify`` (see :data:`METHODS` and the module
    docstring); ``prior_path`` is needed by ``rls`` and ``broyden``.

    Raises
    ------
    OutputExistsError
        ``output`` exists and not ``force`` (checked first).
    OutputError
        ``output`` is one of the input files, whatever ``force`` says (checked first).
    IdentificationError
        Unknown method, no prior for a refinement, a reference model with other inputs or
        outputs, and the failures of the identification itself.
    """
    from ilctool.io.files import read_model, sha256_file, write_model
    from ilctool.io.outputs import check_outputs
    from ilctool.workflows.identify import ZERO

    check_outputs([output], force=force, inputs=[
        *logs, *corrections, prior_path, reference_path,
        *(v for v in (flown or {}).values() if isinstance(v, (str, os.PathLike)) and v != ZERO)])
    if method not in METHODS:
        raise IdentificationError(f"unknown identification method {method!r}; choose one of: "
                                  f"{', '.join(METHODS)}")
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

        data = state_segments_from_logs(logs, input_kind=input_kind, topic_map=topic_map,
                                        progress=progress)
        state_fit = identify_state_space(
            data.segments, data.sample_s, states=data.states, inputs=data.inputs,
            outputs=outputs, omega=data.omega, input_kind=input_kind,
            disturbance_order=disturbance_order, harmonic_order=order, hold_phase=hold_phase,
            no_effect=no_effect, provenance=provenance)
        report = state_fit.report()
        parameters["identification"] = report
        harmonic = state_fit.harmonic
        state_model = state_fit.model
        check = _cross_check(harmonic, logs, order, circles, settle, topic_map, outputs,
                             hold_phase, flown, corrections)
        if check is not None:
            report["harmonic_prediction_nrmse"] = check
    elif method == "experiments":
        from ilctool.workflows.identify import identify

        ident = identify(logs, corrections, order=order, circles=circles, settle=settle,
                         flown=flown, topic_map=topic_map, outputs=outputs,
                         hold_phase=hold_phase, no_effect=no_effect, structured=structured,
                         cross_harmonics=cross_harmonics, provenance=provenance,
                         progress=progress)
        estimate, harmonic = ident.estimate, ident.model
        parameters["identification"] = dict(harmonic.parameters["identification"])
    else:
        from ilctool.core.identification.refinement import refine_jacobians
        from ilctool.core.learning.pinv import model_jacobians
        from ilctool.workflows.identify import experiments_from_logs, load_corrections_files

        assert prior_path is not None
        experiments, how = experiments_from_logs(
            logs, order=order, circles=circles, settle=settle,
            corrections=load_corrections_files(corrections), flown=flown,
            topic_map=topic_map, outputs=outputs, hold_phase=hold_phase, progress=progress)
        prior = read_model(prior_path)
        Js = model_jacobians(prior, order)
        se = None
        if isinstance(prior, HarmonicModel) and prior.J_se is not None and \
                prior.J0_se is not None:
            se = [np.array(prior.J0_se)] + [np.array(prior.J_se[k]) for k in range(order)]
        ref = refine_jacobians(Js, experiments, method=method, jacobians_se=se,
                               forgetting=forgetting)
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
        cmp = comparison(Js_id, Js_ref, gamma, full)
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
                           jacobians_se=se_id)
