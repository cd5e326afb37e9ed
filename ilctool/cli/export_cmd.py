"""``ilctool export``: a corrections file for the flight side (shaped path or ROS 2 params)."""

from __future__ import annotations

import click

from ilctool.cli.options import force_option, output_option
from ilctool.workflows.export import FORMATS as EXPORT_FORMATS
from ilctool.workflows.export import FRAMES

__all__ = ["command", "FORMATS"]

#: Export formats (:data:`ilctool.workflows.export.FORMATS`, a light module).
FORMATS = EXPORT_FORMATS


@click.command("export", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("corrections_path", metavar="CORR.json", type=click.Path(exists=True,
                                                                          dir_okay=False))
@click.option("--format", "kind", type=click.Choice(FORMATS), required=True,
              help="setpoints: CSV t,x,y,z,vx,vy,vz,ax,ay,az of one period of the shaped path "
                   "(row 0 = phase 0; one-pass corrections: the pass, 0 to S*T inclusive); "
                   "crazyflie: the high-level commander's polynomial CSV (one-pass "
                   "corrections: the shaped trajectory at the nominal's durations, started "
                   "with the same timescale); ros2-params: the coefficients as ROS 2 "
                   "parameters.")
@click.option("--rate", "rate_hz", type=float, default=100.0, show_default=True,
              help="setpoints: table rate, Hz.")
@click.option("--frame", type=click.Choice(FRAMES), default="enu", show_default=True,
              help="setpoints: enu (ilctool's z-up frame, t,x,y,z,...) or ned for a NED "
                   "autopilot (t,north,east,down,v_north,...,a_down: PX4 offboard "
                   "TrajectorySetpoint, ArduPilot Guided SET_POSITION_TARGET_LOCAL_NED).")
@click.option("--nominal", "nominal_only", is_flag=True,
              help="The nominal path alone (no correction), in the same phase.")
@output_option("File to write.")
@force_option
def command(corrections_path: str, kind: str, rate_hz: float, frame: str, nominal_only: bool,
            output: str, force: bool) -> None:
    """Write what the flight side flies: the shaped path (nominal path + setpoint offsets) of
    a corrections file written by ilctool update with a setpoint-offset model.

    \b
    Examples:
      ilctool export corr1.json --format setpoints -o path1.csv
      ilctool export corr1.json --format setpoints --frame ned --rate 50 -o path1_ned.csv
      ilctool export corr1.json --format crazyflie -o traj1.csv
      ilctool export corr1.json --format setpoints --nominal -o nominal.csv
      ilctool export corr1.json --format crazyflie -o shaped.csv   # one-pass corrections
    """
    from ilctool.workflows.export import ExportOptions, run_export

    outcome = run_export(ExportOptions(corrections_path, kind, output, nominal_only=nominal_only,
                                       rate_hz=rate_hz, frame=frame, force=force))
    shaped = outcome.trajectory
    if shaped is None:
        ned = ", NED" if frame == "ned" else ""
        click.echo(f"wrote {outcome.written} ({kind}{ned}"
                   f"{', nominal path' if nominal_only else ''})")
        return
    for text in shaped.warnings:
        click.echo(f"warning: {text}", err=True)
    what = "nominal trajectory" if nominal_only else "shaped trajectory"
    how = (f"{shaped.pieces} pieces at the nominal's durations, max deviation "
           f"{shaped.deviation_m * 1e3:.3g} mm" if kind == "crazyflie"
           else f"{shaped.timescale * shaped.duration_s:.3f} s of wall time")
    click.echo(f"wrote {outcome.written} ({kind}, {what}: {how}); phase 0 = the trajectory's "
               f"start, {shaped.duration_s:.4g} s of trajectory time: start it with timescale "
               f"{shaped.timescale:g}, as the nominal one")
