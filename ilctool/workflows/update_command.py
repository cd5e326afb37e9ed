"""``ilctool update`` as one workflow: the outputs guarded, the model read, the update of its kind.

:func:`run_update` takes what the command line was given (:class:`UpdateCommand`), refuses
outputs that exist or are inputs before anything is read, reads the model and runs the update
its inputs call for: :func:`ilctool.workflows.update.update_files` for a model of rig inputs,
:func:`ilctool.workflows.setpoint_learning.update_setpoints` for a setpoint-offset model. Both
are one step of a :class:`~ilctool.workflows.learner.Learner`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ilctool.core.learning.monitor import DEFAULT_ALPHA
from ilctool.core.learning.supervised import LawSettings
from ilctool.core.types import FourierFit, HarmonicModel
from ilctool.errors import MismatchError
from ilctool.io.export import export_path
from ilctool.io.files import read_corrections, read_model
from ilctool.io.outputs import check_outputs
from ilctool.workflows.setpoint_model import is_setpoint_model
from ilctool.workflows.update import (
    DEFAULT_GAMMA,
    DEFAULT_RCOND,
    Model,
    UpdateOutcome,
    UpdateRequest,
    update_files,
)

__all__ = ["NameValues", "UpdateCommand", "UpdateRun", "UsageProblem", "run_update"]


class UsageProblem(ValueError):
    """Options that do not go with the model given (the command line shows a usage error)."""


#: ``names(items, option, allowed)``: repeated ``NAME=VALUE`` options parsed against the
#: names allowed (the command line's parser, which shows a bad one as a usage error).
NameValues = Callable[[Any, str, Any], dict[str, float]]


@dataclass(frozen=True)
class UpdateCommand:
    """What ``ilctool update`` was given (:func:`run_update`).

    The law's options are those of :func:`update` (``cvxpy``'s as the command line gives
    them: ``lam``, ``smoothness``, ``bounds``, ``trust_region``, ``weights``); ``limits``,
    ``bounds`` and ``weights`` are ``NAME=VALUE`` strings parsed by ``names`` against the
    model's inputs and outputs. ``fit_options`` and ``read_options`` give the keyword
    arguments of :func:`~ilctool.workflows.fit.fit_log` (a log and a model of rig inputs) and
    of :func:`~ilctool.workflows.setpoint_learning.read_flight` (setpoint offsets) when
    asked, once the model says which. ``guarded`` are more inputs no output may be.
    """

    output: str
    model_path: str
    names: NameValues
    log_path: str | None = None
    fit_path: str | None = None
    previous_path: str | None = None
    history_dir: str | None = None
    reference_path: str | None = None
    save_fit: str | None = None
    exports: tuple[str, ...] = ()
    force: bool = False
    check_iteration: bool = True
    guarded: tuple[str | os.PathLike[str] | None, ...] = ()
    fit_options: Callable[[], Mapping[str, Any]] | None = None
    read_options: Callable[[], Mapping[str, Any]] | None = None
    trajectory: Any = None
    frame: str = "inertial"
    order: int | str = 1
    max_gap_s: float = 0.25
    gamma: float = DEFAULT_GAMMA
    law: str = "fixed"
    process_noise: float | None = None
    alpha: float | None = None
    on_divergence: str = "warn"
    method: str = "pinv"
    rcond: float = DEFAULT_RCOND
    lam: float | None = None
    smoothness: float = 0.0
    bounds: tuple[str, ...] = ()
    trust_region: float | None = None
    weights: tuple[str, ...] = ()
    limits: tuple[str, ...] = ()


@dataclass(frozen=True, eq=False)
class UpdateRun:
    """What :func:`run_update` did: ``setpoints`` tells the kind of model (setpoint offsets
    of a nominal path, else rig inputs); ``exports`` the export files written."""

    outcome: UpdateOutcome
    fit: FourierFit
    setpoints: bool
    exports: tuple[Path, ...] = ()


def _method_options(cmd: UpdateCommand, model: Model) -> dict[str, Any]:
    options: dict[str, Any] = {"rcond": cmd.rcond}
    if cmd.method == "cvxpy":
        weight_map = cmd.names(cmd.weights, "--weight", model.outputs)
        options.update({
            "smoothness": cmd.smoothness,
            "bounds": cmd.names(cmd.bounds, "--bound", model.inputs),
            "trust_region": cmd.trust_region,
            "output_weights": [weight_map.get(n, 1.0) for n in model.outputs],
        })
        if cmd.lam is not None:
            options["lambda"] = cmd.lam
    elif cmd.bounds or cmd.trust_region is not None or cmd.weights or cmd.lam is not None:
        raise UsageProblem("--bound, --trust-region, --weight and --lambda need --method cvxpy")
    return options


def run_update(cmd: UpdateCommand) -> UpdateRun:
    """``ilctool update``: guard the outputs, read the model, then the update of its kind
    (:func:`update_files` for rig inputs, :func:`~ilctool.workflows.setpoint_learning.
    update_setpoints` for setpoint offsets).

    Raises
    ------
    UsageProblem
        An option the model rules out (a trajectory or ``--fit`` with setpoint offsets, an
        export of them, cvxpy's options without cvxpy).
    IlcError
        As the update; nothing is written then.
    """
    check_outputs([cmd.output, cmd.save_fit,
                   *(export_path(kind, cmd.output) for kind in cmd.exports)],
                  force=cmd.force, inputs=[cmd.log_path, cmd.fit_path, cmd.model_path,
                                           cmd.previous_path, cmd.reference_path, *cmd.guarded])
    model = read_model(cmd.model_path)
    setpoints = is_setpoint_model(model)
    if cmd.trajectory is not None and not setpoints:
        raise UsageProblem("--nominal TRAJ.csv (a trajectory flown once) is learned with a "
                           "setpoint-offset model (identify --method reference)")
    if not setpoints and cmd.previous_path is not None:
        prev = read_corrections(cmd.previous_path)
        if prev.nominal:
            raise MismatchError(f"{cmd.model_path}: model inputs ({', '.join(model.inputs)}) "
                                f"differ from the setpoint offsets ({', '.join(prev.inputs)}) "
                                f"of {cmd.previous_path}")
    fit_options = (cmd.fit_options() if cmd.fit_options is not None and cmd.log_path is not None
                   and not setpoints else None)
    settings = LawSettings(gamma=cmd.gamma, law=cmd.law, method=cmd.method,
                           method_options=_method_options(cmd, model),
                           process_noise=cmd.process_noise, on_divergence=cmd.on_divergence,
                           alpha=DEFAULT_ALPHA if cmd.alpha is None else cmd.alpha)
    limits = cmd.names(cmd.limits, "--limit", model.inputs)
    if setpoints:
        from ilctool.workflows.setpoint_learning import SetpointUpdate, update_setpoints

        if cmd.log_path is None:
            raise UsageProblem("a setpoint-offset model learns from LOG, not --fit")
        if cmd.exports:
            raise UsageProblem("setpoint offsets: use ilctool export CORR --format setpoints")
        outcome, fit, _ = update_setpoints(cmd.output, SetpointUpdate(
            log_path=cmd.log_path, model_path=cmd.model_path,
            model=model if isinstance(model, HarmonicModel) else None,
            previous_path=cmd.previous_path, order=cmd.order, frame=cmd.frame,
            read_options=None if cmd.read_options is None else cmd.read_options(),
            limits=limits, save_fit=cmd.save_fit, force=cmd.force, history_dir=cmd.history_dir,
            trajectory=cmd.trajectory, max_gap_s=cmd.max_gap_s), settings=settings)
        return UpdateRun(outcome=outcome, fit=fit, setpoints=True)
    done = update_files(cmd.output, UpdateRequest(
        model_path=cmd.model_path, model=model, fit_path=cmd.fit_path, log_path=cmd.log_path,
        fit_options=fit_options, previous_path=cmd.previous_path, limits=limits,
        reference_path=cmd.reference_path, save_fit=cmd.save_fit, exports=cmd.exports,
        force=cmd.force, history_dir=cmd.history_dir, check_iteration=cmd.check_iteration),
        settings=settings)
    return UpdateRun(outcome=done.outcome, fit=done.fit, setpoints=False, exports=done.exports)
