"""The built-in simulator: one vehicle in a room, seen by a simulated mocap system.

Pure: the caller owns the clock. It calls :meth:`Simulator.advance_to` with the time of the next
mocap frame (``next_capture_s``), takes the frame with :meth:`capture`, and hands commands in
with ``receive_*``. Times are seconds since the simulator started.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from mocapnav.core.frames import wrap_to_pi
from mocapnav.core.simparams import MocapParams, ObstacleSpec, Occlusion, VehicleParams, WindParams
from mocapnav.core.tilt import TiltCommand
from mocapnav.core.types import BodyPose, DroneMode, Obstacle, new_body_pose
from mocapnav.sim.model.ardrone import _2_TO_MINUS_53, ArdroneVehicle, raw_doubles
from mocapnav.sim.model.world import CollisionMonitor, OrnsteinUhlenbeck

if TYPE_CHECKING:   # a PX4 model is handed in ready made; an AR.Drone flight never loads it
    from mocapnav.sim.model.px4 import Px4Vehicle


@dataclass(frozen=True, slots=True)
class SimScenario:
    """What a mission tells the simulator (world frame, metres, radians, seconds); built from
    a mission and a config by :func:`mocapnav.sim.scenario.scenario_of`."""

    start_p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_yaw_w_rad: float = 0.0
    obstacles: tuple[ObstacleSpec, ...] = ()
    occlusions: tuple[Occlusion, ...] = ()
    wind: WindParams = field(default_factory=WindParams)
    drone_name: str = "drone"


# SimFrame and TruthSample are built every frame and never changed: plain slotted classes,
# as a frozen dataclass's __init__ (a object.__setattr__ per field) costs about five times
# as much to build.
@dataclass(slots=True)
class SimFrame:
    """One mocap frame as the simulated cameras saw it (world Z-up; the wire codecs convert
    to the mocap's native frame). ``t_deliver_s`` = capture + latency. Not to be changed."""

    frame_number: int
    t_capture_s: float
    t_deliver_s: float
    bodies: tuple[BodyPose, ...]

    def body(self, name: str) -> BodyPose | None:
        return next((b for b in self.bodies if b.name == name), None)


@dataclass(slots=True)
class TruthSample:
    """The simulated vehicle's true state at a capture (not to be changed)."""

    t_s: float
    p_w_m: tuple[float, float, float]
    yaw_w_rad: float
    mode: DroneMode
    occluded: bool


def quat_from_euler_zyx(yaw: float, pitch: float, roll: float) -> tuple[float, float, float,
                                                                         float]:
    """q (x, y, z, w) = Rz(yaw) Ry(pitch) Rx(roll); angles in radians."""
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


class Simulator:
    """``vehicle``: AR.Drone parameters (None: the defaults) to build the AR.Drone model, or a
    ready vehicle model such as :class:`Px4Vehicle` (placed at the scenario's start by its
    maker). Either exposes x y z yaw vx vy vz roll_left pitch_fwd mode battery_pct wind_xy_w
    t_s step_to airborne; only the AR.Drone takes ``receive_pcmd``/``receive_ref``."""

    def __init__(self, scenario: SimScenario, rng: np.random.Generator,
                 vehicle: VehicleParams | Px4Vehicle | None = None,
                 mocap: MocapParams | None = None, hull_radius_m: float = 0.3) -> None:
        self.scenario = scenario
        self.rng = rng
        self.mocap = mocap or MocapParams()
        self.vehicle: ArdroneVehicle | Px4Vehicle
        if vehicle is None or isinstance(vehicle, VehicleParams):
            self.vehicle = ArdroneVehicle(vehicle or VehicleParams(), rng, scenario.start_p_w_m,
                                   scenario.start_yaw_w_rad)
        else:
            self.vehicle = vehicle
        self.wind = OrnsteinUhlenbeck(scenario.wind.sigma_mps, scenario.wind.tau_s, 2, rng)
        self.bias = OrnsteinUhlenbeck(self.mocap.pos_bias_sigma_m, self.mocap.pos_bias_tau_s,
                                      3, rng)
        self.collisions = CollisionMonitor(hull_radius_m)
        self.frame = 0
        self.period_s = 1.0 / self.mocap.rate_hz
        self.truth: list[TruthSample] = []
        self._burst_lost = False
        self.t_s = 0.0
        self._yaw_offset_rad = math.radians(self.mocap.body_yaw_offset_deg)
        self._n_bias = self.bias.draws(self.period_s)   # the bias's normals a frame
        self._normals = np.empty(self._n_bias + 4)   # capture's draws, into this array
        self._raw = raw_doubles(rng)   # random() from raw words where exact
        self._obstacles_t_s = math.nan       # obstacles_at's last time and answer: advance_to
        self._obstacles: list[Obstacle] = []  # and capture ask for the same instant
        self._obstacle_q: dict[float, tuple[float, float, float, float]] = {}  # by yaw
        # a box that never moves is where ObstacleSpec.position puts it at any time
        self._fixed_obstacles: list[Obstacle | None] = [
            spec.at(0.0) if len(spec.path_m) == 1 or spec.speed_mps <= 0.0 else None
            for spec in scenario.obstacles]

    @property
    def next_capture_s(self) -> float:
        return (self.frame + 1) * self.period_s

    def obstacles_at(self, t_s: float) -> list[Obstacle]:
        return [spec.at(t_s) for spec in self.scenario.obstacles]

    def _obstacles_now(self, t_s: float) -> list[Obstacle]:
        """:meth:`obstacles_at`, once per instant, a box that never moves built once (not to
        be changed)."""
        if t_s != self._obstacles_t_s:
            self._obstacles_t_s = t_s
            fixed = self._fixed_obstacles
            self._obstacles = [fixed[i] or spec.at(t_s)
                               for i, spec in enumerate(self.scenario.obstacles)]
        return self._obstacles

    # -- commands (AR.Drone semantics) ------------------------------------------------------
    def receive_pcmd(self, cmd: TiltCommand) -> None:
        self.vehicle.receive_pcmd(self.t_s, cmd)

    def receive_ref(self, fly: bool, emergency: bool = False) -> None:
        self.vehicle.receive_ref(self.t_s, fly, emergency)

    # -- time -------------------------------------------------------------------------------
    def advance_to(self, t_s: float) -> None:
        dt = t_s - self.t_s
        if dt <= 0.0:
            return
        w = self.wind.step(dt)
        mean = self.scenario.wind.mean_w_mps
        self.vehicle.wind_xy_w = (mean[0] + w[0], mean[1] + w[1])
        self.vehicle.step_to(t_s)
        self.t_s = t_s
        v = self.vehicle
        if self.scenario.obstacles:
            self.collisions.check(t_s, v.x_w_m, v.y_w_m, self._obstacles_now(t_s))

    def capture(self) -> SimFrame:
        """The mocap frame at the current time (call after ``advance_to(next_capture_s)``)."""
        self.frame += 1
        t = self.t_s
        m = self.mocap
        rng = self.rng
        v = self.vehicle
        # the bias's normals and the frame's noise in one call, bias first (as two calls
        # drew them); Python floats: the core runs faster on them
        # (step_with reads as many normals as it has axes: the frame's noise follows them)
        n_bias = self._n_bias
        noise = rng.standard_normal(out=self._normals).tolist()   # standard_normal(n_bias + 4)
        bias = self.bias.step_with(self.period_s, noise if n_bias else ())
        occluded_mode = None
        scenario = self.scenario
        for occ in scenario.occlusions:
            if occ.covers(t):
                occluded_mode = occ.mode
        raw = self._raw
        if m.burst_p_lose > 0.0:
            u = rng.random() if raw is None else (raw() >> 11) * _2_TO_MINUS_53
            self._burst_lost = ((u >= m.burst_p_recover) if self._burst_lost
                                else (u < m.burst_p_lose))
            if self._burst_lost and occluded_mode is None:
                occluded_mode = "absent"
        x, y, z, yaw_v = v.x_w_m, v.y_w_m, v.z_w_m, v.yaw_w_rad
        self.truth.append(TruthSample(t, (x, y, z), yaw_v, v.mode, occluded_mode is not None))
        bodies: list[BodyPose] = []
        if occluded_mode != "absent":
            sigma = m.pos_noise_m
            px = x + bias[0] + sigma * noise[n_bias]
            py = y + bias[1] + sigma * noise[n_bias + 1]
            pz = z + bias[2] + sigma * noise[n_bias + 2]
            if m.outlier_p > 0.0 and (rng.random() if raw is None else
                                      (raw() >> 11) * _2_TO_MINUS_53) < m.outlier_p:
                px += m.outlier_m
            yaw = wrap_to_pi(yaw_v + m.yaw_noise_rad * noise[n_bias + 3] + self._yaw_offset_rad)
            q = quat_from_euler_zyx(yaw, v.pitch_fwd_rad, -v.roll_left_rad)
            bodies.append(new_body_pose(scenario.drone_name, (px, py, pz), q, yaw,
                                        occluded_mode is None, -1))
        if scenario.obstacles:
            quats = self._obstacle_q
            for ob in self._obstacles_now(t):
                q = quats.get(ob.yaw_w_rad)
                if q is None:
                    q = quats[ob.yaw_w_rad] = quat_from_euler_zyx(ob.yaw_w_rad, 0.0, 0.0)
                bodies.append(new_body_pose(ob.name, (ob.c_w_m[0], ob.c_w_m[1], 1.0), q,
                                            ob.yaw_w_rad, True, -1))
        # uniform(-1, 1) is -1 + 2 u of the same draw u (numpy: low + (high - low) u)
        u = rng.random() if raw is None else (raw() >> 11) * _2_TO_MINUS_53
        latency = max(0.0, min(self.period_s * 0.9, m.latency_s + m.latency_jitter_s *
                               (-1.0 + 2.0 * u)))
        return SimFrame(self.frame, t, t + latency, tuple(bodies))
