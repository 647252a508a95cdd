"""The flight state machine, driven with hand-made estimates and vehicle modes."""

from __future__ import annotations

import dataclasses
import math

import pytest

from mocapnav.core.avoidance import AvoidanceParams, PotentialField
from mocapnav.core.estimator import CoastingEstimator, EstimatorParams
from mocapnav.core.navigator import Navigator, Tolerance, Waypoint
from mocapnav.core.pid import PidGains, PositionController
from mocapnav.core.supervisor import (
    EventKind,
    ExitReason,
    OnFinish,
    Phase,
    Supervisor,
    Timeouts,
)
from mocapnav.core.types import DroneMode, Estimate, LinkAction

M = DroneMode
A = LinkAction
WP = (1.0, 0.0, 1.0)
FAR = (-1.0, 0.0, 1.0)
ONE_WAYPOINT = (Waypoint(WP, 0.0),)


def est(t: float, p=FAR, yaw: float = 0.0, v=(0.0, 0.0, 0.0), t_pose: float | None = None
        ) -> Estimate:
    """A measured estimate at ``t`` (or a prediction at ``t`` from a pose of ``t_pose``)."""
    return Estimate(t, tuple(p), yaw, tuple(v), 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0,
                    coasting=t_pose is not None, t_pose_s=t if t_pose is None else t_pose)


def make(waypoints=ONE_WAYPOINT, on_finish: str = "land", **timeouts) -> Supervisor:
    lin = PidGains(kp=1.0, ki=0.1, kd=0.0, i_max=0.1, out_max=0.5)
    ctl = PositionController(lin, lin, lin, PidGains(1.5, 0.0, 0.0, 0.1, 1.0))
    return Supervisor(Navigator(list(waypoints), Tolerance()), ctl,
                      PotentialField(AvoidanceParams()), Timeouts(**timeouts), OnFinish(on_finish))


def airborne(sup: Supervisor, t0: float = 0.0) -> float:
    """WAIT_POSE -> TAKEOFF -> MISSION at t0, t0 + 0.1, t0 + 0.2; returns the mission start."""
    sup.step(t0, est(t0), M.LANDED, [])
    sup.step(t0 + 0.1, est(t0 + 0.1), M.TAKING_OFF, [])
    sup.step(t0 + 0.2, est(t0 + 0.2), M.HOVERING, [])
    assert sup.phase is Phase.MISSION
    return t0 + 0.2


def phases(sup: Supervisor) -> list[str]:
    return [e.phase.value for e in sup.events if e.phase is not None]


# -- the nominal flight ---------------------------------------------------------------------------
def test_nominal_flight() -> None:
    sup = make()
    out = sup.step(0.0, None, M.LANDED, [])
    assert sup.phase is Phase.WAIT_POSE and out.command.action is A.IDLE
    out = sup.step(0.5, None, M.LANDED, [])
    assert out.command.action is A.IDLE

    out = sup.step(1.0, est(1.0), M.LANDED, [])           # first pose
    assert sup.phase is Phase.TAKEOFF and sup.t_takeoff_s == 1.0
    for t, mode in ((1.1, M.LANDED), (1.5, M.TAKING_OFF), (3.0, M.TAKING_OFF)):
        out = sup.step(t, est(t), mode, [])
        assert out.command.action is A.TAKEOFF and sup.phase is Phase.TAKEOFF

    out = sup.step(3.1, est(3.1), M.HOVERING, [])          # airborne: the mission starts
    assert sup.phase is Phase.MISSION and sup.t_mission_s == 3.1
    assert out.command.action is A.FLY
    assert out.setpoint is not None and out.setpoint.p_w_m == WP
    assert out.command.twist_b.v_b_mps[0] > 0.0           # towards the waypoint at +x
    assert out.avoidance is not None

    for t in (3.2, 3.3, 4.0):
        out = sup.step(t, est(t, v=(0.3, 0.0, 0.0)), M.FLYING, [])
        assert out.command.action is A.FLY and sup.phase is Phase.MISSION
    assert out.command.v_b_est_mps == pytest.approx((0.3, 0.0, 0.0))

    out = sup.step(5.0, est(5.0, WP), M.FLYING, [])       # the (only) waypoint is reached
    assert sup.phase is Phase.LANDING and sup.reason is ExitReason.COMPLETED
    assert any(e.kind is EventKind.WAYPOINT_REACHED and e.detail == "0" for e in sup.events)

    for t, mode in ((5.1, M.FLYING), (6.0, M.LANDING), (8.0, M.LANDING)):
        out = sup.step(t, est(t, WP), mode, [])
        assert out.command.action is A.LAND and sup.phase is Phase.LANDING
    out = sup.step(9.0, est(9.0, (1.0, 0.0, 0.0)), M.LANDED, [])
    assert sup.phase is Phase.DONE and sup.done and out.command.action is A.IDLE
    assert sup.reason is ExitReason.COMPLETED
    assert sup.step(9.5, None, M.LANDED, []).command.action is A.IDLE
    assert phases(sup) == ["takeoff", "mission", "landing", "done"]
    assert sup.flown_s(math.inf) == pytest.approx(8.0)


def test_fly_command_carries_the_body_velocity_and_yaw() -> None:
    sup = make(waypoints=(Waypoint(WP, math.pi / 2),))
    airborne(sup)
    out = sup.step(0.3, est(0.3, yaw=math.pi / 2, v=(0.2, 0.0, 0.1)), M.FLYING, [])
    assert out.command.v_b_est_mps == pytest.approx((0.0, -0.2, 0.1), abs=1e-12)
    assert out.command.yaw_w_rad == pytest.approx(math.pi / 2)


def test_no_first_pose() -> None:
    sup = make(first_pose_s=5.0)
    for t in (0.0, 2.0, 5.0):
        assert sup.step(t, None, M.LANDED, []).command.action is A.IDLE
        assert sup.phase is Phase.WAIT_POSE
    assert sup.step(5.1, None, M.LANDED, []).command.action is A.IDLE
    assert sup.done and sup.reason is ExitReason.NO_POSE
    assert sup.flown_s(5.0) == 0.0


# -- timeouts -------------------------------------------------------------------------------------
def test_mission_timeout_lands_with_reason_timeout() -> None:
    sup = make(mission_s=20.0)
    t0 = airborne(sup)
    for k in range(1, 20):
        assert sup.step(t0 + k, est(t0 + k), M.FLYING, []).command.action is A.FLY
    out = sup.step(t0 + 20.5, est(t0 + 20.5), M.FLYING, [])
    assert out.command.action is A.LAND
    assert sup.reason is ExitReason.TIMEOUT
    assert any(e.kind is EventKind.TIMEOUT for e in sup.events)


def test_mission_timeout_shorter_than_landing_timeout_waits_for_touchdown() -> None:
    sup = make(mission_s=5.0, landing_s=15.0)
    t0 = airborne(sup)
    sup.step(t0 + 5.5, est(t0 + 5.5), M.FLYING, [])
    for t in (t0 + 6.0, t0 + 10.0):
        assert sup.step(t, est(t), M.LANDING, []).command.action is A.LAND
        assert sup.phase is Phase.LANDING
    sup.step(t0 + 11.0, est(t0 + 11.0), M.LANDED, [])
    assert sup.done and sup.reason is ExitReason.TIMEOUT


def test_mission_timeout_keeps_landing_until_touchdown() -> None:
    sup = make(mission_s=20.0, landing_s=15.0)
    t0 = airborne(sup)
    sup.step(t0 + 20.5, est(t0 + 20.5), M.FLYING, [])
    assert sup.phase is Phase.LANDING
    out = sup.step(t0 + 21.0, est(t0 + 21.0), M.LANDING, [])
    assert out.command.action is A.LAND
    assert not any(e.detail == "landing timed out" for e in sup.events)
    sup.step(t0 + 25.0, est(t0 + 25.0), M.LANDED, [])
    assert sup.done and sup.reason is ExitReason.TIMEOUT


def test_takeoff_failure_lands() -> None:
    sup = make()                                           # defaults: 15 s and 15 s
    sup.step(0.0, est(0.0), M.LANDED, [])
    for t in (1.0, 10.0, 15.0):
        assert sup.step(t, est(t), M.TAKING_OFF, []).command.action is A.TAKEOFF
    out = sup.step(15.5, est(15.5), M.TAKING_OFF, [])
    assert sup.reason is ExitReason.TAKEOFF_FAILED
    assert out.command.action is A.LAND
    assert sup.phase is Phase.LANDING
    assert sup.step(16.0, est(16.0), M.LANDING, []).command.action is A.LAND


def test_mission_timeout_with_the_mission_starting_at_time_zero() -> None:
    sup = make(mission_s=20.0)
    airborne(sup, t0=-0.2)                                 # the mission starts at t = 0.0
    assert sup.t_mission_s == 0.0
    sup.step(25.0, est(25.0), M.FLYING, [])
    assert sup.reason is ExitReason.TIMEOUT


def test_landing_timeout() -> None:
    sup = make(landing_s=3.0)
    t0 = airborne(sup)
    sup.step(t0 + 1.0, est(t0 + 1.0, WP), M.FLYING, [])  # completed: landing
    assert sup.phase is Phase.LANDING
    assert sup.step(t0 + 3.5, est(t0 + 3.5), M.LANDING, []).command.action is A.LAND
    sup.step(t0 + 4.5, est(t0 + 4.5), M.LANDING, [])
    assert sup.done and sup.reason is ExitReason.LANDING_TIMEOUT
    assert any(e.detail.startswith("landing timed out: the landing could not be confirmed")
               for e in sup.events)
    assert sup.unconfirmed


# -- operator and vehicle -------------------------------------------------------------------------
def test_abort_in_mission_lands_with_interrupted() -> None:
    sup = make()
    t0 = airborne(sup)
    sup.step(t0 + 1.0, est(t0 + 1.0), M.FLYING, [])
    sup.request_abort()
    out = sup.step(t0 + 1.1, est(t0 + 1.1), M.FLYING, [])
    assert out.command.action is A.LAND and sup.phase is Phase.LANDING
    assert sup.reason is ExitReason.INTERRUPTED
    assert sup.step(t0 + 2.0, est(t0 + 2.0), M.LANDING, []).command.action is A.LAND
    sup.step(t0 + 3.0, est(t0 + 3.0), M.LANDED, [])
    assert sup.done and sup.reason is ExitReason.INTERRUPTED


def test_abort_during_takeoff_lands() -> None:
    sup = make()
    sup.step(0.0, est(0.0), M.LANDED, [])
    sup.step(0.1, est(0.1), M.TAKING_OFF, [])
    sup.request_abort()
    out = sup.step(0.2, est(0.2), M.TAKING_OFF, [])
    assert out.command.action is A.LAND and sup.reason is ExitReason.INTERRUPTED


def test_abort_after_an_unconfirmed_take_off_waits_for_a_fresh_landed() -> None:
    """The take-off went out and the vehicle still says landed (a report that may predate
    it): an abort lands, and 'landed' ends the flight only once the link has been up longer
    than its timeout since the landing began (a report heard since). Found by the fault
    campaign: the flight ended at once and the take-off in flight lifted the drone."""
    sup = make(link_timeout_s=1.0)
    sup.step(0.0, est(0.0), M.LANDED, [])
    assert sup.step(0.05, est(0.05), M.LANDED, []).command.action is A.TAKEOFF
    sup.request_abort()
    assert sup.step(0.1, est(0.1), M.LANDED, []).command.action is A.LAND
    assert sup.step(1.05, est(1.05), M.LANDED, []).command.action is A.LAND
    assert not sup.done
    sup.step(1.2, est(1.2), M.LANDED, [])
    assert sup.done and sup.reason is ExitReason.INTERRUPTED


def test_abort_before_takeoff_ends_on_the_ground() -> None:
    sup = make()
    sup.step(0.0, None, M.LANDED, [])
    sup.request_abort()
    out = sup.step(0.1, est(0.1), M.LANDED, [])
    assert out.command.action is A.IDLE and sup.done
    assert sup.reason is ExitReason.INTERRUPTED
    assert sup.t_takeoff_s is None


def test_vehicle_emergency_ends_the_flight() -> None:
    sup = make()
    t0 = airborne(sup)
    out = sup.step(t0 + 1.0, est(t0 + 1.0), M.EMERGENCY, [])
    assert out.command.action is A.IDLE and sup.done
    assert sup.reason is ExitReason.EMERGENCY


# -- finishing with a hover -----------------------------------------------------------------------
def test_on_finish_hover_holds_the_last_waypoint() -> None:
    wps = (Waypoint((0.0, 0.0, 1.0), 0.0), Waypoint(WP, 0.0))
    sup = make(waypoints=wps, on_finish="hover")
    t0 = airborne(sup)
    sup.step(t0 + 1.0, est(t0 + 1.0, (0.0, 0.0, 1.0)), M.FLYING, [])
    sup.step(t0 + 2.0, est(t0 + 2.0, WP), M.FLYING, [])
    assert sup.phase is Phase.HOLD and sup.reason is ExitReason.COMPLETED
    n_events = len(sup.events)
    for k in range(1, 100):                          # holds indefinitely (hold_s None)
        t = t0 + 2.0 + k
        out = sup.step(t, est(t, (1.3, 0.2, 1.0)), M.FLYING, [])   # pushed off the point
        assert sup.phase is Phase.HOLD
        assert out.command.action is A.FLY
        assert out.setpoint is not None and out.setpoint.p_w_m == WP
        assert out.command.twist_b.v_b_mps[0] < 0.0 and out.command.twist_b.v_b_mps[1] < 0.0
    assert len(sup.events) == n_events              # no new waypoint events while holding
    assert sup.navigator.reached == 2


def test_on_finish_hover_ends_after_hold_s() -> None:
    sup = make(on_finish="hover", hold_s=2.0)
    t0 = airborne(sup)
    sup.step(t0 + 1.0, est(t0 + 1.0, WP), M.FLYING, [])
    assert sup.phase is Phase.HOLD
    assert sup.step(t0 + 2.5, est(t0 + 2.5, WP), M.FLYING, []).command.action is A.FLY
    out = sup.step(t0 + 3.0, est(t0 + 3.0, WP), M.FLYING, [])
    assert out.command.action is A.HOVER and sup.done
    assert sup.reason is ExitReason.COMPLETED
    assert sup.step(t0 + 3.5, est(t0 + 3.5, WP), M.HOVERING, []).command.action is A.HOVER


# -- tracking lost --------------------------------------------------------------------------------
def test_stale_estimate_hovers_then_resumes() -> None:
    sup = make(max_coast_s=3.0)
    t0 = airborne(sup)
    near = (0.7, 0.0, 1.0)                # 0.3 m short: the x output is not saturated
    for k in range(1, 6):
        sup.step(t0 + 0.1 * k, est(t0 + 0.1 * k, near), M.FLYING, [])
    last = est(t0 + 0.5, near)
    assert sup.controller.x.integral > 0.0
    out = sup.step(t0 + 3.4, last, M.FLYING, [])               # 2.9 s old: still flying
    assert out.command.action is A.FLY
    for t in (t0 + 3.6, t0 + 5.0, t0 + 8.0):                   # older than max_coast_s
        out = sup.step(t, last, M.FLYING, [])
        assert out.command.action is A.HOVER and sup.phase is Phase.MISSION
    assert sum(e.kind is EventKind.TRACKING_LOST for e in sup.events) == 1
    out = sup.step(t0 + 8.1, est(t0 + 8.1), M.HOVERING, [])   # fresh again
    assert out.command.action is A.FLY
    assert any(e.kind is EventKind.TRACKING_REGAINED for e in sup.events)
    assert sup.controller.x.integral == 0.0                  # restarted, no stale windup


def test_no_estimate_in_mission_hovers() -> None:
    sup = make()
    t0 = airborne(sup)
    assert sup.step(t0 + 0.1, None, M.FLYING, []).command.action is A.HOVER


def test_prediction_from_an_old_pose_hovers() -> None:
    """A coasting estimate is stamped now; what ages is the pose it was predicted from."""
    sup = make(max_coast_s=3.0)
    t0 = airborne(sup)
    sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, [])
    out = sup.step(t0 + 3.0, est(t0 + 3.0, t_pose=t0 + 0.1), M.FLYING, [])
    assert out.command.action is A.FLY                        # 2.9 s of coasting: fly on
    out = sup.step(t0 + 3.2, est(t0 + 3.2, t_pose=t0 + 0.1), M.FLYING, [])
    assert out.command.action is A.HOVER                      # 3.1 s: let the drone hold
    assert sup.step(t0 + 3.3, est(t0 + 3.3), M.HOVERING, []).command.action is A.FLY


def test_long_coasting_from_the_estimator_hovers() -> None:
    """The same with the real CoastingEstimator's predictions across a 5 s occlusion."""
    max_coast = 3.0
    sup = make(max_coast_s=max_coast)
    kf = CoastingEstimator(EstimatorParams())
    t0 = airborne(sup)
    for k in range(1, 60):                                     # 120 Hz for 0.5 s, then a gap
        t = t0 + k / 120.0
        sup.step(t, kf.measurement(t, (-1.0 + 0.1 * t, 0.0, 1.0, 0.0)), M.FLYING, [])
    t_gap = t0 + 59 / 120.0
    actions = []
    for ms in range(1, 5001):
        now = t_gap + ms / 1000.0
        e = kf.poll(now)
        if e is not None:
            assert e.coasting and e.t_s == now
            actions.append((now - t_gap, sup.step(now, e, M.FLYING, []).command.action))
    assert len(actions) > 100
    assert all(a is A.FLY for dt, a in actions if dt < max_coast - 0.05)
    assert all(a is A.HOVER for dt, a in actions if dt > max_coast + 0.05)
    assert sum(e.kind is EventKind.TRACKING_LOST for e in sup.events) == 1
    t = t_gap + 5.01                                           # the pose returns
    out = sup.step(t, kf.measurement(t, (-1.0 + 0.1 * t, 0.0, 1.0, 0.0)), M.HOVERING, [])
    assert out.command.action is A.FLY


# -- the failsafe ladder: mocap loss, battery ------------------------------------------------------
def test_mocap_loss_coasts_then_hovers_then_lands() -> None:
    """coast_s 0.5: fly on predictions, then hover; still lost 3 s after the last pose: land."""
    sup = make(max_coast_s=0.5, lost_land_s=3.0)
    t0 = airborne(sup)
    sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, [])
    acts = {dt: sup.step(t0 + 0.1 + dt, est(t0 + 0.1 + dt, t_pose=t0 + 0.1), M.FLYING,
                         []).command.action for dt in (0.4, 0.6, 2.0, 2.9)}
    assert acts == {0.4: A.FLY, 0.6: A.HOVER, 2.0: A.HOVER, 2.9: A.HOVER}
    assert sup.phase is Phase.MISSION
    sup.step(t0 + 3.2, est(t0 + 3.2, t_pose=t0 + 0.1), M.HOVERING, [])
    assert sup.phase is Phase.LANDING and sup.reason is ExitReason.TRACKING_LOST
    assert sup.step(t0 + 3.3, None, M.HOVERING, []).command.action is A.LAND


def test_mocap_back_before_the_landing_resumes_the_mission() -> None:
    sup = make(max_coast_s=0.5, lost_land_s=3.0)
    t0 = airborne(sup)
    sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, [])
    assert sup.step(t0 + 2.0, est(t0 + 2.0, t_pose=t0 + 0.1), M.FLYING,
                    []).command.action is A.HOVER
    assert sup.step(t0 + 2.5, est(t0 + 2.5), M.HOVERING, []).command.action is A.FLY
    sup.step(t0 + 5.0, est(t0 + 5.0), M.FLYING, [])
    assert sup.phase is Phase.MISSION and sup.reason is None


def test_a_prediction_too_uncertain_hovers_early() -> None:
    sup = make(max_coast_s=3.0, coast_sigma_max_m=0.1)
    t0 = airborne(sup)
    sure = dataclasses.replace(est(t0 + 0.2, t_pose=t0 + 0.1), var_p_m2=(0.05**2,) * 3)
    unsure = dataclasses.replace(est(t0 + 0.3, t_pose=t0 + 0.1), var_p_m2=(0.2**2,) * 3)
    assert sup.step(t0 + 0.2, sure, M.FLYING, []).command.action is A.FLY
    assert sup.step(t0 + 0.3, unsure, M.FLYING, []).command.action is A.HOVER


def test_low_battery_warns_then_lands() -> None:
    sup = make(battery_warn_pct=20.0, battery_land_pct=10.0)
    t0 = airborne(sup)
    sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, [], battery_pct=50.0)
    sup.step(t0 + 0.2, est(t0 + 0.2), M.FLYING, [], battery_pct=19.0)
    sup.step(t0 + 0.3, est(t0 + 0.3), M.FLYING, [], battery_pct=18.0)
    warnings = [e.detail for e in sup.events if e.kind is EventKind.WARNING]
    assert warnings == ["battery low: 19 %"] and sup.phase is Phase.MISSION
    out = sup.step(t0 + 0.4, est(t0 + 0.4), M.FLYING, [], battery_pct=9.5)
    assert sup.phase is Phase.LANDING and sup.reason is ExitReason.BATTERY_LOW
    assert out.command.action is A.LAND


# -- the pilot -------------------------------------------------------------------------------------
def test_manual_mode_flies_the_pilots_stick_and_autonomous_resumes() -> None:
    from mocapnav.core.pilot import OperatorRequest as R
    from mocapnav.core.types import VelocityCommand

    sup = make()
    t0 = airborne(sup)
    sup.operator(t0 + 0.05, R.MANUAL)
    assert sup.manual
    sup.manual_twist_b = VelocityCommand((0.3, -0.2, 0.1), 0.5)
    out = sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, [])
    assert out.command.action is A.FLY and out.setpoint is None
    assert out.command.twist_b.v_b_mps == pytest.approx((0.3, -0.2, 0.1))
    assert out.command.twist_b.yaw_rate_radps == pytest.approx(0.5)
    sup.operator_connected = False                    # the joystick unplugged: hover
    assert sup.step(t0 + 0.2, est(t0 + 0.2), M.FLYING, []).command.action is A.HOVER
    sup.operator_connected = True
    sup.operator(t0 + 0.3, R.AUTONOMOUS)
    out = sup.step(t0 + 0.4, est(t0 + 0.4), M.FLYING, [])
    assert not sup.manual and out.setpoint is not None
    assert out.command.twist_b.v_b_mps[0] > 0.0       # toward the waypoint again
    modes = [e.detail for e in sup.events if e.kind is EventKind.CONTROL_MODE]
    assert modes == ["manual", "autonomous"]


def test_manual_mode_keeps_the_obstacle_field() -> None:
    from mocapnav.core.pilot import OperatorRequest as R
    from mocapnav.core.types import Obstacle, VelocityCommand

    sup = make()
    t0 = airborne(sup)
    sup.operator(t0, R.MANUAL)
    sup.manual_twist_b = VelocityCommand((0.5, 0.0, 0.0), 0.0)   # straight at a box 0.8 m ahead
    box = Obstacle("box", (0.8, 0.0), (0.4, 0.4))
    out = sup.step(t0 + 0.1, est(t0 + 0.1, (0.0, 0.0, 1.0)), M.FLYING, [box])
    assert out.command.twist_b.v_b_mps[0] < 0.5 and out.avoidance.weight > 0.0


def test_pilot_requests_land_and_stop() -> None:
    from mocapnav.core.pilot import OperatorRequest as R

    sup = make()
    t0 = airborne(sup)
    sup.operator(t0, R.LAND)
    assert sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, []).command.action is A.LAND
    assert sup.reason is ExitReason.OPERATOR_LAND
    sup2 = make()
    t1 = airborne(sup2)
    sup2.operator(t1, R.EMERGENCY)
    assert sup2.step(t1 + 0.1, est(t1 + 0.1), M.FLYING, []).command.action is A.EMERGENCY
    assert sup2.done and sup2.reason is ExitReason.OPERATOR_STOP


def test_a_geofence_breach_hovers_then_lands() -> None:
    """Past a wall by more than breach_m (wind, a pilot pushed by an obstacle): one hover
    command, then the landing, reason geofence_breach; the message names the wall."""
    from mocapnav.core.geofence import Geofence, GeofenceParams

    sup = make()
    sup.geofence = Geofence(GeofenceParams(y_max_m=1.0))
    t0 = airborne(sup)
    assert sup.step(t0 + 0.1, est(t0 + 0.1, (0.0, 1.05, 1.0)), M.FLYING,
                    []).command.action is A.FLY                  # 5 cm past: not yet
    out = sup.step(t0 + 0.2, est(t0 + 0.2, (0.0, 1.2, 1.0)), M.FLYING, [])
    assert out.command.action is A.HOVER
    assert sup.phase is Phase.LANDING and sup.reason is ExitReason.GEOFENCE_BREACH
    fence = [e.detail for e in sup.events if e.kind is EventKind.GEOFENCE]
    assert len(fence) == 1 and "y_max_m" in fence[0]
    assert sup.step(t0 + 0.3, est(t0 + 0.3, (0.0, 1.2, 1.0)), M.FLYING,
                    []).command.action is A.LAND


def test_the_fence_cuts_outward_commands_near_a_wall() -> None:
    from mocapnav.core.geofence import Geofence, GeofenceParams

    sup = make(waypoints=[Waypoint((0.0, 3.0, 1.0))])            # a goal beyond the wall
    sup.geofence = Geofence(GeofenceParams(y_max_m=1.0))
    t0 = airborne(sup)
    out = sup.step(t0 + 0.1, est(t0 + 0.1, (0.0, 0.85, 1.0)), M.FLYING, [])
    assert out.command.twist_b.v_b_mps[1] <= 0.0                 # nothing further out (+y)


# -- a vehicle reset mid-mission (issue 16, finding 1) ------------------------------------------
@pytest.mark.parametrize("on_finish", ["land", "hover"])
def test_a_vehicle_that_reports_landed_mid_mission_ends_it_without_a_take_off(
        on_finish: str) -> None:
    """A reset, a fresh boot or the vehicle's own landing: the mission ends (vehicle_reset),
    and nothing but IDLE goes out; no TAKEOFF outside the take-off phase."""
    sup = make(on_finish=on_finish)
    t0 = airborne(sup)
    if on_finish == "hover":
        sup.step(t0 + 0.1, est(t0 + 0.1, WP), M.HOVERING, [])   # finished: holding
        assert sup.phase is Phase.HOLD
    actions = [sup.step(t, est(t), M.LANDED, []).command.action for t in (t0 + 0.5, t0 + 0.6)]
    assert sup.done and sup.reason is ExitReason.VEHICLE_RESET
    assert actions == [A.IDLE, A.IDLE]
    assert "reset" in (sup.problem or "")


@pytest.mark.parametrize("how", ["lifted", "silent"])
def test_a_vehicle_reset_during_the_take_off_is_never_taken_off_again(how: str) -> None:
    """After the take-off command: the vehicle reported in the air ("lifted"), or its link
    reported it disconnected ("silent", a reboot shorter than the link-loss timeout), then it
    reports landed: a reset. The flight ends as vehicle_reset; no TAKEOFF goes out again."""
    sup = make()
    sup.step(1.0, est(1.0), M.LANDED, [])
    assert sup.step(1.1, est(1.1), M.LANDED, []).command.action is A.TAKEOFF
    if how == "lifted":
        sup.step(1.5, est(1.5), M.TAKING_OFF, [])
    else:
        sup.vehicle_silent()
    actions = [sup.step(t, est(t), M.LANDED, []).command.action for t in (2.0, 2.5, 3.5)]
    assert A.TAKEOFF not in actions and sup.done
    assert sup.reason is ExitReason.VEHICLE_RESET and "during the take-off" in sup.problem


def test_a_link_error_in_the_take_off_makes_its_landed_a_failed_take_off_not_a_reset() -> None:
    """A MAVLink link reports TAKING_OFF through its sequence and landed when the vehicle
    refused to arm; it also reports the error (Supervisor.link_failed): the take-off goes on
    to its timeout and ends takeoff_failed, not vehicle_reset. A link error before the
    take-off phase is not the take-off's: a reset after it is still one."""
    sup = make(takeoff_s=2.0)
    sup.step(1.0, est(1.0), M.LANDED, [])
    sup.step(1.1, est(1.1), M.TAKING_OFF, [])
    sup.link_failed()
    for t in (1.5, 2.0, 2.5):
        sup.step(t, est(t), M.LANDED, [])
    assert sup.reason is not ExitReason.VEHICLE_RESET
    sup.step(3.5, est(3.5), M.LANDED, [])
    assert sup.reason is ExitReason.TAKEOFF_FAILED

    sup = make()
    sup.link_failed()                                 # in WAIT_POSE: not the take-off's
    sup.step(1.0, est(1.0), M.LANDED, [])
    sup.step(1.1, est(1.1), M.TAKING_OFF, [])
    sup.step(1.5, est(1.5), M.LANDED, [])
    assert sup.reason is ExitReason.VEHICLE_RESET


def test_the_controller_acts_on_the_lead_estimate_of_the_same_instant_only() -> None:
    """``Supervisor.lead`` (the latency compensation's prediction) is what the PIDs act on
    when it is of the estimate's own time; one of another time is ignored."""
    def first_command(lead_p, lead_dt: float) -> tuple[float, float, float]:
        sup = make()
        t0 = airborne(sup)
        e = est(t0 + 0.1)
        sup.lead = None if lead_p is None else est(e.t_s + lead_dt, lead_p)
        return sup.step(e.t_s, e, M.HOVERING, []).command.twist_b.v_b_mps

    plain = first_command(None, 0.0)
    ahead = first_command((0.9, 0.0, 1.0), 0.0)       # predicted 0.1 m from the waypoint
    assert ahead[0] < plain[0] - 0.05
    assert first_command((0.9, 0.0, 1.0), 0.05) == plain


def test_landed_reports_before_the_lift_off_are_the_take_off_still_on_its_way() -> None:
    """No air report yet and the link never silent: landed is the take-off not yet acted on;
    a disconnection before the take-off phase is not counted."""
    sup = make()
    sup.vehicle_silent()                              # in WAIT_POSE: not the take-off's
    sup.step(1.0, est(1.0), M.LANDED, [])
    for t in (1.1, 1.5, 2.0):
        assert sup.step(t, est(t), M.LANDED, []).command.action is A.TAKEOFF
    assert sup.phase is Phase.TAKEOFF


def test_the_vehicles_own_failsafe_mid_mission_lands_with_its_own_reason() -> None:
    """The vehicle left OFFBOARD for AUTO.LAND on its own (the link says so, not a reset):
    the mission ends at once (a landing is asked), reason vehicle_failsafe naming what it
    did; it ends once the vehicle reports landed."""
    sup = make()
    t0 = airborne(sup)
    what = "left OFFBOARD for AUTO.LAND"
    out = sup.step(t0 + 0.1, est(t0 + 0.1), M.LANDING, [], failsafe=what)
    assert out.command.action is A.LAND and sup.phase is Phase.LANDING
    assert sup.reason is ExitReason.VEHICLE_FAILSAFE
    assert sup.problem == ("vehicle failsafe: the vehicle left OFFBOARD for AUTO.LAND on its "
                           "own: the mission ends, landing")
    assert sup.step(t0 + 0.2, est(t0 + 0.2), M.LANDING, [], failsafe=what).command.action \
        is A.LAND
    sup.step(t0 + 0.3, est(t0 + 0.3), M.LANDED, [], failsafe=what)
    assert sup.done and sup.reason is ExitReason.VEHICLE_FAILSAFE


def test_a_vehicle_that_landed_itself_ends_vehicle_failsafe_not_reset() -> None:
    sup = make()
    t0 = airborne(sup)
    sup.step(t0 + 0.5, est(t0 + 0.5), M.LANDED, [], failsafe="landed itself")
    assert sup.reason is ExitReason.VEHICLE_FAILSAFE
    assert sup.problem is not None and "the vehicle landed itself:" in sup.problem


def test_landed_during_the_take_off_is_not_a_reset() -> None:
    sup = make()
    sup.step(0.0, est(0.0), M.LANDED, [])
    assert sup.step(0.1, est(0.1), M.LANDED, []).command.action is A.TAKEOFF
    assert sup.phase is Phase.TAKEOFF and sup.reason is None


# -- an abort or an emergency stop while the link is down (issue 16, finding 3) ----------------
@pytest.mark.parametrize(("ask", "action", "reason"), [
    ("abort", A.LAND, ExitReason.INTERRUPTED),
    ("emergency", A.EMERGENCY, ExitReason.INTERRUPTED),
    ("pilot_stop", A.EMERGENCY, ExitReason.OPERATOR_STOP),
])
def test_a_stop_asked_while_the_link_is_down_is_queued_not_dropped(ask: str, action, reason
                                                                   ) -> None:
    """Ctrl-C (land), a second Ctrl-C or the pilot's button (emergency) with the link down:
    the command to send is the landing or the motor cut from that step on, never a hover; it is
    still the command when the link answers."""
    from mocapnav.core.pilot import OperatorRequest

    sup = make(link_lost_end_s=10.0, land_retry_s=20.0)
    t0 = airborne(sup)
    assert sup.step(t0 + 1.0, est(t0 + 1.0), M.FLYING, [], link_up=False).command.action is A.HOVER
    if ask == "abort":
        sup.request_abort()
    elif ask == "emergency":
        sup.request_emergency()
    else:
        sup.operator(t0 + 1.2, OperatorRequest.EMERGENCY)
    for t in (t0 + 1.5, t0 + 5.0, t0 + 12.0):              # past link_lost_end_s too
        assert sup.step(t, est(t), M.FLYING, [], link_up=False).command.action is action
        assert not sup.done
    assert any("queued" in e.detail for e in sup.events)
    out = sup.step(t0 + 13.0, est(t0 + 13.0), M.FLYING, [], link_up=True)   # it answers
    assert out.command.action is action and sup.reason is reason
    if action is A.LAND:
        assert sup.phase is Phase.LANDING
        assert sup.step(t0 + 14.0, est(t0 + 14.0), M.LANDED, []).command.action is A.IDLE
    assert sup.done and not sup.unconfirmed


def test_the_link_down_past_its_end_lands_and_gives_up_unconfirmed_after_the_retry() -> None:
    sup = make(link_lost_end_s=2.0, land_retry_s=3.0)
    t0 = airborne(sup)
    acts = [sup.step(t, est(t), M.FLYING, [], link_up=False).command.action
            for t in (t0 + 1.0, t0 + 2.5, t0 + 3.5, t0 + 3.6)]
    assert acts == [A.HOVER, A.HOVER, A.LAND, A.LAND]
    assert sup.phase is Phase.LANDING and sup.reason is ExitReason.LINK_LOST
    sup.step(t0 + 6.0, est(t0 + 6.0), M.FLYING, [], link_up=False)
    assert not sup.done                                   # queued 3.5, retry until 6.5
    sup.step(t0 + 6.6, est(t0 + 6.6), M.FLYING, [], link_up=False)
    assert sup.done and sup.unconfirmed and "could not be confirmed" in (sup.problem or "")


def test_the_horizontal_integrals_hold_while_the_field_steers() -> None:
    """An obstacle pushing the drone off its setpoint is an error wanted, not a bias to
    learn: after a step the field steered, the x and y integrals do not move; z's does."""
    from mocapnav.core.types import Obstacle

    box = Obstacle("box", (0.0, 0.0), (0.4, 0.4))
    sup = make(waypoints=(Waypoint((0.9, -2.0, 1.0), 0.0),))
    p = (0.65, 0.1, 0.9)                          # 0.15 m off the box, 0.1 m low
    for t, mode in ((0.0, M.LANDED), (0.1, M.TAKING_OFF), (0.2, M.HOVERING)):
        sup.step(t, est(t, p), mode, [box])
    out = sup.step(0.3, est(0.3, p), M.FLYING, [box])
    assert out.avoidance is not None and out.avoidance.steered
    held = (sup.controller.x.integral, sup.controller.y.integral, sup.controller.z.integral)
    sup.step(0.35, est(0.35, p), M.FLYING, [box])
    c = sup.controller
    assert (c.x.integral, c.y.integral) == held[:2]
    assert c.z.integral != held[2]
