"""``ilctool identify``: the closed-loop model from flight logs (correction experiments, state
data, or refinement of a prior model from a learning history)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import click

from ilctool.cli.options import (
    GAMMA,
    LAPS,
    InputPath,
    LogOptions,
    force_option,
    log_options,
    output_option,
    parse_outputs,
    progress_enabled,
)
from ilctool.workflows.identify_files import (
    DEFAULT_GAMMA,
    DEFAULT_HARMONICS,
    DESIGNS,
    FORMATS,
    METHODS,
    POOLS,
    RIG_INPUTS,
)

__all__ = ["command", "parse_log_args", "format_table"]


def parse_log_args(items: Sequence[str]) -> tuple[list[str], dict[str, str], list[str]]:
    """Positional arguments -> log paths, explicit assignments and corrections files.

    ``LOG``, ``LOG=CORR.json`` or ``LOG=zero``; an argument ending in ``.json`` is a
    corrections file (as with ``--corrections``, so that ``exc/excite_*`` passes both); an
    argument that names an existing path is taken as it is even if it contains ``=``.
    """
    logs: list[str] = []
    flown: dict[str, str] = {}
    corrections: list[str] = []
    for item in items:
        if item.lower().endswith(".json") and "=" not in item:
            corrections.append(item)
        elif "=" in item and not Path(item).exists():
            path, _, corr = item.rpartition("=")
            if not path or not corr:
                raise click.BadParameter(f"expected LOG or LOG=CORR.json, got {item!r}")
            logs.append(path)
            flown[path] = corr
        else:
            logs.append(item)
    return logs, flown, corrections


def format_table(jacobians: Sequence[Any], se: Sequence[Any | None],
                 estimate: Any | None, cmp: dict[str, Any] | None) -> str:
    """Per harmonic: |J_k|, relative SE, fit statistics (of a
    :class:`~ilctool.core.identification.estimation.JacobianEstimate`) and the comparison with
    a reference."""
    import numpy as np

    head = f"{'k':>2}  {'|J_k|_F':>9}  {'rel. SE':>8}"
    if estimate is not None:
        head += f"  {'chi2/dof':>8}  {'cond':>7}  {'cross':>6}"
    if cmp is not None:
        head += (f"  {'|J-J_ref|/|J_ref|':>17}  {'rho(ref true)':>13}  "
                 f"{'rho(id true)':>12}")
    lines = [head]
    for k, J in enumerate(jacobians):
        nj = float(np.linalg.norm(J))
        s = se[k]
        rel = f"{float(np.linalg.norm(s)) / nj:8.3f}" if s is not None and nj > 0 else \
            f"{'-':>8}"
        line = f"{k:>2}  {nj:9.4g}  {rel}"
        if estimate is not None:
            h = estimate.harmonics[k]
            chi = f"{h.chi2_dof:8.2f}" if h.chi2_dof is not None else f"{'-':>8}"
            cross = f"{h.cross_coupling:6.2f}" if h.cross_coupling is not None else f"{'-':>6}"
            line += f"  {chi}  {h.condition:7.3g}  {cross}"
        if cmp is not None:
            line += (f"  {cmp['relative_difference'][k]:17.3f}  "
                     f"{cmp['rho_reference_true'][k]:13.3f}  "
                     f"{cmp['rho_identified_true'][k]:12.3f}")
        lines.append(line)
    return "\n".join(lines)


def _amplitudes(items: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or name not in RIG_INPUTS:
            raise click.BadParameter(f"expected INPUT=AMPLITUDE with INPUT one of "
                                     f"{', '.join(RIG_INPUTS)}, got {item!r}",
                                     param_hint="--amplitude")
        try:
            out[name] = float(value)
        except ValueError:
            raise click.BadParameter(f"{value!r} is not a number",
                                     param_hint="--amplitude") from None
    return out


@click.command("identify", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("logs", nargs=-1, metavar="LOG[=CORR.json]... [CORR.json]...")
@output_option("Model file to write (harmonic form; state-space form too for "
               "--method state-space).")
@click.option("--method", type=click.Choice([*METHODS, "reference"]), default="experiments",
              show_default=True,
              help="experiments: least squares on flights with different, known corrections; "
                   "state-space: least squares on the logged state and inputs; rls/broyden: "
                   "refine --prior from consecutive iterations of a learning history.")
@log_options
@click.option("--corrections", "corrections_paths", multiple=True,
              type=InputPath("file", dir_okay=False),
              help="Corrections files the logs may have flown (matched by the sha256 in the "
                   "log's metadata). Repeatable.")
@click.option("--structured", is_flag=True,
              help="experiments: impose the LTI structure of J_k (half the unknowns).")
@click.option("--cross-harmonics", is_flag=True,
              help="experiments: regress each harmonic on all harmonics' corrections (full "
                   "maneuver Jacobian; needs m(2N+1)+1 experiments).")
@click.option("--no-effect", "no_effect_text", default=None, metavar="A,B,...",
              help="Input channels assumed not to affect the outputs (zero columns of J_k, "
                   "not excited by --fly-excitation), e.g. alpha_dot on the rig; 'none': "
                   "every channel. Default with --fly-excitation: alpha_dot (the rig's "
                   "heading rate moves no error), unless given an --amplitude.")
@click.option("--outputs", "outputs_text", default="u,v,w", show_default=True,
              help="Error signals (from u, v, w, p, q).")
@click.option("--input-kind", type=click.Choice(["closed-loop", "open-loop"]),
              default="closed-loop", show_default=True,
              help="state-space: regress on the correction (closed loop) or on the total "
                   "command (open loop, plus a fitted feedback gain).")
@click.option("--disturbance-order", type=click.IntRange(min=0), default=1, show_default=True,
              help="state-space: harmonics of the periodic disturbance regressors.")
@click.option("--prior", "prior_path", type=InputPath("file", dir_okay=False),
              default=None, help="rls/broyden: the model to refine.")
@click.option("--forgetting", type=click.FloatRange(min=0, max=1, min_open=True), default=1.0,
              show_default=True, help="rls: forgetting factor.")
@click.option("--reference-model", "reference_path",
              type=InputPath("file", dir_okay=False), default=None,
              help="Compare with this model (e.g. ilctool model): relative difference and the "
                   "spectral radii of I - gamma J_ref pinv(J_id) and vice versa.")
@click.option("--gamma", type=GAMMA, default=DEFAULT_GAMMA, show_default=True,
              help="Learning rate for the convergence radii (a number: auto is a law of "
                   "update and learn).")
@click.option("--hold-phase", type=click.Choice(["middle", "start"]), default="middle",
              show_default=True,
              help="Where in each hold interval the flight system evaluates the correction.")
@click.option("--fly-excitation", "fly_dir", type=click.Path(file_okay=False), default=None,
              help="First fly the excitation set with the simulator into this directory "
                   "(corrections files and logs), then identify from those logs.")
@click.option("--about", "about_path", type=InputPath("file", dir_okay=False), default=None,
              metavar="CORR.json",
              help="--fly-excitation: perturb about these corrections (the operating point, "
                   "e.g. the latest learned ones: J about them is what the next steps need); "
                   "default zero corrections.")
@click.option("--scenario", default="paper", show_default=True, metavar="NAME|FILE.toml",
              help="--fly-excitation: simulator scenario.")
@click.option("--design", type=click.Choice(DESIGNS), default="separate", show_default=True,
              help="--fly-excitation: one coefficient per flight, or all harmonics at once.")
@click.option("--amplitude", "amplitudes", multiple=True, metavar="INPUT=A",
              help="--fly-excitation: perturbation amplitude of an input (defaults a=1.5 "
                   "m/s^2, rates 0.45 rad/s). Repeatable.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True,
              help="--fly-excitation: seed of the first flight.")
@click.option("--harmonics", type=click.IntRange(min=1, max=1000),
              default=DEFAULT_HARMONICS, show_default=True,
              help="reference: harmonics J_k the model file carries (as many as predict and "
                   "update take of a path's setpoints).")
@click.option("--pool", type=click.Choice(POOLS), default="horizontal",
              show_default=True,
              help="reference: one parametric fit for x and y together, or one per axis.")
@force_option
@click.pass_context
def command(ctx: click.Context, logs: tuple[str, ...], output: str, method: str,
            log: LogOptions, corrections_paths: tuple[str, ...], structured: bool,
            cross_harmonics: bool, no_effect_text: str | None, outputs_text: str,
            input_kind: str, disturbance_order: int, prior_path: str | None,
            forgetting: float, reference_path: str | None, gamma: float | str,
            hold_phase: str, fly_dir: str | None,
            about_path: str | None, scenario: str, design: str, amplitudes: tuple[str, ...],
            seed: int, harmonics: int, pool: str, force: bool) -> None:
    """Identify the closed loop's harmonic response J_k from flight logs and write a model
    file that ilctool update uses.

    \b
    experiments (default): fly corrections that differ in known ways (the excitation set:
    each input channel, cosine and sine, k = 0..N); each log's correction comes from LOG=CORR,
    from its metadata sha256 matched against the corrections files (.json arguments or
    --corrections), or from its /ilc/correction topic.
    state-space: least squares on the logged state (/vehicle/state) and the correction.
    rls / broyden: refine --prior from the iterations of a learning history.

    \b
    Examples:
      ilctool identify --fly-excitation exc/ --scenario paper -o identified.json
      ilctool identify --fly-excitation exc3/ --about corr3.json -o at3.json
      ilctool identify exc/excite_* -o id.json --reference-model model.json
      ilctool identify exc/*.mcap --corrections c1.json --corrections c2.json -o id.json
      ilctool identify base.mcap=zero pert.mcap=pert.json ... -o id.json
      ilctool identify exc/*.mcap --method state-space -o ss.json
      ilctool identify learn/iter*.mcap --method rls --prior model.json -o refined.json
      ilctool identify --method reference flight0.csv --preset nanobench -o model.json
      ilctool identify --method reference log182=2 log201=2 log202=1 --preset crazyflie \\
          --nominal figure8.csv --relative -o model.json

    \b
    reference: the closed loop's setpoint -> position response G(j k w) per axis at the
    harmonics the reference of ordinary flights contains (several logs and speeds pooled,
    standard errors from the spread between laps), fitted by a second-order loop with delay so
    that every harmonic has a value: a setpoint-offset model (inputs x, y, z) for ilctool
    update and ilctool export. --settle and --circles count laps of the periodic path.

    \b
    --format: the format of the logs read, or with --fly-excitation the format of the logs
    flown (mcap, rosbag2, rosbag2-mcap, rosbag1; default mcap).
    """
    from ilctool.workflows.identify_files import (
        ExcitationOptions,
        ExcitationPlan,
        FileIdentifyOptions,
        IdentifyOutcome,
        IdentifyRequest,
        ReferenceOptions,
        ReferenceOutcome,
        identify_to_file,
    )

    if gamma == "auto":
        raise click.BadParameter("the convergence radii need a number: auto is the Kalman law "
                                 "of update and learn", param_hint="--gamma")
    gamma = float(gamma)
    trajectory = log.trajectory(shaped=True) if method == "reference" else None
    if trajectory is None:
        log.refuse("identify", ["nominal_path", "timescale", "relative"])
    show = progress_enabled(ctx)

    def say(text: str) -> None:
        if show:
            click.echo(text, err=True)

    if method == "reference":
        log.refuse("identify --method reference", ["order"])
        if not logs:
            raise click.UsageError("give the LOG files of ordinary flights")
        read = log.read_kwargs()
        reference = ReferenceOptions(harmonics=harmonics, pool=pool,
                                     frame=log.setpoint_frame(), read=read,
                                     trajectory=trajectory, reference_path=reference_path)
        if trajectory is not None:  # the pass is the lap: laps and path detection do not apply
            log.refuse("identify --method reference --nominal TRAJ.csv",
                       ["path_kind", "settle", "circles", "settle_time"])
        done_ref = identify_to_file(IdentifyRequest(
            output=output, logs=logs, corrections=corrections_paths,
            options=FileIdentifyOptions(gamma=gamma), reference=reference,
            guard=(log.topics_file,), force=force))
        assert isinstance(done_ref, ReferenceOutcome)
        _echo_reference(done_ref, output, reference.frame, harmonics)
        return
    # the experiment methods fit circles of the rig in its rotating frame
    log.refuse(f"identify --method {method}", ["path_kind", "frame", "window", "settle_time",
                                               "stamp"])
    if log.circles == "all":
        raise click.BadParameter("'all' is for --method reference; give a number of circles",
                                 param_hint="--circles")
    if log.order == "auto":
        raise click.BadParameter("identify needs the number of harmonics to excite and "
                                 "identify ('auto' chooses the order of a fit)",
                                 param_hint="--order")
    order = int(log.order)
    if fly_dir is None:
        log.refuse(f"identify --method {method} (it reads each log's own format)", ["fmt"])
    fmt = log.fmt or "mcap"
    if fly_dir is not None and fmt not in FORMATS:
        raise click.BadParameter(f"--fly-excitation writes {', '.join(FORMATS)}, not "
                                 f"{fmt!r}", param_hint="--format")
    # The experiment methods count circles of the simulator's flights: a topic map's lap
    # defaults (real flights) are for --method reference.
    n_settle = int(LAPS.settle if log.settle is None else log.settle)  # type: ignore[arg-type]
    n_circles = int(log.circles if log.circles is not None  # type: ignore[arg-type]
                    else LAPS.circles)
    log_args, flown, json_args = parse_log_args(logs)
    no_effect = tuple(s.strip() for s in (no_effect_text or "").split(",")
                      if s.strip() and s.strip().lower() != "none")
    plan = None
    if fly_dir is not None:
        unknown = [n for n in no_effect if n not in RIG_INPUTS]
        if unknown:  # refused now rather than after flying the whole set
            raise click.BadParameter(f"unknown input(s) {', '.join(unknown)}; the rig's inputs "
                                     f"are {', '.join(RIG_INPUTS)}", param_hint="--no-effect")
        plan = ExcitationPlan(
            directory=fly_dir, about=about_path, inert_default=no_effect_text is None,
            flight=ExcitationOptions(order=order, amplitudes=_amplitudes(amplitudes),
                                     design=design, scenario=scenario,
                                     circles=float(n_settle + n_circles), seed=seed, fmt=fmt))
    elif amplitudes or about_path is not None:
        raise click.UsageError(f"{'--amplitude' if amplitudes else '--about'} needs "
                               "--fly-excitation")
    elif not log_args:
        raise click.UsageError("give LOG files or --fly-excitation DIR")
    if method in ("rls", "broyden") and prior_path is None:
        raise click.UsageError(f"--method {method} needs --prior MODEL")
    options = FileIdentifyOptions(
        method=method, order=order, circles=n_circles, settle=n_settle,
        outputs=parse_outputs(outputs_text), topic_map=log.topic_map(), hold_phase=hold_phase,
        no_effect=no_effect, structured=structured, cross_harmonics=cross_harmonics,
        input_kind=input_kind, disturbance_order=disturbance_order, prior_path=prior_path,
        forgetting=forgetting, reference_path=reference_path, gamma=gamma)
    done = identify_to_file(IdentifyRequest(
        output=output, logs=tuple(log_args), corrections=(*corrections_paths, *json_args),
        flown=flown, options=options, excitation=plan, guard=(log.topics_file,), force=force),
        progress=say)
    assert isinstance(done, IdentifyOutcome)
    _echo_experiments(done, output, method, gamma)


def _echo_experiments(done: Any, output: str, method: str, gamma: float) -> None:
    """What an experiment method identified (an
    :class:`~ilctool.workflows.identify_files.IdentifyOutcome`)."""
    from ilctool.workflows.identify_files import convergence_verdict

    if done.state_fit is not None:
        _echo_state_space(done.state_fit)
    check = done.cross_check
    if check is not None:
        click.echo("cross-check against the logs as correction experiments: prediction "
                   "NRMSE of the error changes " + ", ".join(
                       f"k={k} {v:.2f}" for k, v in enumerate(check) if v is not None))
        if any(v is not None and v > 0.5 for v in check):
            click.echo("warning: the state-space model explains less than half of how the "
                       "error changed between the flights; prefer --method experiments",
                       err=True)
    harmonic, cmp = done.harmonic, done.comparison
    click.echo(format_table(harmonic.jacobians(harmonic.order), done.jacobians_se,
                            done.estimate, cmp))
    if cmp is not None:
        worst_id = max(cmp["rho_reference_true"])
        worst_ref = max(cmp["rho_identified_true"])
        click.echo(
            f"robust convergence at gamma {gamma:g}: learning with the identified model on a "
            f"loop like the reference: max rho {worst_id:.3f} "
            f"({convergence_verdict(worst_id)}); with the reference model on a loop like the "
            f"identified one: max rho {worst_ref:.3f} ({convergence_verdict(worst_ref)})")
        if "rho_full_with_identified" in cmp:
            click.echo(
                "with the measured coupling between harmonics: rho "
                f"{cmp['rho_full_with_identified']:.3f} (identified model), "
                f"{cmp['rho_full_with_reference']:.3f} (reference model)")
    forms = "state-space + harmonic" if done.state_model is not None else "harmonic"
    click.echo(f"wrote {output} ({forms} form, method {method}, order {harmonic.order}, "
               f"{len(done.logs)} log(s))")


def _echo_state_space(fit: Any) -> None:
    states = list(fit.states)
    one = fit.one_step_nrmse
    free = fit.free_run_nrmse
    width = max(len(s) for s in states)
    click.echo(f"state-space fit ({fit.input_kind}, {fit.n_samples} transitions, regressor "
               f"condition {fit.condition:.3g}):")
    click.echo(f"  {'state':<{width}}  {'one-step NRMSE':>14}  {'free-run NRMSE':>14}")
    for i, s in enumerate(states):
        click.echo(f"  {s:<{width}}  {one[i]:14.4f}  {free[i]:14.4f}")
    import numpy as np

    eig = fit.eigenvalues
    slow = eig[np.argmax(eig.real)]
    click.echo(f"  slowest pole {slow.real:.3g}{slow.imag:+.3g}j 1/s"
               + (f"; no continuous model: {fit.continuous_problem}"
                  if fit.continuous_problem else ""))


def _echo_reference(done: Any, output: str, frame: str, harmonics: int) -> None:
    """What ``--method reference`` identified (a
    :class:`~ilctool.workflows.identify_files.ReferenceOutcome`)."""
    import numpy as np

    model = done.model
    click.echo(f"{'axis':>4}  {'k':>2}  {'omega':>7}  {'|G|':>7}  {'phase':>8}  {'SE':>7}  "
               f"{'|R_k| m':>7}  {'laps':>4}  log")
    for p in done.points:
        click.echo(f"{done.axes[p.axis]:>4}  {p.k:>2}  {p.omega:7.3f}  {abs(p.value):7.4f}  "
                   f"{np.degrees(np.angle(p.value)):7.2f}d  {p.se:7.4f}  {p.amplitude_m:7.3f}  "
                   f"{p.laps:>4}  {p.source}")
    for axis, f in zip(done.axes, done.fits, strict=True):
        click.echo(f"fit {axis}: G(s) = (1 + b s) wn^2/(s^2 + 2 zeta wn s + wn^2) exp(-s tau): "
                   f"wn {f.wn:.3f} rad/s, zeta {f.zeta:.3f}, tau {f.delay_s * 1e3:.1f} ms, "
                   f"b {f.lead_s * 1e3:.0f} ms "
                   f"({f.points} points, weighted rms {f.rms:.2f}"
                   + (", priors decide what one frequency leaves open"
                      if "prior" in f.fixed else "")
                   + (", b held at 0 (fewer than 3 frequencies)" if "lead" in f.fixed else "")
                   + (", borrowed: no reference moved this axis, it takes the fit of all "
                      "the points" if model.parameters["reference_fit"][axis]["borrowed"]
                      else "") + ")")
    for k, d in enumerate(done.reference_difference or (), start=1):
        click.echo(f"k={k}: |J - J_ref| / |J_ref| = {d:.3f}")
    reasons = done.reasons
    click.echo(f"verdict: {done.verdict}" + (f" ({'; '.join(reasons)})" if reasons else
                                             " (every fit explains its points)"))
    for text in done.warnings:
        click.echo(f"warning: {text}", err=True)
    click.echo(f"wrote {output} (setpoint offsets x, y, z, {frame} frame, method reference, "
               f"{harmonics} harmonics at omega {model.omega:.4f} rad/s, {done.flights} logs)")
