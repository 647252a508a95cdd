"""The simulated PX4 vehicle's MAVLink side: one UDP port, like PX4 SITL's offboard port.

It plays PX4's MAVLink module around a :class:`~mocapnav.sim.model.px4.Px4Vehicle`, with the
codec the link uses (protocols.md section 4; every byte through pymavlink):

- Telemetry goes to the address that last sent a datagram (nothing before the first one):
  HEARTBEAT at ``HEARTBEAT_HZ`` (PX4 autopilot, quadrotor, base_mode custom-mode + armed,
  custom_mode = the PX4 mode), LOCAL_POSITION_NED and ATTITUDE at ``TELEMETRY_HZ``;
  SYS_STATUS, EXTENDED_SYS_STATE and GLOBAL_POSITION_INT (around a fixed home) at
  ``STATUS_HZ``.
- Every COMMAND_LONG addressed to us is answered with one COMMAND_ACK: COMPONENT_ARM_DISARM,
  DO_SET_MODE (OFFBOARD, AUTO.LOITER, AUTO.TAKEOFF, AUTO.LAND), NAV_TAKEOFF, NAV_LAND,
  REQUEST_MESSAGE and REQUEST_AUTOPILOT_CAPABILITIES (then the message); any other command is
  UNSUPPORTED. The vehicle decides: OFFBOARD before the setpoint warm-up is
  TEMPORARILY_REJECTED, as on PX4.
- SET_POSITION_TARGET_LOCAL_NED with type_mask velocity + yaw rate in LOCAL_NED or a body
  frame is a velocity setpoint; any other mask or frame is counted and ignored (the simulated
  vehicle flies velocities only). ATT_POS_MOCAP / VISION_POSITION_ESTIMATE are counted and
  give the vehicle its position estimate (the arming check).
- Malformed datagrams are counted and dropped (a truncated frame does not poison the next
  datagram: MAVLink over UDP never splits a frame across datagrams); nothing crashes the task.

Not modelled: STATUSTEXT, parameters, missions, COMMAND_INT, timesync, signing.
"""

from __future__ import annotations

import asyncio
import math
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.aio.clock import Ticker
from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, Network
from mocapnav.codecs.mavlink import (
    FORCE_ARM_MAGIC,
    PX4_SITL_OFFBOARD_PORT,
    TYPE_MASK_VELOCITY_YAW_RATE,
    CommandLong,
    DatagramParser,
    Heartbeat,
    LandedState,
    MavCmd,
    MavlinkCodecError,
    MavResult,
    MocapPose,
    VehicleEndpoint,
    VelocitySetpoint,
    px4_custom_mode,
)
from mocapnav.sim.model.px4 import CommandReply, Px4Nav, Px4State, Px4Vehicle, Verdict
from mocapnav.sim.peer import SimPeer

TELEMETRY_HZ = 30.0
"""LOCAL_POSITION_NED and ATTITUDE rate (PX4's onboard-link default is 30-50 Hz)."""

HEARTBEAT_HZ = 1.0
"""The MAVLink heartbeat protocol: 1 Hz."""

STATUS_HZ = 5.0
"""SYS_STATUS, EXTENDED_SYS_STATE and GLOBAL_POSITION_INT: slow state, a few Hz is enough."""

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594
HOME_ALT_AMSL_M = 488.0
"""PX4 SITL's default home (Zurich); the world origin sits there for GLOBAL_POSITION_INT."""

EARTH_RADIUS_M = 6378137.0
"""Flat-earth conversion around home is exact enough for a room."""

PX4_FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255
"""AUTOPILOT_VERSION flight_sw_version: PX4 v1.14.0, release (type byte 255)."""

SIM_UID = 0x4D4F4341504E4156
"""AUTOPILOT_VERSION uid: "MOCAPNAV" in ASCII, so a ground station can tell the simulator."""

BATTERY_EMPTY_V, BATTERY_FULL_V = 10.5, 12.6
"""A 3S pack: SYS_STATUS voltage follows the remaining charge linearly between these."""

_VERDICT_RESULT = {
    Verdict.ACCEPTED: MavResult.ACCEPTED,
    Verdict.TEMPORARILY_REJECTED: MavResult.TEMPORARILY_REJECTED,
    Verdict.DENIED: MavResult.DENIED,
}
_VELOCITY_FRAMES = frozenset({1, 7, 8, 9, 12})   # LOCAL_NED, LOCAL_OFFSET_NED, BODY_*

_REQUESTABLE = {
    mavcommon.MAVLINK_MSG_ID_HEARTBEAT: "heartbeat",
    mavcommon.MAVLINK_MSG_ID_SYS_STATUS: "sys_status",
    mavcommon.MAVLINK_MSG_ID_ATTITUDE: "attitude",
    mavcommon.MAVLINK_MSG_ID_LOCAL_POSITION_NED: "local_position",
    mavcommon.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: "global_position",
    mavcommon.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: "extended_sys_state",
    mavcommon.MAVLINK_MSG_ID_AUTOPILOT_VERSION: "autopilot_version",
}


@dataclass
class EndpointStats:
    datagrams: int = 0
    malformed: int = 0           # datagrams with a bad, unknown or truncated frame
    not_for_us: int = 0          # commands/setpoints addressed to another system/component
    setpoints: int = 0           # velocity setpoints handed to the vehicle
    setpoints_ignored: int = 0   # position/acceleration targets: not simulated
    mocap_poses: int = 0
    commands: int = 0
    companion_heartbeats: int = 0
    ignored: int = 0             # other valid messages
    sent: int = 0
    refusals: list[tuple[float, int, str, str]] = field(default_factory=list)
    """(time s, MAV_CMD, MAV_RESULT name, reason) of every command not accepted."""


class MavlinkVehicleEndpoint:
    """Serves one :class:`Px4Vehicle` (the one ``peer.sim`` flies) on UDP ``host:port``.

    ``port`` may be 0 (ephemeral): :meth:`bind` first, then read :attr:`addr`. :meth:`run`
    binds if needed and serves until cancelled.
    """

    def __init__(self, peer: SimPeer, vehicle: Px4Vehicle, net: Network, host: str = LOOPBACK,
                 port: int = PX4_SITL_OFFBOARD_PORT, *, system_id: int = 1,
                 component_id: int = 1) -> None:
        if peer.sim.vehicle is not vehicle:
            raise ValueError("the endpoint must serve the vehicle the simulator flies "
                             "(peer.sim.vehicle)")
        self.peer = peer
        self.vehicle = vehicle
        self.net = net
        self.host = host
        self.port = port
        self.stats = EndpointStats()
        self._tx = VehicleEndpoint(system_id, component_id)
        self._parser = DatagramParser()
        self._chan: DatagramChannel | None = None
        self._remote: Addr | None = None
        self._contact = asyncio.Event()

    @property
    def addr(self) -> Addr:
        assert self._chan is not None, "bind() first"
        return self._chan.local_addr

    @property
    def remote(self) -> Addr | None:
        """Where telemetry goes: the sender of the last datagram (None before the first)."""
        return self._remote

    async def bind(self) -> Addr:
        if self._chan is None:
            self._chan = await self.net.datagram((self.host, self.port))
        return self._chan.local_addr

    async def run(self) -> None:
        await self.bind()
        assert self._chan is not None
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._rx_loop(self._chan), name="px4-mavlink-rx")
                tg.create_task(self._telemetry_loop(), name="px4-mavlink-tx")
        finally:
            self._chan.close()

    # -- receiving ------------------------------------------------------------------------
    def _now_sim_s(self) -> float:
        self.peer.catch_up()
        return self.peer.sim.t_s

    async def _rx_loop(self, chan: DatagramChannel) -> None:
        while True:
            data, sender = await chan.recv()
            self._remote = sender
            self._contact.set()
            self.stats.datagrams += 1
            events, junk = self._parser.feed(data)
            if junk:
                self.stats.malformed += 1
            for event in events:
                self._handle(event)

    def _for_us(self, target_system: int, target_component: int) -> bool:
        ok = (target_system in (0, self._tx.system_id)
              and target_component in (0, self._tx.component_id))
        if not ok:
            self.stats.not_for_us += 1
        return ok

    def _handle(self, event: object) -> None:
        match event:
            case VelocitySetpoint():
                if self._for_us(event.target_system, event.target_component):
                    self._on_setpoint(event)
            case CommandLong():
                if self._for_us(event.target_system, event.target_component):
                    self._on_command(event)
            case MocapPose():
                self.stats.mocap_poses += 1
                self.vehicle.receive_mocap(self._now_sim_s())
            case Heartbeat():
                self.stats.companion_heartbeats += 1
            case _:
                self.stats.ignored += 1

    def _on_setpoint(self, sp: VelocitySetpoint) -> None:
        if sp.type_mask != TYPE_MASK_VELOCITY_YAW_RATE or sp.frame not in _VELOCITY_FRAMES:
            self.stats.setpoints_ignored += 1
            return
        self.stats.setpoints += 1
        rate = sp.yaw_rate_radps
        self.vehicle.receive_velocity(self._now_sim_s(), v_w_mps=sp.v_w_mps, v_b_mps=sp.v_b_mps,
                                      yaw_rate_radps=rate)

    def _on_command(self, cmd: CommandLong) -> None:
        self.stats.commands += 1
        t = self._now_sim_s()
        then_send: str | None = None
        try:
            result, reason, then_send = self._execute(t, cmd)
        except (ValueError, OverflowError) as e:   # NaN/inf where an integer was expected
            result, reason = MavResult.DENIED, f"bad parameter: {e}"
        if result is not MavResult.ACCEPTED:
            self.stats.refusals.append((t, cmd.command, result.name, reason))
        self._send(self._tx.encode_command_ack(cmd.command, result,
                                               target_system=cmd.sys_id,
                                               target_component=cmd.comp_id))
        if then_send is not None:
            self._send_message(then_send)

    def _execute(self, t: float, cmd: CommandLong) -> tuple[MavResult, str, str | None]:
        v = self.vehicle
        p = cmd.params
        c = cmd.command
        reply: CommandReply
        if c == MavCmd.COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                reply = v.arm(t)
            elif p[0] == 0.0:
                reply = v.disarm(t, force=p[1] == FORCE_ARM_MAGIC)
            else:
                return MavResult.DENIED, f"param1 {p[0]} is neither 0 nor 1", None
        elif c == MavCmd.DO_SET_MODE:
            if not int(p[0]) & mavcommon.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MavResult.DENIED, "only custom (PX4) modes are simulated", None
            reply = self._set_mode(t, int(p[1]), int(p[2]))
        elif c == MavCmd.NAV_TAKEOFF:
            alt = p[6] - HOME_ALT_AMSL_M if math.isfinite(p[6]) else None
            reply = v.takeoff(t, alt)
        elif c == MavCmd.NAV_LAND:
            reply = v.land(t)
        elif c == MavCmd.REQUEST_MESSAGE:
            name = _REQUESTABLE.get(int(p[0]))
            if name is None:
                return MavResult.UNSUPPORTED, f"message {int(p[0])} not simulated", None
            return MavResult.ACCEPTED, "", name
        elif c == MavCmd.REQUEST_AUTOPILOT_CAPABILITIES:
            return MavResult.ACCEPTED, "", "autopilot_version"
        else:
            return MavResult.UNSUPPORTED, f"command {c} not simulated", None
        return _VERDICT_RESULT[reply.verdict], reply.reason, None

    def _set_mode(self, t: float, main: int, sub: int) -> CommandReply:
        v = self.vehicle
        nav = next((n for n in Px4Nav if n.value == (main, sub)), None)
        if nav is Px4Nav.OFFBOARD:
            return v.request_offboard(t)
        if nav is Px4Nav.LOITER:
            return v.hold(t)
        if nav is Px4Nav.LAND:
            return v.land(t)
        if nav is Px4Nav.TAKEOFF:
            return v.takeoff(t)
        return CommandReply(Verdict.DENIED, f"mode {main}.{sub} not simulated")

    # -- sending --------------------------------------------------------------------------
    def _send(self, data: bytes) -> None:
        if self._chan is not None and self._remote is not None:
            self._chan.send(data, self._remote)
            self.stats.sent += 1

    async def _telemetry_loop(self) -> None:
        await self._contact.wait()
        ticker = Ticker(self.peer.clock, 1.0 / TELEMETRY_HZ)
        per_heartbeat = round(TELEMETRY_HZ / HEARTBEAT_HZ)
        per_status = round(TELEMETRY_HZ / STATUS_HZ)
        n = 0
        while True:
            self._now_sim_s()
            if n % per_heartbeat == 0:
                self._send_message("heartbeat")
            self._send_message("local_position")
            self._send_message("attitude")
            if n % per_status == 0:
                self._send_message("sys_status")
                self._send_message("extended_sys_state")
                self._send_message("global_position")
            n += 1
            await ticker.wait()

    def _send_message(self, name: str) -> None:
        try:
            self._send(self._encode(name))
        except MavlinkCodecError:
            # a state the wire cannot carry (e.g. a diverged simulation): skip this one
            self.stats.ignored += 1

    def _encode(self, name: str) -> bytes:
        v = self.vehicle
        tx = self._tx
        t = self.peer.sim.t_s
        if name == "heartbeat":
            main, sub = v.nav.value
            status = (mavcommon.MAV_STATE_EMERGENCY if v.state is Px4State.FALLING else None)
            return tx.encode_heartbeat(px4_custom_mode(main, sub), v.armed, status)
        if name == "local_position":
            return tx.encode_local_position_ned(t, (v.x_w_m, v.y_w_m, v.z_w_m),
                                                (v.vx_w_mps, v.vy_w_mps, v.vz_w_mps))
        if name == "attitude":
            # FLU roll is + right side down; the model's roll_left is + left side down
            return tx.encode_attitude(t, -v.roll_left_rad, v.pitch_fwd_rad, v.yaw_w_rad,
                                      (0.0, 0.0, v.yaw_rate_radps))
        if name == "sys_status":
            pct = v.battery_pct
            volts = BATTERY_EMPTY_V + (BATTERY_FULL_V - BATTERY_EMPTY_V) * pct / 100.0
            return tx.encode_sys_status(round(pct), volts)
        if name == "extended_sys_state":
            return tx.encode_extended_sys_state(LandedState(int(v.landed_state)))
        if name == "global_position":
            lat = HOME_LAT_DEG + math.degrees(v.y_w_m / EARTH_RADIUS_M)
            lon = HOME_LON_DEG + math.degrees(
                v.x_w_m / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))))
            return tx.encode_global_position_int(t, lat, lon, HOME_ALT_AMSL_M + v.z_w_m, v.z_w_m,
                                                 (v.vx_w_mps, v.vy_w_mps, v.vz_w_mps), v.yaw_w_rad)
        if name == "autopilot_version":
            return tx.encode_autopilot_version(PX4_FLIGHT_SW_VERSION, SIM_UID)
        raise AssertionError(name)
