"""VrpnSource (TCP-only VRPN client adapter) and VrpnServerEndpoint (the simulator as a VRPN
server): the real vrpn_server 07.38 capture replayed over real sockets, reconnect backoff and
malformed input on the simulated clock, the simulator's poses round-tripped through Y-up VRPN,
and whole hover missions flown with VRPN as the mocap.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from pathlib import Path

import numpy as np
import pytest

from mocapnav.adapters import vrpn as VS
from mocapnav.adapters.vrpn import (
    STALE_TIMEOUT_S,
    SourceState,
    VrpnSource,
)
from mocapnav.aio.backoff import BACKOFF_MAX_S, BACKOFF_START_S
from mocapnav.aio.clock import Clock
from mocapnav.aio.net import Addr, ByteStream, MemoryNetwork, Network, SocketNetwork
from mocapnav.analysis.metrics import rms, truth_arrays
from mocapnav.codecs import vrpn as V
from mocapnav.config import Config, MocapParams
from mocapnav.core.frames import wrap_to_pi, yaw_from_quat_xyzw, yup_to_zup_quat
from mocapnav.core.supervisor import EventKind
from mocapnav.core.tilt import TiltCommand
from mocapnav.core.types import MocapFrame
from mocapnav.mission import Mission, ObstacleSpec, Occlusion, load_mission
from mocapnav.runtime.assembly import FlightResult
from mocapnav.sim.peer import SimPeer
from mocapnav.sim.model.simulator import SimFrame, SimScenario, Simulator
from mocapnav.sim.servers.vrpn import VRPN_EPOCH_S, VrpnServerEndpoint

from helpers import Recorder, mocap_flight, run_virtual, stop, until
from loop_load import Starvation

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures" / "vrpn-server-07.38"
SERVER_TCP = (FIXTURES / "conn1_3883to53025.bin").read_bytes()  # TCP-only mode, server -> client
# Spin0 turns about +z at 0.25 rev/s from the server's start (see tests/codecs/test_vrpn.py,
# which derives this instant from the capture): yaw = pi/2 * (t - SPIN_T0_S), wrapped.
SPIN_T0_S = 1797263607.559526
SPIN_RATE_RADPS = math.pi / 2
ADDR: Addr = ("127.0.0.1", 3883)


def capture_reports(devices: tuple[str, ...]) -> list[V.TrackerPose]:
    """The capture's Pos_Quat reports of ``devices``, decoded by the codec alone."""
    return [e for e in V.VrpnClient(devices).feed(SERVER_TCP) if isinstance(e, V.TrackerPose)]


def capture_messages() -> tuple[bytes, list[tuple[bytes, V.RawMessage]]]:
    """The capture cut into its cookie and its messages (bytes with padding, decoded header)."""
    items = V.MessageFramer().feed(SERVER_TCP)
    raws = [i for i in items if isinstance(i, V.RawMessage)]
    ends = [r.offset for r in raws[1:]] + [len(SERVER_TCP)]
    return SERVER_TCP[: V.COOKIE_BYTES], [(SERVER_TCP[r.offset:e], r) for r, e in zip(raws, ends)]


class AttemptsNet(MemoryNetwork):
    """A memory network that notes the loop time of every connection attempt."""

    def __init__(self) -> None:
        super().__init__()
        self.attempts: list[float] = []

    async def connect(self, remote: Addr) -> ByteStream:
        self.attempts.append(asyncio.get_running_loop().time())
        return await super().connect(remote)


async def drain(stream: ByteStream) -> None:
    while await stream.read():
        pass


def test_constructor_validates() -> None:
    net, clock = MemoryNetwork(), object()
    with pytest.raises(ValueError, match="at least one device"):
        VrpnSource(net, clock, ADDR, [])  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="got the string"):
        VrpnSource(net, clock, ADDR, "drone")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="up_axis"):
        VrpnSource(net, clock, ADDR, ["drone"], up_axis="x")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        VrpnSource(net, clock, ADDR, ["x" * 200])  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# (a), (b): the real capture over real sockets


async def replay_capture(net: Network, chunk: int) -> tuple[object, Addr]:
    """A tiny TCP server that writes the captured server stream in ``chunk``-byte pieces (cut
    across message boundaries) and then keeps the connection open."""

    async def handler(stream: ByteStream) -> None:
        for i in range(0, len(SERVER_TCP), chunk):
            stream.write(SERVER_TCP[i:i + chunk])
            await asyncio.sleep(0)
        await drain(stream)

    server = await net.serve(("127.0.0.1", 0), handler)
    return server, server.local_addr


@pytest.mark.asyncio
async def test_real_capture_spin0_yaw_follows_report_times() -> None:
    net = SocketNetwork()
    server, addr = await replay_capture(net, 1000)
    clock = Clock()
    src = VrpnSource(net, clock, addr, ["Spin0"], up_axis="z")
    rec = Recorder(clock)
    expected = capture_reports(("Spin0",))
    assert len(expected) == 231
    task = asyncio.create_task(src.run(rec))
    try:
        await until(lambda: len(rec.frames) >= len(expected), 5.0)
        await asyncio.sleep(0.05)  # nothing more may come
    finally:
        await stop(task)
        server.close()
    assert len(rec.frames) == len(expected) == src.stats.frames
    assert (src.stats.malformed, src.stats.ignored, src.stats.sessions) == (0, 0, 1)
    assert [f.frame_number for f in rec.frames] == list(range(1, len(expected) + 1))
    for f, rep, t_put in zip(rec.frames, expected, rec.put_s):
        (body,) = f.bodies
        assert body.name == "Spin0" and body.tracking_valid
        assert body.p_w_m == (0.0, 0.0, 0.0)
        want = wrap_to_pi(SPIN_RATE_RADPS * (rep.t_s - SPIN_T0_S))
        assert abs(wrap_to_pi(body.yaw_w_rad - want)) < 1e-6, (rep.t_s, body.yaw_w_rad, want)
        assert body.yaw_w_rad == pytest.approx(yaw_from_quat_xyzw(*body.q_wb_xyzw))
        assert f.t_s <= t_put + 1e-9  # a capture time is never in the future
    # the yaw sweeps more than a full turn over the 2.5 s capture: not a constant by accident
    yaws = np.unwrap([f.bodies[0].yaw_w_rad for f in rec.frames])
    assert yaws[-1] - yaws[0] == pytest.approx(SPIN_RATE_RADPS * (expected[-1].t_s -
                                                                  expected[0].t_s), abs=1e-5)
    ts = [f.t_s for f in rec.frames]
    assert all(np.diff(ts) >= 0)


@pytest.mark.asyncio
async def test_real_capture_several_devices_y_up() -> None:
    net = SocketNetwork()
    server, addr = await replay_capture(net, 4093)
    clock = Clock()
    src = VrpnSource(net, clock, addr, ["Spin0", "Null0"])  # Motive's default: Y-up
    rec = Recorder(clock)
    expected = [r for r in capture_reports(("Spin0", "Null0")) if r.sensor == 0]
    assert {r.sender for r in expected} == {"Spin0", "Null0"}
    task = asyncio.create_task(src.run(rec))
    try:
        await until(lambda: len(rec.frames) >= len(expected), 5.0)
        await asyncio.sleep(0.05)
    finally:
        await stop(task)
        server.close()
    assert [f.bodies[0].name for f in rec.frames] == [r.sender for r in expected]
    assert len(rec.of("Spin0")) == 231 and len(rec.of("Null0")) == 25
    assert src.stats.ignored == 25          # Null0's sensor 1; Fly0 and Button0 not asked for
    assert src.stats.malformed == 0
    for f, rep in zip(rec.frames, expected):
        (body,) = f.bodies
        # Y-up -> Z-up: p_w = (x, -z, y), q_w = (qx, -qz, qy, qw)
        assert body.q_wb_xyzw == pytest.approx(yup_to_zup_quat(*rep.q_mc_xyzw), abs=1e-12)
        x, y, z = rep.p_mc_m
        assert body.p_w_m == (x, -z, y)
        if body.name == "Null0":
            assert body.yaw_w_rad == 0.0 and body.q_wb_xyzw == (0.0, 0.0, 0.0, 1.0)
    # Spin0 turns about the mocap's +z, which is the world's -y: about a horizontal axis, so
    # its Z-up yaw only flips between 0 and pi
    spin_yaws = {round(abs(f.bodies[0].yaw_w_rad), 9) for f in rec.of("Spin0")}
    assert spin_yaws <= {0.0, round(math.pi, 9)} and len(spin_yaws) == 2


def test_capture_times_follow_vrpn_timestamps_not_jitter() -> None:
    """The capture paced at its own timestamps plus a jittery latency, on the simulated clock:
    frame-to-frame dt equals the VRPN dt; t_s is the receive time minus the excess latency."""
    cookie, messages = capture_messages()
    rng = np.random.default_rng(7)
    min_latency_s = 0.002

    async def main() -> tuple[VrpnSource, Recorder]:
        net = MemoryNetwork()
        clock = Clock()
        user = [r for _, r in messages if r.type_id >= 0]
        first = min(r.t_s for r in user)
        first_report = next(r for r in user if r.type_id == 4)  # Pos_Quat is type 4 there

        async def handler(stream: ByteStream) -> None:
            t_last = 0.0
            stream.write(cookie)
            for data, raw in messages:
                if raw.type_id >= 0:  # descriptions go at once; reports at their time
                    lat = (min_latency_s if raw is first_report
                           else rng.uniform(min_latency_s, 0.006))
                    t_last = max(t_last, 1.0 + (raw.t_s - first) + lat)
                    await clock.sleep_until(t_last)
                stream.write(data)
            await drain(stream)

        await net.serve(ADDR, handler)
        src = VrpnSource(net, clock, ADDR, ["Spin0", "Null0"], up_axis="z")
        rec = Recorder(clock)
        task = asyncio.create_task(src.run(rec))
        await until(lambda: len(rec.frames) >= 256, 10.0)
        await stop(task)
        return src, rec

    src, rec = run_virtual(main)
    expected = [r for r in capture_reports(("Spin0", "Null0")) if r.sensor == 0]
    assert len(rec.frames) == len(expected) == 256
    t_s = np.array([f.t_s for f in rec.frames])
    t_v = np.array([r.t_s for r in expected])
    lag = np.array(rec.put_s) - t_s
    assert np.all(lag >= -1e-9)                     # never stamped after it arrived
    assert lag.max() > 0.003                        # the jitter was there to be removed...
    np.testing.assert_allclose(np.diff(t_s), np.diff(t_v), rtol=0, atol=1e-6)  # ...and was
    assert src.stats.reanchored == 0


def test_capture_time_offset_is_the_running_minimum_of_the_lag() -> None:
    """Reports every 10 ms delivered with these lags: t_s = t_vrpn + min(lag so far)."""
    lags = (0.005, 0.004, 0.006, 0.002, 0.003, 0.0025)

    async def main() -> Recorder:
        net, clock = MemoryNetwork(), Clock()

        async def handler(stream: ByteStream) -> None:
            srv = V.VrpnServer(["drone"])
            stream.write(srv.initial_bytes())
            srv.feed(await stream.read())
            for k, lag in enumerate(lags):
                await clock.sleep_until(1.0 + 0.01 * k + lag)
                srv.send_pose("drone", 0, (0.0, 0.0, 0.0), (0, 0, 0, 1), 1.7e9 + 0.01 * k)
                stream.write(srv.data_to_send())
            await drain(stream)

        await net.serve(ADDR, handler)
        rec = Recorder(clock)
        task = asyncio.create_task(VrpnSource(net, clock, ADDR, ["drone"]).run(rec))
        await until(lambda: len(rec.frames) >= len(lags), 5.0)
        await stop(task)
        return rec

    rec = run_virtual(main)
    c = np.minimum.accumulate(lags)
    want = 1.0 + 0.01 * np.arange(len(lags)) + c
    np.testing.assert_allclose([f.t_s for f in rec.frames], want, rtol=0, atol=1e-6)


def test_capture_time_never_goes_backwards_for_a_body() -> None:
    """A server whose clock steps back 50 s: the frames stay in order, re-anchored once."""

    async def main() -> tuple[VrpnSource, Recorder]:
        net, clock = MemoryNetwork(), Clock()

        async def handler(stream: ByteStream) -> None:
            srv = V.VrpnServer(["drone"])
            stream.write(srv.initial_bytes())
            srv.feed(await stream.read())
            for k, t_vrpn in enumerate((1000.0, 1000.01, 1000.02, 950.0, 950.01, 950.02)):
                await clock.sleep_until(1.0 + 0.01 * k)
                srv.send_pose("drone", 0, (0.0, 0.0, float(k)), (0, 0, 0, 1), t_vrpn)
                stream.write(srv.data_to_send())
            await drain(stream)

        await net.serve(ADDR, handler)
        src = VrpnSource(net, clock, ADDR, ["drone"], up_axis="z")
        rec = Recorder(clock)
        task = asyncio.create_task(src.run(rec))
        await until(lambda: len(rec.frames) >= 6, 5.0)
        await stop(task)
        return src, rec

    src, rec = run_virtual(main)
    t = np.array([f.t_s for f in rec.frames])
    assert src.stats.reanchored == 1
    assert np.all(np.diff(t) > 0)
    np.testing.assert_allclose(np.diff(t), 0.01, atol=1e-6)
    assert t[3] == pytest.approx(rec.put_s[3], abs=1e-9)  # re-anchored at its receive time


# ---------------------------------------------------------------------------------------------
# (c), (d): reconnects and malformed input, simulated clock


BACKOFF_INTERVALS = [0.5, 1.0, 2.0, 4.0, 8.0, 8.0]


def attempts_with(handler: Callable[[ByteStream], Awaitable[None]] | None, n: int = 7
                  ) -> tuple[list[float], VrpnSource, Recorder]:
    async def main() -> tuple[list[float], VrpnSource, Recorder]:
        net = AttemptsNet()
        if handler is not None:
            await net.serve(ADDR, handler)
        clock = Clock()
        src = VrpnSource(net, clock, ADDR, ["drone"])
        rec = Recorder(clock)
        task = asyncio.create_task(src.run(rec))
        await until(lambda: len(net.attempts) >= n, 120.0, poll_s=0.05)
        await stop(task)
        return net.attempts, src, rec

    return run_virtual(main)  # type: ignore[return-value]


async def close_at_once(stream: ByteStream) -> None:
    return None


async def cookie_then_close(stream: ByteStream) -> None:
    stream.write(V.encode_cookie())


def test_backoff_constants() -> None:
    assert (BACKOFF_START_S, BACKOFF_MAX_S) == (0.5, 8.0)


@pytest.mark.parametrize("handler", [None, close_at_once, cookie_then_close],
                         ids=["refused", "closed", "cookie-then-closed"])
def test_reconnect_backoff_doubles_to_cap(handler) -> None:
    attempts, src, rec = attempts_with(handler)
    assert np.diff(attempts) == pytest.approx(BACKOFF_INTERVALS, abs=1e-9)
    assert rec.frames == [] and src.stats.malformed == 0
    assert src.stats.connects == 7
    assert src.stats.refused == (7 if handler is None else 0)
    assert src.stats.sessions == (6 if handler is cookie_then_close else 0)


def pose_then_close(stream: ByteStream) -> Awaitable[None]:
    async def go() -> None:
        srv = V.VrpnServer(["drone"])
        stream.write(srv.initial_bytes())
        srv.feed(await stream.read())
        srv.send_pose("drone", 0, (1.0, 2.0, 3.0), (0, 0, 0, 1), 1.7e9)
        stream.write(srv.data_to_send())
    return go()


def test_a_session_that_delivered_resets_the_backoff() -> None:
    attempts, _, rec = attempts_with(pose_then_close)
    assert np.diff(attempts) == pytest.approx([0.5] * 6, abs=1e-9)
    assert len(rec.frames) >= 6
    assert rec.frames[0].bodies[0].p_w_m == (1.0, -3.0, 2.0)   # Y-up by default
    assert [f.frame_number for f in rec.frames] == list(range(1, len(rec.frames) + 1))


def _valid_prefix() -> bytes:
    """The capture up to and including its first Spin0 report (offset 1848, 88 bytes)."""
    return SERVER_TCP[:1848 + 88]


GARBAGE = {
    "http": b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\n\r\n",
    "old-major": b"vrpn: ver. 06.01  0" + b"\0" * 5,
    "huge-length": V.encode_cookie() + b"\xff\xff\xff\xff" + b"\0" * 20,
    "unknown-system-type": V.encode_cookie() + V.encode_message(-9, 0, b"", 0.0, 0),
    "truncated-then-eof": V.encode_cookie() + V.encode_message(-1, 1, b"\0\0\0\x06drone\0",
                                                               0.0, 0)[:30],
    "random": bytes(np.random.default_rng(3).integers(0, 256, 3000, dtype=np.uint8)),
    "short-pos-quat": SERVER_TCP[:1848] + SERVER_TCP[1848:1852].replace(b"\0\0\0\x58",
                                                                       b"\0\0\0\x50")
    + SERVER_TCP[1852:1848 + 80],
}


def _garbage_handler(junk: bytes) -> Callable[[ByteStream], Awaitable[None]]:
    async def handler(stream: ByteStream) -> None:
        stream.write(junk)
        if junk is not GARBAGE["truncated-then-eof"]:  # that one ends the stream mid-message
            await drain(stream)
    return handler


@pytest.mark.parametrize("name", list(GARBAGE))
def test_garbage_counts_malformed_and_reconnects(name: str) -> None:
    attempts, src, rec = attempts_with(_garbage_handler(GARBAGE[name]))
    assert np.diff(attempts) == pytest.approx(BACKOFF_INTERVALS, abs=1e-9)
    assert src.stats.malformed >= 6, src.last_error
    assert rec.frames == []
    assert src.last_error is not None and "3883" in src.last_error


def test_garbage_after_good_reports_keeps_the_reports() -> None:
    spin = ["Spin0"]

    async def handler(stream: ByteStream) -> None:
        stream.write(_valid_prefix())
        await asyncio.sleep(0.01)  # (reports read together with the junk are lost with it)
        stream.write(b"\xde\xad\xbe\xef" * 8)
        await drain(stream)

    async def main() -> tuple[AttemptsNet, VrpnSource, Recorder]:
        net = AttemptsNet()
        await net.serve(ADDR, handler)
        clock = Clock()
        src = VrpnSource(net, clock, ADDR, spin, up_axis="z")
        rec = Recorder(clock)
        task = asyncio.create_task(src.run(rec))
        await until(lambda: len(net.attempts) >= 3, 60.0)
        await stop(task)
        return net, src, rec

    net, src, rec = run_virtual(main)  # type: ignore[misc]
    # the session lasted 0.01 s and delivered: the backoff restarted at 0.5 s
    assert np.diff(net.attempts) == pytest.approx([0.51, 0.51], abs=1e-9)
    assert src.stats.malformed >= 2 and len(rec.frames) >= 2
    assert rec.frames[0].bodies[0].yaw_w_rad == pytest.approx(
        wrap_to_pi(SPIN_RATE_RADPS * (1797263612.078920 - SPIN_T0_S)), abs=1e-6)


def test_bad_values_are_dropped_without_reconnecting() -> None:
    bad = [((math.nan, 0, 0), (0, 0, 0, 1)), ((0, 0, 0), (0, 0, 0, 0)),
           ((0, 0, math.inf), (0, 0, 0, 1)), ((0, 0, 0), (0, 0, 0, math.nan)),
           ((0, 0, 0), (0, 0, 0, 7.0))]

    async def handler(stream: ByteStream) -> None:
        srv = V.VrpnServer(["drone"])
        stream.write(srv.initial_bytes())
        srv.feed(await stream.read())
        for p, q in bad:
            srv.send_pose("drone", 0, p, q, 1.7e9)
        srv.send_pose("drone", 0, (0, 0, 0), (0, 0, 0, 1.2), 1.7e9 + 0.01)  # scaled: fine
        srv.send_pose("drone", 3, (0, 0, 0), (0, 0, 0, 1), 1.7e9 + 0.01)     # not sensor 0
        stream.write(srv.data_to_send())
        await drain(stream)

    async def main() -> tuple[AttemptsNet, VrpnSource, Recorder]:
        net = AttemptsNet()
        await net.serve(ADDR, handler)
        clock = Clock()
        src = VrpnSource(net, clock, ADDR, ["drone"])
        rec = Recorder(clock)
        task = asyncio.create_task(src.run(rec))
        await asyncio.sleep(3.0)   # less than STALE_TIMEOUT_S: the same connection throughout
        await stop(task)
        return net, src, rec

    net, src, rec = run_virtual(main)  # type: ignore[misc]
    assert len(net.attempts) == 1
    assert src.stats.malformed == len(bad) and src.stats.ignored == 1
    assert len(rec.frames) == 1 and rec.frames[0].bodies[0].q_wb_xyzw == (0.0, 0.0, 0.0, 1.0)
    assert src.state is SourceState.STREAMING


def test_a_silent_server_is_given_up_after_the_stale_timeout() -> None:
    async def silent(stream: ByteStream) -> None:  # handshakes, then never answers a ping
        stream.write(V.encode_cookie())
        await drain(stream)

    attempts, src, _ = attempts_with(silent, n=3)
    assert np.diff(attempts) == pytest.approx([STALE_TIMEOUT_S + 0.5, STALE_TIMEOUT_S + 1.0])
    assert src.stats.timeouts == 2 and src.stats.sessions == 2


# ---------------------------------------------------------------------------------------------
# (e): VrpnServerEndpoint -> VrpnSource, through Y-up VRPN


def test_round_trip_gives_the_simulators_poses_back() -> None:
    latency_s = 0.005
    scenario = SimScenario(
        obstacles=(ObstacleSpec("box", (0.4, 0.6), ((1.0, 2.0),)),),
        occlusions=(Occlusion(1.0, 0.5, "absent"), Occlusion(2.0, 0.5, "untracked")),
        drone_name="drone")
    sim = Simulator(scenario, np.random.default_rng(1), None,
                    MocapParams(latency_s=latency_s, latency_jitter_s=0.0))

    async def main():
        net, clock = MemoryNetwork(), Clock()
        peer = SimPeer(sim, clock)
        ep = VrpnServerEndpoint(peer, net, port=ADDR[1])
        addr = await ep.start()
        sent: dict[float, SimFrame] = {}
        peer.subscribe(lambda f, t_cap: sent.__setitem__(t_cap, f))
        src = VrpnSource(net, clock, addr, ["drone", "box"])
        rec = Recorder(clock)
        # a bare codec client looking at the wire
        raw = await net.connect(addr)
        wire_client = V.VrpnClient(["box"])
        raw.write(wire_client.initial_bytes())
        wire: list[V.TrackerPose] = []

        async def read_wire() -> None:
            while data := await raw.read():
                wire.extend(e for e in wire_client.feed(data) if isinstance(e, V.TrackerPose))
                raw.write(wire_client.data_to_send())

        seen: list[MocapFrame] = []

        async def latest_value_reader() -> None:  # reads the mailbox as the flight does
            version = 0
            while True:
                await rec.wait_newer(version)
                version = rec.version
                seen.append(rec.value)

        peer.receive_ref(True)                              # take off...
        tasks = [asyncio.create_task(c) for c in (peer.run(), ep.run(), src.run(rec),
                                                  read_wire(), latest_value_reader())]
        await asyncio.sleep(1.5)
        peer.receive_pcmd(TiltCommand(0.1, -0.2, 0.5, 0.6))  # ...and move and turn
        await asyncio.sleep(2.0)
        await stop(*tasks)
        return peer, ep, src, rec, sent, wire, seen

    peer, ep, src, rec, sent, wire, seen = run_virtual(main)
    # drone and box arrive in one read, one frame each: a latest-value reader sees them all
    assert seen == rec.frames
    keys = np.array(sorted(sent))
    drone = rec.of("drone")
    assert len(drone) > 250 and len(rec.of("box")) > 380
    assert (src.stats.malformed, src.stats.connects, ep.stats.accepted) == (0, 1, 2)
    truth = {round(s.t_s, 6): s for s in sim.truth}
    yaws = []
    for f in rec.frames:
        (body,) = f.bodies
        t_cap = f.t_s - latency_s
        i = int(np.argmin(np.abs(keys - t_cap)))
        assert abs(keys[i] - t_cap) < 2e-6            # t_s = capture time + the fixed latency
        (true_body,) = [b for b in sent[keys[i]].bodies if b.name == body.name]
        assert true_body.tracking_valid
        assert body.p_w_m == pytest.approx(true_body.p_w_m, abs=1e-12)
        assert body.q_wb_xyzw == pytest.approx(true_body.q_wb_xyzw, abs=1e-12)
        assert body.yaw_w_rad == pytest.approx(true_body.yaw_w_rad, abs=1e-9)
        t_sim = keys[i] - peer.to_clock_s(0.0)
        if body.name == "drone":
            gt = truth[round(t_sim, 6)]                  # within the mocap noise of the truth
            assert np.max(np.abs(np.subtract(body.p_w_m, gt.p_w_m))) < 2e-3
            assert abs(wrap_to_pi(body.yaw_w_rad - gt.yaw_w_rad)) < 6e-3
            assert not (1.0 <= t_sim < 1.5 or 2.0 <= t_sim < 2.5)   # occluded: not sent
            yaws.append(body.yaw_w_rad)
        else:
            assert body.p_w_m == (1.0, 2.0, 1.0)
    assert max(f.bodies[0].p_w_m[2] for f in drone) > 0.3          # it did fly
    assert np.ptp(np.unwrap(yaws)) > 0.3                            # and turn
    assert any(1.0 <= f.t_s - peer.to_clock_s(0.0) < 1.5 for f in rec.of("box"))
    # on the wire: Y-up, and stamped with simulator time + the epoch
    assert wire and all(w.p_mc_m == (1.0, 1.0, -2.0) and w.sensor == 0 for w in wire)
    assert all(w.sender == "box" for w in wire)
    t_wire = np.array([w.t_s for w in wire]) - VRPN_EPOCH_S
    np.testing.assert_allclose(np.diff(t_wire), 1 / 120, atol=2e-6)


def test_endpoint_serves_several_clients_and_drops_a_slow_one() -> None:
    obstacles = tuple(ObstacleSpec(f"box{i}", (0.2, 0.2), ((float(i), 3.0),)) for i in range(24))
    sim = Simulator(SimScenario(obstacles=obstacles), np.random.default_rng(0), None,
                    MocapParams(rate_hz=360.0))

    async def main():
        net, clock = MemoryNetwork(), Clock()
        peer = SimPeer(sim, clock)
        ep = VrpnServerEndpoint(peer, net, port=ADDR[1], up_axis="z")
        await ep.start()
        srcs = [VrpnSource(net, clock, ADDR, ["drone", "box5"], up_axis="z") for _ in range(2)]
        recs = [Recorder(clock) for _ in srcs]
        slow = await net.connect(ADDR)                 # says hello, then never reads
        slow.write(V.encode_cookie())
        gone = await net.connect(ADDR)                 # says hello, then hangs up
        gone.write(V.encode_cookie())
        tasks = [asyncio.create_task(c) for c in (peer.run(), ep.run(),
                                                  *(s.run(r) for s, r in zip(srcs, recs)))]
        await asyncio.sleep(0.5)
        assert ep.clients == 4
        gone.close()
        await until(lambda: ep.stats.dropped == 1, 30.0)
        t_drop = clock.now_s()
        await asyncio.sleep(0.5)
        await stop(*tasks)
        slow.close()
        return ep, srcs, recs, t_drop

    ep, srcs, recs, t_drop = run_virtual(main)
    assert ep.stats.dropped == 1 and ep.stats.malformed == 0 and ep.stats.accepted == 4
    for src, rec in zip(srcs, recs):
        assert src.stats.connects == 1
        late = [f for f in rec.of("drone") if f.t_s > t_drop + 0.1]
        assert len(late) > 100                            # unaffected by the slow client
        assert len(rec.of("box5")) == len(rec.of("drone"))
        assert src.stats.frames == len(rec.frames)
    assert t_drop > 1.0                                   # it took a full buffer


def test_endpoint_answers_pings_so_a_quiet_stream_stays_up() -> None:
    """No frames at all (the peer is not running, as if every body were occluded): the
    source's pings are answered, so it never reconnects."""
    sim = Simulator(SimScenario(), np.random.default_rng(0))

    async def main():
        net, clock = MemoryNetwork(), Clock()
        ep = VrpnServerEndpoint(SimPeer(sim, clock), net, port=ADDR[1])
        src = VrpnSource(net, clock, ADDR, ["drone"])
        tasks = [asyncio.create_task(ep.run()), asyncio.create_task(src.run(Recorder()))]
        await asyncio.sleep(4 * STALE_TIMEOUT_S)
        await stop(*tasks)
        return ep, src

    ep, src = run_virtual(main)
    assert (src.stats.connects, src.stats.timeouts, src.stats.frames) == (1, 0, 0)
    assert src.state is SourceState.STREAMING and ep.stats.accepted == 1


def test_endpoint_drops_a_client_sending_garbage() -> None:
    sim = Simulator(SimScenario(), np.random.default_rng(0))

    async def main():
        net, clock = MemoryNetwork(), Clock()
        ep = VrpnServerEndpoint(SimPeer(sim, clock), net, port=ADDR[1])
        task = asyncio.create_task(ep.run())
        await asyncio.sleep(0)
        bad = await net.connect(ADDR)
        bad.write(b"GET / HTTP/1.1\r\nHost: localhost\r\n\r\n")
        got = b""
        while chunk := await bad.read():
            got += chunk
        await stop(task)
        return ep, got

    ep, got = run_virtual(main)
    assert got == V.encode_cookie()            # our cookie, then the door closes
    assert ep.stats.malformed == 1 and ep.clients == 0


# ---------------------------------------------------------------------------------------------
# (f): whole missions with VRPN as the mocap


async def fly_vrpn(cfg: Config, mission: Mission, net: Network, seed: int = 0
                   ) -> tuple[FlightResult, VrpnSource, VrpnServerEndpoint]:
    """``runtime.assembly._fly_sim`` with the simulator behind a VRPN server and VrpnSource."""
    async def serve(peer: SimPeer):
        endpoint = VrpnServerEndpoint(peer, net,
                                      port=0 if isinstance(net, SocketNetwork) else 3883,
                                      up_axis=cfg.mocap.up_axis)
        addr = await endpoint.start()
        bodies = [cfg.drone.rigid_body, *(ob.name for ob in mission.obstacles)]
        source = VrpnSource(net, peer.clock, addr, bodies, up_axis=cfg.mocap.up_axis)
        return source, endpoint

    flight, sim, source, endpoint = await mocap_flight(cfg, mission, seed, serve,
                                                       "vrpn-server")
    await flight.run()
    return FlightResult(flight, sim, mission), source, endpoint


def hover_mission(tmp_path: Path, hold_s: float, extra: str = "") -> Path:
    m = tmp_path / "hover.yaml"
    m.write_text("name: hover\nwaypoints:\n"
                 f"  - {{x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0, hold_s: {hold_s}}}\n"
                 "tolerance: {position_m: 0.2, yaw_deg: 8.6}\non_finish: land\n" + extra)
    return m


def check_hover(r: FlightResult, source: VrpnSource, hold_s: float,
                starved: Starvation | None = None) -> dict:
    """``starved``: on the wall clock, the time the machine kept the loop off the CPU (the
    120 Hz stream is judged over the rest); None: the simulated clock."""
    s = r.summary()
    assert s["completed"], s
    assert s["final_state"] == "landed" and s["waypoints_reached"] == 1
    assert source.stats.connects == 1 and source.stats.malformed == 0
    duration = s["duration_s"]
    avail = duration if starved is None else starved.available_s(duration,
                                                                 starved.starved_s(1 / 120))
    assert s["mocap_frames"] == source.stats.frames > 100 * avail, (duration, avail)
    (t_reached,) = [e.t_s for e in r.flight.supervisor.events
                    if e.kind is EventKind.WAYPOINT_REACHED]
    tr = truth_arrays(r.sim)
    sel = (tr["t_s"] >= t_reached - hold_s) & (tr["t_s"] <= t_reached)
    # a frame per simulator step: the hold has at least half the flight's own rate of them
    # (the rate itself judged above; the load on a machine comes and goes)
    assert sel.sum() > 0.5 * hold_s * len(tr["t_s"]) / (tr["t_s"][-1] - tr["t_s"][0])
    err = tr["p_w_m"][sel] - np.array([0.0, 0.0, 1.0])
    # held within the mission's 0.2 m tolerance (measured, so the truth may exceed it by the
    # noise and the filter's lag), and converging: the last 0.5 s is well inside it
    assert np.abs(err).max() < 0.22
    assert rms(np.linalg.norm(err[-60:], axis=1)) < 0.1
    return s


def test_hover_mission_over_vrpn_simulated_clock(tmp_path: Path) -> None:
    cfg = Config()
    mission = load_mission(hover_mission(tmp_path, 5.0), cfg)
    r, source, endpoint = run_virtual(lambda: fly_vrpn(cfg, mission, MemoryNetwork()))
    s = check_hover(r, source, 5.0)
    assert 5.0 <= s["duration_s"] < 20.0
    assert endpoint.stats.accepted == 1 and endpoint.stats.dropped == 0


def test_hover_mission_over_vrpn_real_sockets(tmp_path: Path) -> None:
    cfg = Config()
    mission = load_mission(hover_mission(tmp_path, 1.0), cfg)
    starved = Starvation()

    async def flown():
        starved.start()
        try:
            return await fly_vrpn(cfg, mission, SocketNetwork())
        finally:
            starved.stop()

    with asyncio.Runner() as runner:
        r, source, endpoint = runner.run(flown())
    s = check_hover(r, source, 1.0, starved)
    assert 1.0 <= s["duration_s"] < 15.0
    assert endpoint.stats.accepted == 1


def test_occlusion_is_coasted_through_over_vrpn(tmp_path: Path) -> None:
    cfg = Config()
    path = hover_mission(tmp_path, 8.0, "sim: {occlusions: [{start_s: 5, duration_s: 2}]}\n")
    mission = load_mission(path, cfg)
    r, source, _ = run_virtual(lambda: fly_vrpn(cfg, mission, MemoryNetwork()))
    s = r.summary()
    assert s["completed"], s
    # one prediction per coasting period (0.03 s) across the 2 s gap, give or take the edges
    assert 60 <= s["coasted_estimates"] <= 70
    assert source.stats.connects == 1 and source.stats.timeouts == 0


def test_module_constants_are_named() -> None:
    # the reconnect and liveness periods are the documented ones, and a quiet stream (a
    # 2 s occlusion) is well inside the stale timeout
    assert VS.PING_PERIOD_S < VS.STALE_TIMEOUT_S and VS.STALE_TIMEOUT_S > 2.0
