r"""Learning across flights that each fly one pass of an uploaded polynomial trajectory.

The Crazyflie/Crazyswarm practice: upload a piecewise-polynomial trajectory (``figure8.csv``),
take off, start it with a timescale ``S`` (often relative to where the vehicle hovers), fly it
once, land. Each flight is one learning iteration:

1. the flight's log holds the setpoint sent (the reference) and the motion-capture pose;
2. ``ilctool update`` measures its error against the nominal trajectory over the pass (phase
   ``theta = 2 pi t / (S T)`` from the pass's start) and writes setpoint offsets
   ``corr<i>.json`` carrying the nominal trajectory;
3. ``ilctool export corr<i>.json --format crazyflie``
   (:func:`ilctool.workflows.export.run_export`) writes the shaped trajectory
   ``nominal + offsets`` at the nominal's durations (:mod:`ilctool.io.trajectory_export`);
4. the next flight uploads that file and starts it with the same timescale.

:func:`learn_one_pass` runs that loop on the bundled quad (``ilctool learn --vehicle quad
--nominal FILE --passes 1``), its options one :class:`OnePassOptions`: flight 0 flies the
nominal trajectory and the setpoint-offset model is identified from it as ``identify --method
reference --nominal`` does (its pass read as a one-lap flight,
:func:`~ilctool.workflows.nominal_flight.read_pass_flight`, the closed loop's response at the
harmonics the trajectory contains and its parametric fit); each update is ``ilctool update
--nominal``'s (:func:`ilctool.workflows.setpoint_learning.update_setpoints` with the
trajectory: the error against the nominal trajectory over the pass,
:mod:`ilctool.workflows.update_nominal`), with the fit saved beside it.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool._moved import deprecated_names
from ilctool.core.learning.monitor import DEFAULT_ALPHA
from ilctool.core.learning.supervised import LawSettings
from ilctool.core.types import HarmonicModel
from ilctool.errors import CorrectionsError, MismatchError, OutputExistsError, TrajectoryError
from ilctool.io.files import read_corrections, read_model, write_fit, write_model
from ilctool.sim.quad.params import QuadParameters
from ilctool.workflows.export import ExportOptions, run_export
from ilctool.workflows.fit_nominal import load_trajectory
from ilctool.workflows.nominal_flight import read_pass_flight
from ilctool.workflows.quad import DEFAULT_START_M, fly_quad, quad_config, trajectory_source
from ilctool.workflows.setpoint_learning import update_setpoints
from ilctool.workflows.setpoint_model import identify_reference
from ilctool.workflows.update_nominal import pass_error_fit

if TYPE_CHECKING:
    from ilctool.core.types import FourierFit
    from ilctool.sim.quad.scenarios import QuadScenario

__all__ = ["OnePassOptions", "PassFlight", "PassLearning", "learn_one_pass", "rms_3d",
           "DEFAULT_PASS_ORDER"]

#: Harmonics of ``2 pi / (S T)`` learned unless told otherwise (a figure-eight's reference has
#: content up to about the 8th).
DEFAULT_PASS_ORDER = 10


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


@dataclass(frozen=True)
class OnePassOptions:
    """What :func:`learn_one_pass` flies and learns, checked when made.

    Attributes
    ----------
    trajectory_path : path
        The nominal trajectory (Crazyswarm CSV, e.g. ``figure8.csv``).
    out_dir : path
        Directory of every log, fit, model, corrections and trajectory file:
        ``flight<i>.mcap``, ``fit<i>.json``, ``corr<i>.json`` (learned from flight ``i - 1``),
        ``shaped<i>.csv`` (its export, flown in flight ``i``), ``model.json``.
    iterations : int
        Updates made (flights ``iterations + 1``), >= 0.
    timescale : float
        ``S`` every flight starts the trajectory with (> 0; the pass lasts ``S T``).
    relative : bool
        Started relative to the hover position ``start_m`` (default
        :data:`~ilctool.workflows.quad.DEFAULT_START_M`), as Crazyswarm's
        ``startTrajectory(relative=True)``; else (default) flown where it is written, the quad
        hovering at its start. Relative, the firmware's shift cancels the offset at phase 0.
    start_m : (float, float, float), optional
        Hover position x, y, z a relative start begins from, m.
    order : int, optional
        Harmonics of ``2 pi / (S T)`` learned (default :data:`DEFAULT_PASS_ORDER`), >= 0.
    gamma, law, process_noise, alpha, on_divergence
        The learning law and the monitor, as ``ilctool update`` takes them (checked as
        :class:`~ilctool.core.learning.supervised.LawSettings`; ``alpha`` None: the monitor's
        default).
    scenario : str or QuadScenario
        Quad scenario; flight ``i`` uses seed ``seed + i``.
    seed : int
    control_hz : int, optional
        Control rate of the simulated quad (default its 100 Hz; a coarser one must keep the
        command delay a whole number of periods, e.g. 50).
    model_path : path, optional
        A setpoint-offset model with a parametric fit instead of identifying one from flight 0.
    force : bool
        Reuse a non-empty ``out_dir``.

    Raises
    ------
    CorrectionsError
        ``iterations``, ``order`` or the learning law outside their ranges or choices.
    TrajectoryError
        ``timescale`` not a positive number, ``start_m`` not three numbers.
    TypeError
        ``seed`` or ``control_hz`` not an integer.
    """

    trajectory_path: str | os.PathLike[str]
    out_dir: str | os.PathLike[str]
    iterations: int = 5
    timescale: float = 1.0
    relative: bool = False
    start_m: tuple[float, float, float] | None = None
    order: int | None = None
    gamma: float = 1.0
    law: str = "fixed"
    process_noise: float | None = None
    alpha: float | None = None
    on_divergence: str = "warn"
    scenario: str | QuadScenario = "default"
    seed: int = 0
    control_hz: int | None = None
    model_path: str | os.PathLike[str] | None = None
    force: bool = False

    def __post_init__(self) -> None:
        def integer(value: object) -> bool:
            return isinstance(value, int | np.integer) and not isinstance(value, bool)

        if not integer(self.iterations) or self.iterations < 0:
            raise CorrectionsError(f"iterations must be an integer >= 0, got "
                                   f"{self.iterations!r}")
        if self.order is not None and (not integer(self.order) or self.order < 0):
            raise CorrectionsError(f"order must be an integer >= 0, got {self.order!r}")
        if (isinstance(self.timescale, bool) or not isinstance(self.timescale, int | float)
                or not (math.isfinite(self.timescale) and self.timescale > 0)):
            raise TrajectoryError(f"timescale must be a positive number, got "
                                  f"{self.timescale!r}")
        if self.start_m is not None and (
                len(self.start_m) != 3
                or not all(isinstance(v, int | float) and math.isfinite(v)
                           for v in self.start_m)):
            raise TrajectoryError(f"start_m must be three finite numbers x, y, z, got "
                                  f"{self.start_m!r}")
        if not integer(self.seed):
            raise TypeError(f"seed must be an integer, got {self.seed!r}")
        if self.control_hz is not None and not integer(self.control_hz):
            raise TypeError(f"control_hz must be an integer, got {self.control_hz!r}")
        LawSettings(gamma=self.gamma, law=self.law, process_noise=self.process_noise,
                    alpha=DEFAULT_ALPHA if self.alpha is None else self.alpha,
                    on_divergence=self.on_divergence)


def learn_one_pass(options: OnePassOptions | str | os.PathLike[str],
                   out_dir: str | os.PathLike[str] | None = None, *,
                   on_flight: Callable[[PassFlight], None] | None = None,
                   **legacy: Any) -> PassLearning:
    """Learn setpoint offsets of one pass of a polynomial trajectory on the bundled quad,
    through the user's files (module docstring).

    Parameters
    ----------
    options : OnePassOptions
        The trajectory, the output directory, the loop and the learning law. (The older call
        ``learn_one_pass(trajectory_path, out_dir, **fields)`` still works for one release,
        with a ``DeprecationWarning``.)
    on_flight : callable, optional
        Called with each flight's record once the update learned from it is written.

    Returns
    -------
    PassLearning

    Raises
    ------
    OutputExistsError
        ``out_dir`` holds files and not ``force``.
    IlcError
        A flight, fit, update or export failed (one line).
    """
    if not isinstance(options, OnePassOptions):
        if out_dir is None:
            raise TypeError("learn_one_pass takes a OnePassOptions")
        warnings.warn("learn_one_pass(trajectory_path, out_dir, ...) is deprecated and goes in "
                      "the next release: pass OnePassOptions(trajectory_path, out_dir, ...)",
                      DeprecationWarning, stacklevel=2)
        options = OnePassOptions(options, out_dir, **legacy)
    elif out_dir is not None or legacy:
        raise TypeError("learn_one_pass(options): the options hold the output directory and "
                        "every setting")
    return _learn(options, on_flight)


def _learn(options: OnePassOptions,
           on_flight: Callable[[PassFlight], None] | None) -> PassLearning:
    """The loop of :func:`learn_one_pass`."""
    trajectory_path, timescale, relative = (options.trajectory_path, options.timescale,
                                            options.relative)
    out = Path(options.out_dir)
    if out.exists() and any(out.iterdir()) and not options.force:
        raise OutputExistsError(f"{out}: not empty (use --force to reuse it)")
    out.mkdir(parents=True, exist_ok=True)
    start = DEFAULT_START_M if options.start_m is None else options.start_m
    order = DEFAULT_PASS_ORDER if options.order is None else int(options.order)
    params = (QuadParameters() if options.control_hz is None
              else QuadParameters(control_hz=options.control_hz))
    nominal = load_trajectory(trajectory_path, timescale=timescale, relative=relative)

    def fly(file: Path, i: int) -> Path:
        log = out / f"flight{i}.mcap"
        src = trajectory_source(file, timescale=timescale, relative=relative, start_m=start)
        fly_quad(quad_config(src, scenario=options.scenario, seed=options.seed + i,
                             iteration=i, params=params, setpoints_sha256=src.sha256),
                 log, force=True)
        return log

    log = fly(Path(trajectory_path), 0)
    if options.model_path is None:
        model, _, _ = identify_reference([read_pass_flight(log, nominal)])
        model_file = write_model(out / "model.json", model, force=True)
    else:
        model_file = Path(options.model_path)
        read = read_model(model_file)
        if not isinstance(read, HarmonicModel):
            raise MismatchError(f"{model_file.name}: not a setpoint-offset model")
        model = read
    flights: list[PassFlight] = []
    flown_file, previous_path = Path(trajectory_path), None
    iterations = options.iterations
    for i in range(iterations + 1):
        fit_file = out / f"fit{i}.json"
        corr_file = out / f"corr{i + 1}.json"
        verdict = action = None
        notes: tuple[str, ...] = ()
        if i < iterations:  # the update learned from flight i; its fit is flight i's error
            outcome, fit, _ = update_setpoints(
                corr_file, log_path=log, model_path=model_file, model=model,
                previous_path=previous_path, order=order, gamma=options.gamma,
                law=options.law, process_noise=options.process_noise, alpha=options.alpha,
                on_divergence=options.on_divergence, save_fit=fit_file, force=True,
                trajectory=nominal)
            if outcome.supervised is not None:
                verdict = outcome.supervised.assessment.verdict
                action = outcome.supervised.action
            exported = run_export(ExportOptions(corr_file, "crazyflie",
                                                out / f"shaped{i + 1}.csv", force=True))
            shaped_file = exported.written
            notes = tuple(outcome.corrections.warnings) + (
                () if exported.trajectory is None else exported.trajectory.warnings)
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


__getattr__ = deprecated_names(__name__, globals(), {"export_shaped": (
    "ilctool.workflows.export:_export_shaped",
    "moved: use ilctool.workflows.export.run_export(ExportOptions(...))")})
