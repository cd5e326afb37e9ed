"""Read and write the JSON files of SPEC section 4: ``model``, ``fit`` and ``corrections``.

Every file is UTF-8 JSON with sorted keys, floats at full (round-trip) precision and a
``"format": "ilctool.<kind>/1"`` tag, validated against ``schemas/<kind>.schema.json`` (JSON Schema
draft 2020-12) on write and on read. Writes are atomic (temporary file in the target directory,
then ``os.replace``) and never overwrite an existing file unless ``force`` is given. NaN and
infinity are refused both ways. Nothing is loaded with pickle or eval.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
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
from ilctool.errors import FileFormatError, IlcError, OutputError, OutputExistsError

__all__ = [
    "KINDS",
    "SCHEMA_DIR",
    "atomic_write_text",
    "atomic_write_bytes",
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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, force: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically; refuse to replace an existing file unless ``force``.

    Raises
    ------
    OutputExistsError
        ``path`` exists and ``force`` is false, or is a directory.
    OutputError
        The file cannot be written (permissions, a parent that is a file, disk full).
    """
    target = Path(path)
    if target.is_dir():
        raise OutputExistsError(f"{target}: is a directory")
    if target.exists() and not force:
        raise OutputExistsError(f"{target}: already exists (use --force to overwrite)")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{target}: cannot create the directory {target.parent} "
                          f"({exc.strerror or exc})") from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
        raise
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str, *, force: bool = False) -> Path:
    """UTF-8 text version of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"), force=force)


def dumps(document: Mapping[str, Any]) -> str:
    """Serialise a document: sorted keys, full float precision, NaN refused."""
    try:
        return json.dumps(document, sort_keys=True, indent=1, allow_nan=False) + "\n"
    except ValueError as exc:
        raise FileFormatError(f"cannot write non-finite number: {exc}") from None


@cache
def _validator(kind: str):
    from jsonschema import Draft202012Validator

    schema = json.loads((SCHEMA_DIR / f"{kind}.schema.json").read_text(encoding="utf-8"))
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


def validate_document(document: Any, kind: str, where: str) -> None:
    """Validate a document against its kind's schema; FileFormatError naming ``where``."""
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


def _reject_constant(name: str) -> Any:
    raise ValueError(f"{name} is not allowed")


def load_document(path: str | os.PathLike[str], kind: str) -> dict[str, Any]:
    """Read, parse and schema-validate a file of ``kind``; every failure is a one-line error."""
    if kind not in KINDS:
        raise FileFormatError(f"unknown file kind {kind!r}; known kinds: {', '.join(KINDS)}")
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise FileFormatError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise FileFormatError(f"{p}: is a directory, expected a {kind} file") from None
    except OSError as exc:
        raise FileFormatError(f"{p}: cannot read ({exc.strerror})") from None
    if not raw.strip():
        raise FileFormatError(f"{p}: empty file, expected a {kind} file")
    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except UnicodeDecodeError:
        raise FileFormatError(f"{p}: not UTF-8 text, expected a JSON {kind} file") from None
    except ValueError as exc:
        raise FileFormatError(f"{p}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict):
        raise FileFormatError(f"{p}: expected a JSON object, got {type(doc).__name__}")
    tag = doc.get("format")
    expected = f"ilctool.{kind}/1"
    if tag != expected:
        what = f"format tag {tag!r}" if tag is not None else "no format tag"
        raise FileFormatError(f"{p}: {what}, expected {expected!r}")
    validate_document(doc, kind, str(p))
    return doc


def _build(path: Path, factory: Callable[[], Any]) -> Any:
    # Shape and consistency checks live in the dataclasses; name the file in their message.
    try:
        return factory()
    except IlcError as exc:
        raise FileFormatError(f"{path}: {exc}") from None


def _write(path: str | os.PathLike[str], document: dict[str, Any], kind: str, force: bool) -> Path:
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
        se_method=doc.get("se_method"),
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
            "step_scale": corr.filter.step_scale}}),
        **({"monitor": _jsonable(corr.monitor)} if corr.monitor else {}),
        **({"nominal": _jsonable(corr.nominal)} if corr.nominal else {}),
        **({"frame": corr.frame} if corr.frame is not None else {}),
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
            step_scale=doc["filter"]["step_scale"]),
        monitor=doc.get("monitor", {}),
        nominal=doc.get("nominal", {}), frame=doc.get("frame"),
    ))
