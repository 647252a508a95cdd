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
        fut: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._waiters.append(fut)
        try:
            if timeout_s is None:
                await fut
            else:
                async with asyncio.timeout(timeout_s):
                    await fut
        except TimeoutError:
            return False
        finally:
            if not fut.done():
                fut.cancel()
        return True
