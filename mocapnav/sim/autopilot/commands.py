"""COMMAND_LONG as the simulated autopilot executes it: one MAV_RESULT (and a reason) each.

COMPONENT_ARM_DISARM, DO_SET_MODE (PX4: OFFBOARD, POSCTL, AUTO.LOITER, AUTO.TAKEOFF,
AUTO.LAND; ArduCopter: STABILIZE, GUIDED, LOITER, RTL, LAND, BRAKE), NAV_TAKEOFF (PX4:
param7 AMSL, NaN: MIS_TAKEOFF_ALT; ArduCopter: metres above home, in GUIDED), NAV_LAND,
REQUEST_MESSAGE, GET_HOME_POSITION, SET_MESSAGE_INTERVAL, REQUEST_AUTOPILOT_CAPABILITIES;
others UNSUPPORTED. The vehicle's commander decides; this module maps MAVLink onto it.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import FORCE_ARM_MAGIC, CommandLong, MavCmd, MavResult
from mocapnav.sim.autopilot.streams import StreamSchedule
from mocapnav.sim.autopilot.telemetry import (
    MSG_AUTOPILOT_VERSION,
    MSG_HOME_POSITION,
    Telemetry,
)
from mocapnav.sim.model import ardupilot as apm
from mocapnav.sim.model.commanding import CommandReply, Verdict
from mocapnav.sim.model.multicopter import MulticopterDynamics
from mocapnav.sim.model.px4 import Px4Nav, Px4Vehicle

_VERDICT_RESULT = {
    Verdict.ACCEPTED: MavResult.ACCEPTED,
    Verdict.TEMPORARILY_REJECTED: MavResult.TEMPORARILY_REJECTED,
    Verdict.DENIED: MavResult.DENIED,
    Verdict.FAILED: MavResult.FAILED,
}

Outcome = tuple[MavResult, str, int | None]
"""A command's result, the reason for a refusal, and the message to send after the ack."""


class CommandHandler:
    """Executes commands on ``vehicle``; requested messages are checked against
    ``telemetry``, intervals set in ``streams``."""

    def __init__(self, vehicle: MulticopterDynamics, telemetry: Telemetry,
                 streams: StreamSchedule, *, ardupilot: bool) -> None:
        self.vehicle = vehicle
        self.telemetry = telemetry
        self.streams = streams
        self.apm = ardupilot

    def execute(self, t_s: float, cmd: CommandLong, now_s: float) -> Outcome:
        """``cmd`` at simulator time ``t_s`` (the caller's clock reads ``now_s``)."""
        try:
            return self._execute(t_s, cmd, now_s)
        except (ValueError, OverflowError) as e:   # NaN/inf where an integer was expected
            return MavResult.DENIED, f"bad parameter: {e}", None

    def _execute(self, t: float, cmd: CommandLong, now_s: float) -> Outcome:
        v = self.vehicle
        p = cmd.params
        c = cmd.command
        reply: CommandReply
        if c == MavCmd.COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                was = v.armed
                reply = v.arm(t)
                if reply.accepted and not was and self.telemetry.origin is not None:
                    self.telemetry.set_home()     # both autopilots set home on arming
            elif p[0] == 0.0:
                reply = v.disarm(t, force=p[1] == FORCE_ARM_MAGIC)
            else:
                return MavResult.DENIED, f"param1 {p[0]} is neither 0 nor 1", None
        elif c == MavCmd.DO_SET_MODE:
            if not int(p[0]) & mavcommon.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MavResult.DENIED, "only custom modes are simulated", None
            reply = self._set_mode(t, int(p[1]), int(p[2]))
        elif c == MavCmd.NAV_TAKEOFF:
            reply = v.takeoff(t, self._takeoff_altitude(p[6]))
        elif c == MavCmd.NAV_LAND:
            reply = v.land(t)
        elif c in (MavCmd.REQUEST_MESSAGE, MavCmd.GET_HOME_POSITION):
            msg_id = int(p[0]) if c == MavCmd.REQUEST_MESSAGE else MSG_HOME_POSITION
            if msg_id not in self.streams.requestable:
                return MavResult.UNSUPPORTED, f"message {msg_id} not simulated", None
            if not self.telemetry.available(msg_id, t):
                if self.apm:
                    # GCS_Common.cpp handle_command_request_message: ACCEPTED, and the
                    # message goes out only if it can (no origin yet: nothing)
                    return MavResult.ACCEPTED, "", None
                return MavResult.FAILED, f"message {msg_id} not available yet", None
            return MavResult.ACCEPTED, "", msg_id
        elif c == MavCmd.SET_MESSAGE_INTERVAL:
            result, reason = self.streams.set_interval(int(p[0]), p[1], now_s)
            return result, reason, None
        elif c == MavCmd.REQUEST_AUTOPILOT_CAPABILITIES:
            return MavResult.ACCEPTED, "", MSG_AUTOPILOT_VERSION
        else:
            return MavResult.UNSUPPORTED, f"command {c} not simulated", None
        result = _VERDICT_RESULT[reply.verdict]
        if self.apm and result is not MavResult.ACCEPTED:
            result = MavResult.FAILED                # ArduPilot answers FAILED to a refusal
        return result, reply.reason, None

    def _takeoff_altitude(self, param7: float) -> float | None:
        if not math.isfinite(param7):
            return None
        if self.apm:
            return param7                            # ArduCopter: metres above home
        origin = self.telemetry.origin
        if origin is None:
            return None                              # PX4 without an origin: MIS_TAKEOFF_ALT
        return param7 - origin[2]                    # PX4: AMSL

    def _set_mode(self, t: float, main: int, sub: int) -> CommandReply:
        v = self.vehicle
        if isinstance(v, apm.ArduCopterVehicle):
            return v.set_mode(t, main)               # param2 is the Copter mode number
        assert isinstance(v, Px4Vehicle)
        nav = next((n for n in Px4Nav if n.value == (main, sub)), None)
        if nav is Px4Nav.OFFBOARD:
            return v.request_offboard(t)
        if nav in (Px4Nav.LOITER, Px4Nav.POSCTL):
            return v.hold(t, nav)
        if nav is Px4Nav.LAND:
            return v.land(t)
        if nav is Px4Nav.TAKEOFF:
            return v.takeoff(t)
        return CommandReply(Verdict.DENIED, f"mode {main}.{sub} not simulated")
