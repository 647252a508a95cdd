"""The command sequences as transition tables: their vocabulary, the rows both flavours share
and the requests that start a sequence (the engine is :mod:`.sequencer`).

A flavour's sequences are a :class:`FlightTable`: the *phases* (each reports a
:class:`SessionState` on entry, may do entry actions, then waits on one *step*) and the *rows*
``(phase, outcome) -> actions, next phase``. Everything that moves the session from one phase
to the next is a row; the engine (:class:`~.sequencer.Sequencer`) only looks rows up. The steps:

- :class:`Command`: one COMMAND_LONG through the exchange engine; outcomes ACCEPTED / REFUSED
  (refused or unanswered: the :class:`~mocapnav.codecs.mavlink.exchange.CommandError`);
- :class:`Wait`: until a condition holds (DONE) or a deadline passes (ELAPSED; without a
  condition, a plain delay);
- :class:`Check`: a condition decided at once, YES / NO;
- ``None``: the phase rests until the next request.

A request (:data:`REQUEST_ROWS`: action, the states it is taken in, first phase) abandons the
running sequence and starts another. The rows shared by both flavours (landing, disarming,
the emergency stop, failure) are :data:`COMMON_ROWS`; the take-off sequences are in
:mod:`.px4_sequence` and :mod:`.ardupilot_sequence`.

A new rule is a new row (and, if it waits on something new, a phase): readiness before arming
is the ``Wait(ready)`` phase READY before ARMING, whose condition reads the
:class:`~mocapnav.codecs.mavlink.vehicle_view.VehicleView`; a table that does not name every
outcome of every phase is refused when it is built (:class:`FlightTable`).

Arming (shared: READY, ARMING, ARM_RETRY_CHECK, ARM_BACKOFF, ARM_GIVE_UP): wait until the
vehicle is ready (booted, SYS_STATUS pre-arm bit healthy), at most ARM_RETRY_S (then ask
anyway: the refusal says why), arm; a refusal
that may pass later (ArduPilot's FAILED with a "PreArm:"/"Arm:" STATUSTEXT, GCS_Common.cpp
``handle_command_component_arm_disarm`` -> AP_Arming::arm; PX4's TEMPORARILY_REJECTED,
Commander.cpp ``handle_command`` VEHICLE_CMD_COMPONENT_ARM_DISARM -> arm()) is asked again
every ARM_RETRY_S until ``arm_timeout_s``; then the failure quotes the vehicle's own reason.

Landing (shared): NAV_LAND, wait for the vehicle's landed state (EXTENDED_SYS_STATE), then for
its own disarm (ArduCopter's LAND disarms on land_complete, mode_land.cpp ModeLand::run; PX4's
auto-disarm COM_DISARM_LAND, Commander.cpp) for AUTO_DISARM_WAIT_S; only then a disarm of ours,
and the session is IDLE only when a heartbeat says disarmed.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol, TypeAlias

from mocapnav.codecs.mavlink.constants import FORCE_ARM_MAGIC, MavCmd
from mocapnav.codecs.mavlink.deadlines import reached
from mocapnav.codecs.mavlink.exchange import CommandError, CommandExchange, CommandResult
from mocapnav.codecs.mavlink.peers import CompanionEndpoint
from mocapnav.codecs.mavlink.session_events import Outbox, SessionState
from mocapnav.codecs.mavlink.streams import Streams
from mocapnav.codecs.mavlink.vehicle_view import VehicleView
from mocapnav.core.types import LinkAction
from mocapnav.errors import LinkError

CONNECT_TIMEOUT_S = 5.0
"""A takeoff waits this long for the vehicle's first heartbeat before giving up."""

CLIMB_SPEED_MPS = 0.5
"""Takeoff climb rate in OFFBOARD: an indoor rate, slowed near the top (CLIMB_GAIN_PER_S)."""

CLIMB_GAIN_PER_S = 1.0
CLIMB_MIN_SPEED_MPS = 0.15
"""The slowed climb never drops below this, so the target altitude is reached."""

CLIMB_DONE_M = 0.05
"""Within this of the takeoff altitude the takeoff is complete."""

CLIMB_HOLD_GAIN_PER_S = 1.0
CLIMB_HOLD_MAX_MPS = 0.2
"""During PX4's climb the setpoints also hold the take-off point: a horizontal velocity of
CLIMB_HOLD_GAIN_PER_S times the mocap's offset from it, at most CLIMB_HOLD_MAX_MPS (a real PX4
drifted 0.3-0.5 m sideways on a climb commanded with zero horizontal velocity, and the move
back tripped the heading check)."""

CLIMB_MARGIN_S = 10.0
"""A climb may take this much longer than altitude / CLIMB_MIN_SPEED_MPS before it failed."""

LANDING_TIMEOUT_S = 60.0
"""NAV_LAND accepted but still in the air after this: report the landing as failed."""

LAND_FALLBACK_SPEED_MPS = 0.4
"""Descent rate when the vehicle refuses NAV_LAND and the session lands it with setpoints."""

ARM_TIMEOUT_S = 60.0
"""How long a take-off waits for the vehicle to accept ARM (``link.mavlink.arm_timeout_s``): a
real ArduCopter SITL refused ("Gyros inconsistent") for 20-60 s after boot."""

ARM_RETRY_S = 2.0
"""A refused ARM is asked again after this (the vehicle reruns its checks about every 1 s)."""

REASON_WAIT_S = 0.3
"""After a final refusal, this long for the STATUSTEXT that explains it (it follows the ack)."""

AUTO_DISARM_WAIT_S = 4.0
"""After touchdown, this long for the vehicle's own disarm before the session sends one
(PX4 COM_DISARM_LAND default 2 s; ArduCopter's LAND disarms at once)."""

DISARM_CONFIRM_S = 3.0
"""An accepted disarm must show in a heartbeat within this (three heartbeat periods)."""

ORIGIN_TIMEOUT_S = 3.0
"""SET_GPS_GLOBAL_ORIGIN is confirmed by GPS_GLOBAL_ORIGIN; silence this long fails."""

ORIGIN_RESEND_S = 0.5
"""SET_GPS_GLOBAL_ORIGIN carries no acknowledgement: resent at this period until confirmed."""

MSG_ID_GPS_GLOBAL_ORIGIN = 49


class Crew(Protocol):
    """What the rows' actions and conditions reach (the :class:`~.sequencer.Sequencer`): the
    session's parts, the run's settings and the few flags a sequence sets for the stream."""

    view: VehicleView
    exchange: CommandExchange
    streams: Streams
    outbox: Outbox
    mav: CompanionEndpoint
    takeoff_alt_m: float
    peer: str
    ekf_origin_deg_m: tuple[float, ...]
    error: LinkError | None       # the failure a REFUSED outcome or ``fail`` reports
    arm_timeout_s: float          # how long ARM may be refused before the take-off fails
    arm_deadline_s: float         # ... counted from the first READY
    climbing: bool                # PX4: the setpoints climb
    land_by_velocity: bool        # NAV_LAND refused: the setpoints descend
    origin_deadline_s: float      # ArduPilot: when the EKF origin's time is up

    def clear_flags(self) -> None: ...

    def report_failure(self, error: LinkError, now_s: float) -> None: ...


class Outcome(enum.Enum):
    """How a phase's step ended."""

    ACCEPTED = "accepted"    # Command: COMMAND_ACK ACCEPTED
    REFUSED = "refused"      # Command: refused, or no answer (the sequencer's ``error``)
    DONE = "done"            # Wait: the condition holds
    ELAPSED = "elapsed"      # Wait: the deadline passed first
    YES = "yes"              # Check
    NO = "no"


Action: TypeAlias = "Callable[[Crew, float], None]"
Condition: TypeAlias = "Callable[[Crew, float], bool]"
Phase: TypeAlias = enum.Enum
"""A phase is a member of a sequence's own enum (:class:`CommonPhase`, ``Px4Phase``, ...)."""


@dataclass(frozen=True)
class Command:
    """Send ``command`` with ``params`` (or ``params(sequencer)``) until it is answered."""

    command: MavCmd
    params: tuple[float, ...] | Callable[[Crew], tuple[float, ...]]
    what: str
    outcomes: frozenset[Outcome] = frozenset({Outcome.ACCEPTED, Outcome.REFUSED})


@dataclass(frozen=True)
class Wait:
    """Until ``done`` holds (DONE) or ``until(sequencer, entered_s)`` passes (ELAPSED)."""

    until: Callable[[Crew, float], float]
    done: Condition | None = None

    @property
    def outcomes(self) -> frozenset[Outcome]:
        if self.done is None:
            return frozenset({Outcome.ELAPSED})
        return frozenset({Outcome.DONE, Outcome.ELAPSED})


@dataclass(frozen=True)
class Check:
    """YES if ``holds`` at once, else NO."""

    holds: Condition
    outcomes: frozenset[Outcome] = frozenset({Outcome.YES, Outcome.NO})


Step: TypeAlias = Command | Wait | Check | None


@dataclass(frozen=True)
class PhaseSpec:
    """On entry: report ``reports`` (None: the state stays), do ``entry``, start ``step``."""

    reports: SessionState | None
    step: Step
    entry: tuple[Action, ...] = ()

    @property
    def outcomes(self) -> frozenset[Outcome]:
        return frozenset() if self.step is None else self.step.outcomes


Row: TypeAlias = "tuple[Phase, Outcome, tuple[Action, ...], Phase]"
"""(phase, outcome) -> do these actions, enter that phase."""


@dataclass(frozen=True)
class FlightTable:
    """One flavour's sequences; checked when built: every outcome of every phase's step has
    exactly one row, and every row's phases exist."""

    name: str
    phases: Mapping[Phase, PhaseSpec]
    rows: tuple[Row, ...]
    takeoff: Phase
    transitions: Mapping[tuple[Phase, Outcome], tuple[tuple[Action, ...], Phase]] = field(
        init=False, repr=False)

    def __post_init__(self) -> None:
        transitions: dict[tuple[Phase, Outcome], tuple[tuple[Action, ...], Phase]] = {}
        for phase, outcome, actions, nxt in self.rows:
            if (phase, outcome) in transitions:
                raise ValueError(f"{self.name}: two rows for {phase.name} {outcome.name}")
            if phase not in self.phases or nxt not in self.phases:
                raise ValueError(f"{self.name}: row {phase.name} -> {nxt.name}: no such phase")
            if outcome not in self.phases[phase].outcomes:
                raise ValueError(f"{self.name}: {phase.name} never ends {outcome.name}")
            transitions[(phase, outcome)] = (actions, nxt)
        for phase, spec in self.phases.items():
            for outcome in spec.outcomes:
                if (phase, outcome) not in transitions:
                    raise ValueError(f"{self.name}: no row for {phase.name} {outcome.name}")
        object.__setattr__(self, "phases", MappingProxyType(dict(self.phases)))
        object.__setattr__(self, "transitions", MappingProxyType(transitions))


# --- actions and conditions (each one line of what a row does) --------------------------------

def stream_on(s: Crew, now_s: float) -> None:
    s.streams.switch(True, now_s)


def stream_off(s: Crew, now_s: float) -> None:
    s.streams.switch(False, now_s)


def note_ground(s: Crew, now_s: float) -> None:
    """Heights count from here if the vehicle stands on the ground."""
    if s.view.on_ground():
        s.view.set_ground_here()


def assume_armed(s: Crew, now_s: float) -> None:
    s.view.assume_armed(True)


def assume_disarmed(s: Crew, now_s: float) -> None:
    s.view.assume_armed(False)


def assume_guided(s: Crew, now_s: float) -> None:
    s.view.assume_guided()


def end_takeoff(s: Crew, now_s: float) -> None:
    s.climbing = False
    s.streams.paused = False


def abandon(s: Crew, now_s: float) -> None:
    """Forget what the failed sequence set for the setpoint stream (climb, pause, descent)."""
    s.clear_flags()


def report_error(s: Crew, now_s: float) -> None:
    """Report the refusal (or the failure ``fail`` named) as a SessionFailed event."""
    assert s.error is not None
    s.report_failure(s.error, now_s)


def fail(message: Callable[[Crew], str]) -> Action:
    """The action: report ``message(sequencer)`` as the sequence's failure."""
    def action(s: Crew, now_s: float) -> None:
        s.error = LinkError(message(s))
        s.report_failure(s.error, now_s)
    action.__name__ = f"fail({getattr(message, '__name__', 'message')})"
    return action


def warn_land_by_setpoints(s: Crew, now_s: float) -> None:
    s.outbox.warn(f"{s.error}; descending with velocity setpoints instead", now_s)


def descend_by_setpoints(s: Crew, now_s: float) -> None:
    s.land_by_velocity = True


def end_descent(s: Crew, now_s: float) -> None:
    s.land_by_velocity = False


# arming
def start_arm_clock(s: Crew, now_s: float) -> None:
    s.arm_deadline_s = now_s + s.arm_timeout_s
    s.view.refusal = None


def ready(s: Crew, now_s: float) -> bool:
    return s.view.ready_to_arm()


def ready_probe_due(s: Crew, entered_s: float) -> float:
    """Not ready yet: ask anyway after ARM_RETRY_S (its refusal says why), or at the end."""
    return min(entered_s + ARM_RETRY_S, max(entered_s, s.arm_deadline_s))


def arm_may_pass_later(s: Crew, now_s: float) -> bool:
    """A refusal the vehicle may lift (FAILED, TEMPORARILY_REJECTED) with time left."""
    e = s.error
    return (isinstance(e, CommandError) and e.result in (CommandResult.FAILED, CommandResult.BUSY)
            and now_s < s.arm_deadline_s)


def arm_retry_due(s: Crew, entered_s: float) -> float:
    return entered_s + ARM_RETRY_S


def warn_arm_refused(s: Crew, now_s: float) -> None:
    reason = s.view.refusal or "no reason given"
    s.outbox.warn(f"the vehicle refuses to arm ({reason}); asking again until "
                  f"{s.arm_timeout_s:g} s", now_s)


def report_arm_refusal(s: Crew, now_s: float) -> None:
    """The final refusal, with the vehicle's own words (its latest STATUSTEXT) appended."""
    e = s.error
    reason = s.view.refusal
    if isinstance(e, CommandError) and reason:
        waited = (f" (asked until arm_timeout_s {s.arm_timeout_s:g} s)"
                  if e.result in (CommandResult.FAILED, CommandResult.BUSY) else "")
        s.error = CommandError(f"{e}{waited}: the vehicle says {reason!r}", command=e.command,
                               result=e.result, origin=e.origin, mav_result=e.mav_result)
    report_error(s, now_s)


def after_reason(s: Crew, entered_s: float) -> float:
    return entered_s + REASON_WAIT_S


# the global origin (no GPS: the estimator has none until we set it)
def send_origin(s: Crew, now_s: float) -> None:
    lat, lon, alt = s.ekf_origin_deg_m
    s.outbox.queue(s.mav.encode_set_gps_global_origin(lat, lon, alt))


def start_origin_clock(s: Crew, now_s: float) -> None:
    s.origin_deadline_s = now_s + ORIGIN_TIMEOUT_S


def request_origin(s: Crew, now_s: float) -> None:
    """REQUEST_MESSAGE GPS_GLOBAL_ORIGIN: a vehicle that answers only the request is as good."""
    s.exchange.post(MavCmd.REQUEST_MESSAGE, (float(MSG_ID_GPS_GLOBAL_ORIGIN),))


def origin_known(s: Crew, now_s: float) -> bool:
    return s.view.origin_known


def origin_out_of_time(s: Crew, now_s: float) -> bool:
    return reached(now_s, s.origin_deadline_s)


def origin_resend_due(s: Crew, entered_s: float) -> float:
    return min(entered_s + ORIGIN_RESEND_S, s.origin_deadline_s)


def origin_unconfirmed(s: Crew) -> str:
    lat, lon, alt = s.ekf_origin_deg_m
    return (f"set EKF origin: no GPS_GLOBAL_ORIGIN from {s.peer} within "
            f"{ORIGIN_TIMEOUT_S:g} s of SET_GPS_GLOBAL_ORIGIN ({lat:.6f}, {lon:.6f}, "
            f"{alt:g} m)")


# landing
def disarmed_reported(s: Crew, now_s: float) -> bool:
    return not s.view.reported_armed()


def still_armed(s: Crew) -> str:
    return f"disarm accepted, but the vehicle still reports armed after {DISARM_CONFIRM_S:g} s"


def warn_no_auto_disarm(s: Crew, now_s: float) -> None:
    s.outbox.warn(f"landed, but the vehicle did not disarm itself within "
                  f"{AUTO_DISARM_WAIT_S:g} s: disarming", now_s)


# the vehicle's own failsafe
def left_guided(s: Crew, now_s: float) -> bool:
    """The vehicle's heartbeat no longer says OFFBOARD / GUIDED: its own failsafe took over
    (PX4 Commander's offboard-loss or position-loss failsafe, ArduCopter's EKF failsafe)."""
    return s.view.heartbeat is not None and not s.view.guided()


def vehicle_failsafe(s: Crew) -> str:
    hb = s.view.heartbeat
    mode = hb.mode_name if hb is not None else "?"
    return (f"vehicle failsafe: the vehicle left {'GUIDED' if s.view.ardupilot() else 'OFFBOARD'}"
            f" for {mode} on its own")


def warn_idle_in_air(s: Crew, now_s: float) -> None:
    s.outbox.warn("IDLE requested in the air: holding with zero setpoints instead", now_s)


def connected(s: Crew, now_s: float) -> bool:
    return s.view.connected(now_s)


def on_ground(s: Crew, now_s: float) -> bool:
    return s.view.on_ground()


def armed(s: Crew, now_s: float) -> bool:
    return s.view.armed()


def climbed(s: Crew, now_s: float) -> bool:
    return s.view.altitude_m() >= s.takeoff_alt_m - CLIMB_DONE_M


def climb_timeout_s(s: Crew) -> float:
    return s.takeoff_alt_m / CLIMB_MIN_SPEED_MPS + CLIMB_MARGIN_S


def no_heartbeat(s: Crew) -> str:
    return f"no HEARTBEAT from {s.peer} within {CONNECT_TIMEOUT_S:g} s"


def landing_not_done(s: Crew) -> str:
    return f"landing: not done after {LANDING_TIMEOUT_S:g} s"


def after(timeout_s: float) -> Callable[[Crew, float], float]:
    """A Wait deadline ``timeout_s`` after the phase is entered."""
    return lambda s, entered_s: entered_s + timeout_s


# --- the rows both flavours share --------------------------------------------------------------

class CommonPhase(enum.Enum):
    AIRBORNE = "airborne"                # the take-off is done: following FLY / HOVER
    LAND_CHECK = "land_check"            # LAND asked: on the ground already?
    LANDING = "landing"                  # NAV_LAND sent
    DESCENDING = "descending"            # waiting to be on the ground
    TOUCHED_DOWN = "touched_down"        # landed: waiting for the vehicle's own disarm
    DISARM_CONFIRM = "disarm_confirm"    # our disarm accepted: waiting for a heartbeat
    READY = "ready"                      # take-off: waiting until the vehicle may arm
    ARMING = "arming"                    # COMPONENT_ARM_DISARM 1 sent
    ARM_RETRY_CHECK = "arm_retry_check"  # refused: may it pass later, with time left?
    ARM_BACKOFF = "arm_backoff"          # ... wait, then ask again
    ARM_GIVE_UP = "arm_give_up"          # refused for good: wait for the reason's text
    IDLE_CHECK = "idle_check"            # IDLE asked: on the ground?
    HOLDING = "holding"                  # IDLE asked in the air: nothing to do
    DISARM_CHECK = "disarm_check"        # on the ground: armed?
    DISARMING = "disarming"              # COMPONENT_ARM_DISARM 0 sent
    IDLE = "idle"                        # on the ground, disarmed, no stream
    EMERGENCY = "emergency"              # force disarm sent
    FORCE_DISARMED = "force_disarmed"    # ... answered (accepted or not)
    FAILED = "failed"                    # a step failed: in the air, or on the ground?
    FAILED_DISARM_CHECK = "failed_disarm_check"
    DISARM_AFTER_FAILURE = "disarm_after_failure"
    FAILED_REST = "failed_rest"          # the failure is handled: rest until a request


C = CommonPhase
S = SessionState
O = Outcome  # noqa: E741 - a column of the tables

COMMON_PHASES: Mapping[Phase, PhaseSpec] = MappingProxyType({
    # airborne: following FLY / HOVER until asked otherwise, or until the vehicle leaves
    # OFFBOARD / GUIDED on its own
    C.AIRBORNE: PhaseSpec(S.AIRBORNE, Wait(after(math.inf), left_guided)),
    C.LAND_CHECK: PhaseSpec(None, Check(on_ground)),
    # MAV_CMD_NAV_LAND: PX4 lands in AUTO.LAND, ArduCopter in LAND; both disarm on touchdown
    C.LANDING: PhaseSpec(S.LANDING, Command(MavCmd.NAV_LAND, (0.0, 0.0, 0.0, math.nan),
                                            "land")),
    C.DESCENDING: PhaseSpec(None, Wait(after(LANDING_TIMEOUT_S), on_ground)),
    C.TOUCHED_DOWN: PhaseSpec(None, Wait(after(AUTO_DISARM_WAIT_S), disarmed_reported)),
    C.DISARM_CONFIRM: PhaseSpec(None, Wait(after(DISARM_CONFIRM_S), disarmed_reported)),
    C.READY: PhaseSpec(S.ARMING, Wait(ready_probe_due, ready)),
    C.ARMING: PhaseSpec(S.ARMING, Command(MavCmd.COMPONENT_ARM_DISARM, (1.0, 0.0), "arm")),
    C.ARM_RETRY_CHECK: PhaseSpec(None, Check(arm_may_pass_later)),
    C.ARM_BACKOFF: PhaseSpec(None, Wait(arm_retry_due)),
    C.ARM_GIVE_UP: PhaseSpec(None, Wait(after_reason)),
    C.IDLE_CHECK: PhaseSpec(None, Check(on_ground)),
    C.HOLDING: PhaseSpec(None, None),
    C.DISARM_CHECK: PhaseSpec(None, Check(armed)),
    C.DISARMING: PhaseSpec(S.DISARMING, Command(MavCmd.COMPONENT_ARM_DISARM, (0.0, 0.0),
                                                "disarm")),
    C.IDLE: PhaseSpec(S.IDLE, None),
    # param2 21196 forces the disarm in flight (PX4 commander and ArduPilot both accept it)
    C.EMERGENCY: PhaseSpec(S.EMERGENCY, Command(MavCmd.COMPONENT_ARM_DISARM,
                                                (0.0, FORCE_ARM_MAGIC),
                                                "emergency stop (force disarm)"),
                           entry=(stream_off,)),
    C.FORCE_DISARMED: PhaseSpec(None, None),
    # in the air the stream goes on and keeps the vehicle under control
    C.FAILED: PhaseSpec(S.FAILED, Check(on_ground), entry=(abandon,)),
    C.FAILED_DISARM_CHECK: PhaseSpec(None, Check(armed)),
    C.DISARM_AFTER_FAILURE: PhaseSpec(None, Command(MavCmd.COMPONENT_ARM_DISARM, (0.0, 0.0),
                                                    "disarm after the failure")),
    C.FAILED_REST: PhaseSpec(None, None),
})

COMMON_ROWS: tuple[Row, ...] = (
    # phase                  outcome     do                                 next
    (C.AIRBORNE,             O.DONE,     (fail(vehicle_failsafe),),         C.FAILED),
    (C.AIRBORNE,             O.ELAPSED,  (),                                C.AIRBORNE),
    (C.LAND_CHECK,           O.YES,      (),                                C.IDLE_CHECK),
    (C.LAND_CHECK,           O.NO,       (),                                C.LANDING),
    (C.LANDING,              O.ACCEPTED, (),                                C.DESCENDING),
    (C.LANDING,              O.REFUSED,  (warn_land_by_setpoints,
                                          stream_on, descend_by_setpoints), C.DESCENDING),
    (C.DESCENDING,           O.DONE,     (end_descent,),                    C.TOUCHED_DOWN),
    (C.TOUCHED_DOWN,         O.DONE,     (stream_off,),                     C.IDLE),
    (C.TOUCHED_DOWN,         O.ELAPSED,  (warn_no_auto_disarm,),            C.DISARM_CHECK),
    (C.DESCENDING,           O.ELAPSED,  (fail(landing_not_done),),         C.FAILED),
    (C.IDLE_CHECK,           O.YES,      (),                                C.DISARM_CHECK),
    (C.IDLE_CHECK,           O.NO,       (warn_idle_in_air,),               C.HOLDING),
    (C.DISARM_CHECK,         O.YES,      (),                                C.DISARMING),
    (C.DISARM_CHECK,         O.NO,       (stream_off,),                     C.IDLE),
    (C.DISARMING,            O.ACCEPTED, (assume_disarmed, stream_off),     C.DISARM_CONFIRM),
    (C.DISARM_CONFIRM,       O.DONE,     (),                                C.IDLE),
    (C.DISARM_CONFIRM,       O.ELAPSED,  (fail(still_armed),),              C.FAILED),
    (C.READY,                O.DONE,     (),                                C.ARMING),
    (C.READY,                O.ELAPSED,  (),                                C.ARMING),
    (C.ARMING,               O.REFUSED,  (),                                C.ARM_RETRY_CHECK),
    (C.ARM_RETRY_CHECK,      O.YES,      (),                                C.ARM_BACKOFF),
    (C.ARM_RETRY_CHECK,      O.NO,       (),                                C.ARM_GIVE_UP),
    (C.ARM_BACKOFF,          O.ELAPSED,  (warn_arm_refused,),               C.READY),
    (C.ARM_GIVE_UP,          O.ELAPSED,  (report_arm_refusal,),             C.FAILED),
    (C.DISARMING,            O.REFUSED,  (report_error,),                   C.FAILED),
    (C.EMERGENCY,            O.ACCEPTED, (assume_disarmed,),                C.FORCE_DISARMED),
    (C.EMERGENCY,            O.REFUSED,  (report_error,),                   C.FORCE_DISARMED),
    (C.FAILED,               O.YES,      (),                                C.FAILED_DISARM_CHECK),
    (C.FAILED,               O.NO,       (),                                C.FAILED_REST),
    (C.FAILED_DISARM_CHECK,  O.YES,      (),                                C.DISARM_AFTER_FAILURE),
    (C.FAILED_DISARM_CHECK,  O.NO,       (stream_off,),                     C.FAILED_REST),
    (C.DISARM_AFTER_FAILURE, O.ACCEPTED, (stream_off,),                     C.FAILED_REST),
    (C.DISARM_AFTER_FAILURE, O.REFUSED,  (report_error, stream_off),        C.FAILED_REST),
)

TAKEOFF = "takeoff"
"""In :data:`REQUEST_ROWS`: the flavour's first take-off phase."""

_ALL = frozenset(SessionState)

REQUEST_ROWS: tuple[tuple[LinkAction, frozenset[SessionState], Phase | str], ...] = (
    # asked               taken while the state is                          first phase
    (LinkAction.EMERGENCY, _ALL,                                            C.EMERGENCY),
    (LinkAction.TAKEOFF,   frozenset({S.IDLE, S.FAILED, S.DISARMING}),      TAKEOFF),
    (LinkAction.LAND,      _ALL - {S.LANDING, S.EMERGENCY},                 C.LAND_CHECK),
    (LinkAction.IDLE,      _ALL - {S.EMERGENCY},                            C.IDLE_CHECK),
    # FLY and HOVER only change the setpoints
)
