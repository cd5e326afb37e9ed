"""ArduPilot DataFlash and MAVLink tlog readers: real files written with pymavlink's layouts,
read back, converted NED -> z-up and fitted against the closed-form error put in.

The DataFlash logs are built by :class:`tests.ardupilot_helpers.DataFlashWriter` (pymavlink has
no DataFlash writer: FMT + messages packed with the struct layout pymavlink's ``DFFormat``
derives); the tlogs by pymavlink's ``mavlogfile`` writer with frames packed by its dialect.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from ilctool.cli.main import cli, main
from ilctool.errors import LogFormatError, SegmentationError, TopicError
from ilctool.io.frames import ned_to_zup
from ilctool.io.readers import open_log
from ilctool.io.readers.registry import detect_format
from ilctool.io.topics import preset
from ilctool.workflows.fit import fit_log
from tests.ardupilot_helpers import DataFlashWriter, ned_circle, write_psc_log, write_tlog

DATA = Path(__file__).resolve().parents[1] / "data" / "ardupilot"

#: The simulated CIRCLE-mode flight: radius R at w rad/s (NED, counter-clockwise from north
#: towards east, i.e. clockwise seen from above), the vehicle on a circle dR smaller lagging
#: tau seconds, dz lower.
R, W, DR, TAU, DZ = 3.0, 1.0, 0.1, 0.2, 0.05
CENTRE_NED = (4.0, -2.0, -10.0)


def circle_flight(rate_hz: float = 50.0, rounds: float = 6.5) -> tuple[np.ndarray, ...]:
    t = 1.0 + np.arange(0.0, rounds * 2 * np.pi / W, 1.0 / rate_hz)
    target = ned_circle(t, R, W, CENTRE_NED)
    actual = ned_circle(t - TAU, R - DR, W, CENTRE_NED)
    actual[:, 2] += DZ
    return t, target, actual


def circle_truth() -> tuple[float, float, float]:
    """The rotating-frame error (u, v, w) of :func:`circle_flight`, constant: the actual point
    is (R - dR) at the angle w tau behind, seen in the frame turning with the target."""
    phi = W * TAU
    return (R - DR) * np.cos(phi) - R, (R - DR) * np.sin(phi), -DZ


@pytest.fixture(scope="module")
def circle_logs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("circle")
    t, target, actual = circle_flight()
    return {"dataflash": write_psc_log(d / "circle.bin", t, target, actual, mode=7),
            "tlog": write_tlog(d / "circle.tlog", t, target, actual)}


def test_dataflash_reads_back_through_pymavlink(circle_logs):
    from pymavlink import DFReader

    t, target, actual = circle_flight()
    df = DFReader.DFReader_binary(str(circle_logs["dataflash"]), zero_time_base=True)
    m = df.recv_match(type="PSCN")
    assert m.TimeUS == round(t[0] * 1e6)
    assert m.TPN == pytest.approx(target[0, 0], rel=1e-6)
    assert m.PN == pytest.approx(actual[0, 0], rel=1e-6)
    df.close()


def test_detection():
    assert detect_format(DATA / "log171.bin") == "dataflash"


def test_detection_of_written_files(circle_logs, tmp_path):
    assert detect_format(circle_logs["dataflash"]) == "dataflash"
    assert detect_format(circle_logs["tlog"]) == "tlog"
    renamed = tmp_path / "flight.BIN.data"  # no suffix: the magic decides
    renamed.write_bytes(circle_logs["dataflash"].read_bytes())
    assert detect_format(renamed) == "dataflash"
    not_tlog = tmp_path / "x.tlog"
    not_tlog.write_bytes(b"\x00" * 8 + b"hello world, no MAVLink")
    with pytest.raises(LogFormatError, match=r"x.tlog: not a MAVLink telemetry log \(byte 8 "
                                             r"is 0x68"):
        open_log(not_tlog)


def test_psc_topics_are_ned_converted(circle_logs):
    t, target, actual = circle_flight()
    with open_log(circle_logs["dataflash"]) as log:
        names = {i.topic: i for i in log.topics()}
        assert {"PSCN", "PSCE", "PSCD", "MODE", "PSC/target", "PSC/position"} <= set(names)
        assert names["PSC/target"].count == len(t)
        tgt = log.read("PSC/target")
        pos = log.read("PSC/position")
        raw = log.read("PSCE")
        meta = log.metadata()
    assert tgt.fields == ("x", "y", "z", "vx", "vy", "vz")
    np.testing.assert_array_equal(tgt.t_ns, np.round(t * 1e6).astype(np.int64) * 1000)
    # float32 in the log: ~1e-6 relative
    np.testing.assert_allclose(tgt.values[:, :3], ned_to_zup(target), atol=2e-6)
    np.testing.assert_allclose(pos.values[:, :3], ned_to_zup(actual), atol=2e-6)
    # (x, y, z) = (east, north, up)
    assert tgt.column("x")[0] == pytest.approx(target[0, 1], abs=2e-6)
    assert tgt.column("z")[0] == pytest.approx(-target[0, 2], abs=2e-6)
    assert raw.fields[:4] == ("TimeUS", "DPE", "TPE", "PE")
    np.testing.assert_array_equal(raw.t_ns, tgt.t_ns + 3000)  # PSCE 3 us after PSCN
    assert meta == {"ardupilot": {"firmware": "ArduCopter V4.6.0 (test)"}}


def test_psc_samples_need_all_three_axes(tmp_path):
    """A PSCD without PSCN/PSCE (altitude-only modes) is no sample; each PSCN pairs with the
    PSCE/PSCD logged microseconds after it."""
    t, target, actual = circle_flight(rounds=0.2)
    w = DataFlashWriter()
    for i, axis in enumerate("NED"):
        w.fmt(0x90 + i, f"PSC{axis}", "Qfffffffff",
              f"TimeUS,DP{axis},TP{axis},P{axis},DV{axis},TV{axis},V{axis},DA{axis},TA{axis},"
              f"A{axis}")
    for k in range(5):  # AltHold before: PSCD only
        w.msg("PSCD", 100_000 * k + 1, 0.0, -1.0, -1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(len(t)):
        us = int(round(t[k] * 1e6))
        for i, axis in enumerate("NED"):
            w.msg(f"PSC{axis}", us + 7 * i, target[k, i], target[k, i], actual[k, i],
                  0.0, 0.5 * i, 0.0, 0.0, 0.0, 0.0)
    p = w.write(tmp_path / "althold.bin")
    with open_log(p) as log:
        sig = log.read("PSC/target")
    assert len(sig) == len(t)
    np.testing.assert_allclose(sig.values[:, :3], ned_to_zup(target), atol=2e-6)
    np.testing.assert_allclose(sig.values[0, 3:], [0.5, 0.0, -1.0])  # TVE, TVN, -TVD


def test_tlog_topics_and_stamps(circle_logs, tmp_path):
    t, target, actual = circle_flight()
    with open_log(circle_logs["tlog"]) as log:
        names = {i.topic: i for i in log.topics()}
        assert set(names) == {"HEARTBEAT", "LOCAL_POSITION_NED", "POSITION_TARGET_LOCAL_NED"}
        pos = log.read("LOCAL_POSITION_NED")
        by_log = log.read("LOCAL_POSITION_NED", stamp="log")
        hb = log.read("HEARTBEAT")
    np.testing.assert_allclose(pos.values[:, :3], ned_to_zup(actual), atol=2e-6)
    boot_ns = np.round(t * 1e3).astype(np.int64) * 1_000_000
    np.testing.assert_array_equal(pos.t_ns, boot_ns)  # time_boot_ms
    np.testing.assert_array_equal(by_log.t_ns, np.round((1.7e9 + t) * 1e6).astype(np.int64)
                                  * 1000)  # the ground station's record time
    assert "custom_mode" in hb.fields and hb.column("custom_mode")[0] == 4  # GUIDED


def test_position_target_rows_that_ignore_the_position_are_left_out(tmp_path):
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import common as mavlink2

    p = tmp_path / "mask.tlog"
    f = mavutil.mavlogfile(str(p), write=True)
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    for k, (mask, frame) in enumerate([(0b110111111000, 1), (0b110111000111, 1),
                                       (0b110111111000, 9), (0b110111111000, 1)]):
        msg = mavlink2.MAVLink_position_target_local_ned_message(
            1000 * k, frame, mask, 1.0 + k, 2.0, -3.0, 0.1, 0.0, 0.0, 0, 0, 0, 0, 0)
        f.write(struct.pack(">Q", 1_700_000_000_000_000 + 1000 * k) + msg.pack(mav))
    f.close()
    with open_log(p) as log:
        sig = log.read("POSITION_TARGET_LOCAL_NED")
    # row 1 ignores the position, row 2 is in MAV_FRAME_BODY_OFFSET_NED
    np.testing.assert_array_equal(sig.t_ns, [0, 3_000_000_000])
    np.testing.assert_allclose(sig.values[:, :3], [[2.0, 1.0, 3.0], [2.0, 4.0, 3.0]])


@pytest.mark.parametrize("fmt", ["dataflash", "tlog"])
def test_circle_fit_matches_the_closed_form(circle_logs, fmt):
    tmap = preset("ardupilot" if fmt == "dataflash" else "mavlink")
    fit = fit_log(circle_logs[fmt], topic_map=tmap, circles=4, settle=1, path_kind="circle")
    u, v, w = circle_truth()
    assert fit.omega == pytest.approx(-W, rel=1e-6)  # clockwise seen from above
    np.testing.assert_allclose(fit.a0, [u, v, w], atol=5e-6)
    np.testing.assert_allclose(fit.a, 0.0, atol=5e-6)
    np.testing.assert_allclose(fit.b, 0.0, atol=5e-6)
    assert fit.source["preset"] == tmap.name


def test_fit_command_picks_the_preset(circle_logs, tmp_path):
    out = tmp_path / "fit.json"
    res = CliRunner().invoke(cli, ["fit", str(circle_logs["dataflash"]), "--path", "circle",
                                   "--circles", "4", "--settle", "1", "-o", str(out)])
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert doc["source"]["preset"] == "ardupilot" and doc["source"]["format"] == "dataflash"
    np.testing.assert_allclose(doc["a0"], circle_truth(), atol=5e-6)


#: The simulated Guided-mode figure-eight: east = A sin(w t), north = (A/2) sin(2 w t), the
#: vehicle following tau behind and dz lower.
A8, W8, TAU8 = 4.0, 0.8, 0.15


@pytest.mark.parametrize("fmt", ["dataflash", "tlog"])
def test_figure_eight_fit_matches_the_closed_form(tmp_path, fmt):
    def path(t: np.ndarray) -> np.ndarray:
        return np.column_stack([0.5 * A8 * np.sin(2 * W8 * t), A8 * np.sin(W8 * t),
                                np.full_like(t, -5.0)])

    t = 2.0 + np.arange(0.0, 5.5 * 2 * np.pi / W8, 0.02)
    target, actual = path(t), path(t - TAU8)
    actual[:, 2] += DZ
    write = write_psc_log if fmt == "dataflash" else write_tlog
    p = write(tmp_path / ("eight.bin" if fmt == "dataflash" else "eight.tlog"), t, target,
              actual, **({"mode": 4} if fmt == "dataflash" else {}))
    fit = fit_log(p, topic_map=preset("ardupilot" if fmt == "dataflash" else "mavlink"),
                  order=2, circles=3, settle=1, path_kind="periodic", frame="inertial")
    assert fit.omega == pytest.approx(W8, rel=1e-4)
    # x(t - tau) - x(t) for x = a sin(k w t): amplitude 2 a |sin(k w tau / 2)| at harmonic k
    amp = np.hypot(fit.a, fit.b)  # (order, outputs x y z)
    np.testing.assert_allclose(amp[0], [2 * A8 * abs(np.sin(W8 * TAU8 / 2)), 0.0, 0.0],
                               atol=1e-4)
    np.testing.assert_allclose(amp[1], [0.0, A8 * abs(np.sin(W8 * TAU8)), 0.0], atol=1e-4)
    np.testing.assert_allclose(fit.a0, [0.0, 0.0, -DZ], atol=1e-4)


def test_missing_topic_lists_the_messages(circle_logs):
    with open_log(circle_logs["dataflash"]) as log, pytest.raises(
            TopicError, match=r"circle.bin: no topic 'NTUN'; topics present: MODE, MSG, "
                              r"PSC/position, PSC/target, PSCD, PSCE, PSCN"):
        log.read("NTUN")


# -- a real log: ArduCopter 3.3 (dronekit-la-testdata, CC BY-SA 3.0) ------------------------------
def test_real_copter_log_inspect():
    res = CliRunner().invoke(cli, ["inspect", str(DATA / "log171.bin")])
    assert res.exit_code == 0, res.output
    assert "format:    dataflash" in res.output
    assert "NTUN/position" in res.output and "NTUN/target" in res.output
    assert "firmware=APM:Copter V3.3-dev (ae3192b8)" in res.output
    assert "topic map: ardupilot (measured=NTUN/position, reference=NTUN/target)" in res.output
    assert "no circular reference detected" in res.output


def test_real_copter_log_units():
    """NTUN PosX/PosY (cm, north/east of home) and CTUN Alt (m, up) against the EKF's own
    PN/PE/PD (m, NED) of the same log: one position, two messages."""
    with open_log(DATA / "log171.bin") as log:
        pos = log.read("NTUN/position")
        ekf = log.read("EKF1")
    t = ekf.t_ns.astype(float)
    for col, ned, sign in (("x", "PE", 1), ("y", "PN", 1), ("z", "PD", -1)):
        expect = sign * np.interp(pos.t_ns.astype(float), t, ekf.column(ned))
        flying = np.abs(expect) > 1.0
        assert flying.sum() > 500
        np.testing.assert_allclose(pos.column(col)[flying], expect[flying], atol=0.5)


def test_real_copter_log_fit_refuses(capsys, tmp_path):
    out = tmp_path / "fit.json"
    with pytest.raises(SystemExit) as info:
        main(["fit", str(DATA / "log171.bin"), "-o", str(out)])
    assert info.value.code == 1
    lines = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    # --path auto (the default): neither a circle nor a periodic path, both reasons given
    assert len(lines) == 1
    assert lines[0].startswith(
        "error: log171.bin: no circular reference: reference topic NTUN/target is "
        "near a circle (R 36.2 m) for only 0.08 round(s) (126.763..130.392 s) and "
        "travels 327 m off it: a figure-eight, Lissajous or other path is not a "
        "circle; no periodic reference: ")
    assert not out.exists()
    with pytest.raises(SegmentationError, match="no circular reference"):
        fit_log(DATA / "log171.bin", topic_map=preset("ardupilot"))


def test_quad_flight_as_dataflash_and_tlog_fits_as_its_mcap(tmp_path):
    """The bundled quad's circle flight (crazyswarm2 MCAP, z-up) written again as an ArduPilot
    DataFlash log and a tlog (NED, float32): the three fits agree to float32 precision."""
    from ilctool.io.frames import zup_to_ned
    from ilctool.workflows.quad import fly_quad, path_source, quad_config

    mcap = tmp_path / "quad.mcap"
    fly_quad(quad_config(path_source("circle"), laps=4, scenario="default"), mcap)
    with open_log(mcap) as log:
        pose, cmd = log.read("/cf1/pose"), log.read("/cf1/cmd_full_state")
    np.testing.assert_array_equal(pose.t_ns, cmd.t_ns)
    t = 1.0 + (pose.t_ns - pose.t_ns[0]) * 1e-9
    target = zup_to_ned(cmd.values[:, :3])
    actual = zup_to_ned(pose.values[:, :3])
    target_vel = zup_to_ned(cmd.values[:, 7:10])
    logs = {"ardupilot": write_psc_log(tmp_path / "quad.bin", t, target, actual,
                                       target_vel_ned=target_vel),
            "mavlink": write_tlog(tmp_path / "quad.tlog", t, target, actual,
                                  target_vel_ned=target_vel)}
    opts = {"circles": 3, "settle": 1, "order": 2}
    ref = fit_log(mcap, topic_map=preset("crazyswarm2"), **opts)
    assert np.max(np.abs(ref.a0)) > 1e-3  # the quad lags: a real error to compare
    for name, path in logs.items():
        fit = fit_log(path, topic_map=preset(name), **opts)
        assert fit.circles == ref.circles and fit.omega == pytest.approx(ref.omega, rel=1e-6)
        for key in ("a0", "a", "b"):
            np.testing.assert_allclose(getattr(fit, key), getattr(ref, key), atol=2e-6,
                                       err_msg=f"{name} {key}")


def test_indexed_unpacking_equals_pymavlink_message_by_message():
    """Every message type of the real log, unpacked at once from pymavlink's index, holds the
    values pymavlink's ``DFMessage`` attributes give one message at a time."""
    from pymavlink import DFReader

    with open_log(DATA / "log171.bin") as log:
        infos = [i for i in log.topics() if "/" not in i.topic]
        got = {i.topic: log.read(i.topic) for i in infos}
    df = DFReader.DFReader_binary(str(DATA / "log171.bin"), zero_time_base=True)
    checked = 0
    for name, sig in got.items():
        df.rewind()
        rows = []
        while (m := df.recv_match(type=name, strict=True)) is not None:
            rows.append([float(getattr(m, c)) for c in sig.fields])
        expect = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(sig.fields))
        np.testing.assert_array_equal(sig.values, expect, err_msg=name)
        checked += len(rows)
    df.close()
    assert checked > 90_000
