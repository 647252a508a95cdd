"""AR.Drone 2.0 codec, AT commands to the drone: :class:`AtEncoder` and :func:`pack_datagrams`.

Commands in, bytes out: ``AT*NAME=<seq>[,arg...]`` ended by CR, with one increasing sequence
number for the whole link, packed whole into datagrams of at most 1024 bytes.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Iterable, Sequence

from mocapnav.codecs.ardrone.common import (
    _INT32_MAX,
    _INT32_MIN,
    _PCMD_FLAG_ABSOLUTE,
    _PCMD_FLAG_PROGRESSIVE,
    _REF_EMERGENCY_BIT,
    _REF_FLY_BIT,
    _SEQ_MAX,
    MAX_DATAGRAM_BYTES,
    REF_BASE,
    ArdroneError,
    _int_in,
    _norm,
    float_to_at_int,
)
from mocapnav.core.tilt import TiltCommand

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


_PCMD_VALUES = ("roll_cmd_norm", "pitch_cmd_norm", "gaz_cmd_norm", "yaw_cmd_norm")
_F32X4 = struct.Struct("<4f")   # a PCMD's four values as float32 ...
_I32X4 = struct.Struct("<4i")   # ... and their bit patterns as int32 (float_to_at_int's)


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

    def pcmd(self, cmd: TiltCommand) -> bytes:
        """``AT*PCMD=seq,flag,roll,pitch,gaz,yaw``; zeros and flag 0 when ``cmd.hover``."""
        if type(cmd) is TiltCommand and type(cmd.hover) is bool:
            # the usual command: four plain floats in [-1, 1] (NaN fails the comparisons):
            # the same text as _pcmd_args and _emit make, the four float32 patterns at once
            r, p, g, y = cmd.roll_cmd_norm, cmd.pitch_cmd_norm, cmd.gaz_cmd_norm, cmd.yaw_cmd_norm
            seq = self._next_seq
            if (type(r) is float and type(p) is float and type(g) is float
                    and type(y) is float and -1.0 <= r <= 1.0 and -1.0 <= p <= 1.0
                    and -1.0 <= g <= 1.0 and -1.0 <= y <= 1.0 and seq <= _SEQ_MAX):
                self._next_seq = seq + 1
                if cmd.hover:
                    return b"AT*PCMD=%d,0,0,0,0,0\r" % seq
                # + 0.0: -0.0 is sent as 0 (float_to_at_int's _finite_real)
                return b"AT*PCMD=%d,1,%d,%d,%d,%d\r" % (seq, *_I32X4.unpack(_F32X4.pack(
                    r + 0.0, p + 0.0, g + 0.0, y + 0.0)))
        return self._emit("PCMD", self._pcmd_args(cmd, absolute=False))

    def pcmd_mag(
        self,
        cmd: TiltCommand,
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
    def _pcmd_args(cmd: TiltCommand, *, absolute: bool) -> list[str]:
        if not isinstance(cmd, TiltCommand):
            raise ArdroneError(f"expected a TiltCommand, got {type(cmd).__name__}")
        if not isinstance(cmd.hover, bool):
            raise ArdroneError(f"hover: expected a bool, got {type(cmd.hover).__name__}")
        values = [_norm(getattr(cmd, name), name) for name in _PCMD_VALUES]
        if cmd.hover:
            return ["0", "0", "0", "0", "0"]
        flag = _PCMD_FLAG_PROGRESSIVE | (_PCMD_FLAG_ABSOLUTE if absolute else 0)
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


def pack_own(commands: list[bytes]) -> list[bytes]:
    """``pack_datagrams(commands)`` for an :class:`AtEncoder`'s own commands (whole,
    CR-terminated, each within a datagram): their concatenation when it fits one datagram
    (what greedy packing gives), without the checks of a caller's bytes."""
    if commands and sum(map(len, commands)) <= MAX_DATAGRAM_BYTES:
        return [b"".join(commands)]
    return pack_datagrams(commands)
