r"""Fly the simulated rig: the closed loop of plant, motion capture, estimator and controller.

Timing (all on one grid of motion-capture samples, ``T = 5 ms``):

* the plant is integrated with classical RK4 at ``integration_hz``, never linearized. The default
  picks 100 Hz (one step per two samples; the odd sample comes from RK4's third-order continuous
  extension) unless the plant's rate lag is shorter than 20 ms. Measured against 2 kHz, the
  largest position difference over the 8-circle ``paper`` flight is 1 mm at 50 Hz, 7 um at
  100 Hz, 0.6 um at 200 Hz, and 100 Hz runs 30 % faster than 200 Hz;
* motion capture samples the true state every ``T`` (time of validity ``t_i = i T``), adds the
  frame error and noise of the scenario, and delivers the sample ``latency_measurement_s`` later;
* the controller runs every ``4 T`` (50 Hz). At ``t_k`` it filters the samples that arrived,
  predicts the state at ``t_k + latency_command_s``, when its command takes effect, and that
  command is held for one control period (total latency 30 ms by default);
* the phase is ``theta = Omega t`` (``t0 = 0``): the logged flight starts on the nominal circle at
  ``theta = 0``; an optional run-in flies ``run_in_circles`` before that, unlogged.

:func:`simulate` returns a :class:`SimResult` with the ground truth (true inertial state,
rotating-frame error, reference) on the sample grid, the measured signals, and what the controller
did on the control grid. :mod:`ilctool.sim.rig.recording` turns it into a log.

Where the pieces live: the rig itself, beside this package, is :mod:`ilctool.rig` (its
:mod:`~ilctool.rig.parameters` and nominal circle, the nonlinear :mod:`~ilctool.rig.physics`,
the :mod:`~ilctool.rig.lqr` design the controller flies); the rig's simulator is this package,
:mod:`ilctool.sim.rig`: :mod:`~ilctool.sim.rig.plant` (that physics with the scenario's
disturbances, one RK4 step), :mod:`~ilctool.sim.rig.estimator` and
:mod:`~ilctool.sim.rig.controller` (the flight computer), and this module, which flies them
together; the disturbances come from :mod:`ilctool.sim.scenarios` and
:mod:`ilctool.sim.disturbances`. The quadrocopter's simulator is :mod:`ilctool.sim.quad`.
Inside, :func:`_flight_grid` turns the configuration's timing into a :class:`_Grid` and
:func:`_fly` is the time loop over it.
"""

from __future__ import annotations

import functools
import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ilctool.core.types import ClosedLoopModel, Corrections
from ilctool.errors import CrashError, MismatchError, ModelError, SimulationError
from ilctool.rig.lqr import rig_model
from ilctool.rig.parameters import (
    INPUT_NAMES,
    PENDULUM_LIMIT_DEG,
    STATE_NAMES,
    Nominal,
    RigParameters,
    nominal,
)
from ilctool.rig.physics import nominal_plant_state, pendulum_tilt_deg, reference_position
from ilctool.sim.disturbances import NoiseDraws, draw_noise
from ilctool.sim.rig.controller import Controller, CorrectionSchedule
from ilctool.sim.rig.estimator import MEASURED_INDEX, PredictorDesign, design_predictor
from ilctool.sim.rig.plant import PlantConfig, make_stepper, plant_config
from ilctool.sim.scenarios import Scenario, load_scenario

__all__ = ["SimConfig", "SimResult", "simulate", "control_periods", "controller_model",
           "rotating_error", "SAMPLE_HZ", "CONTROL_HZ"]

#: Motion-capture rate, Hz.
SAMPLE_HZ = 200
#: Controller rate, Hz.
CONTROL_HZ = 50
_PER_CONTROL = SAMPLE_HZ // CONTROL_HZ
_AUTO_HZ = (100, 200, 400, 1000, 2000, 5000)
#: Distance from the reference beyond which the vehicle counts as diverged, m.
DIVERGED_M = 3.0

CorrectionsInput = Corrections | None | Sequence[tuple[int, Corrections | None]] \
    | CorrectionSchedule


@dataclass(frozen=True, eq=False)
class SimConfig:
    """What to fly.

    Parameters
    ----------
    scenario : Scenario or str
        A :class:`~ilctool.sim.scenarios.Scenario`, a bundled name (``none``, ``noise-only``,
        ``paper``) or the path of a scenario TOML file.
    circles : float
        Logged duration in rounds of the circle (``circles * 2 pi / |Omega|`` seconds).
    params : RigParameters
        The rig and its circle (radius and rate included); the controller's model is built from
        these, the plant differs from them as the scenario says.
    corrections : Corrections, None, or list of (start_circle, Corrections or None)
        The learned feed-forward. A list switches the active correction at the start of the given
        circles (counted from the first logged circle, 0), so one log can hold several learning
        iterations.
    seed : int
        Seed of the scenario's noise and turbulence.
    weights : LqrWeights, optional
        LQR weights of the controller (default: those of :func:`ilctool.rig.lqr.rig_model`).
    model : ClosedLoopModel, optional
        Use this model's ``A``, ``B`` and ``K`` instead of designing the controller from
        ``params`` and ``weights`` (it must carry ``A`` and ``K``, 13 states, 4 inputs).
    run_in_circles : float
        Rounds flown before the log starts (not recorded).
    integration_hz : int or None
        RK4 rate: 50 Hz, 100 Hz or a multiple of 200 Hz. ``None`` picks the lowest of 100, 200, 400,
        1000, 2000, 5000 Hz whose step is at most half the plant's rate-lag time constant.
    latency_measurement_s : float
        Motion-capture latency (multiple of 5 ms).
    latency_command_s : float
        Time from computing a command to its taking effect (multiple of 20 ms).
    corrections_sha256 : str
        Recorded in the log metadata (the CLI passes the hash of the corrections file).
    start_time_ns : int
        Stamp of ``t = 0`` in the log, ns since the epoch.
    """

    scenario: Scenario | str = "paper"
    circles: float = 8.0
    params: RigParameters = field(default_factory=RigParameters)
    corrections: CorrectionsInput = None
    seed: int = 0
    weights: Any = None
    model: ClosedLoopModel | None = None
    run_in_circles: float = 0.0
    integration_hz: int | None = None
    latency_measurement_s: float = 0.010
    latency_command_s: float = 0.020
    corrections_sha256: str = ""
    start_time_ns: int = 1_700_000_000_000_000_000


@dataclass(frozen=True, eq=False)
class SimResult:
    """One simulated flight.

    Sample grid (200 Hz, times of validity, ``t = 0`` at the first logged sample):

    Attributes
    ----------
    t_s : (n,) array
        Sample times, s.
    theta : (n,) array
        Phase ``Omega t``, rad.
    state : (n, 16) array
        True inertial plant state (:data:`~ilctool.rig.physics.PLANT_STATE`).
    error : (n, 13) array
        True rotating-frame deviation ``x - x_bar`` (``u~, v~, w~`` are the tracking errors).
    reference : (n, 3) array
        Reference position on the circle, m.
    pose_measured : (n, 6) array
        Motion capture of the vehicle: ``x, y, z`` (m) and ZYX Euler ``alpha, beta, gamma``
        (rad), in the (possibly offset or tilted) motion-capture frame, with noise.
    pendulum_measured : (n, 3) array
        Motion capture of the pendulum relative to its base, ``r, s, zeta``, m.

    Control grid (50 Hz):

    t_control_s : (k,) array
        Time each command takes effect (validity of the estimate and command), s.
    t_publish_s : (k,) array
        Time each command was computed, s.
    theta_control : (k,) array
        ``Omega t_control_s``.
    command : (k, 4) array
        Total command ``v = (a, mu_dot, nu_dot, alpha_dot)``.
    correction : (k, 4) array
        The feed-forward part ``v_hat`` of it.
    iteration : (k,) int array
        Learning iteration of the active correction.
    estimate : (k, 13) array
        The controller's estimated rotating-frame state (absolute) at ``t_control_s``.

    Context:

    config, scenario, params, nominal, model, plant
        What was flown: configuration, resolved scenario, rig parameters, nominal circle,
        controller model (``A``, ``B``, ``K``) and plant configuration.
    """

    t_s: np.ndarray
    theta: np.ndarray
    state: np.ndarray
    error: np.ndarray
    reference: np.ndarray
    pose_measured: np.ndarray
    pendulum_measured: np.ndarray
    t_control_s: np.ndarray
    t_publish_s: np.ndarray
    theta_control: np.ndarray
    command: np.ndarray
    correction: np.ndarray
    iteration: np.ndarray
    estimate: np.ndarray
    config: SimConfig
    scenario: Scenario
    params: RigParameters
    nominal: Nominal
    model: ClosedLoopModel
    plant: PlantConfig

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0]) if len(self.t_s) else 0.0

    def window(self, skip_circles: float = 0.0) -> np.ndarray:
        """Boolean mask of the samples from ``skip_circles`` rounds on."""
        return self.t_s >= skip_circles * self.params.period_s - 1e-9

    def peak_horizontal_m(self, skip_circles: float = 0.0) -> float:
        """Peak true horizontal tracking error ``max sqrt(u~^2 + v~^2)``, m."""
        e = self.error[self.window(skip_circles)]
        return float(np.max(np.hypot(e[:, 0], e[:, 1]))) if len(e) else 0.0

    def peak_height_m(self, skip_circles: float = 0.0) -> float:
        """Peak true height error ``max |w~|``, m."""
        e = self.error[self.window(skip_circles)]
        return float(np.max(np.abs(e[:, 2]))) if len(e) else 0.0

    def peak_tilt_deg(self) -> float:
        """Largest pendulum tilt from the vertical over the flight, degrees."""
        r, s = self.state[:, 12], self.state[:, 13]
        h = np.sqrt(r * r + s * s) / self.plant.pendulum_length_m
        return float(np.degrees(np.arcsin(np.clip(h.max(), 0.0, 1.0)))) if len(r) else 0.0

    def measured_error(self) -> np.ndarray:
        """Tracking error ``(u~, v~, w~)`` as the motion capture sees it (n, 3), m."""
        R = self.params.radius_m
        cx, cy = self.params.center_xy_m
        c, s = np.cos(self.theta), np.sin(self.theta)
        dx = self.pose_measured[:, 0] - cx
        dy = self.pose_measured[:, 1] - cy
        return np.column_stack((c * dx + s * dy - R, c * dy - s * dx,
                                self.pose_measured[:, 2] - self.params.height_m))


def controller_model(params: RigParameters, weights: Any = None) -> ClosedLoopModel:
    """The closed-loop model of the controller the simulator flies (``A``, ``B``, ``K`` set).

    Delegates to :func:`ilctool.rig.lqr.rig_model` with the default outputs ``(u, v, w)``.
    """
    return _controller_model(params, weights)


@functools.lru_cache(maxsize=16)
def _controller_model(params: RigParameters, weights: Any) -> ClosedLoopModel:
    # cached: the learning loop flies the same controller again and again (both keys are frozen)
    if weights is None:
        return rig_model(params)
    return rig_model(params, weights)


_DESIGNS: dict[bytes, PredictorDesign] = {}


def _predictor_design(A: np.ndarray, B: np.ndarray, **kw: Any) -> PredictorDesign:
    key = np.ascontiguousarray(A).tobytes() + np.ascontiguousarray(B).tobytes() + repr(
        sorted(kw.items())).encode()
    design = _DESIGNS.get(key)
    if design is None:
        if len(_DESIGNS) > 16:
            _DESIGNS.clear()
        design = _DESIGNS[key] = design_predictor(A, B, **kw)
    return design


def rotating_error(state: np.ndarray, theta: np.ndarray, params: RigParameters,
                   nom: Nominal) -> np.ndarray:
    """Vectorised :func:`~ilctool.rig.physics.inertial_to_rotating` minus ``x_bar`` (n, 13)."""
    X = np.asarray(state, dtype=float)
    th = np.asarray(theta, dtype=float)
    W = params.omega
    cx, cy = params.center_xy_m
    ct, st = np.cos(th), np.sin(th)
    dx, dy = X[:, 0] - cx, X[:, 1] - cy
    u = ct * dx + st * dy
    v = ct * dy - st * dx
    r, s = X[:, 12], X[:, 13]
    p = ct * r + st * s
    q = ct * s - st * r
    al, be, ga = X[:, 6], X[:, 7], X[:, 8]
    ca, sa, cb, sb, cg, sg = np.cos(al), np.sin(al), np.cos(be), np.sin(be), np.cos(ga), np.sin(ga)
    nx, ny, nz = ca * sb * cg + sa * sg, sa * sb * cg - ca * sg, cb * cg
    lx = ct * nx + st * ny
    ly = ct * ny - st * nx
    out = np.column_stack((
        u, v, X[:, 2] - params.height_m,
        ct * X[:, 3] + st * X[:, 4] + W * v, ct * X[:, 4] - st * X[:, 3] - W * u, X[:, 5],
        al, np.arctan2(lx, nz), np.arctan2(-ly, np.sqrt(lx * lx + nz * nz)),
        p, q,
        ct * X[:, 14] + st * X[:, 15] + W * q, ct * X[:, 15] - st * X[:, 14] - W * p,
    ))
    return out - np.asarray(nom.x_bar)[None, :]


def _control_range(cfg: SimConfig) -> tuple[int, int]:
    if not (cfg.circles > 0 and math.isfinite(cfg.circles)):
        raise SimulationError(f"circles must be positive, got {cfg.circles}")
    if not (cfg.run_in_circles >= 0 and math.isfinite(cfg.run_in_circles)):
        raise SimulationError(f"run_in_circles must be >= 0, got {cfg.run_in_circles}")
    period, Tc = cfg.params.period_s, 1.0 / CONTROL_HZ
    k_end = max(1, math.ceil(cfg.circles * period / Tc - 1e-9))
    k_start = -math.ceil(cfg.run_in_circles * period / Tc - 1e-9)
    return k_start, k_end


def control_periods(config: SimConfig) -> int:
    """Number of 50 Hz control periods :func:`simulate` flies for ``config`` (run-in included).

    The logged flight lasts the first whole number of periods covering ``circles`` rounds.
    """
    k_start, k_end = _control_range(config)
    return k_end - k_start


def _multiple(value: float, unit: float, what: str) -> int:
    if not math.isfinite(value):
        raise SimulationError(f"{what} must be finite, got {value}")
    n = round(value / unit)
    if n < 0 or abs(n * unit - value) > 1e-9:
        raise SimulationError(f"{what} must be a non-negative multiple of {unit * 1e3:g} ms, "
                              f"got {value * 1e3:g} ms")
    return int(n)


def _resolve_model(cfg: SimConfig, params: RigParameters) -> ClosedLoopModel:
    model = cfg.model if cfg.model is not None else controller_model(params, cfg.weights)
    if model.A is None or model.K is None:
        raise ModelError("simulator: the controller model must carry A and K")
    if tuple(model.states) != STATE_NAMES or tuple(model.inputs) != INPUT_NAMES:
        raise ModelError("simulator: the controller model must have the rig's 13 states and "
                         "4 inputs")
    if not math.isclose(model.omega, params.omega, rel_tol=1e-9):
        raise MismatchError(f"simulator: the controller model is for omega {model.omega:.6g} "
                            f"rad/s, the circle has {params.omega:.6g} rad/s")
    return model


@dataclass(frozen=True)
class _Grid:
    """When things happen in a flight, on the grid of motion-capture samples (module docstring).

    Sample ``i`` is valid at ``t_i = i * sample_s``; control period ``k`` is computed at
    ``t = k * per_control * sample_s``; negative indices are the unlogged run-in.
    """

    #: Motion-capture sample period ``T``, s.
    sample_s: float
    #: Control period ``per_control * T``, s.
    control_s: float
    #: Samples per control period.
    per_control: int
    #: RK4 step, s.
    step_s: float
    #: RK4 steps per sample; 0: one step per several samples, the others from dense output.
    substeps: int
    #: Motion-capture latency, samples.
    latency_measurement: int
    #: Time from computing a command to its taking effect, samples.
    latency_command: int
    #: The control periods flown: ``k_start <= k < k_end`` (run-in below 0).
    k_start: int
    k_end: int
    #: Index of the first simulated sample (``per_control * k_start``).
    first_sample: int
    #: Number of simulated samples (run-in included).
    n_samples: int


@dataclass(frozen=True, eq=False)
class _Flight:
    """What flies: the resolved scenario, the rig, its nominal circle and the plant's config."""

    scenario: Scenario
    params: RigParameters
    nom: Nominal
    plant: PlantConfig


def _flight_grid(cfg: SimConfig, plant: PlantConfig) -> _Grid:
    """The :class:`_Grid` of a configuration (its timing settings checked) on ``plant``."""
    k_start, k_end = _control_range(cfg)  # control periods: run-in < 0 <= logged
    hz = cfg.integration_hz
    if hz is None:
        hz = next((f for f in _AUTO_HZ if 1.0 / f <= 0.5 * plant.rate_time_constant_s),
                  _AUTO_HZ[-1])
    if (isinstance(hz, bool) or not isinstance(hz, numbers.Integral)
            or (hz not in (CONTROL_HZ, SAMPLE_HZ // 2) and (hz <= 0 or hz % SAMPLE_HZ))):
        raise SimulationError(f"integration_hz must be {CONTROL_HZ}, {SAMPLE_HZ // 2} or a "
                              f"multiple of {SAMPLE_HZ}, got {hz!r}")
    hz = int(hz)
    tau = plant.rate_time_constant_s
    if 1.0 / hz > 2.0 * tau:
        raise SimulationError(
            f"integration_hz {hz} is too low for the {tau * 1e3:g} ms rate lag (RK4 would go "
            f"unstable); use at least {math.ceil(0.5 / tau)} Hz")

    T = 1.0 / SAMPLE_HZ
    Tc = 1.0 / CONTROL_HZ
    m = _PER_CONTROL
    d_meas = _multiple(cfg.latency_measurement_s, T, "latency_measurement_s")
    d_cmd = m * _multiple(cfg.latency_command_s, Tc, "latency_command_s")
    if d_cmd == 0:
        raise SimulationError("latency_command_s must be at least one control period (20 ms)")
    return _Grid(sample_s=T, control_s=Tc, per_control=m, step_s=1.0 / hz,
                 substeps=hz // SAMPLE_HZ, latency_measurement=d_meas, latency_command=d_cmd,
                 k_start=k_start, k_end=k_end, first_sample=m * k_start,
                 n_samples=m * (k_end - k_start) + 1)


def simulate(config: SimConfig | None = None, *,
             progress: Callable[[int], None] | None = None) -> SimResult:
    """Fly the configured flight.

    Parameters
    ----------
    config : SimConfig, optional
        Default: 8 circles of the ``paper`` scenario without corrections.
    progress : callable, optional
        Called with the number of control periods just completed (for progress bars); they add
        up to :func:`control_periods` of the configuration.

    Returns
    -------
    SimResult

    Raises
    ------
    CrashError
        The pendulum tilted past its cup limit ("pendulum fell at t=3.21 s (52 deg)"), or the
        vehicle diverged from the circle.
    ScenarioError, MismatchError, SimulationError
        Bad scenario, corrections that do not fit the circle, bad timing settings.
    """
    cfg = config or SimConfig()
    scenario = load_scenario(cfg.scenario)
    params = cfg.params
    nom = nominal(params)
    model = _resolve_model(cfg, params)
    schedule = CorrectionSchedule.of(cfg.corrections)
    schedule.check(params.omega)
    plant = plant_config(params, scenario)
    grid = _flight_grid(cfg, plant)
    T, m = grid.sample_s, grid.per_control
    k_start, k_end, i0 = grid.k_start, grid.k_end, grid.first_sample
    n_log = m * k_end + 1                                              # logged samples

    step, _ = make_stepper(plant)
    design = _predictor_design(np.asarray(model.A), np.asarray(model.B), sample_s=T,
                               samples_per_update=m,
                               latency_samples=grid.latency_measurement + grid.latency_command)
    ctrl = Controller(np.asarray(model.K), nom.x_bar, nom.v_bar, design, schedule, params.omega,
                      grid.control_s)
    draws = draw_noise(cfg.seed, grid.n_samples, grid.n_samples // 2 + 1, 2 * T, scenario.noise,
                       scenario.turbulence)

    trace = _fly(_Flight(scenario, params, nom, plant), step, ctrl, draws, grid, progress)

    # ---- assemble the result (logged part only: t >= 0) ----
    lo = -i0
    t_s = np.arange(n_log) * T
    theta = params.omega * t_s
    state = np.array(trace["state"][lo:lo + n_log])
    kc = k_end  # control steps with t_k in [0, t_end)
    kl = -k_start
    t_pub = np.arange(kc) * grid.control_s
    t_ctl = t_pub + grid.latency_command * T
    est = np.array(trace["estimate"][kl:kl + kc]) + np.asarray(nom.x_bar)[None, :]
    arrays: dict[str, np.ndarray] = {
        "t_s": t_s,
        "theta": theta,
        "state": state,
        "error": rotating_error(state, theta, params, nom),
        "reference": np.column_stack(reference_position(theta, params)),
        "pose_measured": np.array(trace["pose"][lo:lo + n_log]),
        "pendulum_measured": np.array(trace["pendulum"][lo:lo + n_log]),
        "t_control_s": t_ctl,
        "t_publish_s": t_pub,
        "theta_control": params.omega * t_ctl,
        "command": np.array(trace["command"][kl:kl + kc]),
        "correction": np.array(trace["correction"][kl:kl + kc]),
        "iteration": np.array(trace["iteration"][kl:kl + kc], dtype=np.int64),
        "estimate": est,
    }
    for arr in arrays.values():
        arr.setflags(write=False)
    return SimResult(config=cfg, scenario=scenario, params=params, nominal=nom, model=model,
                     plant=plant, **arrays)


def _fly(flight: _Flight, step: Callable[..., Any], ctrl: Controller, draws: NoiseDraws,
         grid: _Grid, progress: Callable[[int], None] | None) -> dict[str, list]:
    """The time loop. Returns per-sample and per-control-step lists (run-in included)."""
    scenario, params, nom, plant = flight.scenario, flight.params, flight.nom, flight.plant
    h, n_sub, T, m = grid.step_s, grid.substeps, grid.sample_s, grid.per_control
    d_meas, d_cmd = grid.latency_measurement, grid.latency_command
    k_start, k_end = grid.k_start, grid.k_end
    i0, n_sim = grid.first_sample, grid.n_samples
    W = params.omega
    per_step = max(1, round(h / T))  # samples per RK4 step (1, 2 or 4)
    fractions = tuple(j / per_step for j in range(1, per_step))
    cx, cy = params.center_xy_m
    z0 = params.height_m
    R = params.radius_m
    d_total = d_meas + d_cmd
    ny = len(MEASURED_INDEX)
    mu_bar, p_bar = nom.mu_bar, nom.p_bar  # the other measured states are nominally 0 (or R)
    v_bar = tuple(float(v) for v in nom.v_bar)

    # Buffers indexed by sample number i, stored at i - base (room for the pre-start history).
    base = i0 - d_total - 2 * m
    size = n_sim + (i0 - base) + d_total + 2 * m
    Y: list[tuple[float, ...]] = [(0.0,) * ny] * size  # measurement deviations y~ at sample i
    U = np.zeros((size, 4))                  # input deviations over [t_i, t_{i+1})
    u_abs: list[tuple[float, ...]] = [v_bar] * size

    vb0, vb1, vb2, vb3 = v_bar

    def hold(k: int, v: tuple[float, ...]) -> None:
        """Command of control step k, held over its interval."""
        first = m * k + d_cmd - base
        U[first:first + m] = (v[0] - vb0, v[1] - vb1, v[2] - vb2, v[3] - vb3)
        u_abs[first:first + m] = (v,) * m

    # Commands sent before the start: feed-forward only (the flight was nominal until then).
    for k in range(k_start - 3, k_start):
        v, _, _ = ctrl.feedforward((m * k + d_cmd) * T)
        hold(k, v)

    # Motion capture: frame error and noise.
    mocap = scenario.mocap
    tilted = any(mocap.tilt_rad)
    Rt = mocap.rotation()
    ox, oy, oz = mocap.offset_m
    noise = np.hstack((draws.position, draws.attitude, draws.pendulum)).tolist()
    gust = draws.gust.tolist()
    L_plant = plant.pendulum_length_m
    L2_plant = L_plant * L_plant
    lim2 = (L_plant * math.sin(math.radians(PENDULUM_LIMIT_DEG))) ** 2
    div2 = DIVERGED_M * DIVERGED_M
    cos, sin, sqrt, atan2, asin = math.cos, math.sin, math.sqrt, math.atan2, math.asin

    states: list[list[float]] = []
    poses: list[tuple[float, ...]] = []
    pends: list[tuple[float, float, float]] = []

    def sample(i: int, X: list[float]) -> None:
        """Record the truth and the motion-capture sample at sample i (run index i - i0)."""
        t = i * T
        th = W * t
        ct, st = cos(th), sin(th)
        (x, y, z, _, _, _, al, be, ga, _, _, _, r, s, _, _) = X
        # crash checks
        rr = r * r + s * s
        if rr > lim2:
            raise CrashError(f"pendulum fell at t={t:.2f} s "
                             f"({pendulum_tilt_deg(r, s, L_plant):.0f} deg)")
        ex, ey, ez = x - cx - R * ct, y - cy - R * st, z - z0
        dist2 = ex * ex + ey * ey + ez * ez
        if not dist2 <= div2:  # also catches NaN
            raise CrashError(f"vehicle diverged at t={t:.2f} s "
                             f"({sqrt(dist2):.1f} m from the reference)")
        zeta = sqrt(L2_plant - rr)
        (n0, n1, n2, n3, n4, n5, n6, n7, n8) = noise[i - i0]
        # attitude noise on the Euler angles, then the frame tilt: R_meas = Rt R_OV(noisy)
        alm, bem, gam = al + n3, be + n4, ga + n5
        ca, sa, cb, sb, cg, sg = cos(alm), sin(alm), cos(bem), sin(bem), cos(gam), sin(gam)
        sbcg = sb * cg
        nx, nyy, nz = ca * sbcg + sa * sg, sa * sbcg - ca * sg, cb * cg   # R e_z
        if tilted:
            (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = Rt
            xm = a00 * x + a01 * y + a02 * z + ox + n0
            ym = a10 * x + a11 * y + a12 * z + oy + n1
            zm = a20 * x + a21 * y + a22 * z + oz + n2
            rm = a00 * r + a01 * s + a02 * zeta + n6
            sm = a10 * r + a11 * s + a12 * zeta + n7
            zetam = a20 * r + a21 * s + a22 * zeta + n8
            c00, c10, c20 = ca * cb, sa * cb, -sb                           # R e_x
            c21 = cb * sg                                                   # (R e_y)_z
            c01, c11 = ca * sb * sg - sa * cg, sa * sb * sg + ca * cg
            m00 = a00 * c00 + a01 * c10 + a02 * c20
            m10 = a10 * c00 + a11 * c10 + a12 * c20
            m20 = a20 * c00 + a21 * c10 + a22 * c20
            m21 = a20 * c01 + a21 * c11 + a22 * c21
            nx, nyy, nz = (a00 * nx + a01 * nyy + a02 * nz, a10 * nx + a11 * nyy + a12 * nz,
                           a20 * nx + a21 * nyy + a22 * nz)
            alm = atan2(m10, m00)
            bem = -asin(max(-1.0, min(1.0, m20)))
            gam = atan2(m21, nz)
        else:
            xm, ym, zm = x + ox + n0, y + oy + n1, z + oz + n2
            rm, sm, zetam = r + n6, s + n7, zeta + n8
        states.append(X)
        poses.append((xm, ym, zm, alm, bem, gam))
        pends.append((rm, sm, zetam))
        # rotating-frame measurement deviation, as the flight computer computes it
        # (estimator.measured_rotating, inlined; minus the nominal u = R, mu = mu_bar, p = p_bar)
        ddx, ddy = xm - cx, ym - cy
        lx = ct * nx + st * nyy
        ly = ct * nyy - st * nx
        Y[i - base] = (ct * ddx + st * ddy - R, ct * ddy - st * ddx, zm - z0, alm,
                       atan2(lx, nz) - mu_bar, atan2(-ly, sqrt(lx * lx + nz * nz)),
                       ct * rm + st * sm - p_bar, ct * sm - st * rm)

    X = nominal_plant_state(params, W * i0 * T).tolist()
    commands: list[tuple[float, ...]] = []
    corrections: list[tuple[float, ...]] = []
    iterations: list[int] = []
    estimates: list[np.ndarray] = []
    report_every = 25
    done = 0
    for k in range(k_start, k_end):
        # --- controller at t_k: newest sample is m k - d_meas ---
        newest = m * k - d_meas - base
        v, x_est, vh, it = ctrl.command(
            (m * k + d_cmd) * T,
            U[newest - m:newest], Y[newest - m + 1:newest + 1],
            U[newest:newest + d_meas + d_cmd])
        hold(k, v)
        commands.append(v)
        corrections.append(vh)
        iterations.append(it)
        estimates.append(x_est)
        # --- plant over [t_k, t_{k+1}) ---
        i = m * k
        try:
            if n_sub == 0:  # one RK4 step per `per_step` samples, the others from dense output
                for i in range(m * k, m * k + m, per_step):
                    sample(i, X)
                    X, inner = step(X, i * T, h, u_abs[i - base], gust[(i - i0) >> 1],
                                    fractions)
                    for j, Xj in enumerate(inner, 1):
                        sample(i + j, Xj)
            else:
                for i in range(m * k, m * k + m):
                    sample(i, X)
                    vi = u_abs[i - base]
                    gi = gust[(i - i0) >> 1]
                    for sub in range(n_sub):
                        X = step(X, i * T + sub * h, h, vi, gi)
        except CrashError as exc:
            msg = str(exc)
            if msg.startswith("pendulum lies flat"):
                msg = f"pendulum fell at t={i * T:.2f} s (90 deg)"
            raise CrashError(msg) from None
        done += 1
        if progress is not None and done % report_every == 0:
            progress(report_every)
    sample(m * k_end, X)
    if progress is not None and done % report_every:
        progress(done % report_every)
    return {"state": states, "pose": poses, "pendulum": pends, "command": commands,
            "correction": corrections, "iteration": iterations, "estimate": estimates}

