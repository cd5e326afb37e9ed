"""Log -> fit: every format, presets, iterations, the simulator's ground truth, real PX4 data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ilctool.core.fourier import fit_series
from ilctool.errors import LogFormatError, SegmentationError, TopicError
from ilctool.io.files import read_fit, sha256_file, write_fit
from ilctool.io.readers import open_log
from ilctool.io.signals import Recording, TopicData
from ilctool.io.topics import RoleSpec, TopicMap, preset
from ilctool.workflows.fit import describe_log, fit_log
from tests.ingest_helpers import (
    ROS_FORMATS,
    TABLE_FORMATS,
    Truth,
    random_truth,
    synthetic_log,
    write_any,
)

PX4_SAMPLE = Path(__file__).resolve().parents[1] / "data" / "px4" / "sample_px4_events.ulg"
FORMATS = ROS_FORMATS + TABLE_FORMATS
OUT5 = ("u", "v", "w", "p", "q")


def _z(fit, truth, cols):
    """Standardised errors (fit - truth) / se of all coefficients of the given output columns."""
    z = [(fit.a0 - truth.a0[cols]) / fit.a0_se]
    for k in range(fit.order):
        z.append((fit.a[k] - truth.a[k, cols]) / fit.a_se[k])
        z.append((fit.b[k] - truth.b[k, cols]) / fit.b_se[k])
    return np.concatenate(z)


@pytest.fixture(scope="module")
def synth():
    return synthetic_log(n_circles=10.4, lead_in_s=1.5, seed=11, noise_m=0.003)


@pytest.fixture(scope="module")
def synth_files(synth, tmp_path_factory):
    d = tmp_path_factory.mktemp("formats")
    return {fmt: write_any(d / f"log_{fmt.replace('-', '_')}", synth.recording, fmt)
            for fmt in FORMATS}


def test_every_format_gives_the_same_fit(synth, synth_files):
    assert {"csv", "parquet", "mcap"} <= set(synth_files)
    fits = {fmt: fit_log(p, circles=6, settle=2, outputs=OUT5) for fmt, p in synth_files.items()}
    ref = fits["mcap"]
    for fmt, fit in fits.items():
        assert fit.source["format"] == fmt
        assert fit.circles == ref.circles == (4, 5, 6, 7, 8, 9)
        assert fit.omega == pytest.approx(ref.omega, rel=1e-13)
        for name in ("a0", "a", "b", "a0_se", "a_se", "b_se", "rms", "peak"):
            np.testing.assert_allclose(getattr(fit, name), getattr(ref, name), rtol=1e-10,
                                       atol=1e-12, err_msg=f"{fmt}: {name}")
        assert fit.source["window_ns"] == ref.source["window_ns"]
        assert fit.source["sha256"] == sha256_file(synth_files[fmt])


def test_fit_within_standard_errors(synth, synth_files):
    fit = fit_log(synth_files["mcap"], circles=6, settle=2, outputs=OUT5)
    truth = synth.truths[0]
    assert fit.omega == pytest.approx(synth.omega, rel=1e-12)
    c = fit.source["circle"]
    assert (c["cx"], c["cy"], c["z0"], c["radius"]) == pytest.approx(
        (*synth.centre, synth.z0, synth.radius), abs=1e-12)
    # p_bar came from the log's metadata? No L recorded: the mean of p; its a0 is then 0.
    assert fit.source["p_bar"] == pytest.approx(-0.15 + truth.a0[3], abs=1e-3)
    shifted = Truth(truth.a0.copy(), truth.a, truth.b)
    shifted.a0[3] = 0.0
    z = _z(fit, shifted, [0, 1, 2, 3, 4])
    z = np.delete(z, 3)  # a0 of p is zero by construction (se 0)
    # Student t with 5 dof: |t| > 6 has probability 0.2 %; 14 values
    assert np.all(np.abs(z) < 6), z
    assert fit.peak_horizontal == pytest.approx(
        np.max(np.hypot(*[truth.evaluate(np.linspace(0, 2 * np.pi, 2000))[:, i]
                          for i in (0, 1)])), abs=0.02)
    assert fit.rms.shape == (5,) and np.all(fit.rms > 0)


def test_fit_file_round_trip(synth_files, tmp_path):
    fit = fit_log(synth_files["csv"])
    path = write_fit(tmp_path / "fit.json", fit)
    back = read_fit(path)
    assert back.circles == fit.circles and back.omega == fit.omega
    np.testing.assert_array_equal(back.a, fit.a)
    assert back.source["file"] == synth_files["csv"].name
    assert back.source["topics"] == {"measured": "/vehicle/pose",
                                     "reference": "/vehicle/reference",
                                     "iteration": "/ilc/iteration"}


@pytest.mark.parametrize("omega", [-4.146, 2.5])
def test_direction_and_order(tmp_path, omega):
    rng = np.random.default_rng(5)
    truth = random_truth(rng, order=2)
    log = synthetic_log(omega=omega, n_circles=7.2, truths={0: truth}, noise_m=0.0005, seed=2)
    p = write_any(tmp_path / "log", log.recording, "parquet")
    fit = fit_log(p, order=2, circles=6, settle=1)
    assert fit.omega == pytest.approx(omega, rel=1e-12)
    assert np.all(np.abs(_z(fit, truth, [0, 1, 2])) < 8)
    assert np.allclose(fit.a, truth.a[:, :3], atol=1e-3)


def test_iterations_and_settle(tmp_path):
    rng = np.random.default_rng(8)
    truths = {3: random_truth(rng), 4: random_truth(rng)}
    period = 2 * np.pi / 4.146
    log = synthetic_log(n_circles=14.5, truths=truths, iteration_changes=[(6.4 * period, 4)],
                        transient_after_change=0.05, settle_circles=2, noise_m=0.001, seed=4)
    p = write_any(tmp_path / "it", log.recording, "mcap")
    last = fit_log(p)  # default: the last iteration, its last 3 circles
    assert last.source["iteration"] == 4 and last.circles == (11, 12, 13)
    assert np.all(np.abs(_z(last, truths[4], [0, 1, 2])) < 12)
    first = fit_log(p, iteration=3, circles=3, settle=2)
    assert first.source["iteration"] == 3 and first.circles == (3, 4, 5)
    assert np.allclose(first.a0, truths[3].a0[:3], atol=2e-3)
    # without skipping the settling circles the transient biases a0 (0.05 m on every output)
    biased = fit_log(p, iteration=4, circles=7, settle=0)
    assert biased.circles == (7, 8, 9, 10, 11, 12, 13)
    assert np.allclose(biased.a0 - truths[4].a0[:3], 0.05 * 2 / 7, atol=2e-3)
    settled = fit_log(p, iteration=4, circles=5, settle=2)
    assert np.allclose(settled.a0, truths[4].a0[:3], atol=2e-3)
    with pytest.raises(SegmentationError, match="it.mcap: iteration 9 is not in the log; "
                                                "iterations present: 3, 4"):
        fit_log(p, iteration=9)
    with pytest.raises(SegmentationError, match=r"only 5 complete circle\(s\) of iteration 4 .*"
                                                r"\(7 complete of iteration 4, 14 in the log\)"):
        fit_log(p, circles=6)
    desc = describe_log(p)
    assert [s.iteration for s in desc.iterations] == [3, 4]
    assert desc.iterations[1].circles == tuple(range(7, 14))


def test_window(synth_files, synth):
    # times are seconds since the log start: the take-off lead-in is 1.5 s
    P = synth.period_s
    t0, t1 = 1.5 + 2.9 * P, 1.5 + 6.1 * P
    fit = fit_log(synth_files["csv"], window=(t0, t1))
    assert fit.circles == (3, 4, 5) and fit.source["settle"] is None
    with pytest.raises(SegmentationError, match="no complete circle inside the window"):
        fit_log(synth_files["csv"], window=(t0, t0 + 0.5 * P))


def test_stamp_choice(tmp_path):
    """Header stamps are the time of validity; log time lags by the delivery latency."""
    log = synthetic_log(n_circles=6.5, noise_m=0.0, seed=3)
    rec = log.recording
    lag = 30_000_000  # 30 ms
    topics = [TopicData(t.topic, t.msgtype, t.log_time_ns + lag, t.values,
                        header_stamp_ns=t.log_time_ns) if t.topic == "/vehicle/pose" else t
              for t in rec.topics]
    p = write_any(tmp_path / "lag", Recording(topics, rec.metadata), "mcap")
    good = fit_log(p, stamp="header")
    late = fit_log(p, stamp="log")
    truth = log.truths[0]
    assert np.allclose(good.a0, truth.a0[:3], atol=1e-9)
    # Read 30 ms late, a sample shows the vehicle where it was 4.146 * 0.03 rad of phase ago:
    # in the rotating frame [R + u, v] turned by -Omega tau, so the mean tangential error is
    # -(R + a0_u) sin(Omega tau) + a0_v cos(Omega tau) (about 4 cm here).
    wt = 4.146 * 0.03
    expected = -(0.3 + truth.a0[0]) * np.sin(wt) + truth.a0[1] * np.cos(wt)
    assert late.a0[1] == pytest.approx(expected, abs=1e-6)


def test_header_stamps_on_another_clock(tmp_path):
    """Simulation time in the headers (far from the recorder's wall clock), the Int32 iteration
    topic on record time: the same fit, iterations and window as on one clock. A signal whose
    stamps are its record times joins the reference's clock; one with stamps on a third clock
    is refused with one line."""
    rng = np.random.default_rng(18)
    truths = {1: random_truth(rng), 2: random_truth(rng)}
    period = 2 * np.pi / 4.146
    log = synthetic_log(n_circles=11.5, lead_in_s=1.0, truths=truths, seed=19,
                        iteration_changes=[(4.6 * period, 2)])
    sim = 1_699_999_900_000_000_000  # wall clock - simulation clock (sim time starts at 100 s)

    def moved(name: str, pendulum_offset: int) -> Path:
        offsets = {"/vehicle/pose": sim, "/vehicle/reference": sim,
                   "/pendulum/position": pendulum_offset}
        rec = Recording([TopicData(t.topic, t.msgtype, t.log_time_ns, t.values,
                                   header_stamp_ns=t.log_time_ns - offsets[t.topic])
                         if t.topic in offsets else t for t in log.recording.topics],
                        log.recording.metadata)
        return write_any(tmp_path / name, rec, "mcap")

    base = fit_log(write_any(tmp_path / "one", log.recording, "mcap"), circles=2,
                   outputs=OUT5)
    for p in (moved("sim", sim), moved("pend_on_record_clock", 0)):
        fit = fit_log(p, circles=2, outputs=OUT5)
        assert fit.source["iteration"] == 2 and fit.circles == base.circles
        np.testing.assert_allclose(fit.a0, base.a0, atol=1e-9)
        np.testing.assert_allclose(fit.a, base.a, atol=1e-9)
        np.testing.assert_allclose(fit.b, base.b, atol=1e-9)
        np.testing.assert_allclose(fit.source["window_s"], base.source["window_s"], atol=1e-6)
        first = fit_log(p, iteration=1, circles=2)
        assert first.source["iteration"] == 1 and first.circles == (2, 3)
    d = describe_log(p)
    assert [s.iteration for s in d.iterations] == [1, 2]
    assert d.circle is not None and d.circle.t_start == pytest.approx(1.0, abs=0.03)
    # the pendulum stamped on a third clock (boot time, say)
    q = moved("mixed", 1_699_000_000_000_000_000)
    with pytest.raises(LogFormatError, match="mixed.mcap: the header stamps of pendulum topic "
                                             "/pendulum/position and reference topic "
                                             "/vehicle/reference run on different clocks"):
        fit_log(q, outputs=OUT5)
    assert fit_log(q).source["iteration"] == 2  # without p, q the pendulum is not read


def test_pendulum_length_from_metadata(tmp_path):
    log = synthetic_log(n_circles=6.5, noise_m=0.0, seed=6, p_bar=-0.15)
    meta = {**log.recording.metadata, "ilctool.run": {"pendulum_length_m": "0.59",
                                                      "iteration": "2"}}
    p = write_any(tmp_path / "m", Recording(log.recording.topics, meta), "mcap")
    fit = fit_log(p, outputs=("p", "q"))
    L, R = 0.59, 0.3
    omega = 4.146
    from ilctool.core.paths.segmentation import nominal_p_bar

    assert fit.source["p_bar"] == pytest.approx(nominal_p_bar(omega, R, L), abs=1e-9)
    assert fit.a0[0] == pytest.approx(log.truths[0].a0[3] + (-0.15 - fit.source["p_bar"]),
                                      abs=1e-6)
    assert fit.peak_horizontal is None
    # the iteration of a log comes from its iteration topic; its metadata is the fallback
    assert fit.source["iteration"] == 0
    rec = Recording([t for t in log.recording.topics if t.topic != "/ilc/iteration"], meta)
    q = write_any(tmp_path / "noit", rec, "parquet")  # metadata in the Parquet schema
    assert fit_log(q).source["iteration"] == 2
    # CSV has no metadata records: the /ilc/metadata JSON String topic stands in (as in ROS 1)
    text = TopicData("/ilc/metadata", "std_msgs/msg/String", rec.topics[0].log_time_ns[:1],
                     strings=(json.dumps(meta),))
    q = write_any(tmp_path / "noit", Recording(list(rec.topics) + [text]), "csv")
    assert fit_log(q).source["iteration"] == 2
    assert fit_log(write_any(tmp_path / "bare", Recording(rec.topics), "csv")).source[
        "iteration"] is None


# --- presets and topic maps ----------------------------------------------------------------
def test_preset_mavros(tmp_path):
    names = {"measured": "/mavros/local_position/pose",
             "reference": "/mavros/setpoint_position/local"}
    log = synthetic_log(n_circles=6.5, names=names, with_pendulum=False, with_iteration=False,
                        seed=9)
    p = write_any(tmp_path / "mavros", log.recording, "mcap")
    fit = fit_log(p, topic_map=preset("mavros"))
    auto = fit_log(p)
    assert auto.source["preset"] == "mavros" and fit.source["topics"]["measured"] == names[
        "measured"]
    np.testing.assert_array_equal(auto.a, fit.a)
    assert np.all(np.abs(_z(fit, log.truths[0], [0, 1, 2])) < 12)
    with pytest.raises(TopicError, match="mavros.mcap: no measured topic '/vehicle/pose' "
                                         r"\(preset ilctool\); topics present: "
                                         "/mavros/local_position/pose, "
                                         "/mavros/setpoint_position/local"):
        fit_log(p, topic_map=TopicMap())
    # a map without a pendulum role cannot give p and q: one line, not a KeyError
    with pytest.raises(TopicError, match="mavros.mcap: outputs p and q need the pendulum's "
                                         "topic; topic map mavros has no pendulum role"):
        fit_log(p, topic_map=preset("mavros"), outputs=OUT5)


@pytest.mark.parametrize("fmt", [f for f in ("mcap", "rosbag2") if f in FORMATS])
def test_preset_crazyswarm2(tmp_path, fmt):
    """Crazyswarm2: measured /cf1/pose (PoseStamped), reference /cf1/cmd_full_state as the
    crazyflie_interfaces/msg/FullState it is (pose, twist, acc)."""
    names = {"measured": "/cf1/pose", "reference": "/cf1/cmd_full_state"}
    log = synthetic_log(n_circles=6.5, names=names, with_pendulum=False, with_iteration=False,
                        seed=10, omega=-3.0, radius=0.5,
                        reference_type="crazyflie_interfaces/msg/FullState")
    assert log.recording.topic("/cf1/cmd_full_state").values.shape[1] == 16
    p = write_any(tmp_path / "cf", log.recording, fmt)
    fit = fit_log(p, topic_map=preset("crazyswarm2"))
    assert fit.omega == pytest.approx(-3.0) and fit.source["preset"] == "crazyswarm2"
    assert fit.source["circle"]["radius"] == pytest.approx(0.5, abs=1e-6)
    assert fit.source["circle"]["cx"] == pytest.approx(log.centre[0], abs=1e-6)
    assert fit.source["circle"]["cy"] == pytest.approx(log.centre[1], abs=1e-6)
    assert np.all(np.abs(_z(fit, log.truths[0], [0, 1, 2])) < 12)
    auto = fit_log(p)
    assert auto.source["preset"] == "crazyswarm2"
    np.testing.assert_array_equal(auto.a, fit.a)
    with open_log(p) as reader:  # the velocity columns are there for whoever wants them
        ref = reader.read("/cf1/cmd_full_state")
    td = log.recording.topic("/cf1/cmd_full_state")
    np.testing.assert_array_equal(ref.values, td.values)
    assert ref.fields[7:] == ("vx", "vy", "vz", "wx", "wy", "wz", "ax", "ay", "az")


def test_preset_px4_topic_names(tmp_path):
    """The px4 preset maps the uORB names (a table log in the z-up frame, as the ULog reader
    delivers it after its NED conversion)."""
    names = {"measured": "vehicle_local_position", "reference": "trajectory_setpoint"}
    log = synthetic_log(n_circles=6.5, names=names, with_pendulum=False, with_iteration=False,
                        seed=12, measured_type="geometry_msgs/msg/PointStamped",
                        reference_type="geometry_msgs/msg/PointStamped")
    p = write_any(tmp_path / "px4", log.recording, "csv")
    fit = fit_log(p, topic_map=preset("px4"))
    assert fit.source["topics"] == names
    assert np.all(np.abs(_z(fit, log.truths[0], [0, 1, 2])) < 12)


def test_tf_child_frames(tmp_path):
    """One /tf topic carrying both the vehicle and the target frame, chosen by child_frame."""
    log = synthetic_log(n_circles=6.5, with_pendulum=False, with_iteration=False, seed=13,
                        ref_rate_hz=200.0)
    meas = log.recording.topic("/vehicle/pose")
    ref = log.recording.topic("/vehicle/reference")
    n = min(len(meas), len(ref))
    tf = TopicData("/tf", "tf2_msgs/msg/TFMessage", ref.log_time_ns[:n],
                   np.hstack([meas.values[:n], ref.values[:n]]), labels=("cf1", "target"))
    p = write_any(tmp_path / "tf", Recording([tf]), "mcap")
    tmap = TopicMap(measured=RoleSpec(("/tf",), child_frame="cf1"),
                    reference=RoleSpec(("/tf",), child_frame="target"), pendulum=None,
                    iteration=None, name="tf")
    fit = fit_log(p, topic_map=tmap)
    assert np.all(np.abs(_z(fit, log.truths[0], [0, 1, 2])) < 12)


# --- describe / inspect ---------------------------------------------------------------------
def test_describe_synthetic(synth, synth_files):
    d = describe_log(synth_files["mcap"])
    assert d.format == "mcap" and d.preset == "ilctool"
    assert d.duration_s == pytest.approx(1.5 + 10.4 * synth.period_s, abs=0.01)
    assert d.circle is not None and d.complete_circles == 10
    assert d.circle.omega == pytest.approx(synth.omega)
    assert d.circle.t_start == pytest.approx(1.5, abs=0.03)
    assert d.metadata["ilctool.circle"]["radius"] == "0.3"
    assert {i.topic for i in d.topics} == {"/vehicle/pose", "/vehicle/reference",
                                           "/pendulum/position", "/ilc/iteration"}
    info = d.to_dict()
    assert info["circle"]["complete_circles"] == 10 and info["iterations"][0]["iteration"] == 0


def test_px4_sample_described_and_refused():
    d = describe_log(PX4_SAMPLE)
    assert d.format == "ulog" and d.preset == "px4" and len(d.topics) == 69
    assert d.circle is None and d.circle_problem.startswith("no circular reference detected")
    assert 30 < d.duration_s < 32
    with pytest.raises(SegmentationError, match="sample_px4_events.ulg: no circular reference: "
                                                "reference topic trajectory_setpoint"):
        fit_log(PX4_SAMPLE)
    with pytest.raises(SegmentationError, match="no circular reference"):
        fit_log(PX4_SAMPLE, topic_map=preset("px4"))


def test_describe_without_matching_topics(tmp_path):
    rec = Recording([TopicData("/other", "geometry_msgs/msg/PointStamped",
                               np.arange(10, dtype=np.int64) * 10**7, np.zeros((10, 3)))])
    p = write_any(tmp_path / "other", rec, "csv")
    d = describe_log(p)
    assert d.preset is None and d.circle is None
    assert "no circular reference detected" in d.circle_problem
    assert "topics present: /other" in d.circle_problem


def test_describe_reports_bad_iteration_stamps(tmp_path, synth):
    """inspect judges the iteration topic's stamps as fit does, instead of splitting on them."""
    it = synth.recording.topic("/ilc/iteration")
    t = it.log_time_ns.copy()
    t[200] = t[199]
    p = write_any(tmp_path / "dup", _modified(synth, "/ilc/iteration", log_time_ns=t), "mcap")
    d = describe_log(p)
    assert d.circle is not None and d.iterations == ()
    assert d.circle_problem.startswith("circle found but: ")
    assert "iteration topic /ilc/iteration: 1 duplicated stamp(s)" in d.circle_problem
    with pytest.raises(LogFormatError, match="dup.mcap: iteration topic .* duplicated"):
        fit_log(p)


# --- bad data end to end --------------------------------------------------------------------
def _modified(log, topic, **changes):
    topics = []
    for t in log.recording.topics:
        if t.topic == topic:
            t = TopicData(t.topic, t.msgtype, changes.get("log_time_ns", t.log_time_ns),
                          changes.get("values", t.values),
                          header_stamp_ns=changes.get("header_stamp_ns", t.header_stamp_ns))
        topics.append(t)
    return Recording(topics, log.recording.metadata)


def test_bad_data_messages(tmp_path, synth):
    pose = synth.recording.topic("/vehicle/pose")
    vals = pose.values.copy()
    vals[-200, 0] = np.nan
    p = write_any(tmp_path / "nan", _modified(synth, "/vehicle/pose", values=vals), "csv")
    with pytest.raises(LogFormatError, match="nan.csv: measured topic /vehicle/pose: 1 sample"):
        fit_log(p)
    hdr = pose.log_time_ns.copy()
    hdr[-500] = hdr[-501]
    p = write_any(tmp_path / "dup", _modified(synth, "/vehicle/pose", header_stamp_ns=hdr),
                  "mcap")
    with pytest.raises(LogFormatError, match="dup.mcap: measured topic /vehicle/pose: 1 dupl"):
        fit_log(p)
    # the measurement is judged over the circles it is fitted on (plus a read margin) only
    hdr = pose.log_time_ns.copy()
    hdr[50] = hdr[49]
    p = write_any(tmp_path / "dup_early", _modified(synth, "/vehicle/pose",
                                                    header_stamp_ns=hdr), "mcap")
    assert fit_log(p).circles == (7, 8, 9)
    hdr = pose.log_time_ns.copy()
    hdr[-500] -= 50_000_000
    p = write_any(tmp_path / "back", _modified(synth, "/vehicle/pose", header_stamp_ns=hdr),
                  "parquet")
    with pytest.raises(LogFormatError, match="back.parquet: .*backwards stamp"):
        fit_log(p)
    t = pose.log_time_ns
    keep = (t < t[-1] - 3 * 10**9) | (t > t[-1] - 2 * 10**9)
    rec = _modified(synth, "/vehicle/pose", log_time_ns=t[keep], values=pose.values[keep])
    rec = Recording([TopicData(x.topic, x.msgtype, x.log_time_ns, x.values)
                     if x.topic == "/vehicle/pose" else x for x in rec.topics], rec.metadata)
    p = write_any(tmp_path / "gap", rec, "csv")
    with pytest.raises(LogFormatError, match=r"gap.csv: .*gap of 1.00\d s .*--max-gap 0.25"):
        fit_log(p)
    assert fit_log(p, max_gap_s=1.5).circles


# --- the simulator ------------------------------------------------------------------------
@pytest.mark.parametrize("scenario", ["none", "noise-only"])
def test_simulator_logs_match_ground_truth(tmp_path, scenario):
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    result = simulate(SimConfig(scenario=scenario, circles=8.0, seed=1))
    rec = to_recording(result)
    fits = {}
    for fmt in FORMATS:
        path = write_any(tmp_path / f"sim_{fmt.replace('-', '_')}", rec, fmt)
        fits[fmt] = fit_log(path, circles=3, settle=2, outputs=OUT5)
    base = fits["mcap"]
    for fmt, fit in fits.items():
        assert fit.circles == base.circles == (5, 6, 7), fmt
        for name in ("a0", "a", "b", "a0_se", "a_se", "b_se"):
            np.testing.assert_allclose(getattr(fit, name), getattr(base, name), rtol=1e-9,
                                       atol=1e-12, err_msg=f"{fmt}: {name}")
    # ground truth: the simulator's own rotating-frame error over the same circles
    P = result.params.period_s
    assert base.omega == pytest.approx(result.params.omega, rel=1e-9)
    sel = (result.t_s >= 5 * P) & (result.t_s < 8 * P)
    groups = np.floor(result.t_s[sel] / P + 1e-12).astype(int)
    truth = fit_series(result.theta[sel], result.error[sel][:, [0, 1, 2, 9, 10]], 1, groups)
    if scenario == "none":  # noise-free motion capture: the same numbers up to rounding
        for name in ("a0", "a", "b"):
            np.testing.assert_allclose(getattr(base, name), getattr(truth, name), rtol=0,
                                       atol=1e-12, err_msg=name)
    else:  # noisy motion capture: within the standard errors
        se = np.sqrt(base.a_se**2 + truth.a_se**2)
        assert np.all(np.abs(base.a - truth.a) < 6 * se + 1e-4)
        se = np.sqrt(base.b_se**2 + truth.b_se**2)
        assert np.all(np.abs(base.b - truth.b) < 6 * se + 1e-4)
        se = np.sqrt(base.a0_se**2 + truth.a0_se**2)
        assert np.all(np.abs(base.a0 - truth.a0) < 6 * se + 1e-4)
    assert base.source["p_bar"] == pytest.approx(result.nominal.x_bar[9], abs=1e-12)


def test_simulator_log_with_two_iterations(tmp_path):
    """A correction switched on at circle 5 splits the log; each iteration's fit matches the
    simulator's ground truth over the circles chosen (settle 2, last 3)."""
    from ilctool.core.types import Corrections
    from ilctool.rig.parameters import INPUT_NAMES, RigParameters
    from ilctool.sim.rig.recording import to_recording
    from ilctool.sim.rig.run import SimConfig, simulate

    params = RigParameters()
    corr = Corrections(iteration=1, order=1, omega=params.omega, inputs=INPUT_NAMES,
                       r0=[0.3, 0.0, 0.0, 0.0], r=[[0.0, 0.05, 0.0, 0.0]],
                       s=[[0.0, 0.0, 0.05, 0.0]], gamma=0.3, method="pinv")
    result = simulate(SimConfig(scenario="none", circles=11.0, corrections=[(0, None),
                                                                            (5, corr)]))
    path = write_any(tmp_path / "two", to_recording(result), "mcap")
    desc = describe_log(path)
    assert [(s.iteration, s.circles) for s in desc.iterations] == [
        (0, (0, 1, 2, 3, 4)), (1, (5, 6, 7, 8, 9, 10))]
    P = result.params.period_s
    for it, circles in ((0, (2, 3, 4)), (1, (8, 9, 10))):
        fit = fit_log(path, iteration=it if it == 0 else None)
        assert fit.source["iteration"] == it and fit.circles == circles
        sel = (result.t_s >= circles[0] * P) & (result.t_s < (circles[-1] + 1) * P)
        groups = np.floor(result.t_s[sel] / P + 1e-12).astype(int)
        truth = fit_series(result.theta[sel], result.error[sel][:, :3], 1, groups)
        for name in ("a0", "a", "b"):
            np.testing.assert_allclose(getattr(fit, name), getattr(truth, name), atol=1e-12)
    # the correction moved the error: the two iterations differ by far more than the noise
    f0, f1 = fit_log(path, iteration=0), fit_log(path)
    assert np.linalg.norm(f1.a0 - f0.a0) > 0.01


def test_settle_time_leaves_out_the_circles_of_an_entry_transient():
    """``settle_time``: no averaged circle starts less than that many seconds after the first
    complete one (closed form: a circle of period 2 pi s whose first complete circle starts at
    t = 0 has circle k start at 2 pi k), for the circle and for any periodic path; a value that
    is not a number of seconds >= 0 is one line."""
    from ilctool.workflows.fit import fit_arrays

    period = 2 * np.pi
    t = np.arange(0.0, 6.5 * period, 0.01)
    ref = np.column_stack([np.cos(t), np.sin(t), np.ones_like(t)])
    meas = ref + np.column_stack([0.02 * np.cos(t), 0.01 * np.ones_like(t), 0.0 * t])
    common = {"order": 1, "circles": "all", "settle": 0}
    assert fit_arrays(t, meas, ref, **common).circles == (0, 1, 2, 3, 4, 5)
    assert fit_arrays(t, meas, ref, settle_time=period - 0.1, **common).circles == (1, 2, 3, 4, 5)
    assert fit_arrays(t, meas, ref, settle_time=period + 0.1, **common).circles == (2, 3, 4, 5)
    # --settle counts first: 3 skipped, then none of the rest starts within the time
    assert fit_arrays(t, meas, ref, settle_time=period + 0.1,
                      **{**common, "settle": 3}).circles == (3, 4, 5)
    periodic = fit_arrays(t, meas, ref, settle_time=period + 0.1, path_kind="periodic",
                          frame="inertial", **common)
    assert periodic.circles == (2, 3, 4, 5)
    with pytest.raises(SegmentationError) as err:
        fit_arrays(t, meas, ref, settle_time=5 * period + 0.1, order=1, circles=3, settle=0)
    assert "starting within" in str(err.value) and "--settle-time 0" in str(err.value)
    for bad in (-1.0, float("nan"), True):
        with pytest.raises(SegmentationError, match="settle time must be a number"):
            fit_arrays(t, meas, ref, settle_time=bad, **common)
