"""Topic maps: defaults, presets, TOML files, resolution against a log's topics."""

from __future__ import annotations

import pytest

from ilctool.errors import TopicError
from ilctool.io.topics import PRESETS, RoleSpec, TopicMap, load_topic_map, preset, resolve_topic_map


def test_default_is_the_simulator_contract():
    m = TopicMap()
    assert m.measured.topic == "/vehicle/pose" and m.measured.fields == ("x", "y", "z")
    assert m.reference.topic == "/vehicle/reference"
    assert m.pendulum is not None and m.pendulum.topic == "/pendulum/position"
    assert m.iteration is not None and m.iteration.topic == "/ilc/iteration"
    assert preset("ilctool") == m


@pytest.mark.parametrize("name, measured, reference", [
    ("px4", "vehicle_local_position", "trajectory_setpoint"),
    ("mavros", "/mavros/local_position/pose", "/mavros/setpoint_position/local"),
    ("crazyswarm2", "/cf1/pose", "/cf1/cmd_full_state"),
    ("crazyflie", "stateEstimateZ", "ctrltargetZ"),
    ("ardupilot", "PSC/position", "PSC/target"),
    ("mavlink", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED"),
    ("generic", "measured", "reference"),
])
def test_presets(name, measured, reference):
    m = preset(name)
    assert m.name == name
    assert m.measured.topic == measured and m.reference.topic == reference


def test_px4_candidates():
    m = preset("px4")
    topics = resolve_topic_map(m, ["vehicle_local_position", "vehicle_local_position_setpoint"])
    assert topics["reference"] == "vehicle_local_position_setpoint"
    topics = resolve_topic_map(m, ["/fmu/out/vehicle_local_position", "trajectory_setpoint"])
    assert topics["measured"] == "/fmu/out/vehicle_local_position"
    assert topics["pendulum"] is None and topics["iteration"] is None


def test_px4_versioned_ros2_topics():
    """PX4 v1.16+ appends ``_v<N>`` to the ROS 2 topics of versioned messages."""
    m = preset("px4")
    present = ["/fmu/out/vehicle_local_position_v1", "/fmu/in/trajectory_setpoint",
               "/fmu/out/vehicle_status_v1"]
    topics = resolve_topic_map(m, present)
    assert topics["measured"] == "/fmu/out/vehicle_local_position_v1"
    assert topics["reference"] == "/fmu/in/trajectory_setpoint"
    # the unversioned name wins over a versioned one; among versions the highest (numerically)
    assert resolve_topic_map(m, present + ["/fmu/out/vehicle_local_position"])[
        "measured"] == "/fmu/out/vehicle_local_position"
    several = ["/fmu/out/vehicle_local_position_v2", "/fmu/out/vehicle_local_position_v10",
               "/fmu/out/vehicle_local_position_v9", "/fmu/in/trajectory_setpoint_v1"]
    topics = resolve_topic_map(m, several)
    assert topics["measured"] == "/fmu/out/vehicle_local_position_v10"
    assert topics["reference"] == "/fmu/in/trajectory_setpoint_v1"
    # not a version suffix: no match
    with pytest.raises(TopicError, match="no measured topic"):
        resolve_topic_map(m, ["/fmu/out/vehicle_local_position_valid",
                              "/fmu/in/trajectory_setpoint"])


def test_topic_patterns(tmp_path):
    m = TopicMap(measured=RoleSpec(("/cf[0-9]/pose",)), reference=RoleSpec(("/cf?/target",)),
                 pendulum=None, iteration=None, name="pat")
    topics = resolve_topic_map(m, ["/cf3/pose", "/cf3/target", "/cf3/posex"])
    assert topics["measured"] == "/cf3/pose" and topics["reference"] == "/cf3/target"
    with pytest.raises(TopicError, match=r"log.mcap: measured topic pattern '/cf\[0-9\]/pose' "
                                         "matches several topics: /cf1/pose, /cf2/pose; name one"):
        resolve_topic_map(m, ["/cf1/pose", "/cf2/pose", "/cf1/target"], "log.mcap")
    with pytest.raises(TopicError, match=r"no reference topic '/cf\?/target'"):
        resolve_topic_map(m, ["/cf1/pose", "/cf12/target"])
    p = tmp_path / "map.toml"
    p.write_text('preset = "px4"\n[measured]\n'
                 'topic = "/px4_[0-9]*/fmu/out/vehicle_local_position"\n')
    topics = resolve_topic_map(load_topic_map(p), ["/px4_1/fmu/out/vehicle_local_position",
                                                  "/fmu/in/trajectory_setpoint"])
    assert topics["measured"] == "/px4_1/fmu/out/vehicle_local_position"


def test_unknown_preset_lists_options():
    with pytest.raises(TopicError, match="unknown topic preset 'ros'; presets: ilctool, px4, "
                                         "mavros, crazyswarm2, crazyflie, ardupilot, mavlink, "
                                         "generic"):
        preset("ros")
    assert list(PRESETS) == ["ilctool", "px4", "mavros", "crazyswarm2", "crazyflie", "ardupilot",
                             "mavlink", "generic"]


def test_missing_topic_lists_present():
    with pytest.raises(TopicError, match=r"log.mcap: no reference topic '/vehicle/reference' "
                                         r"\(preset ilctool\); topics present: /a, /vehicle/pose"):
        resolve_topic_map(TopicMap(), ["/vehicle/pose", "/a"], "log.mcap")
    topics = resolve_topic_map(TopicMap(), ["/vehicle/pose", "/vehicle/reference"])
    assert topics["pendulum"] is None  # optional unless required
    with pytest.raises(TopicError, match="no pendulum topic"):
        resolve_topic_map(TopicMap(), ["/vehicle/pose", "/vehicle/reference"],
                          required=("measured", "reference", "pendulum"))


def test_toml(tmp_path):
    p = tmp_path / "map.toml"
    p.write_text(
        'preset = "mavros"\n'
        "[measured]\n"
        'topic = ["/vrpn/cf1/pose", "/cf1/pose"]\n'
        "[pendulum]\n"
        'topic = "/pole"\n'
        'fields = ["r", "s"]\n'
        "[reference]\n"
        'topic = "/tf"\n'
        'child_frame = "target"\n'
    )
    m = load_topic_map(p)
    assert m.measured.topics == ("/vrpn/cf1/pose", "/cf1/pose")
    assert m.pendulum == RoleSpec(("/pole",), ("r", "s"))
    assert m.reference.child_frame == "target" and m.reference.fields == ("x", "y", "z")
    assert m.iteration is None  # from the mavros preset
    assert m.name == "mavros+map.toml"
    # on top of a base map given by --preset
    q = tmp_path / "q.toml"
    q.write_text('[measured]\ntopic = "/m"\n[iteration]\nfields = ["c0"]\n')
    m = load_topic_map(q, preset("ilctool"))
    assert m.measured.topic == "/m" and m.reference.topic == "/vehicle/reference"
    assert m.iteration == RoleSpec(("/ilc/iteration",), ("c0",))
    r = tmp_path / "off.toml"
    r.write_text("iteration = false\n")
    assert load_topic_map(r).iteration is None


@pytest.mark.parametrize("text, what", [
    ("[measured\n", "not valid TOML"),
    ("[measurd]\ntopic='/a'\n", "unknown key.*measurd"),
    ("[measured]\ntopic='/a'\nfield='x'\n", r"\[measured\] has unknown key.*field"),
    ("[measured]\ntopic=3\n", "topic must be a string"),
    ("[measured]\ntopic='/a'\nfields=['x']\n", "bad.toml: topic map: role measured needs 3"),
    ("measured = false\n", "cannot be disabled"),
    ("preset = 'nope'\n", "unknown topic preset 'nope'"),
    ("[reference]\ntopic='/a'\nchild_frame=1\n", "child_frame must be a string"),
    ("measured = 3\n", "must be a table"),
])
def test_bad_toml(tmp_path, text, what):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(TopicError, match=what):
        load_topic_map(p)


def test_toml_missing_file(tmp_path):
    with pytest.raises(TopicError, match="nope.toml: topic map file not found"):
        load_topic_map(tmp_path / "nope.toml")
