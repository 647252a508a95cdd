"""OptiTrack NatNet mocap source (Motive's streaming), unicast or multicast.

One UDP socket is the command channel: we send CONNECT to the server's command port (1510),
it answers SERVERINFO (its NatNet version, the tick rate of its frame timestamps, its data
port); we ask REQUEST_MODELDEF and the MODELDEF names the rigid-body ids frames carry. Every
byte goes through :mod:`mocapnav.codecs.natnet`.

Versions. The first CONNECT uses the NatNet 3 layout (what NatNetLib 3.0 sends, the real
capture's client). When SERVERINFO says 4.x we CONNECT again in the 4.x layout, asking for the
server's own bitstream version, so the server streams exactly the layout it announced, and
then send KEEPALIVE every second while unicast (Motive drops silent unicast clients).

Data. Unicast (the default): frames arrive on the command socket (Motive sends them to the
endpoint that sent CONNECT). Multicast (``multicast_group`` set): a second socket binds
``data_port`` with SO_REUSEADDR and joins the group (see :func:`join_multicast`).

Senders. Command-channel datagrams must come from the server's command address or from its
data port (SERVERINFO) on the same host; multicast data from the server's host. Anything else
is ignored and counted in ``stats.foreign``; undecodable datagrams in ``stats.malformed``.

Model. A frame names bodies only by id. A frame whose params say the tracked-model list changed,
or that carries an id the MODELDEF did not describe, makes us ask for MODELDEF again (at most
once per ``MODELDEF_RETRY_S`` until it arrives); frames keep flowing with the old map meanwhile.
Frames before the first MODELDEF cannot be named and are counted in ``stats.early``.

Time. ``t_s`` is the capture time on the daemon's clock: the receive time minus the frame's
system latency, ``(transmit - mid-exposure) / clock rate`` from its tick timestamps (NatNet
3.0+), else the receive time. The network's own transit time is not in the ticks, so ``t_s`` is
late by it (well under a millisecond on a lab network).

Frames: ``up_axis`` "y" (Motive's default) turns the Y-up stream into the Z-up world with
:mod:`mocapnav.core.frames`; "z" takes the stream as Z-up already.

Silence. No datagram from the server for ``SERVER_SILENCE_S`` while streaming (Motive closed or
restarted; an occlusion does not stop frames) restarts the handshake, with capped backoff.
"""

from __future__ import annotations

import asyncio
import enum
import ipaddress
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, Network
from mocapnav.codecs import natnet as N
from mocapnav.core.frames import yaw_from_quat_xyzw, yup_to_zup_position, yup_to_zup_quat
from mocapnav.core.types import BodyPose, MocapFrame
from mocapnav.errors import LinkError
from mocapnav.interfaces import MocapSource, SourceStats

COMMAND_PORT = 1510
DATA_PORT = 1511
CLIENT_NAME = "mocapnav"
CLIENT_APP_VERSION = (0, 1, 0, 0)
# NatNetLib 3.0 sends this in its CONNECT (the real capture); every Motive since 2.x accepts it.
CONNECT_NATNET_VERSION = (3, 0, 0, 0)
# Motive 3.1 (NatNet 4.x) wants REQUEST_MODELDEF to carry a dataset type mask; older servers
# are asked with the empty payload they answered in the real capture.
MODELDEF_TYPE_MASK = 3
# Motive answers the handshake within milliseconds; a missing answer is a lost datagram or a
# server not running yet. The first retry comes soon; the cap keeps the link quiet (and a
# restarted Motive noticed within seconds) during a long outage.
HANDSHAKE_RETRY_S = 0.5
HANDSHAKE_RETRY_MAX_S = 8.0
# NatNet 4.x unicast: the SDK keeps its subscription with a KEEPALIVE about once a second;
# Motive drops a unicast client it has not heard from for a few seconds.
KEEPALIVE_PERIOD_S = 1.0
# Motive streams continuously (occluded bodies are flagged or left out, the frame still comes),
# so this much silence means the server is gone; longer than a Motive hiccup, shorter than the
# estimator's coasting limit.
SERVER_SILENCE_S = 2.0
# A re-requested MODELDEF is asked again at most this often: a body Motive streams but never
# describes must not turn every frame into a request.
MODELDEF_RETRY_S = 1.0
# Motive's pipeline latency is milliseconds; tick stamps claiming more than this (or less than
# zero) are not trusted, and the frame is stamped with its receive time.
MAX_LATENCY_S = 0.5
# A quaternion this far from unit length is not an attitude: the body is marked untracked
# rather than normalised into an arbitrary yaw.
QUAT_NORM_MIN = 0.5
QUAT_NORM_MAX = 1.5
UP_AXES = ("y", "z")


class SourceState(enum.Enum):
    """Where :meth:`NatNetSource.run` is."""

    IDLE = "idle"              # run() not started
    CONNECTING = "connecting"  # CONNECT sent, waiting for SERVERINFO
    DESCRIBING = "describing"  # SERVERINFO known, waiting for MODELDEF
    STREAMING = "streaming"    # frames are named and delivered


@dataclass
class NatNetSourceStats(SourceStats):
    """:class:`SourceStats` plus the session's history and the per-frame latency."""

    connects: int = 0           # CONNECT messages sent
    sessions: int = 0           # handshakes completed (SERVERINFO then MODELDEF)
    timeouts: int = 0           # streaming sessions given up after SERVER_SILENCE_S
    modeldefs: int = 0          # MODELDEF messages received
    modeldef_requests: int = 0  # REQUEST_MODELDEF messages sent
    early: int = 0              # frames before the first SERVERINFO/MODELDEF (cannot be named)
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
                 bodies: Sequence[str] | None = None, *, command_port: int = COMMAND_PORT,
                 up_axis: str = "y", multicast_group: str | None = None,
                 data_port: int = DATA_PORT, local_host: str | None = None) -> None:
        super().__init__()
        if isinstance(bodies, str):
            raise TypeError(f"bodies must be a sequence of names, got the string {bodies!r}")
        if up_axis not in UP_AXES:
            raise ValueError(f"up_axis must be one of {UP_AXES}, got {up_axis!r}")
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
        self.state = SourceState.IDLE
        self.server_info: N.ServerInfo | None = None
        self.model: N.ModelDef | None = None
        self.last_error: str | None = None
        self._names: dict[int, str] | None = None
        self._cmd: DatagramChannel | None = None
        self._data: DatagramChannel | None = None
        self._server_data: Addr | None = None
        self._connect_layout: tuple[int, int] | None = None  # version of the last CONNECT's layout
        self._last_rx_s = -math.inf
        self._modeldef_wanted = False
        self._modeldef_asked_s = -math.inf
        self._next_keepalive_s = -math.inf
        self._changed = asyncio.Event()

    # -- what the dashboard and `listen` show --------------------------------------------------
    @property
    def version(self) -> tuple[int, int] | None:
        """The stream's NatNet (major, minor), once SERVERINFO arrived."""
        return None if self.server_info is None else self.server_info.version

    @property
    def body_ids(self) -> dict[str, int]:
        """Rigid-body name -> id from the last MODELDEF (every described body)."""
        return {} if self._names is None else {n: i for i, n in self._names.items()}

    @property
    def local_addr(self) -> Addr | None:
        """The command socket's address while running."""
        return None if self._cmd is None else self._cmd.local_addr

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
            self.state = SourceState.IDLE

    async def _open_multicast(self, group: str) -> DatagramChannel:
        # Linux delivers a group's datagrams to a socket bound to the group address, and only
        # those: nothing else arriving on the data port reaches us. Elsewhere bind any address.
        bind = group if sys.platform.startswith("linux") else "0.0.0.0"
        ch = await self.net.datagram((bind, self.data_port), reuse_port=True)
        iface = "0.0.0.0" if _ipv4(self.local_host, "local_host").is_loopback else self.local_host
        try:
            join_multicast(ch, group, iface)
        except OSError as exc:
            ch.close()
            raise LinkError(f"cannot join multicast group {group} on {iface}: {exc}") from exc
        return ch

    async def _drive(self) -> None:
        """Handshake with capped backoff, keepalives, the silence watchdog."""
        cmd = self._cmd
        assert cmd is not None
        delay = HANDSHAKE_RETRY_S
        self._enter(SourceState.CONNECTING)
        while True:
            self._changed.clear()
            if self.state is SourceState.CONNECTING:
                self._send_connect(cmd)
                await self._wait_changed(delay)
                if self.state is SourceState.CONNECTING:
                    delay = min(2.0 * delay, HANDSHAKE_RETRY_MAX_S)
            elif self.state is SourceState.DESCRIBING:
                await self._wait_changed(delay)
                if self.state is SourceState.DESCRIBING:
                    # no MODELDEF: the server may be gone since its SERVERINFO; start over
                    delay = min(2.0 * delay, HANDSHAKE_RETRY_MAX_S)
                    self._enter(SourceState.CONNECTING)
            else:
                delay = HANDSHAKE_RETRY_S
                await self._stream_tick(cmd)

    async def _stream_tick(self, cmd: DatagramChannel) -> None:
        now = self.clock.now_s()
        keepalive = self._keepalive_needed()
        if keepalive and self._next_keepalive_s <= now:
            cmd.send(N.encode(N.KeepAlive()), self.server)
            self._next_keepalive_s = now + KEEPALIVE_PERIOD_S
        if self._modeldef_wanted and now >= self._modeldef_asked_s + MODELDEF_RETRY_S:
            self._request_modeldef()
        deadline = self._last_rx_s + SERVER_SILENCE_S
        if keepalive:
            deadline = min(deadline, self._next_keepalive_s)
        if self._modeldef_wanted:
            deadline = min(deadline, self._modeldef_asked_s + MODELDEF_RETRY_S)
        await self._wait_changed(max(0.0, deadline - now))
        # deadlines are compared exactly as they were computed: a rounding difference would
        # wake us at the deadline to find it not yet reached, again and again
        if (self.state is SourceState.STREAMING
                and self.clock.now_s() >= self._last_rx_s + SERVER_SILENCE_S):
            self.stats.timeouts += 1
            self.last_error = f"nothing from {self._where()} for {SERVER_SILENCE_S} s"
            self._enter(SourceState.CONNECTING)

    async def _wait_changed(self, timeout_s: float) -> None:
        """Until the state changes, or ``timeout_s`` passed."""
        try:
            async with asyncio.timeout(timeout_s):
                await self._changed.wait()
        except TimeoutError:
            pass

    def _enter(self, state: SourceState) -> None:
        self.state = state
        self._changed.set()

    def _keepalive_needed(self) -> bool:
        v = self.version
        return self.multicast_group is None and v is not None and v[0] >= 4

    def _where(self) -> str:
        return f"NatNet server {self.server[0]}:{self.server[1]}"

    # -- sending ---------------------------------------------------------------------------------
    def _send_connect(self, cmd: DatagramChannel) -> None:
        v = self.version
        if v is not None and v[0] >= 4:
            self._send_connect_4x(cmd)
            return
        cmd.send(N.encode(N.Connect(CLIENT_NAME, CLIENT_APP_VERSION, CONNECT_NATNET_VERSION)),
                 self.server)
        self._connect_layout = (3, 0)
        self.stats.connects += 1

    def _send_connect_4x(self, cmd: DatagramChannel) -> None:
        info = self.server_info
        assert info is not None
        cmd.send(N.encode(N.Connect(CLIENT_NAME, CLIENT_APP_VERSION, info.natnet_version,
                                    subscribed_only=False,
                                    bitstream_version=info.natnet_version)), self.server)
        self._connect_layout = info.version
        self.stats.connects += 1

    def _request_modeldef(self) -> None:
        v = self.version
        cmd = self._cmd
        if cmd is None or v is None:
            return
        mask = MODELDEF_TYPE_MASK if v[0] >= 4 else None
        cmd.send(N.encode(N.RequestModelDef(mask)), self.server)
        self._modeldef_asked_s = self.clock.now_s()
        self.stats.modeldef_requests += 1

    def _want_modeldef(self) -> None:
        self._modeldef_wanted = True
        if self.clock.now_s() >= self._modeldef_asked_s + MODELDEF_RETRY_S:
            self._request_modeldef()

    # -- receiving -------------------------------------------------------------------------------
    async def _receive(self, ch: DatagramChannel, out: Mailbox[MocapFrame], data: bool) -> None:
        while True:
            payload, sender = await ch.recv()
            if self._on_datagram(payload, sender, data, out):
                # let a waiting reader take this frame before the next replaces it in the
                # latest-value mailbox (datagrams may have queued up)
                await asyncio.sleep(0)

    def _from_server(self, sender: Addr, data_channel: bool) -> bool:
        if data_channel:
            return sender[0] == self.server[0]
        return sender == self.server or sender == self._server_data

    def _on_datagram(self, payload: bytes, sender: Addr, data_channel: bool,
                     out: Mailbox[MocapFrame]) -> bool:
        """Handle one datagram; True if it delivered a frame."""
        if not self._from_server(sender, data_channel):
            self.stats.foreign += 1
            return False
        t_rx_s = self.clock.now_s()
        if self.version is None and payload[:2] in (b"\x07\x00", b"\x05\x00"):
            self.stats.early += 1  # cannot even be decoded before SERVERINFO
            self._last_rx_s = t_rx_s
            return False
        try:
            event = N.decode(payload, self.version)
        except N.NatNetError as exc:
            self.stats.malformed += 1
            self.last_error = f"{self._where()}: {exc}"
            return False
        self._last_rx_s = t_rx_s
        if isinstance(event, N.Frame):
            return self._on_frame(event, t_rx_s, out)
        if isinstance(event, N.ServerInfo):
            self._on_serverinfo(event)
        elif isinstance(event, N.ModelDef):
            self._on_modeldef(event)
        elif isinstance(event, N.DisconnectByTimeout):
            self.last_error = f"{self._where()} dropped us (timeout)"
            self._enter(SourceState.CONNECTING)
        return False

    def _on_serverinfo(self, info: N.ServerInfo) -> None:
        old = self.version
        self.server_info = info
        if info.is_multicast and self.multicast_group is None:
            # Motive still answers commands, but its frames go to the group, not to us
            self.last_error = (f"{self._where()} streams multicast to {info.multicast_group}:"
                               f"{info.data_port}; set multicast_group to receive frames")
        if info.data_port:
            self._server_data = (self.server[0], info.data_port)
        v = info.version
        if old is not None and old != v:
            self._names = None  # another stream layout: its ids must be described again
        if self.state is SourceState.CONNECTING or (old is not None and old != v):
            cmd = self._cmd
            assert cmd is not None
            if v[0] >= 4 and self._connect_layout != v:
                self._send_connect_4x(cmd)
            self._request_modeldef()
            self._enter(SourceState.DESCRIBING)

    def _on_modeldef(self, model: N.ModelDef) -> None:
        self.stats.modeldefs += 1
        self.model = model
        self._names = {rb.id: rb.name for rb in model.rigid_bodies}
        self._modeldef_wanted = False
        if self.state is SourceState.DESCRIBING:
            self.stats.sessions += 1
            self._enter(SourceState.STREAMING)

    def _on_frame(self, frame: N.Frame, t_rx_s: float, out: Mailbox[MocapFrame]) -> bool:
        names = self._names
        if names is None:
            self.stats.early += 1
            return False
        if frame.tracked_models_changed:
            self._want_modeldef()
        bodies: list[BodyPose] = []
        unknown = False
        for rb in frame.rigid_bodies:
            name = names.get(rb.id)
            if name is None:
                unknown = True
            elif self.wanted is None or name in self.wanted:
                bodies.append(self._body(name, rb))
        if unknown:
            self._want_modeldef()
        out.put(MocapFrame(t_rx_s - self._latency_s(frame), frame.frame_number, tuple(bodies)))
        self.stats.frames += 1
        return True

    def _body(self, name: str, rb: N.RigidBody) -> BodyPose:
        p, q = rb.p_mc_m, rb.q_mc_xyzw
        valid = rb.tracking_valid
        finite = all(map(math.isfinite, p)) and all(map(math.isfinite, q))
        norm = math.sqrt(sum(c * c for c in q)) if finite else math.nan
        if QUAT_NORM_MIN < norm < QUAT_NORM_MAX:
            q = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
        elif valid:
            self.stats.bad_poses += 1
            valid = False
        if self.up_axis == "y":
            p, q = yup_to_zup_position(*p), yup_to_zup_quat(*q)
        yaw = yaw_from_quat_xyzw(*q) if finite else math.nan
        return BodyPose(name, p, q, yaw, tracking_valid=valid, id=rb.id)

    def _latency_s(self, frame: N.Frame) -> float:
        """The frame's system latency from its tick stamps (0 when it has none we trust)."""
        info = self.server_info
        hz = info.clock_hz if info is not None else None
        if not hz or not frame.transmit_ticks or not frame.mid_exposure_ticks:
            return 0.0
        latency = frame.system_latency_s(hz)
        if not 0.0 <= latency <= MAX_LATENCY_S:
            self.stats.latency_rejected += 1
            return 0.0
        st = self.stats
        st.latency_last_s = latency
        st.latency_max_s = latency if st.latency_max_s is None else max(st.latency_max_s, latency)
        return latency


def join_multicast(ch: DatagramChannel, group: str, iface: str = "0.0.0.0") -> bool:
    """Join ``group`` on the interface with address ``iface`` (0.0.0.0: the kernel's choice).
    Returns False for a channel without a kernel socket (:class:`~mocapnav.aio.net.
    MemoryNetwork` addresses the group directly). Raises OSError when the kernel refuses."""
    return ch.join_multicast(group, iface)


def _ipv4(text: str, what: str) -> ipaddress.IPv4Address:
    try:
        return ipaddress.IPv4Address(text)
    except ValueError:
        raise ValueError(f"{what} must be an IPv4 address, got {text!r}") from None
