"""The static report figures (matplotlib, imported lazily, Agg backend), drawn from a
:class:`~ilctool.report.data.ReportData` (or a RunHistory, converted):

- Fig. 4 of the paper: norms of the error Fourier coefficients per iteration (``||a0||``,
  ``||a_k||``, ``||b_k||``) and the peak horizontal and height errors on log axes, each with its
  noise floor, at the iterations the files record;
- Fig. 5 of the paper: the horizontal path of every flight over the nominal;
- the error over one lap (measured and fitted), the corrections flown with their limits and the
  model's gain and phase per harmonic.

:func:`report_figure` lays out the views that have something to show (no empty panel);
the notebook calls the ``plot_*`` functions one by one.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import FileFormatError
from ilctool.io.outputs import atomic_write_bytes, check_outputs
from ilctool.report.data import ReportData, corrections_curve
from ilctool.report.gather_kinds import from_run
from ilctool.report.history import RunHistory

__all__ = ["ZERO_RELATIVE", "as_data", "check_report_output", "figure_format",
           "plot_convergence", "plot_corrections", "plot_lap_errors", "plot_model", "plot_paths",
           "render_report", "report_figure", "run_inputs", "write_figure"]

POSE_TOPIC = "/vehicle/pose"
REFERENCE_TOPIC = "/vehicle/reference"


def as_data(run: RunHistory | ReportData, *, views: bool = False) -> ReportData:
    """A :class:`~ilctool.report.data.ReportData` of ``run`` (a RunHistory is converted; with
    ``views`` its logs are read for the path and error views)."""
    if isinstance(run, ReportData):
        return run
    data = from_run(run)
    if views:
        from ilctool.report.gather_kinds import add_views

        add_views(data, None)
    return data


#: Line styles of the noise floors, one per series (the series' colour, thin).
FLOOR_DASHES = [(0, (5, 2)), (0, (1, 1.5)), (0, (5, 2, 1, 2)), (0, (8, 2, 1, 2, 1, 2)),
                (0, (3, 3)), (0, (10, 3))]
MARKERS = "os^Dvph*"


def _math_label(key: str, label: str) -> str:
    if key == "a0":
        return r"$\|a_0\|$"
    if key[0] in "ab" and key[1:].isdigit():
        return rf"$\|{key[0]}_{{{key[1:]}}}\|$"
    return label


def _legend_outside(ax: Any, **kw: Any) -> None:
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0,
                  **kw)


def _iteration_colours(data: ReportData) -> dict[str, Any]:
    import matplotlib

    labels = list(dict.fromkeys(e.label for e in data.entries))
    cmap = matplotlib.colormaps["viridis"]
    if len(labels) <= 1:
        return {lab: "C0" for lab in labels}
    return {lab: cmap(0.85 * i / (len(labels) - 1)) for i, lab in enumerate(labels)}


def _iteration_ticks(ax: Any, data: ReportData) -> None:
    """Integer iteration ticks at the iterations drawn (file names when none are recorded)."""
    xs = data.x_values
    ticks = sorted(set(xs))
    ax.set_xlim(min(xs) - 0.5, max(xs) + 0.5)
    if len(ticks) > 12:
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    else:
        ax.set_xticks(ticks)
    if data.iteration_axis != "iteration":
        ax.set_xticks(xs, [e.label for e in data.entries], rotation=30, ha="right", fontsize=7)
    ax.set_xlabel(data.iteration_axis)


def plot_convergence(ax: Any, run: RunHistory | ReportData, *, title: str | None = None,
                     group: str | None = None) -> None:
    """Fig. 4: coefficient norms and peak errors per iteration, on a log axis.

    Draws the series of :func:`~ilctool.report.data.convergence_series` (``||a0||``,
    ``||a_k||``, ``||b_k||``, the peak horizontal and height errors, m; ``group`` "harmonic" or
    "peak" draws only those), each with its noise floor when the run measured one (the series'
    colour, a dash pattern of its own, labelled). The y axis is logarithmic (geometric
    convergence is a straight line); the x ticks are the iterations the files record (a single
    iteration: one tick, its point marked); the legend sits outside the data; the title says what
    was learned and the settings unless ``title`` is given.
    """
    data = as_data(run)
    xs = np.asarray(data.x_values, dtype=float)
    series = [s for s in data.series if group is None or s.group == group]
    repeated = len(set(xs.tolist())) < len(xs)  # several flights per iteration
    for n, s in enumerate(series):
        colour = f"C{n % 10}"
        y = np.array([np.nan if v is None else v for v in s.values], dtype=float)
        if repeated:  # a point per flight, the line through each iteration's geometric mean
            from ilctool.report.data import iteration_means

            ax.plot(xs, y, MARKERS[n % len(MARKERS)], ms=4, alpha=0.5, color=colour)
            ax.plot(*iteration_means(xs.tolist(), s.values), "-", lw=1.5, color=colour,
                    label=_math_label(s.key, s.label) + " (geometric mean)")
        else:
            ax.plot(xs, y, marker=MARKERS[n % len(MARKERS)], ms=7, lw=1.5, color=colour,
                    label=_math_label(s.key, s.label))
    for n, s in enumerate(series):
        if s.floor is not None:
            ax.axhline(s.floor, color=f"C{n % 10}", lw=1.2, alpha=0.9,
                       ls=FLOOR_DASHES[n % len(FLOOR_DASHES)],
                       label=f"noise floor of {_math_label(s.key, s.label)}")
    ax.set_yscale("log")
    if len(xs):
        _iteration_ticks(ax, data)
    ax.set_ylabel({"peak": "peak error [m]"}.get(group or "",
                  "error coefficient norm, peak error [m]"))
    ax.set_title(title if title is not None else f"{data.title}\n{data.subtitle}", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    _legend_outside(ax)


def plot_paths(ax: Any, run: RunHistory | ReportData) -> bool:
    """Fig. 5: the horizontal path of every flight (coloured by iteration) over the nominal
    (dotted). False (nothing drawn) when no log was read."""
    data = as_data(run, views=True)
    if not data.paths:
        return False
    colours = _iteration_colours(data)
    ref = data.paths[0].reference
    ax.plot(ref[:, 0], ref[:, 1], "k:", lw=1.5, label="nominal")
    seen: set[str] = set()
    for tr in data.paths:
        ax.plot(tr.measured[:, 0], tr.measured[:, 1], "-", lw=0.8,
                color=colours.get(tr.label, "C0"),
                label=tr.label if tr.label not in seen else "_nolegend_")
        seen.add(tr.label)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Horizontal path flown per iteration", fontsize=10)
    ax.grid(True, alpha=0.3)
    _legend_outside(ax)
    return True


def plot_lap_errors(axes: Any, data: ReportData, output: int | None = None) -> int:
    """The error over one lap in the fit's frame, measured (points) and fitted (lines), one
    axis per output (``output``: that one only). Returns the number of axes drawn."""
    if not data.lap_errors:
        return 0
    colours = _iteration_colours(data)
    outputs = data.lap_errors[0].outputs
    frame = data.lap_errors[0].frame
    chosen = range(len(outputs)) if output is None else [output]
    axes = list(np.ravel(axes))
    for ax, o in zip(axes, chosen, strict=False):
        seen: set[str] = set()
        for le in data.lap_errors:
            c = colours.get(le.label, "C0")
            if le.measured.size:
                ax.plot(le.theta_deg, le.measured[:, o], ".", ms=1.5, color=c, alpha=0.35)
            ax.plot(le.grid_deg, le.fitted[:, o], "-", lw=1.5, color=c,
                    label=le.label if le.label not in seen else "_nolegend_")
            seen.add(le.label)
        ax.set_xlim(0, 360)
        ax.xaxis.set_major_locator(_degree_ticks())
        ax.set_xlabel("phase within the lap [deg]")
        ax.set_ylabel(f"{outputs[o]} error [m]")
        ax.set_title(f"Error {outputs[o]} over one lap ({frame} frame): points measured, "
                     "lines fitted", fontsize=9)
        ax.grid(True, alpha=0.3)
        _legend_outside(ax)
    return min(len(axes), len(chosen))


def plot_model(ax_gain: Any, ax_phase: Any, data: ReportData) -> bool:
    """The model's gain (log axis) and phase per harmonic for each output/input pair, with
    standard-error bars where the model has them. False when there is no model."""
    if not data.model_gains:
        return False
    pairs = list(dict.fromkeys((g.output, g.input) for g in data.model_gains))
    width = 0.6 / max(len(pairs), 1)
    for n, pair in enumerate(pairs):
        rows = [g for g in data.model_gains if (g.output, g.input) == pair and g.gain > 0]
        if not rows:
            continue
        x = np.array([g.k for g in rows]) + (n - (len(pairs) - 1) / 2) * width
        kw = {"fmt": MARKERS[n % len(MARKERS)], "color": f"C{n % 10}", "ms": 5, "capsize": 2,
              "label": f"{pair[0]} <- {pair[1]}"}
        gse = [g.gain_se or 0.0 for g in rows]
        ax_gain.errorbar(x, [g.gain for g in rows], yerr=gse if any(gse) else None, **kw)
        pse = [g.phase_se_deg or 0.0 for g in rows]
        ax_phase.errorbar(x, [g.phase_deg for g in rows], yerr=pse if any(pse) else None, **kw)
    kmax = max(g.k for g in data.model_gains)
    for ax in (ax_gain, ax_phase):
        ax.set_xticks(range(kmax + 1))
        ax.set_xlim(-0.5, kmax + 0.5)
        ax.set_xlabel("harmonic k")
        ax.grid(True, alpha=0.3)
    ax_gain.set_yscale("log")
    ax_gain.set_ylabel("gain |G(jkω)| [m per unit input]")
    ax_gain.set_title(f"Model gain per harmonic\n{data.model_note}", fontsize=9)
    ax_phase.set_ylabel("phase [deg]")
    ax_phase.set_title("Model phase per harmonic", fontsize=9)
    _legend_outside(ax_phase, ncol=1)
    return True

def figure_format(output: str | os.PathLike[str]) -> str:
    """The format of a figure file from its suffix: ``png``, ``pdf`` or ``svg``.

    Raises
    ------
    FileFormatError
        Any other suffix.
    """
    fmt = Path(output).suffix.lower().lstrip(".")
    if fmt not in ("png", "pdf", "svg"):
        raise FileFormatError(f"{output}: report format must be .png, .pdf or .svg")
    return fmt


def run_inputs(run: RunHistory | ReportData) -> list[Path]:
    """The files a report of ``run`` reads: its directory, ``history.json`` and every
    iteration's fit, log and corrections file (an output must not replace one)."""
    if isinstance(run, ReportData):
        return [run.target, *(Path(p) for _, p, _ in run.provenance)]
    rows = (*run.rows, *((run.noise_floor,) if run.noise_floor is not None else ()))
    return [run.directory, run.directory / "history.json",
            *(p for r in rows for p in (r.fit_path, r.log_path, r.corrections_path)
              if p is not None)]

def check_report_output(output: str | os.PathLike[str], *,
                        run: RunHistory | ReportData | None = None,
                        force: bool = False) -> Path:
    """The figure path, refused before any work: a suffix other than .png/.pdf/.svg, one of the
    files of ``run`` (:func:`run_inputs`, whatever ``force`` says), or an existing file without
    ``force`` (the write checks again, atomically).

    Raises
    ------
    FileFormatError
        Unknown figure format.
    OutputError
        ``output`` is one of the run's files or its directory.
    OutputExistsError
        ``output`` exists and ``force`` is false.
    """
    figure_format(output)
    return check_outputs([output], inputs=run_inputs(run) if run is not None else (),
                         force=force)[0]


def write_figure(fig: Any, output: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Render the matplotlib figure ``fig`` in the format of ``output``'s suffix, close it and
    write the bytes atomically (:func:`ilctool.io.outputs.atomic_write_bytes`)."""
    import io

    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    try:
        fig.savefig(buf, format=figure_format(output), dpi=110)
    finally:
        plt.close(fig)
    return atomic_write_bytes(output, buf.getvalue(), force=force)


#: A correction channel whose peak over every iteration is below this fraction of the largest
#: channel's (relative to its unit) is numerically zero: drawn as 0, marked "no correction".
ZERO_RELATIVE = 1e-9


def plot_corrections(axes: Any, run: RunHistory | ReportData, *, points: int = 361) -> list[str]:
    """The correction inputs ``v_hat(theta)`` flown in each iteration over one lap, one axis
    per input channel, with the channel's unit on the y axis and its limit (if the run has one
    within reach of the corrections) dashed red.

    A channel that is numerically zero in every iteration (peak below :data:`ZERO_RELATIVE`
    times the largest peak, e.g. the rig's heading rate ``alpha_dot``, whose 1e-15 values are
    round-off) is drawn as an exact zero and titled "no correction". Returns those channels.
    ``axes`` holds one matplotlib axis per input; iterations without corrections are skipped.
    """
    if isinstance(run, ReportData):
        data = run
        curves = data.corrections
    else:
        data = as_data(run)
        curves = [corrections_curve(r.corrections_path, f"iteration {r.iteration}")
                  for r in run.rows if r.corrections_path is not None]
    axes = list(np.ravel(axes))
    if not curves:
        return []
    inputs, units = curves[0].inputs, curves[0].units
    peaks = np.max(np.abs(np.stack([c.values for c in curves])), axis=(0, 1))
    zero = [name for j, name in enumerate(inputs)
            if peaks[j] <= ZERO_RELATIVE * max(float(peaks.max()), 1e-300)]
    colours = _iteration_colours(data) if data.entries else {}
    for j, name in enumerate(inputs[:len(axes)]):
        ax = axes[j]
        for c in curves:
            ax.plot(c.grid_deg, np.zeros_like(c.grid_deg) if name in zero else c.values[:, j],
                    color=colours.get(c.label), label=c.label)
        lim = data.limits.get(name)
        if lim is not None and name not in zero and peaks[j] >= 0.2 * lim:
            for sign in (1, -1):
                ax.axhline(sign * lim, color="red", ls="--", lw=1,
                           label=f"limit ±{lim:g} {units[j]}" if sign > 0 else "_nolegend_")
        note = (f" (limit ±{lim:g} {units[j]}, off the axis)"
                if lim is not None and peaks[j] < 0.2 * lim else "")
        ax.set_title(f"Correction {name}: no correction (numerically zero)" if name in zero
                     else f"Correction {name} flown over one lap{note}", fontsize=9)
        ax.set_xlabel("phase within the lap [deg]")
        ax.set_ylabel(f"{name} [{units[j]}]")
        ax.set_xlim(0, 360)
        ax.xaxis.set_major_locator(_degree_ticks())
        ax.grid(True, alpha=0.3)
    _legend_outside(axes[0])
    return zero


def _degree_ticks() -> Any:
    from matplotlib.ticker import MultipleLocator

    return MultipleLocator(90)


def report_figure(data: ReportData) -> Any:
    """The static report: every view that has something to show, two per row, no empty
    panel; the title says what was learned and how."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels: list[tuple[str, Any]] = []
    if data.series:
        panels.append(("harmonic", None))
        if any(s.group == "peak" for s in data.series):
            panels.append(("peak", None))
    if data.paths:
        panels.append(("path", None))
    if data.lap_errors:
        panels += [("lap", o) for o in range(len(data.lap_errors[0].outputs))]
    if data.corrections:
        panels += [("corr", j) for j in range(len(data.corrections[0].inputs))]
    if data.model_gains:
        panels += [("gain", None), ("phase", None)]
    if data.batch is not None:
        panels.append(("batch", None))
    rows = max(1, (len(panels) + 1) // 2)
    fig = plt.figure(figsize=(14, 3.6 * rows + 0.8), layout="constrained")
    grid = fig.add_gridspec(rows, 2)
    # two panels a row; an odd last panel takes the whole row (no empty quarter)
    axes = [fig.add_subplot(grid[i // 2, :] if i == len(panels) - 1 and i % 2 == 0
                            else grid[i // 2, i % 2]) for i in range(len(panels))]
    by = dict(zip([(k, v) for k, v in panels], axes, strict=True))
    for (kind, arg), ax in by.items():
        if kind in ("harmonic", "peak"):
            plot_convergence(ax, data, group=kind,
                             title="Error coefficient norms per harmonic" if kind == "harmonic"
                             else "Peak errors")
            if kind == "harmonic":
                ax.set_ylabel("‖a_k‖, ‖b_k‖ over all outputs [m]")
        elif kind == "path":
            plot_paths(ax, data)
        elif kind == "lap":
            plot_lap_errors([ax], data, output=arg)
        elif kind == "corr":
            if arg == 0:
                plot_corrections([by[("corr", j)] for j in
                                  range(len(data.corrections[0].inputs))], data)
        elif kind == "gain":
            plot_model(ax, by[("phase", None)], data)
        elif kind == "batch":
            _plot_batch(ax, data)
    if not panels:
        ax = fig.add_subplot(1, 1, 1)
        ax.set_axis_off()
        ax.text(0.5, 0.5, "nothing to draw", ha="center")
    fig.suptitle(f"{data.title}\n{data.subtitle}", fontsize=11)
    return fig


def _plot_batch(ax: Any, data: ReportData) -> None:
    table = data.batch
    assert table is not None
    e = np.array([r.get("e_norm", np.nan) for r in table.rows], dtype=float)
    ok = np.isfinite(e) & (e > 0)
    ax.plot(np.flatnonzero(ok), e[ok], "o", ms=4, label="fitted")
    bad = [i for i, r in enumerate(table.rows) if r.get("status") != "ok"]
    if bad:
        ax.plot(bad, np.full(len(bad), np.nanmin(e[ok]) if ok.any() else 1.0), "rx",
                label=f"{len(bad)} log(s) with errors (no fit), drawn at the lowest")
    ax.set_yscale("log")
    ax.set_xlabel("log (row of summary.csv)")
    ax.set_ylabel("‖e‖ [m]")
    ax.set_title("Error norm per log", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    _legend_outside(ax)


def render_report(run: RunHistory | ReportData, output: str | os.PathLike[str],
                  table: str | None = None, *, force: bool = False) -> Path:
    """Write the static report (PNG, PDF or SVG by suffix): :func:`report_figure`. ``table``
    (the numbers) is printed by the command, not drawn.

    Raises
    ------
    FileFormatError, OutputError, OutputExistsError
        As for :func:`check_report_output` (checked before the rendering).
    """
    out = check_report_output(output, run=run, force=force)  # before the slow rendering
    data = as_data(run, views=True)
    return write_figure(report_figure(data), out, force=force)
