"""The simulated AR.Drone's network side: AT commands in on one port, navdata out of another.

It plays the drone's firmware around the vehicle model, with the same codec the link uses
(docs/protocols.md section 3):

- AT (port 5556): each datagram is decoded as the drone would (a stale sequence number is
  dropped, seq 1 resets the counter; a malformed datagram is counted and dropped whole).
  REF levels and PCMD go to the vehicle; CONFIG sets the command-ACK bit until ``CTRL 5``;
  COMWDG clears the com-watchdog bit, which is set after ``COM_WATCHDOG_S`` without commands.
- Configuration, with the SDK's multi-configuration rule (see below): ``general:navdata_demo``
  switches the navdata, and the limits ``control:euler_angle_max`` (rad),
  ``control:control_vz_max`` (mm/s), ``control:control_yaw`` (rad/s) and
  ``control:altitude_max`` (mm) become the vehicle model's limits (:attr:`limits` holds what
  was applied, as sent). Every CONFIG sets the command-ACK bit, applied or not: the bit says the
  drone read it, not that it took the value.
- Multi-configuration: the drone has current ids (session, profile, application), all
  ``"00000000"`` at power-up. ``AT*CONFIG_IDS`` names ids for the next CONFIG only (other
  commands in between do not clear them). A CONFIG of ``custom:session_id``,
  ``custom:profile_id`` or ``custom:application_id`` needs a CONFIG_IDS before it and makes its
  value the current id; a CONFIG of a per-user key (``MULTICONFIG_KEYS``: the three control
  limits above) applies only when the CONFIG_IDS before it names exactly the current ids, and
  is otherwise ignored (``stats.config_ignored``). Any other key (common to all: navdata_demo,
  altitude_max) applies with or without CONFIG_IDS.
- Emergency: REF bit 8 is a toggle, as on the real drone. A rising edge stops the motors of a
  drone that is not landed, or clears an emergency; while in emergency every other REF level
  is ignored, so a crashed drone stays down until it is toggled out.
- Navdata (port 5554): any datagram there (the wake-up) makes the drone stream to its sender:
  bootstrap packets until ``general:navdata_demo`` is TRUE, then demo packets at
  ``DEMO_RATE_HZ`` from the vehicle's true state. The stream stops after
  ``CLIENT_TIMEOUT_S`` without a datagram from the client's host on either port.

Not modelled: full navdata (navdata_demo FALSE means bootstrap packets here), the drone's
stored per-session settings (switching back to an earlier session does not restore its values),
the firmware's range limits on the values, FTRIM/CALIB (accepted and counted as ignored).
"""

from __future__ import annotations

import asyncio
import enum
from dataclasses import dataclass, field

from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, Network
from mocapnav.codecs.ardrone import (
    ALTITUDE_MAX_KEY,
    APPLICATION_ID_KEY,
    AT_PORT,
    CONTROL_VZ_MAX_KEY,
    CONTROL_YAW_KEY,
    CTRL_MODE_ACK,
    DEFAULT_CONFIG_ID,
    EULER_ANGLE_MAX_KEY,
    MULTICONFIG_KEYS,
    NAVDATA_DEMO_KEY,
    NAVDATA_PORT,
    PROFILE_ID_KEY,
    SESSION_ID_KEY,
    ArdroneError,
    AtCommand,
    AtComwdg,
    AtConfig,
    AtConfigIds,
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
"""The drone sets its com-watchdog bit after ~50 ms without a command (docs/protocols.md
section 3)."""

COM_LOST_S = 2.0
"""After 2 s without a command the drone considers the link lost (the vehicle model then
hovers on its own: ``VehicleParams.link_timeout_s``)."""

CLIENT_TIMEOUT_S = 2.0
"""The drone stops streaming navdata to a client it has not heard from for this long."""

BATTERY_LOW_PCT = 20.0
"""Below this the drone raises the battery-low state bit."""

_ID_KEYS = (SESSION_ID_KEY, PROFILE_ID_KEY, APPLICATION_ID_KEY)   # in CONFIG_IDS order

# a limit's key -> (the vehicle model's keyword, the factor from the drone's unit to SI)
_LIMITS: dict[str, tuple[str, float]] = {
    EULER_ANGLE_MAX_KEY: ("tilt_max_rad", 1.0),
    CONTROL_VZ_MAX_KEY: ("vz_max_mps", 1e-3),
    CONTROL_YAW_KEY: ("yaw_rate_max_radps", 1.0),
    ALTITUDE_MAX_KEY: ("altitude_max_m", 1e-3),
}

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
    config: dict[str, str] = field(default_factory=dict)         # applied, newest value per key
    config_ignored: list[str] = field(default_factory=list)      # keys of CONFIGs not applied


class ArdroneEndpoint:
    """Binds the drone's AT and navdata ports on ``net`` and serves one :class:`SimPeer`.

    Ports may be 0 (ephemeral): :meth:`bind` first, then read :attr:`at_addr` and
    :attr:`navdata_addr`. :meth:`run` binds if needed and serves until cancelled.
    ``record`` keeps every accepted AT command with its arrival time on the clock in
    :attr:`received` (for tests: what reached the drone, and when).
    """

    def __init__(self, peer: SimPeer, net: Network, host: str = LOOPBACK,
                 at_port: int = AT_PORT, navdata_port: int = NAVDATA_PORT, *,
                 record: bool = False) -> None:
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
        self.config_ids: tuple[str, str, str] = (DEFAULT_CONFIG_ID,) * 3
        """The current session, profile and application ids."""
        self.limits: dict[str, str] = {}
        """The control limits applied, by key, as sent (e.g. ``"control:control_vz_max"``:
        ``"700"``)."""
        self.record = record
        self.received: list[tuple[float, AtCommand]] = []
        self._pending_ids: tuple[str, str, str] | None = None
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
                if self.record:
                    self.received.append((now, command))
                self._handle(command)

    def _handle(self, command: AtCommand) -> None:
        match command:
            case AtRef():
                self._on_ref(command)
            case AtPcmd() | AtPcmdMag():
                self.peer.receive_pcmd(command.command)
            case AtConfigIds():
                self._pending_ids = (command.session_id, command.user_id,
                                     command.application_id)
            case AtConfig(key=key, value=value):
                self._on_config(key, value)
            case AtCtrl(mode=mode) if mode == CTRL_MODE_ACK:
                self.ack_pending = False
            case AtComwdg():
                self.watchdog = False
            case _:
                self.stats.ignored += 1

    def _on_config(self, key: str, value: str) -> None:
        """One CONFIG, with the multi-configuration rule of the module docstring."""
        ids, self._pending_ids = self._pending_ids, None
        self.ack_pending = True   # read, whether applied or not
        if key in _ID_KEYS:
            if ids is None:
                self.stats.config_ignored.append(key)
                return
            current = list(self.config_ids)
            current[_ID_KEYS.index(key)] = value
            self.config_ids = (current[0], current[1], current[2])
        elif key in MULTICONFIG_KEYS and ids != self.config_ids:
            self.stats.config_ignored.append(key)
            return
        if key in _LIMITS:
            name, to_si = _LIMITS[key]
            try:
                limit = float(value) * to_si
            except ValueError:
                limit = float("nan")
            if not limit > 0.0 or limit == float("inf"):
                self.stats.config_ignored.append(key)   # not a value the drone could take
                return
            self.peer.catch_up()   # the physics so far ran with the old limit
            self.peer.sim.vehicle.configure(**{name: limit})
            self.limits[key] = value
        elif key == NAVDATA_DEMO_KEY:
            self.navdata_demo = value.upper() == "TRUE"
        self.stats.config[key] = value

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
