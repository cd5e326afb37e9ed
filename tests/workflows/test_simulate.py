"""Flying the excitation set: bad input is refused before anything is written, and a crashed
flight leaves no corrections file without its log."""

from __future__ import annotations

import pytest

from ilctool.errors import CrashError, IdentificationError, LogFormatError, ScenarioError
from ilctool.workflows.simulate import fly_excitation


@pytest.mark.parametrize("kw, error, match", [
    ({"scenario": "no-such-scenario"}, ScenarioError, "unknown scenario"),
    ({"fmt": "hdf5"}, LogFormatError, "unknown log format 'hdf5'"),
    ({"amplitudes": {"mu-dot": 0.1}}, IdentificationError, "unknown input"),
])
def test_bad_input_writes_nothing(tmp_path, kw, error, match):
    with pytest.raises(error, match=match):
        fly_excitation(tmp_path / "exc", circles=0.5, **kw)
    assert not (tmp_path / "exc").exists() or not any((tmp_path / "exc").iterdir())


def test_crashed_flight_leaves_no_dangling_corrections(tmp_path):
    # flight 0 is the baseline; flight 1 tilts at a constant 30 rad/s: the pendulum falls
    amps = {"a": 0.0, "mu_dot": 30.0}
    with pytest.raises(CrashError, match="fell|diverged"):
        fly_excitation(tmp_path, scenario="none", circles=0.5, amplitudes=amps)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["excite_00.json", "excite_00.mcap"]
