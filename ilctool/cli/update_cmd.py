"""``ilctool update``: the next corrections from a fit and a model."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ilctool.cli.options import force_option, output_option
from ilctool.core.learning import DEFAULT_GAMMA, DEFAULT_RCOND, METHODS, UpdateResult, update
from ilctool.io.files import (
    read_corrections,
    read_fit,
    read_model,
    sha256_file,
    write_corrections,
)

__all__ = ["command", "format_update_table"]

_METHOD_NAMES = sorted({*METHODS, "cvxpy"})


def format_update_table(result: UpdateResult) -> str:
    """Per harmonic: norm of the measured error coefficients and of the predicted next ones."""
    lines = [f"{'harmonic':>8}  {'|e| now [m]':>12}  {'|e| predicted [m]':>17}  {'rank':>4}  "
             f"{'|delta|':>10}"]
    for st in result.steps:
        lines.append(f"{st.k:>8d}  {np.linalg.norm(st.error):>12.4g}  "
                     f"{np.linalg.norm(st.predicted):>17.4g}  {st.rank:>4d}  "
                     f"{np.linalg.norm(st.delta):>10.4g}")
    return "\n".join(lines)


@click.command("update", context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--fit", "fit_path", type=click.Path(dir_okay=False), required=True,
              help="Fit file of the last iteration's error (ilctool fit).")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), required=True,
              help="Closed-loop model file (ilctool model or identify).")
@click.option("--previous", "previous_path", type=click.Path(dir_okay=False), default=None,
              help="Corrections flown in the last iteration. Omit to start from zero.")
@click.option("--gamma", type=float, default=DEFAULT_GAMMA, show_default=True,
              help="Learning rate, 0 < gamma <= 1.")
@click.option("--method", type=click.Choice(_METHOD_NAMES), default="pinv", show_default=True,
              help="Update law.")
@click.option("--rcond", type=float, default=DEFAULT_RCOND, show_default=True,
              help="Pseudo-inverse cut-off, relative to the largest singular value of J_k.")
@output_option("Corrections file to write.")
@force_option
def command(fit_path: str, model_path: str, previous_path: str | None, gamma: float,
            method: str, rcond: float, output: str, force: bool) -> None:
    """Compute the next corrections: delta = -gamma pinv(J_k) e_k per harmonic (Eq. 25).

    \b
    Examples:
      ilctool update --fit fit0.json --model model.json -o corr1.json
      ilctool update --fit fit1.json --model model.json --previous corr1.json \\
          --gamma 0.3 -o corr2.json
    """
    fit = read_fit(fit_path)
    model = read_model(model_path)
    previous = read_corrections(previous_path) if previous_path else None
    provenance = {
        "tool": "ilctool update",
        "fit": {"file": Path(fit_path).name, "sha256": sha256_file(fit_path)},
        "model": {"file": Path(model_path).name, "sha256": sha256_file(model_path)},
        "previous": (None if previous_path is None else
                     {"file": Path(previous_path).name, "sha256": sha256_file(previous_path)}),
    }
    result = update(fit, model, previous, gamma=gamma, method=method,
                    options={"rcond": rcond}, provenance=provenance)
    write_corrections(output, result.corrections, force=force)
    click.echo(format_update_table(result))
    click.echo(f"wrote {output} (iteration {result.corrections.iteration}, method {method}, "
               f"gamma {gamma:g})")
