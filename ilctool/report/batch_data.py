"""The fleet view of a ``batch`` output directory: its ``summary.csv`` as rows, and per log the
fitted error over one lap and the harmonic amplitudes of its fit file (for the per-log view).

The summary is the batch's contract (:func:`ilctool.workflows.batch.write_summary`): one row per
log (and vehicle), columns ``log, vehicle, topic, output, status, message, laps, omega,
a0_norm, a1_norm, b1_norm, e_norm, peak_horizontal, peak_w, sha256, seconds``. It is read with
the standard library, bounded: at most :data:`MAX_ROWS` rows and :data:`MAX_SUMMARY_BYTES`.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.errors import FileFormatError, IlcError
from ilctool.io.files import read_fit

__all__ = ["BatchTable", "LOG_GRID_POINTS", "MAX_ROWS", "MAX_SUMMARY_BYTES", "read_batch"]

#: Rows of a summary read at most.
MAX_ROWS = 100_000
#: Largest summary.csv read, bytes.
MAX_SUMMARY_BYTES = 256 << 20
#: Phases of each log's fitted error over a lap in the per-log view.
LOG_GRID_POINTS = 73

NUMERIC = ("laps", "omega", "a0_norm", "a1_norm", "b1_norm", "e_norm", "peak_horizontal",
           "peak_w", "seconds")


@dataclass
class BatchTable:
    """The rows of a summary (strings and floats; NaN where empty) and, per row, the fitted
    error over a lap (``curves[i]``: (LOG_GRID_POINTS, p) m, or None) with its outputs."""

    columns: list[str]
    rows: list[dict[str, Any]]
    curves: list[np.ndarray | None] = field(default_factory=list)
    outputs: list[tuple[str, ...]] = field(default_factory=list)
    grid_deg: np.ndarray = field(default_factory=lambda: np.zeros(0))
    frame: str = "rotating"
    fit_files: list[Path] = field(default_factory=list)

    @property
    def n_ok(self) -> int:
        return sum(1 for r in self.rows if r.get("status") == "ok")


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return float("nan")


def read_batch(directory: Path) -> BatchTable:
    """The summary of a batch directory and each ok row's fit (``output`` beside the summary).

    Raises
    ------
    FileFormatError
        No summary.csv, too large, too many rows, or not the batch's columns.
    """
    path = directory / "summary.csv"
    if not path.is_file():
        raise FileFormatError(f"{directory}: no summary.csv (not a batch output directory)")
    size = path.stat().st_size
    if size > MAX_SUMMARY_BYTES:
        raise FileFormatError(f"{path}: {size} bytes, more than {MAX_SUMMARY_BYTES} read")
    text = path.read_text(encoding="utf-8", errors="replace")
    reader = csv.DictReader(io.StringIO(text))
    columns = list(reader.fieldnames or [])
    missing = [c for c in ("log", "status", "output") if c not in columns]
    if missing:
        raise FileFormatError(f"{path}: not a batch summary (no column {', '.join(missing)})")
    rows: list[dict[str, Any]] = []
    for n, raw in enumerate(reader):
        if n >= MAX_ROWS:
            raise FileFormatError(f"{path}: more than {MAX_ROWS} rows")
        rows.append({k: (_number(v or "") if k in NUMERIC else (v or ""))
                     for k, v in raw.items() if k is not None})
    grid = np.linspace(0.0, 2 * np.pi, LOG_GRID_POINTS)
    table = BatchTable(columns, rows, grid_deg=np.degrees(grid))
    for row in rows:
        curve: np.ndarray | None = None
        outs: tuple[str, ...] = ()
        fit_path = directory / str(row.get("output", ""))
        if row.get("status") == "ok" and fit_path.is_file() and fit_path.suffix == ".json":
            try:
                fit = read_fit(fit_path)
                phase = grid if float(fit.omega) >= 0 else -grid
                curve = fit.evaluate(phase)
                outs = tuple(fit.outputs)
                row["fit_file"] = fit_path.name
                table.frame = fit.frame or "rotating"
                table.fit_files.append(fit_path)
            except IlcError as err:
                row["message"] = f"{row.get('message') or ''} fit not read: {err}".strip()
        table.curves.append(curve)
        table.outputs.append(outs)
    return table
