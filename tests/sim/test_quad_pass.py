"""The bundled quad flying one pass of a piecewise-polynomial trajectory (Crazyswarm CSV)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.core.paths.trajectory import PolynomialTrajectory
from ilctool.errors import FileFormatError, SimulationError
from ilctool.io.readers import open_log
from ilctool.io.trajectory_csv import file_sha256, read_trajectory_csv
from ilctool.sim.quad.run import QuadConfig, simulate_quad
from ilctool.sim.quad.schedule import PassSource, pass_schedule
from ilctool.workflows.quad import fly_quad, quad_config, trajectory_source

FIGURE8 = Path(__file__).resolve().parents[1] / "data" / "crazyswarm2" / "figure8.csv"


def run(capsys, *args: str) -> tuple[int, str, str]:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def test_schedule_hovers_flies_the_pass_and_holds_the_end() -> None:
    traj = read_trajectory_csv(FIGURE8).with_timescale(2.0).with_offset([0.5, -0.2, 1.0])
    sched = pass_schedule(PassSource(traj, 1.5, 1.0), dt_s=0.01)
    assert sched.approach_s == pytest.approx(1.5) and sched.period_s == traj.wall_duration
    before, after = sched.tau_s < 0, sched.tau_s > traj.wall_duration
    np.testing.assert_allclose(sched.position[before], np.tile([0.5, -0.2, 1.0],
                                                               (int(before.sum()), 1)),
                               atol=1e-12)
    assert not np.any(sched.velocity[before]) and not np.any(sched.acceleration[after])
    inside = ~before & ~after
    # the setpoint at wall time S tau of the pass is the polynomial at trajectory time tau,
    # evaluated here independently, piece by piece (numpy.polynomial)
    tau = sched.tau_s[inside] / 2.0
    knots = np.concatenate([[0.0], np.cumsum(traj.durations)])
    piece = np.clip(np.searchsorted(knots, tau, side="right") - 1, 0, traj.n_pieces - 1)
    for axis in range(3):
        want = [np.polynomial.polynomial.polyval(tau[i] - knots[p], traj.coefficients[p, axis])
                for i, p in enumerate(piece)]
        np.testing.assert_allclose(sched.position[inside, axis],
                                   np.array(want) + traj.offset[axis], atol=1e-12)
        dwant = [np.polynomial.polynomial.polyval(
            tau[i] - knots[p], np.polynomial.polynomial.polyder(traj.coefficients[p, axis]))
            for i, p in enumerate(piece)]
        np.testing.assert_allclose(sched.velocity[inside, axis], np.array(dwant) / 2.0,
                                   atol=1e-12)
    assert sched.t_s[-1] >= 1.5 + traj.wall_duration + 1.0 - 1e-9


def test_slow_pass_without_disturbances_is_flown_closely() -> None:
    """Scenario ``none``: the quad starts in equilibrium hover and stays there until the pass;
    a pass ten times slower than written is followed within a few mm (the lag of the loop at
    0.09 m/s), the written speed (1.2 m/s) with centimetres of lag."""
    slow = read_trajectory_csv(FIGURE8).with_timescale(10.0).with_offset([0.0, 0.0, 1.0])
    res = simulate_quad(QuadConfig(source=PassSource(slow, 1.0, 1.0), scenario="none"))
    s = res.schedule
    hover = s.tau_s < 0
    np.testing.assert_allclose(res.position[hover], s.position[hover], atol=1e-9)
    err = np.linalg.norm(res.error()[(s.tau_s >= 0) & (s.tau_s <= s.period_s)], axis=1)
    assert 1e-4 < float(np.max(err)) < 0.01
    fast = simulate_quad(QuadConfig(source=PassSource(slow.with_timescale(1.0), 1.0, 1.0),
                                    scenario="none"))
    f = fast.schedule
    assert float(np.max(np.linalg.norm(fast.error()[f.tau_s >= 0], axis=1))) > 0.05


def test_log_holds_setpoint_pose_and_the_trajectory(tmp_path: Path) -> None:
    src = trajectory_source(FIGURE8, timescale=2.0, relative=True, start_m=(1.0, 2.0, 1.5),
                            hover_before_s=1.0, hover_after_s=0.5)
    np.testing.assert_allclose(src.trajectory.start_position(), [1.0, 2.0, 1.5], atol=1e-12)
    flight = fly_quad(quad_config(src, scenario="noise-only", seed=3), tmp_path / "p.mcap")
    with open_log(tmp_path / "p.mcap") as log:
        meta = log.metadata()
        ref = log.read("/cf1/cmd_full_state")
        pose = log.read("/cf1/pose")
    rec = meta["ilctool.trajectory"]
    assert rec["file"] == "figure8.csv" and rec["sha256"] == file_sha256(FIGURE8)
    assert float(rec["timescale"]) == 2.0 and rec["relative"] == "true"
    assert float(rec["pass_s"]) == pytest.approx(2.0 * 7.283185)
    assert float(rec["start_s"]) == pytest.approx(1.0)
    assert float(rec["offset_z"]) == pytest.approx(1.5) and int(rec["pieces"]) == 10
    assert meta["ilctool.run"]["source"] == "trajectory" and "ilctool.path" not in meta
    t = (ref.t_ns - ref.t_ns[0]) * 1e-9
    # 1e-6: figure8.csv's pieces (six decimals) meet at their knots to 5e-7 m, and a stamp's
    # rounding to 1 ns may pick the other piece
    np.testing.assert_allclose(ref.values[:, :3], src.trajectory.position(t - 1.0), atol=1e-6)
    np.testing.assert_allclose(pose.values[:, :3], flight.result.position_measured, atol=1e-9)


def test_bad_sources_are_refused(tmp_path: Path) -> None:
    traj = PolynomialTrajectory([1.0], np.zeros((1, 4, 8)))
    with pytest.raises(SimulationError, match="hover_before_s"):
        PassSource(traj, hover_before_s=-1.0)
    with pytest.raises(SimulationError, match="hover_after_s"):
        PassSource(traj, hover_after_s=math.inf)
    bad = tmp_path / "bad.csv"
    bad.write_text("Duration,x^0\n1,2\n")
    with pytest.raises(FileFormatError, match="bad.csv"):
        trajectory_source(bad)


def test_cli_flies_one_pass(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    out = tmp_path / "pass.mcap"
    code, text, err = run(capsys, "simulate", "--vehicle", "quad", "--trajectory", str(FIGURE8),
                          "--timescale", "2", "--relative", "--start", "0,0,1.2",
                          "--scenario", "none", "-o", str(out))
    assert code == 0, err
    assert "one pass of figure8.csv" in text and "timescale 2" in text and "relative" in text
    with open_log(out) as log:
        assert log.metadata()["ilctool.trajectory"]["offset_z"] == "1.2"


@pytest.mark.parametrize(("args", "match", "status"), [
    (["--vehicle", "quad", "--trajectory", str(FIGURE8), "--path", "circle"],
     "--trajectory applies to --vehicle quad", 2),
    (["--trajectory", str(FIGURE8)], "--trajectory applies to --vehicle quad", 2),
    (["--vehicle", "quad", "--path", "circle", "--timescale", "2"], "apply to --trajectory", 2),
    (["--vehicle", "quad", "--trajectory", str(FIGURE8), "--circles", "2"], "do not apply", 2),
    (["--vehicle", "quad", "--trajectory", str(FIGURE8), "--start", "0,0,1"],
     "--start applies to --relative", 2),
    (["--vehicle", "quad", "--trajectory", str(FIGURE8), "--relative", "--start", "0,1"],
     "three numbers", 2),
])
def test_cli_usage_errors(tmp_path: Path, capsys, args: list[str], match: str,  # noqa: ANN001
                          status: int) -> None:
    code, _, err = run(capsys, "simulate", "-o", str(tmp_path / "x.mcap"), *args)
    assert code == status and match in err
    assert not (tmp_path / "x.mcap").exists()


def test_cli_bad_trajectory_file_is_one_line(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    bad = tmp_path / "t.csv"
    bad.write_text("Duration,x^0\n")
    code, _, err = run(capsys, "simulate", "--vehicle", "quad", "--trajectory", str(bad),
                       "-o", str(tmp_path / "x.mcap"))
    assert code == 1 and "t.csv" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "x.mcap").exists()
