"""The AR.Drone 2.0 link over real AT-command and navdata datagrams.

Every byte goes through :mod:`mocapnav.codecs.ardrone`; this module owns the two UDP channels,
the clock and the start-up state machine (protocols.md section 3)::

    WAKING         01 00 00 00 -> drone:5554, resent until navdata arrives
    CONFIGURING    bootstrap navdata: AT*CONFIG "general:navdata_demo","TRUE" (resent)
    ACKNOWLEDGING  command-ACK bit seen: AT*CTRL=seq,5,0, until demo packets arrive
    STREAMING      demo navdata -> status; AT*REF + AT*PCMD every RESEND_S and at once on a
                   new command

A navdata packet with the com-watchdog bit is answered with AT*COMWDG in any phase. When no
valid navdata arrives for ``NAVDATA_TIMEOUT_S`` the link reports itself disconnected and starts
over from WAKING with the AT sequence back at 1 (which resets the drone's counter). While not
STREAMING no REF/PCMD is sent: a drone without our commands hovers on its own after 2 s, which
is safer than steering it blind.
"""

from __future__ import annotations

import asyncio
import enum
import ipaddress
from dataclasses import dataclass

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, NetError, Network
from mocapnav.codecs.ardrone import (
    AT_PORT,
    CTRL_MODE_ACK,
    NAVDATA_DEMO_KEY,
    NAVDATA_PORT,
    NAVDATA_WAKEUP,
    ArdroneError,
    AtEncoder,
    NavdataPacket,
    NavdataReceiver,
    mode_of_control_state,
    pack_datagrams,
)
from mocapnav.core.tilt import TiltParams, ardrone_inputs
from mocapnav.core.types import DroneMode, LinkCommand
from mocapnav.errors import LinkError
from mocapnav.interfaces import DroneLink, LinkStats, VehicleStatus

RESEND_S = 0.03
"""The drone wants a command at least every ~30 ms; it sets its com watchdog after ~50 ms."""

NAVDATA_TIMEOUT_S = 0.5
"""About 7 demo packets missed at 15 Hz: the drone or the Wi-Fi is gone, so start over."""

WAKEUP_RESEND_S = 0.2
"""The wake-up is one small datagram that may be lost, or sent before the drone listens."""

STARTUP_RESEND_S = 0.2
"""A CONFIG or its CTRL acknowledgement may be lost: ask again after a few navdata periods."""

_EPS_S = 1e-6
"""Timers may fire an ulp early on the virtual clock; a deadline this close counts as due."""

class LinkPhase(enum.Enum):
    """Where the link is in the navdata start-up (see the module docstring)."""

    WAKING = "waking"
    CONFIGURING = "configuring"
    ACKNOWLEDGING = "acknowledging"
    STREAMING = "streaming"


@dataclass
class ArdroneLinkStats(LinkStats):
    """``sent``: datagrams sent (AT and wake-ups); ``received``: navdata packets accepted;
    ``malformed``: undecodable navdata; ``dropped_sequence``: navdata not newer than the last;
    ``foreign``: datagrams from anyone but the drone's navdata port; ``timeouts``: navdata
    timeouts (each one a restart of the start-up)."""

    at_commands: int = 0
    wakeups: int = 0
    dropped_sequence: int = 0
    foreign: int = 0
    timeouts: int = 0
    comwdg: int = 0
    last_navdata: NavdataPacket | None = None


def mode_from_navdata(packet: NavdataPacket) -> DroneMode:
    """The vehicle mode a navdata packet reports: the emergency bit first, then the demo
    option's control state; UNKNOWN without a demo option or for states we do not fly in."""
    if packet.emergency:
        return DroneMode.EMERGENCY
    if packet.demo is None:
        return DroneMode.UNKNOWN
    return mode_of_control_state(packet.demo.ctrl_state)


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
    interfaces). ``tilt`` holds the drone's configured limits and the velocity-loop gains.
    """

    name = "ardrone"

    def __init__(self, net: Network, clock: Clock, host: str = LOOPBACK,
                 tilt: TiltParams | None = None, *, at_port: int = AT_PORT,
                 navdata_port: int = NAVDATA_PORT, bind_host: str | None = None) -> None:
        super().__init__()
        self.stats: ArdroneLinkStats = ArdroneLinkStats()
        self.net = net
        self.clock = clock
        self.tilt = tilt if tilt is not None else TiltParams()
        self.at_addr: Addr = (host, at_port)
        self.navdata_addr: Addr = (host, navdata_port)
        self.bind_host = bind_host if bind_host is not None else _default_bind_host(host)
        self.phase = LinkPhase.WAKING
        self._encoder = AtEncoder()
        self._receiver = NavdataReceiver()
        self._at: DatagramChannel | None = None
        self._nav: DatagramChannel | None = None
        self._commands: Mailbox[LinkCommand] | None = None
        self._streaming = asyncio.Event()
        self._packet: NavdataPacket | None = None   # newest of this connection only
        self._last_rx_s = 0.0
        self._next_retry_s = 0.0
        self._next_cycle_s = 0.0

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
            self._connect(self.clock.now_s())
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._navdata_loop(nav), name="ardrone-navdata")
                tg.create_task(self._foreign_loop(at), name="ardrone-at-rx")
                tg.create_task(self._output_loop(commands), name="ardrone-at")
        finally:
            at.close()
            nav.close()

    async def _output_loop(self, commands: Mailbox[LinkCommand]) -> None:
        seen = commands.version
        while True:
            timeout_s = max(0.0, self._next_deadline_s() - self.clock.now_s())
            if self.phase is LinkPhase.STREAMING:
                if await commands.wait_newer(seen, timeout_s):
                    seen = commands.version
                    if self.phase is LinkPhase.STREAMING:
                        self._send_cycle(self.clock.now_s())
            else:
                # commands are only kept until streaming starts; wake at once when it does
                self._streaming.clear()
                try:
                    async with asyncio.timeout(timeout_s):
                        await self._streaming.wait()
                except TimeoutError:
                    pass
                seen = commands.version   # the first cycle already carried the newest one
            self._on_timer(self.clock.now_s())

    async def _navdata_loop(self, nav: DatagramChannel) -> None:
        while True:
            data, sender = await nav.recv()
            if sender != self.navdata_addr:
                self.stats.foreign += 1
                continue
            try:
                packet = self._receiver.receive(data)
            except ArdroneError:
                self.stats.malformed += 1
                continue
            if packet is None:
                self.stats.dropped_sequence += 1
                continue
            self._on_navdata(packet, self.clock.now_s())

    async def _foreign_loop(self, at: DatagramChannel) -> None:
        while True:
            await at.recv()   # the drone never writes to our AT port
            self.stats.foreign += 1

    # -- timers -----------------------------------------------------------------------------
    def _next_deadline_s(self) -> float:
        if self.phase is LinkPhase.WAKING:
            return self._next_retry_s
        lost = self._last_rx_s + NAVDATA_TIMEOUT_S
        if self.phase is LinkPhase.STREAMING:
            return min(lost, self._next_cycle_s)
        return min(lost, self._next_retry_s)

    def _on_timer(self, now: float) -> None:
        lost_s = self._last_rx_s + NAVDATA_TIMEOUT_S
        if self.phase is not LinkPhase.WAKING and now >= lost_s - _EPS_S:
            self._lost(now)
        elif self.phase is LinkPhase.STREAMING:
            if now >= self._next_cycle_s - _EPS_S:
                self._send_cycle(now)
        elif now >= self._next_retry_s - _EPS_S:
            self._retry(now)

    def _connect(self, now: float) -> None:
        self._encoder.reset()
        self._receiver.reset()
        self._packet = None
        self.phase = LinkPhase.WAKING
        self._send_wakeup(now)

    def _lost(self, now: float) -> None:
        self.stats.timeouts += 1
        self.status = VehicleStatus(DroneMode.UNKNOWN, None, now, False)
        self._connect(now)

    def _retry(self, now: float) -> None:
        enc = self._encoder
        if self.phase is LinkPhase.WAKING:
            self._send_wakeup(now)
            return
        if self.phase is LinkPhase.ACKNOWLEDGING and self._packet is not None \
                and self._packet.command_ack:
            self._send_at([enc.ctrl(CTRL_MODE_ACK)])
        else:
            # the ACK never came (CONFIG lost), or it cleared without demo packets: configure
            self.phase = LinkPhase.CONFIGURING
            self._send_at([enc.config(NAVDATA_DEMO_KEY, "TRUE")])
        self._next_retry_s = now + STARTUP_RESEND_S

    # -- navdata ----------------------------------------------------------------------------
    def _on_navdata(self, packet: NavdataPacket, now: float) -> None:
        self.stats.received += 1
        self.stats.last_navdata = packet
        self._packet = packet
        self._last_rx_s = now
        commands: list[bytes] = []
        if packet.com_watchdog:
            self.stats.comwdg += 1
            commands.append(self._encoder.comwdg())
        was_streaming = self.phase is LinkPhase.STREAMING
        commands += self._startup_step(packet, now)
        if self.phase is LinkPhase.STREAMING:
            demo = packet.demo
            v_b = None
            if demo is not None:   # navdata is front-right-down; the daemon's body is FLU
                vf, vr, vd = demo.v_b_frd_mps
                v_b = (vf, -vr, -vd)
            self.status = VehicleStatus(mode_from_navdata(packet),
                                        float(demo.battery_pct) if demo else None,
                                        now, True, v_b, now if v_b else None)
            if not was_streaming:
                self._streaming.set()
                self._send_cycle(now, commands)
                return
        elif was_streaming:
            self.status = VehicleStatus(DroneMode.UNKNOWN, None, now, False)
        if commands:
            self._send_at(commands)

    def _startup_step(self, packet: NavdataPacket, now: float) -> list[bytes]:
        """Advance the start-up on one packet; the AT commands it calls for, in order."""
        enc = self._encoder
        demo_ready = packet.demo is not None and not packet.bootstrap
        phase = self.phase
        if phase is LinkPhase.STREAMING:
            if demo_ready:
                return []
            phase = LinkPhase.WAKING   # back in bootstrap (the drone rebooted): configure again
        if packet.command_ack and phase in (LinkPhase.WAKING, LinkPhase.CONFIGURING):
            self.phase = LinkPhase.ACKNOWLEDGING
            self._next_retry_s = now + STARTUP_RESEND_S
            return [enc.ctrl(CTRL_MODE_ACK)]
        if phase is LinkPhase.CONFIGURING:
            return []   # waiting for the ACK bit; _retry resends the CONFIG
        if demo_ready and not packet.command_ack:
            self.phase = LinkPhase.STREAMING
            return []
        if phase is LinkPhase.WAKING and not demo_ready:
            self.phase = LinkPhase.CONFIGURING
            self._next_retry_s = now + STARTUP_RESEND_S
            return [enc.config(NAVDATA_DEMO_KEY, "TRUE")]
        return []   # ACKNOWLEDGING, still in bootstrap: _retry resends the CTRL

    # -- AT commands ------------------------------------------------------------------------
    def _levels(self) -> list[bytes]:
        """REF and PCMD for the current command: both are levels, resent every cycle."""
        enc = self._encoder
        cmd = self._commands.value if self._commands is not None else None
        inputs = ardrone_inputs(cmd, self.tilt)   # the loop clamps and zeroes NaN
        if inputs.emergency:
            # bit 8 toggles the drone's emergency state: hold it only until navdata shows it
            in_emergency = self._packet is not None and self._packet.emergency
            ref = enc.ref(fly=False, emergency=not in_emergency)
        else:
            ref = enc.ref(fly=inputs.fly)
        return [ref, enc.pcmd(inputs.tilt)]

    def _send_cycle(self, now: float, prefix: list[bytes] | None = None) -> None:
        self._send_at((prefix or []) + self._levels())
        self._next_cycle_s = now + RESEND_S

    def _send_at(self, commands: list[bytes]) -> None:
        at = self._at
        assert at is not None
        for datagram in pack_datagrams(commands):
            at.send(datagram, self.at_addr)
            self.stats.sent += 1
        self.stats.at_commands += len(commands)

    def _send_wakeup(self, now: float) -> None:
        nav = self._nav
        assert nav is not None
        nav.send(NAVDATA_WAKEUP, self.navdata_addr)
        self.stats.sent += 1
        self.stats.wakeups += 1
        self._next_retry_s = now + WAKEUP_RESEND_S
