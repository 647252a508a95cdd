"""The AT decoder's fast path (integer and float arguments in one match) decodes exactly what
the careful parser decodes, and leaves everything else to it."""

from __future__ import annotations

import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.codecs.ardrone import ArdroneError
from mocapnav.codecs.ardrone.at_decoder import _parse_careful, _parse_fast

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
