"""ArduCopter's take-off as a transition table (the landing, disarm and failure rows are
shared: :data:`~mocapnav.codecs.mavlink.sequences.COMMON_ROWS`).

SET_GPS_GLOBAL_ORIGIN (until GPS_GLOBAL_ORIGIN confirms it, asked with REQUEST_MESSAGE),
stream, DO_SET_MODE GUIDED, wait until ready and ARM (the shared arming rows: a "PreArm:"
refusal asked again until ``arm_timeout_s``), NAV_TAKEOFF ``takeoff_alt_m`` (the stream pauses
during this climb), wait for the altitude. What ArduCopter asks for, row by row:

- Non-GPS navigation (ardupilot.org, "Copter: Non-GPS Navigation" / "EKF Origin"): the EKF
  needs an origin before it can use an external position; a GCS sets it with
  SET_GPS_GLOBAL_ORIGIN, which has no acknowledgement: the vehicle's GPS_GLOBAL_ORIGIN message
  is the confirmation, hence the resends and REQUEST_MESSAGE.
- Guided mode (ardupilot.org, "Copter Commands in Guided Mode"): take-off is
  MAV_CMD_NAV_TAKEOFF, armed in GUIDED (velocity targets on the ground do not lift it); a
  velocity target during the take-off ends it (GCS_MAVLink ``handle_set_position_target_
  local_ned`` replaces the take-off target), hence the pause until the altitude is reached.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from types import MappingProxyType

from mocapnav.codecs.mavlink.constants import COPTER_MODE_GUIDED, MavCmd
from mocapnav.codecs.mavlink.sequences import (  # noqa: F401 - origin names re-exported
    COMMON_PHASES,
    COMMON_ROWS,
    CONNECT_TIMEOUT_S,
    MSG_ID_GPS_GLOBAL_ORIGIN,
    ORIGIN_RESEND_S,
    ORIGIN_TIMEOUT_S,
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

EKF_ORIGIN_DEG_M = (47.397742, 8.545594, 488.0)
"""Where ArduPilot's EKF origin is set when none is configured (lat deg, lon deg, m AMSL): PX4
SITL's default home. Indoors any plausible point works; it only anchors the local frame."""


class ArduPilotPhase(enum.Enum):
    CONNECTING = "connecting"      # waiting for the first heartbeat
    ORIGIN_CHECK = "origin_check"  # connected, streaming: EKF origin known already?
    ORIGIN = "origin"              # SET_GPS_GLOBAL_ORIGIN sent, waiting for GPS_GLOBAL_ORIGIN
    ORIGIN_TIMEOUT_CHECK = "origin_timeout_check"   # sent again: out of time?
    GUIDED = "guided"              # DO_SET_MODE GUIDED sent
    ARMED_CHECK = "armed_check"    # in GUIDED: armed already? (no: the shared arming rows)
    TAKEOFF = "takeoff"            # NAV_TAKEOFF sent (the setpoint stream paused)
    CLIMBING = "climbing"          # waiting for the takeoff altitude


def pause_stream(s: Crew, now_s: float) -> None:
    """ArduCopter would take a setpoint as the end of its take-off."""
    s.streams.paused = True


def takeoff_params(s: Crew) -> tuple[float, ...]:
    """NAV_TAKEOFF: no pitch, yaw or position given (NaN: the current), altitude param7."""
    return (0.0, 0.0, 0.0, math.nan, math.nan, math.nan, s.takeoff_alt_m)


def climb_not_done(s: Crew) -> str:
    return f"climb to {s.takeoff_alt_m:g} m: not done after {climb_timeout_s(s):g} s"


def climb_deadline(s: Crew, entered_s: float) -> float:
    return entered_s + climb_timeout_s(s)


A = ArduPilotPhase
C = CommonPhase
S = SessionState
O = Outcome  # noqa: E741 - a column of the table

ARDUPILOT_PHASES: Mapping[enum.Enum, PhaseSpec] = MappingProxyType({
    A.CONNECTING: PhaseSpec(S.CONNECTING, Wait(after(CONNECT_TIMEOUT_S), connected)),
    A.ORIGIN_CHECK: PhaseSpec(None, Check(origin_known)),
    A.ORIGIN: PhaseSpec(S.ORIGIN, Wait(origin_resend_due, origin_known)),
    A.ORIGIN_TIMEOUT_CHECK: PhaseSpec(None, Check(origin_out_of_time)),
    # DO_SET_MODE: base mode CUSTOM_MODE_ENABLED, copter mode GUIDED
    A.GUIDED: PhaseSpec(S.MODE_REQUEST, Command(
        MavCmd.DO_SET_MODE, (1.0, float(COPTER_MODE_GUIDED)), "switch to GUIDED")),
    A.ARMED_CHECK: PhaseSpec(None, Check(armed)),
    A.TAKEOFF: PhaseSpec(S.TAKING_OFF, Command(MavCmd.NAV_TAKEOFF, takeoff_params, "take off"),
                         entry=(pause_stream,)),
    A.CLIMBING: PhaseSpec(None, Wait(climb_deadline, climbed)),
})

ARDUPILOT_ROWS: tuple[Row, ...] = (
    # phase                  outcome     do                                 next
    (A.CONNECTING,           O.DONE,     (note_ground, stream_on),          A.ORIGIN_CHECK),
    (A.CONNECTING,           O.ELAPSED,  (fail(no_heartbeat),),             C.FAILED),
    (A.ORIGIN_CHECK,         O.YES,      (),                                A.GUIDED),
    (A.ORIGIN_CHECK,         O.NO,       (send_origin, start_origin_clock), A.ORIGIN),
    (A.ORIGIN,               O.DONE,     (),                                A.GUIDED),
    (A.ORIGIN,               O.ELAPSED,  (send_origin, request_origin),     A.ORIGIN_TIMEOUT_CHECK),
    (A.ORIGIN_TIMEOUT_CHECK, O.YES,      (fail(origin_unconfirmed),),       C.FAILED),
    (A.ORIGIN_TIMEOUT_CHECK, O.NO,       (),                                A.ORIGIN),
    (A.GUIDED,               O.ACCEPTED, (assume_guided,),                  A.ARMED_CHECK),
    (A.GUIDED,               O.REFUSED,  (report_error,),                   C.FAILED),
    (A.ARMED_CHECK,          O.YES,      (),                                A.TAKEOFF),
    (A.ARMED_CHECK,          O.NO,       (start_arm_clock,),                C.READY),
    (C.ARMING,               O.ACCEPTED, (assume_armed,),                   A.TAKEOFF),
    (A.TAKEOFF,              O.ACCEPTED, (),                                A.CLIMBING),
    (A.TAKEOFF,              O.REFUSED,  (report_error,),                   C.FAILED),
    (A.CLIMBING,             O.DONE,     (end_takeoff,),                    C.AIRBORNE),
    (A.CLIMBING,             O.ELAPSED,  (fail(climb_not_done),),           C.FAILED),
)

ARDUPILOT = FlightTable("ardupilot", {**COMMON_PHASES, **ARDUPILOT_PHASES},
                        COMMON_ROWS + ARDUPILOT_ROWS, takeoff=A.CONNECTING)
