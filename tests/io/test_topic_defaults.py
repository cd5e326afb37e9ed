"""``[defaults]`` of a topic map: how the laps of its logs are chosen unless the command line
says (``--preset nanobench``: ``--settle 0 --circles all --settle-time 2``)."""

from __future__ import annotations

import pytest

from ilctool.errors import TopicError
from ilctool.io.topics import LapDefaults, load_topic_map, preset

TABLE = '[table]\ntime = "t"\n[measured]\nfields = ["a", "b", "c"]\n' \
        '[reference]\nfields = ["d", "e", "f"]\n'


def test_table_and_topic_maps_carry_defaults(tmp_path):
    p = tmp_path / "t.toml"
    p.write_text(TABLE + '[defaults]\nsettle = 1\ncircles = 2\nsettle_time = 1.5\n')
    assert load_topic_map(p).defaults == LapDefaults(1, 2, 1.5)
    q = tmp_path / "m.toml"
    q.write_text('preset = "mavros"\n[defaults]\ncircles = "all"\n')
    tmap = load_topic_map(q)
    assert tmap.defaults == LapDefaults(None, "all", None)
    assert tmap.measured.topic == "/mavros/local_position/pose"
    # a map without [defaults] keeps its base preset's
    r = tmp_path / "r.toml"
    r.write_text('[measured]\ntopic = "/pose"\n')
    assert load_topic_map(r, preset("nanobench")).defaults == preset("nanobench").defaults
    assert preset("ilctool").defaults == LapDefaults()  # the simulator's: built-in defaults


@pytest.mark.parametrize("body, what", [
    ("settle = -1", "settle must be an integer >= 0"),
    ("settle = 1.5", "settle must be an integer >= 0"),
    ("settle = true", "settle must be an integer >= 0"),
    ("circles = 0", 'circles must be a positive integer or "all"'),
    ('circles = "some"', 'circles must be a positive integer or "all"'),
    ("settle_time = -2", "settle_time must be a number of seconds >= 0"),
    ("settle_time = nan", "settle_time must be a number of seconds >= 0"),
    ("laps = 3", "unknown key(s) laps"),
])
def test_bad_defaults_are_one_line(tmp_path, body, what):
    p = tmp_path / "t.toml"
    p.write_text(TABLE + f"[defaults]\n{body}\n")
    with pytest.raises(TopicError, match="t.toml: \\[defaults\\]") as err:
        load_topic_map(p)
    assert what in str(err.value) and "\n" not in str(err.value)
