"""``ilctool inspect``: describe a flight log (topics, circle, iterations)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import click

from ilctool.cli.options import InputPath, LogOptions, force_option, log_options, output_option

__all__ = ["command", "format_description"]


def _fmt_s(value: float, duration_s: float) -> str:
    """A time of an iteration segment, s since the log's start (a segment open at the log's
    start or end reaches that end: 0 or the log's duration)."""
    if not math.isfinite(value):
        value = 0.0 if value < 0 else duration_s
    return f"{value:.3f}"


def _path_lines(desc) -> list[str]:  # noqa: ANN001 - ilctool.workflows.fit.LogDescription
    """On-path interval, laps, rate and what the detection excluded or tolerated."""
    c = desc.circle
    lines = []
    span = c.t_end - c.t_start
    lines.append(f"on path:   {c.t_start:.3f}..{c.t_end:.3f} s, {desc.complete_circles} complete "
                 f"circles ({span:.2f} s, {c.n_samples} reference samples, "
                 f"{span / c.period_s:.2f} rounds at {1.0 / c.period_s:.4f} Hz)")
    if desc.laps:
        laps = ", ".join(f"{k}: {a:.2f}..{b:.2f}" for k, (a, b) in enumerate(desc.laps))
        lines.append(f"laps:      {len(desc.laps)} complete ({laps} s)")
    else:
        lines.append(f"laps:      none complete: on the circle {span:.2f} s, a round takes "
                     f"{c.period_s:.2f} s")
    excluded = []
    if math.isfinite(c.t_first) and c.t_start - c.t_first > 0:
        excluded.append(f"{c.t_first:.3f}..{c.t_start:.3f} s before the path "
                        "(take-off, approach)")
    if math.isfinite(c.t_last) and c.t_last - c.t_end > 0:
        excluded.append(f"{c.t_end:.3f}..{c.t_last:.3f} s after it (landing, run-off)")
    lines.append("excluded:  " + ("; ".join(excluded) if excluded else "nothing"))
    lines.append(f"tolerated: radial tolerance {c.tolerance_m * 1e3:.2f} mm (radial rms "
                 f"{c.radial_rms * 1e3:.3f} mm), {c.sags} short sag(s) bridged, "
                 f"{c.repeated} repeated sample(s)")
    return lines


def _periodic_lines(desc) -> list[str]:  # noqa: ANN001 - ilctool.workflows.fit.LogDescription
    """The periodic path: period, on-path interval, laps, what was excluded (or the refusal)."""
    per = desc.periodic
    if per is None:
        return []
    p = per.path
    if p is None:
        return [f"periodic:  {per.problem}"]
    span = p.t_end - p.t_start
    drift = ", ".join(f"{a} {d * 1e3:+.1f}" for a, d in zip("xyz", p.drift_m, strict=True))
    lines = [f"periodic:  T {p.period_s:.5f} s ({1.0 / p.period_s:.4f} Hz), extent "
             f"{p.extent_m:.3f} m, phase 2 pi (t - t0)/T from t0 {p.t0_s:.3f} s (start of the "
             "first complete lap)",
             f"on path:   {p.t_start:.3f}..{p.t_end:.3f} s ({span:.2f} s, {span / p.period_s:.2f} "
             f"periods), residual rms {p.residual_rms * 1e3:.2f} mm, drift per lap "
             f"[mm] {drift}"]
    if p.laps:
        laps = ", ".join(f"{k}: {a:.2f}..{b:.2f}" for k, (a, b) in
                         enumerate(p.span(k) for k in range(p.laps)))
        lines.append(f"laps:      {p.laps} complete ({laps} s)")
    excluded = []
    if p.t_start - per.t_first > 0:
        excluded.append(f"{per.t_first:.3f}..{p.t_start:.3f} s before the path "
                        "(take-off, approach)")
    if p.laps and p.t_start < p.bounds[0]:
        excluded.append(f"{p.t_start:.3f}..{p.bounds[0]:.3f} s on the path before the first "
                        "complete lap")
    if p.laps and p.bounds[-1] < p.t_end:
        excluded.append(f"{p.bounds[-1]:.3f}..{p.t_end:.3f} s of an incomplete last lap")
    if per.t_last - p.t_end > 0:
        excluded.append(f"{p.t_end:.3f}..{per.t_last:.3f} s after it (exit, landing)")
    lines.append("excluded:  " + ("; ".join(excluded) if excluded else "nothing"))
    return lines


def format_description(desc) -> str:  # noqa: ANN001 - ilctool.workflows.fit.LogDescription
    """Human-readable text of a :class:`~ilctool.workflows.fit.LogDescription`."""
    lines = [
        f"file:      {desc.file}",
        f"format:    {desc.format}",
        f"duration:  {desc.duration_s:.3f} s ({len(desc.topics)} topics)",
        "topics:",
    ]
    width = max((len(i.topic) for i in desc.topics), default=5)
    twidth = max((len(i.msgtype) for i in desc.topics), default=4)
    for i in desc.topics:
        rate = f"{i.rate_hz:8.2f} Hz" if i.rate_hz is not None else "       - Hz"
        lines.append(f"  {i.topic:<{width}}  {i.msgtype:<{twidth}}  {i.count:8d} msgs  {rate}")
    if desc.metadata:
        lines.append("metadata:")
        for name, rec in sorted(desc.metadata.items()):
            items = ", ".join(f"{k}={v}" for k, v in sorted(rec.items()))
            if len(items) > 200:
                items = items[:197] + "..."
            lines.append(f"  {name}: {items}")
    if desc.preset is not None:
        roles = ", ".join(f"{r}={t}" for r, t in desc.roles.items() if t is not None)
        lines.append(f"topic map: {desc.preset} ({roles})")
    else:
        lines.append("topic map: no preset matches the topics (use --preset or --topics)")
    c = desc.circle
    if c is None:
        lines.append(desc.circle_problem or "no circular reference detected")
        if desc.periodic is not None and desc.periodic.path is not None:
            lines.append("           (a periodic path: ilctool fit fits it)")
        elif desc.preset is not None:
            lines.append("           (ilctool fit refuses this log: it needs a reference on a "
                         "horizontal circle for at least one complete round)")
    else:
        direction = "counter-clockwise" if c.omega > 0 else "clockwise"
        lines.append(
            f"circle:    centre ({c.cx:.4f}, {c.cy:.4f}) m, z0 {c.z0:.4f} m, R {c.radius:.4f} m, "
            f"Omega {c.omega:+.4f} rad/s ({direction}, {c.period_s:.3f} s a round)"
        )
        lines.extend(_path_lines(desc))
        if desc.circle_problem:
            lines.append(f"           {desc.circle_problem}")
    lines.extend(_periodic_lines(desc))
    lines.extend(_iteration_lines(desc))
    return "\n".join(lines)


def _iteration_lines(desc) -> list[str]:  # noqa: ANN001 - ilctool.workflows.fit.LogDescription
    """The iterations with the complete laps of the path inside each: the laps of the periodic
    path when it was described (a figure-eight, a Lissajous path, or a circle fitted as one),
    else the complete circles."""
    per = desc.periodic
    if per is not None and per.path is not None:
        segs, unit, none = per.iterations, "laps", "no complete lap of the periodic path"
    else:
        segs, unit, none = desc.iterations, "circles", "no complete circle"
        if desc.complete_circles == 0 and per is None:
            none += " (another periodic path? --path periodic describes it)"
    if not segs:
        return []
    lines = ["iterations:"]
    for seg in segs:
        label = "none" if seg.iteration is None else str(seg.iteration)
        laps = (f"{unit} {seg.circles[0]}..{seg.circles[-1]} ({len(seg.circles)})"
                if seg.circles else none)
        lines.append(f"  {label:>9}: {_fmt_s(seg.start, desc.duration_s)}.."
                     f"{_fmt_s(seg.end, desc.duration_s)} s, {laps}")
    if any(seg.iteration is None for seg in segs):
        lines.append("           (none: the log records no iteration number)")
    return lines


@click.command(
    "inspect",
    epilog="""\b
Examples:
  ilctool inspect flight.mcap
  ilctool inspect flight.ulg --preset px4
  ilctool inspect bag_dir/ --json > info.json
  ilctool inspect B3_figure8_fast_rep2.csv --preset nanobench --path periodic
  ilctool inspect log201 --preset crazyflie --nominal figure8.csv --timescale 2 --relative
""",
)
@click.argument("log_path", metavar="LOG", type=InputPath("log"))
@log_options
@click.option("--json", "as_json", is_flag=True, help="Print the description as JSON.")
@output_option("Also write the description as JSON to this file.", required=False)
@force_option
def command(log_path: str, log: LogOptions, as_json: bool, output: str | None,
            force: bool) -> None:
    """Describe LOG: format, duration, topics (types, counts, rates), the detected circle
    (centre, radius, Omega, complete circles) and the learning iterations it holds; with
    --path periodic (or auto, when the reference is not a circle) the periodic path too
    (period, on-path interval, laps, what was excluded, or why it is not periodic).

    A log without a circle (a hover) is described all the same, with "no circular reference
    detected" in place of the circle. With --nominal TRAJ.csv (a trajectory flown once per
    flight, at --timescale, maybe --relative) also its passes in the reference: start,
    measured duration, offset, distance from the trajectory (or why there is none).
    """
    from ilctool.workflows.fit_nominal import passes_text
    from ilctool.workflows.log_commands import InspectRequest, inspect_log

    trajectory = log.trajectory_kind(shaped=True)
    log.refuse("inspect", ["settle", "circles", "settle_time", "window", "frame", "order"]
               + ([] if trajectory is not None else ["nominal_path"]))
    found = inspect_log(InspectRequest(Path(log_path), log.files(), path_kind=log.path_kind,
                                       stamp=log.stamp, fmt=log.fmt,
                                       output=None if output is None else Path(output),
                                       force=force))
    if as_json:
        click.echo(json.dumps(found.document, indent=2, sort_keys=True))
    else:
        click.echo(format_description(found.description))
        if found.passes is not None:
            click.echo("\n".join(passes_text(found.passes)))
