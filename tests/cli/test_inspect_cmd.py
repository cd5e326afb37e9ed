"""``ilctool inspect``: simulator-style logs, the real PX4 hover log, JSON, bad input."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from tests.ingest_helpers import synthetic_log, write_any

PX4_SAMPLE = Path(__file__).resolve().parent.parent / "data" / "px4" / "sample_px4_events.ulg"


def run(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    out, err = capsys.readouterr()
    return exc.value.code, out, err


@pytest.fixture(scope="module")
def two_iterations(tmp_path_factory):
    period = 2 * np.pi / 3.0
    log = synthetic_log(omega=-3.0, radius=0.5, centre=(1.0, 2.0), z0=1.2, n_circles=9.5,
                        iteration_changes=[(4.2 * period, 1)], seed=31)
    return log, write_any(tmp_path_factory.mktemp("insp") / "two", log.recording, "mcap")


def test_help(capsys):
    code, out, _ = run(["inspect", "--help"], capsys)
    assert code == 0 and "Examples:" in out and "--json" in out and "--preset" in out


def test_inspect_circle_and_iterations(two_iterations, capsys):
    log, path = two_iterations
    code, out, err = run(["inspect", str(path)], capsys)
    assert code == 0, err
    assert "format:    mcap" in out
    assert re.search(r"duration:  19\.8\d+ s \(4 topics\)", out)
    assert re.search(r"/vehicle/pose\s+geometry_msgs/msg/PoseStamped\s+\d+ msgs\s+200\.\d+ Hz",
                     out)
    assert re.search(r"/ilc/iteration\s+std_msgs/msg/Int32\s+\d+ msgs\s+50\.00 Hz", out)
    assert "ilctool.circle: cx=1.0, cy=2.0, omega=-3.0, radius=0.5, z0=1.2" in out
    assert ("circle:    centre (1.0000, 2.0000) m, z0 1.2000 m, R 0.5000 m, Omega -3.0000 "
            "rad/s (clockwise, 2.094 s a round)") in out
    assert "9 complete circles" in out
    # the first iteration from the log's start, the last to its end (19.895 s)
    assert re.search(r"\s+0: 0\.000\.\.8\.\d+ s, circles 0\.\.3 \(4\)", out)
    assert re.search(r"\s+1: 8\.\d+\.\.19\.895 s, circles 5\.\.8 \(4\)", out)


def test_inspect_json(two_iterations, capsys):
    _, path = two_iterations
    code, out, _ = run(["inspect", str(path), "--json"], capsys)
    assert code == 0
    doc = json.loads(out)
    assert doc["format"] == "mcap" and doc["preset"] == "ilctool"
    assert doc["circle"]["radius"] == pytest.approx(0.5)
    assert doc["circle"]["omega"] == pytest.approx(-3.0)
    assert doc["circle"]["complete_circles"] == 9
    assert [it["iteration"] for it in doc["iterations"]] == [0, 1]
    assert doc["iterations"][0]["start_s"] is None
    counts = {t["topic"]: t["count"] for t in doc["topics"]}
    assert counts["/vehicle/reference"] == 1 + int(9.5 * 2 * np.pi / 3.0 * 50)


def test_inspect_px4_hover(capsys):
    code, out, err = run(["inspect", str(PX4_SAMPLE)], capsys)
    assert code == 0, err
    assert "format:    ulog" in out and "(69 topics)" in out
    assert re.search(r"duration:  31\.\d+ s", out)
    assert re.search(r"vehicle_local_position\s+px4_msgs/msg/VehicleLocalPosition\s+313 msgs"
                     r"\s+10\.0\d Hz", out)
    assert "topic map: px4 (measured=vehicle_local_position, reference=trajectory_setpoint)" \
        in out
    assert "no circular reference detected" in out
    assert "ulog.info: " in out and "sys_name=PX4" in out


def test_inspect_wrong_preset_still_describes(two_iterations, capsys):
    _, path = two_iterations
    code, out, _ = run(["inspect", str(path), "--preset", "mavros"], capsys)
    assert code == 0
    assert "no circular reference detected" in out and "topics present: /ilc/iteration" in out
    assert "/vehicle/pose" in out


@pytest.mark.parametrize("content, message", [
    (b"", "empty file"),
    (b"#ROSBAG V2.0\nnot really", "bad.bag"),
    (b"\x89MCAP0\r\n\x01\x00", "bad.bag"),
])
def test_inspect_bad_file(tmp_path, capsys, content, message):
    p = tmp_path / "bad.bag"
    p.write_bytes(content)
    code, out, err = run(["-q", "inspect", str(p)], capsys)
    assert code == 1 and out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: bad.bag") and message in lines[0]
