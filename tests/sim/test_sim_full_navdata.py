"""Full navdata from the simulated AR.Drone (sim/servers/ardrone.py), captured off the wire.

Packets are read here with ``struct`` at the offsets navdata_common.h gives (not with the
codec), hand-checked against the simulated drone's state, and decoded a second time by an
independent decoder (pyardrone, whose ctypes structures transcribe navdata_common.h) to agree
with mocapnav's. Demo mode stays the default and stays as it was; the link asks for full
navdata when ``link.ardrone.navdata`` is ``full`` and flies with it.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from mocapnav.adapters.ardrone import ArdroneLink
from mocapnav.aio.clock import Clock
from mocapnav.aio.net import LOOPBACK, MemoryNetwork
from mocapnav.codecs.ardrone import (
    DECODED_TAGS,
    NavdataTag,
    decode_navdata,
    options_mask,
)
from mocapnav.codecs.ardrone.navdata_options import STANDARD_GRAVITY_MPS2
from mocapnav.config import Config, WindParams
from mocapnav.core.supervisor import Timeouts
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import FlightResult
from mocapnav.runtime.flight import Flight, mission_timeout_s
from mocapnav.sim.direct import SimMocapSource
from mocapnav.sim.model.simulator import SimScenario, Simulator
from mocapnav.sim.peer import SimPeer
from mocapnav.sim.scenario import scenario_of
from mocapnav.sim.servers.ardrone import (
    DEMO_RATE_HZ,
    FULL_RATE_HZ,
    ArdroneEndpoint,
    NavdataStream,
)

from helpers import run_virtual, stop_cancelled

AT = (LOOPBACK, 5556)
NAV = (LOOPBACK, 5554)
ZEROS = '"00000000","00000000","00000000"'
FULL_LEN = 16 + 148 + 8 + 46 + 12 + 56 + 92 + 8      # header, demo .. vision, checksum: 386
# where each option starts in a packet with every modelled option (navdata_common.h sizes)
OFF = {"demo": 16, "time": 164, "phys": 172, "euler": 218, "altitude": 230, "vision": 286,
       "cks": 378}


async def _drone() -> tuple[ArdroneEndpoint, asyncio.Task, object, Clock]:
    net, clock = MemoryNetwork(), Clock()
    sim = Simulator(SimScenario(wind=WindParams(sigma_mps=0.0)), np.random.default_rng(3))
    endpoint = ArdroneEndpoint(SimPeer(sim, clock), net)
    task = asyncio.create_task(endpoint.run())
    me = await net.datagram((LOOPBACK, 0))
    await asyncio.sleep(0)
    return endpoint, task, me, clock


async def _collect(me, clock: Clock, config: str, seconds: float) -> list[tuple[float, bytes]]:
    """Send ``config`` (AT text), then the wake-up, then take every packet for ``seconds``."""
    me.send(config.encode(), AT)
    await asyncio.sleep(0.01)                # the drone reads its configuration
    me.send(b"\x01\x00\x00\x00", NAV)
    out, end = [], clock.now_s() + seconds
    while True:
        data, _ = await asyncio.wait_for(me.recv(), 1.0)
        if clock.now_s() >= end:
            return out
        out.append((clock.now_s(), data))


def _tags(data: bytes) -> list[int]:
    tags, offset = [], 16
    while offset < len(data):
        tag, size = struct.unpack_from("<HH", data, offset)
        tags.append(tag)
        offset += size
    return tags


def _full(config: str = 'AT*CONFIG=1,"general:navdata_demo","FALSE"\r', seconds: float = 1.0
          ) -> tuple[ArdroneEndpoint, list[tuple[float, bytes]]]:
    async def scenario() -> tuple[ArdroneEndpoint, list[tuple[float, bytes]]]:
        endpoint, task, me, clock = await _drone()
        packets = await _collect(me, clock, config, seconds)
        await stop_cancelled(task)
        return endpoint, packets
    return run_virtual(scenario)


def test_navdata_demo_false_streams_every_modelled_option_at_200_hz() -> None:
    endpoint, packets = _full()
    assert endpoint.stream is NavdataStream.FULL and FULL_RATE_HZ == 200.0
    assert abs(len(packets) - 200) <= 1                     # over one virtual second
    for _, data in packets:
        assert len(data) == FULL_LEN
        assert _tags(data) == [0, 1, 3, 5, 10, 13, 0xFFFF]
        state = struct.unpack_from("<I", data, 4)[0]
        assert not state & (1 << 10) and not state & (1 << 11)   # neither demo nor bootstrap


def test_a_full_packet_of_a_landed_drone_checked_by_hand() -> None:
    endpoint, packets = _full()
    t_rx, data = packets[-1]
    g_mg = 9.81 / STANDARD_GRAVITY_MPS2 * 1000.0            # the model's g in milli-g
    # header: magic, and the vision flag set as the real capture has it
    assert struct.unpack_from("<II", data, 0)[0] == 0x55667788
    assert struct.unpack_from("<I", data, 12)[0] == 1
    # demo: landed (2 << 16), battery 100 %, altitude 0
    ctrl, battery = struct.unpack_from("<II", data, OFF["demo"] + 4)
    assert (ctrl, battery) == (2 << 16, 100)
    # time: seconds << 21 | microseconds, the simulator's clock when it was sent
    tag, size, word = struct.unpack_from("<HHI", data, OFF["time"])
    assert (tag, size) == (1, 8)
    assert (word >> 21) + (word & 0x1FFFFF) * 1e-6 == pytest.approx(t_rx, abs=1e-5)
    # physical measures: at rest the accelerometers read -1 g on body z (down), plus the bias
    # (<= 0.2 m/s^2 = 20 mg) and noise (0.05 m/s^2 = 5 mg); the gyros bias and noise only
    tag, size = struct.unpack_from("<HH", data, OFF["phys"])
    assert (tag, size) == (3, 46)
    accs = struct.unpack_from("<3f", data, OFF["phys"] + 10)
    gyros = struct.unpack_from("<3f", data, OFF["phys"] + 22)
    assert abs(accs[0]) < 45 and abs(accs[1]) < 45 and abs(accs[2] + g_mg) < 45
    assert all(abs(w) < math.degrees(0.02) for w in gyros)
    # Euler angles: the accelerometers' own tilt, in millidegrees
    tag, size, theta_a, phi_a = struct.unpack_from("<HHff", data, OFF["euler"])
    assert (tag, size) == (5, 12)
    assert theta_a == pytest.approx(math.degrees(math.atan2(accs[0], -accs[2])) * 1000, abs=1)
    assert phi_a == pytest.approx(math.degrees(math.atan2(-accs[1], -accs[2])) * 1000, abs=1)
    # altitude: landed, the ultrasound reads its minimum range, 250 mm
    tag, size, vision_mm, _vz, _ref, raw_mm = struct.unpack_from("<HHifii", data,
                                                                 OFF["altitude"])
    assert (tag, size, vision_mm, raw_mm) == (10, 56, 250, 250)
    # vision: tracking, the capture altitude, the optical flow's (biased) velocity in mm/s
    tag, size, vision_state = struct.unpack_from("<HHI", data, OFF["vision"])
    assert (tag, size, vision_state) == (13, 92, 2)
    assert struct.unpack_from("<i", data, OFF["vision"] + 4 + 40)[0] == 250
    flow = struct.unpack_from("<3f", data, OFF["vision"] + 4 + 48)
    assert all(abs(v) < 80.0 for v in flow)                 # bias 30 + noise 50 mm/s at most
    # and the checksum
    tag, size, cks = struct.unpack_from("<HHI", data, OFF["cks"])
    assert (tag, size, cks) == (0xFFFF, 8, sum(data[:OFF["cks"]]))


def test_pyardrone_decodes_the_simulators_full_packets_as_mocapnav_does() -> None:
    navdata = pytest.importorskip("pyardrone.navdata")
    _, packets = _full(seconds=0.1)
    for _, data in packets:
        theirs = navdata.NavData(data)       # checks sizes and the checksum (its attribute
        #                                      for tag 5 is spelled eular_angles)
        ours = decode_navdata(data)
        assert theirs.metadata.sequence_number == ours.sequence
        assert theirs.metadata.state == ours.drone_state
        assert float(theirs.demo.theta) * math.pi / 180000 == pytest.approx(ours.demo.theta_rad)
        assert theirs.demo.altitude / 1000.0 == ours.demo.altitude_m
        t = theirs.time.time
        assert (t >> 21) + (t & 0x1FFFFF) * 1e-6 == pytest.approx(ours.time.drone_time_s)
        mg = STANDARD_GRAVITY_MPS2 / 1000.0
        assert [float(a) * mg for a in theirs.phys_measures.phys_accs] == pytest.approx(
            ours.phys.specific_force_b_frd_mps2, rel=1e-12)
        assert [math.radians(float(w)) for w in theirs.phys_measures.phys_gyros] == pytest.approx(
            ours.phys.rates_b_frd_radps, rel=1e-12)
        assert float(theirs.eular_angles.theta_a) * math.pi / 180000 == pytest.approx(
            ours.euler.theta_rad, rel=1e-12)
        assert float(theirs.eular_angles.phi_a) * math.pi / 180000 == pytest.approx(
            ours.euler.phi_rad, rel=1e-12)
        assert theirs.altitude.altitude_raw / 1000.0 == ours.altitude.altitude_raw_m
        assert theirs.altitude.altitude_vision / 1000.0 == ours.altitude.altitude_vision_m
        assert [float(v) / 1000.0 for v in theirs.vision.body_v] == pytest.approx(
            ours.vision.v_b_frd_mps, rel=1e-12)
        assert theirs.vision.altitude_capture / 1000.0 == ours.vision.altitude_capture_m


def test_navdata_options_chooses_the_options_with_the_current_ids() -> None:
    mask = options_mask([NavdataTag.DEMO, NavdataTag.PHYS_MEASURES])
    config = (f'AT*CONFIG_IDS=1,{ZEROS}\rAT*CONFIG=2,"general:navdata_options","{mask}"\r'
              'AT*CONFIG=3,"general:navdata_demo","FALSE"\r')
    endpoint, packets = _full(config, 0.05)
    assert endpoint.navdata_options == mask
    assert {len(d) for _, d in packets} == {16 + 148 + 46 + 8}
    assert _tags(packets[0][1]) == [0, 3, 0xFFFF]
    # without CONFIG_IDS the per-application key is read but not applied: every option
    config = (f'AT*CONFIG=1,"general:navdata_options","{mask}"\r'
              'AT*CONFIG=2,"general:navdata_demo","FALSE"\r')
    endpoint, packets = _full(config, 0.05)
    assert endpoint.navdata_options is None
    assert endpoint.stats.config_ignored == ["general:navdata_options"]
    assert {len(d) for _, d in packets} == {FULL_LEN}


def test_demo_mode_is_as_it_was_and_may_carry_chosen_options() -> None:
    endpoint, packets = _full('AT*CONFIG=1,"general:navdata_demo","TRUE"\r', 1.0)
    assert endpoint.stream is NavdataStream.DEMO
    assert abs(len(packets) - DEMO_RATE_HZ) <= 1            # 15 Hz over one second
    assert {len(d) for _, d in packets} == {16 + 148 + 8}
    assert struct.unpack_from("<I", packets[0][1], 4)[0] & (1 << 10)
    mask = options_mask([NavdataTag.ALTITUDE])
    config = (f'AT*CONFIG_IDS=1,{ZEROS}\rAT*CONFIG=2,"general:navdata_options","{mask}"\r'
              'AT*CONFIG=3,"general:navdata_demo","TRUE"\r')
    endpoint, packets = _full(config, 1.0)
    assert abs(len(packets) - DEMO_RATE_HZ) <= 1            # 15 Hz over one second
    assert _tags(packets[0][1]) == [0, 10, 0xFFFF]


# -- the link asks for it, and flies with it ----------------------------------------------------

def _mission_file(tmp_path: Path) -> Path:
    p = tmp_path / "hover.yaml"
    p.write_text("name: hover_short\nwaypoints:\n"
                 "  - {x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0, hold_s: 2.0}\n"
                 "tolerance: {position_m: 0.2, yaw_deg: 8.6}\non_finish: land\n")
    return p


async def _fly_full(cfg: Config, mission_path: Path) -> tuple[FlightResult, ArdroneLink,
                                                              ArdroneEndpoint]:
    mission = load_mission(mission_path, cfg)
    clock, net = Clock(), MemoryNetwork()
    sim = Simulator(scenario_of(mission, cfg), np.random.default_rng(0), cfg.sim.vehicle,
                    cfg.sim.mocap, cfg.drone.hull_radius_m)
    peer = SimPeer(sim, clock)
    endpoint = ArdroneEndpoint(peer, net, LOOPBACK, record=True)
    await endpoint.bind()
    assert cfg.link.ardrone.navdata == "full"
    link = ArdroneLink(net, clock, LOOPBACK, cfg.velocity_loop,
                       navdata_options=options_mask(DECODED_TAGS))
    nav = cfg.navigator
    timeouts = Timeouts(first_pose_s=nav.first_pose_timeout_s, takeoff_s=nav.takeoff_timeout_s,
                        mission_s=mission_timeout_s(cfg, mission),
                        landing_s=nav.landing_timeout_s, max_coast_s=3.0, hold_s=0.0)
    flight = Flight(cfg, mission, SimMocapSource(peer), link, clock, timeouts,
                    {"sim": peer.run, "drone": endpoint.run})
    await flight.run()
    return FlightResult(flight, sim, mission), link, endpoint


def test_a_hover_flown_on_full_navdata(tmp_path: Path) -> None:
    cfg = Config()
    cfg = dataclasses.replace(cfg, link=dataclasses.replace(
        cfg.link, ardrone=dataclasses.replace(cfg.link.ardrone, navdata="full")))
    result, link, endpoint = run_virtual(lambda: _fly_full(cfg, _mission_file(tmp_path)))
    s = result.summary()
    assert s["completed"] and s["final_state"] == "landed", s
    assert endpoint.stream is NavdataStream.FULL
    assert endpoint.navdata_options == options_mask(DECODED_TAGS) == 9259
    assert endpoint.stats.config["general:navdata_demo"] == "FALSE"
    assert link.stats.malformed == 0
    assert link.stats.received >= 0.9 * FULL_RATE_HZ * s["duration_s"]
    packet = link.stats.last_navdata
    assert packet is not None and packet.phys is not None and packet.vision is not None
    sample = link.sample                          # the newest, as the estimator will get it
    assert sample is not None and sample.t_s == link.status.t_s
    assert sample.rates_b_flu_radps is not None and sample.specific_force_b_flu_mps2 is not None
    assert sample.specific_force_b_flu_mps2[2] > 9.0    # landed at the end: +g up in FLU
    assert sample.altitude_m == 0.25 and sample.t_vehicle_s is not None


@pytest.mark.asyncio
async def test_the_config_key_reaches_the_session_through_the_url() -> None:
    from mocapnav.runtime.assembly import build_link
    from mocapnav.runtime.protocols import parse

    cfg = Config()
    full = dataclasses.replace(cfg, link=dataclasses.replace(
        cfg.link, ardrone=dataclasses.replace(cfg.link.ardrone, navdata="full")))
    choice = parse("ardrone://127.0.0.1", "link").resolved()
    link = build_link(choice, MemoryNetwork(), Clock(), full)
    assert isinstance(link, ArdroneLink) and link.session.navdata_options == 9259
    assert ("general:navdata_options", "9259") in link.settings
    plain = build_link(choice, MemoryNetwork(), Clock(), cfg)
    assert plain.session.navdata_options is None                # type: ignore[attr-defined]
