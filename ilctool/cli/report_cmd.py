"""``ilctool report``: convergence and path figures of a learning run, plus the table."""

from __future__ import annotations

from pathlib import Path

import click

from ilctool.cli.options import force_option
from ilctool.report.history import format_table, load_run

__all__ = ["command"]


@click.command("report", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("directory", type=click.Path(file_okay=False))  # checked by load_run
@click.option("-o", "--output", default=None, type=click.Path(dir_okay=False),
              help="Figure to write (.png, .pdf or .svg). Default: DIRECTORY/report.png.")
@force_option
def command(directory: str, output: str | None, force: bool) -> None:
    """Plot Fig. 4 (error coefficient norms per iteration) and Fig. 5 (horizontal path before
    and after learning) of a learning run, and print the numbers.

    Works on a directory written by `ilctool learn` or on any directory of fit files.

    \b
    Examples:
      ilctool report run1                    # writes run1/report.png
      ilctool report run1 -o report.pdf --force
    """
    from ilctool.report.figures import render_report

    target = output if output is not None else str(Path(directory) / "report.png")
    run = load_run(directory)
    table = format_table(run)
    path = render_report(run, target, table, force=force)  # refused before anything is printed
    click.echo(table)
    click.echo(f"wrote {path}")
    # A periodic path (fit --path periodic): its path figure beside, <name>_path.<ext>.
    from ilctool.report.path_figure import render_path_report

    t = Path(target)
    path_fig = render_path_report(run, t.with_name(f"{t.stem}_path{t.suffix}"), force=force)
    if path_fig is not None:
        click.echo(f"wrote {path_fig} (path, laps, error per harmonic and over a period)")
