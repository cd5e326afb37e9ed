"""``ilctool predict``: the error a path will have before it is flown, from a model."""

from __future__ import annotations

from pathlib import Path

import click

from ilctool.cli.options import LogOptions, force_option, log_options, output_option

__all__ = ["command"]


@click.command("predict", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("target", metavar="LOG_OR_PATH")
@click.option("--model", "model_path", type=click.Path(exists=True, dir_okay=False),
              required=True, help="Setpoint-offset model (identify --method reference).")
@click.option("--speed", type=float, default=None,
              help="Named path (circle, figure8, lissajous): mean speed, m/s (default 1).")
@log_options
@output_option("Also write the prediction as JSON (ilctool.prediction/1): RMS and mean per "
               "axis, predicted and measured, and the warnings.", required=False)
@force_option
def command(target: str, model_path: str, speed: float | None, log: LogOptions,
            output: str | None, force: bool) -> None:
    """Predict position minus setpoint, (G(j k w) - 1) R_k per harmonic, for a path: a log
    of it (its reference; the measured error is printed beside), a setpoint table (.csv), a
    trajectory CSV (Duration,x^0..x^7,..., at --timescale; or --nominal TRAJ.csv with a
    one-pass LOG of it) or a named path. RMS per axis, inertial (x, y, z) and path frame
    (along-track, cross-track (radial on a circle, positive inwards), normal); then the mean
    over a lap in the path frame (a circle's steady along-track and radial error).

    \b
    Examples:
      ilctool predict --model model.json flight_slow.csv --preset nanobench
      ilctool predict --model model.json figure8 --speed 1.5
      ilctool predict --model model.json path1.csv
      ilctool predict --model model.json figure8.csv --timescale 2
      ilctool predict --model model.json log201 --preset crazyflie --nominal figure8.csv \\
          --timescale 2 --relative
    """
    from ilctool.workflows.fit_nominal import is_trajectory_file
    from ilctool.workflows.predict import PredictRequest, is_named_path, predict_file

    target_is_trajectory = log.nominal_path is None and is_trajectory_file(target)
    trajectory = None if target_is_trajectory else log.trajectory_kind(shaped=True)
    log.refuse("predict", ["order"] + ([] if trajectory is not None else ["nominal_path"])
               + ([] if trajectory is not None or target_is_trajectory
                  else ["timescale", "relative"]))
    frame = log.setpoint_frame()
    if frame != "inertial":
        raise click.UsageError(f"--frame {frame}: predict prints the inertial (x, y, z) and "
                               "the path frame (along, cross, normal) side by side")
    if not target_is_trajectory and trajectory is not None:
        log.refuse("predict --nominal TRAJ.csv", ["path_kind", "settle", "circles",
                                                  "settle_time"])
    elif not target_is_trajectory and is_named_path(target):
        # a named path has no laps, topics or clock to choose
        log.refuse(f"predict {target} (a named path)", [
            "path_kind", "settle", "circles", "settle_time", "window", "preset_name",
            "topics_file", "stamp", "fmt"])
    report = predict_file(PredictRequest(
        target, Path(model_path), log.files(), log.fit_options(), speed_m_s=speed,
        output=None if output is None else Path(output), force=force))
    path, pred = report.path, report.prediction
    click.echo(f"path: period {path.period_s:.4g} s, {path.order} harmonics; frame {frame}")
    click.echo(f"{'':>12}  {'x':>8}  {'y':>8}  {'z':>8}  {'along':>8}  {'cross':>8}  "
               f"{'normal':>8}   [rms, m]")
    for label, a, b in report.rms_rows:
        click.echo(f"{label:>12}  " + "  ".join(f"{v:8.4f}" for v in (*a, *b)))
    if pred.measured_spread is not None:
        click.echo(f"{'lap spread':>12}  {'':>8}  {'':>8}  {'':>8}  "
                   + "  ".join(f"{v:8.4f}" for v in pred.measured_spread))
    for label, mean in report.mean_rows:
        click.echo(f"{label:>12}  {'':>8}  {'':>8}  {'':>8}  "
                   + "  ".join(f"{v:8.4f}" for v in mean) + "   [mean, m]")
    for text in report.warnings:
        click.echo(f"warning: {text}", err=True)
    if report.output is not None:
        click.echo(f"wrote {report.output}")
