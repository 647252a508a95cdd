"""Full AR.Drone navdata (codecs/ardrone/navdata_options.py) on real bytes.

Three sources, none of them the codec's own encoder alone:
- the 2120-byte packet captured from a real drone (tests/fixtures/node-ar-drone-0.3.3/): its
  layout facts, and fields read here by hand at fixed offsets with ``struct`` (the words are
  written out in hex and checked against node-ar-drone's own expected values where it has
  them);
- packets built here with ``struct`` from navdata_common.h's layouts, truncated or garbled;
- pyardrone (an independent decoder, its ctypes structures transcribe navdata_common.h) on
  packets captured from the simulator: tests/sim/test_sim_full_navdata.py.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.codecs.ardrone import (
    DECODED_TAGS,
    ArdroneError,
    ArdroneSession,
    NavdataAltitude,
    NavdataDemo,
    NavdataEulerAngles,
    NavdataPacket,
    NavdataPhysMeasures,
    NavdataTag,
    NavdataTime,
    NavdataVision,
    ControlState,
    decode_navdata,
    encode_navdata,
    options_mask,
    tags_of_mask,
    vehicle_sample_of,
)
from mocapnav.codecs.ardrone.navdata_options import SIZES, STANDARD_GRAVITY_MPS2

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "node-ar-drone-0.3.3"
REAL = (FIXTURES / "navdata.bin").read_bytes()
MG = STANDARD_GRAVITY_MPS2 / 1000.0
MDEG = math.pi / 180000.0


def _walk(data: bytes) -> dict[int, tuple[int, int]]:
    """tag -> (offset, size), walked here independently of the codec."""
    out, offset = {}, 16
    while offset < len(data):
        tag, size = struct.unpack_from("<HH", data, offset)
        out[tag] = (offset, size)
        offset += size
    return out


def _packet(options: bytes, state: int = 0, seq: int = 1) -> bytes:
    body = struct.pack("<IIII", 0x55667788, state, seq, 1) + options
    return body + struct.pack("<HHI", 0xFFFF, 8, sum(body) % 2**32)


def _option(tag: int, body: bytes) -> bytes:
    return struct.pack("<HH", tag, 4 + len(body)) + body


# -- the layout facts ---------------------------------------------------------------------------

def test_the_real_full_packet_is_laid_out_as_navdata_common_h_says() -> None:
    options = _walk(REAL)
    assert len(REAL) == 2120
    assert list(options) == [*range(28), 0xFFFF]
    assert options[NavdataTag.GPS] == (1896, 216)         # firmware 2.4's tag 27
    for tag, size in SIZES.items():                       # the layouts decoded here
        assert options[tag][1] == size, NavdataTag(tag).name
    assert SIZES == {1: 8, 3: 46, 5: 12, 10: 56, 13: 92}  # sizeof() in the SDK, header included
    assert options[NavdataTag.VIDEO_STREAM][1] == 65 and options[NavdataTag.MAGNETO][1] == 75
    assert options[NavdataTag.GAMES][0] == 1623           # so later options are unaligned


def test_options_masks_are_one_bit_per_tag() -> None:
    # a mask seen in the wild: "71368705; //Masked 0,16,22,26" (ardrone-autonomy users)
    assert options_mask([0, 16, 22, 26]) == 71368705
    assert tags_of_mask(71368705) == {0, 16, 22, 26}
    assert options_mask(DECODED_TAGS) == 1 | 1 << 1 | 1 << 3 | 1 << 5 | 1 << 10 | 1 << 13 == 9259
    with pytest.raises(ArdroneError):
        options_mask([32])


# -- the real packet's fields, by hand ----------------------------------------------------------

def test_the_real_time_option() -> None:
    offset, _ = _walk(REAL)[NavdataTag.TIME]
    assert offset == 164 and REAL[offset + 4:offset + 8].hex() == "b5f04e2d"
    word = 0x2D4EF0B5                                     # 11 bits of seconds, 21 of microseconds
    assert (word >> 21, word & 0x1FFFFF) == (362, 979125)
    time = decode_navdata(REAL).time
    assert time == NavdataTime(pytest.approx(362.979125, abs=1e-9))   # node-ar-drone: 362979.125 ms


def test_the_real_physical_measures() -> None:
    offset, _ = _walk(REAL)[NavdataTag.PHYS_MEASURES]
    assert offset == 224
    accs_mg = struct.unpack_from("<3f", REAL, offset + 4 + 6)   # after accs_temp, gyro_temp
    gyros_dps = struct.unpack_from("<3f", REAL, offset + 4 + 18)
    assert accs_mg == pytest.approx((80.297, -33.3186, -942.528), abs=1e-3)  # landed: ~ -1 g on z
    assert gyros_dps == pytest.approx((-0.11236, 0.068721, 0.06201), abs=1e-5)
    phys = decode_navdata(REAL).phys
    assert phys is not None
    assert phys.specific_force_b_frd_mps2 == pytest.approx([a * MG for a in accs_mg], rel=1e-12)
    assert phys.rates_b_frd_radps == pytest.approx([math.radians(w) for w in gyros_dps],
                                                   rel=1e-12)


def test_the_real_euler_angles_are_the_accelerometers_tilt() -> None:
    offset, _ = _walk(REAL)[NavdataTag.EULER_ANGLES]
    assert REAL[offset + 4:offset + 12].hex() == "001098450000fd44"   # 4866.0, 2024.0 mdeg
    euler = decode_navdata(REAL).euler
    assert euler == NavdataEulerAngles(pytest.approx(4866 * MDEG), pytest.approx(2024 * MDEG))
    # they are what the accelerometers say: theta = atan2(f_x, -f_z), phi = atan2(-f_y, -f_z)
    f = decode_navdata(REAL).phys.specific_force_b_frd_mps2   # type: ignore[union-attr]
    assert math.atan2(f[0], -f[2]) == pytest.approx(euler.theta_rad, abs=2e-4)
    assert math.atan2(-f[1], -f[2]) == pytest.approx(euler.phi_rad, abs=2e-4)


def test_the_real_altitude_option() -> None:
    offset, _ = _walk(REAL)[NavdataTag.ALTITUDE]
    assert struct.unpack_from("<ifii", REAL, offset + 4) == (243, -0.0, 0, 243)
    assert decode_navdata(REAL).altitude == NavdataAltitude(0.243, -0.0, 0.0, 0.243)


def test_the_real_vision_option_agrees_with_the_demo_option() -> None:
    packet = decode_navdata(REAL)
    vision, demo = packet.vision, packet.demo
    assert vision is not None and demo is not None
    offset, _ = _walk(REAL)[NavdataTag.VISION]
    body_v = struct.unpack_from("<3f", REAL, offset + 4 + 48)
    assert body_v == pytest.approx((0.0584519, -0.881728, 0.0115057), rel=1e-5)   # mm/s
    assert vision.v_b_frd_mps == pytest.approx([v / 1000.0 for v in body_v], rel=1e-12)
    assert vision.vision_state == 2 and vision.altitude_capture_m == 0.243
    # the demo option's velocity and attitude are built on the same capture
    assert vision.v_b_frd_mps[:2] == pytest.approx(demo.v_b_frd_mps[:2], abs=1e-7)
    assert vision.theta_capture_rad == pytest.approx(demo.theta_rad, abs=1e-4)
    assert vision.phi_capture_rad == pytest.approx(demo.phi_rad, abs=1e-4)
    assert vision.psi_capture_rad == pytest.approx(demo.psi_rad, abs=1e-4)


def test_the_real_packet_as_a_vehicle_sample_is_rep_103() -> None:
    packet = decode_navdata(REAL)
    s = vehicle_sample_of(packet, 10.0)
    assert s.t_s == 10.0 and s.t_vehicle_s == pytest.approx(362.979125)
    f = packet.phys.specific_force_b_frd_mps2   # type: ignore[union-attr]
    assert s.specific_force_b_flu_mps2 == (f[0], -f[1], -f[2])
    assert s.specific_force_b_flu_mps2[2] > 9.0          # at rest: +g up in FLU
    assert s.roll_pitch_yaw_rad == pytest.approx(
        (math.radians(0.55), -math.radians(2.974), -math.radians(1.933)))   # nose up: pitch < 0
    assert s.altitude_m == 0.243                         # the ultrasound, not demo's 0
    v = packet.vision.v_b_frd_mps                        # type: ignore[union-attr]
    assert s.v_b_flu_mps == (v[0], -v[1], -v[2])


def test_a_demo_only_packet_is_a_sample_without_sensors() -> None:
    demo = NavdataDemo(ControlState.FLYING, 0, 80, 0.0, 0.0, 0.0, 0.9, (0.1, 0.2, 0.0), 0)
    s = vehicle_sample_of(NavdataPacket(1 << 10, 3, 0, demo), 1.0)
    assert s.rates_b_flu_radps is None and s.specific_force_b_flu_mps2 is None
    assert s.v_b_flu_mps == pytest.approx((0.1, -0.2, 0.0)) and s.altitude_m == 0.9


# -- built with struct, and the encoder's round trip -------------------------------------------

def test_hand_built_options_decode() -> None:
    phys = _option(3, struct.pack("<fH3f3f3I", 40.0, 1, 10.0, -20.0, -1000.0, 1.5, -3.0, 90.0,
                                  0, 0, 0))
    euler = _option(5, struct.pack("<ff", -1500.0, 2500.0) + b"\x01\x02\x03\x04")  # grew by 4
    alt = _option(10, struct.pack("<ifii", 812, -120.0, 900, 805) + bytes(36))
    packet = decode_navdata(_packet(phys + euler + alt))
    assert packet.phys == NavdataPhysMeasures(
        pytest.approx((10 * MG, -20 * MG, -1000 * MG)),
        pytest.approx((math.radians(1.5), math.radians(-3.0), math.radians(90.0))))
    assert packet.euler == NavdataEulerAngles(pytest.approx(-1500 * MDEG),
                                              pytest.approx(2500 * MDEG))
    assert packet.altitude == NavdataAltitude(0.812, -0.12, 0.9, 0.805)
    assert packet.time is None and packet.vision is None and packet.demo is None


def test_every_option_round_trips_through_the_encoder() -> None:
    demo = NavdataDemo(ControlState.HOVERING, 0, 77, 0.01, -0.02, 1.0, 0.75, (0.1, -0.2, 0.0), 9)
    packet = NavdataPacket(
        1, 42, 1, demo,
        time=NavdataTime(1234.5),
        phys=NavdataPhysMeasures((0.5, -0.25, -9.75), (0.01, -0.02, 0.5)),
        euler=NavdataEulerAngles(0.05, -0.04),
        altitude=NavdataAltitude(0.75, -0.125, 1.0, 0.75),
        vision=NavdataVision(2, 0.01, -0.02, 1.0, 0.75, (0.125, -0.25, 0.0)))
    data = encode_navdata(packet, [(27, bytes(212))])
    assert len(data) == 16 + 148 + 8 + 46 + 12 + 56 + 92 + 216 + 8
    assert [t for t in _walk(data)] == [0, 1, 3, 5, 10, 13, 27, 0xFFFF]
    back = decode_navdata(data)
    assert back.time == packet.time and back.altitude == packet.altitude
    assert back.phys.specific_force_b_frd_mps2 == pytest.approx(   # type: ignore[union-attr]
        packet.phys.specific_force_b_frd_mps2, rel=1e-6)           # type: ignore[union-attr]
    assert back.phys.rates_b_frd_radps == pytest.approx(          # type: ignore[union-attr]
        packet.phys.rates_b_frd_radps, rel=1e-6)                   # type: ignore[union-attr]
    assert back.euler == NavdataEulerAngles(pytest.approx(0.05, rel=1e-6),
                                            pytest.approx(-0.04, rel=1e-6))
    assert back.vision == NavdataVision(2, pytest.approx(0.01), pytest.approx(-0.02),
                                        pytest.approx(1.0), 0.75, (0.125, -0.25, 0.0))


def test_the_drone_clock_wraps_at_2048_s() -> None:
    data = encode_navdata(NavdataPacket(0, 1, 0, time=NavdataTime(2048.0 + 3.25)))
    assert decode_navdata(data).time == NavdataTime(3.25)


# -- truncated and garbled options -------------------------------------------------------------

@pytest.mark.parametrize("tag", sorted(SIZES))
def test_an_option_shorter_than_its_layout_is_refused(tag: int) -> None:
    data = _packet(_option(tag, bytes(SIZES[tag] - 5)))
    with pytest.raises(ArdroneError, match=f"tag {tag} at offset 16 has size {SIZES[tag] - 1}, "
                                           f"less than its {SIZES[tag]} bytes"):
        decode_navdata(data)


def test_a_second_option_of_a_decoded_tag_is_refused() -> None:
    twice = _option(1, b"\x00" * 4) * 2
    with pytest.raises(ArdroneError, match="second option tag 1 at offset 24"):
        decode_navdata(_packet(twice))


@pytest.mark.parametrize(("tag", "body"), [
    (3, struct.pack("<fH3f3f3I", 0.0, 0, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0)),
    (3, struct.pack("<fH3f3f3I", 0.0, 0, 0.0, 0.0, 0.0, 0.0, 0.0, math.inf, 0, 0, 0)),
    (5, struct.pack("<ff", 0.0, math.nan)),
    (10, struct.pack("<ifii", 0, math.inf, 0, 0) + bytes(36)),
    (13, struct.pack("<IiffffifffiI3f", 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0.0, math.nan, 0.0)
     + bytes(28)),
])
def test_a_non_finite_field_is_refused(tag: int, body: bytes) -> None:
    with pytest.raises(ArdroneError, match=f"option tag {tag} at offset 16: a field is"):
        decode_navdata(_packet(_option(tag, body)))


def test_the_real_packet_with_a_phys_option_cut_short_is_refused() -> None:
    # shrink tag 3 by 2 bytes and keep the rest and a right checksum: the walk stays in step
    offset, size = _walk(REAL)[NavdataTag.PHYS_MEASURES]
    cks = _walk(REAL)[0xFFFF][0]
    body = bytearray(REAL[:cks])
    struct.pack_into("<H", body, offset + 2, size - 2)
    del body[offset + size - 2:offset + size]
    data = bytes(body) + struct.pack("<HHI", 0xFFFF, 8, sum(body) % 2**32)
    with pytest.raises(ArdroneError, match="tag 3 at offset 224 has size 44, less than its 46"):
        decode_navdata(data)


def test_the_session_counts_and_drops_a_garbled_full_packet() -> None:
    session = ArdroneSession()
    session.start(0.0)
    bad = _packet(_option(5, struct.pack("<ff", math.nan, 0.0)))
    assert session.feed(bad, 0.1) == []
    assert session.stats.malformed == 1 and session.stats.received == 0
    assert session.feed(REAL, 0.2) != []                 # the real one goes through
    assert session.stats.received == 1


# -- any values the drone could send round-trip (float32 and mm resolution) ----------------------

_F = st.floats(-50.0, 50.0, allow_nan=False)
_V3 = st.tuples(_F, _F, _F)
_M = st.floats(0.0, 10.0, allow_nan=False)


@settings(max_examples=150, deadline=None)
@given(t=st.floats(0.0, 2047.999, allow_nan=False), f=_V3, w=_V3, tilt=st.tuples(_F, _F),
       alt=st.tuples(_M, _F, _M, _M), angles=_V3, v=_V3, state=st.integers(0, 2**32 - 1))
def test_any_options_round_trip(t, f, w, tilt, alt, angles, v, state) -> None:  # noqa: ANN001
    packet = NavdataPacket(
        0, 7, 1, None, time=NavdataTime(t), phys=NavdataPhysMeasures(f, w),
        euler=NavdataEulerAngles(*tilt), altitude=NavdataAltitude(*alt),
        vision=NavdataVision(state, *angles, alt[0], v))
    back = decode_navdata(encode_navdata(packet))
    assert back.time.drone_time_s == pytest.approx(t, abs=1e-6)               # microseconds
    assert back.phys.specific_force_b_frd_mps2 == pytest.approx(f, rel=1e-6, abs=1e-9)
    assert back.phys.rates_b_frd_radps == pytest.approx(w, rel=1e-6, abs=1e-9)
    assert (back.euler.theta_rad, back.euler.phi_rad) == pytest.approx(tilt, rel=1e-6, abs=1e-9)
    assert back.altitude.altitude_raw_m == pytest.approx(alt[3], abs=5e-4)    # whole mm
    assert back.altitude.altitude_vz_mps == pytest.approx(alt[1], rel=1e-6, abs=1e-9)
    assert back.vision.vision_state == state
    assert back.vision.v_b_frd_mps == pytest.approx(v, rel=1e-6, abs=1e-9)
    assert (back.vision.theta_capture_rad, back.vision.phi_capture_rad,
            back.vision.psi_capture_rad) == pytest.approx(angles, rel=1e-6, abs=1e-9)


# -- the session asks for full navdata -------------------------------------------------------

def test_the_session_asks_for_full_navdata_with_the_mask_after_the_ids() -> None:
    ids = [("custom:session_id", "c6f52afb"), ("custom:profile_id", "43106e2c"),
           ("custom:application_id", "eb987cec")]
    demo = ArdroneSession()
    assert demo.navdata_options is None and ("general:navdata_options", "9259") not in \
        demo.settings
    full = ArdroneSession(navdata_options=options_mask(DECODED_TAGS))
    assert full.settings[:4] == [*ids, ("general:navdata_options", "9259")]
    assert [k for k, _ in full.settings[4:]] == ["control:euler_angle_max",
                                                 "control:control_vz_max", "control:control_yaw"]
    # without the limits the mask still needs mocapnav's ids (a per-application key)
    bare = ArdroneSession(navdata_options=9259, send_control_limits=False)
    assert bare.settings == [*ids, ("general:navdata_options", "9259")]
    assert ArdroneSession(send_control_limits=False).settings == []
    # bootstrap navdata is answered with navdata_demo FALSE
    full.start(0.0)
    full.datagrams_to_send()
    full.feed(encode_navdata(NavdataPacket(1 << 11, 1, 0)), 0.1)
    assert [d for _, d in full.datagrams_to_send()] == [
        b'AT*CONFIG=1,"general:navdata_demo","FALSE"\r']
