"""OptiTrack NatNet (Motive streaming) codec: datagrams in, frozen events out, and back.

Sans-I/O: :func:`decode` turns one UDP datagram into one event; :func:`encode` turns an event
into one datagram. No sockets, no clock. Every message is ``uint16 id, uint16 payload bytes``
then the payload, little-endian and packed (see docs/protocols.md section 1).

Versions. FRAMEOFDATA and MODELDEF change layout with the NatNet version, which the server
announces in SERVERINFO (:attr:`ServerInfo.version`); pass it to :func:`decode` and
:func:`encode`. Decoding supports 2.0-2.x, 3.0, 3.1, 4.0 and 4.1 (later 4.x minors are read as
4.1); encoding supports 3.0, 3.1, 4.0 and 4.1.

NatNet 4.0 and the precision timestamp: the SDK's C++ client reads the two uint32 precision
timestamp fields only from 4.1 on, its Python sample for every 4.x. Since the frame ends with a
fixed ``int16 params, int32 end tag`` we decide a 4.0 frame by its length: 14 bytes left after
the tick timestamps means the field is there, 6 means it is not. :func:`encode` writes it for
4.0 only when :attr:`Frame.precision_timestamp` is set, so both variants round-trip.

Strictness. Variable layouts (FRAMEOFDATA, MODELDEF) must end exactly at the payload end the
header declares, because a mismatch nearly always means the wrong version. Fixed layouts
ignore bytes past their fields, as the vendor's clients do. Bytes after the declared payload
are ignored. Any malformed input raises :class:`NatNetError` and nothing else.

Markers are counted and skipped, never turned into objects: the flight daemon needs rigid
bodies only, and skipping keeps a 3.x frame decode to a few microseconds.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Mapping
from dataclasses import dataclass, fields
from enum import IntEnum
from types import MappingProxyType
from typing import ClassVar

from mocapnav.errors import CodecError

__all__ = [
    "NAME_FIELD_BYTES",
    "Connect",
    "DatasetType",
    "Description",
    "Disconnect",
    "DisconnectByTimeout",
    "Discovery",
    "EchoRequest",
    "EchoResponse",
    "Frame",
    "KeepAlive",
    "MarkerSetDescription",
    "MessageId",
    "MessageString",
    "ModelDef",
    "NatNetError",
    "NatNetEvent",
    "OpaqueDescription",
    "Request",
    "RequestFrameOfData",
    "RequestModelDef",
    "Response",
    "RigidBody",
    "RigidBodyDescription",
    "ServerInfo",
    "UnknownMessage",
    "UnrecognizedRequest",
    "Version4",
    "decode",
    "encode",
]

Version4 = tuple[int, int, int, int]
"""A four-part version as NatNet sends it, e.g. (3, 0, 0, 0)."""


class NatNetError(CodecError):
    """A NatNet datagram could not be decoded, or an event could not be encoded."""


class MessageId(IntEnum):
    """NatNet message ids (the first uint16 of every datagram)."""

    CONNECT = 0
    SERVERINFO = 1
    REQUEST = 2
    RESPONSE = 3
    REQUEST_MODELDEF = 4
    MODELDEF = 5
    REQUEST_FRAMEOFDATA = 6
    FRAMEOFDATA = 7
    MESSAGESTRING = 8
    DISCONNECT = 9
    KEEPALIVE = 10
    DISCONNECTBYTIMEOUT = 11
    ECHOREQUEST = 12
    ECHORESPONSE = 13
    DISCOVERY = 14
    UNRECOGNIZED_REQUEST = 100


class DatasetType(IntEnum):
    """MODELDEF dataset types."""

    MARKER_SET = 0
    RIGID_BODY = 1
    SKELETON = 2
    FORCE_PLATE = 3
    DEVICE = 4
    CAMERA = 5
    ASSET = 6


NAME_FIELD_BYTES = 256
"""Fixed width of the NUL-padded name in CONNECT, DISCOVERY and SERVERINFO."""

_HEADER = struct.Struct("<HH")
_I32 = struct.Struct("<i")
_I32X2 = struct.Struct("<ii")
_U16 = struct.Struct("<H")
_U64 = struct.Struct("<Q")
_U64X2 = struct.Struct("<QQ")
_F32 = struct.Struct("<f")
_F64 = struct.Struct("<d")
_V3 = struct.Struct("<3f")
_V4 = struct.Struct("<4B")
_RB_3X = struct.Struct("<i3f4ffH")  # id, position, quaternion xyzw, mean error, params
_RB_POSE = struct.Struct("<i3f4f")
_SUFFIX_3X = struct.Struct("<IIdQQQ")  # timecode, subframe, timestamp, three tick stamps
_U32X2 = struct.Struct("<II")  # timecode and subframe; precision seconds and fraction
_TAIL = struct.Struct("<Hi")  # frame params, end-of-data tag
_SERVERINFO_HIRES = struct.Struct("<QHB4B")
_MAX_PAYLOAD = 0xFFFF


# --------------------------------------------------------------------------- events


@dataclass(frozen=True, slots=True)
class _Hello:
    """CONNECT / DISCOVERY payload: who the client is and which stream version it wants.

    ``app_version`` and ``natnet_version`` are None for the empty-payload form Motive also
    accepts. ``subscribed_only`` and ``bitstream_version`` are set only in the 4.x layout.
    """

    client_name: str = ""
    app_version: Version4 | None = None
    natnet_version: Version4 | None = None
    subscribed_only: bool | None = None
    bitstream_version: Version4 | None = None


@dataclass(frozen=True, slots=True)
class Connect(_Hello):
    """Client -> server on the command port: open a session (answered by SERVERINFO)."""

    message_id: ClassVar[MessageId] = MessageId.CONNECT


@dataclass(frozen=True, slots=True)
class Discovery(_Hello):
    """Client broadcast looking for servers (answered by SERVERINFO)."""

    message_id: ClassVar[MessageId] = MessageId.DISCOVERY


@dataclass(frozen=True, slots=True)
class ServerInfo:
    """Server -> client: application and stream versions, clock and data channel.

    ``clock_hz`` (ticks per second of the frame tick timestamps), ``data_port``,
    ``is_multicast`` and ``multicast_group`` (dotted quad) are None in the short pre-3.0 form.
    """

    message_id: ClassVar[MessageId] = MessageId.SERVERINFO
    app_name: str
    app_version: Version4
    natnet_version: Version4
    clock_hz: int | None = None
    data_port: int | None = None
    is_multicast: bool | None = None
    multicast_group: str | None = None

    @property
    def version(self) -> tuple[int, int]:
        """(major, minor) of the stream: the ``version`` argument for :func:`decode`."""
        return self.natnet_version[0], self.natnet_version[1]


@dataclass(frozen=True, slots=True)
class Request:
    """Client -> server command, e.g. ``"FrameRate"`` or ``"Bitstream,4.0"``.

    Bytes that are not UTF-8 survive as surrogate escapes, so a request round-trips exactly;
    use repr() before printing one.
    """

    message_id: ClassVar[MessageId] = MessageId.REQUEST
    command: str


@dataclass(frozen=True, slots=True)
class Response:
    """Server -> client answer to a :class:`Request`; only the request tells its type.

    ``data`` is the raw payload; :attr:`int_value` and :attr:`float_value` read a 4-byte
    answer, :attr:`text` a NUL-terminated one.
    """

    message_id: ClassVar[MessageId] = MessageId.RESPONSE
    data: bytes

    @classmethod
    def from_int(cls, value: int) -> Response:
        """A 4-byte int32 answer."""
        return cls(_pack(_I32, value))

    @classmethod
    def from_float(cls, value: float) -> Response:
        """A 4-byte float32 answer (e.g. to ``"FrameRate"``)."""
        return cls(_pack(_F32, value))

    @classmethod
    def from_text(cls, value: str) -> Response:
        """A NUL-terminated text answer (e.g. to ``"Bitstream"``)."""
        return cls(_cstring_bytes(value, "response text", "surrogateescape"))

    @property
    def int_value(self) -> int | None:
        """The answer as an int32, or None unless it is exactly 4 bytes."""
        return _I32.unpack(self.data)[0] if len(self.data) == 4 else None

    @property
    def float_value(self) -> float | None:
        """The answer as a float32, or None unless it is exactly 4 bytes."""
        return _F32.unpack(self.data)[0] if len(self.data) == 4 else None

    @property
    def text(self) -> str:
        """The answer up to its first NUL, as text."""
        return self.data.split(b"\0", 1)[0].decode("utf-8", "surrogateescape")


@dataclass(frozen=True, slots=True)
class RequestModelDef:
    """Client -> server: ask for MODELDEF. Motive 3.1 wants an int32 ``type_mask`` (e.g. 3)."""

    message_id: ClassVar[MessageId] = MessageId.REQUEST_MODELDEF
    type_mask: int | None = None


@dataclass(frozen=True, slots=True)
class MarkerSetDescription:
    """A MODELDEF marker set: its name and its markers' names."""

    name: str
    marker_names: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class RigidBodyDescription:
    """A MODELDEF rigid body; frames name bodies only by ``id``, this gives the name.

    ``offset_m`` is relative to the parent (mocap frame, metres). Marker offsets (metres) and
    active labels come with 3.0+, marker names with 4.0+; both empty before.
    """

    name: str
    id: int
    parent_id: int = -1
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    marker_offsets_m: tuple[tuple[float, float, float], ...] = ()
    marker_labels: tuple[int, ...] = ()
    marker_names: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class OpaqueDescription:
    """A MODELDEF dataset we do not interpret (skeleton, force plate, device, camera, asset),
    kept as its raw body so MODELDEF re-encodes exactly for the version it came from."""

    type: int
    data: bytes


Description = MarkerSetDescription | RigidBodyDescription | OpaqueDescription


@dataclass(frozen=True, slots=True)
class ModelDef:
    """Server -> client: the data descriptions, in wire order."""

    message_id: ClassVar[MessageId] = MessageId.MODELDEF
    datasets: tuple[Description, ...]

    @property
    def rigid_bodies(self) -> tuple[RigidBodyDescription, ...]:
        """The top-level rigid-body descriptions."""
        return tuple(d for d in self.datasets if isinstance(d, RigidBodyDescription))


@dataclass(frozen=True, slots=True)
class RigidBody:
    """One rigid body of a frame, in the mocap frame (Motive: right-handed, Y-up by default).

    ``p_mc_m`` position (m), ``q_mc_xyzw`` unit quaternion, ``mean_error_m`` mean marker
    error (m), ``params`` the raw int16 flags (bit 0x01 tracking valid).
    """

    id: int
    p_mc_m: tuple[float, float, float]
    q_mc_xyzw: tuple[float, float, float, float]
    mean_error_m: float = 0.0
    params: int = 0x01

    @property
    def tracking_valid(self) -> bool:
        """Motive solved this body in this frame (cleared while it is lost)."""
        return bool(self.params & 0x01)


@dataclass(frozen=True, slots=True)
class Frame:
    """Server -> client FRAMEOFDATA.

    ``timestamp_s``: seconds since Motive started. The three ``*_ticks`` (0 before 3.0) count
    the server's high-resolution clock at camera mid-exposure, at camera data received and at
    transmit; divide by :attr:`ServerInfo.clock_hz`. ``precision_timestamp`` is the raw
    (seconds, fraction) pair of 4.1, or None where the frame has none. ``params``: 0x01
    recording, 0x02 tracked-model list changed. Markers are only counted.
    """

    message_id: ClassVar[MessageId] = MessageId.FRAMEOFDATA
    frame_number: int
    rigid_bodies: tuple[RigidBody, ...] = ()
    timestamp_s: float = 0.0
    mid_exposure_ticks: int = 0
    data_received_ticks: int = 0
    transmit_ticks: int = 0
    timecode: int = 0
    timecode_subframe: int = 0
    precision_timestamp: tuple[int, int] | None = None
    params: int = 0
    n_unlabeled_markers: int = 0
    n_labeled_markers: int = 0

    @property
    def is_recording(self) -> bool:
        """Motive was recording this frame."""
        return bool(self.params & 0x01)

    @property
    def tracked_models_changed(self) -> bool:
        """The tracked-model list changed: request MODELDEF again."""
        return bool(self.params & 0x02)

    def software_latency_s(self, clock_hz: float) -> float:
        """Seconds from camera data received to transmit (Motive's processing time)."""
        return (self.transmit_ticks - self.data_received_ticks) / clock_hz

    def system_latency_s(self, clock_hz: float) -> float:
        """Seconds from camera mid-exposure to transmit (the whole mocap pipeline)."""
        return (self.transmit_ticks - self.mid_exposure_ticks) / clock_hz


@dataclass(frozen=True, slots=True)
class MessageString:
    """Server -> client free text (log message)."""

    message_id: ClassVar[MessageId] = MessageId.MESSAGESTRING
    text: str


@dataclass(frozen=True, slots=True)
class EchoRequest:
    """Client -> server clock probe: ``client_stamp`` is in the client's own units."""

    message_id: ClassVar[MessageId] = MessageId.ECHOREQUEST
    client_stamp: int


@dataclass(frozen=True, slots=True)
class EchoResponse:
    """Server -> client: the echoed ``client_stamp`` and the server's clock in ticks."""

    message_id: ClassVar[MessageId] = MessageId.ECHORESPONSE
    client_stamp: int
    server_ticks: int


@dataclass(frozen=True, slots=True)
class UnrecognizedRequest:
    """Server -> client: the last request was not understood. Motive fills the payload with
    leftover buffer bytes, kept in ``data`` only so the datagram re-encodes exactly."""

    message_id: ClassVar[MessageId] = MessageId.UNRECOGNIZED_REQUEST
    data: bytes = b""


@dataclass(frozen=True, slots=True)
class _Empty:
    """A message without payload."""


@dataclass(frozen=True, slots=True)
class KeepAlive(_Empty):
    """Client -> server: keep a unicast subscription alive."""

    message_id: ClassVar[MessageId] = MessageId.KEEPALIVE


@dataclass(frozen=True, slots=True)
class Disconnect(_Empty):
    """Client -> server: end the session."""

    message_id: ClassVar[MessageId] = MessageId.DISCONNECT


@dataclass(frozen=True, slots=True)
class DisconnectByTimeout(_Empty):
    """Server -> client: the session timed out."""

    message_id: ClassVar[MessageId] = MessageId.DISCONNECTBYTIMEOUT


@dataclass(frozen=True, slots=True)
class RequestFrameOfData(_Empty):
    """Client -> server: send the current frame (polling clients)."""

    message_id: ClassVar[MessageId] = MessageId.REQUEST_FRAMEOFDATA


@dataclass(frozen=True, slots=True)
class UnknownMessage:
    """A message id this codec does not know; returned rather than raised so a receiver can
    skip it."""

    message_id: int
    data: bytes


NatNetEvent = (
    Connect
    | Discovery
    | ServerInfo
    | Request
    | Response
    | RequestModelDef
    | ModelDef
    | Frame
    | MessageString
    | EchoRequest
    | EchoResponse
    | UnrecognizedRequest
    | KeepAlive
    | Disconnect
    | DisconnectByTimeout
    | RequestFrameOfData
    | UnknownMessage
)


# --------------------------------------------------------------------------- versions


@dataclass(frozen=True, slots=True)
class _Layout:
    """Which optional fields a NatNet version carries (see docs/protocols.md section 1)."""

    major: int
    minor: int
    sizes: bool  # 4.1+: int32 byte size after every section count
    rb_markers: bool  # < 3.0: rigid-body markers inside the frame
    rb_params: bool  # 2.6+
    skeletons: bool  # 2.1+
    assets: bool  # 4.1+
    labeled: bool  # 2.3+
    labeled_bytes: int
    force_plates: bool  # 2.9+
    devices: bool  # 2.11+
    latency_float: bool  # < 3.0
    double_timestamp: bool  # 2.7+
    hires: bool  # 3.0+
    precision: bool | None  # True 4.1+, None 4.0 (decided by length), False before
    frame_params: bool  # 2.6+
    description_markers: bool  # 3.0+: marker offsets and labels in rigid-body descriptions
    description_marker_names: bool  # 4.0+


@functools.lru_cache(maxsize=32)
def _layout(major: int, minor: int) -> _Layout:
    if major == 4 and minor > 1:
        minor = 1  # later 4.x streams keep the 4.1 layout
    if major not in (2, 3, 4):
        raise NatNetError(f"unsupported NatNet version {major}.{minor} (2.x, 3.x, 4.x only)")
    if minor < 0:
        raise NatNetError(f"bad NatNet version {major}.{minor}")
    v2 = major == 2
    at_least = (major, minor).__ge__
    labeled_bytes = 4 + 12 + 4 + (2 if at_least((2, 6)) else 0) + (4 if major >= 3 else 0)
    return _Layout(
        major=major,
        minor=minor,
        sizes=at_least((4, 1)),
        rb_markers=v2,
        rb_params=at_least((2, 6)),
        skeletons=at_least((2, 1)),
        assets=at_least((4, 1)),
        labeled=at_least((2, 3)),
        labeled_bytes=labeled_bytes,
        force_plates=at_least((2, 9)),
        devices=at_least((2, 11)),
        latency_float=v2,
        double_timestamp=at_least((2, 7)),
        hires=major >= 3,
        precision=True if at_least((4, 1)) else (None if major == 4 else False),
        frame_params=at_least((2, 6)),
        description_markers=major >= 3,
        description_marker_names=major >= 4,
    )


_LAYOUTS: Mapping[tuple[int, int], _Layout] = MappingProxyType(
    {
        (major, minor): _layout(major, minor)
        for major, minors in ((2, range(13)), (3, range(2)), (4, range(4)))
        for minor in minors
    }
)


def _version_layout(version: tuple[int, int] | None, what: str) -> _Layout:
    if version is None:
        raise NatNetError(f"{what} needs the NatNet version from SERVERINFO")
    try:
        major, minor = int(version[0]), int(version[1])
    except (TypeError, ValueError, IndexError) as exc:
        raise NatNetError(f"bad NatNet version {version!r}") from exc
    return _layout(major, minor)


# --------------------------------------------------------------------------- decoding

# Frames are the hot path (120-360 Hz per server, several bodies each). A frozen dataclass's
# __init__ sets each field through object.__setattr__; calling the slot descriptors' setters
# directly builds the same objects in about 55% of the time. Field order is declaration order;
# tests check these against the dataclass constructors.
_RIGID_BODY_SETTERS = tuple(getattr(RigidBody, f.name).__set__ for f in fields(RigidBody))
_FRAME_SETTERS = tuple(getattr(Frame, f.name).__set__ for f in fields(Frame))


def _new_rigid_body(
    rb_id: int,
    p: tuple[float, ...],
    q: tuple[float, ...],
    error: float,
    params: int,
) -> RigidBody:
    s_id, s_p, s_q, s_error, s_params = _RIGID_BODY_SETTERS
    body = object.__new__(RigidBody)
    s_id(body, rb_id)
    s_p(body, p)
    s_q(body, q)
    s_error(body, error)
    s_params(body, params)
    return body


def _new_frame(
    frame_number: int,
    bodies: tuple[RigidBody, ...],
    timestamp_s: float,
    mid: int,
    received: int,
    transmit: int,
    timecode: int,
    subframe: int,
    precision: tuple[int, int] | None,
    params: int,
    n_unlabeled: int,
    n_labeled: int,
) -> Frame:
    s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11 = _FRAME_SETTERS
    frame = object.__new__(Frame)
    s0(frame, frame_number)
    s1(frame, bodies)
    s2(frame, timestamp_s)
    s3(frame, mid)
    s4(frame, received)
    s5(frame, transmit)
    s6(frame, timecode)
    s7(frame, subframe)
    s8(frame, precision)
    s9(frame, params)
    s10(frame, n_unlabeled)
    s11(frame, n_labeled)
    return frame


def decode(data: bytes, version: tuple[int, int] | None = None) -> NatNetEvent:
    """Decode one NatNet datagram (header included) into an event.

    ``version`` is the stream's (major, minor) from SERVERINFO; only FRAMEOFDATA and MODELDEF
    need it. Raises :class:`NatNetError` on any malformed input.
    """
    if not isinstance(data, bytes):
        data = bytes(data)
    if len(data) < 4:
        raise NatNetError(f"datagram of {len(data)} bytes is shorter than the 4-byte header")
    message_id, size = _HEADER.unpack_from(data)
    end = 4 + size
    if end > len(data):
        raise NatNetError(
            f"message {message_id} declares {size} payload bytes, datagram has {len(data) - 4}"
        )
    try:
        if message_id == 7:  # the hot path first
            return _decode_frame_any(data, end, version)
        decoder = _DECODERS.get(message_id)
        if decoder is None:
            return UnknownMessage(message_id, data[4:end])
        return decoder(data, end, version)
    except NatNetError:
        raise
    except (struct.error, IndexError, ValueError, OverflowError) as exc:
        raise NatNetError(f"malformed message {message_id}: {exc}") from exc


def _truncated(what: str, offset: int) -> NatNetError:
    return NatNetError(f"{what} runs past the payload end at offset {offset}")


def _cstring(data: bytes, offset: int, end: int, what: str) -> tuple[str, int]:
    """A NUL-terminated UTF-8 string at offset; returns it and the offset after the NUL."""
    nul = data.find(b"\0", offset, end)
    if nul < 0:
        raise NatNetError(f"{what} at offset {offset} has no terminating NUL")
    return data[offset:nul].decode("utf-8", "replace"), nul + 1


def _count(data: bytes, offset: int, end: int, what: str, item_bytes: int) -> int:
    """A non-negative int32 count at offset whose items (of at least item_bytes) could fit."""
    if offset + 4 > end:
        raise _truncated(what + " count", offset)
    (n,) = _I32.unpack_from(data, offset)
    if n < 0 or offset + 4 + n * item_bytes > end:
        raise NatNetError(f"{what} count {n} at offset {offset} does not fit the payload")
    return n


def _section_size(data: bytes, offset: int, end: int, what: str) -> int:
    """The 4.1 int32 byte size at offset, checked to fit."""
    if offset + 4 > end:
        raise _truncated(what + " size", offset)
    (size,) = _I32.unpack_from(data, offset)
    if size < 0 or offset + 4 + size > end:
        raise NatNetError(f"{what} size {size} at offset {offset} does not fit the payload")
    return size


def _skip_rigid_bodies_2x(data: bytes, o: int, end: int, n: int, lay: _Layout) -> int:
    """Skip n pre-3.0 rigid-body records (they carry their markers)."""
    for _ in range(n):
        o += _RB_POSE.size
        markers = _count(data, o, end, "rigid-body marker", 20)
        o += 4 + markers * 20 + 4 + (2 if lay.rb_params else 0)  # markers, mean error, params
    return o


def _decode_rigid_bodies_2x(
    data: bytes, o: int, end: int, n: int, lay: _Layout
) -> tuple[tuple[RigidBody, ...], int]:
    bodies = []
    for _ in range(n):
        if o + _RB_POSE.size > end:
            raise _truncated("rigid body", o)
        v = _RB_POSE.unpack_from(data, o)
        o += _RB_POSE.size
        markers = _count(data, o, end, "rigid-body marker", 20)
        o += 4 + markers * 20
        if o + 4 > end:
            raise _truncated("rigid-body mean error", o)
        (error,) = _F32.unpack_from(data, o)
        o += 4
        params = 0x01  # before 2.6 the wire cannot say; Motive sent only tracked bodies
        if lay.rb_params:
            if o + 2 > end:
                raise _truncated("rigid-body params", o)
            (params,) = _U16.unpack_from(data, o)
            o += 2
        bodies.append(RigidBody(v[0], v[1:4], v[4:8], error, params))
    return tuple(bodies), o


def _skip_counted(
    data: bytes, o: int, end: int, lay: _Layout, what: str, item_bytes: int
) -> tuple[int, int]:
    """Skip a section of fixed-size items; returns (count, offset after). With 4.1 sizes the
    size alone says where the section ends: the count is only reported."""
    n = _count(data, o, end, what, 0 if lay.sizes else item_bytes)
    o += 4
    if lay.sizes:
        size = _section_size(data, o, end, what)
        return n, o + 4 + size
    return n, o + n * item_bytes


def _skip_channels(data: bytes, o: int, end: int, lay: _Layout, what: str) -> int:
    """Skip force plates or devices: id, channel count, per channel n float32 values."""
    n = _count(data, o, end, what, 0 if lay.sizes else 8)
    o += 4
    if lay.sizes:
        return o + 4 + _section_size(data, o, end, what)
    for _ in range(n):
        channels = _count(data, o + 4, end, what + " channel", 4)
        o += 8
        for _ in range(channels):
            values = _count(data, o, end, what + " channel value", 4)
            o += 4 + 4 * values
    return o


def _decode_frame_any(data: bytes, end: int, version: tuple[int, int] | None) -> Frame:
    """Try the fast 3.0+ decoder; on anything unexpected let the careful one say what."""
    try:
        lay = _LAYOUTS[version]  # type: ignore[index]
    except (KeyError, TypeError):
        lay = _version_layout(version, "FRAMEOFDATA")
    if lay.hires:
        try:
            frame = _decode_frame_fast(data if len(data) == end else data[:end], lay)
        except (struct.error, ValueError):
            frame = None
        if frame is not None:
            return frame
    return _decode_frame(data, end, lay)


def _decode_frame_fast(data: bytes, lay: _Layout) -> Frame | None:
    """A 3.0+ frame filling all of ``data``, or None when anything is off (then the careful
    decoder finds and reports the fault). Reads past the end raise struct.error. Every count
    and size is checked to be non-negative: a negative one would move the offset backwards."""
    i32 = _I32.unpack_from
    sizes = lay.sizes
    frame_number, n = _I32X2.unpack_from(data, 4)
    o = 12
    if n < 0:
        return None
    if sizes:
        (size,) = i32(data, o)
        if size < 0:
            return None
        o += 4 + size
    else:
        for _ in range(n):
            o = data.index(b"\0", o) + 1
            (m,) = i32(data, o)
            if m < 0:
                return None
            o += 4 + 12 * m
    (n_unlabeled,) = i32(data, o)
    if sizes:
        (size,) = i32(data, o + 4)
        if n_unlabeled < 0 or size < 0:
            return None
        o += 8 + size
    else:
        if n_unlabeled < 0:
            return None
        o += 4 + 12 * n_unlabeled
    (n,) = i32(data, o)
    o += 4
    if sizes:
        (size,) = i32(data, o)
        o += 4
        rb_end = o + size
    if n < 0 or o + 38 * n > len(data):
        return None
    unpack_rb, new_body = _RB_3X.unpack_from, _new_rigid_body
    bodies = []
    for _ in range(n):
        v = unpack_rb(data, o)
        bodies.append(new_body(v[0], v[1:4], v[4:8], v[8], v[9]))
        o += 38
    if sizes and o != rb_end:
        return None
    (n,) = i32(data, o)
    if n < 0:
        return None
    if sizes:
        (size,) = i32(data, o + 4)
        if size < 0:
            return None
        o += 8 + size
        n, size = _I32X2.unpack_from(data, o)  # assets
        if n < 0 or size < 0:
            return None
        o += 8 + size
    else:
        o += 4
        for _ in range(n):
            (bones,) = i32(data, o + 4)
            if bones < 0:
                return None
            o += 8 + 38 * bones
    (n_labeled,) = i32(data, o)
    if sizes:
        (size,) = i32(data, o + 4)
        if n_labeled < 0 or size < 0:
            return None
        o += 8 + size
    else:
        if n_labeled < 0:
            return None
        o += 4 + 26 * n_labeled
    if not sizes and _I32X2.unpack_from(data, o) == (0, 0):
        o += 8  # the common case: no force plates, no devices
    else:
        for _ in range(2):  # force plates, devices
            (n,) = i32(data, o)
            if n < 0:
                return None
            if sizes:
                (size,) = i32(data, o + 4)
                if size < 0:
                    return None
                o += 8 + size
                continue
            o += 4
            for _ in range(n):
                (channels,) = i32(data, o + 4)
                if channels < 0:
                    return None
                o += 8
                for _ in range(channels):
                    (values,) = i32(data, o)
                    if values < 0:
                        return None
                    o += 4 + 4 * values
    timecode, subframe, timestamp, mid, received, transmit = _SUFFIX_3X.unpack_from(data, o)
    left = len(data) - o - 40
    precision = None
    if left == 14 and lay.precision is not False:
        precision = _U32X2.unpack_from(data, o + 40)
    elif left != 6 or lay.precision:
        return None
    params, tag = _TAIL.unpack_from(data, len(data) - 6)
    if tag:
        return None
    return _new_frame(
        frame_number,
        tuple(bodies),
        timestamp,
        mid,
        received,
        transmit,
        timecode,
        subframe,
        precision,
        params,
        n_unlabeled,
        n_labeled,
    )


def _decode_frame(data: bytes, end: int, lay: _Layout) -> Frame:
    """Any supported version, every read bounds-checked against ``end`` with a precise error."""
    if end < 8:
        raise _truncated("frame number", 4)
    (frame_number,) = _I32.unpack_from(data, 4)
    o = 8
    # Marker sets: name, count, positions.
    n = _count(data, o, end, "marker set", 0 if lay.sizes else 5)
    o += 4
    if lay.sizes:
        o += 4 + _section_size(data, o, end, "marker set")
    else:
        for _ in range(n):
            nul = data.find(b"\0", o, end)
            if nul < 0:
                raise NatNetError(f"marker set name at offset {o} has no terminating NUL")
            o = nul + 1
            o += 4 + 12 * _count(data, o, end, "marker-set marker", 12)
    n_unlabeled, o = _skip_counted(data, o, end, lay, "unlabeled marker", 12)
    # Rigid bodies: the part we decode.
    n = _count(data, o, end, "rigid body", 38 if lay.hires else 32)
    o += 4
    rb_end = o + 4 + _section_size(data, o, end, "rigid body") if lay.sizes else -1
    if lay.sizes:
        o += 4
    if lay.rb_markers:
        bodies, o = _decode_rigid_bodies_2x(data, o, end, n, lay)
    else:
        unpack, rb_type = _RB_3X.unpack_from, RigidBody
        bodies_list = []
        for _ in range(n):
            v = unpack(data, o)
            bodies_list.append(rb_type(v[0], v[1:4], v[4:8], v[8], v[9]))
            o += 38
        bodies = tuple(bodies_list)
    if lay.sizes and o != rb_end:
        raise NatNetError(f"rigid-body section ends at offset {o}, its size says {rb_end}")
    if lay.skeletons:
        n = _count(data, o, end, "skeleton", 0 if lay.sizes else 8)
        o += 4
        if lay.sizes:
            o += 4 + _section_size(data, o, end, "skeleton")
        else:
            for _ in range(n):
                bones = _count(data, o + 4, end, "skeleton rigid body", 38 if lay.hires else 32)
                o += 8
                if lay.rb_markers:
                    o = _skip_rigid_bodies_2x(data, o, end, bones, lay)
                else:
                    o += 38 * bones
    if lay.assets:
        _, o = _skip_counted(data, o, end, lay, "asset", 12)
    n_labeled = 0
    if lay.labeled:
        n_labeled, o = _skip_counted(data, o, end, lay, "labeled marker", lay.labeled_bytes)
    if lay.force_plates:
        o = _skip_channels(data, o, end, lay, "force plate")
    if lay.devices:
        o = _skip_channels(data, o, end, lay, "device")
    return _decode_frame_suffix(data, o, end, lay, frame_number, bodies, n_unlabeled, n_labeled)


def _decode_frame_suffix(
    data: bytes,
    o: int,
    end: int,
    lay: _Layout,
    frame_number: int,
    bodies: tuple[RigidBody, ...],
    n_unlabeled: int,
    n_labeled: int,
) -> Frame:
    mid = received = transmit = 0
    if lay.hires:
        if o + _SUFFIX_3X.size > end:
            raise _truncated("frame timestamps", o)
        timecode, subframe, timestamp, mid, received, transmit = _SUFFIX_3X.unpack_from(data, o)
        o += _SUFFIX_3X.size
    else:
        o += 4 if lay.latency_float else 0  # 2.x software latency: the ticks replace it
        ts = _F64 if lay.double_timestamp else _F32
        if o + 8 + ts.size > end:
            raise _truncated("frame timestamps", o)
        timecode, subframe = _U32X2.unpack_from(data, o)
        (timestamp,) = ts.unpack_from(data, o + 8)
        o += 8 + ts.size
    precision = None
    tail = 6 if lay.frame_params else 4
    if lay.precision or (lay.precision is None and end - o == tail + 8):
        if o + 8 > end:
            raise _truncated("precision timestamp", o)
        precision = _U32X2.unpack_from(data, o)
        o += 8
    if o + tail != end:
        raise NatNetError(
            f"frame {frame_number}: {end - o} bytes left at offset {o} where the "
            f"{tail}-byte tail ends the payload (wrong NatNet version?)"
        )
    params, tag = _TAIL.unpack_from(data, o) if tail == 6 else (0, _I32.unpack_from(data, o)[0])
    if tag != 0:
        raise NatNetError(f"frame {frame_number}: end-of-data tag {tag} at offset {end - 4}")
    return Frame(
        frame_number,
        bodies,
        timestamp,
        mid,
        received,
        transmit,
        timecode,
        subframe,
        precision,
        params,
        n_unlabeled,
        n_labeled,
    )


def _decode_hello(data: bytes, end: int, cls: type[_Hello]) -> _Hello:
    size = end - 4
    if size == 0:
        return cls()
    if size < NAME_FIELD_BYTES + 8:
        raise NatNetError(f"{cls.__name__} payload of {size} bytes (need 0 or >= 264)")
    name, _ = _cstring(data, 4, 4 + NAME_FIELD_BYTES, "client name")
    app, natnet = _V4.unpack_from(data, 260), _V4.unpack_from(data, 264)
    if size < NAME_FIELD_BYTES + 13:
        return cls(name, app, natnet)
    return cls(name, app, natnet, bool(data[268]), _V4.unpack_from(data, 269))


def _decode_serverinfo(data: bytes, end: int, version: object) -> ServerInfo:
    size = end - 4
    if size < NAME_FIELD_BYTES + 8:
        raise NatNetError(f"SERVERINFO payload of {size} bytes (need >= 264)")
    name, _ = _cstring(data, 4, 4 + NAME_FIELD_BYTES, "server application name")
    app, natnet = _V4.unpack_from(data, 260), _V4.unpack_from(data, 264)
    if size < NAME_FIELD_BYTES + 8 + _SERVERINFO_HIRES.size:
        return ServerInfo(name, app, natnet)
    clock, port, multicast, *group = _SERVERINFO_HIRES.unpack_from(data, 268)
    return ServerInfo(
        name, app, natnet, clock, port, bool(multicast), ".".join(str(b) for b in group)
    )


def _decode_text(data: bytes, end: int, what: str) -> str:
    nul = data.find(b"\0", 4, end)
    if nul < 0:
        raise NatNetError(f"{what} of {end - 4} bytes has no terminating NUL")
    return data[4:nul].decode("utf-8", "surrogateescape")


def _decode_request_modeldef(data: bytes, end: int, version: object) -> RequestModelDef:
    if end - 4 >= 4:
        return RequestModelDef(_I32.unpack_from(data, 4)[0])
    if end != 4:
        raise NatNetError(f"REQUEST_MODELDEF payload of {end - 4} bytes (need 0 or 4)")
    return RequestModelDef()


def _decode_echo_request(data: bytes, end: int, version: object) -> EchoRequest:
    if end - 4 < 8:
        raise NatNetError(f"ECHOREQUEST payload of {end - 4} bytes (need 8)")
    return EchoRequest(_U64.unpack_from(data, 4)[0])


def _decode_echo_response(data: bytes, end: int, version: object) -> EchoResponse:
    if end - 4 < 16:
        raise NatNetError(f"ECHORESPONSE payload of {end - 4} bytes (need 16)")
    return EchoResponse(*_U64X2.unpack_from(data, 4))


# --- MODELDEF


def _decode_rigid_body_description(
    data: bytes, o: int, end: int, lay: _Layout
) -> tuple[RigidBodyDescription, int]:
    name, o = _cstring(data, o, end, "rigid-body name")
    if o + 20 > end:
        raise _truncated("rigid-body description", o)
    rb_id, parent = _I32X2.unpack_from(data, o)
    offset = _V3.unpack_from(data, o + 8)
    o += 20
    if not lay.description_markers:
        return RigidBodyDescription(name, rb_id, parent, offset), o
    n = _count(data, o, end, "rigid-body description marker", 16)
    o += 4
    offsets = tuple(_V3.unpack_from(data, o + 12 * i) for i in range(n))
    o += 12 * n
    labels = struct.unpack_from(f"<{n}i", data, o)
    o += 4 * n
    names: list[str] = []
    if lay.description_marker_names:
        for _ in range(n):
            marker_name, o = _cstring(data, o, end, "rigid-body marker name")
            names.append(marker_name)
    return RigidBodyDescription(name, rb_id, parent, offset, offsets, labels, tuple(names)), o


def _skip_strings(data: bytes, o: int, end: int, n: int, what: str) -> int:
    for _ in range(n):
        _, o = _cstring(data, o, end, what)
    return o


def _skip_description(data: bytes, o: int, end: int, kind: int, lay: _Layout) -> int:
    """Offset after a 3.x/4.0 dataset body we keep opaque (no size field to skip by)."""
    if kind == DatasetType.SKELETON:
        _, o = _cstring(data, o, end, "skeleton name")
        bones = _count(data, o + 4, end, "skeleton bone", 20)
        o += 8
        for _ in range(bones):
            _, o = _decode_rigid_body_description(data, o, end, lay)
        return o
    if kind == DatasetType.CAMERA:
        _, o = _cstring(data, o, end, "camera name")
        return o + 28
    if kind == DatasetType.ASSET:
        _, o = _cstring(data, o, end, "asset name")
        bones = _count(data, o + 8, end, "asset rigid body", 20)
        o += 12
        for _ in range(bones):
            _, o = _decode_rigid_body_description(data, o, end, lay)
        markers = _count(data, o, end, "asset marker", 23)
        o += 4
        for _ in range(markers):
            _, o = _cstring(data, o, end, "asset marker name")
            o += 22  # id, position, size, params
        return o
    if kind in (DatasetType.FORCE_PLATE, DatasetType.DEVICE) and lay.major >= 3:
        o += 4  # id
        if kind == DatasetType.DEVICE:
            _, o = _cstring(data, o, end, "device name")
        _, o = _cstring(data, o, end, "serial number")
        if kind == DatasetType.FORCE_PLATE:
            o += 8 + 12 + 12 * 12 * 4 + 12 * 4  # size, origin, calibration matrix, corners
        n = _count(data, o + 8, end, "channel name", 1)
        return _skip_strings(data, o + 12, end, n, "channel name")
    raise NatNetError(f"cannot skip MODELDEF dataset type {kind} in NatNet {lay.major}.{lay.minor}")


def _decode_modeldef(data: bytes, end: int, version: tuple[int, int] | None) -> ModelDef:
    lay = _version_layout(version, "MODELDEF")
    n = _count(data, 4, end, "dataset", 8 if lay.sizes else 4)
    o = 8
    datasets: list[Description] = []
    for _ in range(n):
        if o + 4 > end:
            raise _truncated("dataset type", o)
        (kind,) = _I32.unpack_from(data, o)
        o += 4
        body_end = -1
        if lay.sizes:
            body_end = o + 4 + _section_size(data, o, end, "dataset")
            o += 4
        start = o
        item: Description
        if kind == DatasetType.MARKER_SET:
            name, o = _cstring(data, o, end, "marker set name")
            markers = _count(data, o, end, "marker set marker", 1)
            names = []
            o += 4
            for _ in range(markers):
                marker_name, o = _cstring(data, o, end, "marker name")
                names.append(marker_name)
            item = MarkerSetDescription(name, tuple(names))
        elif kind == DatasetType.RIGID_BODY:
            item, o = _decode_rigid_body_description(data, o, end, lay)
        else:
            o = body_end if lay.sizes else _skip_description(data, o, end, kind, lay)
            if o > end:
                raise _truncated(f"dataset type {kind}", start)
            item = OpaqueDescription(kind, data[start:o])
        if lay.sizes and o != body_end:
            raise NatNetError(f"dataset at offset {start} ends at {o}, its size says {body_end}")
        datasets.append(item)
    if o != end:
        raise NatNetError(f"MODELDEF ends at offset {o} but the payload at {end}")
    return ModelDef(tuple(datasets))


_DECODERS = {
    MessageId.CONNECT: lambda d, e, v: _decode_hello(d, e, Connect),
    MessageId.DISCOVERY: lambda d, e, v: _decode_hello(d, e, Discovery),
    MessageId.SERVERINFO: _decode_serverinfo,
    MessageId.REQUEST: lambda d, e, v: Request(_decode_text(d, e, "REQUEST")),
    MessageId.RESPONSE: lambda d, e, v: Response(d[4:e]),
    MessageId.REQUEST_MODELDEF: _decode_request_modeldef,
    MessageId.MODELDEF: _decode_modeldef,
    MessageId.MESSAGESTRING: lambda d, e, v: MessageString(_decode_text(d, e, "MESSAGESTRING")),
    MessageId.ECHOREQUEST: _decode_echo_request,
    MessageId.ECHORESPONSE: _decode_echo_response,
    MessageId.UNRECOGNIZED_REQUEST: lambda d, e, v: UnrecognizedRequest(d[4:e]),
    MessageId.KEEPALIVE: lambda d, e, v: KeepAlive(),
    MessageId.DISCONNECT: lambda d, e, v: Disconnect(),
    MessageId.DISCONNECTBYTIMEOUT: lambda d, e, v: DisconnectByTimeout(),
    MessageId.REQUEST_FRAMEOFDATA: lambda d, e, v: RequestFrameOfData(),
}


# --------------------------------------------------------------------------- encoding


def encode(event: NatNetEvent, version: tuple[int, int] | None = None) -> bytes:
    """Encode an event as one NatNet datagram (header included).

    ``version`` (major, minor) is needed for FRAMEOFDATA and MODELDEF (3.0-4.1). Floats go
    out as float32, so only float32-exact values come back unchanged. Optional data that is
    absent is written as zeros (e.g. the 4.1 precision timestamp); data the target version
    cannot carry raises :class:`NatNetError` rather than being dropped.
    """
    encoder = _ENCODERS.get(type(event))
    if encoder is None:
        raise NatNetError(f"cannot encode {type(event).__name__} as a NatNet message")
    try:
        payload = encoder(event, version)
        message_id = int(event.message_id)
        if isinstance(event, UnknownMessage) and message_id in _KNOWN_IDS:
            raise NatNetError(f"message id {message_id} is known: use its own event class")
        if len(payload) > _MAX_PAYLOAD:
            raise NatNetError(f"payload of {len(payload)} bytes exceeds {_MAX_PAYLOAD}")
        return _HEADER.pack(message_id, len(payload)) + payload
    except NatNetError:
        raise
    except (struct.error, TypeError, ValueError, OverflowError) as exc:
        raise NatNetError(f"cannot encode {type(event).__name__}: {exc}") from exc


def _pack(fmt: struct.Struct, *values: object) -> bytes:
    try:
        return fmt.pack(*values)
    except struct.error as exc:
        raise NatNetError(f"value out of range for {fmt.format!r}: {values!r}") from exc


def _cstring_bytes(text: str, what: str, errors: str = "strict") -> bytes:
    raw = text.encode("utf-8", errors)
    if b"\0" in raw:
        raise NatNetError(f"{what} {text!r} contains a NUL")
    return raw + b"\0"


def _name_field(name: str, what: str) -> bytes:
    raw = _cstring_bytes(name, what)
    if len(raw) > NAME_FIELD_BYTES:
        raise NatNetError(f"{what} {name!r} is longer than {NAME_FIELD_BYTES - 1} bytes")
    return raw.ljust(NAME_FIELD_BYTES, b"\0")


def _encode_hello(event: _Hello, version: object) -> bytes:
    has_tail = (event.subscribed_only, event.bitstream_version) != (None, None)
    if event.app_version is None or event.natnet_version is None:
        if event.client_name or has_tail or event.app_version != event.natnet_version:
            raise NatNetError("the empty CONNECT/DISCOVERY form has no name or versions")
        return b""
    out = _name_field(event.client_name, "client name")
    out += _pack(_V4, *event.app_version) + _pack(_V4, *event.natnet_version)
    if has_tail:
        if event.subscribed_only is None or event.bitstream_version is None:
            raise NatNetError("the 4.x CONNECT layout needs subscribed_only and bitstream_version")
        out += bytes((bool(event.subscribed_only),)) + _pack(_V4, *event.bitstream_version)
    return out


def _encode_serverinfo(info: ServerInfo, version: object) -> bytes:
    out = _name_field(info.app_name, "application name")
    out += _pack(_V4, *info.app_version) + _pack(_V4, *info.natnet_version)
    hires = (info.clock_hz, info.data_port, info.is_multicast, info.multicast_group)
    if hires == (None, None, None, None):
        return out
    if None in hires:
        raise NatNetError("SERVERINFO needs all of clock_hz, data_port, is_multicast, group")
    octets = str(info.multicast_group).split(".")
    if len(octets) != 4 or not all(o.isdigit() for o in octets):
        raise NatNetError(f"multicast group {info.multicast_group!r} is not a dotted quad")
    group = [int(o) for o in octets]
    return out + _pack(
        _SERVERINFO_HIRES, info.clock_hz, info.data_port, bool(info.is_multicast), *group
    )


def _encode_frame(frame: Frame, version: tuple[int, int] | None) -> bytes:
    lay = _version_layout(version, "FRAMEOFDATA")
    if not lay.hires:
        raise NatNetError("FRAMEOFDATA encoding needs NatNet 3.0 or later")
    if frame.n_unlabeled_markers or frame.n_labeled_markers:
        raise NatNetError("cannot encode markers: frames carry only their counts")
    empty = b"\0" * (8 if lay.sizes else 4)  # count 0 (and its size 0)
    bodies = b"".join(
        _RB_3X.pack(b.id, *b.p_mc_m, *b.q_mc_xyzw, b.mean_error_m, b.params)
        for b in frame.rigid_bodies
    )
    parts = [_pack(_I32, frame.frame_number), empty, empty, _I32.pack(len(frame.rigid_bodies))]
    if lay.sizes:
        parts.append(_I32.pack(len(bodies)))
    parts += [bodies, empty]  # rigid bodies, skeletons
    if lay.assets:
        parts.append(empty)
    parts += [empty, empty, empty]  # labeled markers, force plates, devices
    parts.append(
        _SUFFIX_3X.pack(
            frame.timecode,
            frame.timecode_subframe,
            frame.timestamp_s,
            frame.mid_exposure_ticks,
            frame.data_received_ticks,
            frame.transmit_ticks,
        )
    )
    if lay.precision or (lay.precision is None and frame.precision_timestamp is not None):
        parts.append(_U32X2.pack(*(frame.precision_timestamp or (0, 0))))
    elif frame.precision_timestamp is not None:
        raise NatNetError(f"NatNet {lay.major}.{lay.minor} frames have no precision timestamp")
    parts.append(_TAIL.pack(frame.params, 0))
    return b"".join(parts)


def _encode_rigid_body_description(rb: RigidBodyDescription, lay: _Layout) -> bytes:
    out = _cstring_bytes(rb.name, "rigid-body name")
    out += _I32X2.pack(rb.id, rb.parent_id) + _V3.pack(*rb.offset_m)
    n = len(rb.marker_offsets_m)
    labels = rb.marker_labels or (0,) * n
    names = rb.marker_names or ("",) * n
    if not lay.description_markers:
        if n or rb.marker_labels or rb.marker_names:
            raise NatNetError("rigid-body descriptions carry markers only from NatNet 3.0")
        return out
    if len(labels) != n or len(names) != n:
        raise NatNetError(f"rigid body {rb.id}: {n} marker offsets but other marker counts differ")
    if rb.marker_names and not lay.description_marker_names:
        raise NatNetError("rigid-body descriptions carry marker names only from NatNet 4.0")
    out += _I32.pack(n) + b"".join(_V3.pack(*m) for m in rb.marker_offsets_m)
    out += struct.pack(f"<{n}i", *labels)
    if lay.description_marker_names:
        out += b"".join(_cstring_bytes(m, "marker name") for m in names)
    return out


def _encode_modeldef(model: ModelDef, version: tuple[int, int] | None) -> bytes:
    lay = _version_layout(version, "MODELDEF")
    if not lay.hires:
        raise NatNetError("MODELDEF encoding needs NatNet 3.0 or later")
    parts = [_I32.pack(len(model.datasets))]
    for item in model.datasets:
        if isinstance(item, MarkerSetDescription):
            kind = DatasetType.MARKER_SET
            body = _cstring_bytes(item.name, "marker set name") + _I32.pack(len(item.marker_names))
            body += b"".join(_cstring_bytes(m, "marker name") for m in item.marker_names)
        elif isinstance(item, RigidBodyDescription):
            kind, body = DatasetType.RIGID_BODY, _encode_rigid_body_description(item, lay)
        elif isinstance(item, OpaqueDescription):
            if item.type in (DatasetType.MARKER_SET, DatasetType.RIGID_BODY):
                raise NatNetError(f"dataset type {item.type} must be a description object")
            kind, body = item.type, bytes(item.data)
        else:
            raise NatNetError(f"cannot encode dataset {type(item).__name__}")
        parts.append(_I32.pack(kind))
        if lay.sizes:
            parts.append(_I32.pack(len(body)))
        parts.append(body)
    return b"".join(parts)


_KNOWN_IDS = frozenset(int(m) for m in MessageId)

_ENCODERS = {
    Connect: _encode_hello,
    Discovery: _encode_hello,
    ServerInfo: _encode_serverinfo,
    Request: lambda e, v: _cstring_bytes(e.command, "request", "surrogateescape"),
    Response: lambda e, v: bytes(e.data),
    RequestModelDef: lambda e, v: b"" if e.type_mask is None else _pack(_I32, e.type_mask),
    ModelDef: _encode_modeldef,
    Frame: _encode_frame,
    MessageString: lambda e, v: _cstring_bytes(e.text, "message", "surrogateescape"),
    EchoRequest: lambda e, v: _pack(_U64, e.client_stamp),
    EchoResponse: lambda e, v: _pack(_U64X2, e.client_stamp, e.server_ticks),
    UnrecognizedRequest: lambda e, v: bytes(e.data),
    KeepAlive: lambda e, v: b"",
    Disconnect: lambda e, v: b"",
    DisconnectByTimeout: lambda e, v: b"",
    RequestFrameOfData: lambda e, v: b"",
    UnknownMessage: lambda e, v: bytes(e.data),
}
