"""The task of a batch: one log's outputs written and its summary rows returned.

:func:`process_log` is what every Dask worker runs (see :mod:`ilctool.workflows.batch` for the
batch, the outputs, resuming and vehicles); it gets paths and :class:`BatchSettings` and
returns :class:`BatchRow` values, all small and picklable.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.learning.monitor import DEFAULT_ALPHA
from ilctool.core.learning.supervised import LawSettings
from ilctool.errors import IlcError, MismatchError, OutputError, TopicError
from ilctool.io.files import dumps, fit_to_dict, read_model, sha256_file, write_fit
from ilctool.io.inputs import input_scope
from ilctool.io.numbers import FP_WARNINGS, numeric_failure
from ilctool.io.outputs import atomic_write_text, resumable
from ilctool.io.readers import open_log
from ilctool.io.topics import TopicMap
from ilctool.io.vehicles import discover_vehicles
from ilctool.threads import ALLOCATOR_VARIABLES
from ilctool.workflows.fit import describe_log, fit_log
from ilctool.workflows.setpoint_model import is_setpoint_model
from ilctool.workflows.update import UpdateRequest, update_files

__all__ = ["ARROW_MODULES", "BATCH_KINDS", "SUMMARY_COLUMNS", "TASK_MODULES", "BatchRow",
           "BatchSettings",
           "error_message", "import_task_modules", "process_log", "process_logs", "safe_name"]

log = logging.getLogger(__name__)

BATCH_KINDS = ("fit", "update", "inspect")
#: File stem of the summary tables.
_UNSAFE = re.compile(r"[^A-Za-z0-9_.+-]")
#: Positions among the outputs (of any frame: rotating, inertial, path): the error norms of
#: the summary are taken over these.
_POSITIONS = ("u", "v", "w", "x", "y", "z", "along", "cross", "normal")
#: The vertical error of each frame (the summary's ``peak_w``).
_VERTICAL = ("w", "z", "normal")
_MAX_MESSAGE = 400


@dataclass(frozen=True)
class BatchSettings:
    """What to do to every log (the options of ``ilctool fit`` / ``update`` / ``inspect``).

    Attributes
    ----------
    kind : {"fit", "update", "inspect"}
    order, circles, settle, settle_time, window, iteration, max_gap_s, stamp, fmt,
    min_radius_m, pendulum_length_m, outputs
        As :func:`ilctool.workflows.fit.fit_log` (``outputs``: ``fit`` only; ``update`` fits
        the model's outputs).
    topic_map : TopicMap, optional
        One topic map for every log (then logs are never split into vehicles).
    vehicles : "auto", tuple of str or None
        Vehicles per log (module docstring).
    model : str, optional
        ``update``: the model file.
    previous : str, optional
        ``update``: directory of the previous corrections, ``NAME.corrections.json`` per log.
    path_kind, frame
        The path (``auto``: a circle when the reference is one, else periodic) and the error
        frame (``None``: the path's own), as ``ilctool fit --path --frame``.
    prior : str, optional
        ``update``: corrections a log flew when it has none of its own in ``previous`` (a
        new vehicle of a fleet flying the fleet prior, ``ilctool transfer --fleet``).
    gamma, rcond, method, law, process_noise, alpha, on_divergence
        ``update``: the learning law and its monitor (``ilctool update``).
    force : bool
        Redo and overwrite outputs even when up to date.
    check_iteration : bool
        ``update``: refuse a log whose iteration is not the one its previous corrections were
        flown in (as ``ilctool update``; False: ``--force-iteration``).
    nominal : NominalTrajectory, optional
        ``fit``, ``update``: every log flew this uploaded trajectory once; fit its passes
        (:func:`ilctool.workflows.fit_nominal.fit_nominal_log`) instead of circles or laps, or
        learn from them (``update`` with a setpoint-offset model, as ``ilctool update LOG
        --nominal``).
    inputs : tuple of str
        Every input of the batch (logs, model, previous corrections); no task writes over one
        or inside one (set by :func:`~ilctool.workflows.batch.run_batch`).
    claims : str, optional
        Directory where each task claims its output names for this run (exclusive create): a
        name claimed by another log or vehicle of the same batch is an error row, never an
        overwrite (set by :func:`~ilctool.workflows.batch.run_batch`).
    """

    kind: str = "fit"
    order: int | str = 1
    circles: int | str = 3
    settle: int = 2
    settle_time: float = 0.0
    window: tuple[float, float] | None = None
    iteration: int | None = None
    max_gap_s: float = 0.25
    stamp: str = "header"
    fmt: str | None = None
    min_radius_m: float = 0.05
    pendulum_length_m: float | None = None
    outputs: tuple[str, ...] = ("u", "v", "w")
    path_kind: str = "auto"
    frame: str | None = None
    topic_map: TopicMap | None = None
    vehicles: str | tuple[str, ...] | None = "auto"
    model: str | None = None
    previous: str | None = None
    prior: str | None = None
    gamma: float = 0.3
    rcond: float = 1e-6
    method: str = "pinv"
    law: str = "fixed"
    process_noise: float | None = None
    alpha: float | None = None
    on_divergence: str = "warn"
    force: bool = False
    check_iteration: bool = True
    nominal: Any = None
    inputs: tuple[str, ...] = ()
    claims: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in BATCH_KINDS:
            raise ValueError(f"batch kind must be one of {', '.join(BATCH_KINDS)}, "
                             f"got {self.kind!r}")
        if self.kind == "update" and self.model is None:
            raise ValueError("a batch update needs a model")
        if self.nominal is not None and self.kind not in ("fit", "update"):
            raise ValueError("a trajectory flown once (--nominal) is for batch fit and update")
        if isinstance(self.vehicles, str) and self.vehicles != "auto":
            raise ValueError(f"vehicles must be 'auto', a tuple of names or None, "
                             f"got {self.vehicles!r}")
        object.__setattr__(self, "outputs", tuple(self.outputs))


@dataclass(frozen=True)
class BatchRow:
    """One row of the summary: one log (and vehicle).

    Attributes
    ----------
    log : str
        The log's path.
    vehicle : str
        The vehicle (``""`` for a single-vehicle log).
    topic : str
        The measured topic (``topic[child_frame]`` for a tf tree).
    output : str
        The output file (name in the output directory).
    status : {"ok", "skipped", "error"}
    message : str
        The one-line error, a warning (``update``: the prediction warning) or ``""``.
    laps : int
        Circles fitted (``inspect``: complete circles).
    omega : float
        Circle rate, rad/s (NaN if unknown).
    a0_norm, a1_norm, b1_norm : float
        :math:`\\|a_0\\|`, :math:`\\|a_1\\|`, :math:`\\|b_1\\|` over the position outputs
        of the fit's frame (u, v, w; x, y, z; along, cross, normal), m.
    e_norm : float
        Norm of all fitted coefficients, m.
    peak_horizontal, peak_w : float
        Peak horizontal and vertical (w, z or normal) error over the fitted laps, m.
    sha256 : str
        The log's sha256.
    seconds : float
        Wall time of the log's task (0 for skipped rows).
    """

    log: str
    vehicle: str = ""
    topic: str = ""
    output: str = ""
    status: str = "error"
    message: str = ""
    laps: int = 0
    omega: float = float("nan")
    a0_norm: float = float("nan")
    a1_norm: float = float("nan")
    b1_norm: float = float("nan")
    e_norm: float = float("nan")
    peak_horizontal: float = float("nan")
    peak_w: float = float("nan")
    sha256: str = ""
    seconds: float = 0.0


#: Columns of the summary tables, in order.
SUMMARY_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(BatchRow))



def safe_name(text: str) -> str:
    """``text`` with every character but letters, digits and ``_.+-`` replaced by ``_``."""
    return _UNSAFE.sub("_", text)


# ------------------------------------------------------------------------------------------
# the task
# ------------------------------------------------------------------------------------------
def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text if len(text) <= _MAX_MESSAGE else text[:_MAX_MESSAGE - 3] + "..."


def _norms(doc: Mapping[str, Any]) -> dict[str, float]:
    """Summary norms of a fit document."""
    outputs = list(doc.get("outputs", []))
    pos = [i for i, o in enumerate(outputs) if o in _POSITIONS]
    a0 = np.asarray(doc["a0"], dtype=float)
    a = np.asarray(doc["a"], dtype=float).reshape(-1, len(outputs))
    b = np.asarray(doc["b"], dtype=float).reshape(-1, len(outputs))
    nan = float("nan")
    out = {
        "laps": int(doc["circles"]["count"]),
        "omega": float(doc["omega"]),
        "a0_norm": float(np.linalg.norm(a0[pos])),
        "a1_norm": float(np.linalg.norm(a[0, pos])) if a.shape[0] else nan,
        "b1_norm": float(np.linalg.norm(b[0, pos])) if b.shape[0] else nan,
        "e_norm": float(np.sqrt(np.sum(a0**2) + np.sum(a**2) + np.sum(b**2))),
        "peak_horizontal": nan if doc.get("peak_horizontal") is None
        else float(doc["peak_horizontal"]),
        "peak_w": nan,
    }
    vertical = next((o for o in _VERTICAL if o in outputs), None)
    if vertical is not None and doc.get("peak") is not None:
        out["peak_w"] = float(doc["peak"][outputs.index(vertical)])
    return out


def _read_json(path: Path) -> dict[str, Any] | None:
    """An output document, or ``None`` if it is not a readable JSON object."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _fit_current(doc: Mapping[str, Any] | None, sha: str, s: BatchSettings,
                 outputs: Sequence[str], tmap: TopicMap | None) -> bool:
    """Whether a fit document came from the log of hash ``sha`` with settings ``s``."""
    if doc is None or doc.get("format") != "ilctool.fit/1":
        return False
    src = doc.get("source") or {}
    if s.nominal is not None:
        phase = doc.get("phase") or {}
        traj = phase.get("trajectory") or {}
        return bool(src.get("sha256") == sha and doc.get("order") == s.order
                    and src.get("stamp") == s.stamp and phase.get("kind") == "nominal"
                    and traj.get("sha256") == s.nominal.sha256
                    and phase.get("timescale") == s.nominal.timescale
                    and phase.get("relative") == s.nominal.relative
                    and (tmap is None or src.get("preset") == tmap.name))
    try:
        return bool(
            src.get("sha256") == sha
            and (doc.get("order") == s.order if s.order != "auto"
                 else doc.get("order_choice") is not None)
            and list(doc.get("outputs", [])) == list(outputs) and src.get("stamp") == s.stamp
            and src.get("settle") == (s.settle if s.window is None else None)
            and (s.window is not None or not isinstance(s.circles, int)
                 or doc["circles"]["count"] == s.circles)
            and (s.iteration is None or src.get("iteration") == s.iteration)
            and (tmap is None or src.get("preset") == tmap.name)
            and (s.frame is None or doc.get("frame") == s.frame)
            and (s.path_kind == "auto"
                 or ((doc.get("phase") or {}).get("kind") or "circle") == s.path_kind))
    except (KeyError, TypeError):
        return False


def _fit_kwargs(s: BatchSettings, tmap: TopicMap | None) -> dict[str, Any]:
    return {"order": s.order, "circles": s.circles, "settle": s.settle,
            "settle_time": s.settle_time, "window": s.window,
            "topic_map": tmap, "iteration": s.iteration, "max_gap_s": s.max_gap_s,
            "stamp": s.stamp, "fmt": s.fmt, "min_radius_m": s.min_radius_m,
            "pendulum_length_m": s.pendulum_length_m, "path_kind": s.path_kind,
            "frame": s.frame}


def _read_kwargs(s: BatchSettings, tmap: TopicMap | None) -> dict[str, Any]:
    """Keyword arguments of :func:`ilctool.workflows.setpoint_learning.read_flight` (an update with
    a setpoint-offset model), as ``ilctool update LOG`` passes them."""
    return {"topic_map": tmap, "stamp": s.stamp, "fmt": s.fmt, "settle": s.settle,
            "circles": None if s.circles in (None, "all") else int(s.circles),
            "window": s.window, "settle_s": s.settle_time, "path_kind": s.path_kind}


def _setpoint_fit_current(doc: Mapping[str, Any] | None, sha: str) -> bool:
    """Whether the error fit of a setpoint-offset update came from the log of hash ``sha``
    (the rest of its settings are in the corrections' provenance and nominal path)."""
    return (doc is not None and doc.get("format") == "ilctool.fit/1"
            and (doc.get("source") or {}).get("sha256") == sha)


def _topic_label(tmap: TopicMap | None, doc: Mapping[str, Any] | None) -> str:
    if doc is not None:
        topic = ((doc.get("source") or {}).get("topics") or {}).get("measured")
        if topic:
            frame = tmap.measured.child_frame if tmap is not None else None
            return f"{topic}[{frame}]" if frame else str(topic)
    if tmap is None:
        return ""
    frame = tmap.measured.child_frame
    return f"{tmap.measured.topic}[{frame}]" if frame else tmap.measured.topic


class _Hash:
    """The sha256 of a log, computed once and only when needed (a fit hashes its log too)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._value: str | None = None

    @property
    def value(self) -> str:
        if self._value is None:
            from ilctool.io.files import sha256_file

            try:
                self._value = sha256_file(self.path)
            except OSError as err:
                raise OutputError(f"{self.path.name}: cannot read "
                                  f"({err.strerror or err})") from None
        return self._value

    def known(self, value: str | None) -> None:
        if self._value is None and value:
            self._value = value

    def value_or_empty(self) -> str:
        try:
            return self.value
        except IlcError:
            return ""


@dataclass(frozen=True)
class _Job:
    log: Path
    hash: _Hash
    vehicle: str
    tmap: TopicMap | None
    name: str
    problem: str | None = None


def _stale(path: Path) -> IlcError:
    return OutputError(f"{path}: exists but is not up to date (another log, other settings or "
                       "an older model); use --force to redo it")


def _do_fit(job: _Job, out: Path, s: BatchSettings) -> dict[str, Any]:
    target = out / f"{job.name}.fit.json"
    row: dict[str, Any] = {"output": target.name}
    if target.exists() and not s.force:
        doc = _read_json(target)
        if not _fit_current(doc, job.hash.value, s, s.outputs, job.tmap):
            raise _stale(target)
        assert doc is not None
        return {**row, **_norms(doc), "status": "skipped", "topic": _topic_label(job.tmap, doc)}
    if s.nominal is not None:
        from ilctool.workflows.fit_nominal import fit_nominal_log

        fit = fit_nominal_log(job.log, s.nominal, order=s.order, window=s.window,
                              topic_map=job.tmap, stamp=s.stamp, fmt=s.fmt,
                              max_gap_s=s.max_gap_s, frame=s.frame)
    else:
        fit = fit_log(job.log, outputs=s.outputs, **_fit_kwargs(s, job.tmap))
    job.hash.known(fit.source.get("sha256"))
    write_fit(target, fit, force=True)
    doc = fit_to_dict(fit)
    return {**row, **_norms(doc), "status": "ok", "topic": _topic_label(job.tmap, doc)}


def _update_provenance(log_name: str, fit_sha: str, model: tuple[str, str],
                       previous: tuple[str, str] | None) -> dict[str, Any]:
    """The provenance ``ilctool update LOG`` records."""
    return {
        "tool": "ilctool update",
        "fit": {"file": log_name, "sha256": fit_sha, "kind": "log"},
        "model": {"file": model[0], "sha256": model[1]},
        "previous": None if previous is None else {"file": previous[0], "sha256": previous[1]},
    }


def _do_update(job: _Job, out: Path, s: BatchSettings, model: Any, model_sha: str
               ) -> dict[str, Any]:
    assert s.model is not None
    fit_path = out / f"{job.name}.fit.json"
    corr_path = out / f"{job.name}.corrections.json"
    prev_path = None if s.previous is None else Path(s.previous) / f"{job.name}.corrections.json"
    if s.prior is not None and (prev_path is None or not prev_path.is_file()):
        prev_path = Path(s.prior)  # no corrections of its own: it flew the fleet prior
    if prev_path is not None and not prev_path.is_file():
        raise TopicError(f"{job.log.name}: no previous corrections {prev_path} (batch update "
                         "--previous DIR reads DIR/<output name>.corrections.json)")
    prev = None if prev_path is None else (prev_path.name, sha256_file(prev_path))
    provenance = _update_provenance(job.log.name, job.hash.value, (Path(s.model).name,
                                                                    model_sha), prev)
    outputs = tuple(model.outputs)
    row: dict[str, Any] = {"output": corr_path.name}
    if corr_path.exists() and not s.force:
        doc = _read_json(corr_path)
        fit_doc = _read_json(fit_path)
        fit_ok = (_setpoint_fit_current(fit_doc, job.hash.value) if is_setpoint_model(model)
                  else _fit_current(fit_doc, job.hash.value, s, outputs, job.tmap))
        if (doc is None or doc.get("format") != "ilctool.corrections/1"
                or doc.get("provenance") != provenance or doc.get("gamma") != s.gamma
                or doc.get("method") != s.method or not fit_ok):
            raise _stale(corr_path)
        assert fit_doc is not None
        return {**row, **_norms(fit_doc), "status": "skipped",
                "message": f"iteration {doc.get('iteration')}",
                "topic": _topic_label(job.tmap, fit_doc)}
    law = _law_settings(s)
    if is_setpoint_model(model):
        # ``ilctool update LOG --save-fit`` with a setpoint-offset model: the same workflow
        from ilctool.workflows.setpoint_learning import SetpointUpdate, update_setpoints

        result, fit, _ = update_setpoints(corr_path, SetpointUpdate(
            log_path=job.log, model_path=s.model, model=model, previous_path=prev_path,
            order=s.order, frame=s.frame or "inertial", read_options=_read_kwargs(s, job.tmap),
            save_fit=fit_path, force=True, trajectory=s.nominal, max_gap_s=s.max_gap_s),
            settings=law)
        warning = result.warning
    else:
        if s.nominal is not None:
            raise MismatchError(f"{Path(s.model).name}: a trajectory flown once (--nominal) is "
                                "learned with a setpoint-offset model (identify --method "
                                "reference)")
        # The very step of ``ilctool update LOG --save-fit``: one home for the update, its
        # monitor and its provenance (the resume check above compares against the same
        # record).
        files = update_files(corr_path, UpdateRequest(
            model_path=s.model, log_path=job.log, fit_options=_fit_kwargs(s, job.tmap),
            previous_path=prev_path, model=model, save_fit=fit_path, force=True,
            check_iteration=s.check_iteration), settings=law)
        fit, warning = files.fit, files.outcome.warning
        result = files.outcome
    doc = fit_to_dict(fit)
    message = f"iteration {result.corrections.iteration}" + (f"; warning: {warning}"
                                                              if warning else "")
    return {**row, **_norms(doc), "status": "ok", "message": message,
            "topic": _topic_label(job.tmap, doc)}


def _law_settings(s: BatchSettings) -> Any:
    """The law of a batch update: ``ilctool update``'s options of the batch."""
    return LawSettings(gamma=s.gamma, law=s.law, method=s.method,
                       method_options={"rcond": s.rcond}, process_noise=s.process_noise,
                       on_divergence=s.on_divergence,
                       alpha=DEFAULT_ALPHA if s.alpha is None else s.alpha)


def _do_inspect(job: _Job, out: Path, s: BatchSettings) -> dict[str, Any]:
    target = out / f"{job.name}.inspect.json"
    row: dict[str, Any] = {"output": target.name}
    preset = None if job.tmap is None else job.tmap.name
    if target.exists() and not s.force:
        doc = _read_json(target)
        if doc is None or doc.get("sha256") != job.hash.value or doc.get("stamp") != s.stamp \
                or doc.get("topic_map") != preset or doc.get("path", "auto") != s.path_kind:
            raise _stale(target)
        desc = doc.get("description") or {}
        status = "skipped"
    else:
        d = describe_log(job.log, job.tmap, fmt=s.fmt, stamp=s.stamp,
                         min_radius_m=s.min_radius_m, path_kind=s.path_kind)
        desc = d.to_dict()
        doc = {"sha256": job.hash.value, "vehicle": job.vehicle, "stamp": s.stamp,
               "topic_map": preset, "path": s.path_kind, "description": desc}
        atomic_write_text(target, dumps(doc), force=True)
        status = "ok"
    circle = desc.get("circle") or {}
    measured = (desc.get("roles") or {}).get("measured") or ""
    frame = job.tmap.measured.child_frame if job.tmap is not None else None
    return {**row, "status": status, "laps": int(circle.get("complete_circles", 0)),
            "omega": float(circle.get("omega", float("nan"))),
            "message": desc.get("circle_problem") or "",
            "topic": f"{measured}[{frame}]" if frame and measured else measured}


def _jobs(path: Path, sha: _Hash, name: str, s: BatchSettings) -> list[_Job]:
    """The jobs of one log: one, or one per vehicle."""
    if s.topic_map is not None or s.vehicles is None:
        return [_Job(path, sha, "", s.topic_map, name)]
    with open_log(path, s.fmt) as reader:
        found = discover_vehicles(reader)
        present = [i.topic for i in reader.topics()]
    if s.vehicles == "auto":
        if len(found) < 2:
            return [_Job(path, sha, next(iter(found), ""), None, name)]
        names = vehicle_names(name, list(found))
        return [_Job(path, sha, v, m, names[v]) for v, m in found.items()]
    listing = ", ".join(found) or "none"
    names = vehicle_names(name, list(s.vehicles))
    return [_Job(path, sha, v, found.get(v), names[v],
                 None if v in found else f"{path.name}: no vehicle {v!r} (vehicles found: "
                                         f"{listing}; {len(present)} topics)")
            for v in s.vehicles]


def vehicle_names(name: str, vehicles: Sequence[str]) -> dict[str, str]:
    """Output names ``NAME.V`` of a log's vehicles, distinct: vehicles whose names become the
    same once sanitised (tf frames ``a/b`` and ``a_b``) get a hash of the vehicle's name
    appended (``NAME.a_b-1a2b3c4d``)."""
    plain = {v: f"{name}.{safe_name(v)}" for v in vehicles}
    count: dict[str, int] = {}
    for n in plain.values():
        count[n] = count.get(n, 0) + 1
    return {v: n if count[n] == 1 else f"{n}-{hashlib.sha256(v.encode()).hexdigest()[:8]}"
            for v, n in plain.items()}


def _claim(out_name: str, owner: str, s: BatchSettings) -> None:
    """Claim ``out_name`` for ``owner`` (a log and vehicle) in this run of the batch (see
    ``BatchSettings.claims``). A claim is a file holding its owner, linked into place (an
    exclusive, atomic create): the same owner claiming again (its task done again after its
    worker died) keeps it."""
    if s.claims is None:
        return
    target = os.path.join(s.claims, out_name)
    scratch = os.path.join(s.claims, f".{out_name}.{os.getpid()}")
    try:
        with open(scratch, "w", encoding="utf-8") as fh:
            fh.write(owner)
        try:
            os.link(scratch, target)
        finally:
            os.unlink(scratch)
    except FileExistsError:
        try:
            with open(target, encoding="utf-8") as fh:
                if fh.read() == owner:
                    return
        except OSError:
            pass
        raise OutputError(f"{out_name}: another log or vehicle of this batch has the same "
                          "output name; rename one of the logs (or give the vehicles "
                          "apart with --vehicles)") from None
    except OSError:
        pass  # the claims directory is gone (the batch ended): nothing to race with


def process_log(log_path: str, name: str, out_dir: str, settings: BatchSettings
                ) -> list[BatchRow]:
    """The task of one log: its outputs written, its summary rows returned.

    Never raises for a bad log: every :class:`~ilctool.errors.IlcError` (and any other
    exception, reported as ``unexpected ...``) becomes a row with status ``error``.
    """
    import warnings

    # as on the command line: numpy's floating-point warnings are errors (a row, not a
    # warning printed by a worker process)
    with input_scope(settings.inputs), resumable(), warnings.catch_warnings():
        warnings.filterwarnings("error", message=FP_WARNINGS, category=RuntimeWarning)
        return _process_log(log_path, name, out_dir, settings)


def _process_log(log_path: str, name: str, out_dir: str, settings: BatchSettings
                 ) -> list[BatchRow]:
    t0 = time.perf_counter()
    path = Path(log_path)
    out = Path(out_dir)
    base: dict[str, Any] = {"log": log_path}
    sha = _Hash(path)
    try:
        jobs = _jobs(path, sha, name, settings)
        model = model_sha = None
        if settings.kind == "update":
            assert settings.model is not None
            model, model_sha = _model(settings.model)
    except Exception as err:  # noqa: BLE001 - a bad log is a row, never the end of the batch
        return [BatchRow(**base, output=name, message=error_message(err),
                         sha256=sha.value_or_empty(), seconds=time.perf_counter() - t0)]
    rows = []
    for job in jobs:
        t1 = time.perf_counter()
        common: dict[str, Any] = {**base, "vehicle": job.vehicle}
        try:
            if job.problem is not None:
                raise TopicError(job.problem)
            _claim(job.name, f"{log_path}\0{job.vehicle}", settings)
            if settings.kind == "fit":
                values = _do_fit(job, out, settings)
            elif settings.kind == "update":
                values = _do_update(job, out, settings, model, str(model_sha))
            else:
                values = _do_inspect(job, out, settings)
        except Exception as err:  # noqa: BLE001
            rows.append(BatchRow(**common, output=job.name, topic=_topic_label(job.tmap, None),
                                 message=error_message(err), sha256=sha.value_or_empty(),
                                 seconds=time.perf_counter() - t1))
            continue
        seconds = 0.0 if values.get("status") == "skipped" else time.perf_counter() - t1
        rows.append(BatchRow(**common, **values, sha256=sha.value_or_empty(), seconds=seconds))
    return rows


def process_logs(items: Sequence[tuple[str, str]], out_dir: str, settings: BatchSettings
                 ) -> list[list[BatchRow]]:
    """The task of a chunk of logs: :func:`process_log` on each ``(log_path, name)``, in order.

    One task for several logs saves the scheduler round trip of each (about 4 ms of CPU per
    task between client, scheduler and worker); a bad log is still only its own error rows.
    """
    return [process_log(log_path, name, out_dir, settings) for log_path, name in items]


#: Modules a task imports on its first log (of each kind and format), none of them starting a
#: thread: :func:`import_task_modules` imports them before worker processes are forked, so no
#: worker imports them again.
TASK_MODULES: dict[str, tuple[str, ...]] = {
    "all": ("ilctool.io.files", "ilctool.io.vehicles", "ilctool.io.readers.registry",
            "ilctool.io.readers.mcap_reader", "ilctool.io.readers.rosbag1",
            "ilctool.io.readers.rosbag2", "ilctool.io.readers.tabular",
            "ilctool.workflows.log_tracks", "ilctool.io.numbers"),
    "fit": ("ilctool.workflows.fit",),
    "update": ("ilctool.workflows.fit", "ilctool.workflows.update",
               "ilctool.workflows.setpoint_model"),
    "inspect": ("ilctool.workflows.fit",),
}
#: The CSV and Parquet readers' modules (and the summary's): importing pyarrow starts its
#: allocator's background thread, which a fork must not copy, unless the allocator is told not
#: to (:data:`ilctool.threads.ALLOCATOR_VARIABLES`, as the command line does).
ARROW_MODULES = ("pandas", "pyarrow.parquet")


def import_task_modules(settings: BatchSettings) -> None:
    """Import the modules a task of ``settings.kind`` needs (:data:`TASK_MODULES`), and
    :data:`ARROW_MODULES` when they start no thread (or are imported already)."""
    import importlib
    import sys

    names = TASK_MODULES["all"] + TASK_MODULES[settings.kind]
    quiet = all(value in os.environ.get(name, "") for name, value in ALLOCATOR_VARIABLES.items())
    if quiet or "pyarrow" in sys.modules:
        names += ARROW_MODULES
    for name in names:
        importlib.import_module(name)


def _model(path: str) -> tuple[Any, str]:
    """The model of a batch update and its sha256, read once per worker process while the
    file is unchanged (same size and modification time), not once per log."""
    st = Path(path).stat()
    key = (path, st.st_size, st.st_mtime_ns)
    if key not in _MODELS:
        _MODELS.clear()
        sha = sha256_file(path)
        _MODELS[key] = (read_model(path), sha)
    return _MODELS[key]


#: The last model read by :func:`_model` (one entry).
_MODELS: dict[tuple[str, int, int], tuple[Any, str]] = {}


def error_message(err: BaseException) -> str:
    """The one-line message of a row: an IlcError's text, else ``unexpected <Type>: ...``."""
    if isinstance(err, IlcError):
        return _one_line(err)
    numeric = numeric_failure(err)
    if numeric is not None:
        return _one_line(RuntimeError(numeric.replace(" (run with -v for the traceback)", "")))
    log.debug("unexpected error", exc_info=err)
    return f"unexpected {type(err).__name__}: {_one_line(err)}"
