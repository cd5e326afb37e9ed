r"""Learning across flights that each fly one pass of an uploaded polynomial trajectory.

The Crazyflie/Crazyswarm practice: upload a piecewise-polynomial trajectory (``figure8.csv``),
take off, start it with a timescale ``S`` (often relative to where the vehicle hovers), fly it
once, land. Each flight is one learning iteration:

1. the flight's log holds the setpoint sent (the reference) and the motion-capture pose;
2. ``ilctool update`` measures its error against the nominal trajectory over the pass (phase
   ``theta = 2 pi t / (S T)`` from the pass's start) and writes setpoint offsets
   ``corr<i>.json`` carrying the nominal trajectory;
3. ``ilctool export corr<i>.json --format crazyflie`` (:func:`export_shaped`) writes the shaped
   trajectory ``nominal + offsets`` at the nominal's durations
   (:mod:`ilctool.io.trajectory_export`);
4. the next flight uploads that file and starts it with the same timescale.

:func:`learn_one_pass` runs that loop on the bundled quad (``ilctool learn --vehicle quad
--nominal FILE --passes 1``): flight 0 flies the nominal trajectory and
the setpoint-offset model is identified from it as ``identify --method reference --nominal``
does (its pass read as a one-lap flight, :func:`~ilctool.workflows.nominal_flight.read_pass_flight`,
the closed loop's response at the harmonics the trajectory contains and its parametric fit);
each update is ``ilctool update --nominal``'s
(:func:`ilctool.workflows.setpoint_learning.update_setpoints` with the trajectory: the error
against the nominal trajectory over the pass, :mod:`ilctool.workflows.update_nominal`), with the
fit saved beside it.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ilctool.core.types import FourierFit
    from ilctool.io.trajectory_export import TrajectoryExport
    from ilctool.sim.quad.scenarios import QuadScenario

__all__ = ["export_shaped", "PassFlight", "PassLearning", "learn_one_pass", "rms_3d",
           "DEFAULT_PASS_ORDER"]

#: Harmonics of ``2 pi / (S T)`` learned unless told otherwise (a figure-eight's reference has
#: content up to about the 8th).
DEFAULT_PASS_ORDER = 10


def export_shaped(corrections_path: str | os.PathLike[str], kind: str,
                  output: str | os.PathLike[str], *, nominal_only: bool = False,
                  rate_hz: float = 100.0, force: bool = False, frame: str = "enu"
                  ) -> tuple[Path, TrajectoryExport | None]:
    """``ilctool export``: the shaped trajectory of one-pass corrections, or (other
    corrections) what :func:`ilctool.workflows.setpoint_learning.export_corrections` writes
    (``frame``: ``enu`` or ``ned`` setpoint tables).

    Returns
    -------
    path : Path
        The file written.
    export : TrajectoryExport or None
        For a nominal trajectory: pieces, duration, timescale, deviation, warnings.

    Raises
    ------
    OutputExistsError, OutputError, CorrectionsError, MismatchError
        One line; nothing is written.
    """
    from ilctool.errors import MismatchError
    from ilctool.io.files import read_corrections
    from ilctool.io.outputs import check_outputs
    from ilctool.io.trajectory_export import (
        is_trajectory_nominal,
        nominal_trajectory,
        write_trajectory_export,
    )
    from ilctool.workflows.setpoint_learning import export_corrections

    check_outputs([output], inputs=[corrections_path], force=force)
    corr = read_corrections(corrections_path)
    if not is_trajectory_nominal(corr) or kind not in ("crazyflie", "setpoints"):
        return export_corrections(corrections_path, kind, output, nominal_only=nominal_only,
                                  rate_hz=rate_hz, force=force, frame=frame), None
    if frame != "enu":
        raise MismatchError(f"{Path(corrections_path).name}: a trajectory flown once is "
                            f"exported in its own frame (z up); --frame {frame} is for tables "
                            "of periodic paths")
    nominal = nominal_trajectory(corr, Path(corrections_path).name)
    return write_trajectory_export(output, kind, nominal, corr, nominal_only=nominal_only,
                                   rate_hz=rate_hz, force=force)


# ------------------------------------------------------------------------------ error of a pass
def rms_3d(fit: FourierFit) -> float:
    """The RMS 3-D error over the samples fitted, m."""
    return float(np.sqrt(np.sum(np.asarray(fit.rms) ** 2)))


# --------------------------------------------------------------------------------- the loop
@dataclass(frozen=True)
class PassFlight:
    """One flight of :func:`learn_one_pass`: its RMS 3-D and peak horizontal error against the
    nominal trajectory over the pass (m), its log, the trajectory file flown and the corrections
    it came from (``None`` for flight 0), the fit, the monitor's verdict on the update learned
    from it (``None`` for the last flight), and the warnings of that update and of the export
    of its shaped trajectory."""

    iteration: int
    rms_m: float
    peak_horizontal_m: float
    log: Path
    trajectory: Path
    corrections: Path | None
    fit: Path
    verdict: str | None = None
    action: str | None = None
    warnings: tuple[str, ...] = ()


@dataclass(frozen=True)
class PassLearning:
    """The loop: the flights, the model file, the order learned, the timescale flown."""

    flights: tuple[PassFlight, ...]
    model: Path
    order: int
    timescale: float

    @property
    def rms(self) -> list[float]:
        return [f.rms_m for f in self.flights]


def learn_one_pass(trajectory_path: str | os.PathLike[str], out_dir: str | os.PathLike[str], *,
                   iterations: int = 5, timescale: float = 1.0, relative: bool = False,
                   start_m: tuple[float, float, float] | None = None,
                   order: int | None = None, gamma: float = 1.0,
                   scenario: str | QuadScenario = "default", seed: int = 0,
                   control_hz: int | None = None,
                   model_path: str | os.PathLike[str] | None = None, force: bool = False,
                   law: str = "fixed", process_noise: float | None = None,
                   alpha: float | None = None, on_divergence: str = "warn",
                   on_flight: Callable[[PassFlight], None] | None = None) -> PassLearning:
    """Learn setpoint offsets of one pass of a polynomial trajectory on the bundled quad,
    through the user's files (module docstring).

    Parameters
    ----------
    trajectory_path : path
        The nominal trajectory (Crazyswarm CSV, e.g. ``figure8.csv``).
    out_dir : path
        Directory of every log, fit, model, corrections and trajectory file:
        ``flight<i>.mcap``, ``fit<i>.json``, ``corr<i>.json`` (learned from flight ``i - 1``),
        ``shaped<i>.csv`` (its export, flown in flight ``i``), ``model.json``.
    iterations : int
        Updates made (flights ``iterations + 1``).
    timescale : float
        ``S`` every flight starts the trajectory with.
    relative : bool
        Started relative to the hover position ``start_m`` (default
        :data:`~ilctool.workflows.quad.DEFAULT_START_M`), as Crazyswarm's
        ``startTrajectory(relative=True)``; else (default) flown where it is written, the quad
        hovering at its start. Relative, the firmware's shift cancels the offset at phase 0.
    order : int, optional
        Harmonics of ``2 pi / (S T)`` learned (default :data:`DEFAULT_PASS_ORDER`).
    gamma, law, process_noise, alpha, on_divergence
        The learning law and the monitor, as ``ilctool update`` takes them.
    scenario : str or QuadScenario
        Quad scenario; flight ``i`` uses seed ``seed + i``.
    control_hz : int, optional
        Control rate of the simulated quad (default its 100 Hz; a coarser one must keep the
        command delay a whole number of periods, e.g. 50).
    model_path : path, optional
        A setpoint-offset model with a parametric fit instead of identifying one from flight 0.
    on_flight : callable, optional
        Called with each flight's record once the update learned from it is written.

    Raises
    ------
    OutputExistsError
        ``out_dir`` holds files and not ``force``.
    IlcError
        A flight, fit, update or export failed (one line).
    """
    from ilctool.core.types import HarmonicModel
    from ilctool.errors import MismatchError, OutputExistsError
    from ilctool.io.files import read_corrections, read_model, write_fit, write_model
    from ilctool.sim.quad.params import QuadParameters
    from ilctool.workflows.fit_nominal import load_trajectory
    from ilctool.workflows.nominal_flight import read_pass_flight
    from ilctool.workflows.quad import DEFAULT_START_M, fly_quad, quad_config, trajectory_source
    from ilctool.workflows.setpoint_learning import update_setpoints
    from ilctool.workflows.setpoint_model import identify_reference
    from ilctool.workflows.update_nominal import pass_error_fit

    out = Path(out_dir)
    if out.exists() and any(out.iterdir()) and not force:
        raise OutputExistsError(f"{out}: not empty (use --force to reuse it)")
    out.mkdir(parents=True, exist_ok=True)
    start = DEFAULT_START_M if start_m is None else start_m
    order = DEFAULT_PASS_ORDER if order is None else int(order)
    params = QuadParameters() if control_hz is None else QuadParameters(control_hz=control_hz)
    nominal = load_trajectory(trajectory_path, timescale=timescale, relative=relative)

    def fly(file: Path, i: int) -> Path:
        log = out / f"flight{i}.mcap"
        src = trajectory_source(file, timescale=timescale, relative=relative, start_m=start)
        fly_quad(quad_config(src, scenario=scenario, seed=seed + i, iteration=i, params=params,
                             setpoints_sha256=src.sha256), log, force=True)
        return log

    log = fly(Path(trajectory_path), 0)
    if model_path is None:
        model, _, _ = identify_reference([read_pass_flight(log, nominal)])
        model_file = write_model(out / "model.json", model, force=True)
    else:
        model_file = Path(model_path)
        read = read_model(model_file)
        if not isinstance(read, HarmonicModel):
            raise MismatchError(f"{model_file.name}: not a setpoint-offset model")
        model = read
    flights: list[PassFlight] = []
    flown_file, previous_path = Path(trajectory_path), None
    for i in range(iterations + 1):
        fit_file = out / f"fit{i}.json"
        corr_file = out / f"corr{i + 1}.json"
        verdict = action = None
        notes: tuple[str, ...] = ()
        if i < iterations:  # the update learned from flight i; its fit is flight i's error
            outcome, fit, _ = update_setpoints(
                corr_file, log_path=log, model_path=model_file, model=model,
                previous_path=previous_path, order=order, gamma=gamma, law=law,
                process_noise=process_noise, alpha=alpha, on_divergence=on_divergence,
                save_fit=fit_file, force=True, trajectory=nominal)
            if outcome.supervised is not None:
                verdict = outcome.supervised.assessment.verdict
                action = outcome.supervised.action
            shaped_file, export = export_shaped(corr_file, "crazyflie",
                                                out / f"shaped{i + 1}.csv", force=True)
            notes = tuple(outcome.corrections.warnings) + (
                () if export is None else export.warnings)
        else:  # the last flight: its error only
            fit, _, _, _ = pass_error_fit(
                log, nominal, previous=None if previous_path is None
                else read_corrections(previous_path), order=order)
            write_fit(fit_file, fit, force=True)
        flights.append(PassFlight(i, rms_3d(fit), float(fit.peak_horizontal or 0.0), log,
                                  flown_file, previous_path, fit_file, verdict, action, notes))
        if on_flight is not None:
            on_flight(flights[-1])
        if i == iterations:
            break
        previous_path, flown_file = corr_file, shaped_file
        log = fly(flown_file, i + 1)
    return PassLearning(tuple(flights), model_file, order, float(timescale))
