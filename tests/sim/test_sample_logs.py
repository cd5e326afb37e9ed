"""The bundled sample logs open with ilctool's readers and hold the simulator's contract."""

from __future__ import annotations

from pathlib import Path

import pytest

from ilctool.io.readers import open_log
from ilctool.sim.rig.recording import STATE_LABELS, TOPICS

SAMPLES = Path(__file__).resolve().parents[2] / "sample_logs"
LOGS = {
    "paper_before_learning.mcap": ("paper", 8),
    "noise_only_4c.mcap": ("noise-only", 4),
    "paper_4c_rosbag2": ("paper", 4),
    "paper_4c_rosbag2_mcap": ("paper", 4),
    "paper_4c.bag": ("paper", 4),
}


@pytest.mark.parametrize("name", sorted(LOGS))
def test_sample_log_contract(name):
    scenario, circles = LOGS[name]
    path = SAMPLES / name
    assert path.exists(), f"{path} missing (see sample_logs/README.md)"
    assert name in (SAMPLES / "README.md").read_text(encoding="utf-8")
    with open_log(path) as reader:
        infos = {i.topic: i for i in reader.topics()}
        assert {t: i.msgtype for t, i in infos.items()} == TOPICS
        assert infos["/vehicle/pose"].rate_hz == pytest.approx(200.0, rel=1e-6)
        assert infos["/vehicle/state"].rate_hz == pytest.approx(50.0, rel=1e-6)
        assert reader.read("/vehicle/state").fields == STATE_LABELS
        meta = reader.metadata()
    run = meta["ilctool.run"]
    assert run["scenario"] == scenario and float(run["circles"]) == circles
    assert set(meta["ilctool.circle"]) == {"cx", "cy", "z0", "radius", "omega"}
