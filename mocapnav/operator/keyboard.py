"""Keyboard reader: the dashboard's terminal (stdin) as a pilot input device.

While :meth:`KeyboardReader.run` runs, the terminal is in cbreak mode (keys arrive one by one,
not echoed; Ctrl-C still interrupts) or, if asked, raw mode; the previous attributes are
restored on every way out: normal end, error or cancellation (:func:`terminal_mode`). Keys are
read from the event loop's selector (``loop.add_reader``), one read per readiness, so the loop
never blocks. stdin is *not* switched to O_NONBLOCK: that flag belongs to the open file
description the terminal's stdout shares, and would make the dashboard's writes fail with
EAGAIN.

Keys and what they do: :data:`mocapnav.core.pilot.KEYS`. The velocity the movement keys
command (:class:`KeyboardTwist`) drops back to zero ``hold_s`` after the last key; a timer
publishes that change too. Like the joystick, a lost terminal (end of file, read error)
publishes ``connected=False`` once and ends :meth:`run` normally. Not a TTY: :meth:`run`
returns at once and publishes nothing.
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import os
import select
import sys
import termios
import tty
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, Literal, TextIO

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.core.pilot import (
    KeyboardMapping,
    KeyboardTwist,
    OperatorRequest,
    help_lines,
    key_requests,
    split_keys,
)
from mocapnav.core.types import ZERO_COMMAND
from mocapnav.operator.input import OperatorInput, disconnected

READ_BYTES = 1024
DEVICE = "keyboard"
TerminalMode = Literal["cbreak", "raw"]


@contextlib.contextmanager
def terminal_mode(fd: int, mode: TerminalMode = "cbreak") -> Iterator[list[Any]]:
    """Put the terminal ``fd`` into cbreak or raw mode; restore its attributes on exit.

    Yields the saved attributes (``termios.tcgetattr`` form). Raw mode also turns off output
    processing ("\\n" no longer returns the carriage) and Ctrl-C: cbreak is what a dashboard
    wants."""
    saved = termios.tcgetattr(fd)
    try:
        if mode == "raw":
            tty.setraw(fd, termios.TCSANOW)
        else:
            tty.setcbreak(fd, termios.TCSANOW)
        yield saved
    finally:
        try:
            termios.tcsetattr(fd, termios.TCSADRAIN, saved)
        except (termios.error, OSError):
            # EIO: the terminal hung up, there is nothing left to restore; raising here
            # would also replace a CancelledError or the reader's own way out
            pass


class KeyboardStatus(enum.Enum):
    IDLE = "idle"
    NOT_A_TTY = "not a tty"      # run() returned at once
    RUNNING = "running"
    LOST = "lost"                # end of file or read error: connected=False published
    STOPPED = "stopped"          # the task was cancelled


@dataclass
class KeyboardStats:
    keys: int = 0                # keys read (escape sequences and non-ASCII not counted)
    errors: int = 0
    published: int = 0


class KeyboardReader:
    """Reads keys from ``stdin`` (a file object or a file descriptor; default ``sys.stdin``,
    looked up when :meth:`run` starts) until cancelled or the terminal is lost.

    The published ``twist_b`` is the keyboard's manual velocity whatever the flight mode; the
    flight applies it only in manual mode."""

    def __init__(self, stdin: TextIO | int | None = None, mapping: KeyboardMapping | None = None,
                 clock: Clock | None = None, *, mode: TerminalMode = "cbreak",
                 device: str = DEVICE) -> None:
        self.stdin = stdin
        self.twist = KeyboardTwist(mapping)
        self.mode: TerminalMode = mode
        self.device = device
        self.stats = KeyboardStats()
        self.status = KeyboardStatus.IDLE
        self.lost_reason: str | None = None
        self._clock = clock
        self._twist_b = ZERO_COMMAND
        self._request_seq = 0

    @property
    def takes_off_on_request(self) -> bool:
        """The mission takes off by itself; the keyboard can still land or take over."""
        return False

    def dashboard_keys(self) -> tuple[str, ...]:
        """The key table, one line per key."""
        return tuple(help_lines())

    def _fd(self) -> int | None:
        stdin = sys.stdin if self.stdin is None else self.stdin
        if isinstance(stdin, int):
            return stdin
        try:
            return stdin.fileno()
        except (AttributeError, ValueError, OSError):   # closed, or a test's capture object
            return None

    async def run(self, out: Mailbox[OperatorInput]) -> None:
        fd = self._fd()
        if fd is None or not os.isatty(fd):
            self.status = KeyboardStatus.NOT_A_TTY
            return
        loop = asyncio.get_running_loop()
        clock = self._clock if self._clock is not None else Clock(loop)
        readable = asyncio.Event()
        reason: str | None = None
        with terminal_mode(fd, self.mode):
            loop.add_reader(fd, readable.set)
            self.status = KeyboardStatus.RUNNING
            try:
                self._publish(out, clock, (), clock.now_s())
                while reason is None:
                    reason = await self._step(fd, readable, out, clock)
            finally:
                loop.remove_reader(fd)
                if reason is None:
                    self.status = KeyboardStatus.STOPPED
        self.status = KeyboardStatus.LOST
        self.lost_reason = reason
        out.put(disconnected(self.device, clock.now_s(), self._request_seq))
        self.stats.published += 1

    async def _step(self, fd: int, readable: asyncio.Event, out: Mailbox[OperatorInput],
                    clock: Clock) -> str | None:
        """Wait for a key or the next decay; publish what changed. The reason the terminal
        was lost, else None."""
        deadline = self.twist.deadline_s()
        try:
            async with asyncio.timeout(None if deadline is None
                                       else max(0.0, deadline - clock.now_s())):
                await readable.wait()
        except TimeoutError:
            # at the deadline even if the clock's float sum lands a hair short of it
            assert deadline is not None
            self._publish_if_changed(out, clock, (), max(clock.now_s(), deadline))
            return None
        readable.clear()
        # the reader callback is level-triggered and may have been queued before the last
        # read emptied the terminal: look again, so that a blocking read never waits
        if not select.select([fd], [], [], 0.0)[0]:
            return None
        try:
            data = os.read(fd, READ_BYTES)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as e:            # EIO: the terminal (or a pty's other end) is gone
            self.stats.errors += 1
            return f"{self.device}: {e.strerror or e}"
        if not data:
            return f"{self.device}: end of file"
        now_s = clock.now_s()
        requests: list[OperatorRequest] = []
        for key in split_keys(data):
            self.stats.keys += 1
            requests += key_requests(key)
            self.twist.key(key, now_s)
        self._publish_if_changed(out, clock, tuple(requests), now_s)
        return None

    def _publish_if_changed(self, out: Mailbox[OperatorInput], clock: Clock,
                            requests: tuple[OperatorRequest, ...], now_s: float) -> None:
        if requests or self.twist.twist_b(now_s) != self._twist_b:
            self._publish(out, clock, requests, now_s)

    def _publish(self, out: Mailbox[OperatorInput], clock: Clock,
                 requests: tuple[OperatorRequest, ...], now_s: float) -> None:
        self._twist_b = self.twist.twist_b(now_s)
        self._request_seq += len(requests)
        out.put(OperatorInput(requests, self._twist_b, self.device, True, clock.now_s(),
                              self._request_seq))
        self.stats.published += 1
