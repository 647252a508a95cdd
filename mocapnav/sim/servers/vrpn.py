"""The simulator as a VRPN server (TCP-only mode), as Motive's VRPN streaming presents it.

One device per body the simulator tracks (the drone's rigid-body name and each obstacle's),
each reporting its pose as sensor 0 of ``vrpn_Tracker Pos_Quat``. Every simulated mocap frame
becomes one report per visible body, sent to every connected client; a body that is occluded
(absent from the frame, or present with tracking invalid) is simply not reported, as Motive
does. Reports are stamped with the frame's capture time: simulator seconds + ``VRPN_EPOCH_S``.

Positions and quaternions go out in the mocap's native frame: with ``up_axis`` "y" (Motive's
default) the world's Z-up poses are turned Y-up, the inverse of what a client does on receipt.

Writes never wait: a client whose stream is backed up (too slow to read) or gone is dropped
and counted, so it cannot hold back the others or the simulator. Every byte is made by
:mod:`mocapnav.codecs.vrpn`.
"""

from __future__ import annotations

import asyncio
import enum
from dataclasses import dataclass

from mocapnav.aio.net import LOOPBACK, Addr, ByteStream, NetError, Network, Server
from mocapnav.codecs.vrpn import DEFAULT_PORT, VrpnError, VrpnServer
from mocapnav.core.frames import check_up_axis, world_to_mocap
from mocapnav.sim.model.simulator import SimFrame
from mocapnav.sim.peer import SimPeer

POSE_SENSOR = 0
# VRPN stamps are Unix seconds; the simulator counts from 0. A fixed, whole-second epoch keeps
# runs reproducible and keeps stamps - epoch exact to the wire's microsecond.
VRPN_EPOCH_S = 1_700_000_000
READ_BYTES = 65536


class EndpointState(enum.Enum):
    IDLE = "idle"          # not listening yet
    SERVING = "serving"    # listening; frames go to every client
    CLOSED = "closed"


@dataclass
class EndpointStats:
    accepted: int = 0      # client connections
    dropped: int = 0       # clients dropped because they were too slow or their stream broke
    malformed: int = 0     # clients dropped for sending bytes no VRPN peer sends
    reports: int = 0       # Pos_Quat reports queued, summed over clients



class _Client:
    __slots__ = ("alive", "stream", "vrpn")

    def __init__(self, stream: ByteStream, vrpn: VrpnServer) -> None:
        self.stream = stream
        self.vrpn = vrpn
        self.alive = True


class VrpnServerEndpoint:
    """Serves the peer's mocap frames over VRPN on TCP ``host``:``port`` (0: any free port)."""

    def __init__(self, peer: SimPeer, net: Network, host: str = LOOPBACK,
                 port: int = DEFAULT_PORT, *, up_axis: str = "y") -> None:
        check_up_axis(up_axis)
        scenario = peer.sim.scenario
        self.devices = tuple(dict.fromkeys(
            (scenario.drone_name, *(ob.name for ob in scenario.obstacles))))
        VrpnServer(self.devices)  # raises VrpnError (a ValueError) for a name VRPN cannot carry
        self.peer = peer
        self.net = net
        self.host = host
        self.port = port
        self.up_axis = up_axis
        self.state = EndpointState.IDLE
        self.stats = EndpointStats()
        self._server: Server | None = None
        self._clients: set[_Client] = set()
        self._device_set = frozenset(self.devices)

    @property
    def local_addr(self) -> Addr:
        """Where we listen (after :meth:`start`)."""
        if self._server is None:
            raise RuntimeError("VrpnServerEndpoint.start() has not run")
        return self._server.local_addr

    @property
    def clients(self) -> int:
        return len(self._clients)

    async def start(self) -> Addr:
        """Listen and subscribe to the peer's frames; returns the address (for port 0)."""
        if self._server is None:
            self._server = await self.net.serve((self.host, self.port), self._serve_client)
            self.peer.subscribe(self.on_frame)
            self.state = EndpointState.SERVING
        return self._server.local_addr

    async def run(self) -> None:
        """Serve until cancelled."""
        await self.start()
        try:
            await asyncio.Event().wait()
        finally:
            self.close()

    def close(self) -> None:
        self.state = EndpointState.CLOSED
        if self._server is not None:
            self._server.close()
        for client in list(self._clients):
            self._forget(client)

    # -- one client ----------------------------------------------------------------------------
    def _vrpn_now_s(self) -> float:
        return VRPN_EPOCH_S + self.peer.sim_time_s()

    async def _serve_client(self, stream: ByteStream) -> None:
        if self.state is not EndpointState.SERVING:
            stream.close()
            return
        client = _Client(stream, VrpnServer(self.devices))
        self._clients.add(client)
        self.stats.accepted += 1
        try:
            stream.write(client.vrpn.initial_bytes())
            while client.alive:
                data = await stream.read(READ_BYTES)
                if not data:
                    return
                # the client's cookie makes the codec queue our descriptions; pings get pongs
                client.vrpn.feed(data, self._vrpn_now_s())
                self._flush(client)
        except VrpnError:
            self.stats.malformed += 1
        except NetError:
            if client.alive:
                self.stats.dropped += 1
        finally:
            self._forget(client)

    def _flush(self, client: _Client) -> None:
        data = client.vrpn.data_to_send()
        if data:
            client.stream.write(data)  # NetError when the client is too slow or gone

    def _forget(self, client: _Client) -> None:
        client.alive = False
        self._clients.discard(client)
        client.stream.close()

    # -- frames --------------------------------------------------------------------------------
    def on_frame(self, frame: SimFrame, t_clock_capture_s: float) -> None:
        """The peer's frame callback: one Pos_Quat per visible body to every client."""
        if self.state is not EndpointState.SERVING or not self._clients:
            return
        t_vrpn_s = VRPN_EPOCH_S + frame.t_capture_s
        reports = []
        for body in frame.bodies:
            if not body.tracking_valid or body.name not in self._device_set:
                continue
            p, q = body.p_w_m, body.q_wb_xyzw
            p, q = world_to_mocap(p, q, self.up_axis)
            reports.append((body.name, p, q))
        if not reports:
            return
        for client in list(self._clients):
            try:
                for name, p, q in reports:
                    if client.vrpn.send_pose(name, POSE_SENSOR, p, q, t_vrpn_s):
                        self.stats.reports += 1
                self._flush(client)
            except (NetError, VrpnError):
                self.stats.dropped += 1
                self._forget(client)
