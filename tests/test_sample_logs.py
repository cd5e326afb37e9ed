"""The promise of sample_logs/README.md: regenerating a sample log with its command gives the
same messages within 1e-9 (bit-identical on one platform), with identical stamps."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np

from ilctool.io.readers import open_log

SAMPLES = Path(__file__).resolve().parent.parent / "sample_logs"
TOLERANCE = 1e-9
NAME = "paper_before_learning.mcap"


def _command(name: str) -> list[str]:
    """The 'made with' command of ``name`` in sample_logs/README.md."""
    text = (SAMPLES / "README.md").read_text(encoding="utf-8")
    row = next(ln for ln in text.splitlines() if ln.startswith(f"| `{name}`"))
    cmd = re.findall(r"`(ilctool simulate [^`]+)`", row)
    assert len(cmd) == 1, row
    return [sys.executable, "-m", "ilctool", "-q", *cmd[0].split()[1:]]


def _messages(path: Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    with open_log(path) as reader:
        for info in reader.topics():
            topic = info if isinstance(info, str) else info.topic
            if topic == "/ilc/metadata":  # a string record, compared as metadata below
                continue
            sig = reader.read(topic)
            out[topic] = (np.asarray(sig.t_ns), np.asarray(sig.values, dtype=float))
        out["metadata"] = (np.array([]), np.array([repr(sorted(reader.metadata().items()))]))
    return out


def test_regenerated_sample_log_matches(tmp_path):
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        res = subprocess.run(_command(NAME), cwd=tmp_path / sub, capture_output=True,
                             text=True, timeout=300)
        assert res.returncode == 0, res.stderr
    a, b = tmp_path / "a" / NAME, tmp_path / "b" / NAME
    assert a.read_bytes() == b.read_bytes()  # same platform: bit-identical
    new, kept = _messages(a), _messages(SAMPLES / NAME)
    assert new.keys() == kept.keys()
    for topic, (t_ns, values) in kept.items():
        assert np.array_equal(new[topic][0], t_ns), topic
        if topic == "metadata":
            assert new[topic][1][0] == values[0]
        else:
            np.testing.assert_allclose(new[topic][1], values, rtol=0, atol=TOLERANCE,
                                       err_msg=topic)
