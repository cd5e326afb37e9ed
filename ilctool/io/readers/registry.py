"""Which reader opens which log: a dispatch table keyed by format name, plus detection.

The table maps a format name to a lazy ``"module:Class"`` string, so importing this module (as
the CLI does at start) loads none of mcap, rosbags, pyulog or pyarrow; :func:`reader_class`
imports the one module a log needs.

Detection (:func:`detect_format`), in this order:

1. a directory: a rosbag2 bag if it holds ``metadata.yaml``; its ``storage_identifier`` picks
   ``rosbag2`` (sqlite3) or ``rosbag2-mcap``;
2. a file's magic bytes (:data:`MAGIC`): MCAP ``\\x89MCAP0\\r\\n``, ROS 1 ``#ROSBAG V2.0``, PX4
   ``ULog\\x01\\x12\\x35``, Parquet ``PAR1``, Crazyflie uSD deck log ``\\xbc`` and version 1 or 2
   (u16), ArduPilot DataFlash ``\\xa3\\x95``;
3. its suffix (:data:`SUFFIXES`); a suffix whose format has a magic the file lacks is an error
   ("not an MCAP file"), not a guess; text formats (CSV) go by suffix alone, and so does a
   MAVLink ``.tlog`` (no magic: its reader checks that a frame follows the 8-byte stamp).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING

from ilctool.errors import LogFormatError

if TYPE_CHECKING:
    from ilctool.io.readers.base import LogReader

__all__ = ["READERS", "MAGIC", "SUFFIXES", "detect_format", "read_head", "reader_class",
           "register"]

#: format name -> "module:Class" of its reader.
READERS: dict[str, str] = {
    "mcap": "ilctool.io.readers.mcap_reader:McapReader",
    "rosbag2": "ilctool.io.readers.rosbag2:Rosbag2Reader",
    "rosbag2-mcap": "ilctool.io.readers.rosbag2:Rosbag2Reader",
    "rosbag1": "ilctool.io.readers.rosbag1:Rosbag1Reader",
    "ulog": "ilctool.io.readers.ulog:UlogReader",
    "csv": "ilctool.io.readers.tabular:CsvReader",
    "parquet": "ilctool.io.readers.tabular:ParquetReader",
    "cfusd": "ilctool.io.readers.cfusd:CfusdReader",
    "cfusd-unclosed": "ilctool.io.readers.cfusd:CfusdUnclosedReader",
    "dataflash": "ilctool.io.readers.ardupilot:DataFlashReader",
    "tlog": "ilctool.io.readers.mavlink_tlog:TlogReader",
}

#: leading bytes -> format name.
MAGIC: dict[bytes, str] = {
    b"\x89MCAP0\r\n": "mcap",
    b"#ROSBAG V2.0": "rosbag1",
    b"ULog\x01\x12\x35": "ulog",
    b"PAR1": "parquet",
    b"\xbc\x01\x00": "cfusd",
    b"\xbc\x02\x00": "cfusd",
    b"\xa3\x95": "dataflash",  # ArduPilot DataFlash: every message starts 0xA3 0x95
}

#: lower-case file suffix -> format name.
SUFFIXES: dict[str, str] = {
    ".mcap": "mcap",
    ".bag": "rosbag1",
    ".ulg": "ulog",
    ".ulog": "ulog",
    ".csv": "csv",
    ".csv.gz": "csv",
    ".csv.zst": "csv",
    ".csv.zstd": "csv",
    ".csv.bz2": "csv",
    ".csv.lz4": "csv",
    ".parquet": "parquet",
    ".pq": "parquet",
    ".bin": "dataflash",
    ".tlog": "tlog",  # no magic: the reader checks a MAVLink frame follows the 8-byte stamp
}

#: rosbag2 ``storage_identifier`` -> format name.
_STORAGE_IDS: dict[str, str] = {"sqlite3": "rosbag2", "mcap": "rosbag2-mcap"}

_HUMAN = {"mcap": "MCAP", "rosbag1": "ROS 1 bag", "ulog": "PX4 ULog", "parquet": "Parquet",
          "dataflash": "ArduPilot DataFlash"}


def register(
    fmt: str,
    target: str,
    *,
    suffixes: tuple[str, ...] = (),
    magic: bytes | None = None,
) -> None:
    """Add (or replace) a reader: ``target`` is ``"module:Class"`` of a LogReader subclass."""
    if ":" not in target:
        raise ValueError(f"reader target must be 'module:Class', not {target!r}")
    READERS[fmt] = target
    for s in suffixes:
        SUFFIXES[s.lower()] = fmt
    if magic:
        MAGIC[magic] = fmt


def _known() -> str:
    return ", ".join(sorted(READERS))


def _detect_directory(path: Path) -> str:
    meta = path / "metadata.yaml"
    if not meta.is_file():
        raise LogFormatError(
            f"{path.name}: a directory without metadata.yaml is not a rosbag2 bag "
            f"(known formats: {_known()})"
        )
    try:
        text = meta.read_text(encoding="utf-8", errors="replace")
    except OSError as err:
        raise LogFormatError(f"{path.name}: cannot read metadata.yaml: {err.strerror}") from None
    storage = None
    for line in text.splitlines():
        key, sep, value = line.strip().partition(":")
        if sep and key == "storage_identifier":
            storage = value.strip().strip("'\"")
            break
    if storage is None:
        raise LogFormatError(f"{path.name}: metadata.yaml has no storage_identifier")
    fmt = _STORAGE_IDS.get(storage)
    if fmt is None:
        raise LogFormatError(
            f"{path.name}: unsupported rosbag2 storage {storage!r} "
            f"(supported: {', '.join(sorted(_STORAGE_IDS))})"
        )
    return fmt


def read_head(path: Path, size: int = 16) -> bytes:
    """The first ``size`` bytes of a log file (fewer when it is shorter), to tell its format.

    Raises
    ------
    LogFormatError
        ``<file>: cannot read: <reason>`` or ``<file>: empty file``.
    """
    try:
        with path.open("rb") as fh:
            head = fh.read(size)
    except OSError as err:
        raise LogFormatError(f"{path.name}: cannot read: {err.strerror}") from None
    if not head:
        raise LogFormatError(f"{path.name}: empty file")
    return head


def detect_format(path: Path | str) -> str:
    """The format name of the log at ``path`` (see the module docstring for the rules).

    Raises
    ------
    LogFormatError
        Missing path, empty file, or no known format; the message lists the known formats and
        the first bytes seen.
    """
    p = Path(path)
    if p.is_dir():
        return _detect_directory(p)
    if not p.exists():
        raise LogFormatError(f"{p.name}: no such file or directory")
    head = read_head(p)
    for magic, fmt in MAGIC.items():
        if head.startswith(magic):
            return fmt
    by_suffix = SUFFIXES.get("".join(p.suffixes[-2:]).lower()) or SUFFIXES.get(p.suffix.lower())
    if by_suffix is not None:
        expected = [m for m, f in MAGIC.items() if f == by_suffix]
        if not expected:
            return by_suffix
        if any(m.startswith(head) for m in expected):
            raise LogFormatError(f"{p.name}: truncated {_HUMAN.get(by_suffix, by_suffix)} file")
        raise LogFormatError(
            f"{p.name}: not a {_HUMAN.get(by_suffix, by_suffix)} file (starts with {head[:8]!r})"
        )
    raise LogFormatError(
        f"{p.name}: unknown log format (starts with {head[:8]!r}); known formats: {_known()}"
    )


def reader_class(fmt: str) -> type[LogReader]:
    """Import and return the reader class registered for ``fmt``."""
    target = READERS.get(fmt)
    if target is None:
        raise LogFormatError(f"unknown log format {fmt!r}; known formats: {_known()}")
    module_name, _, cls_name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise LogFormatError(f"the {fmt} reader is not available: {err}") from None
    return getattr(module, cls_name)
