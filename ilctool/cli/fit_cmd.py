"""``ilctool fit``: Fourier fit of the repeated rotating-frame error of a flight log."""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

import click
import numpy as np

from ilctool.cli.options import (
    InputPath,
    fit_log_options,
    fit_options,
    force_option,
    nominal_trajectory,
    output_option,
    parse_outputs,
    settle_time_option,
    trajectory_options,
)
from ilctool.core.types import FourierFit

__all__ = ["command", "fit_header", "fit_table", "se_note"]

log = logging.getLogger(__name__)

#: The outputs that are positions (m): the Fig. 4 norms are taken over these (the error of
#: one frame: rotating u, v, w; inertial x, y, z; path along, cross, normal).
POSITION_OUTPUTS = ("u", "v", "w", "x", "y", "z", "along", "cross", "normal")


def se_note(fit: FourierFit) -> str:
    """How the standard errors of ``fit`` were computed, for the printout (``""``: unknown)."""
    n = len(fit.circles)
    if fit.se_method == "circle-spread":
        return f"; circle-to-circle spread over {n} circles"
    if fit.se_method == "newey-west":
        lags = fit.source.get("se_lags")
        bw = f", bandwidth {lags} samples" if lags is not None else ""
        return (f"; one circle: Newey-West, autocorrelated residuals{bw}; "
                "fit 2+ circles for a circle-to-circle spread")
    if fit.se_method == "newey-west-prewhitened":
        lags = fit.source.get("se_lags")
        bw = f", bandwidth {lags} samples" if lags is not None else ""
        return (f"; one pass: VAR(1)-prewhitened Newey-West, autocorrelated residuals{bw}; "
                "fit 2+ passes for a pass-to-pass spread")
    if fit.se_method == "least-squares":
        return "; one circle: least squares, white residuals assumed (optimistic)"
    return ""


def fit_table(fit: FourierFit) -> str:
    """The Fig. 4 style summary: norms over the position outputs per harmonic, and the peaks.

    ``||C a0||``, ``||C a_k||`` and ``||C b_k||`` are Euclidean norms over the outputs among
    the position errors of the fit's frame (u, v, w or x, y, z or along, cross, normal; m);
    other outputs (p, q) are listed by themselves.
    """
    pos = [i for i, o in enumerate(fit.outputs) if o in POSITION_OUTPUTS]
    names = ",".join(fit.outputs[i] for i in pos)
    lines = []
    if pos:
        lines.append(f"harmonic   ||C a_k|| [m]   ||C b_k|| [m]     (norm over {names})")
        lines.append(f"  k=0      {np.linalg.norm(fit.a0[pos]):11.6f}                    "
                     "(||C a0||)")
        for k in range(1, fit.order + 1):
            lines.append(f"  k={k:<5d}  {np.linalg.norm(fit.a[k - 1, pos]):11.6f}   "
                         f"{np.linalg.norm(fit.b[k - 1, pos]):11.6f}")
    lines.append(f"coefficients (value +- standard error{se_note(fit)}) [m]:")
    for j, o in enumerate(fit.outputs):
        parts = [f"a0 {fit.a0[j]:+.5f}+-{fit.a0_se[j]:.5f}"]
        for k in range(1, fit.order + 1):
            parts.append(f"a{k} {fit.a[k - 1, j]:+.5f}+-{fit.a_se[k - 1, j]:.5f}")
            parts.append(f"b{k} {fit.b[k - 1, j]:+.5f}+-{fit.b_se[k - 1, j]:.5f}")
        lines.append(f"  {o}: " + "  ".join(parts))
    if fit.peak is not None and fit.rms is not None:
        peaks = ", ".join(f"{o} {fit.peak[j]:.4f}" for j, o in enumerate(fit.outputs))
        rms = ", ".join(f"{o} {fit.rms[j]:.4f}" for j, o in enumerate(fit.outputs))
        lines.append(f"peak error [m]: {peaks}")
        lines.append(f"rms error [m]:  {rms}")
    if fit.peak_horizontal is not None:
        lines.append(f"peak horizontal error [m]: {fit.peak_horizontal:.4f}")
    return "\n".join(lines)


@click.command(
    "fit",
    epilog="""\b
Examples:
  ilctool fit flight.mcap -o fit.json
  ilctool fit flight.ulg --preset px4 --circles 5 --settle 1 -o fit.json
  ilctool fit run/ --window 30:45 --outputs u,v,w,p,q -o fit.json
  ilctool fit log.csv --topics my_topics.toml --iteration 2 -o fit.json
  ilctool fit B2_circle_fast_rep3.csv --preset nanobench -o fit.json
  ilctool fit B2_circle_fast_rep3.csv --preset nanobench --settle-time 0 -o fit.json
  ilctool fit B3_figure8_fast_rep2.csv --preset nanobench --path periodic --frame inertial \\
      --order auto -o fit.json
""",
)
@click.argument("log_path", metavar="LOG", type=InputPath("log"))
@output_option("Fit file to write (JSON, ilctool.fit/1).")
@fit_options
@click.option("--outputs", default="u,v,w", show_default=True,
              help="Errors to fit, from u,v,w,p,q (rotating frame).")
# --path and --frame are checked by the fit (check_path_options): a bad value is one line.
@click.option("--path", "path_kind", metavar="circle|periodic|auto",
              default="circle", show_default=True,
              help="Reference path: the paper's circle (angle phase), any periodic path "
                   "(phase 2 pi (t - t0)/T, laps counted like circles), or auto (a circle "
                   "if it is one, else periodic).")
@click.option("--frame", metavar="rotating|inertial|path", default=None,
              help="Error frame: rotating (circle: u, v, w), inertial (x, y, z), path "
                   "(along, cross, normal). Default: rotating for a circle, inertial else.")
@click.option("--order-cap", "order_cap", type=click.IntRange(min=1), default=10,
              show_default=True, help="Highest order --order auto tests.")
@click.option("--nominal", "nominal_file", type=click.Path(exists=True, dir_okay=False),
              default=None,
              help="A trajectory CSV (Duration,x^0..x^7,..., Crazyswarm's figure8.csv): "
                   "fit its passes, flown once each (with --timescale, --relative); or, with "
                   "--path periodic, align the phase to the path this corrections file (its "
                   "nominal path shaped by its offsets) or setpoint table (.csv) describes "
                   "(default: the phase starts at the first complete lap).")
@trajectory_options
@settle_time_option
@force_option
def command(log_path: str, output: str, order: int | str, circles: int | str, settle: int,
            window: str | None, iteration: int | None, preset_name: str | None,
            topics_file: str | None, outputs: str, path_kind: str, frame: str | None,
            order_cap: int, max_gap: float, stamp: str, fmt: str | None,
            pendulum_length: float | None, nominal_file: str | None, timescale: float,
            relative: bool, settle_time: float | None, force: bool) -> None:
    """Fit the repeated tracking error of LOG as a Fourier series in the path's phase.

    Finds the circle of the reference (or, with --path periodic, any closed periodic path:
    figure-eight, Lissajous, vertical loop), the complete circles (laps) and the iterations,
    expresses the error in the chosen frame (rotating: u radial, v tangential, w vertical)
    and averages the fit over the last --circles complete laps of the iteration. Writes the
    fit file (with the frame, the phase definition and, for --order auto, the order chosen
    and why) and prints the harmonic norms (paper Fig. 4) and the peak error.

    With --nominal TRAJ.csv (an uploaded trajectory flown once per flight) the passes of the
    trajectory at --timescale are found in the reference, the phase is the trajectory's own
    time and every pass found (inside --window) is fitted, inertial x, y, z.
    """
    from ilctool.io.outputs import check_outputs
    from ilctool.workflows.fit import fit_log
    from ilctool.workflows.fit_periodic import load_nominal

    out = Path(output)
    check_outputs([out], inputs=[log_path, topics_file, nominal_file], force=force)
    t_start = time.perf_counter()
    trajectory = nominal_trajectory(nominal_file, timescale, relative)
    if trajectory is not None:
        fit = _fit_passes(log_path, trajectory, order=order, window=window,
                          preset_name=preset_name, topics_file=topics_file, max_gap=max_gap,
                          stamp=stamp, fmt=fmt, frame=frame, order_cap=order_cap)
        _report(out, fit, time.perf_counter() - t_start, force)
        return
    nominal = None if nominal_file is None else load_nominal(nominal_file)
    fit = fit_log(log_path, outputs=parse_outputs(outputs), path_kind=path_kind, frame=frame,
                  order_cap=order_cap, nominal=nominal,
                  **fit_log_options(order=order, circles=circles, settle=settle, window=window,
                                    settle_time=settle_time,
                                    iteration=iteration, preset_name=preset_name,
                                    topics_file=topics_file, max_gap=max_gap, stamp=stamp,
                                    fmt=fmt, pendulum_length=pendulum_length))
    _report(out, fit, time.perf_counter() - t_start, force)


def _fit_passes(log_path: str, trajectory: Any, *, order: int | str, window: str | None,
                preset_name: str | None, topics_file: str | None, max_gap: float, stamp: str,
                fmt: str | None, frame: str | None, order_cap: int) -> FourierFit:
    """The fit of the passes of an uploaded trajectory (``--nominal TRAJ.csv``)."""
    from ilctool.workflows.fit_nominal import fit_nominal_log

    opts = fit_log_options(order=order, circles=None, settle=None, window=window,
                           iteration=None, preset_name=preset_name, topics_file=topics_file,
                           max_gap=max_gap, stamp=stamp, fmt=fmt, pendulum_length=None)
    return fit_nominal_log(log_path, trajectory, order=order, window=opts["window"],
                           topic_map=opts["topic_map"], stamp=stamp, fmt=fmt,
                           max_gap_s=max_gap, order_cap=order_cap, frame=frame)


def _report(out: Path, fit: FourierFit, elapsed: float, force: bool) -> None:
    from ilctool.io.files import write_fit

    write_fit(out, fit, force=force)
    click.echo(fit_header(fit))
    if fit.order_choice is not None:
        click.echo(f"order: {fit.order_choice.get('reason')}")
    click.echo(fit_table(fit))
    click.echo(f"wrote {out} in {elapsed:.2f} s")


def fit_header(fit: FourierFit) -> str:
    """The first line of the printout: what path, phase, frame, laps and window were fitted."""
    src = fit.source
    nan = float("nan")
    window = src.get("window_s", [0, 0])
    phase = fit.phase or {}
    if phase.get("kind") == "nominal":
        traj = phase.get("trajectory", {})
        passes = phase.get("passes", [])
        found = "; ".join(f"{p['t_start_s']:.3f}..{p['t_end_s']:.3f} s (measured "
                          f"{p['measured_duration_s']:.4f} s, {p['rms_m'] * 1e3:.1f} mm rms)"
                          for p in passes)
        return (f"{src.get('file')}: {len(passes)} pass(es) of {traj.get('file')} "
                f"({traj.get('duration_s', nan):.4f} s x timescale {phase.get('timescale')} = "
                f"{phase.get('period_s', nan):.4f} s"
                + (", relative" if phase.get("relative") else "")
                + f", omega {fit.omega:+.4f} rad/s): {found}; frame {fit.frame}, "
                f"{src.get('samples')} samples")
    tail = (f"iteration {src.get('iteration')}, circles {list(fit.circles)} "
            f"({window[0]:.2f}..{window[1]:.2f} s, {src.get('samples')} samples)")
    if "path" in src:
        path = src["path"]
        return (f"{src.get('file')}: periodic path T={path.get('period_s', nan):.4f} s "
                f"(omega {fit.omega:+.4f} rad/s), {path.get('laps')} complete laps from "
                f"t0={path.get('t0_s', nan):.3f} s"
                + (" (aligned to the nominal path)" if (fit.phase or {}).get("aligned") else "")
                + f", frame {fit.frame}; "
                + tail.replace("circles", "laps", 1))
    circle = src.get("circle", {})
    frame = "" if fit.frame in (None, "rotating") else f", frame {fit.frame}"
    return (f"{src.get('file')}: circle R={circle.get('radius', nan):.4f} m, "
            f"Omega={fit.omega:+.4f} rad/s, centre ({circle.get('cx', nan):.3f}, "
            f"{circle.get('cy', nan):.3f}), z0={circle.get('z0', nan):.3f} m{frame}; " + tail)
