"""``ilctool fit``: Fourier fit of the repeated rotating-frame error of a flight log."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import TYPE_CHECKING

import click

from ilctool.cli.options import (
    InputPath,
    LogOptions,
    fit_options,
    force_option,
    output_option,
    parse_outputs,
)

if TYPE_CHECKING:
    from ilctool.workflows.fit import FourierFit

__all__ = ["command", "fit_header", "fit_table", "se_note"]

_log = logging.getLogger(__name__)

#: The outputs that are positions (m): the Fig. 4 norms are taken over these (the error of
#: one frame: rotating u, v, w; inertial x, y, z; path along, cross, normal).
POSITION_OUTPUTS = ("u", "v", "w", "x", "y", "z", "along", "cross", "normal")


def se_note(fit: FourierFit) -> str:
    """How the standard errors of ``fit`` were computed, for the printout (``""``: unknown)."""
    n = len(fit.circles)
    if fit.se_method == "circle-spread":
        if (fit.phase or {}).get("kind") == "nominal":
            return f"; pass-to-pass spread over {n} passes"
        if (fit.phase or {}).get("kind", "circle") != "circle":
            return f"; lap-to-lap spread over {n} laps"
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
    import numpy as np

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
  ilctool fit B3_figure8_fast_rep2.csv --preset nanobench --order auto -o fit.json
  ilctool fit B2_circle_fast_rep3.csv --preset nanobench --path periodic -o fit.json
""",
)
@click.argument("log_path", metavar="LOG", type=InputPath("log"))
@output_option("Fit file to write (JSON, ilctool.fit/1).")
@fit_options
@click.option("--outputs", default="u,v,w", show_default=True,
              help="Errors to fit, from u,v,w,p,q (rotating frame).")
@click.option("--order-cap", "order_cap", type=click.IntRange(min=1), default=10,
              show_default=True, help="Highest order --order auto tests.")
@force_option
def command(log_path: str, output: str, log: LogOptions, iteration: int | None,
            max_gap: float, pendulum_length: float | None, outputs: str, order_cap: int,
            force: bool) -> None:
    """Fit the repeated tracking error of LOG as a Fourier series in the path's phase.

    Finds the path of the reference (a circle, or any closed periodic path: figure-eight,
    Lissajous, vertical loop; --path), the complete laps and the iterations, expresses the
    error in the chosen frame (rotating: u radial, v tangential, w vertical) and averages the
    fit over the last --circles complete laps of the iteration. Writes the fit file (with the
    frame, the phase definition and, for --order auto, the order chosen and why) and prints
    the harmonic norms (paper Fig. 4) and the peak error. --nominal aligns the phase of a
    periodic path to the path the file describes.

    With --nominal TRAJ.csv (a piecewise polynomial trajectory uploaded and flown once per
    flight, at --timescale, maybe --relative) the passes of the trajectory are found in the
    reference, the phase is the trajectory's own time and every pass found (inside --window)
    is fitted, inertial x, y, z.
    """
    from ilctool.workflows.log_commands import FitRequest, fit_to_file

    if log.trajectory_kind(shaped=True) is not None:
        # every pass found (inside --window) is fitted; laps, path and iteration do not apply
        log.refuse("fit --nominal TRAJ.csv", ["path_kind", "settle", "circles", "settle_time"])
        if iteration is not None or pendulum_length is not None or outputs != "u,v,w":
            raise click.UsageError("--iteration, --pendulum-length and --outputs are not used "
                                   "by ilctool fit --nominal TRAJ.csv (inertial x, y, z over "
                                   "its passes)")
    options = log.fit_options(iteration=iteration, max_gap=max_gap,
                              pendulum_length=pendulum_length, outputs=parse_outputs(outputs),
                              order_cap=order_cap)
    result = fit_to_file(FitRequest(Path(log_path), Path(output), options, log.files(),
                                    force=force))
    fit = result.fit
    click.echo(fit_header(fit))
    if fit.order_choice is not None:
        click.echo(f"order: {fit.order_choice.get('reason')}")
    click.echo(fit_table(fit))
    for text in fit.warnings:
        click.echo(f"warning: {text}", err=True)
    click.echo(f"wrote {result.path} in {result.elapsed_s:.2f} s")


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
    it = src.get("iteration")
    which = f"iteration {it}" if it is not None else "the log records no iteration"
    tail = (f"{which}, circles {list(fit.circles)} "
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
