"""NatNet wire vocabulary: the codec's error, message ids, struct layouts, version layouts.

Also the bounds-checked read primitives the decoders share and the two write primitives the
events and the encoder share. Everything here is little-endian and packed (see
docs/protocols.md section 1).
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from enum import IntEnum
from types import MappingProxyType

from mocapnav.errors import CodecError

__all__ = [
    "COMMAND_PORT",
    "DATA_PORT",
    "NAME_FIELD_BYTES",
    "DatasetType",
    "MessageId",
    "NatNetError",
    "Version4",
]

COMMAND_PORT = 1510   # the server's command socket (Motive's default)
DATA_PORT = 1511      # where a multicasting server sends frames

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

# Modules of this package bind these structs with `_I32 = _wire._I32`, not with
# `from ... import _I32`: CPython 3.11 compiles `NAME.unpack_from(...)` on a NAME bound by an
# import as a plain attribute load, building a bound method on every call (NAME might be a
# module), rather than LOAD_METHOD; with imports the frame decode ran about 6% slower.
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


# --------------------------------------------------------------------------- primitives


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
