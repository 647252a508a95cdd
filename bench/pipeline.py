"""Per-frame cost of the pure core for one mocap frame, and filterpy's Kalman filter beside it.

What one frame costs in the daemon (runtime/flight.py): the estimator fuses the pose
(``CoastingEstimator.measurement``), the supervisor runs the navigator, the
``PositionController`` and the ``PotentialField``, and the AR.Drone link maps the velocity
demand to tilts (``velocity_to_tilt``). This script times those pieces alone and together over
a seeded, noisy 120 Hz measurement sequence: a drone flying a 1 m circle (the default 2400
frames are one lap) with a turning yaw that crosses +-pi, capture-time jitter and dropped
frames, so ``dt`` varies. It does so with 0, 5 and 50 obstacle boxes: 40 % of them on a ring
just outside the path, each inside the influence distance for the same share of the lap, the
rest far away, so both the cheap and the full per-obstacle paths run. The circle's poses never
follow the commands, which holds the velocity loop at a full tilt much of the lap: the watchdog
envelope's worst case. So ``Supervisor.step`` is also timed on a flight's own poses
(:func:`flown_poses`: the simulator's AR.Drone model flown by the supervisor, envelope on),
and as an AR.Drone flight runs it (:func:`run_ardrone_flight`): the estimator every 120 Hz
frame, the supervisor with the envelope at the link's 30 Hz cycle (every 4th frame), on the
poses of a flight flown that way (``flown_poses(..., every=4)``), reported per mocap frame.

The same filter step is done by ``filterpy.kalman.KalmanFilter`` (predict + update with the same
F, Q, H, R and the same yaw unwrapping), once with F and Q rebuilt for each measured ``dt`` (what
the model needs) and once with a fixed ``dt`` (filterpy's best case), and reported as a ratio
filterpy / ours. The two filters are checked to agree before anything is timed.

Method: ``time.perf_counter_ns`` around a loop over all frames, divided by the frame count;
the garbage collector is off while timing (as ``timeit`` does; ``--gc`` leaves it on); each
repeat runs every component once, interleaved, on fresh objects built outside the timed region;
the first ``--warmup`` repeats are discarded; the median and the minimum over repeats are
reported in microseconds per frame. The numbers include the Python loop ("loop overhead").

Linearity is judged on the potential field, the only code whose work depends on the obstacle
count: a least-squares line through (count, median) and its R^2 (see :func:`linear_fit`).
The targets of the issue are printed as met / not met, never asserted.

Run from the repository root::

    python bench/pipeline.py [--frames N] [--repeat R] [--warmup W] [--json PATH]
    python bench/pipeline.py --baseline 17af075 [--frames N] [--repeat R] [--stat min]

``--baseline COMMIT`` times "core via Supervisor.step" (with and without the watchdog
envelope where the tree has one) in COMMIT's tree and in this one, side by side in one run
(bench/pipeline_baseline.py), and prints the ratios.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from mocapnav.config import Config
from mocapnav.core.avoidance import PotentialField, clearance_m
from mocapnav.core.estimator import (
    CoastingEstimator,
    EstimatorParams,
    kf_step_matrix,
    transition_matrices,
)
from mocapnav.core.frames import world_to_body_xy, wrap_to_pi
from mocapnav.core.navigator import Navigator, Tolerance, Waypoint
from mocapnav.core.pid import PositionController
from mocapnav.core.envelope import WatchdogEnvelope, for_link
from mocapnav.core.geofence import Geofence
from mocapnav.core.preflight import PreflightParams
from mocapnav.core.preflight_checks import PreflightChecks
from mocapnav.core.response import for_link as response_for
from mocapnav.core.supervisor import Phase, Supervisor, Timeouts, fenced_fly
from mocapnav.core.tilt import velocity_to_tilt
from mocapnav.core.types import (
    DroneMode,
    Estimate,
    LinkAction,
    LinkCommand,
    Obstacle,
    Setpoint,
)

RATE_HZ = 120.0             # Motive's default rate, the thesis's setup
PATH_RADIUS_M = 1.0
PATH_PERIOD_S = 20.0        # 0.31 m/s along the circle, the AR.Drone's usual indoor pace
YAW_RATE_RADPS = 0.6        # crosses +-pi every ~10 s, so the unwrapping runs
ALTITUDE_M = 1.0
SIGMA_P_M = 0.0005          # Motive's sub-millimetre residuals
SIGMA_YAW_RAD = 0.002
JITTER_S = 0.0002           # capture-time jitter seen through the network stack
DROP_FRACTION = 0.02        # occluded / lost frames: dt doubles now and then
NEAR_FRACTION = 0.4         # share of the obstacles close to the path (the same for every n)
CYCLE_FRAMES = 4            # 120 Hz mocap frames per 30 Hz AR.Drone send cycle

# Targets from the issue (printed, not asserted).
TARGET_FILTER_US = 3.0
TARGET_CORE_5_US = 30.0
LINEAR_MIN_R2 = 0.999       # "linear in the obstacle count" (see linear_fit)


# -- the scenario ---------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Scenario:
    """A measurement sequence and everything derived from it that the components consume."""

    t_s: list[float]
    z: list[tuple[float, float, float, float]]       # (x, y, z, yaw), world, m and rad
    z_arr: np.ndarray                                 # the same, (N, 4), for filterpy
    setpoints: list[Setpoint]
    obstacles: dict[int, list[Obstacle]]


def measurements(n_frames: int, rng: np.random.Generator) -> tuple[list[float], np.ndarray]:
    """Capture times (s) and noisy poses (N, 4) of the drone flying the circle."""
    k = np.arange(int(n_frames * (1.0 + 2.0 * DROP_FRACTION)) + 10)
    keep = rng.random(k.size) >= DROP_FRACTION
    keep[0] = True
    t = k[keep][:n_frames] / RATE_HZ
    t = t + rng.normal(0.0, JITTER_S, t.size)
    t = np.maximum.accumulate(t)            # capture times never go backwards
    phase = 2.0 * math.pi * t / PATH_PERIOD_S
    z = np.empty((t.size, 4))
    z[:, 0] = PATH_RADIUS_M * np.cos(phase)
    z[:, 1] = PATH_RADIUS_M * np.sin(phase)
    z[:, 2] = ALTITUDE_M + 0.05 * np.sin(3.0 * phase)
    z[:, :3] += rng.normal(0.0, SIGMA_P_M, (t.size, 3))
    yaw = 2.5 + YAW_RATE_RADPS * t + rng.normal(0.0, SIGMA_YAW_RAD, t.size)
    z[:, 3] = [wrap_to_pi(float(a)) for a in yaw]
    return [float(v) for v in t], z


def obstacles(n: int, rng: np.random.Generator, hull_m: float, influence_m: float
              ) -> list[Obstacle]:
    """``n`` boxes, 0.2-0.6 m a side: ``round(NEAR_FRACTION n)`` evenly spaced on a ring just
    outside the path with a clearance to it of about 0.05-0.6 m (< influence: each is active for
    the same share of a lap), the others scattered 2.5-4 m beyond the influence distance."""
    n_near = round(NEAR_FRACTION * n)
    out = []
    for i in range(n):
        sx, sy = rng.uniform(0.2, 0.6, 2)
        half_m = 0.5 * max(sx, sy)
        if i < n_near:
            ang = 2.0 * math.pi * i / n_near + rng.uniform(-0.1, 0.1)
            r = PATH_RADIUS_M + hull_m + half_m + rng.uniform(0.05, 0.6)
        else:
            ang = rng.uniform(-math.pi, math.pi)
            r = PATH_RADIUS_M + hull_m + half_m + influence_m + rng.uniform(2.5, 4.0)
        r, ang = float(r), float(ang)  # numpy scalars would slow the core's float math ~2x
        out.append(Obstacle(f"box{i}", (r * math.cos(ang), r * math.sin(ang)),
                            (float(sx), float(sy)), float(rng.uniform(-math.pi, math.pi))))
    return out


def crowd_obstacles() -> list[Obstacle]:
    """Five 0.4 m boxes 0.75 m from the centre, between the path and the square of corner
    setpoints, so the straight line to the next corner is blocked and the field plans a route
    at every re-plan; two of them walk (0.3 m/s, tangential), so the closest-approach terms
    run too. The cost of issue 18's field where it does the most (the drone's poses are the
    circle's: a timing scenario, not a flight)."""
    out = []
    for i in range(5):
        a = 2.0 * math.pi * i / 5 + 0.3
        c = (0.75 * math.cos(a), 0.75 * math.sin(a))
        v = (-0.3 * math.sin(a), 0.3 * math.cos(a)) if i < 2 else (0.0, 0.0)
        out.append(Obstacle(f"crowd{i}", c, (0.4, 0.4), 0.0, v))
    return out


def corner_setpoint(x: float, y: float) -> Setpoint:
    """The next corner of the square inscribed in the circle: the goal is constant for a
    quarter lap, as a waypoint would be."""
    q = math.floor(math.atan2(y, x) / (0.5 * math.pi)) + 1
    a = 0.5 * math.pi * q
    return Setpoint((PATH_RADIUS_M * math.cos(a), PATH_RADIUS_M * math.sin(a), ALTITUDE_M), 0.0)


def make_scenario(n_frames: int, counts: Sequence[int], seed: int, cfg: Config) -> Scenario:
    rng = np.random.default_rng(seed)
    t, z_arr = measurements(n_frames, rng)
    z = [(float(a), float(b), float(c), float(d)) for a, b, c, d in z_arr]
    sps = [corner_setpoint(p[0], p[1]) for p in z]
    av = cfg.avoidance
    obs = {n: obstacles(n, np.random.default_rng([seed, n]), av.hull_radius_m, av.influence_m)
           for n in counts}
    return Scenario(t, z, z_arr, sps, obs)


def with_numpy_scalars(sc: Scenario) -> Scenario:
    """The same poses as ``numpy.float64`` scalars, which is what indexing a numpy noise array
    gives (the built-in simulator's poses are such scalars)."""
    z = [tuple(np.float64(v) for v in p) for p in sc.z]
    return Scenario(sc.t_s, z, sc.z_arr, sc.setpoints, sc.obstacles)  # type: ignore[arg-type]


def flown_poses(sc: Scenario, cfg: Config, obs: list[Obstacle], every: int = 1
                ) -> list[tuple[float, float, float, float]]:
    """The poses of a flight at the scenario's capture times: the simulator's AR.Drone model
    (sim/model/ardrone.py: its optical-flow hover noise, no wind) flown from the circle's first
    pose by :func:`supervisor_in_mission` with the envelope (each frame's command sent as its
    PCMD, the hover for anything but FLY), measured with the circle's pose noise. The bench's
    circle turns its yaw and never follows the commands, so the velocity loop holds a full
    tilt much of the lap, the envelope's worst case (its path reaches 3 m); here the drone
    follows them, as in the daemon. A timing input, not a flight judged. ``every``: the
    supervisor steps (and a PCMD goes out) on every ``every``-th frame only, as an AR.Drone
    flight at the link's 30 Hz cycle does with ``CYCLE_FRAMES``."""
    from mocapnav.sim.model.ardrone import ArdroneVehicle
    from mocapnav.core.tilt import ardrone_inputs

    rng = np.random.default_rng([20261224, len(obs)])
    x0, y0, z0, yaw0 = sc.z[0]
    drone = ArdroneVehicle(cfg.sim.vehicle, np.random.default_rng(len(obs)), (x0, y0, z0), yaw0)
    drone.mode = DroneMode.FLYING
    drone.t_s = sc.t_s[0]
    est = _estimator_after_first(sc, cfg.estimator.params())
    sup = supervisor_in_mission(sc, cfg, est, obs, with_envelope=True)
    tp = cfg.velocity_loop
    poses = [sc.z[0]]
    k = 0
    for t in sc.t_s[1:]:
        drone.step_to(t)
        n = rng.normal(0.0, 1.0, 4)
        z = (drone.x_w_m + SIGMA_P_M * float(n[0]), drone.y_w_m + SIGMA_P_M * float(n[1]),
             drone.z_w_m + SIGMA_P_M * float(n[2]),
             wrap_to_pi(drone.yaw_w_rad + SIGMA_YAW_RAD * float(n[3])))
        poses.append(z)
        e = est.measurement(t, z)
        k += 1
        if k == every:
            k = 0
            lc = sup.step(t, e, DroneMode.FLYING, obs).command
            drone.receive_pcmd(t, ardrone_inputs(lc, tp).tilt)
    return poses


def with_poses(sc: Scenario, poses: Sequence[tuple[float, float, float, float]]) -> Scenario:
    """``sc`` with other poses at the same capture times (setpoints from them)."""
    return Scenario(sc.t_s, list(poses), np.asarray(poses, dtype=float),
                    [corner_setpoint(p[0], p[1]) for p in poses], sc.obstacles)


def active_per_frame(sc: Scenario, obs: Sequence[Obstacle], cfg: Config) -> float:
    """Mean number of obstacles inside the influence distance over the sequence."""
    av = cfg.avoidance
    n = sum(1 for p in sc.z for ob in obs
            if clearance_m(p[0], p[1], ob, av.hull_radius_m) < av.influence_m)
    return n / len(sc.z)


# -- the components -------------------------------------------------------------------------
# Each returns (elapsed ns, frames timed). Objects are built before the clock starts.

Timed = tuple[int, int]


def _estimator_after_first(sc: Scenario, params: EstimatorParams) -> CoastingEstimator:
    est = CoastingEstimator(params)
    est.measurement(sc.t_s[0], sc.z[0])
    return est


def run_loop_overhead(sc: Scenario) -> Timed:
    ts, zs = sc.t_s[1:], sc.z[1:]
    t0 = time.perf_counter_ns()
    for _t, _z in zip(ts, zs):
        pass
    return time.perf_counter_ns() - t0, len(ts)


def run_kf_step(sc: Scenario, params: EstimatorParams) -> Timed:
    kf = _estimator_after_first(sc, params).kf
    step = kf.step
    ts, zs = sc.t_s[1:], sc.z[1:]
    t0 = time.perf_counter_ns()
    for t, z in zip(ts, zs):
        step(t, z)
    return time.perf_counter_ns() - t0, len(ts)


def run_estimator(sc: Scenario, params: EstimatorParams) -> Timed:
    meas = _estimator_after_first(sc, params).measurement
    ts, zs = sc.t_s[1:], sc.z[1:]
    t0 = time.perf_counter_ns()
    for t, z in zip(ts, zs):
        meas(t, z)
    return time.perf_counter_ns() - t0, len(ts)


def run_ekf(sc: Scenario, params: EstimatorParams) -> Timed:
    """``estimator.kind: ekf`` per frame: EkfEstimator.measurement (predict driven by an
    attitude, fuse the pose, gate, build the Estimate)."""
    from mocapnav.core.ekf import EkfEstimator
    from mocapnav.core.ekf_params import EkfParams
    from mocapnav.core.types import VehicleSample

    est = EkfEstimator(params, EkfParams(attitude_timeout_s=60.0))   # one attitude, held
    est.vehicle_sample(VehicleSample(sc.t_s[0], (0.02, -0.03, 0.0)))
    est.measurement(sc.t_s[0], sc.z[0])
    meas = est.measurement
    ts, zs = sc.t_s[1:], sc.z[1:]
    t0 = time.perf_counter_ns()
    for t, z in zip(ts, zs):
        meas(t, z)
    return time.perf_counter_ns() - t0, len(ts)


def run_latency(sc: Scenario, cfg: Config, params: EstimatorParams) -> Timed:
    """``latency.enabled`` per control step: LatencyCompensator.predict of the frame's
    estimate to the next command's effect (about 0.1 s ahead) and .sent of a FLY command, on a
    30 Hz send cycle."""
    from mocapnav.core.latency import LatencyCompensator
    from mocapnav.core.types import LinkAction, LinkCommand, VelocityCommand

    comp = LatencyCompensator(cfg.latency, cfg.velocity_loop)
    est = _estimator_after_first(sc, params)
    ests = [est.measurement(t, z) for t, z in zip(sc.t_s[1:], sc.z[1:])]
    cmd = LinkCommand(LinkAction.FLY, VelocityCommand((0.2, -0.1, 0.05), 0.0), (0.1, 0.0, 0.0))
    period = 1.0 / cfg.link.ardrone.command_rate_hz
    sends = [math.ceil(e.t_s / period) * period for e in ests]
    for e, send in zip(ests[:30], sends[:30]):      # a history before the timing
        comp.sent(cmd, send - 1.0)
    predict, sent, act = comp.predict, comp.sent, comp.act_time_s
    t0 = time.perf_counter_ns()
    for e, send in zip(ests, sends):
        predict(e, act(send))
        sent(cmd, send)
    return time.perf_counter_ns() - t0, len(ests)


def run_matrix_form(sc: Scenario, params: EstimatorParams) -> Timed:
    kf = _estimator_after_first(sc, params).kf
    x, P = kf.x, kf.P
    a, s = params.accel_noise_per_axis, params.meas_sigma_per_axis
    t_prev = sc.t_s[0]
    ts, zs = sc.t_s[1:], sc.z_arr[1:]
    t0 = time.perf_counter_ns()
    for t, z in zip(ts, zs):
        x, P = kf_step_matrix(x, P, z, t - t_prev, a, s)
        t_prev = t
    return time.perf_counter_ns() - t0, len(ts)


def _filterpy(sc: Scenario, params: EstimatorParams):  # -> filterpy KalmanFilter
    from filterpy.kalman import KalmanFilter

    ours = _estimator_after_first(sc, params).kf
    kf = KalmanFilter(dim_x=8, dim_z=4)
    kf.x = ours.x.reshape(8, 1)
    kf.P = ours.P
    kf.H = np.hstack([np.eye(4), np.zeros((4, 4))])
    kf.R = np.diag(np.square(params.meas_sigma_per_axis))
    return kf


def run_filterpy(sc: Scenario, params: EstimatorParams, fixed_dt: bool,
                 trace: list[np.ndarray] | None = None) -> Timed:
    """filterpy predict + update. The yaw measurement is unwrapped to within pi of the
    prediction and the fused yaw wrapped, as ours does, so both compute the same thing."""
    kf = _filterpy(sc, params)
    accel = params.accel_noise_per_axis
    if fixed_dt:
        kf.F, kf.Q = transition_matrices(1.0 / RATE_HZ, accel)
    predict, update = kf.predict, kf.update
    t_prev = sc.t_s[0]
    ts, zs = sc.t_s[1:], sc.z_arr[1:]
    t0 = time.perf_counter_ns()
    for t, z in zip(ts, zs):
        if fixed_dt:
            predict()
        else:
            F, Q = transition_matrices(t - t_prev, accel)
            t_prev = t
            predict(F=F, Q=Q)
        x = kf.x
        z = z.copy()
        z[3] = x[3, 0] + wrap_to_pi(z[3] - x[3, 0])
        update(z)
        kf.x[3, 0] = wrap_to_pi(kf.x[3, 0])
        if trace is not None:
            trace.append(kf.x[:, 0].copy())
    return time.perf_counter_ns() - t0, len(ts)


@dataclass(frozen=True, slots=True)
class Inputs:
    """What each downstream component received in a reference run of the pipeline."""

    estimates: list
    commands: list
    avoided: list
    v_b_est: list


def reference_inputs(sc: Scenario, cfg: Config, obs: Sequence[Obstacle]) -> Inputs:
    est = _estimator_after_first(sc, cfg.estimator.params())
    ctrl, field = controller(cfg), PotentialField(cfg.avoidance)
    ests, cmds, avs, vbs = [], [], [], []
    for t, z, sp in zip(sc.t_s[1:], sc.z[1:], sc.setpoints[1:]):
        e = est.measurement(t, z)
        c = ctrl.update(sp, e)
        a = field.update(t, e.p_w_m, e.yaw_w_rad, sp.p_w_m, c, obs)
        vbx, vby = world_to_body_xy(e.v_w_mps[0], e.v_w_mps[1], e.yaw_w_rad)
        ests.append(e)
        cmds.append(c)
        avs.append(a.command)
        vbs.append((vbx, vby, e.v_w_mps[2]))
    return Inputs(ests, cmds, avs, vbs)


def controller(cfg: Config) -> PositionController:
    g = cfg.controller
    return PositionController(g.x.gains(), g.y.gains(), g.z.gains(), g.yaw.gains())


def run_controller(sc: Scenario, cfg: Config, inp: Inputs) -> Timed:
    upd = controller(cfg).update
    sps, ests = sc.setpoints[1:], inp.estimates
    t0 = time.perf_counter_ns()
    for sp, e in zip(sps, ests):
        upd(sp, e)
    return time.perf_counter_ns() - t0, len(ests)


def run_field(sc: Scenario, cfg: Config, inp: Inputs, obs: list[Obstacle]) -> Timed:
    upd = PotentialField(cfg.avoidance).update
    sps, ests, cmds = sc.setpoints[1:], inp.estimates, inp.commands
    t0 = time.perf_counter_ns()
    for sp, e, c in zip(sps, ests, cmds):
        upd(e.t_s, e.p_w_m, e.yaw_w_rad, sp.p_w_m, c, obs)
    return time.perf_counter_ns() - t0, len(ests)


def run_tilt(cfg: Config, inp: Inputs) -> Timed:
    tp = cfg.velocity_loop
    cmds, vbs = inp.avoided, inp.v_b_est
    t0 = time.perf_counter_ns()
    for c, vb in zip(cmds, vbs):
        velocity_to_tilt(c, vb, tp)
    return time.perf_counter_ns() - t0, len(cmds)


def run_core(sc: Scenario, cfg: Config, obs: list[Obstacle]) -> Timed:
    """Estimator + controller + field + body velocity + tilt, as the data flows per frame."""
    meas = _estimator_after_first(sc, cfg.estimator.params()).measurement
    cu = controller(cfg).update
    fu = PotentialField(cfg.avoidance).update
    tp = cfg.velocity_loop
    ts, zs, sps = sc.t_s[1:], sc.z[1:], sc.setpoints[1:]
    t0 = time.perf_counter_ns()
    for t, z, sp in zip(ts, zs, sps):
        e = meas(t, z)
        c = cu(sp, e)
        a = fu(t, e.p_w_m, e.yaw_w_rad, sp.p_w_m, c, obs)
        vbx, vby = world_to_body_xy(e.v_w_mps[0], e.v_w_mps[1], e.yaw_w_rad)
        velocity_to_tilt(a.command, (vbx, vby, e.v_w_mps[2]), tp)
    return time.perf_counter_ns() - t0, len(ts)


def envelope(cfg: Config) -> WatchdogEnvelope:
    """The AR.Drone flight's watchdog envelope, as runtime/flight.py builds it."""
    env = for_link("ardrone", None, cfg.velocity_loop, cfg.sim.vehicle,
                   cfg.avoidance.hull_radius_m, Geofence(cfg.geofence))
    assert env is not None
    return env


def run_envelope(cfg: Config, inp: Inputs, obs: list[Obstacle]) -> Timed:
    """``WatchdogEnvelope.bound`` on each frame's final FLY command."""
    bound = envelope(cfg).bound
    lcs = [LinkCommand(LinkAction.FLY, c, vb, e.yaw_w_rad)
           for c, vb, e in zip(inp.avoided, inp.v_b_est, inp.estimates)]
    ests = inp.estimates
    t0 = time.perf_counter_ns()
    for e, lc in zip(ests, lcs):
        bound(e, lc, obs)
    return time.perf_counter_ns() - t0, len(lcs)


def supervisor_in_mission(sc: Scenario, cfg: Config, est: CoastingEstimator,
                          obs: list[Obstacle], with_envelope: bool = False) -> Supervisor:
    """A supervisor past takeoff, flying the square's corners (repeated so it never ends),
    with the AR.Drone's watchdog envelope or without."""
    r = PATH_RADIUS_M
    corners = [(r, 0.0), (0.0, r), (-r, 0.0), (0.0, -r)]
    wps = [Waypoint((x, y, ALTITUDE_M)) for _ in range(1000) for x, y in corners]
    nav = Navigator(wps, Tolerance(cfg.navigator.position_tolerance_m, cfg.yaw_tolerance_rad))
    sup = Supervisor(nav, controller(cfg), PotentialField(cfg.avoidance),
                     Timeouts(mission_s=1e9), "hover",
                     envelope=envelope(cfg) if with_envelope else None)
    e = est.kf.estimate()
    t = sc.t_s[0]
    sup.step(t, e, DroneMode.HOVERING, obs)   # WAIT_POSE -> TAKEOFF
    sup.step(t, e, DroneMode.HOVERING, obs)   # TAKEOFF -> MISSION
    assert sup.phase is Phase.MISSION, sup.phase
    return sup


def run_supervisor_core(sc: Scenario, cfg: Config, obs: list[Obstacle],
                        check: bool = False, with_envelope: bool = False) -> Timed:
    """Estimator + ``Supervisor.step`` (navigator, controller, field; the envelope) + tilt."""
    est = _estimator_after_first(sc, cfg.estimator.params())
    sup = supervisor_in_mission(sc, cfg, est, obs, with_envelope)
    meas, step, tp, mode = est.measurement, sup.step, cfg.velocity_loop, DroneMode.FLYING
    ts, zs = sc.t_s[1:], sc.z[1:]
    t0 = time.perf_counter_ns()
    for t, z in zip(ts, zs):
        lc = step(t, meas(t, z), mode, obs).command
        velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, tp)
    elapsed = time.perf_counter_ns() - t0
    if check:
        assert sup.phase is Phase.MISSION and lc.action is LinkAction.FLY, (sup.phase, lc)
    return elapsed, len(ts)


def run_ardrone_flight(sc: Scenario, cfg: Config, obs: list[Obstacle],
                       every: int = CYCLE_FRAMES) -> Timed:
    """As an AR.Drone flight runs it (runtime/cycle_steps.py): the estimator fuses every
    120 Hz frame, the supervisor with the watchdog envelope and the tilt mapping run at the
    link's 30 Hz send cycle, on the estimate of every ``every``-th frame; per mocap frame."""
    est = _estimator_after_first(sc, cfg.estimator.params())
    sup = supervisor_in_mission(sc, cfg, est, obs, with_envelope=True)
    meas, step, tp, mode = est.measurement, sup.step, cfg.velocity_loop, DroneMode.FLYING
    ts, zs = sc.t_s[1:], sc.z[1:]
    k = 0
    t0 = time.perf_counter_ns()
    for t, z in zip(ts, zs):
        e = meas(t, z)
        k += 1
        if k == every:
            k = 0
            lc = step(t, e, mode, obs).command
            velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, tp)
    return time.perf_counter_ns() - t0, len(ts)


def hover_pairs(sc: Scenario, cfg: Config) -> list[tuple[Estimate, LinkCommand]]:
    """What the heading check judges each step of a hover: a drone holding still at the
    circle's first pose (the bench's pose noise, its capture times), its estimates and the
    controller's commands to hold it there through the fence (``fenced_fly``, as a flight's
    final FLY). The drone never moves the 0.6 m the check needs, so its window is never
    judged and never closes: the check's every-step cost (a --fast hover profiled 45 us a
    step of it on 4e3ff28)."""
    rng = np.random.default_rng(20261224)
    x0, y0, z0, yaw0 = sc.z[0]
    poses = [(x0 + SIGMA_P_M * float(n[0]), y0 + SIGMA_P_M * float(n[1]),
              z0 + SIGMA_P_M * float(n[2]), wrap_to_pi(yaw0 + SIGMA_YAW_RAD * float(n[3])))
             for n in rng.normal(0.0, 1.0, (len(sc.t_s), 4))]
    est = CoastingEstimator(cfg.estimator.params())
    ctrl, fence = controller(cfg), Geofence(cfg.geofence)
    sp = Setpoint((x0, y0, z0), yaw0)
    out = []
    for t, z in zip(sc.t_s, poses):
        e = est.measurement(t, z)
        if e is not None:
            out.append((e, fenced_fly(e, ctrl.update(sp, e), fence)))
    return out


def run_heading(cfg: Config, pairs: Sequence[tuple[Estimate, LinkCommand]]) -> Timed:
    """``PreflightChecks.heading_problem`` as the supervisor calls it, with the AR.Drone's
    response (core/response.py), over :func:`hover_pairs`."""
    checks = PreflightChecks(PreflightParams(), 5.0)
    resp = response_for("ardrone", None, cfg.velocity_loop, cfg.sim.vehicle)
    judge = checks.heading_problem
    t0 = time.perf_counter_ns()
    for e, lc in pairs:
        judge(e, lc, steered=False, rearm=False, response=resp)
    elapsed = time.perf_counter_ns() - t0
    assert checks.heading is not None and not checks.heading.done
    return elapsed, len(pairs)


# -- measuring ------------------------------------------------------------------------------

@dataclass
class Row:
    component: str
    obstacles: int | None
    run: Callable[[], Timed]
    key: str
    samples_us: list[float]

    @property
    def median_us(self) -> float:
        return statistics.median(self.samples_us)

    @property
    def min_us(self) -> float:
        return min(self.samples_us)


def build_rows(sc: Scenario, cfg: Config, counts: Sequence[int]) -> list[Row]:
    ep = cfg.estimator.params()
    inp = reference_inputs(sc, cfg, sc.obstacles[counts[min(1, len(counts) - 1)]])
    rows = [
        Row("loop overhead (empty for-loop)", None, lambda: run_loop_overhead(sc), "loop", []),
        Row("filter step: ConstantVelocityKF.step", None, lambda: run_kf_step(sc, ep),
            "kf_step", []),
        Row("estimator: CoastingEstimator.measurement", None, lambda: run_estimator(sc, ep),
            "estimator", []),
        Row("estimator: EkfEstimator.measurement (ekf)", None, lambda: run_ekf(sc, ep),
            "ekf", []),
        Row("filterpy KalmanFilter, F/Q per dt", None,
            lambda: run_filterpy(sc, ep, fixed_dt=False), "filterpy_dt", []),
        Row("filterpy KalmanFilter, fixed dt", None,
            lambda: run_filterpy(sc, ep, fixed_dt=True), "filterpy_fixed", []),
        Row("numpy matrix form: kf_step_matrix", None, lambda: run_matrix_form(sc, ep),
            "kf_matrix", []),
        Row("position controller", None, lambda: run_controller(sc, cfg, inp), "controller", []),
        Row("latency compensation: predict + sent", None, lambda: run_latency(sc, cfg, ep),
            "latency", []),
        Row("tilt mapping: velocity_to_tilt", None, lambda: run_tilt(cfg, inp), "tilt", []),
        Row("heading check: heading_problem, a hover", None,
            lambda pairs=hover_pairs(sc, cfg): run_heading(cfg, pairs), "heading", []),
    ]
    per_obstacle_count = (   # (label, result key, one run over the obstacles), in row order
        ("potential field", "field", lambda obs: run_field(sc, cfg, inp, obs)),
        ("core: estimator+controller+field+tilt", "core", lambda obs: run_core(sc, cfg, obs)),
        ("core via Supervisor.step (+navigator)", "sup",
         lambda obs: run_supervisor_core(sc, cfg, obs)),
        ("watchdog envelope: WatchdogEnvelope.bound", "envelope",
         lambda obs: run_envelope(cfg, inp, obs)),
        ("  Supervisor.step with the envelope", "sup_env",
         lambda obs: run_supervisor_core(sc, cfg, obs, with_envelope=True)),
    )
    for label, key, run in per_obstacle_count:
        for n in counts:
            rows.append(Row(label, n, lambda obs=sc.obstacles[n], run=run: run(obs),
                            f"{key}_{n}", []))
    for n in counts:     # the same step on a flight's own poses (flown_poses)
        sc_f = with_poses(sc, flown_poses(sc, cfg, sc.obstacles[n]))
        for label, key, env in (("core via Supervisor.step, a flight's poses", "sup_flown",
                                 False),
                                ("  same with the envelope", "sup_env_flown", True)):
            rows.append(Row(label, n, lambda sc_f=sc_f, obs=sc.obstacles[n], env=env:
                            run_supervisor_core(sc_f, cfg, obs, with_envelope=env),
                            f"{key}_{n}", []))
        sc_c = with_poses(sc, flown_poses(sc, cfg, sc.obstacles[n], CYCLE_FRAMES))
        rows.append(Row("  as an AR.Drone flight runs it (30 Hz)", n,
                        lambda sc_c=sc_c, obs=sc.obstacles[n]: run_ardrone_flight(sc_c, cfg, obs),
                        f"ardrone_flight_{n}", []))
    crowd = crowd_obstacles()
    rows.append(Row("potential field in a crowd (routes, 2 walking)", len(crowd),
                    lambda: run_field(sc, cfg, inp, crowd), f"field_crowd_{len(crowd)}", []))
    n = counts[min(1, len(counts) - 1)]
    sc_np = with_numpy_scalars(sc)
    rows.append(Row("  same, poses as numpy.float64 scalars", n,
                    lambda: run_supervisor_core(sc_np, cfg, sc_np.obstacles[n]), f"sup_np_{n}",
                    []))
    return rows


def measure(rows: list[Row], repeat: int, warmup: int, keep_gc: bool) -> None:
    for r in range(warmup + repeat):
        for row in rows:
            gc.collect()
            if not keep_gc:
                gc.disable()
            try:
                ns, n = row.run()
            finally:
                gc.enable()
            if r >= warmup:
                row.samples_us.append(ns / n / 1000.0)


def check_agreement(sc: Scenario, params: EstimatorParams) -> float:
    """Largest state difference between ours and filterpy over the sequence (yaw wrapped)."""
    trace: list[np.ndarray] = []
    run_filterpy(sc, params, fixed_dt=False, trace=trace)
    kf = _estimator_after_first(sc, params).kf
    worst = 0.0
    for t, z, xf in zip(sc.t_s[1:], sc.z[1:], trace):
        kf.step(t, z)
        d = kf.x - xf
        d[3] = wrap_to_pi(float(d[3]))
        worst = max(worst, float(np.max(np.abs(d))))
    return worst


def linear_fit(counts: Sequence[int], values_us: Sequence[float]) -> dict:
    """Least-squares line through (obstacles, median us/frame), its residuals and R^2.

    "Linear" is R^2 >= ``LINEAR_MIN_R2``. Over the counts 0, 5, 50 that accepts a fixed cost
    plus a constant cost per obstacle and rejects n log n (R^2 0.997) or n^2 (0.993)."""
    x = np.asarray(counts, dtype=float)
    y = np.asarray(values_us, dtype=float)
    slope, intercept = np.polyfit(x, y, 1)
    resid = y - (slope * x + intercept)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(resid**2)) / ss_tot if ss_tot > 0.0 else 1.0
    return {
        "slope_us_per_obstacle": float(slope),
        "intercept_us": float(intercept),
        "residuals_us": [float(v) for v in resid],
        "max_rel_residual": float(np.max(np.abs(resid) / np.maximum(y, 1e-9))),
        "r2": r2,
        "linear": bool(r2 >= LINEAR_MIN_R2),
    }


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info() -> dict:
    import filterpy

    return {
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "machine": platform.machine(),
        "cpu": cpu_model(),
        "cpus": os.cpu_count(),
        "numpy": np.__version__,
        "filterpy": filterpy.__version__,
        "loadavg_1m_start": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
    }


# -- reporting ------------------------------------------------------------------------------

def print_report(rows: list[Row], fits: dict, targets: list[tuple[str, bool, str]],
                 info: dict, active: dict[int, float], agreement: float, args) -> None:
    by = {r.key: r for r in rows}
    ours = by["kf_step"].median_us
    print(f"mocapnav core per-frame cost  (python {info['python']}, {info['machine']}, "
          f"{info['cpu']}, {info['cpus']} cpus, load {info['loadavg_1m_start']:.2f})")
    print(f"{args.frames} frames at {RATE_HZ:.0f} Hz, {args.repeat} repeats after "
          f"{args.warmup} warm-up, gc {'on' if args.gc else 'off'}, seed {args.seed}")
    print("obstacles inside the influence distance, mean per frame: "
          + ", ".join(f"{n}: {a:.2f}" for n, a in active.items()))
    print(f"ours vs filterpy, largest state difference over the sequence: {agreement:.2e}")
    print()
    head = f"{'component':<42} {'obst':>4} {'median us':>10} {'min us':>8} {'vs filterpy':>12}"
    print(head)
    print("-" * len(head))
    for r in rows:
        ratio = ""
        if r.key.startswith("filterpy"):
            ratio = f"{r.median_us / ours:.1f}x ours"
        obst = "-" if r.obstacles is None else str(r.obstacles)
        print(f"{r.component:<42} {obst:>4} {r.median_us:>10.2f} {r.min_us:>8.2f} {ratio:>12}")
    print()
    for name, fit in fits.items():
        res = ", ".join(f"{v:+.2f}" for v in fit["residuals_us"])
        print(f"linearity, {name}: {fit['slope_us_per_obstacle']:.3f} us/obstacle + "
              f"{fit['intercept_us']:.2f} us; residuals [{res}] us (largest "
              f"{100 * fit['max_rel_residual']:.1f} % of its value), R^2 {fit['r2']:.5f} -> "
              f"{'linear' if fit['linear'] else 'NOT linear'}")
    print()
    for name, ok, detail in targets:
        print(f"target {name}: {'met' if ok else 'NOT met'} ({detail})")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=2400, help="frames per timed loop (2400)")
    ap.add_argument("--repeat", type=int, default=15, help="timed repeats (15)")
    ap.add_argument("--warmup", type=int, default=2, help="discarded repeats first (2)")
    ap.add_argument("--obstacles", default="0,5,50", help="obstacle counts (0,5,50)")
    ap.add_argument("--seed", type=int, default=20261214)
    ap.add_argument("--gc", action="store_true", help="leave the garbage collector on")
    ap.add_argument("--json", metavar="PATH", help="also write the numbers as JSON")
    ap.add_argument("--stat", choices=("median", "min"), default="median",
                    help="--baseline: the median of the runs per tree or the fastest (min)")
    ap.add_argument("--baseline", metavar="COMMIT",
                    help="Supervisor.step only, COMMIT's tree beside this one (the ratios)")
    args = ap.parse_args(argv)
    try:
        counts = sorted({int(c) for c in args.obstacles.split(",")})
    except ValueError:
        ap.error("--obstacles: comma-separated integers")
    if args.frames < 10 or args.repeat < 1 or args.warmup < 0 or len(counts) < 2 \
            or counts[0] < 0:
        ap.error("need --frames >= 10, --repeat >= 1, --warmup >= 0, >= 2 obstacle counts")
    if args.baseline:
        from pipeline_baseline import compare

        return compare(args.baseline, args.frames, args.repeat, args.seed, counts, args.json,
                       args.stat)

    cfg = Config()
    info = machine_info()
    sc = make_scenario(args.frames, counts, args.seed, cfg)
    agreement = check_agreement(sc, cfg.estimator.params())
    if agreement > 1e-9:
        print(f"ours and filterpy disagree by {agreement:.3e}: not comparable", file=sys.stderr)
        return 1
    for n in counts:
        run_supervisor_core(sc, cfg, sc.obstacles[n], check=True)
    active = {n: active_per_frame(sc, sc.obstacles[n], cfg) for n in counts}

    rows = build_rows(sc, cfg, counts)
    measure(rows, args.repeat, args.warmup, args.gc)
    by = {r.key: r for r in rows}
    fits = {
        "potential field": linear_fit(counts, [by[f"field_{n}"].median_us for n in counts]),
        "core": linear_fit(counts, [by[f"core_{n}"].median_us for n in counts]),
        "core via Supervisor.step": linear_fit(counts,
                                               [by[f"sup_{n}"].median_us for n in counts]),
    }
    kf_us = by["kf_step"].median_us
    n5 = 5 if 5 in counts else counts[min(1, len(counts) - 1)]
    core5 = by[f"core_{n5}"].median_us
    sup5 = by[f"sup_{n5}"].median_us
    field_fit = fits["potential field"]
    targets = [
        (f"filter step <= {TARGET_FILTER_US:g} us", kf_us <= TARGET_FILTER_US,
         f"{kf_us:.2f} us; with the Estimate built: {by['estimator'].median_us:.2f} us"),
        (f"core <= {TARGET_CORE_5_US:g} us with {n5} obstacles", core5 <= TARGET_CORE_5_US,
         f"{core5:.2f} us; via Supervisor.step: {sup5:.2f} us"),
        ("ekf per frame below one filterpy KalmanFilter step (same run)",
         by["ekf"].median_us < by["filterpy_dt"].median_us,
         f"EkfEstimator.measurement {by['ekf'].median_us:.2f} us, filterpy predict+update "
         f"{by['filterpy_dt'].median_us:.2f} us (F/Q per dt), "
         f"{by['filterpy_fixed'].median_us:.2f} us (fixed dt)"),
        ("cost linear in the obstacle count", field_fit["linear"],
         (f"potential field {field_fit['slope_us_per_obstacle']:.3f} us/obstacle, "
          f"R^2 {field_fit['r2']:.5f}, need >= {LINEAR_MIN_R2}")),
    ]
    info["loadavg_1m_end"] = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    print_report(rows, fits, targets, info, active, agreement, args)

    if args.json:
        doc = {
            "date": time.strftime("%Y-%m-%d"),
            "machine": info,
            "settings": {"frames": args.frames, "repeat": args.repeat, "warmup": args.warmup,
                         "seed": args.seed, "gc": args.gc, "rate_hz": RATE_HZ,
                         "obstacle_counts": counts},
            "active_obstacles_per_frame": {str(n): a for n, a in active.items()},
            "filterpy_max_state_difference": agreement,
            "rows": [{"key": r.key, "component": r.component, "obstacles": r.obstacles,
                      "median_us": r.median_us, "min_us": r.min_us,
                      "samples_us": r.samples_us,
                      "ratio_filterpy_over_ours": (r.median_us / kf_us
                                                   if r.key.startswith("filterpy") else None)}
                     for r in rows],
            "linearity": fits,
            "targets": [{"target": n, "met": ok, "detail": d} for n, ok, d in targets],
        }
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(doc, f, indent=2)
            f.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
