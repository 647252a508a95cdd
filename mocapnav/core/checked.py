"""Self-validating frozen dataclasses: numeric ranges declared beside each field.

``num(0.5, gt=0)`` declares a field with its bound; :class:`Checked` verifies every bound in
``__post_init__`` and raises :class:`RangeError` naming the field. The config loader turns that
into a ConfigError with the file and the key path.

Whatever a field declares, every number in a :class:`Checked` instance (in tuples too, at any
depth) must be finite, and every integer of sane size (:func:`number_problem`): NaN or inf never
reaches a controller and a 400-digit integer never reaches ``float()``. ``valid(default,
check)`` declares a field vetted by a function (a multicast address, say).

The physical limits below are the upper bounds the config and mission fields declare
(docs/configuration.md, docs/missions.md). They are generous for a room, and there to refuse
what cannot fly (a waypoint 1e308 m away, a hold of 1e308 s, a coasting period of 1e-300 s),
never to second-guess a plausible setup.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

ROOM_XY_M = 100.0        # |x|, |y| of any position (waypoints, start, obstacles), world frame
ROOM_Z_M = 20.0          # 0 <= z of any position; also the highest altitude setting
LENGTH_MAX_M = 100.0     # sizes, radii, tolerances, distances, position noise
DAY_S = 86_400.0         # the longest duration: holds, timeouts, time constants, periods
PERIOD_MIN_S = 1e-4      # the shortest period or time constant (10 kHz)
DELAY_MAX_S = 10.0       # latencies and command delays
SPEED_MAX_MPS = 20.0     # any speed or speed limit
SPEED_MIN_MPS = 0.01     # the slowest nominal speed (it divides a path into a time limit)
RATE_MAX_RADPS = 20.0    # any yaw rate or yaw-rate limit
ACCEL_MAX_MPS2 = 1000.0  # accelerations (m/s^2) and angular accelerations (rad/s^2)
GAIN_MAX = 1000.0        # controller gains, drag and other ``_per_s`` rates
SIGMA_MIN = 1e-6         # the smallest noise or sigma (a filter divides by its square)
SEED_MAX = 2**32 - 1     # simulator seeds: 0 .. 2**32 - 1
INT_ABS_LIMIT = 2**63    # integers of sane size: |n| < 2**63


class RangeError(ValueError):
    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


def num(default: Any, *, ge: float | None = None, gt: float | None = None,
        le: float | None = None, lt: float | None = None) -> Any:
    """A dataclass field with bounds (applied to a number or to every number of a tuple, at
    any depth). ``default`` ``...`` makes the field required. Non-finite numbers are refused
    whatever the bounds."""
    bounds = {k: v for k, v in (("ge", ge), ("gt", gt), ("le", le), ("lt", lt)) if v is not None}
    if default is Ellipsis:
        return dataclasses.field(metadata={"bounds": bounds})
    return dataclasses.field(default=default, metadata={"bounds": bounds})


def valid(default: Any, check: Callable[[Any], str | None]) -> Any:
    """A dataclass field vetted by ``check(value)``, which returns None when the value is
    acceptable, else what was expected (``"expected ..., got ..."``). ``default`` ``...``
    makes the field required."""
    if default is Ellipsis:
        return dataclasses.field(metadata={"check": check})
    return dataclasses.field(default=default, metadata={"check": check})


NAME_MAX_CHARS = 255   # a rigid-body name as NatNet carries it (256-byte fields before 3.0)


def name_problem(name: Any) -> str | None:
    """None for a rigid-body name the mocap can stream (1 to ``NAME_MAX_CHARS`` characters,
    none of them a control character), else what was expected."""
    if not isinstance(name, str) or not 1 <= len(name) <= NAME_MAX_CHARS:
        size = f"{len(name)} characters" if isinstance(name, str) else type(name).__name__
        return f"expected a rigid-body name of 1 to {NAME_MAX_CHARS} characters, got {size}"
    if any(ord(c) < 32 or ord(c) == 127 for c in name):
        return f"expected a rigid-body name without control characters, got {name!r}"
    return None


def digits(n: int) -> int:
    """Decimal digits of ``n`` without converting it to a string (Python refuses that beyond
    4300 digits); exact up to float rounding of the logarithm."""
    return 1 if n == 0 else math.floor(math.log10(abs(n))) + 1


def oversized_integer(n_digits: int) -> str:
    """The message for an integer of ``n_digits`` decimal digits that is not of sane size."""
    return f"expected a number of sane size (|n| < 2**63), got an integer of {n_digits} digits"


def number_problem(v: Any) -> str | None:
    """What is wrong with ``v`` as a number, whatever its bounds: not finite, or an integer
    too large to be meant (and to convert to float). None for anything else."""
    if isinstance(v, bool):
        return None
    if isinstance(v, int):
        if -INT_ABS_LIMIT < v < INT_ABS_LIMIT:
            return None
        return oversized_integer(digits(v))
    if isinstance(v, float) and not math.isfinite(v):
        return f"expected a finite number, got {v}"
    return None


def _numbers(value: Any, where: str = "") -> list[tuple[str, int | float]]:
    """(``[i][j]`` index suffix, number) of every number in ``value`` (tuples at any depth)."""
    if isinstance(value, tuple):
        return [n for i, item in enumerate(value) for n in _numbers(item, f"{where}[{i}]")]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return [(where, value)]
    return []


def _check(value: Any, bounds: dict[str, float]) -> tuple[str, str] | None:
    """(index suffix, what was expected) for the first number of ``value`` out of bounds."""
    for where, v in _numbers(value):
        problem = number_problem(v)
        if problem is None:
            problem = _bound_problem(v, bounds)
        if problem:
            return where, problem
    return None


def _bound_problem(v: float, bounds: dict[str, float]) -> str | None:
    if "ge" in bounds and not v >= bounds["ge"]:
        return f"expected a number >= {bounds['ge']}, got {v}"
    if "gt" in bounds and not v > bounds["gt"]:
        return f"expected a number > {bounds['gt']}, got {v}"
    if "le" in bounds and not v <= bounds["le"]:
        return f"expected a number <= {bounds['le']}, got {v}"
    if "lt" in bounds and not v < bounds["lt"]:
        return f"expected a number < {bounds['lt']}, got {v}"
    return None


class Checked:
    """Mixin: verify every field after construction: numbers finite and of sane size, declared
    bounds (:func:`num`) and checks (:func:`valid`)."""

    __slots__ = ()

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            found = _check(value, f.metadata.get("bounds", {}))
            if found:    # the field, and the item of a tuple: ``path_m[1][0]``
                raise RangeError(f.name + found[0], found[1])
            check = f.metadata.get("check")
            problem = check(value) if check is not None else None
            if problem:
                raise RangeError(f.name, problem)
