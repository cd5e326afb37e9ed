"""Options shared by several commands, defined once."""

from __future__ import annotations

import click

__all__ = ["force_option", "name_values", "output_option", "progress_enabled"]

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
