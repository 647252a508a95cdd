"""The virtual-time loop runs timers in order without waiting; mailboxes hand over only the
latest value."""

from __future__ import annotations

import asyncio
import time

from mocapnav.aio.clock import Clock, Ticker, VirtualTimeLoop
from mocapnav.aio.mailbox import Mailbox


def test_virtual_time_jumps_and_orders() -> None:
    order = []

    async def main() -> float:
        clock = Clock()

        async def sleeper(name: str, d: float) -> None:
            await asyncio.sleep(d)
            order.append((name, round(clock.now_s(), 6)))

        async with asyncio.TaskGroup() as tg:
            tg.create_task(sleeper("b", 3600.0))
            tg.create_task(sleeper("a", 10.0))
            async with asyncio.timeout(100.0):
                tg.create_task(sleeper("c", 50.0))
        return clock.now_s()

    wall = time.monotonic()
    with asyncio.Runner(loop_factory=VirtualTimeLoop) as r:
        end = r.run(main())
    assert time.monotonic() - wall < 2.0          # an hour of simulated time, at once
    assert order == [("a", 10.0), ("c", 50.0), ("b", 3600.0)]
    assert end == 3600.0


def test_ticker_is_drift_free() -> None:
    async def main() -> list[float]:
        clock = Clock()
        t = Ticker(clock, 0.03)
        return [round(await t.wait(), 9) for _ in range(100)]

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as r:
        ticks = r.run(main())
    assert ticks[-1] == round(100 * 0.03, 9)


def test_mailbox_latest_value_and_timeout() -> None:
    async def main() -> tuple:
        mb: Mailbox[int] = Mailbox("x")
        for i in range(5):
            mb.put(i)                              # a slow reader sees only the newest
        got_new = await mb.wait_newer(0)
        v1 = (mb.version, mb.value)
        timed_out = not await mb.wait_newer(mb.version, timeout_s=1.0)

        async def later() -> None:
            await asyncio.sleep(0.5)
            mb.put(42)

        task = asyncio.create_task(later())
        woke = await mb.wait_newer(mb.version, timeout_s=5.0)
        await task
        return got_new, v1, timed_out, woke, mb.value, len(mb._waiters)

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as r:
        got_new, v1, timed_out, woke, value, waiters = r.run(main())
    assert got_new and v1 == (5, 4)
    assert timed_out and woke and value == 42 and waiters == 0


def test_wake_if_wakes_only_for_an_accepted_value() -> None:
    """``wake_if`` is asked in ``put``: refused values leave the waiter asleep (no loop
    iteration), the first accepted one wakes it; a timeout with only refused values is False."""
    async def main() -> tuple:
        mb: Mailbox[int] = Mailbox("x")
        woken: list[float] = []
        loop = asyncio.get_running_loop()

        async def writer() -> None:
            for v in (1, 3, 5, 8, 9):
                await asyncio.sleep(0.1)
                mb.put(v)

        task = asyncio.create_task(writer())
        got = await mb.wait_newer(0, 5.0, lambda v: v % 2 == 0)
        woken.append(loop.time())
        value = mb.value
        await task
        refused_only = await mb.wait_newer(mb.version, 0.5, lambda v: v > 100)
        mb.put(7)   # nothing waits: the expired waiter is dropped
        return got, value, woken[0], refused_only, len(mb._waiters)

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as r:
        got, value, t_woken, refused_only, waiters = r.run(main())
    assert got and value == 8 and abs(t_woken - 0.4) < 1e-9
    assert not refused_only and waiters == 0


def test_a_mailbox_outliving_its_loop_still_times_out_on_the_next() -> None:
    """The shared timeout timer belongs to a loop: a box whose loop closed with the timer
    pending arms a new one on the next loop, instead of waiting for one that never fires."""
    mb: Mailbox[int] = Mailbox("x")

    async def first() -> None:
        asyncio.get_running_loop().create_task(mb.wait_newer(mb.version, 0.5))
        await asyncio.sleep(0)   # armed at t = 0.5 s; the loop ends at t = 0

    async def second() -> bool:
        return await mb.wait_newer(mb.version, 1.0)

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as r:
        r.run(first())
    with asyncio.Runner(loop_factory=VirtualTimeLoop) as r:
        assert r.run(asyncio.wait_for(second(), 10.0)) is False


def _timer_story() -> list[tuple[float, str]]:
    """Timers at equal and distinct instants, cancelled ones (more than half of over 100, so
    asyncio purges its heap), call_soon chains and task wake-ups: what ran, and when."""
    out: list[tuple[float, str]] = []

    async def main() -> None:
        loop = asyncio.get_running_loop()
        note = lambda what: out.append((loop.time(), what))   # noqa: E731
        for i in range(150):
            h = loop.call_at(0.5 + i * 0.01, note, f"cancelled {i}")
            if i % 3:
                h.cancel()
        for i in range(5):
            loop.call_at(0.2, note, f"same {i}")
            loop.call_at(0.1 * (5 - i), lambda i=i: loop.call_soon(note, f"soon {i}"))

        async def sleeper(n: int) -> None:
            for k in range(3):
                await asyncio.sleep(0.07 * n)
                note(f"task {n}.{k}")

        await asyncio.gather(*(sleeper(n) for n in (1, 2, 3)))
        await asyncio.sleep(2.0)

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
        runner.run(main())
    return out


def test_the_virtual_loop_runs_callbacks_in_asyncios_own_order(monkeypatch) -> None:
    """VirtualTimeLoop's inlined iteration against asyncio's _run_once on the same loop."""
    import mocapnav.aio.clock as clock_mod

    inlined = _timer_story()
    monkeypatch.setattr(clock_mod, "_INLINE_RUN_ONCE", False)
    assert inlined == _timer_story()
    assert len(inlined) == 5 + 5 + 9 + 50


def _failing_callback_report() -> dict:
    """What the loop's exception handler gets for a timer and a call_soon that raise."""
    reports: list[dict] = []

    def boom(x: int) -> None:
        raise ValueError(f"boom {x}")

    async def main() -> None:
        loop = asyncio.get_running_loop()
        loop.set_exception_handler(lambda _, ctx: reports.append(ctx))
        Clock().call_at(1.0, boom, 1)
        loop.call_soon(boom, 2)
        await asyncio.sleep(2.0)

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as r:
        r.run(main())
    return [(c["message"].split(" at ")[0], str(c["exception"]),
             isinstance(c["handle"], asyncio.TimerHandle), sorted(c)) for c in reports]


def test_a_raising_callback_is_reported_as_asyncio_reports_it(monkeypatch) -> None:
    import mocapnav.aio.clock as clock_mod

    inlined = _failing_callback_report()
    monkeypatch.setattr(clock_mod, "_INLINE_RUN_ONCE", False)
    assert inlined == _failing_callback_report()
    assert [r[1:3] for r in inlined] == [("boom 2", False), ("boom 1", True)]
    assert inlined[0][0].startswith("Exception in callback "
                                    "_failing_callback_report.<locals>.boom(")
    assert inlined[0][0].split(".boom")[1] == _asyncios_own_call_soon_message().split(".boom")[1]


def _asyncios_own_call_soon_message() -> str:
    """The message asyncio's own loop (not a virtual one) gives a raising ``call_soon``: its
    callback's arguments are shown up to Python 3.12 (``boom(2)``), only in debug mode from
    3.13 on (``boom()``)."""
    messages: list[str] = []

    def boom(x: int) -> None:
        raise ValueError(f"boom {x}")

    async def main() -> None:
        loop = asyncio.get_running_loop()
        loop.set_exception_handler(lambda _, ctx: messages.append(ctx["message"]))
        loop.call_soon(boom, 2)
        await asyncio.sleep(0.01)

    with asyncio.Runner() as r:
        r.run(main())
    assert len(messages) == 1
    return messages[0].split(" at ")[0]


def test_a_clock_started_with_its_loop_hands_timers_to_it() -> None:
    async def main() -> tuple:
        loop = asyncio.get_running_loop()
        clock = Clock()
        got: list[float] = []
        handle = clock.call_at(0.25, lambda: got.append(clock.now_s()))
        await asyncio.sleep(0.5)
        return clock.call_at == loop.call_at, handle.when(), got

    with asyncio.Runner(loop_factory=VirtualTimeLoop) as r:
        assert r.run(main()) == (True, 0.25, [0.25])
