"""The MAVLink link: fly a PX4 or ArduPilot multicopter (or the simulator's
:class:`~mocapnav.sim.endpoints.mavlink.MavlinkVehicleEndpoint`) over UDP.

The protocol is :class:`~mocapnav.codecs.mavlink.session.VehicleSession` (sans-I/O: the
heartbeat, the setpoint stream, ATT_POS_MOCAP and the command sequences, see its module); this
module only owns the channel and the clock: datagrams from ``remote`` go to ``session.feed``,
the commands mailbox to ``session.request``, a timer wakes ``session.handle_timer`` at
``session.next_deadline_s()``, and whatever the session queues is sent to ``remote``.
``status`` is rebuilt from the session after each of those; ``events``/``errors`` keep what it
reported (a :class:`LinkError` is logged, kept in ``last_error`` and leaves the link FAILED).
Datagrams from any address but ``remote`` are counted in ``stats.foreign`` and ignored.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, NetError, Network
from mocapnav.codecs.mavlink.session import (  # noqa: F401 - re-exported: the link's contract
    ACK_RETRIES,
    ACK_TIMEOUT_S,
    CLIMB_DONE_M,
    CLIMB_GAIN_PER_S,
    CLIMB_MARGIN_S,
    CLIMB_MIN_SPEED_MPS,
    CLIMB_SPEED_MPS,
    CONNECT_TIMEOUT_S,
    CONNECTED_TIMEOUT_S,
    GROUND_ALT_M,
    HEARTBEAT_PERIOD_S,
    IN_PROGRESS_TIMEOUT_S,
    LAND_FALLBACK_SPEED_MPS,
    LANDING_TIMEOUT_S,
    OFFBOARD_LEAD_S,
    REJECT_RETRIES,
    REJECT_RETRY_S,
    SETPOINT_PERIOD_S,
    SessionEvent,
    SessionFailed,
    SessionState,
    SessionStats,
    SessionWarning,
    StatusChanged,
    VehicleSession,
)
from mocapnav.core.types import BodyPose, LinkCommand
from mocapnav.errors import LinkError
from mocapnav.interfaces import DroneLink, LinkStats, VehicleStatus

_log = logging.getLogger(__name__)

DEFAULT_REMOTE: Addr = (LOOPBACK, 14580)
"""PX4 SITL's offboard/companion MAVLink port."""

COMMAND_POLL_S = 0.05
"""The command task refreshes the status at least this often without new commands."""

LinkState = SessionState
"""Where the link is in its command sequences (the session's state)."""


@dataclass(frozen=True, slots=True)
class LinkEvent:
    """Something the link did or was told (``kind``: connected, request, state, stream, ack,
    warning, error)."""

    t_s: float
    kind: str
    detail: str = ""


@dataclass
class MavlinkLinkStats(SessionStats, LinkStats):
    """The session's counters (it counts into this object) plus, in ``foreign``, datagrams
    from another address than ``remote``."""


class MavlinkLink(DroneLink):
    """Flies a PX4 (``flavour="px4"``) or ArduCopter (``"ardupilot"``) vehicle at ``remote``."""

    name = "mavlink"

    def __init__(self, net: Network, clock: Clock, remote: Addr = DEFAULT_REMOTE, *,
                 flavour: str = "px4", takeoff_alt_m: float = 1.0,
                 local: Addr = (LOOPBACK, 0), system_id: int = 255,
                 component_id: int = 191) -> None:
        super().__init__()
        self.stats: MavlinkLinkStats = MavlinkLinkStats()
        self.session = VehicleSession(flavour, takeoff_alt_m, system_id=system_id,
                                      component_id=component_id,
                                      peer=f"{remote[0]}:{remote[1]}", stats=self.stats)
        self.flavour = self.session.flavour
        self.takeoff_alt_m = self.session.takeoff_alt_m
        self.net = net
        self.clock = clock
        self.remote = remote
        self.local = local
        self.events: list[LinkEvent] = []
        self.errors: list[LinkError] = []
        self._chan: DatagramChannel | None = None
        self._wake = asyncio.Event()          # the session's next deadline may have moved
        self._timer_at_s: float | None = None  # what the timer task sleeps until

    @property
    def state(self) -> LinkState:
        return self.session.state

    @property
    def local_addr(self) -> Addr | None:
        """The link's own UDP address while it runs (what the vehicle replies to)."""
        return self._chan.local_addr if self._chan is not None else None

    @property
    def last_error(self) -> LinkError | None:
        return self.errors[-1] if self.errors else None

    # -- the task ---------------------------------------------------------------------------
    async def run(self, commands: Mailbox[LinkCommand]) -> None:
        try:
            self._chan = await self.net.datagram(self.local)
        except NetError as e:
            raise LinkError(f"MAVLink link: {e}") from e
        chan = self._chan
        self._absorb(self.session.start(self.clock.now_s()))
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._rx_loop(chan), name="mavlink-rx")
                tg.create_task(self._timer_loop(), name="mavlink-timer")
                tg.create_task(self._command_loop(commands), name="mavlink-commands")
        finally:
            self.session.close()
            self._chan = None
            chan.close()

    async def _rx_loop(self, chan: DatagramChannel) -> None:
        while True:
            data, sender = await chan.recv()
            if sender != self.remote:
                self.stats.foreign += 1
                continue
            self._absorb(self.session.feed(data, self.clock.now_s()))

    async def _command_loop(self, commands: Mailbox[LinkCommand]) -> None:
        seen = 0
        while True:
            await commands.wait_newer(seen, COMMAND_POLL_S)
            seen = commands.version
            cmd = commands.value
            now = self.clock.now_s()
            self._absorb(self.session.request(cmd, now) if cmd is not None else [])

    async def _timer_loop(self) -> None:
        while True:
            self._wake.clear()
            self._timer_at_s = deadline = self.session.next_deadline_s()
            delay = None if deadline is None else deadline - self.clock.now_s()
            if delay is None or delay > 0.0:
                try:
                    async with asyncio.timeout(delay):
                        await self._wake.wait()
                    continue          # an earlier deadline: sleep again
                except TimeoutError:
                    pass
            self._timer_at_s = None
            self._absorb(self.session.handle_timer(self.clock.now_s()))

    def on_pose(self, pose: BodyPose, t_s: float) -> None:
        self._absorb(self.session.send_pose(pose, t_s, self.clock.now_s()))

    # -- after every session call -----------------------------------------------------------
    def _absorb(self, events: list[SessionEvent]) -> None:
        """Send what the session queued, keep what it reported, refresh the status."""
        chan = self._chan
        for data in self.session.datagrams_to_send():
            if chan is not None:
                chan.send(data, self.remote)
        for ev in events:
            if isinstance(ev, StatusChanged):
                continue
            if isinstance(ev, SessionFailed):
                self.errors.append(ev.error)
                _log.warning("MAVLink link: %s", ev.error)
            elif isinstance(ev, SessionWarning):
                _log.warning("MAVLink link: %s", ev.message)
            self.events.append(LinkEvent(ev.t_s, ev.kind, ev.detail))
        now = self.clock.now_s()
        s = self.session.status(now)
        self.status = VehicleStatus(s.mode, s.battery_pct, now, s.connected)
        deadline = self.session.next_deadline_s()
        if deadline is not None and (self._timer_at_s is None or deadline < self._timer_at_s):
            self._wake.set()
