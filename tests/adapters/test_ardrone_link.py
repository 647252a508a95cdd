"""The AR.Drone link over real AT/navdata bytes, and the simulator's AR.Drone endpoint.

Link tests drive :class:`ArdroneLink` against a hand-driven fake drone on a MemoryNetwork under
VirtualTimeLoop, so byte order and timing are asserted on the simulated clock. Expected AT bytes
are spelled out literally (protocols.md section 3); the endpoint's navdata is checked with
struct, not with the codec's decoder. End to end, a short hover mission is flown through
ArdroneLink + ArdroneEndpoint on memory (virtual time) and on real loopback sockets (wall time).
"""

from __future__ import annotations

import asyncio
import struct
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mocapnav.adapters.ardrone import (
    NAVDATA_TIMEOUT_S,
    RESEND_S,
    WAKEUP_RESEND_S,
    ArdroneLink,
    LinkPhase,
)
from mocapnav.aio.clock import Clock, VirtualTimeLoop
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, MemoryNetwork, Network, SocketNetwork
from mocapnav.analysis.metrics import truth_arrays
from mocapnav.codecs.ardrone import (
    AT_PORT,
    NAVDATA_PORT,
    ControlState,
    DroneStateBit,
    NavdataDemo,
    NavdataPacket,
    encode_navdata,
    float_to_at_int,
)
from mocapnav.config import Config, WindParams
from mocapnav.core.supervisor import Timeouts
from mocapnav.core.tilt import TiltParams, velocity_to_tilt
from mocapnav.core.types import DroneMode, LinkAction, LinkCommand, VelocityCommand
from mocapnav.interfaces import VehicleStatus
from mocapnav.mission import load_mission
from mocapnav.runtime.flight import Flight, mission_timeout_s
from mocapnav.runtime.session import FlightResult
from mocapnav.sim.direct import SimMocapSource
from mocapnav.sim.endpoints.ardrone import (
    CLIENT_TIMEOUT_S,
    DEMO_RATE_HZ,
    ArdroneEndpoint,
)
from mocapnav.sim.model.simulator import SimScenario, Simulator
from mocapnav.sim.peer import SimPeer

WAKEUP = b"\x01\x00\x00\x00"
REF_LAND = 290717696
REF_TAKEOFF = 290718208
REF_EMERGENCY = 290717952
BOOT = int(DroneStateBit.NAVDATA_BOOTSTRAP)
DEMO = int(DroneStateBit.NAVDATA_DEMO)
ACK = int(DroneStateBit.COMMAND_ACK)
RX_TIMEOUT_S = 1.0   # virtual seconds: a link that went quiet fails the test, it does not hang


def run_virtual(scenario: Callable[[], Awaitable[Any]]) -> Any:
    with asyncio.Runner(loop_factory=VirtualTimeLoop) as runner:
        return runner.run(scenario())


def cycle(seq: int, ref: int, pcmd: str = "0,0,0,0,0") -> bytes:
    return f"AT*REF={seq},{ref}\rAT*PCMD={seq + 1},{pcmd}\r".encode()


def demo(ctrl: ControlState = ControlState.LANDED, battery: int = 87) -> NavdataDemo:
    return NavdataDemo(ctrl, 0, battery, 0.0, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), 0)


class FakeDrone:
    """The drone's two ports, driven by the test: AT datagrams are logged with their arrival
    time on the clock; navdata goes to whoever sent the last wake-up."""

    def __init__(self, net: Network, clock: Clock) -> None:
        self.net, self.clock = net, clock
        self.client: Addr | None = None
        self.seq = 0

    async def open(self, at_port: int = AT_PORT, nav_port: int = NAVDATA_PORT) -> FakeDrone:
        self.at = await self.net.datagram((LOOPBACK, at_port))
        self.nav = await self.net.datagram((LOOPBACK, nav_port))
        return self

    async def at_rx(self) -> tuple[float, bytes]:
        data, _ = await asyncio.wait_for(self.at.recv(), RX_TIMEOUT_S)
        return self.clock.now_s(), data

    async def nav_rx(self) -> tuple[float, bytes]:
        data, sender = await asyncio.wait_for(self.nav.recv(), RX_TIMEOUT_S)
        self.client = sender
        return self.clock.now_s(), data

    def send(self, state: int, navdemo: NavdataDemo | None = None, seq: int | None = None
             ) -> None:
        self.seq = self.seq + 1 if seq is None else seq
        assert self.client is not None
        self.nav.send(encode_navdata(NavdataPacket(state, self.seq, 0, navdemo)), self.client)

    def drain_at(self) -> list[bytes]:
        out = []
        while (item := self.at.recv_nowait()) is not None:
            out.append(item[0])
        return out


async def start_link(net: Network, clock: Clock, tilt: TiltParams | None = None
                     ) -> tuple[ArdroneLink, FakeDrone, Mailbox[LinkCommand], asyncio.Task]:
    """A link brought up to STREAMING through the whole start-up (bytes checked in test a)."""
    drone = await FakeDrone(net, clock).open()
    link = ArdroneLink(net, clock, LOOPBACK, tilt or TiltParams())
    box: Mailbox[LinkCommand] = Mailbox("commands")
    task = asyncio.create_task(link.run(box))
    await drone.nav_rx()
    drone.send(BOOT)
    await drone.at_rx()
    drone.send(BOOT | ACK)
    await drone.at_rx()
    drone.send(DEMO, demo())
    _, first = await drone.at_rx()
    assert first == cycle(3, REF_LAND)
    assert link.phase is LinkPhase.STREAMING
    return link, drone, box, task


async def stop(task: asyncio.Task) -> None:
    task.cancel()
    with pytest.raises(asyncio.CancelledError):
        await task


# -- (a) start-up bytes and timing ---------------------------------------------------------------
def test_startup_is_byte_exact_and_resends_every_30_ms() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        drone = await FakeDrone(net, clock).open()
        link = ArdroneLink(net, clock, LOOPBACK, TiltParams())
        box: Mailbox[LinkCommand] = Mailbox("commands")
        task = asyncio.create_task(link.run(box))

        assert await drone.nav_rx() == (0.0, WAKEUP)
        t, data = await drone.nav_rx()          # unanswered: the wake-up is resent
        assert data == WAKEUP and t == pytest.approx(WAKEUP_RESEND_S, abs=1e-9)
        assert drone.drain_at() == []           # no AT command before navdata arrives
        assert link.status == VehicleStatus()   # disconnected, mode unknown

        drone.send(BOOT)
        t, data = await drone.at_rx()
        assert data == b'AT*CONFIG=1,"general:navdata_demo","TRUE"\r'
        assert t == pytest.approx(WAKEUP_RESEND_S, abs=1e-9)
        assert link.phase is LinkPhase.CONFIGURING

        await asyncio.sleep(0.03)
        drone.send(BOOT)                        # ACK not yet set: nothing to say
        await asyncio.sleep(0.01)
        assert drone.drain_at() == []
        drone.send(BOOT | ACK)
        t, data = await drone.at_rx()
        assert data == b"AT*CTRL=2,5,0\r"
        assert t == pytest.approx(0.24, abs=1e-9)
        assert not link.status.connected

        await asyncio.sleep(0.02)
        drone.send(DEMO, demo(ControlState.LANDED, 87))
        t0, data = await drone.at_rx()
        assert data == cycle(3, REF_LAND)       # IDLE: land level, PCMD flag 0 (hover)
        assert t0 == pytest.approx(0.26, abs=1e-9)
        # the demo's velocities (front-right-down) are reported in the daemon's body frame (FLU)
        assert link.status == VehicleStatus(DroneMode.LANDED, 87.0, t0, True, (0.0, 0.0, 0.0),
                                            t0)

        for k in range(1, 6):
            t, data = await drone.at_rx()
            assert data == cycle(3 + 2 * k, REF_LAND)
            assert t - t0 == pytest.approx(k * RESEND_S, abs=1e-9)

        # a new command goes out at once and restarts the 30 ms cadence from there
        await asyncio.sleep(0.01)
        t_cmd = clock.now_s()
        box.put(LinkCommand(LinkAction.TAKEOFF))
        t, data = await drone.at_rx()
        assert data == cycle(15, REF_TAKEOFF) and t == pytest.approx(t_cmd, abs=1e-9)
        t, data = await drone.at_rx()
        assert data == cycle(17, REF_TAKEOFF) and t == pytest.approx(t_cmd + RESEND_S, abs=1e-9)
        assert link.stats.sent == 2 + 2 + 8     # wake-ups, CONFIG + CTRL, cycles
        await stop(task)

    run_virtual(scenario)


def test_com_watchdog_is_answered_at_once() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        link, drone, _box, task = await start_link(net, clock)
        await asyncio.sleep(0.005)
        drone.send(DEMO | int(DroneStateBit.COM_WATCHDOG), demo())
        t, data = await drone.at_rx()
        assert data == b"AT*COMWDG=5\r" and t == pytest.approx(clock.now_s())
        _, data = await drone.at_rx()           # the cadence is untouched
        assert data == cycle(6, REF_LAND)
        assert link.stats.comwdg == 1
        await stop(task)

    run_virtual(scenario)


# -- (b) commands -> AT ------------------------------------------------------------------------
def _f32_as_int(x: float) -> int:
    return struct.unpack("<i", struct.pack("<f", x))[0]


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


def test_fly_command_becomes_the_expected_pcmd_ints() -> None:
    tilt = TiltParams()
    vel = VelocityCommand((0.4, -0.25, 0.15), 0.3)
    v_est = (0.1, 0.05, -0.02)
    expected = velocity_to_tilt(vel, v_est, tilt)
    e = expected
    values = (e.roll_cmd_norm, e.pitch_cmd_norm, e.gaz_cmd_norm, e.yaw_cmd_norm)
    ints = [_f32_as_int(v) for v in values]
    assert ints == [float_to_at_int(v) for v in values]
    # forward and right demanded: nose down (pitch < 0), roll right (> 0), climb, yaw CCW (< 0)
    assert e.pitch_cmd_norm < 0 < e.roll_cmd_norm and e.gaz_cmd_norm > 0 > e.yaw_cmd_norm

    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        _link, drone, box, task = await start_link(net, clock, tilt)
        box.put(LinkCommand(LinkAction.FLY, vel, v_est))
        _, data = await drone.at_rx()
        assert data == cycle(5, REF_TAKEOFF, "1," + ",".join(map(str, ints)))
        box.put(LinkCommand(LinkAction.HOVER, vel, v_est))   # velocity ignored: flag 0
        _, data = await drone.at_rx()
        assert data == cycle(7, REF_TAKEOFF)
        box.put(LinkCommand(LinkAction.LAND))
        _, data = await drone.at_rx()
        assert data == cycle(9, REF_LAND)
        await stop(task)

    run_virtual(scenario)


def test_emergency_bit_is_held_only_until_navdata_shows_it() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        link, drone, box, task = await start_link(net, clock)
        box.put(LinkCommand(LinkAction.EMERGENCY))
        for seq in (5, 7, 9):
            _, data = await drone.at_rx()
            assert data == cycle(seq, REF_EMERGENCY)
        drone.send(DEMO | int(DroneStateBit.EMERGENCY), demo(ControlState.DEFAULT))
        await asyncio.sleep(0.001)
        assert link.status.mode is DroneMode.EMERGENCY
        _, data = await drone.at_rx()
        assert data == cycle(11, REF_LAND)      # toggling again would clear the emergency
        await stop(task)

    run_virtual(scenario)


# -- (c) foreign and malformed navdata ---------------------------------------------------------
def test_foreign_and_malformed_navdata_are_counted_and_ignored() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        link, drone, _box, task = await start_link(net, clock)
        before = link.status
        bad = encode_navdata(NavdataPacket(DEMO | int(DroneStateBit.EMERGENCY), 50, 0,
                                           demo(ControlState.FLYING, 5)))
        stranger = await net.datagram((LOOPBACK, 0))
        stranger.send(bad, drone.client)        # another host's port
        drone.at.send(bad, drone.client)        # the drone's host, but not its navdata port
        good = encode_navdata(NavdataPacket(DEMO, 60, 0, demo()))
        corrupt = bytearray(good)
        corrupt[30] ^= 0x40                     # the checksum no longer matches
        for junk in (b"junk", good[:40], bytes(corrupt), good + b"\x00"):
            drone.nav.send(junk, drone.client)
        drone.send(DEMO, demo(), seq=2)         # valid, but older than the last (3)
        stranger.send(b"hello", link._at.local_addr)   # nothing may write to our AT port
        await asyncio.sleep(0.001)
        assert link.stats.foreign == 3
        assert link.stats.malformed == 4
        assert link.stats.dropped_sequence == 1
        assert link.stats.received == 3
        assert link.status == before and link.stats.last_navdata.sequence == 3
        _, data = await drone.at_rx()           # still streaming, cadence unchanged
        assert data == cycle(5, REF_LAND)
        await stop(task)

    run_virtual(scenario)


# -- (d) navdata timeout ---------------------------------------------------------------------------
def test_navdata_timeout_disconnects_and_restarts_with_seq_1() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        link, drone, box, task = await start_link(net, clock)
        t_last = clock.now_s()
        box.put(LinkCommand(LinkAction.HOVER))
        n_cycles = 0
        while True:                             # cycles continue until the timeout
            t, data = await drone.at_rx()
            if t > t_last + NAVDATA_TIMEOUT_S - RESEND_S:
                break
            assert data.startswith(b"AT*REF=") and str(REF_TAKEOFF).encode() in data
            n_cycles += 1
        assert n_cycles == 16
        t, data = await drone.nav_rx()
        assert data == WAKEUP and t == pytest.approx(t_last + NAVDATA_TIMEOUT_S, abs=1e-9)
        assert link.status == VehicleStatus(DroneMode.UNKNOWN, None, t, False)
        assert link.phase is LinkPhase.WAKING and link.stats.timeouts == 1
        await asyncio.sleep(0.1)
        assert drone.drain_at() == []           # no steering without navdata
        drone.send(BOOT, seq=1)                 # a restarted drone counts from 1 again
        _, data = await drone.at_rx()
        assert data == b'AT*CONFIG=1,"general:navdata_demo","TRUE"\r'
        drone.send(BOOT | ACK, seq=2)
        assert (await drone.at_rx())[1] == b"AT*CTRL=2,5,0\r"
        drone.send(DEMO, demo(ControlState.HOVERING), seq=3)
        assert (await drone.at_rx())[1] == cycle(3, REF_TAKEOFF)
        assert link.status.connected and link.status.mode is DroneMode.HOVERING
        await stop(task)

    run_virtual(scenario)


# -- (e) the endpoint's navdata, checked by hand ---------------------------------------------------
def _sim() -> Simulator:
    return Simulator(SimScenario(wind=WindParams(sigma_mps=0.0)), np.random.default_rng(1))


async def _endpoint(net: Network, clock: Clock) -> tuple[ArdroneEndpoint, asyncio.Task]:
    peer = SimPeer(_sim(), clock)
    endpoint = ArdroneEndpoint(peer, net)
    task = asyncio.create_task(endpoint.run())
    await asyncio.sleep(0)
    return endpoint, task


async def _packet(ch) -> tuple[float, bytes]:
    data, _ = await asyncio.wait_for(ch.recv(), RX_TIMEOUT_S)
    return asyncio.get_running_loop().time(), data


def test_endpoint_navdata_checked_with_struct() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        endpoint, task = await _endpoint(net, clock)
        me = await net.datagram((LOOPBACK, 0))
        me.send(WAKEUP, (LOOPBACK, NAVDATA_PORT))
        _, boot = await _packet(me)
        assert len(boot) == 24
        magic, state, seq, _vision, tag, size, checksum = struct.unpack("<IIIIHHI", boot)
        assert (magic, seq, tag, size) == (0x55667788, 1, 0xFFFF, 8)
        assert state & (1 << 11) and not state & (1 << 10)
        assert checksum == sum(boot[:16])

        v = endpoint.peer.sim.vehicle
        v.mode, v.z_w_m, v.yaw_w_rad, v.battery_pct = DroneMode.HOVERING, 1.234, 0.5, 15.2
        v.vx_w_mps, v.vy_w_mps = 0.3, 0.4   # world; in the body (yaw 0.5): 0.46 forward, 0.21 left
        me.send(b'AT*CONFIG=1,"general:navdata_demo","TRUE"\r', (LOOPBACK, AT_PORT))
        _, pkt = await _packet(me)
        assert len(pkt) == 16 + 148 + 8
        magic, state, seq, _vision = struct.unpack_from("<IIII", pkt, 0)
        tag, size, ctrl, battery = struct.unpack_from("<HHII", pkt, 16)
        theta, phi, psi = struct.unpack_from("<fff", pkt, 28)
        (alt_mm,) = struct.unpack_from("<i", pkt, 40)
        vx, vy, vz = struct.unpack_from("<fff", pkt, 44)
        ck_tag, ck_size, checksum = struct.unpack_from("<HHI", pkt, 164)
        assert (magic, seq, tag, size, ck_tag, ck_size) == (0x55667788, 2, 0, 148, 0xFFFF, 8)
        assert checksum == sum(pkt[:164])
        assert ctrl >> 16 == 4 and battery == 15                  # hovering, 15 %
        assert alt_mm == 1234
        assert psi == pytest.approx(-0.5 * 180_000 / np.pi, rel=1e-6)   # + clockwise
        # the vehicle moved forward-left and brakes on its own: nose up, right wing down
        mdeg = 180_000 / np.pi
        # the optical-flow velocity the packet was built from: truth + bias + noise (no time
        # passed since), not the true velocity
        v_fwd, v_left, _ = v.measured_velocity_b()
        assert theta == _f32(-v.pitch_fwd_rad * mdeg) and theta > 0
        assert phi == _f32(-v.roll_left_rad * mdeg) and phi > 0
        assert vx == _f32(v_fwd * 1000) and vx > 0
        assert vy == _f32(-v_left * 1000) and vy < 0     # + right: moving left is negative
        assert vz == 0.0
        # flying, ACK, demo, battery low; and the com watchdog: the CONFIG was a period ago
        bits = {1 << 0, 1 << 6, 1 << 10, 1 << 15, 1 << 30}
        for b in range(32):
            assert bool(state & (1 << b)) == ((1 << b) in bits), f"state bit {b}"

        # CTRL 5 acks; 50 ms of silence sets the com watchdog, COMWDG clears it
        me.send(b"AT*CTRL=2,5,0\r", (LOOPBACK, AT_PORT))
        t, pkt = await _packet(me)
        state = struct.unpack_from("<I", pkt, 4)[0]
        assert not state & (1 << 6) and state & (1 << 30)
        me.send(b"AT*COMWDG=3\r", (LOOPBACK, AT_PORT))
        await asyncio.sleep(0.03)
        me.send(b"AT*REF=4,290718208\r", (LOOPBACK, AT_PORT))
        t2, pkt = await _packet(me)
        assert t2 - t == pytest.approx(1 / DEMO_RATE_HZ)
        assert not struct.unpack_from("<I", pkt, 4)[0] & (1 << 30)
        await stop(task)

    run_virtual(scenario)


def test_endpoint_malformed_at_and_stream_timeout() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        endpoint, task = await _endpoint(net, clock)
        me = await net.datagram((LOOPBACK, 0))
        for junk in (b"AT*REF=1,290718208", b"hello\r", b"AT*PCMD=2,1,0,0\r"):
            me.send(junk, (LOOPBACK, AT_PORT))
        me.send(b"AT*REF=7,290717696\rAT*REF=5,290718208\r", (LOOPBACK, AT_PORT))
        await asyncio.sleep(0.001)
        assert endpoint.stats.malformed == 3
        assert endpoint.decoder.dropped_count == 1 and endpoint.stats.commands == 1

        me.send(WAKEUP, (LOOPBACK, NAVDATA_PORT))
        t_wake = clock.now_s()
        times = []
        while True:
            try:
                times.append((await _packet(me))[0])
            except TimeoutError:
                break
        assert times[0] == pytest.approx(t_wake)
        assert t_wake + CLIENT_TIMEOUT_S - 0.1 < times[-1] <= t_wake + CLIENT_TIMEOUT_S
        assert len(times) == pytest.approx(CLIENT_TIMEOUT_S * DEMO_RATE_HZ, abs=1)
        me.send(WAKEUP, (LOOPBACK, NAVDATA_PORT))   # woken again: a new stream from seq 1
        _, pkt = await _packet(me)
        assert struct.unpack_from("<I", pkt, 8)[0] == 1
        assert endpoint.stats.client_timeouts == 1
        await stop(task)

    run_virtual(scenario)


def test_endpoint_emergency_is_a_toggle() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        endpoint, task = await _endpoint(net, clock)
        v = endpoint.peer.sim.vehicle
        v.mode, v.z_w_m = DroneMode.HOVERING, 1.0
        me = await net.datagram((LOOPBACK, 0))
        seq = 0

        async def ref(bits: int, n: int) -> None:
            nonlocal seq
            for _ in range(n):
                seq += 1
                me.send(f"AT*REF={seq},{bits}\r".encode(), (LOOPBACK, AT_PORT))
                await asyncio.sleep(RESEND_S)

        await ref(REF_EMERGENCY, 5)           # held for several cycles: one toggle
        assert v.mode is DroneMode.EMERGENCY and endpoint.stats.emergency_toggles == 1
        await ref(REF_LAND, 40)               # fell; land levels do not reset a real drone
        assert v.z_w_m == 0.0 and v.mode is DroneMode.EMERGENCY
        await ref(REF_EMERGENCY, 1)           # toggled out
        await ref(REF_LAND, 5)
        assert v.mode is DroneMode.LANDED and endpoint.stats.emergency_toggles == 2
        await ref(REF_TAKEOFF, 5)
        assert v.mode is DroneMode.TAKING_OFF
        await stop(task)

    run_virtual(scenario)


# -- (f) end to end: a hover mission through the wire-level link ----------------------------------
def _mission_file(tmp_path: Path, hold_s: float) -> Path:
    p = tmp_path / "hover_short.yaml"
    p.write_text("name: hover_short\n"
                 "waypoints:\n"
                 f"  - {{x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0, hold_s: {hold_s}}}\n"
                 "tolerance: {position_m: 0.2, yaw_deg: 8.6}\n"
                 "on_finish: land\n")
    return p


async def fly_wire(cfg: Config, mission_path: Path, net: Network, seed: int = 0,
                   ephemeral: bool = False
                   ) -> tuple[FlightResult, ArdroneLink, ArdroneEndpoint]:
    """Like ``runtime.session._fly_sim``, with the AR.Drone wire link and endpoint between the
    daemon and the simulator; mocap still comes from SimMocapSource."""
    mission = load_mission(mission_path, cfg)
    clock = Clock()
    sim = Simulator(SimScenario.of(mission, cfg), np.random.default_rng(seed), cfg.sim.vehicle,
                    cfg.sim.mocap, cfg.drone.hull_radius_m)
    peer = SimPeer(sim, clock)
    ports = {"at_port": 0, "navdata_port": 0} if ephemeral else {}
    endpoint = ArdroneEndpoint(peer, net, LOOPBACK, **ports)
    await endpoint.bind()
    link = ArdroneLink(net, clock, LOOPBACK, cfg.velocity_loop,
                       at_port=endpoint.at_addr[1], navdata_port=endpoint.navdata_addr[1])
    nav = cfg.navigator
    timeouts = Timeouts(first_pose_s=nav.first_pose_timeout_s, takeoff_s=nav.takeoff_timeout_s,
                        mission_s=mission_timeout_s(cfg, mission),
                        landing_s=nav.landing_timeout_s,
                        max_coast_s=3.0, hold_s=0.0)
    flight = Flight(cfg, mission, SimMocapSource(peer), link, clock, timeouts,
                    {"sim": peer.run, "drone": endpoint.run})
    await flight.run()
    return FlightResult(flight, sim, mission), link, endpoint


def _check_flight(result: FlightResult, link: ArdroneLink, endpoint: ArdroneEndpoint,
                  hold_s: float) -> None:
    s = result.summary()
    assert s["completed"], s
    assert s["final_state"] == "landed" and s["collisions"] == 0
    assert link.status.mode is DroneMode.LANDED        # as navdata reports it, not the model
    assert link.stats.timeouts == 0 and link.stats.malformed == 0 and link.stats.foreign == 0
    assert endpoint.stats.malformed == 0 and endpoint.decoder.dropped_count == 0
    assert endpoint.stats.emergency_toggles == 0
    assert s["waypoints_reached"] == 1 and s["duration_s"] > hold_s
    z = truth_arrays(result.sim)["p_w_m"][:, 2]
    assert 0.8 < z.max() < 1.2                          # it flew to the waypoint and held


def test_hover_mission_end_to_end_in_memory(tmp_path: Path) -> None:
    hold_s = 5.0
    result, link, endpoint = run_virtual(
        lambda: fly_wire(Config(), _mission_file(tmp_path, hold_s), MemoryNetwork()))
    _check_flight(result, link, endpoint, hold_s)
    duration = result.summary()["duration_s"]
    # demo navdata at 15 Hz over the whole flight, REF/PCMD at least every 30 ms
    assert link.stats.received >= 0.9 * DEMO_RATE_HZ * duration
    assert endpoint.stats.commands >= 2 * duration / RESEND_S


@pytest.mark.asyncio
async def test_hover_mission_end_to_end_on_sockets(tmp_path: Path) -> None:
    hold_s = 1.0
    async with asyncio.timeout(20.0):
        result, link, endpoint = await fly_wire(Config(), _mission_file(tmp_path, hold_s),
                                                SocketNetwork(), ephemeral=True)
    assert endpoint.at_addr[1] != AT_PORT and endpoint.navdata_addr[1] != NAVDATA_PORT
    _check_flight(result, link, endpoint, hold_s)
