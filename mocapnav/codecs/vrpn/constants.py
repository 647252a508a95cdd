"""VRPN error type, wire constants and struct layouts (big-endian, docs/protocols.md section 2)."""

from __future__ import annotations

import struct

from mocapnav.errors import CodecError

__all__ = [
    "ACCELERATION",
    "ALIGN_BYTES",
    "BASE_TYPES",
    "CONNECTION_TYPES",
    "CONTROL_SENDER",
    "COOKIE_BYTES",
    "DEFAULT_PORT",
    "DISCONNECT",
    "HEADER_BYTES",
    "LOG_DESCRIPTION",
    "MAX_IDS",
    "MAX_LOB_BYTES",
    "MAX_MESSAGE_BYTES",
    "MAX_NAME_BYTES",
    "MAX_NAME_PAYLOAD_BYTES",
    "MAX_OUTGOING_BYTES",
    "PING",
    "PONG",
    "PONG_BACKLOG_BYTES",
    "POS_QUAT",
    "SENDER_DESCRIPTION",
    "STANDARD_TYPES",
    "TEXT",
    "TRACKER_TYPES",
    "TYPE_DESCRIPTION",
    "UDP_DESCRIPTION",
    "VELOCITY",
    "VERSION_MAJOR",
    "VERSION_MINOR",
    "VrpnError",
]


class VrpnError(CodecError):
    """VRPN bytes could not be decoded, or a message could not be encoded."""


DEFAULT_PORT = 3883   # vrpn_DEFAULT_LISTEN_PORT_NO, also Motive's
VERSION_MAJOR = 7
VERSION_MINOR = 38
COOKIE_BYTES = 24
HEADER_BYTES = 24
ALIGN_BYTES = 8
# vrpn_CONNECTION_TCP_BUFLEN: a stock peer marshals every message into a buffer this big, so a
# longer length field is garbage, and refusing it keeps our stream buffer bounded.
MAX_MESSAGE_BYTES = 64_000
# vrpn_CONNECTION_MAX_XLATION_TABLE_SIZE: a stock peer refuses ids at or beyond this.
MAX_IDS = 2000
# A stock peer refuses description payloads longer than its 100-byte cName.
MAX_NAME_PAYLOAD_BYTES = 100
MAX_NAME_BYTES = MAX_NAME_PAYLOAD_BYTES - 4 - 1
# A stock peer reads the LOB request into char[1000].
MAX_LOB_BYTES = 1000
# Pings are answered only while fewer bytes than this wait to be sent: answering is optional,
# and a peer must not be able to grow our output buffer by flooding pings.
PONG_BACKLOG_BYTES = 64_000
MAX_OUTGOING_BYTES = 1 << 20

SENDER_DESCRIPTION = -1
TYPE_DESCRIPTION = -2
UDP_DESCRIPTION = -3
LOG_DESCRIPTION = -4
DISCONNECT = -5

CONTROL_SENDER = "VRPN Control"
CONNECTION_TYPES = (
    "VRPN_Connection_Got_First_Connection",
    "VRPN_Connection_Got_Connection",
    "VRPN_Connection_Dropped_Connection",
    "VRPN_Connection_Dropped_Last_Connection",
)
POS_QUAT = "vrpn_Tracker Pos_Quat"
VELOCITY = "vrpn_Tracker Velocity"
ACCELERATION = "vrpn_Tracker Acceleration"
TRACKER_TYPES = (
    POS_QUAT,
    VELOCITY,
    ACCELERATION,
    "vrpn_Tracker To_Room",
    "vrpn_Tracker Unit_To_Sensor",
    "vrpn_Tracker Request_Tracker_To_Room",
    "vrpn_Tracker Request_Unit_To_Sensor",
    "vrpn_Tracker Workspace",
    "vrpn_Tracker Request_Tracker_Workspace",
    "vrpn_Tracker set_update_rate",
    "vrpn_Tracker Reset_Origin",
)
TEXT = "vrpn_Base text_message"
PING = "vrpn_Base ping_message"
PONG = "vrpn_Base pong_message"
BASE_TYPES = (TEXT, PING, PONG)
# What a stock tracker client (vrpn_print_devices) describes first, in its order.
STANDARD_TYPES = CONNECTION_TYPES + TRACKER_TYPES + BASE_TYPES

_POS_QUAT = struct.Struct(">ii3d4d")
_VECTOR_QUAT_DT = struct.Struct(">ii3d4dd")
_LOG_LENGTHS = struct.Struct(">ii")
