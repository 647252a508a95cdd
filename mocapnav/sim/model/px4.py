"""A PX4-like multicopter for the simulator: the shared
:class:`~mocapnav.sim.model.multicopter.MulticopterDynamics` composed with PX4's commander rules
(:class:`Px4Commander`, a pure state machine).

Lifecycle (:class:`Px4State`) and the PX4 rules it follows::

    DISARMED --arm--> ARMED (hold: on the ground or in the air) --takeoff--> TAKING_OFF
    armed --offboard--> OFFBOARD       in the air --land--> LANDING --touchdown--> ARMED (landed)
    OFFBOARD, setpoints older than OFFBOARD_LOSS_S --> ARMED (hold) or LANDING (failsafe)
    armed on the ground too long --> DISARMED (auto-disarm)     force disarm in the air --> FALLING

- OFFBOARD is refused unless velocity setpoints have streamed faster than
  ``SETPOINT_MIN_RATE_HZ`` for ``OFFBOARD_WARMUP_S``.
- Arming is refused (TEMPORARILY_REJECTED, "Preflight Fail: ...") without a recent mocap
  pose (PX4 has no position estimate without one), for ``heading_settle_s`` after vision
  starts (the heading is not stable yet), and in Hold without a global origin; OFFBOARD may
  be chosen disarmed and then needs only the local position; and (DENIED) whenever
  :attr:`Px4Vehicle.arming_refusal` is set (a failed pre-arm check, for tests).
- In OFFBOARD on the ground the vehicle lifts off only when asked to climb.

The firmware source beside each rule names PX4 v1.14's file and function (paths under
``src/modules/``); the model follows the rule, not the implementation. Commands take the
simulator time ``t_s`` (the caller steps the vehicle to it first) and return a
:class:`CommandReply`.
"""

from __future__ import annotations

import enum
import math

from mocapnav.sim.model.commanding import (
    OK,
    SETPOINT_MIN_RATE_HZ,
    Body,
    CommandReply,
    GroundIdle,
    Guidance,
    Landed,
    Law,
    Notices,
    Severity,
    Target,
    TargetStream,
    Verdict,
    denied,
    later,
    on_ground,
)
from mocapnav.sim.model.multicopter import (
    OFFBOARD_LOSS_S,
    OFFBOARD_WARMUP_S,
    TAKEOFF_DONE_M,
    MulticopterDynamics,
    MulticopterParams,
)

__all__ = ["OFFBOARD_LOSS_S", "OFFBOARD_WARMUP_S", "SETPOINT_MIN_RATE_HZ", "CommandReply",
           "Landed", "Px4Commander", "Px4Nav", "Px4Params", "Px4State", "Px4Vehicle",
           "Severity", "Verdict"]

Px4Params = MulticopterParams
"""The PX4 vehicle's constants (the shared multicopter parameters, PX4 names beside them)."""


class Px4State(enum.Enum):
    """Where the vehicle is in its lifecycle (see the module docstring)."""

    DISARMED = "disarmed"
    ARMED = "armed"            # motors on, holding position: on the ground or in the air
    TAKING_OFF = "taking_off"
    OFFBOARD = "offboard"      # flying the companion's velocity setpoints
    LANDING = "landing"
    FALLING = "falling"        # force-disarmed in the air


_LAW = {Px4State.DISARMED: Law.OFF, Px4State.ARMED: Law.HOLD, Px4State.TAKING_OFF: Law.TAKEOFF,
        Px4State.OFFBOARD: Law.TRACK, Px4State.LANDING: Law.LAND, Px4State.FALLING: Law.FALL}
"""What the multicopter flies in each state."""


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


HEADING_SETTLE_S = 2.0
"""EKF2 declares its heading stable this long after external vision starts (with EV yaw
fused); before that every arming attempt is refused with "Preflight Fail: heading estimate
not stable" (commander/HealthAndArmingChecks/checks/estimatorCheck.cpp checkEstimatorStatus,
``heading_not_stable``). A real PX4 SITL took about 3 s."""

HEADING_UNSTABLE = "heading estimate not stable"
NO_GLOBAL_POSITION = "No valid global position estimate"
NO_LOCAL_POSITION = "No valid local position estimate"

_LOCAL_POSITION_MODES = sum(1 << n for n in (2, 3, 4, 5, 14, 17, 18, 19, 20, 21))
_GLOBAL_POSITION_MODES = sum(1 << n for n in (3, 4, 5, 17))
"""navigation_mode_group_t bits (bit n: PX4 nav_state n; POSCTL 2, MISSION 3, LOITER 4, RTL
5, OFFBOARD 14, TAKEOFF 17, LAND 18, FOLLOW 19, PRECLAND 20, ORBIT 21) of the multicopter
modes that need a local / a global position: the simulator's reading of PX4's mode
requirements, the first argument of the arming check event."""

_HEALTH_LOCAL_POSITION, _HEALTH_SYSTEM = 17, 20
"""health_component_t bit indices (src/lib/events/enums.json)."""

LOG_ERROR = 0x33          # events::Log::Error, internal the same
LOG_CRITICAL_INFO = 0x62  # {events::Log::Critical, events::LogInternal::Info}

CHECK_EVENTS = {
    # commander/HealthAndArmingChecks/checks/estimatorCheck.cpp checkEstimatorStatus
    HEADING_UNSTABLE: ("check_estimator_heading_not_stable", _LOCAL_POSITION_MODES,
                       _HEALTH_LOCAL_POSITION),
    # commander/HealthAndArmingChecks/checks/modeCheck.cpp ModeChecks::checkAndReport
    NO_GLOBAL_POSITION: ("check_modes_global_pos", _GLOBAL_POSITION_MODES, _HEALTH_SYSTEM),
    NO_LOCAL_POSITION: ("check_modes_local_pos", _LOCAL_POSITION_MODES, _HEALTH_SYSTEM),
}
"""The event PX4 sends for each failed check the model has: (name, modes, component)."""


CLIMB_DRIFT_PER_M = (0.3, 0.5)
"""Sideways drift per metre climbed in OFFBOARD with zero horizontal velocity setpoints: a
real PX4 (SITL, SIH physics) drifted 0.3-0.5 m on the way to 1 m."""

CLIMB_DRIFT_CEILING_M = 1.0
"""The drift happens on the way up to this height (lift-off and the first metre)."""


class ClimbDrift:
    """PX4's position controller in OFFBOARD with velocity setpoints only: no position is
    held (mc_pos_control's PositionControl tracks the velocity setpoint alone, position NaN),
    so the lift-off transient's lateral velocity error (thrust asymmetry, ground effect) is
    never pulled back and integrates into a sideways offset. Modelled as a velocity offset
    ``per_m`` times the climb rate, in the world direction ``heading_rad``, while climbing
    below ``CLIMB_DRIFT_CEILING_M``: ``per_m`` metres sideways per metre climbed."""

    def __init__(self, per_m: float, heading_rad: float) -> None:
        self.per_m = float(per_m)
        self.heading_rad = float(heading_rad)

    @classmethod
    def seeded(cls, rng) -> ClimbDrift:  # noqa: ANN001 - a numpy Generator
        """Drift size in CLIMB_DRIFT_PER_M and direction drawn from ``rng``."""
        lo, hi = CLIMB_DRIFT_PER_M
        return cls(float(rng.uniform(lo, hi)), float(rng.uniform(-math.pi, math.pi)))

    def velocity(self, z_m: float, vz_mps: float) -> tuple[float, float]:
        if not (0.0 < z_m < CLIMB_DRIFT_CEILING_M and vz_mps > 0.0):
            return (0.0, 0.0)
        s = self.per_m * vz_mps
        return (s * math.cos(self.heading_rad), s * math.sin(self.heading_rad))


class Px4Commander:
    """PX4's commander, navigator mode and failsafe rules for one vehicle: fed commands,
    setpoints and fused positions with the time, it keeps :attr:`state` and :attr:`nav` and
    tells the dynamics what to fly (:attr:`guidance`)."""

    def __init__(self, params: MulticopterParams | None = None) -> None:
        self.p = params or MulticopterParams()
        self._state = Px4State.DISARMED
        self.nav = Px4Nav.LOITER
        self.guidance = Guidance(Law.OFF, takeoff_alt_m=self.p.takeoff_altitude_m)
        self.stream = TargetStream()
        self.notices = Notices()
        self.events: list[tuple[float, str, int, bytes]] = []
        """What the commander reports as events (t_s, PX4 event name, log levels, arguments),
        drained by the MAVLink side (PX4's events::send); bounded like the notices."""
        self.idle = GroundIdle()
        self.crashed = False
        self.arming_refusal: str | None = None   # set it to make arming fail with this reason
        self.failsafes = 0                       # offboard-loss failsafes triggered
        self.position_failsafes = 0              # position-loss failsafes triggered
        self._last_mocap_s = -math.inf
        self._vision_since_s = math.inf          # when the current run of fusion started
        self.heading_settle_s = 0.0
        """The bare model arms at once; the MAVLink autopilot sets HEADING_SETTLE_S."""
        self.global_origin = True
        """Whether EKF2 has a global origin (GPS, or SET_GPS_GLOBAL_ORIGIN): Hold needs one
        (the bare model has one; the MAVLink autopilot says whether it has)."""
        self.climb_drift: ClimbDrift | None = None
        """The climb's sideways drift with velocity-only setpoints (None: the bare model
        climbs straight; the MAVLink autopilot sets a seeded one)."""

    @property
    def state(self) -> Px4State:
        return self._state

    @state.setter
    def state(self, state: Px4State) -> None:
        self._state = state
        self.guidance.law = _LAW[state]

    @property
    def armed(self) -> bool:
        return self._state not in (Px4State.DISARMED, Px4State.FALLING)

    def note(self, t_s: float, severity: Severity, text: str) -> None:
        self.notices.add(t_s, severity, text)

    # -- inputs ---------------------------------------------------------------------------
    def take_target(self, t_s: float, target: Target, body: Body) -> None:
        """An offboard setpoint: PX4 takes one in any state (it feeds the warm-up) and flies
        it in OFFBOARD (mavlink/mavlink_receiver.cpp handle_message_set_position_target_local_ned
        publishes trajectory_setpoint whatever the mode)."""
        self.stream.take(t_s)
        self.guidance.target = target

    def velocity_offset(self, body: Body) -> tuple[float, float]:
        """The drift of :class:`ClimbDrift` in OFFBOARD on velocity setpoints alone (a
        position setpoint is held: no drift)."""
        d = self.climb_drift
        if d is None or self._state is not Px4State.OFFBOARD \
                or self.guidance.target.p_w_m is not None:
            return (0.0, 0.0)
        return d.velocity(body.z_w_m, getattr(body, "vz_w_mps", 0.0))

    def fuse_position(self, t_s: float) -> None:
        if t_s - self._last_mocap_s > self.p.mocap_timeout_s:
            self._vision_since_s = t_s           # EV fusion (re)starts: the heading settles
        self._last_mocap_s = t_s

    # -- readiness --------------------------------------------------------------------------
    def system_status(self, t_s: float, body: Body) -> int:
        """mavlink/streams/HEARTBEAT.hpp: STANDBY disarmed, ACTIVE armed, CRITICAL in a
        failsafe (MAV_STATE numbers)."""
        if self.armed and (self.failsafes or self.position_failsafes) \
                and self._state is Px4State.LANDING:
            return 5
        return 4 if self.armed else 3

    def prearm_problem(self, t_s: float, body: Body) -> str | None:
        """The first failing health and arming check (commander/HealthAndArmingChecks:
        estimatorCheck.cpp for the local position and the heading, modeCheck.cpp for the
        intended mode's requirements: Hold needs a global position, OFFBOARD a local one),
        None when arming would pass."""
        if self.p.require_mocap_to_arm and not self.position_valid(t_s):
            return NO_LOCAL_POSITION
        if t_s - self._vision_since_s < self.heading_settle_s:
            return HEADING_UNSTABLE
        if self.nav is Px4Nav.LOITER and not self.global_origin:
            return NO_GLOBAL_POSITION
        return self.arming_refusal

    def prearm_report(self, t_s: float, body: Body) -> None:
        """PX4 reports its checks as events when they change; the model reports them at an
        arming attempt (:meth:`_report_check`), as the attempt's forced report does."""

    def _report_check(self, t_s: float, problem: str) -> None:
        """The failed check's event (arguments: modes uint32, health component uint8,
        HealthAndArmingChecks/Common.hpp Report::armingCheckFailure), then Commander::arm's
        "commander_arm_denied_resolve_failures"."""
        check = CHECK_EVENTS.get(problem)
        if check is not None:
            name, modes, component = check
            self.events.append((t_s, name, LOG_ERROR,
                                modes.to_bytes(4, "little") + bytes([component])))
        self.events.append((t_s, "commander_arm_denied_resolve_failures", LOG_CRITICAL_INFO,
                            b""))
        del self.events[:-64]

    def vision_fresh(self, t_s: float) -> bool:
        """External vision fused within EKF2's timeout."""
        return self.position_valid(t_s)

    def heading_settled(self, t_s: float) -> bool:
        """Vision fused long enough for EKF2's yaw to align (``heading_settle_s``)."""
        return self.position_valid(t_s) and t_s - self._vision_since_s >= self.heading_settle_s

    def position_valid(self, t_s: float) -> bool:
        """External vision fused within EKF2's timeout (ekf2: EV fusion times out, the local
        position then is invalid)."""
        return t_s - self._last_mocap_s <= self.p.mocap_timeout_s

    # -- commands -------------------------------------------------------------------------
    def arm(self, t_s: float, body: Body) -> CommandReply:
        """commander/Commander.cpp arm(): the health and arming checks must pass (checks/
        estimatorCheck.cpp: no local position without a fused external position)."""
        if self.armed:
            return OK
        if self._state is Px4State.FALLING:
            return denied("falling")
        if self.nav is Px4Nav.OFFBOARD and self.stream.stale(t_s, self.p.offboard_loss_s):
            self.nav = Px4Nav.LOITER            # offboard lost while disarmed: back to Hold
        if self.arming_refusal:
            self.note(t_s, Severity.CRITICAL, f"Arming denied: {self.arming_refusal}")
            return denied(self.arming_refusal)
        problem = self.prearm_problem(t_s, body)
        if problem is not None:
            # Commander.cpp handle_command VEHICLE_CMD_COMPONENT_ARM_DISARM: a failed check
            # is TEMPORARILY_REJECTED; the check prints "Preflight Fail: ..." and reports its
            # event (an arming attempt forces the report), then Commander::arm its denial
            self.note(t_s, Severity.CRITICAL, f"Preflight Fail: {problem}")
            self._report_check(t_s, problem)
            return later(problem)
        self.note(t_s, Severity.INFO, "Armed by external command")
        self.crashed = False
        self.idle.armed(t_s, body)
        if self.nav is Px4Nav.OFFBOARD:
            self.guidance.hold_here(body)       # on the ground it lifts only when asked
            self.state = Px4State.OFFBOARD
        else:
            self._hold(body)
        return OK

    def disarm(self, t_s: float, body: Body, force: bool = False) -> CommandReply:
        """commander/Commander.cpp disarm(): refused in the air unless forced (param2 21196,
        the motors stop and it falls)."""
        if not self.armed:
            return OK
        if not on_ground(body):
            if not force:
                return denied("in the air (force to stop the motors)")
            self.state = Px4State.FALLING
            return OK
        self.state = Px4State.DISARMED
        return OK

    def request_offboard(self, t_s: float) -> CommandReply:
        """commander/HealthAndArmingChecks/checks/offboardCheck.cpp: OFFBOARD is available
        only while setpoints stream (younger than COM_OF_LOSS_T); the warm-up is the
        offboard API's rule (a second of setpoints before switching). Disarmed it is taken
        as the mode to arm in (OFFBOARD needs a local position only, Hold a global one)."""
        if self._state is Px4State.FALLING:
            return denied("falling")
        age = self.stream.age_s(t_s, self.p.offboard_loss_s)
        if age < self.p.offboard_warmup_s:
            self.note(t_s, Severity.CRITICAL, "Switching to Offboard is currently not available")
            return later(f"offboard setpoints for {age:.2f} s, need {self.p.offboard_warmup_s:g}"
                         f" s at > {SETPOINT_MIN_RATE_HZ:g} Hz")
        if self.armed:            # disarmed, the mode is taken and flown once armed
            self.state = Px4State.OFFBOARD
        self.nav = Px4Nav.OFFBOARD
        return OK

    def hold(self, t_s: float, body: Body, nav: Px4Nav = Px4Nav.LOITER) -> CommandReply:
        """AUTO.LOITER (Hold), or POSCTL with ``nav``: both hold the position here; refused
        armed without a local position (ModeUtil/mode_requirements.cpp: both need one)."""
        if self._state is Px4State.FALLING:
            return denied("falling")
        if self.armed and not self.position_valid(t_s) and self.p.position_loss_failsafe:
            return denied("no local position estimate")
        if self.armed:
            self._hold(body)
        self.nav = nav
        return OK

    def takeoff(self, t_s: float, body: Body, altitude_m: float | None = None
                ) -> CommandReply:
        """navigator/takeoff.cpp: climb to ``altitude_m`` above the ground (None:
        MIS_TAKEOFF_ALT); only armed and on the ground."""
        if not self.armed:
            return denied("not armed")
        if not on_ground(body):
            return denied("already in the air")
        alt = self.p.takeoff_altitude_m if altitude_m is None else float(altitude_m)
        if not math.isfinite(alt) or alt <= 0.0:
            return denied(f"takeoff altitude {alt:g} m is not above the ground")
        self.guidance.takeoff_alt_m = alt
        self.guidance.hold_p_w_m = (body.x_w_m, body.y_w_m, alt)
        self.state = Px4State.TAKING_OFF
        self.nav = Px4Nav.TAKEOFF
        return OK

    def land(self, t_s: float, body: Body) -> CommandReply:
        """navigator/land.cpp: descend here; on the ground it stays landed, motors idle."""
        if self._state is Px4State.FALLING:
            return denied("falling")
        if self.armed and not on_ground(body):
            self._descend(body)
        elif self.armed:
            self._hold(body)
        self.nav = Px4Nav.LAND
        return OK

    # -- what the dynamics report, every substep ----------------------------------------------
    def tick(self, t_s: float, body: Body) -> None:
        """The commander's timers while the motors run."""
        p = self.p
        if self._state is Px4State.OFFBOARD and self.stream.stale(t_s, p.offboard_loss_s):
            self._offboard_lost(t_s, body)
        if (p.position_loss_failsafe and not on_ground(body)
                and self._state is not Px4State.LANDING and not self.position_valid(t_s)):
            self._position_lost(t_s, body)
        if (self._state is Px4State.TAKING_OFF
                and body.z_w_m >= self.guidance.takeoff_alt_m - TAKEOFF_DONE_M):
            self._hold(body)

    def idle_on_ground(self, t_s: float) -> None:
        """commander/Commander.cpp (auto-disarm): landed for COM_DISARM_LAND, or never
        taken off for COM_DISARM_PRFLT, the motors stop."""
        if self.idle.expired(t_s, self.p.disarm_after_landing_s, self.p.disarm_preflight_s):
            self.state = Px4State.DISARMED

    def lifted(self) -> None:
        self.idle.flown = True

    def touched_down(self, t_s: float, body: Body) -> None:
        """Landed: the mode stays AUTO.LAND, as on PX4; the auto-disarm clock starts."""
        self.idle.since_s = t_s
        if self._state is Px4State.LANDING:
            self.state = Px4State.ARMED
            self.guidance.hold_p_w_m = (body.x_w_m, body.y_w_m, 0.0)

    def crashed_down(self) -> None:
        self.state = Px4State.DISARMED
        self.crashed = True

    # -- rules ------------------------------------------------------------------------------
    def _hold(self, body: Body) -> None:
        self.guidance.hold_here(body)
        self._state = Px4State.ARMED
        self.nav = Px4Nav.LOITER

    def _descend(self, body: Body) -> None:
        self.guidance.descend_here(body)
        self._state = Px4State.LANDING

    def _offboard_lost(self, t_s: float, body: Body) -> None:
        """commander/failsafe/failsafe.cpp: offboard signal lost -> COM_OBL_RC_ACT
        (here: 5 Hold, or 4 Land)."""
        self.failsafes += 1
        if self.p.offboard_loss_lands and not on_ground(body):
            self.note(t_s, Severity.WARNING, "Failsafe: no offboard, landing")
            self._descend(body)
            self.nav = Px4Nav.LAND
        else:
            self.note(t_s, Severity.WARNING, "Failsafe: no offboard, holding")
            self._hold(body)

    def _position_lost(self, t_s: float, body: Body) -> None:
        """commander/failsafe/failsafe.cpp: in the air without a local position the failsafe
        descends (Land without position control; here: landing with the horizontal velocity
        braked to zero)."""
        self.position_failsafes += 1
        self.note(t_s, Severity.CRITICAL, "Failsafe: no local position, descending")
        self._descend(body)
        self.nav = Px4Nav.LAND


class Px4Vehicle(MulticopterDynamics):
    """One simulated PX4 multicopter: the shared dynamics flying a :class:`Px4Commander`.
    Command it with the methods below, advance it with :meth:`step_to`."""

    commander: Px4Commander

    def __init__(self, params: MulticopterParams | None = None,
                 p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw_w_rad: float = 0.0
                 ) -> None:
        super().__init__(Px4Commander(params), p_w_m, yaw_w_rad)

    @property
    def state(self) -> Px4State:
        return self.commander.state

    @property
    def nav(self) -> Px4Nav:
        return self.commander.nav

    def request_offboard(self, t_s: float) -> CommandReply:
        return self.commander.request_offboard(t_s)

    def hold(self, t_s: float, nav: Px4Nav = Px4Nav.LOITER) -> CommandReply:
        """AUTO.LOITER (Hold), or POSCTL with ``nav``: both hold the position here."""
        return self.commander.hold(t_s, self, nav)
