r"""``ilctool learn --vehicle quad``: the user's loop on the bundled quad, through the files.

Each iteration is what a user of a real flight stack runs
(:mod:`ilctool.workflows.setpoint_learning`):

1. iteration 0 flies the nominal path (``circle``, ``figure8``, ``lissajous`` or a ``t,x,y,z``
   CSV) and ``identify --method reference`` makes the model from that first flight only;
2. ``update LOG --model --previous`` measures the error against the nominal path and writes
   ``corr<i>.json``;
3. ``export corr<i>.json --format setpoints`` writes ``path<i>.csv``;
4. the quad flies ``path<i>.csv`` (row 0 = phase 0) and logs ``flight<i>.mcap``.

:func:`noise_floor` is the error learning cannot remove: corrections learned the same way on
noise-free flights (the scenario without noise and turbulence), then flown with them.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool.core.learning.supervised import LawSettings
from ilctool.core.types import FourierFit
from ilctool.errors import OutputExistsError
from ilctool.io.files import read_corrections, write_model
from ilctool.io.outputs import prepare_output_dir
from ilctool.sim.quad.scenarios import load_quad_scenario
from ilctool.workflows.learner import request_and_settings
from ilctool.workflows.one_pass import learn_one_pass
from ilctool.workflows.quad import fly_quad, load_setpoints, path_source, quad_config
from ilctool.workflows.setpoint_learning import (
    SetpointUpdate,
    _nominal_from,
    error_fit,
    export_corrections,
    nominal_of,
    read_flight,
    update_setpoints,
)
from ilctool.workflows.setpoint_model import identify_reference

if TYPE_CHECKING:
    from ilctool.core.learning.supervised import LawSettings
    from ilctool.sim.quad.scenarios import QuadScenario
    from ilctool.workflows.one_pass import OnePassOptions, PassFlight, PassLearning

__all__ = ["FLOOR_OPTIONS", "QuadIteration", "QuadLearnOptions", "QuadLearning", "learn_quad",
           "learn_pass_into", "learn_quad_with_floor", "noise_floor", "noise_free",
           "path_order"]


@dataclass(frozen=True)
class QuadIteration:
    """One flight of the loop: its RMS 3-D error against the nominal path (m), its files
    (``corrections``: those flown, ``setpoints``: their table) and the monitor's verdict on it
    and action of the update learned from it
    (:class:`~ilctool.core.learning.supervised.SupervisedResult`; ``None`` for the last flight, no
    update learned from it)."""

    iteration: int
    rms_m: float
    log: Path
    corrections: Path | None
    setpoints: Path | None
    verdict: str | None = None
    action: str | None = None


@dataclass(frozen=True)
class QuadLearning:
    """The loop: the iterations, the model file and the order learned."""

    iterations: tuple[QuadIteration, ...]
    model: Path
    order: int

    @property
    def rms(self) -> list[float]:
        return [it.rms_m for it in self.iterations]


def path_order(points: list[Any]) -> int:
    """The highest harmonic a reference contains (of the identification's points)."""
    return max((int(p.k) for p in points), default=1)


def _rms(fit: FourierFit) -> float:
    return float(np.sqrt(np.sum(np.asarray(fit.rms) ** 2)))


@dataclass(frozen=True)
class QuadLearnOptions:
    """How :func:`learn_quad` flies and learns (the law is a
    :class:`~ilctool.core.learning.supervised.LawSettings`).

    Attributes
    ----------
    iterations : int
        Updates made (flights ``iterations + 1``).
    order : int, optional
        Harmonics learned (default: the highest one the reference contains).
    scenario : str or QuadScenario
        Quad scenario (``default``: wind, turbulence, motion-capture noise; ``none``).
    laps, settle
        Laps flown per flight and skipped before the error is measured.
    seed : int
        Flight ``i`` uses seed ``seed + i``.
    model_path : path, optional
        Use this setpoint-offset model instead of identifying one from flight 0.
    force : bool
        Reuse a non-empty ``out_dir``.
    speed_m_s : float, optional
        Mean speed a named path is flown at (default
        :data:`~ilctool.workflows.quad.DEFAULT_SPEED_M_S`).
    """

    iterations: int = 5
    order: int | None = None
    scenario: str | QuadScenario = "default"
    laps: float = 5.0
    settle: int = 1
    seed: int = 0
    model_path: str | os.PathLike[str] | None = None
    force: bool = False
    speed_m_s: float | None = None


def learn_quad(path: str, out_dir: str | os.PathLike[str], options: QuadLearnOptions | None = None,
               *, settings: LawSettings | None = None,
               on_iteration: Callable[[QuadIteration], None] | None = None,
               **fields: Any) -> QuadLearning:
    """Learn setpoint offsets for ``path`` on the bundled quad through the user's files.

    Parameters
    ----------
    path : str
        ``circle``, ``figure8``, ``lissajous`` (1 m/s) or a ``t,x,y,z`` CSV.
    out_dir : path
        Directory of every log, model, corrections and setpoint file.
    options : QuadLearnOptions, optional
        The flights and the model; without it, keyword arguments are its fields.
    settings : LawSettings, optional
        The learning law and the monitor, as ``ilctool update`` takes them (each update is
        :func:`~ilctool.workflows.setpoint_learning.update_setpoints`; ``law="kalman"``,
        ``gamma=1``: ``--gamma auto``; a rollback rolls back along the chain of corrections
        files). Without it, law keywords (``gamma``, default 1, ``law``, ``process_noise``,
        ``alpha``, ``on_divergence``) are its fields.
    on_iteration : callable, optional
        Called with each flight's record once the update learned from it is written.

    Raises
    ------
    OutputExistsError
        ``out_dir`` holds files and not ``force``.
    IlcError
        A flight, fit or update failed (one line).
    """
    o, law = request_and_settings(QuadLearnOptions, options, settings, fields, gamma=1.0)
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()) and not o.force:
        raise OutputExistsError(f"{out}: not empty (use --force to reuse it)")
    out.mkdir(parents=True, exist_ok=True)
    read: dict[str, Any] = {"settle": o.settle}
    log0 = out / "flight0.mcap"
    fly_quad(quad_config(path_source(path, speed_m_s=o.speed_m_s), laps=o.laps,
                         scenario=o.scenario, seed=o.seed), log0,
             force=True)
    flight0 = read_flight(log0, **read)
    model = out / "model.json" if o.model_path is None else Path(o.model_path)
    order = o.order
    if o.model_path is None:
        ident, points, _ = identify_reference([flight0])
        write_model(model, ident, force=True)
        if order is None:
            order = path_order(points)
    if order is None:
        order = 1
    records: list[QuadIteration] = []
    log, previous, table_path = log0, None, None
    for i in range(o.iterations + 1):
        verdict = action = None
        if i < o.iterations:  # the update learned from flight i; its fit is flight i's error
            corr = out / f"corr{i + 1}.json"
            outcome, fit, _ = update_setpoints(corr, SetpointUpdate(
                log_path=log, model_path=model, previous_path=previous, order=order,
                read_options=read, force=True), settings=law)
            rms = _rms(fit)
            if outcome.supervised is not None:
                verdict = outcome.supervised.assessment.verdict
                action = outcome.supervised.action
        elif previous is None:
            rms = _rms(error_fit(flight0, nominal_of(flight0), order))
        else:
            rms = _flight_rms(log, previous, order, read)
        records.append(QuadIteration(i, rms, log, previous, table_path, verdict, action))
        if on_iteration:
            on_iteration(records[-1])
        if i == o.iterations:
            break
        table_path = export_corrections(corr, "setpoints", out / f"path{i + 1}.csv", force=True)
        table, sha = load_setpoints(table_path)
        log = out / f"flight{i + 1}.mcap"
        fly_quad(quad_config(table, laps=o.laps, scenario=o.scenario, seed=o.seed + i + 1,
                             iteration=i + 1, setpoints_sha256=sha), log, force=True)
        previous = corr
    return QuadLearning(tuple(records), model, int(order))


def _flight_rms(log: Path, corr: Path, order: int, read: dict[str, Any]) -> float:
    """RMS error against the nominal path of a flight of the shaped path of ``corr``."""
    c = read_corrections(corr)
    nominal = _nominal_from(c, corr.name)
    return _rms(error_fit(read_flight(log, **read), nominal, order,
                          flown=nominal.shaped(c.r0, c.r, c.s)))


def noise_free(scenario: str | QuadScenario) -> QuadScenario:
    """``scenario`` without its random part (motion-capture noise, turbulence): the same
    plant, wind and lags."""
    scen = load_quad_scenario(scenario)
    return replace(scen, name=f"{scen.name}-noise-free", noise=type(scen.noise)(),
                   turbulence=type(scen.turbulence)())


#: How :func:`noise_floor` learns on noise-free flights unless told otherwise.
FLOOR_OPTIONS = QuadLearnOptions(iterations=8, seed=1000)


def noise_floor(path: str, out_dir: str | os.PathLike[str], *, model_path: str | os.PathLike[str],
                order: int, options: QuadLearnOptions | None = None, gamma: float = 1.0,
                **fields: Any) -> tuple[float, QuadLearning]:
    """The error learning cannot remove: learn on noise-free flights (``options.scenario``
    without noise and turbulence, :func:`noise_free`; default options :data:`FLOOR_OPTIONS`,
    or keyword arguments naming their fields) at ``gamma``, then fly the last corrections in
    the scenario itself; returns that flight's RMS (m) and the noise-free run."""
    if options is None:
        options = replace(FLOOR_OPTIONS, **fields)
    elif fields:
        raise TypeError("give the options in options or as keywords, not both")
    o = options
    clean = learn_quad(path, Path(out_dir) / "clean",
                       replace(o, order=order, scenario=noise_free(o.scenario),
                               model_path=model_path),
                       settings=LawSettings(gamma=gamma))
    last = clean.iterations[-1].corrections
    assert last is not None
    read_corrections(last)
    table_path = export_corrections(last, "setpoints", Path(out_dir) / "floor.csv", force=True)
    table, sha = load_setpoints(table_path)
    log = Path(out_dir) / "floor.mcap"
    fly_quad(quad_config(table, laps=o.laps, scenario=o.scenario, seed=o.seed + 500,
                         setpoints_sha256=sha), log, force=True)
    rms = _flight_rms(log, last, order, {"settle": o.settle})
    if not math.isfinite(rms):
        raise ValueError("noise floor: no error measured")
    return rms, clean


def learn_quad_with_floor(path: str, out_dir: str | os.PathLike[str],
                          options: QuadLearnOptions, *, settings: LawSettings,
                          on_iteration: Callable[[QuadIteration], None] | None = None,
                          on_learned: Callable[[QuadLearning], None] | None = None,
                          floor: bool = True) -> tuple[QuadLearning, float | None]:
    """``ilctool learn --vehicle quad``: :func:`learn_quad`, ``on_learned`` told the run,
    then (with ``floor``) the :func:`noise_floor` of its model and order in
    ``out_dir/noise_floor`` (the floor's own defaults, :data:`FLOOR_OPTIONS`, in the same
    scenario); returns the run and the floor's RMS, m (None without ``floor``)."""
    run = learn_quad(path, out_dir, options, settings=settings, on_iteration=on_iteration)
    if on_learned is not None:
        on_learned(run)
    if not floor:
        return run, None
    rms, _ = noise_floor(path, Path(out_dir) / "noise_floor", model_path=run.model,
                         order=run.order, scenario=options.scenario, force=True)
    return run, rms


def learn_pass_into(options: OnePassOptions, *, force: bool = False,
                    on_start: Callable[[], None] | None = None,
                    on_flight: Callable[[PassFlight], None] | None = None) -> PassLearning:
    """``ilctool learn --vehicle quad --nominal``: create ``options.out_dir`` (refused when not
    empty unless ``force``, before anything else), call ``on_start``, then
    :func:`ilctool.workflows.one_pass.learn_one_pass` into it."""
    prepare_output_dir(options.out_dir, force=force)
    if on_start is not None:
        on_start()
    return learn_one_pass(options, on_flight=on_flight)
