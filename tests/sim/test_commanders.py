"""The PX4 and ArduCopter commanders on their own: pure state machines fed commands, targets,
fused positions and a pose with the time; no dynamics, no MAVLink."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from mocapnav.sim.model.ardupilot import (
    GUIDED,
    LAND,
    LOITER,
    STABILIZE,
    ArduCopterCommander,
    CopterState,
    ardupilot_params,
)
from mocapnav.sim.model.commanding import Law, Target, Verdict
from mocapnav.sim.model.multicopter import MulticopterParams
from mocapnav.sim.model.px4 import Px4Commander, Px4Nav, Px4State


@dataclass
class Pose:
    """A body a commander reads: world ENU metres."""

    x_w_m: float = 0.0
    y_w_m: float = 0.0
    z_w_m: float = 0.0


def texts(c) -> list[str]:
    return [text for _, _, text in c.notices.items]


def stream(c, body: Pose, t0_s: float, t1_s: float, rate_hz: float = 20.0) -> float:
    """Targets at ``rate_hz`` from ``t0_s`` to ``t1_s``; the last target's time."""
    t = t0_s
    while t <= t1_s + 1e-9:
        c.take_target(t, Target(v_w_mps=(0.1, 0.0, 0.0)), body)
        last, t = t, t + 1.0 / rate_hz
    return last


@pytest.mark.parametrize("commander", [Px4Commander, ArduCopterCommander])
def test_every_state_flies_a_law_and_disarmed_is_off(commander) -> None:
    c = commander()
    assert c.guidance.law is Law.OFF and not c.armed
    for state in type(c.state):
        c.state = state
        assert isinstance(c.guidance.law, Law)
        assert c.armed == (c.guidance.law not in (Law.OFF, Law.FALL))


def test_px4_arming_needs_a_fused_position_and_passing_checks() -> None:
    c = Px4Commander()
    here = Pose(1.0, 2.0, 0.0)
    r = c.arm(0.0, here)
    assert r.verdict is Verdict.TEMPORARILY_REJECTED and c.state is Px4State.DISARMED
    assert texts(c) == ["Arming denied: no external vision position"]
    c.fuse_position(0.1)
    c.arming_refusal = "accelerometer not calibrated"
    assert c.arm(0.2, here).verdict is Verdict.DENIED
    c.arming_refusal = None
    assert c.arm(0.3, here).accepted
    assert c.state is Px4State.ARMED and c.guidance.law is Law.HOLD
    assert c.guidance.hold_p_w_m == (1.0, 2.0, 0.0) and c.nav is Px4Nav.LOITER
    assert not c.position_valid(0.1 + c.p.mocap_timeout_s + 0.01)


def test_px4_offboard_needs_a_warm_stream_and_fails_safe_to_hold_or_land() -> None:
    for lands in (False, True):
        c = Px4Commander(MulticopterParams(offboard_loss_lands=lands))
        air = Pose(0.0, 0.0, 1.0)
        c.fuse_position(0.0)
        assert c.arm(0.0, air).accepted
        last = stream(c, air, 0.0, 0.5)
        assert c.request_offboard(0.5).verdict is Verdict.TEMPORARILY_REJECTED   # 0.5 s < 1 s
        last = stream(c, air, last + 0.05, 1.2)
        assert c.request_offboard(1.2).accepted
        assert c.guidance.law is Law.TRACK and c.nav is Px4Nav.OFFBOARD
        c.fuse_position(last + 0.4)
        c.tick(last + 0.4, air)                                # 0.4 s < COM_OF_LOSS_T
        assert c.state is Px4State.OFFBOARD and c.failsafes == 0
        c.tick(last + 0.51, air)
        assert c.failsafes == 1
        if lands:
            assert c.state is Px4State.LANDING and c.nav is Px4Nav.LAND
            assert c.guidance.hold_p_w_m == (0.0, 0.0, 0.0)
            assert texts(c)[-1] == "Failsafe: no offboard, landing"
        else:
            assert c.state is Px4State.ARMED and c.guidance.hold_p_w_m == (0.0, 0.0, 1.0)
            assert texts(c)[-1] == "Failsafe: no offboard, holding"


def test_px4_takeoff_landing_and_the_two_auto_disarm_delays() -> None:
    c = Px4Commander()
    ground = Pose(0.5, 0.0, 0.0)
    c.fuse_position(0.0)
    assert c.arm(0.0, ground).accepted
    assert c.takeoff(0.1, ground, 1.5).accepted
    assert c.guidance.law is Law.TAKEOFF and c.guidance.hold_p_w_m == (0.5, 0.0, 1.5)
    assert c.takeoff(0.2, Pose(0.5, 0.0, 0.5)).verdict is Verdict.DENIED   # in the air
    c.tick(0.3, Pose(0.5, 0.0, 1.48))                                # within 3 cm: done
    assert c.state is Px4State.ARMED and c.guidance.hold_p_w_m == (0.5, 0.0, 1.48)
    c.lifted()
    assert c.land(1.0, Pose(0.6, 0.1, 1.48)).accepted
    assert c.state is Px4State.LANDING and c.guidance.hold_p_w_m == (0.6, 0.1, 0.0)
    c.touched_down(3.0, Pose(0.6, 0.1, 0.0))
    assert c.state is Px4State.ARMED and c.nav is Px4Nav.LAND     # the mode stays AUTO.LAND
    c.idle_on_ground(3.0 + c.p.disarm_after_landing_s - 0.01)
    assert c.armed
    c.idle_on_ground(3.0 + c.p.disarm_after_landing_s + 0.01)    # COM_DISARM_LAND
    assert c.state is Px4State.DISARMED
    # never taken off: COM_DISARM_PRFLT
    c.fuse_position(10.0)
    assert c.arm(10.0, ground).accepted
    c.idle_on_ground(10.0 + c.p.disarm_after_landing_s + 0.01)
    assert c.armed
    c.idle_on_ground(10.0 + c.p.disarm_preflight_s + 0.01)
    assert not c.armed


def test_px4_disarm_in_the_air_only_forced_then_it_falls_and_crashes() -> None:
    c = Px4Commander()
    air = Pose(0.0, 0.0, 2.0)
    c.fuse_position(0.0)
    assert c.arm(0.0, air).accepted
    assert c.disarm(0.1, air).verdict is Verdict.DENIED
    assert c.disarm(0.1, air, force=True).accepted
    assert c.state is Px4State.FALLING and c.guidance.law is Law.FALL
    assert c.arm(0.2, air).verdict is Verdict.DENIED and c.land(0.2, air).verdict is Verdict.DENIED
    c.crashed_down()
    assert c.state is Px4State.DISARMED and c.crashed


def test_px4_position_loss_in_the_air_descends_once() -> None:
    c = Px4Commander(MulticopterParams(position_loss_failsafe=True))
    air = Pose(1.0, 1.0, 1.0)
    c.fuse_position(0.0)
    assert c.arm(0.0, air).accepted
    assert c.hold(0.1, air).accepted
    c.tick(0.4, air)
    assert c.state is Px4State.ARMED                    # the last pose is 0.4 s old
    c.tick(0.6, air)
    assert c.state is Px4State.LANDING and c.position_failsafes == 1
    assert c.hold(0.7, air).verdict is Verdict.DENIED   # no local position: no Hold
    c.tick(0.8, air)
    assert c.position_failsafes == 1                    # already descending


def test_arducopter_arms_in_stabilize_but_guided_needs_the_ekf_origin() -> None:
    c = ArduCopterCommander()
    here = Pose()
    assert c.set_mode(0.0, here, GUIDED).accepted and c.copter_mode == GUIDED
    c.fuse_position(0.0)
    r = c.arm(0.1, here)
    assert r.verdict is Verdict.FAILED and "SET_GPS_GLOBAL_ORIGIN" in r.reason
    assert texts(c) == ["Arm: Need Position Estimate"]
    assert c.set_origin(0.2, 47.4, 8.5, 488.0)
    assert not c.set_origin(0.3, 0.0, 0.0, 0.0)          # the first origin stays
    assert c.origin == (47.4, 8.5, 488.0)
    c.fuse_position(0.3)
    assert c.arm(0.3, here).accepted and texts(c)[-1] == "Arming motors"
    # STABILIZE needs no position at all
    s = ArduCopterCommander()
    assert s.copter_mode == STABILIZE and s.arm(0.0, here).accepted


def test_arducopter_targets_only_in_guided_and_guid_timeout_stops() -> None:
    c = ArduCopterCommander()
    ground, air = Pose(), Pose(0.0, 0.0, 1.0)
    c.take_target(0.0, Target(v_w_mps=(1.0, 0.0, 0.0)), ground)
    assert c.stream.received == 0                        # STABILIZE: ignored
    c.set_origin(0.0, 47.4, 8.5, 488.0)
    c.fuse_position(0.0)
    assert c.set_mode(0.0, ground, GUIDED).accepted and c.arm(0.0, ground).accepted
    c.take_target(0.1, Target(v_w_mps=(0.0, 0.0, 1.0)), ground)
    assert c.state is CopterState.HOLDING                # on the ground a target lifts nothing
    assert c.takeoff(0.2, ground, 1.0).accepted and c.state is CopterState.TAKING_OFF
    c.take_target(0.5, Target(v_w_mps=(0.5, 0.0, 0.0)), air)
    assert c.state is CopterState.FOLLOWING and c.guidance.law is Law.TRACK
    c.fuse_position(3.4)
    c.tick(3.4, air)
    assert c.state is CopterState.FOLLOWING
    c.fuse_position(3.6)
    c.tick(3.6, air)                                     # 3.1 s > GUID_TIMEOUT
    assert c.state is CopterState.HOLDING and c.copter_mode == GUIDED and c.failsafes == 0


def test_arducopter_mode_changes_ekf_failsafe_and_land_disarms() -> None:
    c = ArduCopterCommander(ardupilot_params(position_loss_failsafe=True))
    air = Pose(0.3, 0.0, 1.0)
    c.set_origin(0.0, 47.4, 8.5, 488.0)
    c.fuse_position(0.0)
    assert c.set_mode(0.0, air, LOITER).accepted and c.arm(0.0, air).accepted
    assert c.set_mode(0.1, air, 3).verdict is Verdict.FAILED        # AUTO: not simulated
    c.tick(0.6, air)                                                 # vision 0.6 s old
    assert c.copter_mode == LAND and c.state is CopterState.LANDING
    assert c.position_failsafes == 1 and texts(c)[-1] == "EKF Failsafe: changed to LAND Mode"
    r = c.set_mode(0.7, air, GUIDED)
    assert r.verdict is Verdict.FAILED and texts(c)[-1] == "Flight mode change failed"
    c.touched_down(2.0, Pose(0.3, 0.0, 0.0))
    assert c.state is CopterState.HOLDING and texts(c)[-1] == "Land complete"
    c.lifted()
    c.idle_on_ground(2.0 + c.p.disarm_after_landing_s + 0.01)
    assert c.state is CopterState.DISARMED
