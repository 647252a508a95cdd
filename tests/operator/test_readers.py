"""Joystick and keyboard readers over real file descriptors, no device needed: a FIFO fed real
``js_event`` records stands in for ``/dev/input/js0``, a pty for the dashboard's terminal."""

from __future__ import annotations

import asyncio
import errno
import io
import os
import termios
from collections.abc import Coroutine
from pathlib import Path
from typing import Any

import pytest

from mocapnav.aio.mailbox import Mailbox
from mocapnav.codecs.joystick import encode_js_event
from mocapnav.core.pilot import KeyboardMapping, OperatorRequest
from mocapnav.core.types import ZERO_COMMAND
from mocapnav.operator import (
    JoystickReader,
    KeyboardReader,
    KeyboardStatus,
    OperatorInput,
    ReaderStatus,
    show,
    terminal_mode,
)

R = OperatorRequest
FULL = 32767
WAIT_S = 5.0        # generous: the machine may be busy; a passing test never waits this long


def press(button: int, init: bool = False, t: int = 0) -> bytes:
    return encode_js_event(t, 1, "button", button - 1, init)


def release(button: int) -> bytes:
    return encode_js_event(0, 0, "button", button - 1)


def axis(number: int, value: int, init: bool = False) -> bytes:
    return encode_js_event(0, value, "axis", number, init)


INIT_BURST = b"".join([*(encode_js_event(0, 0, "button", b, True) for b in range(12)),
                       *(axis(a, 0, init=True) for a in range(6))])


def run(coro: Coroutine[Any, Any, Any]) -> Any:
    return asyncio.run(asyncio.wait_for(coro, 4 * WAIT_S))


async def newer(box: Mailbox[OperatorInput], seen: int) -> OperatorInput:
    assert await box.wait_newer(seen, WAIT_S), f"nothing newer than version {seen}"
    assert box.value is not None
    return box.value


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "js0"
    os.mkfifo(path)
    return path


def open_writer(path: Path) -> int:
    # O_RDWR never blocks on a FIFO and keeps it open before the reader comes; closing it is
    # the end of file the reader sees
    return os.open(path, os.O_RDWR)


# ---------------------------------------------------------------------------------------------
# Joystick


def test_joystick_requests_and_twist_arrive_then_eof_ends_quietly(fifo: Path) -> None:
    async def main() -> None:
        w = open_writer(fifo)
        os.write(w, INIT_BURST)
        box: Mailbox[OperatorInput] = Mailbox("joystick")
        reader = JoystickReader(fifo)
        task = asyncio.create_task(reader.run(box))

        v = await newer(box, 0)
        assert v.connected and v.requests == () and v.twist_b == ZERO_COMMAND
        assert v.device == str(fifo)

        os.write(w, press(6) + press(9))                 # 6 held, then 9
        v = await newer(box, box.version)
        assert v.requests == (R.TAKEOFF,) and v.request_seq == 1
        assert reader.stats.events == len(INIT_BURST) // 8 + 2

        seen = box.version
        os.write(w, axis(1, -FULL))                      # stick forward
        v = await newer(box, seen)
        assert v.requests == ()
        assert v.twist_b.v_b_mps == pytest.approx((0.5, 0.0, 0.0))

        seen = box.version
        os.write(w, press(2))                             # thumb: emergency
        v = await newer(box, seen)
        assert v.requests == (R.EMERGENCY,) and v.request_seq == 2
        assert v.twist_b.v_b_mps[0] == pytest.approx(0.5)

        seen = box.version
        os.write(w, press(9))                             # 9 alone: no change, no value
        await asyncio.sleep(0.05)
        assert box.version == seen

        fifo.unlink()                                     # the device node disappears ...
        os.close(w)                                       # ... and its writer is gone
        v = await newer(box, seen)
        assert not v.connected and v.requests == () and v.twist_b == ZERO_COMMAND
        assert v.request_seq == 2
        await task                                        # ended, without raising
        assert reader.status is ReaderStatus.LOST
        assert "end of file" in (reader.lost_reason or "")
        assert box.version == seen + 1                    # connected=False published once
        assert reader.stats.errors == 0

    run(main())


def test_joystick_records_split_across_writes(fifo: Path) -> None:
    async def main() -> None:
        w = open_writer(fifo)
        box: Mailbox[OperatorInput] = Mailbox("joystick")
        task = asyncio.create_task(JoystickReader(fifo).run(box))
        await newer(box, 0)
        data = press(1)
        for i in range(len(data)):                        # byte by byte, a read for each
            os.write(w, data[i:i + 1])
            await asyncio.sleep(0.005)
        v = await newer(box, 1)
        assert v.requests == (R.MANUAL,)
        os.close(w)
        await task

    run(main())


def test_joystick_skips_records_of_unknown_type(fifo: Path) -> None:
    async def main() -> None:
        w = open_writer(fifo)
        box: Mailbox[OperatorInput] = Mailbox("joystick")
        reader = JoystickReader(fifo)
        task = asyncio.create_task(reader.run(box))
        await newer(box, 0)
        bad = (0).to_bytes(4, "little") + (0).to_bytes(2, "little") + bytes([0x04, 0])
        os.write(w, bad + press(3))
        v = await newer(box, 1)
        assert v.requests == (R.AUTONOMOUS,)
        assert reader.stats.errors == 1 and "0x04" in (reader.last_error or "")
        assert reader.status is ReaderStatus.RUNNING
        os.close(w)
        await task

    run(main())


class UnpluggedReader(JoystickReader):
    """The kernel's answer to a read once the stick is pulled out: ENODEV."""

    def _read(self, fd: int) -> bytes:
        raise OSError(errno.ENODEV, os.strerror(errno.ENODEV))


def test_joystick_unplugged_publishes_disconnected_once(fifo: Path) -> None:
    async def main() -> None:
        w = open_writer(fifo)
        box: Mailbox[OperatorInput] = Mailbox("joystick")
        reader = UnpluggedReader(fifo)
        task = asyncio.create_task(reader.run(box))
        await newer(box, 0)
        os.write(w, press(1))                             # makes the fd readable
        v = await newer(box, 1)
        assert not v.connected and v.twist_b == ZERO_COMMAND
        await task
        assert reader.status is ReaderStatus.LOST
        assert "ENODEV" in (reader.lost_reason or "")
        assert reader.stats.errors == 1 and box.version == 2
        os.close(w)

    run(main())


def test_joystick_missing_device_publishes_disconnected(tmp_path: Path) -> None:
    async def main() -> None:
        box: Mailbox[OperatorInput] = Mailbox("joystick")
        reader = JoystickReader(tmp_path / "js9")
        await reader.run(box)
        assert box.version == 1 and box.value is not None and not box.value.connected
        assert reader.status is ReaderStatus.LOST
        assert "cannot open" in (reader.lost_reason or "")

    run(main())


def test_joystick_cancel_propagates_and_stop_ends_quietly(fifo: Path) -> None:
    async def main() -> None:
        w = open_writer(fifo)
        box: Mailbox[OperatorInput] = Mailbox("joystick")
        reader = JoystickReader(fifo)
        task = asyncio.create_task(reader.run(box))
        await newer(box, 0)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert reader.status is ReaderStatus.STOPPED and box.version == 1

        again = JoystickReader(fifo)
        task = asyncio.create_task(again.run(box))
        await newer(box, 1)
        again.stop()
        await task
        assert again.status is ReaderStatus.STOPPED and box.version == 2
        os.close(w)

    run(main())


def test_joystick_reader_never_blocks_the_loop(fifo: Path) -> None:
    async def main() -> None:
        w = open_writer(fifo)
        box: Mailbox[OperatorInput] = Mailbox("joystick")
        task = asyncio.create_task(JoystickReader(fifo).run(box))
        ticks = 0
        for _ in range(10):                               # no data: other tasks still run
            await asyncio.sleep(0.001)
            ticks += 1
        assert ticks == 10 and not task.done()
        os.close(w)
        await task

    run(main())


def test_show_prints_events_and_stops_after_count(fifo: Path) -> None:
    async def main() -> None:
        w = open_writer(fifo)
        os.write(w, press(6, t=10) + press(9, t=20) + axis(1, -FULL) + press(2))
        out = io.StringIO()
        assert await show(fifo, out=out, count=3) == 0
        lines = out.getvalue().splitlines()
        assert len(lines) == 3
        assert "button   6" in lines[0] and "pressed" in lines[0] and "request" not in lines[0]
        assert "request: TAKEOFF" in lines[1]
        assert "axis     1" in lines[2] and "x=+0.50" in lines[2]
        os.close(w)

    run(main())


def test_show_exits_with_a_message_when_the_device_is_lost(fifo: Path,
                                                           tmp_path: Path) -> None:
    async def main() -> None:
        w = open_writer(fifo)
        os.write(w, press(2))
        out = io.StringIO()
        task = asyncio.create_task(show(fifo, out=out))
        while not out.getvalue():                 # (the last close would drop the data)
            await asyncio.sleep(0.002)
        os.close(w)
        assert await task == 1
        lines = out.getvalue().splitlines()
        assert "request: EMERGENCY" in lines[0]
        assert lines[-1].startswith("joystick lost after 1 events") and "end of file" in lines[-1]

        out = io.StringIO()
        assert await show(tmp_path / "nothing", out=out) == 1
        assert "cannot open" in out.getvalue()

    run(main())


# ---------------------------------------------------------------------------------------------
# Keyboard


@pytest.fixture
def pty() -> Any:
    master, slave = os.openpty()
    yield master, slave
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def test_keyboard_over_a_pty_gets_keys_and_restores_the_terminal_on_cancel(pty: Any) -> None:
    master, slave = pty
    before = termios.tcgetattr(slave)

    async def main() -> None:
        box: Mailbox[OperatorInput] = Mailbox("keyboard")
        reader = KeyboardReader(slave, KeyboardMapping(hold_s=0.05))
        task = asyncio.create_task(reader.run(box))
        v = await newer(box, 0)
        assert v.connected and v.device == "keyboard" and v.twist_b == ZERO_COMMAND
        lflag = termios.tcgetattr(slave)[3]
        assert not lflag & (termios.ICANON | termios.ECHO)     # cbreak while running
        assert lflag & termios.ISIG                            # Ctrl-C still interrupts

        os.write(master, b"t")
        v = await newer(box, 1)
        assert v.requests == (R.TAKEOFF,) and v.request_seq == 1

        os.write(master, b"w")
        v = await newer(box, 2)
        assert v.requests == () and v.twist_b.v_b_mps == pytest.approx((0.125, 0.0, 0.0))
        v = await newer(box, 3)                                # no key for hold_s: zero
        assert v.twist_b == ZERO_COMMAND and v.requests == ()

        os.write(master, b"\x1b[A ")                           # up arrow ignored, then space
        v = await newer(box, 4)
        assert v.requests == (R.EMERGENCY,)
        assert reader.stats.keys == 3

        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task
        assert reader.status is KeyboardStatus.STOPPED

    run(main())
    assert termios.tcgetattr(slave) == before


def test_keyboard_raw_mode_restored(pty: Any) -> None:
    master, slave = pty
    before = termios.tcgetattr(slave)

    async def main() -> None:
        box: Mailbox[OperatorInput] = Mailbox("keyboard")
        task = asyncio.create_task(KeyboardReader(slave, mode="raw").run(box))
        await newer(box, 0)
        assert not termios.tcgetattr(slave)[3] & (termios.ICANON | termios.ISIG)
        os.write(master, b"l")
        assert (await newer(box, 1)).requests == (R.LAND,)
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task

    run(main())
    assert termios.tcgetattr(slave) == before


def test_keyboard_lost_terminal_publishes_disconnected(pty: Any) -> None:
    master, slave = pty

    async def main() -> None:
        box: Mailbox[OperatorInput] = Mailbox("keyboard")
        reader = KeyboardReader(slave)
        task = asyncio.create_task(reader.run(box))
        await newer(box, 0)
        os.close(master)                                      # the terminal hangs up
        v = await newer(box, 1)
        assert not v.connected and v.twist_b == ZERO_COMMAND
        await task
        assert reader.status is KeyboardStatus.LOST

    run(main())


def test_terminal_mode_restores_after_an_error(pty: Any) -> None:
    _, slave = pty
    before = termios.tcgetattr(slave)
    with pytest.raises(RuntimeError), terminal_mode(slave):
        assert termios.tcgetattr(slave) != before
        raise RuntimeError("boom")
    assert termios.tcgetattr(slave) == before


@pytest.mark.parametrize("stdin", ["pipe", "stringio", "default"])
def test_keyboard_not_a_tty_returns_at_once(stdin: str, monkeypatch: pytest.MonkeyPatch) -> None:
    r, w = os.pipe()
    source: Any = {"pipe": r, "stringio": io.StringIO("t"), "default": None}[stdin]
    # the default is sys.stdin when run() starts: here a pipe, whatever pytest's -s says
    monkeypatch.setattr("sys.stdin", os.fdopen(os.dup(r), closefd=True))

    async def main() -> None:
        box: Mailbox[OperatorInput] = Mailbox("keyboard")
        reader = KeyboardReader(source)
        await reader.run(box)
        assert reader.status is KeyboardStatus.NOT_A_TTY and box.version == 0

    try:
        run(main())
    finally:
        os.close(r)
        os.close(w)


# -- the interface the flight uses ----------------------------------------------------------------
def _flight_with(tmp_path: Path, devices: list) -> Any:
    from mocapnav.aio.clock import Clock
    from mocapnav.config import Config
    from mocapnav.core.supervisor import Timeouts
    from mocapnav.mission import load_mission
    from mocapnav.runtime.flight import Flight

    m = tmp_path / "hold.yaml"
    m.write_text("name: hold\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1}\n", encoding="utf-8")
    loop = asyncio.new_event_loop()
    try:
        return Flight(Config(), load_mission(m), None, None, Clock(loop),  # type: ignore[arg-type]
                      Timeouts(), operators=devices)
    finally:
        loop.close()


class ScriptedPad:
    """A third kind of device, written only against InputDevice: the flight must treat it by
    what it says, as it treats the two readers."""

    takes_off_on_request = True

    def dashboard_keys(self) -> tuple[str, ...]:
        return ("pad    take off",)

    async def run(self, out: Mailbox[OperatorInput]) -> None:
        await asyncio.Event().wait()


def test_flight_asks_each_device_not_its_class(tmp_path: Path) -> None:
    joystick = JoystickReader(tmp_path / "js0")
    keyboard = KeyboardReader(stdin=io.StringIO())
    assert joystick.takes_off_on_request and joystick.dashboard_keys() == ()
    assert not keyboard.takes_off_on_request
    assert keyboard.dashboard_keys() and all(isinstance(k, str) for k in keyboard.dashboard_keys())

    none = _flight_with(tmp_path, [])
    assert not none.supervisor.takeoff_on_request and none._keys == ()
    js = _flight_with(tmp_path, [joystick])
    assert js.supervisor.takeoff_on_request and js._keys == ()
    kb = _flight_with(tmp_path, [keyboard])
    assert not kb.supervisor.takeoff_on_request and kb._keys == keyboard.dashboard_keys()
    both = _flight_with(tmp_path, [joystick, keyboard])
    assert both.supervisor.takeoff_on_request and both._keys == keyboard.dashboard_keys()
    pad = _flight_with(tmp_path, [ScriptedPad(), keyboard])
    assert pad.supervisor.takeoff_on_request
    assert pad._keys == ("pad    take off", *keyboard.dashboard_keys())


def test_flight_names_no_concrete_device() -> None:
    """runtime/flight.py imports no reader class and tests no device with isinstance."""
    import ast

    import mocapnav.runtime.flight as flight_module

    tree = ast.parse(Path(flight_module.__file__).read_text(encoding="utf-8"))
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                and (n.module or "").startswith("mocapnav.operator") for a in n.names}
    assert imported <= {"InputDevice", "OperatorInput"}, imported
    names = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)}
    assert not {"JoystickReader", "KeyboardReader"} & names
