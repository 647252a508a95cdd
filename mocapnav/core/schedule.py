"""The one rule for fixed-rate outputs (setpoint streams, telemetry, AT command cycles)."""

from __future__ import annotations


def next_due_s(due_s: float, period_s: float, now_s: float, slack_s: float = 0.0) -> float:
    """The tick after the one due at ``due_s`` on a drift-free grid of ``period_s`` seconds:
    one period later; if that is already reached at ``now_s`` (within ``slack_s``: the tick was
    late), one period after ``now_s``, so missed ticks are skipped, never sent in a burst."""
    nxt = due_s + period_s
    return nxt if nxt > now_s + slack_s else now_s + period_s
