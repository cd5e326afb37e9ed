"""A simulator log holds the contract topics, rates, labels and metadata, in every format, as read
by independent readers (mcap + mcap_ros2, rosbags AnyReader) and by ilctool's own."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ilctool.core.types import Corrections
from ilctool.io.readers import open_log
from ilctool.io.writers import write_log
from ilctool.rig.parameters import INPUT_NAMES
from ilctool.sim.rig.recording import STATE_LABELS, TOPICS, euler_to_quaternion, to_recording
from ilctool.sim.rig.run import SimConfig, simulate

CIRCLES = 2
NAMES = {"mcap": "log.mcap", "rosbag2": "bag2", "rosbag2-mcap": "bag2m", "rosbag1": "log.bag"}


@pytest.fixture(scope="module")
def flight():
    c1 = Corrections(iteration=3, order=1, omega=4.146325614702006, inputs=INPUT_NAMES,
                     r0=[0.05, 0.0, 0.0, 0.0], r=[[0.1, 0.0, 0.0, 0.0]],
                     s=[[0.0, 0.01, 0.0, 0.0]])
    return simulate(SimConfig(scenario="paper", circles=CIRCLES, seed=3,
                              corrections=[(0, None), (1, c1)], corrections_sha256="ab" * 32))


@pytest.fixture(scope="module")
def recording(flight):
    return to_recording(flight)


@pytest.fixture(scope="module")
def logs(tmp_path_factory, recording):
    d = tmp_path_factory.mktemp("simlogs")
    return {fmt: write_log(d / name, recording, fmt) for fmt, name in NAMES.items()}


def test_recording_topics_types_and_counts(flight, recording):
    k = len(flight.t_control_s)
    n = len(flight.t_s)
    assert {t.topic: t.msgtype for t in recording.topics} == TOPICS
    counts = {t.topic: len(t) for t in recording.topics}
    assert counts == {"/vehicle/pose": n, "/pendulum/position": n, "/vehicle/reference": k + 1,
                      "/vehicle/state": k, "/vehicle/command": k, "/ilc/correction": k,
                      "/ilc/iteration": k, "/ilc/metadata": 1}
    assert n == 4 * k + 1
    assert recording.topic("/vehicle/state").labels == STATE_LABELS
    assert recording.topic("/vehicle/command").labels == ("a", "mu_dot", "nu_dot", "alpha_dot")
    assert recording.topic("/ilc/correction").labels == ("a", "mu_dot", "nu_dot", "alpha_dot")
    assert all(t.frame_id == "world" for t in recording.topics)


def test_recording_metadata(flight, recording):
    meta = recording.metadata
    assert set(meta) == {"ilctool.circle", "ilctool.run"}
    circle = meta["ilctool.circle"]
    assert set(circle) == {"cx", "cy", "z0", "radius", "omega"}
    assert float(circle["omega"]) == flight.params.omega
    assert float(circle["radius"]) == 0.3 and float(circle["z0"]) == 1.0
    run = meta["ilctool.run"]
    assert {"scenario", "seed", "iteration", "corrections_sha256", "version"} <= set(run)
    assert run["scenario"] == "paper" and run["seed"] == "3" and run["iteration"] == "0"
    assert run["corrections_sha256"] == "ab" * 32
    assert run["schedule"].endswith(":3") and run["schedule"].startswith("0.020000:0,")
    assert all(isinstance(v, str) for rec in meta.values() for v in rec.values())
    (payload,) = recording.topic("/ilc/metadata").strings
    assert json.loads(payload) == {k: dict(v) for k, v in meta.items()}


def test_quaternions_are_the_zyx_euler_angles():
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(0)
    ang = rng.uniform(-1.0, 1.0, (50, 3))
    q = euler_to_quaternion(ang[:, 0], ang[:, 1], ang[:, 2])
    ref = Rotation.from_euler("ZYX", ang).as_quat()  # intrinsic z-y-x = Rz Ry Rx, (x, y, z, w)
    np.testing.assert_allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-12)


def _rates(stamps_ns: list[int]) -> float:
    t = np.array(stamps_ns, dtype=np.int64)
    return (len(t) - 1) / ((t[-1] - t[0]) * 1e-9)


def _anyreader_messages(path: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = {}
    store = get_typestore(Stores.ROS2_HUMBLE)
    with AnyReader([path], default_typestore=store) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((conn.msgtype, t,
                                                   reader.deserialize(raw, conn.msgtype)))
    return out


def _stamp(msg) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


@pytest.mark.parametrize("fmt", list(NAMES))
def test_every_format_reads_back_with_rosbags(fmt, logs, flight):
    got = _anyreader_messages(Path(logs[fmt]))
    assert {topic: msgs[0][0] for topic, msgs in got.items()} == TOPICS
    start = flight.config.start_time_ns
    pose = got["/vehicle/pose"]
    stamps = [_stamp(m) for _, _, m in pose]
    assert stamps == [start + round(t * 1e9) for t in flight.t_s]
    assert [t for _, t, _ in pose] == [s + 10_000_000 for s in stamps]  # logged on arrival
    assert _rates(stamps) == pytest.approx(200.0)
    xyz = np.array([[m.pose.position.x, m.pose.position.y, m.pose.position.z] for *_, m in pose])
    np.testing.assert_array_equal(xyz, flight.pose_measured[:, :3])
    pend = np.array([[m.point.x, m.point.y, m.point.z] for *_, m in got["/pendulum/position"]])
    np.testing.assert_array_equal(pend, flight.pendulum_measured)
    state = got["/vehicle/state"]
    assert state[0][2].layout.dim[0].label == ",".join(STATE_LABELS)
    vals = np.array([m.data for *_, m in state])
    np.testing.assert_array_equal(vals[:, :13], flight.estimate)
    np.testing.assert_array_equal(vals[:, 13], flight.theta_control)
    assert _rates([t for _, t, _ in state]) == pytest.approx(50.0)
    cmd = np.array([m.data for *_, m in got["/vehicle/command"]])
    np.testing.assert_array_equal(cmd, flight.command)
    corr = got["/ilc/correction"]
    assert corr[0][2].layout.dim[0].label == "a,mu_dot,nu_dot,alpha_dot"
    np.testing.assert_array_equal(np.array([m.data for *_, m in corr]), flight.correction)
    its = [m.data for *_, m in got["/ilc/iteration"]]
    assert its == flight.iteration.tolist() and its[0] == 0 and its[-1] == 3
    ref = got["/vehicle/reference"]
    yaw = np.array([2.0 * np.arctan2(m.pose.orientation.z, m.pose.orientation.w)
                    for *_, m in ref])
    theta = flight.theta[::4]
    np.testing.assert_allclose(np.unwrap(yaw), theta, atol=1e-9)
    ((_, _, meta),) = got["/ilc/metadata"]
    assert json.loads(meta.data)["ilctool.circle"]["radius"] == "0.3"


@pytest.mark.parametrize("fmt", ["mcap", "rosbag2-mcap"])
def test_mcap_files_read_back_with_mcap_ros2(fmt, logs, flight, recording):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = Path(logs[fmt])
    if path.is_dir():
        (path,) = path.glob("*.mcap")
    counts: dict[str, int] = {}
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        for schema, _channel, _, decoded in reader.iter_decoded_messages(
                topics=["/vehicle/command"]):
            assert schema.name == "std_msgs/msg/Float64MultiArray"
            assert decoded.layout.dim[0].label == "a,mu_dot,nu_dot,alpha_dot"
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    assert header.profile == "ros2"
    for ch in summary.channels.values():
        assert ch.message_encoding == "cdr" and "offered_qos_profiles" in ch.metadata
        assert summary.schemas[ch.schema_id].encoding == "ros2msg"
        counts[ch.topic] = summary.statistics.channel_message_counts[ch.id]
    assert counts == {t.topic: len(t) for t in recording.topics}
    if fmt == "mcap":  # MCAP metadata records (rosbag2 keeps them in metadata.yaml instead)
        assert meta == {k: dict(v) for k, v in recording.metadata.items()}


@pytest.mark.parametrize("fmt", list(NAMES))
def test_ilctool_reader_sees_the_contract(fmt, logs, flight):
    with open_log(logs[fmt]) as reader:
        infos = {i.topic: i for i in reader.topics()}
        assert set(infos) == set(TOPICS)
        assert infos["/vehicle/pose"].rate_hz == pytest.approx(200.0, rel=1e-6)
        assert infos["/vehicle/state"].rate_hz == pytest.approx(50.0, rel=1e-6)
        state = reader.read("/vehicle/state")
        assert state.fields == STATE_LABELS
        np.testing.assert_array_equal(state.values[:, :13], flight.estimate)
        meta = reader.metadata()
    assert meta["ilctool.circle"]["omega"] == repr(flight.params.omega)
    assert meta["ilctool.run"]["scenario"] == "paper"


def test_sample_log_size_is_small(logs):
    assert Path(logs["mcap"]).stat().st_size < 400_000  # 2 circles; 8 circles stay < 1 MB
