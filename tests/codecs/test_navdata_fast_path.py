"""The navdata demo option's fast paths: the encoder's gives exactly the checked encoder's bytes
(or leaves the demo to it, which then refuses what it refuses), and the decoder's gives exactly
what the checked decoder gives, refusing the same packets with the same message."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.codecs.ardrone import ArdroneError
from mocapnav.codecs.ardrone import navdata as nd

FLOAT = st.one_of(st.sampled_from([0.0, -0.0, 1e-310, math.inf, -math.inf, math.nan, 3e38,
                                   1e35, -7e36, 4e6, 2, True]),
                  st.floats(-10.0, 10.0), st.floats(allow_nan=True, allow_infinity=True))
INT = st.one_of(st.sampled_from([0, 1, 0xFFFF, 0x10000, -1, 2**32 - 1, 2**32, True, 1.0]),
                st.integers(0, 200))
STATE = st.one_of(st.sampled_from(list(nd.ControlState)), st.sampled_from([0, 4, 70000]))


@settings(max_examples=800, deadline=None)
@given(STATE, INT, INT, FLOAT, FLOAT, FLOAT, FLOAT,
       st.one_of(st.tuples(FLOAT, FLOAT, FLOAT), st.just((0.1, 0.2)), st.just([0.0] * 3)),
       INT)
def test_the_demo_encoder_s_fast_path_gives_the_checked_bytes(state, minor, battery, theta,
                                                               phi, psi, alt, v, frames) -> None:
    demo = nd.NavdataDemo(state, minor, battery, theta, phi, psi, alt, v, frames)
    try:
        expected = nd._encode_demo_checked(demo)
    except (ArdroneError, TypeError) as e:
        assert nd._encode_demo_fast(demo) is None
        with pytest.raises(type(e)):
            nd._encode_demo(demo)
        return
    fast = nd._encode_demo_fast(demo)
    assert fast is None or fast == expected
    assert nd._encode_demo(demo) == expected


def _checked_decode_demo(data: bytes, offset: int) -> nd.NavdataDemo:
    """_decode_demo without its fast path: the checks, then the same values."""
    (_, _, ctrl, battery, theta, phi, psi, alt_mm, vx, vy, vz, frames) = nd._DEMO.unpack_from(
        data, offset)
    for name, value in (("theta", theta), ("phi", phi), ("psi", psi), ("vx", vx), ("vy", vy),
                        ("vz", vz)):
        if not math.isfinite(value):
            raise ArdroneError(f"navdata demo option at offset {offset}: {name} is {value}")
    try:
        major = nd.ControlState(ctrl >> 16)
    except ValueError:
        raise ArdroneError(f"navdata demo option at offset {offset}: unknown control state "
                           f"{ctrl >> 16}") from None
    return nd.NavdataDemo(major, ctrl & 0xFFFF, battery, theta * nd._MDEG_TO_RAD,
                          phi * nd._MDEG_TO_RAD, psi * nd._MDEG_TO_RAD, alt_mm / 1000.0,
                          (vx / 1000.0, vy / 1000.0, vz / 1000.0), frames)


WORD = st.one_of(st.integers(0, 2**32 - 1),
                 st.sampled_from([0x7F800000, 0xFF800000, 0x7FC00000, 0x80000000, 0]))


@settings(max_examples=800, deadline=None)
@given(st.integers(0, 12), st.integers(0, 0xFFFF), st.lists(WORD, min_size=6, max_size=6),
       st.integers(-(2**31), 2**31 - 1))
def test_the_demo_decoder_s_fast_path_reads_what_the_checks_read(major, minor, words,
                                                                 alt_mm) -> None:
    f = [struct.unpack("<f", struct.pack("<I", w))[0] for w in words]
    data = nd._DEMO.pack(0, nd._DEMO_SIZE, (major << 16) | minor, 77, f[0], f[1], f[2], alt_mm,
                         f[3], f[4], f[5], 9) + nd._DEMO_PAD
    try:
        expected = _checked_decode_demo(data, 0)
    except ArdroneError as e:
        with pytest.raises(ArdroneError) as got:
            nd._decode_demo(data, 0)
        assert str(got.value) == str(e)
        return
    got_demo = nd._decode_demo(data, 0)
    assert repr(got_demo) == repr(expected) and type(got_demo.ctrl_state) is nd.ControlState
