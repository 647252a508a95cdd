"""Linux joystick codec: byte-exact records, split and concatenated feeding, init events, the
error for an unknown type, and fuzzed input that may only raise JoystickError."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from mocapnav.codecs.joystick import (
    JS_EVENT_AXIS,
    JS_EVENT_BUTTON,
    JS_EVENT_INIT,
    JS_EVENT_SIZE,
    JoystickDecoder,
    JoystickError,
    JsEvent,
    decode_js_event,
    encode_event,
    encode_js_event,
)
from mocapnav.errors import CodecError

# Written by hand from linux/joystick.h, not by the encoder: time 0x01020304 ms, value -2,
# type axis, number 1; then button 5 pressed at time 1000 ms with the init bit.
AXIS_RECORD = bytes([0x04, 0x03, 0x02, 0x01, 0xFE, 0xFF, 0x02, 0x01])
INIT_BUTTON_RECORD = bytes([0xE8, 0x03, 0x00, 0x00, 0x01, 0x00, 0x81, 0x05])

EVENTS = [
    JsEvent(0, 0, "button", 0, init=True),
    JsEvent(0, -32767, "axis", 1, init=True),
    JsEvent(17, 1, "button", 5),
    JsEvent(42, 1, "button", 8),
    JsEvent(43, 0, "button", 8),
    JsEvent(2**32 - 1, 32767, "axis", 2),
    JsEvent(50, -32768, "axis", 255),
]
STREAM = b"".join(encode_event(e) for e in EVENTS)


def test_constants_are_the_kernel_header_values() -> None:
    assert (JS_EVENT_BUTTON, JS_EVENT_AXIS, JS_EVENT_INIT, JS_EVENT_SIZE) == (1, 2, 0x80, 8)
    assert struct.calcsize("=IhBB") == JS_EVENT_SIZE


def test_hand_written_records_decode() -> None:
    assert decode_js_event(AXIS_RECORD) == JsEvent(0x01020304, -2, "axis", 1, init=False)
    assert decode_js_event(INIT_BUTTON_RECORD) == JsEvent(1000, 1, "button", 5, init=True)


@pytest.mark.parametrize("record", [AXIS_RECORD, INIT_BUTTON_RECORD])
def test_encode_of_decode_is_byte_exact(record: bytes) -> None:
    assert encode_event(decode_js_event(record)) == record


@pytest.mark.parametrize("event", EVENTS)
def test_round_trip(event: JsEvent) -> None:
    data = encode_event(event)
    assert len(data) == JS_EVENT_SIZE
    assert JoystickDecoder().feed(data) == [event]


def test_the_stream_whole() -> None:
    assert JoystickDecoder().feed(STREAM) == EVENTS


def test_the_stream_byte_by_byte() -> None:
    dec = JoystickDecoder()
    out: list[JsEvent] = []
    for i in range(len(STREAM)):
        got = dec.feed(STREAM[i:i + 1])
        # an event comes out exactly when its last byte arrives
        assert len(got) == (1 if (i + 1) % JS_EVENT_SIZE == 0 else 0)
        out += got
        assert dec.pending == (i + 1) % JS_EVENT_SIZE
    assert out == EVENTS


@pytest.mark.parametrize("cut", [1, 3, 7, 9, 12, 20])
def test_the_stream_in_two_uneven_reads(cut: int) -> None:
    dec = JoystickDecoder()
    assert dec.feed(STREAM[:cut]) + dec.feed(STREAM[cut:]) == EVENTS
    assert dec.pending == 0


def test_concatenated_twice_and_trailing_partial_record() -> None:
    dec = JoystickDecoder()
    assert dec.feed(STREAM + STREAM + AXIS_RECORD[:5]) == EVENTS + EVENTS
    assert dec.pending == 5
    assert dec.feed(AXIS_RECORD[5:]) == [decode_js_event(AXIS_RECORD)]


def test_init_bit_is_kept_apart_from_the_type() -> None:
    axis_init = encode_js_event(0, 100, "axis", 3, init=True)
    assert axis_init[6] == JS_EVENT_AXIS | JS_EVENT_INIT
    (ev,) = JoystickDecoder().feed(axis_init)
    assert ev.kind == "axis" and ev.init and ev.value == 100 and ev.number == 3


@pytest.mark.parametrize("type_", [0x00, 0x03, 0x04, 0x80, 0x83, 0xFF, 0x7F])
def test_unknown_type_raises_the_codec_error(type_: int) -> None:
    bad = struct.pack("<IhBB", 1, 2, type_, 3)
    with pytest.raises(JoystickError, match=f"0x{type_:02x}") as info:
        decode_js_event(bad)
    assert isinstance(info.value, CodecError) and isinstance(info.value, ValueError)


def test_a_bad_record_keeps_the_good_ones_and_the_framing() -> None:
    good = encode_event(EVENTS[2])
    bad = struct.pack("<IhBB", 1, 2, 0x04, 3)
    dec = JoystickDecoder()
    with pytest.raises(JoystickError) as info:
        dec.feed(good + bad + good + good[:3])
    assert list(info.value.events) == [EVENTS[2]]
    # the bytes after the bad record are still there, whole records first
    assert dec.feed(b"") == [EVENTS[2]]
    assert dec.feed(good[3:]) == [EVENTS[2]]


def test_wrong_record_size_is_an_error() -> None:
    for n in (0, 7, 9):
        with pytest.raises(JoystickError):
            decode_js_event(bytes(n))


@pytest.mark.parametrize("args", [
    (-1, 0, "axis", 0), (2**32, 0, "axis", 0), (0, 32768, "axis", 0), (0, -32769, "axis", 0),
    (0, 0, "axis", 256), (0, 0, "axis", -1), (0, 0, "hat", 0), (0, 0, 1, 0),
    (0.5, 0, "axis", 0), (0, True, "button", 0), (0, 0, "button", 1.0),
])
def test_encoder_refuses_bad_arguments(args: tuple) -> None:
    with pytest.raises(JoystickError):
        encode_js_event(*args)


def test_fuzzed_bytes_only_raise_the_codec_error() -> None:
    rng = np.random.default_rng(20240611)
    decoded = 0
    for _ in range(300):
        dec = JoystickDecoder()
        data = rng.integers(0, 256, int(rng.integers(0, 200)), dtype=np.uint8).tobytes()
        i = 0
        while i < len(data):
            n = int(rng.integers(1, 20))
            chunk = data[i:i + n]
            i += n
            while True:
                try:
                    decoded += len(dec.feed(chunk))
                except JoystickError as e:
                    decoded += len(e.events)
                    chunk = b""
                    continue
                break
        assert dec.pending == len(data) % JS_EVENT_SIZE
    assert decoded > 0


def test_fuzzed_type_byte_of_valid_records() -> None:
    """Every type byte: exactly 0x01, 0x02, 0x81, 0x82 decode; the rest raise."""
    ok = set()
    for type_ in range(256):
        try:
            decode_js_event(struct.pack("<IhBB", 0, 0, type_, 0))
        except JoystickError:
            continue
        ok.add(type_)
    assert ok == {0x01, 0x02, 0x81, 0x82}
