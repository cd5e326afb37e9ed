"""``ilctool predict``: the error a path will have before it is flown, from a model."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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
    import numpy as np

    from ilctool.io.files import read_model
    from ilctool.workflows.fit_nominal import is_trajectory_file
    from ilctool.workflows.predict import load_path, predict
    from ilctool.workflows.setpoint_model import is_setpoint_model

    target_is_trajectory = log.nominal_path is None and is_trajectory_file(target)
    trajectory = None if target_is_trajectory else log.trajectory(shaped=True)
    log.refuse("predict", ["order"] + ([] if trajectory is not None else ["nominal_path"])
               + ([] if trajectory is not None or target_is_trajectory
                  else ["timescale", "relative"]))
    frame = log.setpoint_frame()
    if frame != "inertial":
        raise click.UsageError(f"--frame {frame}: predict prints the inertial (x, y, z) and "
                               "the path frame (along, cross, normal) side by side")
    if output is not None:
        from ilctool.io.outputs import check_outputs

        check_outputs([output], inputs=[target, model_path, log.topics_file], force=force)
    model = read_model(model_path)
    if not is_setpoint_model(model):
        from ilctool.errors import MismatchError

        raise MismatchError(f"{Path(model_path).name}: not a setpoint-offset model (inputs "
                            f"{', '.join(model.inputs)})")
    if target_is_trajectory:  # the trajectory itself, at --timescale
        from ilctool.core.paths.nominal import NominalPath
        from ilctool.workflows.fit_nominal import load_trajectory
        from ilctool.workflows.update_nominal import nominal_record

        spec = load_trajectory(target, timescale=log.timescale, relative=log.relative)
        path, flight = NominalPath.from_dict(nominal_record(spec)), None
    elif trajectory is not None:  # a one-pass log of it: its pass is the lap
        from ilctool.workflows.nominal_flight import read_pass_flight
        from ilctool.workflows.setpoint_learning import nominal_of

        log.refuse("predict --nominal TRAJ.csv", ["path_kind", "settle", "circles",
                                                  "settle_time"])
        read = log.read_kwargs()
        flight = read_pass_flight(target, trajectory, topic_map=read["topic_map"],
                                  stamp=read["stamp"], fmt=read["fmt"], window=read["window"])
        path = nominal_of(flight)
    else:
        from ilctool.sim.paths import PATH_KINDS

        if target in PATH_KINDS:
            # a named path has no laps, topics or clock to choose
            log.refuse(f"predict {target} (a named path)", [
                "path_kind", "settle", "circles", "settle_time", "window", "preset_name",
                "topics_file", "stamp", "fmt"])
        path, flight = load_path(target, speed_m_s=speed, read_options=log.read_kwargs())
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
    from ilctool.workflows.verdicts import MIN_AMPLITUDE_M, model_warnings

    # the harmonics the path holds (the rest predict nothing whatever the model says there)
    amplitude = np.hypot(np.asarray(path.a), np.asarray(path.b)).max(axis=1)
    held = [k for k in range(1, path.order + 1) if amplitude[k - 1] >= MIN_AMPLITUDE_M]
    warnings = model_warnings(model, Path(model_path).name, path.omega, path.order, held)
    for text in warnings:
        click.echo(f"warning: {text}", err=True)
    if output is not None:
        _write(output, force, model_path=model_path, target=target, path=path, pred=pred,
               rows=rows, means=means, warnings=warnings)
        click.echo(f"wrote {output}")


def _write(output: str, force: bool, *, model_path: str, target: str, path: Any, pred: Any,
           rows: list[Any], means: list[Any], warnings: list[str]) -> None:
    """The prediction as a JSON document (``-o``)."""
    import json

    import numpy as np

    from ilctool.io.outputs import atomic_write_text

    axes = ("x", "y", "z", "along", "cross", "normal")
    doc: dict[str, Any] = {
        "format": "ilctool.prediction/1", "model": Path(model_path).name,
        "path": {"target": Path(target).name, "period_s": float(path.period_s),
                 "harmonics": int(path.order)},
        "rms_m": {label: dict(zip(axes, [float(v) for v in (*a, *b)], strict=True))
                  for label, a, b in rows},
        "mean_m": {label: dict(zip(axes[3:], [float(v) for v in np.mean(pf, axis=0)],
                                   strict=True)) for label, pf in means},
        "warnings": list(warnings)}
    if pred.measured_spread is not None:
        doc["lap_spread_m"] = dict(zip(axes[3:], [float(v) for v in pred.measured_spread],
                                       strict=True))
    atomic_write_text(output, json.dumps(doc, indent=2, sort_keys=True) + "\n", force=force)
