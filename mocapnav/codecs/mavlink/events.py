"""Frozen MAVLink events, receive counters, and the decoders from pymavlink messages."""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Final, TypeAlias

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink.constants import (
    _MODE_FLAG_ARMED,
    _MODE_FLAG_CUSTOM,
    _UINT16_MAX,
    COPTER_MODE_GUIDED,
    PX4_MAIN_MODE_OFFBOARD,
    TYPE_MASK_VELOCITY_YAW_RATE,
    AutopilotFlavour,
    LandedState,
    MavFrame,
    MavResult,
    Quat,
    Vec3,
    _flavour_of,
    _mode_name,
    px4_split_custom_mode,
)
from mocapnav.codecs.mavlink.event_messages import (
    DECODERS as _EVENT_PROTOCOL_DECODERS,
)
from mocapnav.codecs.mavlink.event_messages import (
    CurrentEventSequence,
    EstimatorReport,
    EventUnavailable,
    RequestEvent,
    VehicleEventMessage,
)
from mocapnav.codecs.mavlink.frames import (
    euler_ned_to_enu,
    frd_to_flu,
    ned_to_enu,
    quat_ned_to_enu,
    quat_wxyz_from_euler,
    yaw_ned_to_enu,
)

# --- events -----------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Heartbeat:
    """HEARTBEAT of any peer. ``px4_*_mode`` are None unless the sender is PX4."""

    sys_id: int
    comp_id: int
    mav_type: int
    autopilot_id: int
    flavour: AutopilotFlavour
    base_mode: int
    custom_mode: int
    system_status: int
    armed: bool
    custom_mode_enabled: bool
    px4_main_mode: int | None
    px4_sub_mode: int | None
    mode_name: str


@dataclass(frozen=True, slots=True)
class CommandAck:
    """COMMAND_ACK; ``result_code`` is the raw MAV_RESULT, ``result`` its enum (or UNKNOWN)."""

    sys_id: int
    comp_id: int
    command: int
    result: MavResult
    result_code: int
    progress: int


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """LOCAL_POSITION_NED converted to world ENU; ``t_boot_s`` is the vehicle's boot time, s."""

    sys_id: int
    comp_id: int
    t_boot_s: float
    p_w_m: Vec3
    v_w_mps: Vec3


@dataclass(frozen=True, slots=True)
class Attitude:
    """ATTITUDE converted to ENU/FLU ZYX Euler (rad) and FLU body rates (rad/s)."""

    sys_id: int
    comp_id: int
    t_boot_s: float
    roll_rad: float
    pitch_rad: float
    yaw_w_rad: float
    omega_b_radps: Vec3


@dataclass(frozen=True, slots=True)
class BatteryStatus:
    """SYS_STATUS battery fields; None where the vehicle says 'not sent'. ``prearm_ok``: the
    MAV_SYS_STATUS_PREARM_CHECK bit (health, when present): True when the vehicle's pre-arm
    checks pass (PX4 HealthAndArmingChecks; ArduPilot AP_Arming's last result), None when the
    vehicle does not report it."""

    sys_id: int
    comp_id: int
    remaining_pct: int | None
    voltage_v: float | None
    prearm_ok: bool | None = None


@dataclass(frozen=True, slots=True)
class LandedStateReport:
    """EXTENDED_SYS_STATE landed state."""

    sys_id: int
    comp_id: int
    landed_state: LandedState


@dataclass(frozen=True, slots=True)
class VelocitySetpoint:
    """SET_POSITION_TARGET_LOCAL_NED as the vehicle sees it, velocity converted to our frames.

    Exactly one of ``v_w_mps`` (LOCAL_NED / LOCAL_OFFSET_NED -> world ENU) and ``v_b_mps``
    (BODY_NED / BODY_OFFSET_NED / BODY_FRD -> body FLU) is set; both are None for other frames.
    ``yaw_rate_radps`` is about z up (counter-clockwise from above positive).
    """

    sys_id: int
    comp_id: int
    target_system: int
    target_component: int
    t_boot_s: float
    frame: int
    type_mask: int
    v_w_mps: Vec3 | None
    v_b_mps: Vec3 | None
    yaw_rate_radps: float
    p_w_m: Vec3 | None = None
    """The position target (LOCAL_NED -> world ENU; body frames -> body FLU offset), m;
    None for other frames. Which fields count is the ``type_mask``'s business."""
    yaw_w_rad: float = math.nan
    """The yaw target converted to about z up from east (``yaw_ned`` for LOCAL_NED; a body
    frame's yaw is relative: minus the wire value), rad."""

    @property
    def is_velocity_yaw_rate(self) -> bool:
        """True when the type_mask says: velocity and yaw rate used, the rest ignored."""
        return self.type_mask == TYPE_MASK_VELOCITY_YAW_RATE


@dataclass(frozen=True, slots=True)
class CommandLong:
    """COMMAND_LONG as received; ``params`` are param1..param7 unchanged (wire convention)."""

    sys_id: int
    comp_id: int
    target_system: int
    target_component: int
    command: int
    confirmation: int
    params: tuple[float, float, float, float, float, float, float]


@dataclass(frozen=True, slots=True)
class MocapPose:
    """ATT_POS_MOCAP or VISION_POSITION_ESTIMATE converted to world ENU / body FLU.

    ``t_s`` is the sender's timestamp (time_usec) in seconds; the quaternion is converted as
    sent, not renormalised; ``source`` names the message.
    """

    sys_id: int
    comp_id: int
    t_s: float
    p_w_m: Vec3
    q_wb_xyzw: Quat
    source: str
    reset_counter: int | None = None
    """VISION_POSITION_ESTIMATE's reset_counter (None for ATT_POS_MOCAP, which has none)."""
    covariance: tuple[float, ...] | None = None
    """The 21-element upper triangle as sent (NED/FRD, m^2 and rad^2); None when its first
    element is NaN (unknown)."""


def is_offboard_or_guided(hb: Heartbeat) -> bool:
    """True if the heartbeat reports PX4 OFFBOARD or ArduPilot (Copter) GUIDED."""
    if not hb.custom_mode_enabled:
        return False
    if hb.flavour is AutopilotFlavour.PX4:
        return hb.px4_main_mode == PX4_MAIN_MODE_OFFBOARD
    if hb.flavour is AutopilotFlavour.ARDUPILOT:
        return hb.custom_mode == COPTER_MODE_GUIDED
    return False


@dataclass(frozen=True, slots=True)
class MavlinkStats:
    """Receive counters of one endpoint since construction."""

    bytes_received: int
    frames_decoded: int
    frames_bad: int
    frames_unknown: int
    bytes_dropped: int
    parser_resets: int


# --- decoding ---------------------------------------------------------------------------------


def _mav_result(code: int) -> MavResult:
    try:
        return MavResult(code)
    except ValueError:
        return MavResult.UNKNOWN


def _landed_state(code: int) -> LandedState:
    try:
        return LandedState(code)
    except ValueError:
        return LandedState.UNDEFINED


def _decode_heartbeat(m: mavcommon.MAVLink_heartbeat_message, s: int, c: int) -> Heartbeat:
    flavour = _flavour_of(m.autopilot)
    main, sub = px4_split_custom_mode(m.custom_mode)
    px4 = flavour is AutopilotFlavour.PX4
    return Heartbeat(
        sys_id=s,
        comp_id=c,
        mav_type=m.type,
        autopilot_id=m.autopilot,
        flavour=flavour,
        base_mode=m.base_mode,
        custom_mode=m.custom_mode,
        system_status=m.system_status,
        armed=bool(m.base_mode & _MODE_FLAG_ARMED),
        custom_mode_enabled=bool(m.base_mode & _MODE_FLAG_CUSTOM),
        px4_main_mode=main if px4 else None,
        px4_sub_mode=sub if px4 else None,
        mode_name=_mode_name(flavour, m.custom_mode),
    )


def _decode_command_ack(m: mavcommon.MAVLink_command_ack_message, s: int, c: int) -> CommandAck:
    return CommandAck(
        sys_id=s,
        comp_id=c,
        command=m.command,
        result=_mav_result(m.result),
        result_code=m.result,
        progress=m.progress,
    )


def _decode_local_position(
    m: mavcommon.MAVLink_local_position_ned_message, s: int, c: int
) -> LocalPosition:
    return LocalPosition(
        sys_id=s,
        comp_id=c,
        t_boot_s=m.time_boot_ms / 1e3,
        p_w_m=ned_to_enu((m.x, m.y, m.z)),
        v_w_mps=ned_to_enu((m.vx, m.vy, m.vz)),
    )


def _decode_attitude(m: mavcommon.MAVLink_attitude_message, s: int, c: int) -> Attitude:
    roll, pitch, yaw = euler_ned_to_enu(m.roll, m.pitch, m.yaw)
    return Attitude(
        sys_id=s,
        comp_id=c,
        t_boot_s=m.time_boot_ms / 1e3,
        roll_rad=roll,
        pitch_rad=pitch,
        yaw_w_rad=yaw,
        omega_b_radps=frd_to_flu((m.rollspeed, m.pitchspeed, m.yawspeed)),
    )


def _decode_sys_status(m: mavcommon.MAVLink_sys_status_message, s: int, c: int) -> BatteryStatus:
    remaining = None if m.battery_remaining < 0 else m.battery_remaining
    voltage = None if m.voltage_battery == _UINT16_MAX else m.voltage_battery / 1e3
    bit = mavcommon.MAV_SYS_STATUS_PREARM_CHECK
    prearm = (bool(m.onboard_control_sensors_health & bit)
              if m.onboard_control_sensors_present & bit else None)
    return BatteryStatus(sys_id=s, comp_id=c, remaining_pct=remaining, voltage_v=voltage,
                         prearm_ok=prearm)


def _decode_extended_sys_state(
    m: mavcommon.MAVLink_extended_sys_state_message, s: int, c: int
) -> LandedStateReport:
    return LandedStateReport(sys_id=s, comp_id=c, landed_state=_landed_state(m.landed_state))


_WORLD_FRAMES: Final = frozenset({MavFrame.LOCAL_NED, MavFrame.LOCAL_OFFSET_NED})
_BODY_FRAMES: Final = frozenset({MavFrame.BODY_NED, MavFrame.BODY_OFFSET_NED, MavFrame.BODY_FRD})


def _decode_position_target(
    m: mavcommon.MAVLink_set_position_target_local_ned_message, s: int, c: int
) -> VelocitySetpoint:
    v = (m.vx, m.vy, m.vz)
    frame = m.coordinate_frame
    return VelocitySetpoint(
        sys_id=s,
        comp_id=c,
        target_system=m.target_system,
        target_component=m.target_component,
        t_boot_s=m.time_boot_ms / 1e3,
        frame=frame,
        type_mask=m.type_mask,
        v_w_mps=ned_to_enu(v) if frame in _WORLD_FRAMES else None,
        v_b_mps=frd_to_flu(v) if frame in _BODY_FRAMES else None,
        yaw_rate_radps=-m.yaw_rate,
        p_w_m=(ned_to_enu((m.x, m.y, m.z)) if frame in _WORLD_FRAMES
               else frd_to_flu((m.x, m.y, m.z)) if frame in _BODY_FRAMES else None),
        yaw_w_rad=(yaw_ned_to_enu(m.yaw) if frame in _WORLD_FRAMES and math.isfinite(m.yaw)
                   else -m.yaw if frame in _BODY_FRAMES else math.nan),
    )


def _decode_command_long(m: mavcommon.MAVLink_command_long_message, s: int, c: int) -> CommandLong:
    return CommandLong(
        sys_id=s,
        comp_id=c,
        target_system=m.target_system,
        target_component=m.target_component,
        command=m.command,
        confirmation=m.confirmation,
        params=(m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7),
    )


def _decode_att_pos_mocap(m: mavcommon.MAVLink_att_pos_mocap_message, s: int, c: int) -> MocapPose:
    return MocapPose(
        sys_id=s,
        comp_id=c,
        t_s=m.time_usec / 1e6,
        p_w_m=ned_to_enu((m.x, m.y, m.z)),
        q_wb_xyzw=quat_ned_to_enu(m.q),
        source="ATT_POS_MOCAP",
    )


def _decode_vision_position(
    m: mavcommon.MAVLink_vision_position_estimate_message, s: int, c: int
) -> MocapPose:
    q_ned = quat_wxyz_from_euler(m.roll, m.pitch, m.yaw)
    return MocapPose(
        sys_id=s,
        comp_id=c,
        t_s=m.usec / 1e6,
        p_w_m=ned_to_enu((m.x, m.y, m.z)),
        q_wb_xyzw=quat_ned_to_enu(q_ned),
        source="VISION_POSITION_ESTIMATE",
        reset_counter=m.reset_counter,
        covariance=_known_covariance(m.covariance),
    )


_DECODERS: Final = {
    "HEARTBEAT": _decode_heartbeat,
    "COMMAND_ACK": _decode_command_ack,
    "LOCAL_POSITION_NED": _decode_local_position,
    "ATTITUDE": _decode_attitude,
    "SYS_STATUS": _decode_sys_status,
    "EXTENDED_SYS_STATE": _decode_extended_sys_state,
    "SET_POSITION_TARGET_LOCAL_NED": _decode_position_target,
    "COMMAND_LONG": _decode_command_long,
    "ATT_POS_MOCAP": _decode_att_pos_mocap,
    "VISION_POSITION_ESTIMATE": _decode_vision_position,
}



# --- the origin, ODOMETRY, parameters, time sync, ping, status text ---------------------------


def _known_covariance(values: object) -> tuple[float, ...] | None:
    cov = tuple(float(v) for v in values)  # type: ignore[attr-defined]
    return None if not cov or math.isnan(cov[0]) else cov


@dataclass(frozen=True, slots=True)
class GpsGlobalOrigin:
    """GPS_GLOBAL_ORIGIN: where the vehicle's local NED origin is (WGS84 degrees, metres AMSL);
    the vehicle's echo of SET_GPS_GLOBAL_ORIGIN. ``t_s`` is time_usec in s (None if 0)."""

    sys_id: int
    comp_id: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    t_s: float | None


@dataclass(frozen=True, slots=True)
class SetGpsGlobalOrigin:
    """SET_GPS_GLOBAL_ORIGIN as the vehicle sees it (WGS84 degrees, metres AMSL)."""

    sys_id: int
    comp_id: int
    target_system: int
    lat_deg: float
    lon_deg: float
    alt_m: float


@dataclass(frozen=True, slots=True)
class Odometry:
    """ODOMETRY converted to our frames, as the vehicle sees it.

    ``frame_id`` MAV_FRAME_LOCAL_NED (1) or MAV_FRAME_LOCAL_FRD (20): ``p_w_m`` and
    ``q_wb_xyzw`` are the pose converted NED -> ENU / FRD -> FLU (an FRD local frame is taken
    as NED: PX4 aligns it with its own heading); any other frame gives None for both.
    ``v_b_mps`` is the body-FLU velocity when ``child_frame_id`` is MAV_FRAME_BODY_FRD (12)
    and all three are finite, else None. ``estimator_type`` is MAV_ESTIMATOR_TYPE (PX4 fuses
    VISION 3, VIO 4 and UNKNOWN 0; MOCAP 6 is routed away from its estimator).
    """

    sys_id: int
    comp_id: int
    t_s: float
    frame_id: int
    child_frame_id: int
    p_w_m: Vec3 | None
    q_wb_xyzw: Quat | None
    v_b_mps: Vec3 | None
    estimator_type: int
    reset_counter: int
    quality: int
    pose_covariance: tuple[float, ...] | None


@dataclass(frozen=True, slots=True)
class ParamRequestList:
    """PARAM_REQUEST_LIST: send every parameter."""

    sys_id: int
    comp_id: int
    target_system: int
    target_component: int


@dataclass(frozen=True, slots=True)
class ParamRequestRead:
    """PARAM_REQUEST_READ: by ``param_id``, or by ``param_index`` when that is >= 0."""

    sys_id: int
    comp_id: int
    target_system: int
    target_component: int
    param_id: str
    param_index: int


@dataclass(frozen=True, slots=True)
class ParamSet:
    """PARAM_SET; ``value`` is the float on the wire, see :func:`param_from_wire`."""

    sys_id: int
    comp_id: int
    target_system: int
    target_component: int
    param_id: str
    value: float
    param_type: int


@dataclass(frozen=True, slots=True)
class TimeSync:
    """TIMESYNC in nanoseconds: a request has ``tc1_ns`` 0, the answer echoes ``ts1_ns``."""

    sys_id: int
    comp_id: int
    tc1_ns: int
    ts1_ns: int


@dataclass(frozen=True, slots=True)
class Ping:
    """PING: a request has target 0/0; an answer is addressed to the requester."""

    sys_id: int
    comp_id: int
    time_usec: int
    seq: int
    target_system: int
    target_component: int


@dataclass(frozen=True, slots=True)
class StatusText:
    """STATUSTEXT: MAV_SEVERITY (0 emergency .. 7 debug) and the text (one chunk)."""

    sys_id: int
    comp_id: int
    severity: int
    text: str


_INT_PARAM_FORMATS: Final = {
    mavcommon.MAV_PARAM_TYPE_UINT8: "<B",
    mavcommon.MAV_PARAM_TYPE_INT8: "<b",
    mavcommon.MAV_PARAM_TYPE_UINT16: "<H",
    mavcommon.MAV_PARAM_TYPE_INT16: "<h",
    mavcommon.MAV_PARAM_TYPE_UINT32: "<I",
    mavcommon.MAV_PARAM_TYPE_INT32: "<i",
}


def param_to_wire(value: float, param_type: int, *, bytewise: bool) -> float:
    """The PARAM_VALUE/PARAM_SET float carrying ``value`` of ``param_type``: REAL32 as is;
    integers either bytewise (their bytes in the float's four: PX4,
    MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE) or cast to float (ArduPilot, C_CAST)."""
    fmt = _INT_PARAM_FORMATS.get(param_type)
    if fmt is None:
        return float(value)
    if not bytewise:
        return float(int(value))
    raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
    return float(struct.unpack("<f", raw)[0])


def param_from_wire(value: float, param_type: int, *, bytewise: bool) -> float | int:
    """Inverse of :func:`param_to_wire` (NaN or inf in a cast integer gives 0)."""
    fmt = _INT_PARAM_FORMATS.get(param_type)
    if fmt is None:
        return float(value)
    if not bytewise:
        return int(value) if math.isfinite(value) else 0
    raw = struct.pack("<f", value)[: struct.calcsize(fmt)]
    return int(struct.unpack(fmt, raw)[0])


def _decode_gps_global_origin(
    m: mavcommon.MAVLink_gps_global_origin_message, s: int, c: int
) -> GpsGlobalOrigin:
    t = getattr(m, "time_usec", 0) or 0
    return GpsGlobalOrigin(sys_id=s, comp_id=c, lat_deg=m.latitude / 1e7,
                           lon_deg=m.longitude / 1e7, alt_m=m.altitude / 1e3,
                           t_s=t / 1e6 if t else None)


def _decode_set_gps_global_origin(
    m: mavcommon.MAVLink_set_gps_global_origin_message, s: int, c: int
) -> SetGpsGlobalOrigin:
    return SetGpsGlobalOrigin(sys_id=s, comp_id=c, target_system=m.target_system,
                              lat_deg=m.latitude / 1e7, lon_deg=m.longitude / 1e7,
                              alt_m=m.altitude / 1e3)


_ODOM_LOCAL_FRAMES: Final = frozenset({mavcommon.MAV_FRAME_LOCAL_NED,
                                       mavcommon.MAV_FRAME_LOCAL_FRD})


def _decode_odometry(m: mavcommon.MAVLink_odometry_message, s: int, c: int) -> Odometry:
    local = m.frame_id in _ODOM_LOCAL_FRAMES
    v = (m.vx, m.vy, m.vz)
    body_v = m.child_frame_id == mavcommon.MAV_FRAME_BODY_FRD and all(
        math.isfinite(x) for x in v)
    return Odometry(
        sys_id=s, comp_id=c, t_s=m.time_usec / 1e6, frame_id=m.frame_id,
        child_frame_id=m.child_frame_id,
        p_w_m=ned_to_enu((m.x, m.y, m.z)) if local else None,
        q_wb_xyzw=quat_ned_to_enu(m.q) if local else None,
        v_b_mps=frd_to_flu(v) if body_v else None,
        estimator_type=m.estimator_type, reset_counter=m.reset_counter, quality=m.quality,
        pose_covariance=_known_covariance(m.pose_covariance),
    )


def _decode_param_request_list(
    m: mavcommon.MAVLink_param_request_list_message, s: int, c: int
) -> ParamRequestList:
    return ParamRequestList(s, c, m.target_system, m.target_component)


def _param_id(raw: object) -> str:
    if isinstance(raw, (bytes, bytearray)):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\0", 1)[0]


def _decode_param_request_read(
    m: mavcommon.MAVLink_param_request_read_message, s: int, c: int
) -> ParamRequestRead:
    return ParamRequestRead(s, c, m.target_system, m.target_component, _param_id(m.param_id),
                            m.param_index)


def _decode_param_set(m: mavcommon.MAVLink_param_set_message, s: int, c: int) -> ParamSet:
    return ParamSet(s, c, m.target_system, m.target_component, _param_id(m.param_id),
                    m.param_value, m.param_type)


def _decode_timesync(m: mavcommon.MAVLink_timesync_message, s: int, c: int) -> TimeSync:
    return TimeSync(s, c, m.tc1, m.ts1)


def _decode_ping(m: mavcommon.MAVLink_ping_message, s: int, c: int) -> Ping:
    return Ping(s, c, m.time_usec, m.seq, m.target_system, m.target_component)


def _decode_statustext(m: mavcommon.MAVLink_statustext_message, s: int, c: int) -> StatusText:
    return StatusText(s, c, m.severity, _param_id(m.text))


_DECODERS.update({
    "GPS_GLOBAL_ORIGIN": _decode_gps_global_origin,
    "SET_GPS_GLOBAL_ORIGIN": _decode_set_gps_global_origin,
    "ODOMETRY": _decode_odometry,
    "PARAM_REQUEST_LIST": _decode_param_request_list,
    "PARAM_REQUEST_READ": _decode_param_request_read,
    "PARAM_SET": _decode_param_set,
    "TIMESYNC": _decode_timesync,
    "PING": _decode_ping,
    "STATUSTEXT": _decode_statustext,
})
_DECODERS.update(_EVENT_PROTOCOL_DECODERS)


MavlinkEvent: TypeAlias = (
    Heartbeat
    | CommandAck
    | LocalPosition
    | Attitude
    | BatteryStatus
    | LandedStateReport
    | VelocitySetpoint
    | CommandLong
    | MocapPose
    | GpsGlobalOrigin
    | SetGpsGlobalOrigin
    | Odometry
    | ParamRequestList
    | ParamRequestRead
    | ParamSet
    | TimeSync
    | Ping
    | StatusText
    | VehicleEventMessage
    | CurrentEventSequence
    | RequestEvent
    | EventUnavailable
    | EstimatorReport
)
"""Every typed event the MAVLink decoders produce (others arrive as pymavlink messages)."""
