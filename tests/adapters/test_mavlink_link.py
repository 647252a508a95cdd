"""The MAVLink link against the simulator acting as a PX4 vehicle, byte for byte.

The vehicle model alone (servo, warm-up, failsafe), the simulator's endpoint poked by a bare
companion on the wire, and whole flights: MavlinkLink + MavlinkVehicleEndpoint + the mocap
from SimMocapSource, on MemoryNetwork under VirtualTimeLoop and once on real sockets. A stock
pymavlink parser is the independent reference for every byte the simulator sends.
"""

from __future__ import annotations

import asyncio
import math
import random
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.adapters.mavlink import (
    ACK_RETRIES,
    CONNECT_TIMEOUT_S,
    REJECT_RETRIES,
    SETPOINT_PERIOD_S,
    LinkState,
    MavlinkLink,
)
from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import LOOPBACK, Addr, MemoryNetwork, Network, SocketNetwork
from mocapnav.analysis.metrics import rms, truth_arrays
from mocapnav.codecs.mavlink import (
    PX4_CUSTOM_MODE_OFFBOARD,
    CommandAck,
    CommandLong,
    CompanionEndpoint,
    Heartbeat,
    MavCmd,
    MavResult,
    VehicleEndpoint,
    px4_custom_mode,
)
from mocapnav.config import Config, WindParams
from mocapnav.core.supervisor import ExitReason, Timeouts
from mocapnav.core.types import BodyPose, DroneMode, LinkAction, LinkCommand, VelocityCommand
from mocapnav.errors import LinkError
from mocapnav.mission import load_mission
from mocapnav.runtime.flight import Flight, mission_timeout_s
from mocapnav.runtime.assembly import FlightResult
from mocapnav.sim.direct import SimMocapSource
from mocapnav.sim.servers.mavlink import MavlinkVehicleEndpoint
from mocapnav.sim.model.px4 import (
    OFFBOARD_LOSS_S,
    CommandReply,
    Px4Params,
    Px4State,
    Px4Vehicle,
    Verdict,
)
from mocapnav.sim.model.commanding import denied
from mocapnav.sim.model.simulator import SimScenario, Simulator
from mocapnav.sim.peer import SimPeer
from mocapnav.sim.scenario import scenario_of

from helpers import free_udp_port, run_virtual

SET_POSITION_TARGET = "SET_POSITION_TARGET_LOCAL_NED"


# -- helpers ------------------------------------------------------------------------------------
class RecordingNetwork(MemoryNetwork):
    """A MemoryNetwork that logs every datagram sent: (clock s, source, destination, bytes)."""

    def __init__(self) -> None:
        super().__init__()
        self.clock: Clock | None = None
        self.log: list[tuple[float, Addr, Addr, bytes]] = []

    async def datagram(self, local: Addr = (LOOPBACK, 0), *, reuse_port: bool = False):
        ch = await super().datagram(local, reuse_port=reuse_port)
        send, src = ch.send, ch.local_addr

        def recording_send(data: bytes, addr: Addr) -> None:
            t = self.clock.now_s() if self.clock else asyncio.get_running_loop().time()
            self.log.append((t, src, addr, bytes(data)))
            send(data, addr)

        ch.send = recording_send  # type: ignore[method-assign]
        return ch


def stock_messages(data: bytes) -> list:
    """Every message of one datagram through a fresh, strict pymavlink parser (CRC checked)."""
    parser = mavcommon.MAVLink(None)
    msgs = parser.parse_buffer(data) or []
    assert parser.buf_len() == 0, "datagram ends inside a frame"
    assert all(m.get_type() not in ("BAD_DATA", "UNKNOWN") for m in msgs)
    return msgs


def px4_sim(params: Px4Params | None = None, start=(0.0, 0.0, 0.0), yaw: float = 0.0,
            wind: WindParams | None = None, seed: int = 0) -> Simulator:
    sim = Simulator(SimScenario(start, yaw, wind=wind or WindParams(sigma_mps=0.0)),
                    np.random.default_rng(seed))
    sim.vehicle = Px4Vehicle(params, start, yaw)   # until Simulator takes a vehicle object
    return sim


@dataclass
class Flown:
    result: FlightResult
    link: MavlinkLink
    endpoint: MavlinkVehicleEndpoint
    vehicle: Px4Vehicle
    clock: Clock


def mission_file(tmp_path: Path, hold_s: float, z_m: float = 1.0) -> Path:
    p = tmp_path / "hover.yaml"
    p.write_text(f"name: hover\nwaypoints:\n  - {{x_m: 0, y_m: 0, z_m: {z_m}, yaw_deg: 0, "
                 f"hold_s: {hold_s}}}\ntolerance: {{position_m: 0.2, yaw_deg: 8.6}}\n"
                 "on_finish: land\n")
    return p


async def fly_mavlink(mission_path: Path, net: Network, *, seed: int = 0,
                      takeoff_alt_m: float = 1.0, takeoff_timeout_s: float | None = None,
                      setup: Callable[[Px4Vehicle], None] | None = None,
                      connect: Callable[..., Awaitable[tuple[MavlinkLink, dict]]] | None = None,
                      ) -> Flown:
    """``runtime.assembly._fly_sim`` with the wire-level MAVLink link and the PX4 endpoint;
    ``connect(net, clock, endpoint_addr, takeoff_alt_m)`` may build the link another way (and
    the tasks that carry its bytes to the endpoint)."""
    cfg = Config()
    mission = load_mission(mission_path, cfg)
    clock = Clock()
    if isinstance(net, RecordingNetwork):
        net.clock = clock
    scenario = scenario_of(mission, cfg)
    sim = Simulator(scenario, np.random.default_rng(seed), cfg.sim.vehicle, cfg.sim.mocap,
                    cfg.drone.hull_radius_m)
    vehicle = Px4Vehicle(None, scenario.start_p_w_m, scenario.start_yaw_w_rad)
    sim.vehicle = vehicle   # until Simulator takes a vehicle object (see the report)
    if setup is not None:
        setup(vehicle)
    peer = SimPeer(sim, clock)
    endpoint = MavlinkVehicleEndpoint(peer, vehicle, net, port=0, destinations=())
    extra: dict = {}
    if connect is None:
        link = MavlinkLink(net, clock, await endpoint.bind(), takeoff_alt_m=takeoff_alt_m)
    else:
        link, extra = await connect(net, clock, await endpoint.bind(), takeoff_alt_m)
    nav = cfg.navigator
    timeouts = Timeouts(first_pose_s=nav.first_pose_timeout_s,
                        takeoff_s=takeoff_timeout_s or nav.takeoff_timeout_s,
                        mission_s=mission_timeout_s(cfg, mission),
                        landing_s=nav.landing_timeout_s,
                        max_coast_s=3.0, hold_s=0.0)
    flight = Flight(cfg, mission, SimMocapSource(peer), link, clock, timeouts,
                    {"sim": peer.run, "px4": endpoint.run, **extra})
    async with asyncio.timeout(120.0):   # a flight that hangs fails instead
        await flight.run()
    return Flown(FlightResult(flight, sim, mission), link, endpoint, vehicle, clock)


class Companion:
    """A bare companion on the wire (the codec's CompanionEndpoint) poking the endpoint."""

    def __init__(self, net: Network, remote: Addr) -> None:
        self.net, self.remote = net, remote
        self.mav = CompanionEndpoint()
        self.heartbeats: list[Heartbeat] = []
        self.acks: list[CommandAck] = []
        self.raw: list[bytes] = []
        self.truth = None      # a vehicle model: stream() then also sends its pose as vision

    async def __aenter__(self) -> Companion:  # noqa: PYI034
        self.chan = await self.net.datagram()
        self.task = asyncio.get_running_loop().create_task(self._rx())
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.task.cancel()
        self.chan.close()

    async def _rx(self) -> None:
        while True:
            data, _ = await self.chan.recv()
            self.raw.append(data)
            for ev in self.mav.feed(data):
                if isinstance(ev, Heartbeat):
                    self.heartbeats.append(ev)
                elif isinstance(ev, CommandAck):
                    self.acks.append(ev)

    def send(self, data: bytes) -> None:
        self.chan.send(data, self.remote)

    async def command(self, command: int, params: tuple = ()) -> MavResult:
        n = len(self.acks)
        self.send(self.mav.encode_command_long(command, params))
        async with asyncio.timeout(1.0):
            while len(self.acks) == n:
                await asyncio.sleep(0.001)
        ack = self.acks[n]
        assert ack.command == command
        return ack.result

    async def stream(self, seconds: float, rate_hz: float, v_b=(0.0, 0.0, 0.0)) -> None:
        for _ in range(round(seconds * rate_hz)):
            self.send(self.mav.encode_velocity_body(v_b))
            if self.truth is not None:            # a mocap bridge: the vehicle's true position
                v = self.truth
                self.pose((v.x_w_m, v.y_w_m, v.z_w_m))
            await asyncio.sleep(1.0 / rate_hz)

    def pose(self, p=(0.0, 0.0, 0.0)) -> None:
        self.send(self.mav.encode_vision_position_estimate(0.0, p, (0.0, 0.0, 0.0, 1.0)))


async def serve(sim: Simulator, net: Network):
    """Start the simulator and its endpoint; returns (endpoint, tasks). The vehicle is ready
    at once (``settle_s`` 0): the settling after boot is tested in tests/sim."""
    peer = SimPeer(sim, Clock())
    ep = MavlinkVehicleEndpoint(peer, sim.vehicle, net, port=0, destinations=(), settle_s=0.0)
    await ep.bind()
    loop = asyncio.get_running_loop()
    return ep, [loop.create_task(peer.run()), loop.create_task(ep.run())]


# -- the vehicle model --------------------------------------------------------------------------
def _airborne_offboard(params: Px4Params | None = None) -> Px4Vehicle:
    """A vehicle in OFFBOARD hovering at 1 m, setpoints streaming at 20 Hz."""
    v = Px4Vehicle(params)
    v.receive_mocap(0.0)
    assert v.arm(0.0).accepted
    t = 0.0
    while not v.request_offboard(t).accepted:
        t += 0.05
        v.receive_velocity(t, v_w_mps=(0.0, 0.0, 0.0))
        v.step_to(t)
        assert t < 1.2
    while v.z_w_m < 1.0:
        t += 0.05
        v.receive_velocity(t, v_w_mps=(0.0, 0.0, 0.5))
        v.step_to(t)
    for _ in range(40):
        t += 0.05
        v.receive_velocity(t, v_w_mps=(0.0, 0.0, 0.0))
        v.step_to(t)
    assert v.mode is DroneMode.FLYING
    return v


def _step(v: Px4Vehicle, seconds: float, **setpoint) -> list[tuple[float, float]]:
    """Stream one setpoint at 20 Hz for ``seconds``; (t, vx) every 10 ms."""
    out = []
    t_end = v.t_s + seconds
    while v.t_s < t_end - 1e-9:
        v.receive_velocity(v.t_s, **setpoint)
        for _ in range(5):
            v.step_to(v.t_s + 0.01)
            out.append((v.t_s, v.vx_w_mps))
    return out


def test_velocity_servo_is_first_order_with_an_acceleration_limit() -> None:
    v = _airborne_offboard()
    t0 = v.t_s
    trace = _step(v, 2.0, v_w_mps=(0.5, 0.0, 0.0))
    at_tau = min(trace, key=lambda s: abs(s[0] - t0 - 0.3))[1]
    assert at_tau == pytest.approx(0.5 * (1 - math.exp(-1)), abs=0.015)   # tau 0.3 s
    assert trace[-1][1] == pytest.approx(0.5, abs=0.01)
    # a 2 m/s step starts at the acceleration limit, not at 2 / 0.3 m/s^2
    v2 = _airborne_offboard()
    trace2 = _step(v2, 0.2, v_w_mps=(2.0, 0.0, 0.0))
    accel = (trace2[4][1] - trace2[0][1]) / (trace2[4][0] - trace2[0][0])
    assert accel == pytest.approx(v2.p.accel_max_xy_mps2, rel=0.02)
    assert v2.pitch_fwd_rad == pytest.approx(math.atan(3.0 / 9.81), rel=0.02)   # tilts forward
    # body frame: facing north (+y), forward is +y
    v3 = _airborne_offboard()
    v3.yaw_w_rad = math.pi / 2
    _step(v3, 2.0, v_b_mps=(0.5, 0.0, 0.0))
    assert (v3.vx_w_mps, v3.vy_w_mps) == pytest.approx((0.0, 0.5), abs=0.01)


def test_wind_is_rejected_by_the_velocity_loop() -> None:
    v = _airborne_offboard()
    v.wind_xy_w = (1.0, 0.0)
    trace = _step(v, 15.0, v_w_mps=(0.0, 0.0, 0.0))
    peak = max(s[1] for s in trace)
    # 1 m/s of wind is 0.35 m/s^2 of drag; the servo alone would leave drag / (1 / tau_v)
    assert 0.03 < peak < 0.105         # blown off at first, less than by the servo alone...
    assert abs(trace[-1][1]) < 0.005   # ...then the wind estimate holds it


def test_offboard_needs_a_warm_stream_is_chosen_disarmed_and_fails_safe() -> None:
    v = Px4Vehicle()
    v.receive_mocap(0.0)
    t = 0.0
    for _ in range(30):                          # streaming, disarmed
        t += 0.05
        v.receive_velocity(t, v_w_mps=(0.0, 0.0, 0.0))
    v.step_to(t)
    # docs.px4.io Offboard Mode: setpoints must stream "before arming in offboard mode or
    # switching to offboard mode": disarmed, OFFBOARD is the mode it will arm in
    assert v.request_offboard(t).accepted        # 1.5 s of stream: warm
    assert v.nav.main_mode == 6 and not v.armed
    assert v.arm(t).verdict is Verdict.TEMPORARILY_REJECTED   # the last pose is 1.5 s old
    v.receive_mocap(t)
    assert v.arm(t).accepted
    assert v.state is Px4State.OFFBOARD and v.nav.main_mode == 6
    v.step_to(t + OFFBOARD_LOSS_S * 0.9)         # on the ground, silent: still offboard
    assert v.state is Px4State.OFFBOARD
    v.step_to(t + OFFBOARD_LOSS_S * 1.1)
    assert v.state is Px4State.ARMED and v.failsafes == 1
    # a slow stream (1 Hz) is no stream
    t = v.t_s
    for _ in range(4):
        t += 1.0
        v.receive_velocity(t, v_w_mps=(0.0, 0.0, 0.0))
        v.step_to(t)
        assert not v.request_offboard(t).accepted
    # in the air the failsafe holds position (or lands, when configured so)
    for lands in (False, True):
        w = _airborne_offboard(Px4Params(offboard_loss_lands=lands))
        x0 = (w.x_w_m, w.y_w_m, w.z_w_m)
        w.step_to(w.t_s + 3.0)
        assert w.failsafes == 1
        if lands:
            assert w.mode in (DroneMode.LANDING, DroneMode.LANDED) and w.z_w_m < x0[2] - 0.5
        else:
            assert w.mode is DroneMode.HOVERING
            assert math.dist((w.x_w_m, w.y_w_m, w.z_w_m), x0) < 0.05


def test_arming_rules_and_auto_disarm() -> None:
    v = Px4Vehicle()
    assert v.arm(0.0).verdict is Verdict.TEMPORARILY_REJECTED      # no mocap yet
    v.receive_mocap(0.0)
    v.arming_refusal = "accelerometer not calibrated"
    r = v.arm(0.1)
    assert r.verdict is Verdict.DENIED and "accelerometer" in r.reason
    v.arming_refusal = None
    assert v.arm(0.2).accepted and v.mode is DroneMode.LANDED
    v.step_to(0.2 + v.p.disarm_preflight_s + 0.1)
    assert v.state is Px4State.DISARMED                             # never took off
    w = _airborne_offboard()
    assert w.disarm(w.t_s).verdict is Verdict.DENIED                # not in the air
    assert w.disarm(w.t_s, force=True).accepted
    assert w.mode is DroneMode.EMERGENCY
    w.step_to(w.t_s + 1.0)
    assert w.z_w_m == 0.0 and w.mode is DroneMode.EMERGENCY and w.crashed


# -- the simulator's endpoint on the wire -------------------------------------------------------
def test_endpoint_refuses_offboard_before_the_warm_up_and_accepts_after() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = px4_sim()
        ep, tasks = await serve(sim, net)
        async with Companion(net, ep.addr) as gcs:
            gcs.send(gcs.mav.encode_heartbeat())
            await asyncio.sleep(0.1)
            assert gcs.heartbeats and gcs.heartbeats[-1].autopilot_id == mavcommon.MAV_AUTOPILOT_PX4
            offboard = (1.0, 6.0, 0.0)
            gcs.truth = sim.vehicle
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, (1.0,)) \
                is MavResult.TEMPORARILY_REJECTED                     # no mocap yet
            gcs.pose()
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, (1.0,)) is MavResult.ACCEPTED
            assert await gcs.command(MavCmd.DO_SET_MODE, offboard) \
                is MavResult.TEMPORARILY_REJECTED                     # no setpoints at all
            await gcs.stream(0.5, 10.0)
            assert await gcs.command(MavCmd.DO_SET_MODE, offboard) \
                is MavResult.TEMPORARILY_REJECTED                     # 0.5 s is not warm
            await gcs.stream(0.7, 10.0)
            assert await gcs.command(MavCmd.DO_SET_MODE, offboard) is MavResult.ACCEPTED
            gcs.pose()
            await gcs.stream(2.0, 20.0, v_b=(0.0, 0.0, 0.5))          # climb in OFFBOARD
            assert 0.5 < sim.vehicle.z_w_m < 1.3 and sim.vehicle.mode is DroneMode.FLYING
            await gcs.stream(1.1, 20.0)                                # a heartbeat in OFFBOARD
            assert gcs.heartbeats[-1].custom_mode == PX4_CUSTOM_MODE_OFFBOARD
            assert gcs.heartbeats[-1].armed
            for _ in range(15):                                        # the stream stopped
                gcs.pose((sim.vehicle.x_w_m, sim.vehicle.y_w_m, sim.vehicle.z_w_m))
                await asyncio.sleep(0.1)                               # (the mocap goes on)
            assert sim.vehicle.failsafes == 1 and sim.vehicle.mode is DroneMode.HOVERING
            assert gcs.heartbeats[-1].custom_mode == px4_custom_mode(4, 3)   # AUTO.LOITER
            assert [r[2] for r in ep.stats.refusals] == ["TEMPORARILY_REJECTED"] * 3
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_endpoint_answers_requests_and_survives_junk() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = px4_sim()
        ep, tasks = await serve(sim, net)
        async with Companion(net, ep.addr) as gcs:
            gcs.send(gcs.mav.encode_heartbeat())
            await asyncio.sleep(0.05)
            n_raw = len(gcs.raw)
            assert await gcs.command(MavCmd.REQUEST_MESSAGE,
                                     (float(mavcommon.MAVLINK_MSG_ID_AUTOPILOT_VERSION),)) \
                is MavResult.ACCEPTED
            assert await gcs.command(MavCmd.REQUEST_AUTOPILOT_CAPABILITIES, (1.0,)) \
                is MavResult.ACCEPTED
            assert await gcs.command(MavCmd.REQUEST_MESSAGE, (9999.0,)) is MavResult.UNSUPPORTED
            assert await gcs.command(31000) is MavResult.UNSUPPORTED
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, (math.nan,)) is MavResult.DENIED
            await asyncio.sleep(0.05)
            versions = [m for d in gcs.raw[n_raw:] for m in stock_messages(d)
                        if m.get_type() == "AUTOPILOT_VERSION"]
            assert len(versions) == 2
            assert versions[0].capabilities & mavcommon.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            assert versions[0].flight_sw_version >> 24 == 1
            # junk: random, truncated and bit-flipped frames, then still a working vehicle
            rng = random.Random(7)
            good = gcs.mav.encode_command_long(MavCmd.NAV_LAND, (0.0,))
            for i in range(3000):
                kind = i % 3
                if kind == 0:
                    junk = rng.randbytes(rng.randrange(1, 300))
                elif kind == 1:
                    junk = good[:rng.randrange(1, len(good))]
                else:
                    b = bytearray(good)
                    b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
                    junk = bytes(b)
                gcs.send(junk)
                if i % 50 == 0:
                    await asyncio.sleep(0.001)
            await asyncio.sleep(0.05)
            assert ep.stats.malformed >= 2000
            assert not any(t.done() for t in tasks)
            gcs.pose()
            gcs.send(good[:7])          # a torn frame must not swallow the next datagram
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, (1.0,)) is MavResult.ACCEPTED
            other = CompanionEndpoint(target_system=42)
            n_acks = len(gcs.acks)
            gcs.send(other.encode_arm(False))                          # not for this vehicle
            await asyncio.sleep(0.05)
            assert len(gcs.acks) == n_acks and ep.stats.not_for_us == 1 and sim.vehicle.armed
        for t in tasks:
            t.cancel()

    run_virtual(main())


# -- whole flights ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def hover_flight(tmp_path_factory) -> tuple[Flown, RecordingNetwork]:
    net = RecordingNetwork()
    path = mission_file(tmp_path_factory.mktemp("hover"), hold_s=5.0)
    return run_virtual(fly_mavlink(path, net)), net


def test_hover_mission_completes_over_mavlink(hover_flight) -> None:
    f, _ = hover_flight
    s = f.result.summary()
    assert s["completed"] and s["reason"] == "completed" and s["final_state"] == "landed", s
    assert f.link.errors == [] and f.endpoint.stats.malformed == 0
    assert f.endpoint.stats.refusals == []
    # the external position at the steady 30 Hz, not at the mocap's 120 Hz
    assert f.endpoint.stats.mocap_poses == f.link.stats.poses
    assert 0.9 * s["mocap_frames"] / 4 < f.link.stats.poses <= s["mocap_frames"] / 4 + 5
    tr = truth_arrays(f.result.sim)
    t0 = f.result.flight.supervisor.t_mission_s + 1.0
    sel = (tr["t_s"] >= t0) & (tr["t_s"] <= t0 + 4.0)
    err = np.linalg.norm(tr["p_w_m"][sel] - np.array([0.0, 0.0, 1.0]), axis=1)
    assert sel.sum() > 400 and rms(err) < 0.05, rms(err)
    # landed and disarmed by the vehicle itself (PX4's auto-disarm after touchdown)
    assert f.vehicle.state is Px4State.DISARMED and f.vehicle.z_w_m == 0.0


def _sent_by(net: RecordingNetwork, src: Addr) -> list[tuple[float, object]]:
    return [(t, m) for t, s, _, d in net.log if s == src for m in stock_messages(d)]


def test_setpoint_stream_never_lapses_and_leads_offboard(hover_flight) -> None:
    f, net = hover_flight
    ep_addr = f.endpoint.addr
    link_src = next(s for _, s, d, _ in net.log if d == ep_addr)
    msgs = _sent_by(net, link_src)
    sp_t = [t for t, m in msgs if m.get_type() == SET_POSITION_TARGET]
    gaps = np.diff(sp_t)
    assert len(sp_t) > 150 and gaps.max() <= 2 * SETPOINT_PERIOD_S + 1e-9, gaps.max()
    assert sp_t[-1] > f.result.flight.supervisor.t_end_s - 0.1    # until the landing
    for _, m in msgs:
        if m.get_type() == SET_POSITION_TARGET:
            assert m.coordinate_frame == 8 and m.type_mask == 0x05C7
    offboard_t = [t for t, m in msgs if m.get_type() == "COMMAND_LONG"
                  and m.command == MavCmd.DO_SET_MODE and m.param2 == 6.0]
    assert len(offboard_t) == 1 and offboard_t[0] - sp_t[0] >= 1.0
    kinds = [m.get_type() for _, m in msgs]
    assert kinds.count("VISION_POSITION_ESTIMATE") == f.link.stats.poses and "HEARTBEAT" in kinds
    assert "ATT_POS_MOCAP" not in kinds


def test_stock_parser_decodes_all_the_vehicle_sends(hover_flight) -> None:
    f, net = hover_flight
    msgs = _sent_by(net, f.endpoint.addr)
    assert len(msgs) > 500
    kinds = {m.get_type() for _, m in msgs}
    assert {"HEARTBEAT", "LOCAL_POSITION_NED", "ATTITUDE", "SYS_STATUS", "EXTENDED_SYS_STATE",
            "GLOBAL_POSITION_INT", "COMMAND_ACK"} <= kinds
    # all but the events protocol (CURRENT_EVENT_SEQUENCE every 3 s, EVENT), which MAVLink
    # has in common.xml and this pymavlink's common dialect lacks (UNKNOWN_411 to it)
    unknown = {m.get_type() for _, m in msgs if isinstance(m, mavcommon.MAVLink_unknown)}
    assert unknown <= {"UNKNOWN_410", "UNKNOWN_411", "UNKNOWN_413"} and "UNKNOWN_411" in unknown
    msgs = [(t, m) for t, m in msgs if not isinstance(m, mavcommon.MAVLink_unknown)]
    assert all(m.get_srcSystem() == 1 and m.get_srcComponent() == 1 for _, m in msgs)
    ev = f.link.events
    t_air = next(e.t_s for e in ev if e.detail == "airborne")
    t_land = next(e.t_s for e in ev if e.detail == "land")
    flying = [m for t, m in msgs if t_air < t < t_land and m.get_type() == "HEARTBEAT"]
    assert len(flying) >= 4
    for hb in flying:
        assert hb.autopilot == mavcommon.MAV_AUTOPILOT_PX4
        assert hb.type == mavcommon.MAV_TYPE_QUADROTOR
        assert hb.base_mode & mavcommon.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb.base_mode & mavcommon.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.custom_mode == 6 << 16
    hold = [m for t, m in msgs if t_air + 2.0 < t < t_land and
            m.get_type() == "LOCAL_POSITION_NED"]
    assert np.mean([m.z for m in hold]) == pytest.approx(-1.0, abs=0.05)      # NED: up is -z
    glob = [m for t, m in msgs if t_air + 2.0 < t < t_land and
            m.get_type() == "GLOBAL_POSITION_INT"]
    assert np.mean([m.relative_alt for m in glob]) == pytest.approx(1000, abs=50)  # mm
    acks = [m for _, m in msgs if m.get_type() == "COMMAND_ACK"
            and m.command != MavCmd.SET_MESSAGE_INTERVAL]      # the telemetry asked for
    # the origin asked for (the vehicle has one), OFFBOARD disarmed, ARM, land: no disarm,
    # the vehicle disarms itself after touchdown
    assert [a.command for a in acks] == [512, 176, 400, 21] and all(a.result == 0 for a in acks)


def test_refused_arm_is_a_clear_error_and_the_flight_ends(tmp_path: Path) -> None:
    def refuse(v: Px4Vehicle) -> None:
        v.arming_refusal = "preflight fail: accelerometer not calibrated"

    f = run_virtual(fly_mavlink(mission_file(tmp_path, 5.0), RecordingNetwork(),
                                takeoff_timeout_s=5.0, setup=refuse))
    s = f.result.summary()
    assert not s["completed"] and s["reason"] == ExitReason.TAKEOFF_FAILED.value
    assert s["final_state"] == "landed"
    assert len(f.link.errors) == 1
    # FAILED from the refusal until the supervisor gave up on the takeoff (and, being on the
    # ground, went straight to IDLE)
    states = [(e.t_s, e.detail) for e in f.link.events if e.kind in ("state", "request")]
    i = states.index(next(s for s in states if s[1] == "failed"))
    assert states[i + 1][1] in ("land", "idle")
    t_request = next(t for t, detail in states if detail == "takeoff")
    assert states[i + 1][0] - t_request == pytest.approx(5.0, abs=0.1)
    assert f.link.state is LinkState.IDLE              # on the ground there was nothing to do
    err = f.link.last_error
    assert isinstance(err, LinkError) and "arm" in str(err) and "DENIED" in str(err)
    assert [e.kind for e in f.link.events].count("error") == 1
    assert f.endpoint.stats.refusals[0][1:3] == (400, "DENIED")
    assert f.vehicle.state is Px4State.DISARMED
    # the take-off was never confirmed: the landing ends on a "landed" heard after it began
    # (core/supervisor.py, a fresh EXTENDED_SYS_STATE), not on the one from before the request
    assert f.result.flight.supervisor.t_end_s < 7.5
    assert not f.link.session.streaming                # back to heartbeats only


async def _mute_vehicle(chan, commands: list[CommandLong]) -> None:
    """Heartbeats like a PX4 every 0.5 s to whoever sent last; never acknowledges anything."""
    vehicle = VehicleEndpoint()
    peer: Addr | None = None
    last_hb = -math.inf
    loop = asyncio.get_running_loop()
    while True:
        try:
            async with asyncio.timeout(0.5):
                data, peer = await chan.recv()
            commands.extend(e for e in vehicle.feed(data) if isinstance(e, CommandLong))
        except TimeoutError:
            pass
        if peer is not None and loop.time() - last_hb >= 0.5:
            last_hb = loop.time()
            chan.send(vehicle.encode_heartbeat(0, False), peer)


def test_silent_vehicle_and_missing_acks_time_out() -> None:
    async def main() -> tuple[MavlinkLink, MavlinkLink, list[CommandLong]]:
        net = MemoryNetwork()
        clock = Clock()
        loop = asyncio.get_running_loop()
        # nobody there: no heartbeat
        link = MavlinkLink(net, clock, (LOOPBACK, 14999))
        box: Mailbox[LinkCommand] = Mailbox("c")
        task = loop.create_task(link.run(box))
        box.put(LinkCommand(LinkAction.TAKEOFF))
        await asyncio.sleep(CONNECT_TIMEOUT_S + 1.0)
        assert link.status.mode is DroneMode.UNKNOWN and not link.status.connected
        task.cancel()
        # a vehicle that sends heartbeats but never acknowledges
        chan = await net.datagram()
        commands: list[CommandLong] = []
        mute = loop.create_task(_mute_vehicle(chan, commands))
        link2 = MavlinkLink(net, clock, chan.local_addr)
        box2: Mailbox[LinkCommand] = Mailbox("c")
        task2 = loop.create_task(link2.run(box2))
        await asyncio.sleep(1.0)
        assert link2.status.connected and link2.status.mode is DroneMode.LANDED
        box2.put(LinkCommand(LinkAction.TAKEOFF))
        await asyncio.sleep(5.0)
        task2.cancel()
        mute.cancel()
        return link, link2, commands

    link, link2, commands = run_virtual(main())
    assert link.state is LinkState.FAILED and "no HEARTBEAT" in str(link.last_error)
    assert link2.state is LinkState.FAILED
    # PX4's origin is asked for first (REQUEST_MESSAGE, resent unanswered), then set; the
    # vehicle never confirms it: the take-off fails before any ARM
    assert "no GPS_GLOBAL_ORIGIN" in str(link2.last_error)
    asks = [c for c in commands if c.command == MavCmd.REQUEST_MESSAGE and c.params[0] == 49.0]
    assert [c.confirmation for c in asks[:ACK_RETRIES + 1]] == list(range(ACK_RETRIES + 1))
    assert not [c for c in commands if c.command == MavCmd.COMPONENT_ARM_DISARM]


def test_idle_disarms_after_landing_and_emergency_forces_disarm() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = px4_sim()
        ep, tasks = await serve(sim, net)
        clock = Clock()
        link = MavlinkLink(net, clock, ep.addr, takeoff_alt_m=0.8)
        box: Mailbox[LinkCommand] = Mailbox("c")
        tasks.append(asyncio.get_running_loop().create_task(link.run(box)))

        async def fly_for(seconds: float, cmd: LinkCommand) -> None:
            for _ in range(round(seconds / 0.01)):
                v = sim.vehicle
                link.on_pose(BodyPose("drone", (v.x_w_m, v.y_w_m, v.z_w_m), (0.0, 0.0, 0.0, 1.0),
                                      v.yaw_w_rad),
                             clock.now_s())
                box.put(cmd)
                await asyncio.sleep(0.01)

        await fly_for(5.0, LinkCommand(LinkAction.TAKEOFF))
        assert link.state is LinkState.AIRBORNE and link.status.mode is DroneMode.FLYING
        assert sim.vehicle.z_w_m == pytest.approx(0.8, abs=0.08)
        await fly_for(2.0, LinkCommand(LinkAction.FLY, VelocityCommand((0.3, 0.0, 0.0), 0.0)))
        assert sim.vehicle.vx_w_mps == pytest.approx(0.3, abs=0.03)         # yaw 0: forward is east
        await fly_for(3.0, LinkCommand(LinkAction.LAND))
        # down, but armed: not landed until the vehicle says disarmed
        assert sim.vehicle.z_w_m == 0.0 and sim.vehicle.armed
        assert link.status.mode is DroneMode.LANDING
        await fly_for(1.5, LinkCommand(LinkAction.IDLE))   # the disarm, then its heartbeat
        assert not sim.vehicle.armed and link.state is LinkState.IDLE
        assert not link.session.streaming
        assert any(e.detail == "disarm: accepted" for e in link.events)   # not auto-disarm
        n_sp = ep.stats.setpoints
        await fly_for(1.0, LinkCommand(LinkAction.IDLE))
        assert ep.stats.setpoints == n_sp                               # heartbeats only
        await fly_for(5.0, LinkCommand(LinkAction.TAKEOFF))
        assert link.state is LinkState.AIRBORNE
        await fly_for(0.3, LinkCommand(LinkAction.EMERGENCY))
        assert sim.vehicle.state in (Px4State.FALLING, Px4State.DISARMED)
        assert link.status.mode is DroneMode.EMERGENCY and link.errors == []
        await fly_for(1.0, LinkCommand(LinkAction.EMERGENCY))
        assert sim.vehicle.z_w_m == 0.0 and sim.vehicle.mode is DroneMode.EMERGENCY
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_foreign_and_junk_datagrams_are_counted_not_used() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = px4_sim()
        ep, tasks = await serve(sim, net)
        link = MavlinkLink(net, Clock(), ep.addr)
        box: Mailbox[LinkCommand] = Mailbox("c")
        tasks.append(asyncio.get_running_loop().create_task(link.run(box)))
        await asyncio.sleep(0.2)
        assert link.status.connected and link.status.mode is DroneMode.LANDED
        intruder = await net.datagram()
        impostor = VehicleEndpoint()    # a PX4 heartbeat, but from the wrong address
        for _ in range(10):
            intruder.send(impostor.encode_heartbeat(PX4_CUSTOM_MODE_OFFBOARD, True),
                          link.local_addr)
        assert ep._chan is not None
        ep._chan.send(b"\xfd\x09\x00\x00junk that is no frame at all", link.local_addr)
        await asyncio.sleep(0.5)
        assert link.stats.foreign == 10 and link.stats.malformed == 1
        assert link.status.mode is DroneMode.LANDED and link.status.connected
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_rejections_are_retried_and_a_refused_land_descends_on_setpoints() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = px4_sim()
        ep, tasks = await serve(sim, net)
        clock = Clock()
        link = MavlinkLink(net, clock, ep.addr, takeoff_alt_m=0.8)
        box: Mailbox[LinkCommand] = Mailbox("c")
        tasks.append(asyncio.get_running_loop().create_task(link.run(box)))
        v = sim.vehicle
        box.put(LinkCommand(LinkAction.TAKEOFF))
        await asyncio.sleep(2.0)        # OFFBOARD chosen; no mocap yet: ARM temporarily rejected
        assert link.state is LinkState.ARMING and not v.armed
        for _ in range(600):
            link.on_pose(BodyPose("drone", (v.x_w_m, v.y_w_m, v.z_w_m), (0.0, 0.0, 0.0, 1.0),
                                      v.yaw_w_rad),
                         clock.now_s())
            await asyncio.sleep(0.01)
        # it waited for the vehicle's pre-arm bit (SYS_STATUS) rather than arming blindly
        assert link.stats.rejections <= REJECT_RETRIES and link.errors == []
        assert link.state is LinkState.AIRBORNE and v.z_w_m == pytest.approx(0.8, abs=0.08)
        v.land = lambda t_s: CommandReply(Verdict.DENIED, "test: no landing here")
        box.put(LinkCommand(LinkAction.LAND))
        for _ in range(800):            # the mocap goes on while it lands
            link.on_pose(BodyPose("drone", (v.x_w_m, v.y_w_m, v.z_w_m), (0.0, 0.0, 0.0, 1.0),
                                  v.yaw_w_rad), clock.now_s())
            await asyncio.sleep(0.01)
        warnings = [e.detail for e in link.events if e.kind == "warning"]
        assert link.errors == [] and len(warnings) == 1
        assert "refused NAV_LAND with DENIED" in warnings[0] and "velocity" in warnings[0]
        # down on setpoints, then disarmed by the vehicle (its land detector) before LANDED
        assert v.z_w_m == 0.0 and link.status.mode is DroneMode.LANDED
        assert v.state is Px4State.DISARMED
        for t in tasks:
            t.cancel()

    run_virtual(main())


async def _fake_arducopter(chan, log: list[tuple[float, object]]) -> None:
    """Just enough ArduCopter, written straight on pymavlink: GUIDED, arm, NAV_TAKEOFF climbs
    at 1 m/s, NAV_LAND descends; telemetry every 0.1 s to whoever sent last."""
    mav = mavcommon.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mavcommon.MAVLink(None)
    loop = asyncio.get_running_loop()
    peer = None
    mode, armed, z, target = 0, False, 0.0, None
    next_tx = loop.time()
    while True:
        try:
            async with asyncio.timeout(max(0.0, next_tx - loop.time())):
                data, peer = await chan.recv()
            for m in parser.parse_buffer(data) or []:
                log.append((loop.time(), m))
                if m.get_type() == "SET_GPS_GLOBAL_ORIGIN":      # the EKF origin, echoed
                    chan.send(mav.gps_global_origin_encode(m.latitude, m.longitude, m.altitude,
                                                           0).pack(mav), peer)
                if m.get_type() != "COMMAND_LONG":
                    continue
                ok = True
                if m.command == MavCmd.DO_SET_MODE:
                    mode = int(m.param2)
                elif m.command == MavCmd.COMPONENT_ARM_DISARM:
                    armed = m.param1 == 1.0
                elif m.command == MavCmd.NAV_TAKEOFF:
                    ok = armed and mode == 4
                    target = m.param7 if ok else None
                elif m.command == MavCmd.NAV_LAND:
                    mode, target = 9, None
                ack = mav.command_ack_encode(m.command, 0 if ok else 2, 0, 0, 255, 191)
                chan.send(ack.pack(mav), peer)
        except TimeoutError:
            pass
        if loop.time() < next_tx or peer is None:
            continue
        next_tx += 0.1
        if target is not None and z < target:
            z = min(target, z + 0.1)
        if mode == 9:
            z = max(0.0, z - 0.05)
        landed = 1 if z <= 0.0 else (3 if target is not None and z < target else 2)
        base = mavcommon.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
            mavcommon.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        for msg in (mav.heartbeat_encode(mavcommon.MAV_TYPE_QUADROTOR,
                                         mavcommon.MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode, 4),
                    mav.local_position_ned_encode(0, 0.0, 0.0, -z, 0.0, 0.0, 0.0),
                    mav.extended_sys_state_encode(0, landed)):
            chan.send(msg.pack(mav), peer)


def test_ardupilot_flavour_guided_arm_takeoff_land() -> None:
    async def main() -> tuple[MavlinkLink, list, dict, float]:
        net = MemoryNetwork()
        loop = asyncio.get_running_loop()
        chan = await net.datagram()
        log: list[tuple[float, object]] = []
        fake = loop.create_task(_fake_arducopter(chan, log))
        link = MavlinkLink(net, Clock(), chan.local_addr, flavour="ardupilot", takeoff_alt_m=1.0)
        box: Mailbox[LinkCommand] = Mailbox("c")
        task = loop.create_task(link.run(box))
        seen: dict[str, DroneMode] = {}
        box.put(LinkCommand(LinkAction.TAKEOFF))
        await asyncio.sleep(0.5)
        seen["climbing"] = link.status.mode
        await asyncio.sleep(2.5)
        seen["airborne"] = link.status.mode
        t_fly = loop.time()
        box.put(LinkCommand(LinkAction.FLY, VelocityCommand((0.2, 0.0, 0.0), 0.1)))
        await asyncio.sleep(1.0)
        box.put(LinkCommand(LinkAction.LAND))
        await asyncio.sleep(0.5)
        seen["landing"] = link.status.mode
        await asyncio.sleep(3.0)
        seen["down, armed"] = link.status.mode    # this fake never disarms by itself...
        await asyncio.sleep(3.5)
        seen["landed"] = link.status.mode         # ... so the session disarmed it
        task.cancel()
        fake.cancel()
        return link, log, seen, t_fly

    link, log, seen, t_fly = run_virtual(main())
    assert link.errors == [], link.errors
    cmds = [(t, m) for t, m in log if m.get_type() == "COMMAND_LONG"
            and m.command != MavCmd.SET_MESSAGE_INTERVAL]      # the telemetry asked for
    assert [(m.command, m.param1, m.param2) for _, m in cmds] == [
        (176, 1.0, 4.0), (400, 1.0, 0.0), (22, 0.0, 0.0), (21, 0.0, 0.0), (400, 0.0, 0.0)]
    assert cmds[2][1].param7 == 1.0
    sps = [(t, m) for t, m in log if m.get_type() == SET_POSITION_TARGET]
    first_mode = next(t for t, m in cmds if m.command == MavCmd.DO_SET_MODE)
    assert sps[0][0] <= first_mode                          # stream, then GUIDED
    t_takeoff = cmds[2][0]
    after = [t for t, _ in sps if t > t_takeoff]
    assert after[0] - t_takeoff > 0.8                      # paused while ArduCopter climbs
    assert all(m.vx == 0.0 and m.vz == 0.0 for t, m in sps if t < t_fly)
    flying = [m for t, m in sps if t_fly < t < cmds[3][0]]
    assert flying and all(m.vx == pytest.approx(0.2) and m.yaw_rate == pytest.approx(-0.1)
                          for m in flying)                 # FRD / NED yaw rate on the wire
    assert seen == {"climbing": DroneMode.TAKING_OFF, "airborne": DroneMode.FLYING,
                    "landing": DroneMode.LANDING, "down, armed": DroneMode.LANDING,
                    "landed": DroneMode.LANDED}
    asked = {round(m.param1) for _, m in log if m.get_type() == "COMMAND_LONG"
             and m.command == MavCmd.SET_MESSAGE_INTERVAL}
    assert asked == {1, 32, 245, 193}   # SYS_STATUS, LOCAL_POSITION_NED, EXTENDED_SYS_STATE, EKF


@pytest.mark.asyncio
async def test_hover_over_real_sockets_on_the_wall_clock(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    f = await fly_mavlink(mission_file(tmp_path, hold_s=1.0, z_m=0.6), SocketNetwork(),
                          takeoff_alt_m=0.6)
    s = f.result.summary()
    assert s["completed"] and s["final_state"] == "landed", s
    assert f.link.errors == [] and f.endpoint.stats.malformed == 0
    assert f.endpoint.stats.setpoints > 50 and f.endpoint.stats.mocap_poses > 100   # 30 Hz
    assert time.perf_counter() - t0 < 15.0


# -- other transports: serial (a pty pair), TCP, udpin ------------------------------------------
def _frames(parser: mavcommon.MAVLink, data: bytes) -> list[bytes]:
    """Whole MAVLink frames in a chunk of a byte stream (pymavlink's own stream parser)."""
    return [bytes(m.get_msgbuf()) for m in parser.parse_buffer(data) or []]


async def _udp_to_stream(chan, endpoint: Addr, write: Callable[[bytes], None]) -> None:
    while True:
        data, sender = await chan.recv()
        if sender == endpoint:
            write(data)


def _hover_ok(f: Flown) -> None:
    s = f.result.summary()
    assert s["completed"] and s["final_state"] == "landed", s
    assert f.link.errors == [] and f.endpoint.stats.malformed == 0
    assert f.endpoint.stats.mocap_poses > 100 and f.endpoint.stats.setpoints > 50


@pytest.mark.asyncio
async def test_hover_over_a_serial_port(tmp_path: Path) -> None:
    """The link opens a pty's slave end as the flight controller's serial port; the test
    carries the master end's byte stream, frame by frame, to the simulated PX4's UDP port."""
    import os

    master, slave = os.openpty()
    device = os.ttyname(slave)
    loop = asyncio.get_running_loop()
    os.set_blocking(master, False)
    bridge: dict = {}

    async def connect(net, clock, ep_addr, alt):
        chan = await net.datagram()
        parser = mavcommon.MAVLink(None)

        def on_master() -> None:
            try:
                data = os.read(master, 4096)
            except BlockingIOError:
                return
            for frame in _frames(parser, data):
                chan.send(frame, ep_addr)

        def write(data: bytes) -> None:
            os.write(master, data)

        async def carry() -> None:
            loop.add_reader(master, on_master)
            try:
                await _udp_to_stream(chan, ep_addr, write)
            finally:
                loop.remove_reader(master)

        bridge["chan"] = chan
        link = MavlinkLink(net, clock, None, transport="serial", device=device, baud=57600,
                           takeoff_alt_m=alt)
        return link, {"serial-bridge": carry}

    try:
        f = await fly_mavlink(mission_file(tmp_path, hold_s=1.0, z_m=0.6), SocketNetwork(),
                              takeoff_alt_m=0.6, connect=connect)
    finally:
        os.close(master)
        os.close(slave)
        bridge["chan"].close()
    _hover_ok(f)
    assert f.link.stats.malformed == 0 and f.link.session.stats.received > 100


@pytest.mark.asyncio
async def test_hover_over_tcp(tmp_path: Path) -> None:
    """The link connects to a TCP server (as to ArduPilot SITL's 5760 or a router)."""
    servers: list = []

    async def connect(net, clock, ep_addr, alt):
        chan = await net.datagram()

        async def on_client(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
            parser = mavcommon.MAVLink(None)
            back = asyncio.get_running_loop().create_task(
                _udp_to_stream(chan, ep_addr, writer.write))
            try:
                while data := await reader.read(4096):
                    for frame in _frames(parser, data):
                        chan.send(frame, ep_addr)
            finally:
                back.cancel()
                writer.close()

        server = await asyncio.start_server(on_client, LOOPBACK, 0)
        servers.append((server, chan))
        port = server.sockets[0].getsockname()[1]
        link = MavlinkLink(net, clock, (LOOPBACK, port), transport="tcp", takeoff_alt_m=alt)
        return link, {}

    try:
        f = await fly_mavlink(mission_file(tmp_path, hold_s=1.0, z_m=0.6), SocketNetwork(),
                              takeoff_alt_m=0.6, connect=connect)
    finally:
        for server, chan in servers:
            server.close()
            chan.close()
    _hover_ok(f)


@pytest.mark.asyncio
async def test_hover_over_udpin(tmp_path: Path) -> None:
    """The link binds a port and flies whoever sends to it first (as PX4 SITL streams to
    14540); a later stranger on the same port is foreign."""
    port = free_udp_port()   # not one bind(0) may hand the relay below
    chans: list = []

    async def connect(net, clock, ep_addr, alt):
        relay = await net.datagram()          # the vehicle's side: sends to our bound port
        chans.append(relay)
        link = MavlinkLink(net, clock, None, transport="udpin", local=(LOOPBACK, port),
                           takeoff_alt_m=alt)

        async def carry() -> None:
            relay.send(CompanionEndpoint().encode_heartbeat(), ep_addr)  # wake the endpoint
            stranger = await net.datagram()
            chans.append(stranger)
            while True:
                data, sender = await relay.recv()
                if sender == ep_addr:
                    relay.send(data, (LOOPBACK, port))
                    if link.remote is not None and stranger is not None:
                        stranger.send(VehicleEndpoint(7, 1).encode_heartbeat(0, False),
                                      (LOOPBACK, port))
                        stranger = None
                else:
                    relay.send(data, ep_addr)

        return link, {"udpin-relay": carry}

    try:
        f = await fly_mavlink(mission_file(tmp_path, hold_s=1.0, z_m=0.6), SocketNetwork(),
                              takeoff_alt_m=0.6, connect=connect)
    finally:
        for c in chans:
            c.close()
    _hover_ok(f)
    assert f.link.remote == chans[0].local_addr and f.link.stats.foreign >= 1


@pytest.mark.parametrize("url,expect", [
    ("mavlink://serial:/dev/ttyACM0:57600", ("serial", "/dev/ttyACM0", 57600)),
    ("mavlink://serial:/dev/ttyUSB1", ("serial", "/dev/ttyUSB1", 921600)),
    ("mavlink://tcp:127.0.0.1", ("tcp", ("127.0.0.1", 5760), None)),
    ("mavlink://udpin:127.0.0.1:14541", ("udpin", ("127.0.0.1", 14541), None)),
    ("mavlink://udpout:127.0.0.1", ("udpout", ("127.0.0.1", 14580), None)),
])
@pytest.mark.asyncio
async def test_urls_build_the_transport(url: str, expect) -> None:
    from mocapnav.runtime.protocols import parse
    from mocapnav.runtime.assembly import build_link

    link = build_link(parse(url, "link").resolved(), MemoryNetwork(), Clock(), Config())
    transport, where, baud = expect
    assert link.transport == transport
    if transport == "serial":
        assert (link.device, link.baud) == (where, baud)
    elif transport == "udpin":
        assert link.local == where and link.remote is None
    else:
        assert link.remote == where
    assert link.session.position_message.value == "vision_position_estimate"


@pytest.mark.asyncio
async def test_the_url_flavour_wins_over_the_config() -> None:
    from mocapnav.runtime.protocols import configured, parse
    from mocapnav.runtime.assembly import build_link

    choice = parse("mavlink://udpout:127.0.0.1?flavour=ardupilot", "link").resolved()
    link = build_link(choice, MemoryNetwork(), Clock(), Config())
    assert link.flavour.value == "ardupilot"
    assert configured(choice, Config()).link.mavlink.flavour == "ardupilot"
    plain = build_link(parse("mavlink://127.0.0.1", "link").resolved(), MemoryNetwork(),
                       Clock(), Config())
    assert plain.flavour.value == "px4"


@pytest.mark.asyncio
async def test_a_missing_serial_device_is_a_link_error() -> None:
    link = MavlinkLink(SocketNetwork(), Clock(), None, transport="serial",
                       device="/dev/mocapnav-no-such-tty", baud=57600)
    with pytest.raises(LinkError, match="cannot open serial /dev/mocapnav-no-such-tty"):
        await link.run(Mailbox("commands"))


def test_a_vehicle_that_stays_armed_after_landing_is_no_completed_flight(tmp_path: Path) -> None:
    """Landing as the autopilot sees it: a PX4 that touches down but never disarms (its
    auto-disarm off, every disarm refused) leaves a flight that is not completed, whose
    final state says the vehicle is still armed, and whose exit code is not 0."""
    def stuck_armed(v: Px4Vehicle) -> None:
        v.set_params(disarm_after_landing_s=1e6, disarm_preflight_s=1e6)   # never by itself
        def refuse(t_s: float, body: object, force: bool = False) -> object:
            return denied("a test: the vehicle never disarms")
        v.commander.disarm = refuse  # type: ignore[method-assign,assignment]

    f = run_virtual(fly_mavlink(mission_file(tmp_path, 3.0), RecordingNetwork(),
                                setup=stuck_armed))
    s = f.result.summary()
    assert f.vehicle.armed and f.vehicle.z_w_m == 0.0            # down, and still armed
    assert not s["completed"], s
    assert s["final_state"] != "landed", s
    assert f.result.exit_code != 0
