"""Options shared by several commands, defined once."""

from __future__ import annotations

import click

__all__ = ["fit_options", "force_option", "name_values", "output_option", "progress_enabled"]

force_option = click.option(
    "--force", is_flag=True, help="Overwrite an existing output file."
)


def output_option(help_text: str = "Output file.", required: bool = True):
    """``-o/--output PATH``."""
    return click.option(
        "-o", "--output", "output", type=click.Path(dir_okay=False), required=required,
        help=help_text,
    )


def progress_enabled(ctx: click.Context) -> bool:
    """Show progress bars unless ``--quiet`` was given."""
    root = ctx.find_root()
    return not (root.obj or {}).get("quiet", False)


def name_values(items: tuple[str, ...] | list[str], option: str,
                names: tuple[str, ...] | list[str]) -> dict[str, float]:
    """Parse repeated ``NAME=VALUE`` options, checking names against ``names``."""
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise click.BadParameter(f"expected NAME=VALUE, got {item!r}", param_hint=option)
        if name not in names:
            raise click.BadParameter(f"unknown name {name!r}; choose from {', '.join(names)}",
                                     param_hint=option)
        try:
            out[name] = float(value)
        except ValueError:
            raise click.BadParameter(f"{value!r} is not a number", param_hint=option) from None
    return out


def fit_options(func):
    """The options of fitting a log (``ilctool fit``, ``ilctool update LOG``)."""
    from ilctool.io.topics import PRESET_NAMES

    decorators = [
        click.option("--order", type=click.IntRange(min=0), default=1, show_default=True,
                     help="Harmonics N of the Fourier series."),
        click.option("--circles", type=click.IntRange(min=1), default=3, show_default=True,
                     help="Average the last M complete circles of the iteration."),
        click.option("--settle", type=click.IntRange(min=0), default=2, show_default=True,
                     help="Complete circles skipped after the start and after each iteration "
                          "change."),
        click.option("--window", metavar="T0:T1", default=None,
                     help="Use every complete circle inside T0..T1 s (since the log start) "
                          "instead."),
        click.option("--iteration", type=int, default=None,
                     help="Learning iteration to fit (default: the last in the log)."),
        click.option("--preset", "preset_name", type=click.Choice(list(PRESET_NAMES)), default=None,
                     help="Topic preset (default: the first preset whose topics the log has)."),
        click.option("--topics", "topics_file", type=click.Path(dir_okay=False), default=None,
                     help="TOML topic map: role -> topic, fields, child_frame."),
        click.option("--max-gap", "max_gap", type=float, default=0.25, show_default=True,
                     help="Longest gap between samples inside the window, s."),
        click.option("--stamp", type=click.Choice(["header", "log"]), default="header",
                     show_default=True, help="Sample time: header stamp or record (log) time."),
        click.option("--format", "fmt", default=None, help="Log format (default: detected)."),
        click.option("--pendulum-length", "pendulum_length", type=float, default=None,
                     help="Pendulum length L, m, for the nominal p_bar (default: log "
                          "metadata, else the mean of p)."),
    ]
    for decorator in reversed(decorators):
        func = decorator(func)
    return func
