"""AR.Drone 2.0 codec, shared part: ports, limits, the error, argument checks.

Everything both directions need lives here: the UDP ports and size limits, the ``AT*REF`` and
``AT*PCMD`` bit fields, :class:`ArdroneError`, the checks that turn any bad argument into that
error, and the float-as-int32 spelling of AT float arguments. A PCMD's values are
:class:`mocapnav.core.tilt.TiltCommand` (the velocity loop makes them, the encoder checks them).
"""

from __future__ import annotations

import math
import numbers
import struct
import zlib

from mocapnav.errors import CodecError

AT_PORT = 5556
NAVDATA_PORT = 5554
NAVDATA_WAKEUP = b"\x01\x00\x00\x00"
"""Sent to the drone's navdata port to make it start streaming (bootstrap mode first)."""

MAX_DATAGRAM_BYTES = 1024
"""The drone's AT receive buffer: a datagram must not exceed it."""

REF_BASE = 0x11540000
_REF_FLY_BIT = 1 << 9
_REF_EMERGENCY_BIT = 1 << 8
REF_TAKEOFF = REF_BASE | _REF_FLY_BIT  # 290718208
REF_LAND = REF_BASE  # 290717696
REF_EMERGENCY = REF_BASE | _REF_EMERGENCY_BIT  # 290717952

_PCMD_FLAG_PROGRESSIVE = 1 << 0  # use the values; clear = onboard hover
_PCMD_FLAG_ABSOLUTE = 1 << 2  # PCMD_MAG: yaw relative to magnetic north

CTRL_MODE_CFG_GET = 4
CTRL_MODE_ACK = 5
"""``AT*CTRL=seq,5,0`` acknowledges a CONFIG (clears the command-ACK state bit)."""

# Configuration keys (the SDK's config_keys.h). The drone keeps per-application, per-user and
# per-session values of some keys (multi-configuration): an AT*CONFIG of such a key applies only
# when the AT*CONFIG_IDS before it names the drone's current ids. Its ids are selected with the
# three custom:* keys, each CONFIG of them preceded by a CONFIG_IDS carrying the new ids.
DEFAULT_CONFIG_ID = "00000000"
"""The drone's ids before any session is selected (its default configuration)."""
SESSION_ID_KEY = "custom:session_id"
PROFILE_ID_KEY = "custom:profile_id"
APPLICATION_ID_KEY = "custom:application_id"
EULER_ANGLE_MAX_KEY = "control:euler_angle_max"   # radians
CONTROL_VZ_MAX_KEY = "control:control_vz_max"     # millimetres per second
CONTROL_YAW_KEY = "control:control_yaw"           # radians per second
ALTITUDE_MAX_KEY = "control:altitude_max"         # millimetres (an integer)
NAVDATA_OPTIONS_KEY = "general:navdata_options"   # a bit mask of 1 << tag, in decimal
MULTICONFIG_KEYS = frozenset({EULER_ANGLE_MAX_KEY, CONTROL_VZ_MAX_KEY, CONTROL_YAW_KEY,
                              NAVDATA_OPTIONS_KEY})
"""The keys modelled here that are user settings (CAT_USER: the three limits) or application
settings (CAT_APPLI: navdata_options) rather than common to all (altitude_max and
navdata_demo are common)."""

_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1
_UINT32_MAX = 2**32 - 1
_SEQ_MAX = _INT32_MAX  # printed with %d by the SDK: stay positive as a signed int


class ArdroneError(CodecError):
    """An AT command or navdata packet could not be encoded or decoded; says what and where."""


# ---------------------------------------------------------------------------------------------
# Values


def _finite_real(value: object, what: str) -> float:
    if type(value) is float and -math.inf < value < math.inf:   # the hot path: a plain float
        return value + 0.0  # type: ignore[operator]
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ArdroneError(f"{what}: expected a real number, got {type(value).__name__}")
    try:
        x = float(value)
    except OverflowError:
        raise ArdroneError(f"{what}: {value!r} is too large for a float") from None
    if not math.isfinite(x):
        raise ArdroneError(f"{what}: expected a finite number, got {x!r}")
    return x + 0.0  # -0.0 would print as int32 -2147483648


# Precompiled: struct.pack("<f", ...) looks its format up in a cache on every call.
_F32 = struct.Struct("<f")
_I32 = struct.Struct("<i")
_U32 = struct.Struct("<I")


def _f32(value: object, what: str) -> float:
    """``value`` as a finite real that a float32 field holds (ArdroneError otherwise)."""
    x = _finite_real(value, what)
    try:
        _F32.pack(x)
    except OverflowError:
        raise ArdroneError(f"{what}: {x!r} does not fit a float32") from None
    return x


def _norm(value: object, what: str) -> float:
    x = _finite_real(value, what)
    if not -1.0 <= x <= 1.0:
        raise ArdroneError(f"{what}: expected a normalized value in [-1, 1], got {x!r}")
    return x


def _int_in(value: object, lo: int, hi: int, what: str) -> int:
    if type(value) is int and lo <= value <= hi:   # the hot path: a plain int in range
        return value  # type: ignore[return-value]
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ArdroneError(f"{what}: expected an integer, got {type(value).__name__}")
    i = int(value)
    if not lo <= i <= hi:
        raise ArdroneError(f"{what}: expected an integer in [{lo}, {hi}], got {i}")
    return i


def float_to_at_int(value: float) -> int:
    """The float32 bit pattern of ``value`` as a signed int32 (0.1 -> 1036831949)."""
    x = _finite_real(value, "float argument")
    try:
        packed = _F32.pack(x)
    except OverflowError:
        raise ArdroneError(f"float argument: {x!r} does not fit a float32") from None
    return _I32.unpack(packed)[0]


def at_int_to_float(value: int) -> float:
    """Inverse of :func:`float_to_at_int`; accepts the signed or unsigned 32-bit spelling."""
    i = _int_in(value, _INT32_MIN, _UINT32_MAX, "float-as-int argument")
    return _F32.unpack(_U32.pack(i & _UINT32_MAX))[0]


def _clamp_norm(value: object, what: str) -> float:
    return min(1.0, max(-1.0, _finite_real(value, what)))


def _as_bytes(data: object, what: str) -> bytes:
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ArdroneError(f"{what}: expected bytes, got {type(data).__name__}")
    return bytes(data)


def config_id(name: str) -> str:
    """A multi-configuration id as the SDK makes them: the CRC-32 of a name as 8 lowercase hex
    digits (``config_id("mocapnav session") == "c6f52afb"``)."""
    if not isinstance(name, str) or not name.isascii():
        raise ArdroneError(f"config id name: expected an ASCII str, got {name!r}")
    return f"{zlib.crc32(name.encode('ascii')):08x}"


def config_float(value: float) -> str:
    """A float configuration value as the drone's strtof reads it: 6 significant digits, no
    trailing zeros (0.209 -> "0.209", 700.0 -> "700", 1.75 -> "1.75")."""
    return f"{_finite_real(value, 'config value'):.6g}"
