"""The simulated PX4 as ground stations see PX4 SITL (issue 10): fusion and arming, unprompted
streams, several clients, parameters, setpoint masks, HOME_POSITION, message intervals,
TIMESYNC. Virtual time over MemoryNetwork unless a test needs real loopback sockets."""

from __future__ import annotations

import asyncio
import math
import struct

import pytest
from mavlink_helpers import Gcs, feed_vision, make_sim, serve
from helpers import run_virtual
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavcommon

from mocapnav.aio.clock import Clock
from mocapnav.aio.net import LOOPBACK, MemoryNetwork, SocketNetwork
from mocapnav.codecs.mavlink import MavCmd, MavResult, px4_custom_mode
from mocapnav.sim.servers.mavlink import MSG_LOCAL_POSITION_NED, PX4_CAPABILITIES
from mocapnav.sim.model.px4 import Px4State

from helpers import free_udp_port

M = mavcommon
OFFBOARD = (M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)


def test_att_pos_mocap_alone_is_not_fused_and_vision_arms() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            for _ in range(20):
                gcs.mocap()
                await asyncio.sleep(0.03)
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) \
                == MavResult.TEMPORARILY_REJECTED
            text = await gcs.wait_for("STATUSTEXT", lambda m: "Arming denied" in m.text,
                                     since=0)
            assert "position" in text.text and "vision" in text.text
            assert ep.stats.att_pos_mocap == 20 and ep.stats.fused == 0
            assert not gcs.of("LOCAL_POSITION_NED")          # no estimate: not streamed
            sys_status = gcs.of("SYS_STATUS")[-1]
            assert not sys_status.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
            for _ in range(5):
                gcs.vision()
                await asyncio.sleep(0.03)
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
            assert sim.vehicle.armed and ep.stats.vision_poses == 5
            await gcs.wait_for("LOCAL_POSITION_NED")
            sys_status = await gcs.wait_for("SYS_STATUS")
            health = sys_status.onboard_control_sensors_health
            assert health & M.MAV_SYS_STATUS_PREARM_CHECK
            assert health & M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_odometry_vision_is_fused_but_odometry_mocap_is_not() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            nan = math.nan

            def odom(estimator: int, frame: int = M.MAV_FRAME_LOCAL_FRD):
                return gcs.mav.odometry_encode(0, frame, M.MAV_FRAME_BODY_FRD, 0.0, 0.0, 0.0,
                                               [1.0, 0.0, 0.0, 0.0], nan, nan, nan, nan, nan,
                                               nan, [nan] * 21, [nan] * 21, 0, estimator, 100)
            gcs.send(odom(M.MAV_ESTIMATOR_TYPE_MOCAP))
            await asyncio.sleep(0.05)
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) \
                == MavResult.TEMPORARILY_REJECTED
            gcs.send(odom(M.MAV_ESTIMATOR_TYPE_VISION, M.MAV_FRAME_BODY_FRD))  # no local frame
            await asyncio.sleep(0.05)
            assert ep.stats.fused == 0
            gcs.send(odom(M.MAV_ESTIMATOR_TYPE_VISION))
            await asyncio.sleep(0.05)
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
            assert ep.stats.odometry == 3 and ep.stats.fused == 1
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_stale_vision_in_the_air_descends() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        v = sim.vehicle
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            bridge = asyncio.get_running_loop().create_task(feed_vision(gcs, v))
            await asyncio.sleep(0.1)
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
            assert await gcs.command(MavCmd.NAV_TAKEOFF, *[math.nan] * 7) == MavResult.ACCEPTED
            await asyncio.sleep(4.0)
            assert v.z_w_m == pytest.approx(v.p.takeoff_altitude_m, abs=0.05)
            bridge.cancel()
            await asyncio.sleep(1.0)
            assert v.position_failsafes == 1 and v.state is Px4State.LANDING
            await gcs.wait_for("STATUSTEXT", lambda m: "no local position" in m.text,
                               since=0)
            n = len(gcs.of("LOCAL_POSITION_NED"))
            await asyncio.sleep(0.5)
            assert len(gcs.of("LOCAL_POSITION_NED")) == n     # the estimate is invalid
            await asyncio.sleep(3.0)
            assert v.z_w_m == 0.0
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_unprompted_heartbeats_reach_a_listening_port() -> None:
    """Real loopback sockets: PX4 SITL streams to 14540/14550 before anyone speaks."""
    port = free_udp_port()

    async def main() -> list[str]:
        net = SocketNetwork()
        listener = await net.datagram((LOOPBACK, port))
        sim = make_sim()
        ep, tasks = await serve(sim, net, destinations=[(LOOPBACK, port)])
        kinds: list[str] = []
        rx = M.MAVLink(None)
        try:
            async with asyncio.timeout(5.0):
                while kinds.count("HEARTBEAT") < 2:
                    data, src = await listener.recv()
                    assert src == ep.addr
                    kinds += [m.get_type() for m in rx.parse_buffer(data) or []]
        finally:
            for t in tasks:
                t.cancel()
            listener.close()
        return kinds

    kinds = asyncio.run(main())
    assert {"HEARTBEAT", "ATTITUDE", "SYS_STATUS", "EXTENDED_SYS_STATE"} <= set(kinds)


def test_two_clients_at_once_one_flies_the_other_watches() -> None:
    """A pymavlink udpin ground station listens on its port while another client flies."""
    gcs_port = free_udp_port()

    async def main() -> tuple[list, float]:
        net = SocketNetwork()
        sim = make_sim()
        v = sim.vehicle
        ep, tasks = await serve(sim, net, destinations=[(LOOPBACK, gcs_port)])
        watcher = mavutil.mavlink_connection(f"udpin:{LOOPBACK}:{gcs_port}",
                                             source_system=254)
        seen: list = []
        loop = asyncio.get_running_loop()

        def drain() -> None:
            while (m := watcher.recv_match(blocking=False)) is not None:
                seen.append(m)

        try:
            async with Gcs(net, ep.addr) as pilot:
                bridge = loop.create_task(feed_vision(pilot, v))
                await asyncio.sleep(0.1)
                async with asyncio.timeout(10.0):
                    assert await pilot.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) \
                        == MavResult.ACCEPTED
                    assert await pilot.command(MavCmd.NAV_TAKEOFF, *[math.nan] * 7) \
                        == MavResult.ACCEPTED
                    for _ in range(30):
                        await asyncio.sleep(0.1)
                        drain()
                bridge.cancel()
                assert ep.clients == [pilot.chan.local_addr] or len(ep.clients) == 1
        finally:
            for t in tasks:
                t.cancel()
            drain()
            watcher.close()
        return seen, v.z_w_m

    seen, z = asyncio.run(main())
    kinds = [m.get_type() for m in seen]
    assert kinds.count("HEARTBEAT") >= 2 and kinds.count("LOCAL_POSITION_NED") > 20
    armed = [m for m in seen if m.get_type() == "HEARTBEAT"
             and m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED]
    assert armed, "the watcher sees the vehicle armed by the other client"
    assert any(m.get_type() == "STATUSTEXT" and "Armed" in m.text for m in seen)
    climbing = [-m.z for m in seen if m.get_type() == "LOCAL_POSITION_NED"]
    assert max(climbing) > 0.3 and z > 0.3


def test_params_list_read_set_and_takeoff_altitude() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        v = sim.vehicle
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            gcs.send(gcs.mav.param_request_list_encode(1, 1))
            await asyncio.sleep(0.2)
            values = {m.param_id: m for m in gcs.of("PARAM_VALUE")}
            assert {"MIS_TAKEOFF_ALT", "EKF2_EV_CTRL", "EKF2_HGT_REF", "COM_RC_IN_MODE",
                    "COM_OF_LOSS_T", "MPC_XY_VEL_MAX"} <= set(values)
            count = values["MIS_TAKEOFF_ALT"].param_count
            assert count == len(values) and sorted(m.param_index for m in values.values()) \
                == list(range(count))
            alt = values["MIS_TAKEOFF_ALT"]
            assert alt.param_type == M.MAV_PARAM_TYPE_REAL32
            assert alt.param_value == pytest.approx(v.p.takeoff_altitude_m)
            ev = values["EKF2_EV_CTRL"]
            assert ev.param_type == M.MAV_PARAM_TYPE_INT32
            assert struct.unpack("<i", struct.pack("<f", ev.param_value))[0] == 15   # bytewise
            # read by name and by index
            gcs.send(gcs.mav.param_request_read_encode(1, 1, b"COM_OF_LOSS_T", -1))
            m = await gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OF_LOSS_T")
            assert m.param_value == pytest.approx(v.p.offboard_loss_s)
            gcs.send(gcs.mav.param_request_read_encode(1, 1, b"", alt.param_index))
            await gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
            # set: a float, a bytewise int, and an out-of-range value (refused, old value)
            gcs.send(gcs.mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 1.6,
                                              M.MAV_PARAM_TYPE_REAL32))
            m = await gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
            assert m.param_value == pytest.approx(1.6)
            assert v.p.takeoff_altitude_m == pytest.approx(1.6)
            four = struct.unpack("<f", struct.pack("<i", 4))[0]
            gcs.send(gcs.mav.param_set_encode(1, 1, b"COM_OBL_RC_ACT", four,
                                              M.MAV_PARAM_TYPE_INT32))
            await gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "COM_OBL_RC_ACT")
            assert v.p.offboard_loss_lands
            gcs.send(gcs.mav.param_set_encode(1, 1, b"MPC_XY_VEL_MAX", -3.0,
                                              M.MAV_PARAM_TYPE_REAL32))
            m = await gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "MPC_XY_VEL_MAX")
            assert m.param_value == pytest.approx(2.0) and v.p.v_max_xy_mps == 2.0
            # MIS_TAKEOFF_ALT drives the takeoff (NAV_TAKEOFF with NaN altitude, as MAVSDK)
            bridge = asyncio.get_running_loop().create_task(feed_vision(gcs, v))
            await asyncio.sleep(0.1)
            assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
            assert await gcs.command(MavCmd.NAV_TAKEOFF, *[math.nan] * 7) == MavResult.ACCEPTED
            await asyncio.sleep(5.0)
            assert v.z_w_m == pytest.approx(1.6, abs=0.05)
            bridge.cancel()
        for t in tasks:
            t.cancel()

    run_virtual(main())


async def _airborne_offboard(gcs: Gcs, v, setpoint) -> None:
    """Arm, take off, then stream ``setpoint()`` at 20 Hz and switch to OFFBOARD."""
    assert await gcs.command(MavCmd.COMPONENT_ARM_DISARM, 1.0) == MavResult.ACCEPTED
    assert await gcs.command(MavCmd.NAV_TAKEOFF, *[math.nan] * 7) == MavResult.ACCEPTED
    await asyncio.sleep(3.5)
    for _ in range(25):
        gcs.send(setpoint())
        await asyncio.sleep(0.05)
    assert await gcs.command(MavCmd.DO_SET_MODE, *OFFBOARD) == MavResult.ACCEPTED


def test_velocity_with_yaw_mask_0x09c7_flies_and_turns() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        v = sim.vehicle
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            bridge = asyncio.get_running_loop().create_task(feed_vision(gcs, v))
            await asyncio.sleep(0.1)
            yaw_ned = math.radians(90.0)        # face east: ENU yaw 0

            def sp(vn: float = 0.0):
                return gcs.mav.set_position_target_local_ned_encode(
                    0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09C7, 0, 0, 0, vn, 0.0, 0.0,
                    0, 0, 0, yaw_ned, 0.0)
            v.yaw_w_rad = math.radians(60.0)
            await _airborne_offboard(gcs, v, sp)
            x0, y0 = v.x_w_m, v.y_w_m
            for _ in range(40):                 # 2 s north at 0.5 m/s
                gcs.send(sp(0.5))
                await asyncio.sleep(0.05)
            assert v.vy_w_mps == pytest.approx(0.5, abs=0.03) and abs(v.vx_w_mps) < 0.03
            assert v.y_w_m - y0 > 0.7 and abs(v.x_w_m - x0) < 0.05
            assert abs(v.yaw_w_rad) < math.radians(2.0)      # turned to the yaw target
            assert ep.stats.setpoints_ignored == 0
            bridge.cancel()
        for t in tasks:
            t.cancel()

    run_virtual(main())


@pytest.mark.parametrize("mask", [0x0DF8, 0x09F8, 0x09C0])
def test_position_masks_fly_to_the_target(mask: int) -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        v = sim.vehicle
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            bridge = asyncio.get_running_loop().create_task(feed_vision(gcs, v))
            await asyncio.sleep(0.1)
            target_ned = (1.0, -0.5, -1.2)       # ENU (-0.5, 1.0, 1.2)

            def sp():
                return gcs.mav.set_position_target_local_ned_encode(
                    0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask, *target_ned, 0.0, 0.0, 0.0,
                    0, 0, 0, 0.0, 0.0)
            await _airborne_offboard(gcs, v, sp)
            for _ in range(120):
                gcs.send(sp())
                await asyncio.sleep(0.05)
            assert (v.x_w_m, v.y_w_m, v.z_w_m) == pytest.approx((-0.5, 1.0, 1.2), abs=0.05)
            if mask != 0x0DF8:                   # yaw 0 NED = north = ENU pi/2
                assert v.yaw_w_rad == pytest.approx(math.pi / 2, abs=0.05)
            bridge.cancel()
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_unsupported_masks_and_frames_are_counted_and_ignored() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            for frame, mask in ((M.MAV_FRAME_LOCAL_NED, 0x0E3F),      # acceleration only
                                (M.MAV_FRAME_LOCAL_OFFSET_NED, 0x09C7),  # frame PX4 refuses
                                (M.MAV_FRAME_LOCAL_NED, 0x0FFF),      # nothing
                                (M.MAV_FRAME_BODY_NED, 0x0DF8)):      # body position
                gcs.send(gcs.mav.set_position_target_local_ned_encode(
                    0, 1, 1, frame, mask, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0))
            await asyncio.sleep(0.1)
            assert ep.stats.setpoints_ignored == 4 and ep.stats.setpoints == 0
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_home_position_on_request_and_streamed() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            assert await gcs.command(MavCmd.REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) \
                == MavResult.FAILED                       # no position yet: no home
            bridge = asyncio.get_running_loop().create_task(feed_vision(gcs, sim.vehicle))
            await asyncio.sleep(0.1)
            assert await gcs.command(MavCmd.REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HOME_POSITION) \
                == MavResult.ACCEPTED
            home = await gcs.wait_for("HOME_POSITION", since=0)
            assert home.latitude == round(47.397742e7) and home.altitude == 488000
            assert await gcs.command(MavCmd.GET_HOME_POSITION) == MavResult.ACCEPTED
            n = len(gcs.of("HOME_POSITION"))
            await asyncio.sleep(4.1)                      # streamed at 0.5 Hz
            assert len(gcs.of("HOME_POSITION")) - n >= 2
            bridge.cancel()
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_set_message_interval_changes_the_measured_rate() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            bridge = asyncio.get_running_loop().create_task(feed_vision(gcs, sim.vehicle))
            await asyncio.sleep(0.1)

            async def rate(kind: str, seconds: float = 2.0) -> float:
                t0 = asyncio.get_running_loop().time()
                await asyncio.sleep(seconds)
                return sum(1 for t, m in gcs.msgs if t > t0 and m.get_type() == kind) / seconds
            assert await rate("LOCAL_POSITION_NED") == pytest.approx(30.0, abs=1.5)
            assert await gcs.command(MavCmd.SET_MESSAGE_INTERVAL, MSG_LOCAL_POSITION_NED,
                                     1e6 / 5.0) == MavResult.ACCEPTED
            assert await rate("LOCAL_POSITION_NED") == pytest.approx(5.0, abs=0.6)
            assert await gcs.command(MavCmd.SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_ATTITUDE,
                                     -1) == MavResult.ACCEPTED
            assert await rate("ATTITUDE") == 0.0
            assert await gcs.command(MavCmd.SET_MESSAGE_INTERVAL, MSG_LOCAL_POSITION_NED,
                                     0) == MavResult.ACCEPTED       # back to the default
            assert await rate("LOCAL_POSITION_NED") == pytest.approx(30.0, abs=1.5)
            assert await gcs.command(MavCmd.SET_MESSAGE_INTERVAL, 9999, 1e5) \
                == MavResult.UNSUPPORTED
            bridge.cancel()
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_timesync_ping_and_autopilot_version() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        ep, tasks = await serve(sim, net)
        async with Gcs(net, ep.addr) as gcs:
            await asyncio.sleep(1.5)
            gcs.send(gcs.mav.timesync_encode(0, 123456789))
            ts = await gcs.wait_for("TIMESYNC")
            assert ts.ts1 == 123456789 and ts.tc1 == pytest.approx(1.5e9, rel=0.05)
            gcs.send(gcs.mav.ping_encode(42, 7, 0, 0))
            ping = await gcs.wait_for("PING")
            assert (ping.time_usec, ping.seq, ping.target_system) == (42, 7, 255)
            assert await gcs.command(MavCmd.REQUEST_MESSAGE,
                                     M.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == MavResult.ACCEPTED
            av = await gcs.wait_for("AUTOPILOT_VERSION", since=0)
            assert av.capabilities == PX4_CAPABILITIES
            assert av.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        for t in tasks:
            t.cancel()

    run_virtual(main())


def test_posctl_and_hold_accepted_and_clients_expire() -> None:
    async def main() -> None:
        net = MemoryNetwork()
        sim = make_sim()
        ep, tasks = await serve(sim, net, clock=Clock())
        async with Gcs(net, ep.addr) as gcs:
            bridge = asyncio.get_running_loop().create_task(feed_vision(gcs, sim.vehicle))
            await asyncio.sleep(0.1)
            flag = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            assert await gcs.command(MavCmd.DO_SET_MODE, flag, 3, 0) == MavResult.ACCEPTED
            hb = await gcs.wait_for("HEARTBEAT", timeout_s=1.5)
            assert hb.custom_mode == px4_custom_mode(3, 0)
            assert await gcs.command(MavCmd.DO_SET_MODE, flag, 4, 3) == MavResult.ACCEPTED
            hb = await gcs.wait_for("HEARTBEAT", timeout_s=1.5)
            assert hb.custom_mode == px4_custom_mode(4, 3)
            bridge.cancel()
            assert len(ep.clients) == 1
            await asyncio.sleep(6.0)
            assert ep.clients == []            # the timer forgot it after 5 s of silence
        for t in tasks:
            t.cancel()

    run_virtual(main())
