"""Vehicles of a fleet log, from the topic names and from a tf tree."""

from __future__ import annotations

from ilctool.io.readers import open_log
from ilctool.io.topics import resolve_topic_map
from ilctool.io.vehicles import discover_vehicles, tf_child_frames, vehicle_maps
from ilctool.sim.archive import write_fleet_log


def _resolved(maps, present):
    return {v: resolve_topic_map(m, present) for v, m in maps.items()}


def test_crazyswarm2_namespaces():
    present = ["/cf1/pose", "/cf1/cmd_full_state", "/cf2/pose", "/cf2/cmd_full_state",
               "/cf3/pose", "/rosout"]  # cf3 has no reference: not a vehicle
    maps = vehicle_maps(present)
    assert list(maps) == ["cf1", "cf2"]
    roles = _resolved(maps, present)
    assert roles["cf2"]["measured"] == "/cf2/pose"
    assert roles["cf2"]["reference"] == "/cf2/cmd_full_state"
    assert maps["cf2"].name == "crazyswarm2@cf2"


def test_prefixed_presets_and_shared_iteration():
    present = ["/uav1/mavros/local_position/pose", "/uav1/mavros/setpoint_position/local",
               "/px4_2/fmu/out/vehicle_local_position_v1", "/px4_2/fmu/in/trajectory_setpoint",
               "/d3/vehicle/pose", "/d3/vehicle/reference", "/d3/pendulum/position",
               "/ilc/iteration", "/pendulum/position"]
    maps = vehicle_maps(present)
    roles = _resolved(maps, present)
    assert roles["uav1"]["measured"] == "/uav1/mavros/local_position/pose"
    assert roles["px4_2"]["measured"] == "/px4_2/fmu/out/vehicle_local_position_v1"
    assert roles["px4_2"]["reference"] == "/px4_2/fmu/in/trajectory_setpoint"
    # d3 flies the simulator's topics under its namespace: its own pendulum, the shared
    # iteration topic
    assert roles["d3"]["measured"] == "/d3/vehicle/pose"
    assert roles["d3"]["pendulum"] == "/d3/pendulum/position"
    assert roles["d3"]["iteration"] == "/ilc/iteration"
    assert set(maps) == {"uav1", "px4_2", "d3"}


def test_single_vehicle_and_nothing():
    assert list(vehicle_maps(["/vehicle/pose", "/vehicle/reference"])) == ["vehicle"]
    assert vehicle_maps(["/a/b", "c", "/x/pose"]) == {}
    assert vehicle_maps([]) == {}


def test_tf_frames_with_reference_frames_or_topics():
    present = ["/tf", "/cf2/cmd_full_state"]
    maps = vehicle_maps(present, {"/tf": ["cf1", "cf1_ref", "cf2", "cf3", "world"]})
    assert list(maps) == ["cf1", "cf2"]  # cf3 and world have no reference
    assert (maps["cf1"].measured.child_frame, maps["cf1"].reference.child_frame) == (
        "cf1", "cf1_ref")
    assert maps["cf2"].reference.topics[0] == "/cf2/cmd_full_state"
    assert maps["cf2"].measured.topics == ("/tf",)


def test_discover_from_written_logs(tmp_path):
    path, _ = write_fleet_log(tmp_path / "tree", [1, 2], "rosbag1", tf=True, circles=2)
    with open_log(path) as reader:
        assert tf_child_frames(reader, "/tf") == ["cf1", "cf2"]
        maps = discover_vehicles(reader)
    assert list(maps) == ["cf1", "cf2"]
    assert maps["cf2"].measured.child_frame == "cf2"
    path, _ = write_fleet_log(tmp_path / "ns", [1, 2, 3], "mcap", circles=2)
    with open_log(path) as reader:
        assert list(discover_vehicles(reader)) == ["cf1", "cf2", "cf3"]
