"""AR.Drone 2.0 codec, AT commands as the drone reads them: the events and :class:`AtDecoder`.

Datagrams in, frozen :class:`AtCommand` events out, with the drone's sequence-number rule.
The simulator plays the drone with it; the link never needs it.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass, fields

from mocapnav.codecs.ardrone.common import (
    _INT32_MIN,
    _PCMD_FLAG_PROGRESSIVE,
    _REF_EMERGENCY_BIT,
    _REF_FLY_BIT,
    _UINT32_MAX,
    MAX_DATAGRAM_BYTES,
    ArdroneError,
    _as_bytes,
    _clamp_norm,
    at_int_to_float,
)
from mocapnav.core.records import fast_new
from mocapnav.core.tilt import HOVER, TiltCommand, new_tilt_command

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
class _PcmdArgs(AtCommand):
    """What ``AT*PCMD`` and ``AT*PCMD_MAG`` share: the flag, the four values and what the
    drone makes of them."""

    flag: int
    roll_cmd_norm: float
    pitch_cmd_norm: float
    gaz_cmd_norm: float
    yaw_cmd_norm: float

    @property
    def command(self) -> TiltCommand:
        """What the drone does with it: flag bit 0 clear = hover, else the values clamped."""
        if not self.flag & _PCMD_FLAG_PROGRESSIVE:
            return HOVER
        r, p, g, y = self.roll_cmd_norm, self.pitch_cmd_norm, self.gaz_cmd_norm, self.yaw_cmd_norm
        if (type(r) is float and type(p) is float and type(g) is float and type(y) is float
                and (r - r) + (p - p) + (g - g) + (y - y) == 0.0):
            # four finite floats (what the decoder makes): _clamp_norm's arithmetic inline
            return new_tilt_command(min(1.0, max(-1.0, r + 0.0)), min(1.0, max(-1.0, p + 0.0)),
                                    min(1.0, max(-1.0, g + 0.0)), min(1.0, max(-1.0, y + 0.0)),
                                    False)
        return new_tilt_command(
            _clamp_norm(self.roll_cmd_norm, "roll"),
            _clamp_norm(self.pitch_cmd_norm, "pitch"),
            _clamp_norm(self.gaz_cmd_norm, "gaz"),
            _clamp_norm(self.yaw_cmd_norm, "yaw"),
            False,
        )


@dataclass(frozen=True, slots=True)
class AtPcmd(_PcmdArgs):
    """``AT*PCMD`` as sent: flag and the four values (finite, possibly out of [-1, 1])."""


@dataclass(frozen=True, slots=True)
class AtPcmdMag(_PcmdArgs):
    """``AT*PCMD_MAG``: as :class:`AtPcmd` plus the magnetometer heading and its accuracy."""

    psi_norm: float
    psi_accuracy_norm: float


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
# Arguments that are all integers (REF, PCMD, COMWDG: nearly every command), by _AT_TOKEN's
# integer syntax, a single trailing comma tolerated: read with one split
_AT_INTS = re.compile(rb"-?[0-9]{1,10}(?:,-?[0-9]{1,10})*,?")

# The commands this codec models, by name. A command's arguments after the sequence number
# are its class's fields after ``seq``, in order; their kinds (i = integer, f = float sent as
# its int32 bit pattern, s = quoted string) come from the fields' annotations, which are
# strings in this module (``from __future__ import annotations``).
_ARG_KINDS = {"int": "i", "float": "f", "str": "s"}
_COMMANDS: dict[str, tuple[type[AtCommand], str]] = {
    name: (cls, "".join(_ARG_KINDS[f.type] for f in fields(cls)[1:]))  # type: ignore[index]
    for name, cls in (
        ("REF", AtRef),
        ("PCMD", AtPcmd),
        ("PCMD_MAG", AtPcmdMag),
        ("FTRIM", AtFtrim),
        ("CALIB", AtCalib),
        ("CONFIG", AtConfig),
        ("CONFIG_IDS", AtConfigIds),
        ("CTRL", AtCtrl),
        ("COMWDG", AtComwdg),
    )
}


# The fast path of _parse_command, for a command whose arguments are integers and then floats
# (REF, PCMD, COMWDG, CTRL: the link's whole cycle; anything else, or anything odd, goes the
# careful way): by its name, a pattern of exactly its argument count (each _AT_TOKEN's integer
# syntax, a single trailing comma tolerated), and the float arguments' bit patterns turned into
# floats with one pack and one unpack: every value packed as a little-endian int64, whose first
# four bytes are the value's low 32 bits (value & 0xFFFFFFFF, for a negative one too), read
# back as float32 where a float stands. The command is made by fast_new (every field
# positionally, no frozen __init__'s object.__setattr__ per field): the same value as
# cls(*values).
_INT_ARG = rb"(-?[0-9]{1,10})"
_FAST: dict[bytes, tuple[Callable[..., AtCommand], re.Pattern[bytes], int,
                         struct.Struct, struct.Struct | None]] = {
    name.encode("ascii"): (
        fast_new(cls),
        re.compile(b",".join([_INT_ARG] * (len(signature) + 1)) + b",?"),
        1 + len(signature.rstrip("f")),       # the integers, the sequence number first
        struct.Struct("<%dq" % (len(signature) + 1)),
        struct.Struct("<" + "8x" * (1 + len(signature.rstrip("f")))
                      + "f4x" * (len(signature) - len(signature.rstrip("f"))))
        if "f" in signature else None)
    for name, (cls, signature) in _COMMANDS.items()
    if set(signature) <= {"i", "f"} and "f" not in signature.rstrip("f")   # floats last
}


def _parse_fast(line: bytes) -> AtCommand | None:
    """A well-formed command of integer and float arguments, or None: then the careful
    parser decides (and says what is wrong, if anything is). Checks what it does: the
    syntax, 32-bit values, the argument count, finite floats."""
    eq = line.find(b"=", 3)
    if eq < 0 or line[:3] != b"AT*":
        return None
    fast = _FAST.get(line[3:eq])
    if fast is None:
        return None
    make, pattern, n_ints, as_int64, as_f32 = fast
    m = pattern.fullmatch(line, eq + 1)
    if m is None:
        return None
    values: list[int | float] = list(map(int, m.groups()))
    if not 0 <= values[0] <= _UINT32_MAX:
        return None
    if min(values) < _INT32_MIN or max(values) > _UINT32_MAX:   # type: ignore[operator]
        return None   # a value not 32-bit
    if as_f32 is not None:
        xs = as_f32.unpack(as_int64.pack(*values))
        total = sum(xs)   # finite float32s have a finite sum (a few times 3.4e38 at most)
        if total - total != 0.0:
            return None   # an inf or a nan among them
        values[n_ints:] = xs
    return make(*values)


def _parse_args(body: bytes, base: int) -> list[int | str]:
    """Tokens of ``body`` (the text after '='); ``base`` is its offset in the datagram.

    A single trailing comma is tolerated: several clients send ``AT*FTRIM=5,``.
    """
    if _AT_INTS.fullmatch(body) is not None:
        ints: list[int | str] = [int(t) for t in body.split(b",") if t]
        if all(_INT32_MIN <= v <= _UINT32_MAX for v in ints):  # type: ignore[operator]
            return ints
    return _parse_tokens(body, base)   # strings, or a value out of range: token by token


def _parse_tokens(body: bytes, base: int) -> list[int | str]:
    """:func:`_parse_args` token by token, with the offset of what is wrong."""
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
    command = _COMMANDS.get(name)
    if command is None:
        return AtUnknown(seq=seq, name=name, args=tuple(args))
    cls, signature = command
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
    return cls(seq, *values)  # type: ignore[call-arg]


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
        data = datagram if type(datagram) is bytes else _as_bytes(datagram, "AT datagram")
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
            fast = _parse_fast(line)   # _parse_command, inline
            parsed.append(fast if fast is not None else _parse_careful(line, offset))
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
        fast = _parse_fast(line)
        return fast if fast is not None else _parse_careful(line, offset)


def _parse_careful(line: bytes, offset: int) -> AtCommand:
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
