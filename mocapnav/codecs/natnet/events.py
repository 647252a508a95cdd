"""NatNet events: one frozen dataclass per message, in the wire's native (mocap) frame."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from mocapnav.codecs.natnet import wire as _wire
from mocapnav.codecs.natnet.wire import (
    MessageId,
    Version4,
    _cstring_bytes,
    _pack,
)

__all__ = [
    "Connect",
    "Description",
    "Disconnect",
    "DisconnectByTimeout",
    "Discovery",
    "EchoRequest",
    "EchoResponse",
    "Frame",
    "KeepAlive",
    "MarkerSetDescription",
    "MessageString",
    "ModelDef",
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
]

# Assigned, not imported by name, so calls on them compile to LOAD_METHOD (see wire.py).
_F32 = _wire._F32
_I32 = _wire._I32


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
