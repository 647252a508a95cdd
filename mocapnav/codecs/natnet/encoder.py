"""NatNet encoding: :func:`encode` and one encoder per event class."""

from __future__ import annotations

import struct

from mocapnav.codecs.natnet import wire as _wire
from mocapnav.codecs.natnet.events import (
    Connect,
    Disconnect,
    DisconnectByTimeout,
    Discovery,
    EchoRequest,
    EchoResponse,
    Frame,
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
from mocapnav.codecs.natnet.wire import (
    _MAX_PAYLOAD,
    NAME_FIELD_BYTES,
    DatasetType,
    MessageId,
    NatNetError,
    _cstring_bytes,
    _Layout,
    _pack,
    _version_layout,
)

# Assigned, not imported by name, so calls on them compile to LOAD_METHOD (see wire.py).
_HEADER = _wire._HEADER
_I32 = _wire._I32
_I32X2 = _wire._I32X2
_RB_3X = _wire._RB_3X
_SERVERINFO_HIRES = _wire._SERVERINFO_HIRES
_SUFFIX_3X = _wire._SUFFIX_3X
_TAIL = _wire._TAIL
_U32X2 = _wire._U32X2
_U64 = _wire._U64
_U64X2 = _wire._U64X2
_V3 = _wire._V3
_V4 = _wire._V4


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
        return _datagram(message_id, payload)
    except NatNetError:
        raise
    except (struct.error, TypeError, ValueError, OverflowError) as exc:
        raise NatNetError(f"cannot encode {type(event).__name__}: {exc}") from exc


def _datagram(message_id: int, payload: bytes) -> bytes:
    if len(payload) > _MAX_PAYLOAD:
        raise NatNetError(f"payload of {len(payload)} bytes exceeds {_MAX_PAYLOAD}")
    return _HEADER.pack(message_id, len(payload)) + payload


def encode_frame_of_data(version: tuple[int, int] | None, frame_number: int,
                         rigid_bodies: list[tuple], timestamp_s: float,
                         mid_exposure_ticks: int, data_received_ticks: int,
                         transmit_ticks: int) -> bytes:
    """The datagram ``encode(Frame(frame_number, ...), version)`` gives, byte for byte, for a
    frame of rigid bodies only (no markers, timecode 0, no precision timestamp, params 0),
    from plain values: each rigid body ``(id, (x, y, z), (qx, qy, qz, qw), mean_error_m,
    params)`` in the mocap frame (m). A server's per-frame path: no event object per body
    or frame, one ``pack`` of a struct made once per version and body count
    (:func:`_frame_struct`). Raises :class:`NatNetError` as :func:`encode` does."""
    try:
        key = (version, len(rigid_bodies))
        got = _FRAME_STRUCTS_OF.get(key) if type(version) is tuple else None
        if got is None:
            got = _frame_struct(version, len(rigid_bodies))
            if type(version) is tuple and all(type(v) is int for v in version):
                _FRAME_STRUCTS_OF[key] = got
        head, fmt, counts = got
        values: list = [frame_number, *counts]
        for i, p, q, e, f in rigid_bodies:
            values += (i, p[0], p[1], p[2], q[0], q[1], q[2], q[3], e, f)
        values += (timestamp_s, mid_exposure_ticks, data_received_ticks, transmit_ticks)
        return head + fmt.pack(*values)
    except NatNetError:
        raise
    except (struct.error, TypeError, ValueError, OverflowError, IndexError) as exc:
        raise NatNetError(f"cannot encode Frame: {exc}") from exc


_FRAME_STRUCTS: dict[tuple[int, int, int], tuple[bytes, struct.Struct, tuple[int, ...]]] = {}
_FRAME_STRUCTS_OF: dict[tuple[object, int], tuple[bytes, struct.Struct, tuple[int, ...]]] = {}
"""The same, by the (version, body count) a caller passes: the frame's path skips the layout
look-up (a version that has none raises in _frame_struct and is never kept)."""


def _frame_struct(version: tuple[int, int] | None, n_bodies: int
                  ) -> tuple[bytes, struct.Struct, tuple[int, ...]]:
    """For :func:`encode_frame_of_data`: the datagram's header, a struct of its payload and
    the body count (and, 4.1+, the section's byte size), per version and body count. The
    struct's fields: frame number, the counts, per body id, position, quaternion, mean error
    and params, then timestamp and the three tick stamps; the constant zeros (empty
    sections, timecode and subframe, the 4.1 precision timestamp, the tail's params and tag)
    are pad bytes. The same bytes as :func:`_frame_payload` (``tests/codecs`` compare them)."""
    lay = _version_layout(version, "FRAMEOFDATA")
    key = (lay.major, lay.minor, n_bodies)
    got = _FRAME_STRUCTS.get(key)
    if got is not None:
        return got
    if not lay.hires:
        raise NatNetError("FRAMEOFDATA encoding needs NatNet 3.0 or later")
    empty = "8x" if lay.sizes else "4x"   # a section's count 0 (and its size 0)
    fmt = struct.Struct("".join([
        "<i", empty, empty,                          # frame number, marker sets, unlabeled
        "ii" if lay.sizes else "i",                  # rigid bodies: count (and byte size)
        _RB_3X.format.lstrip("<") * n_bodies,
        empty, empty if lay.assets else "",          # skeletons, assets
        empty * 3,                                   # labeled markers, force plates, devices
        "8x", _SUFFIX_3X.format.lstrip("<")[2:],     # timecode, subframe 0; the stamps
        "8x" if lay.precision else "",               # precision timestamp 0
        "6x"]))                                      # params 0, end-of-data tag 0
    if fmt.size > _MAX_PAYLOAD:
        raise NatNetError(f"payload of {fmt.size} bytes exceeds {_MAX_PAYLOAD}")
    counts = (n_bodies, _RB_3X.size * n_bodies) if lay.sizes else (n_bodies,)
    got = (_HEADER.pack(int(MessageId.FRAMEOFDATA), fmt.size), fmt, counts)
    _FRAME_STRUCTS[key] = got
    return got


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
    bodies = b"".join(
        _RB_3X.pack(b.id, *b.p_mc_m, *b.q_mc_xyzw, b.mean_error_m, b.params)
        for b in frame.rigid_bodies
    )
    return _frame_payload(lay, frame.frame_number, len(frame.rigid_bodies), bodies,
                          frame.timecode, frame.timecode_subframe, frame.timestamp_s,
                          frame.mid_exposure_ticks, frame.data_received_ticks,
                          frame.transmit_ticks, frame.precision_timestamp, frame.params)


def _frame_payload(lay: _Layout, frame_number: int, n_bodies: int, bodies: bytes,
                   timecode: int, subframe: int, timestamp_s: float, mid: int, received: int,
                   transmit: int, precision: tuple[int, int] | None, params: int) -> bytes:
    """FRAMEOFDATA's payload around its packed rigid bodies (``n_bodies`` of them)."""
    empty = b"\0" * (8 if lay.sizes else 4)  # count 0 (and its size 0)
    parts = [_pack(_I32, frame_number), empty, empty, _I32.pack(n_bodies)]
    if lay.sizes:
        parts.append(_I32.pack(len(bodies)))
    parts += [bodies, empty]  # rigid bodies, skeletons
    if lay.assets:
        parts.append(empty)
    parts += [empty, empty, empty]  # labeled markers, force plates, devices
    parts.append(_SUFFIX_3X.pack(timecode, subframe, timestamp_s, mid, received, transmit))
    if lay.precision or (lay.precision is None and precision is not None):
        parts.append(_U32X2.pack(*(precision or (0, 0))))
    elif precision is not None:
        raise NatNetError(f"NatNet {lay.major}.{lay.minor} frames have no precision timestamp")
    parts.append(_TAIL.pack(params, 0))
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
