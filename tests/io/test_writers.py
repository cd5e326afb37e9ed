"""Log writers: every format and type read back by the third-party readers (mcap + mcap_ros2,
rosbags AnyReader) with the values written; MCAP ros2-profile structure; atomic writes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ilctool.errors import LogFormatError, OutputExistsError
from ilctool.io.ros.definitions import MD5, RIHS01, msgdef
from ilctool.io.ros.encode import ENCODABLE, encode
from ilctool.io.signals import Recording, TopicData
from ilctool.io.writers import FORMATS, QOS_PROFILES_YAML, write_log, write_mcap

from .conftest import (
    CHILD,
    FULL_STATE_MSG,
    LOG_NAMES,
    METADATA,
    has_header,
    make_recording,
    values_of,
)


def _typestore(ros1: bool = False):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1 and "tf2_msgs/msg/TFMessage" not in store.fielddefs:
        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                          "tf2_msgs/msg/TFMessage"))
    store.register(get_types_from_msg(FULL_STATE_MSG, "crazyflie_interfaces/msg/FullState"))
    return store


def _check_topic(td: TopicData, got: list[tuple[int, int | None, list]]) -> None:
    """``got``: (log time, header stamp, values) per message, in file order."""
    got = sorted(got, key=lambda g: g[0])
    assert [g[0] for g in got] == td.log_time_ns.tolist(), td.topic
    if td.msgtype == "std_msgs/msg/String":
        assert [g[2][0] for g in got] == list(td.strings)
        return
    vals = np.array([g[2] for g in got], dtype=np.float64)
    from .conftest import expected_values

    np.testing.assert_array_equal(vals, expected_values(td), err_msg=td.topic)
    if has_header(td.msgtype):
        assert [g[1] for g in got] == td.header_stamp_ns.tolist(), td.topic


# -- third-party readers ------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", list(LOG_NAMES))
def test_rosbags_anyreader_reads_every_type(fmt, ros_logs, ros_recording):
    from rosbags.highlevel import AnyReader

    got: dict[str, list] = {}
    with AnyReader([Path(ros_logs[fmt])], default_typestore=_typestore()) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            stamp, vals = values_of(conn.msgtype, msg, CHILD.get(conn.topic))
            got.setdefault(conn.topic, []).append((t, stamp, vals))
    for td in ros_recording.topics:
        assert types[td.topic] == td.msgtype
        _check_topic(td, got[td.topic])


@pytest.mark.parametrize("fmt", ["mcap", "rosbag2-mcap"])
def test_mcap_ros2_decoder_reads_every_type(fmt, ros_logs, ros_recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(ros_logs[fmt])
    if path.is_dir():
        path = next(path.glob("*.mcap"))
    got: dict[str, list] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            stamp, vals = values_of(schema.name, decoded, CHILD.get(channel.topic))
            got.setdefault(channel.topic, []).append((message.log_time, stamp, vals))
    for td in ros_recording.topics:
        _check_topic(td, got[td.topic])


@pytest.mark.filterwarnings("ignore::DeprecationWarning")
def test_mcap_ros2_read_ros2_messages(ros_logs, ros_recording):
    from mcap_ros2.reader import read_ros2_messages

    pose = ros_recording.topic("/vehicle/pose")
    msgs = list(read_ros2_messages(str(ros_logs["mcap"]), topics=["/vehicle/pose"]))
    vals = [values_of(m.schema.name, m.ros_msg)[1] for m in msgs]
    np.testing.assert_array_equal(np.array(vals), pose.values)
    assert [m.log_time_ns for m in msgs] == pose.log_time_ns.tolist()


# -- MCAP structure -----------------------------------------------------------------------------


def test_mcap_follows_the_ros2_profile(ros_logs, ros_recording):
    from mcap.reader import make_reader
    from rosbags.rosbag2.metadata import parse_qos

    store = _typestore()
    with Path(ros_logs["mcap"]).open("rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        assert summary.statistics.message_count == sum(len(t) for t in ros_recording.topics)
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == store.generate_msgdef(schema.name, ros_version=2)[0]
        topics = {c.topic: c for c in summary.channels.values()}
        assert set(topics) == {t.topic for t in ros_recording.topics}
        for td in ros_recording.topics:
            ch = topics[td.topic]
            assert ch.message_encoding == "cdr"
            assert summary.schemas[ch.schema_id].name == td.msgtype
            qos = parse_qos(ch.metadata["offered_qos_profiles"])
            assert qos and qos[0].reliability.name == "RELIABLE"
        assert summary.chunk_indexes
        for ci in summary.chunk_indexes:
            assert ci.compression == "zstd" and ci.message_index_offsets
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert meta == METADATA
    assert ch.metadata["offered_qos_profiles"] == QOS_PROFILES_YAML


def test_mcap_small_chunks_uncompressed(tmp_path):
    rec = make_recording(n=200)
    path = write_mcap(tmp_path / "x.mcap", rec, chunk_bytes=4096, compression="")
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert len(summary.chunk_indexes) > 5
        assert {c.compression for c in summary.chunk_indexes} == {""}
        n = sum(1 for _ in reader.iter_decoded_messages(topics=["/vehicle/pose"]))
    assert n == 200


def test_cdr_bytes_identical_to_rosbags_serialisation(ros_recording):
    for ros1 in (False, True):
        store = _typestore(ros1)
        for td in ros_recording.topics:
            payloads = encode(td, ros1=ros1)
            for i in range(len(payloads)):
                raw = payloads.row(i)
                if ros1:
                    msg = store.deserialize_ros1(raw, td.msgtype)
                    again = bytes(store.serialize_ros1(msg, td.msgtype))
                else:
                    msg = store.deserialize_cdr(raw, td.msgtype)
                    again = bytes(store.serialize_cdr(msg, td.msgtype))
                assert again == raw, (td.topic, ros1, i)


def test_message_definitions_match_rosbags():
    for ros1 in (False, True):
        store = _typestore(ros1)
        for msgtype in ENCODABLE:
            text, digest = store.generate_msgdef(msgtype, ros_version=1 if ros1 else 2)
            assert msgdef(msgtype, 1 if ros1 else 2) == text
            if ros1:
                assert MD5[msgtype] == digest
            else:
                assert RIHS01[msgtype] == store.hash_rihs01(msgtype)


def test_rosbag2_custom_data_holds_the_metadata(ros_logs):
    from rosbags.rosbag2 import Reader

    for fmt in ("rosbag2", "rosbag2-mcap"):
        with Reader(ros_logs[fmt]) as reader:
            custom = reader.metadata.custom if hasattr(reader, "metadata") else None
            if custom is None:
                custom = reader.storage.metadata.custom
            assert {k: json.loads(v) for k, v in custom.items()} == METADATA


# -- the write_log contract ---------------------------------------------------------------------


def test_unknown_format_lists_the_options(tmp_path):
    with pytest.raises(LogFormatError, match="mcap, rosbag1, rosbag2, rosbag2-mcap"):
        write_log(tmp_path / "x", make_recording(), "hdf5")
    assert set(FORMATS) == {"mcap", "rosbag2", "rosbag2-mcap", "rosbag1"}


@pytest.mark.parametrize("fmt", list(LOG_NAMES))
def test_existing_output_needs_force(tmp_path, fmt):
    rec = make_recording(n=4)
    target = tmp_path / LOG_NAMES[fmt]
    write_log(target, rec, fmt)
    stamp = sorted(p.stat().st_mtime_ns for p in [target, *target.glob("*")])
    with pytest.raises(OutputExistsError):
        write_log(target, rec, fmt)
    assert sorted(p.stat().st_mtime_ns for p in [target, *target.glob("*")]) == stamp
    write_log(target, make_recording(n=6, seed=1), fmt, force=True)
    from ilctool.io.readers import open_log

    with open_log(target) as log:
        assert {i.topic: i.count for i in log.topics()}["/vehicle/pose"] == 6
    assert sorted(p.name for p in tmp_path.iterdir()) == [target.name]  # no temp left


def test_force_replaces_a_directory_with_a_file(tmp_path):
    target = tmp_path / "log"
    write_log(target, make_recording(n=3), "rosbag2")
    write_log(target, make_recording(n=3), "mcap", force=True)
    assert target.is_file() and target.read_bytes()[:8] == b"\x89MCAP0\r\n"
    write_log(target, make_recording(n=3), "rosbag2-mcap", force=True)
    assert (target / "metadata.yaml").is_file()


@pytest.mark.parametrize(
    "bad",
    [
        TopicData("/p", "geometry_msgs/msg/PoseStamped", np.arange(3), np.zeros((3, 6))),
        TopicData("/p", "geometry_msgs/msg/PoseStamped", np.arange(3), np.zeros((2, 7))),
        TopicData("/p", "sensor_msgs/msg/Imu", np.arange(3), np.zeros((3, 7))),
        TopicData("/p", "std_msgs/msg/String", np.arange(3), strings=("a",)),
        TopicData("/p", "std_msgs/msg/Int32", np.arange(2), np.array([[1.0], [2.0**40]])),
        TopicData("/p", "std_msgs/msg/Float64MultiArray", np.arange(2), np.zeros((2, 3)),
                  labels=("a", "b")),
        TopicData("/p", "geometry_msgs/msg/PointStamped", np.array([0.5, 1.0]),
                  np.zeros((2, 3))),
        TopicData("/p", "geometry_msgs/msg/PointStamped", np.array([-1, 1]), np.zeros((2, 3))),
    ],
    ids=["columns", "rows", "type", "strings", "int-range", "labels", "float-times",
         "negative-time"],
)
@pytest.mark.parametrize("fmt", ["mcap", "rosbag1"])
def test_bad_topics_are_refused_without_output(tmp_path, bad, fmt):
    with pytest.raises(LogFormatError, match="/p"):
        write_log(tmp_path / "x", Recording([bad]), fmt)
    assert list(tmp_path.iterdir()) == []


def test_duplicate_topics_are_refused(tmp_path):
    td = TopicData("/p", "std_msgs/msg/Int32", np.arange(2), np.zeros((2, 1)))
    with pytest.raises(LogFormatError, match="twice"):
        write_log(tmp_path / "x.mcap", Recording([td, td]))


def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch):
    import ilctool.io.writers as writers

    def boom(path, encs, metadata):
        path.write_bytes(b"partial")
        raise OSError("disk full")

    monkeypatch.setitem(writers.FORMATS, "mcap", (boom, False))
    with pytest.raises(LogFormatError, match="disk full"):
        write_log(tmp_path / "x.mcap", make_recording(n=2))
    assert list(tmp_path.iterdir()) == []


def test_failed_rename_keeps_the_previous_bag(tmp_path, monkeypatch):
    import os

    import ilctool.io.outputs as outputs
    from ilctool.errors import OutputError

    target = tmp_path / "bag"
    write_log(target, make_recording(n=3), "rosbag2")
    before = sorted(p.name for p in target.iterdir())
    real = os.rename

    def refuse_new(src, dst):
        if Path(dst) == target and Path(src).name == target.name:
            raise PermissionError(13, "Permission denied")
        return real(src, dst)

    monkeypatch.setattr(outputs.os, "rename", refuse_new)
    with pytest.raises(OutputError, match="cannot move the written output into place"):
        write_log(target, make_recording(n=5), "rosbag2", force=True)
    assert sorted(p.name for p in target.iterdir()) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bag"]


def test_empty_topics_and_recording(tmp_path):
    from ilctool.io.readers import open_log

    empty = TopicData("/e", "geometry_msgs/msg/PoseStamped", np.zeros(0, np.int64),
                      np.zeros((0, 7)))
    for fmt, name in LOG_NAMES.items():
        path = write_log(tmp_path / name, Recording([empty]), fmt)
        with open_log(path) as log:
            sig = log.read("/e")
            assert len(sig) == 0 and sig.values.shape == (0, 7)
        path = write_log(tmp_path / ("n" + name), Recording([]), fmt)
        with open_log(path) as log:
            assert log.topics() == []


def test_unwritable_target_is_one_line_error(tmp_path):
    from ilctool.errors import OutputError
    from ilctool.io.signals import Recording, TopicData
    from ilctool.io.writers import write_log

    (tmp_path / "afile").write_text("x")
    rec = Recording(topics=[TopicData(topic="/n", msgtype="std_msgs/msg/Int32",
                                      log_time_ns=np.array([1, 2], dtype=np.int64),
                                      values=np.array([[1.0], [2.0]]))])
    with pytest.raises(OutputError, match="cannot create the directory"):
        write_log(tmp_path / "afile" / "x.mcap", rec)
