"""The pilot flies the simulated drone through a joystick: a FIFO fed real js_event records on
the simulated clock stands in for /dev/input/js0, read by the same reader a flight uses."""

from __future__ import annotations

import asyncio
import os
from pathlib import Path

import numpy as np
import pytest

from mocapnav.analysis.metrics import truth_arrays
from mocapnav.codecs.joystick import encode_js_event
from mocapnav.config import Config
from mocapnav.core.supervisor import EventKind, ExitReason
from mocapnav.core.types import DroneMode, LinkAction
from mocapnav.mission import load_mission
from mocapnav.runtime.flight import Flight
from mocapnav.runtime.assembly import FlightOptions, fly


def _button(n_printed: int, down: bool) -> bytes:
    return encode_js_event(0, 1 if down else 0, "button", n_printed - 1)


def _axis(number: int, value: int) -> bytes:
    return encode_js_event(0, value, "axis", number)


def _fly(tmp_path: Path, script, hold_s: float = 30.0, takeoff: bool = True,
         x_m: float = 0.0):
    """Fly a hold mission with a FIFO joystick; ``script(write, sleep_until, flight)`` plays
    the pilot (times on the flight's clock), the hold point ``x_m`` ahead. With a joystick
    the drone waits for the pilot's take-off: ``takeoff`` presses 6+9 at 1.5 s (after the
    1 s preflight)."""
    fifo = tmp_path / "js0"
    os.mkfifo(fifo)
    writer = os.open(fifo, os.O_RDWR | os.O_NONBLOCK)   # a writer before the reader opens
    closed = []

    def on_start(flight: Flight) -> None:
        async def pilot() -> None:
            def write(data: bytes) -> None:
                os.write(writer, data)

            def unplug() -> None:
                os.close(writer)
                closed.append(True)

            if takeoff:
                await flight.clock.sleep_until(1.5)
                write(_button(6, True) + _button(9, True) + _button(9, False)
                      + _button(6, False))
            await script(write, flight.clock.sleep_until, flight, unplug)
            await asyncio.Event().wait()

        flight.extra_tasks["pilot"] = pilot

    m = tmp_path / "hold.yaml"
    m.write_text(f"name: hold\nwaypoints:\n  - {{x_m: {x_m}, y_m: 0, z_m: 1, hold_s: {hold_s}}}\n",
                 encoding="utf-8")
    try:
        return fly(Config(), load_mission(m), FlightOptions(fast=True, seed=1, joystick=fifo),
                   on_start=on_start)
    finally:
        if not closed:
            os.close(writer)


def test_manual_stick_moves_the_drone_and_autonomous_brings_it_back(tmp_path: Path) -> None:
    async def script(write, until, flight, unplug) -> None:
        await until(8.0)
        write(_button(1, True) + _button(1, False))           # trigger: manual
        write(_axis(1, -32767))                               # stick fully forward
        await until(10.0)
        write(_axis(1, 0))
        await until(12.0)
        flight.snapshot_x_manual = flight.estimates.value.p_w_m[0]
        write(_button(3, True) + _button(3, False))           # back to the mission
        await until(20.0)
        write(_button(6, True) + _button(12, True))           # 6 held + 12: land

    r = _fly(tmp_path, script)
    sup = r.flight.supervisor
    modes = [e.detail for e in sup.events if e.kind is EventKind.CONTROL_MODE]
    assert modes == ["manual", "autonomous"]
    assert r.flight.snapshot_x_manual > 0.4                  # the stick flew it forward
    tr = truth_arrays(r.sim)
    t_land = next(e.t_s for e in sup.events if e.phase is not None
                  and e.phase.value == "landing")
    back = tr["p_w_m"][(tr["t_s"] > 18.0) & (tr["t_s"] < t_land)]
    assert np.max(np.abs(back[:, 0])) < 0.15                 # the mission pulled it back
    assert sup.reason is ExitReason.OPERATOR_LAND and 20.0 <= t_land < 20.5
    assert r.summary()["final_state"] == "landed"


def test_unplugging_the_joystick_in_manual_mode_leaves_it_hovering(tmp_path: Path) -> None:
    async def script(write, until, flight, unplug) -> None:
        await until(8.0)
        write(_button(1, True) + _button(1, False))
        write(_axis(0, 20000))                                # stick right
        await until(8.5)
        unplug()
        await until(12.0)
        flight.commands_after_unplug = flight.commands.value

    r = _fly(tmp_path, script, hold_s=8.0)
    sup = r.flight.supervisor
    assert any(e.kind is EventKind.WARNING and "lost" in e.detail for e in sup.events)
    assert r.flight.commands_after_unplug.action is LinkAction.HOVER
    assert sup.manual and not sup.operator_connected


def test_the_emergency_button_stops_the_motors(tmp_path: Path) -> None:
    async def script(write, until, flight, unplug) -> None:
        await until(8.0)
        write(_button(2, True))

    r = _fly(tmp_path, script)
    assert r.flight.supervisor.reason is ExitReason.OPERATOR_STOP
    assert r.sim.vehicle.mode is DroneMode.EMERGENCY


def test_without_the_pilots_take_off_the_drone_waits(tmp_path: Path) -> None:
    async def script(write, until, flight, unplug) -> None:
        await until(6.0)
        flight.phase_at_6 = flight.supervisor.phase
        write(_button(6, True) + _button(12, True))           # land: ends the wait

    r = _fly(tmp_path, script, takeoff=False)
    assert r.flight.phase_at_6.value == "wait_pose" and r.flight.supervisor.t_takeoff_s is None


@pytest.mark.parametrize("combo", [(6, 9)])
def test_take_off_combo_starts_the_flight(tmp_path: Path, combo) -> None:
    async def script(write, until, flight, unplug) -> None:
        await until(0.5)
        write(_button(combo[0], True) + _button(combo[1], True))
        await until(9.0)
        write(_button(6, False) + _button(9, False) + _button(6, True) + _button(12, True))

    r = _fly(tmp_path, script, takeoff=False)
    kinds = [(e.kind, e.detail) for e in r.flight.supervisor.events]
    assert (EventKind.OPERATOR, "take off") in kinds
    assert r.flight.supervisor.t_takeoff_s >= 1.0          # after the preflight
    assert r.summary()["final_state"] == "landed"


def test_the_dashboards_keys_fly_it_too(tmp_path: Path) -> None:
    """The keyboard reader over a pty (the dashboard's terminal): m takes over, w nudges it
    forward, o hands back to the mission, space stops the motors; the terminal is restored."""
    import termios

    from mocapnav.operator.keyboard import KeyboardReader

    master, slave = os.openpty()
    before = termios.tcgetattr(slave)

    def on_start(flight: Flight) -> None:
        flight.operators.append(KeyboardReader(stdin=slave, clock=flight.clock))

        async def typist() -> None:
            await flight.clock.sleep_until(7.0)
            os.write(master, b"m")
            for k in range(12):                                   # hold w for 1.2 s
                await flight.clock.sleep_until(7.1 + 0.1 * k)
                os.write(master, b"w")
            await flight.clock.sleep_until(9.0)
            flight.x_manual = flight.estimates.value.p_w_m[0]
            os.write(master, b"o")
            await flight.clock.sleep_until(14.0)
            os.write(master, b" ")
            await asyncio.Event().wait()

        flight.extra_tasks["typist"] = typist

    m = tmp_path / "hold.yaml"
    m.write_text("name: hold\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1, hold_s: 30}\n",
                 encoding="utf-8")
    try:
        r = fly(Config(), load_mission(m), FlightOptions(fast=True, seed=1), on_start=on_start)
        after = termios.tcgetattr(slave)
    finally:
        os.close(master)
        os.close(slave)
    sup = r.flight.supervisor
    assert [e.detail for e in sup.events if e.kind is EventKind.CONTROL_MODE] == \
        ["manual", "autonomous"]
    assert r.flight.x_manual > 0.3                             # the keys flew it forward
    assert sup.reason is ExitReason.OPERATOR_STOP
    assert after == before                                     # the terminal restored


def test_a_sideways_manual_flight_handed_back_while_moving_resumes_without_an_alarm(
        tmp_path: Path) -> None:
    """The pilot takes over on the first leg, 0.1 m into it, flies sideways and hands back at
    once, the drone still sliding across: the heading check re-arms at the hand-back, waits out
    that slide, and judges the way back toward the waypoint (issue 18: the alarm used to land
    the drone here, judging the sideways flight against the mission's direction)."""
    async def script(write, until, flight, unplug) -> None:
        await until(5.2)
        write(_button(1, True) + _button(1, False))           # trigger: manual
        write(_axis(0, 32767))                                # stick fully right
        await until(7.0)
        write(_axis(0, 0) + _button(3, True) + _button(3, False))   # centred, back at once
        await until(20.0)
        write(_button(6, True) + _button(12, True))           # 6 held + 12: land

    r = _fly(tmp_path, script, x_m=1.5)
    sup = r.flight.supervisor
    modes = [e.detail for e in sup.events if e.kind is EventKind.CONTROL_MODE]
    assert modes == ["manual", "autonomous"]
    tr = truth_arrays(r.sim)
    at_back = tr["p_w_m"][tr["t_s"] <= 7.0][-1]
    assert abs(at_back[1]) > 0.4 and at_back[0] < 0.6         # it flew sideways
    assert sup.reason is ExitReason.OPERATOR_LAND, sup.problem
    assert sup._heading is not None and sup._heading.done    # the way back was judged
    back = tr["p_w_m"][(tr["t_s"] > 18.0) & (tr["t_s"] < 20.0)]
    assert np.max(np.abs(back[:, :2] - (1.5, 0.0))) < 0.15   # the mission took it there
