"""When a deadline counts as reached: the one comparison every part of the vehicle session uses."""

from __future__ import annotations

TIMER_SLACK_S = 1e-6
"""A deadline this close ahead counts as reached: a caller woken "at" a deadline may read a
clock a rounding error short of it (asyncio runs timers within its clock resolution early
too), and must not be sent back to sleep for nothing."""


def reached(now_s: float, t_s: float) -> bool:
    """True once ``now_s`` is at ``t_s`` (within :data:`TIMER_SLACK_S`) or past it."""
    return now_s >= t_s - TIMER_SLACK_S
