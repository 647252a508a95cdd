"""PX4's take-off as a transition table (the landing, disarm and failure rows are shared:
:data:`~mocapnav.codecs.mavlink.sequences.COMMON_ROWS`).

the global origin (asked for with REQUEST_MESSAGE; set with SET_GPS_GLOBAL_ORIGIN only if
EKF2 has none), stream, OFFBOARD_LEAD_S of stream, DO_SET_MODE OFFBOARD (disarmed), wait until
ready and ARM (the shared arming rows), climb with +z velocity setpoints to ``takeoff_alt_m``.
What PX4 asks for, row by row:

- The origin: without GPS EKF2 has no global origin, and PX4 boots in Hold (AUTO.LOITER),
  which on a multicopter needs a global position: arming there is refused for good
  (commander/HealthAndArmingChecks/checks/modeCheck.cpp). Setting the origin when EKF2 has
  one already moves its local frame (a real PX4's z jumped by the origin's altitude), so it is
  asked for first and set only when the vehicle has none.
- The order OFFBOARD, then ARM: in OFFBOARD arming needs only a local position
  (vehicle_status mode requirements, ``mode_req_local_position``), so an indoor vehicle arms
  without any global position at all.

- Offboard mode (docs.px4.io, "Offboard Mode"): "the vehicle must be already be receiving a
  stream of MAVLink setpoint messages ... before arming in offboard mode or switching to
  offboard mode", at more than 2 Hz (``COM_OF_LOSS_T`` trips the failsafe otherwise); the
  commander refuses the mode switch until it has seen the stream for about a second, hence
  WARMING_UP.
- Arming (Commander.cpp ``handle_command`` VEHICLE_CMD_COMPONENT_ARM_DISARM): answered with
  COMMAND_ACK; a failed health and arming check is TEMPORARILY_REJECTED ("Preflight Fail:
  heading estimate not stable" until EKF2's heading settles, about 3 s after vision starts),
  asked again by the shared arming rows until ``arm_timeout_s``.
- Why a climb in OFFBOARD instead of NAV_TAKEOFF: PX4's NAV_TAKEOFF wants an AMSL altitude
  (a global origin that a mocap-only vehicle may not have) and ends in AUTO.LOITER, so the
  switch to OFFBOARD would then happen in the air; climbing in OFFBOARD keeps one mode and one
  stream, with PX4's offboard-loss failsafe armed, from the ground to the landing.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from types import MappingProxyType

from mocapnav.codecs.mavlink.constants import PX4_MAIN_MODE_OFFBOARD, MavCmd
from mocapnav.codecs.mavlink.sequences import (
    COMMON_PHASES,
    COMMON_ROWS,
    CONNECT_TIMEOUT_S,
    MSG_ID_GPS_GLOBAL_ORIGIN,
    Check,
    Command,
    CommonPhase,
    Crew,
    FlightTable,
    Outcome,
    PhaseSpec,
    Row,
    Wait,
    after,
    armed,
    assume_armed,
    assume_guided,
    climb_timeout_s,
    climbed,
    connected,
    end_takeoff,
    fail,
    no_heartbeat,
    note_ground,
    origin_known,
    origin_out_of_time,
    origin_resend_due,
    origin_unconfirmed,
    report_error,
    request_origin,
    send_origin,
    start_arm_clock,
    start_origin_clock,
    stream_on,
)
from mocapnav.codecs.mavlink.session_events import SessionState

OFFBOARD_LEAD_S = 1.2
"""Setpoints stream this long before OFFBOARD is requested: PX4 wants about 1 s, plus margin."""

ORIGIN_HEARD_S = 1.0
"""REQUEST_MESSAGE GPS_GLOBAL_ORIGIN accepted: the message should follow within this."""


class Px4Phase(enum.Enum):
    CONNECTING = "connecting"      # waiting for the first heartbeat
    ORIGIN_CHECK = "origin_check"  # connected: global origin heard already?
    ORIGIN_ASK = "origin_ask"      # REQUEST_MESSAGE GPS_GLOBAL_ORIGIN sent
    ORIGIN_HEARD = "origin_heard"  # ... accepted: waiting for the message
    ORIGIN = "origin"              # SET_GPS_GLOBAL_ORIGIN sent, waiting for GPS_GLOBAL_ORIGIN
    ORIGIN_TIMEOUT_CHECK = "origin_timeout_check"   # sent again: out of time?
    WARMING_UP = "warming_up"      # streaming setpoints before OFFBOARD
    OFFBOARD = "offboard"          # DO_SET_MODE OFFBOARD sent
    ARMED_CHECK = "armed_check"    # in OFFBOARD: armed already? (no: the shared arming rows)
    CLIMBING = "climbing"          # +z velocity setpoints to the takeoff altitude


def climb(s: Crew, now_s: float) -> None:
    """The setpoints climb (the sequencer's setpoint) until the take-off ends, holding the
    point where the climb starts (the mocap's x, y)."""
    s.climbing = True
    pose = s.view.pose_xy_yaw
    s.view.hold_xy_m = None if pose is None else (pose[0], pose[1])


def offboard_lead_over(s: Crew, entered_s: float) -> float:
    return s.streams.since_s + OFFBOARD_LEAD_S


def climb_timed_out(s: Crew) -> str:
    return (f"climb to {s.takeoff_alt_m:g} m timed out after {climb_timeout_s(s):g} s at "
            f"{s.view.altitude_m():.2f} m")


def climb_deadline(s: Crew, entered_s: float) -> float:
    return entered_s + climb_timeout_s(s)


P = Px4Phase
C = CommonPhase
S = SessionState
O = Outcome  # noqa: E741 - a column of the table

PX4_PHASES: Mapping[enum.Enum, PhaseSpec] = MappingProxyType({
    P.CONNECTING: PhaseSpec(S.CONNECTING, Wait(after(CONNECT_TIMEOUT_S), connected)),
    P.ORIGIN_CHECK: PhaseSpec(None, Check(origin_known)),
    # PX4 answers REQUEST_MESSAGE GPS_GLOBAL_ORIGIN with the message if EKF2 has an origin
    P.ORIGIN_ASK: PhaseSpec(S.ORIGIN, Command(
        MavCmd.REQUEST_MESSAGE, (float(MSG_ID_GPS_GLOBAL_ORIGIN),), "ask for the origin")),
    P.ORIGIN_HEARD: PhaseSpec(None, Wait(after(ORIGIN_HEARD_S), origin_known)),
    P.ORIGIN: PhaseSpec(S.ORIGIN, Wait(origin_resend_due, origin_known)),
    P.ORIGIN_TIMEOUT_CHECK: PhaseSpec(None, Check(origin_out_of_time)),
    P.WARMING_UP: PhaseSpec(S.WARMING_UP, Wait(offboard_lead_over)),
    # DO_SET_MODE: base mode CUSTOM_MODE_ENABLED, PX4 main mode OFFBOARD, no sub mode
    P.OFFBOARD: PhaseSpec(S.MODE_REQUEST, Command(
        MavCmd.DO_SET_MODE, (1.0, float(PX4_MAIN_MODE_OFFBOARD), 0.0), "switch to OFFBOARD")),
    P.ARMED_CHECK: PhaseSpec(None, Check(armed)),
    P.CLIMBING: PhaseSpec(S.TAKING_OFF, Wait(climb_deadline, climbed), entry=(climb,)),
})

PX4_ROWS: tuple[Row, ...] = (
    # phase                  outcome     do                                 next
    (P.CONNECTING,           O.DONE,     (note_ground,),                    P.ORIGIN_CHECK),
    (P.CONNECTING,           O.ELAPSED,  (fail(no_heartbeat),),             C.FAILED),
    (P.ORIGIN_CHECK,         O.YES,      (stream_on,),                      P.WARMING_UP),
    (P.ORIGIN_CHECK,         O.NO,       (),                                P.ORIGIN_ASK),
    (P.ORIGIN_ASK,           O.ACCEPTED, (),                                P.ORIGIN_HEARD),
    (P.ORIGIN_ASK,           O.REFUSED,  (send_origin, start_origin_clock), P.ORIGIN),
    (P.ORIGIN_HEARD,         O.DONE,     (stream_on,),                      P.WARMING_UP),
    (P.ORIGIN_HEARD,         O.ELAPSED,  (send_origin, start_origin_clock), P.ORIGIN),
    (P.ORIGIN,               O.DONE,     (stream_on,),                      P.WARMING_UP),
    (P.ORIGIN,               O.ELAPSED,  (send_origin, request_origin),     P.ORIGIN_TIMEOUT_CHECK),
    (P.ORIGIN_TIMEOUT_CHECK, O.YES,      (fail(origin_unconfirmed),),       C.FAILED),
    (P.ORIGIN_TIMEOUT_CHECK, O.NO,       (),                                P.ORIGIN),
    (P.WARMING_UP,           O.ELAPSED,  (),                                P.OFFBOARD),
    (P.OFFBOARD,             O.ACCEPTED, (assume_guided,),                  P.ARMED_CHECK),
    (P.OFFBOARD,             O.REFUSED,  (report_error,),                   C.FAILED),
    (P.ARMED_CHECK,          O.YES,      (),                                P.CLIMBING),
    (P.ARMED_CHECK,          O.NO,       (start_arm_clock,),                C.READY),
    (C.ARMING,               O.ACCEPTED, (assume_armed,),                   P.CLIMBING),
    (P.CLIMBING,             O.DONE,     (end_takeoff,),                    C.AIRBORNE),
    (P.CLIMBING,             O.ELAPSED,  (fail(climb_timed_out),),          C.FAILED),
)

PX4 = FlightTable("px4", {**COMMON_PHASES, **PX4_PHASES}, COMMON_ROWS + PX4_ROWS,
                  takeoff=P.CONNECTING)
