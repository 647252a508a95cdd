"""Frozen MAVLink events, receive counters, and the decoders from pymavlink messages."""

from __future__ import annotations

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
from mocapnav.codecs.mavlink.frames import (
    euler_ned_to_enu,
    frd_to_flu,
    ned_to_enu,
    quat_ned_to_enu,
    quat_wxyz_from_euler,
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
    """SYS_STATUS battery fields; None where the vehicle says 'not sent'."""

    sys_id: int
    comp_id: int
    remaining_pct: int | None
    voltage_v: float | None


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
)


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
    return BatteryStatus(sys_id=s, comp_id=c, remaining_pct=remaining, voltage_v=voltage)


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

