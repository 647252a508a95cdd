"""VRPN mocap source, TCP-only mode (``Name@tcp://host:port``): Motive's VRPN streaming, or any
vrpn_server.

One TCP connection carries every device: we send our cookie and describe the devices we want
(as vrpn_print_devices does), the server describes its own and then sends each device's
``vrpn_Tracker Pos_Quat`` reports. Sensor 0 of a device is the rigid body's pose (Motive makes
one device per rigid body); other sensors are counted and ignored. Every byte goes through
:mod:`mocapnav.codecs.vrpn`.

VRPN has no frame: each report becomes one :class:`MocapFrame` holding that one body, numbered
by a counter that increases across reconnects.

Timestamps. A report carries the server's capture time ``t_vrpn`` (Unix seconds on the server's
clock); we read the receive time ``t_rx`` from the daemon's clock. The two clocks differ by an
unknown offset plus the transport latency, so per connection we keep

    c = min over reports of (t_rx - t_vrpn)          (the fastest delivery seen so far)
    t_s = t_vrpn + c  =  t_rx - ((t_rx - t_vrpn) - c)

i.e. the receive time minus the latency in excess of the fastest delivery. While ``c`` holds,
the difference of two frames' ``t_s`` is exactly the difference of their VRPN timestamps (the
estimator's ``dt`` follows the mocap, not network jitter), and ``t_s <= t_rx`` always. ``t_s`` is
late by the minimum transport latency (well under a millisecond on a LAN). ``c`` restarts on each
connection (the server may have restarted with another clock). ``t_s`` never goes backwards for
a body: should it (the server's clock stepped back, or ``c`` fell by more than the body's report
period), ``c`` is re-anchored at that report, which is then stamped with its receive time.

Frames: ``up_axis`` "y" (Motive's default) turns the Y-up stream into the Z-up world with
:mod:`mocapnav.core.frames`; "z" takes the stream as Z-up already.

Reconnects with capped exponential backoff (0.5 s doubling to 8 s) on refusal, end of stream,
a dead connection (nothing received for ``STALE_TIMEOUT_S`` although we ping) or undecodable bytes
(counted in ``stats.malformed``). A connection that delivered a pose resets the backoff.
"""

from __future__ import annotations

import asyncio
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

from mocapnav.aio.backoff import Backoff
from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, ByteStream, NetError, Network
from mocapnav.codecs.vrpn import (
    DEFAULT_PORT,
    ConnectionState,
    Cookie,
    TrackerPose,
    VrpnClient,
    VrpnError,
)
from mocapnav.core.frames import check_up_axis, mocap_to_world, yaw_from_quat_xyzw
from mocapnav.core.types import MocapFrame, new_body_pose, new_mocap_frame
from mocapnav.interfaces import MocapSource, SourceStats

POSE_SENSOR = 0                # Motive streams each rigid body's pose as sensor 0 of its device
# Stock VRPN clients ping each device about once a second. The pongs are the only traffic a
# server sends while every body is occluded, so they tell a quiet server from a dead one.
PING_PERIOD_S = 1.0
# Nothing at all (no report, no pong) for this long: the server or the path is gone even if TCP
# has not noticed (a half-open connection never ends by itself). Several ping periods, so one
# lost pong is not a reconnect, and longer than a mocap occlusion worth flying through.
STALE_TIMEOUT_S = 5.0
READ_BYTES = 65536
# A quaternion this far from unit length is not an attitude (a bug or garbage), so the report
# is dropped as malformed rather than normalised into an arbitrary yaw.
QUAT_NORM_MIN = 0.5
QUAT_NORM_MAX = 1.5
# VRPN stamps are whole microseconds: two stamps closer than this are the same instant.
TIME_RESOLUTION_S = 1e-6


class SourceState(enum.Enum):
    """Where :meth:`VrpnSource.run` is."""

    IDLE = "idle"              # run() not started
    CONNECTING = "connecting"  # TCP connect in progress
    HANDSHAKE = "handshake"    # connected, waiting for the server's cookie
    STREAMING = "streaming"    # cookies exchanged, reports flow
    BACKOFF = "backoff"        # waiting before the next connection attempt


@dataclass
class VrpnSourceStats(SourceStats):
    """:class:`SourceStats` plus the connection's history."""

    connects: int = 0      # connection attempts
    refused: int = 0       # attempts the server refused (or that could not reach it)
    sessions: int = 0      # connections that completed the cookie exchange
    timeouts: int = 0      # connections given up after STALE_TIMEOUT_S of silence
    ignored: int = 0       # reports of sensors other than POSE_SENSOR
    reanchored: int = 0    # a body's VRPN time went backwards: the latency offset restarted


class VrpnSource(MocapSource):
    """Tracker poses of ``devices`` from the VRPN server at ``server``, as world-frame frames.

    ``devices`` are the rigid-body names (without ``@host``): the drone and each obstacle.
    ``up_axis``: "y" when the server streams Y-up (Motive's default), "z" when Z-up."""

    name = "vrpn"

    def __init__(self, net: Network, clock: Clock, server: Addr = (LOOPBACK, DEFAULT_PORT),
                 devices: Sequence[str] = (), *, up_axis: str = "y") -> None:
        super().__init__()
        if isinstance(devices, str):
            raise TypeError(f"devices must be a sequence of names, got the string {devices!r}")
        devices = tuple(dict.fromkeys(devices))
        if not devices:
            raise ValueError("a VRPN source needs at least one device (rigid-body name)")
        check_up_axis(up_axis)
        VrpnClient(devices)  # raises VrpnError (a ValueError) for a name VRPN cannot carry
        self.net = net
        self.clock = clock
        self.server = (server[0], int(server[1]))
        self.devices = devices
        self.up_axis = up_axis
        self.stats: VrpnSourceStats = VrpnSourceStats()
        self.state = SourceState.IDLE
        self.last_error: str | None = None
        self._frame = 0
        self._offset_s: float | None = None
        self._vrpn_base_s: float | None = None
        self._last_t_s: dict[str, float] = {}

    # -- the task -------------------------------------------------------------------------------
    async def run(self, out: Mailbox[MocapFrame]) -> None:
        backoff = Backoff()
        while True:
            self.state = SourceState.CONNECTING
            self.stats.connects += 1
            try:
                stream = await self.net.connect(self.server)
            except NetError as exc:
                self.stats.refused += 1
                self.last_error = str(exc)
            else:
                try:
                    if await self._session(stream, out):
                        backoff.reset()
                finally:
                    stream.close()
            self.state = SourceState.BACKOFF
            await asyncio.sleep(backoff.next_delay_s())

    async def _session(self, stream: ByteStream, out: Mailbox[MocapFrame]) -> bool:
        """One connection until it ends; True if it delivered at least one pose."""
        self.state = SourceState.HANDSHAKE
        client = VrpnClient(self.devices)
        self._offset_s = None
        self._vrpn_base_s = None
        delivered = False
        now = self.clock.now_s()
        last_rx = now
        next_ping = now + PING_PERIOD_S
        _flush_bytes(stream, client.initial_bytes())
        try:
            while True:
                wait = min(next_ping, last_rx + STALE_TIMEOUT_S) - now
                data: bytes | None = None
                try:
                    async with asyncio.timeout(max(wait, 0.0)):
                        data = await stream.read(READ_BYTES)
                except TimeoutError:
                    pass
                now = self.clock.now_s()
                if data == b"":
                    client.feed_eof()  # VrpnError if the server stopped mid-message
                    self.last_error = f"{self._where()} closed the connection"
                    return delivered
                if data is not None:
                    last_rx = now
                    delivered |= await self._receive(client, stream, data, now, out)
                    if client.state is ConnectionState.CLOSED:  # the server said goodbye
                        self.last_error = f"{self._where()} sent a disconnect"
                        return delivered
                elif now - last_rx >= STALE_TIMEOUT_S:
                    self.stats.timeouts += 1
                    self.last_error = f"nothing from {self._where()} for {STALE_TIMEOUT_S} s"
                    return delivered
                if now >= next_ping:
                    for device in self.devices:
                        client.ping(device, now)
                    next_ping = now + PING_PERIOD_S
                    _flush(stream, client)
        except VrpnError as exc:
            self.stats.malformed += 1
            self.last_error = f"{self._where()}: {exc}"
            return delivered

    async def _receive(self, client: VrpnClient, stream: ByteStream, data: bytes,
                       t_rx_s: float, out: Mailbox[MocapFrame]) -> bool:
        """Feed one read to the codec; True if it delivered a pose. Raises VrpnError."""
        events = client.feed(data, t_rx_s)
        _flush(stream, client)  # our descriptions after the server's cookie; pongs
        delivered = False
        for ev in events:
            if isinstance(ev, TrackerPose):
                if self._deliver(ev, t_rx_s, out):
                    delivered = True
                    # let a waiting reader take this frame before the next replaces it in the
                    # latest-value mailbox (one read often holds a report of every body)
                    await asyncio.sleep(0)
            elif isinstance(ev, Cookie):
                self.state = SourceState.STREAMING
                self.stats.sessions += 1
        return delivered

    def _where(self) -> str:
        return f"VRPN server {self.server[0]}:{self.server[1]}"

    # -- one report -----------------------------------------------------------------------------
    def _deliver(self, ev: TrackerPose, t_rx_s: float, out: Mailbox[MocapFrame]) -> bool:
        if ev.sensor != POSE_SENSOR:
            self.stats.ignored += 1
            return False
        p, q = ev.p_mc_m, ev.q_mc_xyzw
        # sum(), not a + b + c + d: sum() of floats is compensated from Python 3.12 on
        norm = math.sqrt(sum(c * c for c in q)) if all(map(math.isfinite, q)) else math.nan
        if not (all(map(math.isfinite, p)) and QUAT_NORM_MIN < norm < QUAT_NORM_MAX):
            self.stats.malformed += 1
            return False
        q = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
        p, q = mocap_to_world(p, q, self.up_axis)
        t_s = self._capture_time_s(ev.sender, ev.t_s, t_rx_s)
        self._frame += 1
        body = new_body_pose(ev.sender, p, q, yaw_from_quat_xyzw(*q), True, -1)
        out.put(new_mocap_frame(t_s, self._frame, (body,), ev.t_s))
        self.stats.frames += 1
        return True

    def _capture_time_s(self, body: str, t_vrpn_s: float, t_rx_s: float) -> float:
        """t_s = t_vrpn + min(t_rx - t_vrpn), see the module docstring.

        VRPN time is taken relative to the connection's first whole second: at 1.8e9 s a float
        resolves only 0.24 us, which would make equal instants compare unequal."""
        if self._vrpn_base_s is None:
            self._vrpn_base_s = float(math.floor(t_vrpn_s))
        t_v = t_vrpn_s - self._vrpn_base_s  # exact (Sterbenz) for any later stamp
        lag = t_rx_s - t_v
        offset = lag if self._offset_s is None else min(self._offset_s, lag)
        t_s = t_v + offset
        last = self._last_t_s.get(body)
        if last is not None and t_s < last:
            if t_s < last - TIME_RESOLUTION_S:
                # this body's stamps went backwards (the server's clock stepped, or the offset
                # fell by more than its report period): stamp this report at its receive time,
                # which no earlier frame can exceed
                self.stats.reanchored += 1
                offset, t_s = lag, t_rx_s
            else:
                t_s = last  # the same instant, rounded differently
        self._offset_s = offset
        self._last_t_s[body] = t_s
        return t_s


def _flush(stream: ByteStream, client: VrpnClient) -> None:
    _flush_bytes(stream, client.data_to_send())


def _flush_bytes(stream: ByteStream, data: bytes) -> None:
    if data:
        try:
            stream.write(data)
        except NetError:
            # the server has hung up; what it sent before is still to be read, and the read
            # after that reports the end of the stream
            pass
