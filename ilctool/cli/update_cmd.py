"""``ilctool update``: the next corrections from a fit (or a log) and a model."""

from __future__ import annotations

import logging
from pathlib import Path

import click
import numpy as np

from ilctool.cli.options import (
    fit_options,
    force_option,
    law_options,
    name_values,
    output_option,
    resolve_law,
)
from ilctool.core.learning import (
    DEFAULT_HARD_LIMITS,
    DEFAULT_RCOND,
    OMEGA_RTOL,
    UpdateResult,
    check_limits,
)
from ilctool.core.types import ClosedLoopModel, HarmonicModel
from ilctool.errors import IlcError, MismatchError, OutputExistsError
from ilctool.io.export import EXPORTS, export_path
from ilctool.io.files import (
    atomic_write_text,
    read_corrections,
    read_fit,
    read_model,
    sha256_file,
    write_corrections,
    write_fit,
)

__all__ = ["command", "format_update_table"]

log = logging.getLogger(__name__)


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
@click.argument("log_path", metavar="[LOG]", required=False, type=click.Path(exists=True))
@click.option("--fit", "fit_path", type=click.Path(dir_okay=False), default=None,
              help="Fit file of the last iteration's error (ilctool fit). Or give LOG.")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), required=True,
              help="Closed-loop model file (ilctool model or identify).")
@click.option("--previous", "previous_path", type=click.Path(dir_okay=False), default=None,
              help="Corrections flown in the last iteration. Omit to start from zero.")
@law_options
@click.option("--history", "history_dir", type=click.Path(file_okay=False), default=None,
              help="Directory of earlier corrections files (e.g. a learn directory) to find "
                   "the best corrections for --on-divergence rollback; default: the chain "
                   "of --previous files.")
@click.option("--method", type=click.Choice(["pinv", "cvxpy"]), default="pinv",
              show_default=True, help="Update law: pseudo-inverse (Eq. 25) or regularised.")
@click.option("--rcond", type=float, default=DEFAULT_RCOND, show_default=True,
              help="Pseudo-inverse cut-off, relative to the largest singular value of J_k.")
@click.option("--lambda", "lam", type=float, default=None,
              help="cvxpy: ridge weight on the change of the coefficients.")
@click.option("--smoothness", type=float, default=0.0, show_default=True,
              help="cvxpy: weight of the k^2 penalty on higher harmonics.")
@click.option("--bound", "bounds", multiple=True, metavar="INPUT=MAX",
              help="cvxpy: amplitude bound of the resulting correction on a channel, e.g. "
                   "a=2 (m/s^2), mu_dot=0.5 (rad/s). Repeatable.")
@click.option("--trust-region", type=float, default=None,
              help="cvxpy: bound on the 2-norm of the change of all coefficients.")
@click.option("--weight", "weights", multiple=True, metavar="OUTPUT=W",
              help="cvxpy: weight of an output's error (default 1). Repeatable.")
@click.option("--limit", "limits", multiple=True, metavar="INPUT=MAX",
              help="Hard limit: refuse an update whose correction exceeds it. Defaults: "
                   + ", ".join(f"{k}={v:g}" for k, v in DEFAULT_HARD_LIMITS.items()) + ".")
@click.option("--export", "exports", multiple=True, type=click.Choice(sorted(EXPORTS)),
              help="Also write the corrections in this format beside the output.")
@click.option("--reference-model", "reference_path", type=click.Path(dir_okay=False),
              default=None,
              help="Report the robust convergence condition against this model taken as the "
                   "truth: spectral radius of I - gamma J_ref pinv(J_model) per harmonic.")
@click.option("--save-fit", type=click.Path(dir_okay=False), default=None,
              help="With LOG: also write the fit file.")
@fit_options
@output_option("Corrections file to write.")
@force_option
def command(log_path: str | None, fit_path: str | None, model_path: str,
            previous_path: str | None, gamma: float | str, law: str | None,
            process_noise: float | None, on_divergence: str, alpha: float,
            history_dir: str | None, method: str, rcond: float,
            lam: float | None, smoothness: float, bounds: tuple[str, ...],
            trust_region: float | None, weights: tuple[str, ...], limits: tuple[str, ...],
            exports: tuple[str, ...], reference_path: str | None, save_fit: str | None,
            output: str, force: bool, **fit_opts) -> None:
    """Compute the next corrections: delta = -gamma pinv(J_k) e_k per harmonic (Eq. 25), or
    the regularised, constrained cvxpy law; with --gamma auto, on the Kalman estimate of the
    repeatable error instead of the measured e_k (the filter state travels in the corrections
    file). Each update checks the measured error against what the previous one predicted and
    says when it grew; --on-divergence rollback then writes the best corrections so far.

    With LOG instead of --fit, the log is fitted first (the fit options below, outputs those
    of the model), in one step.

    \b
    Examples:
      ilctool update --fit fit0.json --model model.json -o corr1.json
      ilctool update flight1.mcap --model model.json --previous corr1.json -o corr2.json
      ilctool update --fit fit1.json --model model.json --previous corr1.json -o corr2.json
      ilctool update --fit fit1.json --model model.json --previous corr1.json \\
          --method cvxpy --bound a=2 --bound mu_dot=0.5 --export ros2-params -o corr2.json
      ilctool update --fit fit3.json --model model.json --previous corr3.json \\
          --gamma auto --on-divergence rollback -o corr4.json
    """
    if (log_path is None) == (fit_path is None):
        raise click.UsageError("give either LOG or --fit FIT")
    if save_fit and log_path is None:
        raise click.UsageError("--save-fit needs LOG")
    export_paths = {kind: export_path(kind, output) for kind in exports}
    for path in (output, save_fit, *export_paths.values()):
        if path and Path(path).exists() and not force:
            raise OutputExistsError(f"{path}: already exists (use --force to overwrite)")
    model = read_model(model_path)
    if log_path is not None:
        from ilctool.cli.options import fit_from_options

        fit = fit_from_options(log_path, tuple(model.outputs), **fit_opts)
        fit_ref = {"file": Path(log_path).name, "sha256": fit.source.get("sha256"),
                   "kind": "log"}
    else:
        fit = read_fit(fit_path)
        fit_ref = {"file": Path(fit_path).name, "sha256": sha256_file(fit_path)}
    previous = read_corrections(previous_path) if previous_path else None
    options: dict = {"rcond": rcond}
    if method == "cvxpy":
        weight_map = name_values(weights, "--weight", model.outputs)
        options.update({
            "smoothness": smoothness,
            "bounds": name_values(bounds, "--bound", model.inputs),
            "trust_region": trust_region,
            "output_weights": [weight_map.get(n, 1.0) for n in model.outputs],
        })
        if lam is not None:
            options["lambda"] = lam
    elif bounds or trust_region is not None or weights or lam is not None:
        raise click.UsageError("--bound, --trust-region, --weight and --lambda need "
                               "--method cvxpy")
    hard = {k: v for k, v in DEFAULT_HARD_LIMITS.items() if k in model.inputs}
    hard.update(name_values(limits, "--limit", model.inputs))

    law, gamma = resolve_law(gamma, law)
    from ilctool.workflows.monitored import (
        history_from_chain,
        history_from_dir,
        monitored_update,
    )

    history = (history_from_dir(history_dir) if history_dir else
               history_from_chain(previous_path)
               if previous_path and on_divergence == "rollback" else [])
    provenance = {
        "tool": "ilctool update",
        "fit": fit_ref,
        "model": {"file": Path(model_path).name, "sha256": sha256_file(model_path)},
        "previous": (None if previous_path is None else
                     {"file": Path(previous_path).name, "sha256": sha256_file(previous_path)}),
    }
    supervised = monitored_update(fit, model, previous, history=history, law=law, gamma=gamma,
                                  method=method, options=options, provenance=provenance,
                                  process_noise=process_noise, alpha=alpha,
                                  on_divergence=on_divergence)
    message = supervised.message()
    if message:
        log.warning("warning: %s", message)
    corrections = supervised.corrections
    peaks = check_limits(corrections, hard)
    # Everything that can fail on bad input runs before the first file is written.
    radii = _convergence_report(model, model_path, reference_path, fit.order, gamma, rcond)
    rendered = {path: EXPORTS[kind][0](corrections) for kind, path in export_paths.items()}
    if save_fit:
        write_fit(save_fit, fit, force=force)
    write_corrections(output, corrections, force=force)
    for path, text in rendered.items():
        click.echo(f"wrote {atomic_write_text(path, text, force=force)}")
    if supervised.update is not None:
        click.echo(format_update_table(supervised.update))
    a = supervised.assessment
    if a.statistic is not None:
        click.echo(f"monitor: {a.verdict}, chi2 {a.statistic:.1f} (threshold {a.threshold:.1f}, "
                   f"{a.dof} coefficients); measured {a.measured_norm:.4g} m, predicted "
                   f"{a.predicted_norm:.4g} m; action {supervised.action}")
    active = corrections.constraints.get("active")
    click.echo("peak correction: " + ", ".join(f"{k} {v:.3g}" for k, v in peaks.items())
               + (f"; active constraints: {', '.join(active)}" if active else ""))
    if radii:
        click.echo(radii)
    step = (f"law {law}, gamma {corrections.gamma:g}" if supervised.action != "rollback" else
            "rollback to the best corrections so far")
    click.echo(f"wrote {output} (iteration {corrections.iteration}, method {method}, {step})")


def _convergence_report(model: ClosedLoopModel | HarmonicModel, model_path: str,
                        reference_path: str | None, order: int, gamma: float,
                        rcond: float) -> str | None:
    """Spectral radii of I - gamma J_ref pinv(J_model), when a second model is known: the
    ``--reference-model``, or the state-space form beside a harmonic form in the same file."""
    from ilctool.core.identification import convergence_radii
    from ilctool.core.learning import model_jacobians

    if reference_path is not None:
        reference, label = read_model(reference_path), Path(reference_path).name
    elif isinstance(model, HarmonicModel):
        try:
            reference = read_model(model_path, form="state-space")
        except IlcError:
            return None
        label = "its state-space form"
    else:
        return None
    if tuple(reference.inputs) != tuple(model.inputs) or (
            tuple(reference.outputs) != tuple(model.outputs)):
        raise MismatchError(f"reference model {label} has other inputs/outputs than the model")
    if abs(reference.omega - model.omega) > OMEGA_RTOL * abs(model.omega):
        raise MismatchError(f"reference model {label} has omega {reference.omega:.6g} rad/s, "
                            f"the model {model.omega:.6g} rad/s")
    radii = convergence_radii(model_jacobians(reference, order), model_jacobians(model, order),
                              gamma, rcond)
    worst = max(radii)
    verdict = ("converges" if worst < 1 - 1e-9 else
               "leaves the error outside the range of J_k untouched (Eq. 35)"
               if worst <= 1 + 1e-9 else "diverges")
    return (f"robust convergence vs {label}: rho(I - gamma J_ref pinv(J_model)) = "
            + ", ".join(f"k={k} {r:.3f}" for k, r in enumerate(radii))
            + f" ({verdict} if that model is the truth)")
