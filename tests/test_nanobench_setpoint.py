"""NanoBench circles at three speeds (tests/data/nanobench/): G(j w) per axis with standard
errors from ``identify --method reference``, and ``predict`` of the repetitions it was not
identified from.

Protocol (leave one repetition out): for each repetition r = 1, 2, 3 the model is identified
from the other two repetitions of all three speeds (0.5, 0.75, 1.0 rad/s) and predicts the
steady along-track and radial error of repetition r at every speed. Laps start 2 s after the
vehicle steps onto the circle from its centre (``settle_s``: the entry transient is over by
1.5 s). ``B2_circle_medium_rep3``'s logged setpoint leaves the circle along a line after 31.3 s
(see the data README): its laps end there.

"Within their spread": the along-track (radial, vertical) error of a lap is the mean over the
lap of ``(p - r) . t_hat`` (``. r_hat``, ``. z``), p the Vicon position, r the setpoint of the
same row,
``r_hat`` outward from the centre, ``t_hat`` the direction of travel (counter-clockwise). Over
all complete laps of the three repetitions at one speed those values have a mean ``m`` and a
standard deviation ``s``; a prediction is within the spread when ``|pred - m| <= 2 s`` (where a
new lap of that circle falls 95 % of the time). The lap values are computed here with numpy
alone from the raw columns (laps from the unwrapped angle of the setpoint).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from ilctool.io.topics import preset
from ilctool.workflows import setpoint_learning as stack
from ilctool.workflows import setpoint_model as stack_model
from ilctool.workflows.predict import predict

DATA = Path(__file__).resolve().parent / "data" / "nanobench"
SPEEDS = {"slow": 0.5, "medium": 0.75, "fast": 1.0}  # rad/s on R = 1 m (metadata)
REPS = (1, 2, 3)
SETTLE_S = 2.0


def _name(speed: str, rep: int) -> str:
    return f"B2_circle_{speed}_rep{rep}.csv.gz"


def _independent_laps(speed: str, rep: int) -> list[tuple[float, float, float]]:
    """Per complete lap (from ``SETTLE_S`` after the entry): mean along-track, radial and
    vertical error, m, from the raw columns with numpy alone."""
    df = pd.read_csv(DATA / _name(speed, rep))
    t = df["t"].to_numpy() - df["t"].iloc[0]
    r = df[["sp_ctrltarget_x", "sp_ctrltarget_y"]].to_numpy()
    p = df[["px", "py"]].to_numpy()
    # on the circle: R 1 m about the origin within 5 mm, at 1 m height
    on = ((np.abs(np.hypot(r[:, 0], r[:, 1]) - 1.0) < 5e-3)
          & (np.abs(df["sp_ctrltarget_z"].to_numpy() - 1.0) < 5e-3))
    idx = np.flatnonzero(on)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 30) + 1)  # gaps > 0.3 s end a run
    run = max(runs, key=len)
    i0, i1 = run[0], run[-1]
    ang = np.unwrap(np.arctan2(r[i0:i1 + 1, 1], r[i0:i1 + 1, 0]))
    tt = t[i0:i1 + 1]
    start = tt[0] + SETTLE_S
    a_start = np.interp(start, tt, ang)
    rhat = r[i0:i1 + 1] / np.linalg.norm(r[i0:i1 + 1], axis=1)[:, None]
    that = np.column_stack([-rhat[:, 1], rhat[:, 0]])
    e = p[i0:i1 + 1] - r[i0:i1 + 1]
    along, radial = np.sum(e * that, axis=1), np.sum(e * rhat, axis=1)
    vertical = (df["pz"].to_numpy() - df["sp_ctrltarget_z"].to_numpy())[i0:i1 + 1]
    out = []
    k = 0
    while a_start + 2 * np.pi * (k + 1) <= ang[-1]:
        lo_a = a_start + 2 * np.pi * k
        sel = (tt >= start) & (ang >= lo_a) & (ang < lo_a + 2 * np.pi)
        out.append((float(np.mean(along[sel])), float(np.mean(radial[sel])),
                    float(np.mean(vertical[sel]))))
        k += 1
    return out


@pytest.fixture(scope="module")
def flights() -> dict[tuple[str, int], stack.PeriodicFlight]:
    read = {"topic_map": preset("nanobench"), "settle": 0, "settle_s": SETTLE_S}
    return {(s, r): stack.read_flight(DATA / _name(s, r), **read) for s in SPEEDS for r in REPS}


@pytest.fixture(scope="module")
def lap_values() -> dict[tuple[str, int], list[tuple[float, float]]]:
    return {(s, r): _independent_laps(s, r) for s in SPEEDS for r in REPS}


def test_laps_used_agree_with_the_independent_count(flights, lap_values) -> None:
    # 15 s flights: one lap (fast: two); 30 s: slow 2, medium 3 (rep3, to 31.3 s: 2), fast 4
    expect = {"slow": (1, 2, 2), "medium": (1, 3, 2), "fast": (2, 4, 4)}
    for (s, r), f in flights.items():
        assert len(f.laps) == len(lap_values[s, r]) == expect[s][r - 1], (s, r)
        assert 2 * np.pi / f.period_s == pytest.approx(SPEEDS[s], rel=0.01)


def test_G_per_axis_with_standard_errors_at_three_speeds(flights) -> None:
    model, points, fits = stack_model.identify_reference(list(flights.values()))
    assert {(p.axis, round(p.omega, 1)) for p in points} == {
        (a, w) for a in (0, 1) for w in (0.5, 0.8, 1.0)}
    for p in points:
        # every point pools the three repetitions; its SE is finite and a few percent at most
        assert p.source.count(",") == 2 and np.isfinite(p.se) and 0 < p.se < 0.03
        # |G| a little above 1 (velocity feed-forward), phase -12..-34 deg, growing with speed
        assert 1.0 < abs(p.value) < 1.1
        assert -34 < np.degrees(np.angle(p.value)) < -12
    by_w = sorted((p for p in points if p.axis == 0), key=lambda p: p.omega)
    assert np.all(np.diff([np.angle(p.value) for p in by_w]) < 0)
    # the fit reproduces the measured points to their standard errors, with the lead zero
    assert fits[0].fixed == () and fits[0].lead_s > 0.1 and fits[0].rms < 1.5
    for p in points:
        assert abs(fits[p.axis].response(p.omega) - p.value) < 3 * p.se


def _lap_mean_G(f: stack.PeriodicFlight, axis: int) -> complex:
    """Independent: per lap, sum p e^{-j theta} / sum r e^{-j theta}, mean over laps."""
    vals = []
    for lap in f.laps:
        a, b = f.path.span(lap)
        sel_m = (f.t_meas >= a) & (f.t_meas < b)
        sel_r = (f.t_ref >= a) & (f.t_ref < b)
        ph_m = np.exp(-1j * 2 * np.pi * (f.t_meas[sel_m] - a) / f.period_s)
        ph_r = np.exp(-1j * 2 * np.pi * (f.t_ref[sel_r] - a) / f.period_s)
        pk = np.mean(f.measured[sel_m, axis] * ph_m)
        rk = np.mean(f.reference[sel_r, axis] * ph_r)
        vals.append(pk / rk)
    return complex(np.mean(vals))


def test_points_match_an_independent_fourier_ratio(flights) -> None:
    for s in SPEEDS:
        f = flights[s, 2]
        _, points, _ = stack_model.identify_reference([f])
        for p in points:
            assert abs(p.value - _lap_mean_G(f, p.axis)) < 0.01, (s, p.axis)


def test_held_out_repetitions_are_predicted_within_their_spread(flights, lap_values) -> None:
    band = {}
    for s in SPEEDS:
        laps = np.array([v for r in REPS for v in lap_values[s, r]])
        band[s] = (laps.mean(axis=0), laps.std(axis=0, ddof=1))
    worst = 0.0
    for hold in REPS:
        model, _, _ = stack_model.identify_reference(
            [flights[s, r] for s in SPEEDS for r in REPS if r != hold])
        for s in SPEEDS:
            f = flights[s, hold]
            pred = predict(model, stack.nominal_of(f), f)
            # path frame: along-track, cross-track (inwards on a counter-clockwise circle),
            # normal (up); the vertical error is the model's constant offset d_z
            mean = np.mean(pred.path_frame, axis=0) * [1, -1, 1]
            m, sd = band[s]
            for q in range(3):
                z = abs(mean[q] - m[q]) / sd[q]
                worst = max(worst, z)
                assert z <= 2.0, (hold, s, ("along", "radial", "vertical")[q], mean[q], m[q],
                                  sd[q])
            # ilctool's own measured mean (mean lap) agrees with the numpy lap values
            held = np.mean(lap_values[s, hold], axis=0)
            meas = np.mean(pred.measured_path, axis=0) * [1, -1, 1]
            assert np.all(np.abs(meas - held) < 5e-3), (hold, s, meas, held)
    # a model that knew nothing (G = 1, d = 0: no error) would be > 6 standard deviations
    # away along-track
    assert worst < 2.0
    for s in SPEEDS:
        m, sd = band[s]
        assert abs(m[0]) / sd[0] > 6


def test_the_user_loop_on_real_flights_with_a_settle_time(tmp_path: Path, capsys) -> None:
    """identify -> update -> export on NanoBench through the CLI: with --settle-time the
    update's laps start after the entry transient, as identify's and predict's do."""
    from ilctool.cli.main import main
    from ilctool.io.files import read_corrections

    def cli(*argv: str) -> tuple[int, str]:
        try:
            main([*argv])
        except SystemExit as exc:
            code = int(exc.code or 0)
        else:
            code = 0
        captured = capsys.readouterr()
        return code, captured.out + captured.err

    read = ["--preset", "nanobench", "--frame", "inertial", "--settle", "0", "--settle-time",
            str(SETTLE_S)]
    model = tmp_path / "model.json"
    code, out = cli("identify", "--method", "reference", str(DATA / _name("fast", 1)),
                    str(DATA / _name("fast", 2)), *read, "--circles", "all", "-o", str(model))
    assert code == 0, out
    # 'all' laps is for the reference method; the correction experiments count circles
    code, out = cli("identify", str(DATA / _name("fast", 1)), "--preset", "nanobench",
                    "--circles", "all", "-o", str(tmp_path / "x.json"))
    assert code == 2 and "'all' is for --method reference" in out
    corr = tmp_path / "corr1.json"
    code, out = cli("update", str(DATA / _name("fast", 3)), "--model", str(model), *read,
                    "--circles", "3", "--gamma", "1", "-o", str(corr))
    assert code == 0, out
    doc = read_corrections(corr)
    assert doc.nominal is not None and doc.inputs == ("x", "y", "z")
    code, out = cli("export", str(corr), "--format", "setpoints", "-o", str(tmp_path / "p.csv"))
    assert code == 0, out
    code, out = cli("export", str(corr), "--format", "setpoints", "--nominal", "-o",
                    str(tmp_path / "n.csv"))
    assert code == 0, out
    shaped, nominal = pd.read_csv(tmp_path / "p.csv"), pd.read_csv(tmp_path / "n.csv")
    assert list(shaped.columns[:4]) == ["t", "x", "y", "z"] and len(shaped) == len(nominal)
    # The vehicle trails its setpoint by about 32 deg at 1 rad/s (G above), so the shaped
    # circle leads the nominal one (counter-clockwise) by about that much: c = (1/G - 1) r.
    lead = np.angle(np.exp(1j * (np.arctan2(shaped["y"], shaped["x"])
                                 - np.arctan2(nominal["y"], nominal["x"]))), deg=True)
    assert 20.0 < float(np.median(lead)) < 45.0
    # the rig's model takes the same lap options (--settle-time too) and refuses a flight at
    # another rate than its own in one line
    rig = tmp_path / "rig.json"
    assert cli("model", "-o", str(rig))[0] == 0
    code, out = cli("update", str(DATA / _name("fast", 3)), "--model", str(rig), "--preset",
                    "nanobench", "--settle-time", "2", "-o", str(tmp_path / "c.json"))
    assert code == 1 and "differs from model omega" in out
    assert not (tmp_path / "c.json").exists()
