"""Moving obstacles in the field: the predicted closest approach, its urgency, the side a drone
dodges to, and a hovering drone that steps out of a walker's way (closed loop with the
position controller on a kinematic point)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.core.avoidance import (
    SIDE_HOLD_S,
    AvoidanceParams,
    PotentialField,
    clearance_m,
    closest_approach,
    repulsion_w,
    threats,
    urgency,
)
from mocapnav.core.pid import PidGains, PositionController
from mocapnav.core.types import Estimate, Obstacle, Setpoint, VelocityCommand

P = AvoidanceParams()
HOVER = VelocityCommand((0.0, 0.0, 0.0), 0.0)


def walker(c, v) -> Obstacle:
    return Obstacle("walker", c, (0.4, 0.4), 0.0, v)


def test_closest_approach_of_a_walker_heading_straight_for_the_drone() -> None:
    t, d = closest_approach(0.0, 0.0, walker((0.0, 1.2), (0.0, -0.4)), P)
    assert t == pytest.approx(3.0) and d == pytest.approx(-0.5)      # centre on the drone
    t, d = closest_approach(0.0, 0.0, walker((1.0, 2.0), (0.0, -0.5)), P)   # 1 m beside
    assert t == pytest.approx(4.0) and d == pytest.approx(1.0 - 0.2 - 0.3)
    t, _ = closest_approach(0.0, 0.0, walker((0.0, 9.0), (0.0, -0.5)), P)   # far: capped
    assert t == P.threat_horizon_s


def test_no_approach_for_a_still_or_receding_obstacle() -> None:
    assert closest_approach(0.0, 0.0, walker((0.0, 1.0), (0.0, 0.4)), P) is None
    assert closest_approach(0.0, 0.0, walker((0.0, 1.0), (0.0, -0.01)), P) is None


def test_urgency_by_time_or_by_distance_to_go() -> None:
    assert urgency(P.threat_full_s, 0.4, P) == 1.0
    assert urgency(P.threat_horizon_s, 0.3, P) == pytest.approx(      # 1.5 m to go
        (P.threat_horizon_m - 1.5) / (P.threat_horizon_m - P.threat_full_m))
    assert urgency(P.threat_horizon_s, 0.4, P) == 0.0
    # a slow walker 0.9 m away is urgent though it needs 4.5 s
    assert urgency(4.5, 0.2, P) == 1.0


def test_the_dodge_is_perpendicular_to_the_walker_on_the_side_the_drone_is() -> None:
    sides: dict = {}
    (th,) = threats(0.0, 0.1, 0.0, (0.0, 0.0), [walker((0.0, 1.5), (0.0, -0.4))], P, sides)
    assert th.n_w == pytest.approx((1.0, 0.0))       # drone right of the walker's line (+x)
    (th,) = threats(0.0, -0.1, 0.0, (0.0, 0.0), [walker((0.0, 1.5), (0.0, -0.4))], P, {})
    assert th.n_w == pytest.approx((-1.0, 0.0))
    # dead ahead: toward the goal's side
    (th,) = threats(0.0, 0.0, 0.0, (-1.0, 0.5), [walker((0.0, 1.5), (0.0, -0.4))], P, {})
    assert th.n_w == pytest.approx((-1.0, 0.0))


def test_the_side_is_kept_while_it_matters_and_released_after() -> None:
    sides: dict = {}
    w = walker((0.0, 1.5), (0.0, -0.4))
    threats(0.0, 0.1, 0.0, (0.0, 0.0), [w], P, sides)
    (th,) = threats(0.1, -0.05, 0.0, (0.0, 0.0), [w], P, sides)     # on the line, about
    assert th.n_w == pytest.approx((1.0, 0.0))                      # still the first side
    # clearly across it (the goal drew it over while the threat was faint): pushing it back
    # would cross the walker's path, so the side it is on is taken, if it has room ...
    (th,) = threats(0.1, -0.3, 0.0, (0.0, 0.0), [w], P, sides)
    assert th.n_w == pytest.approx((-1.0, 0.0))
    # ... and kept from then on
    (th,) = threats(0.1, -0.05, 0.0, (0.0, 0.0), [w], P, sides)
    assert th.n_w == pytest.approx((-1.0, 0.0))
    # with a wall on the side it crossed to, the first side stays
    wall = Obstacle("wall", (-0.9, 0.0), (0.3, 3.0))
    kept: dict = {}
    threats(0.0, 0.1, 0.0, (0.0, 0.0), [w, wall], P, kept)
    (th,) = threats(0.1, -0.3, 0.0, (0.0, 0.0), [w, wall], P, kept)
    assert th.n_w == pytest.approx((1.0, 0.0))
    gone = walker((0.0, -1.5), (0.0, -0.4))                         # passed: no threat
    assert threats(0.2, 0.0, 0.0, (0.0, 0.0), [gone], P, sides) == []
    assert "walker" in sides
    threats(0.2 + SIDE_HOLD_S + 0.01, 0.0, 0.0, (0.0, 0.0), [gone], P, sides)
    assert sides == {}


def test_the_side_with_no_room_is_avoided() -> None:
    wall = Obstacle("wall", (0.9, 0.0), (0.3, 3.0))                  # right of the drone
    (th,) = threats(0.0, 0.1, 0.0, (0.0, 0.0),
                    [walker((0.0, 1.5), (0.0, -0.4)), wall], P, {})
    assert th.n_w == pytest.approx((-1.0, 0.0))


def est(t: float, p, v=(0.0, 0.0)) -> Estimate:
    return Estimate(t, (p[0], p[1], 1.0), 0.0, (v[0], v[1], 0.0), 0.0, (0.0,) * 3, 0.0,
                    (0.0,) * 3, 0.0, False)


def test_a_hovering_drone_is_pushed_aside_before_the_static_field_would_act() -> None:
    field = PotentialField(P)
    w = walker((0.0, 1.6), (0.0, -0.4))        # 1.1 m clearance: beyond the static field
    assert repulsion_w(0.05, 0.0, [w], P)[2] == 0.0
    out = field.update(0.0, (0.05, 0.0, 1.0), 0.0, (0.05, 0.0, 1.0), HOVER, [w])
    vx, vy = out.command.v_b_mps[:2]
    assert vx > 0.2 and abs(vy) < 1e-9 and out.steered
    still = field.update(0.0, (0.05, 0.0, 1.0), 0.0, (0.05, 0.0, 1.0), HOVER,
                         [walker((0.0, 1.6), (0.0, 0.0))])
    assert still.command.v_b_mps[:2] == (0.0, 0.0)


def test_the_threat_has_priority_over_the_goal() -> None:
    w = walker((0.0, 1.0), (0.0, -0.4))
    back = VelocityCommand((-0.4, 0.0, 0.0), 0.0)     # the controller wants back onto the line
    out = PotentialField(P).update(0.0, (0.4, 0.0, 1.0), 0.0, (0.0, 0.0, 1.0), back, [w])
    (th,) = out.threats
    assert th.w > 0.9
    assert out.command.v_b_mps[0] > 0.0               # aside wins


def test_a_closing_walker_pushes_aside_not_ahead_of_it() -> None:
    w = walker((0.0, 0.9), (0.0, -0.4))
    rx, ry, s, _ = repulsion_w(0.3, 0.0, [w], P)
    assert s > 0.1 and rx > 0.0 and ry == pytest.approx(0.0, abs=1e-12)
    away = walker((0.0, 0.9), (0.0, 0.4))             # receding: the thesis field's push
    rx, ry, _, _ = repulsion_w(0.3, 0.0, [away], P)
    assert ry < 0.0


def hover_against(heading_rad: float, speed_mps: float, dt: float = 0.02):
    """A kinematic point (first-order velocity response, 0.3 s) holding the origin with the
    position controller while a walker heads straight through it. Min clearance and the
    largest sideways offset."""
    lin = PidGains(kp=1.5, ki=0.0, kd=0.0, i_max=0.2, out_max=0.5)
    ctl = PositionController(lin, lin, lin, PidGains(1.5, 0.0, 0.0, 0.1, 1.0))
    field = PotentialField(P)
    u = np.array([math.cos(heading_rad), math.sin(heading_rad)])
    c0 = -2.5 * u
    p = np.zeros(2)
    v = np.zeros(2)
    sp = Setpoint((0.0, 0.0, 1.0), 0.0)
    clear, side = math.inf, 0.0
    for k in range(round((5.0 / speed_mps) / dt)):
        t = k * dt
        c = c0 + u * speed_mps * t
        ob = walker((float(c[0]), float(c[1])), (float(u[0] * speed_mps),
                                                 float(u[1] * speed_mps)))
        e = est(t, p, v)
        out = field.update(t, e.p_w_m, 0.0, sp.p_w_m, ctl.update(sp, e), [ob])
        v += (np.array(out.command.v_b_mps[:2]) - v) * (dt / 0.3)
        p = p + v * dt
        clear = min(clear, clearance_m(p[0], p[1], ob, P.hull_radius_m))
        side = max(side, abs(p[0] * -u[1] + p[1] * u[0]))
    return clear, side


@pytest.mark.parametrize("speed_mps", [0.2, 0.35, 0.5])
@pytest.mark.parametrize("heading_deg", [0.0, 100.0, 225.0])
def test_a_hovering_point_keeps_out_of_a_walkers_way(heading_deg: float,
                                                     speed_mps: float) -> None:
    clear, side = hover_against(math.radians(heading_deg), speed_mps)
    assert clear >= 0.10, clear
    assert side > 0.2 + 0.3                      # it stepped aside, past the walker's half width


def test_a_walker_that_turns_round_keeps_the_drone_on_its_side_of_the_room() -> None:
    sides: dict = {}
    (th,) = threats(0.0, 0.1, 0.0, (0.0, 0.0), [walker((0.0, 1.5), (0.0, -0.4))], P, sides)
    assert th.n_w == pytest.approx((1.0, 0.0))
    # it turns round below the drone and comes back up: its left is now the other way
    (th,) = threats(0.5, 0.1, 0.0, (0.0, 0.0), [walker((0.0, -1.5), (0.0, 0.4))], P, sides)
    assert th.n_w == pytest.approx((1.0, 0.0))


def test_the_side_in_another_walkers_way_is_avoided() -> None:
    """Two walkers side by side (two_walkers): dodging the one closing in toward the other's
    lane is no room; the dodge goes the other way. One walker alone: the side it is on."""
    w = walker((0.0, 1.5), (0.0, -0.4))                     # closing along x = 0
    other = Obstacle("walker2", (0.9, -1.0), (0.4, 0.4), 0.0, (0.0, 0.3))   # along x = 0.9
    (th, _) = sorted(threats(0.0, 0.1, 0.0, (0.0, 0.0), [w, other], P, {}),
                     key=lambda t: t.name != "walker")
    assert th.name == "walker" and th.n_w == pytest.approx((-1.0, 0.0))
    (alone,) = threats(0.0, 0.1, 0.0, (0.0, 0.0), [w], P, {})
    assert alone.n_w == pytest.approx((1.0, 0.0))


# The crowded campaign's layout_046 (layout seed 1): the drone 0.30 m past a walker's path, in
# its way, box2 0.6 m out on its own side. The room rule alone sent it back across the walker's
# path ahead of the walker, which ran into it (-0.070 m).
BOX2 = Obstacle("box2", (-0.735, 0.793), (0.4, 0.4), math.radians(21.661))


@pytest.mark.parametrize("walker_x", [-0.87, -0.6])
def test_a_drone_in_a_walkers_way_stays_on_its_side_when_too_near_to_cross(walker_x) -> None:
    walker = Obstacle("walker1", (walker_x, -0.042), (0.4, 0.4), 0.0, (0.27, 0.0))
    (th,) = threats(0.0, -0.2, 0.26, (0.0, 1.6), [walker, BOX2], P, {})
    assert th.n_w[1] > 0.99, th            # aside on its own side (+y), not back across


def test_a_far_walker_still_gets_the_side_with_room() -> None:
    """The same drone and box with the walker 2.4 m off: there is time to cross its path
    ahead of it, and the side with room is chosen, as before."""
    walker = Obstacle("walker1", (-2.6, -0.042), (0.4, 0.4), 0.0, (0.27, 0.0))
    (th,) = threats(0.0, -0.2, 0.26, (0.0, 1.6), [walker, BOX2], P, {})
    assert th.n_w[1] < -0.99, th


def test_a_kept_side_is_not_flipped_across_a_walker_too_near() -> None:
    """A dodge kept on the drone's own side whose room ran out (box2) is not flipped across
    the walker's path while the walker is too near for that."""
    walker = Obstacle("walker1", (-0.87, -0.042), (0.4, 0.4), 0.0, (0.27, 0.0))
    sides = {"walker1": ((0.0, 1.0), 0.0, False)}
    (th,) = threats(0.1, -0.2, 0.26, (0.0, 1.6), [walker, BOX2], P, sides)
    assert th.n_w[1] > 0.99 and sides["walker1"][2] is False, (th, sides)
