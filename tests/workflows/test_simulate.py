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


def test_simulate_in_memory_and_to_a_log(tmp_path):
    from ilctool import OutputExistsError, fit_log, simulate

    mem = simulate(scenario="none", circles=4.0, seed=2)
    assert mem.log is None and mem.fmt is None
    flight = simulate(tmp_path / "f.bag", scenario="none", circles=4.0, seed=2)
    assert flight.fmt == "rosbag1" and flight.log == tmp_path / "f.bag" and flight.log.exists()
    # the same flight: same seed, same samples
    assert (mem.result.pose_measured == flight.result.pose_measured).all()
    fit = fit_log(flight.log, circles=1, settle=1)
    assert fit.source["format"] == "rosbag1"
    with pytest.raises(OutputExistsError, match="exists"):
        simulate(tmp_path / "f.bag", scenario="none", circles=4.0)
