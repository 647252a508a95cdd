"""runtime/handoff.py: the mocap task's frames go through the frame step at once, the estimate
task's coasting wait ends a coasting period after the last frame, and a failure of the frame
step is the estimate task's (an essential task: the flight ends, named)."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

import pytest

from helpers import run_virtual

from mocapnav.aio.mailbox import Mailbox
from mocapnav.config import Config
from mocapnav.core.supervisor import ExitReason
from mocapnav.core.types import MocapFrame
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import fly_simulated
from mocapnav.runtime.flight import Flight
from mocapnav.runtime.handoff import FrameHandoff


def _frame(n: int) -> MocapFrame:
    return MocapFrame(n * 0.01, n, ())


def test_each_frame_goes_into_the_mailbox_and_through_the_step_at_once() -> None:
    box: Mailbox[MocapFrame] = Mailbox("frames")
    stepped: list[tuple[int, int]] = []
    handoff = FrameHandoff(box, lambda f: stepped.append((f.frame_number, box.version)))

    async def main() -> None:
        for n in (1, 2, 3):
            handoff.put(_frame(n))
    run_virtual(main)
    assert stepped == [(1, 1), (2, 2), (3, 3)]   # the step sees the frame already in the box
    assert box.value == _frame(3)


def test_quiet_ends_a_period_after_the_last_frame_not_before() -> None:
    box: Mailbox[MocapFrame] = Mailbox("frames")
    handoff = FrameHandoff(box, lambda f: None)
    loop_times: list[float] = []

    async def frames() -> None:
        for n in range(1, 6):           # every 20 ms for 100 ms: never 30 ms without one
            await asyncio.sleep(0.02)
            handoff.put(_frame(n))

    async def main() -> None:
        loop = asyncio.get_running_loop()
        feeder = asyncio.create_task(frames())
        for _ in range(3):
            await handoff.quiet(0.03)
            loop_times.append(loop.time())
        await feeder
    run_virtual(main)
    # 30 ms after the last frame (at 100 ms), then every 30 ms from the previous return
    assert loop_times == pytest.approx([0.13, 0.16, 0.19], abs=1e-12)


class _Resumes:
    """Awaits ``aw``, counting how often the awaiting task is resumed inside it."""

    def __init__(self, aw: object) -> None:
        self.aw, self.n = aw, 0

    def __await__(self):  # type: ignore[no-untyped-def]
        gen = self.aw.__await__()  # type: ignore[attr-defined]
        value = None
        while True:
            try:
                item = gen.send(value)
            except StopIteration as stop:
                return stop.value
            value = yield item
            self.n += 1


def test_the_waiting_task_sleeps_through_the_inputs_until_it_is_due() -> None:
    """While inputs keep coming the timer re-arms itself; the task in quiet() is woken once,
    when the period has passed without one (not once a period)."""
    box: Mailbox[MocapFrame] = Mailbox("frames")
    handoff = FrameHandoff(box, lambda f: None)

    async def frames() -> None:
        for n in range(1, 101):          # every 10 ms for a second
            await asyncio.sleep(0.01)
            handoff.put(_frame(n))

    async def main() -> tuple[int, float]:
        feeder = asyncio.create_task(frames())
        waiting = _Resumes(handoff.quiet(0.03))
        await waiting
        t = asyncio.get_running_loop().time()
        await feeder
        return waiting.n, t
    resumes, t = run_virtual(main)
    assert t == pytest.approx(1.03, abs=1e-9) and resumes == 1


def test_a_failed_step_is_raised_by_quiet_and_no_step_runs_after_it() -> None:
    box: Mailbox[MocapFrame] = Mailbox("frames")
    calls: list[int] = []

    def step(f: MocapFrame) -> None:
        calls.append(f.frame_number)
        if f.frame_number == 2:
            raise ValueError("bad frame")

    handoff = FrameHandoff(box, step)

    async def main() -> BaseException | None:
        waiting = asyncio.create_task(handoff.quiet(10.0))
        await asyncio.sleep(0.001)
        for n in (1, 2, 3):
            handoff.put(_frame(n))      # the mocap task goes on: put never raises
        try:
            await waiting
        except ValueError as exc:
            return exc
        return None
    err = run_virtual(main)
    assert isinstance(err, ValueError) and str(err) == "bad frame"
    assert calls == [1, 2] and box.version == 3


def test_a_failing_frame_step_ends_the_flight_as_the_estimate_tasks_failure(
        tmp_path: Path) -> None:
    m = tmp_path / "hold.yaml"
    m.write_text("name: hold\nwaypoints:\n  - {x_m: 0.5, y_m: 0, z_m: 1, hold_s: 30}\n",
                 encoding="utf-8")

    def on_start(flight: Flight) -> None:
        step = flight._frame_step

        def failing(raw: MocapFrame | None) -> None:
            if raw is not None and raw.t_s > 5.0:
                raise OSError("injected")
            step(raw)
        flight._frame_step = failing             # type: ignore[method-assign]
    r = fly_simulated(Config(), load_mission(m), fast=True, seed=2, on_start=on_start)
    assert str(r.flight.failure) == "flight task 'estimate' failed: OSError: injected"
    assert r.exit_code == 1
    assert r.flight.supervisor._abort is ExitReason.TASK_FAILED
    assert r.flight.reason is ExitReason.TASK_FAILED


def _runner() -> str:
    """Where a step runs: the running task's name; outside a task, "natnet-command" when the
    NatNet source's reader of its command channel called it (``DatagramChannel.each`` hands it
    every datagram in the sender's ``send``: no wake-up of that task per frame), else "?"."""
    task = asyncio.current_task()
    if task is not None:
        return task.get_name()
    f = sys._getframe(1)
    while f is not None:
        if f.f_code.co_name == "_on_datagram" and f.f_locals.get("multicast") is False \
                and type(f.f_locals.get("self")).__name__ == "NatNetSource":
            return "natnet-command"
        f = f.f_back
    return "?"


def test_each_estimate_is_stepped_by_the_control_at_once_in_the_task_that_made_it(
        tmp_path: Path) -> None:
    """The control step runs for every new estimate, once, right after the step that made it:
    in the mocap task for a frame's, in the estimate task for a coasted one (here 0.3 s
    without a pose); the control task itself steps only when no estimate came for its idle
    period."""
    m = tmp_path / "hop.yaml"
    m.write_text("name: hop\nwaypoints:\n  - {x_m: 0.5, y_m: 0, z_m: 1, hold_s: 1}\n",
                 encoding="utf-8")
    steps: list[tuple[str, int, int]] = []

    def on_start(flight: Flight) -> None:
        step, run = flight._control_step, flight.source.run

        class Blind:                              # 0.3 s without a frame: coasting
            def __init__(self, out: FrameHandoff) -> None:
                self.out = out

            def put(self, frame: MocapFrame) -> None:
                if not 3.0 < frame.t_s < 3.3:
                    self.out.put(frame)

        def recorded(arg: None) -> None:
            steps.append((_runner(), flight.estimates.version, flight.frames.version))
            step(arg)
        flight._control_step = recorded            # type: ignore[method-assign]
        flight.source.run = lambda out: run(Blind(out))   # type: ignore[method-assign]
    r = fly_simulated(Config(), load_mission(m), fast=True, seed=1, on_start=on_start)
    assert r.flight.reason is ExitReason.COMPLETED
    by_mocap = [s for s in steps if s[0] == "natnet-command"]   # the NatNet source's reader
    assert len(by_mocap) > 1000
    tail = by_mocap[-100:]                         # after the gap: a frame, an estimate
    assert len({frames - est for _, est, frames in tail}) == 1
    assert [f for _, _, f in tail] == list(range(tail[0][2], tail[0][2] + 100))
    coasted = [v for name, v, _ in steps if name == "estimate"]
    assert 3 <= len(coasted) <= 30                  # the coasted estimates of the gap
    assert {name for name, _, _ in steps} <= {"natnet-command", "estimate", "control"}
    versions = [v for name, v, _ in steps if name != "control"]
    assert versions == list(range(1, r.flight.estimates.version + 1))   # each once, in order
    idle = [v for name, v, _ in steps if name == "control"]   # no estimate for 50 ms:
    assert idle and set(idle) <= set(versions)                 # the newest one stepped again


def test_a_failing_control_step_ends_the_flight_as_the_control_tasks_failure(
        tmp_path: Path) -> None:
    m = tmp_path / "hold.yaml"
    m.write_text("name: hold\nwaypoints:\n  - {x_m: 0.5, y_m: 0, z_m: 1, hold_s: 30}\n",
                 encoding="utf-8")
    failed_in: list[str] = []

    def on_start(flight: Flight) -> None:
        step = flight._control_step

        def failing(arg: None) -> None:
            if flight.clock.now_s() > 5.0:
                failed_in.append(_runner())
                raise OSError("injected")
            step(arg)
        flight._control_step = failing             # type: ignore[method-assign]
    r = fly_simulated(Config(), load_mission(m), fast=True, seed=2, on_start=on_start)
    assert failed_in == ["natnet-command"]         # raised once, in the mocap task ...
    assert str(r.flight.failure) == "flight task 'control' failed: OSError: injected"
    assert r.exit_code == 1                        # ... the control task's failure
