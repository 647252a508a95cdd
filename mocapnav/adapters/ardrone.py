"""The AR.Drone 2.0 link over real AT-command and navdata datagrams.

The protocol is :class:`~mocapnav.codecs.ardrone.session.ArdroneSession` (sans-I/O: the
start-up with the wake-up, demo mode and the acknowledged settings, the navdata watchdog and
reconnect, the fixed-rate REF/PCMD cycle; its states and transitions in
:mod:`mocapnav.codecs.ardrone.startup`). This module only owns the two UDP channels and the
clock: navdata datagrams from the drone's navdata port go to ``session.feed``, a new command in
the mailbox to ``session.request``, and the output task wakes ``session.handle_timer`` at
``session.next_deadline_s()``; what the session queues goes out on the AT channel (to port
5556) or, for the wake-up, on the navdata channel (to port 5554, so navdata comes back to it).
The session builds every cycle from the newest command: the mailbox's value is handed to it
before each call that may send one, as a level is read at the moment it is sent. While
STREAMING, a scheduled cycle first calls ``on_cycle`` (the flight's control step, which puts
the command computed at that instant in the mailbox): ``cycling`` says so.

``status`` follows the session's :class:`StatusChanged` events; its :class:`NoNavdata`
warning is logged and kept in ``events`` as a :class:`LinkEvent` of kind ``warning``; a
:class:`SessionFailed` (a setting never acknowledged) ends :meth:`ArdroneLink.run` with its
:class:`LinkError`. Datagrams from anyone but the drone's navdata port, and anything written
to our AT port, are counted in ``stats.foreign`` and ignored.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
from dataclasses import dataclass

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, NetError, Network
from mocapnav.aio.tasks import first_leaf
from mocapnav.codecs.ardrone import AT_PORT, NAVDATA_PORT, vehicle_sample_of
from mocapnav.codecs.ardrone.session import (  # noqa: F401 - re-exported: the link's contract
    COMMAND_RATE_HZ,
    CONFIG_IDS,
    CONFIG_TRIES,
    NAVDATA_TIMEOUT_S,
    NO_NAVDATA_WARN_S,
    STARTUP_RESEND_S,
    WAKEUP_RESEND_S,
    ArdroneSession,
    NoNavdata,
    Port,
    SessionEvent,
    SessionFailed,
    SessionState,
    SessionStats,
    StateChanged,
    StatusChanged,
    control_limits,
    mode_from_navdata,
)
from mocapnav.core.tilt import TiltParams
from mocapnav.core.types import LinkCommand
from mocapnav.errors import LinkError
from mocapnav.interfaces import DroneLink, LinkEvent, LinkStats, VehicleStatus

_log = logging.getLogger(__name__)

LinkPhase = SessionState
"""Where the link is in the navdata start-up (the session's state)."""
# read every frame (cycling) and every wake of the output loop: an Enum member read through its
# class costs about 100 ns on Python 3.11, a module's name about 5
_STREAMING = SessionState.STREAMING


@dataclass
class ArdroneLinkStats(SessionStats, LinkStats):
    """The session's counters (it counts into this object) plus, in ``foreign``, datagrams
    from anyone but the drone's navdata port (and any written to our AT port)."""


def _default_bind_host(host: str) -> str:
    try:
        loopback = ipaddress.ip_address(host).is_loopback
    except ValueError:
        loopback = False
    return LOOPBACK if loopback else "0.0.0.0"


class ArdroneLink(DroneLink):
    """Flies an AR.Drone 2.0 (or the simulator's :class:`ArdroneEndpoint`) over UDP.

    ``host`` must be the drone's IP address as it appears as the sender of its navdata
    (datagrams from any other address are counted in ``stats.foreign`` and ignored). The local
    channels bind ephemeral ports on ``bind_host`` (loopback for a loopback drone, else all
    interfaces). ``tilt``, ``command_rate_hz``, ``send_control_limits``, ``altitude_max_m``,
    ``no_navdata_warn_s`` and ``navdata_options`` (None: demo navdata; a mask: full navdata)
    go to :class:`ArdroneSession` (see its module). Warnings are
    logged and kept in :attr:`events`.
    """

    name = "ardrone"

    def __init__(self, net: Network, clock: Clock, host: str = LOOPBACK,
                 tilt: TiltParams | None = None, *, at_port: int = AT_PORT,
                 navdata_port: int = NAVDATA_PORT, bind_host: str | None = None,
                 command_rate_hz: float = COMMAND_RATE_HZ, send_control_limits: bool = True,
                 no_navdata_warn_s: float = NO_NAVDATA_WARN_S,
                 altitude_max_m: float | None = None,
                 navdata_options: int | None = None) -> None:
        super().__init__()
        self.stats: ArdroneLinkStats = ArdroneLinkStats()
        self.session = ArdroneSession(
            host, tilt, navdata_port=navdata_port, command_rate_hz=command_rate_hz,
            send_control_limits=send_control_limits, no_navdata_warn_s=no_navdata_warn_s,
            altitude_max_m=altitude_max_m, stats=self.stats, navdata_options=navdata_options)
        self.net = net
        self.clock = clock
        self.tilt = self.session.tilt
        self.at_addr: Addr = (host, at_port)
        self.navdata_addr: Addr = (host, navdata_port)
        self.bind_host = bind_host if bind_host is not None else _default_bind_host(host)
        self.period_s = self.session.period_s
        self.no_navdata_warn_s = no_navdata_warn_s
        self.settings = self.session.settings
        self.events: list[LinkEvent] = []
        self._at: DatagramChannel | None = None
        self._nav: DatagramChannel | None = None
        self._commands: Mailbox[LinkCommand] | None = None
        self._streaming = asyncio.Event()

    @property
    def phase(self) -> LinkPhase:
        return self.session.state

    def next_send_s(self, now_s: float) -> float:
        """When a command put in the mailbox at ``now_s`` leaves: the session's next cycle
        while streaming (the command waits for it), else ``now_s``."""
        if self.session.state is not _STREAMING:
            return now_s
        return max(now_s, self.session.next_deadline_s())

    @property
    def cycling(self) -> bool:
        """STREAMING: every REF/PCMD cycle calls :attr:`on_cycle` first."""
        return self.session.state is _STREAMING

    def accepts_sender(self, sender: Addr) -> bool:
        """Whether a datagram from ``sender`` is read as the drone's: its navdata port only
        (the flight log records only these; the rest is counted foreign)."""
        return sender == self.navdata_addr

    # -- the task ---------------------------------------------------------------------------
    async def run(self, commands: Mailbox[LinkCommand]) -> None:
        try:
            at = await self.net.datagram((self.bind_host, 0))
        except NetError as e:
            raise LinkError(f"AR.Drone link: AT channel: {e}") from e
        try:
            nav = await self.net.datagram((self.bind_host, 0))
        except NetError as e:
            at.close()
            raise LinkError(f"AR.Drone link: navdata channel: {e}") from e
        self._at, self._nav = at, nav
        self._commands = commands
        try:
            self._absorb(self.session.start(self.clock.now_s()))
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._navdata_loop(nav), name="ardrone-navdata")
                tg.create_task(self._foreign_loop(at), name="ardrone-at-rx")
                tg.create_task(self._output_loop(commands), name="ardrone-at")
        except ExceptionGroup as group:
            # a LinkError of a child task is the link's own failure: raise it as itself
            error = first_leaf(group, LinkError)
            if error is None:
                raise
            raise error from None
        finally:
            at.close()
            nav.close()

    async def _output_loop(self, commands: Mailbox[LinkCommand]) -> None:
        session = self.session
        seen = commands.version
        while True:
            timeout_s = max(0.0, session.next_deadline_s() - self.clock.now_s())
            if session.state is _STREAMING:
                # woken early only by a command the session would send at once (a change of
                # the REF level): any other goes out with the next cycle, as request() would
                # have it, without a loop iteration per control step
                if await commands.wait_newer(seen, timeout_s, session.changes_level):
                    seen = commands.version
                    self._absorb(session.request(commands.value, self.clock.now_s()))
            else:
                # commands are only kept until streaming starts; wake at once when it does
                self._streaming.clear()
                try:
                    async with asyncio.timeout(timeout_s):
                        await self._streaming.wait()
                except TimeoutError:
                    pass
                seen = commands.version   # the first cycle already carried the newest one
            now_s = self.clock.now_s()
            if self.on_cycle is not None and session.cycle_due(now_s):
                self.on_cycle()           # the command this cycle carries, computed now
                seen = commands.version
            session.set_command(commands.value)
            self._absorb(session.handle_timer(now_s))

    async def _navdata_loop(self, nav: DatagramChannel) -> None:
        while True:
            data, sender = await nav.recv()
            if sender != self.navdata_addr:
                self.stats.foreign += 1
                continue
            assert self._commands is not None
            self.session.set_command(self._commands.value)   # a first cycle may go out
            self._absorb(self.session.feed(data, self.clock.now_s()))

    async def _foreign_loop(self, at: DatagramChannel) -> None:
        while True:
            await at.recv()   # the drone never writes to our AT port
            self.stats.foreign += 1

    # -- after every session call -----------------------------------------------------------
    def _absorb(self, events: list[SessionEvent]) -> None:
        """Send what the session queued, then act on what it reported."""
        at, nav = self._at, self._nav
        assert at is not None and nav is not None
        for port, datagram in self.session.datagrams_to_send():
            if port is Port.AT:
                at.send(datagram, self.at_addr)
            else:
                nav.send(datagram, self.navdata_addr)
        for ev in events:
            if isinstance(ev, StatusChanged):
                # the AR.Drone has no pre-arm checks: ready once its navdata comes
                self.status = VehicleStatus(ev.mode, ev.battery_pct, ev.t_s, ev.connected,
                                            ev.v_b_mps, ev.t_v_b_s, ev.connected)
                packet = self.stats.last_navdata
                if ev.connected and packet is not None:
                    self.deliver_sample(vehicle_sample_of(packet, ev.t_s))
            elif isinstance(ev, StateChanged):
                if ev.new is LinkPhase.STREAMING:
                    self._streaming.set()
            elif isinstance(ev, NoNavdata):
                _log.warning("AR.Drone link: %s", ev.message)
                self.events.append(LinkEvent(ev.t_s, "warning", ev.message))
            elif isinstance(ev, SessionFailed):
                raise ev.error
