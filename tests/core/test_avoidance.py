"""Potential-field avoidance: distances to boxes, the repulsion field, the body-frame blend and
the local-minimum escape (closed loop with the position controller on a kinematic point)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from mocapnav.core.avoidance import (
    AvoidanceParams,
    PotentialField,
    along_line,
    clearance_m,
    repulsion_w,
    surface_offset,
)
from mocapnav.core.pid import PidGains, PositionController
from mocapnav.core.route import BEAT_PAD_M
from mocapnav.core.types import Estimate, Obstacle, Setpoint, VelocityCommand

# unit tests pin their numbers (the thesis-like tuning); the closed-loop tests use the defaults
# (without the route: these pin the thesis field; tests/core/test_route.py has the route)
P = AvoidanceParams(hull_radius_m=0.3, slope_per_m=10.0, centre_m=0.35, influence_m=0.8,
                    repulsion_max_mps=0.6, blend=0.65, out_max_mps=0.5, plan_routes=False)
DEFAULT = AvoidanceParams()
FIELD_ONLY = AvoidanceParams(plan_routes=False)     # the thesis field and its escape, no route
BOX = Obstacle("box", (0.0, 0.0), (0.4, 0.4))


# -- independent references ----------------------------------------------------------------------
def rot(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def corners(ob: Obstacle) -> list[np.ndarray]:
    hx, hy = ob.size_m[0] / 2, ob.size_m[1] / 2
    c = np.array(ob.c_w_m)
    return [c + rot(ob.yaw_w_rad) @ np.array(v) for v in ((hx, hy), (-hx, hy), (-hx, -hy),
                                                           (hx, -hy))]


def closest_on_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return a + t * ab


def cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def ref_distance(p: tuple[float, float], ob: Obstacle) -> tuple[float, np.ndarray]:
    """Signed distance to the box outline (negative inside) and the closest outline point."""
    q = np.array(p)
    cs = corners(ob)
    pts = [closest_on_segment(q, cs[i], cs[(i + 1) % 4]) for i in range(4)]
    dists = [float(np.linalg.norm(q - c)) for c in pts]
    i = int(np.argmin(dists))
    inside = all(cross2(cs[(k + 1) % 4] - cs[k], q - cs[k]) > 0 for k in range(4))
    return (-dists[i] if inside else dists[i]), pts[i]


def thesis_weight(d: float, p: AvoidanceParams) -> float:
    if d >= p.influence_m:
        return 0.0
    return 1.0 - 1.0 / (1.0 + math.exp(-p.slope_per_m * (d - p.centre_m)))


def est(t: float, p, yaw: float, v=(0.0, 0.0)) -> Estimate:
    return Estimate(t, (p[0], p[1], 1.0), yaw, (v[0], v[1], 0.0), 0.0, (0.0,) * 3, 0.0,
                    (0.0,) * 3, 0.0, False)


boxes = st.builds(
    lambda cx, cy, sx, sy, yaw: Obstacle("b", (cx, cy), (sx, sy), yaw),
    st.floats(-3, 3), st.floats(-3, 3), st.floats(0.05, 2.0), st.floats(0.05, 2.0),
    st.floats(-math.pi, math.pi),
)
points = st.tuples(st.floats(-5, 5), st.floats(-5, 5))


@st.composite
def box_and_nearby_point(draw):
    """A box and a point within reach of its field (so that few draws are filtered out)."""
    ob = draw(boxes)
    reach = 0.5 * max(ob.size_m) + P.hull_radius_m + P.influence_m
    dx = draw(st.floats(-reach, reach))
    dy = draw(st.floats(-reach, reach))
    return ob, (ob.c_w_m[0] + dx, ob.c_w_m[1] + dy)


# -- distance to the box surface -----------------------------------------------------------------
@pytest.mark.parametrize(("ob", "p", "clearance"), [
    (BOX, (1.0, 0.0), 1.0 - 0.2 - 0.3),                      # the thesis's 0.4 m box
    (BOX, (0.0, -1.0), 1.0 - 0.2 - 0.3),
    (BOX, (1.0, 1.0), math.hypot(0.8, 0.8) - 0.3),            # nearest is the corner
    (BOX, (0.5, 0.1), 0.3 - 0.3),
    (Obstacle("r", (0.0, 0.0), (0.4, 0.4), math.pi / 4), (1.0, 0.0), 1.0 - 0.2 * math.sqrt(2)
     - 0.3),                                                 # rotated: a corner points at us
    (Obstacle("l", (1.0, 2.0), (2.0, 0.2), math.pi / 2), (1.0, 3.5), 1.5 - 1.0 - 0.3),
    (Obstacle("l", (1.0, 2.0), (2.0, 0.2), math.pi / 2), (1.5, 2.0), 0.5 - 0.1 - 0.3),
    (BOX, (0.1, 0.0), -0.1 - 0.3),                            # inside: penetration depth
])
def test_clearance_to_the_box_surface(ob, p, clearance) -> None:
    assert clearance_m(p[0], p[1], ob, 0.3) == pytest.approx(clearance, abs=1e-12)


@given(boxes, points)
@settings(max_examples=500, deadline=None)
def test_surface_offset_against_polygon_distance(ob, p) -> None:
    ox, oy, dist = surface_offset(p[0], p[1], ob)
    ref, closest = ref_distance(p, ob)
    assert dist == pytest.approx(ref, abs=1e-9)
    if ref > 1e-9:                       # outside: the vector runs from the closest point to p
        np.testing.assert_allclose((ox, oy), np.array(p) - closest, atol=1e-9)
    elif ref < -1e-9:                    # inside: a unit vector out through the nearest face
        assert math.hypot(ox, oy) == pytest.approx(1.0)
        exit_point = np.array(p) + (-dist) * np.array((ox, oy))
        assert ref_distance(tuple(exit_point), ob)[0] == pytest.approx(0.0, abs=1e-9)


# -- the repulsion field --------------------------------------------------------------------------
@given(boxes, points)
@settings(max_examples=500, deadline=None)
def test_zero_beyond_influence(ob, p) -> None:
    d = ref_distance(p, ob)[0] - P.hull_radius_m
    assume(d >= P.influence_m + 1e-9)
    rx, ry, s, min_clear = repulsion_w(p[0], p[1], [ob], P)
    assert (rx, ry, s) == (0.0, 0.0, 0.0)
    assert min_clear == pytest.approx(d, abs=1e-9)
    cmd = VelocityCommand((0.3, -0.2, 0.1), 0.4)
    out = PotentialField(P).update(0.0, (p[0], p[1], 1.0), 0.8, (9.0, 9.0), cmd, [ob])
    assert out.command.v_b_mps == pytest.approx(cmd.v_b_mps, abs=1e-12)   # untouched
    assert out.command.yaw_rate_radps == cmd.yaw_rate_radps
    assert out.weight == 0.0 and not out.escaping


@given(box_and_nearby_point())
@settings(max_examples=500, deadline=None)
def test_points_away_from_the_obstacle_with_the_sigmoid_weight(case) -> None:
    ob, p = case
    ref, closest = ref_distance(p, ob)
    d = ref - P.hull_radius_m
    assume(ref > 1e-3 and d < P.influence_m - 1e-9)
    rx, ry, s, _ = repulsion_w(p[0], p[1], [ob], P)
    away = (np.array(p) - closest) / ref
    np.testing.assert_allclose((rx, ry), P.repulsion_max_mps * thesis_weight(d, P) * away,
                               atol=1e-9)
    assert s == pytest.approx(thesis_weight(d, P), abs=1e-12)
    assert rx * away[0] + ry * away[1] > 0.0


@pytest.mark.parametrize("ob", [BOX, Obstacle("r", (0.5, -0.5), (1.0, 0.3), 0.7)])
@pytest.mark.parametrize("direction", [0.0, 1.0, 2.5, -2.0])
def test_grows_monotonically_as_the_drone_approaches(ob, direction) -> None:
    u = np.array([math.cos(direction), math.sin(direction)])
    mags = []
    for r in np.linspace(3.0, 0.0, 301):           # from far away to the centre, outside only
        q = np.array(ob.c_w_m) + r * u
        if ref_distance(tuple(q), ob)[0] <= 1e-6:
            break
        rx, ry, _, _ = repulsion_w(q[0], q[1], [ob], P)
        mags.append(math.hypot(rx, ry))
    mags = np.array(mags)
    assert mags[0] == 0.0 and mags[-1] > 0.5 * P.repulsion_max_mps
    assert np.all(np.diff(mags) >= 0.0)
    active = mags > 0.0
    assert np.all(np.diff(mags[active]) > 0.0)      # strictly, wherever the field is on


@given(st.lists(boxes, min_size=1, max_size=6), points)
@settings(max_examples=300, deadline=None)
def test_obstacles_superpose(obs, p) -> None:
    rx, ry, s, clear = repulsion_w(p[0], p[1], obs, P)
    singles = [repulsion_w(p[0], p[1], [ob], P) for ob in obs]
    assert rx == pytest.approx(sum(o[0] for o in singles), abs=1e-12)
    assert ry == pytest.approx(sum(o[1] for o in singles), abs=1e-12)
    assert s == min(1.0, max(o[2] for o in singles))
    assert clear == min(o[3] for o in singles)


def test_no_obstacles() -> None:
    assert repulsion_w(0.0, 0.0, [], P) == (0.0, 0.0, 0.0, math.inf)


def test_five_is_not_a_limit() -> None:
    # the original handled exactly five hard-coded obstacles
    ring = [Obstacle(f"b{i}", (1.0 * math.cos(i * 0.6), 1.0 * math.sin(i * 0.6)), (0.2, 0.2))
            for i in range(9)]
    rx, ry, _, _ = repulsion_w(0.0, 0.0, ring, P)
    rx5, ry5, _, _ = repulsion_w(0.0, 0.0, ring[:5], P)
    assert math.hypot(rx - rx5, ry - ry5) > 0.01


# -- blending in the body frame ------------------------------------------------------------------
@pytest.mark.parametrize("yaw", [math.pi / 2, 0.0, math.pi, -2.1, 0.6])
def test_repulsion_rotated_into_the_body_frame(yaw: float) -> None:
    p = (0.45, -0.6)                          # off BOX's corner: repulsion has x and y parts
    rx, ry, s, _ = repulsion_w(p[0], p[1], [BOX], P)
    assert s > 0.3 and abs(rx) > 1e-3 and abs(ry) > 1e-3
    cmd_b = np.array([0.1, -0.05])
    out = PotentialField(P).update(0.0, (p[0], p[1], 1.0), yaw, (0.0, 1.5, 1.0),
                                   VelocityCommand((cmd_b[0], cmd_b[1], 0.2), 0.3), [BOX])
    assert not out.escaping
    rep_b = rot(yaw).T @ np.array([rx, ry])                  # R(-yaw) as a matrix
    expected = (1.0 - P.blend * s) * cmd_b + P.blend * rep_b
    assert np.all(np.abs(expected) < P.out_max_mps)          # no saturation involved
    np.testing.assert_allclose(out.command.v_b_mps[:2], expected, atol=1e-12)
    assert out.command.v_b_mps[2] == 0.2 and out.command.yaw_rate_radps == 0.3
    if yaw == math.pi / 2:
        # the thesis rotated y from the already-rotated x; that answer differs here
        xb = math.cos(yaw) * rx + math.sin(yaw) * ry
        yb_bug = -math.sin(yaw) * xb + math.cos(yaw) * ry
        assert abs(out.command.v_b_mps[1] - ((1 - P.blend * s) * cmd_b[1] + P.blend * yb_bug)) \
            > 0.05


def test_output_saturates_per_axis() -> None:
    out = PotentialField(P).update(0.0, (0.0, -0.55, 1.0), 0.0, (0.0, 1.5, 1.0),
                                   VelocityCommand((-3.0, 3.0, 0.0), 0.0), [BOX])
    assert out.command.v_b_mps[0] == -P.out_max_mps
    assert out.command.v_b_mps[1] == P.out_max_mps


# -- local minimum: closed loop on a kinematic point ----------------------------------------------
def fly(params: AvoidanceParams, yaw: float, t_end_s: float = 40.0, dt: float = 0.01):
    """Kinematic point p += v_world dt driven by the PositionController and the field, from
    (0, -1.5) to (0, 1.5) with BOX exactly on the line. Returns (trajectory, min clearance,
    time of arrival within 0.1 m or None, field)."""
    lin = PidGains(kp=1.0, ki=0.1, kd=0.0, i_max=0.1, out_max=0.5)
    ctl = PositionController(lin, lin, PidGains(1.5, 0.2, 0.0, 0.1, 0.5),
                             PidGains(1.5, 0.0, 0.0, 0.1, 1.0))
    field = PotentialField(params)
    goal = (0.0, 1.5, 1.0)
    sp = Setpoint(goal, yaw)
    p = np.array([0.0, -1.5])
    v = np.zeros(2)
    traj = []
    min_clear = math.inf
    arrived = None
    for k in range(round(t_end_s / dt)):
        t = k * dt
        e = est(t, p, yaw, v)
        out = field.update(t, e.p_w_m, yaw, goal, ctl.update(sp, e), [BOX])
        min_clear = min(min_clear, clearance_m(p[0], p[1], BOX, params.hull_radius_m))
        v = rot(yaw) @ np.array(out.command.v_b_mps[:2])
        p = p + v * dt
        traj.append((float(p[0]), float(p[1])))
        if arrived is None and math.dist(p, goal[:2]) < 0.1:
            arrived = t
    return traj, min_clear, arrived, field


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2])
def test_stalls_in_front_of_the_obstacle_without_the_escape(yaw: float) -> None:
    traj, min_clear, arrived, _ = fly(AvoidanceParams(tangent_mps=0.0, plan_routes=False), yaw,
                                      t_end_s=20.0)
    assert arrived is None
    x, y = traj[-1]
    assert abs(x) < 1e-9                                  # stuck on the line...
    assert y < -(0.2 + DEFAULT.hull_radius_m)                   # ...in front of the box
    assert abs(traj[-1][1] - traj[-500][1]) < 1e-6         # and no longer moving
    assert min_clear > 0.0


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2])
def test_escape_goes_around_and_reaches_the_goal(yaw: float) -> None:
    traj, min_clear, arrived, field = fly(FIELD_ONLY, yaw)
    assert arrived is not None and arrived < 30.0
    assert field.stalls >= 1
    assert min_clear > 0.0                                # never touched the box
    assert max(abs(x) for x, _ in traj) > 0.2 + DEFAULT.hull_radius_m   # went around, not through
    assert math.dist(traj[-1], (0.0, 1.5)) < 0.05
    again = fly(FIELD_ONLY, yaw)
    assert again[0] == traj and again[1] == min_clear and again[2] == arrived   # deterministic


@pytest.mark.parametrize("params", [FIELD_ONLY, DEFAULT])
def test_holding_a_waypoint_beside_a_box_is_no_local_minimum(params: AvoidanceParams) -> None:
    """A waypoint 0.6 m from a box (the campaign's keep-out): its push offsets the hold, which
    no window of
    'no progress' may take for a local minimum (the escape then dragged a drone turning on
    the spot metres round the room)."""
    lin = PidGains(kp=1.0, ki=0.1, kd=0.0, i_max=0.1, out_max=0.5)
    ctl = PositionController(lin, lin, PidGains(1.5, 0.2, 0.0, 0.1, 0.5),
                             PidGains(1.5, 0.0, 0.0, 0.1, 1.0))
    field = PotentialField(params)
    goal = (0.0, -0.2 - 0.6, 1.0)               # the hull's edge 0.3 m from the box
    p, v = np.array(goal[:2]), np.zeros(2)
    worst = 0.0
    for k in range(3000):                        # 30 s, turning on the spot
        t = k * 0.01
        yaw = math.pi * min(1.0, t / 10.0)
        e = est(t, p, yaw, v)
        out = field.update(t, e.p_w_m, yaw, goal, ctl.update(Setpoint(goal, yaw), e), [BOX])
        assert not out.escaping
        v = rot(yaw) @ np.array(out.command.v_b_mps[:2])
        p = p + v * 0.01
        worst = max(worst, math.dist(p, goal[:2]))
    assert field.stalls == 0
    assert worst < 0.25, worst                   # held beside it


def test_on_a_free_way_a_box_pushes_as_if_free_way_shift_m_farther() -> None:
    """Flying past a box whose straight line to the goal is free at the route's clearance:
    its push is the thesis's weight of a clearance free_way_shift_m larger, whatever the
    route's own clearance (it was route_clearance_m: a nearer route was pushed out again)."""
    from mocapnav.core.avoidance import PotentialField, _sigmoid

    box = Obstacle("b", (0.0, 0.0), (0.4, 0.4), 0.0)
    d = 0.3                                      # the hull 0.3 m from the box's side
    p = (0.0, -(0.2 + 0.3 + d), 1.0)             # flying +x beside the box, to its right
    cmd = VelocityCommand((0.5, 0.0, 0.0), 0.0)
    for route_m in (0.25, 0.35):
        params = AvoidanceParams(route_clearance_m=route_m, free_way_shift_m=0.35)
        field = PotentialField(params)
        out = field.update(0.0, p, 0.0, (1.5, p[1], 1.0), cmd, [box])
        assert out.route_w_m == ()                      # the straight line is free
        assert out.weight == pytest.approx(_sigmoid(d + 0.35, params), rel=1e-6)


# -- past the box: back to the goal along the line, no swing across it ----------------------------
def lateral_mps(p: np.ndarray, v: np.ndarray, goal: tuple[float, float]) -> float:
    """The velocity across the line from the drone to the goal (+ to its left), m/s, as
    analysis/metrics.py's oscillation criterion measures it."""
    u = (np.array(goal) - p) / np.linalg.norm(np.array(goal) - p)
    return float(u[0] * v[1] - u[1] * v[0])


def fly_lagged(yaw: float, tau_s: float = 0.2, dt: float = 1 / 60, t_end_s: float = 12.0):
    """The defaults (the route round BOX, the thesis's gains kp 1.5, out_max 0.5 per axis) on
    a point whose velocity follows the command first order (``tau_s``: a drone's velocity loop
    lags its command), from (0, -1.5) to (0, 1.5). Returns per step (p, v, weight, field
    output)."""
    xy = PidGains(kp=1.5, ki=0.5, kd=0.0, i_max=0.2, out_max=0.5)
    ctl = PositionController(xy, xy, PidGains(1.0, 0.2, 0.0, 0.1, 0.5),
                             PidGains(1.5, 0.0, 0.0, 0.1, 1.0))
    field = PotentialField(DEFAULT)
    goal = (0.0, 1.5, 1.0)
    p, v = np.array([0.0, -1.5]), np.zeros(2)
    steps = []
    for k in range(round(t_end_s / dt)):
        e = est(k * dt, p, yaw, v)
        out = field.update(k * dt, e.p_w_m, yaw, goal, ctl.update(Setpoint(goal, yaw), e),
                           [BOX])
        v = v + (rot(yaw) @ np.array(out.command.v_b_mps[:2]) - v) * dt / tau_s
        p = p + v * dt
        steps.append((p.copy(), v.copy(), out))
    return steps


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2])
def test_past_the_box_the_drone_returns_to_the_goal_without_swinging_across_the_line(
        yaw: float) -> None:
    """obstacle_in_path seeds 34 and 47 (and seed 3 with configs/latency.yaml): the route
    round the box ends when the straight line to the goal is free, and the controller's
    command took over, its axes saturated apart at 0.5 m/s each: the 45 degree diagonal, up to
    12 degrees beside the goal. The drone followed it across the line to the goal (lateral
    velocity -0.05 to -0.14 m/s after +0.25 m/s round the box: one sign change while the field
    still repelled, 0.52-0.60 per second against the criterion's 0.3). Flown along the line,
    the lateral velocity the route left decays and keeps its side until the goal is near."""
    steps = fly_lagged(yaw)
    goal = (0.0, 1.5)
    far = [(p, v) for p, v, _ in steps if math.dist(p, goal) > 0.3]
    around = [lateral_mps(p, v, goal) for p, v in far if abs(p[1]) < 0.2]   # beside the box
    side = math.copysign(1.0, sum(around))
    past = [side * lateral_mps(p, v, goal) for p, v in far if p[1] > 0.3]
    assert max(abs(a) for a in around) > 0.2              # it went round the box ...
    assert min(past) > -0.01, min(past)                   # ... and never swung across after
    assert math.dist(steps[-1][0], goal) < 0.05
    assert min(clearance_m(p[0], p[1], BOX, DEFAULT.hull_radius_m) for p, _, _ in steps) > 0.15


def test_a_leg_the_field_never_bent_keeps_the_controllers_command() -> None:
    """Open space (the box beyond the field's reach, no route): the command out is the
    controller's, to the bit, saturated diagonal and all: only a leg the field has bent is
    flown along the line."""
    field = PotentialField(DEFAULT)
    far_box = Obstacle("far", (5.0, 0.0), (0.4, 0.4))
    for k in range(100):
        cmd = VelocityCommand((0.5, 0.5, 0.1), 0.2)
        out = field.update(k / 60, (0.0, -1.5 + 0.01 * k, 1.0), 0.0, (1.0, 1.5, 1.0), cmd,
                           [far_box])
        assert out.command == cmd and out.weight == 0.0 and not out.steered


def test_along_the_line_keeps_the_controllers_braking() -> None:
    """The part across the line is dropped, the part along it kept with its sign (a controller
    braking toward the goal still brakes)."""
    assert along_line(0.5, 0.5, 0.0, 2.0, 2.0) == pytest.approx((0.0, 0.5))
    assert along_line(0.3, -0.4, 0.0, 2.0, 2.0) == pytest.approx((0.0, -0.4))
    assert along_line(0.5, 0.5, 1.0, 1.0, math.sqrt(2)) == pytest.approx((0.5, 0.5))


def test_moving_min_mps_zero_flies_past_still_and_moving_boxes() -> None:
    """``moving_min_mps`` 0 (allowed): a box with velocity exactly 0 is not below it, and
    the field took the lane of its walk, ``/ |v|``: a ZeroDivisionError on main (a campaign
    of missions/crowded.yaml with --set avoidance.moving_min_mps=0 failed its control task)."""
    field = PotentialField(AvoidanceParams(moving_min_mps=0.0))
    obstacles = [Obstacle("still", (0.0, 0.6), (0.4, 0.4)),
                 Obstacle("walker", (-0.8, 1.0), (0.4, 0.4), 0.0, (0.3, 0.0))]
    cmd = VelocityCommand((0.4, 0.0, 0.0), 0.0)
    for k in range(40):
        p = (0.0, -0.5 + 0.05 * k, 1.0)
        out = field.update(0.1 * k, p, math.pi / 2, (0.0, 2.0, 1.0), cmd, obstacles)
        assert all(math.isfinite(c) for c in out.command.v_b_mps)


def test_a_walker_gone_round_by_its_beat_is_no_threat_until_it_leaves_the_beat() -> None:
    """A leg that gave up waiting and goes round the walkers' beats: a walker pacing between
    (-1.2, 0) and (1.2, 0), heading for its turn beside the drone, pushes nothing while it keeps
    to its beat and the drone is outside it; 0.3 m off its line it is a threat again, and
    the route goes round its beat (outside the beat grown by the hull), not round its sweep."""
    cmd = VelocityCommand((0.3, 0.0, 0.0), 0.0)
    turns = ((-1.2, 0.0), (1.2, 0.0))
    drone, goal = (1.6, -0.65, 1.0), (1.6, 1.6, 1.0)

    def step(c, beats=True):
        field = PotentialField(DEFAULT)
        walker = Obstacle("walker", c, (0.4, 0.4), 0.0, (0.35, 0.0), turns)
        field.update(0.0, drone, 0.0, goal, cmd, [walker])     # the leg begins
        field.yield_gave_up = True    # as the give-up leaves them (end to end:
        field.beats_on = beats        # tests/e2e/test_crowds.py)
        return field.update(0.02, drone, 0.0, goal, cmd, [walker])

    assert [th.name for th in step((1.0, 0.0), beats=False).threats] == ["walker"]
    on = step((1.0, 0.0))
    assert on.threats == ()
    assert len(on.route_w_m) >= 2, on.route_w_m
    for x, y in on.route_w_m[:-1]:
        assert abs(y) > 0.2 + BEAT_PAD_M + DEFAULT.hull_radius_m or \
            abs(x) > 1.4 + BEAT_PAD_M + DEFAULT.hull_radius_m, on.route_w_m
    off = step((1.0, -0.3))
    assert [th.name for th in off.threats] == ["walker"]
