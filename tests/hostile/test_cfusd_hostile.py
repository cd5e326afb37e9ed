"""Hostile Crazyflie uSD deck logs: ``ilctool inspect`` under 1 GiB of address space and 30 s.

Each file is crafted here (tests/cfusd_helpers.py writes the format) and run through the real
command line in a child process (:func:`tests.hostile._run.run_capped`): absurd declared counts
in a small file, the widest header the format allows, a long walk over alternating blocks,
random bytes behind a valid magic, a real flight cut in half (refused; read with
``--format cfusd-unclosed``).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from tests.cfusd_helpers import FIXED_ID, Block, Record, header_bytes, usd_log
from tests.hostile._run import REPO_ROOT, assert_one_line_error, run_capped

REAL = REPO_ROOT / "tests" / "data" / "crazyswarm2" / "log201"


def _closed(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def _counts_bomb() -> bytes:
    """65535 block types declared, the first declaring 65535 variables: 1 KiB of file."""
    return b"\xbc\x02\x00\xff\xff" + b"\xff\xffab\0\xff\xff" + b"x(f)\0" * 200


def _random_after_magic() -> bytes:
    rng = np.random.default_rng(3)
    return b"\xbc\x02\x00\x01\x00" + rng.integers(0, 256, 1 << 20, dtype=np.uint8).tobytes()


@pytest.mark.parametrize("name, make, pattern", [
    ("bomb", _counts_bomb, "declares 65535 block types, the file holds at most 167"),
    ("noise", _random_after_magic, "not a printable ASCII name"),
    ("half", lambda: REAL.read_bytes()[: len(REAL.read_bytes()) // 2], "CRC-32"),
])
def test_hostile_header_or_data_is_one_line(tmp_path: Path, name, make, pattern) -> None:
    p = tmp_path / name
    p.write_bytes(make())
    assert_one_line_error(run_capped(["inspect", p], tmp_path), f"{name}: ", pattern)


def test_widest_header_and_long_walk_stay_bounded(tmp_path: Path) -> None:
    """65535 variables in one block (the u16 maximum), and 1.2 M records alternating between
    two blocks (the walk's slowest pattern): read in time, described."""
    wide = Block(FIXED_ID, "fixedFrequency", tuple((f"g.v{i}", "B") for i in range(65535)))
    p = tmp_path / "wide"
    p.write_bytes(usd_log([wide], [Record(FIXED_ID, k, (1,) * 65535) for k in range(3)]))
    proc = run_capped(["inspect", p], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "g  cfusd/fixedFrequency         3 msgs" in proc.stdout
    a = Block(FIXED_ID, "fixedFrequency", (("stateEstimate.x", "f"),))
    b = Block(1, "ev", (("y", "h"),))
    pair = struct.pack("<HQf", FIXED_ID, 5, 1.0) + struct.pack("<HQh", 1, 5, 2)
    p = tmp_path / "long"
    p.write_bytes(_closed(header_bytes([a, b]) + pair * 600_000))
    proc = run_capped(["inspect", p], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "stateEstimate  cfusd/fixedFrequency    600000 msgs" in proc.stdout


def test_unclosed_flight_reads_with_its_format(tmp_path: Path) -> None:
    data = REAL.read_bytes()
    p = tmp_path / "cut"
    p.write_bytes(data[: len(data) // 2])
    proc = run_capped(["inspect", p, "--format", "cfusd-unclosed", "--preset", "crazyflie"],
                      tmp_path)
    assert proc.returncode == 0, proc.stderr
    # 783 header bytes, then records of 150 bytes: the half holds 2056 of them and 60 bytes
    assert "stateEstimateZ  cfusd/fixedFrequency      2056 msgs" in proc.stdout
    assert "cfusd: crc=mismatch, dropped_bytes=60, records=2056, version=2" in proc.stdout
