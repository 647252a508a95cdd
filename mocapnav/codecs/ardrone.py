"""Parrot AR.Drone 2.0 codec: AT commands (to the drone) and navdata (from the drone).

Sans-I/O: commands in -> bytes out, bytes in -> frozen events out. The caller owns the UDP
sockets (AT commands to drone port 5556, navdata from drone port 5554) and the clock. Both
directions are here, so the simulator can play the drone with the same code the link uses.

AT commands are ASCII, ``AT*NAME=<seq>[,arg...]`` each ended by CR (0x0D). Floats travel as
their float32 bit pattern read as a little-endian int32, printed signed. Navdata is
little-endian: a 16-byte header, then options ``uint16 tag, uint16 size`` (size counts the
4-byte option header), last a checksum option. Values stay in the drone's own body frame
(front-right-down signs); only units are converted to SI here.

Every failure on any input, local misuse or remote garbage, raises :class:`ArdroneError`.
"""

from __future__ import annotations

import math
import numbers
import re
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from enum import IntEnum, IntFlag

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


# ---------------------------------------------------------------------------------------------
# AT command encoder

_BAD_STRING_CHARS = re.compile(r'["\x00-\x1f\x7f]')


def _quoted(value: object, what: str) -> str:
    if not isinstance(value, str):
        raise ArdroneError(f"{what}: expected a str, got {type(value).__name__}")
    if not value.isascii():
        raise ArdroneError(f"{what}: only ASCII may be sent, got {value!r}")
    bad = _BAD_STRING_CHARS.search(value)
    if bad is not None:
        raise ArdroneError(
            f"{what}: character {bad.group()!r} at index {bad.start()} cannot be sent inside "
            f"an AT string (quotes and control characters end the command), got {value!r}"
        )
    return f'"{value}"'


class AtEncoder:
    """Builds AT commands with one increasing sequence number for the whole link.

    Each method returns one command as bytes (CR-terminated) and consumes one sequence number;
    an invalid argument raises :class:`ArdroneError` and consumes none. Call :meth:`reset` on
    every (re)connect: the next command is then seq 1, which resets the drone's counter.
    """

    def __init__(self) -> None:
        self._next_seq = 1

    def reset(self) -> None:
        """Start over: the next command carries seq 1."""
        self._next_seq = 1

    @property
    def next_seq(self) -> int:
        """The sequence number the next command will carry."""
        return self._next_seq

    def _emit(self, name: str, args: Sequence[str]) -> bytes:
        if self._next_seq > _SEQ_MAX:
            raise ArdroneError("AT sequence number exhausted: call reset() and reconnect")
        text = f"AT*{name}={self._next_seq}" + "".join("," + a for a in args) + "\r"
        data = text.encode("ascii")
        if len(data) > MAX_DATAGRAM_BYTES:
            raise ArdroneError(
                f"AT*{name} would be {len(data)} bytes, more than one datagram "
                f"({MAX_DATAGRAM_BYTES} bytes) can hold"
            )
        self._next_seq += 1
        return data

    def ref(self, *, fly: bool, emergency: bool = False) -> bytes:
        """``AT*REF``: a level, resend every cycle. fly: take off / stay up (bit 9), else land;
        emergency: toggle the emergency state (bit 8)."""
        bits = REF_BASE | (_REF_FLY_BIT if fly else 0) | (_REF_EMERGENCY_BIT if emergency else 0)
        return self._emit("REF", [str(bits)])

    def takeoff(self) -> bytes:
        """``AT*REF=seq,290718208``."""
        return self.ref(fly=True)

    def land(self) -> bytes:
        """``AT*REF=seq,290717696``."""
        return self.ref(fly=False)

    def emergency_toggle(self) -> bytes:
        """``AT*REF=seq,290717952``: stops the motors when flying, clears an emergency when
        landed."""
        return self.ref(fly=False, emergency=True)

    def pcmd(self, cmd: PcmdCommand) -> bytes:
        """``AT*PCMD=seq,flag,roll,pitch,gaz,yaw``; zeros and flag 0 when ``cmd.hover``."""
        return self._emit("PCMD", self._pcmd_args(cmd, absolute=False))

    def pcmd_mag(
        self,
        cmd: PcmdCommand,
        psi_norm: float,
        psi_accuracy_norm: float,
        *,
        absolute: bool = False,
    ) -> bytes:
        """``AT*PCMD_MAG=seq,flag,roll,pitch,gaz,yaw,psi,psi_accuracy`` (AR.Drone 2).

        psi_norm: magnetometer heading as a fraction of 180 degrees (-1..1); psi_accuracy_norm:
        its accuracy, normalized alike. absolute sets flag bit 2 (yaw command relative to north).
        """
        psi = _norm(psi_norm, "psi_norm")
        accuracy = _norm(psi_accuracy_norm, "psi_accuracy_norm")
        args = self._pcmd_args(cmd, absolute=absolute)
        args += [str(float_to_at_int(psi)), str(float_to_at_int(accuracy))]
        return self._emit("PCMD_MAG", args)

    @staticmethod
    def _pcmd_args(cmd: PcmdCommand, *, absolute: bool) -> list[str]:
        if not isinstance(cmd, PcmdCommand):
            raise ArdroneError(f"expected a PcmdCommand, got {type(cmd).__name__}")
        if cmd.hover:
            return ["0", "0", "0", "0", "0"]
        flag = _PCMD_FLAG_PROGRESSIVE | (_PCMD_FLAG_ABSOLUTE if absolute else 0)
        values = (cmd.roll_cmd_norm, cmd.pitch_cmd_norm, cmd.gaz_cmd_norm, cmd.yaw_cmd_norm)
        return [str(flag)] + [str(float_to_at_int(v)) for v in values]

    def ftrim(self) -> bytes:
        """``AT*FTRIM=seq``: flat trim; only while landed on level ground."""
        return self._emit("FTRIM", [])

    def calib(self, device: int = 0) -> bytes:
        """``AT*CALIB=seq,device``: calibrate a sensor (0 = magnetometer; only while flying)."""
        return self._emit("CALIB", [str(_int_in(device, 0, _INT32_MAX, "device"))])

    def config(self, key: str, value: str) -> bytes:
        """``AT*CONFIG=seq,"key","value"``, e.g. ``"general:navdata_demo","TRUE"``."""
        return self._emit("CONFIG", [_quoted(key, "config key"), _quoted(value, "config value")])

    def config_ids(self, session_id: str, user_id: str, application_id: str) -> bytes:
        """``AT*CONFIG_IDS=seq,"session","user","application"`` (multi-configuration)."""
        return self._emit(
            "CONFIG_IDS",
            [
                _quoted(session_id, "session id"),
                _quoted(user_id, "user id"),
                _quoted(application_id, "application id"),
            ],
        )

    def ctrl(self, mode: int, arg: int = 0) -> bytes:
        """``AT*CTRL=seq,mode,arg``; ``ctrl(CTRL_MODE_ACK)`` acknowledges a CONFIG."""
        mode_i = _int_in(mode, 0, _INT32_MAX, "ctrl mode")
        arg_i = _int_in(arg, _INT32_MIN, _INT32_MAX, "ctrl argument")
        return self._emit("CTRL", [str(mode_i), str(arg_i)])

    def comwdg(self) -> bytes:
        """``AT*COMWDG=seq``: reset the communication watchdog (answer state bit 30)."""
        return self._emit("COMWDG", [])


def pack_datagrams(commands: Iterable[bytes], max_bytes: int = MAX_DATAGRAM_BYTES) -> list[bytes]:
    """Pack whole commands, in order, into as few datagrams of at most ``max_bytes`` as greedy
    filling gives. A command is never split; one longer than ``max_bytes`` raises."""
    limit = _int_in(max_bytes, 1, MAX_DATAGRAM_BYTES, "max_bytes")
    datagrams: list[bytes] = []
    current = bytearray()
    for index, command in enumerate(commands):
        if not isinstance(command, bytes | bytearray):
            raise ArdroneError(f"command {index}: expected bytes, got {type(command).__name__}")
        if not command.startswith(b"AT*") or command.find(b"\r") != len(command) - 1:
            raise ArdroneError(f"command {index}: not one CR-terminated AT command: {command!r}")
        if len(command) > limit:
            raise ArdroneError(
                f"command {index} is {len(command)} bytes, more than a datagram of {limit}"
            )
        if len(current) + len(command) > limit:
            datagrams.append(bytes(current))
            current.clear()
        current += command
    if current:
        datagrams.append(bytes(current))
    return datagrams


# ---------------------------------------------------------------------------------------------
# AT command decoder (the drone's side)


@dataclass(frozen=True, slots=True)
class AtCommand:
    """Base of the decoded AT commands: ``seq`` is the command's sequence number."""

    seq: int


@dataclass(frozen=True, slots=True)
class AtRef(AtCommand):
    """``AT*REF``: the raw bit field; ``fly`` (bit 9) and ``emergency`` (bit 8) by name."""

    ref_bits: int

    @property
    def fly(self) -> bool:
        return bool(self.ref_bits & _REF_FLY_BIT)

    @property
    def emergency(self) -> bool:
        return bool(self.ref_bits & _REF_EMERGENCY_BIT)


@dataclass(frozen=True, slots=True)
class AtPcmd(AtCommand):
    """``AT*PCMD`` as sent: flag and the four values (finite, possibly out of [-1, 1])."""

    flag: int
    roll_cmd_norm: float
    pitch_cmd_norm: float
    gaz_cmd_norm: float
    yaw_cmd_norm: float

    @property
    def command(self) -> PcmdCommand:
        """What the drone does with it: flag bit 0 clear = hover, else the values clamped."""
        return _pcmd_meaning(self.flag, self)


@dataclass(frozen=True, slots=True)
class AtPcmdMag(AtCommand):
    """``AT*PCMD_MAG``: as :class:`AtPcmd` plus the magnetometer heading and its accuracy."""

    flag: int
    roll_cmd_norm: float
    pitch_cmd_norm: float
    gaz_cmd_norm: float
    yaw_cmd_norm: float
    psi_norm: float
    psi_accuracy_norm: float

    @property
    def command(self) -> PcmdCommand:
        """What the drone does with it: flag bit 0 clear = hover, else the values clamped."""
        return _pcmd_meaning(self.flag, self)


def _pcmd_meaning(flag: int, event: AtPcmd | AtPcmdMag) -> PcmdCommand:
    if not flag & _PCMD_FLAG_PROGRESSIVE:
        return PCMD_HOVER
    return PcmdCommand(
        roll_cmd_norm=_clamp_norm(event.roll_cmd_norm, "roll"),
        pitch_cmd_norm=_clamp_norm(event.pitch_cmd_norm, "pitch"),
        gaz_cmd_norm=_clamp_norm(event.gaz_cmd_norm, "gaz"),
        yaw_cmd_norm=_clamp_norm(event.yaw_cmd_norm, "yaw"),
        hover=False,
    )


@dataclass(frozen=True, slots=True)
class AtFtrim(AtCommand):
    """``AT*FTRIM``: flat trim."""


@dataclass(frozen=True, slots=True)
class AtCalib(AtCommand):
    """``AT*CALIB``: calibrate ``device`` (0 = magnetometer)."""

    device: int


@dataclass(frozen=True, slots=True)
class AtConfig(AtCommand):
    """``AT*CONFIG``: set configuration ``key`` to ``value``."""

    key: str
    value: str


@dataclass(frozen=True, slots=True)
class AtConfigIds(AtCommand):
    """``AT*CONFIG_IDS``: the session, user and application the next CONFIG applies to."""

    session_id: str
    user_id: str
    application_id: str


@dataclass(frozen=True, slots=True)
class AtCtrl(AtCommand):
    """``AT*CTRL``: control mode (5 = acknowledge a CONFIG) and its argument."""

    mode: int
    arg: int


@dataclass(frozen=True, slots=True)
class AtComwdg(AtCommand):
    """``AT*COMWDG``: reset the communication watchdog."""


@dataclass(frozen=True, slots=True)
class AtUnknown(AtCommand):
    """A well-formed command this codec does not model (e.g. ``AT*LED``, ``AT*ANIM``)."""

    name: str
    args: tuple[int | str, ...]


_AT_HEAD = re.compile(rb"AT\*([A-Z][A-Z0-9_]*)=")
_AT_TOKEN = re.compile(rb'-?[0-9]{1,10}|"[\x20\x21\x23-\x7e]*"')

# Argument kinds after the sequence number: i = integer, f = float as int32, s = string.
_SIGNATURES: dict[str, str] = {
    "REF": "i",
    "PCMD": "iffff",
    "PCMD_MAG": "iffffff",
    "FTRIM": "",
    "CALIB": "i",
    "CONFIG": "ss",
    "CONFIG_IDS": "sss",
    "CTRL": "ii",
    "COMWDG": "",
}


def _parse_args(body: bytes, base: int) -> list[int | str]:
    """Tokens of ``body`` (the text after '='); ``base`` is its offset in the datagram.

    A single trailing comma is tolerated: several clients send ``AT*FTRIM=5,``.
    """
    tokens: list[int | str] = []
    pos = 0
    while True:
        match = _AT_TOKEN.match(body, pos)
        if match is None:
            if tokens and pos == len(body):
                return tokens
            raise ArdroneError(
                f"AT argument at offset {base + pos}: expected a number or a "
                f"quoted string, got {body[pos : pos + 16]!r}"
            )
        raw = match.group()
        if raw.startswith(b'"'):
            tokens.append(raw[1:-1].decode("ascii"))
        else:
            value = int(raw)
            if not _INT32_MIN <= value <= _UINT32_MAX:
                raise ArdroneError(f"AT argument at offset {base + pos}: {value} is not 32-bit")
            tokens.append(value)
        pos = match.end()
        if pos == len(body):
            return tokens
        if body[pos : pos + 1] != b",":
            raise ArdroneError(
                f"AT argument at offset {base + pos}: expected ',' or CR, "
                f"got {body[pos : pos + 1]!r}"
            )
        pos += 1


def _build_command(name: str, seq: int, args: list[int | str], offset: int) -> AtCommand:
    signature = _SIGNATURES.get(name)
    if signature is None:
        return AtUnknown(seq=seq, name=name, args=tuple(args))
    if len(args) != len(signature):
        raise ArdroneError(
            f"AT*{name} at offset {offset}: expected {len(signature)} arguments after the "
            f"sequence number, got {len(args)}"
        )
    values: list[int | float | str] = []
    for index, (kind, arg) in enumerate(zip(signature, args, strict=True)):
        if kind == "s" and not isinstance(arg, str):
            raise ArdroneError(
                f"AT*{name} at offset {offset}: argument {index + 1} must be a "
                f"quoted string, got {arg!r}"
            )
        if kind in "if" and not isinstance(arg, int):
            raise ArdroneError(
                f"AT*{name} at offset {offset}: argument {index + 1} must be a number, got {arg!r}"
            )
        if kind == "f":
            x = at_int_to_float(arg)  # type: ignore[arg-type]
            if not math.isfinite(x):
                raise ArdroneError(
                    f"AT*{name} at offset {offset}: argument {index + 1} is "
                    f"not a finite float ({arg})"
                )
            values.append(x)
        else:
            values.append(arg)
    match name:
        case "REF":
            return AtRef(seq, *values)  # type: ignore[arg-type]
        case "PCMD":
            return AtPcmd(seq, *values)  # type: ignore[arg-type]
        case "PCMD_MAG":
            return AtPcmdMag(seq, *values)  # type: ignore[arg-type]
        case "FTRIM":
            return AtFtrim(seq)
        case "CALIB":
            return AtCalib(seq, *values)  # type: ignore[arg-type]
        case "CONFIG":
            return AtConfig(seq, *values)  # type: ignore[arg-type]
        case "CONFIG_IDS":
            return AtConfigIds(seq, *values)  # type: ignore[arg-type]
        case "CTRL":
            return AtCtrl(seq, *values)  # type: ignore[arg-type]
        case _:
            return AtComwdg(seq)


def _as_bytes(data: object, what: str) -> bytes:
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ArdroneError(f"{what}: expected bytes, got {type(data).__name__}")
    return bytes(data)


class AtDecoder:
    """The drone's side of the AT link: datagrams in, commands the drone would act on out.

    Like the drone, it keeps the newest sequence number: a command whose seq is not newer is
    dropped (and counted), except seq 1, which always resets the counter. A malformed datagram
    raises :class:`ArdroneError` as a whole, before any sequence state changes.
    """

    def __init__(self) -> None:
        self._last_seq = 0
        self._dropped = 0

    @property
    def last_seq(self) -> int:
        """The newest accepted sequence number (0 before any)."""
        return self._last_seq

    @property
    def dropped_count(self) -> int:
        """Commands dropped because their sequence number was not newer."""
        return self._dropped

    def feed(self, datagram: bytes) -> list[AtCommand]:
        """Decode one UDP datagram of CR-terminated commands; return those accepted, in order."""
        data = _as_bytes(datagram, "AT datagram")
        if not data:
            raise ArdroneError("AT datagram is empty")
        if len(data) > MAX_DATAGRAM_BYTES:
            raise ArdroneError(
                f"AT datagram of {len(data)} bytes exceeds the drone's {MAX_DATAGRAM_BYTES}"
            )
        if not data.endswith(b"\r"):
            start = data.rfind(b"\r") + 1
            raise ArdroneError(
                f"AT datagram does not end with CR: the command at offset {start} is unterminated"
            )
        parsed: list[AtCommand] = []
        offset = 0
        for line in data[:-1].split(b"\r"):
            parsed.append(self._parse_command(line, offset))
            offset += len(line) + 1
        accepted: list[AtCommand] = []
        for command in parsed:
            if command.seq == 1 or command.seq > self._last_seq:
                self._last_seq = command.seq
                accepted.append(command)
            else:
                self._dropped += 1
        return accepted

    @staticmethod
    def _parse_command(line: bytes, offset: int) -> AtCommand:
        head = _AT_HEAD.match(line)
        if head is None:
            raise ArdroneError(
                f"AT command at offset {offset}: expected 'AT*NAME=', got {line[:16]!r}"
            )
        name = head.group(1).decode("ascii")
        args = _parse_args(line[head.end() :], offset + head.end())
        seq = args[0]
        if not isinstance(seq, int) or not 0 <= seq <= _UINT32_MAX:
            raise ArdroneError(
                f"AT*{name} at offset {offset}: sequence number must be an "
                f"unsigned integer, got {seq!r}"
            )
        return _build_command(name, seq, args[1:], offset)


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
    """One navdata datagram: the header, and the demo option when present (not in bootstrap
    packets). Unknown options are skipped and not kept."""

    drone_state: int
    sequence: int
    vision_flag: int
    demo: NavdataDemo | None = None
    magic: int = NAVDATA_MAGIC

    def _bit(self, bit: DroneStateBit) -> bool:
        return bool(self.drone_state & bit)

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
    return NavdataPacket(state, sequence, vision, demo, magic)


def _decode_demo(data: bytes, offset: int) -> NavdataDemo:
    (_, _, ctrl, battery, theta, phi, psi, alt_mm, vx, vy, vz, frames) = _DEMO.unpack_from(
        data, offset
    )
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


def _f32(value: object, what: str) -> float:
    x = _finite_real(value, what)
    try:
        struct.pack("<f", x)
    except OverflowError:
        raise ArdroneError(f"{what}: {x!r} does not fit a float32") from None
    return x


def _encode_demo(demo: NavdataDemo) -> bytes:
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
    return fields + bytes(_DEMO_SIZE - _DEMO.size)  # obsolete camera fields, zeroed


def encode_navdata(packet: NavdataPacket, extra_options: Sequence[tuple[int, bytes]] = ()) -> bytes:
    """Encode a packet as the drone would: header, demo option (if any), ``extra_options``
    (tag, payload without the 4-byte option header; they exercise a reader's skipping), then
    the checksum. Without demo and extras this is a 24-byte bootstrap packet."""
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
