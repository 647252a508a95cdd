"""One clock for the whole daemon: the event loop's own time.

Every task reads time from :class:`Clock` and waits with ``asyncio.sleep``/``asyncio.timeout``,
so the same code runs on the wall clock (a normal event loop) or on a simulated clock
(:class:`VirtualTimeLoop`): a loop whose ``time()`` is virtual and which, when every task is
waiting for a timer, jumps straight to the next deadline instead of sleeping. Real file
descriptors (the signal wake-up pipe, sockets) are still polled without blocking, so Ctrl-C
works in both modes.
"""

from __future__ import annotations

import asyncio
import contextvars
import heapq
import selectors
import sys
from asyncio import base_events as _base
from asyncio.events import TimerHandle as _AsyncioTimerHandle
from collections.abc import Callable
from typing import Any


_INLINE_RUN_ONCE = (3, 11) <= sys.version_info[:2] <= (3, 13)
"""The asyncio versions whose ``_run_once`` :meth:`VirtualTimeLoop._run_once` follows (any
other runs asyncio's own, through the virtual selector)."""

REAL_POLL_EVERY = 64
"""The real file descriptors (the signal wake-up pipe, sockets) are polled on every 64th loop
iteration, whether callbacks are ready or the virtual clock jumps: one ``epoll`` call per
iteration (or per jump, two a mocap frame) was a tenth of a simulated flight's time, and a
Ctrl-C still lands within a millisecond of wall time."""


class _VirtualSelector(selectors.BaseSelector):
    """Delegates registration to a real selector; turns blocking waits into time jumps."""

    def __init__(self, loop: VirtualTimeLoop) -> None:
        self._real = selectors.DefaultSelector()
        self._loop = loop
        self._skipped = 0

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        if timeout is None:
            # nothing scheduled at all: only outside I/O can make progress; wait for it
            self._skipped = 0
            return self._real.select(None)
        self._skipped += 1
        if self._skipped >= REAL_POLL_EVERY:
            self._skipped = 0
            ready = self._real.select(0)
            if ready:
                return ready
        if timeout > 0.0:
            self._loop.advance_to_next_timer(timeout)
        return []

    def close(self) -> None:
        self._real.close()

    def get_map(self) -> Any:
        return self._real.get_map()


class _TimerHandle(_AsyncioTimerHandle):
    """asyncio's TimerHandle, its fields set by :meth:`VirtualTimeLoop.call_at` itself
    (asyncio's ``__init__`` runs two more and asks the loop for its debug flag: this loop
    builds these only out of debug mode, where that flag is False and no traceback is kept;
    an ``__init__`` of its own was a Python call per timer)."""

    __slots__ = ()


_new_handle = object.__new__
_copy_context = contextvars.copy_context


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An event loop on simulated time, as fast as the machine allows.

    Use only with in-memory peers: a socket that would deliver data "later" in wall time is
    not waited for while timers are pending."""

    def __init__(self) -> None:
        self._virtual_time_s = 0.0
        self._inline = False   # (BaseEventLoop.__init__ may call_at: asyncio's heap first)
        super().__init__(selector=_VirtualSelector(self))
        self._inline = _INLINE_RUN_ONCE and not self._debug
        """This loop's own iteration (:meth:`_run_once`) and timer heap (:meth:`call_at`),
        chosen once: debug mode at construction (or another asyncio) runs asyncio's."""

    def time(self) -> float:
        return self._virtual_time_s

    def call_at(self, when: float, callback: Callable[..., object], *args: Any,
                context: Any = None) -> asyncio.TimerHandle:
        """asyncio's ``call_at``, the timer kept in the heap as ``(when, handle)``: heapq
        compares the floats in C, where a handle's ``__lt__`` is a Python call (two to three
        per push and per pop). The pops come in the same order: for equal ``when`` both
        comparisons are False (the tuple's falls through to the handles', which compare their
        equal ``when``), so the heap takes the same shape."""
        if not self._inline:
            return super().call_at(when, callback, *args, context=context)
        if when is None:
            raise TypeError("when cannot be None")
        if self._closed:  # type: ignore[attr-defined]   # _check_closed, inline
            raise RuntimeError("Event loop is closed")
        timer = _new_handle(_TimerHandle)
        timer._context = _copy_context() if context is None else context
        timer._loop = self
        timer._callback = callback
        timer._args = args
        timer._cancelled = False
        timer._repr = None
        timer._source_traceback = None
        timer._when = when
        heapq.heappush(self._scheduled, (when, timer))  # type: ignore[attr-defined]
        timer._scheduled = True
        return timer

    def _run_once(self) -> None:
        """Loop iterations, each as asyncio's ``BaseEventLoop._run_once`` (3.11) runs it, step
        for step and in the same order (cancelled timers dropped, the wait, the due timers to
        the ready queue, the ready callbacks run), with the virtual selector's wait inlined:
        jump to the earliest timer's deadline, poll the real descriptors every
        ``REAL_POLL_EVERY``-th time. ``run_forever`` calls this until the loop is stopping;
        here the iterations follow one another until then without returning to it (the same
        iterations; one call and one set-up of these names a flight rather than an
        iteration). Debug mode runs asyncio's own (its slow-callback report)."""
        if not self._inline:
            super()._run_once()  # type: ignore[misc]
            return
        ready = self._ready  # type: ignore[attr-defined]
        sel = self._selector  # type: ignore[attr-defined]
        real_select = sel._real.select
        popleft = ready.popleft
        heappop = heapq.heappop
        resolution = self._clock_resolution  # type: ignore[attr-defined]
        min_handles = _base._MIN_SCHEDULED_TIMER_HANDLES
        min_fraction = _base._MIN_CANCELLED_TIMER_HANDLES_FRACTION
        while True:
            sched = self._scheduled  # type: ignore[attr-defined]
            n = len(sched)
            if n > min_handles and self._timer_cancelled_count / n > min_fraction:  # type: ignore[attr-defined]
                kept = []
                for entry in sched:
                    if entry[1]._cancelled:
                        entry[1]._scheduled = False
                    else:
                        kept.append(entry)
                heapq.heapify(kept)
                self._scheduled = sched = kept  # type: ignore[attr-defined]
                self._timer_cancelled_count = 0  # type: ignore[attr-defined]
            else:
                while sched and sched[0][1]._cancelled:
                    self._timer_cancelled_count -= 1  # type: ignore[attr-defined]
                    heappop(sched)[1]._scheduled = False
            if ready or self._stopping or sched:  # type: ignore[attr-defined]
                # the selector's wait with a timeout (0 when callbacks are ready)
                sel._skipped += 1
                events = None
                if sel._skipped >= REAL_POLL_EVERY:
                    sel._skipped = 0
                    events = real_select(0)
                if not events and not (ready or self._stopping):  # type: ignore[attr-defined]
                    when = sched[0][0]
                    if when > self._virtual_time_s:
                        self._virtual_time_s = when   # jump exactly to the deadline
                    # else a timer due now (its wait 0): asyncio's max(0, when - now) adds
                    # nothing
            else:
                events = sel.select(None)   # nothing scheduled: only outside I/O can move on
            if events:
                self._process_events(events)  # type: ignore[attr-defined]
            end_time = self._virtual_time_s + resolution
            while sched:
                if sched[0][0] >= end_time:
                    break
                handle = heappop(sched)[1]
                handle._scheduled = False
                ready.append(handle)
            for _ in range(len(ready)):
                handle = popleft()
                if not handle._cancelled:
                    handle._run()
            handle = None  # (asyncio's: breaks a cycle when a callback raised)
            if self._stopping:  # type: ignore[attr-defined]
                return   # as run_forever would stop after this iteration

    def advance(self, dt_s: float) -> None:
        self._virtual_time_s += dt_s

    def advance_to_next_timer(self, timeout_s: float) -> None:
        """Jump exactly to the earliest timer's deadline (not now + timeout: a sum of floats
        depends on the path taken, and replay must reach the same instants bit for bit).

        The deadline is read from the loop's own timer heap (``BaseEventLoop._scheduled``,
        which asyncio has just cleared of cancelled timers at its head before asking the
        selector to wait): a second heap of every timer, kept beside it, cost a push and a pop
        per timer."""
        heap = self._scheduled  # type: ignore[attr-defined]
        if heap and heap[0].when() > self._virtual_time_s:
            self._virtual_time_s = heap[0].when()
            return
        self._virtual_time_s += timeout_s


class Clock:
    """Seconds since the flight started, on the running loop's time base."""

    def __init__(self, loop: asyncio.AbstractEventLoop | None = None) -> None:
        self._loop = loop or asyncio.get_running_loop()
        self._t0 = self._loop.time()
        if type(self._loop) is VirtualTimeLoop:
            # the same difference without the loop's time() call (read tens of times a frame)
            virtual, t0 = self._loop, self._t0
            self.now_s = lambda: virtual._virtual_time_s - t0  # type: ignore[method-assign]
            if t0 == 0.0:
                # a clock started with its loop: its seconds are the loop's (0.0 + t is t),
                # so timers go to the loop's call_at without this one's call
                self.call_at = virtual.call_at  # type: ignore[method-assign]

    def now_s(self) -> float:
        return self._loop.time() - self._t0

    def call_at(self, t_s: float, callback: Callable[..., object], *args: object
                ) -> asyncio.TimerHandle:
        """Call ``callback(*args)`` from the loop at clock time ``t_s`` (a plain timer: no task
        wakes up for it, which halves a periodic peer's loop iterations)."""
        return self._loop.call_at(self._t0 + t_s, callback, *args)

    async def sleep_until(self, t_s: float) -> None:
        delay = t_s - self.now_s()
        await asyncio.sleep(delay if delay > 0.0 else 0)


class Ticker:
    """Drift-free periodic wake-ups: the n-th tick is at ``start + n * period``; a late tick
    skips the missed ones instead of bunching them."""

    def __init__(self, clock: Clock, period_s: float) -> None:
        self.clock = clock
        self.period_s = period_s
        self._next_s = clock.now_s() + period_s

    async def wait(self) -> float:
        await self.clock.sleep_until(self._next_s)
        now = self.clock.now_s()
        self._next_s += self.period_s
        if self._next_s <= now:
            self._next_s = now + self.period_s
        return now
