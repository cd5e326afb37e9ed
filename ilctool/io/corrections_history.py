"""The history of a learning run in its corrections files: what a rollback chooses from.

Each corrections file written by an update carries the monitor's record of the flight it learned
from (``monitor``: what that flight measured, the filter's estimate); with the corrections that
flight flew, found by the sha256 its provenance names, that is one
:class:`~ilctool.core.learning.monitor.Candidate`. Two ways to find them:

- ``--history DIR``: every corrections file in DIR (``*.json`` with the corrections format tag;
  a learn directory's ``corrN.json``), :func:`history_from_dir`;
- the chain of ``--previous`` files: each file's ``provenance.previous`` names the file (beside
  it) and sha256 of the one before, followed back at most :data:`MAX_CHAIN` files,
  :func:`history_from_chain`.

Both are untrusted input: bounded (:data:`MAX_CHAIN`, :data:`MAX_HISTORY_FILES`), a loop or a
changed file ends the chain.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ilctool.core.learning.monitor import Candidate, candidate_from_record
from ilctool.core.types import Corrections
from ilctool.errors import FileFormatError, IlcError
from ilctool.io.files import read_corrections, sha256_file

__all__ = ["MAX_CHAIN", "MAX_HISTORY_FILES", "history_for", "history_from_chain",
           "history_from_dir"]

log = logging.getLogger(__name__)

#: Most ``--previous`` files followed back (a chain is untrusted input: it may loop).
MAX_CHAIN = 1000
#: Most corrections files read from a ``--history`` directory.
MAX_HISTORY_FILES = 5000


def _candidate(corr: Corrections, flown: Corrections | None,
               flown_ref: Mapping[str, Any]) -> Candidate | None:
    if flown is None or not corr.monitor:
        return None
    return candidate_from_record(flown, corr.monitor, dict(flown_ref))


def _zero_like(corr: Corrections) -> Corrections:
    """The zero corrections the first update of a chain learned from (for setpoint offsets:
    of the same nominal path)."""
    from dataclasses import replace

    return replace(Corrections.zero(corr.order, corr.omega, corr.inputs),
                   nominal=corr.nominal, frame=corr.frame)


def history_from_chain(previous_path: str | os.PathLike[str]) -> list[Candidate]:
    """Candidates from the chain of ``provenance.previous`` files ending at ``previous_path``
    (oldest first; the zero corrections the first update learned from included). A missing or
    changed file ends the chain (with a warning)."""
    out: list[Candidate] = []
    path = Path(previous_path)
    seen: set[str] = set()
    corr = read_corrections(path)
    for _ in range(MAX_CHAIN):
        ref = (corr.provenance or {}).get("previous")
        if ref is None:  # the first update: it flew no corrections
            cand = _candidate(corr, _zero_like(corr), {"file": None, "iteration": 0})
            if cand is not None:
                out.append(cand)
            break
        if not isinstance(ref, Mapping) or not isinstance(ref.get("file"), str):
            break
        before = path.parent / Path(ref["file"]).name
        if not before.is_file():
            log.warning("warning: %s: previous corrections %s not found; history ends there",
                        path, before.name)
            break
        sha = sha256_file(before)
        if ref.get("sha256") not in (None, sha):
            log.warning("warning: %s: %s changed since it was used (sha256); history ends "
                        "there", path, before.name)
            break
        if sha in seen:
            break
        seen.add(sha)
        flown = read_corrections(before)
        cand = _candidate(corr, flown, {"file": before.name, "sha256": sha})
        if cand is not None:
            out.append(cand)
        path, corr = before, flown
    out.reverse()
    return out


def history_from_dir(directory: str | os.PathLike[str]) -> list[Candidate]:
    """Candidates from every corrections file in ``directory``, ordered by iteration."""
    d = Path(directory)
    if not d.is_dir():
        raise FileFormatError(f"{d}: --history must be a directory")
    files: dict[str, tuple[Path, Corrections]] = {}
    for n, p in enumerate(sorted(d.glob("*.json"))):
        if n >= MAX_HISTORY_FILES:
            log.warning("warning: %s: more than %d files, the rest ignored", d,
                        MAX_HISTORY_FILES)
            break
        try:
            files[sha256_file(p)] = (p, read_corrections(p))
        except (OSError, IlcError):  # other kinds of file (fits, the model, history.json)
            continue
    found: list[tuple[int, Candidate]] = []
    for corr in (c for _, c in files.values()):
        ref = (corr.provenance or {}).get("previous")
        if ref is None and corr.monitor:  # the first update: it flew no corrections
            first = _candidate(corr, _zero_like(corr), {"file": None, "iteration": 0})
            if first is not None:
                found.append((0, first))
            continue
        if not isinstance(ref, Mapping):
            continue
        entry = files.get(str(ref.get("sha256")))
        if entry is None:
            continue
        cand = _candidate(corr, entry[1], {"file": entry[0].name, "sha256": ref["sha256"]})
        if cand is not None:
            found.append((entry[1].iteration, cand))
    found.sort(key=lambda t: t[0])
    return [c for _, c in found]


def history_for(previous_path: str | os.PathLike[str] | None,
                history_dir: str | os.PathLike[str] | None,
                on_divergence: str) -> list[Candidate]:
    """The history an update over files rolls back into (``ilctool update``, every model kind):
    the corrections files of ``history_dir`` when given (``--history``), else, for
    ``on_divergence="rollback"``, the chain of ``--previous`` files; otherwise none."""
    if history_dir is not None:
        return history_from_dir(history_dir)
    if previous_path is not None and on_divergence == "rollback":
        return history_from_chain(previous_path)
    return []
