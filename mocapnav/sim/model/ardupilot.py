"""An ArduCopter-like multicopter for the simulator: the PX4 model's airframe and onboard loops
(:class:`~mocapnav.sim.model.px4.Px4Vehicle`) with ArduCopter's modes and rules.

What differs from PX4 (ArduPilot Copter documentation: flight modes, GUIDED mode, "Non-GPS
navigation", pre-arm checks):

- Modes are ArduCopter's numbers (``custom_mode`` in HEARTBEAT and DO_SET_MODE):
  STABILIZE 0, GUIDED 4, LOITER 5, RTL 6, LAND 9, BRAKE 17 (others are refused). Disarmed,
  any of them may be chosen; armed, a mode that needs a position needs one.
- No position without an EKF origin: with external navigation and no GPS, ArduPilot's EKF
  has no origin until a ground station sends SET_GPS_GLOBAL_ORIGIN; until then, and while
  no external vision arrives, arming in a position mode fails with "Arm: Need Position
  Estimate" (MAV_RESULT_FAILED).
- GUIDED: armed on the ground it takes off only with NAV_TAKEOFF (param7: metres above
  home); velocity or position targets on the ground do not lift it. In the air it follows
  SET_POSITION_TARGET_LOCAL_NED (velocity, position, both; LOCAL_NED, LOCAL_OFFSET_NED,
  BODY_NED, BODY_OFFSET_NED), with no warm-up; a velocity target older than GUID_TIMEOUT
  (3 s) stops the vehicle, which then holds. Targets outside GUIDED are ignored.
- LAND (mode 9 or NAV_LAND) descends and disarms on touchdown; armed and idle on the ground
  for DISARM_DELAY (10 s) it disarms itself.
- Losing the external position in the air (EKF failsafe) switches to LAND.

States reuse :class:`~mocapnav.sim.model.px4.Px4State` (OFFBOARD stands for "GUIDED,
following a target"); :attr:`ArduCopterVehicle.copter_mode` is the mode the heartbeat reports.
"""

from __future__ import annotations

import math

from mocapnav.sim.model.px4 import (
    CommandReply,
    Px4Params,
    Px4State,
    Px4Vehicle,
    Severity,
    Verdict,
)

STABILIZE, GUIDED, LOITER, RTL, LAND, BRAKE = 0, 4, 5, 6, 9, 17
MODE_NAMES = {STABILIZE: "STABILIZE", GUIDED: "GUIDED", LOITER: "LOITER", RTL: "RTL",
              LAND: "LAND", BRAKE: "BRAKE"}
_NEEDS_POSITION = frozenset({GUIDED, LOITER, RTL, BRAKE})

GUIDED_TIMEOUT_S = 3.0
"""GUID_TIMEOUT: a GUIDED velocity target older than this stops the vehicle."""

DISARM_DELAY_S = 10.0
"""DISARM_DELAY: armed on the ground without taking off this long, the motors stop."""

NEED_POSITION = "Need Position Estimate"
"""ArduCopter's pre-arm failure without a position (prefixed "Arm: " on an arming attempt)."""


def ardupilot_params(**overrides: object) -> Px4Params:
    """The airframe constants with ArduCopter's timeouts (GUID_TIMEOUT, DISARM_DELAY)."""
    base: dict[str, object] = {
        "offboard_warmup_s": 0.0, "offboard_loss_s": GUIDED_TIMEOUT_S,
        "offboard_loss_lands": False, "disarm_preflight_s": DISARM_DELAY_S,
        "disarm_after_landing_s": 1.0,
    }
    base.update(overrides)
    return Px4Params(**base)  # type: ignore[arg-type]


def _failed(reason: str) -> CommandReply:
    return CommandReply(Verdict.FAILED, reason)


class ArduCopterVehicle(Px4Vehicle):
    """One simulated ArduCopter. Same interface as :class:`Px4Vehicle`, plus
    :meth:`set_mode`, :meth:`set_origin` and :attr:`copter_mode`."""

    def __init__(self, params: Px4Params | None = None,
                 p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw_w_rad: float = 0.0
                 ) -> None:
        super().__init__(params or ardupilot_params(), p_w_m, yaw_w_rad)
        self.copter_mode = STABILIZE
        self.origin: tuple[float, float, float] | None = None
        """The EKF origin (lat deg, lon deg, m AMSL), None until SET_GPS_GLOBAL_ORIGIN."""

    # -- position ---------------------------------------------------------------------------
    def set_origin(self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        """SET_GPS_GLOBAL_ORIGIN: taken once (ArduPilot ignores a second origin); True if
        this call set it."""
        if self.origin is not None:
            return False
        if not all(math.isfinite(v) for v in (lat_deg, lon_deg, alt_m)):
            return False
        self.origin = (float(lat_deg), float(lon_deg), float(alt_m))
        self.notice(t_s, Severity.INFO, "EKF3 IMU0 origin set")
        return True

    def position_valid(self, t_s: float) -> bool:
        return self.origin is not None and super().position_valid(t_s)

    # -- commands ---------------------------------------------------------------------------
    def arm(self, t_s: float) -> CommandReply:
        if self.armed:
            return CommandReply(Verdict.ACCEPTED)
        if self.state is Px4State.FALLING:
            return _failed("falling")
        if self.arming_refusal:
            self.notice(t_s, Severity.CRITICAL, f"Arm: {self.arming_refusal}")
            return _failed(self.arming_refusal)
        if self.copter_mode in _NEEDS_POSITION and not self.position_valid(t_s):
            self.notice(t_s, Severity.CRITICAL, f"Arm: {NEED_POSITION}")
            return _failed(NEED_POSITION if self.origin is not None
                           else f"{NEED_POSITION} (no EKF origin: SET_GPS_GLOBAL_ORIGIN)")
        self.notice(t_s, Severity.INFO, "Arming motors")
        self.crashed = False
        self._ground_since_s = t_s
        self._flown = not self.on_ground
        self._enter_hold()
        return CommandReply(Verdict.ACCEPTED)

    def disarm(self, t_s: float, force: bool = False) -> CommandReply:
        was = self.armed
        reply = super().disarm(t_s, force)
        if reply.accepted and was and not self.armed:
            self.notice(t_s, Severity.INFO, "Disarming motors")
        return reply

    def set_mode(self, t_s: float, mode: int) -> CommandReply:
        if mode not in MODE_NAMES:
            return _failed(f"mode {mode} not simulated")
        if self.state is Px4State.FALLING:
            return _failed("falling")
        if self.armed and mode in _NEEDS_POSITION and not self.position_valid(t_s):
            self.notice(t_s, Severity.WARNING, "Flight mode change failed")
            return _failed(f"{MODE_NAMES[mode]} requires position")
        self.copter_mode = mode
        if mode == LAND:
            return self._start_landing()
        if mode == RTL:
            # not modelled as a flight home: descend where it is (home is the start, indoors)
            return self._start_landing()
        if self.armed and self.state is not Px4State.DISARMED:
            self._enter_hold()
        return CommandReply(Verdict.ACCEPTED)

    def request_offboard(self, t_s: float) -> CommandReply:
        return self.set_mode(t_s, GUIDED)

    def hold(self, t_s: float, nav: object = None) -> CommandReply:
        return self.set_mode(t_s, LOITER)

    def takeoff(self, t_s: float, altitude_m: float | None = None) -> CommandReply:
        """NAV_TAKEOFF in GUIDED: climb to ``altitude_m`` above home (None: PILOT_TKOFF_ALT,
        here the takeoff_altitude_m parameter)."""
        if self.copter_mode != GUIDED:
            return _failed("takeoff only in GUIDED")
        if not self.armed:
            return _failed("not armed")
        if not self.on_ground:
            return _failed("already in the air")
        return super().takeoff(t_s, altitude_m)

    def land(self, t_s: float) -> CommandReply:
        self.copter_mode = LAND
        return self._start_landing()

    def _start_landing(self) -> CommandReply:
        if self.armed and not self.on_ground:
            self._hold_p = (self.x_w_m, self.y_w_m, 0.0)
            self.state = Px4State.LANDING
        elif self.armed:
            self._enter_hold()
        return CommandReply(Verdict.ACCEPTED)

    # -- targets ----------------------------------------------------------------------------
    def _take_setpoint(self, t_s: float, p: tuple[float, float, float] | None,
                       v: tuple[float, float, float], yaw: float, rate: float) -> None:
        if self.copter_mode != GUIDED:
            return                      # ArduCopter ignores targets outside GUIDED
        super()._take_setpoint(t_s, p, v, yaw, rate)
        if self.armed and not self.on_ground and self.state in (
                Px4State.ARMED, Px4State.TAKING_OFF, Px4State.OFFBOARD):
            self.state = Px4State.OFFBOARD   # a target ends the takeoff, as in GUIDED

    # -- hooks of the PX4 model ------------------------------------------------------------
    def _enter_hold(self) -> None:
        super()._enter_hold()           # PX4's model sets nav = LOITER; copter_mode stays

    def _offboard_lost(self, t_s: float) -> None:
        self._enter_hold()              # GUID_TIMEOUT: stop and hold, still in GUIDED

    def _position_lost(self, t_s: float) -> None:
        self.position_failsafes += 1
        self.notice(t_s, Severity.CRITICAL, "EKF Failsafe: changed to LAND Mode")
        self.copter_mode = LAND
        self._start_landing()

    def _touch_down(self, t_s: float) -> None:
        landing = self.state is Px4State.LANDING
        super()._touch_down(t_s)
        if landing:
            self.notice(t_s, Severity.INFO, "Land complete")
