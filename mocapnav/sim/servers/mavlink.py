"""The simulated vehicle's MAVLink side: one UDP port, as PX4 SITL (or ArduCopter SITL) is
seen by ground stations and offboard APIs.

It plays the autopilot's MAVLink module and estimator around a
:class:`~mocapnav.sim.model.px4.Px4Vehicle` (``flavour="px4"``) or an
:class:`~mocapnav.sim.model.ardupilot.ArduCopterVehicle` (``flavour="ardupilot"``), with the
codec the link uses (docs/protocols.md section 4; every byte through pymavlink):

- Who hears it: the configured ``destinations`` from the start, unprompted (PX4 SITL's
  127.0.0.1:14540 offboard API and 127.0.0.1:14550 ground station by default), and every
  client that has sent us a datagram (up to ``MAX_CLIENTS``; one silent for
  ``CLIENT_TIMEOUT_S`` is forgotten). Streams and STATUSTEXT go to all of them; the answer to
  a request (COMMAND_ACK, PARAM_VALUE of a read or list, TIMESYNC, PING, a requested message)
  to the requester.
- Streams (rates in :data:`DEFAULT_RATES_HZ`, each changed by MAV_CMD_SET_MESSAGE_INTERVAL):
  HEARTBEAT (quadrotor; PX4 custom mode main << 16 | sub << 24, or the ArduCopter mode number),
  LOCAL_POSITION_NED and GLOBAL_POSITION_INT (only while the estimator has a position, the
  global one only with a global origin), ATTITUDE, ATTITUDE_QUATERNION, SYS_STATUS (sensor
  present/enabled/health bits, MAV_SYS_STATUS_PREARM_CHECK healthy when arming would pass,
  battery), BATTERY_STATUS, EXTENDED_SYS_STATE, HOME_POSITION (once home is known).
- Commands (one COMMAND_ACK each): COMPONENT_ARM_DISARM, DO_SET_MODE (PX4: OFFBOARD, POSCTL,
  AUTO.LOITER, AUTO.TAKEOFF, AUTO.LAND; ArduCopter: STABILIZE, GUIDED, LOITER, RTL, LAND,
  BRAKE), NAV_TAKEOFF (PX4: param7 AMSL, NaN: MIS_TAKEOFF_ALT; ArduCopter: metres above
  home, in GUIDED), NAV_LAND, REQUEST_MESSAGE, GET_HOME_POSITION, SET_MESSAGE_INTERVAL,
  REQUEST_AUTOPILOT_CAPABILITIES; others UNSUPPORTED.
- Parameters: PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET answered with PARAM_VALUE
  from a small table of the autopilot's real names and types (:data:`PX4_PARAMS`,
  :data:`ARDUPILOT_PARAMS`); several drive the model (MIS_TAKEOFF_ALT the takeoff altitude,
  MPC_XY_VEL_MAX the speed limit, COM_OF_LOSS_T the offboard loss time, ...). Integers are
  encoded bytewise for PX4 and cast for ArduPilot, as AUTOPILOT_VERSION announces
  (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE / _C_CAST) and MAVSDK expects.
- SET_POSITION_TARGET_LOCAL_NED: velocity (+ yaw or yaw rate), position (+ yaw or yaw
  rate) and position + velocity feed-forward. PX4 takes LOCAL_NED and BODY_NED (velocity
  only; the yaw stays absolute), as its mavlink_receiver does; ArduCopter LOCAL_NED,
  LOCAL_OFFSET_NED, BODY_NED and BODY_OFFSET_NED (body yaw relative), in GUIDED only. Other
  masks and frames are counted and ignored.
- External position: VISION_POSITION_ESTIMATE and ODOMETRY (frame LOCAL_NED or LOCAL_FRD;
  PX4 fuses estimator types VISION, VIO and UNKNOWN) give the vehicle its position (the
  estimate it reports is the model's truth while they keep arriving: older than
  ``mocap_timeout_s``, 0.5 s, the position is invalid, and in the air the failsafe descends
  (PX4) or switches to LAND (ArduCopter)). ATT_POS_MOCAP and ODOMETRY of estimator type
  MOCAP are counted but not fused by PX4 (its receiver routes them to
  ``vehicle_mocap_odometry``, which EKF2 up to v1.15 does not read) unless
  ``fuse_att_pos_mocap``; ArduPilot fuses all three (VISO_TYPE 1).
- SET_GPS_GLOBAL_ORIGIN sets the origin (ArduCopter: once, needed to arm in GUIDED) and is
  answered with GPS_GLOBAL_ORIGIN; TIMESYNC requests (tc1 0) are answered with our boot time
  in ns; PING requests are echoed.
- STATUSTEXT carries what the autopilot prints: arming and its denials, failsafes, mode
  and takeoff refusals (the texts follow PX4's and ArduPilot's, not verbatim for PX4).
- Malformed datagrams are counted and dropped; nothing crashes the task.

Not modelled: missions, COMMAND_INT, signing, PARAM_EXT, RC.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, Network
from mocapnav.codecs.mavlink import (
    FORCE_ARM_MAGIC,
    PX4_SITL_OFFBOARD_PORT,
    CommandLong,
    DatagramParser,
    Heartbeat,
    LandedState,
    MavCmd,
    MavlinkCodecError,
    MavResult,
    MocapPose,
    Odometry,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    Ping,
    SetGpsGlobalOrigin,
    TimeSync,
    VehicleEndpoint,
    VelocitySetpoint,
    param_from_wire,
    px4_custom_mode,
)
from mocapnav.core.frames import body_to_world_xy, wrap_to_pi
from mocapnav.core.schedule import next_due_s
from mocapnav.sim.model import ardupilot as apm
from mocapnav.sim.model.px4 import CommandReply, Px4Nav, Px4State, Px4Vehicle, Verdict
from mocapnav.sim.peer import SimPeer

PX4_SITL_API_PORT = 14540
"""PX4 SITL streams unprompted to the offboard API (MAVSDK, MAVROS) on this port..."""
GCS_PORT = 14550
"""... and to the ground station (QGroundControl) on this one."""
DEFAULT_DESTINATIONS: tuple[Addr, ...] = ((LOOPBACK, PX4_SITL_API_PORT), (LOOPBACK, GCS_PORT))

CLIENT_TIMEOUT_S = 5.0
"""A client silent this long is forgotten (MAVLink's heartbeat timeout is a few seconds)."""

MAX_CLIENTS = 8
"""Clients served at once; a new one beyond this replaces the longest-silent."""

TELEMETRY_HZ = 30.0
"""LOCAL_POSITION_NED and ATTITUDE rate (PX4's onboard-link default is 30-50 Hz)."""

HEARTBEAT_HZ = 1.0
"""The MAVLink heartbeat protocol: 1 Hz."""

STATUS_HZ = 5.0
"""SYS_STATUS, EXTENDED_SYS_STATE and GLOBAL_POSITION_INT: slow state, a few Hz is enough."""

MAX_SLEEP_S = 0.05
"""The stream loop wakes at least this often (a changed interval takes effect within it)."""

HOME_LAT_DEG = 47.397742
HOME_LON_DEG = 8.545594
HOME_ALT_AMSL_M = 488.0
"""PX4 SITL's default home (Zurich); the PX4 flavour's default global origin."""
PX4_SITL_ORIGIN = (HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_AMSL_M)

EARTH_RADIUS_M = 6378137.0
"""Flat-earth conversion around the origin is exact enough for a room."""

PX4_FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255
"""AUTOPILOT_VERSION flight_sw_version: PX4 v1.14.0, release (type byte 255)."""
ARDUCOPTER_FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (7 << 8) | 255
"""ArduCopter 4.5.7, release."""

SIM_UID = 0x4D4F4341504E4156
"""AUTOPILOT_VERSION uid: "MOCAPNAV" in ASCII, so a ground station can tell the simulator."""

BATTERY_EMPTY_V, BATTERY_FULL_V = 10.5, 12.6
"""A 3S pack: the voltage follows the remaining charge linearly between these."""
HOVER_CURRENT_A = 12.0
"""What a ~1.5 kg quadrotor draws in flight; 0.5 A disarmed."""

_CAPS_COMMON = (mavcommon.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavcommon.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavcommon.MAV_PROTOCOL_CAPABILITY_COMMAND_INT)
PX4_CAPABILITIES = _CAPS_COMMON | mavcommon.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
ARDUPILOT_CAPABILITIES = _CAPS_COMMON | mavcommon.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST

_VERDICT_RESULT = {
    Verdict.ACCEPTED: MavResult.ACCEPTED,
    Verdict.TEMPORARILY_REJECTED: MavResult.TEMPORARILY_REJECTED,
    Verdict.DENIED: MavResult.DENIED,
    Verdict.FAILED: MavResult.FAILED,
}

_M = mavcommon
MSG_HEARTBEAT = _M.MAVLINK_MSG_ID_HEARTBEAT
MSG_SYS_STATUS = _M.MAVLINK_MSG_ID_SYS_STATUS
MSG_ATTITUDE = _M.MAVLINK_MSG_ID_ATTITUDE
MSG_ATTITUDE_QUATERNION = _M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION
MSG_LOCAL_POSITION_NED = _M.MAVLINK_MSG_ID_LOCAL_POSITION_NED
MSG_GLOBAL_POSITION_INT = _M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
MSG_EXTENDED_SYS_STATE = _M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE
MSG_BATTERY_STATUS = _M.MAVLINK_MSG_ID_BATTERY_STATUS
MSG_HOME_POSITION = _M.MAVLINK_MSG_ID_HOME_POSITION
MSG_GPS_GLOBAL_ORIGIN = _M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN
MSG_AUTOPILOT_VERSION = _M.MAVLINK_MSG_ID_AUTOPILOT_VERSION

DEFAULT_RATES_HZ: dict[int, float] = {
    MSG_HEARTBEAT: HEARTBEAT_HZ,
    MSG_LOCAL_POSITION_NED: TELEMETRY_HZ,
    MSG_ATTITUDE: TELEMETRY_HZ,
    MSG_ATTITUDE_QUATERNION: 10.0,
    MSG_SYS_STATUS: STATUS_HZ,
    MSG_EXTENDED_SYS_STATE: STATUS_HZ,
    MSG_GLOBAL_POSITION_INT: STATUS_HZ,
    MSG_BATTERY_STATUS: 1.0,
    MSG_HOME_POSITION: 0.5,
}
"""Streams and their default rates (Hz); SET_MESSAGE_INTERVAL may add others it can encode."""

_REQUESTABLE = frozenset({*DEFAULT_RATES_HZ, MSG_GPS_GLOBAL_ORIGIN, MSG_AUTOPILOT_VERSION})

_S = mavcommon
_SENSORS_PRESENT = (_S.MAV_SYS_STATUS_SENSOR_3D_GYRO | _S.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                    | _S.MAV_SYS_STATUS_SENSOR_3D_MAG | _S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
                    | _S.MAV_SYS_STATUS_SENSOR_VISION_POSITION | _S.MAV_SYS_STATUS_AHRS
                    | _S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | _S.MAV_SYS_STATUS_SENSOR_BATTERY
                    | _S.MAV_SYS_STATUS_PREARM_CHECK)
_ALWAYS_HEALTHY = _SENSORS_PRESENT & ~(_S.MAV_SYS_STATUS_SENSOR_VISION_POSITION
                                      | _S.MAV_SYS_STATUS_PREARM_CHECK)

_INT32, _REAL32 = _M.MAV_PARAM_TYPE_INT32, _M.MAV_PARAM_TYPE_REAL32
_INT8, _INT16 = _M.MAV_PARAM_TYPE_INT8, _M.MAV_PARAM_TYPE_INT16


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One autopilot parameter: name, MAV_PARAM_TYPE, and how it reads and drives the model
    (``field`` of :class:`~mocapnav.sim.model.px4.Px4Params`, times ``scale`` = the
    parameter's unit; None: a plain stored value with ``default``)."""

    name: str
    param_type: int
    default: float = 0.0
    field: str | None = None
    scale: float = 1.0


PX4_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("COM_ARM_WO_GPS", _INT32, 1),
    ParamSpec("COM_DISARM_LAND", _REAL32, field="disarm_after_landing_s"),
    ParamSpec("COM_DISARM_PRFLT", _REAL32, field="disarm_preflight_s"),
    ParamSpec("COM_OBL_RC_ACT", _INT32, field="offboard_loss_lands"),   # 4 Land, 5 Hold
    ParamSpec("COM_OF_LOSS_T", _REAL32, field="offboard_loss_s"),
    ParamSpec("COM_RC_IN_MODE", _INT32, 4),                             # 4: no RC
    ParamSpec("EKF2_EV_CTRL", _INT32, 15),                              # hpos|vpos|vel|yaw
    ParamSpec("EKF2_EV_DELAY", _REAL32, 0.0),
    ParamSpec("EKF2_HGT_REF", _INT32, 3),                               # 3: vision
    ParamSpec("MC_YAWRATE_MAX", _REAL32, field="yaw_rate_max_radps", scale=math.pi / 180),
    ParamSpec("MIS_TAKEOFF_ALT", _REAL32, field="takeoff_altitude_m"),
    ParamSpec("MPC_LAND_SPEED", _REAL32, field="land_speed_mps"),
    ParamSpec("MPC_TKO_SPEED", _REAL32, field="takeoff_speed_mps"),
    ParamSpec("MPC_XY_VEL_MAX", _REAL32, field="v_max_xy_mps"),
    ParamSpec("MPC_Z_VEL_MAX_DN", _REAL32, field="v_max_down_mps"),
    ParamSpec("MPC_Z_VEL_MAX_UP", _REAL32, field="v_max_up_mps"),
    ParamSpec("MAV_SYS_ID", _INT32, 1),
    ParamSpec("SYS_AUTOSTART", _INT32, 4001),                           # SITL x500
)
"""A small, real PX4 parameter table (names, types and units as PX4 v1.14 has them)."""

ARDUPILOT_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("ARMING_CHECK", _INT32, 1),
    ParamSpec("DISARM_DELAY", _INT8, field="disarm_preflight_s"),
    ParamSpec("EK3_SRC1_POSXY", _INT8, 6),                              # 6: ExternalNav
    ParamSpec("EK3_SRC1_POSZ", _INT8, 6),
    ParamSpec("EK3_SRC1_VELXY", _INT8, 6),
    ParamSpec("EK3_SRC1_YAW", _INT8, 6),
    ParamSpec("FRAME_CLASS", _INT8, 1),
    ParamSpec("GUID_TIMEOUT", _REAL32, field="offboard_loss_s"),
    ParamSpec("LAND_SPEED", _INT16, field="land_speed_mps", scale=0.01),    # cm/s
    ParamSpec("PILOT_TKOFF_ALT", _REAL32, field="takeoff_altitude_m", scale=0.01),  # cm
    ParamSpec("SYSID_THISMAV", _INT16, 1),
    ParamSpec("VISO_TYPE", _INT8, 1),                                   # 1: MAVLink
    ParamSpec("WPNAV_SPEED", _REAL32, field="v_max_xy_mps", scale=0.01),
    ParamSpec("WPNAV_SPEED_DN", _REAL32, field="v_max_down_mps", scale=0.01),
    ParamSpec("WPNAV_SPEED_UP", _REAL32, field="v_max_up_mps", scale=0.01),
)
"""A small, real ArduCopter parameter table (4.5 names, types and units)."""

_TM = 0x0007, 0x0038, 0x01C0   # position, velocity, acceleration bits of the type_mask
_YAW_IGNORE, _YAW_RATE_IGNORE, _FORCE = 0x0400, 0x0800, 0x0200
_PX4_FRAMES = frozenset({_M.MAV_FRAME_LOCAL_NED, _M.MAV_FRAME_BODY_NED})
_APM_FRAMES = frozenset({_M.MAV_FRAME_LOCAL_NED, _M.MAV_FRAME_LOCAL_OFFSET_NED,
                         _M.MAV_FRAME_BODY_NED, _M.MAV_FRAME_BODY_OFFSET_NED})
_BODY = frozenset({_M.MAV_FRAME_BODY_NED, _M.MAV_FRAME_BODY_OFFSET_NED})
_PX4_FUSED_ESTIMATORS = frozenset({_M.MAV_ESTIMATOR_TYPE_UNKNOWN, _M.MAV_ESTIMATOR_TYPE_VISION,
                                   _M.MAV_ESTIMATOR_TYPE_VIO})


@dataclass
class EndpointStats:
    datagrams: int = 0
    malformed: int = 0           # datagrams with a bad, unknown or truncated frame
    not_for_us: int = 0          # commands/setpoints addressed to another system/component
    setpoints: int = 0           # setpoints handed to the vehicle
    setpoints_ignored: int = 0   # masks, frames or modes the autopilot would not fly
    mocap_poses: int = 0         # every external pose (ATT_POS_MOCAP, VISION_..., ODOMETRY)
    att_pos_mocap: int = 0
    vision_poses: int = 0        # VISION_POSITION_ESTIMATE
    odometry: int = 0
    fused: int = 0               # external poses the estimator took
    commands: int = 0
    companion_heartbeats: int = 0
    params_set: int = 0
    timesyncs: int = 0
    ignored: int = 0             # other valid messages
    sent: int = 0
    statustexts: list[str] = field(default_factory=list)
    refusals: list[tuple[float, int, str, str]] = field(default_factory=list)
    """(time s, MAV_CMD, MAV_RESULT name, reason) of every command not accepted."""


class MavlinkVehicleEndpoint:
    """Serves one simulated vehicle (the one ``peer.sim`` flies) on UDP ``host:port``.

    ``port`` may be 0 (ephemeral): :meth:`bind` first, then read :attr:`addr`. :meth:`run`
    binds if needed and serves until cancelled. Keywords: ``flavour`` "px4" or "ardupilot"
    (the vehicle must then be an :class:`~mocapnav.sim.model.ardupilot.ArduCopterVehicle`);
    ``destinations`` the addresses streamed to unprompted (``()``: none, only clients);
    ``fuse_att_pos_mocap`` lets PX4 fuse ATT_POS_MOCAP / ODOMETRY-MOCAP (the pre-issue-10
    behaviour); ``position_loss_failsafe`` the in-air failsafe on a stale position; ``origin``
    the PX4 flavour's global origin (lat deg, lon deg, m AMSL; None: none until
    SET_GPS_GLOBAL_ORIGIN; ArduCopter always starts without one).
    """

    def __init__(self, peer: SimPeer, vehicle: Px4Vehicle, net: Network, host: str = LOOPBACK,
                 port: int = PX4_SITL_OFFBOARD_PORT, *, system_id: int = 1,
                 component_id: int = 1, flavour: str = "px4",
                 destinations: Iterable[Addr] = DEFAULT_DESTINATIONS,
                 fuse_att_pos_mocap: bool = False, position_loss_failsafe: bool = True,
                 origin: tuple[float, float, float] | None = PX4_SITL_ORIGIN) -> None:
        if peer.sim.vehicle is not vehicle:
            raise ValueError("the endpoint must serve the vehicle the simulator flies "
                             "(peer.sim.vehicle)")
        if flavour not in ("px4", "ardupilot"):
            raise ValueError(f"flavour: expected 'px4' or 'ardupilot', got {flavour!r}")
        self.apm = flavour == "ardupilot"
        if self.apm and not isinstance(vehicle, apm.ArduCopterVehicle):
            raise ValueError("flavour 'ardupilot' needs an ArduCopterVehicle")
        self.flavour = flavour
        self.peer = peer
        self.vehicle = vehicle
        self.net = net
        self.host = host
        self.port = port
        self.destinations = tuple((str(h), int(p)) for h, p in destinations)
        self.fuse_att_pos_mocap = fuse_att_pos_mocap
        self.stats = EndpointStats()
        autopilot = (mavcommon.MAV_AUTOPILOT_ARDUPILOTMEGA if self.apm
                     else mavcommon.MAV_AUTOPILOT_PX4)
        self._tx = VehicleEndpoint(system_id, component_id, autopilot=autopilot)
        self._parser = DatagramParser()
        self._chan: DatagramChannel | None = None
        self._remote: Addr | None = None
        self._clients: dict[Addr, float] = {}
        self._rates_hz = dict(DEFAULT_RATES_HZ)
        self._next_s: dict[int, float] = {}
        self._specs = {s.name: s for s in (ARDUPILOT_PARAMS if self.apm else PX4_PARAMS)}
        self._names = sorted(self._specs)
        self._stored = {s.name: float(s.default) for s in self._specs.values() if not s.field}
        self._origin = None if self.apm else origin
        self._home: tuple[float, float, float] | None = None   # world ENU m
        vehicle.set_params(position_loss_failsafe=position_loss_failsafe)

    @property
    def addr(self) -> Addr:
        assert self._chan is not None, "bind() first"
        return self._chan.local_addr

    @property
    def remote(self) -> Addr | None:
        """The sender of the last datagram (None before the first)."""
        return self._remote

    @property
    def clients(self) -> list[Addr]:
        """The clients currently served (besides :attr:`destinations`)."""
        return list(self._clients)

    @property
    def origin(self) -> tuple[float, float, float] | None:
        v = self.vehicle
        return v.origin if isinstance(v, apm.ArduCopterVehicle) else self._origin

    def rate_hz(self, msg_id: int) -> float:
        """The current stream rate of ``msg_id`` (0: not streamed)."""
        return self._rates_hz.get(msg_id, 0.0)

    async def bind(self) -> Addr:
        if self._chan is None:
            self._chan = await self.net.datagram((self.host, self.port))
        return self._chan.local_addr

    async def run(self) -> None:
        await self.bind()
        assert self._chan is not None
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._rx_loop(self._chan), name=f"{self.flavour}-mavlink-rx")
                tg.create_task(self._telemetry_loop(), name=f"{self.flavour}-mavlink-tx")
        finally:
            self._chan.close()

    # -- receiving ------------------------------------------------------------------------
    def _now_sim_s(self) -> float:
        self.peer.catch_up()
        return self.peer.sim.t_s

    def _heard(self, sender: Addr) -> None:
        now = self.peer.clock.now_s()
        self._remote = sender
        if sender not in self._clients and len(self._clients) >= MAX_CLIENTS:
            del self._clients[min(self._clients, key=self._clients.__getitem__)]
        new = sender not in self._clients
        self._clients[sender] = now
        if new and sender not in self.destinations:
            self._send_message(MSG_HEARTBEAT, [sender])   # a new client need not wait 1 s

    async def _rx_loop(self, chan: DatagramChannel) -> None:
        while True:
            data, sender = await chan.recv()
            self._heard(sender)
            self.stats.datagrams += 1
            events, junk = self._parser.feed(data)
            if junk:
                self.stats.malformed += 1
            for event in events:
                self._handle(event, sender)
            self._flush_notices()

    def _for_us(self, target_system: int, target_component: int) -> bool:
        ok = (target_system in (0, self._tx.system_id)
              and target_component in (0, self._tx.component_id))
        if not ok:
            self.stats.not_for_us += 1
        return ok

    def _handle(self, event: object, sender: Addr) -> None:
        match event:
            case VelocitySetpoint():
                if self._for_us(event.target_system, event.target_component):
                    self._on_setpoint(event)
            case CommandLong():
                if self._for_us(event.target_system, event.target_component):
                    self._on_command(event, sender)
            case MocapPose():
                self.stats.mocap_poses += 1
                if event.source == "ATT_POS_MOCAP":
                    self.stats.att_pos_mocap += 1
                    self._fuse(self.apm or self.fuse_att_pos_mocap)
                else:
                    self.stats.vision_poses += 1
                    self._fuse(self._vision_enabled())
            case Odometry():
                self.stats.mocap_poses += 1
                self.stats.odometry += 1
                usable = event.p_w_m is not None and all(math.isfinite(c) for c in event.p_w_m)
                kind_ok = (self.apm or event.estimator_type in _PX4_FUSED_ESTIMATORS
                           or (event.estimator_type == _M.MAV_ESTIMATOR_TYPE_MOCAP
                               and self.fuse_att_pos_mocap))
                self._fuse(usable and kind_ok and self._vision_enabled())
            case ParamRequestList():
                if self._for_us(event.target_system, event.target_component):
                    for i, name in enumerate(self._names):
                        self._send_param(name, i, [sender])
            case ParamRequestRead():
                if self._for_us(event.target_system, event.target_component):
                    name = (self._names[event.param_index]
                            if 0 <= event.param_index < len(self._names) else event.param_id)
                    if name in self._specs:
                        self._send_param(name, self._names.index(name), [sender])
            case ParamSet():
                if self._for_us(event.target_system, event.target_component):
                    self._on_param_set(event)
            case TimeSync():
                if event.tc1_ns == 0:
                    self.stats.timesyncs += 1
                    now_ns = round(self._now_sim_s() * 1e9)
                    self._send(self._tx.encode_timesync(now_ns, event.ts1_ns), [sender])
            case Ping():
                if event.target_system == 0 and event.target_component == 0:
                    self._send(self._tx.encode_ping(event.time_usec, event.seq, event.sys_id,
                                                    event.comp_id), [sender])
            case SetGpsGlobalOrigin():
                if event.target_system == self._tx.system_id:
                    self._on_set_origin(event)
                self._send_message(MSG_GPS_GLOBAL_ORIGIN, [sender])
            case Heartbeat():
                self.stats.companion_heartbeats += 1
            case _:
                self.stats.ignored += 1

    def _vision_enabled(self) -> bool:
        if self.apm:
            return self._stored.get("VISO_TYPE", 1) != 0
        return int(self._stored.get("EKF2_EV_CTRL", 15)) & 0x3 != 0   # horizontal/vertical pos

    def _fuse(self, fused: bool) -> None:
        if not fused:
            return
        t = self._now_sim_s()
        self.stats.fused += 1
        self.vehicle.receive_vision(t)
        if self._home is None and self.origin is not None:
            self._set_home()

    def _set_home(self) -> None:
        v = self.vehicle
        self._home = (v.x_w_m, v.y_w_m, max(0.0, v.z_w_m))

    def _on_set_origin(self, ev: SetGpsGlobalOrigin) -> None:
        v = self.vehicle
        t = self._now_sim_s()
        if isinstance(v, apm.ArduCopterVehicle):
            if v.set_origin(t, ev.lat_deg, ev.lon_deg, ev.alt_m):
                self._set_home()
        elif not v.armed and all(math.isfinite(c) for c in (ev.lat_deg, ev.lon_deg, ev.alt_m)):
            self._origin = (ev.lat_deg, ev.lon_deg, ev.alt_m)
            self._set_home()

    # -- setpoints ------------------------------------------------------------------------
    def _on_setpoint(self, sp: VelocitySetpoint) -> None:
        mask = sp.type_mask
        use_p = mask & _TM[0] == 0
        use_v = mask & _TM[1] == 0
        use_a = mask & _TM[2] != _TM[2]
        frames = _APM_FRAMES if self.apm else _PX4_FRAMES
        body = sp.frame in _BODY
        partial = mask & _TM[0] not in (0, _TM[0]) or mask & _TM[1] not in (0, _TM[1])
        if (sp.frame not in frames or partial or (use_a and mask & _FORCE)
                or not (use_p or use_v) or (use_a and not (use_p or use_v))):
            self.stats.setpoints_ignored += 1
            return
        if not self.apm and body:
            use_p = False                 # PX4 ignores a position in BODY_NED
            if not use_v:
                self.stats.setpoints_ignored += 1
                return
        v = self.vehicle
        t = self._now_sim_s()
        yaw = math.nan
        if not mask & _YAW_IGNORE:
            if body and self.apm:
                yaw = wrap_to_pi(v.yaw_w_rad + sp.yaw_w_rad)          # relative
            elif body:
                yaw = wrap_to_pi(math.pi / 2 + sp.yaw_w_rad)          # PX4: absolute NED yaw
            else:
                yaw = sp.yaw_w_rad
        rate = 0.0 if mask & _YAW_RATE_IGNORE else sp.yaw_rate_radps
        vel = (0.0, 0.0, 0.0)
        if use_v:
            if body:
                assert sp.v_b_mps is not None
                bx, by, bz = sp.v_b_mps
                wx, wy = body_to_world_xy(bx, by, v.yaw_w_rad)
                vel = (wx, wy, bz)
            else:
                assert sp.v_w_mps is not None
                vel = sp.v_w_mps
        self.stats.setpoints += 1
        if not use_p:
            v.receive_velocity(t, v_w_mps=vel, yaw_rate_radps=rate, yaw_w_rad=yaw)
            return
        assert sp.p_w_m is not None
        px, py, pz = sp.p_w_m
        if body:
            px, py = body_to_world_xy(px, py, v.yaw_w_rad)
        if sp.frame != _M.MAV_FRAME_LOCAL_NED:           # offsets from where it is
            px, py, pz = px + v.x_w_m, py + v.y_w_m, pz + v.z_w_m
        v.receive_position(t, (px, py, pz), v_ff_w_mps=vel, yaw_w_rad=yaw, yaw_rate_radps=rate)

    # -- parameters -----------------------------------------------------------------------
    def param_value(self, name: str) -> float:
        """The parameter's current value in its own unit."""
        spec = self._specs[name]
        if spec.field is None:
            return self._stored[name]
        raw = getattr(self.vehicle.p, spec.field)
        if spec.field == "offboard_loss_lands":
            return 4.0 if raw else 5.0
        return float(raw) / spec.scale

    def _send_param(self, name: str, index: int, to: list[Addr] | None) -> None:
        spec = self._specs[name]
        value = self.param_value(name)
        if spec.param_type != _REAL32:
            value = float(round(value))
        self._send(self._tx.encode_param_value(name, value, spec.param_type, len(self._names),
                                               index, bytewise=not self.apm), to)

    def _on_param_set(self, ev: ParamSet) -> None:
        spec = self._specs.get(ev.param_id)
        if spec is None:
            return                                   # PX4 and ArduPilot stay silent
        value = float(param_from_wire(ev.value, spec.param_type, bytewise=not self.apm))
        if math.isfinite(value):
            try:
                if spec.field is None:
                    self._stored[spec.name] = value
                elif spec.field == "offboard_loss_lands":
                    self.vehicle.set_params(offboard_loss_lands=round(value) == 4)
                else:
                    self.vehicle.set_params(**{spec.field: value * spec.scale})
                self.stats.params_set += 1
            except (ValueError, TypeError):
                pass                                  # out of range: the old value stands
        self._send_param(spec.name, self._names.index(spec.name), None)   # to everyone

    # -- commands -------------------------------------------------------------------------
    def _on_command(self, cmd: CommandLong, sender: Addr) -> None:
        self.stats.commands += 1
        t = self._now_sim_s()
        then_send: int | None = None
        try:
            result, reason, then_send = self._execute(t, cmd)
        except (ValueError, OverflowError) as e:   # NaN/inf where an integer was expected
            result, reason = MavResult.DENIED, f"bad parameter: {e}"
        if result is not MavResult.ACCEPTED:
            self.stats.refusals.append((t, cmd.command, result.name, reason))
        self._send(self._tx.encode_command_ack(cmd.command, result, target_system=cmd.sys_id,
                                               target_component=cmd.comp_id), [sender])
        if then_send is not None:
            self._send_message(then_send, [sender])

    def _execute(self, t: float, cmd: CommandLong) -> tuple[MavResult, str, int | None]:
        v = self.vehicle
        p = cmd.params
        c = cmd.command
        reply: CommandReply
        if c == MavCmd.COMPONENT_ARM_DISARM:
            if p[0] == 1.0:
                was = v.armed
                reply = v.arm(t)
                if reply.accepted and not was and self.origin is not None:
                    self._set_home()              # both autopilots set home on arming
            elif p[0] == 0.0:
                reply = v.disarm(t, force=p[1] == FORCE_ARM_MAGIC)
            else:
                return MavResult.DENIED, f"param1 {p[0]} is neither 0 nor 1", None
        elif c == MavCmd.DO_SET_MODE:
            if not int(p[0]) & mavcommon.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MavResult.DENIED, "only custom modes are simulated", None
            reply = self._set_mode(t, int(p[1]), int(p[2]))
        elif c == MavCmd.NAV_TAKEOFF:
            reply = v.takeoff(t, self._takeoff_altitude(p[6]))
        elif c == MavCmd.NAV_LAND:
            reply = v.land(t)
        elif c in (MavCmd.REQUEST_MESSAGE, MavCmd.GET_HOME_POSITION):
            msg_id = int(p[0]) if c == MavCmd.REQUEST_MESSAGE else MSG_HOME_POSITION
            if msg_id not in _REQUESTABLE:
                return MavResult.UNSUPPORTED, f"message {msg_id} not simulated", None
            if not self._available(msg_id):
                return MavResult.FAILED, f"message {msg_id} not available yet", None
            return MavResult.ACCEPTED, "", msg_id
        elif c == MavCmd.SET_MESSAGE_INTERVAL:
            return self._set_interval(t, int(p[0]), p[1])
        elif c == MavCmd.REQUEST_AUTOPILOT_CAPABILITIES:
            return MavResult.ACCEPTED, "", MSG_AUTOPILOT_VERSION
        else:
            return MavResult.UNSUPPORTED, f"command {c} not simulated", None
        result = _VERDICT_RESULT[reply.verdict]
        if self.apm and result is not MavResult.ACCEPTED:
            result = MavResult.FAILED                # ArduPilot answers FAILED to a refusal
        return result, reply.reason, None

    def _takeoff_altitude(self, param7: float) -> float | None:
        if not math.isfinite(param7):
            return None
        if self.apm:
            return param7                            # ArduCopter: metres above home
        origin = self.origin
        if origin is None:
            return None                              # PX4 without an origin: MIS_TAKEOFF_ALT
        return param7 - origin[2]                    # PX4: AMSL

    def _set_interval(self, t: float, msg_id: int, interval_us: float
                      ) -> tuple[MavResult, str, int | None]:
        if msg_id not in _REQUESTABLE or msg_id == MSG_AUTOPILOT_VERSION:
            return MavResult.UNSUPPORTED, f"message {msg_id} not simulated", None
        if interval_us == 0:
            rate = DEFAULT_RATES_HZ.get(msg_id, 0.0)
        elif interval_us < 0:
            rate = 0.0
        else:
            rate = min(1e6 / interval_us, 100.0)      # one loop tick per stream at most
        self._rates_hz[msg_id] = rate
        self._next_s[msg_id] = self.peer.clock.now_s()
        return MavResult.ACCEPTED, "", None

    def _set_mode(self, t: float, main: int, sub: int) -> CommandReply:
        v = self.vehicle
        if isinstance(v, apm.ArduCopterVehicle):
            return v.set_mode(t, main)               # param2 is the Copter mode number
        nav = next((n for n in Px4Nav if n.value == (main, sub)), None)
        if nav is Px4Nav.OFFBOARD:
            return v.request_offboard(t)
        if nav in (Px4Nav.LOITER, Px4Nav.POSCTL):
            return v.hold(t, nav)
        if nav is Px4Nav.LAND:
            return v.land(t)
        if nav is Px4Nav.TAKEOFF:
            return v.takeoff(t)
        return CommandReply(Verdict.DENIED, f"mode {main}.{sub} not simulated")

    # -- sending --------------------------------------------------------------------------
    def _audience(self) -> list[Addr]:
        now = self.peer.clock.now_s()
        for a in [a for a, t in self._clients.items() if now - t > CLIENT_TIMEOUT_S]:
            del self._clients[a]
        return list(dict.fromkeys([*self.destinations, *self._clients]))

    def _send(self, data: bytes, to: list[Addr] | None = None) -> None:
        """To ``to``, or (None) to every destination and client."""
        if self._chan is None:
            return
        for addr in self._audience() if to is None else to:
            self._chan.send(data, addr)
            self.stats.sent += 1

    def _flush_notices(self) -> None:
        notes = self.vehicle.notices
        while notes:
            _, severity, text = notes.pop(0)
            self.stats.statustexts.append(text)
            del self.stats.statustexts[:-200]
            self._send(self._tx.encode_statustext(int(severity), text))

    async def _telemetry_loop(self) -> None:
        clock = self.peer.clock
        while True:
            self._now_sim_s()
            now = clock.now_s()
            wake = now + MAX_SLEEP_S
            for msg_id, rate in self._rates_hz.items():
                if rate <= 0.0:
                    continue
                due = self._next_s.get(msg_id, now)
                if due <= now + 1e-9:
                    self._send_message(msg_id)
                    due = next_due_s(due, 1.0 / rate, now)
                    self._next_s[msg_id] = due
                wake = min(wake, due)
            self._flush_notices()
            await clock.sleep_until(wake)

    def _available(self, msg_id: int) -> bool:
        v = self.vehicle
        t = self.peer.sim.t_s
        if msg_id == MSG_LOCAL_POSITION_NED:
            return v.position_valid(t)
        if msg_id == MSG_GLOBAL_POSITION_INT:
            return v.position_valid(t) and self.origin is not None
        if msg_id == MSG_HOME_POSITION:
            return self._home is not None and self.origin is not None
        if msg_id == MSG_GPS_GLOBAL_ORIGIN:
            return self.origin is not None
        return True

    def _send_message(self, msg_id: int, to: list[Addr] | None = None) -> None:
        if not self._available(msg_id):
            return
        try:
            self._send(self._encode(msg_id), to)
        except MavlinkCodecError:
            # a state the wire cannot carry (e.g. a diverged simulation): skip this one
            self.stats.ignored += 1

    def _latlon(self, x_w_m: float, y_w_m: float) -> tuple[float, float]:
        assert self.origin is not None
        lat0, lon0, _ = self.origin
        lat = lat0 + math.degrees(y_w_m / EARTH_RADIUS_M)
        lon = lon0 + math.degrees(x_w_m / (EARTH_RADIUS_M * math.cos(math.radians(lat0))))
        return lat, lon

    def _encode(self, msg_id: int) -> bytes:
        v = self.vehicle
        tx = self._tx
        t = self.peer.sim.t_s
        encoders: dict[int, Callable[[], bytes]] = {
            MSG_HEARTBEAT: self._heartbeat,
            MSG_LOCAL_POSITION_NED: lambda: tx.encode_local_position_ned(
                t, (v.x_w_m, v.y_w_m, v.z_w_m), (v.vx_w_mps, v.vy_w_mps, v.vz_w_mps)),
            # FLU roll is + right side down; the model's roll_left is + left side down
            MSG_ATTITUDE: lambda: tx.encode_attitude(
                t, -v.roll_left_rad, v.pitch_fwd_rad, v.yaw_w_rad, (0.0, 0.0, v.yaw_rate_radps)),
            MSG_ATTITUDE_QUATERNION: lambda: tx.encode_attitude_quaternion(
                t, -v.roll_left_rad, v.pitch_fwd_rad, v.yaw_w_rad, (0.0, 0.0, v.yaw_rate_radps)),
            MSG_SYS_STATUS: self._sys_status,
            MSG_BATTERY_STATUS: lambda: tx.encode_battery_status(
                round(v.battery_pct), self._volts(), self._amps()),
            MSG_EXTENDED_SYS_STATE: lambda: tx.encode_extended_sys_state(
                LandedState(int(v.landed_state))),
            MSG_GLOBAL_POSITION_INT: self._global_position,
            MSG_HOME_POSITION: self._home_position,
            MSG_GPS_GLOBAL_ORIGIN: lambda: tx.encode_gps_global_origin(
                *self.origin, t),  # type: ignore[misc]
            MSG_AUTOPILOT_VERSION: lambda: tx.encode_autopilot_version(
                ARDUCOPTER_FLIGHT_SW_VERSION if self.apm else PX4_FLIGHT_SW_VERSION, SIM_UID,
                ARDUPILOT_CAPABILITIES if self.apm else PX4_CAPABILITIES),
        }
        return encoders[msg_id]()

    def _heartbeat(self) -> bytes:
        v = self.vehicle
        status = mavcommon.MAV_STATE_EMERGENCY if v.state is Px4State.FALLING else None
        if isinstance(v, apm.ArduCopterVehicle):
            extra = mavcommon.MAV_MODE_FLAG_STABILIZE_ENABLED
            if v.copter_mode == apm.GUIDED:
                extra |= mavcommon.MAV_MODE_FLAG_GUIDED_ENABLED
            return self._tx.encode_heartbeat(v.copter_mode, v.armed, status,
                                             extra_base_mode=extra)
        main, sub = v.nav.value
        return self._tx.encode_heartbeat(px4_custom_mode(main, sub), v.armed, status)

    def _volts(self) -> float:
        pct = self.vehicle.battery_pct
        return BATTERY_EMPTY_V + (BATTERY_FULL_V - BATTERY_EMPTY_V) * pct / 100.0

    def _amps(self) -> float:
        return HOVER_CURRENT_A if self.vehicle.airborne else 0.5

    def _sys_status(self) -> bytes:
        v = self.vehicle
        t = self.peer.sim.t_s
        health = _ALWAYS_HEALTHY
        if v.position_valid(t):
            health |= _S.MAV_SYS_STATUS_SENSOR_VISION_POSITION
            if not v.arming_refusal:
                health |= _S.MAV_SYS_STATUS_PREARM_CHECK
        return self._tx.encode_sys_status(round(v.battery_pct), self._volts(),
                                          present=_SENSORS_PRESENT, enabled=_SENSORS_PRESENT,
                                          health=health, current_a=self._amps())

    def _global_position(self) -> bytes:
        v = self.vehicle
        assert self.origin is not None
        lat, lon = self._latlon(v.x_w_m, v.y_w_m)
        return self._tx.encode_global_position_int(
            self.peer.sim.t_s, lat, lon, self.origin[2] + v.z_w_m,
            v.z_w_m - (self._home[2] if self._home else 0.0),
            (v.vx_w_mps, v.vy_w_mps, v.vz_w_mps), v.yaw_w_rad)

    def _home_position(self) -> bytes:
        assert self._home is not None and self.origin is not None
        hx, hy, hz = self._home
        lat, lon = self._latlon(hx, hy)
        return self._tx.encode_home_position(self.peer.sim.t_s, lat, lon, self.origin[2] + hz,
                                             self._home)
