"""How long a real-time test's event loop was kept off the CPU by the rest of the machine, so
that its rates can be judged over the time the process could run: on a loaded machine (six
test processes on two cores) a 30 Hz timer still fires every 33 ms *when its thread runs*,
and a criterion in plain wall-clock rates then fails for the machine, not for the code.

:class:`Starvation` runs a probe task in the loop: every ``tick_s`` it sleeps and measures how
much later than asked it woke, less the CPU time its own thread spent meanwhile
(``time.thread_time``: the loop running the flight's own tasks is not starvation, so a
flight whose own code is too slow still fails its rate). What remains, above ``grace_s`` per
wake-up, is time the thread wanted to run and was not scheduled."""

from __future__ import annotations

import asyncio
import time


class Starvation:
    """Start it inside the running loop (:meth:`start`); read :meth:`starved_s`."""

    def __init__(self, tick_s: float = 0.005, grace_s: float = 0.002) -> None:
        self.tick_s, self.grace_s = tick_s, grace_s
        self.events: list[tuple[float, float]] = []   # (loop time at the wake-up, starved s)
        self._task: asyncio.Task | None = None

    def start(self) -> Starvation:
        self._task = asyncio.get_running_loop().create_task(self._probe())
        return self

    def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()

    async def _probe(self) -> None:
        loop = asyncio.get_running_loop()
        while True:
            w0, c0 = time.monotonic(), time.thread_time()
            await asyncio.sleep(self.tick_s)
            over = time.monotonic() - w0 - self.tick_s - (time.thread_time() - c0)
            if over > self.grace_s:
                self.events.append((loop.time(), over))

    def starved_s(self, period_s: float, t0: float = -float("inf"), t1: float = float("inf"),
                  offset_s: float = 0.0) -> float:
        """Seconds starved between ``t0`` and ``t1`` (a clock ``offset_s`` behind the loop's
        time: ``loop.time() - clock.now_s()``) in stalls long enough to cost a tick of
        ``period_s`` (shorter ones only make a tick late: the timers keep their grid), each
        less the period it may be late by without losing one."""
        return sum(s - period_s for t, s in self.events
                   if s > period_s and t0 + offset_s <= t <= t1 + offset_s)

    def available_s(self, span_s: float, starved_s: float) -> float:
        """The part of ``span_s`` the process could run (at least a fifth of it: starved for
        more, the test judges a fifth, and a rate that fell further still fails)."""
        return max(span_s - starved_s, 0.2 * span_s)
