"""NatNet decoding: :func:`decode` and the decoders of every message but FRAMEOFDATA."""

from __future__ import annotations

import struct

from mocapnav.codecs.natnet import wire as _wire
from mocapnav.codecs.natnet.events import (
    Connect,
    Description,
    Disconnect,
    DisconnectByTimeout,
    Discovery,
    EchoRequest,
    EchoResponse,
    KeepAlive,
    MarkerSetDescription,
    MessageString,
    ModelDef,
    NatNetEvent,
    OpaqueDescription,
    Request,
    RequestFrameOfData,
    RequestModelDef,
    Response,
    RigidBodyDescription,
    ServerInfo,
    UnknownMessage,
    UnrecognizedRequest,
    _Hello,
)
from mocapnav.codecs.natnet.frame_layout import _decode_frame_any
from mocapnav.codecs.natnet.wire import (
    NAME_FIELD_BYTES,
    DatasetType,
    MessageId,
    NatNetError,
    _count,
    _cstring,
    _Layout,
    _section_size,
    _truncated,
    _version_layout,
)

# Assigned, not imported by name, so calls on them compile to LOAD_METHOD (see wire.py).
_HEADER = _wire._HEADER
_I32 = _wire._I32
_I32X2 = _wire._I32X2
_SERVERINFO_HIRES = _wire._SERVERINFO_HIRES
_U64 = _wire._U64
_U64X2 = _wire._U64X2
_V3 = _wire._V3
_V4 = _wire._V4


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
