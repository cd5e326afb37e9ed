"""Outputs that cannot be lost: exclusive publishing, input/output checks, scratch cleanup.

Every output ilctool writes (JSON files, figures, exports, logs) is first written to a scratch
path beside its target, a name starting with :data:`SCRATCH_PREFIX` and carrying the writer's
pid, then published in one step (:func:`publish`):

- without ``force`` the step is exclusive: a hard link of the scratch file to the target
  (``os.link`` fails if anything is there), or ``rename(2)`` with ``RENAME_NOREPLACE`` for a
  directory. Of two writers racing for one target exactly one wins; the other gets a one-line
  :class:`~ilctool.errors.OutputExistsError`. A symlink at the target, dangling or not, counts
  as existing.
- with ``force`` a file or symlink is replaced atomically (``os.replace``); a directory is
  replaced only when it is a rosbag2 bag (:func:`is_log_directory`), never a directory tree.

:func:`check_outputs` refuses, before any work, and :func:`publish` again at the final step, an
output that is an input (resolved path or inode: symlinks followed), holds one, or lies inside a
log directory read as input (a rosbag2 bag is one input as a whole), whatever ``force`` says;
the inputs are those named and those the running command read
(:func:`ilctool.io.inputs.check_input`). Neither replaces anything but a regular file (or a bag
directory): a FIFO, socket or device at the target is refused, ``force`` or not.

The command line runs each command inside a :func:`transaction`: what it published is removed
(and what ``force`` replaced is restored) when the command fails. :func:`locked_directory`
keeps a second batch out of an output directory in use. Scratch paths are removed when the
write ends, at interpreter exit, and, if a killed process left one behind, by the next write into
the same directory once its pid no longer runs and it is older than :data:`STALE_SCRATCH_S`.
"""

from __future__ import annotations

import atexit
import errno
import os
import secrets
import shutil
import stat
import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from ilctool.errors import IlcError, OutputError, OutputExistsError
from ilctool.io.inputs import input_scope, kind_of, registered_inputs

__all__ = [
    "SCRATCH_PREFIX",
    "STALE_SCRATCH_S",
    "atomic_write_bytes",
    "atomic_write_text",
    "check_outputs",
    "clean_stale_scratch",
    "is_log_directory",
    "locked_directory",
    "output_exists",
    "prepare_output_dir",
    "publish",
    "remove_scratch",
    "resumable",
    "scratch_path",
    "staged_output",
    "transaction",
]

#: Name prefix of every scratch file or directory ilctool creates beside an output.
SCRATCH_PREFIX = ".ilctool-tmp-"
#: Age after which a scratch path of a process that no longer exists is removed, s.
STALE_SCRATCH_S = 3600.0
#: What a rosbag2 bag directory may hold for ``force`` to replace it.
_BAG_SUFFIXES = (".yaml", ".db3", ".db3-shm", ".db3-wal", ".mcap", ".zstd", ".db3.zstd",
                 ".mcap.zstd")
_MAX_BAG_ENTRIES = 10_000

_LIVE: set[str] = set()  # scratch paths of this process not yet removed


def _remove_path(path: str | os.PathLike[str]) -> None:
    """Remove a file, symlink or directory tree we created; never follow a symlink."""
    p = os.fspath(path)
    try:
        if os.path.isdir(p) and not os.path.islink(p):
            shutil.rmtree(p, ignore_errors=True)
        else:
            os.unlink(p)
    except FileNotFoundError:
        pass
    except OSError:
        pass
    _LIVE.discard(p)


@atexit.register
def _remove_live_scratch() -> None:
    for p in list(_LIVE):
        _remove_path(p)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return False  # an earlier process with our pid; our own live paths are in _LIVE
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return pid > 0
    return True


def clean_stale_scratch(directory: str | os.PathLike[str],
                        max_age_s: float = STALE_SCRATCH_S) -> list[Path]:
    """Remove the scratch paths in ``directory`` left by processes that no longer run.

    A path is removed when its name starts with :data:`SCRATCH_PREFIX`, the pid in its name is
    not a running process and it was last modified more than ``max_age_s`` seconds ago.

    Returns
    -------
    list of Path
        The paths removed.
    """
    removed: list[Path] = []
    now = time.time()
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        if not entry.name.startswith(SCRATCH_PREFIX) or entry.path in _LIVE:
            continue
        pid_text = entry.name[len(SCRATCH_PREFIX):].partition("-")[0]
        if not pid_text.isdigit() or len(pid_text) > 10 or _pid_alive(int(pid_text)):
            continue
        try:
            age = now - entry.stat(follow_symlinks=False).st_mtime
        except OSError:
            continue
        if age > max_age_s:
            _remove_path(entry.path)
            removed.append(Path(entry.path))
    return removed


def is_log_directory(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a rosbag2 bag that ``force`` may replace like a log file.

    That is a real directory (not a symlink) with a ``metadata.yaml`` whose entries are all
    regular files with a bag storage suffix (``.db3``, ``.mcap``, ``.yaml``, ...): a flat
    directory a log writer made. Any other directory is a tree ilctool never deletes.
    """
    p = Path(path)
    if p.is_symlink() or not p.is_dir():
        return False
    try:
        with os.scandir(p) as it:
            entries = []
            for entry in it:
                entries.append(entry)
                if len(entries) > _MAX_BAG_ENTRIES:
                    return False
    except OSError:
        return False
    names = {e.name for e in entries}
    return "metadata.yaml" in names and all(
        e.is_file(follow_symlinks=False) and e.name.endswith(_BAG_SUFFIXES) for e in entries)


def output_exists(path: str | os.PathLike[str]) -> bool:
    """Whether anything is at ``path``: a file, a directory, or a symlink (dangling or not)."""
    return os.path.lexists(path)


def _relation(output: Path, source: Path) -> str | None:
    """How writing ``output`` would touch ``source``: ``"is"`` (the same file, by resolved
    path or inode), ``"holds"`` (a directory holding it), ``"lies inside"`` (a path inside a
    log directory ``source``: a rosbag2 bag is one input as a whole), or ``None``."""
    ro, ri = os.path.realpath(output), os.path.realpath(source)
    if ro == ri:
        return "is"
    if ri.startswith(ro.rstrip(os.sep) + os.sep):
        return "holds"
    if ro.startswith(ri.rstrip(os.sep) + os.sep) and os.path.isfile(
            os.path.join(ri, "metadata.yaml")):
        return "lies inside"
    try:
        if output.exists() and source.exists() and os.path.samefile(output, source):
            return "is"
    except OSError:
        pass
    return None


def _refuse_inputs(out: Path, sources: Iterable[Path]) -> None:
    for src in sources:
        how = _relation(out, src)
        if how is not None:
            raise OutputError(f"{out}: {how} the input {src}; refusing to write over an "
                              "input (even with --force)")


def _refuse_special(out: Path) -> None:
    """Refuse a target that is neither a regular file nor a directory (symlinks followed):
    ``--force`` never turns a FIFO, socket or device into a regular file."""
    try:
        mode = os.stat(out).st_mode
    except (OSError, ValueError):
        return
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise OutputExistsError(f"{out}: is {kind_of(mode)}; ilctool replaces regular files "
                                "only (even with --force)")


def check_outputs(outputs: Iterable[str | os.PathLike[str] | None], *,
                  inputs: Iterable[str | os.PathLike[str] | None] = (),
                  force: bool = False) -> list[Path]:
    """Refuse, before any work, outputs that would lose something; return them as paths.

    Call it as soon as a command knows its inputs and outputs; the final write checks again
    (exclusively, so a file appearing in between is not replaced either).

    Parameters
    ----------
    outputs : iterable of path-like or None
        Files (or bag directories) the command will write; ``None`` entries are skipped.
    inputs : iterable of path-like or None
        Files (or directories) the command reads.
    force : bool
        Allow replacing an existing file (or rosbag2 bag directory).

    Raises
    ------
    OutputError
        An output is an input, holds an input, or is given twice.
    OutputExistsError
        An output exists (also a dangling symlink) and ``force`` is false, or is a directory
        that is not a rosbag2 bag.
    """
    sources = [Path(i) for i in inputs if i is not None] + registered_inputs()
    seen: dict[str, Path] = {}
    result: list[Path] = []
    for item in outputs:
        if item is None:
            continue
        out = Path(item)
        real = os.path.realpath(out)
        if real in seen:
            raise OutputError(f"{out}: given as two outputs (also as {seen[real]})")
        seen[real] = out
        _refuse_inputs(out, sources)
        _refuse_special(out)
        if output_exists(out):
            if out.is_dir() and not out.is_symlink() and not is_log_directory(out):
                raise OutputExistsError(f"{out}: is a directory; --force replaces files and "
                                        "rosbag2 bags, never a directory tree")
            if not force:
                raise OutputExistsError(f"{out}: already exists (use --force to overwrite)")
        result.append(out)
    return result


def prepare_output_dir(path: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Create the output directory of a run; refuse a non-empty one unless ``force``.

    Raises
    ------
    OutputExistsError
        ``path`` is a file (or a symlink to one, or dangling), or a non-empty directory and
        ``force`` is false.
    OutputError
        It cannot be created (read-only file system, permissions, a parent that is a file).
    """
    out = Path(path)
    if output_exists(out) and not out.is_dir():
        raise OutputExistsError(f"{out}: exists and is not a directory")
    if out.is_dir():
        try:
            non_empty = next(os.scandir(out), None) is not None
        except OSError as exc:
            raise OutputError(f"{out}: cannot read the directory ({exc.strerror or exc})") \
                from None
        if non_empty and not force:
            raise OutputExistsError(f"{out}: directory is not empty (use --force to reuse it)")
        if not os.access(out, os.W_OK | os.X_OK):
            raise OutputError(f"{out}: directory is not writable")
        return out
    try:
        _mkdirs(out)
    except OSError as exc:
        raise OutputError(f"{out}: cannot create the directory ({exc.strerror or exc})") \
            from None
    return out


def scratch_path(target: str | os.PathLike[str], *, directory: bool = False) -> Path:
    """Create an empty scratch file (or directory) beside ``target`` and return its path.

    Its name is ``SCRATCH_PREFIX<pid>-<random>-<target name>``; it is removed at exit if the
    caller does not remove it first (:func:`remove_scratch`), and stale ones of dead processes
    in the same directory are removed first (:func:`clean_stale_scratch`).

    Raises
    ------
    OutputError
        The parent directory cannot be created or written.
    """
    t = Path(target)
    parent = t.parent
    try:
        _mkdirs(parent)
    except OSError as exc:
        raise OutputError(f"{t}: cannot create the directory {parent} "
                          f"({exc.strerror or exc})") from None
    clean_stale_scratch(parent)
    path = parent / f"{SCRATCH_PREFIX}{os.getpid()}-{secrets.token_hex(4)}-{t.name[:80]}"
    try:
        if directory:
            os.mkdir(path)
        else:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as exc:
        raise OutputError(f"{t}: cannot write there ({exc.strerror or exc})") from None
    _LIVE.add(os.fspath(path))
    return path


def remove_scratch(path: str | os.PathLike[str]) -> None:
    """Remove a scratch path made by :func:`scratch_path` (file or tree); missing is fine."""
    _remove_path(path)


_RENAME_NOREPLACE = 1
_AT_FDCWD = -100


def _rename_noreplace(src: str, dst: str) -> bool:
    """``renameat2(src, dst, RENAME_NOREPLACE)``; False where the system lacks it."""
    if sys.platform != "linux":
        return False
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    if fn(_AT_FDCWD, os.fsencode(src), _AT_FDCWD, os.fsencode(dst), _RENAME_NOREPLACE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), dst)


def _publish_exclusive(tmp: Path, target: Path) -> None:
    src, dst = os.fspath(tmp), os.fspath(target)
    if not tmp.is_dir():
        try:
            os.link(src, dst, follow_symlinks=False)
        except FileExistsError:
            raise
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK,
                                 errno.EXDEV, errno.ENOSYS):
                raise
        else:
            os.unlink(src)
            return
    if _rename_noreplace(src, dst):
        return
    if tmp.is_dir():
        # rename(2) of a directory fails on a file or a non-empty directory; refuse empty ones
        if output_exists(target):
            raise FileExistsError(errno.EEXIST, "File exists", dst)
        os.rename(src, dst)
        return
    # no hard links, no renameat2: reserve the name exclusively, then rename over it
    os.close(os.open(dst, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    os.replace(src, dst)


def _publish_force(tmp: Path, target: Path) -> Path | None:
    """Replace ``target`` by ``tmp``; inside a :func:`transaction` return the path the old
    target was kept at (restored if the command fails), else ``None``."""
    keep = _TXN is not None and not _RESUMABLE
    if not output_exists(target) or not (tmp.is_dir() or (target.is_dir()
                                                            and not target.is_symlink())):
        aside = None
        if keep and output_exists(target) and not target.is_dir():
            aside = target.parent / f"{SCRATCH_PREFIX}{os.getpid()}-{secrets.token_hex(4)}-old"
            try:
                os.link(target, aside, follow_symlinks=False)
                _LIVE.add(os.fspath(aside))
            except OSError:
                aside = None  # no hard links here: the old file cannot be restored
        os.replace(tmp, target)
        return aside
    if target.is_dir() and not target.is_symlink() and not is_log_directory(target):
        raise OutputExistsError(f"{target}: is a directory; --force replaces files and "
                                "rosbag2 bags, never a directory tree")
    aside = target.parent / f"{SCRATCH_PREFIX}{os.getpid()}-{secrets.token_hex(4)}-old"
    os.rename(target, aside)
    _LIVE.add(os.fspath(aside))
    try:
        os.rename(tmp, target)
    except OSError:
        os.rename(aside, target)
        _LIVE.discard(os.fspath(aside))
        raise
    if keep:
        return aside
    _remove_path(aside)
    return None


def publish(tmp: str | os.PathLike[str], target: str | os.PathLike[str], *,
            force: bool = False) -> Path:
    """Move a finished scratch file or directory ``tmp`` to ``target`` in one step.

    Without ``force`` the step is exclusive: it fails if anything (a file, a directory, a
    symlink, dangling or not) is at ``target``, also when it appeared after the early check.
    With ``force`` a file or symlink is replaced atomically and a rosbag2 bag directory is
    swapped out (restored if the rename fails); any other directory is refused.

    Raises
    ------
    OutputExistsError
        Something is at ``target`` (and ``force`` is false), or it is a directory tree.
    OutputError
        The rename failed for another reason (permissions, read-only file system, ...).
    """
    t, src = Path(target), Path(tmp)
    _refuse_inputs(t, registered_inputs())
    _refuse_special(t)
    aside = None
    try:
        if force:
            aside = _publish_force(src, t)
        else:
            _publish_exclusive(src, t)
    except IlcError:
        raise
    except FileExistsError:
        raise OutputExistsError(f"{t}: already exists (use --force to overwrite)") from None
    except OSError as exc:
        if exc.errno in (errno.ENOTEMPTY, errno.EEXIST, errno.ENOTDIR, errno.EISDIR) \
                and not force:
            raise OutputExistsError(f"{t}: already exists (use --force to overwrite)") \
                from None
        raise OutputError(f"{t}: cannot move the written output into place "
                          f"({exc.strerror or exc})") from None
    _LIVE.discard(os.fspath(src))
    _record(t, aside)
    _fsync_dir(t.parent)
    return t


# ------------------------------------------------------------------------------------------
# a command's outputs as one transaction
# ------------------------------------------------------------------------------------------
#: What the running command published: (target, (st_dev, st_ino) written, old target kept).
_TXN: list[tuple[Path, tuple[int, int], Path | None]] | None = None
_CREATED_DIRS: list[Path] = []
_RESUMABLE = False


def _record(target: Path, aside: Path | None) -> None:
    if _TXN is None or _RESUMABLE:
        if aside is not None:
            _remove_path(aside)
        return
    try:
        st = os.lstat(target)
    except OSError:
        return
    _TXN.append((target, (st.st_dev, st.st_ino), aside))


def _mkdirs(directory: Path) -> None:
    """``mkdir -p``, remembering (inside a :func:`transaction`) the directories it made."""
    missing: list[Path] = []
    d = directory
    while not os.path.lexists(d) and d != d.parent and len(missing) < 64:
        missing.append(d)
        d = d.parent
    directory.mkdir(parents=True, exist_ok=True)
    if _TXN is not None and not _RESUMABLE:
        _CREATED_DIRS.extend(reversed(missing))


def _undo(records: list[tuple[Path, tuple[int, int], Path | None]]) -> None:
    for target, ident, aside in reversed(records):
        try:
            st = os.lstat(target)
            ours = (st.st_dev, st.st_ino) == ident
        except OSError:
            ours = False
        if not ours:  # replaced by someone else since: theirs now, leave it
            if aside is not None:
                _remove_path(aside)
            continue
        if aside is None:
            _remove_path(target)
            continue
        try:
            if os.path.isdir(aside) and not os.path.islink(aside):
                gone = target.parent / f"{SCRATCH_PREFIX}{os.getpid()}-{secrets.token_hex(4)}-new"
                os.rename(target, gone)
                os.rename(aside, target)
                _remove_path(gone)
            else:
                os.replace(aside, target)
            _LIVE.discard(os.fspath(aside))
        except OSError:
            _remove_path(aside)
    for d in reversed(_CREATED_DIRS):
        try:
            os.rmdir(d)  # only if empty: never a tree someone else filled meanwhile
        except OSError:
            pass


@contextmanager
def transaction() -> Iterator[None]:
    """Make the outputs published inside one unit: kept if the block ends normally, removed
    (files replaced with ``force`` restored, directories made removed if empty) if it raises
    anything, a ``KeyboardInterrupt`` or a ``SystemExit`` with a non-zero code included.

    The command line runs every command inside one, so a command that fails half-way (a
    report whose second figure fails, an update whose export cannot be written) leaves what
    was there before it ran. Writes inside :func:`resumable` are kept regardless.
    """
    global _TXN
    outer = _TXN
    _TXN = []
    records = _TXN
    try:
        with input_scope():
            yield
    except SystemExit as exc:
        if exc.code not in (None, 0):
            _undo(records)
        else:
            _commit(records)
        raise
    except BaseException:
        _undo(records)
        raise
    else:
        _commit(records)
    finally:
        _TXN = outer
        _CREATED_DIRS.clear()


def _commit(records: list[tuple[Path, tuple[int, int], Path | None]]) -> None:
    for _target, _ident, aside in records:
        if aside is not None:
            _remove_path(aside)


@contextmanager
def resumable() -> Iterator[None]:
    """Outputs published inside are kept when the command fails later (a batch's per-log
    outputs: a re-run resumes from them)."""
    global _RESUMABLE
    before = _RESUMABLE
    _RESUMABLE = True
    try:
        yield
    finally:
        _RESUMABLE = before


@contextmanager
def locked_directory(directory: str | os.PathLike[str]) -> Iterator[None]:
    """Hold an exclusive lock (``flock(2)`` on the directory itself) for the block.

    Raises
    ------
    OutputError
        Another process holds it (another batch writing into the same directory).
    """
    import fcntl

    d = Path(directory)
    try:
        fd = os.open(d, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise OutputError(f"{d}: cannot open the output directory ({exc.strerror or exc})") \
            from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise OutputError(f"{d}: another ilctool process is writing into this directory; "
                              "wait for it or choose another one") from None
        yield
    finally:
        os.close(fd)  # releases the lock


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextmanager
def staged_output(target: str | os.PathLike[str], *, force: bool = False) -> Iterator[Path]:
    """Write an output (a file or a directory) via a scratch directory and publish it.

    Yields a path inside a fresh scratch directory beside ``target`` with ``target``'s name;
    the caller creates a file or a directory there. On normal exit it is published to
    ``target`` with :func:`publish`; on any exit the scratch directory is removed, so a failed
    write leaves nothing behind. Log writers (:mod:`ilctool.io.writers`) can use this for
    their final step.
    """
    t = Path(target)
    check_outputs([t], force=force)
    scratch = scratch_path(t, directory=True)
    try:
        work = scratch / t.name
        yield work
        if not output_exists(work):
            raise OutputError(f"{t}: nothing was written")
        publish(work, t, force=force)
    finally:
        remove_scratch(scratch)


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes, *, force: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically; refuse to replace an existing file unless ``force``.

    The bytes go to a scratch file beside ``path`` (flushed and fsynced), which is then
    published with :func:`publish`: exclusively without ``force`` (a concurrent writer of the
    same path loses with :class:`OutputExistsError`, it never replaces the winner's file).

    Raises
    ------
    OutputExistsError
        ``path`` exists (a dangling symlink counts) and ``force`` is false, or is a directory.
    OutputError
        The file cannot be written (permissions, a parent that is a file, disk full).
    """
    target = Path(path)
    check_outputs([target], force=force)
    if target.is_dir() and not target.is_symlink():
        raise OutputExistsError(f"{target}: is a directory")
    tmp = scratch_path(target)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        publish(tmp, target, force=force)
    except OSError as exc:
        if isinstance(exc, IlcError):
            raise
        raise OutputError(f"{target}: cannot write ({exc.strerror or exc})") from None
    finally:
        remove_scratch(tmp)
    return target


def atomic_write_text(path: str | os.PathLike[str], text: str, *, force: bool = False) -> Path:
    """UTF-8 text version of :func:`atomic_write_bytes`."""
    return atomic_write_bytes(path, text.encode("utf-8"), force=force)
