"""The ``ilctool`` command group.

Commands live one per module (``ilctool.cli.<name>_cmd``) and are imported only when invoked, so
``ilctool --help`` stays fast and loads none of control, cvxpy, pandas or matplotlib. Any
:class:`~ilctool.errors.IlcError` becomes one line on stderr and exit code 1; ``--verbose`` adds
the traceback.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import signal
import sys
import textwrap
import warnings

import click

from ilctool.errors import IlcError
from ilctool.threads import limit_blas_threads

# before any command imports numpy (see ilctool.threads)
limit_blas_threads(os.environ)

__all__ = ["cli", "main", "COMMANDS", "examples_last"]

#: command name -> (module, one-line help). Help text lives here so listing needs no import.
COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("ilctool.cli.inspect_cmd", "Describe a flight log: topics, circle, iterations."),
    "fit": ("ilctool.cli.fit_cmd", "Fit the repeated error of a log as a Fourier series."),
    "model": ("ilctool.cli.model_cmd", "Write the closed-loop model of the bundled rig."),
    "identify": ("ilctool.cli.identify_cmd", "Identify the closed-loop model from flight logs."),
    "update": ("ilctool.cli.update_cmd", "Compute the next corrections from a fit and a model."),
    "simulate": ("ilctool.cli.simulate_cmd", "Fly the simulated rig and write a log."),
    "learn": ("ilctool.cli.learn_cmd", "Run the whole learning experiment on the simulator."),
    "report": ("ilctool.cli.report_cmd", "Plot convergence and paths of a learning run."),
    "export": ("ilctool.cli.export_cmd", "Write a corrections file for the flight side."),
    "predict": ("ilctool.cli.predict_cmd", "Predict a path's error from a model, before flying."),
    "batch": ("ilctool.cli.batch_cmd", "Fit, update or inspect many logs at once, on Dask."),
    "transfer": ("ilctool.cli.transfer_cmd", "Carry corrections to a new speed or vehicle."),
}


class LazyGroup(click.Group):
    """A click group that imports a command's module only when that command runs."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return [name for name, (module, _) in COMMANDS.items() if _available(module)]

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        entry = COMMANDS.get(cmd_name)
        if entry is None or not _available(entry[0]):
            return None
        if ctx.resilient_parsing or _listing(ctx):
            # Listing commands (``ilctool --help``): a light placeholder with the short help.
            return click.Command(cmd_name, short_help=entry[1], help=entry[1])
        from ilctool.cli.options import add_global_options

        return add_global_options(examples_last(importlib.import_module(entry[0]).command))


_EXAMPLES = re.compile(r"\n[ \t]*\x08?[ \t]*\n?[ \t]*Examples:[ \t]*\n")


def examples_last(command: click.Command) -> click.Command:
    """Move an ``Examples:`` block at the end of a command's help text into its epilog, so
    ``--help`` shows it after the options (and, for the group, after the commands).

    Commands keep their examples in the docstring, where they are read with the code; this
    puts them where a user looks last. A command that already has an epilog is left alone.
    """
    if command.epilog or not command.help:
        return command
    match = _EXAMPLES.search(command.help)
    if match is None:
        return command
    body = textwrap.dedent(command.help[match.end():]).rstrip()
    command.help = command.help[:match.start()].rstrip()
    command.epilog = "\b\nExamples:\n" + textwrap.indent(body, "  ")
    return command


def _available(module: str) -> bool:
    return importlib.util.find_spec(module) is not None


def _listing(ctx: click.Context) -> bool:
    # True while click formats the group's own help, where only names and short help are needed.
    return getattr(ctx, "_ilc_listing", False)


class _Group(LazyGroup):
    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        ctx._ilc_listing = True  # type: ignore[attr-defined]
        try:
            super().format_commands(ctx, formatter)
        finally:
            ctx._ilc_listing = False  # type: ignore[attr-defined]


def _print_version(ctx: click.Context, value: bool) -> None:
    if not value or ctx.resilient_parsing:
        return
    from ilctool._version import package_version

    click.echo(f"ilctool, version {package_version()}")
    ctx.exit()


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.option("--version", is_flag=True, expose_value=False, is_eager=True,
              callback=lambda ctx, _param, value: _print_version(ctx, value),
              help="Show the version and exit.")
@click.option("-v", "--verbose", count=True, help="More output; tracebacks on errors.")
@click.option("-q", "--quiet", is_flag=True,
              help="Only warnings and errors: no progress, no summaries (inspect still "
                   "prints its description).")
@click.pass_context
def cli(ctx: click.Context, verbose: int, quiet: bool) -> None:
    """Offline iterative learning for periodic quadrocopter trajectories.

    \b
    Examples:
      ilctool learn --out run1              # the paper's experiment on the simulator
      ilctool fit flight.mcap -o fit.json   # Fourier fit of a real log's error
      ilctool update --fit fit.json --model model.json -o corr1.json
    """
    from ilctool.cli.options import apply_verbosity

    # -v/-q after the command's name add to these (ilctool.cli.options.add_global_options)
    apply_verbosity(ctx, verbose=verbose, quiet=quiet)


examples_last(cli)


def _terminate(signum: int, frame: object) -> None:
    # SIGTERM/SIGHUP unwind like an exception, so scratch files are removed on the way out
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> None:
    """Entry point of the console script: run the group, translating errors to exit codes.

    The one error boundary: an :class:`~ilctool.errors.IlcError`, and a file system, memory or
    recursion failure that no layer translated, become one line ``error: ...`` and exit 1
    (``-v``: the traceback instead).
    """
    for sig in (signal.SIGTERM, signal.SIGHUP):
        try:
            signal.signal(sig, _terminate)
        except (ValueError, OSError):  # not the main thread
            pass
    from ilctool.workflows.command_io import transaction

    try:
        # a command that fails leaves no output of its own behind; numpy's floating-point
        # warnings are errors here, so none reaches the terminal (translated below)
        with transaction(), warnings.catch_warnings():
            warnings.filterwarnings("error", message=_FP_WARNINGS, category=RuntimeWarning)
            cli.main(args=argv, prog_name="ilctool", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("Aborted.", err=True)
        sys.exit(130)
    except click.ClickException as exc:
        exc.show()
        sys.exit(exc.exit_code)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except IlcError as exc:
        if _verbose_requested(argv):
            raise
        click.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except OSError as exc:
        if _verbose_requested(argv):
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        click.echo(f"error: {where}{exc.strerror or exc}", err=True)
        sys.exit(1)
    except (MemoryError, RecursionError) as exc:
        if _verbose_requested(argv):
            raise
        what = "out of memory" if isinstance(exc, MemoryError) else "input nested too deeply"
        click.echo(f"error: {what} (run with -v for the traceback)", err=True)
        sys.exit(1)
    except KeyboardInterrupt:
        click.echo("Interrupted.", err=True)
        sys.exit(130)
    except (ArithmeticError, RuntimeWarning, ValueError) as exc:
        message = _numeric_failure(exc)
        if message is None or _verbose_requested(argv):
            raise
        click.echo(f"error: {message}", err=True)
        sys.exit(1)
    sys.exit(0)


#: numpy's floating-point warnings (made errors inside a command).
_FP_WARNINGS = r"(overflow|invalid value|divide by zero|underflow) encountered"


def _numeric_failure(exc: BaseException) -> str | None:
    if "numpy" not in sys.modules:
        return None
    from ilctool.workflows.command_io import numeric_failure

    return numeric_failure(exc)


def _verbose_requested(argv: list[str] | None) -> bool:
    args = sys.argv[1:] if argv is None else argv
    return any(a == "--verbose" or (a.startswith("-v") and set(a[1:]) == {"v"}) for a in args)
