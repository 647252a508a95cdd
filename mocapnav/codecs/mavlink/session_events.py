"""What the MAVLink vehicle session reports, counts and sends: its states, its events (each with
a one-line ``kind``/``detail`` form for the adapter's event log), its counters, and the
:class:`Outbox` every part of the session writes to."""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import ClassVar, TypeAlias

from mocapnav.codecs.mavlink.constants import AutopilotFlavour, MavCmd, MavResult
from mocapnav.core.types import DroneMode, LinkAction
from mocapnav.errors import LinkError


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


TAKEOFF_STATES = frozenset({SessionState.CONNECTING, SessionState.ORIGIN, SessionState.ARMING,
                            SessionState.WARMING_UP, SessionState.MODE_REQUEST,
                            SessionState.TAKING_OFF})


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
    """What the session knows of the vehicle; ``battery_pct`` None until SYS_STATUS says;
    ``ready_to_arm``: connected and past MAV_STATE_BOOT (the pre-arm checks that need the
    origin or OFFBOARD/GUIDED only pass once the take-off sequence set them: that sequence
    waits for them); ``refusal``: the vehicle's latest pre-arm / arm refusal text."""

    mode: DroneMode = DroneMode.UNKNOWN
    battery_pct: float | None = None
    connected: bool = False
    ready_to_arm: bool = False
    refusal: str | None = None
    failsafe: str | None = None     # what the vehicle did on its own in the air (own_failsafe)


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


@dataclass
class SessionStats:
    """Counters; a caller may pass a subclass of its own to share them.

    ``received``/``malformed``: datagrams fed, and those with bytes that were no valid frame
    (a bad CRC or length, junk); ``unknown``: valid-looking frames of a message id the codec
    does not know (another dialect's, or a newer one), skipped; ``foreign``: messages from
    another system and other companions' heartbeats (another component of the vehicle's own
    system is not foreign: its messages are read or skipped like the autopilot's)."""

    sent: int = 0
    received: int = 0
    malformed: int = 0
    unknown: int = 0
    foreign: int = 0
    components: int = 0         # messages of the vehicle's other components (gimbal, camera)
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
    reboots: int = 0            # the vehicle rebooted (heartbeat BOOT again, boot time back)
    events_requested: int = 0   # REQUEST_EVENTs for PX4 events lost on the way


class Outbox:
    """The frames to send and the events to report, in order, shared by the session's parts.

    Frames are queued only while ``live`` (between the session's start and close); each one
    counts in ``stats.sent``."""

    def __init__(self, stats: SessionStats) -> None:
        self.stats = stats
        self.live = False
        self._frames: list[bytes] = []
        self._events: list[SessionEvent] = []

    def queue(self, data: bytes) -> None:
        if self.live:
            self._frames.append(data)
            self.stats.sent += 1

    def report(self, event: SessionEvent) -> None:
        self._events.append(event)

    def warn(self, message: str, now_s: float) -> None:
        self._events.append(SessionWarning(now_s, message))

    def take_frames(self) -> list[bytes]:
        frames, self._frames = self._frames, []
        return frames

    def take_events(self) -> list[SessionEvent]:
        events, self._events = self._events, []
        return events

    def drop_frames(self) -> None:
        self._frames.clear()
