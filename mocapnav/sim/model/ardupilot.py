"""An ArduCopter-like multicopter for the simulator: the shared
:class:`~mocapnav.sim.model.multicopter.MulticopterDynamics` composed with ArduCopter's modes and
rules (:class:`ArduCopterCommander`, a pure state machine).

What differs from PX4 (ArduPilot Copter documentation: flight modes, GUIDED mode, "Non-GPS
navigation", pre-arm checks):

- Modes are ArduCopter's numbers (``custom_mode`` in HEARTBEAT and DO_SET_MODE):
  STABILIZE 0, ALT_HOLD 2, AUTO 3, GUIDED 4, LOITER 5, RTL 6, LAND 9, POSHOLD 16, BRAKE 17
  (others are refused; AUTO and POSHOLD hold where they are). Disarmed, any of them may be
  chosen (mode.cpp Copter::set_mode: ``ignore_checks = !motors->armed()``); armed, a mode that
  needs a position needs one.
- Boot and readiness: MAV_STATE_BOOT for ``boot_s``, then STANDBY (ACTIVE in the air); the
  pre-arm checks (:meth:`ArduCopterCommander.prearm_problem`) fail with "Gyros inconsistent"
  for ``settle_s`` after boot, then "VisOdom: not healthy" without external vision, "AHRS:
  waiting for home" without an origin and a position, "Need Position Estimate" in a mode that
  needs one; an arming attempt prints "Arm: <reason>" and is answered FAILED, and disarmed the
  first failure is printed as "PreArm: <reason>" every 30 s.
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

The firmware source beside each rule names Copter-4.5's file and function (paths under
``ArduCopter/``); the model follows the rule, not the implementation.
:attr:`ArduCopterCommander.copter_mode` is the mode the heartbeat reports, :class:`CopterState`
what the vehicle is doing in it.
"""

from __future__ import annotations

import enum
import math

from mocapnav.sim.model.commanding import (
    OK,
    Body,
    CommandReply,
    GroundIdle,
    Guidance,
    Law,
    Notices,
    Severity,
    Target,
    TargetStream,
    denied,
    failed,
    on_ground,
)
from mocapnav.sim.model.multicopter import (
    TAKEOFF_DONE_M,
    MulticopterDynamics,
    MulticopterParams,
)

STABILIZE, ALT_HOLD, AUTO, GUIDED, LOITER, RTL, LAND, POSHOLD, BRAKE = 0, 2, 3, 4, 5, 6, 9, 16, 17
MODE_NAMES = {STABILIZE: "STABILIZE", ALT_HOLD: "ALT_HOLD", AUTO: "AUTO", GUIDED: "GUIDED",
              LOITER: "LOITER", RTL: "RTL", LAND: "LAND", POSHOLD: "POSHOLD", BRAKE: "BRAKE"}
_NEEDS_POSITION = frozenset({AUTO, GUIDED, LOITER, RTL, POSHOLD, BRAKE})
"""Modes whose requires_GPS() is true (mode.h, each mode's class); ALT_HOLD needs none."""

BOOT_S = 1.0
"""ArduCopter reports MAV_STATE_BOOT until its initialisation is done (GCS_Mavlink.cpp
GCS_MAVLINK_Copter::vehicle_system_status: ``!copter.ap.initialised``)."""

SETTLE_S = 3.0
"""After boot the IMUs settle: until then every arming attempt fails with "Gyros
inconsistent" (AP_Arming.cpp AP_Arming::ins_checks, ``ins.gyros_consistent``). Real
ArduCopter SITL needs 20-60 s; the simulator's default is short so tests stay quick, and a
test may set :attr:`ArduCopterCommander.settle_s` to the real length."""

GYROS_INCONSISTENT = "Gyros inconsistent"
VISODOM_UNHEALTHY = "VisOdom: not healthy"
WAITING_FOR_HOME = "AHRS: waiting for home"
PREARM_DISPLAY_PERIOD_S = 30.0
"""AP_Arming.cpp AP_Arming::update: disarmed, the pre-arm checks are run and their first
failure printed ("PreArm: ...") every PREARM_DISPLAY_PERIOD (30 s)."""

GUIDED_TIMEOUT_S = 3.0
"""GUID_TIMEOUT: a GUIDED velocity target older than this stops the vehicle."""

DISARM_DELAY_S = 10.0
"""DISARM_DELAY: armed on the ground without taking off this long, the motors stop."""

NEED_POSITION = "Need Position Estimate"
"""ArduCopter's pre-arm failure without a position (prefixed "Arm: " on an arming attempt)."""


def ardupilot_params(**overrides: object) -> MulticopterParams:
    """The airframe constants with ArduCopter's timeouts (GUID_TIMEOUT, DISARM_DELAY)."""
    base: dict[str, object] = {
        "offboard_warmup_s": 0.0, "offboard_loss_s": GUIDED_TIMEOUT_S,
        "offboard_loss_lands": False, "disarm_preflight_s": DISARM_DELAY_S,
        "disarm_after_landing_s": 1.0,
    }
    base.update(overrides)
    return MulticopterParams(**base)  # type: ignore[arg-type]


class CopterState(enum.Enum):
    """What the copter is doing in its mode."""

    DISARMED = "disarmed"
    HOLDING = "holding"          # armed: idle on the ground, or stopped in the air
    TAKING_OFF = "taking_off"    # GUIDED, climbing after NAV_TAKEOFF
    FOLLOWING = "following"      # GUIDED, flying the last target
    LANDING = "landing"          # LAND (or RTL, which lands where it is indoors)
    FALLING = "falling"          # force-disarmed in the air


_LAW = {CopterState.DISARMED: Law.OFF, CopterState.HOLDING: Law.HOLD,
        CopterState.TAKING_OFF: Law.TAKEOFF, CopterState.FOLLOWING: Law.TRACK,
        CopterState.LANDING: Law.LAND, CopterState.FALLING: Law.FALL}


class ArduCopterCommander:
    """ArduCopter's arming, mode and failsafe rules for one vehicle: fed commands, targets,
    fused positions and the EKF origin with the time, it keeps :attr:`copter_mode` and
    :attr:`state` and tells the dynamics what to fly (:attr:`guidance`)."""

    def __init__(self, params: MulticopterParams | None = None) -> None:
        self.p = params or ardupilot_params()
        self._state = CopterState.DISARMED
        self.copter_mode = STABILIZE
        self.origin: tuple[float, float, float] | None = None
        """The EKF origin (lat deg, lon deg, m AMSL), None until SET_GPS_GLOBAL_ORIGIN."""
        self.guidance = Guidance(Law.OFF, takeoff_alt_m=self.p.takeoff_altitude_m)
        self.stream = TargetStream()
        self.notices = Notices()
        self.idle = GroundIdle()
        self.crashed = False
        self.arming_refusal: str | None = None
        self.failsafes = 0                        # GUID_TIMEOUT stops are no failsafe
        self.position_failsafes = 0               # EKF failsafes
        self._last_mocap_s = -math.inf
        self.boot_s = 0.0
        self.settle_s = 0.0
        self.external_nav = False
        """VISO_TYPE set: VisOdom and AHRS home are pre-arm checks. The bare model arms at
        once without them; the MAVLink autopilot sets these (BOOT_S, SETTLE_S, True)."""
        self.home_set = False
        self._ext_nav_announced = False
        """AHRS home: set once the EKF has an origin and a position (AP_AHRS::update_home)."""
        self._prearm_shown_s = -math.inf

    @property
    def state(self) -> CopterState:
        return self._state

    @state.setter
    def state(self, state: CopterState) -> None:
        self._state = state
        self.guidance.law = _LAW[state]

    @property
    def armed(self) -> bool:
        return self._state not in (CopterState.DISARMED, CopterState.FALLING)

    def note(self, t_s: float, severity: Severity, text: str) -> None:
        self.notices.add(t_s, severity, text)

    # -- position ---------------------------------------------------------------------------
    def set_origin(self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        """SET_GPS_GLOBAL_ORIGIN: taken once (GCS_Mavlink.cpp handle_set_gps_global_origin
        -> AP_AHRS::set_origin, which the EKF refuses once it has one); True if this call
        set it."""
        if self.origin is not None:
            return False
        if not all(math.isfinite(v) for v in (lat_deg, lon_deg, alt_m)):
            return False
        self.origin = (float(lat_deg), float(lon_deg), float(alt_m))
        self.note(t_s, Severity.INFO, "EKF3 IMU0 origin set")
        self._update_home(t_s)
        return True

    def fuse_position(self, t_s: float) -> None:
        if t_s - self._last_mocap_s > self.p.mocap_timeout_s:
            self._ext_nav_announced = False
        self._last_mocap_s = t_s
        if self.external_nav and self.origin is not None and not self._ext_nav_announced:
            self._ext_nav_announced = True
            self.note(t_s, Severity.INFO, "EKF3 IMU0 is using external nav data")
        self._update_home(t_s)

    def _update_home(self, t_s: float) -> None:
        if not self.home_set and self.position_valid(t_s):
            self.home_set = True
            self.note(t_s, Severity.INFO, "Field Elevation Set: 0m")

    # -- readiness --------------------------------------------------------------------------
    def system_status(self, t_s: float, body: Body) -> int:
        """GCS_Mavlink.cpp GCS_MAVLINK_Copter::vehicle_system_status: BOOT until initialised,
        CRITICAL in a failsafe, STANDBY landed (land_complete), ACTIVE in the air
        (MAV_STATE numbers)."""
        if t_s < self.boot_s:
            return 1                                   # MAV_STATE_BOOT
        if self.position_failsafes and self.armed and self._state is CopterState.LANDING:
            return 5                                   # MAV_STATE_CRITICAL
        if not self.armed or on_ground(body):
            return 3                                   # MAV_STATE_STANDBY
        return 4                                       # MAV_STATE_ACTIVE

    def prearm_problem(self, t_s: float, body: Body) -> str | None:
        """The first failing pre-arm check, in AP_Arming.cpp AP_Arming::pre_arm_checks'
        order (ins_checks, visodom_checks, then AP_Arming_Copter.cpp's ahrs home and
        mandatory_position_checks), None when arming would pass."""
        if t_s < self.settle_s:
            return GYROS_INCONSISTENT
        if self.external_nav and t_s - self._last_mocap_s > self.p.mocap_timeout_s:
            return VISODOM_UNHEALTHY
        if self.external_nav and not self.home_set:
            return WAITING_FOR_HOME
        if self.copter_mode in _NEEDS_POSITION and not self.position_valid(t_s):
            return NEED_POSITION
        return self.arming_refusal

    def prearm_report(self, t_s: float, body: Body) -> None:
        """AP_Arming::update: disarmed, print the first pre-arm failure every 30 s."""
        if self.armed or t_s < self.boot_s or t_s - self._prearm_shown_s < PREARM_DISPLAY_PERIOD_S:
            return
        problem = self.prearm_problem(t_s, body)
        if problem is not None:
            self._prearm_shown_s = t_s
            self.note(t_s, Severity.CRITICAL, f"PreArm: {problem}")

    def vision_fresh(self, t_s: float) -> bool:
        """External navigation (VISO_TYPE) fused within the EKF's timeout."""
        return self.external_nav and t_s - self._last_mocap_s <= self.p.mocap_timeout_s

    def position_valid(self, t_s: float) -> bool:
        """A position needs the EKF origin and external navigation fused recently."""
        return (self.origin is not None
                and t_s - self._last_mocap_s <= self.p.mocap_timeout_s)

    def velocity_offset(self, body: Body) -> tuple[float, float]:
        """No tracking error modelled: GUIDED holds the take-off point itself."""
        return (0.0, 0.0)

    def take_target(self, t_s: float, target: Target, body: Body) -> None:
        """GCS_Mavlink.cpp handle_message_set_position_target_local_ned: ignored unless the
        mode is GUIDED; in the air a target ends the takeoff (mode_guided.cpp)."""
        if self.copter_mode != GUIDED:
            return
        self.stream.take(t_s)
        self.guidance.target = target
        if self.armed and not on_ground(body) and self._state in (
                CopterState.HOLDING, CopterState.TAKING_OFF, CopterState.FOLLOWING):
            self.state = CopterState.FOLLOWING

    # -- commands ---------------------------------------------------------------------------
    def arm(self, t_s: float, body: Body) -> CommandReply:
        """AP_Arming.cpp AP_Arming::arm -> pre_arm_checks(true) and arm_checks: the first
        failing check (:meth:`prearm_problem`) refuses with MAV_RESULT_FAILED."""
        if self.armed:
            return OK
        if self._state is CopterState.FALLING:
            return failed("falling")
        problem = self.prearm_problem(t_s, body)
        if problem is not None:
            # GCS_Common.cpp handle_command_component_arm_disarm -> AP_Arming::arm: the
            # checks report with the "Arm: " prefix and the answer is MAV_RESULT_FAILED
            self.note(t_s, Severity.CRITICAL, f"Arm: {problem}")
            if problem == NEED_POSITION and self.origin is None:
                return failed(f"{NEED_POSITION} (no EKF origin: SET_GPS_GLOBAL_ORIGIN)")
            return failed(problem)
        self.note(t_s, Severity.INFO, "Arming motors")
        self.crashed = False
        self.idle.armed(t_s, body)
        self._hold(body)
        return OK

    def disarm(self, t_s: float, body: Body, force: bool = False) -> CommandReply:
        """GCS_Mavlink.cpp handle_command_component_arm_disarm: in the air only forced
        (21196), and then the motors stop."""
        if not self.armed:
            return OK
        if not on_ground(body):
            if not force:
                # AP_Arming_Copter.cpp AP_Arming_Copter::disarm: a MAVLink disarm is refused
                # unless landed (ap.land_complete); the ack is FAILED
                return failed("not landed (force to stop the motors)")
            self.state = CopterState.FALLING
        else:
            self.state = CopterState.DISARMED
        self.note(t_s, Severity.INFO, "Disarming motors")
        return OK

    def set_mode(self, t_s: float, body: Body, mode: int) -> CommandReply:
        """mode.cpp Copter::set_mode: unknown modes fail; armed, a mode that requires a
        position fails without one ("Flight mode change failed")."""
        if mode not in MODE_NAMES:
            return failed(f"mode {mode} not simulated")
        if self._state is CopterState.FALLING:
            return failed("falling")
        if self.armed and mode in _NEEDS_POSITION and not self.position_valid(t_s):
            self.note(t_s, Severity.WARNING, "Flight mode change failed")
            return failed(f"{MODE_NAMES[mode]} requires position")
        self.copter_mode = mode
        if mode in (LAND, RTL):
            # RTL is not modelled as a flight home: it descends where it is (home is the
            # start, indoors)
            return self._start_landing(body)
        if self.armed:
            self._hold(body)
        return OK

    def takeoff(self, t_s: float, body: Body, altitude_m: float | None = None
                ) -> CommandReply:
        """NAV_TAKEOFF (mode_guided.cpp ModeGuided::do_user_takeoff_start via
        Mode::do_user_takeoff): only in GUIDED, armed, on the ground; climb to ``altitude_m``
        above home (None: PILOT_TKOFF_ALT, here the takeoff_altitude_m parameter)."""
        if self.copter_mode != GUIDED:
            return failed("takeoff only in GUIDED")
        if not self.armed:
            return failed("not armed")
        if not on_ground(body):
            return failed("already in the air")
        alt = self.p.takeoff_altitude_m if altitude_m is None else float(altitude_m)
        if not math.isfinite(alt) or alt <= 0.0:
            return denied(f"takeoff altitude {alt:g} m is not above the ground")
        self.guidance.takeoff_alt_m = alt
        self.guidance.hold_p_w_m = (body.x_w_m, body.y_w_m, alt)
        self.state = CopterState.TAKING_OFF
        return OK

    def land(self, t_s: float, body: Body) -> CommandReply:
        """NAV_LAND: switch to LAND (GCS_Mavlink.cpp handle_command_long -> set_mode(LAND))."""
        self.copter_mode = LAND
        return self._start_landing(body)

    # -- what the dynamics report, every substep ----------------------------------------------
    def tick(self, t_s: float, body: Body) -> None:
        p = self.p
        if self._state is CopterState.FOLLOWING and self.stream.stale(t_s, p.offboard_loss_s):
            self._hold(body)      # mode_guided.cpp: a target older than GUID_TIMEOUT stops
        if (p.position_loss_failsafe and not on_ground(body)
                and self._state is not CopterState.LANDING and not self.position_valid(t_s)):
            self._position_lost(t_s, body)
        if (self._state is CopterState.TAKING_OFF
                and body.z_w_m >= self.guidance.takeoff_alt_m - TAKEOFF_DONE_M):
            self._hold(body)

    def idle_on_ground(self, t_s: float) -> None:
        """motors.cpp Copter::auto_disarm_check: landed and idle for DISARM_DELAY (after a
        landing, the LAND mode's own disarm: mode_land.cpp, after touchdown)."""
        if self.idle.expired(t_s, self.p.disarm_after_landing_s, self.p.disarm_preflight_s):
            self.state = CopterState.DISARMED

    def lifted(self) -> None:
        self.idle.flown = True

    def touched_down(self, t_s: float, body: Body) -> None:
        self.idle.since_s = t_s
        if self._state is CopterState.LANDING:
            self.state = CopterState.HOLDING
            self.guidance.hold_p_w_m = (body.x_w_m, body.y_w_m, 0.0)
            self.note(t_s, Severity.INFO, "Land complete")

    def crashed_down(self) -> None:
        self.state = CopterState.DISARMED
        self.crashed = True

    # -- rules ------------------------------------------------------------------------------
    def _hold(self, body: Body) -> None:
        self.guidance.hold_here(body)
        self._state = CopterState.HOLDING

    def _start_landing(self, body: Body) -> CommandReply:
        if self.armed and not on_ground(body):
            self.guidance.descend_here(body)
            self._state = CopterState.LANDING
        elif self.armed:
            self._hold(body)
        return OK

    def _position_lost(self, t_s: float, body: Body) -> None:
        """ekf_check.cpp failsafe_ekf_event: the EKF failsafe switches to LAND."""
        self.position_failsafes += 1
        self.note(t_s, Severity.CRITICAL, "EKF Failsafe: changed to LAND Mode")
        self.copter_mode = LAND
        self._start_landing(body)


class ArduCopterVehicle(MulticopterDynamics):
    """One simulated ArduCopter: the shared dynamics flying an :class:`ArduCopterCommander`.
    The same interface as :class:`~mocapnav.sim.model.px4.Px4Vehicle` where the firmware
    agree, plus :meth:`set_mode`, :meth:`set_origin`, :attr:`copter_mode`, :attr:`origin`."""

    commander: ArduCopterCommander

    def __init__(self, params: MulticopterParams | None = None,
                 p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw_w_rad: float = 0.0
                 ) -> None:
        super().__init__(ArduCopterCommander(params), p_w_m, yaw_w_rad)

    @property
    def state(self) -> CopterState:
        return self.commander.state

    @property
    def copter_mode(self) -> int:
        return self.commander.copter_mode

    @property
    def origin(self) -> tuple[float, float, float] | None:
        return self.commander.origin

    def set_origin(self, t_s: float, lat_deg: float, lon_deg: float, alt_m: float) -> bool:
        return self.commander.set_origin(t_s, lat_deg, lon_deg, alt_m)

    def set_mode(self, t_s: float, mode: int) -> CommandReply:
        return self.commander.set_mode(t_s, self, mode)

    def request_offboard(self, t_s: float) -> CommandReply:
        """The companion's "fly my targets": GUIDED."""
        return self.set_mode(t_s, GUIDED)

    def hold(self, t_s: float, nav: object = None) -> CommandReply:
        return self.set_mode(t_s, LOITER)
