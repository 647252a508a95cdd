"""VRPN wire format: cookie, message header and framing, description names, LOB requests.

Stateless functions plus :class:`MessageFramer`, the bounded stream buffer; ids stay unresolved
here (see :mod:`mocapnav.codecs.vrpn.connection`).
"""

from __future__ import annotations

import math
import struct

from mocapnav.codecs.vrpn.constants import (
    ALIGN_BYTES,
    COOKIE_BYTES,
    HEADER_BYTES,
    MAX_LOB_BYTES,
    MAX_MESSAGE_BYTES,
    MAX_NAME_BYTES,
    MAX_NAME_PAYLOAD_BYTES,
    VERSION_MAJOR,
    VERSION_MINOR,
    VrpnError,
)
from mocapnav.codecs.vrpn.events import Cookie, LobRequest, RawMessage

__all__ = [
    "MessageFramer",
    "decode_cookie",
    "decode_lob_request",
    "decode_name",
    "encode_cookie",
    "encode_lob_request",
    "encode_message",
    "encode_name",
    "split_datagram",
]

# Module-level assignments, not imports: CPython 3.11 compiles ``name.method()`` on an imported
# name as an attribute load plus call (slower than LOAD_METHOD), and these are per-message.
_HEADER = struct.Struct(">IIIiiI")
_U32 = struct.Struct(">I")
_MAGIC_MAJOR = b"vrpn: ver. %02d." % VERSION_MAJOR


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


def _cbytes(text: str, *, allow_empty: bool = False) -> bytes:
    try:
        raw = text.encode("utf-8", "surrogateescape")
    except UnicodeEncodeError as exc:
        raise VrpnError(f"string {text!r} cannot be encoded: {exc}") from None
    if b"\0" in raw or (not raw and not allow_empty) or len(raw) > MAX_LOB_BYTES:
        raise VrpnError(f"string {text!r} must be 1..{MAX_LOB_BYTES} bytes without NUL")
    return raw + b"\0"
