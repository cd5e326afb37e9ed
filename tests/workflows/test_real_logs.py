"""A clean simulator log and the same log with the defects of real setpoints fit alike.

Defects added to the reference (the measurement is left alone): duplicated samples (the same
stamp and values written twice), sub-millimetre radial sags, a straight approach from the centre
before the circle and a straight run-off along the tangent after it. Both logs go through a
table map (CSV, one row per stamp) and ``fit_log``.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from ilctool.io.topics import load_topic_map
from ilctool.sim.rig.recording import to_recording
from ilctool.sim.rig.run import SimConfig, simulate
from ilctool.workflows.fit import describe_log, fit_log

MAP = """
[table]
time = "t_ns"
time_unit = "ns"
[measured]
fields = ["px", "py", "pz"]
[reference]
fields = ["rx", "ry", "rz"]
"""


@pytest.fixture(scope="module")
def flight():
    rec = to_recording(simulate(SimConfig(scenario="paper", circles=7.5, seed=3)))
    topics = {td.topic: td for td in rec.topics}
    pose, ref = topics["/vehicle/pose"], topics["/vehicle/reference"]
    meas = pd.DataFrame({"t_ns": np.asarray(pose.header_stamp_ns, dtype=np.int64),
                         "px": pose.values[:, 0], "py": pose.values[:, 1],
                         "pz": pose.values[:, 2]})
    refs = pd.DataFrame({"t_ns": np.asarray(ref.header_stamp_ns, dtype=np.int64),
                         "rx": ref.values[:, 0], "ry": ref.values[:, 1], "rz": ref.values[:, 2]})
    return meas, refs


def _table(meas: pd.DataFrame, refs: pd.DataFrame) -> pd.DataFrame:
    return (pd.concat([meas, refs], ignore_index=True)
            .sort_values("t_ns", kind="stable").reset_index(drop=True))


def _defective(refs: pd.DataFrame) -> pd.DataFrame:
    rng = np.random.default_rng(11)
    r = refs.copy()
    xyz = r[["rx", "ry", "rz"]].to_numpy().copy()
    t = r["t_ns"].to_numpy()
    dt = int(np.median(np.diff(t)))
    # sub-millimetre sags: a few consecutive samples pulled towards the centre (0.2-0.8 mm)
    for i in rng.choice(np.arange(10, len(r) - 10), size=12, replace=False):
        for j in range(i, i + 3):
            rho = np.hypot(xyz[j, 0], xyz[j, 1])
            xyz[j, :2] *= 1.0 - rng.uniform(2e-4, 8e-4) / rho
    r[["rx", "ry", "rz"]] = xyz
    # duplicates: 40 samples written twice
    dup = r.iloc[rng.choice(len(r), size=40, replace=False)]
    # approach: 3 s straight from the centre to the first point of the circle, rising
    n_app = 3_000_000_000 // dt
    s = np.linspace(0.0, 1.0, n_app, endpoint=False)[:, None]
    start = xyz[0]
    app_xyz = np.array([0.0, 0.0, 0.3]) + s * (start - np.array([0.0, 0.0, 0.3]))
    app = pd.DataFrame({"t_ns": t[0] - dt * np.arange(n_app, 0, -1), "rx": app_xyz[:, 0],
                        "ry": app_xyz[:, 1], "rz": app_xyz[:, 2]})
    # run-off: 2 s straight on along the tangent at the last point, same speed
    vel = (xyz[-1] - xyz[-2]) / (dt * 1e-9)
    n_off = 2_000_000_000 // dt
    k = np.arange(1, n_off + 1)[:, None]
    off_xyz = xyz[-1] + vel * (k * dt * 1e-9)
    off = pd.DataFrame({"t_ns": t[-1] + dt * k[:, 0], "rx": off_xyz[:, 0], "ry": off_xyz[:, 1],
                        "rz": off_xyz[:, 2]})
    return pd.concat([app, r, dup, off], ignore_index=True)


def test_defects_of_real_setpoints_change_nothing(flight, tmp_path):
    meas, refs = flight
    mapfile = tmp_path / "map.toml"
    mapfile.write_text(MAP)
    tmap = load_topic_map(mapfile)
    clean, bad = tmp_path / "clean.csv", tmp_path / "defects.csv.gz"
    _table(meas, refs).to_csv(clean, index=False)
    _table(meas, _defective(refs)).to_csv(bad, index=False, compression="gzip")

    d_clean, d_bad = describe_log(clean, tmap), describe_log(bad, tmap)
    assert d_bad.circle is not None, d_bad.circle_problem
    assert d_bad.complete_circles == d_clean.complete_circles == 7
    cb, cc = d_bad.circle, d_clean.circle
    assert cc.t_start - cc.t_first == 0.0 and cc.t_last - cc.t_end < 0.05
    assert cb.t_start - cb.t_first == pytest.approx(3.0, abs=0.05)  # the approach: excluded
    assert cb.t_last - cb.t_end == pytest.approx(2.0, abs=0.05)  # the run-off: excluded
    assert cb.t_end - cb.t_start == pytest.approx(cc.t_end - cc.t_start, abs=0.025)

    f_clean = fit_log(clean, topic_map=tmap, circles=3, settle=2)
    f_bad = fit_log(bad, topic_map=tmap, circles=3, settle=2)
    assert f_bad.circles == f_clean.circles == (4, 5, 6)
    # the same laps: window equal to the ns (float seconds relative to another log start)
    np.testing.assert_allclose(f_bad.source["window_ns"], f_clean.source["window_ns"], rtol=0,
                               atol=1_000)
    for name in ("a0", "a", "b"):
        # the sags (< 1 mm on 36 of 570 reference samples) are in the reference itself, so they
        # move the error a little: coefficients within 0.1 mm, well inside their uncertainty
        diff = np.abs(getattr(f_bad, name) - getattr(f_clean, name))
        assert np.all(diff < 1e-4)
        assert np.all(diff < 0.5 * getattr(f_clean, f"{name}_se"))
    assert f_bad.omega == pytest.approx(f_clean.omega, rel=1e-5)
    c_bad, c_clean = f_bad.source["circle"], f_clean.source["circle"]
    for key in ("cx", "cy", "radius", "z0"):
        assert c_bad[key] == pytest.approx(c_clean[key], abs=5e-5)
