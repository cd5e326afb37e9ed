"""Fly the bundled quad on a setpoint table or a nominal path and write its log.

>>> table, sha = load_setpoints("path1.csv")                                 # doctest: +SKIP
>>> flight = fly_quad(quad_config(table, laps=5, setpoints_sha256=sha),
...                   "flight1.mcap")                                        # doctest: +SKIP
>>> flight.result.rms_error_m()                                              # doctest: +SKIP

The log holds the motion-capture pose and the setpoint flown (the reference role) in the topics
of :mod:`ilctool.sim.quad.recording`, in any format of :mod:`ilctool.io.writers`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ilctool.io.setpoints import SetpointTable
    from ilctool.sim.quad.params import QuadParameters
    from ilctool.sim.quad.run import QuadConfig, QuadResult
    from ilctool.sim.quad.scenarios import QuadScenario
    from ilctool.sim.quad.schedule import PathSource, Source

__all__ = ["QuadFlight", "load_setpoints", "path_source", "quad_config", "fly_quad",
           "quad_ticks", "DEFAULT_SPEED_M_S"]

#: Mean speed a named path is flown at unless told otherwise (the NanoBench flights' 1 m/s).
DEFAULT_SPEED_M_S = 1.0


@dataclass(frozen=True, eq=False)
class QuadFlight:
    """One flight of the quad and the log written of it (``None`` when kept in memory)."""

    result: QuadResult
    log: Path | None
    fmt: str | None


def load_setpoints(file: str | os.PathLike[str]) -> tuple[SetpointTable, str]:
    """Read a setpoint table file and its sha256 (recorded in the log's metadata)."""
    from ilctool.io.files import sha256_file
    from ilctool.io.setpoints import read_setpoints

    return read_setpoints(file), sha256_file(file)


def path_source(name: str, *, speed_m_s: float | None = None,
                period_s: float | None = None) -> PathSource:
    """A path of :mod:`ilctool.sim.paths` (``circle``, ``figure8``, ``lissajous`` with their
    default sizes, or a ``t,x,y,z`` CSV file) and the period it is flown with: ``period_s``, else
    the CSV's own period, else the period at mean speed ``speed_m_s``
    (:data:`DEFAULT_SPEED_M_S`).

    Raises
    ------
    SimulationError
        Unknown path, unreadable CSV, bad speed or period.
    """
    from ilctool.sim.paths import TablePath, make_path
    from ilctool.sim.quad.schedule import PathSource

    path = make_path(name)
    if period_s is None:
        if isinstance(path, TablePath) and speed_m_s is None:
            period_s = path.period_s
        else:
            period_s = path.period_for_speed(speed_m_s or DEFAULT_SPEED_M_S)
    return PathSource(path, float(period_s))


def quad_config(source: Source, *, laps: float = 5.0,
                scenario: str | QuadScenario = "default", seed: int = 0, iteration: int = 0,
                params: QuadParameters | None = None, approach_s: float | None = None,
                setpoints_sha256: str = "") -> QuadConfig:
    """The :class:`~ilctool.sim.quad.run.QuadConfig` of a flight (scenario loaded first, so a
    bad one fails before anything is flown)."""
    from ilctool.sim.quad.params import QuadParameters
    from ilctool.sim.quad.run import QuadConfig
    from ilctool.sim.quad.scenarios import load_quad_scenario

    return QuadConfig(source=source, laps=laps, scenario=load_quad_scenario(scenario),
                      params=params or QuadParameters(), seed=seed, approach_s=approach_s,
                      iteration=iteration, setpoints_sha256=setpoints_sha256)


def quad_ticks(config: QuadConfig) -> int:
    """Control periods the flight of ``config`` takes (the length of a progress bar)."""
    from ilctool.sim.quad.schedule import schedule

    return int(schedule(config.source, config.laps, dt_s=config.params.dt_s,
                        approach_s=config.approach_s).t_s.shape[0])


def fly_quad(config: QuadConfig, output: str | os.PathLike[str] | None = None, *,
             fmt: str | None = None, topics: str = "crazyswarm2", force: bool = False,
             progress: Callable[[int], None] | None = None,
             inputs: Iterable[str | os.PathLike[str] | None] = ()) -> QuadFlight:
    """Fly ``config`` and, given ``output``, write its log.

    Parameters
    ----------
    config : QuadConfig
    output : path, optional
        A ``.mcap`` or ``.bag`` file or a rosbag2 directory; ``None`` keeps it in memory.
    fmt : str, optional
        ``mcap``, ``rosbag2``, ``rosbag2-mcap`` or ``rosbag1`` (default from the name:
        :func:`ilctool.workflows.simulate.infer_format`).
    topics : str
        ``crazyswarm2`` (``/cf1/pose``, ``/cf1/cmd_full_state``) or ``ilctool``
        (``/vehicle/pose``, ``/vehicle/reference``).
    inputs : iterable of path
        The files ``config`` was read from (setpoint table, scenario): ``output`` must not be
        one of them.

    Raises
    ------
    OutputExistsError
        ``output`` exists and not ``force`` (checked before flying).
    OutputError
        ``output`` is one of ``inputs``, whatever ``force`` says.
    IlcError
        A crashed flight, a bad configuration, an unwritable log.
    """
    from ilctool.io.outputs import check_outputs
    from ilctool.io.writers import write_log
    from ilctool.sim.quad.recording import TOPIC_SETS, quad_recording
    from ilctool.sim.quad.run import simulate_quad
    from ilctool.workflows.simulate import infer_format

    if topics not in TOPIC_SETS:
        from ilctool.errors import SimulationError

        raise SimulationError(f"unknown topic set {topics!r}; choose one of "
                              f"{', '.join(TOPIC_SETS)}")
    if output is not None:
        check_outputs([output], inputs=inputs, force=force)
    result = simulate_quad(config, progress=progress)
    if output is None:
        return QuadFlight(result, None, None)
    fmt = fmt or infer_format(output)
    log = write_log(Path(output), quad_recording(result, topics), fmt, force=force)
    return QuadFlight(result, log, fmt)
