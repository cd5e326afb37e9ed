"""Log readers behind one interface: :func:`open_log` picks the reader by suffix and magic.

>>> with open_log("flight.mcap") as log:          # doctest: +SKIP
...     pose = log.read("/vehicle/pose")
...     pose.column("x")

Formats (see :mod:`ilctool.io.readers.registry`): ``mcap``, ``rosbag2`` (sqlite3 bag
directory), ``rosbag2-mcap`` (mcap bag directory), ``rosbag1``, ``ulog``, ``csv``, ``parquet``,
``cfusd`` (Crazyflie uSD deck log; ``cfusd-unclosed`` for one that was not closed),
``dataflash`` (ArduPilot, :mod:`~ilctool.io.readers.ardupilot`) and ``tlog`` (MAVLink,
:mod:`~ilctool.io.readers.mavlink_tlog`).
Every other name is imported from its own module: the interface from
:mod:`~ilctool.io.readers.base`, format detection and registration from
:mod:`~ilctool.io.readers.registry`, the NED conversions from :mod:`ilctool.io.frames`.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from ilctool.io.readers.registry import detect_format, reader_class

if TYPE_CHECKING:
    from ilctool.io.readers.base import LogReader

__all__ = ["open_log"]


def open_log(path: Path | str, fmt: str | None = None) -> LogReader:
    """Open the log at ``path`` with the reader of ``fmt`` (detected when ``None``).

    Raises
    ------
    LogFormatError
        Unknown, empty, truncated or corrupt log (the message names the file and the problem).
    """
    from ilctool.errors import LogFormatError
    from ilctool.io.inputs import check_input

    p = check_input(path, what="log", error=LogFormatError)
    name = detect_format(p) if fmt is None else fmt
    cls = reader_class(name)
    if fmt is not None and not p.exists():
        raise LogFormatError(f"{p.name}: no such file or directory")
    return cls(p)
