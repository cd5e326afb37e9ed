"""``ilctool simulate`` as one call: :func:`simulate_to_file` flies the rig, the quad looping a
setpoint table or a path, or one pass of a trajectory, as a :class:`SimulateRequest` says, and
writes the log (:mod:`ilctool.workflows.simulate` for the rig, :mod:`ilctool.workflows.quad`
for the quad)."""

from __future__ import annotations

import os
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ilctool.io.outputs import check_outputs
from ilctool.rig.parameters import RigParameters
from ilctool.workflows._options import check_int
from ilctool.workflows.quad import DEFAULT_START_M
from ilctool.workflows.simulate import (
    FORMATS,
    flight_config,
    fly,
    infer_format,
    plural,
    source_files,
)

__all__ = ["DEFAULT_START_M", "FORMATS", "VEHICLES", "ProgressBar", "SimulateOutcome",
           "SimulateRequest", "plural", "simulate_to_file"]

#: What :func:`simulate_to_file` flies.
VEHICLES = ("rig", "quad")
#: A progress bar: called with a label and the number of steps, it gives a context whose value
#: is called with each number of steps done.
ProgressBar = Callable[[str, int], AbstractContextManager[Callable[[int], None]]]


@dataclass(frozen=True)
class SimulateRequest:
    """What ``ilctool simulate`` flies and where it writes the log, checked when made.

    Parameters
    ----------
    output : path
        Log to write: a ``.mcap`` or ``.bag`` file, or a rosbag2 directory.
    vehicle : {"rig", "quad"}
        The paper's pendulum rig on its circle, or the quad under its position controller.
    scenario : str, optional
        A scenario name or TOML file (default ``paper`` for the rig, ``default`` for the quad).
    circles : float, optional
        Rounds of the circle (rig; default 8) or laps of the table or path (quad; default 5).
    setpoints_path, path_name : str, optional
        Quad: the setpoint table to loop, or a nominal path's name or CSV.
    trajectory_path : str, optional
        Quad: fly one pass of this piecewise-polynomial trajectory CSV instead.
    timescale : float
        The trajectory's time scale (wall time S*t).
    relative : bool
        The trajectory starts at ``start_m``, not where it is written.
    start_m : (float, float, float), optional
        Where a relative trajectory starts, m (default
        :data:`~ilctool.workflows.quad.DEFAULT_START_M`).
    radius_m, rate_rad_s : float, optional
        Rig: the circle's radius (m) and signed rate (rad/s) (default those of
        :class:`~ilctool.rig.parameters.RigParameters`).
    corrections_path : str, optional
        Rig: the corrections file flown.
    seed : int
        Seed of the noise and turbulence.
    fmt : str, optional
        Log format (default :func:`infer_format`).
    force : bool
        Replace an existing log.

    Raises
    ------
    TypeError
        A value of the wrong type.
    ValueError
        A vehicle or format not among the choices, a value out of range.
    """

    output: str | os.PathLike[str]
    vehicle: str = "rig"
    scenario: str | None = None
    circles: float | None = None
    setpoints_path: str | None = None
    path_name: str | None = None
    trajectory_path: str | None = None
    timescale: float = 1.0
    relative: bool = False
    start_m: tuple[float, float, float] | None = None
    radius_m: float | None = None
    rate_rad_s: float | None = None
    corrections_path: str | None = None
    seed: int = 0
    fmt: str | None = None
    force: bool = False

    def __post_init__(self) -> None:
        if self.vehicle not in VEHICLES:
            raise ValueError(f"vehicle must be one of {', '.join(VEHICLES)}, got "
                             f"{self.vehicle!r}")
        if self.fmt is not None and self.fmt not in FORMATS:
            raise ValueError(f"fmt must be one of {', '.join(FORMATS)}, got {self.fmt!r}")
        check_int(self, "seed", 0)


@dataclass(frozen=True, eq=False)
class SimulateOutcome:
    """A flight :func:`simulate_to_file` flew and wrote.

    Attributes
    ----------
    kind : {"rig", "quad", "pass"}
        The rig, the quad looping a table or path, or one pass of a trajectory.
    result : SimResult or QuadResult
        The flight.
    log : Path
        The log written.
    fmt : str
        Its format.
    """

    kind: str
    result: Any
    log: Path
    fmt: str


def _with_progress(progress_bar: ProgressBar | None, label: str, length: Callable[[], int],
                   run: Callable[..., Any]) -> Any:
    """``run()``, with ``progress_bar(label, length())`` updated as it goes when given."""
    if progress_bar is None:
        return run()
    with progress_bar(label, length()) as update:
        return run(progress=update)


def simulate_to_file(request: SimulateRequest, *,
                     progress_bar: ProgressBar | None = None) -> SimulateOutcome:
    """Fly what ``request`` says (``ilctool simulate``) and write its log.

    Parameters
    ----------
    request : SimulateRequest
        The vehicle, what it flies and the log.
    progress_bar : callable, optional
        A progress bar (:data:`ProgressBar`) of the flight's control periods.

    Returns
    -------
    SimulateOutcome

    Raises
    ------
    OutputExistsError
        The log exists and not ``force`` (before flying).
    OutputError
        The log is one of the files read, whatever ``force`` says.
    IlcError
        A bad scenario, corrections, setpoint or trajectory file, a crashed flight, an
        unwritable log.
    """
    r = request
    check_outputs([r.output], inputs=source_files(r.corrections_path, r.scenario,
                                                  r.setpoints_path, r.path_name,
                                                  r.trajectory_path), force=r.force)
    target = Path(r.output)
    fmt = r.fmt or infer_format(r.output)
    if r.trajectory_path is not None or r.vehicle == "quad":
        from ilctool.workflows.quad import (
            fly_quad,
            load_setpoints,
            path_source,
            quad_config,
            quad_ticks,
            trajectory_source,
        )

        scenario = r.scenario or "default"
        inputs: list[str] = []
        if r.trajectory_path is not None:
            source: Any = trajectory_source(r.trajectory_path, timescale=r.timescale,
                                            relative=r.relative,
                                            start_m=r.start_m or DEFAULT_START_M)
            config = quad_config(source, scenario=scenario, seed=r.seed,
                                 setpoints_sha256=source.sha256)
            label = f"flying the quad: one pass of {source.name} (seed {r.seed}) into {target}"
            kind = "pass"
            inputs = [r.trajectory_path]
        else:
            laps = 5.0 if r.circles is None else r.circles
            sha = ""
            if r.path_name is not None:
                source = path_source(r.path_name)
            else:
                assert r.setpoints_path is not None
                source, sha = load_setpoints(r.setpoints_path)
            config = quad_config(source, laps=laps, scenario=scenario, seed=r.seed,
                                 setpoints_sha256=sha)
            label = (f"flying the quad: {plural(laps, 'lap')} of scenario '{scenario}' "
                     f"(seed {r.seed}) into {target}")
            kind = "quad"
        flight = _with_progress(
            progress_bar, label, lambda: quad_ticks(config),
            lambda **kw: fly_quad(config, target, fmt=fmt, force=r.force, inputs=inputs, **kw))
    else:
        from ilctool.sim.rig.run import control_periods

        scenario = r.scenario or "paper"
        circles = 8.0 if r.circles is None else r.circles
        overrides: dict[str, Any] = {}
        if r.radius_m is not None:
            overrides["radius_m"] = r.radius_m
        if r.rate_rad_s is not None:
            overrides["omega_rad_s"] = r.rate_rad_s
        rig_config = flight_config(scenario=scenario, circles=circles,
                                   params=RigParameters(**overrides),
                                   corrections=r.corrections_path, seed=r.seed)
        label = (f"flying {plural(circles, 'circle')} of scenario '{scenario}' "
                 f"(seed {r.seed}) into {target}")
        flight = _with_progress(progress_bar, label, lambda: control_periods(rig_config),
                                lambda **kw: fly(rig_config, target, fmt=fmt, force=r.force,
                                                 **kw))
        kind = "rig"
    assert flight.log is not None
    return SimulateOutcome(kind=kind, result=flight.result, log=flight.log, fmt=fmt)
