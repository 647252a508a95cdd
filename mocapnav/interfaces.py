"""The two interfaces the flight runtime talks to: a mocap source and a drone link.

Implementations: the built-in simulator in memory (``sim.direct``); wire-protocol adapters
(NatNet, VRPN, AR.Drone, MAVLink) implement the same classes.
"""

from __future__ import annotations

import abc
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from mocapnav.aio.mailbox import Mailbox
from mocapnav.core.types import BodyPose, DroneMode, LinkCommand, MocapFrame, VehicleSample


SAMPLES_KEPT = 64
"""Vehicle samples a link keeps for the flight (a third of a second of 200 Hz navdata)."""


@dataclass
class SourceStats:
    """Counters a user can read on the dashboard and in the summary."""

    frames: int = 0
    malformed: int = 0      # undecodable datagrams/messages, counted and dropped
    foreign: int = 0        # from an unexpected peer, ignored


class MocapSource(abc.ABC):
    """Delivers :class:`MocapFrame` values (world Z-up, ``t_s`` = capture time on the daemon's
    clock) into a mailbox until cancelled. Reconnects on its own; never raises on bad input."""

    name: str = "mocap"

    def __init__(self) -> None:
        self.stats = SourceStats()

    @abc.abstractmethod
    async def run(self, out: Mailbox[MocapFrame]) -> None: ...


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """What the link knows about the vehicle (navdata, MAVLink telemetry or the simulator)."""

    mode: DroneMode = DroneMode.UNKNOWN
    battery_pct: float | None = None
    t_s: float = 0.0
    connected: bool = False
    v_b_mps: tuple[float, float, float] | None = None  # the vehicle's own velocity (body FLU)
    t_v_b_s: float | None = None                          # when it was measured (daemon clock)
    ready_to_arm: bool | None = None   # the vehicle may be asked to arm (None: the link can't say)
    refusal: str | None = None         # the vehicle's latest reason for refusing to arm
    failsafe: str | None = None        # what the vehicle did on its own in the air, e.g. "left
    # OFFBOARD for AUTO.LAND" (None: nothing, or the link cannot tell it from a reset)
    p_w_m: tuple[float, float, float] | None = None   # the vehicle's own position estimate at
    # t_v_b_s (its local frame turned to ENU, m: MAVLink's LOCAL_POSITION_NED; None: none)


@dataclass(frozen=True, slots=True)
class LinkEvent:
    """Something a link did or was told, for its event log (``kind``: connected, request,
    state, stream, ack, warning, error; the AR.Drone link reports warnings)."""

    t_s: float
    kind: str
    detail: str = ""


@dataclass
class LinkStats:
    sent: int = 0
    received: int = 0
    malformed: int = 0
    foreign: int = 0      # datagrams from anyone but the vehicle: ignored
    unknown: int = 0      # valid-looking messages of a kind the codec does not know: skipped
    components: int = 0   # messages of the vehicle's other components (its camera, gimbal)


class DroneLink(abc.ABC):
    """Carries the latest :class:`LinkCommand` to the vehicle and reports its status.

    ``run`` owns the link's I/O: it reads commands from the mailbox, resends at the vehicle's
    required rate (a command is a level, not an event) and keeps ``status`` current.

    A link that sends on a fixed cycle of its own (the AR.Drone's REF/PCMD) calls
    :attr:`on_cycle`, when set, right before each cycle reads the mailbox, and says with
    :attr:`cycling` while it does: the flight then computes the command at that instant
    (docs/architecture.md, "When the supervisor steps") instead of for every estimate."""

    name: str = "link"

    def __init__(self) -> None:
        self.stats = LinkStats()
        self.status = VehicleStatus()
        self.sample: VehicleSample | None = None
        """What the vehicle's own sensors said last (None: nothing yet, or a link that does
        not report it)."""
        self.samples: deque[VehicleSample] = deque(maxlen=SAMPLES_KEPT)
        """The samples not yet taken by the flight (oldest first; the flight's
        :class:`~mocapnav.runtime.vehicle_feed.VehicleFeed` drains it into the estimator and
        the log). Bounded: a flight that stops taking them keeps only the newest."""
        self.samples_delivered = 0
        self.on_cycle: Callable[[], None] | None = None
        """Called (no argument, must not raise) right before each of the link's own send
        cycles reads the mailbox, by a link that has such cycles; set by the flight."""

    @property
    def cycling(self) -> bool:
        """Whether the link now sends on its own cycle and calls :attr:`on_cycle` before each
        one (False: a link that sends each command as it comes, as MAVLink's does, or one not
        streaming yet or any more)."""
        return False

    def deliver_sample(self, sample: VehicleSample) -> None:
        """A new sample from the vehicle (the link's receive path calls this)."""
        self.sample = sample
        self.samples.append(sample)
        self.samples_delivered += 1

    @abc.abstractmethod
    async def run(self, commands: Mailbox[LinkCommand]) -> None: ...

    def on_pose(self, pose: BodyPose, t_s: float) -> None:
        """Every fused mocap pose of the drone (world frame, capture time ``t_s`` on the
        daemon's clock). A vehicle that fuses mocap itself (MAVLink) forwards it."""
