"""A serial port as a :class:`~mocapnav.aio.net.ByteStream`: a companion computer wired to the
flight controller (USB ``/dev/ttyACM0``, a UART ``/dev/ttyAMA0``, a telemetry radio).

pyserial opens and configures the port (baud rate, raw 8N1, no flow control, an exclusive
lock, as pymavlink's own serial transport does); the bytes then move with non-blocking
``os.read``/``os.write`` driven by the event loop's reader and writer callbacks, so the loop
never waits for the wire. A pseudo-terminal (``os.openpty``) works the same way, which is how
the tests drive it.
"""

from __future__ import annotations

import asyncio
import os
import termios

from mocapnav.aio.net import Addr, ByteStream, NetError

WRITE_BUFFER_MAX_BYTES = 1 << 16
"""Bytes waiting for the port beyond this are dropped (counted): a stalled port must not grow
memory; MAVLink's periodic streams resend what matters."""


class SerialStream(ByteStream):
    """One open serial port. ``dropped_bytes`` counts what a full buffer refused."""

    def __init__(self, port: object, device: str, baud: int) -> None:
        self._port = port
        self.device = device
        self.baud = baud
        self._fd: int = port.fileno()  # type: ignore[attr-defined]
        self._loop = asyncio.get_running_loop()
        self._pending = bytearray()
        self._writing = False
        self._closed = False
        self.dropped_bytes = 0

    @property
    def peer_addr(self) -> Addr:
        return (self.device, self.baud)

    async def read(self, max_bytes: int = 65536) -> bytes:
        while not self._closed:
            try:
                data = os.read(self._fd, max_bytes)
            except BlockingIOError:
                data = None
            except OSError as e:
                raise NetError(f"serial {self.device}: {e.strerror or e}") from e
            if data is not None:
                return data          # b"": the device is gone (end of stream)
            ready = self._loop.create_future()
            self._loop.add_reader(self._fd, lambda: ready.done() or ready.set_result(None))
            try:
                await ready
            finally:
                if not self._closed:
                    self._loop.remove_reader(self._fd)
        return b""

    def write(self, data: bytes) -> None:
        if self._closed:
            return
        if len(self._pending) + len(data) > WRITE_BUFFER_MAX_BYTES:
            self.dropped_bytes += len(data)
            return
        self._pending += data
        self._flush()

    def _flush(self) -> None:
        while self._pending and not self._closed:
            try:
                n = os.write(self._fd, self._pending)
            except BlockingIOError:
                break
            except OSError:
                self.dropped_bytes += len(self._pending)
                self._pending.clear()
                break
            del self._pending[:n]
        want = bool(self._pending) and not self._closed
        if want and not self._writing:
            self._loop.add_writer(self._fd, self._flush)
        elif not want and self._writing:
            self._loop.remove_writer(self._fd)
        self._writing = want

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._loop.remove_reader(self._fd)
        if self._writing:
            self._loop.remove_writer(self._fd)
        try:
            self._port.close()  # type: ignore[attr-defined]
        except OSError:
            pass


async def open_serial(device: str, baud: int) -> SerialStream:
    """Open ``device`` at ``baud`` (NetError naming the device when it cannot be opened)."""
    import serial  # pyserial: imported when a serial link is flown

    try:
        port = serial.Serial(device, baud, timeout=0, write_timeout=0, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as e:
        raise NetError(f"cannot open serial {device} at {baud} baud: {e}") from e
    fd = port.fileno()
    # pyserial's timeout=0 leaves VMIN = 0, where a read with nothing waiting returns b"" like
    # an end of file; VMIN = 1 with O_NONBLOCK makes it EAGAIN, and b"" a real hang-up.
    attrs = termios.tcgetattr(fd)
    attrs[6][termios.VMIN], attrs[6][termios.VTIME] = 1, 0
    termios.tcsetattr(fd, termios.TCSANOW, attrs)
    os.set_blocking(fd, False)
    return SerialStream(port, device, baud)
