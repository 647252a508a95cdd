"""runtime/handoff.py: the mocap task's frames go through the frame step at once, the estimate
task's coasting wait ends a coasting period after the last frame, and a failure of the frame
step is the estimate task's (an essential task: the flight ends, named)."""

from __future__ import annotations

import asyncio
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
