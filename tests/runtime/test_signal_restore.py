"""A flight hands the signals back: the handlers a program had before ``Flight.run`` are
its again after (asyncio's ``remove_signal_handler`` leaves SIG_DFL, and a campaign that
flies many flights in one process relies on its SIGTERM handler surviving each)."""

from __future__ import annotations

import signal
from pathlib import Path

from mocapnav.config import load_config
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import fly_simulated

ROOT = Path(__file__).resolve().parents[2]


def test_the_callers_signal_handlers_are_back_after_a_flight() -> None:
    def mine(_signum: int, _frame: object) -> None:   # never called
        raise AssertionError("not expected")

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    try:
        for s in before:
            signal.signal(s, mine)
        cfg = load_config(None)
        result = fly_simulated(cfg, load_mission(ROOT / "tests" / "campaign" / "short.yaml"),
                               fast=True, seed=0)
        assert result.flight.reason is not None
        for s in before:
            assert signal.getsignal(s) is mine, signal.Signals(s).name
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
