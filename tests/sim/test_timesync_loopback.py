"""The vision messages' time base against the simulated PX4 and ArduCopter over the in-memory
loopback on the simulated clock (issue 17, item 2): the simulated autopilots do with the stamp
what the firmware does (PX4's timesync and sync_stamp, ArduPilot's jitter correction) and fuse
a sample only at the time that gives, so a stamp on the wrong clock shows."""

from __future__ import annotations

import asyncio

from helpers import run_virtual
from mavlink_helpers import make_sim, serve

from mocapnav.adapters.mavlink import LinkState, MavlinkLink
from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import MemoryNetwork
from mocapnav.core.types import BodyPose, LinkAction, LinkCommand

CLOCKS_APART_S = 1000.0
"""The daemon's clock runs this far ahead of the vehicle's (its boot time: it booted later)."""


async def _hover(flavour: str, hover_s: float, **session_options):
    """Take off, then hover ``hover_s`` with the mocap pose at 100 Hz (capture time now);
    returns the link, the autopilot and whether the vehicle stayed in OFFBOARD/GUIDED."""
    clock = Clock()                                     # the daemon's clock starts now
    await asyncio.sleep(CLOCKS_APART_S)
    net = MemoryNetwork()
    sim = make_sim(flavour)
    ep, tasks = await serve(sim, net, Clock(),          # the vehicle's, 1000 s later
                            settle_s=4.0 if flavour == "ardupilot" else 0.0)
    link = MavlinkLink(net, clock, ep.addr, flavour=flavour, takeoff_alt_m=0.8,
                       **session_options)
    box: Mailbox[LinkCommand] = Mailbox("c")
    tasks.append(asyncio.get_running_loop().create_task(link.run(box)))
    states = []
    for seconds, action in ((12.0, LinkAction.TAKEOFF), (hover_s, LinkAction.HOVER)):
        for _ in range(round(seconds / 0.01)):
            v = sim.vehicle
            link.on_pose(BodyPose("drone", (v.x_w_m, v.y_w_m, v.z_w_m), (0.0, 0.0, 0.0, 1.0),
                                  v.yaw_w_rad), clock.now_s())
            box.put(LinkCommand(action))
            await asyncio.sleep(0.01)
        states.append(link.state)
    for t in tasks:
        t.cancel()
    return link, ep.autopilot, states


def test_px4_converges_on_our_answers_and_fuses_our_stamps_all_along() -> None:
    """Our own clock in the stamps (PX4's choice): PX4's timesync converges after 500 of its
    10 Hz requests (50 s) and from then converts our stamps; every sample is fused before
    and after, at most a position period old as PX4 believes it; the hover goes on."""
    link, ap, states = run_virtual(_hover("px4", 60.0))
    assert states == [LinkState.AIRBORNE, LinkState.AIRBORNE], link.errors
    assert ap.timesync.converged
    assert abs(ap.timesync.offset_s + CLOCKS_APART_S) < 1e-3   # its clock minus ours
    assert ap.fusion.dropped == 0 and ap.fusion.fused > 60 * 25
    assert 0.0 <= ap.fusion.lag_s < 0.05
    assert link.session.timesync.converged and link.session.timesync.vehicle_converts
    assert link.session.timesync.offset_s is not None
    assert abs(link.session.timesync.offset_s + CLOCKS_APART_S) < 1e-3


def test_px4_with_stamps_on_the_vehicles_clock_loses_its_position_once_converged() -> None:
    """The wrong time base: stamps already on PX4's clock are converted a second time once its
    timesync converges, land 1000 s in its past, and are never fused: PX4 loses its position
    and its own failsafe takes the vehicle out of OFFBOARD (the same flight as above)."""
    link, ap, states = run_virtual(_hover("px4", 60.0, vision_time_base="vehicle"))
    assert ap.timesync.converged
    assert ap.fusion.dropped > 100
    assert states[0] is LinkState.AIRBORNE and states[1] is not LinkState.AIRBORNE
    assert link.session.status(link.clock.now_s()).failsafe is not None
    assert ap.vehicle.position_failsafes >= 1


def test_arducopter_takes_any_clock_through_its_jitter_correction() -> None:
    """ArduPilot learns no conversion: its jitter correction maps a sender clock 1000 s ahead
    to its own from the fastest of the messages (arriving 5-25 ms after their stamps here),
    never later than the arrival; a sample believed older than the horizon is clamped, not
    dropped (EKF3's MAX(timeStamp_ms, imuDataDelayed.time_ms))."""
    from mocapnav.sim.autopilot.timesync import JitterCorrection
    from mocapnav.sim.autopilot.vision_fusion import HORIZON_S, VisionFusion

    jc = JitterCorrection()
    lags = [0.025, 0.005, 0.015, 0.010, 0.020] * 30
    out = [jc.correct(1000.0 + k * 0.033, k * 0.033 + lag) for k, lag in enumerate(lags)]
    for k, (t, lag) in enumerate(zip(out, lags)):
        arrival = k * 0.033 + lag
        assert t <= arrival + 1e-9
        if k >= 2:
            assert abs(t - (k * 0.033 + 0.005)) < 1e-6      # the stamp + the smallest lag
    fusion = VisionFusion(clamp_old=True)
    for k in range(10):
        fusion.record(k * 0.1, (0.0, 0.0, 1.0))
    assert fusion.fuse(0.9, 0.9 - 2 * HORIZON_S, (0.0, 0.0, 1.0)) and fusion.dropped == 0
    assert not VisionFusion().fuse(0.9, 0.9 - 2 * HORIZON_S, (0.0, 0.0, 1.0))
