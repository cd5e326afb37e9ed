"""``ilctool update``: the next corrections from a fit (or a log) and a model."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

from ilctool.cli.options import (
    InputPath,
    LogOptions,
    fit_options,
    force_option,
    law_options,
    name_values,
    output_option,
    resolve_law,
)
from ilctool.workflows.update import (
    DEFAULT_HARD_LIMITS,
    DEFAULT_LAMBDA,
    DEFAULT_RCOND,
    EXPORT_KINDS,
)

if TYPE_CHECKING:
    from ilctool.workflows.update import UpdateOutcome, UpdateResult
    from ilctool.workflows.update_command import UpdateRun

__all__ = ["command", "format_update_table"]


def format_update_table(result: UpdateResult) -> str:
    """Per harmonic: norm of the measured error coefficients and of the predicted next ones."""
    import numpy as np

    lines = [f"{'harmonic':>8}  {'|e| now [m]':>12}  {'|e| predicted [m]':>17}  {'rank':>4}  "
             f"{'|delta|':>10}"]
    for st in result.steps:
        lines.append(f"{st.k:>8d}  {np.linalg.norm(st.error):>12.4g}  "
                     f"{np.linalg.norm(st.predicted):>17.4g}  {st.rank:>4d}  "
                     f"{np.linalg.norm(st.delta):>10.4g}")
    return "\n".join(lines)


@click.command("update", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("log_path", metavar="[LOG]", required=False, type=InputPath("log"))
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
              help="cvxpy: ridge weight on the change of the coefficients.  "
                   f"[default: {DEFAULT_LAMBDA:g}]")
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
@click.option("--export", "exports", multiple=True, type=click.Choice(EXPORT_KINDS),
              help="Also write the corrections in this format beside the output.")
@click.option("--reference-model", "reference_path", type=click.Path(dir_okay=False),
              default=None,
              help="Report the robust convergence condition against this model taken as the "
                   "truth: spectral radius of I - gamma J_ref pinv(J_model) per harmonic.")
@click.option("--save-fit", type=click.Path(dir_okay=False), default=None,
              help="With LOG: also write the fit file.")
@click.option("--force-iteration", is_flag=True,
              help="Update even if the fit's iteration is not the one --previous was flown in.")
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
            output: str, force: bool, force_iteration: bool, log: LogOptions,
            iteration: int | None, max_gap: float, pendulum_length: float | None) -> None:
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
      ilctool update log201 --preset crazyflie --nominal figure8.csv --timescale 2 \\
          --relative --model model.json --previous corr1.json -o corr2.json
    """
    if (log_path is None) == (fit_path is None):
        raise click.UsageError("give either LOG or --fit FIT")
    if save_fit and log_path is None:
        raise click.UsageError("--save-fit needs LOG")
    from ilctool.workflows.update_command import UpdateCommand, UsageProblem, run_update

    law, gamma = resolve_law(gamma, law)
    trajectory = log.trajectory()
    if trajectory is None and log.nominal_path is not None and log.nominal_path.suffix == ".json":
        raise click.UsageError("update measures the error against the nominal: give the "
                               "trajectory CSV as --nominal and the corrections flown as "
                               "--previous")
    if trajectory is None:
        log.refuse("update", ["nominal_path"])
    if fit_path is not None:  # the fit file already chose its laps, path and frame
        log.refuse("update --fit", list(log.given()))
    cmd = UpdateCommand(
        output=output, model_path=model_path, names=name_values, log_path=log_path,
        fit_path=fit_path, previous_path=previous_path, history_dir=history_dir,
        reference_path=reference_path, save_fit=save_fit, exports=exports, force=force,
        check_iteration=not force_iteration, guarded=(log.topics_file, log.nominal_path),
        fit_options=lambda: log.fit_kwargs(iteration=iteration, max_gap=max_gap,
                                           pendulum_length=pendulum_length),
        read_options=log.read_kwargs, trajectory=trajectory, frame=log.setpoint_frame(),
        order=log.order, max_gap_s=max_gap, gamma=gamma, law=law,
        process_noise=process_noise, alpha=alpha, on_divergence=on_divergence, method=method,
        rcond=rcond, lam=lam, smoothness=smoothness, bounds=bounds, trust_region=trust_region,
        weights=weights, limits=limits)
    try:
        run = run_update(cmd)
    except UsageProblem as err:
        raise click.UsageError(str(err)) from None
    if run.setpoints:
        _echo_setpoints(run, output, method, law, log.setpoint_frame())
        return
    outcome = run.outcome
    for path in run.exports:
        click.echo(f"wrote {path}")
    if outcome.result is not None:
        click.echo(format_update_table(outcome.result))
    _echo_monitor(outcome)
    active = outcome.corrections.constraints.get("active")
    click.echo("peak correction: " + ", ".join(f"{k} {v:.3g}" for k, v in outcome.peaks.items())
               + (f"; active constraints: {', '.join(active)}" if active else ""))
    if outcome.convergence is not None:
        click.echo(outcome.convergence.text())
    _echo_warnings(outcome)
    click.echo(f"wrote {output} (iteration {outcome.corrections.iteration}, method {method}, "
               f"{_step_text(outcome, law)})")


def _echo_warnings(outcome: UpdateOutcome) -> None:
    """The update's warnings (also in the corrections file's ``warnings``), on stderr."""
    for text in outcome.corrections.warnings:
        click.echo(f"warning: {text}", err=True)


def _echo_monitor(outcome: UpdateOutcome) -> None:
    """The monitor's line: verdict on the flight learned from, and the action taken."""
    sup = outcome.supervised
    if sup is not None and sup.assessment.statistic is not None:
        a = sup.assessment
        click.echo(f"monitor: {a.verdict}, chi2 {a.statistic:.1f} (threshold {a.threshold:.1f}, "
                   f"{a.dof} coefficients); measured {a.measured_norm:.4g} m, predicted "
                   f"{a.predicted_norm:.4g} m; action {sup.action}")


def _step_text(outcome: UpdateOutcome, law: str) -> str:
    """What the update did: the law's step, or a rollback."""
    if outcome.result is None:
        return "rollback to the best corrections so far"
    return f"law {law}, gamma {outcome.corrections.gamma:g}"


def _echo_setpoints(run: UpdateRun, output: str, method: str, law: str, frame: str) -> None:
    """What ``ilctool update`` with a setpoint-offset model says
    (:func:`ilctool.workflows.setpoint_learning.update_setpoints`)."""
    import numpy as np

    from ilctool.workflows.setpoint_model import DEFAULT_OFFSET_LIMIT_M

    outcome, fit = run.outcome, run.fit
    per_axis = np.asarray(fit.rms)
    rms = float(np.sqrt(np.sum(per_axis ** 2)))
    over = f"laps {list(fit.circles)}"
    if (fit.phase or {}).get("kind") == "nominal":
        p = fit.phase["passes"][0]  # type: ignore[index]
        over = (f"the pass {p['t_start_s']:.3f}..{p['t_end_s']:.3f} s (measured "
                f"{p['measured_duration_s']:.4f} s)")
    click.echo(f"error against the nominal path: rms {rms:.4g} m (x {per_axis[0]:.3g}, "
               f"y {per_axis[1]:.3g}, z {per_axis[2]:.3g}) over {over}")
    if outcome.result is not None:
        click.echo(format_update_table(outcome.result))
    _echo_monitor(outcome)
    click.echo("peak setpoint offset [m]: " + ", ".join(f"{k} {v:.3g}"
                                                       for k, v in outcome.peaks.items())
               + f" (limit {DEFAULT_OFFSET_LIMIT_M:g} m unless --limit)")
    _echo_warnings(outcome)
    click.echo(f"wrote {output} (iteration {outcome.corrections.iteration}, setpoint offsets "
               f"in the {frame} frame, method {method}, {_step_text(outcome, law)})")
