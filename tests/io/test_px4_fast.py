"""The vectorised px4_msgs path (``fixed_layout`` / ``decode_px4``): CDR layouts from
the definition stored in the log, results identical to the per-message rosbags path (on both
``px4_msgs`` releases, both byte orders, MCAP and rosbag2), and corrupt payloads ending as
``CdrError`` / ``LogFormatError`` only."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilctool.errors import LogFormatError
from ilctool.io.readers import open_log
from ilctool.io.ros.decode import Decoded
from ilctool.io.ros.dispatch import decode_batch
from ilctool.io.ros.fallback import decode_objects, deserializer
from ilctool.io.ros.layouts import decode_px4, fixed_layout
from ilctool.io.ros.payloads import CdrError, Payloads
from ilctool.io.ros.px4_releases import RELEASES, TSP, VLP
from tests.workflows.test_fit_px4_ros2 import (
    Flight,
    _message,
    _messages,
    _store,
    _write_mcap,
    _write_rosbag2,
)

FUZZ = settings(max_examples=60, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])

#: (release, msgtype) -> definition text
DEFS = {(rel, VLP): RELEASES[rel][0] for rel in RELEASES} | {
    (rel, TSP): RELEASES[rel][2] for rel in RELEASES}


def _slow(msgtype: str, definition: str, payloads: Payloads) -> Decoded:
    """The per-message reference: rosbags objects from the same definition."""
    deser = deserializer(msgtype, definition, ros1=False)
    return decode_objects(msgtype, [deser(p) for p in payloads.rows()])


def _assert_same(got: Decoded, want: Decoded) -> None:
    assert got.fields == want.fields
    assert got.rows is None and want.rows is None
    assert got.header_ns is not None and want.header_ns is not None
    assert got.header_ns.dtype == np.int64 == want.header_ns.dtype
    np.testing.assert_array_equal(got.header_ns, want.header_ns)
    assert got.values.dtype == np.float64 and got.values.shape == want.values.shape
    np.testing.assert_array_equal(got.values, want.values)  # NaN == NaN here
    np.testing.assert_array_equal(np.signbit(got.values), np.signbit(want.values))


def _c_offsets(definition: str) -> dict[str, int]:
    """Offsets by the CDR rule written out independently: align each primitive to its size."""
    sizes = {"bool": 1, "uint8": 1, "float32": 4, "float64": 8, "uint64": 8, "uint32": 4}
    out, off = {}, 0
    for line in definition.splitlines():
        words = line.split("#")[0].split()
        if len(words) < 2 or "=" in line.split("#")[0]:
            continue
        typ, name = words[0], words[1]
        base, _, count = typ.partition("[")
        size = sizes[base]
        off = (off + size - 1) // size * size
        out[name] = off
        off += size * (int(count[:-1]) if count else 1)
    out["__size__"] = off
    return out


@pytest.mark.parametrize(("release", "msgtype"), list(DEFS))
def test_layout_matches_rosbags(release, msgtype):
    """Offsets and size from the definition; a message serialised by rosbags with every field
    distinct reads back field by field at those offsets."""
    text = DEFS[(release, msgtype)]
    layout = fixed_layout(msgtype, text)
    assert layout is not None
    ref = _c_offsets(text)
    assert layout.size == ref.pop("__size__")
    assert {k: v[0] for k, v in layout.fields.items()} == ref
    store = _store(*(DEFS[(release, t)] for t in (VLP, TSP)))
    values = {"timestamp": 123_456_789_012, "x": 1.5, "y": -2.25, "z": 3.125, "vx": 0.5,
              "vy": -0.75, "vz": 0.0625, "heading": 0.375,
              "position": np.array([1.5, -2.25, 3.125], np.float32),
              "velocity": np.array([0.5, -0.75, 0.0625], np.float32), "yaw": 0.375}
    fields = {name for name, _ in store.fielddefs[msgtype][1]}
    msg = _message(store, msgtype, **{k: v for k, v in values.items() if k in fields})
    for little in (True, False):
        raw = bytes(store.serialize_cdr(msg, msgtype, little_endian=little))
        assert len(raw) - 4 - layout.size in range(4)
        order = "<" if little else ">"
        for name, (off, typ, shape) in layout.fields.items():
            if name in values:
                kind = {"uint64": "u8", "float32": "f4"}[typ]
                got = np.frombuffer(raw, order + kind, count=shape[0] if shape else 1,
                                    offset=4 + off)
                np.testing.assert_array_equal(got, np.ravel(values[name]))


@pytest.mark.parametrize("release", list(RELEASES))
@pytest.mark.parametrize("fmt", ["mcap", "rosbag2"])
def test_log_read_equals_slow_path(tmp_path, release, fmt):
    """open_log().read on a bridge log equals the per-message path on the same payloads, and
    the readers hand the stored definition to the decoder (the fast path runs)."""
    f = Flight(n_circles=1.5, seed=11)
    topics, store = _messages(f, release, "synced")
    path = (_write_mcap(tmp_path / "px4.mcap", topics) if fmt == "mcap"
            else _write_rosbag2(tmp_path / "px4_bag", topics, store))
    with open_log(path) as log:
        for topic, msgtype, text, _, msgs in topics:
            sig = log.read(topic)
            log_t = np.array([t for t, _ in msgs], np.int64)
            want = _slow(msgtype, text, Payloads.from_bytes([p for _, p in msgs]))
            order = np.argsort(want.header_ns, kind="stable")
            assert sig.msgtype == msgtype and sig.fields == want.fields
            np.testing.assert_array_equal(sig.t_ns, want.header_ns[order])
            np.testing.assert_array_equal(sig.log_time_ns, log_t[order])
            np.testing.assert_array_equal(sig.values, want.values[order])
            _, source = log._source(topic)
            _, batches = log._batches(source, None, None)
            batch = next(iter(batches))
            batches.close()
            assert batch[2].definition == text  # what decode_batch lays the payloads out from
            _assert_same(decode_batch(msgtype, batch[1], ros1=False, topic=topic,
                                          deserialize=batch[2]),
                         _slow(msgtype, text, batch[1]))


@pytest.mark.parametrize(("release", "msgtype"), list(DEFS))
def test_big_endian_and_padding(release, msgtype):
    """Big-endian payloads, and the 0-3 trailing padding bytes rosbags accepts."""
    text = DEFS[(release, msgtype)]
    topics, _ = _messages(Flight(n_circles=0.3, hover_s=0.2, seed=5), release, "sim")
    store = _store(*(DEFS[(release, t)] for t in (VLP, TSP)))
    rows = [p for tp, mt, *_, msgs in topics if mt == msgtype for _, p in msgs]
    objs = [store.deserialize_cdr(p, msgtype) for p in rows]
    big = [bytes(store.serialize_cdr(m, msgtype, little_endian=False)) for m in objs]
    assert big[0][:2] == b"\x00\x00"
    for batch in (big, [p + b"\x00" * (i % 4) for i, p in enumerate(rows)]):
        payloads = Payloads.from_bytes(batch)
        got = decode_px4(msgtype, payloads, text)
        _assert_same(got, _slow(msgtype, text, payloads))
        _assert_same(decode_batch(msgtype, payloads, ros1=False, topic="/t",
                                      definition=text), got)  # no deserialiser needed
    _assert_same(decode_px4(msgtype, Payloads.from_bytes(big), text),
                 decode_px4(msgtype, Payloads.from_bytes(rows), text))


@pytest.mark.parametrize("msgtype", [VLP, TSP])
def test_empty_batch(msgtype):
    text = DEFS[("main", msgtype)]
    empty = Payloads.from_bytes([])
    _assert_same(decode_px4(msgtype, empty, text), _slow(msgtype, text, empty))


_NESTED = """\
uint8 flag
px4_msgs/Vec3f[2] pair
Stamp stamp
float64 heading
float32 x
float32 y
float32 z
float32 vx
float32 vy
float32 vz
uint32 timestamp
================================================================================
MSG: px4_msgs/Vec3f
float32 a
float64 b
uint16 c
================================================================================
MSG: px4_msgs/msg/Stamp
int8 sec
uint64 nanosec
"""


def test_nested_types_and_other_primitives():
    """Nested messages (same-package and qualified names, arrays of them), float64 values and a
    uint32 stamp: offsets follow the CDR rule, values equal the rosbags path."""
    layout = fixed_layout(VLP, _NESTED)
    assert layout is not None
    got = {k: v[0] for k, v in layout.fields.items()}
    assert got == {"flag": 0, "pair.0.a": 4, "pair.0.b": 8, "pair.0.c": 16, "pair.1.a": 20,
                   "pair.1.b": 24, "pair.1.c": 32, "stamp.sec": 34, "stamp.nanosec": 40,
                   "heading": 48, "x": 56, "y": 60, "z": 64, "vx": 68, "vy": 72, "vz": 76,
                   "timestamp": 80}
    assert layout.size == 84
    rng = np.random.default_rng(2)
    raw = rng.integers(0, 256, size=(50, 4 + 84), dtype=np.uint8)
    raw[:, :4] = [0, 1, 0, 0]
    payloads = Payloads(raw, np.full(50, 88, np.int64))
    _assert_same(decode_px4(VLP, payloads, _NESTED), _slow(VLP, _NESTED, payloads))


@pytest.mark.parametrize("change", [
    ("float32 x\n", "string x\n"),  # variable length
    ("float32 vy\n", "float32[] vy\n"),  # sequence
    ("float32 vy\n", "float32[<=3] vy\n"),  # bounded sequence
    ("uint8 flag\n", "string<=8 flag\n"),  # bounded string
    ("Stamp stamp\n", "Missing stamp\n"),  # nested type the text does not define
    ("Stamp stamp\n", "time stamp\n"),  # ROS 1 builtin
    ("float32 x\n", "float32 x  # NED\n\t\n"),  # harmless: still laid out
])
def test_definitions_without_layout_take_the_slow_path(change):
    text = _NESTED.replace(*change)
    layout = fixed_layout(VLP, text)
    assert (layout is not None) == change[1].startswith("float32 x  #")
    if layout is None:
        with pytest.raises(CdrError, match="no fixed layout"):
            decode_px4(VLP, Payloads.from_bytes([b"\x00\x01\x00\x00"]), text)


@pytest.mark.parametrize("text", [
    _NESTED.replace("float32 y\n", ""),  # lacks a field
    _NESTED.replace("float32 y\n", "float32[3] y\n"),  # field of another shape
    _NESTED.replace("float32 y\n", "bool y\n"),  # not a number the fast path reads
    _NESTED.replace("uint32 timestamp\n", "float64 timestamp\n"),
])
def test_unexpected_field_types_raise_cdr_error(text):
    assert fixed_layout(VLP, text) is not None
    raw = Payloads.from_bytes([b"\x00\x01\x00\x00" + bytes(96)])
    with pytest.raises(CdrError):
        decode_px4(VLP, raw, text)


def test_stamp_range():
    """Stamps whose nanoseconds overflow int64 are refused by both paths."""
    text = DEFS[("v1.15", TSP)]
    row = bytearray(b"\x00\x01\x00\x00" + bytes(64))
    for us, ok in ((2**63 // 1000, True), (2**63 // 1000 + 1, False), (2**64 - 1, False)):
        row[4:12] = us.to_bytes(8, "little")
        payloads = Payloads.from_bytes([bytes(row)])
        if ok:
            _assert_same(decode_px4(TSP, payloads, text), _slow(TSP, text, payloads))
            continue
        with pytest.raises(CdrError, match="out of range"):
            decode_px4(TSP, payloads, text)
        with pytest.raises(CdrError):
            decode_batch(TSP, payloads, ros1=False, topic="/t",
                             deserialize=deserializer(TSP, text, ros1=False))


_DESERIALIZERS = {key: deserializer(key[1], text, ros1=False) for key, text in DEFS.items()}


@st.composite
def _payload_batches(draw):
    """A batch of 1-4 payloads of one type: mostly well-formed (plausible stamps and floats,
    NaN / inf / -0.0 among them, either byte order), some of odd lengths or headers."""
    key = draw(st.sampled_from(sorted(DEFS)))
    size = 4 + fixed_layout(key[1], DEFS[key]).size
    header = draw(st.sampled_from([b"\x00\x01\x00\x00"] * 3 + [b"\x00\x00\x00\x00"] * 2 + [
        b"\x00\x01\x07\x09", b"\x01\x00\x00\x00", b"\x00\x02\x00\x00"]))
    order = ">" if header[1] == 0 else "<"
    rows = []
    for _ in range(draw(st.integers(1, 4))):
        length = draw(st.sampled_from([size] * 6 + [0, 2, 4, size - 1, size + 1, size + 3,
                                                    size + 4, size + 8]))
        body = bytearray(draw(st.binary(min_size=size - 4, max_size=size - 4)))
        if draw(st.booleans()):  # plausible floats everywhere after the stamp
            vals = draw(st.lists(st.sampled_from([0.0, -0.0, 1.5, -2.75, np.nan, np.inf,
                                                  -np.inf, 3.0e38]),
                                 min_size=(size - 12) // 4, max_size=(size - 12) // 4))
            body[8:8 + 4 * len(vals)] = np.asarray(vals, order + "f4").tobytes()
        if draw(st.booleans()):  # timestamp (offset 0 in every release) in range
            body[:8] = np.array([draw(st.integers(0, 2**53))], order + "u8").tobytes()
        rows.append((header + bytes(body) + bytes(8))[:length])
    return key, rows


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # inf * 0 in ned_to_zup
@FUZZ
@given(_payload_batches())
def test_fuzz_payloads_fast_equals_slow(case):
    """Arbitrary payload bytes: the fast path either equals the per-message path or raises
    CdrError; decode_batch then gives the slow path's answer or its CdrError."""
    (release, msgtype), rows = case
    text = DEFS[(release, msgtype)]
    deser = _DESERIALIZERS[(release, msgtype)]
    payloads = Payloads.from_bytes(rows)
    try:
        want: Decoded | None = decode_objects(msgtype, [deser(r) for r in rows])
    except Exception:
        want = None
    try:
        fast = decode_px4(msgtype, payloads, text)
    except CdrError:
        fast = None
    if fast is not None:
        assert want is not None
        _assert_same(fast, want)
    try:
        got = decode_batch(msgtype, payloads, ros1=False, topic="/t", deserialize=deser)
    except CdrError as err:
        assert want is None and "/t" in str(err)
    else:
        assert want is not None
        _assert_same(got, want)


def _mcap_with(path: Path, text: str, rows: list[bytes]) -> Path:
    from mcap.writer import CompressionType, Writer

    with path.open("wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE)
        w.start("ros2", "test")
        sid = w.register_schema(VLP, "ros2msg", text.encode())
        cid = w.register_channel("/fmu/out/vehicle_local_position", "cdr", sid)
        for i, raw in enumerate(rows):
            w.add_message(cid, log_time=1000 + i, data=raw, publish_time=1000 + i)
        w.finish()
    return path


@pytest.mark.parametrize("damage", ["truncate", "extend", "header", "empty"])
def test_corrupt_payloads_in_a_log(tmp_path, damage):
    """One damaged message among good ones: a one-line LogFormatError naming the topic."""
    text = DEFS[("main", VLP)]
    topics, _ = _messages(Flight(n_circles=0.2, hover_s=0.1), "main", "synced")
    rows = [p for tp, mt, *_, msgs in topics if mt == VLP for _, p in msgs][:40]
    bad = {"truncate": rows[7][:-5], "extend": rows[7] + bytes(9),
           "header": b"\x00\x05" + rows[7][2:], "empty": b""}[damage]
    path = _mcap_with(tmp_path / "bad.mcap", text, rows[:7] + [bad] + rows[8:])
    with open_log(path) as log, pytest.raises(LogFormatError, match="vehicle_local_position"):
        log.read("/fmu/out/vehicle_local_position")
    with open_log(_mcap_with(tmp_path / "good.mcap", text, rows)) as log:
        assert len(log.read("/fmu/out/vehicle_local_position").t_ns) == 40


@FUZZ
@given(st.data())
def test_fuzz_log_never_other_exceptions(tmp_path_factory, data):
    """Garbled bytes in the payloads of a log: the read succeeds or raises LogFormatError."""
    text = DEFS[("v1.15", VLP)]
    size = 4 + fixed_layout(VLP, text).size
    rows = []
    for i in range(data.draw(st.integers(1, 6))):
        raw = bytearray(b"\x00\x01\x00\x00" + bytes(size - 4))
        raw[4:12] = (1_000_000 + i).to_bytes(8, "little")
        for _ in range(data.draw(st.integers(0, 3))):
            raw[data.draw(st.integers(0, size - 1))] = data.draw(st.integers(0, 255))
        cut = data.draw(st.sampled_from([size, size, size - 3, size + 2, 5]))
        rows.append(bytes(raw[:cut]) + bytes(max(cut - size, 0)))
    path = _mcap_with(tmp_path_factory.mktemp("fuzz") / "f.mcap", text, rows)
    try:
        with open_log(path) as log:
            sig = log.read("/fmu/out/vehicle_local_position")
    except LogFormatError as err:
        assert "\n" not in str(err)
    else:
        assert sig.values.shape == (len(rows), 7)
