"""Write real ArduPilot DataFlash logs and MAVLink telemetry logs for the tests.

DataFlash: pymavlink has a DataFlash reader but no writer, so the bytes are built the way
pymavlink's ``DFReader`` reads them: every message is ``0xA3 0x95 <type>`` plus the payload
packed with the ``struct`` layout pymavlink's own :class:`pymavlink.DFReader.DFFormat` derives
from the format string (``msg_struct``); formats are declared by ``FMT`` messages (type 0x80,
``BBnNZ``: type, length, name, format, columns), as ArduPilot's logger writes them. Every test
reads the file back through pymavlink.

tlog: each record is an 8-byte big-endian unix time in microseconds followed by one MAVLink
frame, written by pymavlink's ``mavutil.mavlink_connection(path, write=True)`` (the frame
packed by pymavlink's ``common`` dialect classes).
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

__all__ = ["DataFlashWriter", "PSCX_COLUMNS", "write_psc_log", "write_tlog"]

HEAD = b"\xa3\x95"
FMT_TYPE = 0x80


def _fmt_struct(fmt: str) -> str:
    from pymavlink.DFReader import DFFormat

    return DFFormat(0, "X", 0, fmt, ",".join("c" * len(fmt))).msg_struct


class DataFlashWriter:
    """Builds a DataFlash log in memory: declare formats, append messages, write the bytes."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.formats: dict[str, tuple[int, str, str]] = {}
        self._fmt_struct = _fmt_struct("BBnNZ")
        self.fmt(FMT_TYPE, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")

    def fmt(self, mtype: int, name: str, fmt: str, columns: str, *,
            length: int | None = None) -> None:
        """Declare message ``name`` (type id ``mtype``); ``length`` overrides the true size."""
        size = 3 + struct.calcsize(_fmt_struct(fmt))
        self.formats[name] = (mtype, _fmt_struct(fmt), fmt)
        self.parts.append(HEAD + bytes([FMT_TYPE]) + struct.pack(
            self._fmt_struct, mtype, size if length is None else length, name.encode(),
            fmt.encode(), columns.encode()))

    def msg(self, name: str, *values: object) -> None:
        """Append one message of the declared format ``name`` (raw values, as logged)."""
        mtype, layout, fmt = self.formats[name]
        vals = [v.encode() if isinstance(v, str) else v for v in values]
        self.parts.append(HEAD + bytes([mtype]) + struct.pack(layout, *vals))

    def raw(self, data: bytes) -> None:
        """Append bytes as they are (damage, garbage)."""
        self.parts.append(data)

    def data(self) -> bytes:
        return b"".join(self.parts)

    def write(self, path: Path) -> Path:
        path.write_bytes(self.data())
        return path


#: The columns of ArduPilot's PSCN/PSCE/PSCD (libraries/AC_AttitudeControl/LogStructure.h,
#: format ``Qfffffffff``): time, desired, target and actual position, velocities, accelerations.
PSCX_COLUMNS = ("TimeUS", "DP{a}", "TP{a}", "P{a}", "DV{a}", "TV{a}", "V{a}", "DA{a}", "TA{a}",
                "A{a}")


def write_psc_log(path: Path, t_s: np.ndarray, target_ned: np.ndarray, actual_ned: np.ndarray,
                  *, target_vel_ned: np.ndarray | None = None,
                  actual_vel_ned: np.ndarray | None = None, mode: int = 7,
                  extra: Iterable[bytes] = ()) -> Path:
    """A Copter DataFlash log with PSCN/PSCE/PSCD at ``t_s`` (s since boot), NED, m and m/s.

    PSCE and PSCD follow PSCN a few microseconds later, as ArduPilot writes them (one
    ``micros64()`` per message). ``mode`` goes into a MODE message (7: CIRCLE, 4: GUIDED).
    """
    w = DataFlashWriter()
    w.fmt(0x81, "MSG", "QZ", "TimeUS,Message")
    w.fmt(0x82, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn")
    for i, axis in enumerate("NED"):
        w.fmt(0x90 + i, f"PSC{axis}", "Qfffffffff",
              ",".join(c.format(a=axis) for c in PSCX_COLUMNS))
    w.msg("MSG", 1000, "ArduCopter V4.6.0 (test)")
    us0 = max(0, int(round(t_s[0] * 1e6)) - 1000)
    w.msg("MODE", us0, mode, mode, 1)
    zeros = np.zeros_like(target_ned)
    tv = zeros if target_vel_ned is None else target_vel_ned
    av = zeros if actual_vel_ned is None else actual_vel_ned
    for k in range(len(t_s)):
        us = int(round(t_s[k] * 1e6))
        for i, axis in enumerate("NED"):
            w.msg(f"PSC{axis}", us + 3 * i, target_ned[k, i], target_ned[k, i],
                  actual_ned[k, i], tv[k, i], tv[k, i], av[k, i], 0.0, 0.0, 0.0)
    for b in extra:
        w.raw(b)
    return w.write(path)


def write_tlog(path: Path, t_s: np.ndarray, target_ned: np.ndarray, actual_ned: np.ndarray,
               *, target_vel_ned: np.ndarray | None = None, t0_unix_s: float = 1.7e9,
               boot_offset_ms: int = 0) -> Path:
    """A tlog with LOCAL_POSITION_NED (actual) and POSITION_TARGET_LOCAL_NED (target) at
    ``t_s`` (s since boot), plus a HEARTBEAT per second, written by pymavlink."""
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import common as mavlink2

    mav_file = mavutil.mavlogfile(str(path), write=True)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    tv = np.zeros_like(target_ned) if target_vel_ned is None else target_vel_ned
    last_hb = -1.0

    def record(msg: object, t: float) -> None:
        buf = msg.pack(mav)  # type: ignore[attr-defined]
        us = int(round((t0_unix_s + t) * 1e6))
        mav_file.write(struct.pack(">Q", us) + buf)

    for k in range(len(t_s)):
        t = float(t_s[k])
        ms = int(round(t * 1e3)) + boot_offset_ms
        if t - last_hb >= 1.0:
            record(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 4, 4, 3), t)
            last_hb = t
        record(mavlink2.MAVLink_local_position_ned_message(
            ms, *(float(v) for v in actual_ned[k]), 0.0, 0.0, 0.0), t)
        record(mavlink2.MAVLink_position_target_local_ned_message(
            ms, 1, 0b0000_1111_1100_0000, *(float(v) for v in target_ned[k]),
            *(float(v) for v in tv[k]), 0.0, 0.0, 0.0, 0.0, 0.0), t + 1e-4)
    mav_file.close()
    return path


def ned_circle(t_s: np.ndarray, radius: float, omega: float, center_ned: Sequence[float],
               ) -> np.ndarray:
    """A horizontal circle in NED: north = cN + R cos(wt), east = cE + R sin(wt), down fixed."""
    n = center_ned[0] + radius * np.cos(omega * t_s)
    e = center_ned[1] + radius * np.sin(omega * t_s)
    return np.column_stack([n, e, np.full_like(t_s, center_ned[2])])
