"""``ilctool batch fit|update|inspect``: many logs at once, on local processes or Dask."""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from ilctool.cli.options import (
    LogOptions,
    fit_options,
    law_options,
    log_options,
    output_option,
    parse_outputs,
    progress_enabled,
    resolve_law,
)

__all__ = ["command"]

#: Error rows printed in full after a batch; the rest are in the summary.
SHOWN_ERRORS = 20


def _vehicles(text: str) -> str | tuple[str, ...] | None:
    if text == "auto":
        return "auto"
    if text == "none":
        return None
    names = tuple(v.strip() for v in text.split(",") if v.strip())
    if not names or len(set(names)) != len(names):
        raise click.BadParameter(f"expected auto, none or distinct names cf1,cf2; got {text!r}",
                                 param_hint="--vehicles")
    return names


def _batch_options(func: Callable[..., Any]) -> Callable[..., Any]:
    decorators = [
        click.argument("patterns", metavar="GLOB...", nargs=-1, required=True),
        output_option("Output directory: one output per log, summary.parquet and "
                      "summary.csv.", aliases=("--out",), dest="out_dir", directory=True),
        click.option("--vehicles", default="auto", show_default=True,
                     help="auto (one output per vehicle when a log holds several), none, or "
                          "names cf1,cf2 (per vehicle in every log)."),
        click.option("--workers", type=click.IntRange(min=0), default=None,
                     help="Local worker processes (default: the cores); 0 runs in this "
                          "process."),
        click.option("--scheduler", default=None, metavar="ADDRESS",
                     help="Existing Dask scheduler, e.g. tcp://host:8786 (workers must see "
                          "the logs and --out under the same paths)."),
        click.option("--force", is_flag=True,
                     help="Redo every log, even those whose outputs are up to date."),
    ]
    for decorator in reversed(decorators):
        func = decorator(func)
    return func


def _run(kind: str, patterns: tuple[str, ...], out_dir: str, workers: int | None,
         scheduler: str | None, vehicles: str, topic_map: Any = None,
         **settings: Any) -> None:
    from ilctool.workflows.batch import BatchSettings, NoLogMatchedError, run_batch_patterns

    if scheduler is not None and workers is not None:
        raise click.UsageError("give --workers or --scheduler, not both")
    tmap = topic_map
    wanted = _vehicles(vehicles)
    if tmap is not None and isinstance(wanted, tuple):
        raise click.UsageError("--vehicles NAMES cannot be combined with --preset/--topics")
    cfg = BatchSettings(kind=kind, topic_map=tmap, vehicles=None if tmap else wanted,
                        **settings)
    ctx = click.get_current_context()
    show = progress_enabled(ctx)
    if scheduler is not None and (ctx.find_root().obj or {}).get("verbose", 0) < 2:
        # Dask's own INFO lines (scheduler, workers) only with -vv; importing distributed
        # sets its loggers' levels, so import it first (local workers are not Dask's)
        import distributed  # noqa: F401

        logging.getLogger("distributed").setLevel(logging.WARNING)
    bar: Any = None

    def progress(done: int, total: int, rows: list[Any]) -> None:
        nonlocal bar
        if bar is None:  # the logs are known: before the first one is done
            bar = click.progressbar(length=total, label=f"batch {kind}", file=sys.stderr,
                                    show_pos=True)
            bar.__enter__()
        if done:
            bar.update(1)

    def unmatched(pattern: str) -> None:
        click.echo(f"warning: {pattern}: matches no log", err=True)

    try:
        result = run_batch_patterns(patterns, out_dir, cfg, workers=workers,
                                    scheduler=scheduler, progress=progress if show else None,
                                    unmatched=unmatched)
    except NoLogMatchedError as err:
        raise click.UsageError(str(err)) from None
    finally:
        if bar is not None:
            bar.__exit__(None, None, None)
    logs = result.logs
    errors = [r for r in result.rows if r.status == "error"]
    for r in errors[:SHOWN_ERRORS]:
        named = r.message.startswith(Path(r.log).name)
        click.echo(f"error: {r.message}" if named else f"error: {r.log}: {r.message}", err=True)
    if len(errors) > SHOWN_ERRORS:
        click.echo(f"... and {len(errors) - SHOWN_ERRORS} more errors (see the summary)",
                   err=True)
    c = result.counts
    click.echo(f"{logs} logs, {len(result.rows)} rows: {c['ok']} done, {c['skipped']} "
               f"up to date, {c['error']} errors in {result.seconds:.1f} s; wrote "
               f"{result.summary_parquet} and {result.summary_csv}")
    if errors:
        # the summary is written; the exit code says not every log was done
        raise SystemExit(1)




@click.group("batch", context_settings={"help_option_names": ["-h", "--help"]}, epilog="""\b
Examples:
  ilctool batch fit 'archive/**/*.mcap' --out fits/              # local processes
  ilctool batch fit 'archive/*' --scheduler tcp://host:8786 --out /shared/fits
  ilctool batch update 'iter1/*.mcap' --model model.json --previous iter1/ --out iter2/
""")
def command() -> None:
    """Fit, update or inspect many logs at once, on local processes or an existing Dask cluster.

    One output per log (and per vehicle of a multi-vehicle log) in --out, named after the log
    (flight03.mcap -> flight03.fit.json); summary.parquet and summary.csv with one row per log:
    laps, error norms, status, the one-line error of a bad log. Outputs are written atomically
    and record the sha256 of their log: re-running skips what is up to date, so an interrupted
    batch resumes.
    """


@command.command("fit", epilog="""\b
Examples:
  ilctool batch fit 'archive/**/*.mcap' --out fits/
  ilctool batch fit 'show/*.bag' --vehicles auto --workers 8 --out fits/
  ilctool batch fit 'archive/*' --scheduler tcp://10.0.0.5:8786 --out /shared/fits
""")
@_batch_options
@fit_options
@click.option("--outputs", default="u,v,w", show_default=True,
              help="Errors to fit, from u,v,w,p,q.")
def fit_command(patterns: tuple[str, ...], out_dir: str, vehicles: str, workers: int | None,
                scheduler: str | None, force: bool, outputs: str, log: LogOptions,
                iteration: int | None, max_gap: float, pendulum_length: float | None) -> None:
    """Fit every log matched by GLOB... as ``ilctool fit`` does: NAME.fit.json each (with
    --nominal TRAJ.csv, the passes of that trajectory, as ``ilctool fit --nominal``)."""
    trajectory = log.trajectory(shaped=True)
    if trajectory is None:
        log.refuse("batch fit", ["nominal_path"])
    else:
        log.refuse("batch fit --nominal TRAJ.csv", ["path_kind", "settle", "circles",
                                                    "settle_time"])
    _run("fit", patterns, out_dir, workers, scheduler, vehicles, outputs=parse_outputs(outputs),
         force=force, nominal=trajectory,
         **_settings(log, iteration, max_gap, pendulum_length))


def _settings(log: LogOptions, iteration: int | None, max_gap: float,
              pendulum_length: float | None) -> dict[str, Any]:
    """:class:`~ilctool.workflows.batch_task.BatchSettings` fields of the shared options
    (``topic_map`` among them)."""
    return log.fit_kwargs(iteration=iteration, max_gap=max_gap,
                          pendulum_length=pendulum_length)


@command.command("update", epilog="""\b
Examples:
  ilctool batch update 'iter0/*.mcap' --model model.json --out iter1/
  ilctool batch update 'iter1/logs/*.mcap' --model model.json --previous iter1/ --out iter2/
""")
@_batch_options
@click.option("--model", "model_path", type=click.Path(dir_okay=False, exists=True),
              required=True, help="Closed-loop model file (ilctool model or identify).")
@click.option("--previous", "previous_dir", type=click.Path(file_okay=False, exists=True),
              default=None,
              help="Directory of the corrections each log flew: NAME.corrections.json per log "
                   "(the --out of the previous batch update). Omit to start from zero.")
@click.option("--prior", "prior_path", type=click.Path(dir_okay=False, exists=True),
              default=None, help="Corrections flown by a log with none in --previous (the "
                                 "fleet prior of ilctool transfer --fleet).")
@law_options
@click.option("--rcond", type=float, default=1e-6, show_default=True,
              help="Pseudo-inverse cut-off, relative to the largest singular value of J_k.")
@click.option("--force-iteration", is_flag=True,
              help="Update even if a log's iteration is not the one its previous corrections "
                   "were flown in.")
@fit_options
def update_command(patterns: tuple[str, ...], out_dir: str, vehicles: str,
                   workers: int | None, scheduler: str | None, force: bool, model_path: str,
                   previous_dir: str | None, prior_path: str | None, gamma: float | str,
                   law: str | None, process_noise: float | None, on_divergence: str,
                   alpha: float, rcond: float, force_iteration: bool, log: LogOptions,
                   iteration: int | None, max_gap: float, pendulum_length: float | None
                   ) -> None:
    """Fit every log and compute its next corrections (pinv law, ``ilctool update LOG``):
    NAME.fit.json and NAME.corrections.json each.

    Each log (each vehicle) has its own corrections chain: with --previous DIR, the log NAME
    flew DIR/NAME.corrections.json, so the --out of one batch update is the --previous of the
    next when the logs keep their names (iter1/cf07.mcap, iter2/cf07.mcap).
    """
    trajectory = log.trajectory()
    if trajectory is None:
        log.refuse("batch update", ["nominal_path"])
    else:
        log.refuse("batch update --nominal TRAJ.csv", ["path_kind", "settle", "circles",
                                                       "settle_time"])
    law_name, step = resolve_law(gamma, law)
    if on_divergence == "rollback":
        raise click.UsageError("--on-divergence rollback needs the history of one chain of "
                               "corrections: use ilctool update per log")
    _run("update", patterns, out_dir, workers, scheduler, vehicles, model=model_path,
         previous=previous_dir, prior=prior_path, gamma=step, law=law_name,
         process_noise=process_noise, alpha=alpha, on_divergence=on_divergence, rcond=rcond,
         force=force, check_iteration=not force_iteration, nominal=trajectory,
         **_settings(log, iteration, max_gap, pendulum_length))


@command.command("inspect", epilog="""\b
Examples:
  ilctool batch inspect 'archive/**/*' --out info/
""")
@_batch_options
@log_options
def inspect_command(patterns: tuple[str, ...], out_dir: str, vehicles: str,
                    workers: int | None, scheduler: str | None, force: bool,
                    log: LogOptions) -> None:
    """Describe every log as ``ilctool inspect --json`` does: NAME.inspect.json each."""
    log.refuse("batch inspect", ["settle", "circles", "settle_time", "window", "frame",
                                 "order", "nominal_path", "timescale", "relative"])
    _run("inspect", patterns, out_dir, workers, scheduler, vehicles, log.topic_map(),
         stamp=log.stamp, fmt=log.fmt, path_kind=log.path_kind, force=force)
