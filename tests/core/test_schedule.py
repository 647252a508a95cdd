"""The fixed-rate rule: drift-free, a late tick skips ahead instead of bunching."""

from __future__ import annotations

import pytest

from mocapnav.core.schedule import next_due_s


def test_on_time_ticks_stay_on_the_grid() -> None:
    due, ticks = 0.0, []
    for k in range(1, 31):
        now = 0.001 * (k % 3) + due          # woken a little late, never a period late
        due = next_due_s(due, 1 / 30, now)
        ticks.append(due)
    assert ticks[-1] == pytest.approx(1.0) and len(set(ticks)) == 30


def test_a_late_tick_restarts_one_period_after_now() -> None:
    assert next_due_s(1.0, 0.1, 1.35) == pytest.approx(1.45)      # 1.1..1.3 skipped
    assert next_due_s(1.0, 0.1, 1.1) == pytest.approx(1.2)        # exactly due: next period
    assert next_due_s(1.0, 0.1, 1.1 - 1e-7, slack_s=1e-6) == pytest.approx(1.2 - 1e-7)
