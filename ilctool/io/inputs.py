"""What a command reads: only regular files and directories, each remembered as an input.

Every path ilctool opens for reading (a log, a bag directory and its storage files, a model,
fit, corrections, topic map, scenario, nominal path or report directory) goes through
:func:`check_input` first. It

- refuses, before anything opens it, a path that is neither a regular file nor a directory
  (a FIFO, whose ``open`` would block until a writer comes; a socket; a character or block
  device, which never ends), following symlinks;
- inside an :func:`input_scope` (the command line runs each command in one, through
  :func:`ilctool.io.outputs.transaction`), remembers the path as an input of the command, so
  that every writer (:mod:`ilctool.io.outputs`) refuses to write over it or inside it,
  whatever ``--force`` says, also where a command did not name it. Outside a scope (library
  use, a notebook that reads a file and later rewrites it) nothing is remembered.
"""

from __future__ import annotations

import glob
import os
import re
import stat
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from ilctool.errors import FileFormatError, IlcError

__all__ = ["MAX_GLOB_ENTRIES", "check_input", "glob_paths", "input_scope", "kind_of",
           "registered_inputs", "remember"]

#: Most directory entries a recursive pattern (``**``) may walk.
MAX_GLOB_ENTRIES = 1_000_000

_INPUTS: dict[str, Path] | None = None  # resolved path -> as given, of the running command
#: Most inputs remembered (a batch of a few thousand logs, each with its storage files).
_MAX_REMEMBERED = 1 << 20


def kind_of(mode: int) -> str:
    """A word for the file type of ``st_mode`` (``"FIFO"``, ``"socket"``, ...)."""
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISREG(mode):
        return "a regular file"
    return "not a regular file"


def check_input(path: str | os.PathLike[str], *, what: str = "input",
                error: Callable[[str], IlcError] = FileFormatError,
                directory_ok: bool = True) -> Path:
    """Refuse a path that is not a regular file (or directory); remember it as an input.

    Parameters
    ----------
    path : path-like
        The path about to be read. A missing path is returned as it is (the reader reports
        it in its own words) and is still remembered.
    what : str
        What the file should be, for the message (``"log"``, ``"model file"``).
    error : callable
        The :class:`~ilctool.errors.IlcError` subclass to raise.
    directory_ok : bool
        Accept a directory (a rosbag2 bag, a run directory).

    Raises
    ------
    IlcError
        ``<path>: is a FIFO, not a <what> (ilctool reads regular files only)``.
    """
    p = Path(path)
    remember(p)
    try:
        mode = os.stat(p).st_mode
    except (OSError, ValueError):
        return p
    if stat.S_ISREG(mode) or (directory_ok and stat.S_ISDIR(mode)):
        return p
    raise error(f"{p}: is {kind_of(mode)}, not a {what} (ilctool reads regular files"
                f"{' and directories' if directory_ok else ''} only)")


def remember(path: str | os.PathLike[str]) -> None:
    """Remember ``path`` as an input of the running command (nothing outside a scope)."""
    if _INPUTS is None or len(_INPUTS) >= _MAX_REMEMBERED:
        return
    p = Path(path)
    try:
        real = os.path.realpath(p)
    except (OSError, ValueError):
        return
    _INPUTS.setdefault(real, p)


def registered_inputs() -> list[Path]:
    """The inputs the running command has read (or is about to read), as given."""
    return [] if _INPUTS is None else list(_INPUTS.values())


@contextmanager
def input_scope(paths: Iterable[str | os.PathLike[str]] = ()) -> Iterator[None]:
    """Remember the inputs read inside the block (and ``paths``); a nested scope adds to the
    outer one's and forgets its own on exit."""
    global _INPUTS
    outer = _INPUTS
    _INPUTS = dict(outer or {})
    try:
        for p in paths:
            remember(p)
        yield
    finally:
        _INPUTS = outer


def _component(text: str) -> str:
    """The regex of one path component of a shell pattern (``*``, ``?``, ``[...]``)."""
    out, i = [], 0
    while i < len(text):
        c = text[i]
        if c == "*":
            out.append("[^/]*")
        elif c == "?":
            out.append("[^/]")
        elif c == "[":
            j = text.find("]", i + 2 if text[i + 1:i + 2] in ("!", "]") else i + 1)
            if j < 0:
                out.append(re.escape(c))
            else:
                body = text[i + 1:j].replace("\\", "\\\\")
                out.append("[" + ("^" + body[1:] if body.startswith("!") else body) + "]")
                i = j
        else:
            out.append(re.escape(c))
        i += 1
    return "".join(out)


def glob_paths(pattern: str, limit: int = MAX_GLOB_ENTRIES) -> list[str]:
    """The paths matching the shell pattern ``pattern`` (``**``: any depth), sorted.

    A recursive pattern walks the tree without following symlinked directories (a symlink
    to a directory is matched, never entered: a loop of links is never walked), skipping
    hidden names, over at most ``limit`` entries.

    Raises
    ------
    FileFormatError
        The walk would visit more than ``limit`` entries.
    """
    parts = pattern.split("/")
    if "**" not in parts:
        return sorted(glob.glob(pattern))  # component by component: no walk, no loop
    first = next(i for i, p in enumerate(parts) if glob.has_magic(p) or p == "**")
    base = "/".join(parts[:first]) or ("/" if pattern.startswith("/") else ".")
    rest = parts[first:]
    regex = ""
    for k, comp in enumerate(rest):
        last = k == len(rest) - 1
        if comp == "**":
            regex += ".*" if last else "(?:[^/]+/)*"
        else:
            regex += _component(comp) + ("" if last else "/")
    matcher = re.compile(regex + r"\Z", re.DOTALL)
    found: list[str] = []
    seen = 0
    for root, dirs, files in os.walk(base, followlinks=False):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        rel_root = os.path.relpath(root, base)
        for name in [*dirs, *files]:
            seen += 1
            if seen > limit:
                raise FileFormatError(f"{pattern}: matches more than {limit:,} entries to "
                                      "walk; give a narrower pattern")
            if name.startswith("."):
                continue
            rel = name if rel_root == "." else f"{rel_root}/{name}"
            if matcher.match(rel):
                found.append(rel if base == "." and not pattern.startswith("./")
                             else os.path.join(base, rel))
    return sorted(found)
