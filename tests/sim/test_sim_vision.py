"""``mocapnav sim --link mavlink --vision``: the simulated PX4 fuses its own true position, so a
ground station alone (no mocapnav fly feeding it) can arm it, as PX4 SITL arms on its GPS;
without --vision it refuses, as a mocap lab's PX4 does before the mocap bridge runs."""

from __future__ import annotations

import asyncio

import pytest
from mavlink_helpers import Gcs
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.aio.net import LOOPBACK, SocketNetwork
from mocapnav.config import Config
from mocapnav.mission import Mission
from mocapnav.runtime.standalone import serve_simulator

from helpers import free_udp_port


async def _arm_result(vision: bool) -> int:
    port = free_udp_port()
    net = SocketNetwork()
    ready = asyncio.Event()
    task = asyncio.get_running_loop().create_task(serve_simulator(
        Config(), Mission.hover(name="sim"), 0, "natnet", "mavlink", LOOPBACK, net,
        ports={"natnet": {"command": 0}, "mavlink": {"udp": port}},
        on_ready=lambda peers: ready.set(), vision=vision))
    try:
        async with asyncio.timeout(10.0):
            await ready.wait()
        async with Gcs(net, (LOOPBACK, port)) as gcs:
            gcs.send(gcs.mav.heartbeat_encode(mavcommon.MAV_TYPE_GCS,
                                              mavcommon.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            await gcs.wait_for("HEARTBEAT", timeout_s=3.0)
            await asyncio.sleep(0.5)
            return await gcs.command(mavcommon.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    finally:
        task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await task


@pytest.mark.asyncio
async def test_with_vision_a_ground_station_alone_can_arm() -> None:
    assert await _arm_result(vision=True) == mavcommon.MAV_RESULT_ACCEPTED


@pytest.mark.asyncio
async def test_without_vision_arming_waits_for_the_mocap() -> None:
    assert await _arm_result(vision=False) == mavcommon.MAV_RESULT_TEMPORARILY_REJECTED
