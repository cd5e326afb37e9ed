"""Fly the bundled quad on a setpoint table or a nominal path and write its log.

>>> table, sha = load_setpoints("path1.csv")                                 # doctest: +SKIP
>>> flight = fly_quad(quad_config(table, laps=5, setpoints_sha256=sha),
...                   "flight1.mcap")                                        # doctest: +SKIP
>>> flight.result.rms_error_m()                                              # doctest: +SKIP
>>> once = trajectory_source("figure8.csv", timescale=2.0)                  # doctest: +SKIP
>>> fly_quad(quad_config(once), "pass.mcap")                                # doctest: +SKIP

The log holds the motion-capture pose and the setpoint flown (the reference role) in the topics
of :mod:`ilctool.sim.quad.recording`, in any format of :mod:`ilctool.io.writers`.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ilctool.io.files import sha256_file
from ilctool.io.outputs import check_outputs
from ilctool.io.setpoints import read_setpoints
from ilctool.io.trajectory_csv import file_sha256, read_trajectory_csv
from ilctool.io.writers import write_log
from ilctool.sim.paths import TablePath, make_path
from ilctool.sim.quad.params import QuadParameters
from ilctool.sim.quad.recording import TOPIC_SETS, quad_recording
from ilctool.sim.quad.run import QuadConfig, simulate_quad
from ilctool.sim.quad.scenarios import load_quad_scenario
from ilctool.sim.quad.schedule import DEFAULT_HOVER_S, PassSource, PathSource, schedule
from ilctool.workflows.simulate import infer_format

if TYPE_CHECKING:
    from ilctool.io.setpoints import SetpointTable
    from ilctool.sim.quad.params import QuadParameters
    from ilctool.sim.quad.run import QuadConfig, QuadResult
    from ilctool.sim.quad.scenarios import QuadScenario
    from ilctool.sim.quad.schedule import PassSource, PathSource, Source

__all__ = ["QuadFlight", "load_setpoints", "path_source", "trajectory_source", "quad_config",
           "fly_quad", "quad_ticks", "DEFAULT_SPEED_M_S", "DEFAULT_START_M"]

#: Mean speed a named path is flown at unless told otherwise (the NanoBench flights' 1 m/s).
DEFAULT_SPEED_M_S = 1.0
#: Where the quad hovers before a relative trajectory (Crazyswarm's examples take off to 1 m).
DEFAULT_START_M: tuple[float, float, float] = (0.0, 0.0, 1.0)


@dataclass(frozen=True, eq=False)
class QuadFlight:
    """One flight of the quad and the log written of it (``None`` when kept in memory)."""

    result: QuadResult
    log: Path | None
    fmt: str | None


def load_setpoints(file: str | os.PathLike[str]) -> tuple[SetpointTable, str]:
    """Read a setpoint table file and its sha256 (recorded in the log's metadata)."""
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
    path = make_path(name)
    if period_s is None:
        if isinstance(path, TablePath) and speed_m_s is None:
            period_s = path.period_s
        else:
            period_s = path.period_for_speed(speed_m_s or DEFAULT_SPEED_M_S)
    return PathSource(path, float(period_s))


def trajectory_source(file: str | os.PathLike[str], *, timescale: float = 1.0,
                      relative: bool = False,
                      start_m: tuple[float, float, float] = DEFAULT_START_M,
                      hover_before_s: float | None = None,
                      hover_after_s: float | None = None) -> PassSource:
    """One pass of the piecewise-polynomial trajectory in ``file`` (Crazyswarm CSV), started as
    the Crazyflie high-level commander starts it.

    Parameters
    ----------
    file : path
        ``Duration,x^0..x^7,y^0..y^7,z^0..z^7,yaw^0..yaw^7`` (:mod:`ilctool.io.trajectory_csv`).
    timescale : float
        ``S``: trajectory time ``tau`` is flown at wall time ``S tau``.
    relative : bool
        Started relative (Crazyswarm's ``startTrajectory(relative=True)``): the trajectory is
        shifted so that it starts at ``start_m``, where the vehicle hovers; else (default, as
        ``ilctool fit --nominal`` without ``--relative``) flown where it is written, the
        vehicle hovering at its first point.
    start_m : (x, y, z)
        The hover position of a relative start, m.
    hover_before_s, hover_after_s : float, optional
        Hover before and after the pass (default
        :data:`~ilctool.sim.quad.schedule.DEFAULT_HOVER_S` each).

    Raises
    ------
    FileFormatError
        An unreadable or malformed trajectory file.
    TrajectoryError
        A bad timescale or start.
    """
    import numpy as np

    traj = read_trajectory_csv(file).with_timescale(timescale)
    offset = np.zeros(3)
    if relative:
        offset = np.asarray(start_m, dtype=np.float64) - traj.start_position()
    return PassSource(traj.with_offset(offset),
                      DEFAULT_HOVER_S if hover_before_s is None else hover_before_s,
                      DEFAULT_HOVER_S if hover_after_s is None else hover_after_s,
                      name=Path(file).name, sha256=file_sha256(file), relative=relative)


def quad_config(source: Source, *, laps: float = 5.0,
                scenario: str | QuadScenario = "default", seed: int = 0, iteration: int = 0,
                params: QuadParameters | None = None, approach_s: float | None = None,
                setpoints_sha256: str = "") -> QuadConfig:
    """The :class:`~ilctool.sim.quad.run.QuadConfig` of a flight (scenario loaded first, so a
    bad one fails before anything is flown)."""
    return QuadConfig(source=source, laps=laps, scenario=load_quad_scenario(scenario),
                      params=params or QuadParameters(), seed=seed, approach_s=approach_s,
                      iteration=iteration, setpoints_sha256=setpoints_sha256)


def quad_ticks(config: QuadConfig) -> int:
    """Control periods the flight of ``config`` takes (the length of a progress bar)."""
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
