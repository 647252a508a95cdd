"""Latest-value hand-off between tasks (no queues: a slow reader skips stale values)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class _Waiter:
    """One task waiting: its future, its deadline (loop time; None: none) and ``wake_if``."""

    __slots__ = ("deadline", "fut", "wake_if")

    def __init__(self, fut: asyncio.Future[None], deadline: float | None,
                 wake_if: Callable | None) -> None:
        self.fut, self.deadline, self.wake_if = fut, deadline, wake_if


class Mailbox(Generic[T]):
    """Holds the newest value and its version (0 = nothing yet). Readers wait for a newer one.

    The waits' timeouts share one timer, armed at the earliest deadline and left running when
    a value wakes its waiter: a timer armed and cancelled per wait (a mocap frame's estimate
    and control steps each wait with a timeout) left a cancelled handle per wait in the loop's
    timer heap. The timer expires exactly the waits whose deadline has come, at the instant a
    timer of their own would have (the deadline is ``loop.time() + timeout_s``, as
    ``call_later`` computes it)."""

    __slots__ = ("_timer", "_timer_loop", "_timer_s", "_waiters", "name", "value", "version")

    def __init__(self, name: str) -> None:
        self.name = name
        self.value: T | None = None
        """The newest value (None: nothing yet); set only by :meth:`put` (a plain attribute,
        not a property: the control step reads its boxes many times a frame)."""
        self.version = 0
        self._waiters: list[_Waiter] = []
        self._timer: asyncio.TimerHandle | None = None
        self._timer_s = 0.0   # the loop time self._timer is armed at
        self._timer_loop: asyncio.AbstractEventLoop | None = None   # (a box may outlive a loop)

    def put(self, value: T) -> None:
        self.value = value
        self.version += 1
        waiters, self._waiters = self._waiters, []
        for w in waiters:
            if w.fut.done():
                continue
            if w.wake_if is None or w.wake_if(value):
                w.fut.set_result(None)
            else:
                self._waiters.append(w)

    async def wait_newer(self, seen_version: int, timeout_s: float | None = None,
                         wake_if: Callable[[T], bool] | None = None) -> bool:
        """Wait until ``version > seen_version``; False if ``timeout_s`` passed first.

        ``wake_if(value)``: wait only for a newer value it accepts; ``put`` asks it, so a
        value it refuses does not wake this task at all (the AR.Drone link, woken only when a
        command changes what REF asks for, saves a loop iteration per control step). True
        then only if an accepted value came."""
        if self.version > seen_version and (wake_if is None or wake_if(self.value)):
            return True
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        deadline = None if timeout_s is None else loop.time() + timeout_s
        self._waiters.append(_Waiter(fut, deadline, wake_if))
        timer = self._timer
        if deadline is not None and (timer is None or deadline < self._timer_s
                                     or self._timer_loop is not loop):
            if timer is not None:
                timer.cancel()
            self._arm(loop, deadline)
        accepted_before = self.version
        try:
            await fut
        finally:
            if not fut.done():
                fut.cancel()
        if wake_if is None:
            return self.version > seen_version
        return self.version > accepted_before and wake_if(self.value)

    def _arm(self, loop: asyncio.AbstractEventLoop, when_s: float) -> None:
        self._timer = loop.call_at(when_s, self._expire, loop)
        self._timer_s, self._timer_loop = when_s, loop

    def _expire(self, loop: asyncio.AbstractEventLoop) -> None:
        """The timer: wake the waits whose deadline has come; re-arm for the next one."""
        now_s, self._timer = self._timer_s, None
        waiters, self._waiters = self._waiters, []
        nxt = None
        for w in waiters:
            if w.fut.done():
                continue
            if w.deadline is not None and w.deadline <= now_s:
                w.fut.set_result(None)
                continue
            self._waiters.append(w)
            if w.deadline is not None and (nxt is None or w.deadline < nxt):
                nxt = w.deadline
        if nxt is not None:
            self._arm(loop, nxt)
