"""AR.Drone 2.0 codec, shared part: ports, limits, the error, argument checks, PCMD values.

Everything both directions need lives here: the UDP ports and size limits, the ``AT*REF`` and
``AT*PCMD`` bit fields, :class:`ArdroneError`, the checks that turn any bad argument into that
error, the float-as-int32 spelling of AT float arguments, and :class:`PcmdCommand`.
"""

from __future__ import annotations

import math
import numbers
import struct
from dataclasses import dataclass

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

_INT32_MIN = -(2**31)
_INT32_MAX = 2**31 - 1
_UINT32_MAX = 2**32 - 1
_SEQ_MAX = _INT32_MAX  # printed with %d by the SDK: stay positive as a signed int


class ArdroneError(CodecError):
    """An AT command or navdata packet could not be encoded or decoded; says what and where."""


# ---------------------------------------------------------------------------------------------
# Values


def _finite_real(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ArdroneError(f"{what}: expected a real number, got {type(value).__name__}")
    try:
        x = float(value)
    except OverflowError:
        raise ArdroneError(f"{what}: {value!r} is too large for a float") from None
    if not math.isfinite(x):
        raise ArdroneError(f"{what}: expected a finite number, got {x!r}")
    return x + 0.0  # -0.0 would print as int32 -2147483648


def _norm(value: object, what: str) -> float:
    x = _finite_real(value, what)
    if not -1.0 <= x <= 1.0:
        raise ArdroneError(f"{what}: expected a normalized value in [-1, 1], got {x!r}")
    return x


def _int_in(value: object, lo: int, hi: int, what: str) -> int:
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
        packed = struct.pack("<f", x)
    except OverflowError:
        raise ArdroneError(f"float argument: {x!r} does not fit a float32") from None
    return struct.unpack("<i", packed)[0]


def at_int_to_float(value: int) -> float:
    """Inverse of :func:`float_to_at_int`; accepts the signed or unsigned 32-bit spelling."""
    i = _int_in(value, _INT32_MIN, _UINT32_MAX, "float-as-int argument")
    return struct.unpack("<f", struct.pack("<I", i & _UINT32_MAX))[0]


@dataclass(frozen=True, slots=True)
class PcmdCommand:
    """One progressive command, each value a fraction in [-1, 1] of the drone's limit.

    roll: -left / +right, of ``euler_angle_max``; pitch: -forward (nose down) / +back, of
    ``euler_angle_max``; gaz: +up, of ``control_vz_max``; yaw: +clockwise seen from above, of
    ``control_yaw``. ``hover=True`` asks for the drone's own optical-flow hover (flag 0): the
    values are then ignored and sent as zeros. ``hover=False`` with zeros means zero tilt, and
    the drone drifts. Non-finite or out-of-range values raise :class:`ArdroneError`.
    """

    roll_cmd_norm: float = 0.0
    pitch_cmd_norm: float = 0.0
    gaz_cmd_norm: float = 0.0
    yaw_cmd_norm: float = 0.0
    hover: bool = False

    def __post_init__(self) -> None:
        for name in ("roll_cmd_norm", "pitch_cmd_norm", "gaz_cmd_norm", "yaw_cmd_norm"):
            object.__setattr__(self, name, _norm(getattr(self, name), name))
        if not isinstance(self.hover, bool):
            raise ArdroneError(f"hover: expected a bool, got {type(self.hover).__name__}")


PCMD_HOVER = PcmdCommand(hover=True)


def _clamp_norm(value: object, what: str) -> float:
    return min(1.0, max(-1.0, _finite_real(value, what)))


def pcmd_from_body_twist(
    vx_b_frac: float, vy_b_frac: float, vz_b_frac: float, yaw_rate_b_frac: float
) -> PcmdCommand:
    """Map a REP-103 body twist, given as fractions of the drone's limits, to AR.Drone signs.

    Body frame: x forward, y left, z up, yaw rate counter-clockwise from above. As the
    ardrone_autonomy ROS driver does: roll = -v_y, pitch = -v_x, gaz = v_z, yaw = -yaw_rate.
    Each result is clamped to [-1, 1]; a non-finite input raises :class:`ArdroneError`. The
    result has ``hover=False`` (the values are used, even when all zero).
    """
    return PcmdCommand(
        roll_cmd_norm=-_clamp_norm(vy_b_frac, "vy_b_frac"),
        pitch_cmd_norm=-_clamp_norm(vx_b_frac, "vx_b_frac"),
        gaz_cmd_norm=_clamp_norm(vz_b_frac, "vz_b_frac"),
        yaw_cmd_norm=-_clamp_norm(yaw_rate_b_frac, "yaw_rate_b_frac"),
        hover=False,
    )


def _as_bytes(data: object, what: str) -> bytes:
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ArdroneError(f"{what}: expected bytes, got {type(data).__name__}")
    return bytes(data)
