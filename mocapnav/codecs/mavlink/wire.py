"""Argument checks of the encoders and :class:`MavlinkEndpoint`, the base of both sides:
it parses the peer's bytes into events and packs frames with our ids.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.codecs.mavlink.constants import MavlinkCodecError, MavResult, Quat, Vec3
from mocapnav.codecs.mavlink.dialect import BadExtraFrame, decode_extra
from mocapnav.codecs.mavlink.events import _DECODERS, MavlinkEvent, MavlinkStats

# --- argument checks (local misuse -> MavlinkCodecError) --------------------------------------


def _floats(values: object, n: int, name: str, *, finite: bool = True) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)  # type: ignore[attr-defined]
    except (TypeError, ValueError) as exc:
        raise MavlinkCodecError(f"{name}: expected {n} numbers, got {values!r}") from exc
    if len(out) != n:
        raise MavlinkCodecError(f"{name}: expected {n} numbers, got {len(out)}")
    if finite and not all(math.isfinite(v) for v in out):
        raise MavlinkCodecError(f"{name}: expected finite numbers, got {out}")
    return out


def _vec3(values: object, name: str) -> Vec3:
    x, y, z = _floats(values, 3, name)
    return (x, y, z)


def _unit_quat_xyzw(values: object, name: str) -> Quat:
    x, y, z, w = _floats(values, 4, name)
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm < 1e-6:
        raise MavlinkCodecError(f"{name}: quaternion of norm {norm:g} has no attitude")
    return (x / norm, y / norm, z / norm, w / norm)


def _int_in(value: object, name: str, lo: int, hi: int, scale: float = 1.0) -> int:
    """``round(value * scale)`` if it lies in lo..hi, else MavlinkCodecError."""
    try:
        scaled = float(value) * scale  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise MavlinkCodecError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(scaled) or not lo <= round(scaled) <= hi:
        raise MavlinkCodecError(f"{name}: {value!r} is outside the wire range")
    return round(scaled)


def _covariance(values: Sequence[float] | None) -> list[float]:
    if values is None:
        return [math.nan] + [0.0] * 20
    return list(_floats(values, 21, "covariance", finite=False))


def _check_id(name: str, value: int, lo: int) -> int:
    if not isinstance(value, int) or not lo <= value <= 255:
        raise MavlinkCodecError(f"{name}: expected an integer {lo}..255, got {value!r}")
    return value


# --- endpoints --------------------------------------------------------------------------------


class _ByteSink:
    """The file pymavlink writes to: collects one packed frame for the encoder to return."""

    __slots__ = ("_chunks",)

    def __init__(self) -> None:
        self._chunks: list[bytes] = []

    def write(self, data: bytes | bytearray) -> None:
        self._chunks.append(bytes(data))

    def take(self) -> bytes:
        out = b"".join(self._chunks)
        self._chunks.clear()
        return out


def _new_parser() -> mavcommon.MAVLink:
    rx = mavcommon.MAVLink(None)
    rx.robust_parsing = True  # bad data comes back as MAVLink_bad_data instead of MAVError
    return rx


class MavlinkEndpoint:
    """One side of a MAVLink 2 link: packs our frames, parses the peer's.

    Encoders return the bytes of one frame with this endpoint's ids and next sequence number.
    :meth:`feed` returns, in order, a frozen event for every message this module converts and
    the pymavlink message object for any other valid common-dialect message.
    """

    def __init__(self, system_id: int, component_id: int) -> None:
        self.system_id = _check_id("system_id", system_id, 1)
        self.component_id = _check_id("component_id", component_id, 1)
        self._sink = _ByteSink()
        self._tx = mavcommon.MAVLink(self._sink, srcSystem=system_id, srcComponent=component_id)
        self._rx = _new_parser()
        self._bytes_received = 0
        self._frames_decoded = 0
        self._frames_bad = 0
        self._frames_unknown = 0
        self._bytes_unknown = 0          # the part of bytes_dropped that was unknown frames
        self._bytes_dropped = 0
        self._parser_resets = 0

    @property
    def stats(self) -> MavlinkStats:
        """Receive counters so far."""
        return MavlinkStats(
            self._bytes_received,
            self._frames_decoded,
            self._frames_bad,
            self._frames_unknown,
            self._bytes_dropped,
            self._parser_resets,
        )

    @property
    def buffered_bytes(self) -> int:
        """Bytes of an incomplete frame held for the next :meth:`feed` (< MAX_FRAME_BYTES)."""
        return self._rx.buf_len()

    def feed(
        self, data: bytes | bytearray | memoryview
    ) -> list[MavlinkEvent | mavcommon.MAVLink_message]:
        """Parse received bytes (any split of the stream); never raises on their content."""
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise MavlinkCodecError(f"feed: expected bytes, got {type(data).__name__}")
        chunk = bytes(data)
        self._bytes_received += len(chunk)
        out: list[MavlinkEvent | mavcommon.MAVLink_message] = []
        pos = 0
        while pos < len(chunk):
            # Handing pymavlink only what it asks for keeps its buffer to one frame; given
            # more, it keeps every consumed byte until its buffer happens to run empty.
            step = self._rx.bytes_needed()
            for msg in self._parse(chunk[pos : pos + step]):
                self._take(msg, out)
            pos += step
        return out

    def _parse(self, piece: bytes) -> list[mavcommon.MAVLink_message]:
        found: list[mavcommon.MAVLink_message] = []
        try:
            msg = self._rx.parse_char(piece)
            while msg is not None:
                found.append(msg)
                msg = self._rx.parse_char(b"")
        except Exception:  # noqa: BLE001 - third-party parser on untrusted bytes: never crash
            self._bytes_dropped += self._rx.buf_len()
            self._parser_resets += 1
            self._rx = _new_parser()
        return found

    def _take(
        self, msg: mavcommon.MAVLink_message, out: list[MavlinkEvent | mavcommon.MAVLink_message]
    ) -> None:
        if isinstance(msg, mavcommon.MAVLink_bad_data):
            self._bytes_dropped += len(msg.data)
            if msg.data and msg.data[0] in (
                mavcommon.PROTOCOL_MARKER_V1,
                mavcommon.PROTOCOL_MARKER_V2,
            ):
                self._frames_bad += 1
            return
        if isinstance(msg, mavcommon.MAVLink_unknown):
            try:
                extra = decode_extra(bytes(msg.data))
            except BadExtraFrame:
                self._bytes_dropped += len(msg.data)
                self._frames_bad += 1
                return
            if extra is None:
                # Another dialect's message (or junk): its CRC cannot be checked without its
                # XML. Counted apart from bad frames: a valid message of an id we do not know.
                self._bytes_dropped += len(msg.data)
                self._bytes_unknown += len(msg.data)
                self._frames_unknown += 1
                return
            msg = extra
        self._frames_decoded += 1
        decode = _DECODERS.get(msg.get_type())
        if decode is None:
            out.append(msg)
        else:
            out.append(decode(msg, msg.get_srcSystem(), msg.get_srcComponent()))

    def _emit(self, msg: mavcommon.MAVLink_message) -> bytes:
        try:
            self._tx.send(msg)
        except (mavcommon.MAVError, struct.error, OverflowError, TypeError, ValueError) as exc:
            self._sink.take()
            raise MavlinkCodecError(f"cannot encode {msg.get_type()}: {exc}") from exc
        return self._sink.take()

    def encode_command_ack(
        self,
        command: int,
        result: MavResult | int,
        *,
        target_system: int = 0,
        target_component: int = 0,
        progress: int = 0,
    ) -> bytes:
        """COMMAND_ACK for ``command`` (either side may answer a command)."""
        return self._emit(
            self._tx.command_ack_encode(
                _int_in(command, "command", 0, 65535),
                _int_in(result, "result", 0, 255),
                _int_in(progress, "progress", 0, 255),
                0,
                _int_in(target_system, "target_system", 0, 255),
                _int_in(target_component, "target_component", 0, 255),
            )
        )


def _feed_counting_junk(ep: MavlinkEndpoint, data: bytes) -> tuple[list, bool, int]:
    """``ep.feed(data)``, whether it dropped bytes or refused a frame doing so (a frame of a
    message id the codec does not know is not junk), and how many such frames it skipped."""
    before, unknown_before = ep.stats, ep._bytes_unknown
    events = ep.feed(data)
    after = ep.stats
    unknown = after.frames_unknown - before.frames_unknown
    junk = (after.frames_bad > before.frames_bad or after.parser_resets > before.parser_resets
            or after.bytes_dropped - before.bytes_dropped
            > ep._bytes_unknown - unknown_before)
    return events, junk, unknown


class DatagramParser:
    """MAVLink over UDP, one datagram at a time (the link and the simulated vehicle use it).

    A frame never spans datagrams, so whatever a datagram leaves unfinished is junk: it is
    dropped with the parser's state instead of swallowing the start of the next datagram."""

    def __init__(self) -> None:
        self._ep = MavlinkEndpoint(1, 1)   # ids only matter for sending; this one never sends
        self.unknown = 0
        """Valid-looking frames of a message id the codec does not know, skipped so far."""

    def feed(self, data: bytes) -> tuple[list[MavlinkEvent | object], bool]:
        """The messages of one datagram, and whether any of its bytes were not a valid frame
        (a frame of an unknown message id is counted in :attr:`unknown` instead)."""
        events, junk, unknown = _feed_counting_junk(self._ep, data)
        self.unknown += unknown
        if self._ep.buffered_bytes > 0:
            self._ep = MavlinkEndpoint(1, 1)
            junk = True
        return events, junk


class StreamParser:
    """MAVLink over a byte stream (TCP, a serial port): frames may span reads, so the parser's
    state is kept from one chunk to the next; junk between frames is skipped and counted."""

    def __init__(self) -> None:
        self._ep = MavlinkEndpoint(1, 1)
        self.unknown = 0
        """Frames of a message id the codec does not know, skipped so far."""

    def feed(self, data: bytes) -> tuple[list[MavlinkEvent | object], bool]:
        """The messages completed by ``data``, and whether any bytes were not a valid frame
        (a frame of an unknown message id is counted in :attr:`unknown` instead)."""
        events, junk, unknown = _feed_counting_junk(self._ep, data)
        self.unknown += unknown
        return events, junk
