"""Hostile ArduPilot logs: DataFlash and tlog files that are truncated, random, declare absurd
message lengths or are mostly garbage. Each ends as one line (exit 1) or reads what is intact,
within 1 GiB of address space and 30 s (``python -m ilctool inspect`` in a capped subprocess;
the cheap cases in process).

What pymavlink 2.4.50 does on these, unguarded: a format whose declared length is not what its
format string packs makes ``DFReader`` recurse from message to message into a
``RecursionError``; an unknown format character raises a bare ``Exception``; its compiled
indexer prints a "bad header" line per damaged byte on file descriptor 2; its tlog index
(``mavmmaplog``) steps through garbage one Python iteration per byte (20 MB took minutes).
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from ilctool.errors import IlcError, LogFormatError, ResourceLimitError
from ilctool.io.readers import open_log
from tests.ardupilot_helpers import DataFlashWriter, ned_circle, write_psc_log, write_tlog
from tests.hostile._run import assert_one_line_error, run_capped


@pytest.fixture(scope="module")
def good(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("ap")
    t = 1.0 + np.arange(0.0, 8.0, 0.02)
    target = ned_circle(t, 3.0, 1.0, (0.0, 0.0, -5.0))
    actual = ned_circle(t - 0.1, 2.9, 1.0, (0.0, 0.0, -5.0))
    return {"bin": write_psc_log(d / "good.bin", t, target, actual),
            "tlog": write_tlog(d / "good.tlog", t, target, actual)}


def _read_all(path: Path) -> None:
    with open_log(path) as log:
        for info in log.topics():
            log.read(info.topic)


@pytest.mark.parametrize("kind", ["bin", "tlog"])
def test_truncated_anywhere_reads_or_refuses_in_one_line(good, tmp_path, kind):
    data = good[kind].read_bytes()
    rng = np.random.default_rng(1)
    cuts = sorted({1, 2, 3, 8, 9, 17, 89, 90, 200, *rng.integers(1, len(data), 40).tolist()})
    for cut in cuts:
        p = tmp_path / f"cut{cut}.{kind}"
        p.write_bytes(data[:cut])
        try:
            _read_all(p)
        except IlcError as err:
            assert "\n" not in str(err) and str(err).startswith(f"cut{cut}.{kind}: "), err


def _fmt_log(length: int, fmt: str = "Qf", n: int = 2000) -> bytes:
    w = DataFlashWriter()
    w.fmt(0x10, "BAD", fmt, "TimeUS,V", length=length)
    for i in range(n):
        w.raw(b"\xa3\x95\x10" + struct.pack("<Qf", i, 1.0))
    return w.data()


@pytest.mark.parametrize("length, message", [
    (0, "DataFlash log holds no data messages"),  # pymavlink's indexer drops the FMT
    (2, "DataFlash log holds no data messages"),
    (3, "FMT of message 'BAD' declares a length of 3 bytes, but its format 'Qf' packs 15"),
    (8, "FMT of message 'BAD' declares a length of 8 bytes, but its format 'Qf' packs 15"),
    (255, "FMT of message 'BAD' declares a length of 255 bytes, but its format 'Qf' packs 15"),
])
def test_fmt_declaring_absurd_lengths(tmp_path, length, message):
    p = tmp_path / f"len{length}.bin"
    p.write_bytes(_fmt_log(length))
    with pytest.raises(LogFormatError, match=f"len{length}.bin: {message}"):
        _read_all(p)


def test_unknown_format_character(tmp_path):
    p = tmp_path / "char.bin"
    w = DataFlashWriter()
    w.raw(b"\xa3\x95\x80" + struct.pack("<BB4s16s64s", 0x10, 15, b"BAD", b"Qy", b"TimeUS,V"))
    w.raw(b"\xa3\x95\x10" + struct.pack("<Qf", 1, 1.0))
    p.write_bytes(w.data())
    with pytest.raises(LogFormatError, match=r"char.bin: unreadable DataFlash log: corrupt or "
                                             r"truncated data \(Exception: Unsupported format "
                                             r"char: 'y' in message BAD\)"):
        _read_all(p)


def test_random_bytes_after_the_magic_one_quiet_line(tmp_path):
    """pymavlink's indexer prints to fd 2 from C; the reader silences it: one line."""
    p = tmp_path / "random.bin"
    p.write_bytes(b"\xa3\x95\x80" + np.random.default_rng(0).bytes(4_000_000))
    proc = run_capped(["inspect", p], cwd=tmp_path)
    assert_one_line_error(proc, "random.bin: unreadable DataFlash log")


def test_damage_inside_a_log_is_skipped_quietly(good, tmp_path):
    data = bytearray(good["bin"].read_bytes())
    rng = np.random.default_rng(2)
    data[5000:9000] = rng.bytes(4000)  # 4 kB of garbage mid-file
    p = tmp_path / "damaged.bin"
    p.write_bytes(bytes(data))
    proc = run_capped(["inspect", p], cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip() == "", proc.stderr[:500]  # no "bad header ..." lines
    assert "PSC/target" in proc.stdout


def test_more_headers_than_the_index_may_hold(tmp_path):
    """Every 0xA3 0x95 is a message pymavlink would hold an offset (a Python int, 40 bytes)
    for: counted first; 1.2 million are 46 MiB of index, over parsed_bytes = 16 MiB at 64M."""
    w = DataFlashWriter()
    w.fmt(0x10, "E", "", "")  # a 3-byte message: nothing but its header
    w.raw(b"\xa3\x95\x10" * 1_200_000)
    p = tmp_path / "headers.bin"
    p.write_bytes(w.data())
    proc = run_capped(["inspect", p], cwd=tmp_path, env={"ILCTOOL_MAX_MEMORY": "64M"})
    assert_one_line_error(proc, "headers.bin: pymavlink's index of the DataFlash messages "
                          "(1,200,002 headers, 40 bytes each)", "parsed_bytes limit of 16 MiB")


def test_huge_tlog_of_garbage_is_refused_in_bounded_time(good, tmp_path):
    """One valid record, then 40 MB of random bytes: the resynchronisation budget
    (``loop_items``) ends it."""
    p = tmp_path / "garbage.tlog"
    first = good["tlog"].read_bytes()[:200]
    with p.open("wb") as fh:
        fh.write(first)
        rng = np.random.default_rng(3)
        for _ in range(10):
            fh.write(rng.bytes(4_000_000))
    proc = run_capped(["inspect", p], cwd=tmp_path, timeout_s=60)
    assert_one_line_error(proc, "garbage.tlog: resynchronisations over damaged tlog bytes",
                          "loop_items limit")


def test_tlog_with_damage_keeps_the_intact_records(good, tmp_path):
    data = bytearray(good["tlog"].read_bytes())
    rng = np.random.default_rng(4)
    data[3000:3500] = rng.bytes(500)
    p = tmp_path / "damaged.tlog"
    p.write_bytes(bytes(data))
    with open_log(p) as log:
        n = {i.topic: i.count for i in log.topics()}
        pos = log.read("LOCAL_POSITION_NED")
    assert 380 <= n["LOCAL_POSITION_NED"] <= 400 and len(pos) >= 380


def test_tlog_of_only_garbage(tmp_path):
    p = tmp_path / "g.tlog"
    p.write_bytes(b"\x00" * 8 + b"\xfe" + np.random.default_rng(5).bytes(100_000))
    with pytest.raises((LogFormatError, ResourceLimitError), match="g.tlog: "):
        _read_all(p)


def test_wide_messages_are_unpacked_within_the_budget(tmp_path, monkeypatch):
    """90 000 messages of 16 columns (a FMT's most): 17.9 MB unpacked, over parsed_bytes =
    16 MiB at 64M; read under the default budget."""
    w = DataFlashWriter()
    cols = ",".join(["TimeUS", *(f"V{i}" for i in range(15))])
    w.fmt(0x20, "WIDE", "Q" + "f" * 15, cols)
    row = struct.pack("<" + "f" * 15, *range(15))
    w.raw(b"".join(b"\xa3\x95\x20" + struct.pack("<Q", 1000 * i) + row for i in range(90_000)))
    p = w.write(tmp_path / "wide.bin")
    monkeypatch.setenv("ILCTOOL_MAX_MEMORY", "64M")
    with open_log(p) as log:
        assert [i.count for i in log.topics()] == [90_000]
        with pytest.raises(ResourceLimitError, match=r"wide.bin: the 90,000 messages of WIDE "
                                                     r"unpacked: 17.08 MiB exceeds the "
                                                     r"parsed_bytes limit of 16 MiB"):
            log.read("WIDE")
    monkeypatch.delenv("ILCTOOL_MAX_MEMORY")
    with open_log(p) as log:
        sig = log.read("WIDE")
    assert sig.values.shape == (90_000, 16) and sig.column("V14")[-1] == 14.0
