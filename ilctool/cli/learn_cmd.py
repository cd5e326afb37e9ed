"""``ilctool learn``: the paper's experiment on the simulator, iteration by iteration."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import click

from ilctool.cli.options import law_options, name_values, output_option, resolve_law
from ilctool.workflows.learn import (
    DEFAULT_HARD_LIMITS,
    INPUT_NAMES,
    IterationRecord,
    LearnConfig,
    learn_into,
)

if TYPE_CHECKING:
    from ilctool.workflows.learn_quad import QuadIteration, QuadLearning
    from ilctool.workflows.one_pass import PassFlight

__all__ = ["command"]


def _header(order: int) -> str:
    cols = "".join(f"  {f'|a{k}|':>7}  {f'|b{k}|':>7}" for k in range(1, order + 1))
    return (f"{'iter':>5}  {'|a0|':>7}{cols}  {'peak xy':>8}  {'peak z':>7}  "
            f"{'|e|':>7}  {'pred':>7}  {'s':>5}   [m]  monitor")


def _row(rec: IterationRecord, order: int, label: str | None = None) -> str:
    n = rec.norms
    cols = "".join(f"  {n['a'][k]:>7.4f}  {n['b'][k]:>7.4f}" for k in range(order))
    pred = f"{rec.predicted_norm:>7.4f}" if rec.predicted_norm is not None else f"{'-':>7}"
    ph = rec.peak_horizontal if rec.peak_horizontal is not None else float("nan")
    pz = rec.peak_height if rec.peak_height is not None else float("nan")
    return (f"{label or rec.iteration:>5}  {n['a0']:>7.4f}{cols}  {ph:>8.4f}  {pz:>7.4f}  "
            f"{rec.measured_norm:>7.4f}  {pred}  {rec.wall_time_s:>5.1f}{_mark(rec)}")


def _mark(rec: IterationRecord | QuadIteration | PassFlight) -> str:
    """The monitor's mark of an iteration: nothing when it went as predicted."""
    if rec.verdict != "diverged" and rec.action in (None, "step"):
        return ""
    return f"        {rec.verdict.upper() if rec.verdict else ''} {rec.action or ''}".rstrip()


@click.command("learn", context_settings={"help_option_names": ["-h", "--help"]})
@output_option("Directory for every log, fit and corrections file, and history.json.",
               aliases=("--out",), dest="out_dir", directory=True)
@click.option("--iterations", type=click.IntRange(0, 200), default=10, show_default=True,
              help="Updates to make (the first flight, iteration 0, has no correction).")
@law_options
@click.option("--order", type=click.IntRange(0, 10), default=None,
              help="Fourier order N of fit and correction (rig: default 1; quad: default the "
                   "highest harmonic the nominal path contains; --nominal: 10).")
@click.option("--scenario", default="paper", show_default=True,
              help="Simulator scenario: paper, noise-only, none, or a TOML file.")
@click.option("--method", type=click.Choice(["pinv", "cvxpy"]), default="pinv",
              show_default=True, help="Update law.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the simulator noise (iteration i uses seed + i).")
@click.option("--format", "log_format", default="mcap", show_default=True,
              type=click.Choice(["mcap", "rosbag2", "rosbag2-mcap", "rosbag1"]),
              help="Format of the logs kept.")
@click.option("--bound", "bounds", multiple=True, metavar="INPUT=MAX",
              help="cvxpy: amplitude bound of the correction on a channel, e.g. a=2. Repeatable.")
@click.option("--limit", "limits", multiple=True, metavar="INPUT=MAX",
              help="Hard limit on a correction channel (stop if exceeded). Defaults: "
                   + ", ".join(f"{k}={v:g}" for k, v in DEFAULT_HARD_LIMITS.items()) + ".")
@click.option("--change-at", type=click.IntRange(1, None), default=None,
              help="Iteration from which --change-scenario is flown (a changed rig).")
@click.option("--change-scenario", default=None,
              help="Scenario flown from --change-at on (name or TOML file), e.g. a weaker "
                   "thrust gain.")
@click.option("--no-noise-floor", is_flag=True, help="Skip the noise-floor flights.")
@click.option("--vehicle", type=click.Choice(["rig", "quad"]), default="rig", show_default=True,
              help="rig: the paper's pendulum rig; quad: the bundled quadrotor learning "
                   "setpoint offsets through the user's files (identify --method reference "
                   "-> update -> export -> fly the table).")
@click.option("--path", "path_name", default="circle", show_default=True,
              metavar="circle|figure8|lissajous|FILE.csv", help="quad: the nominal path.")
@click.option("--nominal", "nominal_path", type=click.Path(exists=True, dir_okay=False),
              default=None, metavar="FILE.csv",
              help="quad: learn one pass per flight of this piecewise-polynomial trajectory "
                   "(Crazyswarm CSV, e.g. figure8.csv) instead of looping --path: fly it, "
                   "update, export --format crazyflie, fly the shaped trajectory.")
@click.option("--passes", type=click.IntRange(1, 1), default=1, show_default=True,
              help="--nominal: passes of the trajectory per flight (one, as labs fly them).")
@click.option("--timescale", type=click.FloatRange(min=0.0, min_open=True), default=1.0,
              show_default=True,
              help="--nominal: every flight starts the trajectory with this timescale S "
                   "(trajectory time t flown at wall time S*t).")
@click.option("--relative", is_flag=True,
              help="--nominal: start it relative to the hover position 0,0,1 (Crazyswarm's "
                   "relative=True); default: where it is written.")
@click.option("--force", is_flag=True, help="Reuse a non-empty output directory.")
def command(out_dir: str, iterations: int, gamma: float | str, law: str | None,
            process_noise: float | None, on_divergence: str, alpha: float, order: int | None,
            scenario: str, method: str, seed: int, log_format: str, bounds: tuple[str, ...],
            limits: tuple[str, ...], change_at: int | None, change_scenario: str | None,
            no_noise_floor: bool, vehicle: str, path_name: str, nominal_path: str | None,
            passes: int, timescale: float, relative: bool, force: bool) -> None:
    """Fly the simulator, fit the error, update the corrections; repeat.

    Each iteration flies 2 settling + 3 measured circles (as the paper), fits the measured
    circles and computes the next corrections. Each update is monitored: an iteration whose
    error grew against the prediction is marked (DIVERGED; with --on-divergence rollback the
    best corrections so far are flown again). At the end the noise floor is measured:
    corrections learned without noise (the scenario without noise and turbulence, in
    DIR/noise_floor/), flown with it; "x times the floor" compares against that.

    \b
    Examples:
      ilctool learn --out run1
      ilctool learn --out run2 --iterations 5 --gamma 0.5 --method cvxpy --seed 3
      ilctool learn --out run3 --gamma auto --on-divergence rollback
      ilctool report run1
      ilctool learn --vehicle quad --path figure8 --out fig8 --iterations 5 --gamma 1
      ilctool learn --vehicle quad --nominal figure8.csv --passes 1 --timescale 1 --out once
    """
    law, gamma = resolve_law(gamma, law)
    quad = _QuadRun(out_dir=out_dir, iterations=iterations, gamma=gamma, order=order,
                    scenario="default" if scenario == "paper" else scenario, seed=seed,
                    force=force, law=law, process_noise=process_noise, alpha=alpha,
                    on_divergence=on_divergence)
    if nominal_path is not None:
        if vehicle != "quad":
            raise click.UsageError("--nominal applies to --vehicle quad")
        _learn_pass(quad, nominal_path, timescale, relative)
        return
    if relative or timescale != 1.0:
        raise click.UsageError("--timescale and --relative apply to --nominal")
    if vehicle == "quad":
        _learn_quad(quad, path_name, no_noise_floor)
        return
    if order is None:
        order = 1
    if (change_at is None) != (change_scenario is None):
        raise click.UsageError("--change-at and --change-scenario go together")
    if bounds and method != "cvxpy":
        raise click.UsageError("--bound needs --method cvxpy")
    hard = {**DEFAULT_HARD_LIMITS, **name_values(limits, "--limit", INPUT_NAMES)}
    options = {"bounds": name_values(bounds, "--bound", INPUT_NAMES)} if bounds else {}
    cfg = LearnConfig(iterations=iterations, gamma=gamma, order=order, scenario=scenario,
                      method=method, seed=seed, log_format=log_format,
                      noise_floor=not no_noise_floor, method_options=options,
                      hard_limits=hard, law=law, process_noise=process_noise,
                      on_divergence=on_divergence, alpha=alpha, change_at=change_at,
                      change_scenario=change_scenario)

    def start() -> None:  # once the directory is made (a non-empty one refused before)
        click.echo(f"learning on scenario {scenario!r}: {iterations} iterations, gamma "
                   f"{_rate(law, gamma)}, "
                   f"order {order}, method {method}, logs in {out_dir}/")
        click.echo(_header(order))

    result = learn_into(cfg, out_dir, force=force, on_start=start,
                        on_iteration=lambda rec: click.echo(_row(rec, order)))
    first, last = result.records[0], result.records[-1]
    if result.noise_floor is not None:
        click.echo(_row(result.noise_floor, order, label="floor"))
    if first.peak_horizontal and last.peak_horizontal:
        click.echo(f"peak horizontal error {first.peak_horizontal * 100:.1f} cm -> "
                   f"{last.peak_horizontal * 100:.1f} cm "
                   f"({first.peak_horizontal / last.peak_horizontal:.1f}x) in "
                   f"{iterations} iterations")
    if first.peak_height is not None and last.peak_height is not None:
        click.echo(f"peak height error {first.peak_height * 100:.1f} cm -> "
                   f"{last.peak_height * 100:.1f} cm")
    fl = result.noise_floor
    if fl is not None and fl.peak_horizontal and last.peak_horizontal:
        click.echo(f"noise floor (corrections learned without noise, flown with it): peak "
                   f"horizontal {fl.peak_horizontal * 100:.1f} cm, |e| {fl.measured_norm:.4f} m; "
                   f"final iteration is {last.peak_horizontal / fl.peak_horizontal:.2f}x the floor "
                   f"peak, {last.measured_norm / max(fl.measured_norm, 1e-12):.2f}x its |e|")
    marked = [r.iteration for r in result.records if r.verdict == "diverged"]
    if marked:
        click.echo("the monitor flagged iteration(s) " + ", ".join(map(str, marked))
                   + " (error grew against the prediction)")
    click.echo(f"wrote {out_dir}/history.json; see `ilctool report {out_dir}`")


def _rate(law: str, gamma: float) -> str:
    """The learning rate as the header prints it."""
    return "auto (kalman)" if law == "kalman" and gamma == 1.0 else f"{gamma:g} ({law})"


@dataclass(frozen=True)
class _QuadRun:
    """The options of ``learn --vehicle quad`` (and ``--nominal``) beside the path."""

    out_dir: str
    iterations: int
    gamma: float
    order: int | None
    scenario: str
    seed: int
    force: bool
    law: str
    process_noise: float | None
    alpha: float
    on_divergence: str

    def law_options(self) -> dict[str, Any]:
        return {"law": self.law, "process_noise": self.process_noise, "alpha": self.alpha,
                "on_divergence": self.on_divergence}


def _learn_quad(q: _QuadRun, path_name: str, no_noise_floor: bool) -> None:
    """``learn --vehicle quad``: :func:`ilctool.workflows.learn_quad.learn_quad_with_floor`."""
    from ilctool.workflows.learn_quad import QuadLearnOptions, learn_quad_with_floor
    from ilctool.workflows.learner import LawSettings

    click.echo(f"learning setpoint offsets on the quad: path {path_name}, scenario "
               f"{q.scenario!r}, {q.iterations} iterations, gamma {_rate(q.law, q.gamma)}; "
               f"files in {q.out_dir}/")
    click.echo(f"{'iter':>5}  {'rms [m]':>9}  {'setpoints flown':<16}  monitor")

    def show(rec: QuadIteration) -> None:
        flown = rec.setpoints.name if rec.setpoints else "nominal path"
        click.echo(f"{rec.iteration:>5}  {rec.rms_m:9.4f}  {flown:<16}{_mark(rec)}".rstrip())

    def learned(run: QuadLearning) -> None:
        rms = run.rms
        click.echo(f"order {run.order}; rms error against the nominal path {rms[0]:.4f} m -> "
                   f"{rms[-1]:.4f} m ({rms[0] / max(rms[-1], 1e-12):.1f}x); model "
                   f"{run.model.name}")
        marked = [r.iteration for r in run.iterations if r.verdict == "diverged"]
        if marked:
            click.echo("the monitor flagged iteration(s) " + ", ".join(map(str, marked))
                       + " (error grew against the prediction)")

    run, floor = learn_quad_with_floor(
        path_name, q.out_dir, QuadLearnOptions(iterations=q.iterations, order=q.order,
                                               scenario=q.scenario, seed=q.seed, force=q.force),
        settings=LawSettings(gamma=q.gamma, law=q.law, process_noise=q.process_noise,
                             alpha=q.alpha, on_divergence=q.on_divergence),
        on_iteration=show, on_learned=learned, floor=not no_noise_floor)
    if floor is not None:
        click.echo(f"noise floor (learned without noise and turbulence, gamma 1, flown with "
                   f"them): {floor:.4f} m; final iteration {run.rms[-1] / floor:.2f}x the floor")


def _learn_pass(q: _QuadRun, nominal_path: str, timescale: float, relative: bool) -> None:
    """``learn --vehicle quad --nominal``: :func:`ilctool.workflows.one_pass.learn_one_pass`
    (:func:`ilctool.workflows.learn_quad.learn_pass_into`)."""
    from pathlib import Path

    from ilctool.workflows.learn_quad import learn_pass_into
    from ilctool.workflows.one_pass import OnePassOptions

    def start() -> None:
        click.echo(f"learning setpoint offsets of one pass per flight on the quad: "
                   f"{Path(nominal_path).name} at timescale {timescale:g}"
                   f"{' (relative)' if relative else ''}, scenario {q.scenario!r}, "
                   f"{q.iterations} iterations, gamma {_rate(q.law, q.gamma)}; files in "
                   f"{q.out_dir}/")
        click.echo(f"{'flight':>6}  {'rms [m]':>9}  {'x flight 0':>10}  "
                   f"{'trajectory flown':<18}  monitor")

    first: list[float] = []
    said: set[str] = set()

    def show(rec: PassFlight) -> None:
        first.append(rec.rms_m)
        click.echo(f"{rec.iteration:>6}  {rec.rms_m:9.4f}  {rec.rms_m / first[0]:10.3f}  "
                   f"{rec.trajectory.name:<18}{_mark(rec)}".rstrip())
        for text in rec.warnings:  # each once, with the first update it came with
            if text not in said:
                said.add(text)
                click.echo(f"warning: update of flight {rec.iteration}: {text}", err=True)

    run = learn_pass_into(OnePassOptions(nominal_path, q.out_dir, iterations=q.iterations,
                                         timescale=timescale, relative=relative,
                                         order=q.order, gamma=q.gamma, scenario=q.scenario,
                                         seed=q.seed, force=True, **q.law_options()),
                          force=q.force, on_start=start, on_flight=show)
    rms = run.rms
    best = min(range(1, len(rms)), key=lambda i: rms[i]) if len(rms) > 1 else 0
    click.echo(f"order {run.order} (harmonics of 2 pi / (S T)); rms error against the nominal "
               f"trajectory over the pass {rms[0]:.4f} m -> {rms[-1]:.4f} m "
               f"({rms[0] / max(rms[-1], 1e-12):.1f}x; best flight {best}: "
               f"{rms[0] / max(rms[best], 1e-12):.1f}x); model {run.model.name}")
    if q.iterations:
        click.echo(f"the last shaped trajectory is "
                   f"{Path(q.out_dir) / f'shaped{q.iterations}.csv'}: upload it in place of "
                   f"{Path(nominal_path).name}, start it with timescale {timescale:g}")
