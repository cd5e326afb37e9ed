"""``ilctool model``: write the closed-loop model of the bundled rig (its simulator controller)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from ilctool.cli.options import force_option, output_option
from ilctool.errors import ModelError
from ilctool.workflows.rig_model import INPUT_NAMES, STATE_NAMES, RigModelOutcome

__all__ = ["command", "parse_weights", "parse_output_names", "model_summary"]


def parse_weights(items: tuple[str, ...], option: str,
                  names: tuple[str, ...]) -> dict[str, float]:
    """Parse repeated ``NAME=W`` options into ``{name: weight}``.

    Raises
    ------
    ModelError
        On a malformed item, an unknown name (listing the valid names) or a non-numeric weight.
    """
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise ModelError(f"{option} expects NAME=W, got {item!r}")
        if name not in names:
            raise ModelError(f"{option}: unknown name {name!r}; valid: {', '.join(names)}")
        try:
            out[name] = float(value)
        except ValueError:
            raise ModelError(f"{option} {name}: {value!r} is not a number") from None
    return out


def parse_output_names(text: str) -> tuple[str, ...]:
    """``"u,v,w"`` -> ``("u", "v", "w")``; names are checked by the model builder."""
    return tuple(s.strip() for s in text.split(",") if s.strip())


def model_summary(done: RigModelOutcome) -> str:
    """A few lines: circle, nominal, slowest closed-loop pole."""
    import math

    import numpy as np

    model, params, nom = done.model, done.params, done.nominal
    poles = np.linalg.eigvals(model.A_cl)
    slow = poles[np.argmax(poles.real)]
    return "\n".join([
        f"circle   R = {params.radius_m:g} m, Omega = {params.omega:.4f} rad/s "
        f"({params.period_s:.3f} s a round), L = {params.pendulum_length_m:g} m",
        f"nominal  a_bar = {nom.a_bar:.3f} m/s^2, mu_bar = {math.degrees(nom.mu_bar):.2f} deg, "
        f"p_bar = {nom.p_bar:.4f} m",
        f"loop     slowest pole real part {slow.real:.3f} 1/s; fastest |pole| "
        f"{np.abs(poles).max():.2f} 1/s; outputs {','.join(model.outputs)}",
    ])


@click.command("model", context_settings={"help_option_names": ["-h", "--help"]})
@output_option("Model file to write (JSON, ilctool.model/1).")
@click.option("--radius", type=float, default=0.3, show_default=True, help="Circle radius R, m.")
@click.option("--rate", type=float, default=None,
              help="Signed circle rate Omega, rad/s (positive = counter-clockwise). "
                   "Default: sqrt(g / sqrt(L^2 - R^2/4)), the rate with p_bar = -R/2.")
@click.option("--pendulum-length", "pendulum_length", type=float, default=0.59,
              show_default=True, help="Pendulum length L (base to centre of mass), m.")
@click.option("--height", type=float, default=1.0, show_default=True,
              help="Circle height z0, m.")
@click.option("--q", "q_items", multiple=True, metavar="NAME=W",
              help=f"State weight (repeatable). Names: {', '.join(STATE_NAMES)}.")
@click.option("--r", "r_items", multiple=True, metavar="NAME=W",
              help=f"Input weight (repeatable). Names: {', '.join(INPUT_NAMES)}.")
@click.option("--outputs", default="u,v,w", show_default=True,
              help="Comma-separated model outputs, any of the 13 states.")
@click.option("--linearization", type=click.Choice(["analytic", "numeric"]),
              default="analytic", show_default=True, help="How A and B are obtained.")
@force_option
def command(output: str, radius: float, rate: float | None, pendulum_length: float,
            height: float, q_items: tuple[str, ...], r_items: tuple[str, ...], outputs: str,
            linearization: str, force: bool) -> None:
    """Write the closed-loop model of the bundled rig under its LQR feedback.

    Linearizes the rotating-frame dynamics about the nominal circle (docs/conventions.md),
    designs the LQR gain K (v~ = K x~) with python-control and writes A_cl = A + B K, B, C, A
    and K. The simulator flies exactly this controller for the same options.

    \b
    Examples:
      ilctool model -o model.json
      ilctool model -o fast.json --radius 0.4 --rate 4.5 --q p=800 --r a=0.5
      ilctool model -o pend.json --outputs u,v,w,p,q --force
    """
    from ilctool.workflows.rig_model import RigModelRequest, write_rig_model

    done = write_rig_model(RigModelRequest(
        output=output, radius_m=radius, rate_rad_s=rate, pendulum_length_m=pendulum_length,
        height_m=height, q=parse_weights(q_items, "--q", STATE_NAMES),
        r=parse_weights(r_items, "--r", INPUT_NAMES), outputs=parse_output_names(outputs),
        linearization=linearization,
        command=" ".join(["ilctool", *sys.argv[1:]]) if Path(sys.argv[0]).name == "ilctool"
        else "ilctool model", force=force))
    click.echo(model_summary(done))
    click.echo(f"wrote {Path(output)}")
