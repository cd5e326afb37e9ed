"""``ilctool simulate``: fly the simulated rig and write a flight log."""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import click

from ilctool.cli.options import force_option, progress_enabled
from ilctool.workflows.simulate_files import FORMATS, plural

__all__ = ["command", "FORMAT_CHOICES", "plural", "summary"]

#: Log formats ``--format`` accepts.
FORMAT_CHOICES = FORMATS


def summary(result, path: Path, fmt: str) -> str:  # noqa: ANN001 (SimResult, lazily imported)
    """One paragraph describing a finished flight."""
    p = result.params
    corr = "no corrections"
    its = sorted({int(i) for i in result.iteration})
    if any(its):
        corr = "corrections of iteration " + ", ".join(str(i) for i in its)
    return (
        f"Flew {plural(result.config.circles, 'circle')} ({result.duration_s:.1f} s) of scenario "
        f"'{result.scenario.name}' (seed {result.config.seed}, {corr}) on the circle "
        f"R = {p.radius_m:.3g} m, Omega = {p.omega:.4g} rad/s: peak horizontal error "
        f"{result.peak_horizontal_m():.3f} m, peak height error {result.peak_height_m():.3f} m, "
        f"pendulum within {result.peak_tilt_deg():.1f} deg of vertical. "
        f"Wrote the {fmt} log {path}."
    )


@click.command("simulate", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("-o", "--output", type=click.Path(), required=True,
              help="Log to write: a .mcap or .bag file, or a rosbag2 directory.")
@click.option("--vehicle", type=click.Choice(["rig", "quad"]), default="rig", show_default=True,
              help="rig: the paper's pendulum rig on its circle; quad: a quadrotor under a "
                   "cascaded position controller (Crazyflie/PX4) flying a setpoint table.")
@click.option("--scenario", default=None, metavar="NAME|FILE.toml",
              help="Disturbances: none, noise-only, paper (rig) / default (quad), or a scenario "
                   "TOML file [default: paper for the rig, default for the quad].")
@click.option("--circles", type=click.FloatRange(min=0.5, max=1000), default=None,
              help="Rounds of the circle (rig) or laps of the setpoint table after the "
                   "approach (quad) to fly and log [default: 8 (rig), 5 (quad)].")
@click.option("--setpoints", "setpoints_path", type=click.Path(dir_okay=False), default=None,
              help="Quad: the setpoint table to loop (t,x,y,z,vx,vy,vz,ax,ay,az; row 0 = "
                   "phase 0), e.g. from ilctool export --format setpoints.")
@click.option("--path", "path_name", default=None, metavar="circle|figure8|lissajous|FILE.csv",
              help="Quad: a nominal path to fly instead of --setpoints (ilctool.sim.paths "
                   "defaults, at 1 m/s mean speed; a t,x,y,z CSV at its own period).")
@click.option("--trajectory", "trajectory_path", type=click.Path(dir_okay=False), default=None,
              metavar="FILE.csv",
              help="Quad: fly one pass of this piecewise-polynomial trajectory (Crazyswarm CSV "
                   "Duration,x^0..yaw^7, e.g. figure8.csv or ilctool export --format "
                   "crazyflie) between two hovers, instead of looping --setpoints or --path.")
@click.option("--timescale", type=click.FloatRange(min=0.0, min_open=True), default=1.0,
              show_default=True,
              help="--trajectory: trajectory time t is flown at wall time S*t (S > 1 slower).")
@click.option("--relative", is_flag=True,
              help="--trajectory: start it relative (shifted to begin at --start, where the "
                   "quad hovers), as Crazyswarm's startTrajectory(relative=True); default: "
                   "flown where it is written.")
@click.option("--start", "start_text", default=None, metavar="X,Y,Z",
              help="--trajectory --relative: the hover position the pass starts from, m "
                   "[default: 0,0,1].")
@click.option("--radius", type=click.FloatRange(min=0.0, min_open=True), default=None,
              help="Circle radius, m [default: 0.3].")
@click.option("--rate", type=float, default=None,
              help="Signed circle rate Omega, rad/s [default: the rate that puts the "
                   "pendulum at p_bar = -R/2, 4.146 for R = 0.3 m].")
@click.option("--corrections", "corrections_path", type=click.Path(dir_okay=False),
              default=None, help="Corrections file (ilctool update) to apply.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="Seed of the noise and turbulence.")
@click.option("--format", "fmt", type=click.Choice(FORMAT_CHOICES), default=None,
              help="Log format [default: rosbag1 for .bag, else mcap].")
@force_option
@click.pass_context
def command(ctx: click.Context, output: str, vehicle: str, scenario: str | None,
            circles: float | None, setpoints_path: str | None, path_name: str | None,
            trajectory_path: str | None, timescale: float, relative: bool,
            start_text: str | None, radius: float | None, rate: float | None,
            corrections_path: str | None, seed: int, fmt: str | None, force: bool) -> None:
    """Fly the simulated quadrocopter with its pendulum around the circle and write a log.

    The log holds the motion capture (200 Hz), the reference, the controller's estimated state,
    its commands and the applied correction (50 Hz), and the circle as metadata, in the topics
    that ilctool fit reads.

    \b
    Examples:
      ilctool simulate -o flight.mcap                       # paper scenario, 8 circles
      ilctool simulate -o quiet.bag --scenario noise-only --circles 4
      ilctool simulate -o it1.mcap --corrections corr01.json --seed 1
      ilctool simulate -o bag_dir --format rosbag2 --radius 0.4 --rate 3.5
      ilctool simulate -o quad.mcap --vehicle quad --setpoints path1.csv --circles 5
      ilctool simulate -o pass.mcap --vehicle quad --trajectory figure8.csv --timescale 2 \
          --relative
    """
    from ilctool.workflows.simulate_files import SimulateRequest, simulate_to_file

    if trajectory_path is not None:
        if vehicle != "quad" or setpoints_path is not None or path_name is not None:
            raise click.UsageError("--trajectory applies to --vehicle quad, instead of "
                                   "--setpoints and --path")
        if circles is not None or corrections_path is not None:
            raise click.UsageError("--trajectory flies one pass of the file (fly the export of "
                                   "corrections, ilctool export --format crazyflie); --circles "
                                   "and --corrections do not apply")
        if start_text is not None and not relative:
            raise click.UsageError("--start applies to --relative (an absolute trajectory "
                                   "starts where it is written)")
    elif relative or start_text is not None or timescale != 1.0:
        raise click.UsageError("--timescale, --relative and --start apply to --trajectory")
    elif vehicle == "quad":
        if radius is not None or rate is not None or corrections_path is not None:
            raise click.UsageError("--radius, --rate and --corrections apply to the rig; the "
                                   "quad flies --setpoints (a shaped table) or --path")
        if (setpoints_path is None) == (path_name is None):
            raise click.UsageError("--vehicle quad needs exactly one of --setpoints and --path")
    elif setpoints_path is not None or path_name is not None:
        raise click.UsageError("--setpoints and --path apply to --vehicle quad")
    request = SimulateRequest(
        output=output, vehicle=vehicle, scenario=scenario, circles=circles,
        setpoints_path=setpoints_path, path_name=path_name, trajectory_path=trajectory_path,
        timescale=timescale, relative=relative,
        start_m=parse_start(start_text) if trajectory_path is not None else None,
        radius_m=radius, rate_rad_s=rate, corrections_path=corrections_path, seed=seed,
        fmt=fmt, force=force)
    done = simulate_to_file(request, progress_bar=_progress_bar if progress_enabled(ctx)
                            else None)
    text = {"rig": summary, "quad": quad_summary, "pass": pass_summary}[done.kind]
    click.echo(text(done.result, done.log, done.fmt))


@contextmanager
def _progress_bar(label: str, length: int) -> Iterator[Callable[[int], None]]:
    """A progress bar of ``length`` steps on stderr."""
    with click.progressbar(length=length, label=label, file=sys.stderr,
                           show_eta=False) as bar:
        yield bar.update


def quad_summary(result, path: Path, fmt: str) -> str:  # noqa: ANN001 (QuadResult, lazy)
    """One paragraph describing a finished flight of the quad."""
    s = result.schedule
    return (
        f"Flew {plural(result.config.laps, 'lap')} of {s.period_s:.3f} s after a "
        f"{s.approach_s:.2f} s "
        f"approach ({result.duration_s:.1f} s) on the quad, scenario '{result.scenario.name}' "
        f"(seed {result.config.seed}): tracking error after the first lap RMS "
        f"{result.rms_error_m():.3f} m, peak {result.peak_error_m():.3f} m. "
        f"Wrote the {fmt} log {path}."
    )


def parse_start(text: str | None) -> tuple[float, float, float]:
    """``--start X,Y,Z`` (m); ``None``: :data:`~ilctool.workflows.quad.DEFAULT_START_M`."""
    import math

    from ilctool.workflows.simulate_files import DEFAULT_START_M

    if text is None:
        return DEFAULT_START_M
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise click.BadParameter(f"expected three numbers X,Y,Z (m), got {text!r}",
                                 param_hint="--start")
    return values[0], values[1], values[2]


def pass_summary(result, path: Path, fmt: str) -> str:  # noqa: ANN001 (QuadResult, lazy)
    """One paragraph describing a finished flight of one pass of a trajectory."""
    src = result.config.source
    traj = src.trajectory
    s = result.schedule
    inside = (s.tau_s >= 0.0) & (s.tau_s <= s.period_s)
    err = result.error()[inside]
    import numpy as np

    rms = float(np.sqrt(np.mean(np.sum(err * err, axis=1))))
    how = "relative, from " + ",".join(f"{v:g}" for v in s.position[0]) if src.relative else (
        "as written")
    return (f"Flew one pass of {src.name} ({traj.n_pieces} pieces, {traj.duration:.3f} s at "
            f"timescale {traj.timescale:g}: {traj.wall_duration:.2f} s, {how}) between "
            f"{s.approach_s:.1f} s hovers on the quad, scenario '{result.scenario.name}' "
            f"(seed {result.config.seed}): tracking error over the pass RMS {rms:.3f} m, peak "
            f"{float(np.max(np.linalg.norm(err, axis=1))):.3f} m. Wrote the {fmt} log {path}.")
