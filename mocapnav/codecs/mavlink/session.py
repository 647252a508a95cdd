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

What the session sends (docs/protocols.md section 4):

- HEARTBEAT every ``HEARTBEAT_PERIOD_S`` (onboard controller), always.
- A velocity-setpoint stream (SET_POSITION_TARGET_LOCAL_NED, BODY_NED, velocity + yaw rate)
  every ``SETPOINT_PERIOD_S`` from the start of a takeoff until the vehicle is disarmed on
  the ground: zero unless FLY asks for a velocity, so it never lapses while flying.
- The external position, at a steady ``position_rate_hz`` (PX4 asks 30-50 Hz; ArduPilot 4 Hz
  or more) from the latest tracked pose: VISION_POSITION_ESTIMATE (default) or ODOMETRY
  (``frame_id`` MAV_FRAME_LOCAL_FRD), which PX4's EKF2 and ArduPilot's EKF3 fuse, or
  ATT_POS_MOCAP where chosen (EKF2 does not fuse it). World ENU / body FLU become NED / FRD in
  the encoder (x north = our y, y east = our x, z down = -our z; yaw_ned = pi/2 - yaw_enu).
  The covariance is the mocap's measurement noise (the filter's R, ``pose_var_*``), not the
  filter's posterior: the autopilot fuses the measurement itself. A pose older than
  ``POSE_STALE_S`` is not repeated (the autopilot's own vision timeout takes over), and a pose
  that returns after more than ``POSE_GAP_RESET_S`` increments ``reset_counter``.

Command sequences (a change of ``LinkCommand.action`` starts one and abandons the running one;
each step waits for its COMMAND_ACK ``ACK_TIMEOUT_S``, resends ``ACK_RETRIES`` times, retries a
TEMPORARILY_REJECTED after ``REJECT_RETRY_S``; a refusal or silence is a :class:`LinkError` in a
:class:`SessionFailed` event and leaves the session FAILED: nothing waits forever)::

    TAKEOFF  PX4:       stream, ARM, wait OFFBOARD_LEAD_S of stream, DO_SET_MODE OFFBOARD,
                        climb with +z velocity to takeoff_alt_m
             ArduPilot: SET_GPS_GLOBAL_ORIGIN (until GPS_GLOBAL_ORIGIN confirms it, asked
                        with REQUEST_MESSAGE), stream, DO_SET_MODE GUIDED, ARM, NAV_TAKEOFF
                        takeoff_alt_m (the stream pauses during this climb), wait for the
                        altitude
    FLY      body-frame velocity and yaw rate setpoints    HOVER  zero velocity setpoints
    LAND     NAV_LAND (refused in the air: descend with velocity setpoints)
    IDLE     on the ground: disarm, stop the stream (heartbeats only)
    EMERGENCY  force disarm (param2 21196): the motors stop, the vehicle falls

A failed sequence on the ground disarms (if armed) and stops the stream; in the air the stream
goes on and keeps the vehicle under control.

Why PX4 climbs in OFFBOARD instead of NAV_TAKEOFF: PX4's NAV_TAKEOFF wants an AMSL altitude
(a global origin that a mocap-only vehicle may not have), and ends in AUTO.LOITER, so the
switch to OFFBOARD would then happen in the air; climbing in OFFBOARD keeps one mode and one
stream, with PX4's offboard-loss failsafe armed, from the ground to the landing.
ArduCopter instead needs NAV_TAKEOFF in GUIDED (velocity targets on the ground do not lift
it), and takes a velocity target as the end of its takeoff, hence the pause.

Status mode: EMERGENCY after a forced disarm; UNKNOWN without a heartbeat for
``CONNECTED_TIMEOUT_S``; TAKING_OFF during the takeoff sequence; then from EXTENDED_SYS_STATE
(or, without it, the armed flag): LANDED on the ground, TAKING_OFF, LANDING (also in AUTO.LAND
/ LAND), FLYING in OFFBOARD/GUIDED in the air, otherwise HOVERING (the vehicle holds itself).

Structure: a sequence is a chain of steps, and the session is at most at one step at a time:
an :class:`_Exchange` (one COMMAND_LONG until its COMMAND_ACK) or a :class:`_Wait` (a
condition with a deadline, or a plain delay). Inputs first update what the session knows, then
:meth:`VehicleSession._advance` completes whatever step that finished. Fixed-rate outputs are
rows of :class:`_Periodic` (another stream, e.g. VISION_POSITION_ESTIMATE, is one more row);
the inbound framing is the ``parser`` (per datagram for UDP; a stream parser for serial/TCP).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol, TypeAlias

from mocapnav.codecs.mavlink.constants import (
    COPTER_MODE_GUIDED,
    COPTER_MODE_LAND,
    FORCE_ARM_MAGIC,
    PX4_MAIN_MODE_OFFBOARD,
    AutopilotFlavour,
    CompanionKind,
    LandedState,
    MavCmd,
    MavlinkCodecError,
    MavResult,
)
from mocapnav.codecs.mavlink.wire import DatagramParser
from mocapnav.codecs.mavlink.events import (
    BatteryStatus,
    CommandAck,
    GpsGlobalOrigin,
    Heartbeat,
    LandedStateReport,
    LocalPosition,
    is_offboard_or_guided,
)
from mocapnav.codecs.mavlink.peers import CompanionEndpoint
from mocapnav.core.schedule import next_due_s
from mocapnav.core.types import BodyPose, DroneMode, LinkAction, LinkCommand
from mocapnav.errors import LinkError

HEARTBEAT_PERIOD_S = 1.0
"""The MAVLink heartbeat protocol rate; PX4 drops a companion silent for a few seconds."""

SETPOINT_PERIOD_S = 0.05
"""20 Hz: PX4 wants > 2 Hz; ten times that keeps one lost datagram from tripping the failsafe."""

CONNECTED_TIMEOUT_S = 3.0
"""Three heartbeat periods without one: the vehicle is gone (MAVLink's usual rule)."""

CONNECT_TIMEOUT_S = 5.0
"""A takeoff waits this long for the vehicle's first heartbeat before giving up."""

ACK_TIMEOUT_S = 0.5
"""PX4 and ArduPilot answer a COMMAND_LONG within milliseconds; MAVSDK waits 0.5 s too."""

ACK_RETRIES = 3
"""Resends of an unanswered command (with confirmation + 1): UDP may lose a datagram."""

IN_PROGRESS_TIMEOUT_S = 5.0
"""After an IN_PROGRESS ack, how long the final ack may take."""

REJECT_RETRY_S = 0.5
"""A TEMPORARILY_REJECTED command is asked again after this (e.g. no position estimate yet)."""

REJECT_RETRIES = 4
"""... this many times, then the refusal stands."""

OFFBOARD_LEAD_S = 1.2
"""Setpoints stream this long before OFFBOARD is requested: PX4 wants about 1 s, plus margin."""

CLIMB_SPEED_MPS = 0.5
"""Takeoff climb rate in OFFBOARD: an indoor rate, slowed near the top (CLIMB_GAIN_PER_S)."""

CLIMB_GAIN_PER_S = 1.0
CLIMB_MIN_SPEED_MPS = 0.15
"""The slowed climb never drops below this, so the target altitude is reached."""

CLIMB_DONE_M = 0.05
"""Within this of the takeoff altitude the takeoff is complete."""

CLIMB_MARGIN_S = 10.0
"""A climb may take this much longer than altitude / CLIMB_MIN_SPEED_MPS before it failed."""

LANDING_TIMEOUT_S = 60.0
"""NAV_LAND accepted but still in the air after this: report the landing as failed."""

LAND_FALLBACK_SPEED_MPS = 0.4
"""Descent rate when the vehicle refuses NAV_LAND and the session lands it with setpoints."""

GROUND_ALT_M = 0.1
"""An armed vehicle higher than this above where its takeoff started is in the air, whatever
the (slower) landed state still says; without EXTENDED_SYS_STATE, lower is on the ground."""

POSITION_RATE_HZ = 30.0
"""External-position rate: PX4's EKF2 wants 30-50 Hz ("if the rate is too low, EKF2 will not
fuse"), ArduPilot 4 Hz or more; the mocap's 120 Hz would only load the radio link."""

POSE_STALE_S = 0.1
"""A pose older than this is not sent again: the mocap lost the drone, and repeating the last
pose would tell the autopilot it is not moving."""

POSE_GAP_RESET_S = 0.5
"""A pose back after a gap longer than this increments reset_counter (the autopilot then resets
its vision fusion rather than rejecting the jump)."""

POSE_VAR_XYZ_M2 = (1e-4, 1e-4, 1e-4)
POSE_VAR_ATTITUDE_RAD2 = 1e-4
"""Default measurement variances (the estimator's default 0.01 m / 0.01 rad sigmas)."""

EKF_ORIGIN_DEG_M = (47.397742, 8.545594, 488.0)
"""Where ArduPilot's EKF origin is set when none is configured (lat deg, lon deg, m AMSL): PX4
SITL's default home. Indoors any plausible point works; it only anchors the local frame."""

ORIGIN_TIMEOUT_S = 3.0
"""ArduPilot answers SET_GPS_GLOBAL_ORIGIN with GPS_GLOBAL_ORIGIN; silence this long fails."""

ORIGIN_RESEND_S = 0.5
"""SET_GPS_GLOBAL_ORIGIN carries no acknowledgement: resent at this period until confirmed."""

MSG_ID_GPS_GLOBAL_ORIGIN = 49


class PositionMessage(enum.Enum):
    """How the external position reaches the autopilot."""

    VISION_POSITION_ESTIMATE = "vision_position_estimate"
    ODOMETRY = "odometry"
    ATT_POS_MOCAP = "att_pos_mocap"


TIMER_SLACK_S = 1e-6
"""A deadline this close ahead counts as reached: a caller woken "at" a deadline may read a
clock a rounding error short of it (asyncio runs timers within its clock resolution early
too), and must not be sent back to sleep for nothing."""

_ZERO = ((0.0, 0.0, 0.0), 0.0)
_MAV_AUTOPILOT_INVALID = 8   # what ground stations and companions (like us) announce

Setpoint: TypeAlias = tuple[tuple[float, float, float], float]
"""A body-FLU velocity (m/s) and a yaw rate about z up (rad/s)."""


def _reached(now_s: float, t_s: float) -> bool:
    return now_s >= t_s - TIMER_SLACK_S


class SessionState(enum.Enum):
    """Where the session is in its command sequences."""

    IDLE = "idle"                  # on the ground, nothing in progress
    CONNECTING = "connecting"      # waiting for the vehicle's first heartbeat
    ARMING = "arming"
    WARMING_UP = "warming_up"      # armed, streaming setpoints before OFFBOARD
    ORIGIN = "origin"              # ArduPilot: setting the EKF origin
    MODE_REQUEST = "mode_request"  # DO_SET_MODE OFFBOARD / GUIDED sent
    TAKING_OFF = "taking_off"      # climbing to the takeoff altitude
    AIRBORNE = "airborne"          # following FLY / HOVER
    LANDING = "landing"
    DISARMING = "disarming"
    EMERGENCY = "emergency"        # force-disarmed
    FAILED = "failed"              # a sequence was refused or timed out: see the error event


_TAKEOFF_STATES = frozenset({SessionState.CONNECTING, SessionState.ORIGIN, SessionState.ARMING,
                             SessionState.WARMING_UP, SessionState.MODE_REQUEST,
                             SessionState.TAKING_OFF})


# --- events -----------------------------------------------------------------------------------
# ``kind`` and ``detail`` give each event a one-line form (the adapter's event log).


@dataclass(frozen=True, slots=True)
class VehicleConnected:
    """The first heartbeat of a vehicle: from now on it is the session's target."""

    kind: ClassVar[str] = "connected"
    t_s: float
    sys_id: int
    comp_id: int
    flavour: AutopilotFlavour
    mode_name: str

    @property
    def detail(self) -> str:
        return f"vehicle {self.sys_id}/{self.comp_id} {self.flavour.value} {self.mode_name}"


@dataclass(frozen=True, slots=True)
class Requested:
    """The daemon asked for a new action."""

    kind: ClassVar[str] = "request"
    t_s: float
    action: LinkAction

    @property
    def detail(self) -> str:
        return self.action.value


@dataclass(frozen=True, slots=True)
class StateChanged:
    kind: ClassVar[str] = "state"
    t_s: float
    state: SessionState

    @property
    def detail(self) -> str:
        return self.state.value


@dataclass(frozen=True, slots=True)
class StreamChanged:
    """The setpoint stream started or stopped."""

    kind: ClassVar[str] = "stream"
    t_s: float
    on: bool

    @property
    def detail(self) -> str:
        return "on" if self.on else "off"


@dataclass(frozen=True, slots=True)
class CommandAnswered:
    """A COMMAND_ACK that moved a step: ACCEPTED, or TEMPORARILY_REJECTED (asked again)."""

    kind: ClassVar[str] = "ack"
    t_s: float
    command: MavCmd
    what: str
    result: MavResult

    @property
    def detail(self) -> str:
        if self.result is MavResult.ACCEPTED:
            return f"{self.what}: accepted"
        return f"{self.what}: temporarily rejected, asking again"


@dataclass(frozen=True, slots=True)
class SessionWarning:
    """Something went not as asked, and the session did the next best thing."""

    kind: ClassVar[str] = "warning"
    t_s: float
    message: str

    @property
    def detail(self) -> str:
        return self.message


@dataclass(frozen=True, slots=True)
class SessionFailed:
    """A sequence failed: refused, unanswered or not done in time (the vehicle's side)."""

    kind: ClassVar[str] = "error"
    t_s: float
    error: LinkError

    @property
    def detail(self) -> str:
        return str(self.error)


@dataclass(frozen=True, slots=True)
class SessionStatus:
    """What the session knows of the vehicle; ``battery_pct`` None until SYS_STATUS says."""

    mode: DroneMode = DroneMode.UNKNOWN
    battery_pct: float | None = None
    connected: bool = False


@dataclass(frozen=True, slots=True)
class StatusChanged:
    kind: ClassVar[str] = "status"
    t_s: float
    status: SessionStatus

    @property
    def detail(self) -> str:
        s = self.status
        return f"{s.mode.value}, battery {s.battery_pct}, connected {s.connected}"


SessionEvent: TypeAlias = (
    VehicleConnected | Requested | StateChanged | StreamChanged | CommandAnswered
    | SessionWarning | SessionFailed | StatusChanged
)


MAX_ALTITUDE_M = 1000.0
"""A local altitude beyond this (either way) is a broken message, not a position indoors."""


@dataclass
class SessionStats:
    """Counters; a caller may pass a subclass of its own to share them.

    ``received``/``malformed``: datagrams fed, and those with bytes that were no valid frame;
    ``foreign``: messages from another system and other companions' heartbeats."""

    sent: int = 0
    received: int = 0
    malformed: int = 0
    foreign: int = 0
    heartbeats: int = 0
    setpoints: int = 0
    poses: int = 0
    pose_errors: int = 0        # poses the wire cannot carry (e.g. a zero quaternion)
    position_resets: int = 0    # reset_counter increments (the pose back after a gap)
    implausible: int = 0        # telemetry with a valid CRC carrying NaN/inf or an absurd value
    commands: int = 0
    resends: int = 0
    rejections: int = 0         # TEMPORARILY_REJECTED answers (retried)
    late_acks: int = 0          # acks for nothing pending (after a timeout)


class MessageParser(Protocol):
    """Inbound framing: the messages of a chunk of bytes, and whether some were junk."""

    def feed(self, data: bytes) -> tuple[list[object], bool]: ...


# --- steps ------------------------------------------------------------------------------------


@dataclass(slots=True)
class _Exchange:
    """One COMMAND_LONG until its COMMAND_ACK: ``then`` on ACCEPTED, else ``otherwise``."""

    command: MavCmd
    params: tuple[float, ...]
    what: str
    then: Callable[[float], None]
    otherwise: Callable[[LinkError, float], None]
    deadline_s: float = 0.0
    awaiting_ack: bool = True    # False: waiting REJECT_RETRY_S to ask again
    ack: CommandAck | None = None   # the final answer, for _advance to act on
    attempts: int = 0
    rejections: int = 0
    confirmation: int = 0


@dataclass(slots=True)
class _Wait:
    """``then`` once ``done(now_s)`` holds; past ``deadline_s`` the sequence fails with
    ``expired()``. Without ``done``: a plain delay until ``deadline_s``."""

    deadline_s: float
    then: Callable[[float], None]
    done: Callable[[float], bool] | None = None
    expired: Callable[[], str] | None = None


@dataclass(slots=True)
class _Periodic:
    """An output on the grid ``first + n * period_s`` while ``active()``; like
    :class:`mocapnav.aio.clock.Ticker`, a late tick skips the missed ones."""

    period_s: float
    emit: Callable[[float], None]
    active: Callable[[], bool]
    next_s: float = math.inf

    def tick(self, now_s: float) -> None:
        if not _reached(now_s, self.next_s):
            return
        if not self.active():
            self.catch_up(now_s)
            return
        self.emit(now_s)
        self.next_s = next_due_s(self.next_s, self.period_s, now_s, TIMER_SLACK_S)

    def catch_up(self, now_s: float) -> None:
        """Move an idle grid past ``now_s`` (it wakes nobody while inactive)."""
        if _reached(now_s, self.next_s):
            missed = math.floor((now_s + TIMER_SLACK_S - self.next_s) / self.period_s) + 1
            self.next_s += missed * self.period_s


# --- the session ------------------------------------------------------------------------------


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
    into. Nothing is queued before :meth:`start` or after :meth:`close`.
    """

    def __init__(self, flavour: AutopilotFlavour | str = AutopilotFlavour.PX4,
                 takeoff_alt_m: float = 1.0, *, system_id: int = 255, component_id: int = 191,
                 peer: str = "the vehicle", parser: MessageParser | None = None,
                 stats: SessionStats | None = None,
                 position_message: PositionMessage | str = PositionMessage.VISION_POSITION_ESTIMATE,
                 position_rate_hz: float = POSITION_RATE_HZ,
                 pose_var_xyz_m2: tuple[float, float, float] = POSE_VAR_XYZ_M2,
                 pose_var_attitude_rad2: float = POSE_VAR_ATTITUDE_RAD2,
                 ekf_origin_deg_m: tuple[float, float, float] = EKF_ORIGIN_DEG_M) -> None:
        self.flavour = _checked_flavour(flavour)
        self.position_message = PositionMessage(position_message)
        if not (math.isfinite(position_rate_hz) and 0.0 < position_rate_hz <= 1000.0):
            raise ValueError(f"position_rate_hz: expected 0 < rate <= 1000, got "
                             f"{position_rate_hz}")
        vx, vy, vz = (float(v) for v in pose_var_xyz_m2)
        va = float(pose_var_attitude_rad2)
        # NED/FRD upper triangle of the 6x6 (x, y, z, roll, pitch, yaw): ENU x <-> NED y
        self._pose_cov = [0.0] * 21
        for i, v in zip((0, 6, 11, 15, 18, 20), (vy, vx, vz, va, va, va)):
            self._pose_cov[i] = v
        self.ekf_origin_deg_m = tuple(float(v) for v in ekf_origin_deg_m)
        if not (math.isfinite(takeoff_alt_m) and takeoff_alt_m > 0.0):
            raise ValueError(f"takeoff_alt_m: expected a number > 0, got {takeoff_alt_m}")
        self.takeoff_alt_m = float(takeoff_alt_m)
        self.peer = peer
        self.stats = stats if stats is not None else SessionStats()
        self._mav = CompanionEndpoint(system_id, component_id,
                                      kind=CompanionKind.ONBOARD_CONTROLLER)
        self._parser: MessageParser = parser if parser is not None else DatagramParser()
        self._live = False
        self._out: list[bytes] = []
        self._events: list[SessionEvent] = []
        self._state = SessionState.IDLE
        self._status = SessionStatus()
        self._step: _Exchange | _Wait | None = None
        self._action: LinkAction | None = None
        self._fly: Setpoint = _ZERO
        self._climbing = False
        self._land_by_velocity = False
        self._streaming = False
        self._stream_paused = False
        self._stream_since_s = 0.0
        # what the vehicle told us
        self._target: tuple[int, int] | None = None
        self._hb: Heartbeat | None = None
        self._hb_t: float | None = None
        self._armed_by_ack: bool | None = None     # until the next heartbeat confirms it
        self._guided_by_ack: bool | None = None
        self._landed = LandedState.UNDEFINED
        self._local_z: float | None = None
        self._pose_z: float | None = None
        self._z_ground = 0.0
        self._battery: float | None = None
        self._warned_flavour = False
        self._pose: BodyPose | None = None          # the latest tracked pose, world ENU
        self._pose_t_s = -math.inf                  # its capture time
        self._reset_counter = 0
        self._origin_confirmed = False
        self._origin_deadline_s = math.inf
        self._heartbeat = _Periodic(HEARTBEAT_PERIOD_S, self._send_heartbeat, lambda: True)
        self._setpoints = _Periodic(SETPOINT_PERIOD_S, self._send_setpoint,
                                    lambda: self._streaming and not self._stream_paused)
        self._positions = _Periodic(1.0 / position_rate_hz, self._send_position,
                                    lambda: self._pose is not None)
        self._periodic = (self._heartbeat, self._setpoints, self._positions)

    # -- what the caller reads --------------------------------------------------------------
    @property
    def state(self) -> SessionState:
        return self._state

    @property
    def streaming(self) -> bool:
        """True while the setpoint stream is on (paused or not)."""
        return self._streaming

    @property
    def target(self) -> tuple[int, int] | None:
        """The vehicle's (system, component) ids, from its first heartbeat."""
        return self._target

    def connected(self, now_s: float) -> bool:
        return self._hb_t is not None and not _reached(now_s, self._hb_t + CONNECTED_TIMEOUT_S)

    def status(self, now_s: float) -> SessionStatus:
        connected = self.connected(now_s)
        return SessionStatus(self._mode(connected), self._battery, connected)

    def datagrams_to_send(self) -> list[bytes]:
        """Every frame queued since the last call, in order (one datagram each)."""
        out, self._out = self._out, []
        return out

    def next_deadline_s(self) -> float | None:
        """When :meth:`handle_timer` has something to do (None: nothing until an input)."""
        if not self._live:
            return None
        times = [p.next_s for p in self._periodic if p.active()]
        if self._step is not None:
            times.append(self._step.deadline_s)
        if self._status.connected and self._hb_t is not None:
            times.append(self._hb_t + CONNECTED_TIMEOUT_S)   # when "connected" ends
        return min(times) if times else None

    # -- inputs -----------------------------------------------------------------------------
    def start(self, now_s: float) -> list[SessionEvent]:
        """The transport is up: send the first heartbeat, start the periodic grids."""
        if not self._live:
            self._live = True
            self._send_heartbeat(now_s)
            self._heartbeat.next_s = now_s + HEARTBEAT_PERIOD_S
            self._setpoints.next_s = now_s + SETPOINT_PERIOD_S
            self._positions.next_s = now_s + self._positions.period_s
        return self._finish(now_s)

    def close(self) -> None:
        """The transport is gone: drop what is queued, queue nothing more."""
        self._live = False
        self._out.clear()

    def feed(self, data: bytes, now_s: float) -> list[SessionEvent]:
        """One datagram from the vehicle (the caller drops those from other addresses)."""
        self._begin(now_s)
        self.stats.received += 1
        messages, junk = self._parser.feed(data)
        if junk:
            self.stats.malformed += 1
        for msg in messages:
            self._on_message(msg, now_s)
        return self._finish(now_s)

    def request(self, command: LinkCommand, now_s: float) -> list[SessionEvent]:
        """The daemon's latest command; a repeated action only updates the FLY velocity."""
        self._begin(now_s)
        a = command.action
        self._fly = ((command.twist_b.v_b_mps, command.twist_b.yaw_rate_radps)
                     if a is LinkAction.FLY else _ZERO)
        if a is not self._action:
            self._action = a
            self._event(Requested(now_s, a))
            self._dispatch(a, now_s)
        return self._finish(now_s)

    def send_pose(self, pose: BodyPose, t_s: float, now_s: float) -> list[SessionEvent]:
        """A fused mocap pose (world ENU, capture time ``t_s`` on the caller's clock): the
        latest tracked one goes out at the steady position rate (see the module doc); its
        height also stands in for LOCAL_POSITION_NED until the vehicle sends one."""
        self._begin(now_s)
        self._pose_z = pose.p_w_m[2]
        if pose.tracking_valid and t_s >= self._pose_t_s:
            if self._pose is not None and t_s - self._pose_t_s > POSE_GAP_RESET_S:
                self._reset_counter = (self._reset_counter + 1) % 256
                self.stats.position_resets += 1
            self._pose, self._pose_t_s = pose, t_s
        return self._finish(now_s)

    def handle_timer(self, now_s: float) -> list[SessionEvent]:
        """Do what is due by ``now_s``: heartbeat, setpoint, resend, timeout, next step."""
        if self._live:
            for p in self._periodic:
                p.tick(now_s)
        return self._finish(now_s)

    # -- bookkeeping around every input -----------------------------------------------------
    def _begin(self, now_s: float) -> None:
        for p in self._periodic:
            if not p.active():
                p.catch_up(now_s)   # a stream that starts now starts on its grid

    def _finish(self, now_s: float) -> list[SessionEvent]:
        self._advance(now_s)
        status = self.status(now_s)
        if status != self._status:
            self._status = status
            self._event(StatusChanged(now_s, status))
        events, self._events = self._events, []
        return events

    def _advance(self, now_s: float) -> None:
        """Complete every step the inputs finished (one may start the next, done at once)."""
        progressed = True
        while progressed and self._step is not None:
            step = self._step
            if isinstance(step, _Exchange):
                progressed = self._advance_exchange(step, now_s)
            else:
                progressed = self._advance_wait(step, now_s)

    def _event(self, event: SessionEvent) -> None:
        self._events.append(event)

    def _queue(self, data: bytes) -> None:
        if self._live:
            self._out.append(data)
            self.stats.sent += 1

    # -- requests ---------------------------------------------------------------------------
    def _dispatch(self, a: LinkAction, now_s: float) -> None:
        st = self._state
        if a is LinkAction.EMERGENCY:
            self._start(self._emergency, now_s)
        elif a is LinkAction.TAKEOFF:
            if st in (SessionState.IDLE, SessionState.FAILED, SessionState.DISARMING):
                self._start(self._takeoff, now_s)
        elif a is LinkAction.LAND:
            if st not in (SessionState.LANDING, SessionState.EMERGENCY):
                self._start(self._land, now_s)
        elif a is LinkAction.IDLE and st is not SessionState.EMERGENCY:
            self._start(self._idle, now_s)
        # FLY and HOVER only change the setpoints

    def _start(self, sequence: Callable[[float], None], now_s: float) -> None:
        self._abandon()
        sequence(now_s)

    def _abandon(self) -> None:
        """Leave the running sequence: its step and what it set for the setpoint stream."""
        self._step = None
        self._climbing = False
        self._stream_paused = False
        self._land_by_velocity = False

    # -- sequences: TAKEOFF -----------------------------------------------------------------
    def _takeoff(self, now_s: float) -> None:
        self._set_state(SessionState.CONNECTING, now_s)
        self._wait_for(self.connected, CONNECT_TIMEOUT_S, now_s, self._takeoff_connected,
                       lambda: f"no HEARTBEAT from {self.peer} within {CONNECT_TIMEOUT_S:g} s")

    def _takeoff_connected(self, now_s: float) -> None:
        if self._on_ground():
            self._z_ground = self._altitude_raw() or 0.0
        self._stream(True, now_s)
        if self.flavour is AutopilotFlavour.PX4:
            if self._armed():
                self._px4_warm_up(now_s)
            else:
                self._set_state(SessionState.ARMING, now_s)
                self._command(MavCmd.COMPONENT_ARM_DISARM, (1.0, 0.0), "arm", now_s,
                              self._px4_armed)
        elif self._origin_confirmed:
            self._ardupilot_request_guided(now_s)
        else:
            self._set_state(SessionState.ORIGIN, now_s)
            self._send_origin(now_s)
            self._origin_deadline_s = now_s + ORIGIN_TIMEOUT_S
            self._step = _Wait(now_s + ORIGIN_RESEND_S, self._ardupilot_origin_again,
                               lambda _now: self._origin_confirmed)

    def _ardupilot_origin_again(self, now_s: float) -> None:
        """No GPS_GLOBAL_ORIGIN yet: set the origin again and ask for it (REQUEST_MESSAGE; a
        vehicle that answers only the request is as good)."""
        if self._origin_confirmed:
            self._ardupilot_request_guided(now_s)
            return
        self._send_origin(now_s)
        self._queue(self._mav.encode_command_long(int(MavCmd.REQUEST_MESSAGE),
                                                  (float(MSG_ID_GPS_GLOBAL_ORIGIN),)))
        self.stats.commands += 1
        if _reached(now_s, self._origin_deadline_s):
            self._sequence_failed(LinkError(self._origin_expired()), now_s)
            return
        self._step = _Wait(min(now_s + ORIGIN_RESEND_S, self._origin_deadline_s),
                           self._ardupilot_origin_again, lambda _now: self._origin_confirmed)

    def _origin_expired(self) -> str:
        lat, lon, alt = self.ekf_origin_deg_m
        return (f"set EKF origin: no GPS_GLOBAL_ORIGIN from {self.peer} within "
                f"{ORIGIN_TIMEOUT_S:g} s of SET_GPS_GLOBAL_ORIGIN ({lat:.6f}, {lon:.6f}, "
                f"{alt:g} m)")

    def _ardupilot_request_guided(self, now_s: float) -> None:
        self._set_state(SessionState.MODE_REQUEST, now_s)
        self._command(MavCmd.DO_SET_MODE, (1.0, float(COPTER_MODE_GUIDED)),
                      "switch to GUIDED", now_s, self._ardupilot_guided)

    def _px4_armed(self, now_s: float) -> None:
        self._armed_by_ack = True
        self._px4_warm_up(now_s)

    def _px4_warm_up(self, now_s: float) -> None:
        self._set_state(SessionState.WARMING_UP, now_s)
        self._step = _Wait(self._stream_since_s + OFFBOARD_LEAD_S, self._px4_request_offboard)

    def _px4_request_offboard(self, now_s: float) -> None:
        self._set_state(SessionState.MODE_REQUEST, now_s)
        self._command(MavCmd.DO_SET_MODE, (1.0, float(PX4_MAIN_MODE_OFFBOARD), 0.0),
                      "switch to OFFBOARD", now_s, self._px4_climb)

    def _px4_climb(self, now_s: float) -> None:
        self._guided_by_ack = True
        self._set_state(SessionState.TAKING_OFF, now_s)
        self._climbing = True     # the setpoints climb (_setpoint) until _airborne
        timeout_s = self._climb_timeout_s()
        self._wait_for(self._climbed, timeout_s, now_s, self._airborne,
                       lambda: f"climb to {self.takeoff_alt_m:g} m timed out after "
                               f"{timeout_s:g} s at {self._altitude():.2f} m")

    def _ardupilot_guided(self, now_s: float) -> None:
        self._guided_by_ack = True
        if self._armed():
            self._ardupilot_take_off(now_s)
        else:
            self._set_state(SessionState.ARMING, now_s)
            self._command(MavCmd.COMPONENT_ARM_DISARM, (1.0, 0.0), "arm", now_s,
                          self._ardupilot_armed)

    def _ardupilot_armed(self, now_s: float) -> None:
        self._armed_by_ack = True
        self._ardupilot_take_off(now_s)

    def _ardupilot_take_off(self, now_s: float) -> None:
        self._set_state(SessionState.TAKING_OFF, now_s)
        self._stream_paused = True    # ArduCopter would take a setpoint as the end of it
        self._command(MavCmd.NAV_TAKEOFF, (0.0, 0.0, 0.0, math.nan, math.nan, math.nan,
                                           self.takeoff_alt_m), "take off", now_s,
                      self._ardupilot_climb)

    def _ardupilot_climb(self, now_s: float) -> None:
        timeout_s = self._climb_timeout_s()
        self._wait_for(self._climbed, timeout_s, now_s, self._airborne,
                       lambda: f"climb to {self.takeoff_alt_m:g} m: not done after "
                               f"{timeout_s:g} s")

    def _airborne(self, now_s: float) -> None:
        self._climbing = False
        self._stream_paused = False
        self._set_state(SessionState.AIRBORNE, now_s)

    def _climb_timeout_s(self) -> float:
        return self.takeoff_alt_m / CLIMB_MIN_SPEED_MPS + CLIMB_MARGIN_S

    def _climbed(self, now_s: float) -> bool:
        return self._altitude() >= self.takeoff_alt_m - CLIMB_DONE_M

    # -- sequences: LAND, IDLE, EMERGENCY ---------------------------------------------------
    def _land(self, now_s: float) -> None:
        if self._on_ground():
            self._idle(now_s)
            return
        self._set_state(SessionState.LANDING, now_s)
        self._command(MavCmd.NAV_LAND, (0.0, 0.0, 0.0, math.nan), "land", now_s,
                      self._wait_landed, self._land_on_setpoints)

    def _land_on_setpoints(self, error: LinkError, now_s: float) -> None:
        self._warn(f"{error}; descending with velocity setpoints instead", now_s)
        self._stream(True, now_s)
        self._land_by_velocity = True
        self._wait_landed(now_s)

    def _wait_landed(self, now_s: float) -> None:
        self._wait_for(lambda t: self._on_ground(), LANDING_TIMEOUT_S, now_s, self._landed_now,
                       lambda: f"landing: not done after {LANDING_TIMEOUT_S:g} s")

    def _landed_now(self, now_s: float) -> None:
        self._land_by_velocity = False
        self._set_state(SessionState.IDLE, now_s)

    def _idle(self, now_s: float) -> None:
        if not self._on_ground():
            self._warn("IDLE requested in the air: holding with zero setpoints instead", now_s)
            return
        if self._armed():
            self._set_state(SessionState.DISARMING, now_s)
            self._command(MavCmd.COMPONENT_ARM_DISARM, (0.0, 0.0), "disarm", now_s,
                          self._disarmed)
        else:
            self._stop(now_s)

    def _disarmed(self, now_s: float) -> None:
        self._armed_by_ack = False
        self._stop(now_s)

    def _stop(self, now_s: float) -> None:
        self._stream(False, now_s)
        self._set_state(SessionState.IDLE, now_s)

    def _emergency(self, now_s: float) -> None:
        self._set_state(SessionState.EMERGENCY, now_s)
        self._stream(False, now_s)
        self._command(MavCmd.COMPONENT_ARM_DISARM, (0.0, FORCE_ARM_MAGIC),
                      "emergency stop (force disarm)", now_s, self._force_disarmed)

    def _force_disarmed(self, now_s: float) -> None:
        self._armed_by_ack = False

    # -- failure ----------------------------------------------------------------------------
    def _sequence_failed(self, error: LinkError, now_s: float) -> None:
        """A step failed: report it; on the ground disarm (if armed) and stop the stream, in
        the air keep streaming (it keeps the vehicle under control)."""
        self._abandon()
        self._fail(error, now_s)
        if self._state is SessionState.EMERGENCY or not self._on_ground():
            return
        if self._armed():
            self._command(MavCmd.COMPONENT_ARM_DISARM, (0.0, 0.0), "disarm after the failure",
                          now_s, self._stop_stream, self._disarm_failed)
        else:
            self._stop_stream(now_s)

    def _disarm_failed(self, error: LinkError, now_s: float) -> None:
        self._fail(error, now_s)
        self._stop_stream(now_s)

    def _stop_stream(self, now_s: float) -> None:
        self._stream(False, now_s)

    def _fail(self, error: LinkError, now_s: float) -> None:
        self._event(SessionFailed(now_s, error))
        if self._state is not SessionState.EMERGENCY:
            self._set_state(SessionState.FAILED, now_s)

    # -- steps ------------------------------------------------------------------------------
    def _command(self, command: MavCmd, params: tuple[float, ...], what: str, now_s: float,
                 then: Callable[[float], None],
                 otherwise: Callable[[LinkError, float], None] | None = None) -> None:
        """Send a COMMAND_LONG until it is acknowledged (the next step of the sequence)."""
        ex = _Exchange(command, params, what, then, otherwise or self._sequence_failed)
        self._step = ex
        self._send_command(ex, now_s)

    def _send_command(self, ex: _Exchange, now_s: float) -> None:
        ex.awaiting_ack = True
        ex.deadline_s = now_s + ACK_TIMEOUT_S
        self.stats.commands += 1
        self._queue(self._mav.encode_command_long(int(ex.command), ex.params, ex.confirmation))

    def _wait_for(self, done: Callable[[float], bool], timeout_s: float, now_s: float,
                  then: Callable[[float], None], expired: Callable[[], str]) -> None:
        self._step = _Wait(now_s + timeout_s, then, done, expired)

    def _advance_exchange(self, ex: _Exchange, now_s: float) -> bool:
        ack = ex.ack
        if ack is not None:
            ex.ack = None
            if ack.result is MavResult.ACCEPTED:
                self._event(CommandAnswered(now_s, ex.command, ex.what, ack.result))
                self._step = None
                ex.then(now_s)
            elif (ack.result is MavResult.TEMPORARILY_REJECTED
                  and ex.rejections < REJECT_RETRIES):
                ex.rejections += 1
                self.stats.rejections += 1
                self._event(CommandAnswered(now_s, ex.command, ex.what, ack.result))
                ex.awaiting_ack = False
                ex.deadline_s = now_s + REJECT_RETRY_S
            else:
                self._step = None
                ex.otherwise(LinkError(
                    f"{ex.what}: the vehicle refused {ex.command.name} with "
                    f"{ack.result.name} (MAV_RESULT {ack.result_code})"), now_s)
            return True
        if not _reached(now_s, ex.deadline_s):
            return False
        if ex.awaiting_ack:
            ex.attempts += 1
            if ex.attempts > ACK_RETRIES:
                self._step = None
                ex.otherwise(LinkError(
                    f"{ex.what}: no COMMAND_ACK for {ex.command.name} from {self.peer} after "
                    f"{ex.attempts} attempts of {ACK_TIMEOUT_S:g} s"), now_s)
                return True
            ex.confirmation = min(255, ex.confirmation + 1)
            self.stats.resends += 1
        else:
            ex.confirmation = 0   # asking again after a rejection is a new request
        self._send_command(ex, now_s)
        return True

    def _advance_wait(self, w: _Wait, now_s: float) -> bool:
        if w.done is not None and w.done(now_s):
            self._step = None
            w.then(now_s)
            return True
        if not _reached(now_s, w.deadline_s):
            return False
        self._step = None
        if w.done is None or w.expired is None:
            w.then(now_s)
        else:
            self._sequence_failed(LinkError(w.expired()), now_s)
        return True

    # -- what the vehicle says --------------------------------------------------------------
    def _on_message(self, msg: object, now_s: float) -> None:
        if isinstance(msg, Heartbeat):
            self._on_heartbeat(msg, now_s)
            return
        sys_id = getattr(msg, "sys_id", None)
        if sys_id is None:
            return   # a valid message this session does not use (pymavlink's own object)
        if self._target is None or sys_id != self._target[0]:
            self.stats.foreign += 1
            return
        if isinstance(msg, CommandAck):
            self._on_ack(msg, now_s)
        elif isinstance(msg, LocalPosition):
            z = msg.p_w_m[2]
            if math.isfinite(z) and abs(z) <= MAX_ALTITUDE_M:   # NaN would end a climb at once
                self._local_z = z
            else:
                self.stats.implausible += 1
        elif isinstance(msg, LandedStateReport):
            self._landed = msg.landed_state
        elif isinstance(msg, GpsGlobalOrigin):
            self._origin_confirmed = True
        elif isinstance(msg, BatteryStatus) and msg.remaining_pct is not None:
            pct = float(msg.remaining_pct)
            if math.isfinite(pct) and 0.0 <= pct <= 100.0:
                self._battery = pct
            else:
                self.stats.implausible += 1

    def _on_ack(self, ack: CommandAck, now_s: float) -> None:
        ex = self._step
        if (not isinstance(ex, _Exchange) or ex.command != ack.command or not ex.awaiting_ack
                or ex.ack is not None):
            self.stats.late_acks += 1
        elif ack.result is MavResult.IN_PROGRESS:
            ex.deadline_s = now_s + IN_PROGRESS_TIMEOUT_S
        else:
            ex.ack = ack   # acted on once the whole datagram is read (_advance)

    def _on_heartbeat(self, hb: Heartbeat, now_s: float) -> None:
        if hb.autopilot_id == _MAV_AUTOPILOT_INVALID:
            self.stats.foreign += 1
            return
        if self._target is None:
            self._target = (hb.sys_id, hb.comp_id)
            self._mav.target_system, self._mav.target_component = hb.sys_id, hb.comp_id
            self._event(VehicleConnected(now_s, hb.sys_id, hb.comp_id, hb.flavour,
                                         hb.mode_name))
        elif hb.sys_id != self._target[0]:
            self.stats.foreign += 1
            return
        if hb.flavour is not self.flavour and not self._warned_flavour:
            self._warned_flavour = True
            self._warn(f"configured for {self.flavour.value} but the vehicle is "
                       f"{hb.flavour.value}", now_s)
        self.stats.heartbeats += 1
        self._hb = hb
        self._hb_t = now_s
        self._armed_by_ack = None
        self._guided_by_ack = None

    def _armed(self) -> bool:
        if self._armed_by_ack is not None:
            return self._armed_by_ack
        return self._hb is not None and self._hb.armed

    def _guided(self) -> bool:
        if self._guided_by_ack is not None:
            return self._guided_by_ack
        return self._hb is not None and is_offboard_or_guided(self._hb)

    def _landing_mode(self) -> bool:
        hb = self._hb
        if hb is None or not hb.custom_mode_enabled:
            return False
        if hb.flavour is AutopilotFlavour.PX4:
            return (hb.px4_main_mode, hb.px4_sub_mode) == (4, 6)   # AUTO.LAND
        return hb.flavour is AutopilotFlavour.ARDUPILOT and hb.custom_mode == COPTER_MODE_LAND

    def _altitude_raw(self) -> float | None:
        return self._local_z if self._local_z is not None else self._pose_z

    def _altitude(self) -> float:
        """Height above where the takeoff started, m (0 while nothing reports one)."""
        z = self._altitude_raw()
        return 0.0 if z is None else z - self._z_ground

    def _on_ground(self) -> bool:
        if self._armed() and self._altitude() >= GROUND_ALT_M:
            return False   # LOCAL_POSITION (30 Hz) is fresher than the landed state (a few Hz)
        if self._landed is LandedState.ON_GROUND:
            return True
        if self._landed is not LandedState.UNDEFINED:
            return False
        return not self._armed() or self._altitude() < GROUND_ALT_M

    def _mode(self, connected: bool) -> DroneMode:
        if self._state is SessionState.EMERGENCY:
            return DroneMode.EMERGENCY
        if not connected:
            return DroneMode.UNKNOWN
        if self._state in _TAKEOFF_STATES:
            return DroneMode.TAKING_OFF
        if self._on_ground():
            return DroneMode.LANDED
        if self._landed is LandedState.TAKEOFF:
            return DroneMode.TAKING_OFF
        if (self._landed is LandedState.LANDING or self._state is SessionState.LANDING
                or self._landing_mode()):
            return DroneMode.LANDING
        return DroneMode.FLYING if self._guided() else DroneMode.HOVERING

    # -- sending ----------------------------------------------------------------------------
    def _send_heartbeat(self, now_s: float) -> None:
        self._queue(self._mav.encode_heartbeat())

    def _stream(self, on: bool, now_s: float) -> None:
        if on and not self._streaming:
            self._streaming = True
            self._stream_since_s = now_s
            self._event(StreamChanged(now_s, True))
            self._send_setpoint(now_s)
        elif not on and self._streaming:
            self._streaming = False
            self._event(StreamChanged(now_s, False))

    def _setpoint(self) -> Setpoint:
        st = self._state
        if st is SessionState.TAKING_OFF:
            if not self._climbing:
                return _ZERO
            remaining = self.takeoff_alt_m - self._altitude()
            return (0.0, 0.0, min(CLIMB_SPEED_MPS, max(CLIMB_MIN_SPEED_MPS,
                                                       CLIMB_GAIN_PER_S * remaining))), 0.0
        if st is SessionState.LANDING and self._land_by_velocity:
            return (0.0, 0.0, -LAND_FALLBACK_SPEED_MPS), 0.0
        if self._action is LinkAction.FLY and st in (SessionState.AIRBORNE,
                                                     SessionState.FAILED):
            return self._fly
        return _ZERO

    def _send_setpoint(self, now_s: float) -> None:
        v_b, rate = self._setpoint()
        try:
            data = self._mav.encode_velocity_body(v_b, rate, now_s)
        except MavlinkCodecError:
            self._warn(f"velocity {v_b}, {rate} cannot be sent: zero instead", now_s)
            data = self._mav.encode_velocity_body((0.0, 0.0, 0.0), 0.0, now_s)
        self._queue(data)
        self.stats.setpoints += 1

    def _send_position(self, now_s: float) -> None:
        pose, t_s = self._pose, self._pose_t_s
        assert pose is not None
        if now_s - t_s > POSE_STALE_S:
            return
        t_s = max(0.0, t_s)
        try:
            if self.position_message is PositionMessage.VISION_POSITION_ESTIMATE:
                data = self._mav.encode_vision_position_estimate(
                    t_s, pose.p_w_m, pose.q_wb_xyzw, self._pose_cov, self._reset_counter)
            elif self.position_message is PositionMessage.ODOMETRY:
                data = self._mav.encode_odometry(t_s, pose.p_w_m, pose.q_wb_xyzw,
                                                 self._pose_cov, self._reset_counter)
            else:
                data = self._mav.encode_att_pos_mocap(t_s, pose.p_w_m, pose.q_wb_xyzw,
                                                      self._pose_cov)
        except MavlinkCodecError:
            self.stats.pose_errors += 1
            return
        self._queue(data)
        self.stats.poses += 1

    def _send_origin(self, now_s: float) -> None:
        lat, lon, alt = self.ekf_origin_deg_m
        self._queue(self._mav.encode_set_gps_global_origin(lat, lon, alt))

    # -- events -----------------------------------------------------------------------------
    def _set_state(self, state: SessionState, now_s: float) -> None:
        if state is not self._state:
            self._state = state
            self._event(StateChanged(now_s, state))

    def _warn(self, message: str, now_s: float) -> None:
        self._event(SessionWarning(now_s, message))
