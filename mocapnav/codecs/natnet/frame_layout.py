"""FRAMEOFDATA decoding: a fast path for 3.0+ and a careful decoder for every version.

The fast path assumes a well-formed frame and gives up (returns None) on anything odd; the
careful decoder then bounds-checks every read and says what is wrong and where.
"""

from __future__ import annotations

import struct

from mocapnav.codecs.natnet import wire as _wire
from mocapnav.codecs.natnet.events import Frame, RigidBody
from mocapnav.codecs.natnet.wire import (
    _LAYOUTS,
    NatNetError,
    _count,
    _Layout,
    _section_size,
    _truncated,
    _version_layout,
)
from mocapnav.core.records import fast_new

# Assigned, not imported by name, so calls on them compile to LOAD_METHOD (see wire.py).
_F32 = _wire._F32
_F64 = _wire._F64
_I32 = _wire._I32
_I32X2 = _wire._I32X2
_RB_3X = _wire._RB_3X
_RB_POSE = _wire._RB_POSE
_SUFFIX_3X = _wire._SUFFIX_3X
_TAIL = _wire._TAIL
_U16 = _wire._U16
_U32X2 = _wire._U32X2

# Frames are the hot path (120-360 Hz per server, several bodies each): built by
# core/records.py's fast constructors (the same frozen values as the classes' own __init__, at
# a fraction of the cost; tests check them against the dataclass constructors). Every field,
# positionally, in declaration order.
_new_rigid_body = fast_new(RigidBody)   # (id, p, q, error, params)
_new_frame = fast_new(Frame)            # (frame_number, bodies, timestamp_s, ticks..., counts)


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
    and size is checked to be non-negative: a negative one would move the offset backwards.

    Every section starts with an int32 count; in 4.1+ (``sizes``) an int32 byte size follows,
    which alone says where the section ends. Each count is read as a pair with the next int32:
    the size in 4.1+, before that the section's first item or the next section's count, which
    a well-formed frame always has."""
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
    n_unlabeled, size = _I32X2.unpack_from(data, o)
    if n_unlabeled < 0 or (sizes and size < 0):
        return None
    o += 8 + size if sizes else 4 + 12 * n_unlabeled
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
    n, size = _I32X2.unpack_from(data, o)  # skeletons: an id and its rigid bodies each
    if n < 0 or (sizes and size < 0):
        return None
    if sizes:
        o += 8 + size
        n, size = _I32X2.unpack_from(data, o)  # assets (4.1+, as are sizes)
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
    n_labeled, size = _I32X2.unpack_from(data, o)
    if n_labeled < 0 or (sizes and size < 0):
        return None
    o += 8 + size if sizes else 4 + 26 * n_labeled
    if not sizes and _I32X2.unpack_from(data, o) == (0, 0):
        o += 8  # the common case: no force plates, no devices
    else:
        for _ in range(2):  # force plates, devices: an id and its channels each
            n, size = _I32X2.unpack_from(data, o)
            if n < 0 or (sizes and size < 0):
                return None
            if sizes:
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
