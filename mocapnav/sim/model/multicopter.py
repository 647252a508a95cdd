"""The multicopter the simulated autopilots fly (docs/simulator.md, "The MAVLink vehicles"):
airframe, onboard loops, ground and battery, composed with a commander.

Pure and deterministic: no clock, no I/O, no randomness (wind arrives through ``wind_xy_w``,
set by the :class:`~mocapnav.sim.model.simulator.Simulator` like for the AR.Drone model). State is
world frame ENU (x east, y north, z up), metres, radians, seconds; the ground is ``z = 0``.
It exposes what the Simulator reads from the AR.Drone's
:class:`~mocapnav.sim.model.ardrone.ArdroneVehicle` (``x y z yaw vx vy vz roll_left pitch_fwd
mode battery_pct wind_xy_w t_s step_to airborne``).

Unlike the AR.Drone it flies true velocity references with its own onboard loops, modelled as a
first-order velocity servo with an acceleration limit, a wind estimate that rejects a steady
wind, and a first-order yaw-rate loop. Per substep (semi-implicit Euler, >= 1 kHz)::

    a_cmd = (v_ref - v) / tau_v + drag v - d        |a_cmd_xy| <= accel_max_xy     (thrust)
    d'    = (drag wind_xy_w - d) / tau_wind          (horizontal: what the loop's integral
                                                      learns of the wind)
    a_xy  = a_cmd_xy - drag (v_xy - wind_xy_w)       a_z = clamp((vz_ref - vz) / tau_v)
    r'    = (r_ref - r) / tau_yaw                    yaw' = r
    pitch_fwd = atan(a_cmd_fwd / g)                  roll_left = atan(a_cmd_left / g)

In calm air ``drag v`` cancels the drag and ``v`` follows ``v_ref`` with time constant
``tau_v`` exactly; a wind pushes the vehicle off until the wind estimate ``d`` has caught up
(time constant ``tau_wind``). PX4's velocity loop does this with an integral of the velocity
error, which would also make every step overshoot; the model keeps the clean first order.

The references come from the commander's :class:`~mocapnav.sim.model.commanding.Guidance`
(one law per substep: hold a point, take off, track the target, land, fall, rest) through
the position P loop and the speed limits. Which law, and every firmware rule behind it
(arming, modes, failsafes, auto-disarm), is the commander's.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Protocol

from mocapnav.core.checked import Checked, num
from mocapnav.core.frames import body_to_world_xy, world_to_body_xy, wrap_to_pi
from mocapnav.core.tilt import G_MPS2
from mocapnav.core.types import DroneMode
from mocapnav.sim.model.commanding import (
    Body,
    CommandReply,
    Guidance,
    Landed,
    Law,
    Notices,
    Target,
    TargetStream,
)
from mocapnav.sim.model.vehicle import VehicleModel

OFFBOARD_WARMUP_S = 1.0
"""PX4 accepts OFFBOARD only after setpoints have streamed for about 1 s (docs/protocols.md
section 4)."""

OFFBOARD_LOSS_S = 0.5
"""Setpoints older than this in OFFBOARD trip the offboard-loss failsafe (PX4 COM_OF_LOSS_T,
set tighter than its 1 s default: indoors a second of blind flight is a long way)."""

TAKEOFF_DONE_M = 0.03
"""Within this of the takeoff altitude the takeoff is over and the vehicle holds."""

_TAKEOFF_MIN_SPEED_MPS = 0.1
"""The takeoff climb slows near the target altitude but never below this (it must arrive)."""

_Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class MulticopterParams(Checked):
    """Multicopter and autopilot constants; the PX4 parameter each one stands for is named
    (the ArduCopter commander reads the same fields under its own parameter names)."""

    tau_v_s: float = num(0.3, gt=0)                  # velocity servo time constant
    accel_max_xy_mps2: float = num(3.0, gt=0)        # MPC_ACC_HOR
    accel_max_up_mps2: float = num(4.0, gt=0)        # MPC_ACC_UP_MAX
    accel_max_down_mps2: float = num(3.0, gt=0)      # MPC_ACC_DOWN_MAX
    v_max_xy_mps: float = num(2.0, gt=0)             # MPC_XY_VEL_MAX (indoors)
    v_max_up_mps: float = num(1.5, gt=0)             # MPC_Z_VEL_MAX_UP
    v_max_down_mps: float = num(1.0, gt=0)           # MPC_Z_VEL_MAX_DN
    tau_wind_s: float = num(1.0, gt=0)               # MPC_XY_VEL_I_ACC, as a time constant
    drag_per_s: float = num(0.35, ge=0)              # linear drag of a ~1.5 kg quadrotor
    tau_yaw_s: float = num(0.1, gt=0)
    yaw_rate_max_radps: float = num(1.75, gt=0)      # MC_YAWRATE_MAX (100 deg/s)
    pos_gain_per_s: float = num(1.0, gt=0)           # MPC_XY_P / MPC_Z_P in hold and landing
    hold_speed_max_mps: float = num(1.0, gt=0)       # hold corrections stay gentle
    takeoff_altitude_m: float = num(1.0, gt=0)       # MIS_TAKEOFF_ALT (2.5 m outdoors)
    takeoff_speed_mps: float = num(0.7, gt=0)        # MPC_TKO_SPEED
    land_speed_mps: float = num(0.7, gt=0)           # MPC_LAND_SPEED
    offboard_warmup_s: float = num(OFFBOARD_WARMUP_S, ge=0)
    offboard_loss_s: float = num(OFFBOARD_LOSS_S, gt=0)
    offboard_loss_lands: bool = False                # COM_OBL_RC_ACT: False = hold, True = land
    disarm_after_landing_s: float = num(2.0, gt=0)   # COM_DISARM_LAND
    disarm_preflight_s: float = num(10.0, gt=0)      # COM_DISARM_PRFLT
    require_mocap_to_arm: bool = True
    mocap_timeout_s: float = num(0.5, gt=0)          # EKF2 drops external vision after this
    position_loss_failsafe: bool = False             # in the air without a fused position:
    # descend (PX4's failsafe without a local position). Off in the bare model so a test can
    # fly it without feeding it poses; the MAVLink autopilot turns it on.
    yaw_gain_per_s: float = num(2.0, gt=0)           # MC_YAW_P: yaw error -> yaw rate
    battery_drain_pct_per_s: float = num(0.083333, ge=0)   # about 20 minutes of flight
    substep_s: float = num(0.001, gt=0)


class Commander(Protocol):
    """The firmware rules a :class:`MulticopterDynamics` is composed with (see commanding)."""

    p: MulticopterParams
    guidance: Guidance
    notices: Notices
    stream: TargetStream
    crashed: bool
    arming_refusal: str | None
    failsafes: int
    position_failsafes: int

    def tick(self, t_s: float, body: Body) -> None: ...
    def idle_on_ground(self, t_s: float) -> None: ...
    def lifted(self) -> None: ...
    def touched_down(self, t_s: float, body: Body) -> None: ...
    def crashed_down(self) -> None: ...
    def take_target(self, t_s: float, target: Target, body: Body) -> None: ...
    def velocity_offset(self, body: Body) -> tuple[float, float]: ...
    def fuse_position(self, t_s: float) -> None: ...
    def position_valid(self, t_s: float) -> bool: ...
    def arm(self, t_s: float, body: Body) -> CommandReply: ...
    def disarm(self, t_s: float, body: Body, force: bool = False) -> CommandReply: ...
    def takeoff(self, t_s: float, body: Body, altitude_m: float | None) -> CommandReply: ...
    def land(self, t_s: float, body: Body) -> CommandReply: ...


def _clamp(v: float, lo: float, hi: float) -> float:
    return max(lo, min(v, hi))


class MulticopterDynamics(VehicleModel):
    """One simulated multicopter flying what ``commander`` decides. Command it with the
    methods below (each hands the commander this body's pose), advance it with
    :meth:`step_to`."""

    def __init__(self, commander: Commander, p_w_m: _Vec3 = (0.0, 0.0, 0.0),
                 yaw_w_rad: float = 0.0) -> None:
        self.commander = commander
        super().__init__(p_w_m, yaw_w_rad)
        commander.guidance.hold_p_w_m = (self.x_w_m, self.y_w_m, self.z_w_m)
        self._d_xy = (0.0, 0.0)                  # wind estimate, m/s^2

    # -- what the simulator and the autopilot read --------------------------------------------
    @property
    def p(self) -> MulticopterParams:
        return self.commander.p

    def set_params(self, **changes: object) -> None:
        """Change parameters in flight (a PARAM_SET): validated like the constructor's."""
        self.commander.p = dataclasses.replace(self.commander.p, **changes)  # type: ignore

    @property
    def law(self) -> Law:
        return self.commander.guidance.law

    @property
    def armed(self) -> bool:
        return self.law not in (Law.OFF, Law.FALL)

    @property
    def on_ground(self) -> bool:
        return self.z_w_m <= 0.0

    @property
    def crashed(self) -> bool:
        return self.commander.crashed

    @property
    def mode(self) -> DroneMode:
        law = self.law
        if law is Law.FALL or (law is Law.OFF and self.crashed):
            return DroneMode.EMERGENCY
        if law is Law.TAKEOFF:
            return DroneMode.TAKING_OFF
        if law is Law.OFF or self.on_ground:
            return DroneMode.LANDED
        if law is Law.LAND:
            return DroneMode.LANDING
        if law is Law.TRACK:
            return DroneMode.FLYING
        return DroneMode.HOVERING

    @property
    def landed_state(self) -> Landed:
        law = self.law
        if law is Law.OFF or (self.on_ground and law is not Law.TAKEOFF):
            return Landed.ON_GROUND
        if law is Law.TAKEOFF:
            return Landed.TAKEOFF
        if law is Law.LAND:
            return Landed.LANDING
        return Landed.IN_AIR

    @property
    def arming_refusal(self) -> str | None:
        """Set it to make arming fail with this reason (a failed pre-arm check, for tests)."""
        return self.commander.arming_refusal

    @arming_refusal.setter
    def arming_refusal(self, reason: str | None) -> None:
        self.commander.arming_refusal = reason

    @property
    def notices(self) -> list:
        """What the autopilot prints, (t_s, Severity, text), oldest first: the MAVLink side
        drains it."""
        return self.commander.notices.items

    @property
    def failsafes(self) -> int:
        """Offboard-loss failsafes triggered."""
        return self.commander.failsafes

    @property
    def position_failsafes(self) -> int:
        return self.commander.position_failsafes

    @property
    def setpoints_received(self) -> int:
        return self.commander.stream.received

    def stream_age_s(self, t_s: float) -> float:
        """How long targets have streamed without a gap (0 when they have stopped)."""
        return self.commander.stream.age_s(t_s, self.p.offboard_loss_s)

    def position_valid(self, t_s: float) -> bool:
        """Whether the estimator has a position (external vision fused recently)."""
        return self.commander.position_valid(t_s)

    # -- inputs ---------------------------------------------------------------------------
    def receive_velocity(self, t_s: float, *, v_w_mps: _Vec3 | None = None,
                         v_b_mps: _Vec3 | None = None, yaw_rate_radps: float = 0.0,
                         yaw_w_rad: float = math.nan) -> None:
        """A velocity target: world ENU (LOCAL_NED) or body FLU relative to the heading
        (BODY_NED; turned into the world frame now, as PX4 does on receipt), m/s; yaw rate
        rad/s about z up, or a yaw to turn to (``yaw_w_rad``, world, rad; it wins over the
        rate). Non-finite values are ignored (PX4 treats NaN as "not set")."""
        if v_w_mps is None and v_b_mps is None:
            return
        if v_b_mps is not None:
            wx, wy = body_to_world_xy(v_b_mps[0], v_b_mps[1], self.yaw_w_rad)
            v = (wx, wy, float(v_b_mps[2]))
        else:
            assert v_w_mps is not None
            v = (float(v_w_mps[0]), float(v_w_mps[1]), float(v_w_mps[2]))
        if not all(math.isfinite(c) for c in v):
            return
        rate = float(yaw_rate_radps) if math.isfinite(yaw_rate_radps) else 0.0
        self.commander.take_target(t_s, Target(None, v, float(yaw_w_rad), rate), self)

    def receive_position(self, t_s: float, p_w_m: _Vec3, *, v_ff_w_mps: _Vec3 | None = None,
                         yaw_w_rad: float = math.nan, yaw_rate_radps: float = 0.0) -> None:
        """A position target (world ENU, m), with an optional velocity feed-forward (m/s)
        and a yaw (rad) or yaw rate (rad/s) target: flown by a P loop with the speed limits."""
        p = tuple(float(c) for c in p_w_m)
        v = (0.0, 0.0, 0.0) if v_ff_w_mps is None else tuple(float(c) for c in v_ff_w_mps)
        if not all(math.isfinite(c) for c in (*p, *v)):
            return
        rate = float(yaw_rate_radps) if math.isfinite(yaw_rate_radps) else 0.0
        self.commander.take_target(t_s, Target(p, v, float(yaw_w_rad), rate),  # type: ignore
                                   self)

    def receive_mocap(self, t_s: float) -> None:
        """An external position was fused (the position estimate the arming check wants)."""
        self.commander.fuse_position(t_s)

    receive_vision = receive_mocap

    def arm(self, t_s: float) -> CommandReply:
        return self.commander.arm(t_s, self)

    def disarm(self, t_s: float, force: bool = False) -> CommandReply:
        return self.commander.disarm(t_s, self, force)

    def takeoff(self, t_s: float, altitude_m: float | None = None) -> CommandReply:
        """Climb to ``altitude_m`` above the ground (None: the configured takeoff altitude)."""
        return self.commander.takeoff(t_s, self, altitude_m)

    def land(self, t_s: float) -> CommandReply:
        return self.commander.land(t_s, self)

    # -- dynamics -------------------------------------------------------------------------
    @property
    def draining(self) -> bool:
        return self.armed

    def _integrate(self, t_s: float, n: int, dt_s: float) -> None:
        t0 = self.t_s
        for k in range(1, n + 1):
            self.t_s = t0 + k * dt_s
            self._substep(dt_s)
        self.t_s = t_s

    def _hold_velocity(self) -> _Vec3:
        k, lim = self.p.pos_gain_per_s, self.p.hold_speed_max_mps
        hx, hy, hz = self.commander.guidance.hold_p_w_m
        return (_clamp(k * (hx - self.x_w_m), -lim, lim), _clamp(k * (hy - self.y_w_m), -lim, lim),
                _clamp(k * (hz - self.z_w_m), -lim, lim))

    def _target_reference(self) -> tuple[_Vec3, float]:
        """The target's velocity (world, m/s) and yaw rate (rad/s): a position target
        through the P loop plus its feed-forward; a yaw target through the yaw P loop."""
        p = self.p
        tg = self.commander.guidance.target
        vx, vy, vz = tg.v_w_mps
        if tg.p_w_m is not None:
            k = p.pos_gain_per_s
            tx, ty, tz = tg.p_w_m
            vx += k * (tx - self.x_w_m)
            vy += k * (ty - self.y_w_m)
            vz += k * (tz - self.z_w_m)
        if math.isfinite(tg.yaw_w_rad):
            r = p.yaw_gain_per_s * wrap_to_pi(tg.yaw_w_rad - self.yaw_w_rad)
        else:
            r = tg.yaw_rate_radps
        return (vx, vy, vz), _clamp(r, -p.yaw_rate_max_radps, p.yaw_rate_max_radps)

    def _reference(self, law: Law) -> tuple[_Vec3, float]:
        """Velocity reference (world, m/s) and yaw-rate reference (rad/s) of ``law``."""
        p = self.p
        if law is Law.TRACK:
            (vx, vy, vz), r = self._target_reference()
            ox, oy = self.commander.velocity_offset(self)   # the firmware's own tracking error
            vx, vy = vx + ox, vy + oy
        elif law is Law.TAKEOFF:
            vx, vy, _ = self._hold_velocity()
            vz = _clamp(p.pos_gain_per_s * (self.commander.guidance.takeoff_alt_m - self.z_w_m),
                        _TAKEOFF_MIN_SPEED_MPS, p.takeoff_speed_mps)
            r = 0.0
        elif law is Law.LAND:
            vx, vy, _ = self._hold_velocity()
            vz, r = -p.land_speed_mps, 0.0
        else:
            (vx, vy, vz), r = self._hold_velocity(), 0.0
        speed = math.hypot(vx, vy)
        if speed > p.v_max_xy_mps:
            vx, vy = vx * p.v_max_xy_mps / speed, vy * p.v_max_xy_mps / speed
        return (vx, vy, _clamp(vz, -p.v_max_down_mps, p.v_max_up_mps)), r

    def _substep(self, dt: float) -> None:
        c = self.commander
        t = self.t_s
        if self.law is Law.FALL:
            self._fall(dt)
            return
        if self.law is Law.OFF:
            self._pin_to_ground()
            return
        c.tick(t, self)                   # the commander's timers: failsafes, takeoff done
        law = self.law
        (vx_ref, vy_ref, vz_ref), r_ref = self._reference(law)
        if self.on_ground and vz_ref <= 0.0 and law is not Law.TAKEOFF:
            self._pin_to_ground()
            c.idle_on_ground(t)
            return
        if self.on_ground:
            c.lifted()
        self._fly(dt, (vx_ref, vy_ref, vz_ref), r_ref)
        if self.z_w_m <= 0.0:
            self._pin_to_ground()
            c.touched_down(t, self)

    def _fly(self, dt: float, v_ref: _Vec3, r_ref: float) -> None:
        """One substep of the velocity servo, the wind estimate and the yaw loop."""
        p = self.p
        vx_ref, vy_ref, vz_ref = v_ref
        wx, wy = self.wind_xy_w
        dx, dy = self._d_xy
        k = dt / p.tau_wind_s
        self._d_xy = (dx + (p.drag_per_s * wx - dx) * k, dy + (p.drag_per_s * wy - dy) * k)
        ax_c = (vx_ref - self.vx_w_mps) / p.tau_v_s + p.drag_per_s * self.vx_w_mps - dx
        ay_c = (vy_ref - self.vy_w_mps) / p.tau_v_s + p.drag_per_s * self.vy_w_mps - dy
        a = math.hypot(ax_c, ay_c)
        if a > p.accel_max_xy_mps2:
            ax_c, ay_c = ax_c * p.accel_max_xy_mps2 / a, ay_c * p.accel_max_xy_mps2 / a
        self.vx_w_mps += (ax_c - p.drag_per_s * (self.vx_w_mps - wx)) * dt
        self.vy_w_mps += (ay_c - p.drag_per_s * (self.vy_w_mps - wy)) * dt
        az = _clamp((vz_ref - self.vz_w_mps) / p.tau_v_s, -p.accel_max_down_mps2,
                    p.accel_max_up_mps2)
        self.vz_w_mps += az * dt
        self.yaw_rate_radps += (r_ref - self.yaw_rate_radps) * dt / p.tau_yaw_s
        a_fwd, a_left = world_to_body_xy(ax_c, ay_c, self.yaw_w_rad)
        self.pitch_fwd_rad = math.atan(a_fwd / G_MPS2)
        self.roll_left_rad = math.atan(a_left / G_MPS2)
        self.x_w_m += self.vx_w_mps * dt
        self.y_w_m += self.vy_w_mps * dt
        self.z_w_m += self.vz_w_mps * dt
        self.yaw_w_rad = wrap_to_pi(self.yaw_w_rad + self.yaw_rate_radps * dt)

    def _pin_to_ground(self) -> None:
        self.z_w_m = 0.0
        self.vx_w_mps = self.vy_w_mps = self.vz_w_mps = self.yaw_rate_radps = 0.0
        self.roll_left_rad = self.pitch_fwd_rad = 0.0

    def _fall(self, dt: float) -> None:
        if self.z_w_m <= 0.0:
            self._pin_to_ground()
            self.commander.crashed_down()
            return
        drag = self.p.drag_per_s
        self.vz_w_mps -= G_MPS2 * dt
        self.vx_w_mps -= drag * (self.vx_w_mps - self.wind_xy_w[0]) * dt
        self.vy_w_mps -= drag * (self.vy_w_mps - self.wind_xy_w[1]) * dt
        self.x_w_m += self.vx_w_mps * dt
        self.y_w_m += self.vy_w_mps * dt
        self.z_w_m = max(0.0, self.z_w_m + self.vz_w_mps * dt)
