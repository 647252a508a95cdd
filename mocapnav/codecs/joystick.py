"""Linux joystick interface codec (``/dev/input/jsN``): ``struct js_event`` records.

Sans-I/O: :class:`JoystickDecoder` is fed whatever bytes a read returned and gives back the
complete records as :class:`JsEvent`; a record split across reads is buffered. The layout is
``linux/joystick.h``::

    struct js_event {
        __u32 time;     /* event timestamp in milliseconds */
        __s16 value;    /* value */
        __u8 type;      /* event type */
        __u8 number;    /* axis/button number */
    };

The kernel writes it in the host's byte order; every machine this daemon runs on is
little-endian, so the codec reads and writes ``<IhBB`` explicitly (a fixture recorded on one
machine decodes the same on another). Button values are 0 (released) or 1 (pressed); axis
values span -32767..32767. Right after the device is opened the kernel sends the current
state of every button and axis with :data:`JS_EVENT_INIT` or-ed into ``type``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Literal

from mocapnav.errors import CodecError

JS_EVENT_BUTTON = 0x01
JS_EVENT_AXIS = 0x02
JS_EVENT_INIT = 0x80
JS_EVENT_SIZE = 8
"""Bytes per record."""

_RECORD = struct.Struct("<IhBB")
_UINT32_MAX = 2**32 - 1
_INT16_MIN = -(2**15)
_INT16_MAX = 2**15 - 1

JsKind = Literal["button", "axis"]
_KIND_OF_TYPE: dict[int, JsKind] = {JS_EVENT_BUTTON: "button", JS_EVENT_AXIS: "axis"}
_TYPE_OF_KIND: dict[str, int] = {"button": JS_EVENT_BUTTON, "axis": JS_EVENT_AXIS}


class JoystickError(CodecError):
    """A js_event record has an unknown type (remote misbehaviour), or an event could not be
    encoded (local misuse). ``events`` holds the records decoded before the bad one."""

    def __init__(self, message: str, events: tuple[JsEvent, ...] = ()) -> None:
        super().__init__(message)
        self.events = events


@dataclass(frozen=True, slots=True)
class JsEvent:
    """One decoded record.

    ``time_ms``: the kernel's timestamp (ms, wraps at 2**32); ``value``: int16 as sent (axis
    position or 0/1 for a button); ``number``: the kernel's 0-based button or axis index;
    ``init``: part of the state burst sent on open, not a change made by the pilot.
    """

    time_ms: int
    value: int
    kind: JsKind
    number: int
    init: bool = False


def decode_js_event(record: bytes) -> JsEvent:
    """Decode exactly one 8-byte record; :class:`JoystickError` for a wrong size or type."""
    if len(record) != JS_EVENT_SIZE:
        raise JoystickError(f"js_event: expected {JS_EVENT_SIZE} bytes, got {len(record)}")
    time_ms, value, type_, number = _RECORD.unpack(record)
    kind = _KIND_OF_TYPE.get(type_ & ~JS_EVENT_INIT)
    if kind is None:
        raise JoystickError(f"js_event: unknown type 0x{type_:02x} (number {number}); "
                            f"expected 0x01 button or 0x02 axis, optionally | 0x80 init")
    return JsEvent(time_ms, value, kind, number, bool(type_ & JS_EVENT_INIT))


def encode_js_event(time_ms: int, value: int, kind: JsKind, number: int,
                    init: bool = False) -> bytes:
    """The 8-byte record the kernel would send (for tests, fixtures and fake devices)."""
    type_ = _TYPE_OF_KIND.get(kind) if isinstance(kind, str) else None
    if type_ is None:
        raise JoystickError(f"js_event kind: expected 'button' or 'axis', got {kind!r}")
    for what, v, lo, hi in (("time_ms", time_ms, 0, _UINT32_MAX),
                            ("value", value, _INT16_MIN, _INT16_MAX),
                            ("number", number, 0, 255)):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise JoystickError(f"js_event {what}: expected an integer in {lo}..{hi}, "
                                f"got {v!r}")
    return _RECORD.pack(time_ms, value, type_ | (JS_EVENT_INIT if init else 0), number)


def encode_event(event: JsEvent) -> bytes:
    """:func:`encode_js_event` of an event: ``encode_event(decode_js_event(b)) == b``."""
    return encode_js_event(event.time_ms, event.value, event.kind, event.number, event.init)


class JoystickDecoder:
    """Bytes from reads of a joystick device in, :class:`JsEvent` values out.

    A partial record is kept until the rest arrives, so at most 7 bytes are ever buffered. A
    record of unknown type raises :class:`JoystickError` once it is consumed: the error's
    ``events`` are the good records before it in this call, and the bytes after it stay
    buffered (``feed(b"")`` goes on with them). Records are fixed-size, so a bad one never
    loses the framing.
    """

    __slots__ = ("_buffer",)

    def __init__(self) -> None:
        self._buffer = bytearray()

    @property
    def pending(self) -> int:
        """Bytes of an incomplete record waiting for the rest."""
        return len(self._buffer)

    def feed(self, data: bytes) -> list[JsEvent]:
        self._buffer += data
        n = len(self._buffer) // JS_EVENT_SIZE * JS_EVENT_SIZE
        events: list[JsEvent] = []
        for i in range(0, n, JS_EVENT_SIZE):
            record = bytes(self._buffer[i:i + JS_EVENT_SIZE])
            try:
                events.append(decode_js_event(record))
            except JoystickError as e:
                del self._buffer[:i + JS_EVENT_SIZE]
                raise JoystickError(str(e), tuple(events)) from None
        del self._buffer[:n]
        return events
