"""The daemon's MAVLink link against the strict simulated autopilots (issue 17): real datagrams
through the in-memory network on the simulated clock, the vehicle with its settling time, its
stream rates at zero until asked, its origin rules and its land detector."""

from __future__ import annotations

import asyncio

import pytest
from helpers import run_virtual
from mavlink_helpers import Gcs, make_sim, serve

from mocapnav.adapters.mavlink import LinkState, MavlinkLink
from mocapnav.aio.clock import Clock
from mocapnav.aio.mailbox import Mailbox
from mocapnav.aio.net import MemoryNetwork
from mocapnav.codecs.mavlink.telemetry import MSG_EXTENDED_SYS_STATE, MSG_SYS_STATUS
from mocapnav.core.types import BodyPose, DroneMode, LinkAction, LinkCommand
from mocapnav.sim.autopilot.telemetry import MSG_LOCAL_POSITION_NED
from mocapnav.sim.model.px4 import Px4State


async def _fly(flavour: str, plan: list[tuple[float, LinkAction]], statuses=None, before=None,
               **serve_kw):
    """Serve a strict simulated vehicle, fly ``plan`` ((seconds, action), ...) with the mocap
    pose fed at 100 Hz; returns (link, endpoint, simulator, modes seen at each step's end);
    the link's status at each step's end goes into ``statuses`` if given; ``before`` maps a
    step's index to ``f(endpoint)``, called as the step starts."""
    net = MemoryNetwork()
    sim = make_sim(flavour)
    serve_kw.setdefault("settle_s", None)            # the real settling rules
    ep, tasks = await serve(sim, net, flavour=flavour, **serve_kw)
    clock = Clock()
    link = MavlinkLink(net, clock, ep.addr, flavour=flavour, takeoff_alt_m=0.8)
    box: Mailbox[LinkCommand] = Mailbox("c")
    tasks.append(asyncio.get_running_loop().create_task(link.run(box)))
    seen = []
    for i, (seconds, action) in enumerate(plan):
        if before and i in before:
            before[i](ep)
        for _ in range(round(seconds / 0.01)):
            v = sim.vehicle
            link.on_pose(BodyPose("drone", (v.x_w_m, v.y_w_m, v.z_w_m), (0.0, 0.0, 0.0, 1.0),
                                  v.yaw_w_rad), clock.now_s())
            box.put(LinkCommand(action))
            await asyncio.sleep(0.01)
        seen.append((link.state, link.status.mode))
        if statuses is not None:
            statuses.append(link.status)
    for t in tasks:
        t.cancel()
    return link, ep, sim, seen


def test_px4_without_gps_gets_its_origin_then_arms_in_offboard() -> None:
    link, ep, sim, seen = run_virtual(_fly(
        "px4", [(8.0, LinkAction.TAKEOFF), (8.0, LinkAction.LAND)], origin=None))
    assert seen[0] == (LinkState.AIRBORNE, DroneMode.FLYING), (seen, link.errors)
    assert link.errors == []
    assert link.session.view.origin_known
    assert sim.vehicle.commander.global_origin               # EKF2 has one now
    # down and disarmed by PX4 itself: only then landed
    assert seen[1] == (LinkState.IDLE, DroneMode.LANDED)
    assert sim.vehicle.state is Px4State.DISARMED and sim.vehicle.z_w_m == 0.0


def test_arducopter_arms_after_its_settling_time_and_is_never_disarmed_in_the_air() -> None:
    link, ep, sim, seen = run_virtual(_fly(
        "ardupilot", [(10.0, LinkAction.TAKEOFF), (10.0, LinkAction.LAND)], settle_s=4.0))
    assert seen[0] == (LinkState.AIRBORNE, DroneMode.FLYING), (seen, link.errors)
    arms = [e.t_s for e in link.events if e.detail == "arm: accepted"]
    connected = next(e.t_s for e in link.events if e.kind == "connected")
    assert len(arms) == 1 and arms[0] - connected >= 4.0 - 0.2
    assert seen[1] == (LinkState.IDLE, DroneMode.LANDED) and not sim.vehicle.armed
    # probed during the settling: refused with the real text; no disarm ever refused (none
    # was sent in the air: AP_Arming_Copter::disarm refuses it unless landed)
    assert {r[3] for r in ep.stats.refusals if r[1] == 400} == {"Gyros inconsistent"}
    assert link.errors == []


def test_arducopter_telemetry_only_after_the_session_asked() -> None:
    link, ep, sim, seen = run_virtual(_fly("ardupilot", [(3.0, LinkAction.IDLE)]))
    rates = ep.autopilot.streams.rates_hz
    assert link.session.view.battery_pct is not None          # SYS_STATUS came, once asked
    assert link.session.view.landed.name == "ON_GROUND"        # EXTENDED_SYS_STATE too
    assert rates[MSG_SYS_STATUS] == pytest.approx(2.0)
    assert rates[MSG_EXTENDED_SYS_STATE] == pytest.approx(10.0)
    assert rates[MSG_LOCAL_POSITION_NED] == pytest.approx(30.0)


def test_an_arducopter_nobody_asks_sends_only_heartbeats() -> None:
    async def main():
        net = MemoryNetwork()
        sim = make_sim("ardupilot")
        ep, tasks = await serve(sim, net, flavour="ardupilot")
        async with Gcs(net, ep.addr) as gcs:
            gcs.send(gcs.mav.heartbeat_encode(6, 8, 0, 0, 0))
            await asyncio.sleep(3.0)
            kinds = {m.get_type() for _, m in gcs.msgs}
        for t in tasks:
            t.cancel()
        return kinds

    assert run_virtual(main()) <= {"HEARTBEAT", "STATUSTEXT"}   # every SRn_* rate is 0


def test_arducopter_is_not_ready_to_arm_while_booting_and_says_why_while_settling() -> None:
    statuses: list = []
    run_virtual(_fly("ardupilot", [(0.5, LinkAction.IDLE), (2.0, LinkAction.IDLE),
                                   (2.0, LinkAction.IDLE)], statuses))
    booting, settling, settled = statuses
    assert booting.connected and booting.ready_to_arm is False      # MAV_STATE_BOOT
    # past BOOT: the gate lets the take-off start (its arming rows wait for the pre-arm
    # checks); the vehicle's own refusal is there for the dashboard and the summary
    assert settling.ready_to_arm is True
    assert settling.refusal == "PreArm: Gyros inconsistent"
    assert settled.ready_to_arm is True


def test_a_stream_slower_than_half_the_rate_asked_is_warned_about() -> None:
    def overload(ep) -> None:        # the vehicle sends SYS_STATUS at 0.5 Hz of the 2 asked
        ep.autopilot.streams.rates_hz[MSG_SYS_STATUS] = 0.5

    link, ep, sim, seen = run_virtual(_fly("ardupilot", [(5.0, LinkAction.IDLE),
                                                         (6.0, LinkAction.IDLE)],
                                           before={1: overload}))
    slow = [e for e in link.events if e.kind == "warning" and "arrives at" in e.detail]
    assert len(slow) == 1, [e.detail for e in link.events if e.kind == "warning"]
    assert slow[0].detail.startswith("SYS_STATUS arrives at 0.5 Hz, less than half "
                                     "the 2 Hz asked for")
    assert slow[0].t_s > 5.0                 # not while it streamed at the rate asked
    rates = link.session._telemetry.rates_hz
    assert rates[MSG_SYS_STATUS] == pytest.approx(0.5, abs=0.3)
    assert rates[MSG_EXTENDED_SYS_STATE] == pytest.approx(10.0, abs=1.0)


def test_px4_refusals_arrive_as_events_and_are_shown_in_words() -> None:
    statuses: list = []
    link, ep, sim, seen = run_virtual(_fly(
        "px4", [(4.0, LinkAction.TAKEOFF), (8.0, LinkAction.TAKEOFF)], statuses,
        origin=None, settle_s=6.0))
    probing, flying = statuses
    # started while EKF2's heading settles: PX4 refuses (TEMPORARILY_REJECTED) and explains
    # itself in EVENT messages (decoded from their ids), not only in STATUSTEXT
    assert probing.refusal == "PX4: Heading estimate not stable", probing
    assert ep.autopilot.events.sent >= 2
    assert link.session.stats.unknown == 0 and link.session.stats.malformed == 0
    assert seen[1] == (LinkState.AIRBORNE, DroneMode.FLYING), (seen, link.errors)
    assert link.errors == []


def test_lost_px4_events_are_asked_for_again_and_resent() -> None:
    """A datagram lost on the way (the link drops the first EVENT it sees): the next event's
    sequence number shows the gap, the session sends REQUEST_EVENT, the vehicle resends."""
    from mocapnav.codecs.mavlink.dialect import decode_extra

    def drop_one_event(ep) -> None:
        autopilot = ep.autopilot
        real = autopilot._send
        state = {"dropped": 0, "resent": 0}

        def lossy(data, to=None):
            extra = decode_extra(data)
            if extra is not None and extra.spec.name == "EVENT":
                if not state["dropped"]:
                    state["dropped"] = extra.sequence
                    return
                if extra.sequence == state["dropped"]:
                    state["resent"] += 1
            real(data, to)
        autopilot._send = lossy
        ep.dropped = state

    link, ep, sim, seen = run_virtual(_fly(
        "px4", [(1.0, LinkAction.IDLE), (4.0, LinkAction.TAKEOFF)], before={0: drop_one_event},
        origin=None, settle_s=6.0))
    assert ep.dropped["dropped"] == 65526                        # PX4's first event
    assert link.session.stats.events_requested == 1
    assert link.session._telemetry.events.lost == 1
    assert ep.dropped["resent"] == 1                             # REQUEST_EVENT answered
    assert link.status.refusal == "PX4: Heading estimate not stable"


@pytest.mark.parametrize("flavour,source", [("px4", "ESTIMATOR_STATUS"),
                                            ("ardupilot", "EKF_STATUS_REPORT")])
def test_the_estimator_report_comes_when_asked_and_turns_good_after_settling(
        flavour: str, source: str) -> None:
    link, ep, sim, seen = run_virtual(_fly(flavour, [(6.0, LinkAction.IDLE)], settle_s=3.0))
    view = link.session.view
    assert view.estimator is not None and view.estimator.source == source
    assert ep.autopilot.rate_hz(230 if flavour == "px4" else 193) == pytest.approx(2.0)
    assert view.estimator_ok() is True, view.estimator
    # PX4 (with its SITL origin) is ready now; ArduCopter still waits for its origin and home
    # (its SYS_STATUS pre-arm bit), which the take-off sequence sets
    assert view.ready_to_arm() is (flavour == "px4")


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_the_estimator_is_not_ready_while_it_settles(flavour: str) -> None:
    link, ep, sim, seen = run_virtual(_fly(flavour, [(2.0, LinkAction.IDLE)], settle_s=30.0))
    view = link.session.view
    # asked for and arriving, but the vehicle has not settled: not usable, not ready
    assert view.estimator is not None
    assert view.estimator_ok() is False and not view.ready_to_arm()
    if flavour == "px4":
        assert view.estimator.flags & 0x01 == 0            # no yaw alignment yet
        assert view.estimator.flags & 0x0A == 0x0A         # vision fused: velocity, position
    else:
        assert view.estimator.flags == 0x400               # EKF_UNINITIALIZED
