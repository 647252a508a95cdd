"""The MAVLink vehicle session without an event loop: bytes and ``now_s`` in, bytes and events out.

The vehicle's side is played with the pure codec's :class:`VehicleEndpoint` (and, for
ArduCopter's heartbeat, which it cannot send, with pymavlink directly); every datagram the
session sends is decoded by a fresh, strict pymavlink parser, the independent reference.
Time only moves when a test says so: :meth:`Rig.advance` calls ``handle_timer`` at each of
the session's deadlines.
"""

from __future__ import annotations

import ast
import math
import random
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink import (
    FORCE_ARM_MAGIC,
    PX4_CUSTOM_MODE_OFFBOARD,
    TYPE_MASK_VELOCITY_YAW_RATE,
    CompanionEndpoint,
    LandedState,
    MavCmd,
    MavFrame,
    MavResult,
    VehicleEndpoint,
    VelocitySetpoint,
    px4_custom_mode,
)
from mocapnav.codecs.mavlink import session as session_module
from mocapnav.codecs.mavlink.sequences import REASON_WAIT_S
from mocapnav.codecs.mavlink.telemetry import CHECK_PERIOD_S
from mocapnav.codecs.mavlink.session import (
    ACK_RETRIES,
    ACK_TIMEOUT_S,
    CLIMB_MIN_SPEED_MPS,
    CLIMB_SPEED_MPS,
    CONNECT_TIMEOUT_S,
    CONNECTED_TIMEOUT_S,
    HEARTBEAT_PERIOD_S,
    LAND_FALLBACK_SPEED_MPS,
    OFFBOARD_LEAD_S,
    ARM_RETRY_S,
    ARM_TIMEOUT_S,
    AUTO_DISARM_WAIT_S,
    REJECT_RETRIES,
    REJECT_RETRY_S,
    SETPOINT_PERIOD_S,
    CommandAnswered,
    SessionEvent,
    SessionFailed,
    SessionState,
    SessionStatus,
    SessionWarning,
    StateChanged,
    StatusChanged,
    StreamChanged,
    VehicleConnected,
    VehicleSession,
)
from mocapnav.core.types import BodyPose, DroneMode, LinkAction, LinkCommand, VelocityCommand
from mocapnav.errors import LinkError

SP = "SET_POSITION_TARGET_LOCAL_NED"
ALT_M = 1.0


def stock(data: bytes) -> mavcommon.MAVLink_message:
    """The one message of a datagram, by a fresh, strict pymavlink parser (CRC checked)."""
    parser = mavcommon.MAVLink(None)
    msgs = parser.parse_buffer(data) or []
    assert len(msgs) == 1 and parser.buf_len() == 0, msgs
    assert msgs[0].get_type() not in ("BAD_DATA", "UNKNOWN")
    return msgs[0]


def ardupilot_heartbeat(custom_mode: int = 0, armed: bool = False) -> bytes:
    """ArduCopter's HEARTBEAT (VehicleEndpoint only speaks as PX4)."""
    mav = mavcommon.MAVLink(None, srcSystem=1, srcComponent=1)
    base = mavcommon.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
        mavcommon.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
    return mav.heartbeat_encode(mavcommon.MAV_TYPE_QUADROTOR,
                                mavcommon.MAV_AUTOPILOT_ARDUPILOTMEGA, base, custom_mode,
                                mavcommon.MAV_STATE_STANDBY).pack(mav)


class Rig:
    """A session, a vehicle endpoint and a clock that moves only when told."""

    def __init__(self, flavour: str = "px4", takeoff_alt_m: float = ALT_M, **kw) -> None:
        self.s = VehicleSession(flavour, takeoff_alt_m, peer="test-vehicle", **kw)
        self.v = VehicleEndpoint(1, 1)
        self.t = 0.0
        self.sent: list[tuple[float, mavcommon.MAVLink_message]] = []
        self.raw: list[bytes] = []
        self.events: list[SessionEvent] = []

    def _take(self, events: list[SessionEvent]) -> list[SessionEvent]:
        self.events += events
        for data in self.s.datagrams_to_send():
            self.raw.append(data)
            self.sent.append((self.t, stock(data)))
        return events

    # inputs
    def start(self) -> list[SessionEvent]:
        return self._take(self.s.start(self.t))

    def feed(self, data: bytes) -> list[SessionEvent]:
        return self._take(self.s.feed(data, self.t))

    def request(self, action: LinkAction, v_b=(0.0, 0.0, 0.0), rate=0.0) -> list[SessionEvent]:
        return self._take(self.s.request(LinkCommand(action, VelocityCommand(v_b, rate)), self.t))

    def advance(self, t_end: float) -> None:
        """Run every deadline up to ``t_end``, as an event loop would, then set the clock."""
        while (d := self.s.next_deadline_s()) is not None and d <= t_end:
            self.t = max(self.t, d)
            self._take(self.s.handle_timer(self.t))
            after = self.s.next_deadline_s()
            assert after is None or after > self.t, "handle_timer left a deadline due"
        self.t = max(self.t, t_end)

    # the vehicle
    def heartbeat(self, custom_mode: int = 0, armed: bool = False) -> list[SessionEvent]:
        return self.feed(self.v.encode_heartbeat(custom_mode, armed))

    def ack(self, command: int, result: MavResult = MavResult.ACCEPTED) -> list[SessionEvent]:
        return self.feed(self.v.encode_command_ack(command, result, target_system=255,
                                                   target_component=191))

    def at(self, z_m: float, landed: LandedState | None = None) -> list[SessionEvent]:
        events = self.feed(self.v.encode_local_position_ned(self.t, (0.0, 0.0, z_m),
                                                            (0.0, 0.0, 0.0)))
        if landed is not None:
            events += self.feed(self.v.encode_extended_sys_state(landed))
        return events

    # what the session sent and said
    def messages(self, kind: str, since_s: float = -1.0) -> list[mavcommon.MAVLink_message]:
        return [m for t, m in self.sent if m.get_type() == kind and t >= since_s]

    def times(self, kind: str) -> list[float]:
        return [t for t, m in self.sent if m.get_type() == kind]

    def commands(self) -> list[tuple[float, mavcommon.MAVLink_message]]:
        """The sequences' COMMAND_LONGs (the telemetry requests aside: see test_telemetry_*)."""
        return [(t, m) for t, m in self.sent if m.get_type() == "COMMAND_LONG"
                and m.command != MavCmd.SET_MESSAGE_INTERVAL]

    def interval_requests(self) -> list[tuple[float, int, float]]:
        """SET_MESSAGE_INTERVAL sent: (time, message id, interval in us)."""
        return [(t, round(m.param1), m.param2) for t, m in self.sent
                if m.get_type() == "COMMAND_LONG" and m.command == MavCmd.SET_MESSAGE_INTERVAL]

    def last_command(self) -> mavcommon.MAVLink_message:
        return self.commands()[-1][1]

    def states(self) -> list[SessionState]:
        return [e.state for e in self.events if isinstance(e, StateChanged)]

    def status(self) -> SessionStatus:
        return self.s.status(self.t)


def gps_global_origin(lat_deg: float = 47.397742, lon_deg: float = 8.545594,
                      alt_m: float = 488.0) -> bytes:
    """ArduPilot's answer to SET_GPS_GLOBAL_ORIGIN."""
    mav = mavcommon.MAVLink(None, srcSystem=1, srcComponent=1)
    return mav.gps_global_origin_encode(round(lat_deg * 1e7), round(lon_deg * 1e7),
                                        round(alt_m * 1e3), 0).pack(mav)


def connected_rig(flavour: str = "px4", origin: bool = True) -> Rig:
    """Connected, on the ground; a PX4 whose GPS_GLOBAL_ORIGIN was heard (``origin``)."""
    rig = Rig(flavour)
    rig.start()
    if flavour == "px4":
        rig.heartbeat()
        if origin:
            rig.feed(gps_global_origin())
    else:
        rig.feed(ardupilot_heartbeat())
    rig.at(0.0, LandedState.ON_GROUND)
    return rig


def airborne_px4() -> Rig:
    """PX4 in OFFBOARD at the takeoff altitude, state AIRBORNE."""
    rig = connected_rig()
    rig.t = 0.5
    rig.request(LinkAction.TAKEOFF)
    rig.advance(rig.t + OFFBOARD_LEAD_S)
    rig.ack(MavCmd.DO_SET_MODE)
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    rig.advance(rig.t + 0.5)
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=True)
    rig.at(ALT_M, LandedState.IN_AIR)
    assert rig.s.state is SessionState.AIRBORNE
    return rig


# -- heartbeats and connection -----------------------------------------------------------------
def test_heartbeat_at_start_then_every_second_and_nothing_else_while_idle() -> None:
    rig = Rig()
    rig.start()
    assert rig.s.next_deadline_s() == HEARTBEAT_PERIOD_S
    rig.advance(5.5)
    assert rig.times("HEARTBEAT") == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    assert len(rig.sent) == 6                                  # no setpoints without a takeoff
    for _, hb in rig.sent:
        assert hb.type == mavcommon.MAV_TYPE_ONBOARD_CONTROLLER
        assert hb.autopilot == mavcommon.MAV_AUTOPILOT_INVALID
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (255, 191)
    assert rig.s.stats.heartbeats == 0 and rig.s.stats.sent == 6


def test_nothing_is_queued_before_start_or_after_close() -> None:
    s = VehicleSession()
    pose = BodyPose("drone", (0.0, 0.0, 0.5), (0.0, 0.0, 0.0, 1.0), 0.0)
    s.send_pose(pose, 0.1, 0.1)
    s.request(LinkCommand(LinkAction.TAKEOFF), 0.1)
    assert s.datagrams_to_send() == [] and s.next_deadline_s() is None
    s.start(1.0)
    assert [stock(d).get_type() for d in s.datagrams_to_send()] == ["HEARTBEAT"]
    s.close()
    s.handle_timer(10.0)
    s.send_pose(pose, 10.0, 10.0)
    assert s.datagrams_to_send() == [] and s.next_deadline_s() is None


def test_first_heartbeat_connects_and_three_silent_seconds_disconnect() -> None:
    rig = Rig()
    rig.start()
    rig.t = 0.3
    events = rig.heartbeat(px4_custom_mode(1))                  # MANUAL, disarmed
    connected = [e for e in events if isinstance(e, VehicleConnected)]
    assert len(connected) == 1 and connected[0].detail == "vehicle 1/1 px4 MANUAL"
    assert rig.s.target == (1, 1)
    assert [e.status for e in events if isinstance(e, StatusChanged)] == [
        SessionStatus(DroneMode.LANDED, None, True, True)]   # past BOOT: ready
    rig.feed(rig.v.encode_sys_status(87, 15.9))
    assert rig.status().battery_pct == 87.0
    # other talkers are counted, not followed
    rig.feed(VehicleEndpoint(2, 1).encode_heartbeat(PX4_CUSTOM_MODE_OFFBOARD, True))
    rig.feed(CompanionEndpoint().encode_heartbeat())
    rig.feed(VehicleEndpoint(2, 1).encode_command_ack(400, MavResult.ACCEPTED))
    rig.feed(b"\xfd\x09\x00\x00junk that is no frame at all")
    st = rig.s.stats
    assert (st.foreign, st.malformed, st.heartbeats, st.received) == (3, 1, 1, 6)
    assert rig.s.target == (1, 1) and rig.status().mode is DroneMode.LANDED
    # silence: "connected" ends exactly CONNECTED_TIMEOUT_S after the last heartbeat
    rig.events.clear()
    rig.advance(0.3 + CONNECTED_TIMEOUT_S - 0.01)
    assert rig.status().connected
    rig.advance(0.3 + CONNECTED_TIMEOUT_S)
    assert rig.t == pytest.approx(0.3 + CONNECTED_TIMEOUT_S)
    assert [e.status for e in rig.events if isinstance(e, StatusChanged)] == [
        SessionStatus(DroneMode.UNKNOWN, 87.0, False)]


def test_takeoff_without_a_heartbeat_fails_after_the_connect_timeout() -> None:
    rig = Rig()
    rig.start()
    rig.t = 1.0
    rig.request(LinkAction.TAKEOFF)
    assert rig.s.state is SessionState.CONNECTING and rig.status().mode is DroneMode.UNKNOWN
    rig.advance(1.0 + CONNECT_TIMEOUT_S - 0.01)
    assert rig.s.state is SessionState.CONNECTING
    rig.advance(1.0 + CONNECT_TIMEOUT_S)
    failures = [e for e in rig.events if isinstance(e, SessionFailed)]
    assert len(failures) == 1 and failures[0].t_s == pytest.approx(1.0 + CONNECT_TIMEOUT_S)
    assert str(failures[0].error) == "no HEARTBEAT from test-vehicle within 5 s"
    assert rig.s.state is SessionState.FAILED and rig.commands() == []


def test_takeoff_waits_for_the_first_heartbeat() -> None:
    rig = Rig()
    rig.start()
    rig.request(LinkAction.TAKEOFF)
    rig.advance(2.0)
    assert rig.commands() == [] and rig.messages(SP) == []
    rig.heartbeat()
    assert rig.s.state is SessionState.ORIGIN                # PX4: its origin asked for first
    assert rig.last_command().command == MavCmd.REQUEST_MESSAGE
    assert rig.messages(SP) == []


# -- takeoff -----------------------------------------------------------------------------------
def test_px4_takeoff_warm_up_offboard_arm_climb_airborne() -> None:
    rig = connected_rig()
    rig.t = 0.5
    rig.request(LinkAction.TAKEOFF)
    # the origin is known: the stream starts at once, nothing else
    assert [m.get_type() for t, m in rig.sent if t == 0.5] == [SP]
    assert rig.s.state is SessionState.WARMING_UP and rig.status().mode is DroneMode.TAKING_OFF
    # OFFBOARD only after OFFBOARD_LEAD_S of stream, which never lapses meanwhile
    rig.advance(0.5 + OFFBOARD_LEAD_S - 0.01)
    assert rig.commands() == []
    rig.advance(0.5 + OFFBOARD_LEAD_S)
    t_mode, mode = rig.commands()[-1]
    assert t_mode == pytest.approx(0.5 + OFFBOARD_LEAD_S)
    assert (mode.command, mode.param1, mode.param2, mode.param3) == (176, 1.0, 6.0, 0.0)
    assert rig.s.state is SessionState.MODE_REQUEST
    sp_t = rig.times(SP)
    assert sp_t[0] == 0.5 and max(b - a for a, b in zip(sp_t, sp_t[1:])) <= SETPOINT_PERIOD_S + 1e-9
    assert len(sp_t) >= OFFBOARD_LEAD_S / SETPOINT_PERIOD_S
    assert all(m.vz == 0.0 for m in rig.messages(SP))            # on the ground: zero
    rig.ack(MavCmd.DO_SET_MODE)
    # disarmed in OFFBOARD (it needs a local position only, Hold a global one), then ARM
    arm = rig.last_command()
    assert (arm.command, arm.param1, arm.param2, arm.confirmation) == (400, 1.0, 0.0, 0)
    assert (arm.target_system, arm.target_component) == (1, 1)
    assert rig.s.state is SessionState.ARMING
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    assert rig.s.state is SessionState.TAKING_OFF
    # the climb: full speed low down, slowed near the top, airborne within CLIMB_DONE_M
    t_climb = rig.t
    rig.advance(t_climb + 0.2)
    assert {m.vz for m in rig.messages(SP, t_climb + 0.01)} == {-CLIMB_SPEED_MPS}  # FRD: up < 0
    rig.at(0.8, LandedState.IN_AIR)
    rig.advance(rig.t + 0.1)
    assert rig.messages(SP)[-1].vz == pytest.approx(-0.2)
    rig.at(0.9)
    rig.advance(rig.t + 0.1)
    assert rig.messages(SP)[-1].vz == pytest.approx(-CLIMB_MIN_SPEED_MPS)
    assert rig.s.state is SessionState.TAKING_OFF
    rig.at(0.96)
    assert rig.s.state is SessionState.AIRBORNE
    t_air = rig.t
    rig.advance(t_air + 0.2)
    assert all(m.vz == 0.0 for m in rig.messages(SP, t_air))
    assert rig.states() == [SessionState.CONNECTING, SessionState.WARMING_UP,
                            SessionState.MODE_REQUEST, SessionState.ARMING,
                            SessionState.TAKING_OFF, SessionState.AIRBORNE]
    acks = [e.detail for e in rig.events if isinstance(e, CommandAnswered)]
    assert acks == ["switch to OFFBOARD: accepted", "arm: accepted"]
    assert rig.status().mode is DroneMode.FLYING           # OFFBOARD (by its ack), in the air
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=True)
    assert rig.status().mode is DroneMode.FLYING           # ... and by the heartbeat
    assert len(rig.commands()) == 2 and rig.s.stats.resends == 0


def test_px4_without_an_origin_gets_one_before_the_stream_starts() -> None:
    rig = connected_rig(origin=False)
    rig.t = 0.5
    rig.request(LinkAction.TAKEOFF)
    ask = rig.last_command()
    assert (ask.command, ask.param1) == (int(MavCmd.REQUEST_MESSAGE), 49.0)
    assert rig.s.state is SessionState.ORIGIN
    rig.ack(MavCmd.REQUEST_MESSAGE, MavResult.FAILED)       # EKF2 has no origin
    (origin,) = rig.messages("SET_GPS_GLOBAL_ORIGIN")
    assert (origin.latitude, origin.longitude, origin.altitude) == (473977420, 85455940, 488000)
    assert rig.messages(SP) == []                           # no stream before the origin
    rig.t = 0.6
    rig.feed(gps_global_origin())
    assert rig.s.state is SessionState.WARMING_UP and rig.times(SP) == [0.6]


def test_px4_with_an_origin_is_not_given_another() -> None:
    rig = connected_rig(origin=False)
    rig.request(LinkAction.TAKEOFF)
    rig.ack(MavCmd.REQUEST_MESSAGE)
    rig.feed(gps_global_origin(47.0, 8.0, 400.0))           # the answer: it has one
    assert rig.s.state is SessionState.WARMING_UP
    assert rig.messages("SET_GPS_GLOBAL_ORIGIN") == []


def test_px4_takeoff_skips_arming_when_armed_and_times_out_a_stuck_climb() -> None:
    rig = Rig()
    rig.start()
    rig.heartbeat(armed=True)
    rig.at(0.0, LandedState.ON_GROUND)
    rig.feed(gps_global_origin())
    rig.request(LinkAction.TAKEOFF)
    assert rig.s.state is SessionState.WARMING_UP and rig.commands() == []
    rig.advance(OFFBOARD_LEAD_S)
    rig.ack(MavCmd.DO_SET_MODE)
    assert [c.command for _, c in rig.commands()] == [176]     # armed already: no ARM
    rig.at(0.4, LandedState.IN_AIR)
    timeout_s = ALT_M / CLIMB_MIN_SPEED_MPS + 10.0
    rig.advance(OFFBOARD_LEAD_S + timeout_s - 0.1)
    assert rig.s.state is SessionState.TAKING_OFF
    rig.advance(OFFBOARD_LEAD_S + timeout_s)
    (failure,) = [e for e in rig.events if isinstance(e, SessionFailed)]
    assert str(failure.error) == (f"climb to 1 m timed out after {timeout_s:g} s at 0.40 m")
    assert rig.s.state is SessionState.FAILED and rig.s.streaming   # in the air: keep streaming
    rig.advance(rig.t + 0.2)
    assert all(m.vz == 0.0 for m in rig.messages(SP, failure.t_s))  # holding, no more climb


def test_ardupilot_takeoff_sets_the_ekf_origin_first() -> None:
    rig = connected_rig("ardupilot")
    rig.t = 0.5
    rig.request(LinkAction.TAKEOFF)
    assert [m.get_type() for t, m in rig.sent if t == 0.5] == [SP, "SET_GPS_GLOBAL_ORIGIN"]
    (origin,) = rig.messages("SET_GPS_GLOBAL_ORIGIN")
    assert (origin.latitude, origin.longitude, origin.altitude) == (473977420, 85455940, 488000)
    assert origin.target_system == 1
    assert rig.s.state is SessionState.ORIGIN
    rig.advance(0.5 + session_module.ORIGIN_RESEND_S + 0.01)     # unanswered: again, and asked
    again = [m.get_type() for t, m in rig.sent if t > 0.5]
    assert again.count("SET_GPS_GLOBAL_ORIGIN") == 1
    request = rig.last_command()
    assert (request.command, request.param1) == (int(MavCmd.REQUEST_MESSAGE), 49.0)
    rig.feed(gps_global_origin())
    assert rig.s.state is SessionState.MODE_REQUEST
    assert (rig.last_command().command, rig.last_command().param2) == (176, 4.0)


def test_ardupilot_without_an_origin_fails_naming_it() -> None:
    rig = connected_rig("ardupilot")
    rig.request(LinkAction.TAKEOFF)
    rig.advance(session_module.ORIGIN_TIMEOUT_S + 1.0)
    (failure,) = [e for e in rig.events if isinstance(e, SessionFailed)]
    assert "no GPS_GLOBAL_ORIGIN" in str(failure.error)
    assert rig.s.state is SessionState.FAILED and not rig.s.streaming   # on the ground: stop
    assert not [c for _, c in rig.commands() if c.command == int(MavCmd.COMPONENT_ARM_DISARM)]


def test_ardupilot_takeoff_guided_arm_nav_takeoff_with_the_stream_paused() -> None:
    rig = connected_rig("ardupilot")
    rig.feed(gps_global_origin())          # the origin was confirmed before: straight to GUIDED
    rig.t = 0.5
    rig.request(LinkAction.TAKEOFF)
    assert [m.get_type() for t, m in rig.sent if t == 0.5] == [SP, "COMMAND_LONG"]
    mode = rig.last_command()
    assert (mode.command, mode.param1, mode.param2, mode.param3) == (176, 1.0, 4.0, 0.0)
    assert rig.s.state is SessionState.MODE_REQUEST
    rig.ack(MavCmd.DO_SET_MODE)
    arm = rig.last_command()
    assert (arm.command, arm.param1, arm.param2) == (400, 1.0, 0.0)
    assert rig.s.state is SessionState.ARMING
    rig.t = 0.6
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    takeoff = rig.last_command()
    assert takeoff.command == 22 and takeoff.param7 == ALT_M
    assert math.isnan(takeoff.param4) and (takeoff.param1, takeoff.param2) == (0.0, 0.0)
    assert rig.s.state is SessionState.TAKING_OFF and rig.s.streaming
    rig.ack(MavCmd.NAV_TAKEOFF)
    rig.advance(1.5)
    rig.feed(ardupilot_heartbeat(4, armed=True))
    rig.at(0.5, LandedState.TAKEOFF)
    rig.advance(2.0)
    assert rig.messages(SP, 0.6) == []                     # paused while ArduCopter climbs
    assert rig.status().mode is DroneMode.TAKING_OFF
    rig.at(ALT_M - 0.04, LandedState.IN_AIR)
    assert rig.s.state is SessionState.AIRBORNE
    rig.advance(2.5)
    resumed = rig.times(SP)
    assert resumed and resumed[-1] > 2.0 and len([t for t in resumed if t > 2.0]) >= 9
    assert rig.status().mode is DroneMode.FLYING           # GUIDED, in the air
    assert rig.states()[-3:] == [SessionState.ARMING, SessionState.TAKING_OFF,
                                 SessionState.AIRBORNE]


def test_flavour_mismatch_is_one_warning() -> None:
    rig = Rig("ardupilot")
    rig.start()
    rig.heartbeat()
    rig.heartbeat()
    warnings = [e.message for e in rig.events if isinstance(e, SessionWarning)]
    assert warnings == ["configured for ardupilot but the vehicle is px4"]


@pytest.mark.parametrize(("flavour", "alt", "message"), [
    ("other", 1.0, "flavour: expected 'px4' or 'ardupilot', got 'other'"),
    ("apm", 1.0, "flavour: expected 'px4' or 'ardupilot', got 'apm'"),
    ("px4", 0.0, "takeoff_alt_m: expected a number > 0, got 0.0"),
    ("px4", math.nan, "takeoff_alt_m: expected a number > 0, got nan"),
])
def test_bad_construction_is_a_value_error(flavour: str, alt: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        VehicleSession(flavour, alt)


# -- answers: refusals, silence, rejections ----------------------------------------------------
def arming_rig(local_position: bool = True, **kw) -> Rig:
    """A PX4 rig whose take-off has reached ARM (origin heard, OFFBOARD accepted)."""
    rig = Rig(**kw)
    rig.start()
    rig.heartbeat()
    rig.feed(gps_global_origin())
    if local_position:
        rig.at(0.0, LandedState.ON_GROUND)
    rig.request(LinkAction.TAKEOFF)
    rig.advance(OFFBOARD_LEAD_S)
    rig.ack(MavCmd.DO_SET_MODE)
    assert rig.s.state is SessionState.ARMING and rig.last_command().command == 400
    return rig


@pytest.mark.parametrize("result", [MavResult.DENIED, MavResult.UNSUPPORTED])
def test_a_final_refusal_fails_with_an_error_naming_it(result: MavResult) -> None:
    rig = arming_rig()
    t_arm = rig.t
    rig.ack(MavCmd.COMPONENT_ARM_DISARM, result)
    rig.feed(rig.v.encode_statustext(2, "Arming denied: manual control lost"))
    rig.advance(t_arm + REASON_WAIT_S)                       # the text follows the ack
    (failure,) = [e for e in rig.events if isinstance(e, SessionFailed)]
    assert isinstance(failure.error, LinkError)
    assert str(failure.error) == (f"arm: the vehicle refused COMPONENT_ARM_DISARM with "
                                  f"{result.name} (MAV_RESULT {int(result)}): the vehicle "
                                  f"says 'Arming denied: manual control lost'")
    assert rig.s.state is SessionState.FAILED
    # on the ground and disarmed: nothing to undo but the stream
    assert [e.on for e in rig.events if isinstance(e, StreamChanged)] == [True, False]
    n = len(rig.sent)
    rig.advance(rig.t + 3.0)
    assert {m.get_type() for _, m in rig.sent[n:]} <= {"HEARTBEAT", "COMMAND_LONG", "TIMESYNC"}
    assert len(rig.commands()) == 2                          # DO_SET_MODE, ARM: no retry
    rig.request(LinkAction.TAKEOFF)                          # the same request: nothing new
    assert len(rig.commands()) == 2
    rig.request(LinkAction.IDLE)
    assert rig.s.state is SessionState.IDLE
    rig.heartbeat()
    rig.request(LinkAction.TAKEOFF)                          # a new request: a new try
    assert rig.s.state is SessionState.WARMING_UP


def test_a_failed_arm_with_a_prearm_text_is_asked_again_until_it_passes() -> None:
    """ArduPilot's answer to a pre-arm failure: FAILED plus "Arm: ..." (AP_Arming::arm)."""
    rig = arming_rig()
    t_arm = rig.t
    rig.ack(MavCmd.COMPONENT_ARM_DISARM, MavResult.FAILED)
    rig.feed(rig.v.encode_statustext(2, "Arm: Gyros inconsistent"))
    assert rig.s.state is SessionState.ARMING and len(rig.commands()) == 2
    rig.advance(t_arm + ARM_RETRY_S)
    assert len(rig.commands()) == 3 and rig.last_command().command == 400
    (warning,) = [e.message for e in rig.events if isinstance(e, SessionWarning)]
    assert warning == ("the vehicle refuses to arm (Arm: Gyros inconsistent); asking again "
                       f"until {ARM_TIMEOUT_S:g} s")
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    assert rig.s.state is SessionState.TAKING_OFF
    assert not [e for e in rig.events if isinstance(e, SessionFailed)]


def test_arming_waits_while_the_vehicle_boots_or_its_prearm_checks_fail() -> None:
    rig = Rig()
    rig.start()
    rig.feed(rig.v.encode_heartbeat(0, False, mavcommon.MAV_STATE_BOOT))
    rig.feed(gps_global_origin())
    rig.request(LinkAction.TAKEOFF)
    rig.advance(OFFBOARD_LEAD_S)
    rig.ack(MavCmd.DO_SET_MODE)
    assert rig.s.state is SessionState.ARMING and rig.last_command().command == 176
    bit = mavcommon.MAV_SYS_STATUS_PREARM_CHECK
    rig.feed(rig.v.encode_sys_status(90, present=bit, enabled=bit, health=0))
    rig.heartbeat()                                              # booted: checks still fail
    t_ready = rig.t
    rig.advance(t_ready + ARM_RETRY_S - 0.1)
    assert rig.last_command().command == 176                     # no ARM yet
    rig.feed(rig.v.encode_sys_status(90, present=bit, enabled=bit, health=bit))
    assert rig.last_command().command == 400                     # ready: at once


def test_a_vehicle_not_ready_is_asked_anyway_every_arm_retry_to_learn_why() -> None:
    rig = arming_rig()
    bit = mavcommon.MAV_SYS_STATUS_PREARM_CHECK
    rig.ack(MavCmd.COMPONENT_ARM_DISARM, MavResult.FAILED)
    rig.feed(rig.v.encode_sys_status(90, present=bit, enabled=bit, health=0))
    t0 = rig.t
    rig.advance(t0 + ARM_RETRY_S + 0.01)                         # the back-off
    n = len(rig.commands())
    rig.advance(t0 + 2 * ARM_RETRY_S + 0.01)                     # not ready: probe anyway
    assert len(rig.commands()) == n + 1 and rig.last_command().command == 400


def test_a_vehicle_that_never_becomes_ready_fails_with_its_own_reason() -> None:
    rig = arming_rig(arm_timeout_s=5.0)
    t_arm = rig.t
    while not [e for e in rig.events if isinstance(e, SessionFailed)]:
        if rig.last_command().command == 400 and rig.s._exchange.busy:
            rig.ack(MavCmd.COMPONENT_ARM_DISARM, MavResult.FAILED)
            rig.feed(rig.v.encode_statustext(2, "PreArm: VisOdom: not healthy"))
        rig.advance(rig.t + 0.1)
        assert rig.t < t_arm + 10.0
    (failure,) = [e for e in rig.events if isinstance(e, SessionFailed)]
    assert t_arm + 5.0 <= failure.t_s <= t_arm + 5.0 + ARM_RETRY_S + REASON_WAIT_S + 0.2
    assert str(failure.error) == ("arm: the vehicle refused COMPONENT_ARM_DISARM with FAILED "
                                  "(MAV_RESULT 4) (asked until arm_timeout_s 5 s): the vehicle "
                                  "says 'PreArm: VisOdom: not healthy'")
    arms = [t for t, m in rig.commands() if m.command == 400]
    assert len(arms) == 1 + math.ceil(5.0 / (ARM_RETRY_S + 0.1))  # every ARM_RETRY_S
    assert rig.s.state is SessionState.FAILED and not rig.s.streaming


def test_an_unanswered_command_is_resent_then_times_out() -> None:
    rig = arming_rig()
    t0 = rig.t
    rig.advance(t0 + 10.0)
    arms = [(t, m) for t, m in rig.commands() if m.command == 400]
    assert [t for t, _ in arms] == pytest.approx(
        [t0 + i * ACK_TIMEOUT_S for i in range(ACK_RETRIES + 1)])
    assert [m.confirmation for _, m in arms] == list(range(ACK_RETRIES + 1))
    assert all((m.command, m.param1) == (400, 1.0) for _, m in arms)
    (failure,) = [e for e in rig.events if isinstance(e, SessionFailed)]
    assert failure.t_s == pytest.approx(t0 + (ACK_RETRIES + 1) * ACK_TIMEOUT_S + REASON_WAIT_S)
    assert str(failure.error) == ("arm: no COMMAND_ACK for COMPONENT_ARM_DISARM from "
                                  "test-vehicle after 4 attempts of 0.5 s")
    assert rig.s.state is SessionState.FAILED and not rig.s.streaming
    st = rig.s.stats
    assert st.resends == ACK_RETRIES
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)                     # too late
    assert st.late_acks == 1 and rig.s.state is SessionState.FAILED


def test_temporary_rejections_are_asked_again_then_after_a_back_off() -> None:
    rig = arming_rig()
    for i in range(REJECT_RETRIES):
        rig.ack(MavCmd.COMPONENT_ARM_DISARM, MavResult.TEMPORARILY_REJECTED)
        assert len(rig.commands()) == i + 2                  # not at once...
        rig.advance(rig.t + REJECT_RETRY_S)
        assert len(rig.commands()) == i + 3                  # ... but REJECT_RETRY_S later
        assert rig.last_command().confirmation == 0
    assert rig.s.stats.rejections == REJECT_RETRIES and rig.s.state is SessionState.ARMING
    answers = [e.detail for e in rig.events if isinstance(e, CommandAnswered)]
    assert answers[1:] == ["arm: temporarily rejected, asking again"] * REJECT_RETRIES
    rig.ack(MavCmd.COMPONENT_ARM_DISARM, MavResult.TEMPORARILY_REJECTED)
    rig.feed(rig.v.encode_statustext(2, "Preflight Fail: heading estimate not stable"))
    n = len(rig.commands())
    rig.advance(rig.t + ARM_RETRY_S)                         # still in time: the back-off
    assert len(rig.commands()) == n + 1 and not [
        e for e in rig.events if isinstance(e, SessionFailed)]
    assert "heading estimate not stable" in [
        e.message for e in rig.events if isinstance(e, SessionWarning)][-1]


def test_in_progress_extends_the_wait_and_stray_acks_are_counted() -> None:
    rig = arming_rig()
    t0 = rig.t
    rig.ack(MavCmd.NAV_LAND)                                 # not the pending command
    assert rig.s.stats.late_acks == 1
    rig.t = t0 + 0.2
    rig.ack(MavCmd.COMPONENT_ARM_DISARM, MavResult.IN_PROGRESS)
    rig.advance(t0 + 5.1)
    assert len(rig.commands()) == 2 and rig.s.state is SessionState.ARMING
    rig.advance(t0 + 5.2)                                    # IN_PROGRESS_TIMEOUT_S after it
    assert len(rig.commands()) == 3 and rig.last_command().confirmation == 1


def test_a_second_ack_in_one_datagram_is_late_and_acks_wait_for_the_whole_datagram() -> None:
    rig = arming_rig()
    ack = rig.v.encode_command_ack(400, MavResult.ACCEPTED, target_system=255,
                                   target_component=191)
    # the ack, then an older heartbeat that still says disarmed: the ack's word stands
    rig.feed(ack + ack + rig.v.encode_heartbeat(0, False))
    assert rig.s.stats.late_acks == 1 and rig.s.state is SessionState.TAKING_OFF


# -- landing, idle, emergency ------------------------------------------------------------------
def test_land_waits_for_the_landed_state_and_the_vehicles_own_disarm() -> None:
    rig = airborne_px4()
    rig.request(LinkAction.LAND)
    land = rig.last_command()
    assert land.command == 21 and math.isnan(land.param4)
    assert rig.s.state is SessionState.LANDING and rig.status().mode is DroneMode.LANDING
    rig.ack(MavCmd.NAV_LAND)
    rig.advance(rig.t + 2.0)
    rig.at(0.02, LandedState.IN_AIR)                         # low, still descending
    assert rig.s.state is SessionState.LANDING and rig.status().mode is DroneMode.LANDING
    rig.at(0.0, LandedState.ON_GROUND)                       # touchdown, still armed
    assert rig.s.state is SessionState.LANDING and rig.s.streaming
    assert rig.status().mode is DroneMode.LANDING            # not landed while armed
    rig.advance(rig.t + 1.0)
    rig.heartbeat(px4_custom_mode(4, 6), armed=False)        # its own auto-disarm
    assert rig.s.state is SessionState.IDLE and not rig.s.streaming
    assert rig.status().mode is DroneMode.LANDED
    assert [c.command for _, c in rig.commands()][-1] == 21   # no disarm of ours
    t_off = rig.t
    rig.advance(t_off + 3.0)
    assert rig.messages(SP, t_off + 0.001) == []


def test_a_vehicle_that_does_not_disarm_itself_is_disarmed_after_touchdown() -> None:
    rig = airborne_px4()
    rig.request(LinkAction.LAND)
    rig.ack(MavCmd.NAV_LAND)
    rig.at(0.0, LandedState.ON_GROUND)
    t_down = rig.t
    rig.advance(t_down + 2.0)
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=True)      # still armed
    rig.advance(t_down + AUTO_DISARM_WAIT_S - 0.01)
    assert rig.last_command().command == 21
    rig.advance(t_down + AUTO_DISARM_WAIT_S)
    disarm = rig.last_command()
    assert (disarm.command, disarm.param1, disarm.param2) == (400, 0.0, 0.0)
    assert "did not disarm itself" in [
        e.message for e in rig.events if isinstance(e, SessionWarning)][-1]
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    assert rig.status().mode is DroneMode.LANDING            # accepted, not yet reported
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=False)
    assert rig.s.state is SessionState.IDLE and rig.status().mode is DroneMode.LANDED
    assert rig.states()[-3:] == [SessionState.LANDING, SessionState.DISARMING,
                                 SessionState.IDLE]


def test_a_disarm_refused_in_the_air_is_never_sent_before_touchdown() -> None:
    rig = airborne_px4()
    rig.request(LinkAction.LAND)
    rig.ack(MavCmd.NAV_LAND)
    for i in range(40):                                      # 4 s of descent at 10 Hz
        rig.at(max(0.0, ALT_M - 0.05 * i), LandedState.LANDING)
        if i % 10 == 0:
            rig.heartbeat(px4_custom_mode(4, 6), armed=True)
        rig.advance(rig.t + 0.1)
    assert [c.command for _, c in rig.commands()][-1] == 21
    assert rig.status().mode is DroneMode.LANDING


def test_a_refused_land_descends_on_setpoints() -> None:
    rig = airborne_px4()
    rig.request(LinkAction.LAND)
    rig.ack(MavCmd.NAV_LAND, MavResult.DENIED)
    (warning,) = [e.message for e in rig.events if isinstance(e, SessionWarning)]
    assert "refused NAV_LAND with DENIED" in warning and "velocity setpoints" in warning
    t0 = rig.t
    rig.advance(t0 + 0.5)
    descent = [m.vz for m in rig.messages(SP, t0 + 0.001)]
    assert len(descent) >= 9 and descent == pytest.approx([LAND_FALLBACK_SPEED_MPS] * len(descent))
    rig.at(0.0, LandedState.ON_GROUND)
    rig.advance(rig.t + 0.2)
    assert rig.messages(SP)[-1].vz == 0.0
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=False)
    assert rig.s.state is SessionState.IDLE
    assert not [e for e in rig.events if isinstance(e, SessionFailed)]


def test_idle_in_the_air_is_refused_with_a_warning() -> None:
    rig = airborne_px4()
    rig.request(LinkAction.IDLE)
    assert rig.s.state is SessionState.AIRBORNE and rig.s.streaming
    assert [e.message for e in rig.events if isinstance(e, SessionWarning)] == [
        "IDLE requested in the air: holding with zero setpoints instead"]


def test_emergency_force_disarms_and_stops_the_stream() -> None:
    rig = airborne_px4()
    rig.request(LinkAction.FLY, (0.3, 0.0, 0.0))
    rig.advance(rig.t + 0.2)
    rig.request(LinkAction.EMERGENCY)
    t_stop = rig.t
    kill = rig.last_command()
    assert (kill.command, kill.param1, kill.param2) == (400, 0.0, FORCE_ARM_MAGIC)
    assert FORCE_ARM_MAGIC == 21196.0
    assert not rig.s.streaming and rig.status().mode is DroneMode.EMERGENCY
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    for action in (LinkAction.LAND, LinkAction.IDLE, LinkAction.TAKEOFF):
        rig.request(action)                                   # nothing undoes it
    rig.advance(t_stop + 2.0)
    assert rig.messages(SP, t_stop) == [] and len(rig.commands()) == 3
    assert rig.s.state is SessionState.EMERGENCY and rig.status().mode is DroneMode.EMERGENCY
    assert not [e for e in rig.events if isinstance(e, SessionFailed)]
    assert rig.events[-1] != StateChanged(rig.t, SessionState.FAILED)


def test_land_during_the_climb_abandons_it() -> None:
    rig = arming_rig()
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    rig.at(0.5, LandedState.IN_AIR)
    rig.advance(rig.t + 0.1)
    assert rig.messages(SP)[-1].vz == -CLIMB_SPEED_MPS
    rig.request(LinkAction.LAND)
    t_land = rig.t
    rig.advance(t_land + 0.3)
    assert rig.s.state is SessionState.LANDING
    assert {m.vz for m in rig.messages(SP, t_land + 0.001)} == {0.0}   # no more climbing
    assert rig.last_command().command == 21


# -- setpoints and poses -----------------------------------------------------------------------
@pytest.mark.parametrize(("v_b", "rate", "v_frd", "rate_ned"), [
    ((0.3, 0.0, 0.0), 0.0, (0.3, 0.0, 0.0), 0.0),        # forward is forward
    ((0.0, 0.4, 0.0), 0.0, (0.0, -0.4, 0.0), 0.0),       # left is -right
    ((0.0, 0.0, 0.2), 0.0, (0.0, 0.0, -0.2), 0.0),       # up is -down
    ((0.1, -0.2, -0.3), 0.5, (0.1, 0.2, 0.3), -0.5),     # CCW from above is -yaw rate (NED)
])
def test_fly_setpoints_carry_the_body_velocity_in_frd(v_b, rate, v_frd, rate_ned) -> None:
    rig = airborne_px4()
    t0 = rig.t
    rig.request(LinkAction.FLY, v_b, rate)
    rig.advance(t0 + 0.3)
    flying = rig.messages(SP, t0 + 0.001)
    assert len(flying) >= 5
    for m in flying:
        assert m.coordinate_frame == MavFrame.BODY_NED
        assert m.type_mask == TYPE_MASK_VELOCITY_YAW_RATE
        assert (m.vx, m.vy, m.vz) == pytest.approx(v_frd)
        assert m.yaw_rate == pytest.approx(rate_ned)
        assert (m.target_system, m.target_component) == (1, 1)
    t_last = [t for t, m in rig.sent if m is flying[-1]][0]
    assert flying[-1].time_boot_ms == round(t_last * 1000)
    # the vehicle's own decoder reads back what was asked
    last = next(i for i, (_, m) in enumerate(rig.sent) if m is flying[-1])
    (sp,) = [e for e in VehicleEndpoint().feed(rig.raw[last]) if isinstance(e, VelocitySetpoint)]
    assert sp.v_b_mps == pytest.approx(v_b) and sp.yaw_rate_radps == pytest.approx(rate)
    # HOVER: zero again
    t1 = rig.t
    rig.request(LinkAction.HOVER)
    rig.advance(t1 + 0.2)
    assert {(m.vx, m.vy, m.vz, m.yaw_rate) for m in rig.messages(SP, t1 + 0.001)} == {
        (0.0, 0.0, 0.0, 0.0)}


def test_a_velocity_the_wire_cannot_carry_goes_out_as_zero_with_a_warning() -> None:
    rig = airborne_px4()
    rig.request(LinkAction.FLY, (math.nan, 0.0, 0.0))
    rig.advance(rig.t + SETPOINT_PERIOD_S)
    assert (rig.messages(SP)[-1].vx, rig.messages(SP)[-1].vy) == (0.0, 0.0)
    assert any("cannot be sent: zero instead" in e.message
               for e in rig.events if isinstance(e, SessionWarning))


def fly_poses(rig: Rig, t0: float, t1: float, rate_hz: float = 120.0,
              pose: BodyPose | None = None) -> None:
    """Mocap poses at ``rate_hz`` from ``t0`` to ``t1``, the session's timers run between."""
    pose = pose or BodyPose("drone", (1.0, 2.0, 0.5), YAW_HALF_Q, 0.5)
    n = round((t1 - t0) * rate_hz)
    for k in range(n):
        t = t0 + k / rate_hz
        rig.advance(t)
        rig._take(rig.s.send_pose(pose, t - 0.005, t))    # 5 ms of mocap latency
    rig.advance(t1)


YAW_HALF_Q = (0.0, 0.0, math.sin(0.25), math.cos(0.25))      # yaw 0.5 rad in ENU


def test_vision_position_estimate_at_a_steady_30_hz_in_ned_with_the_mocap_covariance() -> None:
    rig = Rig(pose_var_xyz_m2=(1e-4, 4e-4, 9e-4), pose_var_attitude_rad2=2.5e-5)
    rig.start()
    rig.heartbeat()
    fly_poses(rig, 1.0, 3.0)                                   # 240 poses in 2 s
    msgs = rig.messages("VISION_POSITION_ESTIMATE")
    times = [t for t, m in rig.sent if m.get_type() == "VISION_POSITION_ESTIMATE"]
    assert 59 <= len(msgs) <= 61                               # 30 Hz, not 120
    gaps = [b - a for a, b in zip(times, times[1:])]
    assert max(gaps) == pytest.approx(1 / 30, abs=1e-6) and min(gaps) == pytest.approx(1 / 30)
    m = msgs[-1]
    assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -0.5))   # north, east, down
    assert m.yaw == pytest.approx(math.pi / 2 - 0.5) and (m.roll, m.pitch) == pytest.approx((0, 0))
    cov = list(m.covariance)
    assert [cov[i] for i in (0, 6, 11)] == pytest.approx([4e-4, 1e-4, 9e-4])  # NED x = ENU y
    assert [cov[i] for i in (15, 18, 20)] == pytest.approx([2.5e-5] * 3)
    assert m.reset_counter == 0
    assert abs(m.usec / 1e6 - (times[-1] - 0.005)) < 1 / 120 + 1e-6   # the latest pose's time
    assert rig.messages("ATT_POS_MOCAP") == [] and rig.messages("ODOMETRY") == []


def test_odometry_in_local_frd_as_px4_fuses_it() -> None:
    rig = Rig(position_message="odometry", position_rate_hz=50.0)
    rig.start()
    fly_poses(rig, 1.0, 2.0)
    msgs = rig.messages("ODOMETRY")
    assert 49 <= len(msgs) <= 51
    m = msgs[-1]
    assert (m.frame_id, m.child_frame_id) == (mavcommon.MAV_FRAME_LOCAL_FRD,
                                              mavcommon.MAV_FRAME_BODY_FRD)
    assert (m.x, m.y, m.z) == pytest.approx((2.0, 1.0, -0.5))
    yaw_ned = math.atan2(2 * (m.q[0] * m.q[3] + m.q[1] * m.q[2]),
                         1 - 2 * (m.q[2] ** 2 + m.q[3] ** 2))
    assert yaw_ned == pytest.approx(math.pi / 2 - 0.5)
    assert math.isnan(m.vx) and math.isnan(m.velocity_covariance[0])
    assert m.pose_covariance[0] == pytest.approx(1e-4)
    assert m.estimator_type == mavcommon.MAV_ESTIMATOR_TYPE_VISION   # what PX4 fuses


def test_att_pos_mocap_only_where_chosen() -> None:
    rig = Rig(position_message="att_pos_mocap")
    rig.start()
    fly_poses(rig, 1.0, 1.5)
    (first, *_) = msgs = rig.messages("ATT_POS_MOCAP")
    assert 14 <= len(msgs) <= 16 and rig.messages("VISION_POSITION_ESTIMATE") == []
    assert (first.x, first.y, first.z) == pytest.approx((2.0, 1.0, -0.5))


def test_a_lost_pose_is_not_repeated_and_its_return_counts_a_reset() -> None:
    rig = Rig()
    rig.start()
    fly_poses(rig, 1.0, 2.0)
    n = len(rig.messages("VISION_POSITION_ESTIMATE"))
    rig.advance(3.0)                                           # the mocap lost the drone
    stale = [t for t, m in rig.sent if m.get_type() == "VISION_POSITION_ESTIMATE" and t > 2.0]
    assert stale and max(stale) <= 2.0 + session_module.POSE_STALE_S
    assert len(rig.messages("VISION_POSITION_ESTIMATE")) <= n + 4
    fly_poses(rig, 3.0, 3.5)                                   # back after 1 s
    assert rig.messages("VISION_POSITION_ESTIMATE")[-1].reset_counter == 1
    assert rig.s.stats.position_resets == 1
    fly_poses(rig, 3.5, 4.0)                                   # no gap: no new reset
    assert rig.messages("VISION_POSITION_ESTIMATE")[-1].reset_counter == 1


def test_untracked_and_unencodable_poses_are_not_sent() -> None:
    rig = Rig()
    rig.start()
    rig._take(rig.s.send_pose(BodyPose("drone", (0, 0, 0), YAW_HALF_Q, 0.0,
                                       tracking_valid=False), 0.1, 0.1))
    rig.advance(0.5)
    assert rig.messages("VISION_POSITION_ESTIMATE") == []
    rig._take(rig.s.send_pose(BodyPose("drone", (0, 0, 0), (0, 0, 0, 0), 0.0), 0.5, 0.5))
    rig.advance(0.6)
    assert rig.messages("VISION_POSITION_ESTIMATE") == []
    assert rig.s.stats.poses == 0 and rig.s.stats.pose_errors >= 1


def test_bad_position_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="position_rate_hz"):
        VehicleSession(position_rate_hz=0.0)
    with pytest.raises(ValueError):
        VehicleSession(position_message="pose")


def test_the_mocap_height_stands_in_without_local_position() -> None:
    rig = arming_rig(local_position=False)
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    assert rig.s.state is SessionState.TAKING_OFF
    pose = BodyPose("drone", (0.0, 0.0, ALT_M), (0.0, 0.0, 0.0, 1.0), 0.0)
    rig._take(rig.s.send_pose(pose, rig.t, rig.t))
    assert rig.s.state is SessionState.AIRBORNE


def test_deadlines_cover_every_timed_step() -> None:
    rig = connected_rig()
    assert rig.s.next_deadline_s() == pytest.approx(1.0)      # heartbeat
    rig.t = 0.4
    rig.request(LinkAction.TAKEOFF)
    assert rig.s.next_deadline_s() == pytest.approx(0.45)     # setpoint grid (start + n/20)
    rig.advance(1.599)
    assert rig.s.state is SessionState.WARMING_UP
    rig.advance(1.6)                                          # 0.4 + OFFBOARD_LEAD_S
    assert rig.s.state is SessionState.MODE_REQUEST


# -- robustness and purity ---------------------------------------------------------------------
def test_junk_and_torn_frames_are_counted_and_never_raise() -> None:
    rig = arming_rig()
    received = rig.s.stats.received
    good = rig.v.encode_command_ack(400, MavResult.ACCEPTED, target_system=255,
                                    target_component=191)
    rng = random.Random(7)
    n = 3000
    for i in range(n):
        if i % 3 == 0:
            junk = rng.randbytes(rng.randrange(1, 300))
        elif i % 3 == 1:
            junk = good[:rng.randrange(1, len(good))]
        else:
            b = bytearray(good)
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            junk = bytes(b)
        rig.feed(junk)
    # every junk datagram is malformed, or held a frame of a message id the codec does not
    # know (a flipped id byte: without its CRC extra such a frame cannot be told from a real
    # message of another dialect), counted apart
    stats = rig.s.stats
    assert stats.malformed <= n and stats.malformed + stats.unknown >= n
    assert stats.unknown > 0 and stats.received == n + received
    assert rig.s.state is SessionState.ARMING                 # nothing in the junk was an ack
    rig.feed(good[:7])                     # a torn frame must not swallow the next datagram
    rig.feed(good)
    assert rig.s.state is SessionState.TAKING_OFF


SESSION_PARTS = ("session", "session_events", "deadlines", "exchange", "vehicle_view",
                 "streams", "sequences", "sequencer", "px4_sequence", "ardupilot_sequence",
                 "telemetry")


@pytest.mark.parametrize("part", SESSION_PARTS)
def test_the_session_imports_only_the_pure_layers(part: str) -> None:
    path = Path(session_module.__file__).with_name(f"{part}.py")
    tree = ast.parse(path.read_text(encoding="utf-8"))
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree)
                 if isinstance(n, ast.ImportFrom) and n.module and not n.level}
    ours = {m for m in imported if m.split(".")[0] == "mocapnav"}
    assert imported and all(m.split(".")[1] in ("codecs", "core", "errors") for m in ours), ours
    banned = {"asyncio", "socket", "time", "yaml", "rich", "selectors", "threading"}
    assert not {m.split(".")[0] for m in imported} & banned


@pytest.mark.parametrize("part", SESSION_PARTS)
def test_no_class_of_the_session_is_over_300_lines(part: str) -> None:
    path = Path(session_module.__file__).with_name(f"{part}.py")
    tree = ast.parse(path.read_text(encoding="utf-8"))
    sizes = {n.name: n.end_lineno - n.lineno + 1 for n in tree.body
             if isinstance(n, ast.ClassDef) and n.end_lineno is not None}
    assert all(size <= 300 for size in sizes.values()), sizes


def test_a_nan_altitude_does_not_end_the_climb() -> None:
    """LOCAL_POSITION_NED with a valid CRC and NaN z once ended the take-off climb at once."""
    rig = arming_rig()
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)
    assert rig.s.state is SessionState.TAKING_OFF
    mav = mavcommon.MAVLink(None, srcSystem=1, srcComponent=1)   # a vehicle that sends NaN
    for z in (math.nan, math.inf):
        rig.feed(mav.local_position_ned_encode(int(rig.t * 1000), 0.0, 0.0, z, 0.0, 0.0,
                                               0.0).pack(mav))
    rig.advance(rig.t + 0.1)
    assert rig.s.state is SessionState.TAKING_OFF          # still climbing
    assert rig.s.stats.implausible == 2


# -- telemetry asked for, time synchronised ----------------------------------------------------
def test_telemetry_is_asked_for_on_connect_and_again_while_it_does_not_come() -> None:
    rig = Rig("ardupilot")
    rig.start()
    rig.t = 0.2
    rig.feed(ardupilot_heartbeat())
    asked = rig.interval_requests()
    # SYS_STATUS, LOCAL_POSITION_NED, EXTENDED_SYS_STATE and ArduPilot's EKF_STATUS_REPORT
    assert [(m, round(us)) for _, m, us in asked] == [(1, 500000), (32, 33333), (245, 100000),
                                                      (193, 500000)]
    assert rig.messages("REQUEST_DATA_STREAM") == []            # not at first
    rig.feed(rig.v.encode_sys_status(80))                       # SYS_STATUS arrives
    rig.advance(0.2 + CHECK_PERIOD_S)
    rig.feed(ardupilot_heartbeat())
    again = [m for t, m, _ in rig.interval_requests() if t > 0.2]
    assert sorted(again) == [32, 193, 245]                      # only what did not come
    streams = rig.messages("REQUEST_DATA_STREAM")               # ArduPilot's old way too
    assert [(m.req_stream_id, m.req_message_rate, m.start_stop) for m in streams] == [
        (mavcommon.MAV_DATA_STREAM_POSITION, 30, 1), (mavcommon.MAV_DATA_STREAM_EXTRA3, 2, 1)]
    for i in range(3):
        rig.advance(rig.t + CHECK_PERIOD_S)
        rig.feed(ardupilot_heartbeat())
        rig.feed(rig.v.encode_sys_status(80))
    warnings = [e.message for e in rig.events if isinstance(e, SessionWarning)]
    assert any("sends no LOCAL_POSITION_NED" in w for w in warnings)
    assert not any("sends no SYS_STATUS" in w for w in warnings)
    # ... but one SYS_STATUS per 2 s check is 0.5 Hz against the 2 Hz asked: too slow, once
    slow = [w for w in warnings if w.startswith("SYS_STATUS arrives at")]
    assert slow == ["SYS_STATUS arrives at 0.5 Hz, less than half the 2 Hz asked for: the "
                    "link or the vehicle is overloaded (see docs/lab.md, stream rates)"]
    assert rig.s.stats.late_acks == 0
    rig.ack(MavCmd.SET_MESSAGE_INTERVAL)                        # the acks are no news
    assert rig.s.stats.late_acks == 0


def test_a_timesync_request_is_answered_on_our_clock() -> None:
    rig = connected_rig()
    rig.t = 12.5
    rig.feed(rig.v.encode_timesync(0, 987_654_321))
    (ts,) = rig.messages("TIMESYNC", since_s=12.0)
    assert (ts.tc1, ts.ts1) == (12_500_000_000, 987_654_321)
    rig.feed(rig.v.encode_timesync(5, 987_654_321))            # an answer: not answered
    assert len(rig.messages("TIMESYNC", since_s=12.0)) == 1
    assert rig.s.timesync.answered == 1


def test_our_timesync_requests_estimate_the_vehicles_clock() -> None:
    """A request of ours on the first heartbeat and every second; the vehicle's clock 100 s
    behind ours, answers after 4 ms: the offset from the round trip, converged after three;
    PX4 warned about once when the round trip is over its 10 ms."""
    rig = Rig()
    rig.start()
    rig.heartbeat()
    for k in range(3):
        (ask,) = [m for m in rig.messages("TIMESYNC", since_s=rig.t) if m.tc1 == 0]
        assert ask.ts1 == round(rig.t * 1e9)
        rig.t += 0.004
        rig.feed(rig.v.encode_timesync(round((rig.t - 0.002 - 100.0) * 1e9), ask.ts1))
        assert rig.s.timesync.rtt_s == pytest.approx(0.004)
        rig.advance(rig.t + 0.996)
    ts = rig.s.timesync
    assert ts.converged and ts.offset_s == pytest.approx(-100.0, abs=1e-6)
    assert ts.to_vehicle_s(50.0) == pytest.approx(-50.0, abs=1e-6)
    assert not [e for e in rig.events if isinstance(e, SessionWarning) and "TIMESYNC" in e.message]
    for _ in range(3):                                          # now 30 ms round trips
        (ask,) = [m for m in rig.messages("TIMESYNC", since_s=rig.t) if m.tc1 == 0]
        rig.t += 0.030
        rig.feed(rig.v.encode_timesync(round((rig.t - 100.0) * 1e9), ask.ts1))
        rig.advance(rig.t + 0.970)
    assert ts.slow == 3 and ts.offset_s == pytest.approx(-100.0, abs=1e-6)   # not used
    (w,) = [e.message for e in rig.events if isinstance(e, SessionWarning) and "TIMESYNC" in
            e.message]
    assert "round trip 30 ms: above PX4's 10 ms" in w and "EKF2_EV_DELAY" in w


def test_vision_stamps_are_the_capture_time_on_our_clock_for_both_flavours() -> None:
    """PX4 converts our stamps (sync_stamp, with the offset it learns from our answers) and
    ArduPilot's jitter correction takes any clock: both get the capture time on our clock,
    whatever the vehicle's clock (100 s ahead here) says; the vehicle's base (for a firmware
    that would not convert) once our estimate has converged."""
    from mocapnav.codecs.mavlink.timesync import VISION_TIME_BASE, TimeBase

    assert set(VISION_TIME_BASE.values()) == {TimeBase.OWN}
    for base, expected_s in ((None, 9.96), ("vehicle", 9.96 + 100.0)):
        rig = Rig(vision_time_base=base)
        rig.start()
        rig.heartbeat()
        (ask,) = [m for m in rig.messages("TIMESYNC") if m.tc1 == 0]
        for k in range(3):
            rig.feed(rig.v.encode_timesync(round((rig.t + 100.0) * 1e9), ask.ts1))
            rig.advance(rig.t + 1.0)
            (ask,) = [m for m in rig.messages("TIMESYNC", since_s=rig.t) if m.tc1 == 0]
        rig.t = 10.0
        pose = BodyPose("drone", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0)
        rig._take(rig.s.send_pose(pose, 9.96, rig.t))
        rig.advance(10.1)
        vpe = rig.messages("VISION_POSITION_ESTIMATE")[-1]
        assert vpe.usec == round(expected_s * 1e6)


def test_the_vehicles_own_failsafe_in_the_air_is_reported_with_its_mode() -> None:
    rig = airborne_px4()
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=True)
    assert rig.s.state is SessionState.AIRBORNE
    rig.heartbeat(px4_custom_mode(4, 6), armed=True)         # AUTO.LAND, not asked by us
    (failure,) = [e for e in rig.events if isinstance(e, SessionFailed)]
    assert str(failure.error) == ("vehicle failsafe: the vehicle left OFFBOARD for AUTO.LAND"
                                  " on its own")
    assert rig.s.state is SessionState.FAILED and rig.s.streaming   # in the air: stream on
    assert rig.status().mode is DroneMode.LANDING
    assert rig.status().failsafe == "left OFFBOARD for AUTO.LAND"   # for vehicle_failsafe
    rig.at(0.0, LandedState.ON_GROUND)
    assert rig.status().failsafe == "left OFFBOARD for AUTO.LAND"   # kept once it has landed


def test_a_vehicle_that_lands_while_still_in_offboard_landed_itself() -> None:
    rig = airborne_px4()
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=True)
    rig.at(0.0, LandedState.ON_GROUND)
    assert rig.status().failsafe == "landed itself"


def test_a_reboot_or_a_vehicle_heard_again_after_a_silence_is_no_failsafe() -> None:
    """A fresh boot (back in MAV_STATE_BOOT) or a heartbeat after more than 3 s of silence
    (maybe a fresh vehicle on the same address) is a reset: no failsafe, vehicle_reset."""
    rig = airborne_px4()
    rig.feed(rig.v.encode_heartbeat(0, False, mavcommon.MAV_STATE_BOOT))   # rebooted
    rig.at(0.0, LandedState.ON_GROUND)
    assert rig.s.stats.reboots == 1 and rig.status().failsafe is None
    rig = airborne_px4()
    rig.t += 3.5                                             # silent, then in Hold, landed
    rig.heartbeat(px4_custom_mode(4, 3), armed=False)
    rig.at(0.0, LandedState.ON_GROUND)
    assert rig.status().failsafe is None


def test_landing_by_our_request_is_no_failsafe() -> None:
    rig = airborne_px4()
    rig.request(LinkAction.LAND)
    rig.ack(MavCmd.NAV_LAND)
    rig.heartbeat(px4_custom_mode(4, 6), armed=True)
    assert not [e for e in rig.events if isinstance(e, SessionFailed)]
    assert rig.status().failsafe is None


def test_a_command_the_vehicle_sends_us_is_answered_unsupported() -> None:
    rig = connected_rig()
    mav = mavcommon.MAVLink(None, srcSystem=1, srcComponent=1)
    # PX4's gimbal manager asks companions for their gimbal (MAV_CMD_REQUEST_MESSAGE 280)
    ask = mav.command_long_encode(255, 191, 512, 0, 280.0, 0, 0, 0, 0, 0, 0).pack(mav)
    rig.feed(ask)
    (ack,) = rig.messages("COMMAND_ACK")
    assert (ack.command, ack.result, ack.target_system, ack.target_component) == (
        512, MavResult.UNSUPPORTED, 1, 1)
    rig.feed(mav.command_long_encode(255, 191, 512, 1, 280.0, 0, 0, 0, 0, 0, 0).pack(mav))
    rig.feed(mav.command_long_encode(7, 1, 512, 0, 280.0, 0, 0, 0, 0, 0, 0).pack(mav))
    assert len(rig.messages("COMMAND_ACK")) == 2     # the resend too; not one for someone else


def test_the_px4_climb_holds_the_take_off_point_against_drift() -> None:
    """A real PX4 drifted 0.3-0.5 m sideways on a climb with zero horizontal velocity and the
    move back tripped the heading check: the climb's setpoints pull back to where it began."""
    rig = arming_rig()
    yaw = math.pi / 2                                        # nose north: body x is north
    pose = lambda x, y: BodyPose("drone", (x, y, 0.3), (0.0, 0.0, 0.0, 1.0), yaw)  # noqa: E731
    rig._take(rig.s.send_pose(pose(1.0, 2.0), rig.t, rig.t))
    rig.ack(MavCmd.COMPONENT_ARM_DISARM)                     # the climb starts at (1, 2)
    rig._take(rig.s.send_pose(pose(1.1, 2.0), rig.t, rig.t))  # drifted 0.1 m east
    rig.advance(rig.t + 0.1)
    sp = rig.messages(SP)[-1]
    # back west at 0.1 m/s: west is the body's left (FLU +y), on the wire (FRD) vy = -0.1
    assert sp.vx == pytest.approx(0.0, abs=1e-6) and sp.vy == pytest.approx(-0.1)
    rig._take(rig.s.send_pose(pose(1.0, 1.0), rig.t, rig.t))  # 1 m south: capped
    rig.advance(rig.t + 0.1)
    sp = rig.messages(SP)[-1]
    assert sp.vx == pytest.approx(0.2) and sp.vy == pytest.approx(0.0, abs=1e-6)
    assert sp.vz == -CLIMB_SPEED_MPS


def test_a_vehicle_back_in_boot_has_rebooted_and_every_stream_is_asked_for_again() -> None:
    rig = Rig()
    rig.start()
    rig.t = 0.2
    rig.feed(rig.v.encode_heartbeat(0, False, mavcommon.MAV_STATE_BOOT))
    assert len(rig.interval_requests()) == 4   # the first heartbeat (+ ESTIMATOR_STATUS)
    rig.t = 1.2
    rig.feed(rig.v.encode_heartbeat(0, False, mavcommon.MAV_STATE_BOOT))   # still booting
    rig.t = 2.1
    rig.feed(rig.v.encode_heartbeat(0, False))                   # STANDBY: booted
    assert len(rig.interval_requests()) == 4   # no reboot: nothing asked (+ ESTIMATOR_STATUS)
    rig.t = 3.1
    rig.feed(rig.v.encode_heartbeat(0, False, mavcommon.MAV_STATE_BOOT))   # rebooted
    again = [m for t, m, _ in rig.interval_requests() if t > 3.0]
    assert sorted(again) == [1, 32, 230, 245]
    warnings = [e.message for e in rig.events if isinstance(e, SessionWarning)]
    assert any("the vehicle rebooted" in w for w in warnings)


def test_a_boot_time_gone_back_is_a_reboot() -> None:
    rig = Rig()
    rig.start()
    rig.t = 0.2
    rig.heartbeat()
    rig.feed(rig.v.encode_local_position_ned(100.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    rig.feed(rig.v.encode_local_position_ned(99.5, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    assert len(rig.interval_requests()) == 4   # reordered by 0.5 s, no reboot (+ ESTIMATOR_STATUS)
    rig.t = 0.3
    rig.feed(rig.v.encode_local_position_ned(2.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    again = [m for t, m, _ in rig.interval_requests() if t > 0.25]
    assert sorted(again) == [1, 32, 230, 245]
    warnings = [e.message for e in rig.events if isinstance(e, SessionWarning)]
    assert any("boot time went back from 99.5 s to 2.0 s" in w for w in warnings)


# -- MAVLink 2 signing (issue 16, item 3) ------------------------------------------------------
KEY = bytes(range(32))


def test_with_a_signing_key_every_frame_is_signed_and_unsigned_ones_are_refused() -> None:
    """pymavlink's signing: our frames carry a signature the vehicle's key checks; a forged
    unsigned HEARTBEAT (disarmed) and EXTENDED_SYS_STATE (on the ground) from the vehicle's ids
    change nothing and are counted in stats.unsigned; a frame signed with another key too."""
    rig = Rig(signing_key=KEY, signing_unix_s=1.7e9)
    signed_vehicle = VehicleEndpoint(1, 1, signing_key=KEY, signing_unix_s=1.7e9)
    rig.v = signed_vehicle
    rig.start()
    for data in rig.raw:
        assert data[2] & 0x01 and len(data) > 13 + 2       # MAVLINK_IFLAG_SIGNED, a signature
    checker = VehicleEndpoint(1, 1, signing_key=KEY)
    assert [type(e).__name__ for e in checker.feed(rig.raw[0])] == ["Heartbeat"]
    assert checker.unsigned == 0
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=True)
    assert rig.s.target == (1, 1) and rig.s.stats.unsigned == 0
    rig.at(ALT_M, LandedState.IN_AIR)
    forger = VehicleEndpoint(1, 1)                              # no key
    rig.feed(forger.encode_heartbeat(0, False))
    rig.feed(forger.encode_extended_sys_state(LandedState.ON_GROUND))
    other = VehicleEndpoint(1, 1, signing_key=bytes(32))       # another key
    rig.feed(other.encode_extended_sys_state(LandedState.ON_GROUND))
    assert rig.s.stats.unsigned == 3 and rig.s.stats.malformed == 0
    assert rig.s.view.reported_armed() and rig.s.view.landed is LandedState.IN_AIR


def test_without_a_key_a_forged_heartbeat_is_believed() -> None:
    """Signing off (the default): UDP cannot tell the sender, and the forgery is the
    vehicle's word (docs/safety.md says so)."""
    rig = connected_rig()
    rig.heartbeat(PX4_CUSTOM_MODE_OFFBOARD, armed=True)
    rig.feed(VehicleEndpoint(1, 1).encode_heartbeat(0, False))
    assert not rig.s.view.reported_armed() and rig.s.stats.unsigned == 0


def test_what_a_real_px4_sends_is_counted_as_what_it_is() -> None:
    """Against a real PX4 the summary counted link_malformed and link_foreign that were
    neither: frames of ids pymavlink's common dialect lacks, and other senders' messages."""
    from pymavlink.dialects.v20 import ardupilotmega

    rig = connected_rig()
    base = (rig.s.stats.malformed, rig.s.stats.foreign)
    # a message of an id the codec does not know (here ardupilotmega's AHRS): unknown
    apm = ardupilotmega.MAVLink(None, srcSystem=1, srcComponent=1)
    rig.feed(apm.ahrs_encode(0.1, 0.2, 0.3, 0.0, 0.0, 0.01, 0.02).pack(apm))
    # the vehicle's gimbal (component 154, same system): its heartbeat and telemetry are
    # the vehicle's other component, not foreign; its command is still answered
    gimbal = mavcommon.MAVLink(None, srcSystem=1, srcComponent=154)
    rig.feed(gimbal.heartbeat_encode(26, 8, 0, 0, 4).pack(gimbal))
    rig.feed(gimbal.sys_status_encode(0, 0, 0, 0, 11000, -1, 50, 0, 0, 0, 0, 0, 0).pack(gimbal))
    rig.feed(gimbal.command_long_encode(0, 0, 512, 0, 283.0, 0, 0, 0, 0, 0, 0).pack(gimbal))
    # a ground station PX4 forwards to us (system 255): foreign
    gcs = mavcommon.MAVLink(None, srcSystem=255, srcComponent=190)
    rig.feed(gcs.heartbeat_encode(6, 8, 0, 0, 4).pack(gcs))
    s = rig.s.stats
    assert (s.malformed, s.foreign) == (base[0], base[1] + 1)
    assert s.unknown == 1 and s.components == 2              # (the command is answered)
    assert rig.s.view.battery_pct is None                   # the gimbal's battery is not ours
    (ack,) = rig.messages("COMMAND_ACK")
    assert (ack.command, ack.result, ack.target_component) == (512, MavResult.UNSUPPORTED, 154)
