"""Load and save any ilctool file by its ``format`` tag: model, fit, corrections, history.

>>> save("fit0.json", fit)                  # doctest: +SKIP
>>> model = load("model.json")              # doctest: +SKIP

:func:`load` reads the tag (``"ilctool.fit/1"``, ...) and returns what the matching reader of
:mod:`ilctool.io.files` returns (the validated document itself for a history); :func:`save`
picks the writer from the type of the object.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ilctool.core.types import ClosedLoopModel, Corrections, FourierFit, HarmonicModel
from ilctool.errors import FileFormatError
from ilctool.io import files
from ilctool.io.safe_load import load_json

__all__ = ["FORMATS", "load", "save"]

#: Format tag -> file kind of the files :func:`load` reads.
FORMATS: dict[str, str] = {f"ilctool.{kind}/1": kind
                           for kind in ("model", "fit", "corrections", "history")}
def _tag(path: Path) -> object:
    # bounded read and parse (size, depth, numbers): ilctool.io.safe_load
    doc = load_json(path, "JSON ilctool file", FileFormatError)
    return doc.get("format") if isinstance(doc, dict) else None


def load(path: str | os.PathLike[str]) -> Any:
    """Read an ilctool file of any kind, chosen by its ``format`` tag.

    Returns
    -------
    ClosedLoopModel or HarmonicModel, FourierFit, Corrections, or dict
        As :func:`~ilctool.io.files.read_model` (``form="auto"``),
        :func:`~ilctool.io.files.read_fit`, :func:`~ilctool.io.files.read_corrections`;
        a history's validated document.

    Raises
    ------
    FileFormatError
        Unreadable, not JSON, or a tag that is none of :data:`FORMATS` (the message lists them).
    """
    p = Path(path)
    tag = _tag(p)
    kind = FORMATS.get(tag) if isinstance(tag, str) else None
    if kind is None:
        what = f"format tag {tag!r}" if tag is not None else "no format tag"
        raise FileFormatError(f"{p}: {what}; load reads {', '.join(FORMATS)}")
    if kind == "model":
        return files.read_model(p)
    if kind == "fit":
        return files.read_fit(p)
    if kind == "corrections":
        return files.read_corrections(p)
    return files.load_document(p, "history")


def save(path: str | os.PathLike[str], obj: ClosedLoopModel | HarmonicModel | FourierFit
         | Corrections, *, force: bool = False) -> Path:
    """Write ``obj`` as the ilctool file of its type (validated, atomic); return the path.

    Raises
    ------
    TypeError
        ``obj`` is none of the types with a file format (the message lists them).
    OutputExistsError
        ``path`` exists and not ``force``.
    """
    if isinstance(obj, ClosedLoopModel | HarmonicModel):
        return files.write_model(path, obj, force=force)
    if isinstance(obj, FourierFit):
        return files.write_fit(path, obj, force=force)
    if isinstance(obj, Corrections):
        return files.write_corrections(path, obj, force=force)
    raise TypeError(f"cannot save a {type(obj).__name__}; save writes ClosedLoopModel, "
                    "HarmonicModel (ilctool.model/1), FourierFit (ilctool.fit/1), Corrections "
                    "(ilctool.corrections/1)")
