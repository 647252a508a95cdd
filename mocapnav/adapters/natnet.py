"""OptiTrack NatNet mocap source (Motive's streaming), unicast or multicast: the asyncio half.

The protocol is :class:`mocapnav.codecs.natnet.NatNetClientSession`, sans-I/O: the handshake
(CONNECT, SERVERINFO, the 4.x re-CONNECT, REQUEST_MODELDEF), KEEPALIVE, MODELDEF re-requests,
the handshake's capped back-off, the sender checks and the server-silence watchdog all live
there (its module docstring tells the rules). This adapter owns what the session must not: the
sockets, the clock and the mailbox. It feeds the session every datagram with its sender and
receive time, sends what the session queues, sleeps until the session's next deadline, and
turns the session's frames into :class:`MocapFrame` values.

Data. Unicast (the default): frames arrive on the command socket (Motive sends them to the
endpoint that sent CONNECT). Multicast (``multicast_group`` set): a second socket binds
``data_port`` with SO_REUSEADDR and joins the group.

Time. ``t_s`` is the capture time on the daemon's clock: the receive time minus the frame's
system latency, ``(transmit - mid-exposure) / clock rate`` from its tick timestamps (NatNet
3.0+), else the receive time. The network's own transit time is not in the ticks, so ``t_s`` is
late by it (well under a millisecond on a lab network).

Frames: ``up_axis`` "y" (Motive's default) turns the Y-up stream into the Z-up world with
:mod:`mocapnav.core.frames`; "z" takes the stream as Z-up already.
"""

from __future__ import annotations

import asyncio
import ipaddress
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from mocapnav.aio.backoff import BACKOFF_MAX_S, BACKOFF_START_S
from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, Network
from mocapnav.codecs import natnet as N

# The session's timing, re-exported: what NatNetSource does, and when, is documented by them.
from mocapnav.codecs.natnet import KEEPALIVE_PERIOD_S as KEEPALIVE_PERIOD_S
from mocapnav.codecs.natnet import MODELDEF_RETRY_S as MODELDEF_RETRY_S
from mocapnav.codecs.natnet import MODELDEF_TYPE_MASK as MODELDEF_TYPE_MASK
from mocapnav.codecs.natnet import SERVER_SILENCE_S as SERVER_SILENCE_S
from mocapnav.core.frames import check_up_axis, yaw_from_quat_xyzw
from mocapnav.core.types import BodyPose, MocapFrame, new_body_pose, new_mocap_frame
from mocapnav.errors import LinkError
from mocapnav.interfaces import MocapSource, SourceStats

# Motive's pipeline latency is milliseconds; tick stamps claiming more than this (or less than
# zero) are not trusted, and the frame is stamped with its receive time.
MAX_LATENCY_S = 0.5
# A quaternion this far from unit length is not an attitude: the body is marked untracked
# rather than normalised into an arbitrary yaw.
QUAT_NORM_MIN = 0.5
QUAT_NORM_MAX = 1.5
_isfinite = math.isfinite
_FrameReceived = N.FrameReceived
_sqrt = math.sqrt

SourceState = N.SessionState
"""Where :meth:`NatNetSource.run` is: the session's state (IDLE while not running)."""


@dataclass
class NatNetSourceStats(N.SessionStats, SourceStats):
    """:class:`SourceStats` plus the session's history (the session counts into this object:
    :class:`NatNetClientSession`'s ``stats``) and the per-frame latency."""

    bad_poses: int = 0          # bodies with a non-finite pose or a non-unit quaternion
    latency_rejected: int = 0   # frames whose tick stamps gave an implausible latency
    latency_last_s: float | None = None  # system latency of the last frame (s)
    latency_max_s: float | None = None   # the largest seen (s)


class NatNetSource(MocapSource):
    """Rigid bodies named ``bodies`` (the drone and the mission's obstacles; None: every body
    the server describes) from the NatNet server at ``server_host:command_port``, as world
    Z-up :class:`MocapFrame` values stamped with their capture time.

    ``local_host``: the interface to bind (None: 127.0.0.1 for a loopback server, else
    0.0.0.0; the sender check still admits only the server). ``multicast_group`` selects
    multicast data on ``data_port``; None (default) is unicast."""

    name = "natnet"

    def __init__(self, net: Network, clock: Clock, server_host: str = LOOPBACK,
                 bodies: Sequence[str] | None = None, *, command_port: int = N.COMMAND_PORT,
                 up_axis: str = "y", multicast_group: str | None = None,
                 data_port: int = N.DATA_PORT, local_host: str | None = None) -> None:
        super().__init__()
        if isinstance(bodies, str):
            raise TypeError(f"bodies must be a sequence of names, got the string {bodies!r}")
        check_up_axis(up_axis)
        if not 0 < int(command_port) < 65536:
            raise ValueError(f"command_port {command_port} outside 1..65535")
        _ipv4(server_host, "server_host")
        if multicast_group is not None and not _ipv4(multicast_group,
                                                     "multicast_group").is_multicast:
            raise ValueError(f"multicast_group {multicast_group!r} is not a multicast address")
        if local_host is None:
            local_host = LOOPBACK if _ipv4(server_host, "server_host").is_loopback else "0.0.0.0"
        self.net = net
        self.clock = clock
        self.server: Addr = (server_host, int(command_port))
        self.wanted: frozenset[str] | None = None if bodies is None else frozenset(bodies)
        self.up_axis = up_axis
        self.multicast_group = multicast_group
        self.data_port = int(data_port)
        self.local_host = local_host
        self.stats: NatNetSourceStats = NatNetSourceStats()
        self.session = N.NatNetClientSession(self.server, multicast=multicast_group is not None,
                                             retry_start_s=BACKOFF_START_S,
                                             retry_max_s=BACKOFF_MAX_S, stats=self.stats)
        self._cmd: DatagramChannel | None = None
        self._data: DatagramChannel | None = None
        self._armed_s = math.inf        # the session deadline the timer task sleeps towards
        self._rearm = asyncio.Event()   # the session's deadline moved: sleep again

    # -- what the dashboard and `listen` show --------------------------------------------------
    @property
    def state(self) -> SourceState:
        return self.session.state

    @property
    def server_info(self) -> N.ServerInfo | None:
        return self.session.server_info

    @property
    def model(self) -> N.ModelDef | None:
        return self.session.model

    @property
    def declared_rate_hz(self) -> float | None:
        """The frame rate the server declares (its answer to "FrameRate"), Hz."""
        return self.session.declared_rate_hz

    @property
    def last_error(self) -> str | None:
        return self.session.last_error

    @property
    def version(self) -> tuple[int, int] | None:
        """The stream's NatNet (major, minor), once SERVERINFO arrived."""
        return self.session.version

    @property
    def body_ids(self) -> dict[str, int]:
        """Rigid-body name -> id from the last MODELDEF (every described body)."""
        names = self.session.body_names
        return {} if names is None else {n: i for i, n in names.items()}

    @property
    def local_addr(self) -> Addr | None:
        """The command socket's address while running."""
        return None if self._cmd is None else self._cmd.local_addr

    def accepts_sender(self, sender: Addr) -> bool:
        """Whether a datagram from ``sender`` is read as the server's (address and port; the
        rest is counted foreign and dropped): the flight log records only these."""
        s = self.session
        return s.from_server(sender, False) or (self.multicast_group is not None
                                                and s.from_server(sender, True))

    # -- the task ------------------------------------------------------------------------------
    async def run(self, out: Mailbox[MocapFrame]) -> None:
        self._cmd = await self.net.datagram((self.local_host, 0))
        try:
            if self.multicast_group is not None:
                self._data = await self._open_multicast(self.multicast_group)
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._receive(self._cmd, out, False), name="natnet-command")
                if self._data is not None:
                    tg.create_task(self._receive(self._data, out, True), name="natnet-data")
                tg.create_task(self._drive(), name="natnet-session")
        finally:
            self._cmd.close()
            if self._data is not None:
                self._data.close()
            self._cmd = self._data = None
            self.session.stop(self.clock.now_s())
            self._armed_s = math.inf

    async def _open_multicast(self, group: str) -> DatagramChannel:
        # Linux delivers a group's datagrams to a socket bound to the group address, and only
        # those: nothing else arriving on the data port reaches us. Elsewhere bind any address.
        bind = group if sys.platform.startswith("linux") else "0.0.0.0"
        ch = await self.net.datagram((bind, self.data_port), reuse_port=True)
        iface = "0.0.0.0" if _ipv4(self.local_host, "local_host").is_loopback else self.local_host
        try:
            ch.join_multicast(group, iface)
        except OSError as exc:
            ch.close()
            raise LinkError(f"cannot join multicast group {group} on {iface}: {exc}") from exc
        return ch

    async def _drive(self) -> None:
        """The session's timer: sleep until its deadline (or until a datagram moved it)."""
        session = self.session
        session.start(self.clock.now_s())
        self._after_call()
        while True:
            deadline = session.next_deadline_s()
            self._armed_s = deadline
            self._rearm.clear()
            if not await self._sleep_until(deadline):
                continue                    # a datagram moved the deadline
            now = self.clock.now_s()
            if now < deadline and self._loop_time(deadline) > asyncio.get_running_loop().time():
                continue    # woke early (asyncio runs timers up to its clock resolution
                            # early): sleep the rest, if that moves the loop's time at all
            # the deadline has come, whatever rounding says (as aioquic does)
            session.handle_timer(max(now, deadline))
            self._after_call()

    def _loop_time(self, t_s: float) -> float:
        """The event loop's time at our clock's ``t_s`` (exactly ``t_s`` on a clock that
        started at loop time 0, as the simulated one does)."""
        return t_s + (asyncio.get_running_loop().time() - self.clock.now_s())

    async def _sleep_until(self, t_s: float) -> bool:
        """Until the session's deadline moves (False) or the clock reaches ``t_s`` (True).

        Armed at ``t_s``'s own loop time rather than ``t_s - now`` from now: a sum of floats
        would wake the simulated clock an ulp off the deadline."""
        try:
            async with asyncio.timeout_at(None if math.isinf(t_s) else self._loop_time(t_s)):
                await self._rearm.wait()
        except TimeoutError:
            return True
        return False

    def _after_call(self) -> None:
        """Send what the session queued."""
        cmd = self._cmd
        for data, addr in self.session.datagrams_to_send():
            if cmd is not None:
                cmd.send(data, addr)

    # -- receiving -------------------------------------------------------------------------------
    async def _receive(self, ch: DatagramChannel, out: Mailbox[MocapFrame],
                       multicast: bool) -> None:
        """Every datagram through :meth:`_on_datagram` as it arrives (``each``: no wake-up
        of this task per frame; a socket delivers one datagram per loop iteration, so a
        reader woken by a frame still runs before the next one replaces it in a
        latest-value mailbox)."""
        await ch.each(lambda payload, sender: self._on_datagram(payload, sender, multicast,
                                                                 out))

    def _on_datagram(self, payload: bytes, sender: Addr, multicast: bool,
                     out: Mailbox[MocapFrame]) -> bool:
        """Handle one datagram; True if it delivered a frame."""
        session = self.session
        events = session.receive_datagram(payload, sender, self.clock.now_s(),
                                          multicast=multicast)
        delivered = False
        for event in events:
            if isinstance(event, _FrameReceived):
                out.put(self._mocap_frame(event))  # the session counted it in stats.frames
                delivered = True
        self._after_call()
        if session.next_deadline_s() != self._armed_s:
            self._rearm.set()
        return delivered

    # -- frames --------------------------------------------------------------------------------
    def _mocap_frame(self, event: N.FrameReceived) -> MocapFrame:
        """The wanted, named bodies of a session frame in the world frame, stamped with their
        capture time (a body nobody asked for is not converted)."""
        frame, names, wanted = event.frame, event.body_names, self.wanted
        bodies: list[BodyPose] = []
        for rb in frame.rigid_bodies:
            name = names.get(rb.id)
            if name is not None and (wanted is None or name in wanted):
                bodies.append(self._body(name, rb))
        latency_s = self._latency_s(frame, event.clock_hz)
        return new_mocap_frame(event.t_rx_s - latency_s, frame.frame_number, tuple(bodies),
                               frame.timestamp_s)

    def _body(self, name: str, rb: N.RigidBody) -> BodyPose:
        """One body in the world frame: :func:`~mocapnav.core.frames.mocap_to_world` and
        :func:`~mocapnav.core.frames.yaw_from_quat_xyzw` of its normalised attitude, written
        out (the same operations) since it runs for every body of every frame."""
        px, py, pz = rb.p_mc_m
        qx, qy, qz, qw = rb.q_mc_xyzw
        valid = bool(rb.params & 0x01)   # rb.tracking_valid
        fin = _isfinite
        finite = (fin(px) and fin(py) and fin(pz) and fin(qx) and fin(qy) and fin(qz)
                  and fin(qw))
        # the squares added in this order (as sum() did them before Python 3.12)
        norm = _sqrt(qx * qx + qy * qy + qz * qz + qw * qw) if finite else math.nan
        if QUAT_NORM_MIN < norm < QUAT_NORM_MAX:
            qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
        elif valid:
            self.stats.bad_poses += 1
            valid = False
        if self.up_axis == "y":   # yup_to_zup_position, yup_to_zup_quat
            p = (px, -pz, py)
            qx, qy, qz = qx, -qz, qy
        else:
            p = rb.p_mc_m
        q = (qx, qy, qz, qw)
        yaw = yaw_from_quat_xyzw(qx, qy, qz, qw) if finite else math.nan
        return new_body_pose(name, p, q, yaw, valid, rb.id)

    def _latency_s(self, frame: N.Frame, clock_hz: int | None) -> float:
        """The frame's system latency from its tick stamps (0 when it has none we trust)."""
        transmit, mid = frame.transmit_ticks, frame.mid_exposure_ticks
        if not clock_hz or not transmit or not mid:
            return 0.0
        latency = (transmit - mid) / clock_hz   # frame.system_latency_s(clock_hz)
        if not 0.0 <= latency <= MAX_LATENCY_S:
            self.stats.latency_rejected += 1
            return 0.0
        st = self.stats
        st.latency_last_s = latency
        st.latency_max_s = latency if st.latency_max_s is None else max(st.latency_max_s, latency)
        return latency


def _ipv4(text: str, what: str) -> ipaddress.IPv4Address:
    try:
        return ipaddress.IPv4Address(text)
    except ValueError:
        raise ValueError(f"{what} must be an IPv4 address, got {text!r}") from None
