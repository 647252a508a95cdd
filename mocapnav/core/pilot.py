"""The pilot's input devices, mapped to requests and a body-frame velocity (pure).

A joystick (the thesis's Logitech Extreme 3D Pro by default) and the dashboard terminal's
keyboard both give the same two things: edge-triggered :class:`OperatorRequest` values (take
off, land, emergency stop, manual or autonomous mode) and a manual :class:`VelocityCommand`
in the body frame (x forward, y left, z up, yaw rate + counter-clockwise).

Joystick events arrive as anything shaped like :class:`JoystickEvent` (the codec's
``mocapnav.codecs.joystick.JsEvent`` is; core does not import codecs). Time, where a mapping
needs it (the keyboard's decay), is an argument ``now_s``.

Sign conventions of the Linux joystick interface, which the default mapping undoes: stick
right, stick back, twist right (clockwise seen from above) and throttle back are positive;
forward, left, twist left and throttle forward (toward the printed "+") are negative.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Literal, Protocol

from mocapnav.core.checked import RATE_MAX_RADPS, SPEED_MAX_MPS, Checked, RangeError, num
from mocapnav.core.types import VelocityCommand

AXIS_FULL_SCALE = 32767
"""|value| of a joystick axis at full deflection (the kernel's int16 range, -32768 clamped)."""

BUTTON_MAX = 256       # printed numbers 1..256: the kernel's ``number`` is a u8
AXIS_MAX = 255


class OperatorRequest(enum.Enum):
    """What the pilot asks for; the supervisor decides whether it is allowed now."""

    MANUAL = "manual"
    AUTONOMOUS = "autonomous"
    TAKEOFF = "takeoff"
    LAND = "land"
    EMERGENCY = "emergency"


class JoystickEvent(Protocol):
    """One joystick record: ``kind`` "button" or "axis", ``number`` 0-based as the kernel
    counts, ``value`` int16 (0/1 for a button), ``init`` for the state burst sent on open."""

    @property
    def value(self) -> int: ...
    @property
    def kind(self) -> Literal["button", "axis"]: ...
    @property
    def number(self) -> int: ...
    @property
    def init(self) -> bool: ...


# ---------------------------------------------------------------------------------------------
# Shaping


def shape_axis(x: float, dead_zone: float, expo: float) -> float:
    """Dead zone, then cubic expo, of a normalised axis ``x`` in [-1, 1]; result in [-1, 1].

    ``|x| <= dead_zone`` gives 0; beyond it ``s = sign(x) (|x| - dead_zone) / (1 - dead_zone)``
    (so the output is continuous and reaches 1 at full deflection) and
    ``out = (1 - expo) s + expo s^3``.
    """
    a = min(abs(x), 1.0)
    if a <= dead_zone:
        return 0.0
    s = math.copysign((a - dead_zone) / (1.0 - dead_zone), x)
    return (1.0 - expo) * s + expo * s ** 3     # out = (1-e) s + e s^3


def normalise_axis(value: int) -> float:
    """int16 axis value -> [-1, 1] (-32768 clamps to -1)."""
    return max(-1.0, min(1.0, value / AXIS_FULL_SCALE))


def _limit_xy(vx: float, vy: float, v_max: float) -> tuple[float, float]:
    """Scale (vx, vy) down to a horizontal speed of at most ``v_max`` (a diagonal stick would
    otherwise give sqrt(2) times the limit)."""
    speed = math.hypot(vx, vy)
    if speed <= v_max or speed == 0.0:
        return vx, vy
    k = v_max / speed
    return vx * k, vy * k


# ---------------------------------------------------------------------------------------------
# Joystick


@dataclass(frozen=True, slots=True)
class JoystickMapping(Checked):
    """Which button and axis does what; default: Logitech Extreme 3D Pro as in the thesis.

    Buttons are numbered as printed on the stick (1-based; the kernel's ``number`` + 1); a
    combo ``(a, b)`` fires when ``b`` is pressed while ``a`` is held. Axes are the kernel's
    0-based numbers: 0 stick x, 1 stick y, 2 twist, 3 throttle, 4/5 hat x/y. ``invert_*``
    flip an axis relative to the sign conventions of the module docstring (forward -> +x,
    left -> +y, twist left -> + yaw rate, throttle forward or hat up -> climb).
    """

    manual_button: int = num(1, ge=1, le=BUTTON_MAX)              # trigger
    autonomous_button: int = num(3, ge=1, le=BUTTON_MAX)
    takeoff_combo: tuple[int, int] = num((6, 9), ge=1, le=BUTTON_MAX)
    land_combo: tuple[int, int] = num((6, 12), ge=1, le=BUTTON_MAX)
    emergency_button: int = num(2, ge=1, le=BUTTON_MAX)           # thumb: dedicated stop
    roll_axis: int = num(0, ge=0, le=AXIS_MAX)       # stick left/right -> v_b y
    pitch_axis: int = num(1, ge=0, le=AXIS_MAX)      # stick forward/back -> v_b x
    yaw_axis: int = num(2, ge=0, le=AXIS_MAX)        # twist -> yaw rate
    climb_axis: int = num(3, ge=0, le=AXIS_MAX)      # throttle -> climb rate
    climb_from_hat: bool = False     # hat up/down also commands climb (and wins when pressed)
    hat_climb_axis: int = num(5, ge=0, le=AXIS_MAX)
    dead_zone: float = num(0.1, ge=0, lt=1)
    expo: float = num(0.3, ge=0, le=1)
    v_xy_max_mps: float = num(0.5, ge=0, le=SPEED_MAX_MPS)
    v_z_max_mps: float = num(0.4, ge=0, le=SPEED_MAX_MPS)
    yaw_rate_max_radps: float = num(1.0, ge=0, le=RATE_MAX_RADPS)
    invert_roll: bool = False
    invert_pitch: bool = False
    invert_yaw: bool = False
    invert_climb: bool = False

    def __post_init__(self) -> None:
        Checked.__post_init__(self)     # (zero-argument super() fails in a slots dataclass)
        problem = self._overlap()
        if problem:
            raise RangeError(*problem)

    def _overlap(self) -> tuple[str, str] | None:
        """(field, message) when one press could mean two things, else None."""
        for name in ("takeoff_combo", "land_combo"):
            a, b = getattr(self, name)
            if a == b:
                return name, f"expected two different buttons, got {(a, b)}"
        if self.takeoff_combo == self.land_combo:
            return "land_combo", f"expected a combo other than takeoff_combo {self.land_combo}"
        combo = set(self.takeoff_combo) | set(self.land_combo)
        seen: dict[int, str] = {}
        for name in ("manual_button", "autonomous_button", "emergency_button"):
            b = getattr(self, name)
            if b in seen:
                return name, f"expected a button other than {seen[b]} ({b})"
            if b in combo:
                return name, f"expected a button not used by a combo, got {b}"
            seen[b] = name
        axes = ["roll_axis", "pitch_axis", "yaw_axis", "climb_axis"]
        axes += ["hat_climb_axis"] if self.climb_from_hat else []
        used: dict[int, str] = {}
        for name in axes:
            a = getattr(self, name)
            if a in used:
                return name, f"expected an axis other than {used[a]} ({a})"
            used[a] = name
        return None

    def singles(self) -> dict[int, OperatorRequest]:
        """Printed button number -> the request its press makes on its own."""
        return {self.manual_button: OperatorRequest.MANUAL,
                self.autonomous_button: OperatorRequest.AUTONOMOUS,
                self.emergency_button: OperatorRequest.EMERGENCY}

    def combos(self) -> dict[tuple[int, int], OperatorRequest]:
        """(held, pressed) printed button numbers -> request."""
        return {self.takeoff_combo: OperatorRequest.TAKEOFF,
                self.land_combo: OperatorRequest.LAND}

    def help_lines(self) -> list[str]:
        """What each control does, one line each, for a dashboard or ``--show``."""
        t, land = self.takeoff_combo, self.land_combo
        climb = f"throttle (axis {self.climb_axis})"
        if self.climb_from_hat:
            climb += f" or hat (axis {self.hat_climb_axis})"
        return [
            f"button {self.manual_button:<7} manual mode",
            f"button {self.autonomous_button:<7} autonomous mode",
            f"button {t[0]}+{t[1]:<5} take off ({t[0]} held, then {t[1]})",
            f"button {land[0]}+{land[1]:<5} land ({land[0]} held, then {land[1]})",
            f"button {self.emergency_button:<7} EMERGENCY stop",
            (f"stick (axes {self.pitch_axis}/{self.roll_axis})  forward/back, left/right "
             f"(up to {self.v_xy_max_mps:g} m/s)"),
            f"twist (axis {self.yaw_axis})     yaw (up to {self.yaw_rate_max_radps:g} rad/s)",
            f"{climb}  climb/descend (up to {self.v_z_max_mps:g} m/s)",
        ]


class JoystickState:
    """The joystick as the events so far describe it, and what the pilot asks for.

    ``pressed``: printed (1-based) numbers of the buttons held; ``axes``: kernel axis number
    -> position in [-1, 1] (an axis never reported is 0). Init events (the state burst on
    open) update the state but make no request: a button held while the stick is plugged in
    is not a press.
    """

    __slots__ = ("_axes", "_combos", "_pressed", "_singles", "mapping")

    def __init__(self, mapping: JoystickMapping | None = None) -> None:
        self.mapping = mapping if mapping is not None else JoystickMapping()
        self._singles = self.mapping.singles()
        self._combos = self.mapping.combos()
        self._pressed: set[int] = set()
        self._axes: dict[int, float] = {}

    @property
    def pressed(self) -> frozenset[int]:
        return frozenset(self._pressed)

    @property
    def axes(self) -> dict[int, float]:
        return dict(self._axes)

    def axis(self, number: int) -> float:
        return self._axes.get(number, 0.0)

    def update(self, event: JoystickEvent) -> list[OperatorRequest]:
        """Fold one event in; the requests its button press makes (at most one)."""
        if event.kind == "axis":
            self._axes[event.number] = normalise_axis(event.value)
            return []
        if event.kind != "button":
            return []
        button = event.number + 1
        if not event.value:
            self._pressed.discard(button)
            return []
        if button in self._pressed:      # a repeated "pressed" is not a new press
            return []
        held = set(self._pressed)
        self._pressed.add(button)
        if event.init:
            return []
        for (first, second), request in self._combos.items():
            if button == second and first in held:
                return [request]
        single = self._singles.get(button)
        return [single] if single is not None else []

    def twist_b(self) -> VelocityCommand:
        """The manual velocity the stick commands now: dead zone, expo, then limits."""
        m = self.mapping

        def shaped(axis: int, invert: bool) -> float:
            # every kernel axis is negative toward what we call positive: negate, then invert
            s = -shape_axis(self.axis(axis), m.dead_zone, m.expo)
            return -s if invert else s

        vx = shaped(m.pitch_axis, m.invert_pitch) * m.v_xy_max_mps
        vy = shaped(m.roll_axis, m.invert_roll) * m.v_xy_max_mps
        vx, vy = _limit_xy(vx, vy, m.v_xy_max_mps)
        climb = shaped(m.climb_axis, m.invert_climb)
        if m.climb_from_hat:
            hat = shaped(m.hat_climb_axis, m.invert_climb)
            if hat != 0.0:
                climb = hat
        vz = climb * m.v_z_max_mps
        yaw = shaped(m.yaw_axis, m.invert_yaw) * m.yaw_rate_max_radps
        return VelocityCommand((vx + 0.0, vy + 0.0, vz + 0.0), yaw + 0.0)   # + 0.0: no -0.0


# ---------------------------------------------------------------------------------------------
# Keyboard (the dashboard's terminal)


@dataclass(frozen=True, slots=True)
class KeyBinding:
    """One key: its label in the help, what it does, and either a request or a nudge.

    ``nudge``: signs (x, y, z, yaw) of the body velocity a press adds to; all 0 with no
    request: stop (manual velocity to zero)."""

    label: str
    action: str
    request: OperatorRequest | None = None
    nudge: tuple[int, int, int, int] | None = None


KEYS: dict[str, KeyBinding] = {
    # movement (manual mode): body frame, x forward, y left, z up, yaw + CCW
    "w": KeyBinding("w", "forward", nudge=(1, 0, 0, 0)),
    "s": KeyBinding("s", "back", nudge=(-1, 0, 0, 0)),
    "a": KeyBinding("a", "left", nudge=(0, 1, 0, 0)),
    "d": KeyBinding("d", "right", nudge=(0, -1, 0, 0)),
    "r": KeyBinding("r", "up", nudge=(0, 0, 1, 0)),
    "f": KeyBinding("f", "down", nudge=(0, 0, -1, 0)),
    "q": KeyBinding("q", "yaw left (CCW)", nudge=(0, 0, 0, 1)),
    "e": KeyBinding("e", "yaw right (CW)", nudge=(0, 0, 0, -1)),
    "x": KeyBinding("x", "stop: manual velocity to zero", nudge=(0, 0, 0, 0)),
    # requests
    "t": KeyBinding("t", "take off", request=OperatorRequest.TAKEOFF),
    "l": KeyBinding("l", "land", request=OperatorRequest.LAND),
    "m": KeyBinding("m", "manual mode", request=OperatorRequest.MANUAL),
    "o": KeyBinding("o", "autonomous mode", request=OperatorRequest.AUTONOMOUS),
    " ": KeyBinding("space", "EMERGENCY stop", request=OperatorRequest.EMERGENCY),
}
"""Key as typed -> binding. Letters are matched case-insensitively (caps lock or shift must
not turn "t" into nothing); keys not in the table are ignored."""


def _binding(key: str) -> KeyBinding | None:
    return KEYS.get(key) or KEYS.get(key.lower())


def key_requests(key: str) -> list[OperatorRequest]:
    """The request a key makes (at most one)."""
    b = _binding(key)
    return [b.request] if b is not None and b.request is not None else []


def help_lines() -> list[str]:
    """One line per key, in table order, for the dashboard to print."""
    return [f"{b.label:<6} {b.action}" for b in KEYS.values()]


def split_keys(data: bytes) -> list[str]:
    """Bytes read from a terminal in cbreak mode -> single-character keys.

    Escape sequences (arrows, function keys: ``ESC [ ... final`` and ``ESC O x``) are dropped
    whole, so that the "A" of up-arrow ``ESC [ A`` is not read as "a" (left). Bytes other
    than printable ASCII are dropped. A sequence split across two reads is not reassembled:
    a terminal writes one in a single write, and a stray tail byte is at worst one nudge."""
    keys: list[str] = []
    i, n = 0, len(data)
    while i < n:
        c = data[i]
        if c == 0x1B:                       # ESC
            i += 1
            if i < n and data[i] == ord("["):
                i += 1
                while i < n and not 0x40 <= data[i] <= 0x7E:
                    i += 1
                i += 1                      # the final byte
            elif i < n and data[i] == ord("O"):
                i += 2
            continue
        if 0x20 <= c <= 0x7E:
            keys.append(chr(c))
        i += 1
    return keys


@dataclass(frozen=True, slots=True)
class KeyboardMapping(Checked):
    """How far a key press nudges, and for how long.

    Each press of a movement key adds ``step`` x the limit to that axis (clipped to the
    limit); an axis drops back to zero ``hold_s`` after its last key. A held key repeats at
    the terminal's rate (typically 25-33 Hz after a 250-600 ms delay, so a held key may drop
    out once before repeating starts)."""

    step: float = num(0.25, gt=0, le=1)
    hold_s: float = num(0.3, gt=0, le=10.0)
    v_xy_max_mps: float = num(0.5, ge=0, le=SPEED_MAX_MPS)
    v_z_max_mps: float = num(0.4, ge=0, le=SPEED_MAX_MPS)
    yaw_rate_max_radps: float = num(1.0, ge=0, le=RATE_MAX_RADPS)


class KeyboardTwist:
    """The manual body velocity the movement keys command (x, y, z, yaw; time as ``now_s``).

    Per axis: a level in [-1, 1] of the axis limit and the time of the last key that moved it.
    Any request key or "x" zeroes all four (a take off, land or emergency must not inherit a
    nudge)."""

    __slots__ = ("_last_s", "_level", "mapping")

    def __init__(self, mapping: KeyboardMapping | None = None) -> None:
        self.mapping = mapping if mapping is not None else KeyboardMapping()
        self._level = [0.0, 0.0, 0.0, 0.0]
        self._last_s = [-math.inf] * 4

    def key(self, key: str, now_s: float) -> bool:
        """Apply one key; True when it was a movement, stop or request key."""
        b = _binding(key)
        if b is None:
            return False
        if b.request is not None or b.nudge == (0, 0, 0, 0):
            self.stop()
            return True
        assert b.nudge is not None
        self._expire(now_s)
        for i, sign in enumerate(b.nudge):
            if sign:
                self._level[i] = max(-1.0, min(1.0, self._level[i] + sign * self.mapping.step))
                self._last_s[i] = now_s
        return True

    def stop(self) -> None:
        self._level = [0.0, 0.0, 0.0, 0.0]
        self._last_s = [-math.inf] * 4

    def _expire(self, now_s: float) -> None:
        for i in range(4):      # the same sum as deadline_s(): expired exactly at it
            if now_s >= self._last_s[i] + self.mapping.hold_s:
                self._level[i] = 0.0

    def deadline_s(self) -> float | None:
        """When the next moving axis drops to zero (for a reader's timer), None if none."""
        times = [t + self.mapping.hold_s for t, v in zip(self._last_s, self._level) if v]
        return min(times) if times else None

    def twist_b(self, now_s: float) -> VelocityCommand:
        self._expire(now_s)
        m = self.mapping
        x, y, z, yaw = self._level
        vx, vy = _limit_xy(x * m.v_xy_max_mps, y * m.v_xy_max_mps, m.v_xy_max_mps)
        return VelocityCommand((vx + 0.0, vy + 0.0, z * m.v_z_max_mps + 0.0),
                               yaw * m.yaw_rate_max_radps + 0.0)
