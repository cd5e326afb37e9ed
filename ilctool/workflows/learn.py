"""The paper's whole experiment offline: fly, fit, update, repeat (``ilctool learn``).

Each iteration flies the simulator with the current corrections for ``settle + measure`` circles
(paper: wait 2 circles, average 3), writes the log, fits the error of the last ``measure`` circles
and computes the next corrections. Every log, fit and corrections file is kept in the output
directory with an index, ``history.json``. Every update is monitored
(:mod:`ilctool.core.learning.monitor`); an iteration whose error grew against the prediction is
marked in the history (``verdict``, ``action``), and ``on_divergence="rollback"`` goes back to the
best corrections so far.

The noise floor, the error that learning cannot remove, is measured as
corrections learned *without* noise (the scenario with its repeatable disturbances but no noise
or turbulence, :data:`FLOOR_ITERATIONS` iterations at gamma = 1, in ``noise_floor/``), flown
*with* the noise, with the seed of the last iteration. "x times the floor" then compares the
last iteration with the best corrections there are, under the same noise.

With ``directory=None`` nothing is written: each flight is fitted from the simulator's arrays
(:func:`~ilctool.workflows.fit.fit_arrays` on the same samples, stamps and reference rate the log
would hold, so the fits equal those of the logs up to the nanosecond rounding of the stamps),
and the fits and corrections are returned in the :class:`LearnResult`.

>>> run = run_learning(LearnConfig(iterations=3, noise_floor=False))     # doctest: +SKIP
>>> [r.peak_horizontal for r in run.records]                            # doctest: +SKIP
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool._version import package_version
from ilctool.core.learning.monitor import DEFAULT_ALPHA
from ilctool.core.learning.pinv import DEFAULT_GAMMA, DEFAULT_HARD_LIMITS
from ilctool.core.learning.supervised import LawSettings
from ilctool.core.types import ClosedLoopModel, Corrections, FourierFit
from ilctool.errors import OutputExistsError
from ilctool.io.files import (
    dumps,
    sha256_file,
    validate_document,
    write_corrections,
    write_fit,
    write_model,
)
from ilctool.io.outputs import atomic_write_text, prepare_output_dir
from ilctool.rig.parameters import INPUT_NAMES, RigParameters
from ilctool.sim.rig.run import SimConfig, controller_model
from ilctool.sim.scenarios import load_scenario
from ilctool.workflows.fit import fit_log
from ilctool.workflows.learner import Learner
from ilctool.workflows.simulate import fit_flight, fly

if TYPE_CHECKING:
    pass

__all__ = ["DEFAULT_HARD_LIMITS", "INPUT_NAMES", "LearnConfig", "IterationRecord", "LearnResult",
           "learn_into", "run_learning", "FLOOR_ITERATIONS"]

log = logging.getLogger(__name__)

#: Iterations of the noise-free learning that gives the floor's corrections (gamma = 1: the
#: bundled rig's slowest mode contracts by 0.76 per iteration, so 30 leave ~1e-4 of the error).
FLOOR_ITERATIONS = 30
#: Sub-directory of a learn directory holding the noise-floor run.
NOISE_FLOOR_DIR = "noise_floor"


@dataclass(frozen=True)
class LearnConfig:
    """Settings of a learning run (defaults: the paper's)."""

    iterations: int = 10
    gamma: float = DEFAULT_GAMMA
    order: int = 1
    scenario: str = "paper"
    method: str = "pinv"
    seed: int = 0
    settle: int = 2
    measure: int = 3
    log_format: str = "mcap"
    noise_floor: bool = True
    method_options: dict[str, Any] = field(default_factory=dict)
    hard_limits: dict[str, float] = field(default_factory=dict)
    law: str = "fixed"
    process_noise: float | None = None
    on_divergence: str = "warn"
    alpha: float = DEFAULT_ALPHA
    change_at: int | None = None
    change_scenario: str | None = None

    def scenario_at(self, i: int) -> str:
        """The scenario flown in iteration i (``change_scenario`` from ``change_at`` on)."""
        if self.change_at is not None and self.change_scenario and i >= self.change_at:
            return self.change_scenario
        return self.scenario


@dataclass(frozen=True)
class IterationRecord:
    """What one iteration flew and measured (file names ``None`` when run in memory)."""

    iteration: int
    log: str | None
    fit: str | None
    corrections_flown: str | None
    corrections_next: str | None
    norms: dict[str, Any]
    peak_horizontal: float | None
    peak_height: float | None
    measured_norm: float
    predicted_norm: float | None
    wall_time_s: float
    verdict: str | None = None
    action: str | None = None


@dataclass(frozen=True, eq=False)
class LearnResult:
    """A learning run: one record per iteration, the fits and the corrections computed.

    ``corrections[i]`` is the correction computed from ``fits[i]`` (flown in iteration i + 1);
    ``directory`` is ``None`` for a run in memory.
    """

    directory: Path | None
    records: tuple[IterationRecord, ...]
    noise_floor: IterationRecord | None
    fits: tuple[FourierFit, ...] = ()
    corrections: tuple[Corrections, ...] = ()


def _predicted_norm(corr: Corrections | None) -> float | None:
    if corr is None or not corr.predicted:
        return None
    p = corr.predicted
    return float(np.linalg.norm(np.concatenate([np.asarray(p["a0"], float), np.ravel(p["a"]),
                                                np.ravel(p["b"])])))


def _peak_height(fit: FourierFit) -> float | None:
    if fit.peak is None or "w" not in fit.outputs:
        return None
    return float(fit.peak[fit.outputs.index("w")])


def _fly_and_fit(cfg: LearnConfig, corrections: Corrections | None, seed: int,
                 log_path: Path | None, fit_path: Path | None, *,
                 force: bool = False, scenario: Any = None) -> FourierFit:
    """Fly one iteration and fit it: from the log written to ``log_path``, or, with
    ``log_path=None``, from the simulator's arrays as the log would hold them."""
    config = SimConfig(scenario=scenario if scenario is not None else cfg.scenario,
                       circles=cfg.settle + cfg.measure, corrections=corrections, seed=seed)
    flight = fly(config, log_path, fmt=cfg.log_format, force=force)
    if log_path is None:
        return fit_flight(flight, order=cfg.order, circles=cfg.measure, settle=cfg.settle)
    fit = fit_log(log_path, order=cfg.order, circles=cfg.measure, settle=cfg.settle)
    if fit_path is not None:
        write_fit(fit_path, fit, force=force)
    return fit


def _rig_model() -> ClosedLoopModel:
    """The closed-loop model of exactly the controller the simulator flies."""
    return controller_model(RigParameters())


def _log_name(i: int, fmt: str) -> str:
    """``iterNN.mcap``, ``iterNN.bag``, or a bag directory ``iterNN_rosbag2``."""
    return {"mcap": f"iter{i:02d}.mcap", "rosbag1": f"iter{i:02d}.bag"}.get(
        fmt, f"iter{i:02d}_{fmt}")


def run_learning(cfg: LearnConfig, directory: str | os.PathLike[str] | None = None, *,
                 force: bool = False,
                 on_iteration: Callable[[IterationRecord], None] | None = None) -> LearnResult:
    """Run the learning experiment; see the module docstring.

    Parameters
    ----------
    cfg : LearnConfig
    directory : path, optional
        Output directory; must be empty or absent unless ``force``. ``None``: run in memory,
        write nothing.
    on_iteration : callable, optional
        Called with each :class:`IterationRecord` as soon as it is measured (live table).
    """
    out = None if directory is None else Path(directory)
    if out is not None:
        if out.exists() and any(out.iterdir()) and not force:
            raise OutputExistsError(f"{out}: directory is not empty (use --force to reuse it)")
        out.mkdir(parents=True, exist_ok=True)
    history = None if out is None else (lambda recs: _write_history(out, cfg, recs, None))
    records, fits, computed, _ = _learn(cfg, out, cfg.scenario_at, force=force,
                                        on_iteration=on_iteration, history=history)
    floor = None
    if cfg.noise_floor:
        floor = _noise_floor(cfg, out, force=force)
        if out is not None:
            _write_history(out, cfg, records, floor)
    return LearnResult(directory=out, records=tuple(records), noise_floor=floor,
                       fits=tuple(fits), corrections=tuple(computed))


def learn_into(cfg: LearnConfig, directory: str | os.PathLike[str], *, force: bool = False,
               on_start: Callable[[], None] | None = None,
               on_iteration: Callable[[IterationRecord], None] | None = None) -> LearnResult:
    """``ilctool learn``: create the output directory (a non-empty one refused unless
    ``force``, before anything else, :func:`~ilctool.io.outputs.prepare_output_dir`), call
    ``on_start``, then :func:`run_learning` into it."""
    prepare_output_dir(directory, force=force)
    if on_start is not None:
        on_start()
    return run_learning(cfg, directory, force=force, on_iteration=on_iteration)


def _learn(cfg: LearnConfig, out: Path | None, scenario_at: Callable[[int], Any], *,
           force: bool, on_iteration: Callable[[IterationRecord], None] | None = None,
           history: Callable[[list[IterationRecord]], None] | None = None,
           report: int = logging.WARNING
           ) -> tuple[list[IterationRecord], list[FourierFit], list[Corrections], str | None]:
    """Fly, fit and update ``cfg.iterations`` times (in ``out``, or in memory): the records,
    the fits, the corrections computed and the file name of the last one."""
    model = _rig_model()
    model_sha = None
    if out is not None:
        write_model(out / "model.json", model, force=True)
        model_sha = sha256_file(out / "model.json")
    hard = {k: v for k, v in cfg.hard_limits.items() if k in model.inputs}
    learner = Learner(model, settings=LawSettings(
        gamma=cfg.gamma, law=cfg.law, method=cfg.method, method_options=cfg.method_options,
        process_noise=cfg.process_noise, alpha=cfg.alpha, on_divergence=cfg.on_divergence),
        limits=hard, report=lambda kind, text: log.log(report, "%s: %s", kind, text))

    records: list[IterationRecord] = []
    fits: list[FourierFit] = []
    computed: list[Corrections] = []
    corrections: Corrections | None = None
    corr_name: str | None = None
    for i in range(cfg.iterations + 1):
        t0 = time.perf_counter()
        log_name: str | None = _log_name(i, cfg.log_format)
        fit_name: str | None = f"fit{i:02d}.json"
        if out is None:
            log_name = fit_name = None
        fit = _fly_and_fit(cfg, corrections, cfg.seed + i,
                           None if out is None else out / str(log_name),
                           None if out is None else out / str(fit_name), force=force,
                           scenario=scenario_at(i))
        fits.append(fit)
        next_name = None
        verdict = action = None
        if i < cfg.iterations:
            next_name = f"corr{i + 1:02d}.json"
            corr_ref = (None if corr_name is None or out is None else
                        {"file": corr_name, "sha256": sha256_file(out / corr_name)})
            provenance: dict[str, Any] = {"tool": "ilctool learn"}
            if out is not None:
                provenance.update({
                    "fit": {"file": fit_name, "sha256": sha256_file(out / str(fit_name))},
                    "model": {"file": "model.json", "sha256": model_sha},
                    "previous": corr_ref,
                })
            step = learner.advance(fit, provenance=provenance, reference=corr_ref)
            new, verdict, action = step.corrections, step.verdict, step.action
            computed.append(new)
            if out is None:
                next_name = None
            else:
                write_corrections(out / next_name, new, force=force)
        record = IterationRecord(
            iteration=i, log=log_name, fit=fit_name, corrections_flown=corr_name,
            corrections_next=next_name, norms=fit.coefficient_norms(),
            peak_horizontal=fit.peak_horizontal, peak_height=_peak_height(fit),
            measured_norm=fit.norm(), predicted_norm=_predicted_norm(corrections),
            wall_time_s=time.perf_counter() - t0, verdict=verdict, action=action,
        )
        records.append(record)
        if on_iteration is not None:
            on_iteration(record)
        if i < cfg.iterations:
            corrections, corr_name = new, next_name
        if history is not None:
            history(records)
    return records, fits, computed, corr_name


def _noise_floor(cfg: LearnConfig, out: Path | None, *, force: bool) -> IterationRecord:
    """Corrections learned without noise, flown with it (see the module docstring)."""
    sub_dir = None if out is None else out / NOISE_FLOOR_DIR
    if sub_dir is not None:
        sub_dir.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(cfg.scenario)
    clean = scenario.without_noise()
    sub = replace(cfg, iterations=FLOOR_ITERATIONS, gamma=1.0, law="fixed", noise_floor=False,
                  on_divergence="rollback", change_at=None, change_scenario=None)
    # noise-free fits have tiny standard errors: the model's mismatch shows as inconsistency
    # in every iteration, which is expected here and not worth a warning
    _, _, computed, corr_name = _learn(sub, sub_dir, lambda i: clean, force=force,
                                       report=logging.DEBUG)
    t0 = time.perf_counter()
    log_name = f"floor_{_log_name(cfg.iterations, cfg.log_format)}"
    fit_name = "floor.json"
    fit = _fly_and_fit(cfg, computed[-1] if computed else None, cfg.seed + cfg.iterations,
                       None if sub_dir is None else sub_dir / log_name,
                       None if sub_dir is None else sub_dir / fit_name, force=force,
                       scenario=scenario)

    def where(name: str | None) -> str | None:
        return None if out is None or name is None else f"{NOISE_FLOOR_DIR}/{name}"

    return IterationRecord(
        iteration=cfg.iterations, log=where(log_name), fit=where(fit_name),
        corrections_flown=where(corr_name), corrections_next=None,
        norms=fit.coefficient_norms(), peak_horizontal=fit.peak_horizontal,
        peak_height=_peak_height(fit), measured_norm=fit.norm(), predicted_norm=None,
        wall_time_s=time.perf_counter() - t0)


def _write_history(out: Path, cfg: LearnConfig, records: list[IterationRecord],
                   floor: IterationRecord | None) -> None:
    doc = {
        "format": "ilctool.history/1",
        "settings": asdict(cfg),
        "model": "model.json",
        "iterations": [asdict(r) for r in records],
        "noise_floor": asdict(floor) if floor is not None else None,
        "provenance": {"tool": "ilctool learn", "version": package_version()},
    }
    validate_document(doc, "history", str(out / "history.json"))
    atomic_write_text(out / "history.json", dumps(doc), force=True)
