"""The interactive report: one self-contained HTML page (bokeh, its JavaScript inlined).

Views of a :class:`~ilctool.report.data.ReportData` (those with nothing to show are left out),
linked where they share an axis:

- convergence: the error coefficient norms per harmonic and the peak errors per iteration on
  log axes (one shared iteration axis), each with its noise floor (same colour, dashed);
- the path flown per flight over the nominal (zoom; hover: iteration, lap, phase, error);
- the error over one lap in the fit's frame, measured (points) and fitted (lines), one panel
  per output, and the corrections flown per input over a lap with their limits, all on one
  shared phase axis;
- the model's gain and phase per harmonic, with standard errors where it has them;
- the monitor's verdicts, the warnings of every file, the settings and the provenance
  (files with sha256, versions);
- a batch: a sortable table of every log, linked to a per-log view (select a row or a point).

The page makes no network request: :data:`bokeh.resources.INLINE` puts BokehJS in the page.
"""

from __future__ import annotations

import html as html_lib
import os
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.io.outputs import atomic_write_bytes
from ilctool.report.data import ReportData, iteration_means

__all__ = ["build_page", "page_html", "write_page"]

DASHES = ["dashed", "dotted", "dotdash", "dashdot", [6, 3, 2, 3], [2, 2], [10, 4]]
MARKERS = ["circle", "square", "triangle", "diamond", "inverted_triangle", "hex", "star"]
WIDTH = 560
#: Marker of the measured errors over a lap (squares draw quicker than circles).
ERROR_MARKER = "square"
HEIGHT = 340


def _palette(n: int) -> list[str]:
    from bokeh.palettes import Category10_10, Turbo256

    if n <= 10:
        return list(Category10_10[:max(n, 1)])
    return [Turbo256[int(i)] for i in np.linspace(20, 235, n)]


def _iteration_colours(data: ReportData) -> dict[str, str]:
    labels = list(dict.fromkeys(e.label for e in data.entries))
    from bokeh.palettes import Viridis256

    if len(labels) <= 1:
        return {lab: "#1f77b4" for lab in labels}
    return {lab: Viridis256[int(i)] for lab, i in
            zip(labels, np.linspace(0, 220, len(labels)), strict=True)}


def _legend_outside(fig: Any) -> None:
    if fig.legend:
        leg = fig.legend[0]
        leg.click_policy = "hide"
        leg.label_text_font_size = "9pt"
        leg.spacing = 0
        fig.add_layout(leg, "right")


def _figure(title: str, x_label: str, y_label: str, **kw: Any) -> Any:
    from bokeh.plotting import figure

    fig = figure(title=title, width=kw.pop("width", WIDTH), height=kw.pop("height", HEIGHT),
                 tools=kw.pop("tools", "pan,wheel_zoom,box_zoom,reset,save"), **kw)
    fig.xaxis.axis_label = x_label
    fig.yaxis.axis_label = y_label
    fig.title.text_font_size = "11pt"
    return fig


def log_ticks(values: list[float]) -> list[float]:
    """Ticks 1, 2, 5 per decade spanning ``values`` (positive), for a log axis that labels
    every decade it shows, also when the data span less than one."""
    pos = [v for v in values if v is not None and np.isfinite(v) and v > 0]
    if not pos:
        return [1.0]
    lo, hi = int(np.floor(np.log10(min(pos)))), int(np.ceil(np.log10(max(pos))))
    return [float(f"{m}e{d}") for d in range(lo, hi + 1) for m in (1, 2, 5)]


def _convergence(data: ReportData) -> list[Any]:
    from bokeh.models import ColumnDataSource, FixedTicker, HoverTool, Range1d

    if not data.series or not data.entries:
        return []
    xs = data.x_values
    lo, hi = min(xs) - 0.5, max(xs) + 0.5
    x_range = Range1d(lo, hi)
    ticks = sorted(set(xs))
    labels = [e.label for e in data.entries]
    figs = []
    colours = _palette(len(data.series))
    groups = [("harmonic", "Error coefficient norms per harmonic",
               "‖a_k‖, ‖b_k‖ over all outputs [m]"),
              ("peak", "Peak errors", "peak error [m]")]
    for group, title, ylab in groups:
        series = [(i, s) for i, s in enumerate(data.series) if s.group == group]
        if not series:
            continue
        fig = _figure(title, data.iteration_axis, ylab, y_axis_type="log", x_range=x_range)
        repeated = len(set(xs)) < len(xs)  # several flights per iteration
        for n, (i, s) in enumerate(series):
            ok = [j for j, v in enumerate(s.values) if v is not None]
            src = ColumnDataSource({"x": [xs[j] for j in ok], "y": [s.values[j] for j in ok],
                                    "fit": [labels[j] for j in ok]})
            if repeated:  # the line through each iteration's geometric mean, a point a flight
                mx, my = iteration_means(xs, s.values)
                fig.line(mx, my, color=colours[i], line_width=2, legend_label=s.label)
            else:
                fig.line("x", "y", source=src, color=colours[i], line_width=2,
                         legend_label=s.label)
            r = fig.scatter("x", "y", source=src, color=colours[i], size=9 if not repeated else 6,
                            marker=MARKERS[n % len(MARKERS)], legend_label=s.label,
                            alpha=1.0 if not repeated else 0.6)
            fig.add_tools(HoverTool(renderers=[r], tooltips=[(s.label, "@y{0.0000} m"),
                                                            ("fit", "@fit")]))
            if s.floor is not None:
                fig.line([lo, hi], [s.floor, s.floor], color=colours[i], line_width=1.5,
                         line_dash=DASHES[n % len(DASHES)], alpha=0.8,
                         legend_label=f"noise floor of {s.label}")
        fig.xaxis.ticker = FixedTicker(ticks=ticks)
        shown = [v for _, s in series for v in (*s.values, s.floor) if v is not None]
        fig.yaxis.ticker = FixedTicker(ticks=log_ticks(shown))
        if data.iteration_axis != "iteration":
            fig.xaxis.major_label_overrides = {float(x): lab for x, lab in
                                               zip(xs, labels, strict=True)}
        _legend_outside(fig)
        figs.append(fig)
    return figs


def _by_label(items: list[Any]) -> dict[str, list[Any]]:
    """Items grouped by their ``label`` (an iteration), in order: one renderer per group keeps
    a page of many flights quick to draw."""
    out: dict[str, list[Any]] = {}
    for item in items:
        out.setdefault(item.label, []).append(item)
    return out


def _joined(arrays: list[np.ndarray]) -> np.ndarray:
    """1-D arrays end to end with a NaN between them (a line breaks there), float32."""
    parts: list[np.ndarray] = []
    for arr in arrays:
        parts += [np.asarray(arr, dtype=np.float32), np.full(1, np.nan, dtype=np.float32)]
    return np.concatenate(parts[:-1]) if parts else np.zeros(0, dtype=np.float32)


def _paths(data: ReportData) -> list[Any]:
    from bokeh.models import ColumnDataSource, HoverTool

    if not data.paths:
        return []
    colours = _iteration_colours(data)
    fig = _figure("Path flown per flight over the nominal (x-y)", "x [m]", "y [m]",
                  match_aspect=True, width=WIDTH + 120, height=HEIGHT + 120)
    ref = data.paths[0].reference
    fig.line(ref[:, 0], ref[:, 1], color="black", line_dash="dotted", line_width=2,
             legend_label="nominal")
    hovered = []
    for label, traces in _by_label(data.paths).items():
        c = colours.get(label, "#1f77b4")
        flight = [np.full(len(tr.lap), n, dtype=np.int32) for n, tr in enumerate(traces)]
        src = ColumnDataSource({
            "x": _joined([tr.measured[:, 0] for tr in traces]),
            "y": _joined([tr.measured[:, 1] for tr in traces]),
            "phase": _joined([tr.phase_deg for tr in traces]),
            "lap": _joined([tr.lap for tr in traces]),
            "err": _joined([tr.error_m for tr in traces]),
            "flight": _joined(flight)})
        fig.line("x", "y", source=src, color=c, line_width=1, alpha=0.8, legend_label=label)
        hovered.append(fig.scatter("x", "y", source=src, color=c, size=3, alpha=0.6,
                                   legend_label=label, name=label))
    fig.add_tools(HoverTool(renderers=hovered, tooltips=[
        ("", "$name, flight @flight{0}"), ("lap", "@lap{0}"), ("phase", "@phase{0.0} deg"),
        ("error", "@err{0.0000} m")]))
    _legend_outside(fig)
    return [fig]


def _lap_views(data: ReportData) -> list[Any]:
    from bokeh.models import ColumnDataSource, FixedTicker, Range1d

    figs: list[Any] = []
    x_range = Range1d(0, 360)
    colours = _iteration_colours(data)
    if data.lap_errors:
        outputs = data.lap_errors[0].outputs
        frame = data.lap_errors[0].frame
        for o, name in enumerate(outputs):
            fig = _figure(f"Error {name} over one lap ({frame} frame): points measured, "
                          "lines fitted", "phase within the lap [deg]", f"{name} error [m]",
                          x_range=x_range)
            for label, group in _by_label(data.lap_errors).items():
                c = colours.get(label, "#1f77b4")
                measured = [le for le in group if le.measured.size]
                if measured:
                    fig.scatter(_joined([le.theta_deg for le in measured]),
                                _joined([le.measured[:, o] for le in measured]), size=2,
                                color=c, alpha=0.35, legend_label=label, marker=ERROR_MARKER)
                fig.line(_joined([le.grid_deg for le in group]),
                         _joined([le.fitted[:, o] for le in group]), color=c, line_width=2,
                         legend_label=label)
            _legend_outside(fig)
            figs.append(fig)
    if data.corrections:
        from ilctool.report.figures import ZERO_RELATIVE

        first = data.corrections[0]
        peaks = np.max(np.abs(np.stack([cc.values for cc in data.corrections])), axis=(0, 1))
        for j, name in enumerate(first.inputs):
            zero = peaks[j] <= ZERO_RELATIVE * max(float(peaks.max()), 1e-300)
            fig = _figure(f"Correction {name}: none (numerically zero)" if zero
                          else f"Correction {name} flown over one lap",
                          "phase within the lap [deg]", f"{name} [{first.units[j]}]",
                          x_range=x_range)
            for label, group in _by_label(data.corrections).items():
                src = ColumnDataSource({
                    "x": _joined([cc.grid_deg for cc in group]),
                    "y": _joined([np.zeros(cc.grid_deg.size) if zero else cc.values[:, j]
                                  for cc in group])})
                fig.line("x", "y", source=src, color=colours.get(label, "#1f77b4"),
                         line_width=2, legend_label=label)
            lim = data.limits.get(name)
            if lim is not None and not zero:
                if peaks[j] >= 0.2 * lim:  # within reach: drawn (and on the axis)
                    for sign in (1, -1):
                        fig.line([0, 360], [sign * lim, sign * lim], color="red",
                                 line_dash="dashed", line_width=1.5,
                                 legend_label=f"limit ±{lim:g} {first.units[j]}")
                else:  # far outside: the corrections fill the axis, the title says where
                    fig.title.text += f" (limit ±{lim:g} {first.units[j]}, off the axis)"
            _legend_outside(fig)
            figs.append(fig)
    for fig in figs:
        fig.xaxis.ticker = FixedTicker(ticks=[0, 90, 180, 270, 360])
    return figs


def _model(data: ReportData) -> list[Any]:
    from bokeh.models import ColumnDataSource, Range1d, Whisker

    if not data.model_gains:
        return []
    kmax = max(g.k for g in data.model_gains)
    x_range = Range1d(-0.5, kmax + 0.5)
    pairs = list(dict.fromkeys((g.output, g.input) for g in data.model_gains))
    colours = _palette(len(pairs))
    gain = _figure("Model gain per harmonic", "harmonic k",
                   "gain |G(jkω)| [m per unit input]", y_axis_type="log", x_range=x_range)
    phase = _figure("Model phase per harmonic", "harmonic k", "phase [deg]", x_range=x_range)
    width = 0.6 / max(len(pairs), 1)
    for n, pair in enumerate(pairs):
        rows = [g for g in data.model_gains if (g.output, g.input) == pair and g.gain > 0]
        if not rows:
            continue
        x = [g.k + (n - (len(pairs) - 1) / 2) * width for g in rows]
        label = f"{pair[0]} ← {pair[1]}"
        gse = [g.gain_se or 0.0 for g in rows]
        pse = [g.phase_se_deg or 0.0 for g in rows]
        src = ColumnDataSource({"x": x, "g": [g.gain for g in rows],
                                "g_lo": [max(g.gain - s, g.gain * 1e-3) for g, s in
                                         zip(rows, gse, strict=True)],
                                "g_hi": [g.gain + s for g, s in zip(rows, gse, strict=True)],
                                "p": [g.phase_deg for g in rows],
                                "p_lo": [g.phase_deg - s for g, s in zip(rows, pse, strict=True)],
                                "p_hi": [g.phase_deg + s for g, s in zip(rows, pse, strict=True)]})
        mk = MARKERS[n % len(MARKERS)]
        gain.scatter("x", "g", source=src, color=colours[n], size=8, marker=mk,
                     legend_label=label)
        phase.scatter("x", "p", source=src, color=colours[n], size=8, marker=mk,
                      legend_label=label)
        if any(gse):
            gain.add_layout(Whisker(source=src, base="x", lower="g_lo", upper="g_hi",
                                    line_color=colours[n]))
        if any(pse):
            phase.add_layout(Whisker(source=src, base="x", lower="p_lo", upper="p_hi",
                                     line_color=colours[n]))
    for f in (gain, phase):
        from bokeh.models import FixedTicker

        f.xaxis.ticker = FixedTicker(ticks=list(range(kmax + 1)))
        _legend_outside(f)
    return [gain, phase]


def _table_html(head: list[str], rows: list[list[str]]) -> str:
    e = html_lib.escape
    body = "".join("<tr>" + "".join(f"<td>{e(c)}</td>" for c in r) + "</tr>" for r in rows)
    return ("<table class='ilc'><thead><tr>" + "".join(f"<th>{e(h)}</th>" for h in head)
            + f"</tr></thead><tbody>{body}</tbody></table>")


STYLE = ("<style>table.ilc{border-collapse:collapse;font:12px sans-serif;margin:4px 0 12px 0}"
         "table.ilc td,table.ilc th{border:1px solid #ccc;padding:2px 6px;text-align:left}"
         "table.ilc th{background:#eee}h2{font:bold 15px sans-serif;margin:14px 0 4px 0}"
         "td{font-family:monospace}</style>")


def _fmt(v: float | None, digits: int = 4) -> str:
    return "-" if v is None or not np.isfinite(v) else f"{v:.{digits}f}"


def _lists(data: ReportData) -> Any:
    from bokeh.models import Div

    parts = [STYLE]
    if data.entries:
        rows = [[str(e.iteration) if e.iteration is not None else "-", e.label,
                 e.verdict or "-", e.action or "-", _fmt(e.predicted_norm),
                 _fmt(e.measured_norm)] for e in data.entries]
        parts.append("<h2>Monitor verdicts</h2>" + _table_html(
            ["iteration", "flight", "verdict", "action", "predicted ‖e‖ [m]",
             "measured ‖e‖ [m]"], rows))
    parts.append("<h2>Warnings</h2>" + (_table_html(["file", "warning"],
                                                     [list(w) for w in data.warnings])
                                        if data.warnings else "<p>none</p>"))
    parts.append("<h2>Settings</h2>" + _table_html(["setting", "value"],
                                                   [list(s) for s in data.settings]))
    parts.append("<h2>Provenance</h2>" + _table_html(["role", "file", "sha256"],
                                                     [list(p) for p in data.provenance]))
    parts.append("<h2>Versions</h2>" + _table_html(["package", "version"],
                                                   [[k, v] for k, v in data.versions.items()]))
    return Div(text="".join(parts), width=1100)


def _batch(data: ReportData) -> list[Any]:
    from bokeh.layouts import column, row
    from bokeh.models import (
        ColumnDataSource,
        CustomJS,
        DataTable,
        FixedTicker,
        HoverTool,
        HTMLTemplateFormatter,
        NumberFormatter,
        TableColumn,
        TapTool,
    )

    table = data.batch
    if table is None:
        return []
    rows = table.rows
    n = len(rows)
    cols: dict[str, Any] = {
        "log": [Path(str(r.get("log", ""))).name for r in rows],
        "vehicle": [str(r.get("vehicle", "")) for r in rows],
        "status": [str(r.get("status", "")) for r in rows],
        "laps": [r.get("laps", float("nan")) for r in rows],
        "e_norm": [r.get("e_norm", float("nan")) for r in rows],
        "peak_horizontal": [r.get("peak_horizontal", float("nan")) for r in rows],
        "a0_norm": [r.get("a0_norm", float("nan")) for r in rows],
        "fit": [str(r.get("fit_file", "")) for r in rows],
        "message": [str(r.get("message", "")) for r in rows],
        "index": list(range(n)),
    }
    cols["e_plot"] = [v if v == v and v > 0 else float("nan") for v in cols["e_norm"]]
    src = ColumnDataSource(cols)
    num = NumberFormatter(format="0.0000")
    link = HTMLTemplateFormatter(template="<% if (value) { %><a href='<%= value %>'>"
                                          "<%= value %></a><% } %>")
    columns = [TableColumn(field="log", title="log", width=170),
               TableColumn(field="vehicle", title="vehicle", width=70),
               TableColumn(field="status", title="status", width=60),
               TableColumn(field="laps", title="laps", width=45),
               TableColumn(field="e_norm", title="‖e‖ [m]", formatter=num, width=80),
               TableColumn(field="peak_horizontal", title="peak xy [m]", formatter=num,
                           width=80),
               TableColumn(field="a0_norm", title="‖a0‖ [m]", formatter=num, width=80),
               TableColumn(field="fit", title="fit file", formatter=link, width=150),
               TableColumn(field="message", title="message", width=300)]
    dt = DataTable(source=src, columns=columns, sortable=True, selectable=True, width=1100,
                   height=min(600, 30 + 26 * n), index_position=None, reorderable=False)
    fleet = _figure("Error norm per log (select a point or a row)", "log (row of the summary)",
                    "‖e‖ [m]", y_axis_type="log", tools="tap,pan,wheel_zoom,box_zoom,reset")
    r = fleet.scatter("index", "e_plot", source=src, size=7, color="#1f77b4",
                      selection_color="red", nonselection_alpha=0.3)
    fleet.add_tools(HoverTool(renderers=[r], tooltips=[("log", "@log"), ("‖e‖", "@e_norm m"),
                                                       ("status", "@status")]))
    fleet.select(TapTool)
    if n <= 25:
        fleet.xaxis.ticker = FixedTicker(ticks=list(range(n)))
    outs = next((o for o in table.outputs if o), ("u", "v", "w"))
    curves: list[Any] = [c.tolist() if c is not None else [] for c in table.curves]
    # the first fitted log is selected when the page opens (its curve drawn)
    first = next((i for i, c in enumerate(table.curves) if c is not None), None)
    found = table.curves[first] if first is not None else None
    start = found if found is not None else np.zeros((len(table.grid_deg), len(outs)))
    view_src = ColumnDataSource({"x": table.grid_deg.tolist(),
                                 **{o: start[:, j].tolist() for j, o in enumerate(outs)}})
    if first is not None:
        src.selected.indices = [first]
    per_log = _figure("Fitted error over one lap of "
                      + (cols["log"][first] if first is not None else "(no log fitted)"),
                      "phase within the lap [deg]", f"error ({table.frame} frame) [m]")
    for o, c in zip(outs, _palette(len(outs)), strict=False):
        per_log.line("x", o, source=view_src, color=c, line_width=2, legend_label=o)
    _legend_outside(per_log)
    cb = CustomJS(args={"src": src, "view": view_src, "curves": curves, "outs": list(outs),
                        "fig": per_log}, code="""
const sel = src.selected.indices;
if (sel.length == 0) { return; }
const i = sel[0];
const c = curves[i];
const d = Object.assign({}, view.data);
for (let o = 0; o < outs.length; o++) {
  d[outs[o]] = c.length ? c.map(row => row[o]) : d.x.map(() => NaN);
}
view.data = d;
fig.title.text = 'Fitted error over one lap of ' + src.data['log'][i] +
  (c.length ? '' : ' (no fit)');
""")
    src.selected.js_on_change("indices", cb)
    return [dt, row(fleet, per_log)] if n else [column()]


def build_page(data: ReportData) -> Any:
    """The bokeh layout of the page."""
    from bokeh.layouts import column, gridplot
    from bokeh.models import Div

    head = Div(text=f"<h1 style='font:bold 18px sans-serif;margin:4px 0'>"
                    f"{html_lib.escape(data.title)}</h1><p style='font:13px sans-serif'>"
                    f"{html_lib.escape(data.subtitle)}<br>target: "
                    f"{html_lib.escape(str(data.target))}</p>", width=1100)
    blocks: list[Any] = [head]
    if data.kind == "batch":
        blocks += _batch(data)
    for title, figs in (("Convergence", _convergence(data)), ("Path", _paths(data)),
                        ("Error and corrections over one lap", _lap_views(data)),
                        ("Model", _model(data))):
        if figs:
            note = (f"<p style='font:12px sans-serif'>{html_lib.escape(data.model_note)}</p>"
                    if title == "Model" else "")
            blocks.append(Div(text=f"<h2 style='font:bold 15px sans-serif'>{title}</h2>{note}"))
            blocks.append(gridplot(figs, ncols=2, toolbar_location="right"))
    blocks.append(_lists(data))
    return column(*blocks)


def page_html(data: ReportData) -> str:
    """The page as a string: BokehJS inlined (no network at view time)."""
    from bokeh.embed import file_html
    from bokeh.resources import INLINE

    return file_html(build_page(data), INLINE, title=f"ilctool report: {data.title}")


def write_page(data: ReportData, output: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write the page atomically (no-clobber unless ``force``)."""
    return atomic_write_bytes(output, page_html(data).encode("utf-8"), force=force)
