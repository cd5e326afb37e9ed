"""Collect the iterations of a learning run from a directory: numbers, no plotting.

A directory written by ``ilctool learn`` has ``history.json`` (schema ``history``) listing each
iteration's log, fit and corrections. Any other directory of fit files works too: the fits are
ordered by the iteration recorded in their source, then by file name; each keeps the iteration it
records (several fits of one iteration stay at that iteration; a fit that records none has
``iteration`` None and comes last), each with the log named in its ``source.file`` if it is
found (beside the fits or relative to the working directory).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ilctool.core.types import FourierFit
from ilctool.errors import FileFormatError
from ilctool.io.files import load_document, read_fit
from ilctool.io.safe_load import load_json

__all__ = ["IterationRow", "RunHistory", "fit_log_path", "format_table",
           "load_run", "settings_text"]


@dataclass(frozen=True)
class IterationRow:
    """One iteration: its fit and the files around it."""

    iteration: int | None
    fit_path: Path
    fit: FourierFit
    log_path: Path | None = None
    corrections_path: Path | None = None
    verdict: str | None = None
    action: str | None = None

    @property
    def norms(self) -> dict[str, Any]:
        return self.fit.coefficient_norms()

    def peak_of(self, output: str) -> float | None:
        if self.fit.peak is None or output not in self.fit.outputs:
            return None
        return float(self.fit.peak[self.fit.outputs.index(output)])


@dataclass(frozen=True)
class RunHistory:
    """The iterations of a run plus, if measured, the noise floor."""

    directory: Path
    rows: tuple[IterationRow, ...]
    noise_floor: IterationRow | None
    document: dict[str, Any] | None


def _row(directory: Path, entry: dict[str, Any], default_iter: int) -> IterationRow:
    fit_path = directory / entry["fit"]
    return IterationRow(
        iteration=int(entry.get("iteration", default_iter)), fit_path=fit_path,
        fit=read_fit(fit_path),
        log_path=directory / entry["log"] if entry.get("log") else None,
        corrections_path=(directory / entry["corrections_flown"]
                          if entry.get("corrections_flown") else None),
        verdict=entry.get("verdict"), action=entry.get("action"),
    )


def load_run(directory: str | os.PathLike[str]) -> RunHistory:
    """Read ``history.json`` if present, else every fit file in ``directory``.

    Raises
    ------
    FileFormatError
        The directory does not exist or holds no fit file.
    """
    d = Path(directory)
    if not d.is_dir():
        raise FileFormatError(f"{d}: not a directory")
    hist = d / "history.json"
    if hist.exists():
        doc = load_document(hist, "history")
        rows = tuple(_row(d, e, i) for i, e in enumerate(doc["iterations"]))
        floor = _row(d, doc["noise_floor"], -1) if doc.get("noise_floor") else None
        return RunHistory(directory=d, rows=rows, noise_floor=floor, document=doc)
    fits: list[tuple[int | None, Path, FourierFit]] = []
    for path in sorted(d.glob("*.json")):
        try:
            head = load_json(path)
        except FileFormatError:
            continue
        if isinstance(head, dict) and head.get("format") == "ilctool.fit/1":
            fit = read_fit(path)
            it = fit.source.get("iteration")
            fits.append((it if isinstance(it, int) else None, path, fit))
    if not fits:
        raise FileFormatError(f"{d}: no history.json and no fit files to report on (a report "
                              "takes a learn directory, a directory of fit files, one fit file "
                              "or a batch output directory)")
    fits.sort(key=lambda item: (item[0] is None, item[0] or 0, item[1].name))
    rows = tuple(IterationRow(iteration=i, fit_path=p, fit=f, log_path=fit_log_path(d, f))
                 for i, p, f in fits)
    return RunHistory(directory=d, rows=rows, noise_floor=None, document=None)


def fit_log_path(directory: Path, fit: FourierFit) -> Path | None:
    """The log a fit was made from (``source.file``), if it can be found.

    ``source.file`` (the log's name as ``ilctool fit`` records it) is tried relative to
    ``directory`` (the folder of the fits) first, then as it is (absolute, or relative to the
    working directory), then by its name alone in ``directory``. None if none exists.
    """
    name = fit.source.get("file")
    if not isinstance(name, str) or not name:
        return None
    given = Path(name)
    candidates = [given] if given.is_absolute() else [directory / given, given]
    candidates.append(directory / given.name)
    for path in candidates:
        if path.exists():
            return path
    return None


def settings_text(run: RunHistory) -> str:
    """The learning settings of a run in one line: method, gamma (and law), bounds, order.

    From ``history.json`` when there is one; for a folder of fits, from the corrections files
    beside them (``method``, ``gamma``, ``constraints.bounds``), else "settings not recorded".
    """
    parts: list[str] = []
    if run.document is not None:
        st = run.document.get("settings", {})
        parts.append(f"method {st.get('method', '?')}")
        law = st.get("law")
        gamma = st.get("gamma")
        g = f"{gamma:g}" if isinstance(gamma, (int, float)) else str(gamma)
        parts.append(f"gamma {g}" + (f" ({law})" if law and law != "fixed" else ""))
        bounds = (st.get("method_options") or {}).get("bounds") or {}
        parts.append("bounds " + (", ".join(f"{k}={v:g}" for k, v in sorted(bounds.items()))
                                  if bounds else "none"))
        if "order" in st:
            parts.append(f"order {st['order']}")
        if "scenario" in st:
            parts.append(f"scenario {st['scenario']}")
        return ", ".join(parts)
    methods: set[str] = set()
    gammas: set[float] = set()
    bounds_seen: dict[str, float] = {}
    for path in sorted(run.directory.glob("*.json")):
        try:
            doc = load_json(path)
        except FileFormatError:
            continue
        if not (isinstance(doc, dict) and doc.get("format") == "ilctool.corrections/1"):
            continue
        if isinstance(doc.get("method"), str):
            methods.add(doc["method"])
        if isinstance(doc.get("gamma"), (int, float)):
            gammas.add(float(doc["gamma"]))
        cons = doc.get("constraints")
        if isinstance(cons, dict) and isinstance(cons.get("bounds"), dict):
            bounds_seen.update({str(k): float(v) for k, v in cons["bounds"].items()
                                if isinstance(v, (int, float))})
    if not methods and not gammas:
        return "settings not recorded (a folder of fits without corrections files)"
    parts.append("method " + "/".join(sorted(methods)) if methods else "method ?")
    parts.append("gamma " + "/".join(f"{g:g}" for g in sorted(gammas)) if gammas else "gamma ?")
    parts.append("bounds " + (", ".join(f"{k}={v:g}" for k, v in sorted(bounds_seen.items()))
                              if bounds_seen else "none"))
    return ", ".join(parts)


def format_table(run: RunHistory) -> str:
    """The numbers behind Fig. 4, one line per iteration (and the noise floor)."""
    N = max(r.fit.order for r in run.rows)
    head = f"{'iter':>5}  {'|a0|':>8}" + "".join(f"  {f'|a{k}|':>8}  {f'|b{k}|':>8}"
                                                  for k in range(1, N + 1))
    head += f"  {'peak xy':>8}  {'peak z':>8}"
    lines = [head + "   [m]"]

    def line(label: str, row: IterationRow) -> str:
        n = row.norms
        text = f"{label:>5}  {n['a0']:>8.4f}"
        for k in range(N):
            if k < len(n["a"]):
                text += f"  {n['a'][k]:>8.4f}  {n['b'][k]:>8.4f}"
            else:
                text += f"  {'-':>8}  {'-':>8}"
        ph = row.fit.peak_horizontal
        pz = row.peak_of("w" if "w" in row.fit.outputs else "z")
        text += f"  {ph:>8.4f}" if ph is not None else f"  {'-':>8}"
        text += f"  {pz:>8.4f}" if pz is not None else f"  {'-':>8}"
        if row.verdict == "diverged" or row.action == "rollback":
            # the monitor: the error grew against the prediction
            text += f"  {(row.verdict or '').upper()} {row.action or ''}".rstrip()
        return text

    for row in run.rows:
        lines.append(line(str(row.iteration) if row.iteration is not None else "-", row))
    if run.noise_floor is not None:
        lines.append(line("floor", run.noise_floor))
    return "\n".join(lines)
