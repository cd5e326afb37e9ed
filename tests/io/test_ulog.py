"""PX4 ULog reader, on a real log (tests/data/px4, BSD-3, see LICENSE-pyulog.md there)."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from ilctool.errors import IlcError, LogFormatError, TopicError
from ilctool.io.frames import NED_TO_ZUP
from ilctool.io.readers import open_log
from ilctool.io.readers.ulog import UlogReader, ulog_msgtype

SAMPLE = Path(__file__).resolve().parent.parent / "data" / "px4" / "sample_px4_events.ulg"


@pytest.fixture(scope="module")
def raw():
    """The same file through pyulog directly: the independent reference."""
    import pyulog

    with contextlib.redirect_stdout(io.StringIO()):
        return pyulog.ULog(str(SAMPLE))


@pytest.fixture(scope="module")
def reader():
    with open_log(SAMPLE) as r:
        yield r


def _raw(raw, name, multi=0):
    return next(d for d in raw.data_list if d.name == name and d.multi_id == multi).data


def test_licence_kept_beside_the_copy():
    text = (SAMPLE.parent / "LICENSE-pyulog.md").read_text()
    assert "Redistribution and use in source and binary forms" in text


def test_detected_and_topics(reader, raw):
    assert isinstance(reader, UlogReader) and reader.format == "ulog"
    infos = {i.topic: i for i in reader.topics()}
    assert len(infos) == 69
    lp = infos["vehicle_local_position"]
    assert lp.msgtype == "px4_msgs/msg/VehicleLocalPosition"
    assert lp.count == 313
    assert lp.rate_hz == pytest.approx(10.0, rel=0.05)
    assert infos["trajectory_setpoint"].msgtype == "px4_msgs/msg/TrajectorySetpoint"
    assert infos["trajectory_setpoint"].count == 157
    assert "sensor_baro_1" in infos and "telemetry_status_3" in infos  # multi-instance names
    assert infos["sensor_baro_1"].msgtype == "px4_msgs/msg/SensorBaro"
    # timestamps are us -> ns
    assert lp.start_ns == int(_raw(raw, "vehicle_local_position")["timestamp"][0]) * 1000
    duration = (max(i.end_ns for i in infos.values() if i.end_ns)
                - min(i.start_ns for i in infos.values() if i.start_ns)) * 1e-9
    assert 30 < duration < 32
    assert reader.metadata()["ulog.info"]["sys_name"] == "PX4"


def test_ned_to_zup(reader, raw):
    sig = reader.read("vehicle_local_position")
    d = _raw(raw, "vehicle_local_position")
    assert sig.fields == ("x", "y", "z", "vx", "vy", "vz", "heading")
    ned = np.column_stack([d["x"], d["y"], d["z"]]).astype(np.float64)
    assert np.array_equal(sig.values[:, 0], ned[:, 1])  # east
    assert np.array_equal(sig.values[:, 1], ned[:, 0])  # north
    assert np.array_equal(sig.values[:, 2], -ned[:, 2])  # up
    assert np.allclose(sig.values[:, :3], ned @ NED_TO_ZUP.T)
    assert np.array_equal(sig.values[:, 3:6], np.column_stack(
        [d["vy"], d["vx"], -d["vz"]]).astype(np.float64))
    # the vehicle climbs to about 2.2 m: positive z in the z-up frame
    assert 2.0 < sig.values[:, 2].max() < 2.3
    # heading from north (towards east) -> yaw from x=east (counter-clockwise)
    yaw = np.pi / 2 - d["heading"].astype(np.float64)
    assert np.allclose(np.cos(sig.values[:, 6]), np.cos(yaw))
    assert np.allclose(np.sin(sig.values[:, 6]), np.sin(yaw))
    assert np.all((sig.values[:, 6] > -np.pi) & (sig.values[:, 6] <= np.pi))
    # header stamp = time of validity (timestamp_sample), log stamp = publication
    assert np.array_equal(sig.t_ns, d["timestamp_sample"].astype(np.int64) * 1000)
    assert np.array_equal(sig.log_time_ns, d["timestamp"].astype(np.int64) * 1000)


def test_setpoints(reader, raw):
    sp = reader.read("trajectory_setpoint")
    d = _raw(raw, "trajectory_setpoint")
    assert sp.fields == ("x", "y", "z", "vx", "vy", "vz", "yaw")
    ned = np.column_stack([d["position[0]"], d["position[1]"], d["position[2]"]])
    assert np.array_equal(sp.values[:, :3], ned.astype(np.float64) @ NED_TO_ZUP.T,
                          equal_nan=True)
    assert np.isnan(sp.values[0, 0])  # PX4 leaves unused setpoints NaN: kept as NaN
    lsp = reader.read("vehicle_local_position_setpoint")
    assert lsp.msgtype == "px4_msgs/msg/VehicleLocalPositionSetpoint"
    assert lsp.fields[:3] == ("x", "y", "z")
    assert np.nanmax(lsp.values[:, 2]) > 2.0


def test_window_stamp_and_raw_topics(reader):
    full = reader.read("vehicle_local_position", stamp="log")
    t0, t1 = int(full.log_time_ns[50]), int(full.log_time_ns[100])
    part = reader.read("vehicle_local_position", start_ns=t0, end_ns=t1, stamp="log")
    assert len(part) == 50 and part.log_time_ns[0] == t0
    assert np.array_equal(part.values, full.values[50:100])
    baro = reader.read("sensor_baro_1")
    assert "pressure" in baro.fields and baro.msgtype == "px4_msgs/msg/SensorBaro"
    assert np.all(baro.column("pressure") > 50000)  # Pa, untouched
    with pytest.raises(LogFormatError, match="stamp"):
        reader.read("vehicle_local_position", stamp="bogus")  # type: ignore[arg-type]


def test_zero_timestamps_dropped(reader):
    infos = {i.topic: i for i in reader.topics()}
    assert infos["parameter_update"].count == 0 and infos["parameter_update"].start_ns is None
    assert len(reader.read("parameter_update")) == 0


def test_missing_topic_lists_present(reader):
    with pytest.raises(TopicError, match="no topic '/vehicle/pose'; topics present: "
                                         "actuator_armed, actuator_motors"):
        reader.read("/vehicle/pose")


def test_msgtype_names():
    assert ulog_msgtype("vehicle_status") == "px4_msgs/msg/VehicleStatus"
    assert ulog_msgtype("trajectory_setpoint") == "px4_msgs/msg/TrajectorySetpoint"


@pytest.mark.parametrize("content, what", [
    (b"", "empty file"),
    (b"ULog\x01\x12", "truncated ULog header"),
    (b"hello world, not a log at all", "not a PX4 ULog"),
])
def test_bad_files(tmp_path, content, what):
    p = tmp_path / "bad.ulg"
    p.write_bytes(content)
    with pytest.raises(LogFormatError, match=f"bad.ulg: .*{what}"):
        UlogReader(p)
    with pytest.raises(LogFormatError, match="bad.ulg"):
        open_log(p)


def test_truncated_after_definitions(tmp_path):
    p = tmp_path / "cut.ulg"
    p.write_bytes(SAMPLE.read_bytes()[:4000])
    with pytest.raises(LogFormatError, match="cut.ulg: ULog holds no data messages"):
        UlogReader(p)


def test_truncated_midway_reads_what_is_there(tmp_path):
    data = SAMPLE.read_bytes()
    p = tmp_path / "half.ulg"
    p.write_bytes(data[: len(data) // 2])
    with UlogReader(p) as r:
        lp = r.read("vehicle_local_position")
        assert 0 < len(lp) < 313
        full = UlogReader(SAMPLE).read("vehicle_local_position")
        assert np.array_equal(lp.values, full.values[: len(lp)])


_DATA = SAMPLE.read_bytes()


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
# pyulog 1.3.0 looped for ever on this one (a damaged message cut short in the definitions)
@example(cut=2000, flips=[(118, 1880 & 255), (119, 1880 >> 8), (120, 0)])
@given(cut=st.one_of(st.integers(0, 6000), st.integers(0, len(_DATA))),
       flips=st.lists(st.tuples(st.one_of(st.integers(0, 6000), st.integers(0, len(_DATA) - 1)),
                                st.integers(0, 255)), max_size=12))
def test_fuzz_only_ilc_errors(tmp_path_factory, cut, flips):
    """Truncated and mutated logs: reading them either works or raises an IlcError."""
    buf = bytearray(_DATA)
    for pos, val in flips:
        buf[pos] = val
    p = tmp_path_factory.mktemp("fuzz") / "f.ulg"
    p.write_bytes(bytes(buf[:cut]))
    try:
        with open_log(p) as r:
            for info in r.topics():
                if info.topic in ("vehicle_local_position", "trajectory_setpoint",
                                  "vehicle_status"):
                    r.read(info.topic)
    except IlcError:
        pass
