"""The MAVLink link: fly a PX4 or ArduPilot multicopter (or the simulator's
:class:`~mocapnav.sim.mavlink_endpoint.MavlinkVehicleEndpoint`) over UDP.

Every byte goes through :mod:`mocapnav.codecs.mavlink` (pymavlink underneath); this module owns
the channel, the clock and the command sequences (protocols.md section 4):

- HEARTBEAT every ``HEARTBEAT_PERIOD_S`` (onboard controller), always.
- A velocity-setpoint stream (SET_POSITION_TARGET_LOCAL_NED, BODY_NED, velocity + yaw rate)
  every ``SETPOINT_PERIOD_S`` from the start of a takeoff until the vehicle is disarmed on
  the ground: zero unless FLY asks for a velocity, so it never lapses while flying.
- ``on_pose``: every fused mocap pose goes out as ATT_POS_MOCAP (ENU -> NED in the codec).

Command sequences (``LinkCommand.action`` changes start them; each step waits for its
COMMAND_ACK ``ACK_TIMEOUT_S``, resends ``ACK_RETRIES`` times, retries a TEMPORARILY_REJECTED
after ``REJECT_RETRY_S``; a refusal or silence raises :class:`LinkError`, which is logged,
kept in ``last_error``/``events`` and leaves the link FAILED: nothing waits forever)::

    TAKEOFF  PX4:       stream, ARM, wait OFFBOARD_LEAD_S of stream, DO_SET_MODE OFFBOARD,
                        climb with +z velocity to takeoff_alt_m
             ArduPilot: stream, DO_SET_MODE GUIDED, ARM, NAV_TAKEOFF takeoff_alt_m (the
                        stream pauses during this climb), wait for the altitude
    FLY      body-frame velocity and yaw rate setpoints    HOVER  zero velocity setpoints
    LAND     NAV_LAND (refused in the air: descend with velocity setpoints)
    IDLE     on the ground: disarm, stop the stream (heartbeats only)
    EMERGENCY  force disarm (param2 21196): the motors stop, the vehicle falls

Why PX4 climbs in OFFBOARD instead of NAV_TAKEOFF: PX4's NAV_TAKEOFF wants an AMSL altitude
(a global origin that a mocap-only vehicle may not have), and ends in AUTO.LOITER, so the
switch to OFFBOARD would then happen in the air; climbing in OFFBOARD keeps one mode and one
stream, with PX4's offboard-loss failsafe armed, from the ground to the landing.
ArduCopter instead needs NAV_TAKEOFF in GUIDED (velocity targets on the ground do not lift
it), and takes a velocity target as the end of its takeoff, hence the pause.

``status.mode``: EMERGENCY after a forced disarm; UNKNOWN without a heartbeat for
``CONNECTED_TIMEOUT_S``; TAKING_OFF during the takeoff sequence; then from EXTENDED_SYS_STATE
(or, without it, the armed flag): LANDED on the ground, TAKING_OFF, LANDING (also in AUTO.LAND
/ LAND), FLYING in OFFBOARD/GUIDED in the air, otherwise HOVERING (the vehicle holds itself).
Datagrams from any address but ``remote`` are counted in ``stats.foreign`` and ignored.
"""

from __future__ import annotations

import asyncio
import enum
import logging
import math
from collections.abc import Awaitable, Callable
from dataclasses import dataclass

from mocapnav.aio.clock import Clock, Ticker
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, NetError, Network
from mocapnav.codecs.mavlink import (
    COPTER_MODE_GUIDED,
    COPTER_MODE_LAND,
    FORCE_ARM_MAGIC,
    PX4_MAIN_MODE_OFFBOARD,
    AutopilotFlavour,
    BatteryStatus,
    CommandAck,
    CompanionEndpoint,
    CompanionKind,
    DatagramParser,
    Heartbeat,
    LandedState,
    LandedStateReport,
    LocalPosition,
    MavCmd,
    MavlinkCodecError,
    MavResult,
    is_offboard_or_guided,
)
from mocapnav.core.types import BodyPose, DroneMode, LinkAction, LinkCommand
from mocapnav.errors import LinkError
from mocapnav.interfaces import DroneLink, LinkStats, VehicleStatus

_log = logging.getLogger(__name__)

DEFAULT_REMOTE: Addr = (LOOPBACK, 14580)
"""PX4 SITL's offboard/companion MAVLink port."""

HEARTBEAT_PERIOD_S = 1.0
"""The MAVLink heartbeat protocol rate; PX4 drops a companion silent for a few seconds."""

SETPOINT_PERIOD_S = 0.05
"""20 Hz: PX4 wants > 2 Hz; ten times that keeps one lost datagram from tripping the failsafe."""

CONNECTED_TIMEOUT_S = 3.0
"""Three heartbeat periods without one: the vehicle is gone (MAVLink's usual rule)."""

CONNECT_TIMEOUT_S = 5.0
"""A takeoff waits this long for the vehicle's first heartbeat before giving up."""

ACK_TIMEOUT_S = 0.5
"""PX4 and ArduPilot answer a COMMAND_LONG within milliseconds; MAVSDK waits 0.5 s too."""

ACK_RETRIES = 3
"""Resends of an unanswered command (with confirmation + 1): UDP may lose a datagram."""

IN_PROGRESS_TIMEOUT_S = 5.0
"""After an IN_PROGRESS ack, how long the final ack may take."""

REJECT_RETRY_S = 0.5
"""A TEMPORARILY_REJECTED command is asked again after this (e.g. no position estimate yet)."""

REJECT_RETRIES = 4
"""... this many times, then the refusal stands."""

OFFBOARD_LEAD_S = 1.2
"""Setpoints stream this long before OFFBOARD is requested: PX4 wants about 1 s, plus margin."""

CLIMB_SPEED_MPS = 0.5
"""Takeoff climb rate in OFFBOARD: an indoor rate, slowed near the top (CLIMB_GAIN_PER_S)."""

CLIMB_GAIN_PER_S = 1.0
CLIMB_MIN_SPEED_MPS = 0.15
"""The slowed climb never drops below this, so the target altitude is reached."""

CLIMB_DONE_M = 0.05
"""Within this of the takeoff altitude the takeoff is complete."""

CLIMB_MARGIN_S = 10.0
"""A climb may take this much longer than altitude / CLIMB_MIN_SPEED_MPS before it failed."""

LANDING_TIMEOUT_S = 60.0
"""NAV_LAND accepted but still in the air after this: report the landing as failed."""

LAND_FALLBACK_SPEED_MPS = 0.4
"""Descent rate when the vehicle refuses NAV_LAND and the link lands it with setpoints."""

GROUND_ALT_M = 0.1
"""An armed vehicle higher than this above where its takeoff started is in the air, whatever
the (slower) landed state still says; without EXTENDED_SYS_STATE, lower is on the ground."""

COMMAND_POLL_S = 0.05
"""The command task refreshes the status at least this often without new commands."""

_ZERO = ((0.0, 0.0, 0.0), 0.0)
_MAV_AUTOPILOT_INVALID = 8   # what ground stations and companions (like us) announce


class LinkState(enum.Enum):
    """Where the link is in its command sequences."""

    IDLE = "idle"                  # on the ground, nothing in progress
    CONNECTING = "connecting"      # waiting for the vehicle's first heartbeat
    ARMING = "arming"
    WARMING_UP = "warming_up"      # armed, streaming setpoints before OFFBOARD
    MODE_REQUEST = "mode_request"  # DO_SET_MODE OFFBOARD / GUIDED sent
    TAKING_OFF = "taking_off"      # climbing to the takeoff altitude
    AIRBORNE = "airborne"          # following FLY / HOVER
    LANDING = "landing"
    DISARMING = "disarming"
    EMERGENCY = "emergency"        # force-disarmed
    FAILED = "failed"              # a sequence was refused or timed out: see last_error


_TAKEOFF_STATES = frozenset({LinkState.CONNECTING, LinkState.ARMING, LinkState.WARMING_UP,
                             LinkState.MODE_REQUEST, LinkState.TAKING_OFF})


@dataclass(frozen=True, slots=True)
class LinkEvent:
    """Something the link did or was told (``kind``: connected, request, state, stream, ack,
    warning, error)."""

    t_s: float
    kind: str
    detail: str = ""


@dataclass
class MavlinkLinkStats(LinkStats):
    """``sent``/``received``: datagrams; ``malformed``: datagrams with a bad frame;
    ``foreign``: datagrams from another address or messages from another system."""

    foreign: int = 0
    heartbeats: int = 0
    setpoints: int = 0
    poses: int = 0
    pose_errors: int = 0        # poses the wire cannot carry (e.g. a zero quaternion)
    commands: int = 0
    resends: int = 0
    rejections: int = 0         # TEMPORARILY_REJECTED answers (retried)
    late_acks: int = 0          # acks for nothing pending (after a timeout)


class MavlinkLink(DroneLink):
    """Flies a PX4 (``flavour="px4"``) or ArduCopter (``"ardupilot"``) vehicle at ``remote``."""

    name = "mavlink"

    def __init__(self, net: Network, clock: Clock, remote: Addr = DEFAULT_REMOTE, *,
                 flavour: str = "px4", takeoff_alt_m: float = 1.0,
                 local: Addr = (LOOPBACK, 0), system_id: int = 255,
                 component_id: int = 191) -> None:
        super().__init__()
        try:
            self.flavour = AutopilotFlavour(flavour)
        except ValueError:
            raise ValueError(f"flavour: expected 'px4' or 'ardupilot', got {flavour!r}") from None
        if self.flavour is AutopilotFlavour.OTHER:
            raise ValueError("flavour: expected 'px4' or 'ardupilot', got 'other'")
        if not (math.isfinite(takeoff_alt_m) and takeoff_alt_m > 0.0):
            raise ValueError(f"takeoff_alt_m: expected a number > 0, got {takeoff_alt_m}")
        self.stats: MavlinkLinkStats = MavlinkLinkStats()
        self.net = net
        self.clock = clock
        self.remote = remote
        self.local = local
        self.takeoff_alt_m = float(takeoff_alt_m)
        self.state = LinkState.IDLE
        self.events: list[LinkEvent] = []
        self.errors: list[LinkError] = []
        self._mav = CompanionEndpoint(system_id, component_id,
                                      kind=CompanionKind.ONBOARD_CONTROLLER)
        self._parser = DatagramParser()
        self._chan: DatagramChannel | None = None
        self._tg: asyncio.TaskGroup | None = None
        self._seq: asyncio.Task | None = None
        self._action: LinkAction | None = None
        self._fly = _ZERO
        self._climb_vz = 0.0
        self._land_by_velocity = False
        self._streaming = False
        self._stream_paused = False
        self._stream_since_s = 0.0
        self._target: tuple[int, int] | None = None
        self._hb: Heartbeat | None = None
        self._hb_t: float | None = None
        self._hb_seen = asyncio.Event()
        self._armed_by_ack: bool | None = None     # until the next heartbeat confirms it
        self._guided_by_ack: bool | None = None
        self._landed = LandedState.UNDEFINED
        self._local_z: float | None = None
        self._pose_z: float | None = None
        self._z_ground = 0.0
        self._battery: float | None = None
        self._pending: dict[int, asyncio.Future[CommandAck]] = {}
        self._pending_timeout: dict[int, asyncio.Timeout] = {}
        self._warned_flavour = False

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
        self._update_status()
        try:
            async with asyncio.TaskGroup() as tg:
                self._tg = tg
                tg.create_task(self._rx_loop(chan), name="mavlink-rx")
                tg.create_task(self._heartbeat_loop(), name="mavlink-heartbeat")
                tg.create_task(self._setpoint_loop(), name="mavlink-setpoints")
                tg.create_task(self._command_loop(commands), name="mavlink-commands")
        finally:
            self._tg = None
            self._chan = None
            chan.close()

    async def _command_loop(self, commands: Mailbox[LinkCommand]) -> None:
        seen = 0
        while True:
            await commands.wait_newer(seen, COMMAND_POLL_S)
            seen = commands.version
            if commands.value is not None:
                self._on_command(commands.value)
            self._update_status()

    def _on_command(self, cmd: LinkCommand) -> None:
        a = cmd.action
        self._fly = (cmd.velocity.v_b_mps, cmd.velocity.yaw_rate_radps) if a is LinkAction.FLY \
            else _ZERO
        if a is self._action:
            return
        self._action = a
        self._event("request", a.value)
        st = self.state
        if a is LinkAction.EMERGENCY:
            self._start(self._emergency)
        elif a is LinkAction.TAKEOFF:
            if st in (LinkState.IDLE, LinkState.FAILED, LinkState.DISARMING):
                self._start(self._takeoff)
        elif a is LinkAction.LAND:
            if st not in (LinkState.LANDING, LinkState.EMERGENCY):
                self._start(self._land)
        elif a is LinkAction.IDLE and st is not LinkState.EMERGENCY:
            self._start(self._idle)
        # FLY and HOVER only change the setpoints

    def _start(self, sequence: Callable[[], Awaitable[None]]) -> None:
        if self._seq is not None and not self._seq.done():
            self._seq.cancel()
        assert self._tg is not None
        self._seq = self._tg.create_task(self._run_sequence(sequence),
                                         name=f"mavlink-{sequence.__name__.strip('_')}")

    async def _run_sequence(self, sequence: Callable[[], Awaitable[None]]) -> None:
        try:
            await sequence()
        except LinkError as e:
            self._fail(e)
            if self.state is LinkState.EMERGENCY or not self._on_ground():
                return   # in the air the stream keeps the vehicle under control
            if self._armed():
                try:
                    await self._command(MavCmd.COMPONENT_ARM_DISARM, (0.0, 0.0),
                                        "disarm after the failure")
                except LinkError as e2:
                    self._fail(e2)
            self._stream(False)

    # -- sequences --------------------------------------------------------------------------
    async def _takeoff(self) -> None:
        self._set_state(LinkState.CONNECTING)
        await self._wait_connected()
        if self._on_ground():
            self._z_ground = self._altitude_raw() or 0.0
        self._stream(True)
        if self.flavour is AutopilotFlavour.PX4:
            if not self._armed():
                self._set_state(LinkState.ARMING)
                await self._command(MavCmd.COMPONENT_ARM_DISARM, (1.0, 0.0), "arm")
                self._armed_by_ack = True
            self._set_state(LinkState.WARMING_UP)
            await self.clock.sleep_until(self._stream_since_s + OFFBOARD_LEAD_S)
            self._set_state(LinkState.MODE_REQUEST)
            await self._command(MavCmd.DO_SET_MODE,
                                (1.0, float(PX4_MAIN_MODE_OFFBOARD), 0.0), "switch to OFFBOARD")
            self._guided_by_ack = True
            self._set_state(LinkState.TAKING_OFF)
            await self._climb()
        else:
            self._set_state(LinkState.MODE_REQUEST)
            await self._command(MavCmd.DO_SET_MODE, (1.0, float(COPTER_MODE_GUIDED)),
                                "switch to GUIDED")
            self._guided_by_ack = True
            if not self._armed():
                self._set_state(LinkState.ARMING)
                await self._command(MavCmd.COMPONENT_ARM_DISARM, (1.0, 0.0), "arm")
                self._armed_by_ack = True
            self._set_state(LinkState.TAKING_OFF)
            self._stream_paused = True
            try:
                await self._command(MavCmd.NAV_TAKEOFF, (0.0, 0.0, 0.0, math.nan, math.nan,
                                                         math.nan, self.takeoff_alt_m),
                                    "take off")
                await self._wait_for(lambda: self._altitude() >= self.takeoff_alt_m
                                     - CLIMB_DONE_M, self._climb_timeout_s(),
                                     f"climb to {self.takeoff_alt_m:g} m")
            finally:
                self._stream_paused = False
        self._set_state(LinkState.AIRBORNE)

    def _climb_timeout_s(self) -> float:
        return self.takeoff_alt_m / CLIMB_MIN_SPEED_MPS + CLIMB_MARGIN_S

    async def _climb(self) -> None:
        deadline = self.clock.now_s() + self._climb_timeout_s()
        try:
            while (remaining := self.takeoff_alt_m - self._altitude()) > CLIMB_DONE_M:
                if self.clock.now_s() > deadline:
                    raise LinkError(f"climb to {self.takeoff_alt_m:g} m timed out after "
                                    f"{self._climb_timeout_s():g} s at "
                                    f"{self.takeoff_alt_m - remaining:.2f} m")
                self._climb_vz = min(CLIMB_SPEED_MPS,
                                     max(CLIMB_MIN_SPEED_MPS, CLIMB_GAIN_PER_S * remaining))
                await asyncio.sleep(SETPOINT_PERIOD_S)
        finally:
            self._climb_vz = 0.0

    async def _land(self) -> None:
        if self._on_ground():
            await self._idle()
            return
        self._set_state(LinkState.LANDING)
        try:
            await self._command(MavCmd.NAV_LAND, (0.0, 0.0, 0.0, math.nan), "land")
        except LinkError as e:
            self._warn(f"{e}; descending with velocity setpoints instead")
            self._stream(True)
            self._land_by_velocity = True
        try:
            await self._wait_for(self._on_ground, LANDING_TIMEOUT_S, "landing")
        finally:
            self._land_by_velocity = False
        self._set_state(LinkState.IDLE)

    async def _idle(self) -> None:
        if not self._on_ground():
            self._warn("IDLE requested in the air: holding with zero setpoints instead")
            return
        if self._armed():
            self._set_state(LinkState.DISARMING)
            await self._command(MavCmd.COMPONENT_ARM_DISARM, (0.0, 0.0), "disarm")
            self._armed_by_ack = False
        self._stream(False)
        self._set_state(LinkState.IDLE)

    async def _emergency(self) -> None:
        self._set_state(LinkState.EMERGENCY)
        self._stream(False)
        await self._command(MavCmd.COMPONENT_ARM_DISARM, (0.0, FORCE_ARM_MAGIC),
                            "emergency stop (force disarm)")
        self._armed_by_ack = False

    # -- commands and waiting -------------------------------------------------------------
    async def _command(self, command: MavCmd, params: tuple[float, ...], what: str
                       ) -> CommandAck:
        """Send a COMMAND_LONG until it is acknowledged; LinkError when refused or unheard."""
        loop = asyncio.get_running_loop()
        cid = int(command)
        attempts = rejections = confirmation = 0
        while True:
            fut: asyncio.Future[CommandAck] = loop.create_future()
            self._pending[cid] = fut
            self.stats.commands += 1
            self._send(self._mav.encode_command_long(cid, params, confirmation))
            try:
                async with asyncio.timeout(ACK_TIMEOUT_S) as timeout:
                    self._pending_timeout[cid] = timeout
                    ack = await fut
            except TimeoutError:
                attempts += 1
                if attempts > ACK_RETRIES:
                    raise LinkError(f"{what}: no COMMAND_ACK for {command.name} from "
                                    f"{self.remote[0]}:{self.remote[1]} after {attempts} "
                                    f"attempts of {ACK_TIMEOUT_S:g} s") from None
                confirmation = min(255, confirmation + 1)
                self.stats.resends += 1
                continue
            finally:
                if self._pending.get(cid) is fut:
                    del self._pending[cid]
                    self._pending_timeout.pop(cid, None)
            if ack.result is MavResult.ACCEPTED:
                self._event("ack", f"{what}: accepted")
                return ack
            if ack.result is MavResult.TEMPORARILY_REJECTED and rejections < REJECT_RETRIES:
                rejections += 1
                self.stats.rejections += 1
                self._event("ack", f"{what}: temporarily rejected, asking again")
                await asyncio.sleep(REJECT_RETRY_S)
                confirmation = 0
                continue
            raise LinkError(f"{what}: the vehicle refused {command.name} with "
                            f"{ack.result.name} (MAV_RESULT {ack.result_code})")

    async def _wait_connected(self) -> None:
        if self._connected():
            return
        self._hb_seen.clear()
        try:
            async with asyncio.timeout(CONNECT_TIMEOUT_S):
                await self._hb_seen.wait()
        except TimeoutError:
            raise LinkError(f"no HEARTBEAT from {self.remote[0]}:{self.remote[1]} within "
                            f"{CONNECT_TIMEOUT_S:g} s") from None

    async def _wait_for(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = self.clock.now_s() + timeout_s
        while not done():
            if self.clock.now_s() > deadline:
                raise LinkError(f"{what}: not done after {timeout_s:g} s")
            await asyncio.sleep(SETPOINT_PERIOD_S)

    # -- what the vehicle says ------------------------------------------------------------
    async def _rx_loop(self, chan: DatagramChannel) -> None:
        while True:
            data, sender = await chan.recv()
            if sender != self.remote:
                self.stats.foreign += 1
                continue
            self.stats.received += 1
            events, junk = self._parser.feed(data)
            if junk:
                self.stats.malformed += 1
            for ev in events:
                self._on_event(ev)
            self._update_status()

    def _on_event(self, ev: object) -> None:
        if isinstance(ev, Heartbeat):
            self._on_heartbeat(ev)
            return
        sys_id = getattr(ev, "sys_id", None)
        if sys_id is None:
            return   # a valid message this link does not use (pymavlink's own object)
        if self._target is None or sys_id != self._target[0]:
            self.stats.foreign += 1
            return
        if isinstance(ev, CommandAck):
            fut = self._pending.get(ev.command)
            if fut is None or fut.done():
                self.stats.late_acks += 1
            elif ev.result is MavResult.IN_PROGRESS:
                timeout = self._pending_timeout.get(ev.command)
                if timeout is not None:
                    timeout.reschedule(asyncio.get_running_loop().time()
                                       + IN_PROGRESS_TIMEOUT_S)
            else:
                fut.set_result(ev)
        elif isinstance(ev, LocalPosition):
            self._local_z = ev.p_w_m[2]
        elif isinstance(ev, LandedStateReport):
            self._landed = ev.landed_state
        elif isinstance(ev, BatteryStatus) and ev.remaining_pct is not None:
            self._battery = float(ev.remaining_pct)

    def _on_heartbeat(self, hb: Heartbeat) -> None:
        if hb.autopilot_id == _MAV_AUTOPILOT_INVALID:
            self.stats.foreign += 1
            return
        if self._target is None:
            self._target = (hb.sys_id, hb.comp_id)
            self._mav.target_system, self._mav.target_component = hb.sys_id, hb.comp_id
            self._event("connected", f"vehicle {hb.sys_id}/{hb.comp_id} {hb.flavour.value} "
                                 f"{hb.mode_name}")
        elif hb.sys_id != self._target[0]:
            self.stats.foreign += 1
            return
        if hb.flavour is not self.flavour and not self._warned_flavour:
            self._warned_flavour = True
            self._warn(f"configured for {self.flavour.value} but the vehicle is "
                       f"{hb.flavour.value}")
        self.stats.heartbeats += 1
        self._hb = hb
        self._hb_t = self.clock.now_s()
        self._armed_by_ack = None
        self._guided_by_ack = None
        self._hb_seen.set()

    def _connected(self) -> bool:
        return self._hb_t is not None and self.clock.now_s() - self._hb_t <= CONNECTED_TIMEOUT_S

    def _armed(self) -> bool:
        if self._armed_by_ack is not None:
            return self._armed_by_ack
        return self._hb is not None and self._hb.armed

    def _guided(self) -> bool:
        if self._guided_by_ack is not None:
            return self._guided_by_ack
        return self._hb is not None and is_offboard_or_guided(self._hb)

    def _landing_mode(self) -> bool:
        hb = self._hb
        if hb is None or not hb.custom_mode_enabled:
            return False
        if hb.flavour is AutopilotFlavour.PX4:
            return (hb.px4_main_mode, hb.px4_sub_mode) == (4, 6)
        return hb.flavour is AutopilotFlavour.ARDUPILOT and hb.custom_mode == COPTER_MODE_LAND

    def _altitude_raw(self) -> float | None:
        return self._local_z if self._local_z is not None else self._pose_z

    def _altitude(self) -> float:
        """Height above where the takeoff started, m (0 while nothing reports one)."""
        z = self._altitude_raw()
        return 0.0 if z is None else z - self._z_ground

    def _on_ground(self) -> bool:
        if self._armed() and self._altitude() >= GROUND_ALT_M:
            return False   # LOCAL_POSITION (30 Hz) is fresher than the landed state (a few Hz)
        if self._landed is LandedState.ON_GROUND:
            return True
        if self._landed is not LandedState.UNDEFINED:
            return False
        return not self._armed() or self._altitude() < GROUND_ALT_M

    def _mode(self, connected: bool) -> DroneMode:
        if self.state is LinkState.EMERGENCY:
            return DroneMode.EMERGENCY
        if not connected:
            return DroneMode.UNKNOWN
        if self.state in _TAKEOFF_STATES:
            return DroneMode.TAKING_OFF
        if self._on_ground():
            return DroneMode.LANDED
        if self._landed is LandedState.TAKEOFF:
            return DroneMode.TAKING_OFF
        if (self._landed is LandedState.LANDING or self.state is LinkState.LANDING
                or self._landing_mode()):
            return DroneMode.LANDING
        return DroneMode.FLYING if self._guided() else DroneMode.HOVERING

    def _update_status(self) -> None:
        connected = self._connected()
        self.status = VehicleStatus(self._mode(connected), self._battery, self.clock.now_s(),
                                    connected)

    # -- sending --------------------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        if self._chan is not None:
            self._chan.send(data, self.remote)
            self.stats.sent += 1

    async def _heartbeat_loop(self) -> None:
        ticker = Ticker(self.clock, HEARTBEAT_PERIOD_S)
        while True:
            self._send(self._mav.encode_heartbeat())
            await ticker.wait()

    def _stream(self, on: bool) -> None:
        if on and not self._streaming:
            self._streaming = True
            self._stream_since_s = self.clock.now_s()
            self._event("stream", "on")
            self._send_setpoint()
        elif not on and self._streaming:
            self._streaming = False
            self._event("stream", "off")

    async def _setpoint_loop(self) -> None:
        ticker = Ticker(self.clock, SETPOINT_PERIOD_S)
        while True:
            await ticker.wait()
            if self._streaming and not self._stream_paused:
                self._send_setpoint()

    def _setpoint(self) -> tuple[tuple[float, float, float], float]:
        st = self.state
        if st is LinkState.TAKING_OFF:
            return (0.0, 0.0, self._climb_vz), 0.0
        if st is LinkState.LANDING and self._land_by_velocity:
            return (0.0, 0.0, -LAND_FALLBACK_SPEED_MPS), 0.0
        if self._action is LinkAction.FLY and st in (LinkState.AIRBORNE, LinkState.FAILED):
            return self._fly
        return _ZERO

    def _send_setpoint(self) -> None:
        v_b, rate = self._setpoint()
        t = self.clock.now_s()
        try:
            data = self._mav.encode_velocity_body(v_b, rate, t)
        except MavlinkCodecError:
            self._warn(f"velocity {v_b}, {rate} cannot be sent: zero instead")
            data = self._mav.encode_velocity_body((0.0, 0.0, 0.0), 0.0, t)
        self._send(data)
        self.stats.setpoints += 1

    def on_pose(self, pose: BodyPose, t_s: float) -> None:
        self._pose_z = pose.p_w_m[2]
        if self._chan is None or not pose.tracking_valid:
            return
        try:
            data = self._mav.encode_att_pos_mocap(max(0.0, t_s), pose.p_w_m, pose.q_wb_xyzw)
        except MavlinkCodecError:
            self.stats.pose_errors += 1
            return
        self._send(data)
        self.stats.poses += 1

    # -- bookkeeping ----------------------------------------------------------------------
    def _set_state(self, state: LinkState) -> None:
        if state is not self.state:
            self.state = state
            self._event("state", state.value)
            self._update_status()

    def _event(self, kind: str, detail: str = "") -> None:
        self.events.append(LinkEvent(self.clock.now_s(), kind, detail))

    def _warn(self, message: str) -> None:
        _log.warning("MAVLink link: %s", message)
        self._event("warning", message)

    def _fail(self, error: LinkError) -> None:
        self.errors.append(error)
        _log.warning("MAVLink link: %s", error)
        self._event("error", str(error))
        if self.state is not LinkState.EMERGENCY:
            self._set_state(LinkState.FAILED)
