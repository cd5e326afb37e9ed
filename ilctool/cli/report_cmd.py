"""``ilctool report``: the report of a learning run, a folder of fits, one fit or a batch: an
interactive HTML page or a static figure, plus the table."""

from __future__ import annotations

from pathlib import Path

import click

from ilctool.cli.options import force_option

__all__ = ["command"]

FORMATS = ("html", "png", "pdf", "svg")


def _format(output: str, given: str | None) -> str:
    if given is not None:
        return given
    suffix = Path(output).suffix.lower().lstrip(".")
    return "html" if suffix in ("html", "htm") else suffix


@click.command("report", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("target", type=click.Path())  # checked by gather
@click.option("-o", "--output", default=None, type=click.Path(dir_okay=False),
              help="File to write (.html, .png, .pdf or .svg). Default: TARGET/report.png "
                   "(a fit file: NAME_report.png beside it).")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default=None,
              help="Output format (default: from the -o suffix).")
@click.option("--topics", "topics_file", type=click.Path(dir_okay=False), default=None,
              help="TOML topic map to read the logs with (default: the preset each fit "
                   "records).")
@force_option
def command(target: str, output: str | None, fmt: str | None, topics_file: str | None,
            force: bool) -> None:
    """Report on TARGET: an `ilctool learn` directory (rig or --vehicle quad), a directory of
    fit files, one fit file, or a `batch` output directory.

    The HTML page is self-contained (no network when viewed): convergence per harmonic and
    peak with the noise floors, the path flown per iteration, the error and the corrections
    over one lap, the model's gain and phase, the monitor's verdicts, warnings, settings and
    provenance; a batch: a sortable table of every log linked to a per-log view. PNG/PDF/SVG:
    the same views as one figure.

    \b
    Examples:
      ilctool report run1 -o report.html     # the interactive page
      ilctool report run1                    # writes run1/report.png
      ilctool report fits/ -o fits.pdf --force
      ilctool report batch_out/ -o fleet.html
    """
    from ilctool.errors import FileFormatError
    from ilctool.report.gather_kinds import gather

    t = Path(target)
    if output is None:
        stem = t.with_name(f"{t.stem}_report") if t.is_file() else t / "report"
        output = f"{stem}.{fmt or 'png'}"
    kind = _format(output, fmt)
    if kind not in FORMATS:
        raise FileFormatError(f"{output}: report format must be .html, .png, .pdf or .svg")
    if kind != "html" and Path(output).suffix.lower().lstrip(".") != kind:
        raise FileFormatError(f"{output}: --format {kind} needs a .{kind} file name")
    from ilctool.workflows.command_io import check_outputs
    from ilctool.workflows.fit_options import LogFiles

    topic_map = LogFiles(topics_file=topics_file).topic_map()

    check_outputs([output], inputs=[t], force=force)  # refused before the slow reading
    data = gather(t, topic_map=topic_map)
    table = None
    if data.entries:
        from ilctool.report.history import IterationRow, RunHistory, format_table

        rows = tuple(IterationRow(e.iteration, e.fit_path or t, e.fit, verdict=e.verdict,
                                  action=e.action) for e in data.entries)
        floor = (IterationRow(None, t, data.floor.fit) if data.floor is not None else None)
        table = format_table(RunHistory(t, rows, floor, None))
    if kind == "html":
        from ilctool.report.figures import run_inputs
        from ilctool.report.html import write_page

        out = check_outputs([output], inputs=run_inputs(data), force=force)[0]
        path = write_page(data, out, force=force)
    else:
        from ilctool.report.figures import render_report

        path = render_report(data, output, force=force)
    for file, message in data.warnings:
        click.echo(f"warning: {file}: {message}", err=True)
    if table is not None:
        click.echo(data.title)
        click.echo(table)
    click.echo(f"wrote {path}")
    if kind != "html" and data.kind in ("fits", "fit", "learn"):
        # A periodic path (fit --path periodic): its path figure beside, <name>_path.<ext>.
        from ilctool.report.history import load_run
        from ilctool.report.path_figure import render_path_report

        run = load_run(t) if t.is_dir() else None
        if run is not None:
            o = Path(output)
            path_fig = render_path_report(run, o.with_name(f"{o.stem}_path{o.suffix}"),
                                          force=force, topic_map=topic_map)
            if path_fig is not None:
                click.echo(f"wrote {path_fig} (path, laps, error per harmonic and over a "
                           "period)")
