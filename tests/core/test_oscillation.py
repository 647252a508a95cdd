"""The limit-cycle watch (issue 16, finding 10): an axis that keeps overshooting its setpoint
warns, then lands; a settling step response and noise do not."""

from __future__ import annotations

import math

from mocapnav.core.oscillation import LimitCycleWatch


def _run(watch: LimitCycleWatch, error, seconds: float, dt: float = 0.01):
    found = []
    for k in range(int(seconds / dt)):
        t = k * dt
        got = watch.update(t, (0.0, 0.0, 0.0, error(t)))
        if got is not None:
            found.append((t, got))
    return found


def test_a_yaw_oscillating_at_1_hz_warns_then_lands() -> None:
    found = _run(LimitCycleWatch(), lambda t: 0.25 * math.sin(2 * math.pi * t), 12.0)
    assert [land for _, (land, _) in found][:2] == [False, True]   # the landing repeats
    (t_warn, (_, warn)), (t_land, (_, land)) = found[:2]
    assert "yaw axis" in warn and "controller.yaw" in warn and "landing" in land
    assert t_warn < 4.0 < t_land < 7.0


def test_a_settling_overshoot_and_noise_are_no_limit_cycle() -> None:
    decaying = lambda t: 0.5 * math.exp(-t) * math.cos(2 * math.pi * t)   # noqa: E731
    assert _run(LimitCycleWatch(), decaying, 20.0) == []
    noise = lambda t: 0.09 * math.sin(40 * t)                              # noqa: E731
    assert _run(LimitCycleWatch(), noise, 20.0) == []


def test_a_half_turn_starting_at_the_wrap_is_no_limit_cycle() -> None:
    """A waypoint facing the other way: the yaw error starts at +-pi, where the wrapped error
    flips sign with every bit of noise (+3.13 rad, -3.13 rad, ...) until the turn is under way.
    That is the branch cut, not the setpoint crossed: no warning (the crowded layouts' half
    turn warned 'the gains are too high' on 13 of 200 runs)."""
    def error(t: float) -> float:
        left = math.pi * max(0.0, 1.0 - max(0.0, t - 0.5) / 2.0)   # the turn from t = 0.5 s
        return math.remainder(left + 0.02 * math.sin(90.0 * t), 2.0 * math.pi)
    assert _run(LimitCycleWatch(), error, 10.0) == []
    # ... while a real yaw limit cycle through zero is still found, the wrap or not
    found = _run(LimitCycleWatch(), lambda t: math.remainder(
        0.25 * math.sin(2 * math.pi * t), 2.0 * math.pi), 12.0)
    assert [land for _, (land, _) in found][:2] == [False, True]
