"""``ilctool predict``: the error a path will have before it is flown, from a model."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ilctool.cli.options import (
    PREDICT_LAPS,
    CircleCount,
    frame_option,
    lap_default_text,
    nominal_trajectory,
    settle_time_option,
    stack_read_options,
    trajectory_options,
)

__all__ = ["command"]


@click.command("predict", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("target", metavar="LOG_OR_PATH")
@click.option("--model", "model_path", type=click.Path(exists=True, dir_okay=False),
              required=True, help="Setpoint-offset model (identify --method reference).")
@click.option("--speed", type=float, default=None,
              help="Named path (circle, figure8, lissajous): mean speed, m/s (default 1).")
@click.option("--circles", type=CircleCount(), default=None,
              show_default=lap_default_text("circles", PREDICT_LAPS.circles),
              help="LOG: use the last M complete laps; 'all': every one after --settle.")
@click.option("--settle", type=click.IntRange(min=0), default=None,
              show_default=lap_default_text("settle", PREDICT_LAPS.settle),
              help="LOG: complete laps skipped at the start.")
@click.option("--window", metavar="T0:T1", default=None, help="LOG: laps inside T0..T1 s.")
@click.option("--preset", "preset_name", default=None, help="LOG: topic preset.")
@click.option("--topics", "topics_file", type=click.Path(dir_okay=False), default=None,
              help="LOG: TOML topic map.")
@click.option("--stamp", type=click.Choice(["header", "log"]), default="header",
              show_default=True, help="LOG: sample time.")
@settle_time_option
@frame_option
@click.option("--nominal", "nominal_file", type=click.Path(exists=True, dir_okay=False),
              default=None,
              help="LOG flew this trajectory CSV (Duration,x^0..x^7,...) once: its pass is the "
                   "lap (with --timescale, --relative). A trajectory CSV as LOG_OR_PATH is the "
                   "path itself, at --timescale.")
@trajectory_options
def command(target: str, model_path: str, speed: float | None, frame: str,
            nominal_file: str | None, timescale: float, relative: bool, **read: Any) -> None:
    """Predict position minus setpoint, (G(j k w) - 1) R_k per harmonic, for a path: a log
    of it (its reference; the measured error is printed beside), a setpoint table (.csv) or
    a named path. RMS per axis, inertial (x, y, z) and path frame (along-track, cross-track
    (radial on a circle, positive inwards), normal); then the mean over a lap in the path
    frame (a circle's steady along-track and radial error).

    \b
    Examples:
      ilctool predict --model model.json flight_slow.csv --preset nanobench
      ilctool predict --model model.json figure8 --speed 1.5
      ilctool predict --model model.json path1.csv
      ilctool predict --model model.json figure8.csv --timescale 2
      ilctool predict --model model.json log201 --preset crazyflie --nominal figure8.csv \\
          --timescale 2 --relative
    """
    import numpy as np

    from ilctool.io.files import read_model
    from ilctool.workflows.predict import load_path, predict
    from ilctool.workflows.stack_model import is_setpoint_model

    model = read_model(model_path)
    if not is_setpoint_model(model):
        from ilctool.errors import MismatchError

        raise MismatchError(f"{Path(model_path).name}: not a setpoint-offset model (inputs "
                            f"{', '.join(model.inputs)})")
    from ilctool.workflows.fit_nominal import is_trajectory_file

    options = stack_read_options(**read, builtin=PREDICT_LAPS)
    if nominal_file is None and is_trajectory_file(target):
        from ilctool.core.nominal import NominalPath
        from ilctool.workflows.update_nominal import nominal_record

        spec = nominal_trajectory(target, timescale, relative)
        path, flight = NominalPath.from_dict(nominal_record(spec)), None
    elif nominal_file is not None:
        from ilctool.workflows.nominal_flight import read_pass_flight
        from ilctool.workflows.stack import nominal_of

        spec = nominal_trajectory(nominal_file, timescale, relative)
        if spec is None:
            raise click.UsageError("--nominal of predict is a trajectory CSV "
                                   "(Duration,x^0..x^7,y^0..,z^0..,yaw^0..)")
        flight = read_pass_flight(target, spec, topic_map=options["topic_map"],
                                  stamp=options["stamp"], fmt=options["fmt"],
                                  window=options["window"])
        path = nominal_of(flight)
    else:
        nominal_trajectory(None, timescale, relative)  # refuses --timescale without a file
        path, flight = load_path(target, speed_m_s=speed, read_options=options)
    pred = predict(model, path, flight)  # type: ignore[arg-type]
    rms = lambda x: np.sqrt(np.mean(np.asarray(x) ** 2, axis=0))  # noqa: E731
    click.echo(f"path: period {path.period_s:.4g} s, {path.order} harmonics; frame {frame}")
    click.echo(f"{'':>12}  {'x':>8}  {'y':>8}  {'z':>8}  {'along':>8}  {'cross':>8}  "
               f"{'normal':>8}   [rms, m]")
    rows = [("predicted", rms(pred.inertial), rms(pred.path_frame))]
    if pred.measured_inertial is not None and pred.measured_path is not None:
        rows.append(("measured", rms(pred.measured_inertial), rms(pred.measured_path)))
    for label, a, b in rows:
        click.echo(f"{label:>12}  " + "  ".join(f"{v:8.4f}" for v in (*a, *b)))
    if pred.measured_spread is not None:
        click.echo(f"{'lap spread':>12}  {'':>8}  {'':>8}  {'':>8}  "
                   + "  ".join(f"{v:8.4f}" for v in pred.measured_spread))
    means = [("predicted", pred.path_frame)]
    if pred.measured_path is not None:
        means.append(("measured", pred.measured_path))
    for label, pf in means:
        click.echo(f"{label:>12}  {'':>8}  {'':>8}  {'':>8}  "
                   + "  ".join(f"{v:8.4f}" for v in np.mean(pf, axis=0)) + "   [mean, m]")
