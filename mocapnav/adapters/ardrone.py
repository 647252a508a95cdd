"""The AR.Drone 2.0 link over real AT-command and navdata datagrams.

Every byte goes through :mod:`mocapnav.codecs.ardrone`; this module owns the two UDP channels,
the clock and the start-up state machine (protocols.md section 3)::

    WAKING         01 00 00 00 -> drone:5554, resent until navdata arrives
    CONFIGURING    bootstrap navdata: AT*CONFIG "general:navdata_demo","TRUE" (resent)
    ACKNOWLEDGING  command-ACK bit seen: AT*CTRL=seq,5,0, until demo packets arrive
    LIMITS         demo navdata: the control limits, one acknowledged setting at a time
    STREAMING      demo navdata -> status; AT*REF + AT*PCMD at ``command_rate_hz``

LIMITS (when ``send_control_limits``) selects mocapnav's multi-configuration ids and then sets
the drone's limits to the velocity loop's (``TiltParams``; ``altitude_max_m`` too when given),
each as one datagram ``AT*CONFIG_IDS=seq,"session","profile","application"`` +
``AT*CONFIG=seq+1,"key","value"``, in this order::

    custom:session_id, custom:profile_id, custom:application_id     (the ids: CONFIG_IDS)
    control:euler_angle_max (rad), control:control_vz_max (mm/s), control:control_yaw (rad/s)
    control:altitude_max (mm, only with altitude_max_m)

A setting is done when navdata shows the command-ACK bit, the link answers AT*CTRL=seq,5,0 and
the bit clears again; then the next one goes out. An unacknowledged setting is resent every
``STARTUP_RESEND_S``; after ``CONFIG_TRIES`` sends the link fails with a :class:`LinkError`
naming it. No REF is sent before every setting is acknowledged, so the drone never takes off
with limits other than the ones the velocity loop computes its fractions of.

STREAMING: a REF and a PCMD from the newest command in the mailbox, every
``1 / command_rate_hz`` (drift-free: the n-th cycle is due n periods after the first, a late
one is not followed by a burst), whatever the mocap and control rates. A command that changes
the REF level (take off, land, emergency) goes out at once and the period restarts from it;
any other new command (a new velocity) waits for the next cycle.

A navdata packet with the com-watchdog bit is answered with AT*COMWDG in any phase. When no
valid navdata arrives for ``NAVDATA_TIMEOUT_S`` the link reports itself disconnected and starts
over from WAKING with the AT sequence back at 1 (which resets the drone's counter) and sends the
limits again. While not STREAMING no REF/PCMD is sent: a drone without our commands hovers on
its own after 2 s, which is safer than steering it blind. When no navdata at all has arrived
for ``no_navdata_warn_s`` (since the start, or since the last packet), the link says so once
(a ``logging`` warning and a :class:`LinkEvent` of kind ``warning``) until navdata arrives.
"""

from __future__ import annotations

import asyncio
import enum
import ipaddress
import logging
import math
from dataclasses import dataclass

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, NetError, Network
from mocapnav.aio.tasks import first_leaf
from mocapnav.codecs.ardrone import (
    ALTITUDE_MAX_KEY,
    APPLICATION_ID_KEY,
    AT_PORT,
    CONTROL_VZ_MAX_KEY,
    CONTROL_YAW_KEY,
    CTRL_MODE_ACK,
    EULER_ANGLE_MAX_KEY,
    NAVDATA_DEMO_KEY,
    NAVDATA_PORT,
    NAVDATA_WAKEUP,
    PROFILE_ID_KEY,
    SESSION_ID_KEY,
    ArdroneError,
    AtEncoder,
    NavdataPacket,
    NavdataReceiver,
    config_float,
    config_id,
    mode_of_control_state,
    pack_datagrams,
)
from mocapnav.core.schedule import next_due_s
from mocapnav.core.tilt import TiltParams, ardrone_inputs, ardrone_level
from mocapnav.core.types import DroneMode, LinkCommand
from mocapnav.errors import LinkError
from mocapnav.interfaces import DroneLink, LinkEvent, LinkStats, VehicleStatus

_log = logging.getLogger(__name__)

COMMAND_RATE_HZ = 30.0
"""REF/PCMD cycles per second by default: the SDK sends every ~30 ms (the drone sets its com
watchdog after ~50 ms without a command, and hovers after 2 s). ``link.ardrone.command_rate_hz``."""

NO_NAVDATA_WARN_S = 2.0
"""Silence on the navdata port this long and the user is told (``link.ardrone``)."""

CONFIG_TRIES = 5
"""Sends of one setting (or of its AT*CTRL acknowledgement) before the link gives up on it:
with ``STARTUP_RESEND_S`` about a second, some 15 demo navdata packets."""

CONFIG_IDS = (config_id("mocapnav session"), config_id("mocapnav user"),
              config_id("mocapnav application"))
"""mocapnav's multi-configuration session, profile and application ids, made as the SDK makes
them (CRC-32 of a name, 8 hex digits): ``("c6f52afb", "43106e2c", "eb987cec")``. Fixed, so a
drone keeps one mocapnav session however often the daemon connects."""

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
    LIMITS = "limits"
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
    cycles: int = 0             # REF + PCMD pairs sent
    config_sent: int = 0        # AT*CONFIG of the limits, resends included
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


def control_limits(tilt: TiltParams, altitude_max_m: float | None = None
                   ) -> list[tuple[str, str]]:
    """The drone's settings for the velocity loop's limits, in the drone's units, in the order
    they are sent: euler_angle_max (rad), control_vz_max (mm/s), control_yaw (rad/s), and
    altitude_max (mm, an integer) when ``altitude_max_m`` is given."""
    limits = [(EULER_ANGLE_MAX_KEY, config_float(tilt.tilt_max_rad)),
              (CONTROL_VZ_MAX_KEY, config_float(tilt.vz_max_mps * 1000.0)),
              (CONTROL_YAW_KEY, config_float(tilt.yaw_rate_max_radps))]
    if altitude_max_m is not None:
        limits.append((ALTITUDE_MAX_KEY, str(round(altitude_max_m * 1000.0))))
    return limits


class ArdroneLink(DroneLink):
    """Flies an AR.Drone 2.0 (or the simulator's :class:`ArdroneEndpoint`) over UDP.

    ``host`` must be the drone's IP address as it appears as the sender of its navdata
    (datagrams from any other address are counted in ``stats.foreign`` and ignored). The local
    channels bind ephemeral ports on ``bind_host`` (loopback for a loopback drone, else all
    interfaces). ``tilt`` holds the drone's limits and the velocity-loop gains; with
    ``send_control_limits`` the limits are set on the drone before anything flies, with
    ``altitude_max_m`` (None: left as the drone has it) its altitude ceiling too.
    ``command_rate_hz`` is the REF/PCMD rate; ``no_navdata_warn_s`` how long without navdata
    before the user is told (see the module docstring). Warnings are logged and kept in
    :attr:`events`.
    """

    name = "ardrone"

    def __init__(self, net: Network, clock: Clock, host: str = LOOPBACK,
                 tilt: TiltParams | None = None, *, at_port: int = AT_PORT,
                 navdata_port: int = NAVDATA_PORT, bind_host: str | None = None,
                 command_rate_hz: float = COMMAND_RATE_HZ, send_control_limits: bool = True,
                 no_navdata_warn_s: float = NO_NAVDATA_WARN_S,
                 altitude_max_m: float | None = None) -> None:
        super().__init__()
        if not command_rate_hz > 0.0:
            raise ValueError(f"command_rate_hz: expected > 0, got {command_rate_hz!r}")
        if not no_navdata_warn_s > 0.0:
            raise ValueError(f"no_navdata_warn_s: expected > 0, got {no_navdata_warn_s!r}")
        self.stats: ArdroneLinkStats = ArdroneLinkStats()
        self.net = net
        self.clock = clock
        self.tilt = tilt if tilt is not None else TiltParams()
        self.at_addr: Addr = (host, at_port)
        self.navdata_addr: Addr = (host, navdata_port)
        self.bind_host = bind_host if bind_host is not None else _default_bind_host(host)
        self.period_s = 1.0 / command_rate_hz
        self.no_navdata_warn_s = no_navdata_warn_s
        self.settings: list[tuple[str, str]] = []
        """What LIMITS sends, in order: the ids, then the limits (empty: LIMITS is skipped)."""
        if send_control_limits:
            session, profile, application = CONFIG_IDS
            self.settings = [(SESSION_ID_KEY, session), (PROFILE_ID_KEY, profile),
                             (APPLICATION_ID_KEY, application),
                             *control_limits(self.tilt, altitude_max_m)]
        self.events: list[LinkEvent] = []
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
        self._level: tuple[bool, bool] | None = None   # the REF level last sent (fly, emergency)
        self._setting = 0          # LIMITS: the index in self.settings being set
        self._tries = 0            # LIMITS: sends of the current CONFIG (or of its CTRL)
        self._acked = False        # LIMITS: the ACK bit was seen and answered with CTRL
        self._silent_since_s = 0.0
        self._warned = False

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
            now = self.clock.now_s()
            self._silent_since_s = now
            self._connect(now)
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
        seen = commands.version
        while True:
            timeout_s = max(0.0, self._next_deadline_s() - self.clock.now_s())
            if self.phase is LinkPhase.STREAMING:
                # woken early only by a command that changes the REF level (take off, land,
                # emergency): any other goes out with the next cycle
                changed = await commands.wait_newer(seen, timeout_s, self._changes_level)
                seen = commands.version
                if changed and self.phase is LinkPhase.STREAMING and \
                        self._inputs_level() != self._level:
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
        warn = (math.inf if self._warned
                else self._silent_since_s + self.no_navdata_warn_s)
        if self.phase is LinkPhase.WAKING:
            return min(warn, self._next_retry_s)
        lost = self._last_rx_s + NAVDATA_TIMEOUT_S
        if self.phase is LinkPhase.STREAMING:
            return min(lost, self._next_cycle_s)
        return min(lost, self._next_retry_s)

    def _on_timer(self, now: float) -> None:
        if not self._warned and now >= self._silent_since_s + self.no_navdata_warn_s - _EPS_S:
            self._warn_no_navdata(now)
        lost_s = self._last_rx_s + NAVDATA_TIMEOUT_S
        if self.phase is not LinkPhase.WAKING and now >= lost_s - _EPS_S:
            self._lost(now)
        elif self.phase is LinkPhase.STREAMING:
            if now >= self._next_cycle_s - _EPS_S:
                self._send_cycle(now, scheduled=True)
        elif now >= self._next_retry_s - _EPS_S:
            self._retry(now)

    def _warn_no_navdata(self, now: float) -> None:
        self._warned = True
        host, port = self.navdata_addr
        message = f"no navdata from {host}:{port} — is the drone's Wi-Fi joined?"
        _log.warning("AR.Drone link: %s", message)
        self.events.append(LinkEvent(now, "warning", message))

    def _connect(self, now: float) -> None:
        self._encoder.reset()
        self._receiver.reset()
        self._packet = None
        self._level = None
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
        if self.phase is LinkPhase.LIMITS:
            self._retry_setting(now)
            return
        if self.phase is LinkPhase.ACKNOWLEDGING and self._packet is not None \
                and self._packet.command_ack:
            self._send_at([enc.ctrl(CTRL_MODE_ACK)])
        else:
            # the ACK never came (CONFIG lost), or it cleared without demo packets: configure
            self.phase = LinkPhase.CONFIGURING
            self._send_at([enc.config(NAVDATA_DEMO_KEY, "TRUE")])
        self._next_retry_s = now + STARTUP_RESEND_S

    # -- the control limits (phase LIMITS) ------------------------------------------------------
    def _start_setting(self, index: int, now: float) -> list[bytes]:
        """Begin setting ``self.settings[index]``: its CONFIG_IDS + CONFIG."""
        self._setting, self._tries, self._acked = index, 0, False
        return self._setting_commands(now)

    def _setting_commands(self, now: float) -> list[bytes]:
        enc = self._encoder
        key, value = self.settings[self._setting]
        self._tries += 1
        self._next_retry_s = now + STARTUP_RESEND_S
        if self._acked:
            return [enc.ctrl(CTRL_MODE_ACK)]
        self.stats.config_sent += 1
        return [enc.config_ids(*CONFIG_IDS), enc.config(key, value)]

    def _retry_setting(self, now: float) -> None:
        key, value = self.settings[self._setting]
        if self._tries >= CONFIG_TRIES:
            what = ("did not clear its acknowledgement of" if self._acked
                    else "did not acknowledge")
            raise LinkError(
                f"AR.Drone link: the drone at {self.at_addr[0]} {what} the setting {key} = "
                f"{value!r} after {self._tries} tries ({self._tries * STARTUP_RESEND_S:.1f} s); "
                f"check the drone's firmware (2.x) and the Wi-Fi, or set "
                f"link.ardrone.send_control_limits false and set {key} by hand")
        self._send_at(self._setting_commands(now))

    def _limits_step(self, packet: NavdataPacket, now: float) -> list[bytes]:
        """LIMITS on one demo packet: ACK seen -> CTRL; ACK cleared -> the next setting."""
        if not self._acked:
            if packet.command_ack:
                self._acked, self._tries = True, 0
                return self._setting_commands(now)
            return []
        if packet.command_ack:
            return []   # our CTRL not read yet; _retry_setting resends it
        if self._setting + 1 < len(self.settings):
            return self._start_setting(self._setting + 1, now)
        self.phase = LinkPhase.STREAMING
        return []

    # -- navdata ----------------------------------------------------------------------------
    def _on_navdata(self, packet: NavdataPacket, now: float) -> None:
        self.stats.received += 1
        self.stats.last_navdata = packet
        self._packet = packet
        self._last_rx_s = self._silent_since_s = now
        self._warned = False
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
        if phase in (LinkPhase.STREAMING, LinkPhase.LIMITS):
            if demo_ready:
                return self._limits_step(packet, now) if phase is LinkPhase.LIMITS else []
            phase = LinkPhase.WAKING   # back in bootstrap (the drone rebooted): configure again
        if packet.command_ack and phase in (LinkPhase.WAKING, LinkPhase.CONFIGURING):
            self.phase = LinkPhase.ACKNOWLEDGING
            self._next_retry_s = now + STARTUP_RESEND_S
            return [enc.ctrl(CTRL_MODE_ACK)]
        if phase is LinkPhase.CONFIGURING:
            return []   # waiting for the ACK bit; _retry resends the CONFIG
        if demo_ready and not packet.command_ack:
            if self.settings:
                self.phase = LinkPhase.LIMITS
                return self._start_setting(0, now)
            self.phase = LinkPhase.STREAMING
            return []
        if phase is LinkPhase.WAKING and not demo_ready:
            self.phase = LinkPhase.CONFIGURING
            self._next_retry_s = now + STARTUP_RESEND_S
            return [enc.config(NAVDATA_DEMO_KEY, "TRUE")]
        return []   # ACKNOWLEDGING, still in bootstrap: _retry resends the CTRL

    # -- AT commands ------------------------------------------------------------------------
    def _inputs_level(self) -> tuple[bool, bool]:
        """The REF level the newest command asks for: (fly, emergency)."""
        return ardrone_level(self._commands.value if self._commands is not None else None)

    def _changes_level(self, cmd: LinkCommand) -> bool:
        return ardrone_level(cmd) != self._level

    def _levels(self) -> list[bytes]:
        """REF and PCMD for the current command: both are levels, resent every cycle."""
        enc = self._encoder
        cmd = self._commands.value if self._commands is not None else None
        inputs = ardrone_inputs(cmd, self.tilt)   # the loop clamps and zeroes NaN
        self._level = (inputs.fly, inputs.emergency)
        if inputs.emergency:
            # bit 8 toggles the drone's emergency state: hold it only until navdata shows it
            in_emergency = self._packet is not None and self._packet.emergency
            ref = enc.ref(fly=False, emergency=not in_emergency)
        else:
            ref = enc.ref(fly=inputs.fly)
        return [ref, enc.pcmd(inputs.tilt)]

    def _send_cycle(self, now: float, prefix: list[bytes] | None = None, *,
                    scheduled: bool = False) -> None:
        """One REF + PCMD. A scheduled cycle keeps the drift-free grid (the next is due one
        period after this one was, a late one skips ahead); any other restarts the period."""
        self._send_at((prefix or []) + self._levels())
        self.stats.cycles += 1
        self._next_cycle_s = (next_due_s(self._next_cycle_s, self.period_s, now, _EPS_S)
                              if scheduled else now + self.period_s)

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
