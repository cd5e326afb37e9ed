"""Read and write the JSON files of SPEC section 4: ``model``, ``fit`` and ``corrections``.

Every file is UTF-8 JSON with sorted keys, floats at full (round-trip) precision and a
``"format": "ilctool.<kind>/1"`` tag, validated against ``schemas/<kind>.schema.json`` (JSON Schema
draft 2020-12) on write and on read. Reads are bounded (:mod:`ilctool.io.safe_load`). Writes go
through :mod:`ilctool.io.outputs` (import its names from there): a scratch file beside the target,
published in one exclusive step unless ``force`` is given; an output equal to an input and a
directory tree are always refused. NaN and infinity are refused both ways. Nothing is loaded
with pickle or eval.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Callable, Mapping
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from ilctool.core.types import (
    ClosedLoopModel,
    Corrections,
    FilterState,
    FourierFit,
    HarmonicModel,
)
from ilctool.errors import FileFormatError, IlcError
from ilctool.io import limits
from ilctool.io.numbers import check_document
from ilctool.io.outputs import atomic_write_text
from ilctool.io.safe_load import load_json
from ilctool.io.schema_subset import SubsetValidator, compile_subset

__all__ = [
    "KINDS",
    "SCHEMA_DIR",
    "MAX_MODEL_STATES",
    "MAX_CHANNELS",
    "dumps",
    "validate_document",
    "load_document",
    "sha256_file",
    "MODEL_FORMS",
    "read_model",
    "write_model",
    "read_fit",
    "write_fit",
    "read_corrections",
    "write_corrections",
    "model_to_dict",
    "fit_to_dict",
    "corrections_to_dict",
]

#: The file kinds ilctool writes.
KINDS = ("model", "fit", "corrections", "history")
SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas"


# --------------------------------------------------------------------------- low-level helpers

def sha256_file(path: str | os.PathLike[str]) -> str:
    """Hex sha256 of a file, or of all files of a directory (sorted by relative path)."""
    p = Path(path)
    h = hashlib.sha256()
    files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
    for f in files:
        if p.is_dir():
            h.update(str(f.relative_to(p)).encode() + b"\0")
        with open(f, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def dumps(document: Mapping[str, Any]) -> str:
    """Serialise a document: sorted keys, full float precision, NaN refused."""
    try:
        return json.dumps(document, sort_keys=True, indent=1, allow_nan=False) + "\n"
    except ValueError as exc:
        raise FileFormatError(f"cannot write non-finite number: {exc}") from None


def _schema(kind: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads((SCHEMA_DIR / f"{kind}.schema.json").read_text(
        encoding="utf-8"))
    return doc


@cache
def _fast_validator(kind: str) -> SubsetValidator | None:
    return compile_subset(_schema(kind))


@cache
def _validator(kind: str) -> Any:
    from jsonschema import Draft202012Validator

    schema = _schema(kind)
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def validate_document(document: Any, kind: str, where: str) -> None:
    """Validate a document against its kind's schema; FileFormatError naming ``where``.

    A document the fast subset check (:mod:`ilctool.io.schema_subset`) proves valid is
    accepted without importing :mod:`jsonschema` (about 85 ms of start-up); any other goes
    to :mod:`jsonschema`, which decides and words the error.
    """
    fast = _fast_validator(kind)
    if fast is not None and fast.proves_valid(document):
        return
    from jsonschema.exceptions import best_match

    errors = list(_validator(kind).iter_errors(document))
    if errors:
        err = best_match(errors)
        while err.context:  # anyOf/oneOf: report the most relevant branch, not the whole value
            err = best_match(err.context)
        loc = "/".join(str(x) for x in err.absolute_path) or "(top level)"
        message = err.message if len(err.message) <= 160 else err.message[:157] + "..."
        more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
        raise FileFormatError(f"{where}: not a valid {kind} file: at {loc}: {message}{more}")


#: Largest model accepted: states of the state space, and inputs/outputs (channels). Checked
#: before schema validation and any matrix work (a 2000-state model took 88 s to refuse).
MAX_MODEL_STATES = 256
MAX_CHANNELS = 64


def _check_size(doc: dict[str, Any], kind: str, where: Path) -> None:
    """Refuse a document whose declared dimensions exceed the caps, before validating it."""
    if kind != "model":
        names = {"outputs": doc.get("outputs"), "inputs": doc.get("inputs")}
        for key, value in names.items():
            if isinstance(value, list) and len(value) > MAX_CHANNELS:
                raise FileFormatError(f"{where}: {len(value)} {key}, more than the "
                                      f"{MAX_CHANNELS} ilctool accepts")
        _check_order(doc, where)
        return
    sizes = {"inputs": MAX_CHANNELS, "outputs": MAX_CHANNELS, "states": MAX_MODEL_STATES,
             "A_cl": MAX_MODEL_STATES, "A": MAX_MODEL_STATES, "B": MAX_MODEL_STATES,
             "C": MAX_CHANNELS, "K": MAX_CHANNELS}
    for key, cap in sizes.items():
        value = doc.get(key)
        if isinstance(value, list) and len(value) > cap:
            what = "states" if key in ("states", "A_cl", "A", "B") else key
            raise FileFormatError(f"{where}: model has {len(value)} {what} ({key}), more than "
                                  f"the {cap} ilctool accepts")


def _check_order(doc: dict[str, Any], where: Path) -> None:
    """Refuse a harmonic order (declared or by the length of the coefficient lists) above
    ``series_order`` of :mod:`ilctool.io.limits`, before anything is built from it."""
    cap = limits.current().series_order
    order = doc.get("order")
    if isinstance(order, int) and not isinstance(order, bool) and order > cap:
        raise limits.exceeded(f"{where}: order", order, cap, "series_order", nbytes=False)
    for key in ("a", "b", "a_se", "b_se", "r", "s"):
        value = doc.get(key)
        if isinstance(value, list) and len(value) > cap:
            raise limits.exceeded(f"{where}: {key} (one row per harmonic)", len(value), cap,
                                  "series_order", nbytes=False)


def load_document(path: str | os.PathLike[str], kind: str) -> dict[str, Any]:
    """Read, parse and schema-validate a file of ``kind``; every failure is a one-line error.

    The file is read with the bounds of :mod:`ilctool.io.safe_load` (size, nesting depth,
    integer digits, finite numbers) and its dimensions checked against
    :data:`MAX_MODEL_STATES` and :data:`MAX_CHANNELS` before the schema is applied.
    """
    if kind not in KINDS:
        raise FileFormatError(f"unknown file kind {kind!r}; known kinds: {', '.join(KINDS)}")
    p = Path(path)
    doc = load_json(p, f"{kind} file", FileFormatError)
    if not isinstance(doc, dict):
        raise FileFormatError(f"{p}: expected a JSON object, got {type(doc).__name__}")
    tag = doc.get("format")
    expected = f"ilctool.{kind}/1"
    if tag != expected:
        if tag is None:
            what = "no format tag"
        elif isinstance(tag, str):
            what = f"format tag {tag[:60]!r}" + ("..." if len(tag) > 60 else "")
        else:
            what = f"a format tag of type {type(tag).__name__}"
        raise FileFormatError(f"{p}: {what}, expected {expected!r}")
    _check_size(doc, kind, p)
    check_document(doc, kind, str(p))
    validate_document(doc, kind, str(p))
    return doc


def _build(path: Path, factory: Callable[[], Any]) -> Any:
    # Shape and consistency checks live in the dataclasses; name the file in their message.
    try:
        return factory()
    except IlcError as exc:
        raise FileFormatError(f"{path}: {exc}") from None


def _write(path: str | os.PathLike[str], document: dict[str, Any], kind: str, force: bool) -> Path:
    check_document(document, kind, f"{path} (refusing to write)")
    validate_document(document, kind, f"{path} (refusing to write)")
    return atomic_write_text(path, dumps(document), force=force)


def _list(arr: np.ndarray | None) -> Any:
    return None if arr is None else np.asarray(arr, dtype=np.float64).tolist()


def _jsonable(value: Any) -> Any:
    """Mappings from dataclasses (read-only proxies, numpy scalars) as plain JSON values."""
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


# --------------------------------------------------------------------------------------- model

def _harmonic_dict(h: HarmonicModel) -> dict[str, Any]:
    doc: dict[str, Any] = {"order": h.order, "J0": _list(h.J0), "J": _list(h.J),
                           "method": h.method}
    if h.J0_se is not None:
        doc["J0_se"] = _list(h.J0_se)
    if h.J_se is not None:
        doc["J_se"] = _list(h.J_se)
    return doc


def model_to_dict(model: ClosedLoopModel | HarmonicModel,
                  harmonic: HarmonicModel | None = None) -> dict[str, Any]:
    """Document of a model file: state-space form, harmonic form, or both."""
    if isinstance(model, HarmonicModel):
        if harmonic is not None:
            raise FileFormatError("give the harmonic form once")
        return {
            "format": "ilctool.model/1", "inputs": list(model.inputs),
            "outputs": list(model.outputs), "omega": model.omega,
            "harmonic": _harmonic_dict(model), "parameters": _jsonable(model.parameters),
            "provenance": _jsonable(model.provenance),
            **({"warnings": list(model.warnings)} if model.warnings else {}),
        }
    doc: dict[str, Any] = {
        "format": "ilctool.model/1",
        "states": list(model.states),
        "inputs": list(model.inputs),
        "outputs": list(model.outputs),
        "A_cl": _list(model.A_cl),
        "B": _list(model.B),
        "C": _list(model.C),
        "omega": model.omega,
        "parameters": _jsonable(model.parameters),
        "provenance": _jsonable(model.provenance),
    }
    if model.A is not None:
        doc["A"] = _list(model.A)
        doc["K"] = _list(model.K)
    if harmonic is not None:
        if (harmonic.inputs, harmonic.outputs) != (model.inputs, model.outputs):
            raise FileFormatError("harmonic form and state space name different inputs/outputs")
        doc["harmonic"] = _harmonic_dict(harmonic)
    return doc


def write_model(path: str | os.PathLike[str], model: ClosedLoopModel | HarmonicModel, *,
                harmonic: HarmonicModel | None = None, force: bool = False) -> Path:
    """Write a model file (validated, atomic): a state-space model, optionally with a harmonic
    form beside it, or a harmonic-form model alone."""
    return _write(path, model_to_dict(model, harmonic), "model", force)


#: What :func:`read_model` returns for ``form``.
MODEL_FORMS = ("auto", "state-space", "harmonic")


def read_model(path: str | os.PathLike[str], form: str = "auto"
               ) -> ClosedLoopModel | HarmonicModel:
    """Read a model file.

    ``form="auto"`` returns the harmonic form when the file has one (it is measured data, closer
    to the truth than a state space it may sit beside), else the state space;
    ``"state-space"`` or ``"harmonic"`` insist on one.
    """
    p = Path(path)
    if form not in MODEL_FORMS:
        raise FileFormatError(f"unknown model form {form!r}; choose one of "
                              f"{', '.join(MODEL_FORMS)}")
    doc = load_document(p, "model")
    h = doc.get("harmonic")
    if form == "harmonic" or (form == "auto" and h is not None):
        if h is None:
            raise FileFormatError(f"{p}: model has no harmonic form")
        if len(h["J"]) != h["order"]:
            raise FileFormatError(f"{p}: harmonic.order is {h['order']} but J has "
                                  f"{len(h['J'])} harmonics")
        return _build(p, lambda: HarmonicModel(
            omega=doc["omega"], inputs=doc["inputs"], outputs=doc["outputs"], J0=h["J0"],
            J=h["J"], J0_se=h.get("J0_se"), J_se=h.get("J_se"), method=h.get("method", ""),
            parameters=doc.get("parameters", {}), provenance=doc.get("provenance", {}),
            warnings=tuple(doc.get("warnings", ())),
        ))
    if "A_cl" not in doc:
        raise FileFormatError(f"{p}: model has no state-space form (A_cl, B, C)")
    return _build(p, lambda: ClosedLoopModel(
        A_cl=doc["A_cl"], B=doc["B"], C=doc["C"], omega=doc["omega"], states=doc["states"],
        inputs=doc["inputs"], outputs=doc["outputs"], A=doc.get("A"), K=doc.get("K"),
        parameters=doc.get("parameters", {}), provenance=doc.get("provenance", {}),
    ))


# ----------------------------------------------------------------------------------------- fit

def fit_to_dict(fit: FourierFit) -> dict[str, Any]:
    doc: dict[str, Any] = {
        "format": "ilctool.fit/1",
        "order": fit.order,
        "omega": fit.omega,
        "outputs": list(fit.outputs),
        "a0": _list(fit.a0),
        "a": _list(fit.a),
        "b": _list(fit.b),
        "a0_se": _list(fit.a0_se),
        "a_se": _list(fit.a_se),
        "b_se": _list(fit.b_se),
        "circles": {"count": len(fit.circles), "indices": list(fit.circles)},
        "peak_horizontal": fit.peak_horizontal,
        "source": _jsonable(fit.source),
    }
    if fit.se_method is not None:
        doc["se_method"] = fit.se_method
    if fit.rms is not None:
        doc["rms"] = _list(fit.rms)
    if fit.peak is not None:
        doc["peak"] = _list(fit.peak)
    if fit.frame is not None:
        doc["frame"] = fit.frame
    if fit.phase is not None:
        doc["phase"] = _jsonable(fit.phase)
    if fit.order_choice is not None:
        doc["order_choice"] = _jsonable(fit.order_choice)
    if fit.warnings:
        doc["warnings"] = list(fit.warnings)
    return doc


def write_fit(path: str | os.PathLike[str], fit: FourierFit, *, force: bool = False) -> Path:
    """Write a Fourier fit file (validated, atomic)."""
    return _write(path, fit_to_dict(fit), "fit", force)


def read_fit(path: str | os.PathLike[str]) -> FourierFit:
    """Read a fit file into a :class:`FourierFit`."""
    p = Path(path)
    doc = load_document(p, "fit")
    circles = doc["circles"]
    if circles["count"] != len(circles["indices"]):
        raise FileFormatError(f"{p}: circles.count {circles['count']} but "
                              f"{len(circles['indices'])} indices")
    return _build(p, lambda: FourierFit(
        order=doc["order"], omega=doc["omega"], outputs=doc["outputs"], a0=doc["a0"],
        a=doc["a"], b=doc["b"], a0_se=doc["a0_se"], a_se=doc["a_se"], b_se=doc["b_se"],
        circles=circles["indices"], rms=doc.get("rms"), peak=doc.get("peak"),
        peak_horizontal=doc.get("peak_horizontal"), source=doc.get("source", {}),
        frame=doc.get("frame"), phase=doc.get("phase"), order_choice=doc.get("order_choice"),
        se_method=doc.get("se_method"), warnings=tuple(doc.get("warnings", ())),
    ))


# --------------------------------------------------------------------------------- corrections

def corrections_to_dict(corr: Corrections) -> dict[str, Any]:
    return {
        "format": "ilctool.corrections/1",
        "iteration": corr.iteration,
        "order": corr.order,
        "omega": corr.omega,
        "inputs": list(corr.inputs),
        "r0": _list(corr.r0),
        "r": _list(corr.r),
        "s": _list(corr.s),
        "gamma": corr.gamma,
        "method": corr.method,
        "predicted": _jsonable(corr.predicted),
        "constraints": _jsonable(corr.constraints),
        "provenance": _jsonable(corr.provenance),
        **({} if corr.filter is None else {"filter": {
            "covariance": [_list(c) for c in corr.filter.covariance],
            "process_noise": corr.filter.process_noise,
            "step_scale": corr.filter.step_scale,
            **({} if corr.filter.parameters is None or corr.filter.joint_covariance is None
               else {"parameters": [_list(t) for t in corr.filter.parameters],
                     "joint_covariance": [_list(c) for c in corr.filter.joint_covariance]})}}),
        **({"monitor": _jsonable(corr.monitor)} if corr.monitor else {}),
        **({"nominal": _jsonable(corr.nominal)} if corr.nominal else {}),
        **({"frame": corr.frame} if corr.frame is not None else {}),
        **({"warnings": list(corr.warnings)} if corr.warnings else {}),
    }


def write_corrections(path: str | os.PathLike[str], corr: Corrections, *,
                      force: bool = False) -> Path:
    """Write a corrections file (validated, atomic)."""
    return _write(path, corrections_to_dict(corr), "corrections", force)


def read_corrections(path: str | os.PathLike[str]) -> Corrections:
    """Read a corrections file into :class:`Corrections`."""
    p = Path(path)
    doc = load_document(p, "corrections")
    pred = doc["predicted"]
    if pred:
        for key in ("a0", "a", "b"):
            if key not in pred:
                raise FileFormatError(f"{p}: predicted is missing {key!r}")
    return _build(p, lambda: Corrections(
        iteration=doc["iteration"], order=doc["order"], omega=doc["omega"],
        inputs=doc["inputs"], r0=doc["r0"], r=doc["r"], s=doc["s"], gamma=doc["gamma"],
        method=doc["method"], predicted=pred, constraints=doc.get("constraints", {}),
        provenance=doc.get("provenance", {}),
        filter=None if "filter" not in doc else FilterState(
            covariance=tuple(doc["filter"]["covariance"]),
            process_noise=doc["filter"]["process_noise"],
            step_scale=doc["filter"]["step_scale"],
            parameters=(None if doc["filter"].get("parameters") is None
                        else tuple(doc["filter"]["parameters"])),
            joint_covariance=(None if doc["filter"].get("joint_covariance") is None
                              else tuple(doc["filter"]["joint_covariance"]))),
        monitor=doc.get("monitor", {}),
        nominal=doc.get("nominal", {}), frame=doc.get("frame"),
        warnings=tuple(doc.get("warnings", ())),
    ))
