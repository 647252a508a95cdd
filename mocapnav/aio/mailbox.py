"""Latest-value hand-off between tasks (no queues: a slow reader skips stale values)."""

from __future__ import annotations

import asyncio
from typing import Generic, TypeVar

T = TypeVar("T")


class Mailbox(Generic[T]):
    """Holds the newest value and its version (0 = nothing yet). Readers wait for a newer one."""

    __slots__ = ("_value", "_waiters", "name", "version")

    def __init__(self, name: str) -> None:
        self.name = name
        self._value: T | None = None
        self.version = 0
        self._waiters: list[asyncio.Future[None]] = []

    def put(self, value: T) -> None:
        self._value = value
        self.version += 1
        waiters, self._waiters = self._waiters, []
        for w in waiters:
            if not w.done():
                w.set_result(None)

    @property
    def value(self) -> T | None:
        return self._value

    async def wait_newer(self, seen_version: int, timeout_s: float | None = None) -> bool:
        """Wait until ``version > seen_version``; False if ``timeout_s`` passed first."""
        if self.version > seen_version:
            return True
        loop = asyncio.get_running_loop()
        fut: asyncio.Future[None] = loop.create_future()
        self._waiters.append(fut)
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
        return self.version > seen_version


def _expire(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
