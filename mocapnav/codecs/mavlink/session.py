"""The MAVLink vehicle session: mocapnav's command sequences as a sans-I/O state machine.

The caller owns the transport and the clock; every method takes ``now_s`` (seconds on the
caller's clock) and returns the events it caused, and the bytes to send wait in
:meth:`VehicleSession.datagrams_to_send` (one frame each)::

    session = VehicleSession("px4", takeoff_alt_m=1.0, peer="127.0.0.1:14580")
    session.start(now_s)                      # our first HEARTBEAT
    session.feed(datagram, now_s)             # one datagram from the vehicle
    session.request(link_command, now_s)      # what the daemon wants (a level: repeat freely)
    session.send_pose(pose, t_s, now_s)       # a fused mocap pose (sent at a steady rate)
    session.handle_timer(now_s)               # at (or after) session.next_deadline_s()
    for data in session.datagrams_to_send(): ...

The session is a thin composition of parts with one job each, all sans-I/O (what goes on the
wire: docs/protocols.md section 4):

- :mod:`.streams`: the fixed-rate outputs (HEARTBEAT; the velocity-setpoint stream, on from
  the start of a takeoff until the vehicle is disarmed on the ground, zero unless FLY asks for
  a velocity; the external position as VISION_POSITION_ESTIMATE, ODOMETRY or ATT_POS_MOCAP at
  ``position_rate_hz``, world ENU / body FLU turned NED / FRD by the encoder, with the mocap's
  measurement noise as covariance);
- :mod:`.exchange`: COMMAND_LONG until its COMMAND_ACK (``ACK_TIMEOUT_S``, ``ACK_RETRIES``
  resends, TEMPORARILY_REJECTED asked again after ``REJECT_RETRY_S``), failures typed as
  :class:`~.exchange.CommandError`;
- :mod:`.vehicle_view`: what the vehicle reported (heartbeat, landed state, altitude, battery,
  EKF origin);
- :mod:`.sequences` (engine :mod:`.sequencer`), :mod:`.px4_sequence`,
  :mod:`.ardupilot_sequence`: the command sequences, one transition table per flavour.

Command sequences (a change of ``LinkCommand.action`` starts one and abandons the running one;
a refusal or silence is a :class:`LinkError` in a :class:`SessionFailed` event and leaves the
session FAILED: nothing waits forever)::

    TAKEOFF  PX4:       REQUEST_MESSAGE GPS_GLOBAL_ORIGIN (none: SET_GPS_GLOBAL_ORIGIN until
                        confirmed), stream, wait OFFBOARD_LEAD_S of stream, DO_SET_MODE
                        OFFBOARD (disarmed), wait until ready and ARM, climb with +z velocity
                        to takeoff_alt_m
             ArduPilot: SET_GPS_GLOBAL_ORIGIN (until GPS_GLOBAL_ORIGIN confirms it, asked
                        with REQUEST_MESSAGE), stream, DO_SET_MODE GUIDED, wait until ready
                        and ARM, NAV_TAKEOFF takeoff_alt_m (the stream pauses during this
                        climb), wait for the altitude
             ready:     the heartbeat past MAV_STATE_BOOT and the SYS_STATUS pre-arm bit
                        healthy (asked anyway every ARM_RETRY_S); a refusal that may pass
                        (FAILED, TEMPORARILY_REJECTED) asked again until arm_timeout_s, the
                        failure then quoting the vehicle's STATUSTEXT
    FLY      body-frame velocity and yaw rate setpoints    HOVER  zero velocity setpoints
             (airborne: a vehicle leaving OFFBOARD/GUIDED on its own is a failure, and
             the status's ``failsafe`` says what it did: :mod:`.own_failsafe`)
    LAND     NAV_LAND (refused in the air: descend with velocity setpoints), wait for the
             landed state, then AUTO_DISARM_WAIT_S for the vehicle's own disarm, else disarm
    IDLE     on the ground: disarm, stop the stream (heartbeats only)
    EMERGENCY  force disarm (param2 21196): the motors stop, the vehicle falls

Alongside: the telemetry the session reads is asked for on the first heartbeat
(:mod:`.telemetry`); TIMESYNC (:mod:`.timesync`): the vehicle's requests are answered on our
clock, ours go out every REQUEST_PERIOD_S and estimate its clock, and the external position
carries the capture time on the clock the flavour expects (``vision_time_base``, default
:data:`~.timesync.VISION_TIME_BASE`: our own for both, which both convert); a command the
vehicle sends us (PX4's gimbal manager) is answered UNSUPPORTED.

A failed sequence on the ground disarms (if armed) and stops the stream; in the air the stream
goes on and keeps the vehicle under control.

Status mode: EMERGENCY after a forced disarm; UNKNOWN without a heartbeat for
``CONNECTED_TIMEOUT_S`` (or, once EXTENDED_SYS_STATE streams, without any message for
``LINK_SILENCE_S``); TAKING_OFF during the takeoff sequence; then from EXTENDED_SYS_STATE (or,
without it, the disarm; ArduCopter's STANDBY): on the ground LANDED once a heartbeat says
disarmed (LANDING while still armed), TAKING_OFF, LANDING (also in AUTO.LAND / LAND), FLYING
in OFFBOARD/GUIDED in the air, otherwise HOVERING (the vehicle holds itself).

Every input first updates the view (or the exchange, for COMMAND_ACK), then the sequencer ends
whatever step that finished; the inbound framing is the ``parser`` (per datagram for UDP; a
stream parser for serial/TCP).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Protocol

from mocapnav.codecs.mavlink.ardupilot_sequence import (  # noqa: F401 - the session's contract
    ARDUPILOT,
    EKF_ORIGIN_DEG_M,
    MSG_ID_GPS_GLOBAL_ORIGIN,
    ORIGIN_RESEND_S,
    ORIGIN_TIMEOUT_S,
)
from mocapnav.codecs.mavlink.constants import (
    AutopilotFlavour,
    CompanionKind,
    LandedState,
    MavResult,
)
from mocapnav.codecs.mavlink.deadlines import TIMER_SLACK_S  # noqa: F401
from mocapnav.codecs.mavlink.events import CommandAck, CommandLong, Heartbeat
from mocapnav.codecs.mavlink.events import TimeSync as TimeSyncMessage
from mocapnav.codecs.mavlink.exchange import (  # noqa: F401
    ACK_RETRIES,
    ACK_TIMEOUT_S,
    IN_PROGRESS_TIMEOUT_S,
    REJECT_RETRIES,
    REJECT_RETRY_S,
    CommandError,
    CommandExchange,
    CommandResult,
)
from mocapnav.codecs.mavlink.own_failsafe import OwnFailsafe
from mocapnav.codecs.mavlink.peers import CompanionEndpoint
from mocapnav.codecs.mavlink.px4_sequence import OFFBOARD_LEAD_S, PX4  # noqa: F401
from mocapnav.codecs.mavlink.sequencer import Sequencer
from mocapnav.codecs.mavlink.sequences import (  # noqa: F401
    ARM_RETRY_S,
    ARM_TIMEOUT_S,
    AUTO_DISARM_WAIT_S,
    CLIMB_DONE_M,
    CLIMB_GAIN_PER_S,
    CLIMB_MARGIN_S,
    CLIMB_MIN_SPEED_MPS,
    CLIMB_SPEED_MPS,
    CONNECT_TIMEOUT_S,
    LAND_FALLBACK_SPEED_MPS,
    LANDING_TIMEOUT_S,
    FlightTable,
)
from mocapnav.codecs.mavlink.session_events import (  # noqa: F401
    TAKEOFF_STATES,
    CommandAnswered,
    Outbox,
    Requested,
    SessionEvent,
    SessionFailed,
    SessionState,
    SessionStats,
    SessionStatus,
    SessionWarning,
    StateChanged,
    StatusChanged,
    StreamChanged,
    VehicleConnected,
)
from mocapnav.codecs.mavlink.streams import (  # noqa: F401
    HEARTBEAT_PERIOD_S,
    POSE_GAP_RESET_S,
    POSE_STALE_S,
    POSE_VAR_ATTITUDE_RAD2,
    POSE_VAR_XYZ_M2,
    POSITION_RATE_HZ,
    SETPOINT_PERIOD_S,
    ZERO_SETPOINT,
    PositionMessage,
    Setpoint,
    Streams,
    pose_covariance,
)
from mocapnav.codecs.mavlink.telemetry import WANTED_HZ, TelemetryRequests  # noqa: F401
from mocapnav.codecs.mavlink.timesync import (  # noqa: F401
    MAX_RTT_S,
    REQUEST_PERIOD_S,
    VISION_TIME_BASE,
    TimeBase,
    TimeSync,
)
from mocapnav.codecs.mavlink.vehicle_sample import VehicleSamples
from mocapnav.codecs.mavlink.vehicle_view import (  # noqa: F401
    CONNECTED_TIMEOUT_S,
    GROUND_ALT_M,
    LINK_SILENCE_S,
    MAX_ALTITUDE_M,
    HeartbeatNews,
    VehicleView,
)
from mocapnav.codecs.mavlink.wire import DatagramParser
from mocapnav.core.types import BodyPose, DroneMode, LinkAction, LinkCommand

TABLES: Mapping[AutopilotFlavour, FlightTable] = MappingProxyType({
    AutopilotFlavour.PX4: PX4,
    AutopilotFlavour.ARDUPILOT: ARDUPILOT,
})
"""The command sequences of each flavour the session flies."""


class MessageParser(Protocol):
    """Inbound framing: the messages of a chunk of bytes, and whether some were junk."""

    def feed(self, data: bytes) -> tuple[list[object], bool]: ...


def _checked_flavour(flavour: AutopilotFlavour | str) -> AutopilotFlavour:
    try:
        f = AutopilotFlavour(flavour)
    except ValueError:
        raise ValueError(f"flavour: expected 'px4' or 'ardupilot', got {flavour!r}") from None
    if f is AutopilotFlavour.OTHER:
        raise ValueError("flavour: expected 'px4' or 'ardupilot', got 'other'")
    return f


class VehicleSession:
    """Flies a PX4 (``flavour="px4"``) or ArduCopter (``"ardupilot"``) vehicle, sans-I/O.

    ``peer`` names the vehicle in error messages (e.g. its address); ``parser`` frames the
    inbound bytes (default: one MAVLink datagram at a time); ``stats`` are the counters to count
    into. Nothing is queued before :meth:`start` or after :meth:`close`. ``view`` is what the
    vehicle reported (:class:`~mocapnav.codecs.mavlink.vehicle_view.VehicleView`), to read.
    """

    def __init__(self, flavour: AutopilotFlavour | str = AutopilotFlavour.PX4,
                 takeoff_alt_m: float = 1.0, *, system_id: int = 255, component_id: int = 191,
                 peer: str = "the vehicle", parser: MessageParser | None = None,
                 stats: SessionStats | None = None,
                 position_message: PositionMessage | str = PositionMessage.VISION_POSITION_ESTIMATE,
                 position_rate_hz: float = POSITION_RATE_HZ,
                 pose_var_xyz_m2: tuple[float, float, float] = POSE_VAR_XYZ_M2,
                 pose_var_attitude_rad2: float = POSE_VAR_ATTITUDE_RAD2,
                 ekf_origin_deg_m: tuple[float, float, float] = EKF_ORIGIN_DEG_M,
                 arm_timeout_s: float = ARM_TIMEOUT_S,
                 vision_time_base: TimeBase | str | None = None) -> None:
        self.flavour = _checked_flavour(flavour)
        self.vision_time_base = (VISION_TIME_BASE[self.flavour] if vision_time_base is None
                                 else TimeBase(vision_time_base))
        self.position_message = PositionMessage(position_message)
        if not (math.isfinite(position_rate_hz) and 0.0 < position_rate_hz <= 1000.0):
            raise ValueError(f"position_rate_hz: expected 0 < rate <= 1000, got "
                             f"{position_rate_hz}")
        pose_cov = pose_covariance(pose_var_xyz_m2, pose_var_attitude_rad2)
        self.ekf_origin_deg_m = tuple(float(v) for v in ekf_origin_deg_m)
        if not (math.isfinite(takeoff_alt_m) and takeoff_alt_m > 0.0):
            raise ValueError(f"takeoff_alt_m: expected a number > 0, got {takeoff_alt_m}")
        self.takeoff_alt_m = float(takeoff_alt_m)
        if not (math.isfinite(arm_timeout_s) and arm_timeout_s > 0.0):
            raise ValueError(f"arm_timeout_s: expected a number > 0, got {arm_timeout_s}")
        self.arm_timeout_s = float(arm_timeout_s)
        self.peer = peer
        self.stats = stats if stats is not None else SessionStats()
        self._mav = CompanionEndpoint(system_id, component_id,
                                      kind=CompanionKind.ONBOARD_CONTROLLER)
        self._parser: MessageParser = parser if parser is not None else DatagramParser()
        self._out = Outbox(self.stats)
        self.view = VehicleView(self.stats)
        self._exchange = CommandExchange(self._mav.encode_command_long, self._out, peer)
        self._telemetry = TelemetryRequests(self._exchange, self._mav, self._out, self.flavour)
        self._streams = Streams(self._mav, self._out, self._setpoint, self.position_message,
                                position_rate_hz, pose_cov)
        self._seq = Sequencer(TABLES[self.flavour], view=self.view, exchange=self._exchange,
                              streams=self._streams, outbox=self._out, mav=self._mav,
                              takeoff_alt_m=self.takeoff_alt_m, peer=peer,
                              ekf_origin_deg_m=self.ekf_origin_deg_m,
                              arm_timeout_s=float(arm_timeout_s))
        self.timesync = TimeSync()
        """The vehicle's clock against ours (:mod:`.timesync`), from TIMESYNC round trips."""
        self._timesync_next_s = math.inf
        self._warned_rtt = False
        if self.vision_time_base is TimeBase.VEHICLE:
            self._streams.stamp = self.timesync.to_vehicle_s
        self._own = OwnFailsafe(self.stats)
        self._status = SessionStatus()
        self._action: LinkAction | None = None
        self._fly: Setpoint = ZERO_SETPOINT
        self._warned_flavour = False
        self.samples = VehicleSamples()   # ATTITUDE, LOCAL_POSITION_NED for the estimator

    # -- what the caller reads --------------------------------------------------------------
    @property
    def state(self) -> SessionState:
        return self._seq.state

    @property
    def streaming(self) -> bool:
        """True while the setpoint stream is on (paused or not)."""
        return self._streams.streaming

    @property
    def target(self) -> tuple[int, int] | None:
        """The vehicle's (system, component) ids, from its first heartbeat."""
        return self.view.target

    def connected(self, now_s: float) -> bool:
        return self.view.connected(now_s)

    def status(self, now_s: float) -> SessionStatus:
        connected = self.connected(now_s)
        view = self.view
        return SessionStatus(self._mode(connected), view.battery_pct, connected,
                             connected and not view.booting(), view.refusal, self._own.what)

    def datagrams_to_send(self) -> list[bytes]:
        """Every frame queued since the last call, in order (one datagram each)."""
        return self._out.take_frames()

    def next_deadline_s(self) -> float | None:
        """When :meth:`handle_timer` has something to do (None: nothing until an input)."""
        if not self._out.live:
            return None
        times = self._streams.deadlines_s()
        step_s = self._seq.deadline_s
        if step_s is not None:
            times.append(step_s)
        silent_s = self.view.silent_until_s()
        if self._status.connected and silent_s is not None:
            times.append(silent_s)                        # when "connected" ends
        if math.isfinite(self._telemetry.deadline_s):
            times.append(self._telemetry.deadline_s)
        if math.isfinite(self._timesync_next_s):
            times.append(self._timesync_next_s)
        return min(times) if times else None

    # -- inputs -----------------------------------------------------------------------------
    def start(self, now_s: float) -> list[SessionEvent]:
        """The transport is up: send the first heartbeat, start the periodic grids."""
        if not self._out.live:
            self._out.live = True
            self._streams.start(now_s)
        return self._finish(now_s)

    def close(self) -> None:
        """The transport is gone: drop what is queued, queue nothing more."""
        self._out.live = False
        self._out.drop_frames()

    def feed(self, data: bytes, now_s: float) -> list[SessionEvent]:
        """One datagram from the vehicle (the caller drops those from other addresses)."""
        self._streams.catch_up(now_s)
        self.stats.received += 1
        before = getattr(self._parser, "unknown", 0)
        messages, junk = self._parser.feed(data)
        if junk:
            self.stats.malformed += 1
        self.stats.unknown += getattr(self._parser, "unknown", 0) - before
        for msg in messages:
            self._on_message(msg, now_s)
        return self._finish(now_s)

    def request(self, command: LinkCommand, now_s: float) -> list[SessionEvent]:
        """The daemon's latest command; a repeated action only updates the FLY velocity."""
        self._streams.catch_up(now_s)
        a = command.action
        self._fly = ((command.twist_b.v_b_mps, command.twist_b.yaw_rate_radps)
                     if a is LinkAction.FLY else ZERO_SETPOINT)
        if a is not self._action:
            self._action = a
            self._out.report(Requested(now_s, a))
            self._seq.request(a, now_s)
        return self._finish(now_s)

    def send_pose(self, pose: BodyPose, t_s: float, now_s: float) -> list[SessionEvent]:
        """A fused mocap pose (world ENU, capture time ``t_s`` on the caller's clock): the
        latest tracked one goes out at the steady position rate (see the module doc); its
        height also stands in for LOCAL_POSITION_NED until the vehicle sends one."""
        self._streams.catch_up(now_s)
        self.view.on_pose(pose.p_w_m, pose.yaw_w_rad)
        self._streams.track(pose, t_s)
        return self._finish(now_s)

    def handle_timer(self, now_s: float) -> list[SessionEvent]:
        """Do what is due by ``now_s``: heartbeat, setpoint, resend, timeout, next step."""
        if self._out.live:
            self._streams.tick(now_s)
            self._telemetry.tick(now_s)
            if now_s + TIMER_SLACK_S >= self._timesync_next_s:
                self._ask_time(now_s)
        return self._finish(now_s)

    # -- around every input -----------------------------------------------------------------
    def _finish(self, now_s: float) -> list[SessionEvent]:
        self._own.observe(self._seq.state is SessionState.AIRBORNE, self.view)
        self._seq.advance(now_s)
        status = self.status(now_s)
        if status != self._status:
            self._status = status
            self._out.report(StatusChanged(now_s, status))
        return self._out.take_events()

    def _on_message(self, msg: object, now_s: float) -> None:
        if isinstance(msg, Heartbeat):
            self._on_heartbeat(msg, now_s)
            return
        sys_id = getattr(msg, "sys_id", None)
        if sys_id is None:
            return   # a valid message this session does not use (pymavlink's own object)
        if not self.view.is_target(sys_id):
            self.stats.foreign += 1
        elif isinstance(msg, CommandLong):
            self._refuse_command(msg, now_s)
        elif not self.view.is_target_component(getattr(msg, "comp_id", -1)):
            self.stats.components += 1    # another component of the vehicle: not its autopilot
        elif isinstance(msg, CommandAck):
            self._exchange.on_ack(msg, now_s)
        elif isinstance(msg, TimeSyncMessage):
            self.view.heard_t_s = now_s
            self._on_timesync(msg, now_s)
        else:
            self.view.on_telemetry(msg, now_s)
            self._telemetry.heard(msg, now_s)
            self.samples.on_message(msg, now_s)

    def _ask_time(self, now_s: float) -> None:
        self._timesync_next_s = now_s + REQUEST_PERIOD_S
        self._out.queue(self._mav.encode_timesync_request(self.timesync.request(now_s)))

    def _on_timesync(self, msg: TimeSyncMessage, now_s: float) -> None:
        """The vehicle's request: answered with our time (ns, the clock the vision messages
        are stamped on) and its own echoed; PX4 then converts our stamps to its time base
        (mavlink_timesync.cpp MavlinkTimesync::handle_message, Timesync::sync_stamp). An
        answer to one of ours: a round trip for our estimate of its clock."""
        if msg.tc1_ns == 0:
            # never tc1 0 (a clock at 0 s): that is a request, and two such would ping-pong
            self._out.queue(self._mav.encode_timesync_answer(max(1, round(now_s * 1e9)),
                                                             msg.ts1_ns))
            self.timesync.on_request(now_s)
            return
        ts = self.timesync
        if (ts.on_answer(msg.tc1_ns, msg.ts1_ns, now_s) and self.flavour is AutopilotFlavour.PX4
                and ts.slow >= 3 and ts.rtt_s is not None and ts.rtt_s >= MAX_RTT_S
                and not self._warned_rtt):
            self._warned_rtt = True
            self._out.warn(f"TIMESYNC round trip {ts.rtt_s * 1e3:.0f} ms: above PX4's "
                           f"{MAX_RTT_S * 1e3:.0f} ms, so PX4 times the vision messages on "
                           f"arrival (EKF2_EV_DELAY must cover the whole mocap latency)", now_s)

    def _refuse_command(self, cmd: CommandLong, now_s: float) -> None:
        """A command the vehicle sends us (PX4's gimbal manager asks every companion, and
        resends three times unanswered): we implement none, so UNSUPPORTED at once (a resend
        too: our answer may have been lost)."""
        self.view.heard_t_s = now_s
        mav = self._mav
        if cmd.target_system in (0, mav.system_id) and cmd.target_component in (
                0, mav.component_id):
            self._out.queue(mav.encode_command_ack(
                cmd.command, MavResult.UNSUPPORTED, target_system=cmd.sys_id,
                target_component=cmd.comp_id))

    def _on_heartbeat(self, hb: Heartbeat, now_s: float) -> None:
        news = self.view.on_heartbeat(hb, now_s)
        if news in (HeartbeatNews.FOREIGN, HeartbeatNews.COMPONENT):
            return
        if news is HeartbeatNews.FIRST:
            self._mav.target_system, self._mav.target_component = hb.sys_id, hb.comp_id
            self._out.report(VehicleConnected(now_s, hb.sys_id, hb.comp_id, hb.flavour,
                                              hb.mode_name))
            self._telemetry.start(now_s)
            self._ask_time(now_s)                  # our first TIMESYNC request
        self._telemetry.heartbeat(hb.system_status, now_s)
        if hb.flavour is not self.flavour and not self._warned_flavour:
            self._warned_flavour = True
            self._out.warn(f"configured for {self.flavour.value} but the vehicle is "
                           f"{hb.flavour.value}", now_s)

    def _setpoint(self) -> Setpoint:
        return self._seq.setpoint(self._action, self._fly)

    def _mode(self, connected: bool) -> DroneMode:
        state, view = self._seq.state, self.view
        if state is SessionState.EMERGENCY:
            return DroneMode.EMERGENCY
        if not connected:
            return DroneMode.UNKNOWN
        if state in TAKEOFF_STATES:
            return DroneMode.TAKING_OFF
        if view.on_ground():
            # landed only once the vehicle itself says it is disarmed (not an accepted ack)
            return DroneMode.LANDING if view.reported_armed() else DroneMode.LANDED
        if view.landed is LandedState.TAKEOFF:
            return DroneMode.TAKING_OFF
        if (view.landed is LandedState.LANDING or state is SessionState.LANDING
                or view.landing_mode()):
            return DroneMode.LANDING
        return DroneMode.FLYING if view.guided() else DroneMode.HOVERING
