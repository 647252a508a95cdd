"""The AT decoder's fast path (integer and float arguments in one match) decodes exactly what
the careful parser decodes, and leaves everything else to it; the encoder's PCMD fast path
sends exactly the careful path's bytes, and refuses what it refuses."""

from __future__ import annotations

import math
import re
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.codecs.ardrone import ArdroneError
from mocapnav.codecs.ardrone.at_decoder import AtPcmd, _parse_careful, _parse_fast
from mocapnav.codecs.ardrone.at_encoder import AtEncoder, pack_datagrams, pack_own
from mocapnav.core.tilt import TiltCommand

NAMES = ["REF", "PCMD", "PCMD_MAG", "CTRL", "COMWDG", "CALIB", "FTRIM", "CONFIG", "LED"]
SPECIAL = [0, 1, -1, 2**31 - 1, -(2**31), 2**32 - 1, 2**32, -(2**31) - 1, 10**10,
           struct.unpack("<i", struct.pack("<f", float("inf")))[0],
           struct.unpack("<I", struct.pack("<f", float("nan")))[0], 1036831949]
ARG = st.one_of(st.sampled_from(SPECIAL), st.integers(-(2**33), 2**33)).map(str)


@settings(max_examples=600, deadline=None)
@given(st.sampled_from(NAMES), st.lists(ARG, min_size=1, max_size=8), st.booleans(),
       st.sampled_from(["", '"x"', "1.5", " "]))
def test_the_fast_path_agrees_with_the_careful_parser(name, args, comma, odd) -> None:
    tail = ("," + odd) if odd else ""
    line = f"AT*{name}={','.join(args)}{tail}{',' if comma else ''}".encode()
    fast = _parse_fast(line)
    try:
        careful = _parse_careful(line, 0)
    except ArdroneError:
        assert fast is None
        return
    assert fast is None or (fast == careful and type(fast) is type(careful))


def test_the_fast_path_takes_the_link_s_commands() -> None:
    pcmd = b"AT*PCMD=2,1,1036831949,-1102263091,1028443341,1008981770"
    for line in (b"AT*REF=1,290718208", pcmd, b"AT*COMWDG=7", b"AT*CTRL=9,5,0", b"AT*FTRIM=5,"):
        assert _parse_fast(line) == _parse_careful(line, 0)
    assert _parse_fast(b'AT*CONFIG=3,"general:navdata_demo","TRUE"') is None   # strings: careful


# -- the encoder's PCMD fast path -------------------------------------------------------------
NORM = st.one_of(st.sampled_from([0.0, -0.0, 1.0, -1.0, 5e-324, -5e-324, 1e-40, 0.1,
                                  math.nextafter(1.0, 2.0), -math.nextafter(1.0, 2.0),
                                  math.nan, math.inf, 2, 0, True]),
                 st.floats(-1.2, 1.2, allow_nan=False))


def _careful_pcmd(encoder: AtEncoder, cmd: object) -> bytes:
    """What AtEncoder.pcmd made before its fast path: the checks, then _emit."""
    return encoder._emit("PCMD", encoder._pcmd_args(cmd, absolute=False))


@settings(max_examples=800, deadline=None)
@given(NORM, NORM, NORM, NORM, st.sampled_from([False, True, 0]), st.sampled_from([1, 2**31 - 1,
                                                                                    2**31]))
def test_the_pcmd_fast_path_sends_the_careful_bytes(r, p, g, y, hover, seq) -> None:
    cmd = TiltCommand(r, p, g, y, hover)   # type: ignore[arg-type]
    fast, careful = AtEncoder(), AtEncoder()
    fast._next_seq = careful._next_seq = seq
    try:
        expected = _careful_pcmd(careful, cmd)
    except ArdroneError as e:
        with pytest.raises(ArdroneError, match=re.escape(str(e))):
            fast.pcmd(cmd)
        assert fast.next_seq == seq   # an invalid command consumes no sequence number
        return
    assert fast.pcmd(cmd) == expected
    assert fast.next_seq == careful.next_seq == seq + 1


def test_the_session_s_packing_is_pack_datagrams_s() -> None:
    e = AtEncoder()
    cycle = [e.ref(fly=True), e.pcmd(TiltCommand(0.1, -0.2, 0.0, 0.05))]
    settings = [e.config_ids("a" * 8, "b" * 8, "c" * 8), e.config("x:" + "y" * 240, "z" * 250)]
    for commands in ([], cycle, cycle * 3, settings * 3, [e.comwdg()] + settings * 4):
        assert pack_own(commands) == pack_datagrams(commands)


@settings(max_examples=400, deadline=None)
@given(NORM, NORM, NORM, NORM, st.sampled_from([0, 1, 3]))
def test_what_the_drone_makes_of_a_pcmd_is_the_clamped_values(r, p, g, y, flag) -> None:
    """AtPcmd.command's fast path for four finite floats: _clamp_norm's values, bit for bit."""
    from mocapnav.codecs.ardrone.common import _clamp_norm
    from mocapnav.core.tilt import HOVER

    pcmd = AtPcmd(1, flag, r, p, g, y)
    try:
        expected = (TiltCommand(*(_clamp_norm(v, "v") for v in (r, p, g, y)))
                    if flag & 1 else HOVER)
    except ArdroneError:
        with pytest.raises(ArdroneError):
            pcmd.command
        return
    got = pcmd.command
    assert repr(got) == repr(expected) and got.hover is expected.hover
