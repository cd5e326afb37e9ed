"""``ilctool transfer``: learned corrections carried to a new speed, or a fleet's prior."""

from __future__ import annotations

import click

from ilctool.cli.options import InputPath, force_option, output_option

__all__ = ["command"]


@click.command("transfer", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("corrections", metavar="CORR.json...", nargs=-1, required=True,
                type=InputPath("file", dir_okay=False))
@click.option("--model", "model_path", type=InputPath("file", dir_okay=False), default=None,
              help="Setpoint-offset model with a frequency response (identify --method "
                   "reference); required but with --fleet (default there: G = 1).")
@click.option("--speed", "speed_m_s", type=float, default=None,
              help="New mean speed along the path, m/s.")
@click.option("--timescale", type=float, default=None,
              help="Or: new period = the first CORR's period times this (> 1: slower).")
@click.option("--fleet", is_flag=True,
              help="CORR files of several vehicles (one path and speed): write their pooled "
                   "correction with the vehicle-to-vehicle spread as the prior covariance.")
@output_option("Corrections file to write.")
@force_option
def command(corrections: tuple[str, ...], model_path: str | None, speed_m_s: float | None,
            timescale: float | None, fleet: bool, output: str, force: bool) -> None:
    """Start learning at a new speed, or on a new vehicle, near the floor.

    Per harmonic, the disturbance each CORR cancelled is derived from the model at its
    frequencies, the nominal path and the correction; it is held fixed (one speed) or fitted
    as a polynomial in the speed (two: linear, three or more: quadratic) and cancelled through
    the model at the new speed. OUT is an ordinary corrections file (iteration 0): export it,
    fly it, then update --previous OUT. A warning says when the new speed lies outside the
    learned speeds or the model's identified frequencies, and when the fit's residuals are
    large.

    \b
    Examples:
      ilctool transfer corr_slow.json --model model.json --speed 1.0 -o corr_fast.json
      ilctool transfer corr_05.json corr_075.json --model model.json --speed 1.0 -o c1.json
      ilctool transfer corr5.json --model model.json --timescale 0.5 -o twice_as_fast.json
      ilctool transfer cf1.json cf2.json cf3.json --fleet --model model.json -o prior.json
    """
    from ilctool.workflows.transfer import TransferOptions, run_transfer

    options = TransferOptions(corrections, output, model_path=model_path, speed_m_s=speed_m_s,
                              timescale=timescale, fleet=fleet, force=force)
    outcome = run_transfer(options)
    block = outcome.corrections.provenance["transfer"]
    if fleet:
        click.echo(f"wrote {outcome.written} (fleet prior of {len(corrections)} vehicles, "
                   f"period {outcome.period_s:.4g} s, spread {block['spread_sd_mm']:.2f} mm)")
        return
    dist = block["disturbance"]
    learned = ", ".join(f"{d['speed_m_s']:.3g}" for d in block["learned"])
    click.echo(f"learned at {learned} m/s -> {outcome.speed_m_s:.3g} m/s (period "
               f"{outcome.period_s:.4g} s); disturbance degree {dist['degree']} over "
               f"{dist['speeds']} speed(s), uncertainty {dist['sd_mm']:.2f} mm")
    click.echo(f"wrote {outcome.written} (iteration 0, method transfer, "
               f"{len(outcome.warnings)} warning(s))")
