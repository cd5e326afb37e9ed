"""Options shared by several commands, defined once."""

from __future__ import annotations

import click

__all__ = ["force_option", "output_option", "progress_enabled"]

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
