"""Tests that kill the mutants mutmut left alive in core/supervisor.py (bench/mutation.py group
supervisor; docs/safety.md, "Mutation testing"): the reason kept when the end cannot be
confirmed, the command and the message of each early end, the landing's clock after an
outage, the pilot's stick goal and the field without a route in manual flight."""

from __future__ import annotations

import math

import pytest

from mocapnav.core.avoidance import AvoidanceParams, PotentialField
from mocapnav.core.navigator import Navigator, Tolerance, Waypoint
from mocapnav.core.pid import PidGains, PositionController
from mocapnav.core.pilot import OperatorRequest
from mocapnav.core.preflight import PreflightParams
from mocapnav.core.supervisor import (
    EventKind,
    ExitReason,
    OnFinish,
    Phase,
    Supervisor,
    Timeouts,
    stick_goal_w_m,
    vehicle_own_end,
)
from mocapnav.core.types import DroneMode, Estimate, LinkAction, Obstacle, VelocityCommand

M = DroneMode
A = LinkAction
WP = (1.0, 0.0, 1.0)
FAR = (-1.0, 0.0, 1.0)


def est(t: float, p=FAR, yaw: float = 0.0, v=(0.0, 0.0, 0.0)) -> Estimate:
    """A measured estimate at ``t`` (world frame, metres, radians, m/s)."""
    return Estimate(t, tuple(p), yaw, tuple(v), 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0,
                    coasting=False, t_pose_s=t)


def make(preflight: PreflightParams | None = None, on_finish: str = "land",
         **timeouts: float) -> Supervisor:
    lin = PidGains(kp=1.0, ki=0.1, kd=0.0, i_max=0.1, out_max=0.5)
    ctl = PositionController(lin, lin, lin, PidGains(1.5, 0.0, 0.0, 0.1, 1.0))
    return Supervisor(Navigator([Waypoint(WP, 0.0)], Tolerance()), ctl,
                      PotentialField(AvoidanceParams()), Timeouts(**timeouts),
                      OnFinish(on_finish), preflight=preflight)


def airborne(sup: Supervisor, t0: float = 0.0) -> float:
    """WAIT_POSE -> TAKEOFF -> MISSION; returns the mission's start."""
    sup.step(t0, est(t0), M.LANDED, [])
    sup.step(t0 + 0.1, est(t0 + 0.1), M.TAKING_OFF, [])
    sup.step(t0 + 0.2, est(t0 + 0.2), M.HOVERING, [])
    assert sup.phase is Phase.MISSION
    return t0 + 0.2


def warnings(sup: Supervisor) -> list[str]:
    return [e.detail for e in sup.events if e.kind is EventKind.WARNING]


# -- an end that cannot be confirmed keeps the reason given first ------------------------------
def test_a_landing_after_the_mission_timeout_that_times_out_keeps_the_reason_timeout() -> None:
    """The mission timed out (reason timeout), then the landing was never confirmed: the end
    is unconfirmed and still says timeout, the first reason (not landing_timeout)."""
    sup = make(mission_s=5.0, landing_s=3.0)
    t0 = airborne(sup)
    assert sup.step(t0 + 5.5, est(t0 + 5.5), M.FLYING, []).command.action is A.LAND
    assert sup.reason is ExitReason.TIMEOUT
    sup.step(t0 + 9.0, est(t0 + 9.0), M.FLYING, [])              # 3.5 s into the landing
    assert sup.done and sup.unconfirmed
    assert sup.reason is ExitReason.TIMEOUT


def test_a_stop_never_heard_on_a_lost_link_ends_unconfirmed_with_the_stops_reason() -> None:
    """Ctrl-C with the link down and the vehicle never answering: after the retry the flight
    ends unconfirmed, reason interrupted (the stop's), not link_lost."""
    sup = make(link_lost_end_s=10.0, land_retry_s=2.0)
    t0 = airborne(sup)
    sup.step(t0 + 0.5, est(t0 + 0.5), M.FLYING, [], link_up=False)
    sup.request_abort(ExitReason.INTERRUPTED)
    for t in (t0 + 1.0, t0 + 2.0, t0 + 3.1):
        sup.step(t, est(t), M.FLYING, [], link_up=False)
    assert sup.done and sup.unconfirmed and sup.reason is ExitReason.INTERRUPTED


def test_an_emergency_never_heard_on_a_lost_link_ends_unconfirmed_link_lost() -> None:
    """A motor cut queued on a lost link (no landing asked, so no reason yet) and never heard:
    the end is unconfirmed, reason link_lost, and the message says so."""
    sup = make(link_lost_end_s=10.0, land_retry_s=2.0)
    t0 = airborne(sup)
    sup.step(t0 + 0.5, est(t0 + 0.5), M.FLYING, [], link_up=False)
    sup.request_emergency()
    for t in (t0 + 1.0, t0 + 2.0, t0 + 3.1):
        assert sup.step(t, est(t), M.FLYING, [], link_up=False).command.action is A.EMERGENCY
    assert sup.done and sup.unconfirmed and sup.reason is ExitReason.LINK_LOST
    assert sup.problem is not None and warnings(sup)[-1] == sup.problem


def test_a_preflight_failure_is_confirmed_idle_and_says_why() -> None:
    """A check failed on the ground: nothing flew, so nothing is unconfirmed; the command is
    IDLE and the warning is the problem."""
    sup = make(preflight=PreflightParams(window_s=0.5))
    out = None
    for k in range(30):                      # 40 Hz for 0.75 s, 1.5 m up: not on the floor
        t = 0.025 * k
        out = sup.step(t, est(t, (0.0, 0.0, 1.5)), M.LANDED, [])
        if sup.done:
            break                            # out: the failing step's own command
    assert sup.done and sup.reason is ExitReason.PREFLIGHT_FAILED
    assert sup.unconfirmed is False
    assert out is not None and out.command.action is A.IDLE
    assert sup.problem is not None and sup.problem.startswith("preflight: the drone's height")
    assert warnings(sup) == [sup.problem]


# -- a check failed in the air: hover now, with the problem as the warning --------------------
def test_a_climb_off_the_up_axis_hovers_and_warns_with_the_problem() -> None:
    sup = make(preflight=PreflightParams(window_s=0.5))
    t = 0.0
    while sup.phase is Phase.WAIT_POSE:      # 40 Hz at rest on the floor: the gate passes
        sup.step(t, est(t, (0.0, 0.0, 0.0)), M.LANDED, [])
        t += 0.025
    assert sup.phase is Phase.TAKEOFF
    sup.step(t, est(t, (0.0, 0.0, 0.0)), M.TAKING_OFF, [])
    out = sup.step(t + 0.1, est(t + 0.1, (0.4, 0.0, 0.05)), M.TAKING_OFF, [])   # along +x
    assert out.command.action is A.HOVER
    assert sup.reason is ExitReason.UP_AXIS_MISMATCH and sup.phase is Phase.LANDING
    assert sup.problem is not None and "+x" in sup.problem
    assert warnings(sup) == [sup.problem]


def test_a_reset_mid_mission_says_so_in_full() -> None:
    reason, problem = vehicle_own_end(None)
    assert reason is ExitReason.VEHICLE_RESET
    assert problem == ("the vehicle reports landed mid-mission (a reset, a fresh boot or its "
                       "own landing): the mission ends, no new take-off")


# -- the landing's clock after the link came back ----------------------------------------------
def test_the_landing_is_timed_from_when_the_link_came_back() -> None:
    """A landing asked, then the link lost longer than landing_s: once the vehicle answers
    the landing gets its landing_s afresh (it could not be heard before), not a timeout at
    once."""
    sup = make(landing_s=3.0, link_lost_end_s=10.0, land_retry_s=30.0)
    t0 = airborne(sup)
    sup.request_abort()
    assert sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, []).command.action is A.LAND
    for t in (t0 + 1.0, t0 + 5.0, t0 + 8.0):
        assert sup.step(t, est(t), M.FLYING, [], link_up=False).command.action is A.LAND
    out = sup.step(t0 + 8.5, est(t0 + 8.5), M.FLYING, [])          # it answers
    assert out.command.action is A.LAND and not sup.done
    assert sup.step(t0 + 11.0, est(t0 + 11.0), M.LANDING, []).command.action is A.LAND
    assert not sup.done                                             # 2.5 s of its 3 s
    sup.step(t0 + 11.6, est(t0 + 11.6), M.LANDING, [])
    assert sup.done and sup.unconfirmed                             # 3.1 s: timed out


def test_a_take_off_is_not_timed_afresh_when_the_link_comes_back() -> None:
    """Only the landing's clock restarts after an outage: a take-off lost for a while still
    fails after takeoff_s from its start."""
    sup = make(takeoff_s=5.0, link_lost_end_s=30.0)
    sup.step(0.0, est(0.0), M.LANDED, [])
    assert sup.phase is Phase.TAKEOFF
    sup.step(1.0, est(1.0), M.TAKING_OFF, [], link_up=False)
    sup.step(4.0, est(4.0), M.TAKING_OFF, [])                     # back, still climbing
    sup.step(5.5, est(5.5), M.TAKING_OFF, [])
    assert sup.phase is Phase.LANDING and sup.reason is ExitReason.TAKEOFF_FAILED


# -- the hold's end ----------------------------------------------------------------------------
def test_the_hold_ends_at_hold_s_with_its_time() -> None:
    sup = make(on_finish="hover", hold_s=2.0)
    t0 = airborne(sup)
    sup.step(t0 + 0.1, est(t0 + 0.1, WP), M.HOVERING, [])
    assert sup.phase is Phase.HOLD
    out = sup.step(t0 + 2.2, est(t0 + 2.2, WP), M.HOVERING, [])
    assert sup.done and sup.t_end_s == pytest.approx(t0 + 2.2)
    assert out.command.action is A.HOVER
    assert sup.flown_s(t0 + 99.0) == pytest.approx(t0 + 2.2)


# -- manual flight: where the stick points, and no route around what is in the way -------------
@pytest.mark.parametrize(("v_b", "yaw", "goal"), [
    ((0.6, 0.0, 0.8), 0.0, (2.0, -1.0, 1.0)),          # a climb does not count: 1 m ahead
    ((0.0, 0.3, -0.5), 0.0, (1.0, 0.0, 1.0)),           # left, descending: 1 m left
    ((0.3, 0.0, 0.0), math.pi / 2, (1.0, 0.0, 1.0)),    # forward, yawed to +y
    ((1e-6, 0.0, 0.0), 0.0, (2.0, -1.0, 1.0)),          # 1e-6 m/s is a direction already
    ((0.0, 0.0, 0.5), 0.0, (1.0, -1.0, 1.0)),           # centred (a climb only): the drone
])
def test_the_stick_goal_is_a_metre_along_the_sticks_horizontal_direction(
        v_b: tuple[float, float, float], yaw: float, goal: tuple[float, float, float]) -> None:
    e = est(0.0, (1.0, -1.0, 1.0), yaw)
    assert stick_goal_w_m(e, VelocityCommand(v_b, 0.0)) == pytest.approx(goal, abs=1e-9)


def test_the_pilots_stick_at_a_box_is_held_back_not_routed_around_it() -> None:
    """In manual flight the field repels but plans no route to the stick's goal: straight at
    a box the drone is held back, not sent sideways round it (the pilot steers)."""
    sup = make()
    t0 = airborne(sup)
    sup.operator(t0, OperatorRequest.MANUAL)
    sup.manual_twist_b = VelocityCommand((0.5, 0.0, 0.0), 0.0)
    box = Obstacle("box", (0.6, 0.0), (0.3, 0.3))
    out = sup.step(t0 + 0.1, est(t0 + 0.1, (0.0, 0.0, 1.0)), M.FLYING, [box])
    assert out.avoidance is not None and out.avoidance.route_w_m == ()
    assert out.command.twist_b.v_b_mps[1] == 0.0 and out.command.twist_b.v_b_mps[0] < 0.0


# -- the pilot's requests, each an event with its time ------------------------------------------
def test_every_pilot_request_is_an_event_at_its_time() -> None:
    from mocapnav.core.events import Event

    R = OperatorRequest
    sup = make()
    sup.takeoff_on_request = True
    sup.operator(0.5, R.MANUAL)                      # on the ground: refused
    sup.operator(0.6, R.TAKEOFF)
    assert sup._takeoff_requested
    sup.step(0.7, est(0.7), M.LANDED, [])
    sup.step(0.8, est(0.8), M.HOVERING, [])
    assert sup.phase is Phase.MISSION
    sup.operator(1.0, R.MANUAL)
    sup.operator(1.1, R.MANUAL)                      # already manual: refused, said so
    sup.operator(1.2, R.AUTONOMOUS)
    sup.operator(1.3, R.AUTONOMOUS)                  # already autonomous: nothing
    sup.operator(1.4, R.LAND)
    sup.operator(1.5, R.EMERGENCY)
    mine = [e for e in sup.events if e.kind in (EventKind.OPERATOR, EventKind.CONTROL_MODE)]
    assert mine == [
        Event(0.5, EventKind.OPERATOR, "manual refused in phase wait_pose"),
        Event(0.6, EventKind.OPERATOR, "take off"),
        Event(1.0, EventKind.CONTROL_MODE, "manual"),
        Event(1.1, EventKind.OPERATOR, "manual refused in phase mission"),
        Event(1.2, EventKind.CONTROL_MODE, "autonomous"),
        Event(1.4, EventKind.OPERATOR, "land"),
        Event(1.5, EventKind.OPERATOR, "emergency stop"),
    ]
    assert sup._abort is ExitReason.OPERATOR_LAND and sup._emergency is ExitReason.OPERATOR_STOP


def test_a_drone_ready_for_the_pilots_take_off_is_kept_idle_until_then() -> None:
    sup = make()
    sup.takeoff_on_request = True
    for t in (0.0, 0.1, 30.0):                       # no time limit on the pilot
        out = sup.step(t, est(t), M.LANDED, [])
        assert out.command.action is A.IDLE and sup.phase is Phase.WAIT_POSE
    sup.operator(30.1, OperatorRequest.TAKEOFF)
    sup.step(30.2, est(30.2), M.LANDED, [])
    assert sup.phase is Phase.TAKEOFF


def test_the_phases_entered_on_their_own_carry_no_detail() -> None:
    """A take-off and a mission are entered without a detail; a landing names its reason."""
    sup = make()
    t0 = airborne(sup)
    sup.request_abort()
    sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, [])
    details = [(e.phase, e.detail) for e in sup.events if e.kind is EventKind.PHASE]
    assert details == [(Phase.TAKEOFF, ""), (Phase.MISSION, ""), (Phase.LANDING, "interrupted")]


def test_a_vehicle_in_emergency_ends_the_flight_at_that_step() -> None:
    sup = make()
    t0 = airborne(sup)
    out = sup.step(t0 + 0.5, est(t0 + 0.5), M.EMERGENCY, [])
    assert out.command.action is A.IDLE
    assert sup.done and sup.reason is ExitReason.EMERGENCY
    assert sup.t_end_s == pytest.approx(t0 + 0.5)


def test_a_vehicle_in_emergency_before_the_take_off_is_left_to_the_gate() -> None:
    """Still waiting on the ground, an emergency report is the vehicle's state before arming
    (an AR.Drone not yet reset): the flight does not end on it."""
    sup = make()
    out = sup.step(0.0, None, M.EMERGENCY, [])
    assert out.command.action is A.IDLE and sup.phase is Phase.WAIT_POSE and sup.reason is None


def test_an_emergency_stop_is_a_warning_at_its_step() -> None:
    sup = make()
    t0 = airborne(sup)
    sup.request_emergency()
    assert sup.step(t0 + 0.3, est(t0 + 0.3), M.FLYING, []).command.action is A.EMERGENCY
    stops = [e for e in sup.events if e.kind is EventKind.WARNING]
    assert [(e.t_s, e.detail) for e in stops] == [(t0 + 0.3, "emergency stop requested")]
    assert sup.t_end_s == pytest.approx(t0 + 0.3)


# -- the times and details of the ends (mutants mutmut cut off under load, read and killed) ----
def test_the_end_says_its_reason_in_the_done_phase() -> None:
    sup = make()
    t0 = airborne(sup)
    sup.request_abort()
    sup.step(t0 + 0.1, est(t0 + 0.1), M.FLYING, [])
    sup.step(t0 + 0.5, est(t0 + 0.5), M.LANDED, [])
    done = [e for e in sup.events if e.phase is Phase.DONE]
    assert [(e.t_s, e.detail) for e in done] == [(t0 + 0.5, "interrupted")]


def test_no_pose_ends_at_its_step() -> None:
    sup = make(first_pose_s=2.0)
    sup.step(0.0, None, M.LANDED, [])
    sup.step(2.5, None, M.LANDED, [])
    assert sup.reason is ExitReason.NO_POSE and sup.t_end_s == 2.5


def test_the_mission_timeout_is_an_event_at_its_step_naming_the_limit() -> None:
    sup = make(mission_s=5.0)
    t0 = airborne(sup)
    assert sup.step(t0 + 5.0, est(t0 + 5.0), M.FLYING, []).command.action is A.FLY   # on it
    sup.step(t0 + 5.5, est(t0 + 5.5), M.FLYING, [])
    timeouts = [(e.t_s, e.detail) for e in sup.events if e.kind is EventKind.TIMEOUT]
    assert timeouts == [(t0 + 5.5, "5.0 s")]


def test_a_late_start_counts_the_mission_and_take_off_from_their_own_start() -> None:
    """A flight whose first pose comes at 100 s: the take-off (15 s) and the mission (20 s)
    are timed from when each began, not from the clock's zero."""
    sup = make(mission_s=20.0, takeoff_s=15.0, first_pose_s=200.0)
    sup.step(100.0, est(100.0), M.LANDED, [])
    assert sup.step(100.5, est(100.5), M.TAKING_OFF, []).command.action is A.TAKEOFF
    sup.step(101.0, est(101.0), M.HOVERING, [])
    assert sup.phase is Phase.MISSION
    assert sup.step(102.0, est(102.0), M.FLYING, []).command.action is A.FLY


def test_a_completed_mission_whose_landing_times_out_says_landing_timeout() -> None:
    sup = make(landing_s=3.0)
    t0 = airborne(sup)
    sup.step(t0 + 0.1, est(t0 + 0.1, WP), M.HOVERING, [])
    assert sup.phase is Phase.LANDING and sup.reason is ExitReason.COMPLETED
    landing_s = sup._t_phase_s
    sup.step(landing_s + 3.0, est(landing_s + 3.0, WP), M.HOVERING, [])
    assert not sup.done                                  # exactly landing_s: not yet
    sup.step(landing_s + 3.5, est(landing_s + 3.5, WP), M.HOVERING, [])
    assert sup.done and sup.unconfirmed and sup.reason is ExitReason.LANDING_TIMEOUT
    assert sup.t_end_s == landing_s + 3.5


def test_a_geofence_breach_is_an_event_at_its_step() -> None:
    from mocapnav.core.geofence import Geofence, GeofenceParams

    sup = make()
    sup.geofence = Geofence(GeofenceParams(y_max_m=1.0))
    t0 = airborne(sup)
    sup.step(t0 + 0.2, est(t0 + 0.2, (0.0, 1.2, 1.0)), M.FLYING, [])
    assert [e.t_s for e in sup.events if e.kind is EventKind.GEOFENCE] == [t0 + 0.2]


def test_the_ground_gate_judges_the_fence_and_the_battery_the_supervisor_hears() -> None:
    from mocapnav.core.geofence import Geofence, GeofenceParams

    for fence, battery, said in ((Geofence(GeofenceParams(x_max_m=1.0)), None, "geofence"),
                                 (None, 10.0, "battery at 10 %")):
        sup = make(preflight=PreflightParams(window_s=0.5))
        sup.geofence = fence
        for k in range(30):
            t = 0.025 * k
            sup.step(t, est(t, (2.0, 0.0, 0.0)), M.LANDED, [], battery_pct=battery)
        assert sup.reason is ExitReason.PREFLIGHT_FAILED and said in (sup.problem or "")


def test_tracking_regained_is_an_event_at_its_step() -> None:
    sup = make()
    t0 = airborne(sup)
    sup.step(t0 + 1.0, est(t0 + 1.0), M.FLYING, [])
    e = est(t0 + 5.0)
    blind = Estimate(e.t_s, e.p_w_m, 0.0, e.v_w_mps, 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0,
                     coasting=True, t_pose_s=t0 + 1.0)        # 4 s on predictions: blind
    assert sup.step(t0 + 5.0, blind, M.FLYING, []).command.action is A.HOVER
    sup.step(t0 + 5.1, est(t0 + 5.1), M.FLYING, [])
    assert [ev.t_s for ev in sup.events if ev.kind is EventKind.TRACKING_REGAINED] == [t0 + 5.1]


def test_blind_for_exactly_lost_land_s_still_hovers() -> None:
    sup = make(max_coast_s=0.5, lost_land_s=2.0)
    airborne(sup)
    sup.step(1.0, est(1.0), M.FLYING, [])

    def predicted(t: float) -> Estimate:                 # from the pose of t = 1.0 s
        e = est(t)
        return Estimate(t, e.p_w_m, 0.0, e.v_w_mps, 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0,
                        coasting=True, t_pose_s=1.0)
    assert sup.step(2.0, predicted(2.0), M.FLYING, []).command.action is A.HOVER
    assert sup.step(3.0, predicted(3.0), M.FLYING, []).command.action is A.HOVER
    assert sup.phase is Phase.MISSION                     # blind 2.0 s: on the bound
    sup.step(3.25, predicted(3.25), M.FLYING, [])
    assert sup.phase is Phase.LANDING and sup.reason is ExitReason.TRACKING_LOST


def test_after_an_unheard_take_off_landed_counts_only_past_the_link_timeout() -> None:
    """A take-off sent, never heard airborne, then a stop: 'landed' may predate the take-off,
    so it ends the landing only once the link has been up longer than link_timeout_s."""
    sup = make(link_timeout_s=1.0)
    sup.step(0.0, est(0.0), M.LANDED, [])
    assert sup.step(0.5, est(0.5), M.LANDED, []).command.action is A.TAKEOFF
    sup.request_abort()
    sup.step(1.0, est(1.0), M.LANDED, [])
    assert sup.phase is Phase.LANDING
    assert sup.step(2.0, est(2.0), M.LANDED, []).command.action is A.LAND   # exactly 1.0 s
    sup.step(2.25, est(2.25), M.LANDED, [])
    assert sup.done and not sup.unconfirmed


# -- the heading check in the mission: not while the field steers, afresh after a coast -------
def _in_mission_with_preflight() -> tuple[Supervisor, float]:
    """Through the gate (at rest on the floor), a climb on +z, airborne: (sup, the time)."""
    sup = make(preflight=PreflightParams(window_s=0.5))
    t = 0.0
    while sup.phase is Phase.WAIT_POSE:
        sup.step(t, est(t, (0.0, 0.0, 0.0)), M.LANDED, [])
        t += 0.025
    for k in range(10):
        sup.step(t, est(t, (0.0, 0.0, 0.1 * k)), M.TAKING_OFF, [])
        t += 0.1
    sup.step(t, est(t, (0.0, 0.0, 1.0)), M.HOVERING, [])
    assert sup.phase is Phase.MISSION
    return sup, t + 0.1


def test_the_heading_check_does_not_judge_while_the_field_steers() -> None:
    """Routed round a box (the command mostly +y), the drone drifting -x: the field steers,
    so the move is not the command's and nothing is judged."""
    sup, t = _in_mission_with_preflight()
    box = Obstacle("box", (0.6, 0.0), (0.3, 0.3))
    for k in range(15):
        out = sup.step(t, est(t, (-0.05 * k, 0.0, 1.0)), M.FLYING, [box])
        assert out.avoidance is not None and out.avoidance.steered
        t += 0.1
    assert sup.phase is Phase.MISSION and sup.reason is None


def test_the_heading_check_judges_afresh_after_a_prediction() -> None:
    """Judged once on a good move toward the waypoint; then one predicted estimate (a frame
    missed) re-arms it, and the next move, the wrong way, is a heading mismatch."""
    sup, t = _in_mission_with_preflight()
    x = 0.0
    for _ in range(8):                                  # +x toward the waypoint: 0.4 m, fine
        sup.step(t, est(t, (x, 0.0, 1.0)), M.FLYING, [])
        x += 0.05
        t += 0.1
    assert sup._heading is not None and sup._heading.done and sup.reason is None
    e = est(t, (x, 0.0, 1.0))
    sup.step(t, Estimate(t, e.p_w_m, 0.0, e.v_w_mps, 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0,
                         coasting=True, t_pose_s=t - 0.1), M.FLYING, [])
    t += 0.1
    y = 0.0
    for _ in range(10):                                 # commanded +x, moving +y
        sup.step(t, est(t, (x, y, 1.0)), M.FLYING, [])
        y += 0.05
        t += 0.1
    assert sup.reason is ExitReason.HEADING_MISMATCH
