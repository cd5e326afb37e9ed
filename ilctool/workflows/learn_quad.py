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

from ilctool.core.types import FourierFit
from ilctool.errors import OutputExistsError

if TYPE_CHECKING:
    from ilctool.sim.quad.scenarios import QuadScenario

__all__ = ["QuadIteration", "QuadLearning", "learn_quad", "noise_floor", "noise_free",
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


def learn_quad(path: str, out_dir: str | os.PathLike[str], *, iterations: int = 5,
               gamma: float = 1.0, order: int | None = None,
               scenario: str | QuadScenario = "default",
               laps: float = 5.0, settle: int = 1, seed: int = 0,
               model_path: str | os.PathLike[str] | None = None, force: bool = False,
               on_iteration: Callable[[QuadIteration], None] | None = None,
               law: str = "fixed", process_noise: float | None = None,
               alpha: float | None = None, on_divergence: str = "warn",
               speed_m_s: float | None = None) -> QuadLearning:
    """Learn setpoint offsets for ``path`` on the bundled quad through the user's files.

    Parameters
    ----------
    path : str
        ``circle``, ``figure8``, ``lissajous`` (1 m/s) or a ``t,x,y,z`` CSV.
    out_dir : path
        Directory of every log, model, corrections and setpoint file.
    iterations : int
        Updates made (flights ``iterations + 1``).
    gamma : float
        Learning rate.
    order : int, optional
        Harmonics learned (default: the highest one the reference contains).
    scenario : str
        Quad scenario (``default``: wind, turbulence, motion-capture noise; ``none``).
    laps, settle
        Laps flown per flight and skipped before the error is measured.
    seed : int
        Flight ``i`` uses seed ``seed + i``.
    model_path : path, optional
        Use this setpoint-offset model instead of identifying one from flight 0.
    on_iteration : callable, optional
        Called with each flight's record once the update learned from it is written.
    law, process_noise, alpha, on_divergence
        The learning law and the monitor, as ``ilctool update`` takes them
        (:func:`~ilctool.workflows.setpoint_learning.update_setpoints`; ``law="kalman"``,
        ``gamma=1``: ``--gamma auto``). A rollback rolls back along the chain of corrections files.
    speed_m_s : float, optional
        Mean speed a named path is flown at (default
        :data:`~ilctool.workflows.quad.DEFAULT_SPEED_M_S`).

    Raises
    ------
    OutputExistsError
        ``out_dir`` holds files and not ``force``.
    IlcError
        A flight, fit or update failed (one line).
    """
    from ilctool.io.files import write_model
    from ilctool.workflows.quad import fly_quad, load_setpoints, path_source, quad_config
    from ilctool.workflows.setpoint_learning import (
        error_fit,
        export_corrections,
        nominal_of,
        read_flight,
        update_setpoints,
    )
    from ilctool.workflows.setpoint_model import identify_reference

    out = Path(out_dir)
    if out.exists() and any(out.iterdir()) and not force:
        raise OutputExistsError(f"{out}: not empty (use --force to reuse it)")
    out.mkdir(parents=True, exist_ok=True)
    read: dict[str, Any] = {"settle": settle}
    log0 = out / "flight0.mcap"
    fly_quad(quad_config(path_source(path, speed_m_s=speed_m_s), laps=laps, scenario=scenario,
                         seed=seed), log0,
             force=True)
    flight0 = read_flight(log0, **read)
    model = out / "model.json" if model_path is None else Path(model_path)
    if model_path is None:
        ident, points, _ = identify_reference([flight0])
        write_model(model, ident, force=True)
        if order is None:
            order = path_order(points)
    if order is None:
        order = 1
    records: list[QuadIteration] = []
    log, previous, table_path = log0, None, None
    for i in range(iterations + 1):
        verdict = action = None
        if i < iterations:  # the update learned from flight i; its fit is flight i's error
            corr = out / f"corr{i + 1}.json"
            outcome, fit, _ = update_setpoints(
                corr, log_path=log, model_path=model, previous_path=previous, order=order,
                read_options=read, gamma=gamma, force=True, law=law,
                process_noise=process_noise, alpha=alpha, on_divergence=on_divergence)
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
        if i == iterations:
            break
        table_path = export_corrections(corr, "setpoints", out / f"path{i + 1}.csv", force=True)
        table, sha = load_setpoints(table_path)
        log = out / f"flight{i + 1}.mcap"
        fly_quad(quad_config(table, laps=laps, scenario=scenario, seed=seed + i + 1,
                             iteration=i + 1, setpoints_sha256=sha), log, force=True)
        previous = corr
    return QuadLearning(tuple(records), model, int(order))


def _flight_rms(log: Path, corr: Path, order: int, read: dict[str, Any]) -> float:
    """RMS error against the nominal path of a flight of the shaped path of ``corr``."""
    from ilctool.io.files import read_corrections
    from ilctool.workflows.setpoint_learning import _nominal_from, error_fit, read_flight

    c = read_corrections(corr)
    nominal = _nominal_from(c, corr.name)
    return _rms(error_fit(read_flight(log, **read), nominal, order,
                          flown=nominal.shaped(c.r0, c.r, c.s)))


def noise_free(scenario: str | QuadScenario) -> QuadScenario:
    """``scenario`` without its random part (motion-capture noise, turbulence): the same
    plant, wind and lags."""
    from ilctool.sim.quad.scenarios import load_quad_scenario

    scen = load_quad_scenario(scenario)
    return replace(scen, name=f"{scen.name}-noise-free", noise=type(scen.noise)(),
                   turbulence=type(scen.turbulence)())


def noise_floor(path: str, out_dir: str | os.PathLike[str], *, model_path: str | os.PathLike[str],
                order: int, scenario: str | QuadScenario = "default", iterations: int = 8,
                gamma: float = 1.0, laps: float = 5.0, settle: int = 1, seed: int = 1000,
                force: bool = False) -> tuple[float, QuadLearning]:
    """The error learning cannot remove: learn on noise-free flights (``scenario`` without
    noise and turbulence, :func:`noise_free`), then fly the last corrections in ``scenario``
    itself; returns that flight's RMS (m) and the noise-free run."""
    from ilctool.io.files import read_corrections
    from ilctool.workflows.quad import fly_quad, load_setpoints, quad_config
    from ilctool.workflows.setpoint_learning import export_corrections

    clean = learn_quad(path, Path(out_dir) / "clean", iterations=iterations, gamma=gamma,
                       order=order, scenario=noise_free(scenario), laps=laps, settle=settle,
                       seed=seed,
                       model_path=model_path, force=force)
    last = clean.iterations[-1].corrections
    assert last is not None
    read_corrections(last)
    table_path = export_corrections(last, "setpoints", Path(out_dir) / "floor.csv", force=True)
    table, sha = load_setpoints(table_path)
    log = Path(out_dir) / "floor.mcap"
    fly_quad(quad_config(table, laps=laps, scenario=scenario, seed=seed + 500,
                         setpoints_sha256=sha), log, force=True)
    rms = _flight_rms(log, last, order, {"settle": settle})
    if not math.isfinite(rms):
        raise ValueError("noise floor: no error measured")
    return rms, clean
