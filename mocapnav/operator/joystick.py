"""Joystick reader: a Linux joystick device (``/dev/input/jsN``) into a mailbox.

The device is opened read-only and non-blocking and read from the event loop's own selector
(``loop.add_reader``): the loop never blocks on it. Every read goes through
:class:`mocapnav.codecs.joystick.JoystickDecoder`; a :class:`JoystickState` turns the events
into requests and a manual velocity, and each change is published as an
:class:`OperatorInput`.

Losing the device never crashes the flight: a read error (ENODEV when the stick is unplugged),
end of file (a FIFO's writer went away) or a failure to open publishes ``connected=False``
once, with zero velocity, and :meth:`JoystickReader.run` returns normally. Records of an unknown
type are counted in ``stats.errors`` and skipped.
"""

from __future__ import annotations

import asyncio
import enum
import errno
import os
import stat
from collections.abc import Callable
from dataclasses import dataclass

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.codecs.joystick import JS_EVENT_SIZE, JoystickDecoder, JoystickError, JsEvent
from mocapnav.core.pilot import JoystickMapping, JoystickState, OperatorRequest
from mocapnav.core.types import ZERO_COMMAND, VelocityCommand
from mocapnav.operator.input import OperatorInput, disconnected

# Linux input devices (/dev/input/jsN, eventN) are character devices of this major number.
INPUT_MAJOR = 13

# One read takes what a stick sends in a burst (the init burst of a 12-button, 6-axis stick is
# 18 records); more waits for the next readiness, so a flooding device cannot starve the loop.
READ_BYTES = 64 * JS_EVENT_SIZE

EventHook = Callable[[JsEvent, list[OperatorRequest], VelocityCommand], None]
"""Called for every decoded event with the requests it made and the velocity after it."""


class ReaderStatus(enum.Enum):
    """Where :meth:`JoystickReader.run` is."""

    IDLE = "idle"            # run() not started
    RUNNING = "running"      # device open, reading
    LOST = "lost"            # device lost or never opened: connected=False published, run ended
    STOPPED = "stopped"      # stop() asked, or the task was cancelled


@dataclass
class JoystickStats:
    """Counters for the dashboard and the summary."""

    events: int = 0          # records decoded
    errors: int = 0          # records of unknown type, failed reads or a failed open
    published: int = 0       # values put into the mailbox


class JoystickReader:
    """Reads one joystick device until it is lost, :meth:`stop` is called or the task is
    cancelled. ``clock`` defaults to a :class:`Clock` started when :meth:`run` starts;
    ``on_event`` sees every decoded event (``show`` prints them)."""

    def __init__(self, path: str | os.PathLike[str], mapping: JoystickMapping | None = None,
                 clock: Clock | None = None, *, on_event: EventHook | None = None) -> None:
        self.path = os.fspath(path)
        self.joystick = JoystickState(mapping)
        self.stats = JoystickStats()
        self.status = ReaderStatus.IDLE
        self.lost_reason: str | None = None
        self.last_error: str | None = None
        self._clock = clock
        self._on_event = on_event
        self._decoder = JoystickDecoder()
        self._twist_b = ZERO_COMMAND
        self._request_seq = 0
        self._done: asyncio.Future[str | None] | None = None

    @property
    def mapping(self) -> JoystickMapping:
        return self.joystick.mapping

    @property
    def takes_off_on_request(self) -> bool:
        """A joystick pilot takes off with the combo: the flight waits for it."""
        return True

    def dashboard_keys(self) -> tuple[str, ...]:
        """None: the buttons are the pilot's to know (``mocapnav joystick --show`` lists them)."""
        return ()

    def stop(self) -> None:
        """End :meth:`run` (without publishing ``connected=False``)."""
        if self._done is not None and not self._done.done():
            self._done.set_result(None)

    def _open(self) -> int:
        return os.open(self.path, os.O_RDONLY | os.O_NONBLOCK)

    def _read(self, fd: int) -> bytes:
        return os.read(fd, READ_BYTES)

    async def run(self, out: Mailbox[OperatorInput]) -> None:
        loop = asyncio.get_running_loop()
        clock = self._clock if self._clock is not None else Clock(loop)
        try:
            fd = self._open()
        except OSError as e:
            self.stats.errors += 1
            self._lose(out, clock, f"cannot open {self.path}: {_describe(e)}")
            return
        try:
            loop.add_reader(fd, self._on_readable, fd, out, clock)
        except OSError as e:    # e.g. /dev/null: epoll refuses to wait on it (EPERM)
            os.close(fd)
            self.stats.errors += 1
            self._lose(out, clock, f"cannot wait on {self.path} ({_describe(e)}): "
                                   f"not a joystick")
            return
        done: asyncio.Future[str | None] = loop.create_future()
        self._done = done
        self.status = ReaderStatus.RUNNING
        try:
            self._publish(out, clock, ())       # connected, nothing pressed yet
            reason = await done
        finally:
            self._done = None
            loop.remove_reader(fd)
            os.close(fd)
            if self.status is ReaderStatus.RUNNING:     # cancelled, or stop()
                self.status = ReaderStatus.STOPPED
        if reason is not None:
            self._lose(out, clock, reason)

    def _on_readable(self, fd: int, out: Mailbox[OperatorInput], clock: Clock) -> None:
        done = self._done
        if done is None or done.done():     # a callback queued before the end was seen
            return
        try:
            data = self._read(fd)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as e:
            self.stats.errors += 1
            done.set_result(f"{self.path}: {_describe(e)}")
            return
        if not data:
            done.set_result(f"{self.path}: end of file")
            return
        requests = self._decode(data)
        if requests or self.joystick.twist_b() != self._twist_b:
            self._publish(out, clock, tuple(requests))

    def _decode(self, data: bytes) -> list[OperatorRequest]:
        requests: list[OperatorRequest] = []
        while True:
            try:
                events, more = self._decoder.feed(data), False
            except JoystickError as e:       # skip the bad record, go on with the rest
                self.stats.errors += 1
                self.last_error = str(e)
                events, more = list(e.events), True
            for event in events:
                self.stats.events += 1
                made = self.joystick.update(event)
                requests += made
                if self._on_event is not None:
                    self._on_event(event, made, self.joystick.twist_b())
            if not more:
                return requests
            data = b""

    def _publish(self, out: Mailbox[OperatorInput], clock: Clock,
                 requests: tuple[OperatorRequest, ...]) -> None:
        self._twist_b = self.joystick.twist_b()
        self._request_seq += len(requests)
        out.put(OperatorInput(requests, self._twist_b, self.path, True, clock.now_s(),
                              self._request_seq))
        self.stats.published += 1

    def _lose(self, out: Mailbox[OperatorInput], clock: Clock, reason: str) -> None:
        self.status = ReaderStatus.LOST
        self.lost_reason = reason
        self._twist_b = ZERO_COMMAND
        out.put(disconnected(self.path, clock.now_s(), self._request_seq))
        self.stats.published += 1


def joystick_problem(path: str | os.PathLike[str]) -> str | None:
    """Why ``path`` cannot be the pilot's joystick (None: it can): missing, not readable, or
    not a Linux input device (a character device of major INPUT_MAJOR, e.g. /dev/input/js0).
    A FIFO is accepted: it carries recorded ``js_event`` records (as the tests feed them)."""
    name = os.fspath(path)
    try:
        st = os.stat(name)
    except FileNotFoundError:
        return f"{name}: no such device (is the joystick plugged in? ls /dev/input/js*)"
    except OSError as e:
        return f"{name}: {_describe(e)}"
    if stat.S_ISFIFO(st.st_mode):
        kind_ok = True
    elif stat.S_ISCHR(st.st_mode):
        kind_ok = os.major(st.st_rdev) == INPUT_MAJOR
    else:
        kind_ok = False
    if not kind_ok:
        what = ("a character device, but not an input device" if stat.S_ISCHR(st.st_mode)
                else "a folder" if stat.S_ISDIR(st.st_mode) else "not a character device")
        return (f"{name} is not a joystick: {what} (expected a Linux joystick device, e.g. "
                f"/dev/input/js0)")
    if not os.access(name, os.R_OK):
        return (f"{name}: not readable by this user (on most systems: join the 'input' "
                f"group, then log in again)")
    return None


def _describe(e: OSError) -> str:
    if e.errno == errno.ENODEV:
        return "device unplugged (ENODEV)"
    name = errno.errorcode.get(e.errno, "") if e.errno is not None else ""
    return f"{e.strerror or e}" + (f" ({name})" if name else "")
