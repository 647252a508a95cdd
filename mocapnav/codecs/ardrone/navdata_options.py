"""AR.Drone 2.0 full navdata: the options beyond the demo one, their layouts and codecs.

Layouts are the AR.Drone SDK's ``navdata_common.h`` (packed little-endian structures, each
starting with the 4-byte ``uint16 tag, uint16 size`` header); tag numbers are the order of its
``navdata_keys.h`` (docs/protocols.md section 3). Only the fields mocapnav reads are kept; an
option may be longer than the layout here (the SDK lets options grow at the end), never
shorter. Values are converted to SI and stay in the drone's conventions: the body frame is
front-right-down (FRD), angles + nose up (theta) and + right wing down (phi).

``general:navdata_options`` (``common.NAVDATA_OPTIONS_KEY``) is a bit mask of ``1 << tag``
(:func:`options_mask`), sent as a decimal integer.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum

from mocapnav.codecs.ardrone.common import (
    _INT32_MAX,
    _INT32_MIN,
    _UINT32_MAX,
    ArdroneError,
    _f32,
    _finite_real,
    _int_in,
)

STANDARD_GRAVITY_MPS2 = 9.80665
"""One g: the accelerometers report milli-g."""

_MDEG_TO_RAD = math.pi / 180000.0
_DEG_TO_RAD = math.pi / 180.0
_TIME_SECONDS_SHIFT = 21          # the time option: 11 bits of seconds, 21 of microseconds
_TIME_USEC_MASK = (1 << _TIME_SECONDS_SHIFT) - 1
_TIME_WRAP_S = 1 << (32 - _TIME_SECONDS_SHIFT)   # 2048 s


class NavdataTag(IntEnum):
    """Option tags (``navdata_keys.h``, firmware 2.x); the checksum option is 0xFFFF."""

    DEMO = 0
    TIME = 1
    RAW_MEASURES = 2
    PHYS_MEASURES = 3
    GYROS_OFFSETS = 4
    EULER_ANGLES = 5
    REFERENCES = 6
    TRIMS = 7
    RC_REFERENCES = 8
    PWM = 9
    ALTITUDE = 10
    VISION_RAW = 11
    VISION_OF = 12
    VISION = 13
    VISION_PERF = 14
    TRACKERS_SEND = 15
    VISION_DETECT = 16
    WATCHDOG = 17
    ADC_DATA_FRAME = 18
    VIDEO_STREAM = 19
    GAMES = 20
    PRESSURE_RAW = 21
    MAGNETO = 22
    WIND_SPEED = 23
    KALMAN_PRESSURE = 24
    HDVIDEO_STREAM = 25
    WIFI = 26
    GPS = 27            # 216 bytes in firmware 2.4 (navdata_gps_t)
    CHECKSUM = 0xFFFF


def options_mask(tags: Iterable[int]) -> int:
    """The ``general:navdata_options`` value selecting ``tags`` (``NAVDATA_OPTION_MASK``)."""
    mask = 0
    for tag in tags:
        mask |= 1 << _int_in(tag, 0, 31, "navdata option tag")
    return mask


def tags_of_mask(mask: int) -> frozenset[int]:
    """The tags a ``general:navdata_options`` mask selects."""
    m = _int_in(mask, 0, _UINT32_MAX, "navdata options mask")
    return frozenset(t for t in range(32) if m >> t & 1)


DECODED_TAGS = (NavdataTag.DEMO, NavdataTag.TIME, NavdataTag.PHYS_MEASURES,
                NavdataTag.EULER_ANGLES, NavdataTag.ALTITUDE, NavdataTag.VISION)
"""The options mocapnav decodes (the demo option is :mod:`.navdata`'s); the link asks for
these in full navdata."""


@dataclass(frozen=True, slots=True)
class NavdataTime:
    """Tag 1: the drone's clock, seconds (it wraps every 2048 s)."""

    drone_time_s: float


@dataclass(frozen=True, slots=True)
class NavdataPhysMeasures:
    """Tag 3: the calibrated inertial sensors, body FRD. ``specific_force_b_frd_mps2``: the
    accelerometers (sent in milli-g; about (0, 0, -9.81) at rest, level); ``rates_b_frd_radps``:
    the gyroscopes (sent in degrees per second)."""

    specific_force_b_frd_mps2: tuple[float, float, float]
    rates_b_frd_radps: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class NavdataEulerAngles:
    """Tag 5: the tilt the accelerometers alone indicate (sent in millidegrees): theta + nose
    up, phi + right wing down. Only right at rest: in flight drag tilts the reading."""

    theta_rad: float
    phi_rad: float


@dataclass(frozen=True, slots=True)
class NavdataAltitude:
    """Tag 10, in metres (sent in mm): ``altitude_vision_m`` the fused altitude,
    ``altitude_raw_m`` the ultrasound's own range reading, ``altitude_ref_m`` the altitude
    reference, ``altitude_vz_mps`` the vertical speed estimate (+ up, the fused altitude's
    rate)."""

    altitude_vision_m: float
    altitude_vz_mps: float
    altitude_ref_m: float
    altitude_raw_m: float


@dataclass(frozen=True, slots=True)
class NavdataVision:
    """Tag 13: the bottom camera's optical flow. ``v_b_frd_mps``: the velocity it measured
    (sent in mm/s, body FRD; the demo option's velocity is the drone's estimate built on it);
    the attitude (radians) and altitude (metres) at the capture; ``vision_state`` as sent."""

    vision_state: int
    theta_capture_rad: float
    phi_capture_rad: float
    psi_capture_rad: float
    altitude_capture_m: float
    v_b_frd_mps: tuple[float, float, float]


NavdataOption = NavdataTime | NavdataPhysMeasures | NavdataEulerAngles | NavdataAltitude \
    | NavdataVision

# tag -> (the layout after the 4-byte option header, the option's size in the SDK)
_TIME = struct.Struct("<I")
_PHYS = struct.Struct("<fH3f3f3I")        # accs_temp, gyro_temp, accs[3], gyros[3], 3 alims
_EULER = struct.Struct("<ff")             # theta_a, phi_a
_ALTITUDE = struct.Struct("<ifii")        # vision, vz, ref, raw; observer fields follow
_VISION = struct.Struct("<IiffffifffiI3f")  # state .. time_capture, body_v; deltas, gold follow
SIZES: dict[int, int] = {
    NavdataTag.TIME: 8,
    NavdataTag.PHYS_MEASURES: 46,
    NavdataTag.EULER_ANGLES: 12,
    NavdataTag.ALTITUDE: 56,
    NavdataTag.VISION: 92,
}
"""The size (with its 4-byte header) of each option this module decodes, as the SDK lays it
out; a shorter one is refused, a longer one read for these fields."""


def _finite(values: Iterable[float], tag: int, offset: int) -> None:
    for value in values:
        if not math.isfinite(value):
            raise ArdroneError(f"navdata option tag {tag} at offset {offset}: a field is "
                               f"{value}")


def decode_option(data: bytes, offset: int, tag: int, size: int) -> NavdataOption:
    """The option ``tag`` (one of :data:`SIZES`) whose header is at ``offset``."""
    if size < SIZES[tag]:
        raise ArdroneError(f"navdata option tag {tag} at offset {offset} has size {size}, "
                           f"less than its {SIZES[tag]} bytes")
    at = offset + 4
    if tag == NavdataTag.TIME:
        (word,) = _TIME.unpack_from(data, at)
        return NavdataTime((word >> _TIME_SECONDS_SHIFT) + (word & _TIME_USEC_MASK) * 1e-6)
    if tag == NavdataTag.PHYS_MEASURES:
        fields = _PHYS.unpack_from(data, at)
        accs_mg, gyros_dps = fields[2:5], fields[5:8]
        _finite((*accs_mg, *gyros_dps), tag, offset)
        k = STANDARD_GRAVITY_MPS2 / 1000.0
        return NavdataPhysMeasures(
            (accs_mg[0] * k, accs_mg[1] * k, accs_mg[2] * k),
            (gyros_dps[0] * _DEG_TO_RAD, gyros_dps[1] * _DEG_TO_RAD, gyros_dps[2] * _DEG_TO_RAD))
    if tag == NavdataTag.EULER_ANGLES:
        theta, phi = _EULER.unpack_from(data, at)
        _finite((theta, phi), tag, offset)
        return NavdataEulerAngles(theta * _MDEG_TO_RAD, phi * _MDEG_TO_RAD)
    if tag == NavdataTag.ALTITUDE:
        vision_mm, vz_mmps, ref_mm, raw_mm = _ALTITUDE.unpack_from(data, at)
        _finite((vz_mmps,), tag, offset)
        return NavdataAltitude(vision_mm / 1000.0, vz_mmps / 1000.0, ref_mm / 1000.0,
                               raw_mm / 1000.0)
    (state, _misc, _pt, _pr, _tt, _tr, _new, theta, phi, psi, alt_mm, _time,
     vx, vy, vz) = _VISION.unpack_from(data, at)
    _finite((theta, phi, psi, vx, vy, vz), tag, offset)
    return NavdataVision(state, theta, phi, psi, alt_mm / 1000.0,
                         (vx / 1000.0, vy / 1000.0, vz / 1000.0))


def _mm(value: object, what: str) -> int:
    mm = _finite_real(_finite_real(value, what) * 1000.0, what)
    return _int_in(round(mm), _INT32_MIN, _INT32_MAX, f"{what} in mm")


def _triple(value: object, what: str) -> tuple[float, float, float]:
    if not isinstance(value, tuple) or len(value) != 3:
        raise ArdroneError(f"{what}: expected a tuple of 3 floats, got {value!r}")
    return value


def encode_option(option: NavdataOption) -> tuple[int, bytes]:
    """(tag, the whole option with its header) as the drone lays it out; fields this module
    does not read are zero."""
    if isinstance(option, NavdataTime):
        t = _finite_real(option.drone_time_s, "drone_time_s")
        if t < 0.0:
            raise ArdroneError(f"drone_time_s: expected >= 0, got {t!r}")
        seconds = math.floor(t)
        usec = min(_TIME_USEC_MASK, round((t - seconds) * 1e6))
        tag, body = NavdataTag.TIME, _TIME.pack(
            (seconds % _TIME_WRAP_S) << _TIME_SECONDS_SHIFT | usec)
    elif isinstance(option, NavdataPhysMeasures):
        k = 1000.0 / STANDARD_GRAVITY_MPS2
        accs = [_f32(_finite_real(a, "specific_force_b_frd_mps2") * k, "acceleration in mg")
                for a in _triple(option.specific_force_b_frd_mps2, "specific_force_b_frd_mps2")]
        gyros = [_f32(_finite_real(w, "rates_b_frd_radps") / _DEG_TO_RAD, "rate in deg/s")
                 for w in _triple(option.rates_b_frd_radps, "rates_b_frd_radps")]
        tag, body = NavdataTag.PHYS_MEASURES, _PHYS.pack(0.0, 0, *accs, *gyros, 0, 0, 0)
    elif isinstance(option, NavdataEulerAngles):
        tag, body = NavdataTag.EULER_ANGLES, _EULER.pack(
            _f32(_finite_real(option.theta_rad, "theta_rad") / _MDEG_TO_RAD, "theta in mdeg"),
            _f32(_finite_real(option.phi_rad, "phi_rad") / _MDEG_TO_RAD, "phi in mdeg"))
    elif isinstance(option, NavdataAltitude):
        tag, body = NavdataTag.ALTITUDE, _ALTITUDE.pack(
            _mm(option.altitude_vision_m, "altitude_vision_m"),
            _f32(_finite_real(option.altitude_vz_mps, "altitude_vz_mps") * 1000.0,
                 "altitude_vz in mm/s"),
            _mm(option.altitude_ref_m, "altitude_ref_m"),
            _mm(option.altitude_raw_m, "altitude_raw_m"))
    elif isinstance(option, NavdataVision):
        v = [_f32(_finite_real(x, "v_b_frd_mps") * 1000.0, "velocity in mm/s")
             for x in _triple(option.v_b_frd_mps, "v_b_frd_mps")]
        tag, body = NavdataTag.VISION, _VISION.pack(
            _int_in(option.vision_state, 0, _UINT32_MAX, "vision_state"), 0, 0.0, 0.0, 0.0,
            0.0, 0,
            _f32(option.theta_capture_rad, "theta_capture_rad"),
            _f32(option.phi_capture_rad, "phi_capture_rad"),
            _f32(option.psi_capture_rad, "psi_capture_rad"),
            _mm(option.altitude_capture_m, "altitude_capture_m"), 0, *v)
    else:
        raise ArdroneError(f"expected a navdata option, got {type(option).__name__}")
    size = SIZES[tag]
    return int(tag), struct.pack("<HH", tag, size) + body + bytes(size - 4 - len(body))
