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
"""

from __future__ import annotations

import enum
import math
import operator
import struct
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

from mocapnav.errors import CodecError


class VrpnError(CodecError):
    """VRPN bytes could not be decoded, or a message could not be encoded."""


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

_HEADER = struct.Struct(">IIIiiI")
_U32 = struct.Struct(">I")
_POS_QUAT = struct.Struct(">ii3d4d")
_VECTOR_QUAT_DT = struct.Struct(">ii3d4dd")
_LOG_LENGTHS = struct.Struct(">ii")
_MAGIC_MAJOR = b"vrpn: ver. %02d." % VERSION_MAJOR


# ---------------------------------------------------------------------------------------------
# Events


@dataclass(frozen=True, slots=True)
class Cookie:
    """The 24-byte greeting: VRPN minor version and the log mode asked of the peer (0..3)."""

    minor: int = VERSION_MINOR
    log_mode: int = 0


@dataclass(frozen=True, slots=True)
class RawMessage:
    """One framed message with ids unresolved; ``offset`` is where its header started."""

    type_id: int
    sender_id: int
    payload: bytes
    t_s: float
    seq: int
    offset: int = field(default=0, compare=False)


@dataclass(frozen=True, slots=True)
class SenderDescription:
    """The peer names its sender (device) id ``sender_id``."""

    sender_id: int
    name: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class TypeDescription:
    """The peer names its message type id ``type_id``."""

    type_id: int
    name: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class UdpDescription:
    """The peer listens for our unreliable messages on UDP ``host``:``port``."""

    port: int
    host: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class LogDescription:
    """The peer asks us to log (mode bits: 1 incoming, 2 outgoing) into the named files."""

    log_mode: int
    in_name: str
    out_name: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class Disconnect:
    """The peer says it is going away."""

    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class TrackerPose:
    """``vrpn_Tracker Pos_Quat``: pose of one sensor of device ``sender``, tracker frame."""

    sender: str
    sensor: int
    p_mc_m: tuple[float, float, float]
    q_mc_xyzw: tuple[float, float, float, float]
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class TrackerVelocity:
    """``vrpn_Tracker Velocity``: linear velocity, and the rotation made over ``dt_s``."""

    sender: str
    sensor: int
    v_mc_mps: tuple[float, float, float]
    dq_mc_xyzw: tuple[float, float, float, float]
    dt_s: float
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class TrackerAcceleration:
    """``vrpn_Tracker Acceleration``: linear acceleration, and its rotation over ``dt_s``."""

    sender: str
    sensor: int
    a_mc_mps2: tuple[float, float, float]
    dq_mc_xyzw: tuple[float, float, float, float]
    dt_s: float
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class Ping:
    """``vrpn_Base ping_message`` for device ``sender``: the peer asks whether it is alive."""

    sender: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class Pong:
    """``vrpn_Base pong_message`` from device ``sender``: the answer to a ping."""

    sender: str
    t_s: float
    seq: int


@dataclass(frozen=True, slots=True)
class Message:
    """Any other message. Names are None while the peer has not described the id."""

    sender: str | None
    type_name: str | None
    sender_id: int
    type_id: int
    payload: bytes
    t_s: float
    seq: int


VrpnEvent = (
    Cookie
    | SenderDescription
    | TypeDescription
    | UdpDescription
    | LogDescription
    | Disconnect
    | TrackerPose
    | TrackerVelocity
    | TrackerAcceleration
    | Ping
    | Pong
    | Message
)


@dataclass(frozen=True, slots=True)
class LobRequest:
    """Default-mode connect request (UDP to server:3883): "call me back on TCP host:port"."""

    host: str
    port: int


# ---------------------------------------------------------------------------------------------
# Cookie, header, names, time


def encode_cookie(log_mode: int = 0, minor: int = VERSION_MINOR) -> bytes:
    """The 24-byte cookie: magic, two spaces, the log mode as an ASCII digit, 5 NULs."""
    if not 0 <= log_mode <= 3:
        raise VrpnError(f"cookie log mode must be 0..3, got {log_mode!r}")
    if not 0 <= minor <= 99:
        raise VrpnError(f"cookie minor version must be 0..99, got {minor!r}")
    return b"%s%02d  %d" % (_MAGIC_MAJOR, minor, log_mode) + b"\0" * 5


def decode_cookie(data: bytes) -> Cookie:
    """Check a cookie as stock VRPN does: the magic through its last '.', then any minor
    version (older servers send 07.35) and a log-mode digit 0..3."""
    if len(data) != COOKIE_BYTES:
        raise VrpnError(f"cookie at offset 0: need {COOKIE_BYTES} bytes, got {len(data)}")
    if data[: len(_MAGIC_MAJOR)] != _MAGIC_MAJOR:
        raise VrpnError(
            f"cookie at offset 0: expected {_MAGIC_MAJOR!r} (VRPN major {VERSION_MAJOR}), "
            f"got {bytes(data[:16])!r}"
        )
    minor_digits = data[14:16]
    if not minor_digits.isdigit():
        raise VrpnError(f"cookie at offset 14: minor version {bytes(minor_digits)!r} not digits")
    log_mode = data[18] - ord("0")
    if not 0 <= log_mode <= 3:
        raise VrpnError(f"cookie at offset 18: log mode byte {data[18]:#04x} is not '0'..'3'")
    return Cookie(minor=int(minor_digits), log_mode=log_mode)


def _padded(length: int) -> int:
    return (length + ALIGN_BYTES - 1) // ALIGN_BYTES * ALIGN_BYTES


def _split_time(t_s: float) -> tuple[int, int]:
    if not (math.isfinite(t_s) and 0.0 <= t_s < 2.0**32):
        raise VrpnError(f"message time must be 0 <= t_s < 2**32 seconds, got {t_s!r}")
    sec = math.floor(t_s)
    usec = round((t_s - sec) * 1e6)
    if usec == 1_000_000:
        sec, usec = sec + 1, 0
    if sec >= 2**32:
        raise VrpnError(f"message time {t_s!r} does not fit tv_sec")
    return sec, usec


def encode_message(type_id: int, sender_id: int, payload: bytes, t_s: float, seq: int) -> bytes:
    """Header + payload + zero padding to a multiple of 8. ``t_s`` is rounded to microseconds."""
    if len(payload) > MAX_MESSAGE_BYTES - HEADER_BYTES:
        raise VrpnError(f"payload of {len(payload)} bytes exceeds VRPN's {MAX_MESSAGE_BYTES}")
    if not (-(2**31) <= type_id < 2**31 and -(2**31) <= sender_id < 2**31):
        raise VrpnError(f"type id {type_id} or sender id {sender_id} does not fit int32")
    if not 0 <= seq < 2**32:
        raise VrpnError(f"sequence number {seq} does not fit uint32")
    sec, usec = _split_time(t_s)
    length = HEADER_BYTES + len(payload)
    pad = b"\0" * (_padded(length) - length)
    return _HEADER.pack(length, sec, usec, sender_id, type_id, seq) + payload + pad


def _check_length(length: int, offset: int) -> None:
    if not HEADER_BYTES <= length <= MAX_MESSAGE_BYTES:
        raise VrpnError(
            f"message at offset {offset}: length field {length} outside "
            f"{HEADER_BYTES}..{MAX_MESSAGE_BYTES}"
        )


def _raw_at(buf: bytes | bytearray, off: int, base: int) -> tuple[RawMessage, int]:
    """Decode the whole message at ``off`` (caller checked it is all there); return it and the
    offset of the next one. ``base`` turns buffer offsets into stream offsets."""
    length, sec, usec, sender_id, type_id, seq = _HEADER.unpack_from(buf, off)
    raw = RawMessage(
        type_id=type_id,
        sender_id=sender_id,
        payload=bytes(buf[off + HEADER_BYTES : off + length]),
        t_s=sec + usec / 1_000_000,
        seq=seq,
        offset=base + off,
    )
    return raw, off + _padded(length)


def split_datagram(data: bytes) -> list[RawMessage]:
    """Frame a UDP datagram, which holds whole messages only (padding included)."""
    data = bytes(data)
    out: list[RawMessage] = []
    off, n = 0, len(data)
    while off < n:
        if n - off < HEADER_BYTES:
            raise VrpnError(f"datagram offset {off}: {n - off} bytes left, header needs 24")
        (length,) = _U32.unpack_from(data, off)
        _check_length(length, off)
        if _padded(length) > n - off:
            raise VrpnError(
                f"datagram offset {off}: message needs {_padded(length)} bytes, {n - off} left"
            )
        raw, off = _raw_at(data, off, 0)
        out.append(raw)
    return out


class MessageFramer:
    """Cuts a TCP byte stream (cookie first, by default) into cookie and messages.

    Holds at most one incomplete message (< 64 000 bytes) between calls. A length field that
    no VRPN peer can send raises :class:`VrpnError` as soon as its 4 bytes arrive; any other
    incomplete tail stays buffered (see :attr:`pending_bytes`) until more bytes complete it.
    """

    def __init__(self, *, expect_cookie: bool = True) -> None:
        self._buf = bytearray()
        self._base = 0
        self._need_cookie = expect_cookie

    @property
    def pending_bytes(self) -> int:
        """Bytes received but not yet part of a whole cookie or message."""
        return len(self._buf)

    @property
    def offset(self) -> int:
        """Stream offset of the first pending byte."""
        return self._base

    def feed(self, data: bytes) -> list[Cookie | RawMessage]:
        """Append ``data``; return every cookie/message it completes, in order."""
        buf = self._buf
        buf += data
        out: list[Cookie | RawMessage] = []
        off, n = 0, len(buf)
        if self._need_cookie:
            if n < COOKIE_BYTES:
                return out
            out.append(decode_cookie(bytes(buf[:COOKIE_BYTES])))
            self._need_cookie = False
            off = COOKIE_BYTES
        while n - off >= 4:
            (length,) = _U32.unpack_from(buf, off)
            _check_length(length, self._base + off)
            if n - off < _padded(length):
                break
            raw, off = _raw_at(buf, off, self._base)
            out.append(raw)
        del buf[:off]
        self._base += off
        return out


def encode_name(name: str) -> bytes:
    """Description payload: uint32 byte count including the NUL, the name, a NUL."""
    try:
        raw = name.encode("utf-8", "surrogateescape")
    except UnicodeEncodeError as exc:
        raise VrpnError(f"name {name!r} cannot be encoded: {exc}") from None
    if not raw or b"\0" in raw or len(raw) > MAX_NAME_BYTES:
        raise VrpnError(f"name {name!r} must be 1..{MAX_NAME_BYTES} bytes without NUL")
    return _U32.pack(len(raw) + 1) + raw + b"\0"


def _cstring(data: bytes) -> str:
    # surrogateescape keeps odd bytes decodable and re-encodable; names are compared, not shown.
    return data.split(b"\0", 1)[0].decode("utf-8", "surrogateescape")


def decode_name(payload: bytes, offset: int = 0) -> str:
    """Inverse of :func:`encode_name`; ``offset`` only labels errors."""
    if not 5 <= len(payload) <= MAX_NAME_PAYLOAD_BYTES + 4:
        raise VrpnError(f"description at offset {offset}: payload of {len(payload)} bytes")
    (count,) = _U32.unpack_from(payload, 0)
    if not 1 <= count <= min(len(payload) - 4, MAX_NAME_PAYLOAD_BYTES):
        raise VrpnError(
            f"description at offset {offset}: name length {count} in {len(payload)}-byte payload"
        )
    name = _cstring(payload[4 : 4 + count])
    if not name:
        raise VrpnError(f"description at offset {offset}: empty name")
    return name


def encode_lob_request(host: str, port: int) -> bytes:
    """The default-mode UDP request ``"<host> <tcp port>\\0"``."""
    if not 0 < port < 65536 or not host or any(c.isspace() or c == "\0" for c in host):
        raise VrpnError(f"LOB request needs a host without spaces and a port, got {host!r}:{port}")
    data = _cbytes(f"{host} {port}")
    if len(data) > MAX_LOB_BYTES:
        raise VrpnError(f"LOB request of {len(data)} bytes is too long")
    return data


def decode_lob_request(data: bytes) -> LobRequest:
    """Parse a default-mode connect request datagram."""
    data = bytes(data)
    if not 4 <= len(data) <= MAX_LOB_BYTES:
        raise VrpnError(f"LOB request of {len(data)} bytes")
    text = data.split(b"\0", 1)[0].decode("ascii", "replace").split()
    if len(text) != 2 or not (text[1].isascii() and text[1].isdigit()):
        raise VrpnError(f"LOB request {bytes(data[:64])!r} is not '<host> <port>'")
    port = int(text[1])
    if not 0 < port < 65536:
        raise VrpnError(f"LOB request port {port} out of range")
    return LobRequest(host=text[0], port=port)


# ---------------------------------------------------------------------------------------------
# Our side: names, ids and message bytes


def _unique(names: Sequence[str]) -> tuple[str, ...]:
    return tuple(dict.fromkeys(names))


def _vec(values: Sequence[float], n: int, what: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise VrpnError(f"{what}: {exc}") from None
    if len(out) != n:
        raise VrpnError(f"{what}: expected {n} numbers, got {len(out)}")
    return out


class VrpnEncoder:
    """Our senders and types with their ids, and the bytes of each message we send.

    Pure: times and sequence numbers are arguments. Sender id 0 is always "VRPN Control" and
    types start with :data:`STANDARD_TYPES`, in the order a stock VRPN program uses.
    """

    def __init__(
        self, senders: Sequence[str], extra_types: Sequence[str] = (), *, log_mode: int = 0
    ) -> None:
        if isinstance(senders, str) or isinstance(extra_types, str):
            raise VrpnError("senders and extra_types are sequences of names, not one string")
        self.senders = _unique((CONTROL_SENDER, *senders))
        self.types = _unique((*STANDARD_TYPES, *extra_types))
        # (system type, id, padded payload, header length field) of every description
        self._descriptions = [
            (kind, i, payload + b"\0" * (_padded(len(payload)) - len(payload)), 24 + len(payload))
            for kind, names in ((SENDER_DESCRIPTION, self.senders), (TYPE_DESCRIPTION, self.types))
            for i, payload in enumerate(_name_payload(name) for name in names)
        ]
        if len(self.senders) > MAX_IDS or len(self.types) > MAX_IDS:
            raise VrpnError(f"at most {MAX_IDS} senders and types")
        self._cookie = encode_cookie(log_mode)
        self._sender_ids = {name: i for i, name in enumerate(self.senders)}
        self._type_ids = {name: i for i, name in enumerate(self.types)}

    @property
    def description_count(self) -> int:
        """How many messages :meth:`descriptions` returns."""
        return len(self.senders) + len(self.types)

    def sender_id(self, name: str) -> int:
        """Our id for sender ``name``."""
        try:
            return self._sender_ids[name]
        except KeyError:
            raise VrpnError(f"sender {name!r} is not one of ours: {self.senders}") from None

    def type_id(self, name: str) -> int:
        """Our id for message type ``name``."""
        try:
            return self._type_ids[name]
        except KeyError:
            raise VrpnError(f"message type {name!r} is not one of ours") from None

    def cookie(self) -> bytes:
        """Our 24-byte cookie."""
        return self._cookie

    def descriptions(self, t_s: float, first_seq: int) -> bytes:
        """Every sender description, then every type description, numbered from first_seq."""
        sec, usec = _split_time(t_s)
        if not 0 <= first_seq <= 2**32 - len(self._descriptions):
            raise VrpnError(f"sequence numbers from {first_seq} do not fit uint32")
        return b"".join(
            _HEADER.pack(length, sec, usec, ident, kind, first_seq + k) + payload
            for k, (kind, ident, payload, length) in enumerate(self._descriptions)
        )

    def message(self, sender: str, type_name: str, payload: bytes, t_s: float, seq: int) -> bytes:
        """Any user message, by names."""
        return encode_message(self.type_id(type_name), self.sender_id(sender), payload, t_s, seq)

    def pos_quat(
        self,
        sender: str,
        sensor: int,
        p_mc_m: Sequence[float],
        q_mc_xyzw: Sequence[float],
        t_s: float,
        seq: int,
    ) -> bytes:
        """``vrpn_Tracker Pos_Quat``: position in metres, quaternion xyzw."""
        sensor = _sensor(sensor)
        p = _vec(p_mc_m, 3, "position")
        q = _vec(q_mc_xyzw, 4, "quaternion")
        return self.message(sender, POS_QUAT, _POS_QUAT.pack(sensor, sensor, *p, *q), t_s, seq)

    def velocity(
        self,
        sender: str,
        sensor: int,
        v_mc_mps: Sequence[float],
        dq_mc_xyzw: Sequence[float],
        dt_s: float,
        t_s: float,
        seq: int,
    ) -> bytes:
        """``vrpn_Tracker Velocity``: m/s, and the rotation made over ``dt_s`` seconds."""
        return self.message(sender, VELOCITY, _vqdt(sensor, v_mc_mps, dq_mc_xyzw, dt_s), t_s, seq)

    def acceleration(
        self,
        sender: str,
        sensor: int,
        a_mc_mps2: Sequence[float],
        dq_mc_xyzw: Sequence[float],
        dt_s: float,
        t_s: float,
        seq: int,
    ) -> bytes:
        """``vrpn_Tracker Acceleration``: m/s^2, and a rotation over ``dt_s`` seconds."""
        payload = _vqdt(sensor, a_mc_mps2, dq_mc_xyzw, dt_s)
        return self.message(sender, ACCELERATION, payload, t_s, seq)

    def ping(self, sender: str, t_s: float, seq: int) -> bytes:
        """Ask the peer's device ``sender`` whether it is alive."""
        return self.message(sender, PING, b"", t_s, seq)

    def pong(self, sender: str, t_s: float, seq: int) -> bytes:
        """Answer a ping for our device ``sender``."""
        return self.message(sender, PONG, b"", t_s, seq)

    def udp_description(self, port: int, host: str, t_s: float, seq: int) -> bytes:
        """Tell the peer to send its unreliable messages to UDP ``host``:``port``."""
        if not 0 < port < 65536:
            raise VrpnError(f"UDP port {port} out of range")
        return encode_message(UDP_DESCRIPTION, port, _cbytes(host), t_s, seq)

    def log_description(
        self, log_mode: int, in_name: str, out_name: str, t_s: float, seq: int
    ) -> bytes:
        """Ask the peer to log (1 incoming, 2 outgoing, 3 both) into the named files."""
        if not 0 <= log_mode <= 3:
            raise VrpnError(f"log mode must be 0..3, got {log_mode}")
        a, b = _cbytes(in_name, allow_empty=True), _cbytes(out_name, allow_empty=True)
        payload = _LOG_LENGTHS.pack(len(a) - 1, len(b) - 1) + a + b
        return encode_message(LOG_DESCRIPTION, log_mode, payload, t_s, seq)

    def disconnect(self, t_s: float, seq: int) -> bytes:
        """Say we are going away."""
        return encode_message(DISCONNECT, 0, b"", t_s, seq)


def _name_payload(name: str) -> bytes:
    # Every connection describes the standard names; encode those once.
    payload = _STANDARD_NAME_PAYLOADS.get(name)
    return payload if payload is not None else encode_name(name)


def _sensor(sensor: int) -> int:
    try:
        value = operator.index(sensor)  # numpy integers too, but not 1.0
    except TypeError:
        raise VrpnError(f"sensor must be an integer, got {sensor!r}") from None
    if not -(2**31) <= value < 2**31:
        raise VrpnError(f"sensor {value} does not fit int32")
    return value


def _vqdt(sensor: int, vec: Sequence[float], dq: Sequence[float], dt_s: float) -> bytes:
    sensor = _sensor(sensor)
    v = _vec(vec, 3, "vector")
    q = _vec(dq, 4, "quaternion")
    (dt,) = _vec((dt_s,), 1, "dt_s")
    return _VECTOR_QUAT_DT.pack(sensor, sensor, *v, *q, dt)


def _cbytes(text: str, *, allow_empty: bool = False) -> bytes:
    try:
        raw = text.encode("utf-8", "surrogateescape")
    except UnicodeEncodeError as exc:
        raise VrpnError(f"string {text!r} cannot be encoded: {exc}") from None
    if b"\0" in raw or (not raw and not allow_empty) or len(raw) > MAX_LOB_BYTES:
        raise VrpnError(f"string {text!r} must be 1..{MAX_LOB_BYTES} bytes without NUL")
    return raw + b"\0"


_STANDARD_NAME_PAYLOADS = MappingProxyType(
    {name: encode_name(name) for name in (CONTROL_SENDER, *STANDARD_TYPES)}
)


# ---------------------------------------------------------------------------------------------
# Peer side: resolving ids to names


class ConnectionState(enum.Enum):
    """Lifecycle of a :class:`VrpnConnection`."""

    AWAIT_COOKIE = "await_cookie"
    CONNECTED = "connected"
    CLOSED = "closed"  # the peer sent a disconnect message
    FAILED = "failed"  # the peer sent bytes we could not decode; the stream is unusable


class VrpnConnection:
    """One side of a VRPN connection, either role (sans-I/O, like h11).

    Write :meth:`initial_bytes` first; :meth:`feed` the peer's TCP bytes and
    :meth:`decode_datagram` its UDP datagrams; send what :meth:`data_to_send` returns. On the
    peer's cookie we queue our sender/type descriptions, as stock VRPN does on both sides; a
    peer's ping for one of our senders is answered with a pong while the output is not backed up.
    ``now_s`` stamps the messages we queue in reply (VRPN ignores those stamps).
    """

    def __init__(
        self,
        senders: Sequence[str] = (),
        extra_types: Sequence[str] = (),
        *,
        log_mode: int = 0,
        answer_pings: bool = True,
    ) -> None:
        self.encoder = VrpnEncoder(senders, extra_types, log_mode=log_mode)
        self.answer_pings = answer_pings
        self.peer_cookie: Cookie | None = None
        self._framer = MessageFramer(expect_cookie=True)
        self._remote_senders: dict[int, str] = {}
        self._remote_types: dict[int, str] = {}
        self._out = bytearray()
        self._seq = 0
        self._state = ConnectionState.AWAIT_COOKIE

    @property
    def state(self) -> ConnectionState:
        """Where the connection is in its lifecycle."""
        return self._state

    @property
    def remote_senders(self) -> Mapping[int, str]:
        """The peer's sender ids and names described so far (read-only view)."""
        return MappingProxyType(self._remote_senders)

    @property
    def remote_types(self) -> Mapping[int, str]:
        """The peer's type ids and names described so far (read-only view)."""
        return MappingProxyType(self._remote_types)

    @property
    def pending_bytes(self) -> int:
        """Received stream bytes not yet forming a whole cookie or message."""
        return self._framer.pending_bytes

    def initial_bytes(self) -> bytes:
        """Our cookie: write it as soon as the TCP connection is up."""
        return self.encoder.cookie()

    def data_to_send(self) -> bytes:
        """Everything queued for the TCP stream since the last call."""
        data = bytes(self._out)
        self._out.clear()
        return data

    def feed(self, data: bytes, now_s: float = 0.0) -> list[VrpnEvent]:
        """Decode the peer's TCP bytes; return the events they complete.

        Raises :class:`VrpnError` on bytes no VRPN peer sends; the connection is then FAILED
        and every later call raises too (close the socket).
        """
        if self._state is ConnectionState.FAILED:
            raise VrpnError("connection already failed on earlier bytes from the peer")
        try:
            events: list[VrpnEvent] = []
            if self._state is ConnectionState.CLOSED and data:
                end = self._framer.offset + self._framer.pending_bytes
                raise VrpnError(f"bytes at offset {end} after the peer closed")
            for item in self._framer.feed(data):
                if self._state is ConnectionState.CLOSED:
                    where = item.offset if isinstance(item, RawMessage) else 0
                    raise VrpnError(f"message at offset {where} after the peer closed")
                if isinstance(item, Cookie):
                    self._on_cookie(item, now_s)
                    events.append(item)
                    continue
                event = self._interpret(item)
                self._react(event, now_s)
                if self._wanted(event):
                    events.append(event)
            if self._state is ConnectionState.CLOSED and self._framer.pending_bytes:
                raise VrpnError(f"bytes at offset {self._framer.offset} after the peer closed")
            return events
        except VrpnError:
            self._state = ConnectionState.FAILED
            raise

    def feed_eof(self) -> None:
        """The peer closed the stream: raise :class:`VrpnError` if it stopped mid-message."""
        if self._framer.pending_bytes:
            self._state = ConnectionState.FAILED
            raise VrpnError(
                f"stream ended with {self._framer.pending_bytes} bytes of an incomplete "
                f"{'cookie' if self.peer_cookie is None else 'message'} at offset "
                f"{self._framer.offset}"
            )
        if self._state is not ConnectionState.FAILED:
            self._state = ConnectionState.CLOSED

    def decode_datagram(self, data: bytes, now_s: float = 0.0) -> list[VrpnEvent]:
        """Decode one UDP datagram of whole messages with the ids the peer described on TCP.

        A bad datagram raises :class:`VrpnError` but leaves the connection usable (drop it).
        """
        events: list[VrpnEvent] = []
        for raw in split_datagram(data):
            event = self._interpret(raw)
            self._react(event, now_s)
            if self._wanted(event):
                events.append(event)
        return events

    def send_message(self, sender: str, type_name: str, payload: bytes, t_s: float) -> bool:
        """Queue a user message on TCP; False (dropped, as VRPN does) before the handshake."""
        return self._queue(lambda seq: self.encoder.message(sender, type_name, payload, t_s, seq))

    def send_ping(self, sender: str, t_s: float) -> bool:
        """Queue a ping to the peer's device ``sender`` (must be one of our senders too)."""
        return self._queue(lambda seq: self.encoder.ping(sender, t_s, seq))

    def send_udp_description(self, port: int, host: str, t_s: float) -> bool:
        """Queue "send unreliable messages to UDP host:port" (default mode)."""
        return self._queue(lambda seq: self.encoder.udp_description(port, host, t_s, seq))

    # -- internals ---------------------------------------------------------------------------

    def _queue(self, build: Callable[[int], bytes]) -> bool:
        if self._state is not ConnectionState.CONNECTED:
            return False
        if len(self._out) > MAX_OUTGOING_BYTES:
            raise VrpnError(f"over {MAX_OUTGOING_BYTES} bytes queued: call data_to_send()")
        self._out += build(self._seq)
        self._seq = (self._seq + 1) % 2**32  # uint32 on the wire; VRPN lets it wrap too
        return True

    def _on_cookie(self, cookie: Cookie, now_s: float) -> None:
        self.peer_cookie = cookie
        self._state = ConnectionState.CONNECTED
        self._out += self.encoder.descriptions(now_s, self._seq)
        self._seq += self.encoder.description_count

    def _wanted(self, event: VrpnEvent) -> bool:
        return True

    def _react(self, event: VrpnEvent, now_s: float) -> None:
        if isinstance(event, Disconnect):
            self._state = ConnectionState.CLOSED
        elif (
            isinstance(event, Ping)
            and self.answer_pings
            and event.sender in self.encoder.senders
            and len(self._out) < PONG_BACKLOG_BYTES
        ):
            self._queue(lambda seq: self.encoder.pong(event.sender, now_s, seq))

    def _interpret(self, raw: RawMessage) -> VrpnEvent:
        if raw.type_id < 0:
            return self._system(raw)
        sender = self._remote_senders.get(raw.sender_id)
        type_name = self._remote_types.get(raw.type_id)
        if sender is not None:
            if type_name == POS_QUAT:
                sensor, _, *pq = _unpack(_POS_QUAT, raw)
                return TrackerPose(sender, sensor, tuple(pq[:3]), tuple(pq[3:]), raw.t_s, raw.seq)
            if type_name in (VELOCITY, ACCELERATION):
                sensor, _, *vq, dt = _unpack(_VECTOR_QUAT_DT, raw)
                cls = TrackerVelocity if type_name == VELOCITY else TrackerAcceleration
                return cls(sender, sensor, tuple(vq[:3]), tuple(vq[3:]), dt, raw.t_s, raw.seq)
            if type_name == PING:
                return Ping(sender, raw.t_s, raw.seq)
            if type_name == PONG:
                return Pong(sender, raw.t_s, raw.seq)
        return Message(sender, type_name, raw.sender_id, raw.type_id, raw.payload, raw.t_s, raw.seq)

    def _system(self, raw: RawMessage) -> VrpnEvent:
        where = f"offset {raw.offset}"
        match raw.type_id:
            case -1 | -2:
                if not 0 <= raw.sender_id < MAX_IDS:
                    raise VrpnError(f"description at {where}: id {raw.sender_id} not 0..1999")
                name = decode_name(raw.payload, raw.offset)
                if raw.type_id == SENDER_DESCRIPTION:
                    self._remote_senders[raw.sender_id] = name
                    return SenderDescription(raw.sender_id, name, raw.t_s, raw.seq)
                self._remote_types[raw.sender_id] = name
                return TypeDescription(raw.sender_id, name, raw.t_s, raw.seq)
            case -3:
                if not 0 < raw.sender_id < 65536:
                    raise VrpnError(f"UDP description at {where}: port {raw.sender_id}")
                host = _cstring(raw.payload)
                if not host:
                    raise VrpnError(f"UDP description at {where}: empty host")
                return UdpDescription(raw.sender_id, host, raw.t_s, raw.seq)
            case -4:
                return _log_description(raw)
            case -5:
                return Disconnect(raw.t_s, raw.seq)
        raise VrpnError(f"message at {where}: unknown system type {raw.type_id}")


def _unpack(layout: struct.Struct, raw: RawMessage) -> tuple:
    if len(raw.payload) != layout.size:
        raise VrpnError(
            f"tracker report at offset {raw.offset}: payload of {len(raw.payload)} bytes, "
            f"expected {layout.size}"
        )
    return layout.unpack(raw.payload)


def _log_description(raw: RawMessage) -> LogDescription:
    where = f"log description at offset {raw.offset}"
    p = raw.payload
    if not 0 <= raw.sender_id <= 3:
        raise VrpnError(f"{where}: log mode {raw.sender_id} not 0..3")
    if len(p) < _LOG_LENGTHS.size + 2:
        raise VrpnError(f"{where}: payload of {len(p)} bytes")
    n_in, n_out = _LOG_LENGTHS.unpack_from(p, 0)
    start = _LOG_LENGTHS.size
    if n_in < 0 or n_out < 0 or start + n_in + n_out + 2 > len(p):
        raise VrpnError(f"{where}: name lengths {n_in}, {n_out} in {len(p)}-byte payload")
    mid = start + n_in
    if p[mid] != 0 or p[mid + 1 + n_out] != 0:
        raise VrpnError(f"{where}: file names not NUL-terminated")
    in_name = p[start:mid].decode("utf-8", "surrogateescape")
    out_name = p[mid + 1 : mid + 1 + n_out].decode("utf-8", "surrogateescape")
    return LogDescription(raw.sender_id, in_name, out_name, raw.t_s, raw.seq)


# ---------------------------------------------------------------------------------------------
# The two roles


class VrpnClient(VrpnConnection):
    """A tracker client for ``devices`` (names without ``@host``), TCP-only mode.

    Describes "VRPN Control", the devices and :data:`STANDARD_TYPES`, as vrpn_print_devices
    does. Tracker reports of other devices (a server sends every device to every client) are
    dropped; descriptions, pings, pongs and other messages are all returned.
    """

    def __init__(self, devices: Sequence[str], *, answer_pings: bool = True) -> None:
        if isinstance(devices, str) or not devices:
            raise VrpnError("a VRPN client needs a sequence of one or more device names")
        super().__init__(senders=devices, answer_pings=answer_pings)
        self.devices = _unique(devices)

    def ping(self, device: str, now_s: float) -> bool:
        """Queue a ping for ``device``; the server answers with a :class:`Pong`."""
        return self.send_ping(device, now_s)

    def _wanted(self, event: VrpnEvent) -> bool:
        if isinstance(event, TrackerPose | TrackerVelocity | TrackerAcceleration):
            return event.sender in self.devices
        return True


class VrpnServer(VrpnConnection):
    """Our simulator's end of one client connection: describes ``devices``, answers pings and
    queues tracker reports on TCP. For UDP reports use ``self.encoder`` with your own
    sequence numbers and send the bytes to the client's :class:`UdpDescription`."""

    def __init__(self, devices: Sequence[str], extra_types: Sequence[str] = ()) -> None:
        if isinstance(devices, str) or not devices:
            raise VrpnError("a VRPN server needs a sequence of one or more device names")
        super().__init__(senders=devices, extra_types=extra_types)

    def send_pose(
        self,
        device: str,
        sensor: int,
        p_mc_m: Sequence[float],
        q_mc_xyzw: Sequence[float],
        t_s: float,
    ) -> bool:
        """Queue a Pos_Quat report; False before the client's cookie arrived."""
        return self._queue(
            lambda seq: self.encoder.pos_quat(device, sensor, p_mc_m, q_mc_xyzw, t_s, seq)
        )

    def send_velocity(
        self,
        device: str,
        sensor: int,
        v_mc_mps: Sequence[float],
        dq_mc_xyzw: Sequence[float],
        dt_s: float,
        t_s: float,
    ) -> bool:
        """Queue a Velocity report; False before the client's cookie arrived."""
        return self._queue(
            lambda seq: self.encoder.velocity(device, sensor, v_mc_mps, dq_mc_xyzw, dt_s, t_s, seq)
        )
