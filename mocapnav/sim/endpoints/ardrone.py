"""The simulated AR.Drone's network side: AT commands in on one port, navdata out of another.

It plays the drone's firmware around the vehicle model, with the same codec the link uses
(protocols.md section 3):

- AT (port 5556): each datagram is decoded as the drone would (a stale sequence number is
  dropped, seq 1 resets the counter; a malformed datagram is counted and dropped whole).
  REF levels and PCMD go to the vehicle; CONFIG sets the command-ACK bit until ``CTRL 5``;
  COMWDG clears the com-watchdog bit, which is set after ``COM_WATCHDOG_S`` without commands.
- Emergency: REF bit 8 is a toggle, as on the real drone. A rising edge stops the motors of a
  drone that is not landed, or clears an emergency; while in emergency every other REF level
  is ignored, so a crashed drone stays down until it is toggled out.
- Navdata (port 5554): any datagram there (the wake-up) makes the drone stream to its sender:
  bootstrap packets until ``general:navdata_demo`` is TRUE, then demo packets at
  ``DEMO_RATE_HZ`` from the vehicle's true state. The stream stops after
  ``CLIENT_TIMEOUT_S`` without a datagram from the client's host on either port.

Not modelled: full navdata (navdata_demo FALSE means bootstrap packets here), multi-config
sessions (CONFIG_IDS), FTRIM/CALIB (accepted and counted as ignored).
"""

from __future__ import annotations

import asyncio
import enum
from dataclasses import dataclass, field

from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, Network
from mocapnav.codecs.ardrone import (
    AT_PORT,
    CTRL_MODE_ACK,
    NAVDATA_DEMO_KEY,
    NAVDATA_PORT,
    ArdroneError,
    AtCommand,
    AtComwdg,
    AtConfig,
    AtCtrl,
    AtDecoder,
    AtPcmd,
    AtPcmdMag,
    AtRef,
    DroneStateBit,
    NavdataDemo,
    NavdataPacket,
    control_state_of_mode,
    encode_navdata,
)
from mocapnav.core.types import DroneMode
from mocapnav.sim.model.ardrone import ArdroneVehicle
from mocapnav.sim.peer import SimPeer

DEMO_RATE_HZ = 15.0
"""The real drone sends demo navdata at ~15 Hz (full navdata at ~200 Hz, not modelled)."""

BOOTSTRAP_RATE_HZ = 15.0
"""Bootstrap packets only carry the state word; the demo rate is plenty for a start-up."""

COM_WATCHDOG_S = 0.05
"""The drone sets its com-watchdog bit after ~50 ms without a command (protocols.md)."""

COM_LOST_S = 2.0
"""After 2 s without a command the drone considers the link lost (the vehicle model then
hovers on its own: ``VehicleParams.link_timeout_s``)."""

CLIENT_TIMEOUT_S = 2.0
"""The drone stops streaming navdata to a client it has not heard from for this long."""

BATTERY_LOW_PCT = 20.0
"""Below this the drone raises the battery-low state bit."""

class NavdataStream(enum.Enum):
    """What the drone is sending on its navdata port."""

    SILENT = "silent"          # no client (never woken, or timed out)
    BOOTSTRAP = "bootstrap"    # header-only packets, state bit 11
    DEMO = "demo"              # demo option, state bit 10


@dataclass
class EndpointStats:
    at_datagrams: int = 0
    commands: int = 0
    malformed: int = 0          # undecodable AT datagrams, dropped whole
    ignored: int = 0            # well-formed commands the simulated drone does not act on
    navdata_sent: int = 0
    wakeups: int = 0
    client_timeouts: int = 0
    emergency_toggles: int = 0
    config: dict[str, str] = field(default_factory=dict)


class ArdroneEndpoint:
    """Binds the drone's AT and navdata ports on ``net`` and serves one :class:`SimPeer`.

    Ports may be 0 (ephemeral): :meth:`bind` first, then read :attr:`at_addr` and
    :attr:`navdata_addr`. :meth:`run` binds if needed and serves until cancelled.
    """

    def __init__(self, peer: SimPeer, net: Network, host: str = LOOPBACK,
                 at_port: int = AT_PORT, navdata_port: int = NAVDATA_PORT) -> None:
        self.peer = peer
        self.net = net
        self.host = host
        self.at_port = at_port
        self.navdata_port = navdata_port
        self.stats = EndpointStats()
        self.decoder = AtDecoder()
        self.stream = NavdataStream.SILENT
        self.navdata_demo = False
        self.ack_pending = False
        self.watchdog = False
        self.emergency = False
        self._at: DatagramChannel | None = None
        self._nav: DatagramChannel | None = None
        self._client: Addr | None = None
        self._client_seen_s = 0.0
        self._last_command_s: float | None = None
        self._ref_bit8 = False
        self._sequence = 0
        self._woken = asyncio.Event()

    @property
    def at_addr(self) -> Addr:
        assert self._at is not None, "bind() first"
        return self._at.local_addr

    @property
    def navdata_addr(self) -> Addr:
        assert self._nav is not None, "bind() first"
        return self._nav.local_addr

    @property
    def client(self) -> Addr | None:
        """Where navdata goes (the sender of the last wake-up), None while silent."""
        return self._client

    async def bind(self) -> None:
        if self._at is None:
            self._at = await self.net.datagram((self.host, self.at_port))
        if self._nav is None:
            self._nav = await self.net.datagram((self.host, self.navdata_port))

    async def run(self) -> None:
        await self.bind()
        assert self._at is not None and self._nav is not None
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._at_loop(self._at), name="drone-at")
                tg.create_task(self._wakeup_loop(self._nav), name="drone-navdata-rx")
                tg.create_task(self._stream_loop(self._nav), name="drone-navdata")
        finally:
            self._at.close()
            self._nav.close()

    # -- AT ---------------------------------------------------------------------------------
    async def _at_loop(self, at: DatagramChannel) -> None:
        while True:
            data, sender = await at.recv()
            now = self.peer.clock.now_s()
            self._heard(sender, now)
            self.stats.at_datagrams += 1
            try:
                commands = self.decoder.feed(data)
            except ArdroneError:
                self.stats.malformed += 1
                continue
            if commands:
                self._last_command_s = now
            for command in commands:
                self.stats.commands += 1
                self._handle(command)

    def _handle(self, command: AtCommand) -> None:
        match command:
            case AtRef():
                self._on_ref(command)
            case AtPcmd() | AtPcmdMag():
                self.peer.receive_pcmd(command.command)
            case AtConfig(key=key, value=value):
                self.stats.config[key] = value
                if key == NAVDATA_DEMO_KEY:
                    self.navdata_demo = value.upper() == "TRUE"
                self.ack_pending = True
            case AtCtrl(mode=mode) if mode == CTRL_MODE_ACK:
                self.ack_pending = False
            case AtComwdg():
                self.watchdog = False
            case _:
                self.stats.ignored += 1

    def _on_ref(self, ref: AtRef) -> None:
        rising = ref.emergency and not self._ref_bit8
        self._ref_bit8 = ref.emergency
        self.peer.catch_up()
        vehicle = self.peer.sim.vehicle
        if rising:
            if self.emergency or vehicle.mode is DroneMode.EMERGENCY:
                self.emergency = False
                self.stats.emergency_toggles += 1
                self.peer.receive_ref(False, False)   # a crashed drone on the ground resets
                return
            if vehicle.mode is not DroneMode.LANDED:
                self.emergency = True
                self.stats.emergency_toggles += 1
                self.peer.receive_ref(ref.fly, True)
                return
        if self.emergency:
            return   # motors stay off until the next toggle, whatever the level says
        self.peer.receive_ref(ref.fly, False)

    # -- navdata ----------------------------------------------------------------------------
    def _heard(self, sender: Addr, now: float) -> None:
        if self._client is not None and sender[0] == self._client[0]:
            self._client_seen_s = now

    async def _wakeup_loop(self, nav: DatagramChannel) -> None:
        while True:
            _, sender = await nav.recv()   # any datagram here wakes the drone, as it does
            now = self.peer.clock.now_s()
            self.stats.wakeups += 1
            if sender != self._client:
                self._client = sender
                self._sequence = 0   # a new stream counts from the start
            self._client_seen_s = now
            self._woken.set()

    async def _stream_loop(self, nav: DatagramChannel) -> None:
        clock = self.peer.clock
        next_s = clock.now_s()
        while True:
            client = self._client
            now = clock.now_s()
            if client is not None and now - self._client_seen_s > CLIENT_TIMEOUT_S:
                self._client = client = None
                self.stats.client_timeouts += 1
            if client is None:
                self.stream = NavdataStream.SILENT
                self._woken.clear()
                await self._woken.wait()
                next_s = clock.now_s()
                continue
            nav.send(self._packet(now), client)
            self.stats.navdata_sent += 1
            rate_hz = DEMO_RATE_HZ if self.navdata_demo else BOOTSTRAP_RATE_HZ
            next_s = max(next_s + 1.0 / rate_hz, now)   # a late tick is not bunched up
            await clock.sleep_until(next_s)

    def _packet(self, now: float) -> bytes:
        self.peer.catch_up()
        vehicle = self.peer.sim.vehicle
        if self._last_command_s is not None and now - self._last_command_s > COM_WATCHDOG_S:
            self.watchdog = True
        self._sequence += 1
        demo = self._demo(vehicle) if self.navdata_demo else None
        self.stream = NavdataStream.DEMO if demo is not None else NavdataStream.BOOTSTRAP
        return encode_navdata(NavdataPacket(self._state_word(vehicle, now), self._sequence, 0,
                                            demo))

    def _state_word(self, vehicle: ArdroneVehicle, now: float) -> int:
        bits = DroneStateBit(0)
        if vehicle.mode.airborne:
            bits |= DroneStateBit.FLYING
        if self.emergency or vehicle.mode is DroneMode.EMERGENCY:
            bits |= DroneStateBit.EMERGENCY
        if vehicle.battery_pct < BATTERY_LOW_PCT:
            bits |= DroneStateBit.BATTERY_LOW
        if self.ack_pending:
            bits |= DroneStateBit.COMMAND_ACK
        bits |= DroneStateBit.NAVDATA_DEMO if self.navdata_demo else DroneStateBit.NAVDATA_BOOTSTRAP
        if self.watchdog:
            bits |= DroneStateBit.COM_WATCHDOG
        if self._last_command_s is not None and now - self._last_command_s > COM_LOST_S:
            bits |= DroneStateBit.COM_LOST
        return int(bits)

    def _demo(self, vehicle: ArdroneVehicle) -> NavdataDemo:
        """The demo option from the true state, in the drone's conventions: theta + nose up,
        phi + right wing down, psi + clockwise, velocities front-right-down. The velocities are
        what the drone's optical flow measures (biased, noisy), not the truth."""
        v_fwd, v_left, _ = vehicle.measured_velocity_b()
        return NavdataDemo(
            ctrl_state=control_state_of_mode(vehicle.mode),
            ctrl_minor=0,
            battery_pct=round(min(100.0, max(0.0, vehicle.battery_pct))),
            theta_rad=-vehicle.pitch_fwd_rad,
            phi_rad=-vehicle.roll_left_rad,
            psi_rad=-vehicle.yaw_w_rad,
            altitude_m=vehicle.z_w_m,
            v_b_frd_mps=(v_fwd, -v_left, -vehicle.vz_w_mps),
            frame_count=self._sequence,
        )
