"""One gatherer per kind of report target; :func:`gather` picks one (the targets are listed in
:mod:`ilctool.report.data`).

Each returns a :class:`~ilctool.report.data.ReportData` with its entries (fits, as recorded),
the noise floor if the target has one, the per-view arrays, the settings, the warnings of every
file and the provenance (every file read, with its sha256).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ilctool.core.paths.nominal import NominalPath
from ilctool.core.paths.periodic import align_phase
from ilctool.errors import FileFormatError, IlcError
from ilctool.io.files import read_corrections, read_fit
from ilctool.io.safe_load import load_json
from ilctool.report.batch_data import read_batch
from ilctool.report.data import (
    MAX_ERROR_POINTS_PER_VIEW,
    QUAD_OFFSET_LIMIT_M,
    FitEntry,
    LapError,
    PathTrace,
    ReportData,
    convergence_series,
    corrections_curve,
    decimate,
    fitted_series,
    lap_error_fitted_only,
    log_warning,
    model_gains,
    phase_grid,
    points_per_flight,
    read_positions,
    sha256_of,
    traces_of,
    versions,
)
from ilctool.report.history import IterationRow, RunHistory, fit_log_path, load_run
from ilctool.workflows.setpoint_learning import error_fit, read_flight

if TYPE_CHECKING:
    from ilctool.io.topics import TopicMap
    from ilctool.report.history import RunHistory

__all__ = ["add_views", "entries_of_run", "from_run", "gather", "gather_batch", "gather_fit_file",
           "gather_fits", "gather_learn", "gather_quad", "is_quad_run", "title_of"]


def gather(target: str | os.PathLike[str], *, topic_map: TopicMap | None = None) -> ReportData:
    """Everything a report of ``target`` shows (module docstring lists the targets).

    Raises
    ------
    FileFormatError
        ``target`` is none of the kinds of report target (the message lists them).
    """
    p = Path(target)
    if not p.exists():
        raise FileFormatError(f"{p}: no such file or directory")
    if p.is_file():
        if p.name in ("summary.csv", "summary.parquet"):
            data = gather_batch(p.parent)
        else:
            data = gather_fit_file(p, topic_map)
    elif (p / "history.json").exists():
        data = gather_learn(p, topic_map)
    elif (p / "summary.csv").exists():
        data = gather_batch(p)
    elif is_quad_run(p):
        data = gather_quad(p)
    else:
        data = gather_fits(p, topic_map)
    data.versions = versions()
    return data


def from_run(run: RunHistory) -> ReportData:
    """A report of a :class:`~ilctool.report.history.RunHistory` (rows already read): its
    convergence and settings, without reading logs (the notebook's and tests' entry)."""
    entries, floor = entries_of_run(run)
    title, subtitle, settings = title_of(run)
    data = ReportData(kind="learn" if run.document is not None else "fits",
                      target=run.directory, title=title, subtitle=subtitle, entries=entries,
                      floor=floor, settings=settings)
    data.series = convergence_series(entries, floor)
    if any(e.iteration is None for e in entries):
        data.iteration_axis = "fit (file-name order; no iteration recorded)"
    return data


def _dict(value: Any) -> dict[str, Any]:
    """``value`` if it is a mapping read from a file, else an empty one."""
    return value if isinstance(value, dict) else {}


def _fmt(value: Any) -> str:
    return f"{value:g}" if isinstance(value, (int, float)) and not isinstance(value, bool) \
        else str(value)


def entries_of_run(run: RunHistory) -> tuple[list[FitEntry], FitEntry | None]:
    """The rows of a run as entries (iterations as recorded, None where not)."""
    def entry(row: Any) -> FitEntry:
        label = (f"iteration {row.iteration}" if row.iteration is not None
                 else row.fit_path.stem)
        return FitEntry(row.iteration, label, row.fit, row.fit_path, row.log_path,
                        row.corrections_path, row.verdict, row.action)

    entries = [entry(r) for r in run.rows]
    floor = None
    if run.noise_floor is not None:
        floor = FitEntry(None, "noise floor", run.noise_floor.fit, run.noise_floor.fit_path,
                         run.noise_floor.log_path, run.noise_floor.corrections_path)
    return entries, floor


def _corrections_settings(paths: list[Path]) -> list[dict[str, str]]:
    """Method, gamma, law and bounds of each corrections file."""
    out = []
    for path in paths:
        try:
            doc = load_json(path)
        except FileFormatError:
            continue
        if not isinstance(doc, dict):
            continue
        cons = _dict(doc.get("constraints"))
        bounds = _dict(cons.get("bounds"))
        out.append({"file": path.name, "method": _fmt(doc.get("method", "?")),
                    "gamma": _fmt(doc.get("gamma", "?")), "law": _fmt(cons.get("law", "fixed")),
                    "bounds": ", ".join(f"{k}={_fmt(v)}" for k, v in sorted(bounds.items()))
                    or "none"})
    return out


def title_of(run: RunHistory) -> tuple[str, str, list[tuple[str, str]]]:
    """Title (what was learned), one settings line, and the settings as (name, value) rows."""
    fits = [r.fit for r in run.rows]
    outputs = ", ".join(fits[0].outputs) if fits else "?"
    frame = fits[0].frame or "rotating" if fits else "?"
    order = max((f.order for f in fits), default=0)
    its = [r.iteration for r in run.rows if r.iteration is not None]
    span = (f"iterations {min(its)}-{max(its)}" if len(set(its)) > 1
            else f"iteration {its[0]}" if its else f"{len(fits)} fit(s), iterations not recorded")
    counts = {its.count(i) for i in set(its)}
    if its and counts != {1}:
        span += (f", {counts.pop()} flights each" if len(counts) == 1
                 else f", {min(counts)}-{max(counts)} flights each")
    if run.document is not None:
        st = run.document.get("settings", {})
        law = st.get("law", "fixed")
        bounds = (st.get("method_options") or {}).get("bounds") or {}
        settings = [("method", _fmt(st.get("method", "?"))), ("gamma", _fmt(st.get("gamma", "?"))),
                    ("law", _fmt(law)),
                    ("bounds", ", ".join(f"{k}={_fmt(v)}" for k, v in sorted(bounds.items()))
                     or "none"), ("order", _fmt(st.get("order", order)))]
        settings += [(k, _fmt(v)) for k, v in sorted(st.items())
                     if k not in ("method", "gamma", "law", "method_options", "order")
                     and v is not None and not isinstance(v, dict)]
        limits = st.get("hard_limits") or {}
        if limits:
            settings.append(("hard limits", ", ".join(f"{k}={_fmt(v)}"
                                                      for k, v in sorted(limits.items()))))
        line = (f"method {_fmt(st.get('method', '?'))}, gamma {_fmt(st.get('gamma', '?'))}"
                + (f" ({law})" if law != "fixed" else "")
                + f", bounds {dict(settings)['bounds']}, order {_fmt(st.get('order', order))}"
                + (f", scenario {st['scenario']}" if "scenario" in st else ""))
        title = (f"Learned corrections on the rig: error ({outputs}, {frame} frame) over "
                 f"{span}")
        return title, line, settings
    related = _related_corrections(run)
    per_file = _corrections_settings(related)
    kinds = {(d["method"], d["gamma"], d["law"], d["bounds"]) for d in per_file}
    if not per_file:
        line = "settings not recorded (no corrections files belong to these fits)"
        settings = [("settings", "not recorded")]
    elif len(kinds) == 1:
        d = per_file[0]
        line = (f"method {d['method']}, gamma {d['gamma']}"
                + (f" ({d['law']})" if d["law"] != "fixed" else "") + f", bounds {d['bounds']}")
        settings = [(k, d[k]) for k in ("method", "gamma", "law", "bounds")]
    else:
        line = "settings differ between the corrections files (see Settings)"
        settings = [(d["file"], f"method {d['method']}, gamma {d['gamma']} ({d['law']}), "
                     f"bounds {d['bounds']}") for d in per_file]
    title = f"Error of {len(fits)} fit(s) ({outputs}, {frame} frame, order {order}), {span}"
    return title, line, settings


def _related_corrections(run: RunHistory) -> list[Path]:
    """Corrections files beside the fits that belong to them: flown in one of their iterations
    (the row's corrections) or learned from one of them (``provenance.fit`` names a fit or its
    log). Others in the folder (another run's) are not this run's settings."""
    names = {r.fit_path.name for r in run.rows}
    names |= {str(r.fit.source.get("file")) for r in run.rows if r.fit.source.get("file")}
    shas = {str(r.fit.source.get("sha256")) for r in run.rows if r.fit.source.get("sha256")}
    found = {r.corrections_path for r in run.rows if r.corrections_path is not None}
    for path in sorted(run.directory.glob("*.json")):
        try:
            doc = load_json(path)
        except FileFormatError:
            continue
        if not (isinstance(doc, dict) and doc.get("format") == "ilctool.corrections/1"):
            continue
        fit = _dict(_dict(doc.get("provenance")).get("fit"))
        if str(fit.get("file")) in names or str(fit.get("sha256")) in shas:
            found.add(path)
    return sorted(found)


def _flown_corrections(run: RunHistory) -> dict[int, Path]:
    """For a folder of fits: the corrections file of each iteration (``iteration`` i is flown in
    iteration i), among those belonging to the fits."""
    out: dict[int, Path] = {}
    for path in _related_corrections(run):
        try:
            doc = load_json(path)
        except FileFormatError:
            continue
        it = doc.get("iteration") if isinstance(doc, dict) else None
        if isinstance(it, int) and it not in out:
            out[it] = path
    return out


def add_views(data: ReportData, topic_map: TopicMap | None) -> None:
    """Paths and errors over a lap of every entry whose log can be read; a warning for each
    that cannot (named), the fitted error alone then."""
    for entry in data.entries:
        if entry.log_path is None:
            name = entry.fit.source.get("file")
            log_warning(data, entry.fit_path or entry.label,
                        f"log {name!r} not found beside the fit: no path drawn" if name
                        else "the fit names no log: no path drawn")
            data.lap_errors.append(lap_error_fitted_only(entry))
            continue
        try:
            t, ref, meas = read_positions(entry.fit, entry.log_path, topic_map)
        except IlcError as err:
            hint = ("" if topic_map is not None else
                    " (a table log needs the fit's topic map: ilctool report --topics MAP.toml)")
            log_warning(data, entry.log_path, f"not read for the path views: {err}{hint}")
            data.lap_errors.append(lap_error_fitted_only(entry))
            continue
        path, lap = traces_of(entry, t, ref, meas, len(data.entries))
        data.paths.append(path)
        data.lap_errors.append(lap)


def _file_warnings(data: ReportData, paths: list[Path]) -> None:
    """The ``warnings`` list each file records."""
    for path in paths:
        if path.suffix != ".json" or not path.is_file():
            continue
        try:
            doc = load_json(path)
        except FileFormatError:
            continue
        if isinstance(doc, dict) and isinstance(doc.get("warnings"), list):
            for w in doc["warnings"]:
                log_warning(data, path.name, str(w))


def _provenance(data: ReportData, files: list[tuple[str, Path]]) -> None:
    seen = set()
    for role, path in files:
        if path in seen:
            continue
        seen.add(path)
        data.provenance.append((role, str(path), sha256_of(path)))


def _finish(data: ReportData, run: RunHistory | None, model: Path | None,
            topic_map: TopicMap | None, *, read_logs: bool = True) -> ReportData:
    data.series = convergence_series(data.entries, data.floor)
    if any(e.iteration is None for e in data.entries):
        data.iteration_axis = "fit (file-name order; no iteration recorded)"
    if read_logs:
        add_views(data, topic_map)
    for e in data.entries:
        if e.corrections_path is not None and e.iteration is not None:
            try:
                data.corrections.append(corrections_curve(e.corrections_path, e.label))
            except IlcError as err:
                log_warning(data, e.corrections_path, str(err))
    order = max((e.fit.order for e in data.entries), default=1)
    if model is not None and model.exists():
        try:
            data.model_gains, data.model_note = model_gains(model, order)
        except IlcError as err:
            log_warning(data, model, f"model not drawn: {err}")
    else:
        data.model_note = "no model file with these fits"
    files: list[tuple[str, Path]] = []
    for e in [*data.entries, *([data.floor] if data.floor else [])]:
        if e.fit_path is not None:
            files.append(("fit", e.fit_path))
        if e.log_path is not None:
            files.append(("log", e.log_path))
        if e.corrections_path is not None:
            files.append(("corrections", e.corrections_path))
    if model is not None and model.exists():
        files.append(("model", model))
    if run is not None and (run.directory / "history.json").exists():
        files.insert(0, ("history", run.directory / "history.json"))
    _provenance(data, files)
    _file_warnings(data, [p for _, p in files])
    return data


def gather_learn(directory: Path, topic_map: TopicMap | None) -> ReportData:
    """A directory of ``ilctool learn`` (rig): ``history.json`` and its files."""
    run = load_run(directory)
    entries, floor = entries_of_run(run)
    doc = run.document or {}
    for i, item in enumerate(doc.get("iterations", [])):
        if i < len(entries):
            entries[i] = FitEntry(**{**entries[i].__dict__,
                                     "predicted_norm": item.get("predicted_norm"),
                                     "measured_norm": item.get("measured_norm")})
    title, subtitle, settings = title_of(run)
    data = ReportData("learn", directory, title, subtitle, entries=entries, floor=floor,
                      settings=settings)
    limits = (doc.get("settings") or {}).get("hard_limits") or {}
    data.limits = {str(k): float(v) for k, v in limits.items()}
    model = directory / str(doc.get("model", "model.json"))
    return _finish(data, run, model, topic_map)


def gather_fits(directory: Path, topic_map: TopicMap | None) -> ReportData:
    """A directory of fit files (and the corrections that belong to them)."""
    run = load_run(directory)
    flown = _flown_corrections(run)
    rows = tuple(r if r.iteration is None or r.iteration not in flown
                 else type(r)(**{**r.__dict__, "corrections_path": flown[r.iteration]})
                 for r in run.rows)
    run = RunHistory(run.directory, rows, run.noise_floor, run.document)
    entries, floor = entries_of_run(run)
    title, subtitle, settings = title_of(run)
    data = ReportData("fits", directory, title, subtitle, entries=entries, floor=floor,
                      settings=settings)
    model = directory / "model.json"
    return _finish(data, run, model if model.exists() else None, topic_map)


def gather_fit_file(path: Path, topic_map: TopicMap | None) -> ReportData:
    """One fit file (its log beside it or where it names it)."""
    head = load_json(path)
    if not (isinstance(head, dict) and head.get("format") == "ilctool.fit/1"):
        raise FileFormatError(f"{path}: not a fit file (ilctool.fit/1), a summary.csv, or a "
                              "directory of learn, batch or fit files")
    fit = read_fit(path)
    it = fit.source.get("iteration")
    row = IterationRow(it if isinstance(it, int) else None, path, fit,
                       log_path=fit_log_path(path.parent, fit))
    run = RunHistory(path.parent, (row,), None, None)
    entries, _ = entries_of_run(run)
    title, subtitle, settings = title_of(run)
    data = ReportData("fit", path, f"Error of {path.name} ({', '.join(fit.outputs)}, "
                      f"{fit.frame or 'rotating'} frame, order {fit.order})", subtitle,
                      entries=entries, settings=settings)
    model = path.parent / "model.json"
    return _finish(data, run, model if model.exists() else None, topic_map)


# ------------------------------------------------------------------------------------- quad
_FLIGHT = re.compile(r"^flight(\d+)\.mcap$")


def is_quad_run(directory: Path) -> bool:
    """Whether ``directory`` is an ``ilctool learn --vehicle quad`` run (``flight0.mcap``,
    ``corr1.json``, ``model.json``; :mod:`ilctool.workflows.learn_quad`)."""
    return all((directory / n).exists() for n in ("flight0.mcap", "model.json", "corr1.json"))


def _quad_fit(log: Path, corr: Path | None, nominal: Any, order: int) -> Any:
    flight = read_flight(log, settle=1)
    flown = None
    if corr is not None:
        c = read_corrections(corr)
        flown = nominal.shaped(c.r0, c.r, c.s)
    return flight, error_fit(flight, nominal, order, flown=flown)


def _quad_views(data: ReportData, entry: FitEntry, flight: Any, nominal: Any,
                flown_nominal: Any, flights: int) -> None:
    """Path and error views of a quad flight: the error against the nominal path at the phase
    the fit used (the flight's phase aligned to the path it flew)."""
    import numpy as np

    path = align_phase(flight.path, flown_nominal.evaluate) if flown_nominal is not None \
        else flight.path
    lap = path.lap_of(flight.t_meas)
    sel = np.isin(lap, list(entry.fit.circles))
    t = flight.t_meas[sel]
    theta = path.phase(t)
    ref = nominal.evaluate(theta)
    meas = flight.measured[sel]
    err = meas - ref
    idx = decimate(t.size, points_per_flight(flights))
    deg = np.degrees(np.mod(theta, 2 * np.pi))
    data.paths.append(PathTrace(entry.label, entry.iteration, meas[idx], ref[idx], deg[idx],
                                lap[sel][idx], np.linalg.norm(err[idx], axis=1)))
    grid = phase_grid()
    ie = decimate(t.size, points_per_flight(flights, MAX_ERROR_POINTS_PER_VIEW))
    data.lap_errors.append(LapError(entry.label, entry.iteration, "inertial",
                                    tuple(entry.fit.outputs), deg[ie], err[ie], lap[sel][ie],
                                    np.degrees(grid), fitted_series(entry.fit, grid)))


def gather_quad(directory: Path) -> ReportData:
    """A directory of ``ilctool learn --vehicle quad``: each flight's error against the nominal
    path fitted as the loop fitted it, the corrections flown, the model, the noise floor."""
    flights = sorted((int(m.group(1)), directory / m.group(0))
                     for m in (_FLIGHT.match(p.name) for p in directory.iterdir()) if m)
    corr_of = {i: directory / f"corr{i}.json" for i, _ in flights
               if (directory / f"corr{i}.json").exists()}
    first = read_corrections(directory / "corr1.json")
    if not first.nominal:
        raise FileFormatError(f"{directory / 'corr1.json'}: holds no nominal path")
    nominal = NominalPath.from_dict(first.nominal)
    order = int(first.order)
    data = ReportData("learn-quad", directory, "", "")
    entries: list[FitEntry] = []
    for i, log in flights:
        corr = corr_of.get(i) if i > 0 else None
        try:
            flight, fit = _quad_fit(log, corr, nominal, order)
        except IlcError as err:
            log_warning(data, log, f"not fitted: {err}")
            continue
        nxt = corr_of.get(i + 1)
        verdict = action = None
        pred = meas_norm = None
        if nxt is not None:
            mon = (load_json(nxt) or {}).get("monitor") or {}
            verdict, action = mon.get("verdict"), mon.get("action")
            pred, meas_norm = mon.get("predicted_norm"), mon.get("measured_norm")
        entry = FitEntry(i, f"iteration {i}", fit, None, log, corr, verdict, action, pred,
                         meas_norm)
        entries.append(entry)
        flown = None
        if corr is not None:
            c = read_corrections(corr)
            flown = nominal.shaped(c.r0, c.r, c.s)
        _quad_views(data, entry, flight, nominal, flown, len(flights))
    data.entries = entries
    floor_dir = directory / "noise_floor"
    clean = sorted(floor_dir.glob("clean/corr*.json"),
                   key=lambda p: int(re.sub(r"\D", "", p.stem) or 0))
    if (floor_dir / "floor.mcap").exists() and clean:
        try:
            _, ffit = _quad_fit(floor_dir / "floor.mcap", clean[-1], nominal, order)
            data.floor = FitEntry(None, "noise floor", ffit, None, floor_dir / "floor.mcap",
                                  clean[-1])
        except IlcError as err:
            log_warning(data, floor_dir / "floor.mcap", f"noise floor not fitted: {err}")
    limits = first.constraints.get("limits") if isinstance(first.constraints, dict) else None
    data.limits = ({str(k): float(v) for k, v in limits.items()} if isinstance(limits, dict)
                   else {n: QUAD_OFFSET_LIMIT_M for n in first.inputs})
    its = [e.iteration for e in entries if e.iteration is not None]
    data.title = (f"Learned setpoint offsets on the quad: error (x, y, z, inertial frame) "
                  f"against the nominal path over iterations {min(its)}-{max(its)}"
                  if its else "Learned setpoint offsets on the quad: no flight fitted")
    data.subtitle = (f"method {first.method}, gamma {first.gamma:g}"
                     f" ({first.constraints.get('law', 'fixed')}), order {order}, "
                     f"period {nominal.period_s:.3f} s")
    data.settings = [("method", str(first.method)), ("gamma", f"{first.gamma:g}"),
                     ("law", str(first.constraints.get("law", "fixed"))), ("order", str(order)),
                     ("period", f"{nominal.period_s:.4f} s"),
                     ("offset limits", ", ".join(f"{k}={v:g} m" for k, v in data.limits.items())),
                     ("settle", "1 lap per flight (as the loop measured)")]
    data = _finish(data, None, directory / "model.json", None, read_logs=False)
    return data


def gather_batch(directory: Path) -> ReportData:
    """A ``batch`` output directory: the fleet table (:mod:`ilctool.report.batch_data`)."""
    table = read_batch(directory)
    data = ReportData("batch", directory,
                      f"Batch of {len(table.rows)} logs: {table.n_ok} fitted, "
                      f"{len(table.rows) - table.n_ok} with errors",
                      f"one row per log of {directory / 'summary.csv'}")
    data.batch = table
    for row in table.rows:
        if row["status"] != "ok" and row.get("message"):
            log_warning(data, row["log"], str(row["message"]))
    summary = directory / "summary.csv"
    data.provenance.append(("summary", str(summary), sha256_of(summary)))
    data.provenance += [("fit", str(p), sha256_of(p)) for p in table.fit_files]
    data.settings = [("logs", str(len(table.rows))), ("fitted", str(table.n_ok))]
    return data
