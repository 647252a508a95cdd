"""Routes around the obstacle map: the visibility-graph planner and the follower's re-planning,
hysteresis and corners; checked against Euclidean clearances computed independently."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mocapnav.core.avoidance import clearance_m
from mocapnav.core.geofence import GeofenceParams
from mocapnav.core.route import (
    BEAT_PAD_M,
    RouteFollower,
    RouteParams,
    beat_box,
    fence_room,
    on_beat,
    plan,
    planning_boxes,
    route_length,
    shortcut,
)
from mocapnav.core.types import Obstacle

P = RouteParams()
BOX = Obstacle("box", (0.0, 0.0), (0.4, 0.4))
START, GOAL = (0.0, -1.6), (0.0, 1.6)


def samples(start, route, step_m: float = 0.01):
    pts = [start, *route]
    for a, b in zip(pts, pts[1:]):
        n = max(1, math.ceil(math.dist(a, b) / step_m))
        for k in range(n + 1):
            yield (a[0] + (b[0] - a[0]) * k / n, a[1] + (b[1] - a[1]) * k / n)


def min_clearance(start, route, obstacles, hull=P.hull_radius_m) -> float:
    return min(clearance_m(x, y, ob, hull) for x, y in samples(start, route) for ob in obstacles)


def test_a_free_straight_line_is_the_route() -> None:
    assert plan(START, GOAL, planning_boxes([Obstacle("b", (2.0, 0.0), (0.4, 0.4))], P, 0.35)) \
        == [GOAL]


def test_a_box_dead_ahead_is_passed_at_the_planned_clearance() -> None:
    route = plan(START, GOAL, planning_boxes([BOX], P, 0.35))
    assert route is not None and len(route) == 3 and route[-1] == GOAL
    # around one side, by the two nodes of the rounded corners next to that side: the
    # polygon around each corner's quarter circle of 0.3 + 0.35 + the pad meets the side's
    # parallel at 0.2 + 0.66 out and 0.2 + 0.66 tan(22.5 deg) along (a bounding-box corner,
    # 0.2 + 0.66 along, made every such route longer)
    r = 0.3 + 0.35 + 0.01
    e, f = round(0.2 + r, 6), round(0.2 + r * math.tan(math.pi / 8), 6)
    assert {(round(abs(x), 6), round(y, 6)) for x, y in route[:2]} == {(e, -f), (e, f)}
    assert route[0][0] == pytest.approx(route[1][0])
    assert route_length(START, route) == pytest.approx(2 * math.hypot(e, 1.6 - f) + 2 * f)
    assert min_clearance(START, route, [BOX]) >= 0.35 - 1e-9


def test_no_route_out_of_an_enclosure() -> None:
    walls = [Obstacle(f"w{i}", c, s) for i, (c, s) in enumerate([
        ((0.0, 1.0), (2.4, 0.2)), ((0.0, -1.0), (2.4, 0.2)),
        ((1.0, 0.0), (0.2, 2.4)), ((-1.0, 0.0), (0.2, 2.4))])]
    assert plan((0.0, 0.0), (0.0, 2.5), planning_boxes(walls, P, 0.1)) is None


def test_the_room_keeps_corners_inside_the_fence() -> None:
    near_wall = Obstacle("b", (1.9, 0.0), (0.4, 0.4))
    free = plan((1.9, -1.6), (1.9, 1.6), planning_boxes([near_wall], P, 0.35))
    assert free is not None and max(x for x, _ in free) > 2.7      # the short way: by the wall
    room = fence_room(GeofenceParams())
    assert room == (-2.7, 2.7, -2.7, 2.7)
    inside = plan((1.9, -1.6), (1.9, 1.6), planning_boxes([near_wall], P, 0.35), room)
    assert inside is not None and all(x < 1.9 for x, _ in inside[:-1])
    assert fence_room(GeofenceParams(enabled=False)) is None


def test_a_start_closer_than_the_clearance_may_leave_but_not_go_deeper() -> None:
    start = (0.0, -0.6)                         # 0.1 m hull clearance to BOX's face at -0.2
    route = plan(start, GOAL, planning_boxes([BOX], P, 0.35))
    assert route is not None
    first = list(samples(start, route[:1]))
    assert min(clearance_m(x, y, BOX, 0.3) for x, y in first) >= 0.1 - 0.011


def test_a_walker_is_planned_around_as_the_box_it_sweeps() -> None:
    walker = Obstacle("w", (-1.0, 0.0), (0.4, 0.4), 0.0, (0.5, 0.0))
    (b,) = planning_boxes([walker], P, 0.35)
    # aligned with +x, 0.5 m/s x 3 s ahead: centre 0.75 m on, 0.75 m longer each way / 2
    assert (b.cx, b.cy, b.c, b.s) == pytest.approx((-0.25, 0.0, 1.0, 0.0))
    assert (b.hx, b.hy) == pytest.approx((0.2 + 0.75, 0.2))
    still = Obstacle("w", (-1.0, 0.0), (0.4, 0.4), 0.0, (0.01, 0.0))
    (s,) = planning_boxes([still], P, 0.35)
    assert (s.cx, s.hx) == (-1.0, 0.2)


boxes = st.lists(st.builds(
    lambda cx, cy, sx, sy, yaw: Obstacle("b", (cx, cy), (sx, sy), yaw),
    st.floats(-1.2, 1.2), st.floats(-0.9, 0.9), st.floats(0.1, 0.6), st.floats(0.1, 0.6),
    st.floats(-math.pi, math.pi)), min_size=1, max_size=5)


@given(boxes)
@settings(max_examples=150, deadline=None)
def test_every_route_keeps_the_clearance_it_was_planned_with(obstacles) -> None:
    assume(all(clearance_m(*q, ob, 0.3) > 0.4 for q in (START, GOAL) for ob in obstacles))
    route = plan(START, GOAL, planning_boxes(obstacles, P, 0.2))
    if route is None:
        return
    assert route[-1] == GOAL
    assert min_clearance(START, route, obstacles) >= 0.2 - 1e-6
    assert route_length(START, route) >= math.dist(START, GOAL) - 1e-9


def test_the_follower_steers_by_the_next_corner_and_passes_it() -> None:
    f = RouteFollower(P)
    carrot = f.update(0.0, START, GOAL, [BOX])
    assert carrot is not None and f.plans == 1 and carrot == f.route[0]
    # within reach_m of the corner it steers for the next one
    near = (carrot[0], carrot[1] - 0.5 * P.reach_m)
    nxt = f.update(0.01, near, GOAL, [BOX])
    assert nxt is not None and nxt != carrot and nxt[1] > carrot[1]
    # once the goal is in plain sight there is no route
    assert f.update(1.0, (carrot[0], 1.5), GOAL, [BOX]) is None


def test_the_follower_replans_at_its_period_and_keeps_its_side() -> None:
    f = RouteFollower(P)
    first = f.update(0.0, START, GOAL, [BOX])
    assert first is not None
    side = math.copysign(1.0, first[0])
    # the drone drifts toward the other side, where a route would now be a little shorter:
    # hysteresis keeps the side chosen (switch_m)
    t = 0.0
    for k in range(1, 40):
        t = k * 0.05
        carrot = f.update(t, (-side * 0.05, -1.6 + 0.005 * k), GOAL, [BOX])
        assert carrot is not None and math.copysign(1.0, carrot[0]) == side
    assert f.plans == 1


def test_a_corner_the_drone_was_pushed_past_is_left_out_at_the_next_plan() -> None:
    """Pushed 0.2 m out past the first corner (beyond reach_m, so it is not passed): the
    route planned from there goes straight to the next corner. It saves less than switch_m,
    so the hysteresis alone would keep the old route and fly the drone back to that corner
    (toward the box: crowded layout_163 came back to it at 0.6 m/s, turned and slid to 0.06 m
    of the box); the same corners less the passed one are taken at once."""
    f = RouteFollower(P)
    f.update(0.0, START, GOAL, [BOX])
    old = list(f.route)
    assert len(old) == 3
    pushed = (old[0][0] + 0.2, old[0][1] + 0.05)
    assert math.dist(pushed, old[0]) > P.reach_m
    carrot = f.update(P.replan_period_s, pushed, GOAL, [BOX])
    assert carrot == old[1] and f.route == old[1:] and f.plans == 2
    assert route_length(pushed, old) - route_length(pushed, old[1:]) < P.switch_m


def test_a_shortcut_is_the_same_corners_with_some_left_out() -> None:
    a, b, c, g = (1.0, 0.0), (1.0, 1.0), (0.0, 2.0), (0.0, 3.0)
    assert shortcut([b, c, g], [a, b, c, g]) and shortcut([g], [a, g])
    assert shortcut([a, c, g], [a, b, c, g])
    assert not shortcut([c, b, g], [a, b, c, g])            # another order
    assert not shortcut([(1.0, 0.5), g], [a, b, g])         # another corner
    assert not shortcut([b, (0.0, 2.5)], [a, b, g])         # another goal
    assert not shortcut([], [g])


def test_the_follower_drops_a_route_an_obstacle_now_blocks() -> None:
    f = RouteFollower(P)
    first = f.update(0.0, START, GOAL, [BOX])
    assert first is not None
    side = math.copysign(1.0, first[0])
    blocker = Obstacle("blk", (side * 0.9, 0.0), (0.6, 2.5))
    carrot = f.update(P.replan_period_s, START, GOAL, [BOX, blocker])
    assert carrot is not None and math.copysign(1.0, carrot[0]) == -side
    assert f.plans == 2


def test_a_new_goal_is_planned_at_once_and_no_obstacles_means_no_route() -> None:
    f = RouteFollower(P)
    assert f.update(0.0, START, (0.0, -1.0), [BOX]) is None          # free
    assert f.update(0.01, START, GOAL, [BOX]) is not None           # new leg, planned at once
    assert f.update(0.02, START, GOAL, []) is None


def test_the_field_tracks_the_route_and_a_stick_goal_gets_none() -> None:
    from mocapnav.core.avoidance import AvoidanceParams, PotentialField
    from mocapnav.core.types import VelocityCommand

    ahead = VelocityCommand((0.0, 0.4, 0.0), 0.0)          # yaw 0: body y is world y
    field = PotentialField(AvoidanceParams())
    out = field.update(0.0, (*START, 1.0), 0.0, (*GOAL, 1.0), ahead, [BOX])
    assert out.route_w_m and out.route_w_m[-1] == GOAL and out.steered
    corner = out.route_w_m[0]
    vx, vy = out.command.v_b_mps[:2]
    heading = math.atan2(corner[1] - START[1], corner[0] - START[0])
    assert math.atan2(vy, vx) == pytest.approx(heading, abs=1e-9)   # along the route
    assert math.hypot(vx, vy) == pytest.approx(0.4)               # at the controller's speed
    stick = PotentialField(AvoidanceParams()).update(0.0, (*START, 1.0), 0.0, (*GOAL, 1.0),
                                                     ahead, [BOX], route=False)
    assert stick.route_w_m == () and stick.command.v_b_mps[:2] == (0.0, 0.4)
    off = PotentialField(AvoidanceParams(plan_routes=False)).update(
        0.0, (*START, 1.0), 0.0, (*GOAL, 1.0), ahead, [BOX])
    assert off.route_w_m == ()


def test_a_walker_across_the_route_is_passed_behind_when_that_way_is_not_much_longer(
        ) -> None:
    f = RouteFollower(P)
    first = f.update(0.0, START, GOAL, [BOX])
    assert first is not None and not f.waiting
    side = math.copysign(1.0, first[0])
    # a walker steps across the first leg, heading for the far side: the other way round,
    # behind it, is as long, and taken at once (waiting for a walker pacing to and fro along
    # the way round kept the drone behind it until the mission's time limit)
    w = Obstacle("w", (side * 0.4, -1.3), (0.4, 0.4), 0.0, (side * 0.3, 0.0))
    carrot = f.update(P.replan_period_s, START, GOAL, [BOX, w])
    assert not f.waiting and carrot is not None
    assert math.copysign(1.0, carrot[0]) == -side


# a wall left of the box: the way round the left is more than DETOUR_MAX times the right's
WALL = Obstacle("wall", (-1.2, 0.0), (2.2, 0.4))


def test_a_walker_across_the_route_is_waited_for_when_the_way_behind_it_is_much_longer(
        ) -> None:
    from mocapnav.core.route import DETOUR_MAX, WAIT_MAX_S

    f = RouteFollower(P)
    first = f.update(0.0, START, GOAL, [BOX, WALL])
    assert first is not None and first[0] > 0.0
    route = list(f.route)
    w = Obstacle("w", (0.4, -1.3), (0.4, 0.4), 0.0, (0.3, 0.0))
    left = plan(START, GOAL, planning_boxes([BOX, WALL, w], P, P.clearance_m))
    assert route_length(START, left) > DETOUR_MAX * route_length(START, route)
    t = P.replan_period_s
    assert f.update(t, START, GOAL, [BOX, WALL, w]) == first
    assert f.waiting and f.route == route
    # it is gone: on we go, same way round
    gone = Obstacle("w", (2.6, -1.3), (0.4, 0.4), 0.0, (0.3, 0.0))
    assert f.update(2 * t, START, GOAL, [BOX, WALL, gone]) == first
    assert not f.waiting
    # one that stays across it is waited for at most WAIT_MAX_S, then the long way it is
    f.update(3 * t, START, GOAL, [BOX, WALL, w])
    assert f.waiting
    carrot = f.update(3 * t + WAIT_MAX_S, START, GOAL, [BOX, WALL, w])
    assert not f.waiting and carrot is not None and carrot[0] < 0.0


def test_a_route_round_the_front_of_a_walker_is_not_taken_for_one_behind_it() -> None:
    """A walker pacing along the way: the route clear of its sweep round the front of it
    races it (the sweep moves on with the walker); only a route behind it replaces the one
    it is across, else the drone waits (the thesis's moving_obstacle timed out chasing the
    front of the sweep)."""
    from mocapnav.core.route import crosses_ahead

    w = Obstacle("w", (1.0, 0.0), (0.4, 0.4), 0.0, (-0.3, 0.0))      # heading -x along y = 0
    start = (0.0, 0.9)
    assert crosses_ahead(start, [(-0.4, 0.4), (-0.4, -0.4), (0.0, -1.5)], [w], 0.05)
    assert not crosses_ahead(start, [(1.9, 0.4), (1.9, -0.4), (0.0, -1.5)], [w], 0.05)
    assert not crosses_ahead(start, [(2.0, 1.5)], [w], 0.05)          # never crosses its line
    still = Obstacle("w", (1.0, 0.0), (0.4, 0.4))
    assert not crosses_ahead(start, [(0.0, -1.5)], [still], 0.05)
    # the follower: flying a route the walker's sweep now covers, it waits rather than swap
    # to the way round the front of the walker
    f = RouteFollower(P)
    box = Obstacle("box", (0.0, 0.0), (0.4, 0.4))
    first = f.update(0.0, start, (0.0, -1.5), [box])
    assert first is not None
    side = math.copysign(1.0, first[0])
    walker = Obstacle("w", (side * 1.2, 0.0), (0.4, 0.4), 0.0, (-side * 0.3, 0.0))
    f.update(P.replan_period_s, start, (0.0, -1.5), [box, walker])
    assert f.waiting


def test_moving_min_mps_zero_plans_round_a_box_standing_still() -> None:
    """``moving_min_mps`` 0 (allowed): a box with velocity exactly 0 is not below it, and its
    sweep's direction was 0 / 0 (ZeroDivisionError on main); it is planned as it stands."""
    p = RouteParams(moving_min_mps=0.0)
    (box,) = planning_boxes([Obstacle("b", (2.0, 0.0), (0.4, 0.4))], p, 0.35)
    (same,) = planning_boxes([Obstacle("b", (2.0, 0.0), (0.4, 0.4))], RouteParams(), 0.35)
    assert box == same


# -- a walker's beat ------------------------------------------------------------------------
@given(ax=st.floats(-2, 2), ay=st.floats(-2, 2), heading=st.floats(-math.pi, math.pi),
       length=st.floats(0.2, 3.0), yaw=st.floats(-math.pi, math.pi),
       sx=st.floats(0.1, 0.8), sy=st.floats(0.1, 0.8), k=st.floats(0.0, 1.0))
@settings(max_examples=200, deadline=None)
def test_a_beat_holds_the_walker_anywhere_between_its_turns(ax, ay, heading, length, yaw, sx,
                                                            sy, k) -> None:
    """Wherever between its two turns the walker is, its whole box lies inside the beat
    (checked on the box's corners, computed here in the world frame), at least BEAT_PAD_M
    inside across the line and past each end; and it is on its beat."""
    bx, by = ax + length * math.cos(heading), ay + length * math.sin(heading)
    c = (ax + k * (bx - ax), ay + k * (by - ay))
    walker = Obstacle("w", c, (sx, sy), yaw, (0.3, 0.0), ((ax, ay), (bx, by)))
    beat = beat_box(walker)
    assert beat is not None and beat.name == "w" and beat.v_w_mps == (0.0, 0.0)
    assert on_beat(walker)
    cb, sb = math.cos(beat.yaw_w_rad), math.sin(beat.yaw_w_rad)
    for ux, uy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
        lx, ly = 0.5 * sx * ux, 0.5 * sy * uy
        wx = c[0] + math.cos(yaw) * lx - math.sin(yaw) * ly
        wy = c[1] + math.sin(yaw) * lx + math.cos(yaw) * ly
        dx, dy = wx - beat.c_w_m[0], wy - beat.c_w_m[1]
        along, across = cb * dx + sb * dy, -sb * dx + cb * dy
        assert abs(along) <= 0.5 * beat.size_m[0] - BEAT_PAD_M + 1e-9
        assert abs(across) <= 0.5 * beat.size_m[1] - BEAT_PAD_M + 1e-9


def test_a_beat_needs_two_distinct_turns_and_a_walker_keeping_to_it() -> None:
    w = Obstacle("w", (0.0, 0.0), (0.4, 0.4), 0.0, (0.3, 0.0), ((-1.0, 0.0),))
    assert beat_box(w) is None                                  # one turn seen
    assert beat_box(Obstacle("w", (0.0, 0.0), (0.4, 0.4), 0.0, (0.3, 0.0),
                             ((1.0, 0.0), (1.0, 0.0)))) is None  # the same point twice
    w = Obstacle("w", (0.0, 0.0), (0.4, 0.4), 0.0, (0.3, 0.0), ((-1.2, 0.0), (1.2, 0.0)))
    beat = beat_box(w)
    assert beat is not None
    assert beat.c_w_m == pytest.approx((0.0, 0.0))
    assert beat.size_m == pytest.approx((2.4 + 0.4 + 2 * BEAT_PAD_M, 0.4 + 2 * BEAT_PAD_M))
    near = BEAT_PAD_M - 0.01
    for c, on in (((1.2 + near, 0.0), True), ((1.2 + BEAT_PAD_M + 0.02, 0.0), False),
                  ((0.0, near), True), ((0.0, -BEAT_PAD_M - 0.02), False)):
        moved = Obstacle("w", c, (0.4, 0.4), 0.0, (0.3, 0.0), w.turns_w_m)
        assert on_beat(moved) is on, c
