"""The simulated ArduCopter (issue 10): arming needs an EKF origin, GUIDED takeoff with
NAV_TAKEOFF to a relative altitude, velocity targets in GUIDED, LAND."""

from __future__ import annotations

import asyncio

import pytest
from mavlink_helpers import Gcs, feed_vision, make_sim, serve
from helpers import run_virtual
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.aio.net import MemoryNetwork
from mocapnav.codecs.mavlink import MavCmd, MavResult
from mocapnav.sim.model import ardupilot as apm

M = mavcommon
FLAG = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def test_arming_refused_without_origin_then_guided_takeoff_velocity_and_land() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim("ardupilot")
        v = sim.vehicle
        ep, tasks = await serve(sim, net, flavour="ardupilot")
        async with Gcs(net, ep.addr) as gcs:
            bridge = asyncio.get_running_loop().create_task(feed_vision(gcs, v))
            await asyncio.sleep(0.1)
            hb = await gcs.wait_for("HEARTBEAT", since=0)
            assert hb.autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0
            assert await gcs.command(MavCmd.DO_SET_MODE, FLAG, apm.GUIDED) == MavResult.ACCEPTED
            n = len(gcs.msgs)    # (a PreArm text may come first: the GCS spoke at t = 0)
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.FAILED
            text = await gcs.wait_for("STATUSTEXT", since=n)
            assert text.text == "Arm: AHRS: waiting for home"     # no origin: no home
            assert not gcs.of("GLOBAL_POSITION_INT")
            gcs.send(gcs.mav.set_gps_global_origin_encode(1, 473977420, 85455940, 488000, 0))
            origin = await gcs.wait_for("GPS_GLOBAL_ORIGIN")
            assert (origin.latitude, origin.altitude) == (473977420, 488000)
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
            assert await gcs.command(MavCmd.NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.5) \
                == MavResult.ACCEPTED
            await asyncio.sleep(5.0)
            assert v.z_w_m == pytest.approx(1.5, abs=0.05)
            hb = await gcs.wait_for("HEARTBEAT", timeout_s=1.5)
            assert hb.custom_mode == apm.GUIDED and hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            y0 = v.y_w_m
            for _ in range(40):                                   # 2 s north at 0.5 m/s
                gcs.send(gcs.mav.set_position_target_local_ned_encode(
                    0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DC7, 0, 0, 0, 0.5, 0, 0,
                    0, 0, 0, 0, 0))
                await asyncio.sleep(0.05)
            assert v.y_w_m - y0 > 0.7
            assert await gcs.command(MavCmd.NAV_LAND) == MavResult.ACCEPTED
            await asyncio.sleep(5.0)                              # 1.5 m at LAND_SPEED 50 cm/s
            assert v.z_w_m == 0.0 and not v.armed               # LAND disarms on touchdown
            assert any("Land complete" in m.text for m in gcs.of("STATUSTEXT"))
            bridge.cancel()
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_arducopter_params_are_cast_and_targets_ignored_outside_guided() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim("ardupilot")
        ep, tasks = await serve(sim, net, flavour="ardupilot")
        async with Gcs(net, ep.addr) as gcs:
            gcs.send(gcs.mav.param_request_read_encode(1, 1, b"VISO_TYPE", -1))
            m = await gcs.wait_for("PARAM_VALUE")
            assert m.param_type == M.MAV_PARAM_TYPE_INT8 and m.param_value == 1.0   # cast
            gcs.send(gcs.mav.set_position_target_local_ned_encode(
                0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x0DC7, 0, 0, 0, 0.5, 0, 0, 0, 0, 0, 0, 0))
            await asyncio.sleep(0.1)
            assert sim.vehicle.setpoints_received == 0           # STABILIZE: ignored
        for t in tasks:
            t.cancel()

    run_virtual(main())
