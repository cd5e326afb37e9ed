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

import os
import stat
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from ilctool.errors import FileFormatError, IlcError

__all__ = ["check_input", "input_scope", "kind_of", "registered_inputs", "remember"]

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
