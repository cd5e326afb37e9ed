"""Fuzzing the ROS-format readers: mutated and truncated logs must never let anything but an
IlcError escape open_log / topics / metadata / read / read_strings."""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ilctool.errors import IlcError
from ilctool.io.readers import open_log
from ilctool.io.ros.decode import DECODABLE
from ilctool.io.ros.definitions import MD5, msgdef
from ilctool.io.ros.dispatch import decode_batch
from ilctool.io.ros.encode import encode
from ilctool.io.ros.fallback import deserializer
from ilctool.io.ros.payloads import CdrError, Payloads
from ilctool.io.signals import Recording
from ilctool.io.writers import write_log

from .conftest import CHILD, make_recording

FUZZ = settings(max_examples=40, deadline=None, derandomize=True,
                suppress_health_check=[HealthCheck.too_slow])


def _exercise(path: Path) -> None:
    try:
        with open_log(path) as log:
            log.metadata()
            for info in log.topics():
                if info.msgtype == "std_msgs/msg/String":
                    log.read_strings(info.topic)
                else:
                    for frame in ({CHILD.get(info.topic)} | {None}):
                        try:
                            log.read(info.topic, child_frame=frame, start_ns=0)
                        except IlcError:
                            pass
    except IlcError as err:
        text = str(err)
        assert text and "\n" not in text


def _plain_mcap(path: Path, rec: Recording) -> Path:
    """The recording through the mcap library: uncompressed, no CRCs, so that flipped bytes
    reach the record parser and the message decoders instead of failing a checksum."""
    from mcap.writer import CompressionType, Writer

    with path.open("wb") as fh:
        w = Writer(fh, compression=CompressionType.NONE, enable_crcs=False, chunk_size=600)
        w.start("ros2", "fuzz")
        for td in rec.topics:
            sid = w.register_schema(td.msgtype, "ros2msg", msgdef(td.msgtype).encode())
            cid = w.register_channel(td.topic, "cdr", sid)
            payloads = encode(td)
            for i, t in enumerate(td.log_time_ns.tolist()):
                w.add_message(cid, log_time=t, data=payloads.row(i), publish_time=t)
        for name, values in rec.metadata.items():
            w.add_metadata(name, dict(values))
        w.finish()
    return path


def _plain_bag(path: Path, rec: Recording) -> Path:
    """A ROS 1 bag without compression (rosbags writer)."""
    from rosbags.rosbag1 import Writer

    with Writer(path) as w:
        for td in rec.topics:
            conn = w.add_connection(td.topic, td.msgtype, msgdef=msgdef(td.msgtype, 1),
                                    md5sum=MD5[td.msgtype])
            payloads = encode(td, ros1=True)
            for i, t in enumerate(td.log_time_ns.tolist()):
                w.write(conn, t, payloads.row(i))
    return path


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzzseeds")
    rec = make_recording(n=5, seed=2)
    return {
        "mcap": write_log(root / "w.mcap", rec).read_bytes(),
        "mcap-plain": _plain_mcap(root / "p.mcap", rec).read_bytes(),
        "rosbag1": write_log(root / "w.bag", rec, "rosbag1").read_bytes(),
        "rosbag1-plain": _plain_bag(root / "p.bag", rec).read_bytes(),
        "rosbag2": write_log(root / "bag2", rec, "rosbag2"),
        "rosbag2-mcap": write_log(root / "bag2m", rec, "rosbag2-mcap"),
    }


_SUFFIX = {"mcap": ".mcap", "mcap-plain": ".mcap", "rosbag1": ".bag", "rosbag1-plain": ".bag"}
_FILE_KINDS = list(_SUFFIX)


def _mutate(data: bytes, draw_ops: list[tuple[str, int, int]]) -> bytes:
    buf = bytearray(data)
    for op, a, b in draw_ops:
        if not buf:
            break
        pos = a % len(buf)
        if op == "flip":
            buf[pos] ^= (b % 255) + 1
        elif op == "set":
            buf[pos] = b % 256
        elif op == "truncate":
            del buf[pos:]
        elif op == "delete":
            del buf[pos : pos + 1 + b % 16]
        elif op == "insert":
            buf[pos:pos] = bytes([b % 256]) * (1 + b % 7)
        elif op == "length":  # plant a huge length field
            buf[pos : pos + 8] = (0xFFFFFFFF - b % 1000).to_bytes(8, "little")
    return bytes(buf)


ops = st.lists(
    st.tuples(st.sampled_from(["flip", "set", "truncate", "delete", "insert", "length"]),
              st.integers(0, 2**31), st.integers(0, 2**16)),
    min_size=1, max_size=6,
)


@pytest.mark.parametrize("kind", _FILE_KINDS)
@FUZZ
@given(mutation=ops)
def test_mutated_files(seeds, kind, mutation):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"log{_SUFFIX[kind]}"
        p.write_bytes(_mutate(seeds[kind], mutation))
        _exercise(p)


@pytest.mark.parametrize("kind", _FILE_KINDS)
@FUZZ
@given(cut=st.floats(0.0, 1.0))
def test_truncated_files(seeds, kind, cut):
    data = seeds[kind]
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"log{_SUFFIX[kind]}"
        p.write_bytes(data[: int(cut * len(data))])
        _exercise(p)


@pytest.mark.parametrize("kind", ["rosbag2", "rosbag2-mcap"])
@FUZZ
@given(mutation=ops, target=st.sampled_from(["storage", "metadata"]))
def test_mutated_bag_directories(seeds, kind, mutation, target):
    with tempfile.TemporaryDirectory() as d:
        bag = Path(d) / "bag"
        shutil.copytree(seeds[kind], bag)
        victim = (bag / "metadata.yaml" if target == "metadata"
                  else next(p for p in bag.iterdir() if p.name != "metadata.yaml"))
        victim.write_bytes(_mutate(victim.read_bytes(), mutation))
        _exercise(bag)


@FUZZ
@given(rows=st.lists(st.tuples(st.integers(1, 60), st.binary(min_size=0, max_size=120)),
                     min_size=1, max_size=5))
def test_garbage_blobs_in_sqlite(seeds, rows):
    with tempfile.TemporaryDirectory() as d:
        bag = Path(d) / "bag"
        shutil.copytree(seeds["rosbag2"], bag)
        db = next(bag.glob("*.db3"))
        con = sqlite3.connect(db)
        con.executemany("UPDATE messages SET data = ? WHERE id = ?",
                        [(blob, rid) for rid, blob in rows])
        con.commit()
        con.close()
        _exercise(bag)


_TYPES = [t for t in DECODABLE]


@pytest.mark.parametrize("msgtype", _TYPES)
@pytest.mark.parametrize("ros1", [False, True])
@settings(max_examples=25, deadline=None, derandomize=True)
@given(mutation=ops, count=st.integers(1, 4))
def test_decoders_on_mutated_payloads(msgtype, ros1, mutation, count):
    rec = make_recording(n=4, seed=1)
    td = next(t for t in rec.topics if t.msgtype == msgtype)
    good = encode(td, ros1=ros1).rows()[:count]
    bad = [_mutate(good[0], mutation), *good[1:]]
    batch = Payloads.from_bytes(bad)
    deser = deserializer(msgtype, None, ros1=ros1) if msgtype != "tf2_msgs/msg/TFMessage" \
        or not ros1 else deserializer(msgtype, msgdef(msgtype, 1), ros1=True)
    try:
        dec = decode_batch(msgtype, batch, ros1=ros1, topic="/t",
                               child_frame=CHILD.get(td.topic), deserialize=deser)
    except CdrError:
        return
    assert dec.values.ndim == 2 and dec.values.dtype == np.float64
