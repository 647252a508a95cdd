"""The signal and task-failure paths of a flight, with real signals sent to this process while a
simulated flight runs (killing the mutants bench/mutation.py found alive in Flight.interrupt and
Flight.run; docs/safety.md, "Mutation testing")."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from mocapnav.config import Config
from mocapnav.core.supervisor import ExitReason
from mocapnav.core.events import Phase
from mocapnav.core.types import DroneMode
from mocapnav.mission import load_mission
from mocapnav.runtime.flight import Flight
from mocapnav.runtime.assembly import FlightOptions, FlightResult, fly, fly_simulated


def _mission(tmp_path: Path):
    m = tmp_path / "hold.yaml"
    m.write_text("name: hold\nwaypoints:\n  - {x_m: 0.5, y_m: 0, z_m: 1, hold_s: 30}\n",
                 encoding="utf-8")
    return load_mission(m)


def _fly_signalled(tmp_path: Path, sends: list[tuple[float, int]]) -> FlightResult:
    """A 30 s hold on the simulated clock; each (t_s, signum) is sent to this process then."""
    def on_start(flight: Flight) -> None:
        for t_s, signum in sends:
            flight.clock.call_at(t_s, os.kill, os.getpid(), signum)
    return fly_simulated(Config(), _mission(tmp_path), fast=True, seed=2, on_start=on_start)


@pytest.mark.parametrize("signum, reason, code", [(signal.SIGTERM, ExitReason.TERMINATED, 143),
                                                  (signal.SIGINT, ExitReason.INTERRUPTED, 130)])
def test_one_signal_in_the_air_lands_and_exits_with_its_code(
        tmp_path: Path, signum: int, reason: ExitReason, code: int) -> None:
    r = _fly_signalled(tmp_path, [(6.0, signum)])
    assert r.flight.interrupted == 1
    assert r.flight.reason is reason and r.exit_code == code
    assert r.sim.vehicle.mode is DroneMode.LANDED            # landed, motors not cut
    assert r.flight.supervisor.t_end_s < 20.0                # long before the 30 s hold ended


def test_a_second_signal_cuts_the_motors(tmp_path: Path) -> None:
    r = _fly_signalled(tmp_path, [(6.0, signal.SIGINT), (6.3, signal.SIGINT)])
    assert r.flight.interrupted == 2
    assert r.flight.reason is ExitReason.INTERRUPTED and r.exit_code == 130
    assert r.sim.vehicle.mode is DroneMode.EMERGENCY


def test_signal_handlers_are_removed_after_the_flight(tmp_path: Path) -> None:
    before = signal.getsignal(signal.SIGTERM)
    _fly_signalled(tmp_path, [])
    assert signal.getsignal(signal.SIGTERM) == before


@pytest.mark.parametrize("task", ["mocap", "estimate", "control", "output"])
def test_a_failed_task_is_named_and_an_essential_one_ends_the_flight(
        tmp_path: Path, task: str) -> None:
    async def fails(*_args: object) -> None:
        raise OSError("injected")

    def on_start(flight: Flight) -> None:
        if task == "mocap":
            flight.source.run = fails                    # type: ignore[method-assign]
        elif task == "output":
            flight.link.run = fails                      # type: ignore[method-assign]
        else:
            setattr(flight, f"_{task}_task", fails)
    r = fly_simulated(Config(), _mission(tmp_path), fast=True, seed=2, on_start=on_start)
    assert str(r.flight.failure) == f"flight task {task!r} failed: OSError: injected"
    assert r.exit_code == 1
    assert r.flight.supervisor._abort is ExitReason.TASK_FAILED   # the reason to be reported
    # ... and reported, even when the task that failed was one the supervisor needs to step
    assert r.flight.reason is ExitReason.TASK_FAILED
    assert r.summary()["reason"] == "task_failed"


@pytest.mark.parametrize("signum, code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_during_the_final_landing_keeps_its_exit_code(
        tmp_path: Path, signum: int, code: int) -> None:
    """The mission completed and the drone lands: the supervisor's reason stays 'completed',
    so only the flight's record of the signal (Flight.signalled) gives 143 or 130, not 0."""
    m = tmp_path / "short.yaml"
    m.write_text("name: short\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, hold_s: 1}\n"
                 "on_finish: land\n", encoding="utf-8")
    sent: list[float] = []

    def on_start(flight: Flight) -> None:
        def watch() -> None:
            if flight.supervisor.phase is Phase.LANDING and not sent:
                sent.append(flight.clock.now_s())
                os.kill(os.getpid(), signum)
            elif not sent:
                flight.clock.call_at(flight.clock.now_s() + 0.05, watch)
        watch()
    r = fly_simulated(Config(), load_mission(m), fast=True, seed=2, on_start=on_start)
    assert sent, "the flight never reached its landing"
    assert r.flight.interrupted == 1
    assert r.flight.reason is ExitReason.COMPLETED            # the mission's own end stands
    assert r.flight.signalled is not None and r.exit_code == code
    assert r.sim.vehicle.mode is DroneMode.LANDED


def test_a_failed_operator_task_is_named_and_the_flight_ends_on_the_ground(
        tmp_path: Path) -> None:
    """The pilot's task (it exists only with a device: here a joystick FIFO that never
    speaks) fails: the failure names 'operator'; the flight, still waiting for the pilot's
    take-off, ends with the task's reason, exit 1."""
    fifo = tmp_path / "js0"
    os.mkfifo(fifo)
    writer = os.open(fifo, os.O_RDWR | os.O_NONBLOCK)   # a writer before the reader opens

    async def fails(*_args: object) -> None:
        raise OSError("injected")

    def on_start(flight: Flight) -> None:
        flight._operator_task = fails                    # type: ignore[method-assign]
    try:
        r = fly(Config(), _mission(tmp_path), FlightOptions(fast=True, seed=2, joystick=fifo),
                on_start=on_start)
    finally:
        os.close(writer)
    assert str(r.flight.failure) == "flight task 'operator' failed: OSError: injected"
    assert r.flight.reason is ExitReason.TASK_FAILED and r.exit_code == 1
    assert r.sim.vehicle.mode is DroneMode.LANDED
