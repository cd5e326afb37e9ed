"""ROS-format readers (MCAP, rosbag2 sqlite3 / mcap, ROS 1): values, stamps, windows, metadata,
logs written by other tools, registry detection and every kind of bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ilctool.errors import IlcError, LogFormatError, TopicError
from ilctool.io.frames import ned_to_zup, ned_yaw_to_zup
from ilctool.io.readers import open_log
from ilctool.io.readers.base import finish_signal
from ilctool.io.readers.registry import READERS, detect_format
from ilctool.io.ros.decode import decode
from ilctool.io.ros.definitions import RIHS01, msgdef
from ilctool.io.ros.encode import encode
from ilctool.io.ros.fallback import decode_objects
from ilctool.io.signals import FIELDS, Recording, TopicData
from ilctool.io.writers import write_log

from .conftest import CHILD, FORMATS, LOG_NAMES, METADATA, expected_values, has_header


def _read(log, td: TopicData, **kw):
    return log.read(td.topic, child_frame=CHILD.get(td.topic), **kw)


# -- round trips --------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", FORMATS)
def test_every_type_reads_back_exactly(fmt, ros_logs, ros_recording):
    with open_log(ros_logs[fmt]) as log:
        assert log.format == fmt
        for td in ros_recording.topics:
            if td.msgtype == "std_msgs/msg/String":
                texts = log.read_strings(td.topic)
                assert [t for _, t in texts] == list(td.strings)
                assert [t for t, _ in texts] == td.log_time_ns.tolist()
                continue
            sig = _read(log, td)
            assert sig.msgtype == td.msgtype
            np.testing.assert_array_equal(sig.values, expected_values(td), err_msg=td.topic)
            np.testing.assert_array_equal(sig.log_time_ns, td.log_time_ns)
            want_t = td.header_stamp_ns if has_header(td.msgtype) else td.log_time_ns
            np.testing.assert_array_equal(sig.t_ns, want_t)
            assert sig.t_ns.dtype == np.int64 and sig.values.dtype == np.float64
            if td.msgtype == "std_msgs/msg/Float64MultiArray":
                assert sig.fields == td.labels
            else:
                assert sig.fields == FIELDS[td.msgtype]
            by_log = _read(log, td, stamp="log")
            np.testing.assert_array_equal(by_log.t_ns, td.log_time_ns)


@pytest.mark.parametrize("fmt", FORMATS)
def test_topics_counts_and_spans(fmt, ros_logs, ros_recording):
    with open_log(ros_logs[fmt]) as log:
        infos = {i.topic: i for i in log.topics()}
    assert [i for i in infos] == sorted(infos)
    for td in ros_recording.topics:
        info = infos[td.topic]
        assert info.msgtype == td.msgtype and info.count == len(td)
        assert info.start_ns == int(td.log_time_ns.min())
        assert info.end_ns == int(td.log_time_ns.max())
    assert infos["/vehicle/pose"].rate_hz == pytest.approx(200.0)


@pytest.mark.parametrize("fmt", FORMATS)
def test_metadata_records(fmt, ros_logs):
    with open_log(ros_logs[fmt]) as log:
        assert log.metadata() == METADATA  # rosbag1: from the /ilc/metadata JSON topic


@pytest.mark.parametrize("fmt", FORMATS)
def test_time_window_selects_by_log_time(fmt, ros_logs, ros_recording):
    td = ros_recording.topic("/vehicle/pose")
    lo, hi = int(td.log_time_ns[3]), int(td.log_time_ns[9])
    with open_log(ros_logs[fmt]) as log:
        sig = log.read(td.topic, start_ns=lo, end_ns=hi)
        np.testing.assert_array_equal(sig.values, td.values[3:9])
        assert len(log.read(td.topic, start_ns=hi + 10**12)) == 0
        assert len(log.read(td.topic, end_ns=lo)) == 3
        assert len(log.read(td.topic, start_ns=lo)) == len(td) - 3
        state = log.read("/vehicle/state", start_ns=lo, end_ns=hi)
        assert state.fields == ("u", "v", "w", "theta") and 0 < len(state) < len(td)


@pytest.mark.parametrize("fmt", FORMATS)
def test_missing_topic_lists_the_topics(fmt, ros_logs, ros_recording):
    with open_log(ros_logs[fmt]) as log, pytest.raises(TopicError) as err:
        log.read("/vehicle/posee")
    text = str(err.value)
    assert "/vehicle/posee" in text and Path(ros_logs[fmt]).name in text
    for td in ros_recording.topics:
        assert td.topic in text


@pytest.mark.parametrize("fmt", FORMATS)
def test_tf_child_frames(fmt, ros_logs, ros_recording):
    td = ros_recording.topic("/tf")
    with open_log(ros_logs[fmt]) as log:
        with pytest.raises(TopicError, match="cf1, pendulum"):
            log.read("/tf")
        with pytest.raises(TopicError, match="no child frame 'nope'.*cf1, pendulum"):
            log.read("/tf", child_frame="nope")
        sig = log.read("/tf", child_frame="pendulum")
        np.testing.assert_array_equal(sig.values, td.values[:, 7:])
        single = log.read("/tf_single", child_frame="body")
        assert len(single) == len(td)
        with pytest.raises(TopicError, match="body"):
            log.read("/tf_single", child_frame="cf1")


@pytest.mark.parametrize("fmt", FORMATS)
def test_wrong_kind_of_request(fmt, ros_logs):
    with open_log(ros_logs[fmt]) as log:
        with pytest.raises(LogFormatError, match="not std_msgs/msg/String"):
            log.read_strings("/vehicle/pose")
        with pytest.raises(LogFormatError, match="cannot read"):
            log.read("/notes")
        with pytest.raises(LogFormatError, match="stamp"):
            log.read("/vehicle/pose", stamp="receive")


def test_nan_values_pass_through(tmp_path):
    vals = np.arange(21.0).reshape(3, 7)
    vals[1, 2] = np.nan
    vals[2, 0] = np.inf
    rec = Recording([TopicData("/p", "geometry_msgs/msg/PoseStamped", np.arange(3), vals)])
    for fmt, name in LOG_NAMES.items():
        with open_log(write_log(tmp_path / name, rec, fmt)) as log:
            np.testing.assert_array_equal(log.read("/p").values, vals)


# -- logs from other writers --------------------------------------------------------------------


def _pose_payloads(n: int, frames: list[str] | None = None) -> list[bytes]:
    frames = frames or ["world"] * n
    out = []
    for i in range(n):
        td = TopicData("/p", "geometry_msgs/msg/PoseStamped", np.array([i]),
                       np.full((1, 7), float(i)), header_stamp_ns=np.array([i * 10]),
                       frame_id=frames[i])
        out.append(encode(td).row(0))
    return out


def _mcap_lib_file(path: Path, payloads: list[bytes], times: list[int], *,
                   msgtype: str = "geometry_msgs/msg/PoseStamped", schema_text: str | None = None,
                   **writer_kw) -> Path:
    from mcap.writer import Writer

    with path.open("wb") as fh:
        w = Writer(fh, **writer_kw)
        w.start("ros2", "test")
        sid = w.register_schema(msgtype, "ros2msg",
                                (schema_text or msgdef(msgtype)).encode())
        cid = w.register_channel("/p", "cdr", sid)
        for t, p in zip(times, payloads, strict=True):
            w.add_message(cid, log_time=t, data=p, publish_time=t)
        w.finish()
    return path


@pytest.mark.parametrize(
    "kw",
    [{}, {"use_chunking": False}, {"chunk_size": 300},
     {"index_types": __import__("mcap.writer").writer.IndexType.NONE,
      "use_summary_offsets": False},
     {"use_statistics": False, "repeat_channels": False, "repeat_schemas": False,
      "index_types": __import__("mcap.writer").writer.IndexType.NONE}],
    ids=["indexed", "unchunked", "small-chunks", "no-index", "no-summary"],
)
def test_mcap_from_the_mcap_library(tmp_path, kw):
    n = 40
    frames = ["w" * (i % 4) for i in range(n)]  # frame ids of varying length
    times = [1000 + 10 * i for i in range(n)]
    path = _mcap_lib_file(tmp_path / "lib.mcap", _pose_payloads(n, frames), times, **kw)
    with open_log(path) as log:
        [info] = log.topics()
        assert (info.count, info.start_ns, info.end_ns) == (n, 1000, 1000 + 10 * (n - 1))
        sig = log.read("/p", start_ns=1100, end_ns=1200)
        np.testing.assert_array_equal(sig.values[:, 0], np.arange(10, 20))
        np.testing.assert_array_equal(sig.t_ns, np.arange(10, 20) * 10)


def test_mcap_ros2_writer_lz4_chunks(tmp_path):
    from mcap.writer import CompressionType
    from mcap_ros2.writer import Writer

    path = tmp_path / "lz4.mcap"
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=2000, compression=CompressionType.LZ4)
        schema = w.register_msgdef("geometry_msgs/msg/PointStamped",
                                   msgdef("geometry_msgs/msg/PointStamped"))
        for i in range(100):
            w.write_message("/pt", schema, {"header": {"stamp": {"sec": i, "nanosec": 7},
                                                       "frame_id": "f" * (i % 5)},
                                            "point": {"x": i, "y": -i, "z": 0.5}},
                            log_time=i * 100, publish_time=i * 100)
        w.finish()
    with open_log(path) as log:
        sig = log.read("/pt")
    np.testing.assert_array_equal(sig.values[:, 1], -np.arange(100.0))
    np.testing.assert_array_equal(sig.t_ns, np.arange(100) * 10**9 + 7)


def test_messages_out_of_log_time_order_are_sorted(tmp_path):
    times = [50, 10, 40, 20, 30]
    path = _mcap_lib_file(tmp_path / "unordered.mcap", _pose_payloads(5), times,
                          chunk_size=150)
    with open_log(path) as log:
        sig = log.read("/p")
    np.testing.assert_array_equal(sig.log_time_ns, [10, 20, 30, 40, 50])
    np.testing.assert_array_equal(sig.values[:, 0], [1, 3, 4, 2, 0])


def test_big_endian_and_mixed_cdr(tmp_path):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    little = _pose_payloads(6)
    msgs = [store.deserialize_cdr(p, "geometry_msgs/msg/PoseStamped") for p in little]
    big = [bytes(store.serialize_cdr(m, "geometry_msgs/msg/PoseStamped", little_endian=False))
           for m in msgs]
    for name, payloads in (("big", big), ("mixed", big[:3] + little[3:])):
        path = _mcap_lib_file(tmp_path / f"{name}.mcap", payloads, list(range(6)))
        with open_log(path) as log:
            np.testing.assert_array_equal(log.read("/p").values[:, 0], np.arange(6.0))


def test_px4_vehicle_local_position_over_ros2(tmp_path):
    """Schema-driven per-message path, NED converted to z-up (ENU)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    text = ("uint64 timestamp\nuint64 timestamp_sample\nbool xy_valid\nfloat32 x\nfloat32 y\n"
            "float32 z\nfloat32 vx\nfloat32 vy\nfloat32 vz\nfloat32 heading\n")
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, "px4_msgs/msg/VehicleLocalPosition"))
    cls = store.types["px4_msgs/msg/VehicleLocalPosition"]
    rows = [(1.0, 2.0, -3.0, 0.5, -0.25, 0.125, 0.0), (4.0, -1.0, -2.5, 0.0, 1.0, -1.0, 1.5)]
    payloads = [bytes(store.serialize_cdr(cls(1000 * (i + 1), 0, True, *r),
                                          "px4_msgs/msg/VehicleLocalPosition"))
                for i, r in enumerate(rows)]
    path = _mcap_lib_file(tmp_path / "px4.mcap", payloads, [5, 6],
                          msgtype="px4_msgs/msg/VehicleLocalPosition", schema_text=text)
    with open_log(path) as log:
        sig = log.read("/p")
    assert sig.fields == FIELDS["px4_msgs/msg/VehicleLocalPosition"]
    ned = np.array(rows, dtype=np.float32).astype(np.float64)
    np.testing.assert_allclose(sig.values[:, :3], ned_to_zup(ned[:, :3]))
    np.testing.assert_allclose(sig.values[:, 3:6], ned_to_zup(ned[:, 3:6]))
    np.testing.assert_allclose(sig.values[:, 6], ned_yaw_to_zup(ned[:, 6]))
    np.testing.assert_array_equal(sig.t_ns, [1_000_000, 2_000_000])


# -- Crazyswarm2 FullState ----------------------------------------------------------------------

FULL_STATE = "crazyflie_interfaces/msg/FullState"


def _full_state_topic(n: int = 37, seed: int = 5) -> TopicData:
    rng = np.random.default_rng(seed)
    log_t = 1_700_000_000_000_000_000 + 10_000_000 * np.arange(n, dtype=np.int64)
    return TopicData("/cf1/cmd_full_state", FULL_STATE, log_t, rng.normal(size=(n, 16)),
                     header_stamp_ns=log_t - rng.integers(0, 5_000_000, size=n), frame_id="/world")


def _full_state_values(msg) -> list[float]:
    """The 16 FIELDS columns of a FullState object, spelled out field by field."""
    p, o, tw, a = msg.pose.position, msg.pose.orientation, msg.twist, msg.acc
    return [p.x, p.y, p.z, o.x, o.y, o.z, o.w, tw.linear.x, tw.linear.y, tw.linear.z,
            tw.angular.x, tw.angular.y, tw.angular.z, a.x, a.y, a.z]


@pytest.mark.parametrize("fmt", FORMATS)
def test_full_state_round_trip(fmt, tmp_path):
    """Our writer -> rosbags AnyReader (types from the definitions stored in the log, not from
    a typestore that knows FullState), mcap_ros2, and our reader: the same values and stamps."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    td = _full_state_topic()
    path = write_log(tmp_path / LOG_NAMES[fmt], Recording([td]), fmt)
    store = get_typestore(Stores.ROS1_NOETIC if fmt == "rosbag1" else Stores.ROS2_HUMBLE)
    assert FULL_STATE not in store.fielddefs
    rows, stamps = [], []
    with AnyReader([Path(path)], default_typestore=store) as reader:
        [conn] = reader.connections
        assert conn.msgtype == FULL_STATE and conn.topic == td.topic
        for _, t, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            stamps.append(int(msg.header.stamp.sec) * 10**9 + int(msg.header.stamp.nanosec))
            rows.append(_full_state_values(msg))
            assert msg.header.frame_id == "/world" and t == td.log_time_ns[len(rows) - 1]
    np.testing.assert_array_equal(np.array(rows), td.values)
    assert stamps == td.header_stamp_ns.tolist()
    if fmt in ("mcap", "rosbag2-mcap"):
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        file = path if fmt == "mcap" else next(Path(path).glob("*.mcap"))
        with Path(file).open("rb") as fh:
            decoded = [(schema.name, msg) for schema, _, _, msg in make_reader(
                fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages()]
        assert {name for name, _ in decoded} == {FULL_STATE}
        np.testing.assert_array_equal(np.array([_full_state_values(m) for _, m in decoded]),
                                      td.values)
    with open_log(path) as log:
        [info] = log.topics()
        assert info.msgtype == FULL_STATE and info.count == len(td)
        sig = log.read(td.topic)
        lo, hi = int(td.log_time_ns[5]), int(td.log_time_ns[20])
        part = log.read(td.topic, start_ns=lo, end_ns=hi, stamp="log")
    assert sig.fields == FIELDS[FULL_STATE] and sig.fields[:7] == FIELDS[
        "geometry_msgs/msg/PoseStamped"]
    np.testing.assert_array_equal(sig.values, td.values)
    np.testing.assert_array_equal(sig.t_ns, td.header_stamp_ns)
    np.testing.assert_array_equal(part.values, td.values[5:20])
    np.testing.assert_array_equal(part.t_ns, td.log_time_ns[5:20])


def test_full_state_from_other_writers(tmp_path):
    """FullState written by mcap_ros2 (frame ids of varying length: the gathering path) and
    serialised by rosbags big-endian, with the type registered from the .msg text."""
    from mcap_ros2.writer import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from .conftest import FULL_STATE_MSG

    td = _full_state_topic(n=25)
    v = td.values
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(get_types_from_msg(FULL_STATE_MSG, FULL_STATE))
    msgdef, _ = store.generate_msgdef(FULL_STATE, ros_version=2)
    path = tmp_path / "cf.mcap"
    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=1500)
        schema = w.register_msgdef(FULL_STATE, msgdef)
        for i in range(len(td)):
            vec = lambda a: {"x": a[0], "y": a[1], "z": a[2]}  # noqa: E731
            sec, nsec = divmod(int(td.header_stamp_ns[i]), 10**9)
            w.write_message("/cf1/cmd_full_state", schema, {
                "header": {"stamp": {"sec": sec, "nanosec": nsec}, "frame_id": "w" * (i % 3)},
                "pose": {"position": vec(v[i, :3]), "orientation": {
                    "x": v[i, 3], "y": v[i, 4], "z": v[i, 5], "w": v[i, 6]}},
                "twist": {"linear": vec(v[i, 7:10]), "angular": vec(v[i, 10:13])},
                "acc": vec(v[i, 13:16])}, log_time=int(td.log_time_ns[i]),
                publish_time=int(td.log_time_ns[i]))
        w.finish()
    with open_log(path) as log:
        sig = log.read("/cf1/cmd_full_state")
    np.testing.assert_array_equal(sig.values, v)
    np.testing.assert_array_equal(sig.t_ns, td.header_stamp_ns)

    msgs = [store.deserialize_cdr(encode(td).row(i), FULL_STATE) for i in range(len(td))]
    assert [_full_state_values(m) for m in msgs] == v.tolist()
    big = [bytes(store.serialize_cdr(m, FULL_STATE, little_endian=False)) for m in msgs]
    path = _mcap_lib_file(tmp_path / "big.mcap", big, td.log_time_ns.tolist(),
                          msgtype=FULL_STATE)
    with open_log(path) as log:
        np.testing.assert_array_equal(log.read("/p").values, v)
    # the per-message fallback (rosbags objects) agrees with the vectorised decoder
    fast = decode(FULL_STATE, encode(td))
    slow = decode_objects(FULL_STATE, msgs)
    np.testing.assert_array_equal(slow.values, fast.values)
    np.testing.assert_array_equal(slow.header_ns, fast.header_ns)
    assert slow.fields == fast.fields == FIELDS[FULL_STATE]


def test_full_state_truncated_payload_is_a_log_format_error(tmp_path):
    td = _full_state_topic(n=4)
    rows = encode(td).rows()
    path = _mcap_lib_file(tmp_path / "short.mcap", [rows[0], rows[1][:-8], *rows[2:]],
                          td.log_time_ns.tolist(), msgtype=FULL_STATE)
    with open_log(path) as log, pytest.raises(LogFormatError, match="short.mcap.*FullState"):
        log.read("/p")
    with pytest.raises(LogFormatError, match=r"need 2 x 16"):
        write_log(tmp_path / "bad.mcap", Recording([TopicData(
            "/cf1/cmd_full_state", FULL_STATE, np.arange(2), np.zeros((2, 7)))]))


def test_float64multiarray_inconsistent_sizes_and_labels(tmp_path):
    def arr(vals, labels):
        td = TopicData("/p", "std_msgs/msg/Float64MultiArray", np.array([0]),
                       np.array([vals], dtype=float), labels=labels)
        return encode(td).row(0)

    mt = "std_msgs/msg/Float64MultiArray"
    sizes = [arr([1, 2], ("a", "b")), arr([1, 2, 3], ("a", "b", "c"))]
    path = _mcap_lib_file(tmp_path / "sizes.mcap", sizes, [0, 1], msgtype=mt)
    with open_log(path) as log, pytest.raises(LogFormatError, match="labels change|sizes vary"):
        log.read("/p")
    labels = [arr([1, 2], ("a", "b")), arr([3, 4], ("x", "y"))]
    path = _mcap_lib_file(tmp_path / "labels.mcap", labels, [0, 1], msgtype=mt)
    with open_log(path) as log, pytest.raises(LogFormatError, match="labels change"):
        log.read("/p")
    unlabelled = [arr([1, 2, 3], ()), arr([4, 5, 6], ())]
    path = _mcap_lib_file(tmp_path / "plain.mcap", unlabelled, [0, 1], msgtype=mt)
    with open_log(path) as log:
        sig = log.read("/p")
    assert sig.fields == ("c0", "c1", "c2")
    np.testing.assert_array_equal(sig.values, [[1, 2, 3], [4, 5, 6]])


@pytest.mark.parametrize("mode", ["message", "file"])
def test_rosbag2_compressed_by_rosbags(tmp_path, mode, ros_recording):
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

    td = ros_recording.topic("/vehicle/pose")
    payloads = encode(td)
    writer = Writer(tmp_path / "zbag", version=8)
    writer.set_compression(CompressionMode[mode.upper()], CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection(td.topic, td.msgtype, msgdef=msgdef(td.msgtype),
                                     rihs01=RIHS01[td.msgtype])
        for i, t in enumerate(td.log_time_ns.tolist()):
            writer.write(conn, t, payloads.row(i))
    with open_log(tmp_path / "zbag") as log:
        np.testing.assert_array_equal(log.read(td.topic).values, td.values)


def test_finish_signal_sorts_and_windows():
    sig = finish_signal("/x", "std_msgs/msg/Int32", ("data",), np.array([3, 1, 2]), None,
                        np.array([[30.0], [10.0], [20.0]]), stamp="header", start_ns=2)
    np.testing.assert_array_equal(sig.log_time_ns, [2, 3])
    np.testing.assert_array_equal(sig.values[:, 0], [20, 30])


# -- registry -----------------------------------------------------------------------------------


def test_detection(ros_logs, tmp_path):
    for fmt, path in ros_logs.items():
        assert detect_format(path) == fmt
    renamed = tmp_path / "flight.data"
    shutil.copyfile(ros_logs["mcap"], renamed)
    assert detect_format(renamed) == "mcap"  # magic beats a missing suffix
    bag = tmp_path / "x.log"
    shutil.copyfile(ros_logs["rosbag1"], bag)
    assert detect_format(bag) == "rosbag1"
    csv = tmp_path / "t.csv"
    csv.write_text("t,x\n0,1\n")
    assert detect_format(csv) == "csv"
    par = tmp_path / "t.bin"
    par.write_bytes(b"PAR1" + b"\0" * 20)
    assert detect_format(par) == "parquet"
    ulg = tmp_path / "t.bin2"
    ulg.write_bytes(b"ULog\x01\x12\x35" + b"\0" * 20)
    assert detect_format(ulg) == "ulog"
    assert set(READERS) >= {"mcap", "rosbag2", "rosbag2-mcap", "rosbag1", "ulog", "csv",
                            "parquet"}


@pytest.mark.parametrize(
    "name, content, match",
    [
        ("empty.mcap", b"", "empty file"),
        ("short.mcap", b"\x89MC", "truncated MCAP"),
        ("foreign.mcap", b"PK\x03\x04 not mcap at all", "not a MCAP file.*PK"),
        ("foreign.bag", b"hello world, not a bag", "not a ROS 1 bag file"),
        ("mystery.xyz", b"\x00\x01\x02\x03garbage", r"unknown log format.*known formats: .*csv"),
    ],
)
def test_detection_failures(tmp_path, name, content, match):
    p = tmp_path / name
    p.write_bytes(content)
    with pytest.raises(LogFormatError, match=match) as err:
        open_log(p)
    assert name in str(err.value)


def test_directory_without_metadata(tmp_path):
    (tmp_path / "bag").mkdir()
    with pytest.raises(LogFormatError, match="without metadata.yaml"):
        open_log(tmp_path / "bag")
    with pytest.raises(LogFormatError, match="no such file"):
        open_log(tmp_path / "missing.mcap")
    with pytest.raises(LogFormatError, match="unknown log format 'hdf5'.*mcap"):
        open_log(tmp_path / "bag", "hdf5")


def test_explicit_format_on_the_wrong_file(ros_logs):
    with pytest.raises(LogFormatError, match="not a ROS 1 bag"):
        open_log(ros_logs["mcap"], "rosbag1")
    with pytest.raises(LogFormatError, match="not an MCAP"):
        open_log(ros_logs["rosbag1"], "mcap")
    with pytest.raises(LogFormatError, match="directory"):
        open_log(ros_logs["mcap"], "rosbag2")


# -- bad input ----------------------------------------------------------------------------------


def _exercise(path: Path, fmt: str | None = None) -> None:
    """Open and read everything; any failure must be an IlcError."""
    with open_log(path, fmt) as log:
        log.metadata()
        for info in log.topics():
            if info.msgtype == "std_msgs/msg/String":
                log.read_strings(info.topic)
            else:
                log.read(info.topic, child_frame=CHILD.get(info.topic))


@pytest.mark.parametrize("fmt", ["mcap", "rosbag1"])
def test_truncated_files(tmp_path, ros_logs, fmt):
    data = Path(ros_logs[fmt]).read_bytes()
    cuts = sorted({1, 8, 12, 13, 20, 40, 100, len(data) // 3, len(data) // 2, len(data) - 40,
                   len(data) - 8, len(data) - 1})
    for cut in cuts:
        p = tmp_path / f"cut{cut}{Path(ros_logs[fmt]).suffix}"
        p.write_bytes(data[:cut])
        with pytest.raises(LogFormatError) as err:
            _exercise(p)
        assert p.name in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("fmt", ["mcap", "rosbag1"])
def test_bit_flips_in_every_region(tmp_path, ros_logs, fmt):
    data = Path(ros_logs[fmt]).read_bytes()
    rng = np.random.default_rng(5)
    for i, pos in enumerate(np.linspace(8, len(data) - 9, 40).astype(int)):
        bad = bytearray(data)
        bad[pos] ^= 1 << int(rng.integers(0, 8))
        p = tmp_path / f"flip{i}{Path(ros_logs[fmt]).suffix}"
        p.write_bytes(bytes(bad))
        try:
            _exercise(p)
        except IlcError as err:
            assert p.name in str(err) and "\n" not in str(err)


def test_mcap_crc_catches_payload_corruption(tmp_path, ros_logs):
    from ilctool.io.writers import write_mcap

    rec = Recording([TopicData("/p", "geometry_msgs/msg/PoseStamped", np.arange(50),
                               np.zeros((50, 7)))])
    path = write_mcap(tmp_path / "raw.mcap", rec, compression="")
    data = bytearray(path.read_bytes())
    zero_run = data.find(b"\x00" * 56, 200)
    data[zero_run + 3] ^= 0x10
    path.write_bytes(bytes(data))
    with pytest.raises(LogFormatError, match="CRC"):
        _exercise(path)


def test_rosbag2_bad_directories(tmp_path, ros_logs):
    from .conftest import copy_log

    src = Path(ros_logs["rosbag2"])
    bag = copy_log(src, tmp_path)
    (bag / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    with pytest.raises(LogFormatError, match="storage_identifier|YAML"):
        open_log(bag)
    bag2 = copy_log(src, tmp_path / "b")
    for db in bag2.glob("*.db3"):
        db.unlink()
    with pytest.raises(LogFormatError, match="missing"):
        open_log(bag2)
    bag3 = copy_log(src, tmp_path / "c")
    for db in bag3.glob("*.db3"):
        db.write_bytes(b"SQLite format 3\x00" + b"\xff" * 200)
    with pytest.raises(LogFormatError, match="rec_bag2"):
        _exercise(bag3)
    bag4 = copy_log(src, tmp_path / "d")
    for db in bag4.glob("*.db3"):
        db.write_bytes(b"not a database")
    with pytest.raises(LogFormatError, match="not an SQLite"):
        open_log(bag4)
    bag5 = copy_log(src, tmp_path / "e")
    text = (bag5 / "metadata.yaml").read_text().replace("storage_identifier: sqlite3",
                                                        "storage_identifier: hdf5")
    (bag5 / "metadata.yaml").write_text(text)
    with pytest.raises(LogFormatError, match="unsupported rosbag2 storage 'hdf5'"):
        open_log(bag5)


def test_rosbag2_corrupt_blob_is_a_log_format_error(tmp_path, ros_logs):
    import sqlite3

    from .conftest import copy_log

    bag = copy_log(Path(ros_logs["rosbag2"]), tmp_path)
    db = next(bag.glob("*.db3"))
    con = sqlite3.connect(db)
    con.execute("UPDATE messages SET data = X'00010000DEADBEEF' WHERE id = 3")
    con.commit()
    con.close()
    with pytest.raises(LogFormatError, match="rec_bag2"):
        _exercise(bag)


def test_unindexed_rosbag1_is_refused(tmp_path, ros_logs):
    data = bytearray(Path(ros_logs["rosbag1"]).read_bytes())
    at = data.find(b"index_pos=") + len(b"index_pos=")
    data[at : at + 8] = b"\x00" * 8
    p = tmp_path / "unindexed.bag"
    p.write_bytes(bytes(data))
    with pytest.raises(LogFormatError, match="not indexed"):
        open_log(p)


def test_metadata_topic_json_in_rosbag1(tmp_path):
    doc = {"ilctool.circle": {"radius": 1.5, "cx": "0"}, "note": "x"}
    rec = Recording([TopicData("/ilc/metadata", "std_msgs/msg/String", np.array([5]),
                               strings=(json.dumps(doc),))])
    with open_log(write_log(tmp_path / "m.bag", rec, "rosbag1")) as log:
        assert log.metadata() == {"ilctool.circle": {"radius": "1.5", "cx": "0"},
                                  "metadata": {"note": "x"}}
    rec = Recording([TopicData("/ilc/metadata", "std_msgs/msg/String", np.array([5]),
                               strings=("not json",))])
    with open_log(write_log(tmp_path / "bad.bag", rec, "rosbag1")) as log:
        assert log.metadata() == {}


def test_closed_reader_refuses(ros_logs):
    log = open_log(ros_logs["mcap"])
    log.close()
    log.close()
    with pytest.raises(LogFormatError, match="closed"):
        log.read("/vehicle/pose")
