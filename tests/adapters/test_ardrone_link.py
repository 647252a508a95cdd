"""The AR.Drone link over real AT/navdata bytes, and the simulator's AR.Drone endpoint.

Link tests drive :class:`ArdroneLink` against a hand-driven fake drone on a MemoryNetwork under
VirtualTimeLoop, so byte order and timing are asserted on the simulated clock. Expected AT bytes
are spelled out literally (docs/protocols.md section 3); the endpoint's navdata is checked with
struct, not with the codec's decoder. End to end, a short hover mission is flown through
ArdroneLink + ArdroneEndpoint on memory (virtual time) and on real loopback sockets (wall time).
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import struct
from pathlib import Path

import numpy as np
import pytest

from mocapnav.adapters.ardrone import (
    COMMAND_RATE_HZ,
    CONFIG_TRIES,
    NAVDATA_TIMEOUT_S,
    STARTUP_RESEND_S,
    WAKEUP_RESEND_S,
    ArdroneLink,
    LinkEvent,
    LinkPhase,
    control_limits,
)
from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, MemoryNetwork, Network, SocketNetwork
from mocapnav.analysis.metrics import truth_arrays
from mocapnav.codecs.ardrone.session import FLY_NAVDATA_MAX_AGE_S
from mocapnav.codecs.ardrone import (
    AT_PORT,
    NAVDATA_PORT,
    AtConfig,
    AtConfigIds,
    AtPcmd,
    AtRef,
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
from mocapnav.errors import LinkError
from mocapnav.interfaces import VehicleStatus
from mocapnav.mission import load_mission
from mocapnav.runtime.flight import Flight, mission_timeout_s
from mocapnav.runtime.assembly import FlightResult
from mocapnav.sim.direct import SimMocapSource
from mocapnav.sim.servers.ardrone import (
    CLIENT_TIMEOUT_S,
    DEMO_RATE_HZ,
    ArdroneEndpoint,
)
from mocapnav.sim.model.simulator import SimScenario, Simulator
from mocapnav.sim.peer import SimPeer
from mocapnav.sim.scenario import scenario_of

from helpers import run_virtual, stop_cancelled
from loop_load import Starvation

WAKEUP = b"\x01\x00\x00\x00"
REF_LAND = 290717696
REF_TAKEOFF = 290718208
REF_EMERGENCY = 290717952
BOOT = int(DroneStateBit.NAVDATA_BOOTSTRAP)
DEMO = int(DroneStateBit.NAVDATA_DEMO)
ACK = int(DroneStateBit.COMMAND_ACK)
RX_TIMEOUT_S = 1.0   # virtual seconds: a link that went quiet fails the test, it does not hang
PERIOD_S = 1.0 / COMMAND_RATE_HZ
IDS = '"c6f52afb","43106e2c","eb987cec"'   # mocapnav's session, profile and application ids
SETTINGS = [("custom:session_id", "c6f52afb"), ("custom:profile_id", "43106e2c"),
            ("custom:application_id", "eb987cec"), ("control:euler_angle_max", "0.209"),
            ("control:control_vz_max", "700"), ("control:control_yaw", "1.75")]
"""What the link sets at start-up with the default velocity loop, in order."""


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


def setting(seq: int, key: str, value: str) -> bytes:
    """One setting of the start-up: CONFIG_IDS and CONFIG in one datagram."""
    return f'AT*CONFIG_IDS={seq},{IDS}\rAT*CONFIG={seq + 1},"{key}","{value}"\r'.encode()


async def ack_settings(drone: FakeDrone, seq: int,
                       settings: list[tuple[str, str]] = SETTINGS) -> int:
    """Play the drone through the link's settings, checking every byte: each CONFIG is
    acknowledged (ACK bit), the link answers CTRL 5, the bit clears. Returns the next seq."""
    for key, value in settings:
        _, data = await drone.at_rx()
        assert data == setting(seq, key, value)
        drone.send(DEMO | ACK, demo())
        _, data = await drone.at_rx()
        assert data == f"AT*CTRL={seq + 2},5,0\r".encode()
        drone.send(DEMO, demo())
        seq += 3
    return seq


async def start_link(net: Network, clock: Clock, tilt: TiltParams | None = None
                     ) -> tuple[ArdroneLink, FakeDrone, Mailbox[LinkCommand], asyncio.Task]:
    """A link brought up to STREAMING through the start-up without the control limits (the
    whole start-up's bytes are checked in test a)."""
    drone = await FakeDrone(net, clock).open()
    link = ArdroneLink(net, clock, LOOPBACK, tilt or TiltParams(), send_control_limits=False)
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


# -- (a) start-up bytes and timing ---------------------------------------------------------------
def test_startup_is_byte_exact_and_commands_go_out_at_the_command_rate() -> None:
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

        # demo navdata: the limits, one acknowledged setting at a time; no REF in between
        await asyncio.sleep(0.02)
        drone.send(DEMO, demo(ControlState.LANDED, 87))
        assert (await drone.at_rx())[1] == setting(3, *SETTINGS[0])
        assert link.phase is LinkPhase.LIMITS and not link.status.connected
        await asyncio.sleep(0.05)
        drone.send(DEMO, demo())                # not acknowledged yet: nothing to say
        await asyncio.sleep(0.001)
        assert drone.drain_at() == []
        drone.send(DEMO | ACK, demo())
        assert (await drone.at_rx())[1] == b"AT*CTRL=5,5,0\r"
        drone.send(DEMO | ACK, demo())          # our CTRL not read yet: wait
        await asyncio.sleep(0.001)
        assert drone.drain_at() == []
        drone.send(DEMO, demo())
        seq = await ack_settings(drone, 6, SETTINGS[1:])
        assert seq == 21
        t0, data = await drone.at_rx()
        assert data == cycle(21, REF_LAND)      # IDLE: land level, PCMD flag 0 (hover)
        assert t0 == pytest.approx(0.312, abs=1e-9)
        # the demo's velocities (front-right-down) are reported in the daemon's body frame (FLU)
        # ... and, navdata in, it is ready to arm (an AR.Drone has no pre-arm checks)
        assert link.status == VehicleStatus(DroneMode.LANDED, 87.0, t0, True, (0.0, 0.0, 0.0),
                                            t0, True)

        for k in range(1, 6):
            t, data = await drone.at_rx()
            assert data == cycle(21 + 2 * k, REF_LAND)
            assert t - t0 == pytest.approx(k * PERIOD_S, abs=1e-9)

        # a new velocity waits for the next cycle; a new REF level (take off) goes out at once
        # and restarts the period from there
        await asyncio.sleep(0.01)
        t_cmd = clock.now_s()
        box.put(LinkCommand(LinkAction.TAKEOFF))
        t, data = await drone.at_rx()
        assert data == cycle(33, REF_TAKEOFF) and t == pytest.approx(t_cmd, abs=1e-9)
        drone.send(DEMO, demo(ControlState.TAKING_OFF))   # in the air: HOVER keeps the fly bit
        await asyncio.sleep(0.01)
        box.put(LinkCommand(LinkAction.HOVER))  # the same level: no datagram now
        await asyncio.sleep(0.001)
        assert drone.drain_at() == []
        t, data = await drone.at_rx()
        assert data == cycle(35, REF_TAKEOFF) and t == pytest.approx(t_cmd + PERIOD_S, abs=1e-9)
        assert link.stats.sent == 2 + 2 + 2 * len(SETTINGS) + 8   # wake-ups, start-up, cycles
        assert link.stats.cycles == 8 and link.events == []
        await stop_cancelled(task)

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
        await stop_cancelled(task)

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
        drone.send(DEMO, demo(ControlState.HOVERING))   # in the air: FLY carries the fly bit
        await asyncio.sleep(0.001)
        box.put(LinkCommand(LinkAction.FLY, vel, v_est))
        _, data = await drone.at_rx()
        assert data == cycle(5, REF_TAKEOFF, "1," + ",".join(map(str, ints)))
        box.put(LinkCommand(LinkAction.HOVER, vel, v_est))   # velocity ignored: flag 0
        _, data = await drone.at_rx()
        assert data == cycle(7, REF_TAKEOFF)
        box.put(LinkCommand(LinkAction.LAND))
        _, data = await drone.at_rx()
        assert data == cycle(9, REF_LAND)
        await stop_cancelled(task)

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
        await stop_cancelled(task)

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
        await stop_cancelled(task)

    run_virtual(scenario)


# -- (d) navdata timeout ---------------------------------------------------------------------------
def test_navdata_timeout_disconnects_and_restarts_with_seq_1() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        link, drone, box, task = await start_link(net, clock)
        t_nav = clock.now_s()
        drone.send(DEMO, demo(ControlState.HOVERING))   # in the air, then silent
        await asyncio.sleep(0.001)
        t_last = clock.now_s()
        box.put(LinkCommand(LinkAction.HOVER))  # a new level: at once, then every period
        n_cycles = round((NAVDATA_TIMEOUT_S - 0.001) / PERIOD_S)
        for k in range(n_cycles):               # cycles continue until the timeout
            t, data = await drone.at_rx()
            if t - t_nav <= FLY_NAVDATA_MAX_AGE_S - 1e-6:
                assert data.startswith(b"AT*REF=") and str(REF_TAKEOFF).encode() in data
            else:                               # stale navdata: PCMD only, no REF either way
                assert data.startswith(b"AT*PCMD=") and b"AT*REF" not in data
            assert t - t_last == pytest.approx(k * PERIOD_S, abs=1e-9)
        t, data = await drone.nav_rx()
        assert drone.drain_at() == []           # none at the timeout itself
        assert data == WAKEUP and t == pytest.approx(t_nav + NAVDATA_TIMEOUT_S, abs=1e-9)
        assert link.status == VehicleStatus(DroneMode.UNKNOWN, None, t, False,
                                            ready_to_arm=False)   # no navdata: not ready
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
        await stop_cancelled(task)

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
        await stop_cancelled(task)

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
        await stop_cancelled(task)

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
                await asyncio.sleep(PERIOD_S)

        await ref(REF_EMERGENCY, 5)           # held for several cycles: one toggle
        assert v.mode is DroneMode.EMERGENCY and endpoint.stats.emergency_toggles == 1
        await ref(REF_LAND, 40)               # fell; land levels do not reset a real drone
        assert v.z_w_m == 0.0 and v.mode is DroneMode.EMERGENCY
        await ref(REF_EMERGENCY, 1)           # toggled out
        await ref(REF_LAND, 5)
        assert v.mode is DroneMode.LANDED and endpoint.stats.emergency_toggles == 2
        await ref(REF_TAKEOFF, 5)
        assert v.mode is DroneMode.TAKING_OFF
        await stop_cancelled(task)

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
    """Like ``runtime.assembly._fly_sim``, with the AR.Drone wire link and endpoint between the
    daemon and the simulator; mocap still comes from SimMocapSource (at the simulator's
    120 Hz). The endpoint records every AT command it accepts, with its arrival time."""
    mission = load_mission(mission_path, cfg)
    clock = Clock()
    sim = Simulator(scenario_of(mission, cfg), np.random.default_rng(seed), cfg.sim.vehicle,
                    cfg.sim.mocap, cfg.drone.hull_radius_m)
    peer = SimPeer(sim, clock)
    ports = {"at_port": 0, "navdata_port": 0} if ephemeral else {}
    endpoint = ArdroneEndpoint(peer, net, LOOPBACK, **ports, record=True)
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
    # demo navdata at 15 Hz over the whole flight, REF/PCMD at the command rate
    assert link.stats.received >= 0.9 * DEMO_RATE_HZ * duration
    assert link.stats.cycles == pytest.approx(COMMAND_RATE_HZ * duration, rel=0.05)


@pytest.mark.asyncio
async def test_hover_mission_end_to_end_on_sockets(tmp_path: Path) -> None:
    hold_s = 1.0
    async with asyncio.timeout(20.0):
        result, link, endpoint = await fly_wire(Config(), _mission_file(tmp_path, hold_s),
                                                SocketNetwork(), ephemeral=True)
    assert endpoint.at_addr[1] != AT_PORT and endpoint.navdata_addr[1] != NAVDATA_PORT
    _check_flight(result, link, endpoint, hold_s)


# -- (g) the command rate, measured where the drone reads it --------------------------------------
def _in_flight(endpoint: ArdroneEndpoint) -> tuple[list[float], list[float]]:
    """Arrival times (clock) of the REFs and PCMDs the simulated drone read from its first
    take-off REF to its last one."""
    refs = [(t, c) for t, c in endpoint.received if isinstance(c, AtRef)]
    flying = [t for t, c in refs if c.fly]
    t0, t1 = flying[0], flying[-1]
    ref_t = [t for t, _ in refs if t0 <= t <= t1]
    pcmd_t = [t for t, c in endpoint.received if isinstance(c, AtPcmd) and t0 <= t <= t1]
    return ref_t, pcmd_t


def _check_rate(result: FlightResult, endpoint: ArdroneEndpoint,
                starved: Starvation | None = None, offset_s: float = 0.0) -> float:
    """The REF rate over the flight: never above 33 Hz, and at least 27 Hz over the time the
    process could run (``starved``: the wall time the machine kept it off the CPU, measured
    in the loop; None: the simulated clock, none)."""
    ref_t, pcmd_t = _in_flight(endpoint)
    span_s = ref_t[-1] - ref_t[0]
    assert span_s > 5.0
    rate_hz = (len(ref_t) - 1) / span_s
    def avail(period_s: float) -> tuple[float, float]:
        if starved is None:
            return span_s, 0.0
        lost = starved.starved_s(period_s, ref_t[0], ref_t[-1], offset_s)
        return starved.available_s(span_s, lost), lost

    avail_s, lost = avail(1 / 30)
    assert rate_hz <= 33.0, rate_hz                              # never faster than asked
    assert (len(ref_t) - 1) / avail_s >= 27.0, (rate_hz, span_s, lost)
    assert len(pcmd_t) == len(ref_t)            # REF and PCMD travel together
    # ... while the mocap (and the control loop with it) ran at 120 Hz
    assert result.flight.cfg.sim.mocap.rate_hz == 120.0
    avail_mocap_s, lost_mocap = avail(1 / 120)
    assert result.flight.source.stats.frames >= 110.0 * avail_mocap_s, (span_s, lost_mocap)
    return rate_hz


def test_at_stream_is_30_hz_with_120_hz_mocap_in_memory(tmp_path: Path) -> None:
    result, link, endpoint = run_virtual(
        lambda: fly_wire(Config(), _mission_file(tmp_path, 5.0), MemoryNetwork()))
    _check_flight(result, link, endpoint, 5.0)
    rate_hz = _check_rate(result, endpoint)
    assert rate_hz == pytest.approx(COMMAND_RATE_HZ, abs=0.1)   # the simulated clock is exact
    ref_t, _ = _in_flight(endpoint)
    gaps = np.diff(ref_t)
    assert gaps.max() == pytest.approx(PERIOD_S, abs=1e-6)      # never a late cycle


@pytest.mark.asyncio
async def test_at_stream_is_30_hz_with_120_hz_mocap_on_sockets(tmp_path: Path) -> None:
    starved = Starvation().start()           # the rates judged over the time it could run
    try:
        async with asyncio.timeout(30.0):
            result, link, endpoint = await fly_wire(Config(), _mission_file(tmp_path, 3.0),
                                                    SocketNetwork(), ephemeral=True)
    finally:
        starved.stop()
    _check_flight(result, link, endpoint, 3.0)
    offset_s = asyncio.get_running_loop().time() - result.flight.clock.now_s()
    _check_rate(result, endpoint, starved, offset_s)


def test_the_command_rate_is_a_parameter(tmp_path: Path) -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        drone = await FakeDrone(net, clock).open()
        link = ArdroneLink(net, clock, LOOPBACK, command_rate_hz=50.0,
                           send_control_limits=False)
        task = asyncio.create_task(link.run(Mailbox("commands")))
        await drone.nav_rx()
        drone.send(BOOT)
        await drone.at_rx()
        drone.send(BOOT | ACK)
        await drone.at_rx()
        drone.send(DEMO, demo())
        t0, _ = await drone.at_rx()
        t1, _ = await drone.at_rx()
        assert t1 - t0 == pytest.approx(0.02, abs=1e-9)
        await stop_cancelled(task)

    run_virtual(scenario)


# -- (h) the control limits, set and acknowledged before the take-off -----------------------------
def test_limits_from_the_velocity_loop_reach_the_simulator_before_the_take_off(
        tmp_path: Path) -> None:
    tilt = TiltParams(tilt_max_rad=0.25, vz_max_mps=0.9, yaw_rate_max_radps=2.0)
    cfg = dataclasses.replace(Config(), velocity_loop=tilt)
    result, link, endpoint = run_virtual(
        lambda: fly_wire(cfg, _mission_file(tmp_path, 2.0), MemoryNetwork()))
    _check_flight(result, link, endpoint, 2.0)
    expected = {"control:euler_angle_max": "0.25", "control:control_vz_max": "900",
                "control:control_yaw": "2"}
    assert control_limits(tilt) == list(expected.items())
    commands = [c for _, c in endpoint.received]
    takeoff = next(i for i, c in enumerate(commands) if isinstance(c, AtRef) and c.fly)
    configs = [(i, c) for i, c in enumerate(commands) if isinstance(c, AtConfig)]
    keys = [c.key for _, c in configs]
    assert keys == ["general:navdata_demo", "custom:session_id", "custom:profile_id",
                    "custom:application_id", *expected]
    for i, c in configs[1:]:
        before = commands[i - 1]                # each one right after its CONFIG_IDS
        assert before == AtConfigIds(c.seq - 1, "c6f52afb", "43106e2c", "eb987cec")
        assert i < takeoff
    assert {c.key: c.value for _, c in configs[4:]} == expected
    # no REF at all before the last setting was acknowledged (CTRL 5 after it)
    assert not any(isinstance(c, AtRef) for c in commands[:configs[-1][0]])
    # the simulated drone took them: its model flew with the configured limits
    assert endpoint.limits == expected and endpoint.stats.config_ignored == []
    assert endpoint.config_ids == ("c6f52afb", "43106e2c", "eb987cec")
    v = result.sim.vehicle
    assert (v.tilt_max_rad, v.vz_max_mps, v.yaw_rate_max_radps) == (0.25, 0.9, 2.0)
    assert link.stats.config_sent == 6


def test_an_unacknowledged_setting_fails_the_link_naming_it() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        drone = await FakeDrone(net, clock).open()
        link = ArdroneLink(net, clock, LOOPBACK, TiltParams())
        box: Mailbox[LinkCommand] = Mailbox("commands")
        box.put(LinkCommand(LinkAction.TAKEOFF))   # asked for at once: must wait for the limits
        task = asyncio.create_task(link.run(box))
        await drone.nav_rx()
        drone.send(BOOT)
        await drone.at_rx()
        drone.send(BOOT | ACK)
        await drone.at_rx()
        drone.send(DEMO, demo())
        await ack_settings(drone, 3, SETTINGS[:4])  # the ids and euler_angle_max: fine
        t_first = clock.now_s()

        async def navdata_without_ack() -> None:   # the drone is there, it just never acks
            while True:
                await asyncio.sleep(1 / DEMO_RATE_HZ)
                drone.send(DEMO, demo())

        feeder = asyncio.create_task(navdata_without_ack())
        with pytest.raises(LinkError, match="control:control_vz_max") as failed:
            await asyncio.wait_for(task, 5.0)
        t_failed = clock.now_s()
        feeder.cancel()
        assert "did not acknowledge" in str(failed.value) and "'700'" in str(failed.value)
        assert t_failed - t_first == pytest.approx(CONFIG_TRIES * STARTUP_RESEND_S, abs=1e-6)
        sent = drone.drain_at()
        assert len(sent) == CONFIG_TRIES
        assert sent[0] == setting(15, "control:control_vz_max", "700")
        assert all(b'"control:control_vz_max","700"' in d for d in sent)
        assert not any(b"AT*REF" in d for d in sent)   # never took off
        assert link.phase is LinkPhase.FAILED and not link.status.connected

    run_virtual(scenario)


def test_a_reconnect_sets_the_limits_again() -> None:
    async def scenario() -> None:
        net, clock = MemoryNetwork(), Clock()
        drone = await FakeDrone(net, clock).open()
        link = ArdroneLink(net, clock, LOOPBACK, TiltParams())
        task = asyncio.create_task(link.run(Mailbox("commands")))
        for _ in range(2):
            await drone.nav_rx()
            drone.send(DEMO, demo(), seq=1)      # demo already on: straight to the limits
            assert await ack_settings(drone, 1) == 19
            assert (await drone.at_rx())[1] == cycle(19, REF_LAND)
            await asyncio.sleep(NAVDATA_TIMEOUT_S)   # silence: lost, start over
            drone.drain_at()
        assert link.stats.timeouts == 2 and link.stats.config_sent == 12
        await stop_cancelled(task)

    run_virtual(scenario)


# -- (i) no navdata: the user is told, once --------------------------------------------------------
NO_NAVDATA = "AR.Drone link: no navdata from 127.0.0.1:{port} — is the drone's Wi-Fi joined?"


def test_no_navdata_within_2_s_warns_once_naming_host_and_port(caplog) -> None:
    async def scenario() -> ArdroneLink:
        net, clock = MemoryNetwork(), Clock()
        link = ArdroneLink(net, clock, LOOPBACK, TiltParams())   # nobody at the drone's ports
        task = asyncio.create_task(link.run(Mailbox("commands")))
        await asyncio.sleep(1.99)
        assert link.events == []
        await asyncio.sleep(10.0)
        await stop_cancelled(task)
        return link

    with caplog.at_level(logging.WARNING, logger="mocapnav.adapters.ardrone"):
        link = run_virtual(scenario)
    records = [r for r in caplog.records if r.name == "mocapnav.adapters.ardrone"]
    assert [r.getMessage() for r in records] == [NO_NAVDATA.format(port=NAVDATA_PORT)]
    assert records[0].levelno == logging.WARNING
    message = NO_NAVDATA.format(port=NAVDATA_PORT).removeprefix("AR.Drone link: ")
    assert link.events == [LinkEvent(pytest.approx(2.0, abs=1e-6), "warning", message)]
    assert link.stats.wakeups > 50                  # it kept asking all along


def test_navdata_in_time_gives_no_warning_and_a_silence_later_warns_again(caplog) -> None:
    async def scenario() -> ArdroneLink:
        net, clock = MemoryNetwork(), Clock()
        drone = await FakeDrone(net, clock).open(nav_port=15554)
        link = ArdroneLink(net, clock, LOOPBACK, TiltParams(), navdata_port=15554,
                           send_control_limits=False, no_navdata_warn_s=1.0)
        task = asyncio.create_task(link.run(Mailbox("commands")))
        await drone.nav_rx()
        await asyncio.sleep(0.9)
        drone.send(DEMO, demo())                 # just in time
        await asyncio.sleep(0.9)
        assert link.events == []
        await asyncio.sleep(0.2)                 # 1 s since that packet: told once more
        assert [e.t_s for e in link.events] == [pytest.approx(1.9, abs=1e-6)]
        await asyncio.sleep(5.0)
        await stop_cancelled(task)
        return link

    with caplog.at_level(logging.WARNING, logger="mocapnav.adapters.ardrone"):
        link = run_virtual(scenario)
    assert [r.getMessage() for r in caplog.records] == [NO_NAVDATA.format(port=15554)]
    assert len(link.events) == 1
