"""NatNetSource (the NatNet client adapter) and NatNetServerEndpoint (the simulator served as
Motive serves it): the real Motive 2.1 session replayed from a tiny fake server over real
sockets, foreign and malformed datagrams, the MODELDEF re-request, handshake retries and
reconnects on the simulated clock, the simulator's poses round-tripped through NatNet 3.0 and
4.1, and hover missions flown with NatNet as the mocap.
"""

from __future__ import annotations

import ast
import asyncio
import contextlib
import dataclasses
import math
import re
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from mocapnav.adapters import natnet as NS
from mocapnav.adapters.natnet import NatNetSource, SourceState
from mocapnav.aio.clock import Clock
from mocapnav.aio.net import Addr, MemoryNetwork, Network, SocketNetwork
from mocapnav.codecs import natnet as N
from mocapnav.config import Config
from mocapnav.core.frames import wrap_to_pi
from mocapnav.mission import Mission, ObstacleSpec, Occlusion, load_mission
from mocapnav.runtime.assembly import FlightResult
from mocapnav.sim.servers import natnet as NE
from mocapnav.sim.servers.natnet import NatNetServerEndpoint
from mocapnav.sim.model.simulator import SimFrame, SimScenario, Simulator
from mocapnav.sim.peer import SimPeer
from mocapnav.sim.scenario import scenario_of

from helpers import Recorder, mocap_flight, pcapng, run_virtual, stop, until

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "natnet-motive-2.1"
SERVERINFO = (FIXTURES / "serverinfo_packet_v3.bin").read_bytes()
MODELDEF = (FIXTURES / "modeldef_packet_v3.bin").read_bytes()
MOTIVE_CLOCK_HZ = 3312787            # the fixtures README: SERVERINFO of Motive 2.1
NETS = [pytest.param(SocketNetwork, id="sockets"), pytest.param(MemoryNetwork, id="memory")]


TRAFFIC = list(pcapng().read_udp(FIXTURES / "traffic.pcapng"))
FRAMES = [d.payload for d in TRAFFIC if d.payload[:2] == b"\x07\x00"]  # 162734..163251


def hand_decode(label: str) -> object:
    """A value of HAND_DECODE_mocapframe_packet_v3.txt (the field-by-field decode of frame
    162734, written without our codec): the text after '= ' on the line labelled ``label``."""
    for line in (FIXTURES / "HAND_DECODE_mocapframe_packet_v3.txt").read_text().splitlines():
        m = re.match(r"\s*\d+\.\.\s*\d+\s+[0-9a-f]+\s+\S+\s+(.*?) = (.*)$", line)
        if m and m.group(1).strip().startswith(label):
            return ast.literal_eval(m.group(2).split()[0] if "(" not in m.group(2)
                                    else m.group(2))
    raise KeyError(label)


def rotation(q_xyzw: tuple[float, ...]) -> np.ndarray:
    """The 3x3 rotation matrix of a unit quaternion (x, y, z, w)."""
    x, y, z, w = np.asarray(q_xyzw, dtype=float) / np.linalg.norm(q_xyzw)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


# Y-up -> Z-up is the frame change C = Rx(+90 deg): p_w = C p_mc, R_w = C R_mc C^T
C_YUP_TO_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


class FakeMotive:
    """A Motive stand-in that answers with real captured bytes: CONNECT -> the real SERVERINFO,
    REQUEST_MODELDEF -> the next of ``modeldefs`` (the last one repeats). It records what it
    receives; a test streams frames to the client with :meth:`send`."""

    def __init__(self, net: Network, modeldefs: list[bytes] | None = None,
                 serverinfo: bytes = SERVERINFO, version: tuple[int, int] = (3, 0)) -> None:
        self.net = net
        self.modeldefs = modeldefs or [MODELDEF]
        self.serverinfo = serverinfo
        self.version = version
        self.received: list[N.NatNetEvent] = []
        self.client: Addr | None = None
        self.modeldef_requests = 0

    async def start(self) -> Addr:
        self.ch = await self.net.datagram()
        return self.ch.local_addr

    async def run(self) -> None:
        while True:
            data, sender = await self.ch.recv()
            event = N.decode(data, self.version)
            self.received.append(event)
            if isinstance(event, N.Connect):
                self.client = sender
                self.ch.send(self.serverinfo, sender)
            elif isinstance(event, N.RequestModelDef):
                i = min(self.modeldef_requests, len(self.modeldefs) - 1)
                self.modeldef_requests += 1
                self.ch.send(self.modeldefs[i], sender)

    def send(self, datagram: bytes) -> None:
        assert self.client is not None
        self.ch.send(datagram, self.client)


async def streaming_source(net: Network, bodies: list[str] | None = None,
                           **fake: object) -> tuple[FakeMotive, NatNetSource, Recorder, list]:
    """A FakeMotive and a NatNetSource talking to it, handshake done."""
    server = FakeMotive(net, **fake)  # type: ignore[arg-type]
    addr = await server.start()
    clock = Clock()
    source = NatNetSource(net, clock, addr[0], bodies, command_port=addr[1])
    out = Recorder(clock)
    tasks = [asyncio.create_task(server.run()), asyncio.create_task(source.run(out))]
    await until(lambda: source.state is SourceState.STREAMING, 2.0, "the handshake")
    return server, source, out, tasks


async def feed(server: FakeMotive, source: NatNetSource, datagrams: list[bytes],
               batch: int = 32) -> None:
    """Send datagrams from the server in batches, each handled before the next (a burst
    larger than the receive queue would drop some)."""
    st = source.stats
    for i in range(0, len(datagrams), batch):
        chunk = datagrams[i:i + batch]
        target = st.frames + st.malformed + st.early + len(chunk)
        for d in chunk:
            server.send(d)
        await until(lambda t=target: st.frames + st.malformed + st.early >= t, 2.0, "delivery")


async def stream(server: FakeMotive, first: int, duration_s: float,
                 bodies: tuple[N.RigidBody, ...], version: tuple[int, int] = (3, 0)) -> None:
    """Stream frames ``first``, ``first + 1``... at 120 Hz for ``duration_s`` (as Motive does:
    a silent server would be reconnected)."""
    for n in range(first, first + round(duration_s * 120)):
        server.send(frame_bytes(n, bodies, version=version))
        await asyncio.sleep(1 / 120)


def frame_bytes(number: int, bodies: tuple[N.RigidBody, ...], params: int = 0,
                version: tuple[int, int] = (3, 0)) -> bytes:
    return N.encode(N.Frame(number, bodies, params=params), version)


# --------------------------------------------------------------------------- construction


def test_constructor_validates() -> None:
    net, clock = MemoryNetwork(), object()
    with pytest.raises(ValueError, match="up_axis"):
        NatNetSource(net, clock, up_axis="x")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="string"):
        NatNetSource(net, clock, "127.0.0.1", "drone")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="IPv4"):
        NatNetSource(net, clock, "motive.local")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="multicast"):
        NatNetSource(net, clock, multicast_group="10.0.0.1")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="command_port"):
        NatNetSource(net, clock, command_port=0)  # type: ignore[arg-type]
    s = NatNetSource(net, clock, "10.0.0.5", ["drone"])  # type: ignore[arg-type]
    assert s.local_host == "0.0.0.0" and s.server == ("10.0.0.5", 1510)
    assert NatNetSource(net, clock).local_host == "127.0.0.1"  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="version"):
        NatNetServerEndpoint(SimPeer.__new__(SimPeer), net, version=(2, 0))
    assert run_virtual(lambda: net.datagram()).join_multicast("239.255.42.99") is False


def test_module_constants() -> None:
    assert NS.BACKOFF_START_S < NS.BACKOFF_MAX_S     # the handshake's back-off (aio)
    assert NS.KEEPALIVE_PERIOD_S < NE.CLIENT_TIMEOUT_S  # our keepalives keep us subscribed
    assert NS.SERVER_SILENCE_S > 1.0 / 100              # many frame periods at Motive's rates
    assert NS.MODELDEF_RETRY_S > 0 and NS.MAX_LATENCY_S > 0


# --------------------------------------------------------------------------- (a) real Motive


@pytest.mark.asyncio
async def test_real_motive_session_over_sockets() -> None:
    """The real SERVERINFO, MODELDEF and 518 frames, over real UDP sockets."""
    server, source, out, tasks = await streaming_source(SocketNetwork(), ["RaceQuad"])
    try:
        # the handshake in NatNet 3 layout, as NatNetLib 3.0 sent it in the capture
        connect = next(e for e in server.received if isinstance(e, N.Connect))
        assert connect.natnet_version == (3, 0, 0, 0) and connect.bitstream_version is None
        assert N.RequestModelDef() in server.received       # no type mask for NatNet 3.0
        assert source.version == (3, 0) and source.body_ids == {"RaceQuad": 2}
        await feed(server, source, FRAMES)
    finally:
        await stop(*tasks)
    st = source.stats
    assert (st.frames, st.malformed, st.foreign, st.early) == (len(FRAMES), 0, 0, 0)
    numbers = [f.frame_number for f in out.frames]
    assert numbers == list(range(162734, 162734 + len(FRAMES)))

    first = out.frames[0]
    (body,) = first.bodies
    assert (body.name, body.id, body.tracking_valid) == ("RaceQuad", 2, True)
    p_mc = np.array(hand_decode("RB pos x,y,z"))
    q_mc = hand_decode("RB quat qx,qy,qz,qw")
    np.testing.assert_allclose(body.p_w_m, C_YUP_TO_ZUP @ p_mc, atol=1e-7)
    np.testing.assert_allclose(body.p_w_m, (0.17445, 0.73430, 1.44713), atol=5e-6)
    r_w = C_YUP_TO_ZUP @ rotation(q_mc) @ C_YUP_TO_ZUP.T
    np.testing.assert_allclose(rotation(body.q_wb_xyzw), r_w, atol=1e-6)
    assert body.yaw_w_rad == pytest.approx(math.atan2(r_w[1, 0], r_w[0, 0]), abs=1e-6)

    # capture time = receive time - (transmit - mid-exposure) / clock rate
    latency = (hand_decode("transmit") - hand_decode("camera mid-exposure")) / MOTIVE_CLOCK_HZ
    assert latency == pytest.approx(0.0055, abs=1e-4)
    # (put after receipt: exact below, a scheduling delay above)
    assert latency <= out.put_s[0] - first.t_s < latency + 5e-3
    assert 0.004 < st.latency_max_s < 0.02 and st.latency_last_s is not None


# --------------------------------------------------------------------------- (b) (c) input


@pytest.mark.asyncio
@pytest.mark.parametrize("make", NETS)
async def test_datagrams_from_other_addresses_are_ignored_and_counted(make) -> None:
    net = make()
    server, source, out, tasks = await streaming_source(net, ["RaceQuad"])
    intruder = await net.datagram()
    try:
        for d in FRAMES[:5] + [SERVERINFO, MODELDEF[:20]]:
            intruder.send(d, source.local_addr)
        await until(lambda: source.stats.foreign == 7, 2.0, "the intruder's datagrams")
        assert out.frames == [] and source.stats.malformed == 0
        server.send(FRAMES[0])                       # the real server is still heard
        await until(lambda: len(out.frames) == 1, 2.0)
    finally:
        intruder.close()
        await stop(*tasks)
    assert source.stats.foreign == 7 and out.frames[0].frame_number == 162734


def _mutations(n: int, seed: int) -> list[bytes]:
    """Seeded bit flips, byte overwrites and truncations of real frames (header kept)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        b = bytearray(FRAMES[int(rng.integers(len(FRAMES)))])
        kind = rng.integers(3)
        if kind == 0:
            for _ in range(int(rng.integers(1, 4))):
                i = int(rng.integers(4, len(b)))
                b[i] ^= 1 << int(rng.integers(8))
        elif kind == 1:
            i = int(rng.integers(4, len(b)))
            b[i] = int(rng.integers(256))
        else:
            del b[int(rng.integers(4, len(b))):]
        out.append(bytes(b))
    return out


@pytest.mark.asyncio
@pytest.mark.parametrize("make", NETS)
async def test_malformed_datagrams_are_counted_and_never_crash(make) -> None:
    frame = FRAMES[0]
    longer = struct.pack("<HH", 7, len(frame) - 4 + 10) + frame[4:]       # header overstates
    padded = frame[:-6] + b"\0\0\0\0" + frame[-6:]
    padded = struct.pack("<HH", 7, len(padded) - 4) + padded[4:]          # layout overruns
    # (no empty datagram: asyncio's UDP transport does not send one)
    junk = [b"\x07", b"\x07\x00\x00", frame[:-1], frame[:100], longer, padded, MODELDEF[:60],
            SERVERINFO[:50], b"\x01\x00\xff\xff" + bytes(8)]
    server, source, out, tasks = await streaming_source(make(), ["RaceQuad"])
    try:
        await feed(server, source, junk)
        st = source.stats
        assert (st.malformed, st.frames) == (len(junk), 0)
        fuzz = _mutations(400, seed=7)
        await feed(server, source, fuzz)
        assert st.malformed + st.frames == len(junk) + len(fuzz)
        assert 0 < st.malformed - len(junk) < len(fuzz)    # some survive a flipped bit
        assert source.state is SourceState.STREAMING and source.body_ids == {"RaceQuad": 2}
        before = len(out.frames)
        await feed(server, source, [FRAMES[3]])
        assert len(out.frames) == before + 1 and out.frames[-1].frame_number == 162737
        assert out.frames[-1].bodies[0].p_w_m == pytest.approx((0.17444, 0.73431, 1.44713),
                                                               abs=2e-5)
    finally:
        await stop(*tasks)


def test_frames_before_the_model_are_counted_early() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        server = FakeMotive(net)
        addr = await server.start()
        source = NatNetSource(net, Clock(), addr[0], ["RaceQuad"], command_port=addr[1])
        out = Recorder()
        t = asyncio.create_task(source.run(out))
        await asyncio.sleep(0)
        # the server streams before it has answered (multicast Motive does): nothing to name
        server.client = source.local_addr
        server.send(FRAMES[0])                     # before SERVERINFO: cannot even decode
        await until(lambda: source.stats.early == 1, 1.0)
        s = asyncio.create_task(server.run())
        await until(lambda: source.state is SourceState.STREAMING, 2.0)
        server.send(FRAMES[1])
        await until(lambda: len(out.frames) == 1, 1.0)
        await stop(t, s)
        assert source.stats.early == 1 and source.stats.malformed == 0
        assert out.frames[0].frame_number == 162735

    run_virtual(main)


# --------------------------------------------------------------------------- (d) MODELDEF


RACEQUAD = N.RigidBody(2, (0.1, 1.2, -0.3), (0.0, 0.0, 0.0, 1.0))
BOX = N.RigidBody(5, (1.0, 0.5, 2.0), (0.0, math.sin(0.25), 0.0, math.cos(0.25)))
MODEL_2 = N.encode(N.ModelDef((N.RigidBodyDescription("RaceQuad", 2),
                               N.RigidBodyDescription("Box", 5))), (3, 0))


@pytest.mark.parametrize("trigger", ["model_list_changed", "unknown_id"])
def test_modeldef_is_requested_again(trigger: str) -> None:
    async def main() -> None:
        net = MemoryNetwork()
        server, source, out, tasks = await streaming_source(net, ["RaceQuad", "Box"],
                                                            modeldefs=[MODELDEF, MODEL_2])
        assert server.modeldef_requests == 1
        await stream(server, 1, 2 * NS.MODELDEF_RETRY_S, (RACEQUAD,))
        assert server.modeldef_requests == 1          # nothing changed: no request
        if trigger == "model_list_changed":
            changed = [frame_bytes(n, (RACEQUAD,), params=0x02) for n in range(2, 12)]
        else:
            changed = [frame_bytes(n, (RACEQUAD, BOX)) for n in range(2, 12)]
        await feed(server, source, changed)         # ten frames in a row, one request
        await until(lambda: source.stats.modeldefs == 2, 0.1, "the second MODELDEF")
        assert source.stats.timeouts == 0 and source.stats.sessions == 1
        assert server.modeldef_requests == 2 and source.stats.modeldef_requests == 2
        assert source.body_ids == {"RaceQuad": 2, "Box": 5}
        assert all(f.body("Box") is None for f in out.frames)   # 5 was not named yet
        await feed(server, source, [frame_bytes(12, (RACEQUAD, BOX))])
        box = out.frames[-1].body("Box")
        assert box is not None and box.id == 5
        assert box.p_w_m == pytest.approx((1.0, -2.0, 0.5))
        assert box.yaw_w_rad == pytest.approx(0.5)     # 0.5 rad about Motive's +y = world +z
        await stream(server, 13, 3 * NS.MODELDEF_RETRY_S, (RACEQUAD, BOX))
        assert server.modeldef_requests == 2 and len(out.frames) == 240 + 10 + 1 + 360
        await stop(*tasks)

    run_virtual(main)


def test_a_body_never_described_is_asked_for_at_a_bounded_rate() -> None:
    async def main() -> None:
        server, source, out, tasks = await streaming_source(MemoryNetwork(), ["RaceQuad"])
        stranger = N.RigidBody(9, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        await stream(server, 0, 5.0, (RACEQUAD, stranger))
        await stop(*tasks)
        assert len(out.frames) == 600 and source.stats.timeouts == 0
        assert all([b.name for b in f.bodies] == ["RaceQuad"] for f in out.frames)
        assert 4 <= server.modeldef_requests - 1 <= 6   # about once per MODELDEF_RETRY_S

    run_virtual(main)


# --------------------------------------------------------------------------- handshake


def test_handshake_retries_with_capped_backoff_until_answered() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        server = FakeMotive(net)
        addr = await server.start()
        source = NatNetSource(net, Clock(), addr[0], ["RaceQuad"], command_port=addr[1])
        t = asyncio.create_task(source.run(Recorder()))
        await asyncio.sleep(40.0)                      # nobody answers
        connects = [e for e in _drain(server) if isinstance(e, N.Connect)]
        # sent at 0, 0.5, 1.5, 3.5, 7.5, 15.5, 23.5, 31.5, 39.5: doubling to the 8 s cap
        assert len(connects) == 9
        s = asyncio.create_task(server.run())
        await until(lambda: source.state is SourceState.STREAMING, 9.0)
        assert source.stats.sessions == 1
        await stop(t, s)

    run_virtual(main)


def _drain(server: FakeMotive) -> list[N.NatNetEvent]:
    events = []
    while (item := server.ch.recv_nowait()) is not None:
        events.append(N.decode(item[0], (3, 0)))
    return events


def test_a_silent_server_is_reconnected() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        server, source, out, tasks = await streaming_source(net, ["RaceQuad"])
        await feed(server, source, FRAMES[:3])
        await asyncio.sleep(NS.SERVER_SILENCE_S - 0.1)     # Motive stops streaming
        assert source.stats.timeouts == 0
        await asyncio.sleep(0.2)
        assert source.stats.timeouts == 1                  # given up, and connected again
        await until(lambda: source.state is SourceState.STREAMING, 2.0)
        assert source.stats.sessions == 2 and source.stats.connects >= 2
        await feed(server, source, FRAMES[3:4])
        assert out.frames[-1].frame_number == 162737
        await stop(*tasks)

    run_virtual(main)


def test_a_4x_server_gets_a_4x_connect_and_keepalives() -> None:
    """SERVERINFO 4.1 (hand-built: the capture is NatNet 3.0): the source connects again in
    the 4.x layout, asks MODELDEF with a type mask and sends KEEPALIVE every second."""
    info = N.encode(N.ServerInfo("Motive", (3, 1, 0, 0), (4, 1, 0, 0), 10_000_000, 1511,
                                 False, "239.255.42.99"))
    model = N.encode(N.ModelDef((N.RigidBodyDescription("RaceQuad", 2),)), (4, 1))

    async def main() -> None:
        server, source, out, tasks = await streaming_source(
            MemoryNetwork(), ["RaceQuad"], serverinfo=info, modeldefs=[model], version=(4, 1))
        connects = [e for e in server.received if isinstance(e, N.Connect)]
        assert [c.bitstream_version for c in connects] == [None, (4, 1, 0, 0)]
        assert connects[1].natnet_version == (4, 1, 0, 0)
        assert N.RequestModelDef(NS.MODELDEF_TYPE_MASK) in server.received
        await stream(server, 0, 5.0, (RACEQUAD,), version=(4, 1))
        keepalives = [e for e in server.received if isinstance(e, N.KeepAlive)]
        assert 4 <= len(keepalives) <= 6
        assert len(out.frames) == 600 and source.stats.malformed == 0
        await stop(*tasks)

    run_virtual(main)


def test_disconnect_by_timeout_reconnects() -> None:
    async def main() -> None:
        server, source, out, tasks = await streaming_source(MemoryNetwork(), ["RaceQuad"])
        server.send(N.encode(N.DisconnectByTimeout()))
        await until(lambda: source.stats.sessions == 2, 0.1)    # at once, not by silence
        assert source.stats.timeouts == 0
        assert sum(isinstance(e, N.Connect) for e in server.received) == 2
        await feed(server, source, FRAMES[:1])
        assert [f.frame_number for f in out.frames] == [162734]
        await stop(*tasks)

    run_virtual(main)


# --------------------------------------------------------------------------- (e) endpoint


SCENARIO = SimScenario(
    start_p_w_m=(0.8, -1.2, 0.0), start_yaw_w_rad=2.5,
    obstacles=(ObstacleSpec("box", (0.5, 0.5), ((1.5, 1.0),), yaw_w_rad=-0.4),
               ObstacleSpec("pillar", (0.3, 0.3), ((-1.0, 0.5), (-1.0, 2.0)), 0.3)),
    occlusions=(Occlusion(1.0, 0.25, "absent"), Occlusion(1.6, 0.25, "untracked")),
    drone_name="quad")


class RecordingEndpoint(NatNetServerEndpoint):
    """Keeps every command datagram it decodes."""

    seen: list

    def _on_datagram(self, ch, data, sender) -> None:  # type: ignore[no-untyped-def]
        if not hasattr(self, "seen"):
            self.seen = []
        try:
            self.seen.append(N.decode(data, self.version))
        except N.NatNetError:
            pass
        super()._on_datagram(ch, data, sender)


async def sim_served(net: Network, version: tuple[int, int], up_axis: str = "y"):
    clock = Clock()
    peer = SimPeer(Simulator(SCENARIO, np.random.default_rng(4)), clock)
    sim_frames: dict[int, SimFrame] = {}
    peer.subscribe(lambda f, t: sim_frames.__setitem__(f.frame_number, f))
    ep = RecordingEndpoint(peer, net, command_port=1510, version=version, up_axis=up_axis)
    await ep.start()
    return clock, peer, ep, sim_frames


@pytest.mark.parametrize("up_axis", ["y", "z"])
@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_endpoint_round_trip_gives_the_simulators_poses(version, up_axis) -> None:
    async def main() -> None:
        net = MemoryNetwork()
        clock, peer, ep, sim_frames = await sim_served(net, version, up_axis)
        source = NatNetSource(net, clock, bodies=["quad", "box", "pillar"], up_axis=up_axis)
        out = Recorder(clock)
        tasks = [asyncio.create_task(c) for c in (peer.run(), ep.run(), source.run(out))]
        peer.receive_ref(True)                       # take off: the drone moves and tilts
        await asyncio.sleep(5.0)
        await stop(*tasks)
        assert source.version == version and source.stats.malformed == 0
        assert ep.stats.clients_dropped == 0 and ep.stats.malformed == 0
        assert len(out.frames) > 5.0 * 120 - 10
        truth = peer.sim.truth
        modes = set()
        for f in out.frames:
            sf = sim_frames[f.frame_number]
            assert f.t_s == pytest.approx(peer.to_clock_s(sf.t_capture_s), abs=2e-6)
            assert [b.name for b in f.bodies] == [b.name for b in sf.bodies]
            for b, s in zip(f.bodies, sf.bodies):
                assert b.id == ep.body_ids[b.name] and b.tracking_valid == s.tracking_valid
                np.testing.assert_allclose(b.p_w_m, s.p_w_m, atol=1e-6)
                np.testing.assert_allclose(rotation(b.q_wb_xyzw), rotation(s.q_wb_xyzw),
                                           atol=1e-6)
                assert wrap_to_pi(b.yaw_w_rad - s.yaw_w_rad) == pytest.approx(0.0, abs=1e-5)
            ts = truth[f.frame_number - 1]
            quad = f.body("quad")
            if quad is None:
                modes.add("absent")
                assert ts.occluded
                continue
            modes.add("tracked" if quad.tracking_valid else "untracked")
            assert quad.tracking_valid != ts.occluded
            np.testing.assert_allclose(quad.p_w_m, ts.p_w_m, atol=3e-3)   # mocap noise
            assert abs(wrap_to_pi(quad.yaw_w_rad - ts.yaw_w_rad)) < 6e-3
        assert modes == {"tracked", "absent", "untracked"}
        assert max(f.body("quad").p_w_m[2] for f in out.frames if f.body("quad")) > 0.3
        assert out.frames[0].body("box").yaw_w_rad == pytest.approx(-0.4, abs=1e-6)
        latency = [p - f.t_s for p, f in zip(out.put_s, out.frames)]
        assert 0.003 < min(latency) and max(latency) < 0.0075       # 5 +- 1 ms simulated
        assert source.stats.latency_max_s == pytest.approx(max(latency), abs=2e-6)
        keepalives = sum(isinstance(e, N.KeepAlive) for e in ep.seen)
        assert (keepalives >= 4) if version >= (4, 0) else (keepalives == 0)

    run_virtual(main)


@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_endpoint_answers_like_motive(version) -> None:
    async def main() -> None:
        net = MemoryNetwork()
        _, _, ep, _ = await sim_served(net, version)
        t = asyncio.create_task(ep.run())
        client = await net.datagram()
        server = ep.local_addr

        async def ask(event: N.NatNetEvent) -> N.NatNetEvent:
            client.send(N.encode(event), server)
            data, sender = await asyncio.wait_for(client.recv(), 1.0)
            assert sender == server
            return N.decode(data, version)

        info = await ask(N.Connect("test", (1, 0, 0, 0), (3, 0, 0, 0)))
        assert isinstance(info, N.ServerInfo)
        assert (info.app_name, info.version, info.clock_hz) == ("mocapnav sim", version,
                                                               NE.CLOCK_HZ)
        assert info.is_multicast is False and info.data_port == server[1]
        model = await ask(N.RequestModelDef())
        assert [(d.name, d.id) for d in model.rigid_bodies] == [("quad", 1), ("box", 2),
                                                               ("pillar", 3)]
        assert await ask(N.RequestModelDef(3)) == model
        rate = await ask(N.Request("FrameRate"))
        assert isinstance(rate, N.Response) and rate.float_value == pytest.approx(120.0)
        assert isinstance(await ask(N.Request("TestRequest")), N.UnrecognizedRequest)
        echo = await ask(N.EchoRequest(278237946))
        assert isinstance(echo, N.EchoResponse) and echo.client_stamp == 278237946
        client.send(N.encode(N.KeepAlive()), server)       # answered with silence
        client.send(b"\x07\x00\x10", server)
        await asyncio.sleep(0.01)
        assert client.recv_nowait() is None and ep.stats.malformed == 1
        assert list(ep.clients) == [client.local_addr]
        await stop(t)

    run_virtual(main)


@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_endpoint_drops_a_silent_4x_client(version) -> None:
    async def main() -> None:
        net = MemoryNetwork()
        clock, peer, ep, _ = await sim_served(net, version)
        tasks = [asyncio.create_task(peer.run()), asyncio.create_task(ep.run())]
        silent = await net.datagram()
        silent.send(N.encode(N.Connect("silent", (1, 0, 0, 0), (3, 0, 0, 0))), ep.local_addr)
        source = NatNetSource(net, clock, bodies=["quad"])    # keeps itself subscribed
        tasks.append(asyncio.create_task(source.run(Recorder())))
        got: list[N.NatNetEvent] = []

        async def collect() -> None:
            while True:
                got.append(N.decode((await silent.recv())[0], version))

        tasks.append(asyncio.create_task(collect()))
        await asyncio.sleep(NE.CLIENT_TIMEOUT_S + 1.0)
        await stop(*tasks)
        n_frames = sum(isinstance(e, N.Frame) for e in got)
        if version >= (4, 0):
            assert ep.stats.clients_dropped == 1 and isinstance(got[-1], N.DisconnectByTimeout)
            assert abs(n_frames - NE.CLIENT_TIMEOUT_S * 120) < 5
            assert source.stats.frames > (NE.CLIENT_TIMEOUT_S + 0.9) * 120
        else:                                        # Motive 2.x/3.0 keeps unicast clients
            assert ep.stats.clients_dropped == 0 and n_frames > (NE.CLIENT_TIMEOUT_S + 0.9) * 120

    run_virtual(main)


def test_zup_yup_conversions_are_inverse() -> None:
    # (the endpoint's inverse conversions now live beside the forward ones, in core.frames)
    from mocapnav.core.frames import (
        yup_to_zup_position,
        yup_to_zup_quat,
        zup_to_yup_position,
        zup_to_yup_quat,
    )

    rng = np.random.default_rng(1)
    for _ in range(50):
        p = tuple(rng.normal(size=3))
        q = tuple(rng.normal(size=4) / 2)
        assert yup_to_zup_position(*zup_to_yup_position(*p)) == pytest.approx(p)
        assert yup_to_zup_quat(*zup_to_yup_quat(*q)) == pytest.approx(q)
        np.testing.assert_allclose(rotation(zup_to_yup_quat(*q)),
                                   C_YUP_TO_ZUP.T @ rotation(q) @ C_YUP_TO_ZUP, atol=1e-12)


# --------------------------------------------------------------------------- (f) flights


async def fly_natnet(cfg: Config, mission: Mission, net: Network, version: tuple[int, int],
                     command_port: int, seed: int = 0
                     ) -> tuple[FlightResult, NatNetSource, NatNetServerEndpoint, Recorder]:
    """runtime/assembly.py's _fly_sim with NatNet (server endpoint + source) as the mocap."""
    async def serve(peer: SimPeer):
        ep = NatNetServerEndpoint(peer, net, command_port=command_port, version=version,
                                  up_axis=cfg.mocap.up_axis)
        host, port = await ep.start()
        bodies = [cfg.drone.rigid_body, *(o.name for o in mission.obstacles)]
        source = NatNetSource(net, peer.clock, host, bodies, command_port=port,
                              up_axis=cfg.mocap.up_axis)
        return source, ep

    flight, sim, source, ep = await mocap_flight(cfg, mission, seed, serve, "natnet-server")
    flight.frames = frames = Recorder(flight.clock)
    await flight.run()
    return FlightResult(flight, sim, mission), source, ep, frames


def hover_mission(tmp_path: Path, hold_s: float, on_finish: str = "land",
                  extra: str = "") -> Path:
    path = tmp_path / "hover.yaml"
    path.write_text(f"name: hover\nwaypoints:\n  - {{x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0,"
                    f" hold_s: {hold_s}}}\ntolerance: {{position_m: 0.2, yaw_deg: 8.6}}\n"
                    f"on_finish: {on_finish}\n{extra}")
    return path


def check_flight(r: FlightResult, source: NatNetSource) -> dict:
    s = r.summary()
    assert s["completed"] and s["reason"] == "completed", s
    assert s["waypoints_reached"] == 1 and s["collisions"] == 0
    st = source.stats
    assert st.malformed == 0 and st.foreign == 0 and st.sessions == 1
    assert s["mocap_frames"] == st.frames > 0
    return s


OCCLUSIONS = ("sim:\n  occlusions:\n    - {start_s: 4.5, duration_s: 0.5, mode: absent}\n"
              "    - {start_s: 6.5, duration_s: 0.5, mode: untracked}\n")


@pytest.mark.parametrize("version", [(3, 0), (4, 1)])
def test_hover_mission_over_natnet_simulated_clock(tmp_path: Path, version) -> None:
    """Hold 5 s, with an absent and an untracked occlusion during the hold, coasted through."""
    cfg = Config()
    mission = load_mission(hover_mission(tmp_path, 5.0, extra=OCCLUSIONS), cfg)
    r, source, ep, frames = run_virtual(
        lambda: fly_natnet(cfg, mission, MemoryNetwork(), version, 1510))
    s = check_flight(r, source)
    assert ep.stats.clients_dropped == 0 and ep.stats.frames_sent == source.stats.frames
    assert s["final_state"] == "landed" and 5.0 < s["duration_s"] < 20.0
    # (a frame captured at a window's edge may be stamped a tick either side of it)
    absent = [f for f in frames.frames if 4.501 < f.t_s < 4.999]
    untracked = [f for f in frames.frames if 6.501 < f.t_s < 6.999]
    assert absent and all(f.body("drone") is None for f in absent)
    assert untracked and all(not f.body("drone").tracking_valid for f in untracked)
    assert s["coasted_estimates"] > 20          # about 2 x 0.5 s / coast_period_s
    assert not any(e["kind"] == "tracking_lost" for e in s["events"])
    truth = r.sim.truth
    held = [t for t in truth if t.occluded]
    assert all(abs(t.p_w_m[2] - 1.0) < 0.2 and math.hypot(*t.p_w_m[:2]) < 0.2 for t in held)


def test_hover_mission_over_natnet_real_sockets(tmp_path: Path) -> None:
    """The same on real UDP sockets and the wall clock (hold 1 s, then hover), NatNet 4.1."""
    cfg = Config()
    mission = load_mission(hover_mission(tmp_path, 1.0, on_finish="hover"), cfg)
    r, source, ep, _ = asyncio.run(fly_natnet(cfg, mission, SocketNetwork(), (4, 1), 0))
    s = check_flight(r, source)
    assert s["final_state"] in ("hovering", "flying")
    # the wall clock adds the loop's scheduling delays to the simulated 5 ms
    assert source.stats.latency_max_s is not None and source.stats.latency_max_s > 0.003
    assert source.stats.latency_rejected == 0
    assert ep.stats.clients_dropped == 0


def test_the_simulator_serves_a_bounded_number_of_clients() -> None:
    """500 CONNECTs from different addresses: the simulated Motive keeps MAX_CLIENTS, the
    ones heard from most recently, instead of streaming to all of them."""
    from mocapnav.sim.servers import natnet as NE

    async def scenario() -> None:
        net = MemoryNetwork()
        clock = Clock()
        cfg = Config()
        mission = Mission.hover()
        sim = Simulator(scenario_of(mission, cfg), np.random.default_rng(0), cfg.sim.vehicle,
                        cfg.sim.mocap, cfg.drone.hull_radius_m)
        ep = NE.NatNetServerEndpoint(SimPeer(sim, clock), net, "127.0.0.1", 0)
        addr = await ep.start()
        task = asyncio.create_task(ep.run())
        chans = [await net.datagram(("127.0.0.1", 0)) for _ in range(500)]
        for ch in chans:
            ch.send(N.encode(N.Connect("flood", (1, 0, 0, 0), (3, 0, 0, 0))), addr)
            await asyncio.sleep(0.001)
        await asyncio.sleep(0.05)
        assert len(ep.clients) == NE.MAX_CLIENTS
        assert set(ep.clients) == {ch.local_addr for ch in chans[-NE.MAX_CLIENTS:]}
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task

    run_virtual(scenario)


# --------------------------------------------------------------------------- stamps


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_a_frame_stamped_nan_or_inf_is_refused_and_counted_by_the_trust(bad: float) -> None:
    """A FRAMEOFDATA whose timestamp double is NaN or inf decodes (its pose is fine) and
    reaches the trust with that stamp; the trust refuses it (``pose:clock``), and the frames
    after it are still judged against the finite stamps (before the fix a NaN stamp was
    accepted and the late-frame retiming lost until a re-anchor)."""
    from collections import Counter

    from mocapnav.runtime.trust import MocapTrust

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "core"))
    from test_supervisor import make as make_supervisor

    stamps = [10.0 + k / 120.0 for k in range(20)] + [bad] * 4 + [10.0 + k / 120.0
                                                                 for k in range(20, 40)]

    async def main() -> tuple[NatNetSource, Recorder]:
        net = MemoryNetwork()
        server, source, out, tasks = await streaming_source(net, ["RaceQuad"])
        await feed(server, source, [N.encode(N.Frame(n, (RACEQUAD,), timestamp_s=s), (3, 0))
                                    for n, s in enumerate(stamps)], batch=8)
        await stop(*tasks)
        return source, out

    source, out = run_virtual(main)
    got = [f.t_source_s for f in out.frames]
    assert len(got) == len(stamps) and sum(1 for s in got if not math.isfinite(s)) == 4
    cfg = Config()
    cfg = dataclasses.replace(cfg, drone=dataclasses.replace(cfg.drone, rigid_body="RaceQuad"))
    rejected: Counter[str] = Counter()
    trust = MocapTrust(source, cfg, rejected, make_supervisor())
    refused = []
    for k, f in enumerate(out.frames):
        f = dataclasses.replace(f, t_s=0.004 + k / 120.0)
        assert trust.frame(f, f.t_s + 0.001) is None            # no conflict: 4 in a row
        refused.append(trust.refused)
    assert refused == [False] * 20 + [True] * 4 + [False] * 20
    assert rejected == Counter({"pose:clock": 4})
    assert trust.clock.capture_base_s is not None and math.isfinite(trust.clock.capture_base_s)
    assert trust.clock.reanchors == 0
