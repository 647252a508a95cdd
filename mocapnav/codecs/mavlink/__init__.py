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
lengths and frames of message ids outside the common dialect (and :mod:`.dialect`'s few
extra messages: PX4's events protocol, ArduPilot's EKF_STATUS_REPORT) are counted and dropped
(:class:`MavlinkStats`; unknown ids apart from bad frames), never raised. As in the MAVLink C
library, a corrupt frame is dropped whole: a false start byte in junk makes the parser take up to
280 following bytes as one bad frame, losing any real frame that begins inside them; parsing
recovers after that. :class:`MavlinkCodecError` is raised only for local misuse: feeding something
that is not bytes, or asking an encoder for a value the wire cannot carry.

Layout: :mod:`.constants` (constants, the error, enums, autopilot modes), :mod:`.frames`
(ENU <-> NED), :mod:`.events` (events and their decoders; :mod:`.event_messages` the events
protocol's and the estimator reports', :mod:`.px4_events` PX4's event ids in words),
:mod:`.dialect` and :mod:`.event_wire` (the messages beyond pymavlink's common dialect and
their encoders), :mod:`.wire` (argument checks,
:class:`MavlinkEndpoint`), :mod:`.peers` (:class:`CompanionEndpoint`, :class:`VehicleEndpoint`),
:mod:`.session` (:class:`VehicleSession`: the command sequences, sans-I/O).
"""

# Every submodule packs and parses with this dialect; the flat module exposed it under this name
# too, and the sans-I/O test reads this file for it.
from pymavlink.dialects.v20 import common as mavcommon  # noqa: F401

from mocapnav.codecs.mavlink.constants import (
    COPTER_MODE_GUIDED,
    COPTER_MODE_LAND,
    COPTER_MODE_LOITER,
    COPTER_MODE_RTL,
    COPTER_MODE_STABILIZE,
    FORCE_ARM_MAGIC,
    MAX_FRAME_BYTES,
    PX4_CUSTOM_MODE_OFFBOARD,
    PX4_MAIN_MODE_AUTO,
    PX4_MAIN_MODE_OFFBOARD,
    PX4_MAIN_MODE_POSCTL,
    PX4_SITL_OFFBOARD_PORT,
    TYPE_MASK_POSITION,
    TYPE_MASK_POSITION_VELOCITY_YAW,
    TYPE_MASK_POSITION_YAW,
    TYPE_MASK_VELOCITY_YAW,
    TYPE_MASK_VELOCITY_YAW_RATE,
    AutopilotFlavour,
    CompanionKind,
    LandedState,
    MavCmd,
    MavFrame,
    MavlinkCodecError,
    MavResult,
    Quat,
    Vec3,
    px4_custom_mode,
    px4_split_custom_mode,
)
from mocapnav.codecs.mavlink.wire import DatagramParser, MavlinkEndpoint
from mocapnav.codecs.mavlink.events import (
    Attitude,
    BatteryStatus,
    CommandAck,
    CommandLong,
    CurrentEventSequence,
    EstimatorReport,
    EventUnavailable,
    GpsGlobalOrigin,
    Heartbeat,
    LandedStateReport,
    LocalPosition,
    MavlinkEvent,
    MavlinkStats,
    MocapPose,
    Odometry,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    Ping,
    RequestEvent,
    SetGpsGlobalOrigin,
    StatusText,
    TimeSync,
    VehicleEventMessage,
    VelocitySetpoint,
    is_offboard_or_guided,
    param_from_wire,
    param_to_wire,
)
from mocapnav.codecs.mavlink.frames import (
    enu_to_ned,
    euler_enu_to_ned,
    euler_from_quat_wxyz,
    euler_ned_to_enu,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_enu_to_ned,
    quat_ned_to_enu,
    quat_wxyz_from_euler,
    yaw_enu_to_ned,
    yaw_ned_to_enu,
)
from mocapnav.codecs.mavlink.peers import (
    SIM_CAPABILITIES,
    CompanionEndpoint,
    VehicleEndpoint,
)
from mocapnav.codecs.mavlink.session import (
    CommandAnswered,
    Requested,
    SessionEvent,
    SessionFailed,
    SessionState,
    SessionStats,
    SessionStatus,
    SessionWarning,
    StateChanged,
    StatusChanged,
    StreamChanged,
    VehicleConnected,
    VehicleSession,
)

__all__ = [
    "PX4_SITL_OFFBOARD_PORT",
    "COPTER_MODE_GUIDED",
    "COPTER_MODE_LAND",
    "FORCE_ARM_MAGIC",
    "MAX_FRAME_BYTES",
    "PX4_CUSTOM_MODE_OFFBOARD",
    "PX4_MAIN_MODE_OFFBOARD",
    "SIM_CAPABILITIES",
    "TYPE_MASK_VELOCITY_YAW_RATE",
    "Attitude",
    "AutopilotFlavour",
    "BatteryStatus",
    "CommandAck",
    "CommandLong",
    "CompanionEndpoint",
    "CompanionKind",
    "Heartbeat",
    "LandedState",
    "LandedStateReport",
    "LocalPosition",
    "MavCmd",
    "MavFrame",
    "MavResult",
    "MavlinkCodecError",
    "DatagramParser",
    "MavlinkEndpoint",
    "MavlinkEvent",
    "MavlinkStats",
    "MocapPose",
    "Quat",
    "Vec3",
    "VehicleEndpoint",
    "VehicleSession",
    "CommandAnswered",
    "Requested",
    "SessionEvent",
    "SessionFailed",
    "SessionState",
    "SessionStats",
    "SessionStatus",
    "SessionWarning",
    "StateChanged",
    "StatusChanged",
    "StreamChanged",
    "VehicleConnected",
    "VelocitySetpoint",
    "enu_to_ned",
    "euler_enu_to_ned",
    "euler_from_quat_wxyz",
    "euler_ned_to_enu",
    "flu_to_frd",
    "frd_to_flu",
    "is_offboard_or_guided",
    "ned_to_enu",
    "px4_custom_mode",
    "px4_split_custom_mode",
    "quat_enu_to_ned",
    "quat_ned_to_enu",
    "quat_wxyz_from_euler",
    "yaw_enu_to_ned",
    "yaw_ned_to_enu",
    "COPTER_MODE_LOITER",
    "COPTER_MODE_RTL",
    "COPTER_MODE_STABILIZE",
    "PX4_MAIN_MODE_AUTO",
    "PX4_MAIN_MODE_POSCTL",
    "TYPE_MASK_POSITION",
    "TYPE_MASK_POSITION_VELOCITY_YAW",
    "TYPE_MASK_POSITION_YAW",
    "TYPE_MASK_VELOCITY_YAW",
    "GpsGlobalOrigin",
    "Odometry",
    "ParamRequestList",
    "ParamRequestRead",
    "ParamSet",
    "Ping",
    "SetGpsGlobalOrigin",
    "StatusText",
    "TimeSync",
    "param_from_wire",
    "param_to_wire",
    "CurrentEventSequence",
    "EstimatorReport",
    "EventUnavailable",
    "RequestEvent",
    "VehicleEventMessage",
]
