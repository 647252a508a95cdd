"""MAVSDK-Python (4.x, libcmavsdk in-process, offline) as a ground station against the
simulated PX4 over real loopback sockets on the wall clock; a tiny mocap bridge in the test
feeds the simulator's truth as VISION_POSITION_ESTIMATE, as a lab would."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from mavlink_helpers import Gcs, feed_vision, make_sim, serve

from mocapnav.aio.net import LOOPBACK, SocketNetwork

from helpers import free_udp_port

mavsdk = pytest.importorskip("mavsdk.asyncio")

# after the importorskip above, which skips the module without MAVSDK: hence E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync  # noqa: E402
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: E402
from mavsdk.plugins.offboard import VelocityNedYaw  # noqa: E402


async def _until(pred, timeout_s: float, poll_s: float = 0.1):
    async with asyncio.timeout(timeout_s):
        while not (r := await pred()):
            await asyncio.sleep(poll_s)
        return r


def test_mavsdk_flies_the_simulated_px4() -> None:
    port = free_udp_port()

    async def main() -> dict:
        net = SocketNetwork()
        sim = make_sim()
        v = sim.vehicle
        ep, tasks = await serve(sim, net, destinations=[(LOOPBACK, port)])
        out: dict = {}
        config = mavsdk.Configuration.create_with_component_type(
            mavsdk.ComponentType.GROUND_STATION)
        async with Gcs(net, ep.addr, system_id=200) as bridge_gcs:
            bridge = asyncio.get_running_loop().create_task(feed_vision(bridge_gcs, v))
            async with mavsdk.Mavsdk(config) as sdk, asyncio.timeout(60.0):
                await sdk.add_any_connection(f"udpin://{LOOPBACK}:{port}")
                drone = await sdk.first_autopilot(timeout_s=10.0)
                assert drone is not None
                tel, act = TelemetryAsync(drone), ActionAsync(drone)
                par, off = ParamAsync(drone), OffboardAsync(drone)
                out["position"] = await _until(lambda: _known(tel.position), 10.0)
                out["home"] = await _until(lambda: _known(tel.home), 10.0)
                out["battery"] = await tel.battery()
                await par.set_param_float("MIS_TAKEOFF_ALT", 1.2)
                out["takeoff_alt"] = await par.get_param_float("MIS_TAKEOFF_ALT")
                out["health"] = await _until(
                    lambda: _armable(tel), 10.0)
                await act.arm()
                await act.takeoff()
                await asyncio.sleep(4.0)
                out["z_after_takeoff"] = v.z_w_m
                await off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 90.0))
                await asyncio.sleep(1.3)          # the simulated PX4 wants 1 s of stream
                await off.start()
                p0 = (await tel.position_velocity_ned()).position
                await off.set_velocity_ned(VelocityNedYaw(0.5, 0.0, 0.0, 90.0))
                await asyncio.sleep(2.2)
                await off.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 90.0))
                await asyncio.sleep(1.0)
                p1 = (await tel.position_velocity_ned()).position
                out["moved_north_m"] = p1.north_m - p0.north_m
                out["moved_east_m"] = p1.east_m - p0.east_m
                await off.stop()
                await act.land()
                await asyncio.sleep(4.0)
                out["z_landed"] = v.z_w_m
                await _until(lambda: _disarmed(tel), 10.0)
                out["armed_at_end"] = v.armed
            bridge.cancel()
        for t in tasks:
            t.cancel()
        return out

    out = asyncio.run(main())
    pos, home = out["position"], out["home"]
    assert pos.latitude_deg == pytest.approx(47.397742, abs=1e-5)
    assert home.absolute_altitude_m == pytest.approx(488.0, abs=0.1)
    assert 0 < out["battery"].remaining_percent <= 100 and out["battery"].voltage_v > 10
    assert out["takeoff_alt"] == pytest.approx(1.2)
    assert out["health"].is_armable and out["health"].is_local_position_ok
    assert out["z_after_takeoff"] == pytest.approx(1.2, abs=0.1)
    assert out["moved_north_m"] == pytest.approx(1.0, abs=0.35)
    assert abs(out["moved_east_m"]) < 0.2
    assert out["z_landed"] == 0.0 and not out["armed_at_end"]
    assert np.isfinite(out["moved_north_m"]) and math.isfinite(pos.longitude_deg)


async def _armable(tel):
    h = await tel.health()
    return h if h.is_armable else None


async def _disarmed(tel):
    return not await tel.armed()


async def _known(get):
    p = await get()
    return p if math.isfinite(p.latitude_deg) else None
