"""VRPN wire codec, sans-I/O: cookie, message framing, system messages and tracker reports.

Layout (all big-endian, see docs/protocols.md section 2): each side first sends a 24-byte
cookie ``b"vrpn: ver. 07.38  0"`` + 5 NULs, then messages. A message is a 24-byte header
(uint32 length = 24 + payload, uint32 tv_sec, uint32 tv_usec, int32 sender id, int32 type id,
uint32 sequence number) and the payload, padded with zeros to a multiple of 8 bytes.

Sender and type ids are local to the side that sends them; each side names its ids with
sender/type description messages, so a :class:`VrpnConnection` keeps the peer's id -> name maps
and resolves every message to names. Our own ids live in a :class:`VrpnEncoder`.

Times are seconds since the Unix epoch (``t_s``), split on the wire into tv_sec/tv_usec; this
module has no clock: whatever we send is stamped with a time the caller passes in.
Positions are metres and quaternions are (x, y, z, w), both in the tracker's native frame.

The package is split by concern: :mod:`.constants` (the error type, wire constants),
:mod:`.events` (frozen value types), :mod:`.wire` (cookie, header, framing, names, LOB request),
:mod:`.encoder` (our ids and message bytes) and :mod:`.connection` (the state machine and its
client/server roles). Import from ``mocapnav.codecs.vrpn``; the submodules are not API.
"""

from __future__ import annotations

from mocapnav.codecs.vrpn.connection import (
    ConnectionState,
    VrpnClient,
    VrpnConnection,
    VrpnServer,
)
from mocapnav.codecs.vrpn.constants import (
    ACCELERATION,
    ALIGN_BYTES,
    BASE_TYPES,
    CONNECTION_TYPES,
    CONTROL_SENDER,
    COOKIE_BYTES,
    DEFAULT_PORT,
    DISCONNECT,
    HEADER_BYTES,
    LOG_DESCRIPTION,
    MAX_IDS,
    MAX_LOB_BYTES,
    MAX_MESSAGE_BYTES,
    MAX_NAME_BYTES,
    MAX_NAME_PAYLOAD_BYTES,
    MAX_OUTGOING_BYTES,
    PING,
    PONG,
    PONG_BACKLOG_BYTES,
    POS_QUAT,
    SENDER_DESCRIPTION,
    STANDARD_TYPES,
    TEXT,
    TRACKER_TYPES,
    TYPE_DESCRIPTION,
    UDP_DESCRIPTION,
    VELOCITY,
    VERSION_MAJOR,
    VERSION_MINOR,
    VrpnError,
)
from mocapnav.codecs.vrpn.encoder import VrpnEncoder
from mocapnav.codecs.vrpn.events import (
    Cookie,
    Disconnect,
    LobRequest,
    LogDescription,
    Message,
    Ping,
    Pong,
    RawMessage,
    SenderDescription,
    TrackerAcceleration,
    TrackerPose,
    TrackerVelocity,
    TypeDescription,
    UdpDescription,
    VrpnEvent,
)
from mocapnav.codecs.vrpn.wire import (
    MessageFramer,
    decode_cookie,
    decode_lob_request,
    decode_name,
    encode_cookie,
    encode_lob_request,
    encode_message,
    encode_name,
    split_datagram,
)

__all__ = [
    "DEFAULT_PORT",
    "ACCELERATION",
    "ALIGN_BYTES",
    "BASE_TYPES",
    "CONNECTION_TYPES",
    "CONTROL_SENDER",
    "COOKIE_BYTES",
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
    "ConnectionState",
    "Cookie",
    "Disconnect",
    "LobRequest",
    "LogDescription",
    "Message",
    "MessageFramer",
    "Ping",
    "Pong",
    "RawMessage",
    "SenderDescription",
    "TrackerAcceleration",
    "TrackerPose",
    "TrackerVelocity",
    "TypeDescription",
    "UdpDescription",
    "VrpnClient",
    "VrpnConnection",
    "VrpnEncoder",
    "VrpnError",
    "VrpnEvent",
    "VrpnServer",
    "decode_cookie",
    "decode_lob_request",
    "decode_name",
    "encode_cookie",
    "encode_lob_request",
    "encode_message",
    "encode_name",
    "split_datagram",
]
