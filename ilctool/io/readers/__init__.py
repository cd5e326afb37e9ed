"""Log readers behind one interface: :func:`open_log` picks the reader by suffix and magic.

>>> with open_log("flight.mcap") as log:          # doctest: +SKIP
...     pose = log.read("/vehicle/pose")
...     pose.column("x")

Formats (see :mod:`ilctool.io.readers.registry`): ``mcap``, ``rosbag2`` (sqlite3 bag
directory), ``rosbag2-mcap`` (mcap bag directory), ``rosbag1``, ``ulog``, ``csv``, ``parquet``.
"""

from __future__ import annotations

from pathlib import Path

from ilctool.io.frames import NED_TO_ZUP, ned_to_zup, ned_yaw_to_zup
from ilctool.io.readers.base import LogReader
from ilctool.io.readers.registry import READERS, detect_format, reader_class, register

__all__ = [
    "NED_TO_ZUP",
    "READERS",
    "LogReader",
    "detect_format",
    "ned_to_zup",
    "ned_yaw_to_zup",
    "open_log",
    "reader_class",
    "register",
]


def open_log(path: Path | str, fmt: str | None = None) -> LogReader:
    """Open the log at ``path`` with the reader of ``fmt`` (detected when ``None``).

    Raises
    ------
    LogFormatError
        Unknown, empty, truncated or corrupt log (the message names the file and the problem).
    """
    p = Path(path)
    name = detect_format(p) if fmt is None else fmt
    cls = reader_class(name)
    if fmt is not None and not p.exists():
        from ilctool.errors import LogFormatError

        raise LogFormatError(f"{p.name}: no such file or directory")
    return cls(p)
