"""The simulator served over NatNet, as Motive serves it to a unicast client.

:class:`NatNetServerEndpoint` binds the command port and answers what Motive answers: CONNECT
with SERVERINFO, REQUEST_MODELDEF with one rigid body per tracked body (the drone id 1, the
obstacles 2.. in mission order), REQUEST "FrameRate" with the mocap rate, any other request
with UNRECOGNIZED_REQUEST, ECHOREQUEST with ECHORESPONSE. Every simulator frame is streamed as
FRAMEOFDATA to every client that sent CONNECT, at the address it sent it from (Motive 3.x
unicast). Every byte goes through :mod:`mocapnav.codecs.natnet`.

Frames are in the mocap's native frame: Z-up world -> Motive Y-up when ``up_axis`` is "y"
(the inverse of :func:`mocapnav.core.frames.yup_to_zup_position` / ``_quat``). Tick stamps
count ``CLOCK_HZ`` ticks of simulator time: mid-exposure at the capture, transmit at the
delivery, so a client's ``(transmit - mid-exposure) / clock rate`` is the simulated latency.
A body the simulator reports occluded is absent, or present with tracking-valid cleared, as
the simulator says.

NatNet 4.x unicast: a client not heard from (KEEPALIVE or any other message) for
``CLIENT_TIMEOUT_S`` is dropped and told so with DISCONNECTBYTIMEOUT. At most ``MAX_CLIENTS``
are served (a 3.x client never speaks again after CONNECT, so it cannot time out): a new one
past that replaces the one heard from longest ago, so a flood of CONNECTs cannot make the
simulator stream to every address it was sent from.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from mocapnav.aio.net import LOOPBACK, Addr, DatagramChannel, Network
from mocapnav.codecs import natnet as N
from mocapnav.core.frames import check_up_axis, world_to_mocap
from mocapnav.core.types import BodyPose
from mocapnav.sim.model.simulator import SimFrame
from mocapnav.sim.peer import SimPeer

APP_NAME = "mocapnav sim"
APP_VERSION = (0, 1, 0, 0)
SUPPORTED_VERSIONS = ((3, 0), (4, 1))
# Ticks per second of the frame tick stamps: microseconds resolve the simulated latency
# (milliseconds) finely and keep a day of simulated time far inside uint64.
CLOCK_HZ = 1_000_000
DRONE_ID = 1
# Motive forgets a NatNet 4.x unicast client it has not heard from for a few seconds; the SDK
# client sends KEEPALIVE every second, so three missed ones mean it is gone.
CLIENT_TIMEOUT_S = 3.0
MAX_CLIENTS = 8
# Motive's mean marker error for a well-calibrated rigid body (metres); reported for tracked
# bodies only, as Motive reports 0 for a lost one.
MEAN_ERROR_M = 0.0005
# Share of the latency before the camera data reaches the host (the rest is Motive's
# processing): only splits system latency into its camera and software parts.
CAMERA_LATENCY_SHARE = 0.5


class EndpointState(enum.Enum):
    IDLE = "idle"          # not bound
    SERVING = "serving"    # bound, answering and streaming
    CLOSED = "closed"      # run() ended


@dataclass
class EndpointStats:
    requests: int = 0          # command datagrams handled
    malformed: int = 0         # undecodable datagrams, dropped
    frames_sent: int = 0       # FRAMEOFDATA datagrams sent (one per client per frame)
    clients_dropped: int = 0   # 4.x clients dropped for silence


@dataclass
class _Client:
    addr: Addr
    last_heard_s: float



class NatNetServerEndpoint:
    """Serves ``peer``'s simulator as a NatNet ``version`` server on ``host:command_port``
    (0: an ephemeral port; read :attr:`local_addr` after :meth:`start`)."""

    def __init__(self, peer: SimPeer, net: Network, host: str = LOOPBACK,
                 command_port: int = N.COMMAND_PORT, *, version: tuple[int, int] = (3, 0),
                 up_axis: str = "y") -> None:
        version = (int(version[0]), int(version[1]))
        if version not in SUPPORTED_VERSIONS:
            raise ValueError(f"NatNet version {version} not served; one of {SUPPORTED_VERSIONS}")
        check_up_axis(up_axis)
        self.peer = peer
        self.net = net
        self.host = host
        self.command_port = command_port
        self.version = version
        self.up_axis = up_axis
        self.state = EndpointState.IDLE
        self.stats = EndpointStats()
        self.clients: dict[Addr, _Client] = {}
        scenario = peer.sim.scenario
        names = [scenario.drone_name] + [ob.name for ob in scenario.obstacles]
        self.body_ids: dict[str, int] = {n: DRONE_ID + i for i, n in enumerate(names)}
        self._ch: DatagramChannel | None = None
        self._subscribed = False

    @property
    def local_addr(self) -> Addr:
        if self._ch is None:
            raise RuntimeError("the NatNet endpoint is not bound: await start() first")
        return self._ch.local_addr

    async def start(self) -> Addr:
        """Bind the command port and subscribe to the simulator's frames."""
        if self._ch is None:
            self._ch = await self.net.datagram((self.host, self.command_port))
            self.state = EndpointState.SERVING
        if not self._subscribed:
            self.peer.subscribe(self._on_frame, sends_on=self.net)
            self._subscribed = True
        return self._ch.local_addr

    async def run(self) -> None:
        """Answer commands until cancelled (frames go out from the simulator's callback)."""
        await self.start()
        ch = self._ch
        assert ch is not None
        try:
            while True:
                data, sender = await ch.recv()
                self._on_datagram(ch, data, sender)
        finally:
            ch.close()
            self._ch = None
            self.clients.clear()
            self.state = EndpointState.CLOSED

    # -- the command channel -----------------------------------------------------------------
    def _ticks(self, t_sim_s: float) -> int:
        return max(0, round(t_sim_s * CLOCK_HZ))

    def _on_datagram(self, ch: DatagramChannel, data: bytes, sender: Addr) -> None:
        try:
            event = N.decode(data, self.version)
        except N.NatNetError:
            self.stats.malformed += 1
            return
        self.stats.requests += 1
        now = self.peer.clock.now_s()
        client = self.clients.get(sender)
        if client is not None:
            client.last_heard_s = now
        reply: N.NatNetEvent | None = None
        if isinstance(event, N.Connect):
            if sender not in self.clients and len(self.clients) >= MAX_CLIENTS:
                oldest = min(self.clients.values(), key=lambda c: c.last_heard_s)
                del self.clients[oldest.addr]
                self.stats.clients_dropped += 1
            self.clients[sender] = _Client(sender, now)
            reply = self._server_info(ch)
        elif isinstance(event, N.RequestModelDef):
            reply = self._model()
        elif isinstance(event, N.Request):
            if event.command.split(",", 1)[0].strip().lower() == "framerate":
                reply = N.Response.from_float(self.peer.sim.mocap.rate_hz)
            else:
                reply = N.UnrecognizedRequest()
        elif isinstance(event, N.EchoRequest):
            reply = N.EchoResponse(event.client_stamp, self._ticks(self.peer.sim_time_s()))
        elif isinstance(event, N.Disconnect):
            self.clients.pop(sender, None)
        # KEEPALIVE: hearing from the client was the point; other messages are not answered
        if reply is not None:
            ch.send(N.encode(reply, self.version), sender)

    def _server_info(self, ch: DatagramChannel) -> N.ServerInfo:
        return N.ServerInfo(APP_NAME, APP_VERSION, (*self.version, 0, 0), clock_hz=CLOCK_HZ,
                            data_port=ch.local_addr[1], is_multicast=False,
                            multicast_group="0.0.0.0")

    def _model(self) -> N.ModelDef:
        return N.ModelDef(tuple(N.RigidBodyDescription(name, rb_id)
                                for name, rb_id in self.body_ids.items()))

    # -- the stream --------------------------------------------------------------------------
    def _on_frame(self, frame: SimFrame, t_capture_clock_s: float) -> None:
        ch = self._ch
        clients = self.clients
        if ch is None or not clients:
            return
        peer = self.peer
        now = peer.clock.now_s()
        if self.version[0] >= 4:
            self._drop_silent(ch, now)
        t_capture = frame.t_capture_s
        t_tx = max(frame.t_deliver_s, now - peer.t0_clock_s)   # peer.sim_time_s(), at this now
        t_rx = t_capture + CAMERA_LATENCY_SHARE * (t_tx - t_capture)
        rigid_body = self._rigid_body
        bodies = [rb for b in frame.bodies if (rb := rigid_body(b)) is not None]
        # the three stamps as _ticks makes them
        data = N.encode_frame_of_data(self.version, frame.frame_number, bodies, t_capture,
                                      max(0, round(t_capture * CLOCK_HZ)),
                                      max(0, round(t_rx * CLOCK_HZ)),
                                      max(0, round(t_tx * CLOCK_HZ)))
        send = ch.send
        stats = self.stats
        for addr in clients:
            send(data, addr)
            stats.frames_sent += 1

    def _rigid_body(self, body: BodyPose) -> tuple | None:
        """A body as encode_frame_of_data takes it: (id, p, q, mean error, params), the
        fields of the N.RigidBody it stands for, in the mocap frame; None: not streamed."""
        rb_id = self.body_ids.get(body.name)
        if rb_id is None:
            return None
        p, q = body.p_w_m, body.q_wb_xyzw
        p, q = world_to_mocap(p, q, self.up_axis)
        valid = body.tracking_valid
        return (rb_id, p, q, MEAN_ERROR_M if valid else 0.0, 0x01 if valid else 0x00)

    def _drop_silent(self, ch: DatagramChannel, now: float) -> None:
        for addr, client in list(self.clients.items()):
            if now - client.last_heard_s > CLIENT_TIMEOUT_S:
                del self.clients[addr]
                self.stats.clients_dropped += 1
                ch.send(N.encode(N.DisconnectByTimeout()), addr)
