"""Pilot input mapping (pure): the Extreme 3D Pro defaults, combos, dead zone, expo, limits,
sign conventions, and the keyboard's requests and decay."""

from __future__ import annotations

import dataclasses
import itertools
import math

import pytest

from mocapnav.codecs.joystick import JsEvent
from mocapnav.core.checked import RangeError
from mocapnav.core.pilot import (
    KEYS,
    JoystickMapping,
    JoystickState,
    KeyboardMapping,
    KeyboardTwist,
    OperatorRequest,
    help_lines,
    key_requests,
    normalise_axis,
    shape_axis,
    split_keys,
)
from mocapnav.core.types import ZERO_COMMAND

R = OperatorRequest
FULL = 32767


def press(button: int, init: bool = False) -> JsEvent:
    """Button as printed on the stick (1-based)."""
    return JsEvent(0, 1, "button", button - 1, init)


def release(button: int) -> JsEvent:
    return JsEvent(0, 0, "button", button - 1)


def axis(number: int, value: int, init: bool = False) -> JsEvent:
    return JsEvent(0, value, "axis", number, init)


def run(state: JoystickState, *events: JsEvent) -> list[OperatorRequest]:
    return [r for e in events for r in state.update(e)]


# ---------------------------------------------------------------------------------------------
# Buttons


def test_defaults_are_the_extreme_3d_pro() -> None:
    m = JoystickMapping()
    assert (m.manual_button, m.autonomous_button, m.emergency_button) == (1, 3, 2)
    assert (m.takeoff_combo, m.land_combo) == ((6, 9), (6, 12))
    assert (m.roll_axis, m.pitch_axis, m.yaw_axis, m.climb_axis) == (0, 1, 2, 3)
    assert (m.dead_zone, m.expo) == (0.1, 0.3)
    assert (m.v_xy_max_mps, m.v_z_max_mps, m.yaw_rate_max_radps) == (0.5, 0.4, 1.0)
    assert not m.climb_from_hat


@pytest.mark.parametrize("events, expected", [
    ([press(1)], [R.MANUAL]),                          # trigger
    ([press(3)], [R.AUTONOMOUS]),
    ([press(2)], [R.EMERGENCY]),                       # thumb
    ([press(6), press(9)], [R.TAKEOFF]),
    ([press(6), press(12)], [R.LAND]),
    ([press(9)], []),                                  # second button alone: nothing
    ([press(12)], []),
    ([press(6)], []),                                  # first button alone: nothing
    ([press(9), press(6)], []),                        # wrong order
    ([press(6), release(6), press(9)], []),            # first released before
    ([press(6), press(9), release(9), press(9)], [R.TAKEOFF, R.TAKEOFF]),
    ([press(1), release(1), press(1)], [R.MANUAL, R.MANUAL]),
    ([press(1), press(1)], [R.MANUAL]),                # a repeated "pressed" is no new press
    ([release(1)], []),
    ([press(4), press(5), press(7), press(8), press(10), press(11)], []),
    ([press(6), press(2)], [R.EMERGENCY]),             # emergency works with 6 held
    ([press(6), press(9), press(2)], [R.TAKEOFF, R.EMERGENCY]),
])
def test_default_buttons(events: list[JsEvent], expected: list[OperatorRequest]) -> None:
    assert run(JoystickState(), *events) == expected


def test_init_events_set_state_but_make_no_request() -> None:
    s = JoystickState()
    assert run(s, press(2, init=True), press(1, init=True), press(6, init=True)) == []
    assert s.pressed == {1, 2, 6}
    # 6 held since the open still counts as held for a combo
    assert run(s, press(9)) == [R.TAKEOFF]


def test_pressed_buttons_are_printed_numbers() -> None:
    s = JoystickState()
    run(s, JsEvent(0, 1, "button", 0), JsEvent(0, 1, "button", 11))
    assert s.pressed == {1, 12}
    run(s, JsEvent(0, 0, "button", 0))
    assert s.pressed == {12}


def test_other_mapping() -> None:
    m = JoystickMapping(manual_button=5, autonomous_button=4, emergency_button=1,
                        takeoff_combo=(2, 3), land_combo=(3, 2))
    s = JoystickState(m)
    assert run(s, press(5), press(4), press(1)) == [R.MANUAL, R.AUTONOMOUS, R.EMERGENCY]
    assert run(s, press(2), press(3)) == [R.TAKEOFF]
    assert run(JoystickState(m), press(3), press(2)) == [R.LAND]


@pytest.mark.parametrize("changes", [
    {"manual_button": 2},                     # same as emergency
    {"manual_button": 9},                     # part of a combo: one press, two meanings
    {"emergency_button": 6},
    {"takeoff_combo": (6, 6)},
    {"land_combo": (6, 9)},                   # same as takeoff
    {"manual_button": 0},                     # printed numbers start at 1
    {"manual_button": 257},
    {"roll_axis": 1},                         # same as pitch
    {"climb_from_hat": True, "hat_climb_axis": 3},
    {"roll_axis": -1},
    {"dead_zone": 1.0},
    {"dead_zone": -0.1},
    {"expo": 1.5},
    {"v_xy_max_mps": -0.5},
    {"v_xy_max_mps": math.inf},
    {"yaw_rate_max_radps": math.nan},
    {"takeoff_combo": (0, 9)},
])
def test_mapping_refuses_bad_values(changes: dict) -> None:
    with pytest.raises(RangeError):
        JoystickMapping(**changes)


def test_mapping_is_frozen_and_refuses_unknown_fields() -> None:
    m = JoystickMapping()
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.expo = 0.5  # type: ignore[misc]
    with pytest.raises(TypeError):
        JoystickMapping(trigger=1)  # type: ignore[call-arg]


def test_joystick_help_lines_name_every_control() -> None:
    text = "\n".join(JoystickMapping().help_lines())
    for part in ("button 1", "button 3", "6+9", "6+12", "button 2", "EMERGENCY", "throttle"):
        assert part in text


# ---------------------------------------------------------------------------------------------
# Axes: shaping, limits, signs


def test_normalise_axis() -> None:
    assert normalise_axis(0) == 0.0
    assert normalise_axis(FULL) == 1.0
    assert normalise_axis(-FULL) == -1.0
    assert normalise_axis(-32768) == -1.0
    assert normalise_axis(16384) == pytest.approx(0.5, abs=1e-4)


@pytest.mark.parametrize("x", [0.0, 0.05, -0.05, 0.1, -0.1])
def test_dead_zone_gives_zero(x: float) -> None:
    assert shape_axis(x, 0.1, 0.3) == 0.0


def test_shape_is_continuous_odd_monotonic_and_reaches_one() -> None:
    assert shape_axis(1.0, 0.1, 0.3) == pytest.approx(1.0)
    assert shape_axis(-1.0, 0.1, 0.3) == pytest.approx(-1.0)
    assert shape_axis(0.1 + 1e-9, 0.1, 0.3) == pytest.approx(0.0, abs=1e-8)
    xs = [i / 100 for i in range(101)]
    ys = [shape_axis(x, 0.1, 0.3) for x in xs]
    assert all(b >= a for a, b in itertools.pairwise(ys))
    assert all(shape_axis(-x, 0.1, 0.3) == -shape_axis(x, 0.1, 0.3) for x in xs)


def test_expo_formula() -> None:
    # x = 0.55 -> s = (0.55 - 0.1) / 0.9 = 0.5 -> out = 0.7 * 0.5 + 0.3 * 0.125
    assert shape_axis(0.55, 0.1, 0.3) == pytest.approx(0.7 * 0.5 + 0.3 * 0.125)
    assert shape_axis(0.5, 0.0, 0.0) == pytest.approx(0.5)       # linear without expo
    assert shape_axis(0.5, 0.0, 1.0) == pytest.approx(0.125)     # pure cubic
    assert shape_axis(0.5, 0.0, 0.3) < 0.5                       # softer near the centre


def test_centred_stick_commands_nothing() -> None:
    s = JoystickState()
    assert s.twist_b() == ZERO_COMMAND
    run(s, axis(0, 2000), axis(1, -3000), axis(2, 1000), axis(3, -3200))  # inside 10 %
    assert s.twist_b() == ZERO_COMMAND


@pytest.mark.parametrize("event, v_b, yaw", [
    (axis(1, -FULL), (0.5, 0.0, 0.0), 0.0),     # stick forward -> +x body
    (axis(1, FULL), (-0.5, 0.0, 0.0), 0.0),     # stick back -> -x
    (axis(0, -FULL), (0.0, 0.5, 0.0), 0.0),     # stick left -> +y (left)
    (axis(0, FULL), (0.0, -0.5, 0.0), 0.0),     # stick right -> -y
    (axis(2, -FULL), (0.0, 0.0, 0.0), 1.0),     # twist left -> + yaw rate (CCW)
    (axis(2, FULL), (0.0, 0.0, 0.0), -1.0),     # twist right -> - yaw rate
    (axis(3, -FULL), (0.0, 0.0, 0.4), 0.0),     # throttle forward ("+") -> climb
    (axis(3, FULL), (0.0, 0.0, -0.4), 0.0),
])
def test_sign_conventions_and_limits(event: JsEvent, v_b: tuple, yaw: float) -> None:
    s = JoystickState()
    s.update(event)
    cmd = s.twist_b()
    assert cmd.v_b_mps == pytest.approx(v_b)
    assert cmd.yaw_rate_radps == pytest.approx(yaw)


def test_invert_flags_flip_one_axis_each() -> None:
    m = JoystickMapping(invert_roll=True, invert_pitch=True, invert_yaw=True, invert_climb=True)
    s = JoystickState(m)
    run(s, axis(1, -FULL))
    assert s.twist_b().v_b_mps == pytest.approx((-0.5, 0.0, 0.0))
    run(s, axis(1, 0), axis(0, -FULL))
    assert s.twist_b().v_b_mps == pytest.approx((0.0, -0.5, 0.0))
    run(s, axis(0, 0), axis(2, -FULL), axis(3, -FULL))
    assert s.twist_b().yaw_rate_radps == pytest.approx(-1.0)
    assert s.twist_b().v_b_mps[2] == pytest.approx(-0.4)


def test_diagonal_stick_is_limited_to_the_horizontal_speed() -> None:
    s = JoystickState()
    run(s, axis(0, -FULL), axis(1, -FULL))
    vx, vy, _ = s.twist_b().v_b_mps
    assert math.hypot(vx, vy) == pytest.approx(0.5)
    assert vx == pytest.approx(vy) and vx > 0


def test_half_stick_applies_dead_zone_and_expo() -> None:
    s = JoystickState()
    s.update(axis(1, round(-0.55 * FULL)))
    assert s.twist_b().v_b_mps[0] == pytest.approx(0.5 * (0.7 * 0.5 + 0.3 * 0.125), rel=1e-3)


def test_limits_follow_the_mapping() -> None:
    m = JoystickMapping(v_xy_max_mps=1.5, v_z_max_mps=0.2, yaw_rate_max_radps=0.5)
    s = JoystickState(m)
    run(s, axis(1, -FULL), axis(3, -FULL), axis(2, -FULL))
    cmd = s.twist_b()
    assert cmd.v_b_mps == pytest.approx((1.5, 0.0, 0.2))
    assert cmd.yaw_rate_radps == pytest.approx(0.5)


def test_hat_climbs_when_enabled_and_wins_over_the_throttle() -> None:
    s = JoystickState(JoystickMapping(climb_from_hat=True))
    run(s, axis(3, FULL))                       # throttle back: descend
    assert s.twist_b().v_b_mps[2] == pytest.approx(-0.4)
    run(s, axis(5, -FULL))                      # hat up
    assert s.twist_b().v_b_mps[2] == pytest.approx(0.4)
    run(s, axis(5, 0))
    assert s.twist_b().v_b_mps[2] == pytest.approx(-0.4)
    off = JoystickState()                       # not enabled: the hat is ignored
    run(off, axis(5, -FULL))
    assert off.twist_b() == ZERO_COMMAND


def test_axis_init_events_set_the_position() -> None:
    s = JoystickState()
    assert run(s, axis(1, -FULL, init=True)) == []
    assert s.twist_b().v_b_mps[0] == pytest.approx(0.5)
    assert s.axes == {1: -1.0}


# ---------------------------------------------------------------------------------------------
# Keyboard


@pytest.mark.parametrize("key, expected", [
    ("t", [R.TAKEOFF]), ("l", [R.LAND]), (" ", [R.EMERGENCY]), ("m", [R.MANUAL]),
    ("o", [R.AUTONOMOUS]), ("T", [R.TAKEOFF]), ("L", [R.LAND]),
    ("w", []), ("x", []), ("z", []), ("\x1b", []), ("", []),
])
def test_key_requests(key: str, expected: list[OperatorRequest]) -> None:
    assert key_requests(key) == expected


def test_key_table_has_no_clash_and_every_request() -> None:
    assert len({k.lower() for k in KEYS}) == len(KEYS)
    requests = [b.request for b in KEYS.values() if b.request is not None]
    assert sorted(r.value for r in requests) == sorted(r.value for r in R)
    for b in KEYS.values():       # a key either requests or moves, never both
        assert (b.request is None) != (b.nudge is None)


def test_help_lines_list_every_key() -> None:
    lines = help_lines()
    assert len(lines) == len(KEYS)
    assert any(line.startswith("space") and "EMERGENCY" in line for line in lines)
    assert any(line.startswith("t ") for line in lines)


@pytest.mark.parametrize("key, v_b, yaw", [
    ("w", (0.125, 0, 0), 0), ("s", (-0.125, 0, 0), 0), ("a", (0, 0.125, 0), 0),
    ("d", (0, -0.125, 0), 0), ("r", (0, 0, 0.1), 0), ("f", (0, 0, -0.1), 0),
    ("q", (0, 0, 0), 0.25), ("e", (0, 0, 0), -0.25), ("W", (0.125, 0, 0), 0),
])
def test_keyboard_nudge_directions(key: str, v_b: tuple, yaw: float) -> None:
    kt = KeyboardTwist()
    assert kt.key(key, 10.0)
    cmd = kt.twist_b(10.0)
    assert cmd.v_b_mps == pytest.approx(v_b)
    assert cmd.yaw_rate_radps == pytest.approx(yaw)


def test_keyboard_nudges_add_up_to_the_limit() -> None:
    kt = KeyboardTwist()
    for i in range(10):
        kt.key("w", 1.0 + 0.03 * i)          # key repeat at ~33 Hz
    assert kt.twist_b(1.3).v_b_mps[0] == pytest.approx(0.5)
    kt.key("s", 1.31)
    assert kt.twist_b(1.31).v_b_mps[0] == pytest.approx(0.375)


def test_keyboard_velocity_decays_to_zero_after_hold() -> None:
    kt = KeyboardTwist()
    kt.key("w", 5.0)
    kt.key("q", 5.2)
    assert kt.deadline_s() == pytest.approx(5.3)
    assert kt.twist_b(5.29).v_b_mps[0] > 0
    cmd = kt.twist_b(5.3)                     # w expired, q still held
    assert cmd.v_b_mps == (0.0, 0.0, 0.0) and cmd.yaw_rate_radps > 0
    assert kt.deadline_s() == pytest.approx(5.5)
    assert kt.twist_b(5.5) == ZERO_COMMAND
    assert kt.deadline_s() is None


def test_keyboard_stale_level_does_not_accumulate() -> None:
    kt = KeyboardTwist()
    kt.key("w", 0.0)
    kt.key("w", 1.0)                          # long after the hold: starts again from zero
    assert kt.twist_b(1.0).v_b_mps[0] == pytest.approx(0.125)


@pytest.mark.parametrize("key", ["x", "t", "l", " ", "m", "o"])
def test_stop_and_request_keys_zero_the_velocity(key: str) -> None:
    kt = KeyboardTwist()
    kt.key("w", 0.0)
    kt.key("a", 0.0)
    assert kt.key(key, 0.1)
    assert kt.twist_b(0.1) == ZERO_COMMAND


def test_unknown_keys_are_ignored() -> None:
    kt = KeyboardTwist()
    assert not kt.key("z", 0.0)
    assert kt.twist_b(0.0) == ZERO_COMMAND


def test_keyboard_diagonal_and_custom_limits() -> None:
    kt = KeyboardTwist(KeyboardMapping(step=1.0, v_xy_max_mps=1.0))
    kt.key("w", 0.0)
    kt.key("a", 0.0)
    vx, vy, _ = kt.twist_b(0.0).v_b_mps
    assert math.hypot(vx, vy) == pytest.approx(1.0)


@pytest.mark.parametrize("changes", [{"step": 0.0}, {"step": 1.5}, {"hold_s": 0.0},
                                     {"v_z_max_mps": -1.0}])
def test_keyboard_mapping_refuses_bad_values(changes: dict) -> None:
    with pytest.raises(RangeError):
        KeyboardMapping(**changes)


@pytest.mark.parametrize("data, keys", [
    (b"wasd", ["w", "a", "s", "d"]),
    (b" ", [" "]),
    (b"\x1b[A", []),                          # up arrow: not "a"
    (b"w\x1b[1;5Cq", ["w", "q"]),             # ctrl-right between keys
    (b"\x1bOP", []),                          # F1 (SS3)
    (b"\x1b", []),
    (b"\x1b[", []),
    (b"\x03\x7f\xc3\xa9t", ["t"]),            # control, DEL and UTF-8 dropped
])
def test_split_keys(data: bytes, keys: list[str]) -> None:
    assert split_keys(data) == keys
