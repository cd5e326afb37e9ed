"""Fly the simulated rig and write what it flew: one flight, or the identification experiments.

:func:`simulate` flies one flight (:func:`ilctool.sim.rig.run.simulate`) and, given an output
path, writes its log (:func:`ilctool.io.writers.write_log`, the topics of
:mod:`ilctool.sim.rig.recording`); :func:`flight_config` and :func:`fly` are its two halves, for a
caller that wants the configuration first (a progress bar needs the number of control periods).

>>> flight = simulate("flight.mcap", scenario="paper", circles=5, seed=1)   # doctest: +SKIP
>>> flight.result.peak_horizontal_m()                                      # doctest: +SKIP

:func:`fly_excitation` writes, for each perturbation ``i`` of
:func:`~ilctool.sim.rig.excitation.excitation_set`, the corrections file ``excite_XX.json`` and the
log ``excite_XX.mcap`` flown with it (its ``ilctool.run`` metadata carries the sha256 of the
corrections file, so ``ilctool identify`` can tell which correction each log flew). The same
files are what a user plans and flies on a real rig.
"""

from __future__ import annotations

import numbers
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ilctool.core.identification.excitation import DESIGNS
from ilctool.core.types import Corrections, FourierFit
from ilctool.errors import LogFormatError
from ilctool.io.files import sha256_file, write_corrections
from ilctool.io.outputs import check_outputs
from ilctool.io.writers import FORMATS as WRITTEN
from ilctool.io.writers import write_log
from ilctool.rig.parameters import INPUT_NAMES, RigParameters
from ilctool.sim.quad.scenarios import QUAD_SCENARIOS
from ilctool.sim.rig.excitation import NO_EFFECT, excitation_set
from ilctool.sim.rig.recording import to_recording
from ilctool.sim.rig.run import CONTROL_HZ, SAMPLE_HZ, SimConfig
from ilctool.sim.rig.run import simulate as run_simulation
from ilctool.sim.scenarios import BUILTIN_SCENARIOS, load_scenario
from ilctool.workflows._options import check_int, merged
from ilctool.workflows.fit import fit_arrays

if TYPE_CHECKING:
    from ilctool.sim.rig.run import SimConfig, SimResult
    from ilctool.sim.scenarios import Scenario

__all__ = ["DESIGNS", "FORMATS", "NO_EFFECT", "RIG_INPUTS", "ExcitationFlight",
           "ExcitationOptions", "Flight", "fit_flight", "flight_config", "fly", "fly_excitation",
           "infer_format", "log_name", "plural", "simulate", "source_files"]

#: The rig's input channels (the corrections' inputs), in order.
RIG_INPUTS: tuple[str, ...] = tuple(INPUT_NAMES)
#: Log formats a flight is written in.
FORMATS = ("mcap", "rosbag2", "rosbag2-mcap", "rosbag1")


def plural(count: float, noun: str) -> str:
    """``1 circle``, ``2.5 circles``."""
    return f"{count:g} {noun}" + ("" if count == 1 else "s")


@dataclass(frozen=True, eq=False)
class Flight:
    """One simulated flight and the log written of it (``None`` when kept in memory)."""

    result: SimResult
    log: Path | None
    fmt: str | None


def infer_format(path: str | os.PathLike[str]) -> str:
    """Log format from the output name: ``.bag`` -> ``rosbag1``, anything else -> ``mcap``."""
    return "rosbag1" if Path(path).suffix.lower() == ".bag" else "mcap"


def flight_config(*, scenario: str | Scenario = "paper", circles: float = 8.0,
                  params: RigParameters | None = None,
                  corrections: Corrections | str | os.PathLike[str] | None = None,
                  seed: int = 0, corrections_sha256: str = "") -> SimConfig:
    """The :class:`~ilctool.sim.rig.run.SimConfig` of a flight; a corrections *file* is read and
    its sha256 recorded (the log's ``ilctool.run`` metadata names it)."""
    scen = load_scenario(scenario) if isinstance(scenario, str) else scenario
    corr: Corrections | None
    if corrections is None or isinstance(corrections, Corrections):
        corr = corrections
    else:
        from ilctool.io.files import read_corrections, sha256_file

        corr = read_corrections(corrections)
        corrections_sha256 = sha256_file(corrections)
    return SimConfig(scenario=scen, circles=circles, params=params or RigParameters(),
                     corrections=corr, seed=seed, corrections_sha256=corrections_sha256)


def source_files(*sources: object) -> list[str | os.PathLike[str]]:
    """The files among what a flight's configuration is read from: the inputs an output must
    not replace. A bundled scenario's name (``paper``, ``default``, ...), a
    :class:`~ilctool.core.types.Corrections`, ``None`` or a path where nothing is are not."""
    names = (*BUILTIN_SCENARIOS, *QUAD_SCENARIOS)
    return [s for s in sources
            if (isinstance(s, os.PathLike) or (isinstance(s, str) and s not in names))
            and os.path.lexists(s)]


def fly(config: SimConfig, output: str | os.PathLike[str] | None = None, *,
        fmt: str | None = None, force: bool = False,
        progress: Callable[[int], None] | None = None,
        inputs: Iterable[str | os.PathLike[str] | None] = ()) -> Flight:
    """Fly ``config`` and, given ``output``, write its log in ``fmt`` (default
    :func:`infer_format`); ``progress`` as for :func:`ilctool.sim.rig.run.simulate`.

    ``inputs`` are the files ``config`` was read from: ``output`` is refused
    (:func:`ilctool.io.outputs.check_outputs`) before flying if it is one of them, or exists
    and not ``force``.
    """
    if output is not None:
        check_outputs([output], inputs=inputs, force=force)
    result = run_simulation(config, progress=progress)
    if output is None:
        return Flight(result=result, log=None, fmt=None)
    fmt = fmt or infer_format(output)
    written = write_log(Path(output), to_recording(result), fmt, force=force)
    return Flight(result=result, log=written, fmt=fmt)


def simulate(output: str | os.PathLike[str] | None = None, *, scenario: str | Scenario = "paper",
             circles: float = 8.0, params: RigParameters | None = None,
             corrections: Corrections | str | os.PathLike[str] | None = None, seed: int = 0,
             fmt: str | None = None, force: bool = False,
             progress: Callable[[int], None] | None = None) -> Flight:
    """Fly the simulated rig (``ilctool simulate``) and write the log if ``output`` is given.

    Parameters
    ----------
    output : path, optional
        Log to write: a ``.mcap`` or ``.bag`` file, or a rosbag2 directory; ``None`` keeps the
        flight in memory only.
    scenario : str or Scenario
        ``none``, ``noise-only``, ``paper`` or a scenario TOML file.
    circles : float
        Rounds of the circle logged.
    params : RigParameters, optional
        The rig and its circle (default :class:`~ilctool.rig.parameters.RigParameters`).
    corrections : Corrections or path, optional
        The feed-forward flown (a file is read and its sha256 logged).
    seed : int
        Seed of the noise and turbulence.
    fmt : str, optional
        ``mcap``, ``rosbag2``, ``rosbag2-mcap`` or ``rosbag1`` (default from the name).

    Raises
    ------
    OutputExistsError
        ``output`` exists and not ``force`` (before flying).
    OutputError
        ``output`` is the scenario or corrections file, whatever ``force`` says.
    IlcError
        A bad scenario or corrections file, a crashed flight, an unwritable log.
    """
    inputs = source_files(scenario, corrections)
    if output is not None:
        check_outputs([output], inputs=inputs, force=force)
    config = flight_config(scenario=scenario, circles=circles, params=params,
                           corrections=corrections, seed=seed)
    return fly(config, output, fmt=fmt, force=force, progress=progress, inputs=inputs)


@dataclass(frozen=True)
class ExcitationFlight:
    """One flown perturbation: the corrections file and the log."""

    index: int
    corrections: Path
    log: Path
    perturbed: tuple[str, ...]


def log_name(index: int, fmt: str) -> str:
    """File name of the log of perturbation ``index`` for a log format."""
    stem = f"excite_{index:02d}"
    return {"mcap": f"{stem}.mcap", "rosbag1": f"{stem}.bag"}.get(fmt, stem)


@dataclass(frozen=True)
class ExcitationOptions:
    """The perturbation set :func:`fly_excitation` flies, and how, checked when made.

    Parameters
    ----------
    order : int
        Harmonics perturbed, N.
    amplitudes : mapping input -> float, optional
        Perturbation amplitude per input (default that of :func:`excitation_set`).
    design : {"separate", "combined"}
        One coefficient per flight, or all harmonics at once.
    scenario : str or path
        The simulator scenario (a name or a TOML file).
    params : RigParameters, optional
        The rig and its circle (default :class:`~ilctool.rig.parameters.RigParameters`).
    circles : float
        Rounds of the circle flown and logged per flight.
    seed : int
        Seed of the first flight; flight ``i`` uses ``seed + i`` (independent noise).
    fmt : str
        Log format (``mcap``, ``rosbag2``, ``rosbag2-mcap``, ``rosbag1``).
    base : Corrections, optional
        Perturb about these corrections (the operating point; default zero corrections).

    Raises
    ------
    TypeError
        A value of the wrong type (the message names the field).
    ValueError
        A value out of range.
    """

    order: int = 1
    amplitudes: Mapping[str, float] | None = None
    design: str = "separate"
    scenario: str | os.PathLike[str] = "paper"
    params: RigParameters | None = None
    circles: float = 5.0
    seed: int = 0
    fmt: str = "mcap"
    base: Corrections | None = None

    def __post_init__(self) -> None:
        check_int(self, "order", 0)
        check_int(self, "seed", 0)
        if self.amplitudes is not None and not isinstance(self.amplitudes, Mapping):
            raise TypeError(f"amplitudes must be a mapping input -> amplitude, got "
                            f"{type(self.amplitudes).__name__}")
        for name, kind, what in (("design", str, "string"), ("fmt", str, "string"),
                                 ("scenario", str | os.PathLike, "name or path")):
            if not isinstance(getattr(self, name), kind):
                raise TypeError(f"{name} must be a {what}, got {getattr(self, name)!r}")
        if self.params is not None and not isinstance(self.params, RigParameters):
            raise TypeError(f"params must be RigParameters, got {type(self.params).__name__}")
        if self.base is not None and not isinstance(self.base, Corrections):
            raise TypeError(f"base must be Corrections, got {type(self.base).__name__}")
        if isinstance(self.circles, bool) or not isinstance(self.circles, numbers.Real):
            raise TypeError(f"circles must be a number, got {self.circles!r}")
        if not self.circles > 0:
            raise ValueError(f"circles must be > 0, got {self.circles}")


def fly_excitation(
    out_dir: str | os.PathLike[str],
    *,
    options: ExcitationOptions | None = None,
    force: bool = False,
    progress: Callable[[ExcitationFlight], None] | None = None,
    **changes: Any,
) -> list[ExcitationFlight]:
    """Fly every perturbation of :func:`excitation_set` and write its corrections and log.

    Parameters
    ----------
    out_dir : path
        Directory for ``excite_XX.json`` and the logs (created; must not hold them already
        unless ``force``).
    options : ExcitationOptions, optional
        The perturbation set and what to fly (default :class:`ExcitationOptions`).
    force : bool
        Replace existing files.
    progress : callable, optional
        Called with each :class:`ExcitationFlight` when written.
    **changes
        Fields of :class:`ExcitationOptions` overriding those of ``options`` (``order=2``,
        ``scenario="none"``, ``circles=4.0``, ...).

    Returns
    -------
    list of ExcitationFlight

    Raises
    ------
    TypeError
        An unknown keyword argument or an option of the wrong type.
    IlcError
        A bad scenario, format or perturbation set (before anything is written), an existing
        output without ``force``, or a flight that crashed. The flights written before a crash
        stay (each a complete corrections file and log); the crashed flight's corrections file
        is removed.
    """
    from ilctool.sim.rig.run import SimConfig, simulate
    opts = merged(ExcitationOptions, options, changes, "fly_excitation")
    scenario, circles, seed, fmt = opts.scenario, opts.circles, opts.seed, opts.fmt
    out = Path(out_dir)
    params = opts.params or RigParameters()
    corrs = excitation_set(opts.order, opts.amplitudes, params=params, design=opts.design,
                           base=opts.base)
    scen = load_scenario(scenario if isinstance(scenario, str) else Path(scenario))
    if fmt not in WRITTEN:
        raise LogFormatError(f"unknown log format {fmt!r}; choose one of: {', '.join(WRITTEN)}")
    out.mkdir(parents=True, exist_ok=True)
    check_outputs([p for i in range(len(corrs))
                   for p in (out / f"excite_{i:02d}.json", out / log_name(i, fmt))],
                  inputs=source_files(scenario), force=force)
    flights = []
    for i, corr in enumerate(corrs):
        cpath = out / f"excite_{i:02d}.json"
        lpath = out / log_name(i, fmt)
        write_corrections(cpath, corr, force=force)
        try:
            result = simulate(SimConfig(scenario=scen, circles=circles, params=params,
                                        corrections=corr, seed=seed + i,
                                        corrections_sha256=sha256_file(cpath)))
            write_log(lpath, to_recording(result), fmt, force=force)
        except BaseException:
            cpath.unlink(missing_ok=True)   # no corrections file without its log
            raise
        flight = ExcitationFlight(index=i, corrections=cpath, log=lpath,
                                  perturbed=tuple(corr.provenance["excitation"]["perturbed"]))
        flights.append(flight)
        if progress is not None:
            progress(flight)
    return flights


def fit_flight(flight: Flight, *, order: int | str = 1, circles: int = 3, settle: int = 2,
               outputs: Sequence[str] = ("u", "v", "w")) -> FourierFit:
    """The Fourier fit of a simulated flight's error, from its arrays (no file is read).

    The same fit :func:`ilctool.workflows.fit.fit_log` makes of the flight's log: the motion
    capture on its stamps (times of validity, whole nanoseconds as in a log), the reference
    at the control rate, the rig's pendulum length.

    Parameters
    ----------
    flight : Flight
        What :func:`simulate` returned.
    order : int or "auto"
        Harmonics fitted.
    circles : int
        The last complete circles averaged.
    settle : int
        Complete circles skipped after the start.
    outputs : sequence of str
        Error signals, from ``u, v, w, p, q`` (m).

    Returns
    -------
    FourierFit

    Raises
    ------
    TypeError
        ``flight`` is not a :class:`Flight`.
    SegmentationError, FitError
        Too few complete circles for ``settle`` and ``circles``.

    Examples
    --------
    >>> import ilctool
    >>> flight = ilctool.simulate(scenario="none", circles=3)
    >>> fit = ilctool.fit_flight(flight, settle=1, circles=2)
    >>> fit.outputs, fit.order
    (('u', 'v', 'w'), 1)
    """
    if not isinstance(flight, Flight):
        raise TypeError(f"flight must be what ilctool.simulate returns, got "
                        f"{type(flight).__name__}")
    result = flight.result
    every = SAMPLE_HZ // CONTROL_HZ
    t = np.rint(result.t_s * 1e9) * 1e-9   # the log's stamps are whole nanoseconds
    return fit_arrays(t, result.pose_measured[:, :3], result.reference[::every],
                      reference_t_s=t[::every], order=order, circles=circles, settle=settle,
                      outputs=outputs, pendulum_length_m=result.params.pendulum_length_m,
                      name=f"flight (scenario {result.scenario.name}, seed {result.config.seed})")

