"""AR.Drone 2.0 codec, navdata from the drone: packets, their decoder, encoder and receiver.

Little-endian: a 16-byte header, then options ``uint16 tag, uint16 size`` (size counts the
4-byte option header), last a checksum option. Decoded: the demo option here, and the full
navdata options time, physical measures, Euler angles, altitude and vision
(:mod:`.navdata_options`); the others are skipped by their size. Values stay in the drone's body
frame (front-right-down signs), units converted to SI.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum, IntFlag

from mocapnav.codecs.ardrone.common import (
    _INT32_MAX,
    _INT32_MIN,
    _UINT32_MAX,
    ArdroneError,
    _as_bytes,
    _f32,
    _finite_real,
    _int_in,
)
from mocapnav.codecs.ardrone.navdata_options import (
    SIZES,
    NavdataAltitude,
    NavdataEulerAngles,
    NavdataOption,
    NavdataPhysMeasures,
    NavdataTag,
    NavdataTime,
    NavdataVision,
    decode_option,
    encode_option,
)
from mocapnav.core.records import fast_new
from mocapnav.core.types import DroneMode

# ---------------------------------------------------------------------------------------------
# Navdata

NAVDATA_MAGIC = 0x55667788
NAVDATA_MAGIC_ALT = 0x55667789
"""Accepted too, as node-ar-drone does; the SDK's own client checks only NAVDATA_MAGIC."""

NAVDATA_MAX_BYTES = 4096  # the SDK's navdata receive buffer
_TAG_DEMO = 0
_TAG_CHECKSUM = 0xFFFF
_DEMO_SIZE = 148
_HEADER = struct.Struct("<IIII")
_OPTION = struct.Struct("<HH")
_CHECKSUM = struct.Struct("<HHI")
_DEMO = struct.Struct("<HHIIfffifffI")  # option header + the fields read; camera fields follow
_MDEG_TO_RAD = math.pi / 180000.0


class DroneStateBit(IntFlag):
    """Named bits of the navdata drone-state word."""

    FLYING = 1 << 0
    COMMAND_ACK = 1 << 6
    NAVDATA_DEMO = 1 << 10
    NAVDATA_BOOTSTRAP = 1 << 11
    COM_LOST = 1 << 13
    BATTERY_LOW = 1 << 15
    COM_WATCHDOG = 1 << 30
    EMERGENCY = 1 << 31


class ControlState(IntEnum):
    """Major control state (high 16 bits of the demo option's ctrl_state)."""

    DEFAULT = 0
    INIT = 1
    LANDED = 2
    FLYING = 3
    HOVERING = 4
    TEST = 5
    TAKING_OFF = 6
    GOTO_FIX = 7
    LANDING = 8
    LOOPING = 9


NAVDATA_DEMO_KEY = "general:navdata_demo"
"""The configuration key that switches navdata from bootstrap to the demo option."""

_MODE_OF_STATE: dict[ControlState, DroneMode] = {
    ControlState.LANDED: DroneMode.LANDED,
    ControlState.TAKING_OFF: DroneMode.TAKING_OFF,
    ControlState.FLYING: DroneMode.FLYING,
    ControlState.HOVERING: DroneMode.HOVERING,
    ControlState.LANDING: DroneMode.LANDING,
}
_STATE_OF_MODE = {mode: state for state, mode in _MODE_OF_STATE.items()}


def mode_of_control_state(state: int) -> DroneMode:
    """The vehicle mode a demo option's control state means (UNKNOWN for the states mocapnav
    does not fly in)."""
    return _MODE_OF_STATE.get(state, DroneMode.UNKNOWN)  # type: ignore[call-overload]


def control_state_of_mode(mode: DroneMode) -> ControlState:
    """The control state a drone in ``mode`` reports; EMERGENCY (motors stopped) reports
    DEFAULT, the state word's emergency bit says why."""
    return _STATE_OF_MODE.get(mode, ControlState.DEFAULT)


@dataclass(frozen=True, slots=True)
class NavdataDemo:
    """The demo option in SI units, in the drone's body frame with front-right-down signs.

    theta_rad: pitch, + nose up; phi_rad: roll, + right wing down; psi_rad: yaw, + clockwise
    seen from above (heading relative to take-off, as the drone estimates it); altitude_m:
    ultrasound altitude; v_b_frd_mps: (forward, right, down) velocity estimate; ctrl_minor: the
    low 16 bits of ctrl_state (fly/land sub-state); frame_count: the drone's video frame count.
    """

    ctrl_state: ControlState
    ctrl_minor: int
    battery_pct: int
    theta_rad: float
    phi_rad: float
    psi_rad: float
    altitude_m: float
    v_b_frd_mps: tuple[float, float, float]
    frame_count: int


@dataclass(frozen=True, slots=True)
class NavdataPacket:
    """One navdata datagram: the header, and each option decoded here when present (demo
    packets carry the demo option only, bootstrap packets none, full navdata what
    ``general:navdata_options`` chose). Other options are skipped and not kept."""

    drone_state: int
    sequence: int
    vision_flag: int
    demo: NavdataDemo | None = None
    magic: int = NAVDATA_MAGIC
    time: NavdataTime | None = None
    phys: NavdataPhysMeasures | None = None
    euler: NavdataEulerAngles | None = None
    altitude: NavdataAltitude | None = None
    vision: NavdataVision | None = None

    @property
    def options(self) -> tuple[NavdataOption, ...]:
        """The full-navdata options present, in tag order (the demo option not among them)."""
        return tuple(o for o in (self.time, self.phys, self.euler, self.altitude, self.vision)
                     if o is not None)

    def _bit(self, bit: DroneStateBit) -> bool:
        return bool(self.drone_state & bit._value_)   # int & int: no new IntFlag object

    @property
    def flying(self) -> bool:
        return self._bit(DroneStateBit.FLYING)

    @property
    def command_ack(self) -> bool:
        return self._bit(DroneStateBit.COMMAND_ACK)

    @property
    def demo_mode(self) -> bool:
        return self._bit(DroneStateBit.NAVDATA_DEMO)

    @property
    def bootstrap(self) -> bool:
        return self._bit(DroneStateBit.NAVDATA_BOOTSTRAP)

    @property
    def com_lost(self) -> bool:
        return self._bit(DroneStateBit.COM_LOST)

    @property
    def battery_low(self) -> bool:
        return self._bit(DroneStateBit.BATTERY_LOW)

    @property
    def com_watchdog(self) -> bool:
        return self._bit(DroneStateBit.COM_WATCHDOG)

    @property
    def emergency(self) -> bool:
        return self._bit(DroneStateBit.EMERGENCY)


def decode_navdata(datagram: bytes) -> NavdataPacket:
    """Decode one navdata datagram (bootstrap, demo or full navdata).

    Options are walked by their size; unknown ones are skipped. The walk ends at the checksum
    option, which must be last, be 8 bytes and match the sum of every byte before it; an option
    of size 0 ends the walk too and, since no checksum was seen, is refused.
    """
    data = _as_bytes(datagram, "navdata")
    n = len(data)
    if n > NAVDATA_MAX_BYTES:
        raise ArdroneError(f"navdata of {n} bytes exceeds the {NAVDATA_MAX_BYTES}-byte maximum")
    if n < _HEADER.size + _CHECKSUM.size:
        raise ArdroneError(f"navdata of {n} bytes is shorter than header + checksum (24)")
    magic, state, sequence, vision = _HEADER.unpack_from(data, 0)
    if magic not in (NAVDATA_MAGIC, NAVDATA_MAGIC_ALT):
        raise ArdroneError(f"navdata magic at offset 0 is {magic:#010x}, not {NAVDATA_MAGIC:#x}")
    offset = _HEADER.size
    demo_offset: int | None = None
    found: dict[int, tuple[int, int]] = {}   # tag -> (offset, size) of the options decoded here
    while True:
        if offset + _OPTION.size > n:
            raise ArdroneError(
                f"navdata option header at offset {offset} is truncated; "
                f"the checksum option is missing"
            )
        tag, size = _OPTION.unpack_from(data, offset)
        if size == 0:
            raise ArdroneError(
                f"navdata option tag {tag} at offset {offset} has size 0 before any checksum option"
            )
        if size < _OPTION.size:
            raise ArdroneError(
                f"navdata option tag {tag} at offset {offset} has size {size}, "
                f"less than its own 4-byte header"
            )
        if offset + size > n:
            raise ArdroneError(
                f"navdata option tag {tag} at offset {offset} claims {size} "
                f"bytes, only {n - offset} remain"
            )
        if tag == _TAG_CHECKSUM:
            break
        if tag == _TAG_DEMO:
            if demo_offset is not None:
                raise ArdroneError(f"navdata has a second demo option at offset {offset}")
            if size != _DEMO_SIZE:
                raise ArdroneError(
                    f"navdata demo option at offset {offset} has size {size}, not {_DEMO_SIZE}"
                )
            demo_offset = offset
        elif tag in SIZES:
            if tag in found:
                raise ArdroneError(f"navdata has a second option tag {tag} at offset {offset}")
            found[tag] = (offset, size)
        offset += size
    if size != _CHECKSUM.size:
        raise ArdroneError(f"navdata checksum option at offset {offset} has size {size}, not 8")
    if offset + size != n:
        raise ArdroneError(
            f"navdata has {n - offset - size} bytes after the checksum option at offset {offset}"
        )
    (expected,) = struct.unpack_from("<I", data, offset + _OPTION.size)
    actual = sum(data[:offset]) & _UINT32_MAX
    if actual != expected:
        raise ArdroneError(
            f"navdata checksum mismatch at offset {offset}: packet says "
            f"{expected:#x}, bytes sum to {actual:#x}"
        )
    demo = None if demo_offset is None else _decode_demo(data, demo_offset)
    options = {tag: decode_option(data, at, tag, size) for tag, (at, size) in found.items()}
    return NavdataPacket(
        state, sequence, vision, demo, magic,
        time=options.get(NavdataTag.TIME),                # type: ignore[arg-type]
        phys=options.get(NavdataTag.PHYS_MEASURES),       # type: ignore[arg-type]
        euler=options.get(NavdataTag.EULER_ANGLES),       # type: ignore[arg-type]
        altitude=options.get(NavdataTag.ALTITUDE),        # type: ignore[arg-type]
        vision=options.get(NavdataTag.VISION))            # type: ignore[arg-type]


def _decode_demo(data: bytes, offset: int) -> NavdataDemo:
    (_, _, ctrl, battery, theta, phi, psi, alt_mm, vx, vy, vz, frames) = _DEMO.unpack_from(
        data, offset
    )
    major = _CONTROL_STATES.get(ctrl >> 16)
    if major is not None and (theta - theta) + (phi - phi) + (psi - psi) + (vx - vx) \
            + (vy - vy) + (vz - vz) == 0.0:
        # all six finite (an inf or a NaN makes the sum NaN) and a known control state: what
        # the checks below let through, without them
        return _new_demo(major, ctrl & 0xFFFF, battery, theta * _MDEG_TO_RAD,
                         phi * _MDEG_TO_RAD, psi * _MDEG_TO_RAD, alt_mm / 1000.0,
                         (vx / 1000.0, vy / 1000.0, vz / 1000.0), frames)
    for name, value in (
        ("theta", theta),
        ("phi", phi),
        ("psi", psi),
        ("vx", vx),
        ("vy", vy),
        ("vz", vz),
    ):
        if not math.isfinite(value):
            raise ArdroneError(f"navdata demo option at offset {offset}: {name} is {value}")
    try:
        major = ControlState(ctrl >> 16)
    except ValueError:
        raise ArdroneError(
            f"navdata demo option at offset {offset}: unknown control state {ctrl >> 16}"
        ) from None
    return NavdataDemo(
        ctrl_state=major,
        ctrl_minor=ctrl & 0xFFFF,
        battery_pct=battery,
        theta_rad=theta * _MDEG_TO_RAD,
        phi_rad=phi * _MDEG_TO_RAD,
        psi_rad=psi * _MDEG_TO_RAD,
        altitude_m=alt_mm / 1000.0,
        v_b_frd_mps=(vx / 1000.0, vy / 1000.0, vz / 1000.0),
        frame_count=frames,
    )


def _encode_demo(demo: NavdataDemo) -> bytes:
    if type(demo) is NavdataDemo:
        fast = _encode_demo_fast(demo)
        if fast is not None:
            return fast
    return _encode_demo_checked(demo)


def _encode_demo_fast(demo: NavdataDemo) -> bytes | None:
    """:func:`_encode_demo_checked`'s bytes for plain floats and ints in range, with the same
    arithmetic (``+ 0.0`` where _finite_real adds it: -0.0 goes out as 0.0), the checks left
    to the struct (a value it cannot take raises there); None: the checked path decides."""
    state, minor, battery = demo.ctrl_state, demo.ctrl_minor, demo.battery_pct
    theta, phi, psi, alt = demo.theta_rad, demo.phi_rad, demo.psi_rad, demo.altitude_m
    velocity, frames = demo.v_b_frd_mps, demo.frame_count
    if not (type(minor) is int and type(battery) is int and type(frames) is int
            and type(theta) is float and type(phi) is float and type(psi) is float
            and type(alt) is float and type(velocity) is tuple and len(velocity) == 3):
        return None
    vx, vy, vz = velocity
    if not (type(vx) is float and type(vy) is float and type(vz) is float
            and type(state) is ControlState and 0 <= state._value_ <= 0xFFFF
            and 0 <= minor <= 0xFFFF):
        return None
    values = ((theta + 0.0) / _MDEG_TO_RAD + 0.0, (phi + 0.0) / _MDEG_TO_RAD + 0.0,
              (psi + 0.0) / _MDEG_TO_RAD + 0.0, (alt + 0.0) * 1000.0 + 0.0,
              (vx + 0.0) * 1000.0 + 0.0, (vy + 0.0) * 1000.0 + 0.0, (vz + 0.0) * 1000.0 + 0.0)
    t, f, p, a, x, y, z = values
    if (t - t) + (f - f) + (p - p) + (a - a) + (x - x) + (y - y) + (z - z) != 0.0:
        return None   # an input or its scaled value not finite
    try:
        fields = _DEMO.pack(_TAG_DEMO, _DEMO_SIZE, (state._value_ << 16) | minor, battery,
                            t, f, p, round(a), x, y, z, frames)
    except (struct.error, OverflowError):
        return None   # out of a field's range: the checked path says which
    return fields + _DEMO_PAD


def _encode_demo_checked(demo: NavdataDemo) -> bytes:
    if not isinstance(demo, NavdataDemo):
        raise ArdroneError(f"demo: expected a NavdataDemo, got {type(demo).__name__}")
    major = _int_in(demo.ctrl_state, 0, 0xFFFF, "ctrl_state")
    minor = _int_in(demo.ctrl_minor, 0, 0xFFFF, "ctrl_minor")
    alt_mm_f = _finite_real(_finite_real(demo.altitude_m, "altitude_m") * 1000.0, "altitude_mm")
    alt_mm = _int_in(round(alt_mm_f), _INT32_MIN, _INT32_MAX, "altitude in mm")
    velocity = demo.v_b_frd_mps
    if not isinstance(velocity, tuple) or len(velocity) != 3:
        raise ArdroneError(f"v_b_frd_mps: expected a tuple of 3 floats, got {velocity!r}")
    fields = _DEMO.pack(
        _TAG_DEMO,
        _DEMO_SIZE,
        (major << 16) | minor,
        _int_in(demo.battery_pct, 0, _UINT32_MAX, "battery_pct"),
        _f32(_finite_real(demo.theta_rad, "theta_rad") / _MDEG_TO_RAD, "theta in mdeg"),
        _f32(_finite_real(demo.phi_rad, "phi_rad") / _MDEG_TO_RAD, "phi in mdeg"),
        _f32(_finite_real(demo.psi_rad, "psi_rad") / _MDEG_TO_RAD, "psi in mdeg"),
        alt_mm,
        *(_f32(_finite_real(v, "v_b_frd_mps") * 1000.0, "velocity in mm/s") for v in velocity),
        _int_in(demo.frame_count, 0, _UINT32_MAX, "frame_count"),
    )
    return fields + _DEMO_PAD


_DEMO_PAD = bytes(_DEMO_SIZE - _DEMO.size)   # the obsolete camera fields, zeroed
_CONTROL_STATES = {int(c): c for c in ControlState}   # ControlState(x) for a known x
_new_demo = fast_new(NavdataDemo)


def encode_navdata(packet: NavdataPacket, extra_options: Sequence[tuple[int, bytes]] = ()) -> bytes:
    """Encode a packet as the drone would: header, demo option (if any), the full-navdata
    options present (tag order), ``extra_options`` (tag, payload without the 4-byte option
    header; they exercise a reader's skipping), then the checksum. Without options and extras
    this is a 24-byte bootstrap packet."""
    if not isinstance(packet, NavdataPacket):
        raise ArdroneError(f"expected a NavdataPacket, got {type(packet).__name__}")
    magic = packet.magic
    if magic not in (NAVDATA_MAGIC, NAVDATA_MAGIC_ALT):
        raise ArdroneError(f"magic: expected {NAVDATA_MAGIC:#x}, got {magic!r}")
    out = bytearray(
        _HEADER.pack(
            magic,
            _int_in(packet.drone_state, 0, _UINT32_MAX, "drone_state"),
            _int_in(packet.sequence, 0, _UINT32_MAX, "sequence"),
            _int_in(packet.vision_flag, 0, _UINT32_MAX, "vision_flag"),
        )
    )
    if packet.demo is not None:
        out += _encode_demo(packet.demo)
    for option in packet.options:
        out += encode_option(option)[1]
    for index, option in enumerate(extra_options):
        if not isinstance(option, tuple) or len(option) != 2:
            raise ArdroneError(f"extra_options[{index}]: expected (tag, payload), got {option!r}")
        tag, payload = option
        tag_i = _int_in(tag, 1, 0xFFFE, f"extra_options[{index}] tag")
        body = _as_bytes(payload, f"extra_options[{index}] payload")
        if len(body) > 0xFFFF - _OPTION.size:
            raise ArdroneError(f"extra_options[{index}]: payload of {len(body)} bytes too long")
        out += _OPTION.pack(tag_i, _OPTION.size + len(body)) + body
    out += _CHECKSUM.pack(_TAG_CHECKSUM, _CHECKSUM.size, sum(out) & _UINT32_MAX)
    if len(out) > NAVDATA_MAX_BYTES:
        raise ArdroneError(f"navdata of {len(out)} bytes exceeds {NAVDATA_MAX_BYTES}")
    return bytes(out)


class NavdataReceiver:
    """Decodes navdata datagrams and drops those whose sequence is not newer (counted).

    As the SDK's navdata client does, a packet with the com-watchdog bit set restarts the
    sequence (the drone restarts its count after a watchdog), and so does :meth:`reset`,
    which the link calls on every (re)connect.
    """

    def __init__(self) -> None:
        self._last_sequence: int | None = None
        self._dropped = 0

    def reset(self) -> None:
        """Forget the newest sequence: the next packet is accepted whatever its number."""
        self._last_sequence = None

    @property
    def last_sequence(self) -> int | None:
        """Sequence of the newest accepted packet, None before any (or after a reset)."""
        return self._last_sequence

    @property
    def dropped_count(self) -> int:
        """Packets dropped because their sequence was not newer."""
        return self._dropped

    def receive(self, datagram: bytes) -> NavdataPacket | None:
        """Decode one datagram; None when it is stale. Malformed input raises ArdroneError."""
        packet = decode_navdata(datagram)
        if packet.com_watchdog:
            self._last_sequence = None
        if self._last_sequence is not None and packet.sequence <= self._last_sequence:
            self._dropped += 1
            return None
        self._last_sequence = packet.sequence
        return packet
