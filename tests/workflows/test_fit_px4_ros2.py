"""PX4 through ROS 2 (uXRCE-DDS bridge, ``px4_msgs``): a circle flown in NED, recorded as
``ros2 bag record`` would (MCAP file, or a rosbag2 sqlite3 bag), fitted with the auto-detected
``px4`` preset in the z-up frame.

The logs are written with third-party tools only (``mcap`` and rosbags, messages serialised by a
rosbags type store built from the ``.msg`` texts below), so ilctool's own writer plays no part.

Message definitions
-------------------
The field declarations (types, names and order: the wire format) of ``px4_msgs`` as released:

- PX4 v1.15 (``release/1.15``): ``VehicleLocalPosition`` as ``ros2 interface show`` prints it
  on PX4 v1.15.4 / Humble, ``TrajectorySetpoint`` of ``release/1.14`` (unchanged in 1.15);
  topics ``/fmu/out/vehicle_local_position`` and ``/fmu/in/trajectory_setpoint``.
- PX4 main / v1.16+ (``px4_msgs`` main): ``VehicleLocalPosition`` with
  ``MESSAGE_VERSION = 2`` and ``TrajectorySetpoint`` with ``MESSAGE_VERSION = 0``; the bridge
  appends ``_v<version>`` to the topic of a versioned message (none for version 0), so the
  topics are ``/fmu/out/vehicle_local_position_v2`` and ``/fmu/in/trajectory_setpoint``.

The comments of the upstream files are replaced by short ones of ours (tabs and trailing
comments kept, as the parser must cope with them).

The flight
----------
Hover for 2 s at the start point, then fly ``n`` circles of radius ``R`` about the NED centre
``(N_c, E_c, D_c)``, the heading-like angle :math:`\\psi` (from north towards east) growing at
``rate_ned`` rad/s (positive: clockwise seen from above). In the z-up frame of SPEC 2
(``x = E, y = N, z = -D``) that is the circle ``c = (E_c, N_c)``, ``z0 = -D_c``,
:math:`\\theta = \\pi/2 - \\psi`, ``Omega = -rate_ned``. The measured position carries a known
rotating-frame error (SPEC 2: :math:`[x, y] = [x_{ref}, y_{ref}] + R_z(\\theta)[\\tilde u,
\\tilde v]`, :math:`z = z_{ref} + \\tilde w`), written into the NED messages through the same
axis map.

Stamps (``clock``): with the bridge's time synchronisation (``UXRCE_DDS_SYNCT``, on by default)
the ``timestamp`` (microseconds) of ``/fmu/out`` messages is in the agent's clock, as is the
offboard node's ``timestamp`` of ``/fmu/in/trajectory_setpoint``; the record time follows a few
milliseconds later (``"synced"``). Without synchronisation the ``/fmu/out`` stamps are PX4 boot
time (``"boot"``). In simulation both run on the simulation clock from zero while the recorder
stamps wall-clock time (``"sim"``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from ilctool.errors import LogFormatError
from ilctool.io.readers import open_log
from ilctool.io.ros.px4_releases import RELEASES, TSP, VLP
from ilctool.workflows.fit import describe_log, fit_log

#: PX4's /fmu/out QoS as rosbag2 records it: best effort, transient local.
_QOS_BEST_EFFORT = (
    "- history: 1\n  depth: 0\n  reliability: 2\n  durability: 1\n"
    "  deadline:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n"
    "  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false"
)

EPOCH_US = 1_749_663_071_364_729  # an agent-clock stamp as the synchronised bridge sends it
BOOT_US = 184_250_000  # PX4 boot time (unsynchronised bridge)
SIM_US = 12_500_000  # simulation time at the start of the recording
#: clock -> (start of the /fmu/out stamps, start of the /fmu/in stamps), us
CLOCKS = {"synced": (EPOCH_US, EPOCH_US), "boot": (BOOT_US, EPOCH_US),
          "sim": (SIM_US, SIM_US)}

#: The rotating-frame error (SPEC 2), outputs u, v, w: a0, and a_1, b_1 of the first harmonic.
A0 = np.array([0.021, -0.034, 0.012])
A1 = np.array([0.015, 0.004, -0.011])
B1 = np.array([-0.009, 0.022, 0.006])


@dataclass(frozen=True)
class Flight:
    """A circle in NED: centre (north, east, down), radius, rate of psi (rad/s)."""

    centre_ned: tuple[float, float, float] = (1.2, -0.8, -2.0)
    radius: float = 0.6
    rate_ned: float = 2.5
    n_circles: float = 8.4
    hover_s: float = 2.0
    noise_m: float = 0.001
    seed: int = 3

    @property
    def omega_zup(self) -> float:
        return -self.rate_ned

    @property
    def centre_zup(self) -> tuple[float, float, float]:
        n, e, d = self.centre_ned
        return e, n, -d


def _error(theta: np.ndarray) -> np.ndarray:
    """(n, 3) rotating-frame error u, v, w at phase theta."""
    return A0 + np.cos(theta)[:, None] * A1 + np.sin(theta)[:, None] * B1


def _psi(f: Flight, t: np.ndarray) -> np.ndarray:
    return f.rate_ned * np.clip(t - f.hover_s, 0.0, None)


def _reference_ned(f: Flight, t: np.ndarray) -> np.ndarray:
    n, e, d = f.centre_ned
    psi = _psi(f, t)
    return np.column_stack([n + f.radius * np.cos(psi), e + f.radius * np.sin(psi),
                            np.full(t.shape, d)])


def _measured_ned(f: Flight, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    ref = _reference_ned(f, t)
    theta = np.pi / 2 - _psi(f, t)  # z-up phase of the reference
    e = _error(theta)
    c, s = np.cos(theta), np.sin(theta)
    dx = c * e[:, 0] - s * e[:, 1]  # z-up x offset = east
    dy = s * e[:, 0] + c * e[:, 1]  # z-up y offset = north
    out = ref + np.column_stack([dy, dx, -e[:, 2]])  # NED: (north, east, down)
    return out + rng.normal(0.0, f.noise_m, out.shape)


def _store(vlp_text: str, tsp_text: str):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(vlp_text, VLP))
    store.register(get_types_from_msg(tsp_text, TSP))
    return store


def _message(store, msgtype: str, **values):
    """A message with every field zero (arrays of zeros) except ``values``."""
    from rosbags.typesys.store import Nodetype

    fields = {}
    for name, (kind, detail) in store.fielddefs[msgtype][1]:
        if name in values:
            fields[name] = values[name]
        elif kind == Nodetype.ARRAY:
            (_, (base, _)), size = detail
            fields[name] = np.zeros(size, dtype=np.float32 if base.startswith("float")
                                    else np.uint8)
        else:
            base = detail[0]
            fields[name] = (False if base == "bool" else 0.0 if base.startswith("float")
                            else 0)
    return store.types[msgtype](**fields)


def _messages(f: Flight, release: str, clock: str):
    """(topic, msgtype, msgdef, qos, [(log_time_ns, payload)]) of the two topics."""
    vlp_text, vlp_topic, tsp_text, tsp_topic = RELEASES[release]
    store = _store(vlp_text, tsp_text)
    rng = np.random.default_rng(f.seed)
    period = 2 * np.pi / abs(f.rate_ned)
    duration = f.hover_s + f.n_circles * period
    epoch_ns = EPOCH_US * 1000
    out_us, in_us = CLOCKS[clock]

    # vehicle_local_position: 100 Hz estimator samples, delivered 2-4 ms later
    t_m = np.arange(0.0, duration, 0.01) + rng.uniform(-5e-4, 5e-4, int(np.ceil(duration
                                                                                / 0.01)))
    pos = _measured_ned(f, t_m, rng)
    psi = _psi(f, t_m)
    speed = f.rate_ned * f.radius * (t_m >= f.hover_s)
    vel = np.column_stack([-speed * np.sin(psi), speed * np.cos(psi), np.zeros_like(psi)])
    heading = np.mod(psi + np.sign(f.rate_ned) * np.pi / 2 + np.pi, 2 * np.pi) - np.pi
    t_us = np.round(t_m * 1e6).astype(np.int64) + out_us
    log_m = epoch_ns + np.round((t_m + rng.uniform(2e-3, 4e-3, t_m.size)) * 1e9).astype(np.int64)
    vlp = []
    for i in range(t_m.size):
        msg = _message(store, VLP, timestamp=int(t_us[i]), timestamp_sample=int(t_us[i]) - 800,
                       xy_valid=True, z_valid=True, v_xy_valid=True, v_z_valid=True,
                       x=float(pos[i, 0]), y=float(pos[i, 1]), z=float(pos[i, 2]),
                       vx=float(vel[i, 0]), vy=float(vel[i, 1]), vz=float(vel[i, 2]),
                       heading=float(heading[i]), eph=0.02, epv=0.03)
        vlp.append((int(log_m[i]), bytes(store.serialize_cdr(msg, VLP))))

    # trajectory_setpoint: the offboard node's 50 Hz timer, stamped with its own clock
    t_r = np.arange(0.0, duration, 0.02)
    ref = _reference_ned(f, t_r)
    yaw = np.mod(_psi(f, t_r) + np.sign(f.rate_ned) * np.pi / 2 + np.pi, 2 * np.pi) - np.pi
    r_us = in_us + np.round(t_r * 1e6).astype(np.int64)
    log_r = epoch_ns + np.round((t_r + 3e-4) * 1e9).astype(np.int64)
    nan3 = np.full(3, np.nan, dtype=np.float32)
    tsp = []
    for i in range(t_r.size):
        msg = _message(store, TSP, timestamp=int(r_us[i]),
                       position=ref[i].astype(np.float32), velocity=nan3.copy(),
                       acceleration=nan3.copy(), jerk=nan3.copy(), yaw=float(yaw[i]),
                       yawspeed=float("nan"))
        tsp.append((int(log_r[i]), bytes(store.serialize_cdr(msg, TSP))))
    return [(vlp_topic, VLP, vlp_text, _QOS_BEST_EFFORT, vlp),
            (tsp_topic, TSP, tsp_text, _QOS_BEST_EFFORT.replace("reliability: 2",
                                                                "reliability: 1"), tsp)], store


def _write_mcap(path: Path, topics) -> Path:
    from mcap.writer import CompressionType, Writer

    with path.open("wb") as fh:
        w = Writer(fh, chunk_size=256 * 1024, compression=CompressionType.ZSTD)
        w.start("ros2", "rosbag2")
        chans = []
        for topic, msgtype, text, qos, _ in topics:
            sid = w.register_schema(msgtype, "ros2msg", text.encode())
            chans.append(w.register_channel(topic, "cdr", sid, {"offered_qos_profiles": qos}))
        merged = sorted((t, k, p) for k, (*_, msgs) in enumerate(topics) for t, p in msgs)
        seq = [0] * len(topics)
        for t, k, payload in merged:
            w.add_message(chans[k], log_time=t, data=payload, publish_time=t, sequence=seq[k])
            seq[k] += 1
        w.finish()
    return path


def _write_rosbag2(path: Path, topics, store) -> Path:
    from rosbags.rosbag2 import Writer

    with Writer(path, version=8) as w:
        conns = [w.add_connection(topic, msgtype, msgdef=text,
                                  rihs01=store.hash_rihs01(msgtype))
                 for topic, msgtype, text, _, _ in topics]
        merged = sorted((t, k, p) for k, (*_, msgs) in enumerate(topics) for t, p in msgs)
        for t, k, payload in merged:
            w.write(conns[k], t, payload)
    return path


def _log(tmp_path: Path, f: Flight, release: str, fmt: str, clock: str = "synced") -> Path:
    topics, store = _messages(f, release, clock)
    if fmt == "mcap":
        return _write_mcap(tmp_path / f"px4_{release}.mcap", topics)
    return _write_rosbag2(tmp_path / f"px4_{release}_bag", topics, store)


def _check_fit(fit, f: Flight) -> None:
    cx, cy, z0 = f.centre_zup
    circle = fit.source["circle"]
    assert circle["cx"] == pytest.approx(cx, abs=1e-4)
    assert circle["cy"] == pytest.approx(cy, abs=1e-4)
    assert circle["z0"] == pytest.approx(z0, abs=1e-4)
    assert circle["radius"] == pytest.approx(f.radius, abs=1e-4)
    assert fit.omega == pytest.approx(f.omega_zup, rel=1e-4)  # direction: sign flips
    assert fit.outputs == ("u", "v", "w") and fit.order == 1
    for got, se, want in ((fit.a0, fit.a0_se, A0), (fit.a[0], fit.a_se[0], A1),
                          (fit.b[0], fit.b_se[0], B1)):
        np.testing.assert_allclose(got, want, atol=5e-4)
        assert np.all(np.abs(got - want) < 6 * se + 2e-4)


@pytest.mark.parametrize("release", list(RELEASES))
@pytest.mark.parametrize("fmt", ["mcap", "rosbag2"])
def test_px4_ros2_circle_fit(tmp_path, release, fmt):
    f = Flight()
    path = _log(tmp_path, f, release, fmt)
    fit = fit_log(path)  # preset auto-detected
    assert fit.source["preset"] == "px4"
    assert fit.source["topics"] == {"measured": RELEASES[release][1],
                                    "reference": RELEASES[release][3]}
    assert fit.source["format"] == fmt
    _check_fit(fit, f)
    assert fit.circles == (5, 6, 7)


@pytest.mark.parametrize("rate_ned", [2.5, -1.8])
def test_px4_ros2_direction_and_signals(tmp_path, rate_ned):
    """Both directions; the decoded signals are z-up (ENU) positions, velocities, yaw."""
    f = Flight(rate_ned=rate_ned, centre_ned=(-3.0, 4.5, -1.2), radius=0.9, seed=8)
    path = _log(tmp_path, f, "v1.15", "mcap")
    _check_fit(fit_log(path), f)
    with open_log(path) as log:
        meas = log.read("/fmu/out/vehicle_local_position")
        ref = log.read("/fmu/in/trajectory_setpoint")
    assert meas.fields == ("x", "y", "z", "vx", "vy", "vz", "heading")
    assert ref.fields == ("x", "y", "z", "vx", "vy", "vz", "yaw")
    t_ref = (ref.t_ns - ref.t_ns[0]) * 1e-9
    want = _reference_ned(f, t_ref)
    np.testing.assert_allclose(ref.values[:, 0], want[:, 1], atol=2e-6)  # x = east
    np.testing.assert_allclose(ref.values[:, 1], want[:, 0], atol=2e-6)  # y = north
    np.testing.assert_allclose(ref.values[:, 2], -want[:, 2], atol=2e-6)  # z = up
    assert np.all(np.isnan(ref.values[:, 3:6]))  # velocity not controlled: NaN passes
    # yaw: the NED heading psi + sign * pi/2 (facing along the track) becomes
    # pi/2 - heading, the z-up direction of travel theta + sign(Omega) * pi/2
    circling = t_ref > f.hover_s + 0.1
    travel = np.pi / 2 - _psi(f, t_ref[circling]) - np.sign(rate_ned) * np.pi / 2
    d = np.angle(np.exp(1j * (ref.values[circling, 6] - travel)))
    np.testing.assert_allclose(d, 0.0, atol=1e-5)
    # velocity along the track in z-up: d/dt of (x, y) with x = east, y = north
    t_m = (meas.t_ns - ref.t_ns[0]) * 1e-9
    on = t_m > f.hover_s + 0.1
    theta = np.pi / 2 - _psi(f, t_m[on])
    v = f.omega_zup * f.radius * np.column_stack([-np.sin(theta), np.cos(theta)])
    np.testing.assert_allclose(meas.values[on, 3:5], v, atol=1e-5)
    # t_ns is the PX4 timestamp (us -> ns), 2-4 ms before the record time
    assert meas.t_ns.dtype == np.int64 and np.all(np.diff(meas.t_ns) > 0)
    assert np.all(meas.t_ns % 1000 == 0)
    lag = meas.log_time_ns - meas.t_ns
    assert lag.min() >= 1_000_000 and lag.max() <= 5_000_000


def test_px4_ros2_describe(tmp_path):
    f = Flight()
    d = describe_log(_log(tmp_path, f, "main", "mcap"))
    assert d.preset == "px4" and d.circle is not None
    assert d.circle.omega == pytest.approx(f.omega_zup, rel=1e-4)
    assert d.circle.radius == pytest.approx(f.radius, abs=1e-4)
    assert d.complete_circles == 8


def test_px4_ros2_simulation_clock(tmp_path):
    """SITL: all stamps on the simulation clock, far from the recorder's wall clock."""
    f = Flight()
    fit = fit_log(_log(tmp_path, f, "v1.15", "mcap", clock="sim"))
    _check_fit(fit, f)
    assert fit.circles == (5, 6, 7)
    hover = f.hover_s + 3e-4  # the circle starts after the hover (reference record lag 0.3 ms)
    period = 2 * np.pi / abs(f.rate_ned)
    assert fit.source["window_s"][0] == pytest.approx(hover + 5 * period, abs=0.03)
    synced = fit_log(_log(tmp_path, f, "main", "mcap"))
    np.testing.assert_allclose(fit.a0, synced.a0, atol=2e-4)


def test_px4_ros2_unsynchronised_stamps(tmp_path):
    """Bridge without time sync: /fmu/out stamps in PX4 boot time, the setpoints in the node's
    clock. Header stamps cannot be compared (one clear line); the record times can."""
    f = Flight()
    path = _log(tmp_path, f, "v1.15", "mcap", clock="boot")
    with pytest.raises(LogFormatError, match=r"px4_v1\.15\.mcap: the header stamps of measured "
                       r"topic /fmu/out/vehicle_local_position and reference topic "
                       r"/fmu/in/trajectory_setpoint run on different clocks .*stamp='log'"):
        fit_log(path)
    fit = fit_log(path, stamp="log")
    cx, cy, z0 = f.centre_zup
    assert fit.source["circle"]["cx"] == pytest.approx(cx, abs=1e-4)
    assert fit.omega == pytest.approx(f.omega_zup, rel=1e-4)
    # a constant delivery delay of ~3 ms shifts the phase: only a loose check of a0
    np.testing.assert_allclose(fit.a0[[0, 2]], A0[[0, 2]], atol=3e-3)


def test_px4_ros2_cli(tmp_path, capsys):
    """``ilctool fit`` on the bridge's logs: auto-detected preset; the clock mismatch is one
    line and exit 1, ``--stamp log`` fits it."""
    from ilctool.cli.main import main
    from ilctool.io.files import read_fit

    def run(*argv):
        with pytest.raises(SystemExit) as exc:
            main(list(argv))
        out, err = capsys.readouterr()
        return exc.value.code, out, err

    f = Flight()
    good = _log(tmp_path, f, "main", "rosbag2")
    code, _, err = run("-q", "fit", str(good), "-o", str(tmp_path / "fit.json"))
    assert code == 0, err
    fit = read_fit(tmp_path / "fit.json")
    assert fit.source["preset"] == "px4" and fit.omega == pytest.approx(f.omega_zup, rel=1e-4)
    bad = _log(tmp_path, f, "v1.15", "mcap", clock="boot")
    code, out, err = run("-q", "fit", str(bad), "-o", str(tmp_path / "bad.json"))
    assert code == 1 and out == "" and not (tmp_path / "bad.json").exists()
    assert err.count("\n") == 1 and err.startswith("error: px4_v1.15.mcap: the header stamps")
    assert "--stamp log" in err
    code, _, err = run("-q", "fit", str(bad), "-o", str(tmp_path / "log.json"), "--stamp", "log")
    assert code == 0, err
