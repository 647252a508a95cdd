"""The simulated AR.Drone's network side: AT commands in on one port, navdata out of another.

It plays the drone's firmware around the vehicle model, with the same codec the link uses
(docs/protocols.md section 3):

- AT (port 5556): each datagram is decoded as the drone would (a stale sequence number is
  dropped, seq 1 resets the counter; a malformed datagram is counted and dropped whole).
  REF levels and PCMD go to the vehicle; CONFIG sets the command-ACK bit until ``CTRL 5``;
  COMWDG clears the com-watchdog bit, which is set after ``COM_WATCHDOG_S`` without commands.
- Configuration, with the SDK's multi-configuration rule (see below): ``general:navdata_demo``
  switches the navdata (and ends bootstrap mode, TRUE or FALSE), ``general:navdata_options``
  (a decimal bit mask of ``1 << tag``) chooses the options sent, and the limits
  ``control:euler_angle_max`` (rad), ``control:control_vz_max`` (mm/s), ``control:control_yaw``
  (rad/s) and ``control:altitude_max`` (mm) become the vehicle model's limits (:attr:`limits` holds
  what was applied, as sent). Every CONFIG sets the command-ACK bit, applied or not: the bit says
  the drone read it, not that it took the value.
- Multi-configuration: the drone has current ids (session, profile, application), all
  ``"00000000"`` at power-up. ``AT*CONFIG_IDS`` names ids for the next CONFIG only (other
  commands in between do not clear them). A CONFIG of ``custom:session_id``,
  ``custom:profile_id`` or ``custom:application_id`` needs a CONFIG_IDS before it and makes its
  value the current id; a CONFIG of a per-user or per-application key (``MULTICONFIG_KEYS``:
  the three control limits above, navdata_options) applies only when the CONFIG_IDS before it names
  exactly the current ids, and is otherwise ignored (``stats.config_ignored``). Any other key
  (common to all: navdata_demo, altitude_max) applies with or without CONFIG_IDS.
- Emergency: REF bit 8 is a toggle, as on the real drone. A rising edge stops the motors of a
  drone that is not landed, or clears an emergency; while in emergency every other REF level
  is ignored, so a crashed drone stays down until it is toggled out.
- Navdata (port 5554): any datagram there (the wake-up) makes the drone stream to its sender:
  bootstrap packets until a ``general:navdata_demo`` CONFIG; then with TRUE demo packets at
  ``DEMO_RATE_HZ`` (the demo option, plus any modelled option navdata_options selects), with
  FALSE full navdata at ``FULL_RATE_HZ`` (the modelled options navdata_options selects, all of
  them while it was never set). Modelled options: demo (0), time (1), physical measures (3),
  Euler angles (5), altitude (10), vision (13), from the vehicle's state and the sensor model
  :mod:`mocapnav.sim.model.ardrone_sensors`. The stream stops after ``CLIENT_TIMEOUT_S``
  without a datagram from the client's host on either port.

Not modelled: the other full-navdata options (the capture of a real drone in full mode carries
all 28: the 2120-byte packet), the drone's stored per-session settings (switching back to an
earlier session does not restore its values),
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
    NAVDATA_OPTIONS_KEY,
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
    NavdataAltitude,
    NavdataDemo,
    NavdataEulerAngles,
    NavdataPacket,
    NavdataPhysMeasures,
    NavdataTag,
    NavdataTime,
    NavdataVision,
    control_state_of_mode,
    encode_navdata,
    tags_of_mask,
)
from mocapnav.core.types import DroneMode
from mocapnav.sim.model.ardrone import ArdroneVehicle
from mocapnav.sim.model.ardrone_sensors import (
    ArdroneSensors,
    SensorParams,
    SensorReading,
    Surface,
)
from mocapnav.sim.peer import SimPeer

DEMO_RATE_HZ = 15.0
"""The real drone sends demo navdata at ~15 Hz."""

FULL_RATE_HZ = 200.0
"""...and full navdata (navdata_demo FALSE) at ~200 Hz."""

MODELLED_TAGS = frozenset({NavdataTag.DEMO, NavdataTag.TIME, NavdataTag.PHYS_MEASURES,
                           NavdataTag.EULER_ANGLES, NavdataTag.ALTITUDE, NavdataTag.VISION})
"""The navdata options the simulated drone can send."""
_DEMO_ONLY = frozenset({NavdataTag.DEMO})

VISION_STATE_TRACKING = 2
"""The vision state the real capture shows for a drone whose optical flow runs."""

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
    FULL = "full"              # full navdata: the options navdata_options chose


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
    :attr:`received` (for tests: what reached the drone, and when). ``sensors`` and
    ``surfaces`` set the sensor model of full navdata (its noise draws come from a stream of
    their own, spawned from the simulator's generator: reading the sensors takes no draw from
    the flight's).
    """

    def __init__(self, peer: SimPeer, net: Network, host: str = LOOPBACK,
                 at_port: int = AT_PORT, navdata_port: int = NAVDATA_PORT, *,
                 record: bool = False, sensors: SensorParams | None = None,
                 surfaces: tuple[Surface, ...] = ()) -> None:
        self.peer = peer
        self.net = net
        self.host = host
        self.at_port = at_port
        self.navdata_port = navdata_port
        self.stats = EndpointStats()
        self.decoder = AtDecoder()
        self.stream = NavdataStream.SILENT
        self.bootstrap = True
        self.navdata_demo = False
        self.navdata_options: int | None = None
        """The mask navdata_options set (None: never set)."""
        self.sensors = ArdroneSensors(sensors or SensorParams(), peer.sim.rng.spawn(1)[0],
                                      surfaces)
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
        """Every AT datagram through :meth:`_on_at` as it arrives (no task wake-up each)."""
        await at.each(self._on_at)

    def _on_at(self, data: bytes, sender: Addr) -> None:
        now = self.peer.clock.now_s()
        self._heard(sender, now)
        stats = self.stats
        stats.at_datagrams += 1
        try:
            commands = self.decoder.feed(data)
        except ArdroneError:
            stats.malformed += 1
            return
        if commands:
            self._last_command_s = now
        for command in commands:
            stats.commands += 1
            if self.record:
                self.received.append((now, command))
            kind = type(command)
            if kind is AtPcmd:   # the link's cycle, REF and PCMD: _handle's first cases
                self.peer.receive_pcmd(command.command)
            elif kind is AtRef:
                self._on_ref(command)
            else:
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
            self.bootstrap = False
        elif key == NAVDATA_OPTIONS_KEY:
            try:
                self.navdata_options = int(value) & 0xFFFFFFFF
            except ValueError:
                self.stats.config_ignored.append(key)   # not an integer: the drone keeps its own
                return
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
            rate_hz = (BOOTSTRAP_RATE_HZ if self.bootstrap
                       else DEMO_RATE_HZ if self.navdata_demo else FULL_RATE_HZ)
            next_s = max(next_s + 1.0 / rate_hz, now)   # a late tick is not bunched up
            await clock.sleep_until(next_s)

    def _packet(self, now: float) -> bytes:
        self.peer.catch_up()
        vehicle = self.peer.sim.vehicle
        if self._last_command_s is not None and now - self._last_command_s > COM_WATCHDOG_S:
            self.watchdog = True
        self._sequence += 1
        state = self._state_word(vehicle, now)
        if self.bootstrap:
            self.stream = NavdataStream.BOOTSTRAP
            return encode_navdata(NavdataPacket(state, self._sequence, 0))
        tags = self.tags_sent()
        self.stream = NavdataStream.DEMO if self.navdata_demo else NavdataStream.FULL
        demo = self._demo(vehicle) if NavdataTag.DEMO in tags else None
        if tags <= _DEMO_ONLY:   # nothing but the demo option
            return encode_navdata(NavdataPacket(state, self._sequence, 0, demo))
        r = self.sensors.read(vehicle, now)
        return encode_navdata(NavdataPacket(
            state, self._sequence, 1, demo,
            time=NavdataTime(r.t_s % 2048.0) if NavdataTag.TIME in tags else None,
            phys=NavdataPhysMeasures(r.specific_force_b_frd_mps2, r.rates_b_frd_radps)
            if NavdataTag.PHYS_MEASURES in tags else None,
            euler=NavdataEulerAngles(r.tilt_theta_rad, r.tilt_phi_rad)
            if NavdataTag.EULER_ANGLES in tags else None,
            altitude=_altitude(r) if NavdataTag.ALTITUDE in tags else None,
            vision=_vision(r) if NavdataTag.VISION in tags else None))

    def tags_sent(self) -> frozenset[int]:
        """The options a packet carries now (after bootstrap): demo mode, the demo option and
        what navdata_options adds; full mode, what it selects (all modelled while unset)."""
        if self.navdata_options is None:
            return _DEMO_ONLY if self.navdata_demo else MODELLED_TAGS
        chosen = tags_of_mask(self.navdata_options) & MODELLED_TAGS
        return chosen | {NavdataTag.DEMO} if self.navdata_demo else chosen

    def _state_word(self, vehicle: ArdroneVehicle, now: float) -> int:
        """The navdata state word (DroneStateBit's bits, or-ed as plain ints: an IntFlag's
        ``|`` makes a new flag object each time)."""
        B = DroneStateBit
        bits = 0
        if vehicle.mode.airborne:
            bits |= B.FLYING._value_
        if self.emergency or vehicle.mode is DroneMode.EMERGENCY:
            bits |= B.EMERGENCY._value_
        if vehicle.battery_pct < BATTERY_LOW_PCT:
            bits |= B.BATTERY_LOW._value_
        if self.ack_pending:
            bits |= B.COMMAND_ACK._value_
        if self.bootstrap:
            bits |= B.NAVDATA_BOOTSTRAP._value_
        elif self.navdata_demo:
            bits |= B.NAVDATA_DEMO._value_
        if self.watchdog:
            bits |= B.COM_WATCHDOG._value_
        if self._last_command_s is not None and now - self._last_command_s > COM_LOST_S:
            bits |= B.COM_LOST._value_
        return bits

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


def _altitude(r: SensorReading) -> NavdataAltitude:
    """The altitude option: the ultrasound's reading as both the raw and the fused altitude."""
    return NavdataAltitude(r.ultrasound_m, r.vz_up_mps, 0.0, r.ultrasound_m)


def _vision(r: SensorReading) -> NavdataVision:
    return NavdataVision(VISION_STATE_TRACKING, r.theta_rad, r.phi_rad, r.psi_rad,
                         r.ultrasound_m, r.v_flow_b_frd_mps)
