"""Latest-value hand-off between tasks (no queues: a slow reader skips stale values)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


class Mailbox(Generic[T]):
    """Holds the newest value and its version (0 = nothing yet). Readers wait for a newer one."""

    __slots__ = ("_value", "_waiters", "name", "version")

    def __init__(self, name: str) -> None:
        self.name = name
        self._value: T | None = None
        self.version = 0
        # (future, wake_if): wake_if None wakes for any newer value
        self._waiters: list[tuple[asyncio.Future[None], Callable[[T], bool] | None]] = []

    def put(self, value: T) -> None:
        self._value = value
        self.version += 1
        waiters, self._waiters = self._waiters, []
        for w, wake_if in waiters:
            if w.done():
                continue
            if wake_if is None or wake_if(value):
                w.set_result(None)
            else:
                self._waiters.append((w, wake_if))

    @property
    def value(self) -> T | None:
        return self._value

    async def wait_newer(self, seen_version: int, timeout_s: float | None = None,
                         wake_if: Callable[[T], bool] | None = None) -> bool:
        """Wait until ``version > seen_version``; False if ``timeout_s`` passed first.

        ``wake_if(value)``: wait only for a newer value it accepts; ``put`` asks it, so a
        value it refuses does not wake this task at all (the AR.Drone link, woken only when a
        command changes what REF asks for, saves a loop iteration per control step). True
        then only if an accepted value came."""
        if self.version > seen_version and (wake_if is None or wake_if(self._value)):
            return True
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        self._waiters.append((fut, wake_if))
        accepted_before = self.version
        # one timer that resolves the future, not asyncio.timeout: that builds a context
        # manager, a timer and a cancel/uncancel round per wait, three waits a mocap frame
        timer = None if timeout_s is None else loop.call_later(timeout_s, _expire, fut)
        try:
            await fut
        finally:
            if timer is not None:
                timer.cancel()
            if not fut.done():
                fut.cancel()
        if wake_if is None:
            return self.version > seen_version
        return self.version > accepted_before and wake_if(self._value)


def _expire(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
