"""MAVLink 2 codec (common dialect), thin over pymavlink, sans-I/O.

Every byte is packed and parsed by pymavlink's generated ``common`` dialect; this module only
converts conventions and turns messages into frozen events. There is no socket and no clock:
encoders take times as arguments and return bytes, :meth:`MavlinkEndpoint.feed` takes bytes and
returns events.

Frames (the one place in mocapnav where ENU <-> NED happens):

- ``w``: world ENU (x east, y north, z up); MAVLink local frame: NED (x north, y east, z down).
  ``x_ned = y_enu, y_ned = x_enu, z_ned = -z_enu``; velocities alike.
- ``b``: body FLU (x forward, y left, z up); MAVLink body frame: FRD. ``(x, -y, -z)``.
- Yaw: ``yaw_ned = pi/2 - yaw_enu`` wrapped to (-pi, pi]; yaw rates change sign.
- Attitude: ``R_ned_frd = T R_enu_flu B`` with ``T`` the ENU->NED axis swap and
  ``B = diag(1, -1, -1)`` (FRD->FLU). Both are half turns, so the map is its own inverse.
  Our quaternions are Hamilton, ``q_wb`` rotates body vectors into the world, stored
  ``xyzw`` (house order); MAVLink's ``q`` fields are ``[w, x, y, z]``.
- Euler angles are ZYX (yaw, pitch, roll). ENU/FLU roll equals NED/FRD roll, ENU/FLU pitch is
  minus NED/FRD pitch (positive FLU pitch puts the nose down).

Junk policy: the parser runs with pymavlink's ``robust_parsing``; bad prefixes, bad CRCs, bad
lengths and frames of message ids outside the common dialect are counted and dropped
(:class:`MavlinkStats`), never raised. As in the MAVLink C library, a corrupt frame is dropped
whole: a false start byte in junk makes the parser take up to 280 following bytes as one bad
frame, losing any real frame that begins inside them; parsing recovers after that. :class:`MavlinkCodecError` is raised only for local misuse: feeding something that is
not bytes, or asking an encoder for a value the wire cannot carry.
"""

from __future__ import annotations

import enum
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, TypeAlias

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.errors import CodecError

Vec3: TypeAlias = tuple[float, float, float]
Quat: TypeAlias = tuple[float, float, float, float]

#: Longest MAVLink 2 frame: 10 header + 255 payload + 2 CRC + 13 signature bytes. Between calls
#: to :meth:`MavlinkEndpoint.feed` the parser holds less than this.
MAX_FRAME_BYTES: Final = 280
#: SET_POSITION_TARGET_LOCAL_NED type_mask 0x05C7: only vx, vy, vz and yaw_rate are used.
TYPE_MASK_VELOCITY_YAW_RATE: Final = 0x05C7
#: COMPONENT_ARM_DISARM param2 that overrides pre-arm/disarm checks (PX4 and ArduPilot).
FORCE_ARM_MAGIC: Final = 21196.0
PX4_MAIN_MODE_OFFBOARD: Final = 6
#: HEARTBEAT/SET_MODE custom_mode of PX4 OFFBOARD: main << 16 | sub << 24.
PX4_CUSTOM_MODE_OFFBOARD: Final = PX4_MAIN_MODE_OFFBOARD << 16
COPTER_MODE_GUIDED: Final = 4
COPTER_MODE_LAND: Final = 9
_UINT16_MAX: Final = 0xFFFF
_MODE_FLAG_CUSTOM: Final = mavcommon.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_MODE_FLAG_ARMED: Final = mavcommon.MAV_MODE_FLAG_SAFETY_ARMED


class MavlinkCodecError(CodecError):
    """Local misuse of the MAVLink codec: non-bytes input or a value the wire cannot carry."""


class MavResult(enum.IntEnum):
    """COMMAND_ACK result (MAV_RESULT); UNKNOWN stands for any code not listed here."""

    UNKNOWN = -1
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    CANCELLED = 6
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8


class MavCmd(enum.IntEnum):
    """The MAV_CMD values mocapnav sends or answers."""

    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_SET_MODE = 176
    COMPONENT_ARM_DISARM = 400
    REQUEST_MESSAGE = 512
    REQUEST_AUTOPILOT_CAPABILITIES = 520


class MavFrame(enum.IntEnum):
    """MAV_FRAME values valid in SET_POSITION_TARGET_LOCAL_NED (plus BODY_FRD)."""

    LOCAL_NED = 1
    LOCAL_OFFSET_NED = 7
    BODY_NED = 8
    BODY_OFFSET_NED = 9
    BODY_FRD = 12


class LandedState(enum.IntEnum):
    """EXTENDED_SYS_STATE landed_state (MAV_LANDED_STATE); unknown codes read as UNDEFINED."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class AutopilotFlavour(enum.Enum):
    """Which autopilot family sent a heartbeat; decides how custom_mode is read."""

    PX4 = "px4"
    ARDUPILOT = "ardupilot"
    OTHER = "other"


class CompanionKind(enum.IntEnum):
    """MAV_TYPE our side announces in its heartbeat."""

    GCS = mavcommon.MAV_TYPE_GCS
    ONBOARD_CONTROLLER = mavcommon.MAV_TYPE_ONBOARD_CONTROLLER


_PX4_MAIN_NAMES: Final = {
    1: "MANUAL",
    2: "ALTCTL",
    3: "POSCTL",
    4: "AUTO",
    5: "ACRO",
    6: "OFFBOARD",
    7: "STABILIZED",
    8: "RATTITUDE",
    9: "SIMPLE",
    10: "TERMINATION",
}
_PX4_AUTO_SUB_NAMES: Final = {
    1: "READY",
    2: "TAKEOFF",
    3: "LOITER",
    4: "MISSION",
    5: "RTL",
    6: "LAND",
    8: "FOLLOW_TARGET",
    9: "PRECLAND",
    10: "VTOL_TAKEOFF",
}
# ArduCopter numbering; other ArduPilot vehicles number their modes differently.
_COPTER_MODE_NAMES: Final = {
    0: "STABILIZE",
    1: "ACRO",
    2: "ALT_HOLD",
    3: "AUTO",
    4: "GUIDED",
    5: "LOITER",
    6: "RTL",
    7: "CIRCLE",
    9: "LAND",
    11: "DRIFT",
    13: "SPORT",
    16: "POSHOLD",
    17: "BRAKE",
    20: "GUIDED_NOGPS",
    21: "SMART_RTL",
}


# --- ENU <-> NED ------------------------------------------------------------------------------


def wrap_to_pi(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi] radians; a non-finite angle becomes NaN."""
    if not math.isfinite(angle_rad):
        return math.nan
    r = math.remainder(angle_rad, 2.0 * math.pi)
    return math.pi if r <= -math.pi else r


def enu_to_ned(p: Sequence[float]) -> Vec3:
    """World ENU vector (position m or velocity m/s) -> MAVLink local NED, same unit."""
    return (float(p[1]), float(p[0]), -float(p[2]))


def ned_to_enu(p: Sequence[float]) -> Vec3:
    """MAVLink local NED vector -> world ENU, same unit (the swap is its own inverse)."""
    return (float(p[1]), float(p[0]), -float(p[2]))


def flu_to_frd(v: Sequence[float]) -> Vec3:
    """Body FLU vector -> body FRD, same unit (also FRD -> FLU: the map is an involution)."""
    return (float(v[0]), -float(v[1]), -float(v[2]))


frd_to_flu = flu_to_frd


def yaw_enu_to_ned(yaw_w_rad: float) -> float:
    """ENU yaw (0 = facing east, CCW positive) -> NED yaw (0 = north, CW positive), rad."""
    return wrap_to_pi(math.pi / 2.0 - yaw_w_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """NED yaw -> ENU yaw, rad, wrapped to (-pi, pi]."""
    return wrap_to_pi(math.pi / 2.0 - yaw_ned_rad)


def _swap_frames_wxyz(w: float, x: float, y: float, z: float) -> Quat:
    # q_T (x) q (x) q_B with q_T = (0, s, s, 0), q_B = (0, 1, 0, 0), s = 1/sqrt(2), sign flipped
    # so identity maps to a positive-w quaternion; the map is an involution.
    s = math.sqrt(0.5)
    return (s * (w + z), s * (x + y), s * (x - y), s * (w - z))


def quat_enu_to_ned(q_wb_xyzw: Sequence[float]) -> Quat:
    """Attitude world-ENU/body-FLU (Hamilton, xyzw) -> NED/FRD as MAVLink's [w, x, y, z]."""
    x, y, z, w = (float(c) for c in q_wb_xyzw)
    return _swap_frames_wxyz(w, x, y, z)


def quat_ned_to_enu(q_ned_wxyz: Sequence[float]) -> Quat:
    """Attitude NED/FRD as MAVLink's [w, x, y, z] -> world-ENU/body-FLU, Hamilton xyzw."""
    w, x, y, z = _swap_frames_wxyz(*(float(c) for c in q_ned_wxyz))
    return (x, y, z, w)


def euler_from_quat_wxyz(q_wxyz: Sequence[float]) -> Vec3:
    """ZYX Euler (roll, pitch, yaw) in rad of a Hamilton quaternion [w, x, y, z]."""
    w, x, y, z = (float(c) for c in q_wxyz)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - z * x)
    pitch = math.asin(min(1.0, max(-1.0, sin_pitch))) if math.isfinite(sin_pitch) else math.nan
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def quat_wxyz_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """Hamilton quaternion [w, x, y, z] of ZYX Euler angles (rad); NaN if any is not finite."""
    if not all(math.isfinite(a) for a in (roll_rad, pitch_rad, yaw_rad)):
        return (math.nan, math.nan, math.nan, math.nan)
    cr, sr = math.cos(roll_rad / 2.0), math.sin(roll_rad / 2.0)
    cp, sp = math.cos(pitch_rad / 2.0), math.sin(pitch_rad / 2.0)
    cy, sy = math.cos(yaw_rad / 2.0), math.sin(yaw_rad / 2.0)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_enu_to_ned(roll_rad: float, pitch_rad: float, yaw_w_rad: float) -> Vec3:
    """ZYX Euler ENU/FLU -> NED/FRD (roll, pitch, yaw) in rad."""
    return (roll_rad, -pitch_rad, yaw_enu_to_ned(yaw_w_rad))


def euler_ned_to_enu(roll_rad: float, pitch_rad: float, yaw_ned_rad: float) -> Vec3:
    """ZYX Euler NED/FRD -> ENU/FLU (roll, pitch, yaw) in rad."""
    return (roll_rad, -pitch_rad, yaw_ned_to_enu(yaw_ned_rad))


# --- PX4 / ArduPilot modes ---------------------------------------------------------------------


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """PX4 HEARTBEAT/SET_MODE custom_mode of a main and sub mode: main << 16 | sub << 24."""
    return (main_mode & 0xFF) << 16 | (sub_mode & 0xFF) << 24


def px4_split_custom_mode(custom_mode: int) -> tuple[int, int]:
    """(main_mode, sub_mode) of a PX4 custom_mode."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def _flavour_of(autopilot_id: int) -> AutopilotFlavour:
    if autopilot_id == mavcommon.MAV_AUTOPILOT_PX4:
        return AutopilotFlavour.PX4
    if autopilot_id == mavcommon.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return AutopilotFlavour.ARDUPILOT
    return AutopilotFlavour.OTHER


def _mode_name(flavour: AutopilotFlavour, custom_mode: int) -> str:
    if flavour is AutopilotFlavour.PX4:
        main, sub = px4_split_custom_mode(custom_mode)
        name = _PX4_MAIN_NAMES.get(main, f"MAIN_{main}")
        if main == 4 and sub:
            name += "." + _PX4_AUTO_SUB_NAMES.get(sub, f"SUB_{sub}")
        return name
    if flavour is AutopilotFlavour.ARDUPILOT:
        return _COPTER_MODE_NAMES.get(custom_mode, f"MODE_{custom_mode}")
    return f"CUSTOM_{custom_mode}"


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


# --- argument checks (local misuse -> MavlinkCodecError) --------------------------------------


def _floats(values: object, n: int, name: str, *, finite: bool = True) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)  # type: ignore[attr-defined]
    except (TypeError, ValueError) as exc:
        raise MavlinkCodecError(f"{name}: expected {n} numbers, got {values!r}") from exc
    if len(out) != n:
        raise MavlinkCodecError(f"{name}: expected {n} numbers, got {len(out)}")
    if finite and not all(math.isfinite(v) for v in out):
        raise MavlinkCodecError(f"{name}: expected finite numbers, got {out}")
    return out


def _vec3(values: object, name: str) -> Vec3:
    x, y, z = _floats(values, 3, name)
    return (x, y, z)


def _unit_quat_xyzw(values: object, name: str) -> Quat:
    x, y, z, w = _floats(values, 4, name)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm < 1e-6:
        raise MavlinkCodecError(f"{name}: quaternion of norm {norm:g} has no attitude")
    return (x / norm, y / norm, z / norm, w / norm)


def _int_in(value: object, name: str, lo: int, hi: int, scale: float = 1.0) -> int:
    """``round(value * scale)`` if it lies in lo..hi, else MavlinkCodecError."""
    try:
        scaled = float(value) * scale  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise MavlinkCodecError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(scaled) or not lo <= round(scaled) <= hi:
        raise MavlinkCodecError(f"{name}: {value!r} is outside the wire range")
    return round(scaled)


def _covariance(values: Sequence[float] | None) -> list[float]:
    if values is None:
        return [math.nan] + [0.0] * 20
    return list(_floats(values, 21, "covariance", finite=False))


def _check_id(name: str, value: int, lo: int) -> int:
    if not isinstance(value, int) or not lo <= value <= 255:
        raise MavlinkCodecError(f"{name}: expected an integer {lo}..255, got {value!r}")
    return value


# --- endpoints --------------------------------------------------------------------------------


class _ByteSink:
    """The file pymavlink writes to: collects one packed frame for the encoder to return."""

    __slots__ = ("_chunks",)

    def __init__(self) -> None:
        self._chunks: list[bytes] = []

    def write(self, data: bytes | bytearray) -> None:
        self._chunks.append(bytes(data))

    def take(self) -> bytes:
        out = b"".join(self._chunks)
        self._chunks.clear()
        return out


def _new_parser() -> mavcommon.MAVLink:
    rx = mavcommon.MAVLink(None)
    rx.robust_parsing = True  # bad data comes back as MAVLink_bad_data instead of MAVError
    return rx


class MavlinkEndpoint:
    """One side of a MAVLink 2 link: packs our frames, parses the peer's.

    Encoders return the bytes of one frame with this endpoint's ids and next sequence number.
    :meth:`feed` returns, in order, a frozen event for every message this module converts and
    the pymavlink message object for any other valid common-dialect message.
    """

    def __init__(self, system_id: int, component_id: int) -> None:
        self.system_id = _check_id("system_id", system_id, 1)
        self.component_id = _check_id("component_id", component_id, 1)
        self._sink = _ByteSink()
        self._tx = mavcommon.MAVLink(self._sink, srcSystem=system_id, srcComponent=component_id)
        self._rx = _new_parser()
        self._bytes_received = 0
        self._frames_decoded = 0
        self._frames_bad = 0
        self._frames_unknown = 0
        self._bytes_dropped = 0
        self._parser_resets = 0

    @property
    def stats(self) -> MavlinkStats:
        """Receive counters so far."""
        return MavlinkStats(
            self._bytes_received,
            self._frames_decoded,
            self._frames_bad,
            self._frames_unknown,
            self._bytes_dropped,
            self._parser_resets,
        )

    @property
    def buffered_bytes(self) -> int:
        """Bytes of an incomplete frame held for the next :meth:`feed` (< MAX_FRAME_BYTES)."""
        return self._rx.buf_len()

    def feed(
        self, data: bytes | bytearray | memoryview
    ) -> list[MavlinkEvent | mavcommon.MAVLink_message]:
        """Parse received bytes (any split of the stream); never raises on their content."""
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise MavlinkCodecError(f"feed: expected bytes, got {type(data).__name__}")
        chunk = bytes(data)
        self._bytes_received += len(chunk)
        out: list[MavlinkEvent | mavcommon.MAVLink_message] = []
        pos = 0
        while pos < len(chunk):
            # Handing pymavlink only what it asks for keeps its buffer to one frame; given
            # more, it keeps every consumed byte until its buffer happens to run empty.
            step = self._rx.bytes_needed()
            for msg in self._parse(chunk[pos : pos + step]):
                self._take(msg, out)
            pos += step
        return out

    def _parse(self, piece: bytes) -> list[mavcommon.MAVLink_message]:
        found: list[mavcommon.MAVLink_message] = []
        try:
            msg = self._rx.parse_char(piece)
            while msg is not None:
                found.append(msg)
                msg = self._rx.parse_char(b"")
        except Exception:  # noqa: BLE001 - third-party parser on untrusted bytes: never crash
            self._bytes_dropped += self._rx.buf_len()
            self._parser_resets += 1
            self._rx = _new_parser()
        return found

    def _take(
        self, msg: mavcommon.MAVLink_message, out: list[MavlinkEvent | mavcommon.MAVLink_message]
    ) -> None:
        if isinstance(msg, mavcommon.MAVLink_bad_data):
            self._bytes_dropped += len(msg.data)
            if msg.data and msg.data[0] in (
                mavcommon.PROTOCOL_MARKER_V1,
                mavcommon.PROTOCOL_MARKER_V2,
            ):
                self._frames_bad += 1
            return
        if isinstance(msg, mavcommon.MAVLink_unknown):
            # Another dialect's message (or junk): its CRC cannot be checked without its XML.
            self._bytes_dropped += len(msg.data)
            self._frames_unknown += 1
            return
        self._frames_decoded += 1
        decode = _DECODERS.get(msg.get_type())
        if decode is None:
            out.append(msg)
        else:
            out.append(decode(msg, msg.get_srcSystem(), msg.get_srcComponent()))

    def _emit(self, msg: mavcommon.MAVLink_message) -> bytes:
        try:
            self._tx.send(msg)
        except (mavcommon.MAVError, struct.error, OverflowError, TypeError, ValueError) as exc:
            self._sink.take()
            raise MavlinkCodecError(f"cannot encode {msg.get_type()}: {exc}") from exc
        return self._sink.take()

    def encode_command_ack(
        self,
        command: int,
        result: MavResult | int,
        *,
        target_system: int = 0,
        target_component: int = 0,
        progress: int = 0,
    ) -> bytes:
        """COMMAND_ACK for ``command`` (either side may answer a command)."""
        return self._emit(
            self._tx.command_ack_encode(
                _int_in(command, "command", 0, 65535),
                _int_in(result, "result", 0, 255),
                _int_in(progress, "progress", 0, 255),
                0,
                _int_in(target_system, "target_system", 0, 255),
                _int_in(target_component, "target_component", 0, 255),
            )
        )


class CompanionEndpoint(MavlinkEndpoint):
    """Our side (ground station or companion computer) of a link to a PX4/ArduPilot vehicle.

    ``target_system``/``target_component`` address commands and setpoints; set them from the
    vehicle's heartbeat once seen. Onboard use: ``kind=ONBOARD_CONTROLLER, component_id=191``.
    """

    def __init__(
        self,
        system_id: int = 255,
        component_id: int = 190,
        *,
        kind: CompanionKind = CompanionKind.GCS,
        target_system: int = 1,
        target_component: int = 1,
    ) -> None:
        super().__init__(system_id, component_id)
        self.kind = CompanionKind(kind)
        self.target_system = _check_id("target_system", target_system, 0)
        self.target_component = _check_id("target_component", target_component, 0)

    def encode_heartbeat(self) -> bytes:
        """HEARTBEAT: type GCS (6) or onboard controller (18), autopilot invalid (8)."""
        return self._emit(
            self._tx.heartbeat_encode(
                int(self.kind), mavcommon.MAV_AUTOPILOT_INVALID, 0, 0, mavcommon.MAV_STATE_ACTIVE
            )
        )

    def encode_att_pos_mocap(
        self,
        t_s: float,
        p_w_m: Sequence[float],
        q_wb_xyzw: Sequence[float],
        covariance: Sequence[float] | None = None,
    ) -> bytes:
        """ATT_POS_MOCAP of a world-ENU/body-FLU pose; ``t_s`` becomes time_usec.

        ``covariance`` is the 21-element upper triangle in NED/FRD; None sends NaN first
        (unknown).
        """
        q_ned = quat_enu_to_ned(_unit_quat_xyzw(q_wb_xyzw, "q_wb_xyzw"))
        x, y, z = enu_to_ned(_vec3(p_w_m, "p_w_m"))
        return self._emit(
            self._tx.att_pos_mocap_encode(
                _int_in(t_s, "t_s", 0, 2**64 - 1, 1e6),
                list(q_ned),
                x,
                y,
                z,
                _covariance(covariance),
            )
        )

    def encode_vision_position_estimate(
        self,
        t_s: float,
        p_w_m: Sequence[float],
        q_wb_xyzw: Sequence[float],
        covariance: Sequence[float] | None = None,
        reset_counter: int = 0,
    ) -> bytes:
        """VISION_POSITION_ESTIMATE of a world-ENU/body-FLU pose (NED/FRD Euler on the wire)."""
        q_ned = quat_enu_to_ned(_unit_quat_xyzw(q_wb_xyzw, "q_wb_xyzw"))
        roll, pitch, yaw = euler_from_quat_wxyz(q_ned)
        x, y, z = enu_to_ned(_vec3(p_w_m, "p_w_m"))
        return self._emit(
            self._tx.vision_position_estimate_encode(
                _int_in(t_s, "t_s", 0, 2**64 - 1, 1e6),
                x,
                y,
                z,
                roll,
                pitch,
                yaw,
                _covariance(covariance),
                _int_in(reset_counter, "reset_counter", 0, 255),
            )
        )

    def _velocity_target(
        self, frame: MavFrame, v_ned: Vec3, yaw_rate_radps: float, t_boot_s: float
    ) -> bytes:
        (rate,) = _floats((yaw_rate_radps,), 1, "yaw_rate_radps")
        return self._emit(
            self._tx.set_position_target_local_ned_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3),
                self.target_system,
                self.target_component,
                int(frame),
                TYPE_MASK_VELOCITY_YAW_RATE,
                0.0,
                0.0,
                0.0,
                *v_ned,
                0.0,
                0.0,
                0.0,
                0.0,
                -rate,
            )
        )

    def encode_velocity_body(
        self, v_b_mps: Sequence[float], yaw_rate_radps: float = 0.0, t_boot_s: float = 0.0
    ) -> bytes:
        """SET_POSITION_TARGET_LOCAL_NED, frame BODY_NED (8): body FLU velocity (m/s) and yaw
        rate about z up (rad/s); sent as FRD velocity and NED yaw rate, type_mask 1479."""
        return self._velocity_target(
            MavFrame.BODY_NED, flu_to_frd(_vec3(v_b_mps, "v_b_mps")), yaw_rate_radps, t_boot_s
        )

    def encode_velocity_world(
        self, v_w_mps: Sequence[float], yaw_rate_radps: float = 0.0, t_boot_s: float = 0.0
    ) -> bytes:
        """SET_POSITION_TARGET_LOCAL_NED, frame LOCAL_NED (1): world ENU velocity (m/s) and
        yaw rate about z up (rad/s); sent as NED, type_mask 1479."""
        return self._velocity_target(
            MavFrame.LOCAL_NED, enu_to_ned(_vec3(v_w_mps, "v_w_mps")), yaw_rate_radps, t_boot_s
        )

    def encode_command_long(
        self, command: int, params: Sequence[float] = (), confirmation: int = 0
    ) -> bytes:
        """COMMAND_LONG to the target; ``params`` are param1.., missing ones are 0."""
        values = _floats(params, len(params), "params", finite=False) if params else ()
        if len(values) > 7:
            raise MavlinkCodecError(f"params: at most 7, got {len(values)}")
        padded = list(values) + [0.0] * (7 - len(values))
        return self._emit(
            self._tx.command_long_encode(
                self.target_system,
                self.target_component,
                _int_in(command, "command", 0, 65535),
                _int_in(confirmation, "confirmation", 0, 255),
                *padded,
            )
        )

    def encode_arm(self, arm: bool, *, force: bool = False) -> bytes:
        """COMPONENT_ARM_DISARM (400): param1 1 to arm, 0 to disarm; ``force`` skips checks."""
        return self.encode_command_long(
            MavCmd.COMPONENT_ARM_DISARM, (1.0 if arm else 0.0, FORCE_ARM_MAGIC if force else 0.0)
        )

    def encode_takeoff(self, altitude_m: float = math.nan) -> bytes:
        """NAV_TAKEOFF (22) with param7 = ``altitude_m``: ArduCopter reads metres above home,
        PX4 metres AMSL (NaN: its default takeoff altitude). Yaw (param4) NaN: keep heading."""
        return self.encode_command_long(
            MavCmd.NAV_TAKEOFF, (0.0, 0.0, 0.0, math.nan, math.nan, math.nan, altitude_m)
        )

    def encode_land(self) -> bytes:
        """NAV_LAND (21) where the vehicle is."""
        return self.encode_command_long(MavCmd.NAV_LAND, (0.0, 0.0, 0.0, math.nan))

    def encode_set_mode_px4(self, main_mode: int, sub_mode: int = 0) -> bytes:
        """DO_SET_MODE (176) for PX4: param1 custom-mode flag, param2 main mode (6 = OFFBOARD,
        i.e. custom_mode 6 << 16 in heartbeats), param3 sub mode."""
        return self.encode_command_long(
            MavCmd.DO_SET_MODE,
            (
                float(_MODE_FLAG_CUSTOM),
                _int_in(main_mode, "main_mode", 0, 255),
                _int_in(sub_mode, "sub_mode", 0, 255),
            ),
        )

    def encode_set_mode_ardupilot(self, custom_mode: int) -> bytes:
        """DO_SET_MODE (176) for ArduPilot: param1 custom-mode flag, param2 mode number
        (Copter GUIDED 4, LAND 9)."""
        return self.encode_command_long(
            MavCmd.DO_SET_MODE,
            (float(_MODE_FLAG_CUSTOM), _int_in(custom_mode, "custom_mode", 0, 2**24)),
        )


#: Capabilities the simulated vehicle announces in AUTOPILOT_VERSION.
SIM_CAPABILITIES: Final = (
    mavcommon.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavcommon.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | mavcommon.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
)


class VehicleEndpoint(MavlinkEndpoint):
    """The simulator's side: speaks as a PX4 quadrotor autopilot."""

    def __init__(self, system_id: int = 1, component_id: int = 1) -> None:
        super().__init__(system_id, component_id)

    def encode_heartbeat(
        self, custom_mode: int, armed: bool, system_status: int | None = None
    ) -> bytes:
        """HEARTBEAT: quadrotor, autopilot PX4, base_mode custom-mode-enabled (+ armed);
        ``system_status`` defaults to ACTIVE when armed, STANDBY otherwise."""
        base_mode = _MODE_FLAG_CUSTOM | (_MODE_FLAG_ARMED if armed else 0)
        if system_status is None:
            system_status = mavcommon.MAV_STATE_ACTIVE if armed else mavcommon.MAV_STATE_STANDBY
        return self._emit(
            self._tx.heartbeat_encode(
                mavcommon.MAV_TYPE_QUADROTOR,
                mavcommon.MAV_AUTOPILOT_PX4,
                base_mode,
                _int_in(custom_mode, "custom_mode", 0, 2**32 - 1),
                system_status,
            )
        )

    def encode_local_position_ned(
        self, t_boot_s: float, p_w_m: Sequence[float], v_w_mps: Sequence[float]
    ) -> bytes:
        """LOCAL_POSITION_NED of a world-ENU position (m) and velocity (m/s)."""
        p = enu_to_ned(_vec3(p_w_m, "p_w_m"))
        v = enu_to_ned(_vec3(v_w_mps, "v_w_mps"))
        return self._emit(
            self._tx.local_position_ned_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3), *p, *v
            )
        )

    def encode_attitude(
        self,
        t_boot_s: float,
        roll_rad: float,
        pitch_rad: float,
        yaw_w_rad: float,
        omega_b_radps: Sequence[float] = (0.0, 0.0, 0.0),
    ) -> bytes:
        """ATTITUDE of ENU/FLU ZYX Euler angles (rad) and FLU body rates (rad/s)."""
        r, p, y = _floats((roll_rad, pitch_rad, yaw_w_rad), 3, "roll/pitch/yaw")
        return self._emit(
            self._tx.attitude_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3),
                *euler_enu_to_ned(r, p, y),
                *flu_to_frd(_vec3(omega_b_radps, "omega_b_radps")),
            )
        )

    def encode_sys_status(self, remaining_pct: int | None, voltage_v: float | None = None) -> bytes:
        """SYS_STATUS carrying only battery remaining (%, None: -1) and voltage (V, None: not
        sent)."""
        remaining = -1 if remaining_pct is None else _int_in(remaining_pct, "remaining_pct", 0, 100)
        voltage = (
            _UINT16_MAX
            if voltage_v is None
            else _int_in(voltage_v, "voltage_v", 0, _UINT16_MAX - 1, 1e3)
        )
        return self._emit(
            self._tx.sys_status_encode(0, 0, 0, 0, voltage, -1, remaining, 0, 0, 0, 0, 0, 0)
        )

    def encode_extended_sys_state(self, landed_state: LandedState) -> bytes:
        """EXTENDED_SYS_STATE with the landed state (VTOL state undefined)."""
        return self._emit(
            self._tx.extended_sys_state_encode(
                mavcommon.MAV_VTOL_STATE_UNDEFINED, _int_in(landed_state, "landed_state", 0, 255)
            )
        )

    def encode_global_position_int(
        self,
        t_boot_s: float,
        lat_deg: float,
        lon_deg: float,
        alt_amsl_m: float,
        relative_alt_m: float,
        v_w_mps: Sequence[float],
        yaw_w_rad: float | None,
    ) -> bytes:
        """GLOBAL_POSITION_INT: degrees -> degE7, m -> mm, ENU m/s -> NED cm/s, ENU yaw ->
        heading cdeg (None: unknown)."""
        vx, vy, vz = (
            _int_in(c, "v_w_mps", -32768, 32767, 100.0)
            for c in enu_to_ned(_vec3(v_w_mps, "v_w_mps"))
        )
        if yaw_w_rad is None:
            hdg = _UINT16_MAX
        else:
            yaw_ned = yaw_enu_to_ned(_floats((yaw_w_rad,), 1, "yaw_w_rad")[0])
            hdg = round(math.degrees(yaw_ned) % 360.0 * 100.0) % 36000
        return self._emit(
            self._tx.global_position_int_encode(
                _int_in(t_boot_s, "t_boot_s", 0, 2**32 - 1, 1e3),
                _int_in(lat_deg, "lat_deg", -900_000_000, 900_000_000, 1e7),
                _int_in(lon_deg, "lon_deg", -1_800_000_000, 1_800_000_000, 1e7),
                _int_in(alt_amsl_m, "alt_amsl_m", -(2**31), 2**31 - 1, 1e3),
                _int_in(relative_alt_m, "relative_alt_m", -(2**31), 2**31 - 1, 1e3),
                vx,
                vy,
                vz,
                hdg,
            )
        )

    def encode_autopilot_version(
        self, flight_sw_version: int = 0, uid: int = 0, capabilities: int = SIM_CAPABILITIES
    ) -> bytes:
        """AUTOPILOT_VERSION, which MAVSDK keeps asking for until it gets one."""
        return self._emit(
            self._tx.autopilot_version_encode(
                _int_in(capabilities, "capabilities", 0, 2**64 - 1),
                _int_in(flight_sw_version, "flight_sw_version", 0, 2**32 - 1),
                0,
                0,
                0,
                [0] * 8,
                [0] * 8,
                [0] * 8,
                0,
                0,
                _int_in(uid, "uid", 0, 2**64 - 1),
            )
        )
