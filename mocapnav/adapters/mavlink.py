"""The MAVLink link: fly a PX4 or ArduPilot multicopter (or the simulator's
:class:`~mocapnav.sim.servers.mavlink.MavlinkVehicleEndpoint`).

Transports (``transport``), as pymavlink names them:

- ``udpout``: we send to ``remote`` from an ephemeral port (the vehicle replies there; PX4
  SITL's offboard port 14580, a MAVLink router's forward);
- ``udpin``: we bind ``local`` and talk to whoever sends first (PX4 SITL streams to 14540
  unprompted; a router configured to send to us); later senders are foreign;
- ``tcp``: we connect to ``remote`` (ArduPilot SITL's 5760, a router's TCP server);
- ``serial``: ``device`` at ``baud`` (a companion computer wired to the flight controller).

Over UDP a frame never spans datagrams; over TCP and serial the session's parser keeps its
state between reads (:class:`~mocapnav.codecs.mavlink.wire.StreamParser`).

The protocol is :class:`~mocapnav.codecs.mavlink.session.VehicleSession` (sans-I/O: the
heartbeat, the setpoint stream, the external position and the command sequences, see its
module); this module only owns the channel and the clock: datagrams from ``remote`` go to
``session.feed``, the commands mailbox to ``session.request``, a timer wakes
``session.handle_timer`` at ``session.next_deadline_s()``, and whatever the session queues is sent
to ``remote``. ``status`` is rebuilt from the session after each of those; ``events``/``errors``
keep what it reported (a :class:`LinkError` is logged, kept in ``last_error`` and leaves the link
FAILED; a refused or unanswered command's is a :class:`CommandError` with a typed ``result``).
Datagrams from any address but ``remote`` are counted in ``stats.foreign`` and ignored.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, ByteStream, DatagramChannel, NetError, Network
from mocapnav.aio.serial import open_serial
from mocapnav.codecs.mavlink.wire import StreamParser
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
    CommandError,
    CommandResult,
    PositionMessage,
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
from mocapnav.interfaces import DroneLink, LinkEvent, LinkStats, VehicleStatus

_log = logging.getLogger(__name__)

DEFAULT_REMOTE: Addr = (LOOPBACK, 14580)
"""PX4 SITL's offboard/companion MAVLink port."""

COMMAND_POLL_S = 0.05
"""The command task refreshes the status at least this often without new commands."""

LinkState = SessionState
"""Where the link is in its command sequences (the session's state)."""


@dataclass
class MavlinkLinkStats(SessionStats, LinkStats):
    """The session's counters (it counts into this object) plus, in ``foreign``, datagrams
    from another address than ``remote``."""


Transport = str
TRANSPORTS = ("udpout", "udpin", "tcp", "serial")


class MavlinkLink(DroneLink):
    """Flies a PX4 (``flavour="px4"``) or ArduCopter (``"ardupilot"``) vehicle over
    ``transport`` (see the module doc); ``session_options`` go to :class:`VehicleSession`
    (position message and rate, measurement variances, EKF origin)."""

    name = "mavlink"

    def __init__(self, net: Network, clock: Clock, remote: Addr | None = DEFAULT_REMOTE, *,
                 flavour: str = "px4", takeoff_alt_m: float = 1.0,
                 local: Addr = (LOOPBACK, 0), system_id: int = 255,
                 component_id: int = 191, transport: Transport = "udpout",
                 device: str | None = None, baud: int = 921600,
                 position_message: PositionMessage | str = PositionMessage.VISION_POSITION_ESTIMATE,
                 **session_options: object) -> None:
        super().__init__()
        if transport not in TRANSPORTS:
            raise ValueError(f"transport: expected one of {', '.join(TRANSPORTS)}, "
                             f"got {transport!r}")
        if transport == "serial" and not device:
            raise ValueError("transport serial: a device is needed")
        if transport in ("udpout", "tcp") and remote is None:
            raise ValueError(f"transport {transport}: a remote address is needed")
        self.transport = transport
        self.device = device
        self.baud = baud
        if transport == "serial":
            peer = f"{device} at {baud} baud"
        elif transport == "udpin":
            peer = f"the first sender to {local[0]}:{local[1]}"
        else:
            assert remote is not None
            peer = f"{remote[0]}:{remote[1]}"
        self.stats: MavlinkLinkStats = MavlinkLinkStats()
        self.session = VehicleSession(
            flavour, takeoff_alt_m, system_id=system_id, component_id=component_id,
            peer=peer, stats=self.stats, position_message=position_message,
            parser=(StreamParser(session_options.get("signing_key"))  # type: ignore[arg-type]
                    if transport in ("tcp", "serial") else None),
            **session_options)  # type: ignore[arg-type]
        self.flavour = self.session.flavour
        self.takeoff_alt_m = self.session.takeoff_alt_m
        self.arm_timeout_s = self.session.arm_timeout_s
        """A take-off may wait this long for the vehicle to arm (the flight's take-off timeout
        counts after it)."""
        self.net = net
        self.clock = clock
        self.remote = None if transport == "udpin" else remote
        self.local = local
        self.events: list[LinkEvent] = []
        self.errors: list[LinkError] = []
        self._chan: DatagramChannel | None = None
        self._stream: ByteStream | None = None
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
            if self.transport == "serial":
                assert self.device is not None
                self._stream = await open_serial(self.device, self.baud)
            elif self.transport == "tcp":
                assert self.remote is not None
                self._stream = await self.net.connect(self.remote)
            else:
                self._chan = await self.net.datagram(self.local)
        except NetError as e:
            raise LinkError(f"MAVLink link: {e}") from e
        chan, stream = self._chan, self._stream
        self._absorb(self.session.start(self.clock.now_s()))
        try:
            async with asyncio.TaskGroup() as tg:
                if stream is not None:
                    tg.create_task(self._stream_rx_loop(stream), name="mavlink-rx")
                else:
                    assert chan is not None
                    tg.create_task(self._rx_loop(chan), name="mavlink-rx")
                tg.create_task(self._timer_loop(), name="mavlink-timer")
                tg.create_task(self._command_loop(commands), name="mavlink-commands")
        finally:
            self.session.close()
            self._chan = self._stream = None
            if chan is not None:
                chan.close()
            if stream is not None:
                stream.close()

    async def _rx_loop(self, chan: DatagramChannel) -> None:
        while True:
            data, sender = await chan.recv()
            if self.remote is None:            # udpin: the first sender is the vehicle
                self.remote = sender
                _log.info("MAVLink link: the vehicle is %s:%s", sender[0], sender[1])
            elif sender != self.remote:
                self.stats.foreign += 1
                continue
            self._absorb(self.session.feed(data, self.clock.now_s()))

    async def _stream_rx_loop(self, stream: ByteStream) -> None:
        while True:
            try:
                data = await stream.read()
            except NetError as e:
                raise LinkError(f"MAVLink link: {e}") from e
            if not data:
                raise LinkError(f"MAVLink link: {self.session.peer} closed the connection")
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

    def accepts_sender(self, sender: Addr) -> bool:
        """Whether a datagram from ``sender`` is read as the vehicle's (address and port; with
        udpin the first sender is): the flight log records only these."""
        return self.remote is None or sender == self.remote

    # -- after every session call -----------------------------------------------------------
    def _absorb(self, events: list[SessionEvent]) -> None:
        """Send what the session queued, keep what it reported, refresh the status."""
        chan, stream, remote = self._chan, self._stream, self.remote
        for data in self.session.datagrams_to_send():
            if stream is not None:
                stream.write(data)
            elif chan is not None and remote is not None:
                chan.send(data, remote)     # udpin: nothing goes out before the vehicle spoke
        for ev in events:
            if isinstance(ev, StatusChanged):
                continue
            if isinstance(ev, SessionFailed):
                self.errors.append(ev.error)
                _log.warning("MAVLink link: %s", ev.error)
            elif isinstance(ev, SessionWarning):
                _log.warning("MAVLink link: %s", ev.message)
            self.events.append(LinkEvent(ev.t_s, ev.kind, ev.detail))
        for sample in self.session.samples.take():
            self.deliver_sample(sample)
        now = self.clock.now_s()
        s = self.session.status(now)
        own = self.session.samples.own     # LOCAL_POSITION_NED: for core/agreement.py
        t_own, p_own, v_own = own if own is not None else (None, None, None)
        self.status = VehicleStatus(s.mode, s.battery_pct, now, s.connected, v_b_mps=v_own,
                                    t_v_b_s=t_own, p_w_m=p_own,
                                    ready_to_arm=s.ready_to_arm, refusal=s.refusal,
                                    failsafe=s.failsafe)
        deadline = self.session.next_deadline_s()
        if deadline is not None and (self._timer_at_s is None or deadline < self._timer_at_s):
            self._wake.set()
