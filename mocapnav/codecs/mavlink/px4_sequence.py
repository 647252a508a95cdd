"""PX4's take-off as a transition table (the landing, disarm and failure rows are shared:
:data:`~mocapnav.codecs.mavlink.sequences.COMMON_ROWS`).

stream, ARM, OFFBOARD_LEAD_S of stream, DO_SET_MODE OFFBOARD, climb with +z velocity
setpoints to ``takeoff_alt_m``. What PX4 asks for, row by row:

- Offboard mode (docs.px4.io, "Offboard Mode"): "the vehicle must be already be receiving a
  stream of MAVLink setpoint messages ... before arming in offboard mode or switching to
  offboard mode", at more than 2 Hz (``COM_OF_LOSS_T`` trips the failsafe otherwise); the
  commander refuses the mode switch until it has seen the stream for about a second, hence
  WARMING_UP.
- Arming (commander ``handle_command`` VEHICLE_CMD_COMPONENT_ARM_DISARM): answered with
  COMMAND_ACK; a refused pre-flight check is DENIED or TEMPORARILY_REJECTED (retried by the
  exchange engine).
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
    report_error,
    stream_on,
)
from mocapnav.codecs.mavlink.session_events import SessionState

OFFBOARD_LEAD_S = 1.2
"""Setpoints stream this long before OFFBOARD is requested: PX4 wants about 1 s, plus margin."""


class Px4Phase(enum.Enum):
    CONNECTING = "connecting"      # waiting for the first heartbeat
    ARMED_CHECK = "armed_check"    # connected, streaming: armed already?
    ARMING = "arming"              # COMPONENT_ARM_DISARM 1 sent
    WARMING_UP = "warming_up"      # armed, streaming setpoints before OFFBOARD
    OFFBOARD = "offboard"          # DO_SET_MODE OFFBOARD sent
    CLIMBING = "climbing"          # +z velocity setpoints to the takeoff altitude


def climb(s: Crew, now_s: float) -> None:
    """The setpoints climb (the sequencer's setpoint) until the take-off ends."""
    s.climbing = True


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
    P.ARMED_CHECK: PhaseSpec(None, Check(armed)),
    P.ARMING: PhaseSpec(S.ARMING, Command(MavCmd.COMPONENT_ARM_DISARM, (1.0, 0.0), "arm")),
    P.WARMING_UP: PhaseSpec(S.WARMING_UP, Wait(offboard_lead_over)),
    # DO_SET_MODE: base mode CUSTOM_MODE_ENABLED, PX4 main mode OFFBOARD, no sub mode
    P.OFFBOARD: PhaseSpec(S.MODE_REQUEST, Command(
        MavCmd.DO_SET_MODE, (1.0, float(PX4_MAIN_MODE_OFFBOARD), 0.0), "switch to OFFBOARD")),
    P.CLIMBING: PhaseSpec(S.TAKING_OFF, Wait(climb_deadline, climbed), entry=(climb,)),
})

PX4_ROWS: tuple[Row, ...] = (
    # phase          outcome     do                          next
    (P.CONNECTING,   O.DONE,     (note_ground, stream_on),   P.ARMED_CHECK),
    (P.CONNECTING,   O.ELAPSED,  (fail(no_heartbeat),),      C.FAILED),
    (P.ARMED_CHECK,  O.YES,      (),                         P.WARMING_UP),
    (P.ARMED_CHECK,  O.NO,       (),                         P.ARMING),
    (P.ARMING,       O.ACCEPTED, (assume_armed,),            P.WARMING_UP),
    (P.ARMING,       O.REFUSED,  (report_error,),            C.FAILED),
    (P.WARMING_UP,   O.ELAPSED,  (),                         P.OFFBOARD),
    (P.OFFBOARD,     O.ACCEPTED, (assume_guided,),           P.CLIMBING),
    (P.OFFBOARD,     O.REFUSED,  (report_error,),            C.FAILED),
    (P.CLIMBING,     O.DONE,     (end_takeoff,),             C.AIRBORNE),
    (P.CLIMBING,     O.ELAPSED,  (fail(climb_timed_out),),   C.FAILED),
)

PX4 = FlightTable("px4", {**COMMON_PHASES, **PX4_PHASES}, COMMON_ROWS + PX4_ROWS,
                  takeoff=P.CONNECTING)
