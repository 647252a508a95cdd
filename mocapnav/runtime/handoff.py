"""Steps run at once by the task that has the input, on behalf of a task that waits.

The mocap task's hand-off: each frame into the flight's frames mailbox and, at once and in the
same task, through the flight's frame step (gate, obstacle tracks, estimator), and then a new
estimate through the control step (supervisor, PIDs, field: the command), so what the mocap
task publishes is the command. Two task hops a frame fewer than a separate estimate task woken
for every frame and a control task woken for every estimate: a lower latency on the wall
clock, two loop iterations less on the simulated one.

The waiting tasks are left what needs no input: the estimate task the estimator's coasting
when no frame has come for ``coast_period_s``, the control task the supervisor's step when no
estimate has come for its idle period (:meth:`Handoff.quiet`), each as a wait for the next
input with that timeout, restarted at every input, would; and each step's failure, which its
task raises as its own (both are essential tasks; the mocap task goes on reading)."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Callable
from typing import Generic, TypeVar

from mocapnav.aio.mailbox import Mailbox
from mocapnav.core.types import MocapFrame

T = TypeVar("T")


class Handoff(Generic[T]):
    """``put(value)`` runs ``step(value)`` at once; the task that owns the step waits in
    :meth:`quiet` for a period without input, or for the step's failure."""

    __slots__ = ("_mark_s", "_step", "_timer", "_waiter", "error")

    def __init__(self, step: Callable[[T], None]) -> None:
        self._step = step
        self.error: Exception | None = None   # the step's failure (no step after it)
        self._mark_s: float | None = None      # loop time of the last input or quiet return
        self._waiter: asyncio.Future[float] | None = None
        self._timer: asyncio.TimerHandle | None = None

    def put(self, value: T) -> None:
        self._mark_s = asyncio.get_running_loop().time()
        if self.error is not None:
            return
        try:
            self._step(value)
        except Exception as exc:  # noqa: BLE001 - raised by the owning task (quiet)
            self.error = exc
            w = self._waiter
            if w is not None and not w.done():
                w.set_result(math.nan)     # no mark: not quiet; quiet() raises the error

    async def quiet(self, period_s: float) -> None:
        """Return once ``period_s`` of loop time has passed with no input, counted from the
        last input or the previous return (as a wait for the next input with that timeout,
        restarted at every input, would time out); raise the step's failure.

        One timer a period and no wake-up of the waiting task until it is due: the timer is
        armed at the mark's deadline and, when inputs came meanwhile, armed again from its
        own callback at the newest one's (the task sleeps through)."""
        loop = asyncio.get_running_loop()
        if self._mark_s is None:
            self._mark_s = loop.time()
        while True:
            if self.error is not None:
                raise self.error
            mark = self._mark_s
            fut: asyncio.Future[float] = loop.create_future()
            self._waiter = fut
            self._timer = loop.call_at(mark + period_s, self._due, fut, mark, period_s)
            try:
                await fut
            finally:
                self._timer.cancel()
                self._waiter = None
            if self.error is None and self._mark_s == fut.result():   # no input since
                self._mark_s = loop.time()
                return

    def _due(self, fut: asyncio.Future[float], mark: float, period_s: float) -> None:
        """The timer: wake the task if no input came since ``mark``; else re-arm."""
        if fut.done():
            return
        if self._mark_s != mark and self.error is None:
            new = self._mark_s
            assert new is not None
            self._timer = asyncio.get_running_loop().call_at(new + period_s, self._due, fut,
                                                             new, period_s)
            return
        fut.set_result(mark)


class FrameHandoff(Handoff[MocapFrame]):
    """What :meth:`MocapSource.run` puts its frames into (it only calls ``put``): the frame
    into ``box``, through ``step``, then ``then()`` (the control step's turn), which is not
    the frame step's and whose failure is its own."""

    __slots__ = ("_box", "_then")

    def __init__(self, box: Mailbox[MocapFrame], step: Callable[[MocapFrame], None],
                 then: Callable[[], None] | None = None) -> None:
        super().__init__(step)
        self._box = box
        self._then = then

    def put(self, frame: MocapFrame) -> None:
        self._box.put(frame)
        Handoff.put(self, frame)
        if self._then is not None:
            self._then()

