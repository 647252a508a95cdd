"""MAVLink codec constants, its one error class, the MAV_* enums it uses and autopilot modes.

Conventions and the junk policy are described in :mod:`mocapnav.codecs.mavlink`.
"""

from __future__ import annotations

import enum
from typing import Final, TypeAlias

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.errors import CodecError

Vec3: TypeAlias = tuple[float, float, float]
Quat: TypeAlias = tuple[float, float, float, float]

#: PX4 SITL's MAVLink instance for offboard/companion APIs listens on this UDP port.
PX4_SITL_OFFBOARD_PORT: Final = 14580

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
    GET_HOME_POSITION = 410
    SET_MESSAGE_INTERVAL = 511
    DO_SET_HOME = 179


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



# --- what the simulated vehicles need besides ----------------------------------------------

#: SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK): a set bit = ignore.
TYPEMASK_X_IGNORE: Final = 0x0001
TYPEMASK_Y_IGNORE: Final = 0x0002
TYPEMASK_Z_IGNORE: Final = 0x0004
TYPEMASK_VX_IGNORE: Final = 0x0008
TYPEMASK_VY_IGNORE: Final = 0x0010
TYPEMASK_VZ_IGNORE: Final = 0x0020
TYPEMASK_AX_IGNORE: Final = 0x0040
TYPEMASK_AY_IGNORE: Final = 0x0080
TYPEMASK_AZ_IGNORE: Final = 0x0100
TYPEMASK_FORCE_SET: Final = 0x0200
TYPEMASK_YAW_IGNORE: Final = 0x0400
TYPEMASK_YAW_RATE_IGNORE: Final = 0x0800
#: velocity + yaw (MAVSDK's offboard.set_velocity_ned): 0x09C7.
TYPE_MASK_VELOCITY_YAW: Final = 0x09C7
#: position + yaw: 0x09F8; position alone (yaw and yaw rate ignored): 0x0DF8.
TYPE_MASK_POSITION_YAW: Final = 0x09F8
TYPE_MASK_POSITION: Final = 0x0DF8
#: position + velocity (feed-forward) + yaw (MAVSDK's set_position_velocity_ned): 0x09C0.
TYPE_MASK_POSITION_VELOCITY_YAW: Final = 0x09C0

COPTER_MODE_STABILIZE: Final = 0
COPTER_MODE_LOITER: Final = 5
COPTER_MODE_RTL: Final = 6

#: PX4 main modes a ground station sets besides OFFBOARD (custom_mode = main << 16 | sub << 24).
PX4_MAIN_MODE_POSCTL: Final = 3
PX4_MAIN_MODE_AUTO: Final = 4
