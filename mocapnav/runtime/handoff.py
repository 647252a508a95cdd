"""The mocap task's hand-off: each frame into the flight's frames mailbox and, at once and in
the same task, through the flight's frame step (gate, obstacle tracks, estimator), so what
the mocap task publishes is the estimate. One task hop a frame fewer than a separate
estimate task woken for every frame: a lower latency on the wall clock, a loop iteration
less on the simulated one.

The flight's estimate task is left what needs no frame: the estimator's coasting when no
frame has come for ``coast_period_s`` (:meth:`FrameHandoff.quiet`), and the frame step's
failure, which it raises as its own (the estimate is an essential task; the mocap task goes
on reading)."""

from __future__ import annotations

import asyncio
from collections.abc import Callable

from mocapnav.aio.mailbox import Mailbox
from mocapnav.core.types import MocapFrame


class FrameHandoff:
    """What :meth:`MocapSource.run` puts its frames into (it only calls ``put``)."""

    __slots__ = ("_box", "_mark_s", "_step", "_waiter", "error")

    def __init__(self, box: Mailbox[MocapFrame], step: Callable[[MocapFrame], None]) -> None:
        self._box = box
        self._step = step
        self.error: Exception | None = None   # the frame step's failure (no step after it)
        self._mark_s: float | None = None      # loop time of the last frame or quiet return
        self._waiter: asyncio.Future[None] | None = None

    def put(self, frame: MocapFrame) -> None:
        self._box.put(frame)
        self._mark_s = asyncio.get_running_loop().time()
        if self.error is not None:
            return
        try:
            self._step(frame)
        except Exception as exc:  # noqa: BLE001 - raised by the estimate task (quiet)
            self.error = exc
            w = self._waiter
            if w is not None and not w.done():
                w.set_result(None)

    async def quiet(self, period_s: float) -> None:
        """Return once ``period_s`` of loop time has passed with no frame, counted from the
        last frame or the previous return (as a wait for the next frame with that timeout,
        restarted at every frame, would time out); raise the frame step's failure.

        One timer a period rather than a wake-up a frame: the timer is armed at the mark's
        deadline and, when frames came meanwhile, armed again at the newest one's."""
        loop = asyncio.get_running_loop()
        if self._mark_s is None:
            self._mark_s = loop.time()
        while True:
            if self.error is not None:
                raise self.error
            mark = self._mark_s
            fut: asyncio.Future[None] = loop.create_future()
            self._waiter = fut
            timer = loop.call_at(mark + period_s, _wake, fut)
            try:
                await fut
            finally:
                timer.cancel()
                self._waiter = None
            if self.error is None and self._mark_s == mark:   # no frame since: quiet
                self._mark_s = loop.time()
                return


def _wake(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
