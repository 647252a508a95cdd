"""What a simulated autopilot's commander and the shared multicopter dynamics say to each other.

A commander (:class:`~mocapnav.sim.model.px4.Px4Commander`,
:class:`~mocapnav.sim.model.ardupilot.ArduCopterCommander`) is a pure state machine: it is
fed commands, targets, fused positions and the body's pose with the simulator time ``t_s``,
keeps its firmware's states and rules, and answers with a :class:`Guidance`: which flight
law the :class:`~mocapnav.sim.model.multicopter.MulticopterDynamics` flies now (a
:class:`Law`), the point it holds and the target it tracks. The dynamics never read a
commander's states; a commander never integrates anything.

World frame ENU (x east, y north, z up), metres, radians, seconds; the ground is ``z = 0``.

A stricter firmware rule lands in one commander as a small addition with its source beside
it: a boot or calibration phase is one more member of the commander's state enum (flying
``Law.OFF``) left in :meth:`tick`; a settling time or another pre-arm check one more
condition in ``arm``; the dynamics and the MAVLink side stay as they are.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Protocol

_Vec3 = tuple[float, float, float]

SETPOINT_MIN_RATE_HZ = 2.0
"""A stream slower than this is no stream: PX4 wants offboard setpoints faster than 2 Hz."""


class Law(enum.Enum):
    """What the motors and the onboard loops do, whatever the firmware calls its mode."""

    OFF = "off"            # disarmed: motors stopped, resting on the ground
    HOLD = "hold"          # hold the hold point (on the ground: idle, ready)
    TAKEOFF = "takeoff"    # climb to the takeoff altitude above the hold point
    TRACK = "track"        # fly the companion's target (PX4 OFFBOARD, ArduCopter GUIDED)
    LAND = "land"          # descend at the landing speed above the hold point
    FALL = "fall"          # motors stopped in the air (a forced disarm)


class Landed(enum.IntEnum):
    """The landed state, numbered as MAVLink's MAV_LANDED_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Verdict(enum.Enum):
    """How a commander answers a command (the autopilot maps it to a MAV_RESULT)."""

    ACCEPTED = "accepted"
    TEMPORARILY_REJECTED = "temporarily_rejected"   # may succeed later (asked too early)
    DENIED = "denied"                               # not in this state
    FAILED = "failed"                               # tried and failed (ArduPilot's pre-arm)


@dataclass(frozen=True, slots=True)
class CommandReply:
    verdict: Verdict
    reason: str = ""

    @property
    def accepted(self) -> bool:
        return self.verdict is Verdict.ACCEPTED


OK = CommandReply(Verdict.ACCEPTED)


def later(reason: str) -> CommandReply:
    return CommandReply(Verdict.TEMPORARILY_REJECTED, reason)


def denied(reason: str) -> CommandReply:
    return CommandReply(Verdict.DENIED, reason)


def failed(reason: str) -> CommandReply:
    return CommandReply(Verdict.FAILED, reason)


class Severity(enum.IntEnum):
    """How loud a notice is, numbered as MAVLink's MAV_SEVERITY (the autopilot's STATUSTEXT)."""

    CRITICAL = 2
    WARNING = 4
    NOTICE = 5
    INFO = 6


@dataclass(frozen=True, slots=True)
class Target:
    """A companion's target, world ENU: a position (m; None: velocity only), a velocity or
    feed-forward (m/s), a yaw (rad; NaN: none, fly ``yaw_rate_radps``)."""

    p_w_m: _Vec3 | None = None
    v_w_mps: _Vec3 = (0.0, 0.0, 0.0)
    yaw_w_rad: float = math.nan
    yaw_rate_radps: float = 0.0


class Body(Protocol):
    """The pose a commander reads (the dynamics, or any object with these attributes)."""

    x_w_m: float
    y_w_m: float
    z_w_m: float


def on_ground(body: Body) -> bool:
    return body.z_w_m <= 0.0


@dataclass
class Guidance:
    """A commander's answer to the dynamics: the law, the point held (world ENU m: the
    horizontal reference of HOLD, TAKEOFF and LAND, the height of HOLD), the takeoff
    altitude (m) and the target TRACK flies."""

    law: Law = Law.OFF
    hold_p_w_m: _Vec3 = (0.0, 0.0, 0.0)
    takeoff_alt_m: float = 1.0
    target: Target = field(default_factory=Target)

    def hold_here(self, body: Body, law: Law = Law.HOLD) -> None:
        self.hold_p_w_m = (body.x_w_m, body.y_w_m, max(0.0, body.z_w_m))
        self.law = law

    def descend_here(self, body: Body) -> None:
        self.hold_p_w_m = (body.x_w_m, body.y_w_m, 0.0)
        self.law = Law.LAND


class TargetStream:
    """When targets arrived: the last one and the start of the stream without a gap longer
    than 1 / ``SETPOINT_MIN_RATE_HZ``."""

    def __init__(self) -> None:
        self.last_s = -math.inf
        self.since_s = math.inf
        self.received = 0

    def take(self, t_s: float) -> None:
        if t_s - self.last_s > 1.0 / SETPOINT_MIN_RATE_HZ:
            self.since_s = t_s
        self.last_s = t_s
        self.received += 1

    def age_s(self, t_s: float, loss_s: float) -> float:
        """How long targets have streamed without a gap (0 when none for ``loss_s``)."""
        if t_s - self.last_s > loss_s:
            return 0.0
        return max(0.0, t_s - self.since_s)

    def stale(self, t_s: float, loss_s: float) -> bool:
        return t_s - self.last_s > loss_s


class Notices:
    """What the autopilot prints (PX4's mavlink_log, ArduPilot's gcs().send_text): a bounded
    list of (t_s, severity, text) the MAVLink side drains."""

    def __init__(self) -> None:
        self.items: list[tuple[float, Severity, str]] = []

    def add(self, t_s: float, severity: Severity, text: str) -> None:
        self.items.append((t_s, severity, text))
        del self.items[:-64]          # bounded: nobody may be listening


class GroundIdle:
    """The auto-disarm clock: how long the vehicle has rested on the ground armed, and
    whether it had flown since arming (the two firmware delays differ)."""

    def __init__(self) -> None:
        self.since_s = 0.0
        self.flown = False

    def armed(self, t_s: float, body: Body) -> None:
        self.since_s = t_s
        self.flown = not on_ground(body)

    def expired(self, t_s: float, after_landing_s: float, preflight_s: float) -> bool:
        return t_s - self.since_s > (after_landing_s if self.flown else preflight_s)
