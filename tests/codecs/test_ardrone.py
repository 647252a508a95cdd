"""Tests of the AR.Drone 2.0 codec: AT commands both ways, navdata both ways.

Expected AT bytes are the SDK values from docs/protocols.md section 3; the real navdata packet is
node-ar-drone's capture (tests/fixtures/node-ar-drone-0.3.3/), checked against the values that
project's own test asserts. Hand-built packets are packed with struct here, not by the encoder.
"""

from __future__ import annotations

import ast
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mocapnav.codecs import ardrone
from mocapnav.codecs.ardrone import (
    ArdroneError,
    AtCalib,
    AtComwdg,
    AtConfig,
    AtConfigIds,
    AtCtrl,
    AtDecoder,
    AtEncoder,
    AtFtrim,
    AtPcmd,
    AtPcmdMag,
    AtRef,
    AtUnknown,
    ControlState,
    DroneStateBit,
    NavdataDemo,
    NavdataPacket,
    NavdataReceiver,
    at_int_to_float,
    decode_navdata,
    encode_navdata,
    float_to_at_int,
    pack_datagrams,
)
from mocapnav.core.tilt import HOVER, TiltCommand
from mocapnav.errors import CodecError

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "node-ar-drone-0.3.3"
REAL_NAVDATA = (FIXTURES / "navdata.bin").read_bytes()


def f32(x: float) -> float:
    """x rounded to float32, as the wire carries it."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_error_is_a_codec_error() -> None:
    assert issubclass(ArdroneError, CodecError)
    assert issubclass(ArdroneError, ValueError)


def test_module_imports_no_io_or_clock() -> None:
    root = Path(ardrone.__file__)
    files = sorted(root.parent.rglob("*.py")) if root.name == "__init__.py" else [root]
    imported: set[str] = set()
    for f in files:
        for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module:
                imported.add(node.module.split(".")[0])
    assert imported, "the import walk found nothing: the check would be vacuous"
    assert not imported & {"asyncio", "socket", "time", "yaml", "rich", "select"}


# ---------------------------------------------------------------------------------------------
# AT encoder, byte-exact against the SDK values


def test_ref_commands_byte_exact() -> None:
    enc = AtEncoder()
    assert enc.takeoff() == b"AT*REF=1,290718208\r"
    assert enc.land() == b"AT*REF=2,290717696\r"
    assert enc.emergency_toggle() == b"AT*REF=3,290717952\r"
    assert enc.ref(fly=True, emergency=True) == b"AT*REF=4,290718464\r"
    assert ardrone.REF_BASE == 290717696


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        (0.1, 1036831949),
        (-0.2, -1102263091),
        (0.3, 1050253722),
        (-0.4, -1093874483),
        (0.0, 0),
        (-0.0, 0),  # never the sign bit alone: -2147483648 would be a surprising -0
        (1.0, 1065353216),
        (-1.0, -1082130432),
    ],
)
def test_float_to_at_int(value: float, expected: int) -> None:
    assert float_to_at_int(value) == expected
    assert at_int_to_float(expected) == f32(value)


def test_at_int_to_float_accepts_unsigned_spelling() -> None:
    assert at_int_to_float(-1102263091 + 2**32) == f32(-0.2)
    with pytest.raises(ArdroneError):
        at_int_to_float(2**32)
    with pytest.raises(ArdroneError):
        float_to_at_int(1e39)  # beyond float32


def test_pcmd_byte_exact() -> None:
    enc = AtEncoder()
    cmd = TiltCommand(roll_cmd_norm=0.1, pitch_cmd_norm=-0.2, gaz_cmd_norm=0.3, yaw_cmd_norm=-0.4)
    assert enc.pcmd(cmd) == b"AT*PCMD=1,1,1036831949,-1102263091,1050253722,-1093874483\r"


def test_pcmd_hover_flag_sends_zeros() -> None:
    enc = AtEncoder()
    ignored = TiltCommand(0.5, -0.5, 0.2, 0.1, hover=True)
    assert enc.pcmd(ignored) == b"AT*PCMD=1,0,0,0,0,0\r"
    assert enc.pcmd(HOVER) == b"AT*PCMD=2,0,0,0,0,0\r"
    # flag 1 with zeros is different: zero tilt, the drone drifts
    assert enc.pcmd(TiltCommand()) == b"AT*PCMD=3,1,0,0,0,0\r"


def test_pcmd_mag_byte_exact() -> None:
    enc = AtEncoder()
    cmd = TiltCommand(0.1, -0.2, 0.3, -0.4)
    assert enc.pcmd_mag(cmd, 0.1, -0.2) == (
        b"AT*PCMD_MAG=1,1,1036831949,-1102263091,1050253722,-1093874483,1036831949,-1102263091\r"
    )
    assert enc.pcmd_mag(cmd, 0.0, 0.0, absolute=True).startswith(b"AT*PCMD_MAG=2,5,")
    assert enc.pcmd_mag(HOVER, 0.3, 0.3) == b"AT*PCMD_MAG=3,0,0,0,0,0,1050253722,1050253722\r"


def test_other_commands_byte_exact() -> None:
    enc = AtEncoder()
    assert enc.ftrim() == b"AT*FTRIM=1\r"
    assert enc.calib() == b"AT*CALIB=2,0\r"
    assert enc.calib(1) == b"AT*CALIB=3,1\r"
    assert enc.config("general:navdata_demo", "TRUE") == (
        b'AT*CONFIG=4,"general:navdata_demo","TRUE"\r'
    )
    assert enc.config("control:euler_angle_max", "0.21") == (
        b'AT*CONFIG=5,"control:euler_angle_max","0.21"\r'
    )
    assert enc.config_ids("ad1efdac", "992f7f4f", "510acf97") == (
        b'AT*CONFIG_IDS=6,"ad1efdac","992f7f4f","510acf97"\r'
    )
    assert enc.ctrl(ardrone.CTRL_MODE_ACK) == b"AT*CTRL=7,5,0\r"
    assert enc.comwdg() == b"AT*COMWDG=8\r"


def test_multiconfig_session_and_limits_byte_exact() -> None:
    """The start-up's settings as the SDK spells them (ARDroneLib's ardrone_at_set_*:
    ``AT*CONFIG_IDS=%d,"%s","%s","%s"\r`` then ``AT*CONFIG=%d,"%s","%s"\r``), sharing one
    datagram, with ids made as the SDK makes them (CRC-32, 8 lowercase hex digits)."""
    assert ardrone.config_id("123456789") == "cbf43926"   # the CRC-32 check value
    ids = tuple(ardrone.config_id(f"mocapnav {n}") for n in ("session", "user", "application"))
    assert ids == ("c6f52afb", "43106e2c", "eb987cec")
    enc = AtEncoder()
    head = enc.config_ids(*ids)
    assert head == b'AT*CONFIG_IDS=1,"c6f52afb","43106e2c","eb987cec"\r'
    body = enc.config("custom:session_id", ids[0])
    assert body == b'AT*CONFIG=2,"custom:session_id","c6f52afb"\r'
    assert pack_datagrams([head, body]) == [head + body]
    f = ardrone.config_float
    assert enc.config(ardrone.EULER_ANGLE_MAX_KEY, f(0.209)) == (
        b'AT*CONFIG=3,"control:euler_angle_max","0.209"\r')
    assert enc.config(ardrone.CONTROL_VZ_MAX_KEY, f(0.7 * 1000.0)) == (
        b'AT*CONFIG=4,"control:control_vz_max","700"\r')
    assert enc.config(ardrone.CONTROL_YAW_KEY, f(1.75)) == (
        b'AT*CONFIG=5,"control:control_yaw","1.75"\r')
    assert enc.config(ardrone.ALTITUDE_MAX_KEY, "2500") == (
        b'AT*CONFIG=6,"control:altitude_max","2500"\r')
    assert AtDecoder().feed(head + body) == [
        AtConfigIds(1, "c6f52afb", "43106e2c", "eb987cec"),
        AtConfig(2, "custom:session_id", "c6f52afb")]


@pytest.mark.parametrize(("value", "text"), [(0.209, "0.209"), (700.0, "700"), (1.75, "1.75"),
                                             (2.0, "2"), (0.5235987756, "0.523599"),
                                             (2000.0, "2000"), (0.1 + 0.2, "0.3")])
def test_config_float_spelling(value: float, text: str) -> None:
    assert ardrone.config_float(value) == text
    assert float(text) == pytest.approx(value, rel=1e-5)


@pytest.mark.parametrize("bad", [math.nan, math.inf, "0.2", True])
def test_config_float_refuses_what_is_not_a_finite_number(bad: object) -> None:
    with pytest.raises(ArdroneError):
        ardrone.config_float(bad)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "bad", ['say "hi"', "two\rlines", "line\n", "caf\u00e9", "tab\there", "nul\x00", 42]
)
def test_config_refuses_unsendable_strings_and_keeps_seq(bad: object) -> None:
    enc = AtEncoder()
    with pytest.raises(ArdroneError):
        enc.config("general:navdata_demo", bad)  # type: ignore[arg-type]
    with pytest.raises(ArdroneError):
        enc.config(bad, "TRUE")  # type: ignore[arg-type]
    with pytest.raises(ArdroneError):
        enc.config_ids(bad, "u", "a")  # type: ignore[arg-type]
    assert enc.ftrim() == b"AT*FTRIM=1\r"


def test_config_allows_commas_and_spaces_inside_quotes() -> None:
    enc = AtEncoder()
    assert enc.config("a:b", "1, 2") == b'AT*CONFIG=1,"a:b","1, 2"\r'


def test_config_longer_than_a_datagram_is_refused() -> None:
    enc = AtEncoder()
    with pytest.raises(ArdroneError, match="1024"):
        enc.config("a:b", "x" * 1024)
    assert enc.next_seq == 1


def test_sequence_increments_over_mixed_commands_and_resets() -> None:
    enc = AtEncoder()
    sent = [
        enc.ftrim(),
        enc.takeoff(),
        enc.pcmd(HOVER),
        enc.config("general:navdata_demo", "TRUE"),
        enc.ctrl(5),
        enc.comwdg(),
        enc.pcmd_mag(HOVER, 0.0, 0.0),
        enc.calib(),
        enc.config_ids("a", "b", "c"),
        enc.land(),
    ]
    seqs = [int(c.split(b"=")[1].split(b",")[0].rstrip(b"\r")) for c in sent]
    assert seqs == list(range(1, 11))
    assert enc.next_seq == 11
    enc.reset()
    assert enc.next_seq == 1
    assert enc.land() == b"AT*REF=1,290717696\r"


@pytest.mark.parametrize(
    "bad", [math.nan, math.inf, -math.inf, 1.5, -1.0000001, True, "0.1", None, 10**400]
)
def test_pcmd_values_validated(bad: object) -> None:
    with pytest.raises(ArdroneError):
        AtEncoder().pcmd(TiltCommand(roll_cmd_norm=bad))  # type: ignore[arg-type]
    with pytest.raises(ArdroneError):
        AtEncoder().pcmd(TiltCommand(yaw_cmd_norm=bad, hover=True))  # type: ignore[arg-type]
    with pytest.raises(ArdroneError):
        AtEncoder().pcmd_mag(HOVER, bad, 0.0)  # type: ignore[arg-type]


def test_pcmd_limits_and_numpy_values_accepted() -> None:
    cmd = TiltCommand(1.0, -1.0, np.float64(0.5), np.float32(-0.25))  # type: ignore[arg-type]
    assert AtEncoder().pcmd(cmd) == AtEncoder().pcmd(TiltCommand(1.0, -1.0, 0.5, -0.25))
    assert AtEncoder().pcmd(TiltCommand(-0.0, -0.0)) == b"AT*PCMD=1,1,0,0,0,0\r"  # no -0.0
    with pytest.raises(ArdroneError):
        AtEncoder().pcmd(TiltCommand(hover=1))  # type: ignore[arg-type]
    with pytest.raises(ArdroneError):
        AtEncoder().pcmd("AT*PCMD")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Datagram packing


def _many_commands(rng: np.random.Generator, count: int) -> list[bytes]:
    enc = AtEncoder()
    out: list[bytes] = []
    for _ in range(count):
        kind = int(rng.integers(0, 4))
        if kind == 0:
            out.append(enc.pcmd(TiltCommand(*rng.uniform(-1.0, 1.0, 4))))
        elif kind == 1:
            out.append(enc.takeoff())
        elif kind == 2:
            out.append(enc.config("custom:key", "v" * int(rng.integers(0, 990))))
        else:
            out.append(enc.comwdg())
    return out


def test_pack_datagrams_bounded_and_never_splits() -> None:
    rng = np.random.default_rng(7)
    commands = _many_commands(rng, 400)
    datagrams = pack_datagrams(commands)
    assert b"".join(datagrams) == b"".join(commands)
    assert len(datagrams) < len(commands)  # it really packs
    rebuilt: list[bytes] = []
    for datagram in datagrams:
        assert 0 < len(datagram) <= 1024
        assert datagram.startswith(b"AT*") and datagram.endswith(b"\r")
        rebuilt += [line + b"\r" for line in datagram[:-1].split(b"\r")]
    assert rebuilt == commands


def test_pack_datagrams_fills_greedily_up_to_exactly_1024() -> None:
    enc = AtEncoder()
    half = enc.config("a:b", "x" * (512 - len(b'AT*CONFIG=1,"a:b",""\r')))
    assert len(half) == 512
    assert pack_datagrams([half, half]) == [half + half]
    assert pack_datagrams([half, half, b"AT*COMWDG=9\r"]) == [half + half, b"AT*COMWDG=9\r"]
    assert pack_datagrams([]) == []
    assert pack_datagrams([b"AT*COMWDG=1\r"] * 3, max_bytes=24) == [
        b"AT*COMWDG=1\rAT*COMWDG=1\r",
        b"AT*COMWDG=1\r",
    ]


@pytest.mark.parametrize(
    "bad",
    [
        [b"AT*" + b"x" * 1021 + b"\r"],  # 1025 bytes
        [b"AT*REF=1,0"],  # no CR
        [b"AT*REF=1,0\rAT*REF=2,0\r"],  # two commands as one
        [b"hello\r"],
        ["AT*REF=1,0\r"],
    ],
)
def test_pack_datagrams_refuses(bad: list[bytes]) -> None:
    with pytest.raises(ArdroneError):
        pack_datagrams(bad)


# ---------------------------------------------------------------------------------------------
# AT decoder (the drone's side)


def test_decoder_round_trips_every_encoder_command() -> None:
    enc = AtEncoder()
    cmd = TiltCommand(0.1, -0.2, 0.3, -0.4)
    f = (f32(0.1), f32(-0.2), f32(0.3), f32(-0.4))
    cases: list[tuple[bytes, object]] = [
        (enc.takeoff(), AtRef(1, 290718208)),
        (enc.land(), AtRef(2, 290717696)),
        (enc.emergency_toggle(), AtRef(3, 290717952)),
        (enc.pcmd(cmd), AtPcmd(4, 1, *f)),
        (enc.pcmd(TiltCommand(0.9, hover=True)), AtPcmd(5, 0, 0.0, 0.0, 0.0, 0.0)),
        (enc.pcmd_mag(cmd, 0.1, -0.2), AtPcmdMag(6, 1, *f, f[0], f[1])),
        (enc.ftrim(), AtFtrim(7)),
        (enc.calib(0), AtCalib(8, 0)),
        (enc.config("general:navdata_demo", "TRUE"), AtConfig(9, "general:navdata_demo", "TRUE")),
        (enc.config("a:b", "1,2"), AtConfig(10, "a:b", "1,2")),
        (enc.config("a:b", ""), AtConfig(11, "a:b", "")),
        (enc.config_ids("s", "u", "a"), AtConfigIds(12, "s", "u", "a")),
        (enc.ctrl(5, 0), AtCtrl(13, 5, 0)),
        (enc.ctrl(4, -3), AtCtrl(14, 4, -3)),
        (enc.comwdg(), AtComwdg(15)),
    ]
    dec = AtDecoder()
    for data, expected in cases:
        assert dec.feed(data) == [expected], data
    assert dec.last_seq == 15 and dec.dropped_count == 0
    # and all at once, after a reset to seq 1
    dec2 = AtDecoder()
    assert dec2.feed(b"".join(d for d, _ in cases)) == [e for _, e in cases]


def test_decoded_ref_and_pcmd_meaning() -> None:
    enc = AtEncoder()
    dec = AtDecoder()
    [takeoff] = dec.feed(enc.takeoff())
    [land] = dec.feed(enc.land())
    [emergency] = dec.feed(enc.emergency_toggle())
    assert isinstance(takeoff, AtRef) and takeoff.fly and not takeoff.emergency
    assert isinstance(land, AtRef) and not land.fly and not land.emergency
    assert isinstance(emergency, AtRef) and emergency.emergency and not emergency.fly
    [hover] = dec.feed(enc.pcmd(TiltCommand(0.5, hover=True)))
    assert isinstance(hover, AtPcmd) and hover.command == HOVER
    [moving] = dec.feed(enc.pcmd(TiltCommand(0.5, -0.25, 1.0, -1.0)))
    assert isinstance(moving, AtPcmd)
    assert moving.command == TiltCommand(0.5, -0.25, 1.0, -1.0)
    # another client may send values beyond the limits: the drone saturates them
    [wild] = dec.feed(b"AT*PCMD=99,1,%d,0,0,0\r" % float_to_at_int(2.0))
    assert isinstance(wild, AtPcmd) and wild.roll_cmd_norm == 2.0
    assert wild.command == TiltCommand(roll_cmd_norm=1.0)


finite_norm = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)


@given(finite_norm, finite_norm, finite_norm, finite_norm, st.booleans())
def test_pcmd_round_trip_property(
    roll: float, pitch: float, gaz: float, yaw: float, hover: bool
) -> None:
    cmd = TiltCommand(roll, pitch, gaz, yaw, hover=hover)
    [event] = AtDecoder().feed(AtEncoder().pcmd(cmd))
    assert isinstance(event, AtPcmd)
    expected = HOVER if hover else TiltCommand(f32(roll), f32(pitch), f32(gaz), f32(yaw))
    assert event.command == expected


def test_decoder_drops_commands_whose_seq_is_not_newer() -> None:
    dec = AtDecoder()
    assert dec.feed(b"AT*COMWDG=5\r") == [AtComwdg(5)]
    assert dec.feed(b"AT*COMWDG=5\r") == []
    assert dec.feed(b"AT*REF=3,290717696\r") == []
    assert dec.dropped_count == 2
    # in one datagram too
    assert dec.feed(b"AT*FTRIM=7\rAT*FTRIM=6\rAT*FTRIM=8\r") == [AtFtrim(7), AtFtrim(8)]
    assert dec.dropped_count == 3 and dec.last_seq == 8
    # seq 1 resets the counter (a client reconnected)
    assert dec.feed(b"AT*REF=1,290718208\r") == [AtRef(1, 290718208)]
    assert dec.feed(b"AT*REF=2,290718208\r") == [AtRef(2, 290718208)]
    assert dec.last_seq == 2 and dec.dropped_count == 3
    # a fresh decoder takes any first seq but 0
    fresh = AtDecoder()
    assert fresh.feed(b"AT*COMWDG=0\r") == [] and fresh.dropped_count == 1
    assert fresh.feed(b"AT*COMWDG=4000000000\r") == [AtComwdg(4000000000)]


def test_decoder_tolerates_trailing_comma_and_unknown_commands() -> None:
    dec = AtDecoder()
    assert dec.feed(b"AT*FTRIM=5,\r") == [AtFtrim(5)]
    assert dec.feed(b'AT*LED=6,0,1056964608,2\rAT*ANIM=7,3,1000\rAT*X=8,"s"\r') == [
        AtUnknown(6, "LED", (0, 1056964608, 2)),
        AtUnknown(7, "ANIM", (3, 1000)),
        AtUnknown(8, "X", ("s",)),
    ]
    # -0.2 spelled unsigned by a sloppy client
    [event] = dec.feed(b"AT*PCMD=9,1,0,%d,0,0\r" % (float_to_at_int(-0.2) + 2**32))
    assert isinstance(event, AtPcmd) and event.pitch_cmd_norm == f32(-0.2)


NAN_AS_INT = struct.unpack("<i", struct.pack("<f", math.nan))[0]


@pytest.mark.parametrize(
    "bad",
    [
        b"",
        b"AT*REF=1,290718208",  # no CR
        b"AT*REF=1,290718208\n",  # LF is not the terminator
        b"AT*REF=1,290718208\r\n",
        b"AT*REF=1,290718208\rAT*REF=2,2",  # second unterminated
        b"AT*REF=1\r",  # missing argument
        b"AT*REF=1,2,3\r",  # one too many
        b"AT*PCMD=1,1,0,0,0\r",
        b'AT*REF=1,"290718208"\r',
        b"AT*CONFIG=1,general:navdata_demo,TRUE\r",
        b'AT*CONFIG=1,"general:navdata_demo","TRUE\r',  # unterminated quote
        b'AT*CONFIG=1,"a","caf\xc3\xa9"\r',
        b"at*ref=1,290718208\r",
        b"AT*REF 1,290718208\r",
        b"AT*REF=,290718208\r",
        b"AT*REF=1,,290718208\r",
        b"AT*REF=1,290718208,,\r",
        b"AT*REF=-1,290718208\r",
        b"AT*REF=99999999999,290718208\r",
        b"AT*REF=1,4294967296\r",
        b"AT*REF=1, 290718208\r",
        b"AT*COMWDG\r",
        b"\r",
        b"AT*COMWDG=1\r\r",
        b"AT*PCMD=1,1,%d,0,0,0\r" % NAN_AS_INT,
        b"AT*PCMD=1,1,%d,0,0,0\r" % struct.unpack("<i", struct.pack("<f", math.inf))[0],
        b"AT*PCMD=1,1,0.1,0,0,0\r",
        b"AT*COMWDG=1\r" * 100,  # 1200 bytes: more than the drone reads
    ],
)
def test_decoder_refuses_malformed(bad: bytes) -> None:
    dec = AtDecoder()
    with pytest.raises(ArdroneError):
        dec.feed(bad)


def test_decoder_refuses_non_bytes_and_keeps_state_on_error() -> None:
    dec = AtDecoder()
    dec.feed(b"AT*COMWDG=3\r")
    with pytest.raises(ArdroneError):
        dec.feed("AT*COMWDG=4\r")  # type: ignore[arg-type]
    with pytest.raises(ArdroneError, match="offset 12"):
        dec.feed(b"AT*COMWDG=4\rAT*BAD\r")
    assert dec.last_seq == 3 and dec.dropped_count == 0  # the valid half was not applied
    assert dec.feed(bytearray(b"AT*COMWDG=4\r")) == [AtComwdg(4)]
    assert dec.feed(memoryview(b"AT*COMWDG=5\r")) == [AtComwdg(5)]


# ---------------------------------------------------------------------------------------------
# Navdata: the real capture


def test_real_navdata_header_and_state() -> None:
    packet = decode_navdata(REAL_NAVDATA)
    assert packet.magic == 0x55667788
    assert packet.sequence == 300711
    assert packet.vision_flag == 1
    assert packet.drone_state == 0x4F8000D0
    assert packet.command_ack and packet.com_watchdog
    assert not packet.flying
    assert not packet.demo_mode
    assert not packet.bootstrap
    assert not packet.com_lost
    assert not packet.battery_low
    assert not packet.emergency


def test_real_navdata_demo_values() -> None:
    demo = decode_navdata(REAL_NAVDATA).demo
    assert demo is not None
    assert demo.ctrl_state is ControlState.LANDED
    assert demo.ctrl_minor == 0
    assert demo.battery_pct == 50
    assert math.degrees(demo.theta_rad) == pytest.approx(2.974, rel=1e-12)
    assert math.degrees(demo.phi_rad) == pytest.approx(0.55, rel=1e-12)
    assert math.degrees(demo.psi_rad) == pytest.approx(1.933, rel=1e-12)
    assert demo.altitude_m == 0.0
    assert demo.v_b_frd_mps == pytest.approx(
        (0.0585307739675045e-3, -0.8817979097366333e-3, 0.0), rel=1e-12
    )
    assert demo.frame_count == 0


def _walk_options(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, tag, size) of every option, walked independently of the codec."""
    out = []
    offset = 16
    while offset < len(data):
        tag, size = struct.unpack_from("<HH", data, offset)
        out.append((offset, tag, size))
        offset += size
    return out


def test_real_navdata_layout_is_what_the_decoder_must_skip() -> None:
    options = _walk_options(REAL_NAVDATA)
    assert [tag for _, tag, _ in options] == [*range(28), 0xFFFF]
    assert (1896, 27, 216) in options  # the firmware 2.4 option docs/protocols.md warns about
    assert any(size % 4 for _, _, size in options)  # later options are unaligned
    offset, _, _ = options[-1]
    (checksum,) = struct.unpack_from("<I", REAL_NAVDATA, offset + 4)
    assert checksum == sum(REAL_NAVDATA[:offset]) == 0xB463


def test_real_navdata_every_single_bit_flip_is_refused() -> None:
    # any flip changes the byte sum, and the checksum covers every byte before it
    data = bytearray(REAL_NAVDATA)
    for index in range(len(data)):
        for bit in range(8):
            data[index] ^= 1 << bit
            with pytest.raises(ArdroneError):
                decode_navdata(bytes(data))
            data[index] ^= 1 << bit


def test_real_navdata_truncated_or_with_trailing_junk_is_refused() -> None:
    for length in range(len(REAL_NAVDATA)):
        with pytest.raises(ArdroneError):
            decode_navdata(REAL_NAVDATA[:length])
    with pytest.raises(ArdroneError, match="after the checksum"):
        decode_navdata(REAL_NAVDATA + b"\x00")
    with pytest.raises(ArdroneError):
        decode_navdata(REAL_NAVDATA + REAL_NAVDATA)


# ---------------------------------------------------------------------------------------------
# Navdata: hand-built packets (struct here, not the encoder)


def hand_packet(
    state: int, seq: int, vision: int, options: bytes, magic: int = 0x55667788
) -> bytes:
    body = struct.pack("<IIII", magic, state, seq, vision) + options
    return body + struct.pack("<HHI", 0xFFFF, 8, sum(body) % 2**32)


def hand_demo(
    ctrl: int,
    battery: int,
    angles_mdeg: tuple[float, float, float],
    alt_mm: int,
    v_mmps: tuple[float, float, float],
    frames: int,
) -> bytes:
    fields = struct.pack("<IIfffifffI", ctrl, battery, *angles_mdeg, alt_mm, *v_mmps, frames)
    option = struct.pack("<HH", 0, 148) + fields
    return option + bytes(148 - len(option))


TAG27 = struct.pack("<HH", 27, 216) + bytes(range(212))
HAND_DEMO = hand_packet(
    state=(1 << 0) | (1 << 10) | (1 << 15),
    seq=1234,
    vision=0,
    options=hand_demo(
        ctrl=(3 << 16) | 1,
        battery=87,
        angles_mdeg=(1500.0, -2500.0, 90000.0),
        alt_mm=812,
        v_mmps=(100.0, -250.0, 50.0),
        frames=4242,
    )
    + TAG27,
)
HAND_DEMO_EXPECTED = NavdataPacket(
    drone_state=0x8401,
    sequence=1234,
    vision_flag=0,
    demo=NavdataDemo(
        ctrl_state=ControlState.FLYING,
        ctrl_minor=1,
        battery_pct=87,
        theta_rad=math.radians(1.5),
        phi_rad=math.radians(-2.5),
        psi_rad=math.radians(90.0),
        altitude_m=0.812,
        v_b_frd_mps=(0.1, -0.25, 0.05),
        frame_count=4242,
    ),
)


def test_hand_built_demo_packet_decodes() -> None:
    assert len(HAND_DEMO) == 16 + 148 + 216 + 8
    packet = decode_navdata(HAND_DEMO)
    assert packet.flying and packet.demo_mode and packet.battery_low
    assert not (packet.bootstrap or packet.command_ack or packet.emergency)
    demo, expected = packet.demo, HAND_DEMO_EXPECTED.demo
    assert demo is not None and expected is not None
    assert demo.ctrl_state is ControlState.FLYING
    assert (demo.ctrl_minor, demo.battery_pct, demo.frame_count) == (1, 87, 4242)
    assert demo.theta_rad == pytest.approx(expected.theta_rad, rel=1e-15)
    assert demo.phi_rad == pytest.approx(expected.phi_rad, rel=1e-15)
    assert demo.psi_rad == pytest.approx(expected.psi_rad, rel=1e-15)
    assert demo.altitude_m == pytest.approx(0.812, rel=1e-15)
    assert demo.v_b_frd_mps == pytest.approx((0.1, -0.25, 0.05), rel=1e-15)


def test_encoder_reproduces_the_hand_built_packet_byte_for_byte() -> None:
    assert encode_navdata(decode_navdata(HAND_DEMO), [(27, bytes(range(212)))]) == HAND_DEMO
    assert encode_navdata(HAND_DEMO_EXPECTED, [(27, bytes(range(212)))]) == HAND_DEMO


def test_hand_built_bootstrap_packet_decodes() -> None:
    data = hand_packet(state=1 << 11, seq=7, vision=0, options=b"")
    assert len(data) == 24
    packet = decode_navdata(data)
    assert packet == NavdataPacket(drone_state=1 << 11, sequence=7, vision_flag=0, demo=None)
    assert packet.bootstrap and not packet.demo_mode
    assert encode_navdata(packet) == data


def test_alternative_magic_accepted() -> None:
    packet = decode_navdata(hand_packet(0, 1, 0, b"", magic=0x55667789))
    assert packet.magic == 0x55667789


STATE_BITS = [
    (0, "flying", DroneStateBit.FLYING),
    (6, "command_ack", DroneStateBit.COMMAND_ACK),
    (10, "demo_mode", DroneStateBit.NAVDATA_DEMO),
    (11, "bootstrap", DroneStateBit.NAVDATA_BOOTSTRAP),
    (13, "com_lost", DroneStateBit.COM_LOST),
    (15, "battery_low", DroneStateBit.BATTERY_LOW),
    (30, "com_watchdog", DroneStateBit.COM_WATCHDOG),
    (31, "emergency", DroneStateBit.EMERGENCY),
]


@pytest.mark.parametrize(("bit", "name", "flag"), STATE_BITS)
def test_state_bits_by_name(bit: int, name: str, flag: DroneStateBit) -> None:
    assert flag == 1 << bit
    others = [n for _, n, _ in STATE_BITS if n != name]
    alone = decode_navdata(hand_packet(1 << bit, 1, 0, b""))
    assert getattr(alone, name) is True
    assert not any(getattr(alone, n) for n in others)
    all_but = decode_navdata(hand_packet(0xFFFFFFFF & ~(1 << bit), 1, 0, b""))
    assert getattr(all_but, name) is False
    assert all(getattr(all_but, n) for n in others)


@pytest.mark.parametrize("major", list(range(10)))
def test_control_states(major: int) -> None:
    packet = decode_navdata(
        hand_packet(0, 1, 0, hand_demo(major << 16 | 5, 0, (0, 0, 0), 0, (0, 0, 0), 0))
    )
    assert packet.demo is not None
    assert packet.demo.ctrl_state == major and packet.demo.ctrl_minor == 5
    assert (
        ControlState(major).name
        == [
            "DEFAULT",
            "INIT",
            "LANDED",
            "FLYING",
            "HOVERING",
            "TEST",
            "TAKING_OFF",
            "GOTO_FIX",
            "LANDING",
            "LOOPING",
        ][major]
    )


ZERO_DEMO = hand_demo(2 << 16, 0, (0.0, 0.0, 0.0), 0, (0.0, 0.0, 0.0), 0)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        (hand_packet(0, 1, 0, b"", magic=0x12345678), "magic"),
        (hand_packet(0, 1, 0, b"")[:-1], "shorter"),
        (hand_packet(0, 1, 0, struct.pack("<HH", 5, 0)), "size 0"),
        (hand_packet(0, 1, 0, struct.pack("<HH", 5, 3) + b"\0"), "less than"),
        (hand_packet(0, 1, 0, struct.pack("<HH", 5, 200)), "claims 200"),
        (hand_packet(0, 1, 0, ZERO_DEMO + ZERO_DEMO), "second demo"),
        (hand_packet(0, 1, 0, struct.pack("<HH", 0, 44) + bytes(40)), "size 44"),
        (
            hand_packet(0, 1, 0, hand_demo(10 << 16, 0, (0, 0, 0), 0, (0, 0, 0), 0)),
            "control state 10",
        ),
        (hand_packet(0, 1, 0, hand_demo(0, 0, (math.nan, 0, 0), 0, (0, 0, 0), 0)), "theta"),
        (hand_packet(0, 1, 0, hand_demo(0, 0, (0, 0, 0), 0, (0, math.inf, 0), 0)), "vy"),
        (
            struct.pack("<IIII", 0x55667788, 0, 1, 0) + struct.pack("<HHII", 0xFFFF, 12, 0, 0),
            "not 8",
        ),
        (
            struct.pack("<IIII", 0x55667788, 0, 1, 0) + struct.pack("<HHI", 0xFFFF, 8, 0),
            "checksum mismatch",
        ),
        (struct.pack("<IIII", 0x55667788, 0, 1, 0) + struct.pack("<HHI", 27, 8, 0), "missing"),
        (bytes(24), "magic"),
        (hand_packet(0, 1, 0, struct.pack("<HH", 9, 4100) + bytes(4096)), "exceeds"),
    ],
)
def test_malformed_navdata_refused(data: bytes, match: str) -> None:
    with pytest.raises(ArdroneError, match=match):
        decode_navdata(data)


@pytest.mark.parametrize("bad", [None, "navdata", 24, [0] * 24])
def test_navdata_non_bytes_refused(bad: object) -> None:
    with pytest.raises(ArdroneError):
        decode_navdata(bad)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Navdata encoder round trips


def test_bootstrap_round_trip() -> None:
    x = NavdataPacket(drone_state=(1 << 11) | (1 << 30), sequence=1, vision_flag=0)
    data = encode_navdata(x)
    assert len(data) == 24
    assert decode_navdata(data) == x


def test_demo_round_trip_with_unknown_option_skipped() -> None:
    demo = NavdataDemo(
        ctrl_state=ControlState.HOVERING,
        ctrl_minor=0,
        battery_pct=64,
        theta_rad=-0.0123,
        phi_rad=0.0456,
        psi_rad=-2.5,
        altitude_m=1.234,
        v_b_frd_mps=(0.5, -0.125, 0.03),
        frame_count=99,
    )
    x0 = NavdataPacket(drone_state=1 << 10, sequence=77, vision_flag=1, demo=demo)
    data = encode_navdata(x0, [(27, bytes(212))])
    assert len(data) == 16 + 148 + 216 + 8
    assert _walk_options(data)[1][1:] == (27, 216)
    x1 = decode_navdata(data)
    # float32 millidegrees and integer millimetres: equal up to the wire's resolution
    assert x1.demo is not None
    assert x1.demo.theta_rad == pytest.approx(demo.theta_rad, rel=1e-6)
    assert x1.demo.psi_rad == pytest.approx(demo.psi_rad, rel=1e-6)
    assert x1.demo.v_b_frd_mps == pytest.approx(demo.v_b_frd_mps, rel=1e-6)
    assert x1.demo.altitude_m == demo.altitude_m
    # values on the wire's grid come back exactly
    assert decode_navdata(encode_navdata(x1, [(27, bytes(212))])) == x1
    assert decode_navdata(encode_navdata(x1)) == x1
    assert encode_navdata(x1, [(27, bytes(212))]) == data


angles = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
speeds = st.floats(min_value=-10.0, max_value=10.0, allow_nan=False)


@given(
    st.sampled_from(list(ControlState)),
    st.integers(0, 0xFFFF),
    st.integers(0, 100),
    angles,
    angles,
    angles,
    st.integers(-1000, 10000),
    speeds,
    speeds,
    speeds,
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
    st.integers(0, 2**32 - 1),
)
def test_navdata_round_trip_property(
    ctrl: ControlState,
    minor: int,
    battery: int,
    theta: float,
    phi: float,
    psi: float,
    alt_mm: int,
    vx: float,
    vy: float,
    vz: float,
    frames: int,
    state: int,
    seq: int,
) -> None:
    demo = NavdataDemo(ctrl, minor, battery, theta, phi, psi, alt_mm / 1000.0, (vx, vy, vz), frames)
    x = decode_navdata(encode_navdata(NavdataPacket(state, seq, 0, demo)))
    assert decode_navdata(encode_navdata(x)) == x
    assert x.demo is not None
    assert x.demo.altitude_m == alt_mm / 1000.0
    assert x.demo.theta_rad == pytest.approx(theta, rel=1e-6, abs=1e-12)
    assert x.drone_state == state and x.sequence == seq


def test_encoder_checksum_is_the_byte_sum() -> None:
    data = encode_navdata(HAND_DEMO_EXPECTED)
    (checksum,) = struct.unpack_from("<I", data, len(data) - 4)
    assert checksum == sum(data[:-8]) % 2**32
    assert data[-8:-4] == b"\xff\xff\x08\x00"


def _demo(**changes: object) -> NavdataPacket:
    assert HAND_DEMO_EXPECTED.demo is not None
    fields = {f: getattr(HAND_DEMO_EXPECTED.demo, f) for f in NavdataDemo.__dataclass_fields__}
    fields.update(changes)
    return NavdataPacket(0, 1, 0, NavdataDemo(**fields))  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("packet", "extra"),
    [
        (_demo(theta_rad=math.nan), ()),
        (_demo(altitude_m=math.inf), ()),
        (_demo(altitude_m=1e300), ()),
        (_demo(altitude_m=3e6), ()),  # beyond int32 millimetres
        (_demo(v_b_frd_mps=(0.0, 1e40, 0.0)), ()),  # beyond float32 mm/s
        (_demo(v_b_frd_mps=(0.0, 0.0)), ()),
        (_demo(battery_pct=-1), ()),
        (_demo(ctrl_minor=0x10000), ()),
        (NavdataPacket(-1, 1, 0), ()),
        (NavdataPacket(0, 2**32, 0), ()),
        (NavdataPacket(0, 1, 0, magic=0x1234), ()),
        (NavdataPacket(0, 1, 0, demo="demo"), ()),  # type: ignore[arg-type]
        (NavdataPacket(0, 1, 0), [(0, b"")]),
        (NavdataPacket(0, 1, 0), [(0xFFFF, b"")]),
        (NavdataPacket(0, 1, 0), [(27, "text")]),
        (NavdataPacket(0, 1, 0), [(27,)]),
        (NavdataPacket(0, 1, 0), [(27, bytes(65532))]),
        (NavdataPacket(0, 1, 0), [(27, bytes(4096))]),  # more than a navdata datagram
        ("packet", ()),
    ],
)
def test_navdata_encoder_refuses_bad_values(packet: NavdataPacket, extra: object) -> None:
    with pytest.raises(ArdroneError):
        encode_navdata(packet, extra)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Navdata receiver


def _packet(seq: int, state: int = 1 << 10) -> bytes:
    return hand_packet(state, seq, 0, b"")


def test_receiver_drops_packets_whose_sequence_is_not_newer() -> None:
    rx = NavdataReceiver()
    assert rx.last_sequence is None
    assert rx.receive(_packet(10)) is not None
    assert rx.receive(_packet(10)) is None
    assert rx.receive(_packet(9)) is None
    assert rx.dropped_count == 2
    received = rx.receive(_packet(12))
    assert received is not None and received.sequence == 12
    assert rx.last_sequence == 12 and rx.dropped_count == 2
    rx.reset()
    assert rx.receive(_packet(1)) is not None
    assert rx.dropped_count == 2


def test_receiver_restarts_sequence_on_com_watchdog() -> None:
    # the drone restarts its count after a watchdog; the SDK's client accepts it likewise
    rx = NavdataReceiver()
    assert rx.receive(_packet(500)) is not None
    assert rx.receive(_packet(3, state=1 << 30)) is not None
    assert rx.receive(_packet(4)) is not None
    assert rx.receive(_packet(4)) is None
    # the real capture has the com-watchdog bit set: accepted however often it repeats
    assert rx.receive(REAL_NAVDATA) is not None
    assert rx.receive(REAL_NAVDATA) is not None
    assert rx.dropped_count == 1


def test_receiver_raises_on_malformed() -> None:
    rx = NavdataReceiver()
    with pytest.raises(ArdroneError):
        rx.receive(REAL_NAVDATA[:-1])
    assert rx.last_sequence is None and rx.dropped_count == 0


# ---------------------------------------------------------------------------------------------
# Fuzz: only ArdroneError may come out

FUZZ_CASES = 100_000


def _navdata_seeds() -> list[bytes]:
    enc_demo = encode_navdata(HAND_DEMO_EXPECTED, [(27, bytes(range(212)))])
    return [REAL_NAVDATA, HAND_DEMO, enc_demo, _packet(3), _packet(4, state=1 << 11)]


def _fix_checksum(data: bytearray) -> None:
    if len(data) >= 24:
        data[-4:] = struct.pack("<I", sum(data[:-8]) % 2**32)


def test_fuzz_navdata_decoder() -> None:
    rng = np.random.default_rng(20240601)
    seeds = _navdata_seeds()
    outcomes = {"ok": 0, "error": 0}
    for case in range(FUZZ_CASES):
        kind = case % 5
        seed = bytearray(seeds[int(rng.integers(len(seeds)))])
        if kind == 0:  # random bytes, sometimes behind a valid magic
            data = bytearray(rng.bytes(int(rng.integers(0, 200))))
            if rng.random() < 0.5:
                data[:4] = struct.pack("<I", 0x55667788)
                _fix_checksum(data)
        elif kind == 1:  # truncated
            data = seed[: int(rng.integers(0, len(seed)))]
        elif kind == 2:  # bit flips
            data = seed
            for _ in range(int(rng.integers(1, 9))):
                data[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
        else:  # bit flips and byte overwrites behind a repaired checksum: reach the parser
            data = seed
            for _ in range(int(rng.integers(1, 5))):
                index = int(rng.integers(len(data)))
                if rng.random() < 0.5:
                    data[index] ^= 1 << int(rng.integers(8))
                else:
                    data[index] = int(rng.integers(256))
            _fix_checksum(data)
        try:
            decode_navdata(bytes(data))
        except ArdroneError:
            outcomes["error"] += 1
        else:
            outcomes["ok"] += 1
    assert outcomes["ok"] > 1000 and outcomes["error"] > 1000, outcomes


def _at_seeds() -> list[bytes]:
    enc = AtEncoder()
    cmd = TiltCommand(0.1, -0.2, 0.3, -0.4)
    return [
        enc.takeoff() + enc.pcmd(cmd),
        enc.pcmd_mag(cmd, 0.5, 0.1) + enc.comwdg(),
        enc.config("general:navdata_demo", "TRUE") + enc.ctrl(5),
        enc.config_ids("ad1efdac", "992f7f4f", "510acf97") + enc.ftrim() + enc.calib(),
        b"AT*LED=99,0,1056964608,2\rAT*FTRIM=100,\r",
    ]


AT_ALPHABET = np.frombuffer(b'AT*REFPCMD_G=,-"0123456789\r\n x\xff', dtype=np.uint8)


def test_fuzz_at_decoder() -> None:
    rng = np.random.default_rng(19700101)
    seeds = _at_seeds()
    dec = AtDecoder()
    outcomes = {"ok": 0, "error": 0}
    for case in range(FUZZ_CASES):
        kind = case % 4
        seed = bytearray(seeds[int(rng.integers(len(seeds)))])
        if kind == 0:  # random bytes over the AT alphabet (and some raw bytes)
            n = int(rng.integers(0, 80))
            if rng.random() < 0.8:
                data = bytearray(AT_ALPHABET[rng.integers(0, len(AT_ALPHABET), n)].tobytes())
            else:
                data = bytearray(rng.bytes(n))
            if rng.random() < 0.5:
                data = bytearray(b"AT*") + data + b"\r"
        elif kind == 1:  # truncated
            data = seed[: int(rng.integers(0, len(seed)))]
        elif kind == 2:  # bit flips
            data = seed
            for _ in range(int(rng.integers(1, 4))):
                data[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
        else:  # characters replaced by AT alphabet characters
            data = seed
            for _ in range(int(rng.integers(1, 4))):
                data[int(rng.integers(len(data)))] = int(
                    AT_ALPHABET[int(rng.integers(len(AT_ALPHABET)))]
                )
        try:
            events = dec.feed(bytes(data))
        except ArdroneError:
            outcomes["error"] += 1
        else:
            assert all(isinstance(e, ardrone.AtCommand) for e in events)
            outcomes["ok"] += 1
    assert outcomes["ok"] > 1000 and outcomes["error"] > 1000, outcomes


_ARG_PIECES = st.sampled_from([b"0", b"1", b"-1", b"5", b"1045220557", b"-1102263091",
                               b"4294967295", b"4294967296", b"-2147483648", b"-2147483649",
                               b"12345678901", b'"general:navdata_demo"', b'""', b",", b",,",
                               b"+5", b" 5", b"-", b"x", b"\xff"])


@given(st.lists(_ARG_PIECES, max_size=8).map(b"".join))
def test_the_integer_fast_path_reads_arguments_as_token_by_token_does(body: bytes) -> None:
    """AT arguments that are all integers are read with one split; whatever the bytes, the
    result (or the error, with its offset) is the careful token-by-token reader's."""
    from mocapnav.codecs.ardrone.at_decoder import _parse_args, _parse_tokens

    def read(f):  # type: ignore[no-untyped-def]
        try:
            return f(body, 8)
        except ArdroneError as e:
            return str(e)
    assert read(_parse_args) == read(_parse_tokens)
