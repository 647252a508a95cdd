"""A PX4-like multicopter for the simulator (docs: simulator-model, "What a MAVLink vehicle
does differently").

Pure and deterministic: no clock, no I/O, no randomness (wind arrives through ``wind_xy_w``,
set by the :class:`~mocapnav.sim.model.simulator.Simulator` like for the AR.Drone model). State is
world frame ENU (x east, y north, z up), metres, radians, seconds; the ground is ``z = 0``.
It exposes what the Simulator reads from the AR.Drone :class:`~mocapnav.sim.model.ardrone.Vehicle`
(``x y z yaw vx vy vz roll_left pitch_fwd mode battery_pct wind_xy_w t_s step_to airborne``).

Unlike the AR.Drone it flies true velocity setpoints with its own onboard loops, modelled as a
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

Lifecycle (:class:`Px4State`) and the PX4 rules it follows::

    DISARMED --arm--> ARMED (hold: on the ground or in the air) --takeoff--> TAKING_OFF
    armed --offboard--> OFFBOARD       in the air --land--> LANDING --touchdown--> ARMED (landed)
    OFFBOARD, setpoints older than OFFBOARD_LOSS_S --> ARMED (hold) or LANDING (failsafe)
    armed on the ground too long --> DISARMED (auto-disarm)     force disarm in the air --> FALLING

- OFFBOARD is refused unless armed and velocity setpoints have streamed faster than
  ``SETPOINT_MIN_RATE_HZ`` for ``OFFBOARD_WARMUP_S``.
- Arming is refused without a recent mocap pose (PX4 has no position estimate without one)
  and whenever :attr:`Px4Vehicle.arming_refusal` is set (a failed pre-arm check, for tests).
- In OFFBOARD on the ground the vehicle lifts off only when asked to climb.

Commands take the simulator time ``t_s`` (the caller steps the vehicle to it first) and
return a :class:`CommandReply`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from dataclasses import dataclass

from mocapnav.core.checked import Checked, num
from mocapnav.core.frames import body_to_world_xy, world_to_body_xy, wrap_to_pi
from mocapnav.core.tilt import G_MPS2
from mocapnav.core.types import DroneMode
from mocapnav.sim.model.vehicle import VehicleModel

OFFBOARD_WARMUP_S = 1.0
"""PX4 accepts OFFBOARD only after setpoints have streamed for about 1 s (docs/protocols.md
section 4)."""

SETPOINT_MIN_RATE_HZ = 2.0
"""A stream slower than this is no stream: PX4 wants offboard setpoints faster than 2 Hz."""

OFFBOARD_LOSS_S = 0.5
"""Setpoints older than this in OFFBOARD trip the offboard-loss failsafe (PX4 COM_OF_LOSS_T,
set tighter than its 1 s default: indoors a second of blind flight is a long way)."""

_TAKEOFF_DONE_M = 0.03
"""Within this of the takeoff altitude the takeoff is over and the vehicle holds."""

_TAKEOFF_MIN_SPEED_MPS = 0.1
"""The takeoff climb slows near the target altitude but never below this (it must arrive)."""

_Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class Px4Params(Checked):
    """PX4-like multicopter constants; the PX4 parameter each one stands for is named."""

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
    # fly it without feeding it poses; the MAVLink endpoint turns it on.
    yaw_gain_per_s: float = num(2.0, gt=0)           # MC_YAW_P: yaw error -> yaw rate
    battery_drain_pct_per_s: float = num(0.083333, ge=0)   # about 20 minutes of flight
    substep_s: float = num(0.001, gt=0)


class Px4State(enum.Enum):
    """Where the vehicle is in its lifecycle (see the module docstring)."""

    DISARMED = "disarmed"
    ARMED = "armed"            # motors on, holding position: on the ground or in the air
    TAKING_OFF = "taking_off"
    OFFBOARD = "offboard"      # flying the companion's velocity setpoints
    LANDING = "landing"
    FALLING = "falling"        # force-disarmed in the air


class Px4Nav(enum.Enum):
    """The PX4 flight mode the heartbeat reports, as (main mode, sub mode)."""

    LOITER = (4, 3)     # AUTO.LOITER, "Hold"
    POSCTL = (3, 0)     # Position: with centred sticks (none here) it holds, like Hold
    TAKEOFF = (4, 2)    # AUTO.TAKEOFF
    LAND = (4, 6)       # AUTO.LAND
    OFFBOARD = (6, 0)

    @property
    def main_mode(self) -> int:
        return self.value[0]

    @property
    def sub_mode(self) -> int:
        return self.value[1]


class Landed(enum.IntEnum):
    """The landed state, numbered as MAVLink's MAV_LANDED_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Verdict(enum.Enum):
    """How the vehicle answers a command (the endpoint maps it to a MAV_RESULT)."""

    ACCEPTED = "accepted"
    TEMPORARILY_REJECTED = "temporarily_rejected"   # may succeed later (asked too early)
    DENIED = "denied"                               # not in this state
    FAILED = "failed"                               # tried and failed (ArduPilot's pre-arm)


@dataclass(frozen=True, slots=True)
class CommandReply:
    verdict: Verdict
    reason: str = ""

    @property
    def accepted(self) -> bool:
        return self.verdict is Verdict.ACCEPTED


_OK = CommandReply(Verdict.ACCEPTED)


def _later(reason: str) -> CommandReply:
    return CommandReply(Verdict.TEMPORARILY_REJECTED, reason)


def _denied(reason: str) -> CommandReply:
    return CommandReply(Verdict.DENIED, reason)


def _clamp(v: float, lo: float, hi: float) -> float:
    return max(lo, min(v, hi))


class Severity(enum.IntEnum):
    """How loud a notice is, numbered as MAVLink's MAV_SEVERITY (the endpoint's STATUSTEXT)."""

    CRITICAL = 2
    WARNING = 4
    NOTICE = 5
    INFO = 6


class Px4Vehicle(VehicleModel):
    """One simulated PX4 multicopter. Command it with the methods below, advance it with
    :meth:`step_to`."""

    def __init__(self, params: Px4Params | None = None,
                 p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw_w_rad: float = 0.0
                 ) -> None:
        self.p = params or Px4Params()
        super().__init__(p_w_m, yaw_w_rad)
        self.state = Px4State.DISARMED
        self.nav = Px4Nav.LOITER
        self.crashed = False
        self.arming_refusal: str | None = None   # set it to make arming fail with this reason
        self.failsafes = 0                       # offboard-loss failsafes triggered
        self.position_failsafes = 0              # position-loss failsafes triggered
        self.setpoints_received = 0
        self.notices: list[tuple[float, Severity, str]] = []
        """What the autopilot prints (PX4's mavlink_log / STATUSTEXT): the endpoint drains it."""
        self._sp_p_w: _Vec3 | None = None        # position target (offboard), world ENU m
        self._sp_yaw = math.nan                  # yaw target, rad (NaN: none)
        self._d_xy = (0.0, 0.0)
        self._hold_p: _Vec3 = (self.x_w_m, self.y_w_m, self.z_w_m)
        self._takeoff_alt_m = self.p.takeoff_altitude_m
        self._sp_v_w: _Vec3 = (0.0, 0.0, 0.0)
        self._sp_r = 0.0
        self._last_sp_s = -math.inf
        self._stream_since_s = math.inf
        self._last_mocap_s = -math.inf
        self._ground_since_s = 0.0
        self._flown = False

    # -- what the simulator and the endpoint read ---------------------------------------------
    @property
    def armed(self) -> bool:
        return self.state not in (Px4State.DISARMED, Px4State.FALLING)

    @property
    def on_ground(self) -> bool:
        return self.z_w_m <= 0.0

    @property
    def mode(self) -> DroneMode:
        st = self.state
        if st is Px4State.FALLING or (st is Px4State.DISARMED and self.crashed):
            return DroneMode.EMERGENCY
        if st is Px4State.TAKING_OFF:
            return DroneMode.TAKING_OFF
        if st is Px4State.DISARMED or self.on_ground:
            return DroneMode.LANDED
        if st is Px4State.LANDING:
            return DroneMode.LANDING
        if st is Px4State.OFFBOARD:
            return DroneMode.FLYING
        return DroneMode.HOVERING

    @property
    def landed_state(self) -> Landed:
        st = self.state
        if st is Px4State.DISARMED or (self.on_ground and st is not Px4State.TAKING_OFF):
            return Landed.ON_GROUND
        if st is Px4State.TAKING_OFF:
            return Landed.TAKEOFF
        if st is Px4State.LANDING:
            return Landed.LANDING
        return Landed.IN_AIR

    def stream_age_s(self, t_s: float) -> float:
        """How long setpoints have streamed without a gap (0 when they have stopped)."""
        if t_s - self._last_sp_s > self.p.offboard_loss_s:
            return 0.0
        return max(0.0, t_s - self._stream_since_s)

    # -- inputs ---------------------------------------------------------------------------
    def receive_velocity(self, t_s: float, *, v_w_mps: _Vec3 | None = None,
                         v_b_mps: _Vec3 | None = None, yaw_rate_radps: float = 0.0,
                         yaw_w_rad: float = math.nan) -> None:
        """A velocity setpoint: world ENU (LOCAL_NED) or body FLU relative to the heading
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
        self._take_setpoint(t_s, None, v, float(yaw_w_rad), rate)

    def receive_position(self, t_s: float, p_w_m: _Vec3, *, v_ff_w_mps: _Vec3 | None = None,
                         yaw_w_rad: float = math.nan, yaw_rate_radps: float = 0.0) -> None:
        """A position setpoint (world ENU, m), with an optional velocity feed-forward (m/s)
        and a yaw (rad) or yaw rate (rad/s) target: flown by a P loop with the speed limits."""
        p = tuple(float(c) for c in p_w_m)
        v = (0.0, 0.0, 0.0) if v_ff_w_mps is None else tuple(float(c) for c in v_ff_w_mps)
        if not all(math.isfinite(c) for c in (*p, *v)):
            return
        rate = float(yaw_rate_radps) if math.isfinite(yaw_rate_radps) else 0.0
        self._take_setpoint(t_s, p, v, float(yaw_w_rad), rate)  # type: ignore[arg-type]

    def _take_setpoint(self, t_s: float, p: _Vec3 | None, v: _Vec3, yaw: float,
                       rate: float) -> None:
        if t_s - self._last_sp_s > 1.0 / SETPOINT_MIN_RATE_HZ:
            self._stream_since_s = t_s
        self._last_sp_s = t_s
        self._sp_p_w = p
        self._sp_v_w = v
        self._sp_yaw = yaw
        self._sp_r = rate
        self.setpoints_received += 1

    def set_params(self, **changes: object) -> None:
        """Change parameters in flight (a PARAM_SET): validated like the constructor's."""
        self.p = dataclasses.replace(self.p, **changes)  # type: ignore[arg-type]

    def position_valid(self, t_s: float) -> bool:
        """Whether the estimator has a position: external vision fused recently."""
        return t_s - self._last_mocap_s <= self.p.mocap_timeout_s

    def notice(self, t_s: float, severity: Severity, text: str) -> None:
        self.notices.append((t_s, severity, text))
        del self.notices[:-64]          # bounded: nobody may be listening

    def receive_mocap(self, t_s: float) -> None:
        """An external position was fused (the position estimate the arming check wants)."""
        self._last_mocap_s = t_s

    receive_vision = receive_mocap

    def arm(self, t_s: float) -> CommandReply:
        if self.armed:
            return _OK
        if self.state is Px4State.FALLING:
            return _denied("falling")
        if self.arming_refusal:
            self.notice(t_s, Severity.CRITICAL, f"Arming denied: {self.arming_refusal}")
            return _denied(self.arming_refusal)
        if self.p.require_mocap_to_arm and not self.position_valid(t_s):
            self.notice(t_s, Severity.CRITICAL, "Arming denied: no external vision position")
            return _later("no position estimate (no external vision fused)")
        self.notice(t_s, Severity.INFO, "Armed by external command")
        self.crashed = False
        self._ground_since_s = t_s
        self._flown = not self.on_ground
        self._enter_hold()
        return _OK

    def disarm(self, t_s: float, force: bool = False) -> CommandReply:
        if not self.armed:
            return _OK
        if not self.on_ground and self.state is not Px4State.FALLING:
            if not force:
                return _denied("in the air (force to stop the motors)")
            self.state = Px4State.FALLING
            return _OK
        self.state = Px4State.DISARMED
        return _OK

    def request_offboard(self, t_s: float) -> CommandReply:
        if not self.armed:
            return _later("not armed")
        age = self.stream_age_s(t_s)
        if age < self.p.offboard_warmup_s:
            self.notice(t_s, Severity.CRITICAL, "Switching to Offboard is currently not available")
            return _later(f"offboard setpoints for {age:.2f} s, need {self.p.offboard_warmup_s:g}"
                          f" s at > {SETPOINT_MIN_RATE_HZ:g} Hz")
        self.state = Px4State.OFFBOARD
        self.nav = Px4Nav.OFFBOARD
        return _OK

    def hold(self, t_s: float, nav: Px4Nav = Px4Nav.LOITER) -> CommandReply:
        """AUTO.LOITER (Hold), or POSCTL with ``nav``: both hold the position here."""
        if self.state is Px4State.FALLING:
            return _denied("falling")
        if self.armed and not self.position_valid(t_s) and self.p.position_loss_failsafe:
            return _denied("no local position estimate")
        if self.armed:
            self._enter_hold()
        self.nav = nav
        return _OK

    def takeoff(self, t_s: float, altitude_m: float | None = None) -> CommandReply:
        """Climb to ``altitude_m`` above the ground (None: the configured takeoff altitude)."""
        if not self.armed:
            return _denied("not armed")
        if not self.on_ground:
            return _denied("already in the air")
        alt = self.p.takeoff_altitude_m if altitude_m is None else float(altitude_m)
        if not math.isfinite(alt) or alt <= 0.0:
            return _denied(f"takeoff altitude {alt:g} m is not above the ground")
        self._takeoff_alt_m = alt
        self._hold_p = (self.x_w_m, self.y_w_m, alt)
        self.state = Px4State.TAKING_OFF
        self.nav = Px4Nav.TAKEOFF
        return _OK

    def land(self, t_s: float) -> CommandReply:
        if self.state is Px4State.FALLING:
            return _denied("falling")
        if self.armed and not self.on_ground:
            self._hold_p = (self.x_w_m, self.y_w_m, 0.0)
            self.state = Px4State.LANDING
        elif self.armed:
            self._enter_hold()   # already down: stay landed, motors idle
        self.nav = Px4Nav.LAND
        return _OK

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

    def _enter_hold(self) -> None:
        self._hold_p = (self.x_w_m, self.y_w_m, max(0.0, self.z_w_m))
        self.state = Px4State.ARMED
        self.nav = Px4Nav.LOITER

    def _hold_velocity(self) -> _Vec3:
        k, lim = self.p.pos_gain_per_s, self.p.hold_speed_max_mps
        hx, hy, hz = self._hold_p
        return (_clamp(k * (hx - self.x_w_m), -lim, lim), _clamp(k * (hy - self.y_w_m), -lim, lim),
                _clamp(k * (hz - self.z_w_m), -lim, lim))

    def _offboard_reference(self) -> tuple[_Vec3, float]:
        """The setpoint's velocity (world, m/s) and yaw rate (rad/s): a position target
        through the P loop plus its feed-forward; a yaw target through the yaw P loop."""
        p = self.p
        vx, vy, vz = self._sp_v_w
        if self._sp_p_w is not None:
            k = p.pos_gain_per_s
            tx, ty, tz = self._sp_p_w
            vx += k * (tx - self.x_w_m)
            vy += k * (ty - self.y_w_m)
            vz += k * (tz - self.z_w_m)
        if math.isfinite(self._sp_yaw):
            r = p.yaw_gain_per_s * wrap_to_pi(self._sp_yaw - self.yaw_w_rad)
        else:
            r = self._sp_r
        return (vx, vy, vz), _clamp(r, -p.yaw_rate_max_radps, p.yaw_rate_max_radps)

    def _reference(self) -> tuple[_Vec3, float]:
        """Velocity reference (world, m/s) and yaw-rate reference (rad/s) of this state."""
        p = self.p
        st = self.state
        if st is Px4State.OFFBOARD:
            (vx, vy, vz), r = self._offboard_reference()
        elif st is Px4State.TAKING_OFF:
            vx, vy, _ = self._hold_velocity()
            vz = _clamp(p.pos_gain_per_s * (self._takeoff_alt_m - self.z_w_m),
                        _TAKEOFF_MIN_SPEED_MPS, p.takeoff_speed_mps)
            r = 0.0
        elif st is Px4State.LANDING:
            vx, vy, _ = self._hold_velocity()
            vz, r = -p.land_speed_mps, 0.0
        else:
            (vx, vy, vz), r = self._hold_velocity(), 0.0
        speed = math.hypot(vx, vy)
        if speed > p.v_max_xy_mps:
            vx, vy = vx * p.v_max_xy_mps / speed, vy * p.v_max_xy_mps / speed
        return (vx, vy, _clamp(vz, -p.v_max_down_mps, p.v_max_up_mps)), r

    def _substep(self, dt: float) -> None:
        p = self.p
        t = self.t_s
        st = self.state
        if st is Px4State.FALLING:
            self._fall(dt)
            return
        if st is Px4State.DISARMED:
            self._pin_to_ground()
            return
        if st is Px4State.OFFBOARD and t - self._last_sp_s > p.offboard_loss_s:
            self._offboard_lost(t)
            st = self.state
        if (p.position_loss_failsafe and not self.on_ground and st is not Px4State.LANDING
                and not self.position_valid(t)):
            self._position_lost(t)
            st = self.state
        if st is Px4State.TAKING_OFF and self.z_w_m >= self._takeoff_alt_m - _TAKEOFF_DONE_M:
            self._enter_hold()
            st = self.state
        (vx_ref, vy_ref, vz_ref), r_ref = self._reference()
        if self.on_ground and vz_ref <= 0.0 and st is not Px4State.TAKING_OFF:
            self._pin_to_ground()
            limit = p.disarm_after_landing_s if self._flown else p.disarm_preflight_s
            if t - self._ground_since_s > limit:
                self.state = Px4State.DISARMED
            return
        if self.on_ground:
            self._flown = True
        # horizontal: the velocity servo with drag feed-forward and the wind estimate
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
        if self.z_w_m <= 0.0:
            self._touch_down(t)

    def _offboard_lost(self, t_s: float) -> None:
        self.failsafes += 1
        if self.p.offboard_loss_lands and not self.on_ground:
            self.notice(t_s, Severity.WARNING, "Failsafe: no offboard, landing")
            self._hold_p = (self.x_w_m, self.y_w_m, 0.0)
            self.state = Px4State.LANDING
            self.nav = Px4Nav.LAND
        else:
            self.notice(t_s, Severity.WARNING, "Failsafe: no offboard, holding")
            self._enter_hold()

    def _position_lost(self, t_s: float) -> None:
        """PX4 without a local position in the air: the failsafe descends (Land mode without
        position control; here: landing with the horizontal velocity braked to zero)."""
        self.position_failsafes += 1
        self.notice(t_s, Severity.CRITICAL, "Failsafe: no local position, descending")
        self.state = Px4State.LANDING
        self.nav = Px4Nav.LAND
        self._hold_p = (self.x_w_m, self.y_w_m, 0.0)

    def _touch_down(self, t_s: float) -> None:
        self._pin_to_ground()
        self._ground_since_s = t_s
        if self.state is Px4State.LANDING:
            self.state = Px4State.ARMED       # landed; the mode stays AUTO.LAND, as on PX4
            self._hold_p = (self.x_w_m, self.y_w_m, 0.0)

    def _pin_to_ground(self) -> None:
        self.z_w_m = 0.0
        self.vx_w_mps = self.vy_w_mps = self.vz_w_mps = self.yaw_rate_radps = 0.0
        self.roll_left_rad = self.pitch_fwd_rad = 0.0

    def _fall(self, dt: float) -> None:
        if self.z_w_m <= 0.0:
            self._pin_to_ground()
            self.state = Px4State.DISARMED
            self.crashed = True
            return
        drag = self.p.drag_per_s
        self.vz_w_mps -= G_MPS2 * dt
        self.vx_w_mps -= drag * (self.vx_w_mps - self.wind_xy_w[0]) * dt
        self.vy_w_mps -= drag * (self.vy_w_mps - self.wind_xy_w[1]) * dt
        self.x_w_m += self.vx_w_mps * dt
        self.y_w_m += self.vy_w_mps * dt
        self.z_w_m = max(0.0, self.z_w_m + self.vz_w_mps * dt)
