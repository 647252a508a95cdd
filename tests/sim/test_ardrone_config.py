"""The simulated AR.Drone's configuration: the multi-configuration rule of
``sim.servers.ardrone`` (a per-user key needs a CONFIG_IDS naming the drone's current ids; the
ids are switched with custom:*; common keys need nothing), the command-ACK bit for every CONFIG,
and the limits applied to the vehicle model. AT bytes are written out literally."""

from __future__ import annotations

import asyncio
import struct

import numpy as np
import pytest

from mocapnav.aio.clock import Clock
from mocapnav.aio.net import LOOPBACK, MemoryNetwork
from mocapnav.config import VehicleParams, WindParams
from mocapnav.core.tilt import TiltCommand
from mocapnav.core.types import DroneMode
from mocapnav.sim.servers.ardrone import ArdroneEndpoint
from mocapnav.sim.model.ardrone import ArdroneVehicle
from mocapnav.sim.model.simulator import SimScenario, Simulator
from mocapnav.sim.peer import SimPeer

from helpers import run_virtual, stop_cancelled

AT = (LOOPBACK, 5556)
NAV = (LOOPBACK, 5554)
ZEROS = '"00000000","00000000","00000000"'
OURS = '"c6f52afb","43106e2c","eb987cec"'
EULER = "control:euler_angle_max"


async def _drone() -> tuple[ArdroneEndpoint, asyncio.Task, object]:
    net, clock = MemoryNetwork(), Clock()
    sim = Simulator(SimScenario(wind=WindParams(sigma_mps=0.0)), np.random.default_rng(1))
    endpoint = ArdroneEndpoint(SimPeer(sim, clock), net, record=True)
    task = asyncio.create_task(endpoint.run())
    me = await net.datagram((LOOPBACK, 0))
    await asyncio.sleep(0)
    return endpoint, task, me


async def _say(me, text: str) -> None:
    me.send(text.encode(), AT)
    await asyncio.sleep(0.001)


async def _state(me) -> int:
    me.send(b"\x01\x00\x00\x00", NAV)
    while True:
        data, _ = await asyncio.wait_for(me.recv(), 1.0)
        state = struct.unpack_from("<I", data, 4)[0]
        return state


def test_a_per_user_key_without_config_ids_is_read_but_not_applied() -> None:
    async def scenario() -> None:
        endpoint, task, me = await _drone()
        v = endpoint.peer.sim.vehicle
        await _say(me, f'AT*CONFIG=1,"{EULER}","0.3"\r')
        assert endpoint.stats.config_ignored == [EULER] and v.tilt_max_rad == 0.209
        assert endpoint.ack_pending                     # the ACK bit: read, not taken
        assert await _state(me) & (1 << 6)
        await _say(me, "AT*CTRL=2,5,0\r")
        assert not endpoint.ack_pending
        # the drone's current ids (its default configuration): applied
        await _say(me, f'AT*CONFIG_IDS=3,{ZEROS}\rAT*CONFIG=4,"{EULER}","0.3"\r')
        assert v.tilt_max_rad == 0.3 and endpoint.limits == {EULER: "0.3"}
        # other ids than the current ones: ignored
        await _say(me, f'AT*CONFIG_IDS=5,{OURS}\rAT*CONFIG=6,"{EULER}","0.1"\r')
        assert v.tilt_max_rad == 0.3 and endpoint.stats.config_ignored == [EULER, EULER]
        # a common key needs no ids
        await _say(me, 'AT*CONFIG=7,"control:altitude_max","2500"\r')
        assert v.altitude_max_m == 2.5
        await stop_cancelled(task)

    run_virtual(scenario)


def test_the_session_switch_then_the_limits_apply() -> None:
    async def scenario() -> None:
        endpoint, task, me = await _drone()
        v = endpoint.peer.sim.vehicle
        await _say(me, 'AT*CONFIG=1,"custom:session_id","c6f52afb"\r')   # no CONFIG_IDS
        assert endpoint.config_ids == ("00000000",) * 3
        seq = 2
        for key, value in (("session_id", "c6f52afb"), ("profile_id", "43106e2c")):
            await _say(me, f'AT*CONFIG_IDS={seq},{OURS}\rAT*CONFIG={seq + 1},"custom:{key}",'
                           f'"{value}"\r')
            seq += 2
        assert endpoint.config_ids == ("c6f52afb", "43106e2c", "00000000")
        await _say(me, f'AT*CONFIG_IDS={seq},{OURS}\rAT*CONFIG={seq + 1},"{EULER}","0.25"\r')
        assert v.tilt_max_rad == 0.209                  # the application id is not ours yet
        seq += 2
        await _say(me, f'AT*CONFIG_IDS={seq},{OURS}\r')
        await _say(me, f'AT*REF={seq + 1},290717696\r')  # other commands keep the ids pending
        await _say(me, f'AT*CONFIG={seq + 2},"custom:application_id","eb987cec"\r')
        seq += 3
        assert endpoint.config_ids == ("c6f52afb", "43106e2c", "eb987cec")
        for key, value in (("euler_angle_max", "0.25"), ("control_vz_max", "900"),
                           ("control_yaw", "2")):
            await _say(me, f'AT*CONFIG_IDS={seq},{OURS}\rAT*CONFIG={seq + 1},"control:{key}",'
                           f'"{value}"\r')
            seq += 2
        assert (v.tilt_max_rad, v.vz_max_mps, v.yaw_rate_max_radps) == (0.25, 0.9, 2.0)
        assert endpoint.limits == {EULER: "0.25", "control:control_vz_max": "900",
                                   "control:control_yaw": "2"}
        assert endpoint.stats.config_ignored == ["custom:session_id", EULER]
        # a CONFIG uses up its ids: the next one without CONFIG_IDS is ignored again
        await _say(me, f'AT*CONFIG={seq},"{EULER}","0.1"\r')
        assert v.tilt_max_rad == 0.25
        await _say(me, f'AT*CONFIG_IDS={seq + 1},{OURS}\rAT*CONFIG={seq + 2},"{EULER}","abc"\r')
        assert v.tilt_max_rad == 0.25                   # not a number: not taken
        await stop_cancelled(task)

    run_virtual(scenario)


def test_the_model_flies_with_the_configured_limits() -> None:
    v = ArdroneVehicle(VehicleParams(), np.random.default_rng(0), (0.0, 0.0, 0.5))
    v.configure(tilt_max_rad=0.1, vz_max_mps=0.5, yaw_rate_max_radps=1.0)
    v.mode = DroneMode.FLYING
    full = TiltCommand(pitch_cmd_norm=-1.0, gaz_cmd_norm=1.0, yaw_cmd_norm=-1.0)
    for k in range(30):                                        # resent as a link does
        v.receive_pcmd(k * 0.1, full)
        v.step_to((k + 1) * 0.1)
    assert v.pitch_fwd_rad == pytest.approx(0.1, rel=1e-3)     # full pitch = euler_angle_max
    assert v.vz_w_mps == pytest.approx(0.5, rel=0.02)          # full gaz = control_vz_max
    assert v.yaw_rate_radps == pytest.approx(1.0, rel=1e-3)    # full yaw (CCW) = control_yaw
    z = v.z_w_m
    v.configure(altitude_max_m=z)
    for k in range(30, 60):
        v.receive_pcmd(k * 0.1, full)
        v.step_to((k + 1) * 0.1)
    assert v.z_w_m < z + 0.5 * 0.71                            # stops climbing at the ceiling
    assert v.vz_w_mps < 0.01
