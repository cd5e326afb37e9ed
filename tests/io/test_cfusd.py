"""Crazyflie uSD deck logs: the three real Crazyswarm2 flights, written logs, bad input.

The real flights (tests/data/crazyswarm2, MIT, see the README there) are checked against an
independent decode (:func:`tests.cfusd_helpers.decode_usd`, ``struct`` record by record) and
against the trajectory they fly (``figure8.csv`` at the timescale of their info yaml).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilctool.errors import IlcError, LogFormatError, ResourceLimitError, TopicError
from ilctool.io.readers import open_log
from ilctool.io.readers.registry import detect_format
from ilctool.io.topics import preset, resolve_topic_map
from tests.cfusd_helpers import FIXED_ID, Block, Record, decode_usd, header_bytes, usd_log

DATA = Path(__file__).resolve().parent.parent / "data" / "crazyswarm2"
LOGS = ("log182", "log201", "log202")
#: Records in each log (one fixed-frequency block), counted by ``decode_usd``.
COUNTS = {"log182": 3755, "log201": 4118, "log202": 2299}
#: The int16 variables the firmware logs in mm, mm/s, mm/s^2 or mrad/s (its log group docs).
MILLI = {"stateEstimateZ": {"x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az", "rateRoll",
                            "ratePitch", "rateYaw"},
         "ctrltargetZ": {"x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az"}}


def _expected(block: Block, records: list[Record], version: int = 2
              ) -> dict[str, tuple[np.ndarray, list[str], np.ndarray]]:
    """topic -> (t_ns, fields, values) of a fixed-frequency block, from the oracle's decode."""
    mine = [r for r in records if r.block_id == block.block_id]
    t_ns = np.array([r.stamp for r in mine], dtype=np.int64) * (1000 if version == 2 else 10**6)
    out: dict[str, tuple[np.ndarray, list[str], list[np.ndarray]]] = {}
    for i, (name, _) in enumerate(block.variables):
        group, _, field = name.partition(".")
        col = np.array([r.values[i] for r in mine], dtype=np.float64)
        if field in MILLI.get(group, ()):
            col = col / 1000.0
        entry = out.setdefault(group, (t_ns, [], []))
        entry[1].append(field)
        entry[2].append(col)
    return {k: (t, f, np.column_stack(v)) for k, (t, f, v) in out.items()}


@pytest.fixture(scope="module", params=LOGS)
def real(request):
    data = (DATA / request.param).read_bytes()
    version, blocks, records = decode_usd(data)
    return request.param, version, blocks, records


def test_real_logs_equal_the_independent_decode(real):
    name, version, blocks, records = real
    assert version == 2 and [b.block_id for b in blocks] == [FIXED_ID]
    assert len(records) == COUNTS[name]
    expected = _expected(blocks[0], records)
    assert sorted(expected) == ["acc", "ctrlLee", "ctrltargetZ", "locSrv", "stateEstimateZ"]
    assert detect_format(DATA / name) == "cfusd"
    with open_log(DATA / name) as log:
        infos = {i.topic: i for i in log.topics()}
        assert sorted(infos) == sorted(expected)
        for topic, (t_ns, fields, values) in expected.items():
            info = infos[topic]
            assert info.msgtype == "cfusd/fixedFrequency"
            assert (info.count, info.start_ns, info.end_ns) == (COUNTS[name], t_ns[0], t_ns[-1])
            sig = log.read(topic)
            assert sig.fields == tuple(fields)
            np.testing.assert_array_equal(sig.t_ns, t_ns)
            np.testing.assert_array_equal(sig.log_time_ns, t_ns)
            np.testing.assert_array_equal(sig.values, values)
        assert log.metadata() == {"cfusd": {"version": "2", "crc": "ok",
                                            "records": str(COUNTS[name])}}


def test_real_first_and_last_samples_in_metres():
    """Spelled out for log182: raw int16 mm from the bytes -> m; raw floats unchanged."""
    data = (DATA / "log182").read_bytes()
    header_end = 783  # 0xBC, version, count, the one block's 44 variable names
    assert data[header_end - 13 : header_end] == b"locSrv.qw(f)\0"
    first = struct.unpack_from("<HQ6h", data, header_end)
    assert first == (0xFFFF, 48384687, 4, -3, 982, 0, 4, -10)
    last_start = len(data) - 4 - 150  # 10-byte record head + 140 bytes of values
    last = struct.unpack_from("<HQ3h3h3h", data, last_start)
    with open_log(DATA / "log182") as log:
        est, target = log.read("stateEstimateZ"), log.read("ctrltargetZ")
        np.testing.assert_array_equal(est.values[0, :3], np.array([4, -3, 982]) / 1000.0)
        np.testing.assert_array_equal(est.values[-1, :3], np.array(last[2:5]) / 1000.0)
        np.testing.assert_array_equal(target.values[-1, :3], np.array(last[8:11]) / 1000.0)
        assert est.t_ns[0] == 48384687 * 1000 and est.t_ns[-1] == last[1] * 1000
        np.testing.assert_array_equal(est.column("px")[:1], [-3.0])  # not a firmware mm field
        assert log.read("locSrv").column("x")[0] == np.float32(0.004999999888241291)


def _figure8(path: Path):
    """The piecewise 7th-order polynomial trajectory of a Crazyswarm CSV, as t -> (x, y, z)."""
    rows = [line.split(",") for line in path.read_text().splitlines()[1:] if line.strip()]
    table = np.array([[float(v) for v in r[:33]] for r in rows])
    edges = np.concatenate(([0.0], np.cumsum(table[:, 0])))

    def position(t: np.ndarray) -> np.ndarray:
        t = np.clip(t, 0.0, edges[-1])
        k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(table) - 1)
        s = t - edges[k]
        powers = s[:, None] ** np.arange(8)
        return np.column_stack([np.sum(table[k, 1 + 8 * a : 9 + 8 * a] * powers, axis=1)
                                for a in range(3)])

    return edges[-1], position


def _timescale(name: str) -> float:
    info = (DATA / f"info{name[3:]}.yaml").read_text()
    return float(next(line.split(":")[1] for line in info.splitlines()
                      if line.startswith("timescale:")))


@pytest.mark.parametrize("name", LOGS)
def test_real_reference_flies_the_figure_eight_on_the_log_clock(name):
    """The reference (ctrltargetZ, m, on the record clock) is figure8.csv at the info yaml's
    timescale from the log's start, within 3 mm rms: the clock is in seconds, the positions in
    metres. About 14.6 s (timescale 2) or 7.3 s (timescale 1) of the flight is the path."""
    total, position = _figure8(DATA / "figure8.csv")
    assert total == pytest.approx(7.283185)
    scale = _timescale(name)
    with open_log(DATA / name) as log:
        ref, est = log.read("ctrltargetZ"), log.read("stateEstimateZ")
    np.testing.assert_array_equal(ref.t_ns, est.t_ns)  # one clock, one block
    t = (ref.t_ns - ref.t_ns[0]) * 1e-9

    def rms(t0: float, s: float) -> float:
        err = ref.values[:, :2] - position((t - t0) / s)[:, :2]
        return float(np.sqrt(np.mean(err ** 2)))

    offsets = np.arange(-0.05, 0.05, 0.002)
    best = min(offsets, key=lambda t0: rms(t0, scale))
    assert rms(best, scale) < 3e-3
    assert rms(best, scale * 1.05) > 5 * rms(best, scale)
    assert t[-1] > best + total * scale  # the whole path is inside the log
    assert total * scale == pytest.approx({2.0: 14.566, 1.0: 7.283}[scale], abs=1e-3)
    np.testing.assert_allclose(ref.values[:, 2], 1.0, atol=1.5e-3)  # flown at 1 m
    assert np.abs(est.values[:, :2] - ref.values[:, :2]).max() < 0.25  # tracked, in m


def test_preset_crazyflie_resolves_the_roles():
    with open_log(DATA / "log201") as log:
        roles = resolve_topic_map(preset("crazyflie"), [i.topic for i in log.topics()])
    assert roles == {"measured": "stateEstimateZ", "reference": "ctrltargetZ",
                     "pendulum": None, "iteration": None}
    roles = resolve_topic_map(preset("crazyflie"), ["stateEstimate", "ctrltarget", "acc"])
    assert roles["measured"] == "stateEstimate" and roles["reference"] == "ctrltarget"


def test_inspect_describes_the_flight(capsys):
    from ilctool.cli.main import main

    with pytest.raises(SystemExit) as exc:
        main(["inspect", str(DATA / "log182"), "--preset", "crazyflie"])
    out = capsys.readouterr().out
    assert exc.value.code == 0
    assert "format:    cfusd" in out and "duration:  16.372 s (5 topics)" in out
    assert "stateEstimateZ  cfusd/fixedFrequency      3755 msgs    229.29 Hz" in out
    assert "topic map: crazyflie (measured=stateEstimateZ, reference=ctrltargetZ)" in out


# -- written logs ------------------------------------------------------------------------------

_RANGES = {"B": (0, 255), "b": (-128, 127), "H": (0, 65535), "h": (-32768, 32767),
           "I": (0, 2**32 - 1), "i": (-(2**31), 2**31 - 1)}
_NAMES = ("stateEstimateZ.x", "stateEstimateZ.vz", "stateEstimateZ.quat", "ctrltargetZ.y",
          "stateEstimate.x", "acc.z", "gyro.x", "pm.vbat", "x", "stdDev", "id", "a.b.c")


def _value(typ: str) -> st.SearchStrategy:
    if typ in _RANGES:
        return st.integers(*_RANGES[typ])
    width = 32 if typ == "f" else 16
    return st.floats(width=width, allow_nan=False)


@st.composite
def _logs(draw):
    """A log of 1-4 block types (random variables and types) and up to 40 records of them."""
    version = draw(st.sampled_from([1, 2]))
    nblocks = draw(st.integers(1, 4))
    ids = draw(st.lists(st.integers(0, 0xFFFF), min_size=nblocks, max_size=nblocks,
                        unique=True))
    blocks = []
    for k, block_id in enumerate(ids):
        names = draw(st.lists(st.sampled_from(_NAMES), max_size=6, unique=True))
        variables = tuple((n, draw(st.sampled_from("BbHhIife"))) for n in names)
        name = "fixedFrequency" if block_id == FIXED_ID else f"ev{k}"
        blocks.append(Block(block_id, name, variables))
    stamp_max = 2**32 - 1 if version == 1 else 2**53
    records = []
    for _ in range(draw(st.integers(1, 40))):
        b = draw(st.sampled_from(blocks))
        values = tuple(draw(_value(t)) for _, t in b.variables)
        records.append(Record(b.block_id, draw(st.integers(0, stamp_max)), values))
    return version, blocks, records


def _topic_of(block: Block, name: str) -> tuple[str, str]:
    group, dot, field = name.partition(".")
    if not (dot and group and field):
        return block.name, name
    return (group if block.block_id == FIXED_ID else f"{block.name}/{group}"), field


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_logs())
def test_written_logs_read_back_exactly(tmp_path_factory, log):
    version, blocks, records = log
    path = tmp_path_factory.mktemp("usd") / "log00"
    path.write_bytes(usd_log(blocks, records, version))
    unit = 10**6 if version == 1 else 1000
    with open_log(path) as reader:
        assert reader.format == "cfusd"
        present = {i.topic: i for i in reader.topics()}
        expected_topics = set()
        for b in blocks:
            mine = [r for r in records if r.block_id == b.block_id]
            if not mine:
                continue
            order = np.argsort([r.stamp for r in mine], kind="stable")
            t_ns = np.array([mine[i].stamp for i in order], dtype=np.int64) * unit
            for j, (name, typ) in enumerate(b.variables):
                topic, field = _topic_of(b, name)
                expected_topics.add(topic)
                sig = reader.read(topic)
                assert present[topic].count == len(mine) and present[topic].msgtype == (
                    f"cfusd/{b.name}")
                np.testing.assert_array_equal(sig.t_ns, t_ns)
                raw = np.array([mine[i].values[j] for i in order],
                               dtype=np.float32 if typ == "f" else (
                                   np.float16 if typ == "e" else np.int64)).astype(np.float64)
                group = name.partition(".")[0]
                if field in MILLI.get(group, ()) and "." in name:
                    raw = raw / 1000.0
                np.testing.assert_array_equal(sig.column(field), raw)
        assert set(present) == expected_topics


def test_interleaved_blocks_and_version_1(tmp_path):
    """Event records between fixed-frequency ones (runs of every length), ms stamps (v1)."""
    fixed = Block(FIXED_ID, "fixedFrequency", (("stateEstimate.x", "f"), ("pm.vbat", "f")))
    event = Block(3, "estPosition", (("x", "f"), ("stdDev", "e"), ("stateEstimateZ.z", "h")))
    rng = np.random.default_rng(5)
    records = []
    for k in range(3000):
        if rng.random() < 0.3:
            records.append(Record(3, k, (0.5 * k, 0.25, k % 3000)))
        records.append(Record(FIXED_ID, k, (float(k), 3.7)))
    path = tmp_path / "log07"
    path.write_bytes(usd_log([fixed, event], records, version=1))
    with open_log(path) as log:
        assert sorted(i.topic for i in log.topics()) == ["estPosition",
                                                         "estPosition/stateEstimateZ",
                                                         "pm", "stateEstimate"]
        x = log.read("stateEstimate")
        np.testing.assert_array_equal(x.column("x"), np.arange(3000.0))
        np.testing.assert_array_equal(x.t_ns, np.arange(3000) * 10**6)
        ev = [r for r in records if r.block_id == 3]
        pos = log.read("estPosition")
        assert pos.fields == ("x", "stdDev") and len(pos) == len(ev)
        np.testing.assert_array_equal(pos.column("x"), [r.values[0] for r in ev])
        z = log.read("estPosition/stateEstimateZ", start_ns=10**9, end_ns=2 * 10**9)
        keep = [r for r in ev if 1000 <= r.stamp < 2000]
        np.testing.assert_array_equal(z.column("z"), [r.values[2] / 1000.0 for r in keep])
        with pytest.raises(TopicError, match="log07: no topic 'kalman'; topics present: "
                                             "estPosition, estPosition/stateEstimateZ, pm"):
            log.read("kalman")


# -- a log that was not closed, bad CRC --------------------------------------------------------

_FIXED = Block(FIXED_ID, "fixedFrequency", (("stateEstimateZ.x", "h"), ("acc.z", "f")))
_EVENT = Block(7, "estTOF", (("distance", "f"),))
_RECORDS = ([Record(FIXED_ID, 1000 + 4 * k, (k, 1.0)) for k in range(3)] + [Record(7, 1010, (0.5,))]
            + [Record(FIXED_ID, 1000 + 4 * k, (k, 1.0)) for k in range(3, 6)])
_GOOD = usd_log([_FIXED, _EVENT], _RECORDS)
_HEADER = len(header_bytes([_FIXED, _EVENT]))
_HEADER_FIXED = len(header_bytes([_FIXED]))


def _write(tmp_path: Path, data: bytes, name: str = "log00") -> Path:
    p = tmp_path / name
    p.write_bytes(data)
    return p


def _one_line_error(path: Path, fmt: str | None = None) -> str:
    with pytest.raises(LogFormatError) as err:
        with open_log(path, fmt) as log:
            for info in log.topics():
                log.read(info.topic)
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"{path.name}: "), text
    return text


def test_bad_crc_is_refused_and_unclosed_reads_the_complete_records(tmp_path):
    bad = bytearray(_GOOD)
    bad[-1] ^= 0xFF
    text = _one_line_error(_write(tmp_path, bytes(bad)))
    assert "CRC-32" in text and "--format cfusd-unclosed" in text
    flipped = bytearray(_GOOD)
    flipped[_HEADER + 12] ^= 1  # a value: only the CRC notices
    assert "CRC-32" in _one_line_error(_write(tmp_path, bytes(flipped)))
    # power lost while logging: no CRC, the final record cut after 5 of its 16 bytes
    cut = usd_log([_FIXED, _EVENT], _RECORDS, crc=False)[:-11]
    p = _write(tmp_path, cut)
    assert "CRC-32" in _one_line_error(p)
    with open_log(p, "cfusd-unclosed") as log:
        assert log.metadata()["cfusd"] == {"version": "2", "crc": "mismatch", "records": "6",
                                           "dropped_bytes": "5"}
        np.testing.assert_array_equal(log.read("stateEstimateZ").column("x"),
                                      np.arange(5) / 1000.0)
        assert log.read("estTOF").column("distance").tolist() == [0.5]
    # an undeclared block id where a record should start: the records before it
    damaged = usd_log([_FIXED, _EVENT], _RECORDS[:2], crc=False) + b"\x09\x00" + b"\0" * 30
    with open_log(_write(tmp_path, damaged, "damaged"), "cfusd-unclosed") as log:
        assert log.metadata()["cfusd"]["dropped_bytes"] == "32"
        assert len(log.read("stateEstimateZ")) == 2
    with open_log(_write(tmp_path, _GOOD, "closed"), "cfusd-unclosed") as log:
        assert log.metadata()["cfusd"]["crc"] == "ok" and len(log.read("estTOF")) == 1


def test_every_truncation_is_one_line(tmp_path):
    """Cut at every byte (inside the magic, version, count, ids, names, counts, variable
    names, record heads and values, the CRC): one line from ``cfusd``; ``cfusd-unclosed``
    reads the complete records of any cut after the header."""
    sizes = [len(usd_log([_FIXED, _EVENT], _RECORDS[:k], crc=False))
             for k in range(len(_RECORDS) + 1)]
    for n in range(1, len(_GOOD)):
        p = _write(tmp_path, _GOOD[:n])
        if n < 3:
            with pytest.raises(LogFormatError, match="unknown log format"):
                open_log(p)
            continue
        _one_line_error(p)
        if n < _HEADER:
            assert "truncated header" in _one_line_error(p, "cfusd-unclosed")
        elif (whole := max(k for k, s in enumerate(sizes) if s <= n)) == 0:
            assert "no records" in _one_line_error(p, "cfusd-unclosed")
        else:
            with open_log(p, "cfusd-unclosed") as log:
                assert int(log.metadata()["cfusd"]["records"]) == whole


def _crc(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


@pytest.mark.parametrize("data, match", [
    (b"\xbc\x02\x00\x01\x00", "truncated header (declares 1 block types"),
    (b"\xbc\x03\x00\x01\x00" + b"\0" * 20, "unsupported uSD deck log version 3"),
    (b"\xbc\x02\x00\x00\x00" + b"\0" * 20, "declares no block types"),
    (b"\xbc\x02\x00\xff\xff" + b"\0" * 40, "declares 65535 block types, the file holds at most 6"),
    (b"\xbc\x02\x00\x01\x00\xff\xffab\0\xff\xff" + b"x(f)\0" * 3,
     "block ab declares 65535 variables, the file holds at most 3"),
    (b"\xbc\x02\x00\x01\x00\xff\xff" + b"a" * 5000, "block name at byte 7 is longer than 1024"),
    (b"\xbc\x02\x00\x01\x00\xff\xff\0\0\0\0", "not a printable ASCII name"),
    (b"\xbc\x02\x00\x01\x00\xff\xffab\0\x01\x00x(q)\0", "'x(q)' of block ab is not 'name(T)'"),
    (b"\xbc\x02\x00\x02\x00\x01\x00ab\0\x00\x00\x01\x00cd\0\x00\x00",
     "two block types have the id 1"),
    (b"\xbc\x02\x00\x02\x00\x01\x00ab\0\x00\x00\x02\x00ab\0\x00\x00",
     "two block types have the name 'ab'"),
    (b"\xbc\x02\x00\x01\x00\xff\xffab\0\x02\x00a.x(f)\0a.x(h)\0", "lists variable a.x twice"),
    (b"\xbc\x02\x00\x02\x00\xff\xffab\0\x01\x00acc.x(f)\0\x01\x00acc\0\x01\x00x(f)\0",
     "topic name 'acc' is given by two blocks"),
    (_crc(header_bytes([_FIXED]) + b"\x01\x00" + b"\0" * 14),
     f"at byte {_HEADER_FIXED} block id 0x0001 is not declared"),
    (_crc(header_bytes([_FIXED]) + b"\xff\xff" + b"\0" * 10), "a record runs into the CRC"),
    (_crc(header_bytes([_FIXED]) + b"\xff\xff" + b"\xff" * 8 + b"\0" * 6),
     "timestamp of block 0xffff is out of range"),
    (_crc(header_bytes([_FIXED])), "holds no records"),
])
def test_bad_header_and_records(tmp_path, data, match):
    assert match in _one_line_error(_write(tmp_path, data), "cfusd")


def test_empty_random_and_foreign_bytes(tmp_path):
    assert "empty file" in _one_line_error(_write(tmp_path, b""))
    assert "empty file" in _one_line_error(_write(tmp_path, b""), "cfusd")
    rng = np.random.default_rng(11)
    for k in range(200):
        tail = rng.integers(0, 256, size=int(rng.integers(0, 300)), dtype=np.uint8).tobytes()
        head = (b"\xbc\x02\x00", b"\xbc\x01\x00", b"")[k % 3]
        p = _write(tmp_path, head + tail, f"r{k}")
        with pytest.raises(IlcError) as err:  # "unknown log format" without the magic
            with open_log(p, None if head else "cfusd") as log:
                for info in log.topics():
                    log.read(info.topic)
        assert "\n" not in str(err.value)
    assert "not a Crazyflie uSD deck log" in _one_line_error(_write(tmp_path, b"PK\x03\x04"),
                                                             "cfusd")


def test_budgets_bound_the_file_and_the_header(tmp_path, monkeypatch):
    """``parsed_bytes`` (M/4) bounds the file, ``table_rows`` (M/4 KiB) the declared names."""
    monkeypatch.setenv("ILCTOOL_MAX_MEMORY", "1M")  # parsed_bytes 256 KiB, table_rows 256
    records = [Record(FIXED_ID, k, (k, 1.0)) for k in range(20_000)]  # 320 KB
    p = _write(tmp_path, usd_log([_FIXED], records))
    with pytest.raises(ResourceLimitError, match="log00: the uSD deck log .* exceeds the "
                                                 "parsed_bytes limit of 256 KiB"):
        open_log(p)
    many = Block(FIXED_ID, "fixedFrequency", tuple((f"g.v{i}", "B") for i in range(300)))
    p = _write(tmp_path, usd_log([many], [Record(FIXED_ID, 0, (0,) * 300)]), "wide")
    with pytest.raises(ResourceLimitError, match="wide: variables declared: 300 exceeds the "
                                                 "table_rows limit of 256"):
        open_log(p)
    monkeypatch.delenv("ILCTOOL_MAX_MEMORY")
    with open_log(p) as log:
        assert log.read("g").values.shape == (1, 300)
