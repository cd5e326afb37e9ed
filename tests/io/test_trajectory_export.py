"""``ilctool export`` of one-pass corrections: the shaped polynomial trajectory and its table."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from ilctool.cli.main import main
from ilctool.core.paths.shaped_trajectory import shaped_trajectory
from ilctool.core.paths.trajectory import PolynomialTrajectory
from ilctool.core.types import Corrections
from ilctool.errors import MismatchError
from ilctool.io.files import read_corrections, write_corrections
from ilctool.io.setpoints import read_setpoints
from ilctool.io.trajectory_csv import read_trajectory_csv
from ilctool.io.trajectory_export import nominal_trajectory, render_trajectory_export
from ilctool.workflows.fit_nominal import load_trajectory
from ilctool.workflows.update_nominal import nominal_record

FIGURE8 = Path(__file__).resolve().parents[1] / "data" / "crazyswarm2" / "figure8.csv"
TIMESCALE = 2.0


def run(capsys, *args: str) -> tuple[int, str, str]:  # noqa: ANN001
    with pytest.raises(SystemExit) as exc:
        main(list(args))
    out = capsys.readouterr()
    return int(exc.value.code or 0), out.out, out.err


def nominal() -> PolynomialTrajectory:
    return read_trajectory_csv(FIGURE8).with_timescale(TIMESCALE)


def one_pass_corrections(order: int = 4, scale: float = 0.02, seed: int = 5) -> Corrections:
    """Setpoint offsets of a pass of figure8.csv at timescale 2, harmonics falling as 1/k."""
    rng = np.random.default_rng(seed)
    nom = nominal()
    k = np.arange(1, order + 1)[:, None]
    return Corrections(
        iteration=1, order=order, omega=2 * math.pi / nom.wall_duration, inputs=("x", "y", "z"),
        r0=rng.normal(0, scale, 3), r=rng.normal(0, scale, (order, 3)) / k,
        s=rng.normal(0, scale, (order, 3)) / k, gamma=0.5, method="pinv",
        nominal=nominal_record(load_trajectory(FIGURE8, timescale=TIMESCALE, relative=True)))


def v_hat(corr: Corrections, t: np.ndarray, period: float) -> np.ndarray:
    """The offsets at wall times ``t`` of the pass, written out."""
    theta = 2 * math.pi * t / period
    k = np.arange(1, corr.order + 1)
    return corr.r0 + np.cos(np.outer(theta, k)) @ corr.r + np.sin(np.outer(theta, k)) @ corr.s


def crazyswarm_eval(data: np.ndarray, tau: float) -> np.ndarray:
    """x, y, z of rows loaded as Crazyswarm does, at trajectory time ``tau`` (Horner, piece by
    piece, as its ``uav_trajectory.Trajectory.eval``)."""
    start = 0.0
    for row in data:
        if tau <= start + row[0]:
            local = tau - start
            return np.array([np.polynomial.polynomial.polyval(local, row[1 + 8 * a:9 + 8 * a])
                             for a in range(3)])
        start += row[0]
    raise AssertionError("beyond the trajectory")


@pytest.fixture
def corr_file(tmp_path: Path) -> Path:
    return write_corrections(tmp_path / "corr1.json", one_pass_corrections())


def test_exported_trajectory_is_the_shaped_path(tmp_path: Path, corr_file: Path,
                                                capsys) -> None:  # noqa: ANN001
    out = tmp_path / "shaped.csv"
    code, text, err = run(capsys, "export", str(corr_file), "--format", "crazyflie",
                          "-o", str(out))
    assert code == 0, err
    assert "timescale 2" in text and "10 pieces" in text and not err
    # loadable as Crazyswarm loads it, the header alone skipped
    data = np.loadtxt(out, delimiter=",", skiprows=1, usecols=range(33), ndmin=2)
    assert data.shape == (10, 33)
    nom = nominal()
    np.testing.assert_array_equal(data[:, 0], nom.durations)  # the same durations
    corr = read_corrections(corr_file)
    # evaluated independently at the pass's wall times: the nominal plus the offsets
    t = np.linspace(0.0, nom.wall_duration, 1501)
    got = np.array([crazyswarm_eval(data, ti / TIMESCALE) for ti in t])
    want = nom.position(t) + v_hat(corr, t, nom.wall_duration)
    assert float(np.max(np.linalg.norm(got - want, axis=1))) < 1e-3
    # yaw is the nominal's (zero in figure8.csv)
    assert not np.any(data[:, 25:33])


def test_csv_round_trip_is_exact(corr_file: Path, tmp_path: Path) -> None:
    from ilctool.workflows.export import ExportOptions, run_export

    corr = read_corrections(corr_file)
    nom = nominal_trajectory(corr, corr_file.name)
    shaped = shaped_trajectory(nom, corr.omega, corr.r0, corr.r, corr.s)
    outcome = run_export(ExportOptions(corr_file, "crazyflie", tmp_path / "s.csv"))
    path, export = outcome.written, outcome.trajectory
    back = read_trajectory_csv(path)
    np.testing.assert_array_equal(back.durations, shaped.durations)
    np.testing.assert_array_equal(back.coefficients, shaped.coefficients)
    assert export is not None and export.deviation_m < 1e-3 and export.warnings == ()
    # the exported file flown at the timescale is the shaped trajectory, exactly
    t = np.linspace(0.0, nom.wall_duration, 777)
    np.testing.assert_array_equal(back.with_timescale(TIMESCALE).position(t),
                                  shaped.position(t))


def test_no_offsets_give_back_the_nominal_trajectory() -> None:
    corr = one_pass_corrections(scale=0.0)
    nom = nominal_trajectory(corr, "c.json")
    export = render_trajectory_export("crazyflie", nom, corr)
    assert export.deviation_m < 2e-6  # the knots of figure8.csv meet to 5e-7 m (below)
    import io
    data = np.loadtxt(io.StringIO(export.text), delimiter=",", skiprows=1, ndmin=2)
    raw = np.loadtxt(FIGURE8, delimiter=",", skiprows=1, usecols=range(33), ndmin=2)
    # figure8.csv's pieces (six decimals) meet at their knots only to 5e-7 m: the fit at the same
    # durations with continuity recovers them to that
    t = np.linspace(0, nom.duration, 301)
    got = np.array([crazyswarm_eval(data, ti) for ti in t])
    want = np.array([crazyswarm_eval(raw, ti) for ti in t])
    np.testing.assert_allclose(got, want, atol=2e-6)


def test_setpoints_table_is_the_pass(tmp_path: Path, corr_file: Path,
                                     capsys) -> None:  # noqa: ANN001
    out = tmp_path / "pass.csv"
    code, text, err = run(capsys, "export", str(corr_file), "--format", "setpoints",
                          "--rate", "50", "-o", str(out))
    assert code == 0, err
    assert "14.566 s of wall time" in text
    table = read_setpoints(out)
    nom = nominal()
    n = round(nom.wall_duration * 50)
    assert len(table) == n + 1 and table.t[-1] == pytest.approx(nom.wall_duration)
    corr = read_corrections(corr_file)
    # the nominal comes back from the 64-harmonic series of its pass the file holds: 1 um
    np.testing.assert_allclose(table.position,
                               nom.position(table.t) + v_hat(corr, table.t, nom.wall_duration),
                               atol=1e-5)
    # velocity: the nominal's plus the offsets' exact derivative, written out
    w = 2 * math.pi / nom.wall_duration
    k = np.arange(1, corr.order + 1)
    th = w * table.t
    dv = (-np.sin(np.outer(th, k)) * k * w) @ corr.r + (np.cos(np.outer(th, k)) * k * w) @ corr.s
    np.testing.assert_allclose(table.velocity, nom.velocity(table.t) + dv, atol=1e-4)
    code, _, err = run(capsys, "export", str(corr_file), "--format", "setpoints", "--nominal",
                       "--rate", "50", "-o", str(tmp_path / "nominal.csv"))
    assert code == 0, err
    np.testing.assert_allclose(read_setpoints(tmp_path / "nominal.csv").position,
                               nom.position(table.t), atol=1e-5)


def test_fast_offsets_warn(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    corr = one_pass_corrections(order=14, scale=0.05)
    path = write_corrections(tmp_path / "c.json", corr)
    code, _, err = run(capsys, "export", str(path), "--format", "crazyflie",
                       "-o", str(tmp_path / "s.csv"))
    assert code == 0 and err.startswith("warning: ") and "mm" in err


def test_offsets_of_another_pass_are_refused() -> None:
    corr = one_pass_corrections()
    nom = nominal().with_timescale(1.0)
    with pytest.raises(MismatchError, match="timescale 1"):
        render_trajectory_export("crazyflie", nom, corr)


def _rig_corrections(tmp_path: Path) -> Path:
    corr = Corrections(iteration=1, order=1, omega=4.0, inputs=("a", "mu_dot", "nu_dot",
                                                                  "alpha_dot"),
                       r0=np.zeros(4), r=np.zeros((1, 4)), s=np.zeros((1, 4)))
    return write_corrections(tmp_path / "rig.json", corr)


def _broken(tmp_path: Path, change: dict[str, object]) -> Path:
    path = write_corrections(tmp_path / "ok.json", one_pass_corrections())
    doc = json.loads(path.read_text())
    record = doc["nominal"]["trajectory"]
    record.update(change)
    for key in [k for k, v in change.items() if v is None]:
        del record[key]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    return bad


@pytest.mark.parametrize(("make", "match"), [
    (_rig_corrections, "no nominal path"),
    (lambda d: _broken(d, {"coefficients": None}), "no nominal trajectory with its coefficients"),
    (lambda d: _broken(d, {"durations_s": [0.7] * 9}), "the same 1 to"),
    (lambda d: _broken(d, {"coefficients": [[0.0] * 31] * 10}), "a row of x, y, z, yaw"),
    (lambda d: _broken(d, {"coefficients": [[math.nan] * 32] * 10}), "bad.json"),
    (lambda d: _broken(d, {"timescale": 1.0}), "is not the pass's"),
])
def test_bad_corrections_are_one_line_errors(tmp_path: Path, capsys, make,  # noqa: ANN001
                                             match: str) -> None:
    src = make(tmp_path)
    out = tmp_path / "out.csv"
    code, _, err = run(capsys, "export", str(src), "--format", "crazyflie", "-o", str(out))
    assert code == 1 and match in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_existing_output_and_output_as_input(tmp_path: Path, corr_file: Path,
                                             capsys) -> None:  # noqa: ANN001
    out = tmp_path / "s.csv"
    out.write_text("keep")
    code, _, err = run(capsys, "export", str(corr_file), "--format", "crazyflie", "-o", str(out))
    assert code == 1 and "exists" in err and out.read_text() == "keep"
    code, _, err = run(capsys, "export", str(corr_file), "--format", "crazyflie",
                       "-o", str(corr_file), "--force")
    assert code == 1 and "trajectory" in json.loads(corr_file.read_text())["nominal"]
