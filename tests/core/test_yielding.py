"""Yielding to walkers along the way (core/yielding.py) and the turns of a pacing track."""

from __future__ import annotations

import math

import pytest

from mocapnav.core.avoidance import AvoidanceParams, PotentialField
from mocapnav.core.tracks import ObstacleTracks
from mocapnav.core.types import Obstacle, VelocityCommand
from mocapnav.core.yielding import Lane, Yielder, crossing_start, lane

HULL = 0.3


def _walker(x: float, y: float, vx: float, turns: tuple = ()) -> Obstacle:
    return Obstacle("walker1", (x, y), (0.4, 0.4), 0.0, (vx, 0.0), turns)


def test_a_pacing_walker_is_predicted_back_from_its_turns() -> None:
    ln = Lane("w", (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), 0.65, 0.65, 0.5, 1.0, -1.0, 0.0, 1.0)
    assert ln.along_at(1.0) == pytest.approx(0.5)
    assert ln.along_at(2.0) == pytest.approx(1.0)          # at the turn ahead
    assert ln.along_at(4.0) == pytest.approx(0.0)          # back through where it was
    assert ln.along_at(6.0) == pytest.approx(-1.0)         # the turn behind
    assert ln.along_at(8.0) == pytest.approx(0.0)
    on = Lane("w", (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), 0.65, 0.65, 0.5, None, None, 0.0, 1.0)
    assert on.along_at(10.0) == pytest.approx(5.0)         # no turn known: it walks on


def test_the_tracks_learn_where_a_walker_turns_round() -> None:
    tr = ObstacleTracks()
    t, x, v = 0.0, 0.0, 0.3
    for _ in range(3000):              # 0.01 s frames, pacing between -1 and 1 for 30 s
        t += 0.01
        x += v * 0.01
        if abs(x) >= 1.0:
            x, v = math.copysign(1.0, x), -v
        tr.update(t, "w", (x, 0.5), (0.4, 0.4), 0.0)
    (ob,) = tr.obstacles(t)
    turns = sorted(q[0] for q in ob.turns_w_m)
    assert len(turns) == 2
    assert -1.0 <= turns[0] < -0.85 and 0.85 < turns[1] <= 1.0   # just inside the true ends


def test_the_drone_waits_at_the_lane_for_a_walker_crossing_its_way() -> None:
    """A walker at 0.3 m/s about to cross the straight way 1 m ahead, pacing to a far turn:
    the drone slows to arrive as it has gone; once past (moving away) the way is clear."""
    p, path = (0.0, -1.6), [(0.0, 1.6)]
    y = Yielder(HULL, 0.15, 0.5, 3.0, 0.05)
    far = ((-1.0, -0.6), (6.0, -0.6))           # the end it walks away from, the one it walks to
    coming = _walker(-0.8, -0.6, 0.3, turns=far)
    out = y.update(0.0, p, path, [coming], 0.5)
    assert out.limit_mps is not None and out.limit_mps < 0.2
    assert out.planned == frozenset({"walker1"})
    ln = lane(p, path, coming, HULL, 0.15, 3.0)
    assert ln is not None and ln.s_in_m == pytest.approx(1.0 - 0.65, abs=1e-6)
    s_in, ta, start = crossing_start(p, path, [ln], 0.5, 0.5)
    assert start is not None and start > ta
    # past, and walking on to a turn far away: the way is clear
    gone = _walker(0.9, -0.6, 0.3, turns=far)
    later = Yielder(HULL, 0.15, 0.5, 3.0, 0.05).update(0.0, p, path, [gone], 0.5)
    assert later.limit_mps is None
    # past, its turn that way unseen: it may turn round at once and come back, so the drone
    # waits at the lane's edge (no clear start behind it until its turn is seen)
    unseen = _walker(0.9, -0.6, 0.3)
    assert Yielder(HULL, 0.15, 0.5, 3.0, 0.05).update(0.0, p, path, [unseen], 0.5).limit_mps \
        == 0.0
    assert crossing_start(p, path, [lane(p, path, unseen, HULL, 0.15, 3.0)], 0.5, 0.5)[2] \
        is None
    # a pacing walker about to turn back toward the way is waited for again
    back = _walker(0.9, -0.6, 0.3, turns=((-1.0, -0.6), (1.0, -0.6)))
    again = Yielder(HULL, 0.15, 0.5, 3.0, 0.05).update(0.0, p, path, [back], 0.5)
    assert again.limit_mps is not None


def test_far_ahead_of_the_walker_the_drone_crosses_at_full_speed() -> None:
    y = Yielder(HULL, 0.15, 0.5, 3.0, 0.05)
    far = _walker(-3.0, -0.6, 0.2)         # 12 s from the way
    out = y.update(0.0, (0.0, -1.6), [(0.0, 1.6)], [far], 0.5)
    assert out.limit_mps is None and out.planned == frozenset({"walker1"})


def test_the_field_slows_along_its_way_rather_than_stepping_aside() -> None:
    """Flying +y at 0.5 m/s toward a walker's lane: the command keeps its heading (no
    sideways part) and loses speed; the controller's command is the thesis's."""
    field = PotentialField(AvoidanceParams(yield_walkers=True))
    cmd = VelocityCommand((0.5, 0.0, 0.0), 0.0)              # body x = world +y at yaw 90
    out = field.update(0.0, (0.0, -1.6, 1.0), math.pi / 2, (0.0, 1.6, 1.0), cmd,
                       [_walker(-0.8, -0.6, 0.3)])
    vx_b, vy_b, _ = out.command.v_b_mps
    assert out.yield_mps is not None and 0.0 <= vx_b < 0.2 and abs(vy_b) < 0.02
    assert not out.threats or max(t.w for t in out.threats) < 0.05
    plain = PotentialField(AvoidanceParams(yield_walkers=False))    # stepping round
    old = plain.update(0.0, (0.0, -1.6, 1.0), math.pi / 2, (0.0, 1.6, 1.0), cmd,
                       [_walker(-0.8, -0.6, 0.3)])
    assert old.yield_mps is None


def test_a_goal_inside_a_walkers_lane_is_left_to_the_threats() -> None:
    """Hovering beside its goal in a walker's lane the drone cannot wait there: no limit."""
    out = Yielder(HULL, 0.15, 0.5, 3.0, 0.05).update(
        0.0, (0.4, 0.0), [(0.0, 0.0)], [Obstacle("w", (0.0, 1.0), (0.4, 0.4), 0.0,
                                                  (0.0, -0.4))], 0.4)
    assert out.limit_mps is None and not out.planned


def test_a_walker_whose_velocity_changed_lately_takes_more_room_ahead() -> None:
    """The interval of where it may be widens by the track's spread per second ahead; a
    walker whose turn that way is unseen may be back where it came from (turning at once)."""
    steady = Lane("w", (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), 0.65, 0.65, 0.3, 1.0, -1.0, 0.0,
                  1.0)
    assert steady.along_range(2.0) == pytest.approx((0.6, 0.6))
    unsure = Lane("w", (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), 0.65, 0.65, 0.3, 1.0, -1.0, 0.0,
                  1.0, 0.45, 0.2)
    assert unsure.along_range(2.0) == pytest.approx((0.2, 1.0))
    unseen = Lane("w", (0.0, 0.0), (1.0, 0.0), (0.0, 1.0), 0.65, 0.65, 0.3, None, -0.4, 0.0,
                  1.0)
    assert unseen.along_range(1.0) == pytest.approx((-0.3, 0.3))
    assert unseen.along_range(3.0) == pytest.approx((-0.4, 0.9))    # back to its last turn


def test_a_leg_held_back_by_a_walker_too_long_steps_round_it() -> None:
    """A walker pacing across the way whose far turn is never seen (it may always come
    back): after YIELD_MAX_S of waiting the field gives up waiting on that leg (no limit, a
    route round the walker's sweep), and waits again on the next leg."""
    from mocapnav.core.avoidance import YIELD_MAX_S

    field = PotentialField(AvoidanceParams(yield_walkers=True))
    cmd = VelocityCommand((0.5, 0.0, 0.0), 0.0)
    walker = _walker(0.9, -0.6, 0.3)            # past the way, its turn that way unseen
    t, out = 0.0, None
    while t < YIELD_MAX_S + 1.0:
        out = field.update(t, (0.0, -1.6, 1.0), math.pi / 2, (0.0, 1.6, 1.0), cmd, [walker])
        if t < YIELD_MAX_S - 0.5:
            assert out.yield_mps == 0.0 and not field.yield_gave_up
        t += 0.05
    assert out is not None and out.yield_mps is None and field.yield_gave_up
    nxt = field.update(t, (0.0, -1.6, 1.0), math.pi / 2, (0.0, 1.5, 1.0), cmd, [walker])
    assert nxt.yield_mps == 0.0 and not field.yield_gave_up


def test_a_walker_crossed_ahead_of_is_no_threat_while_the_plan_holds() -> None:
    """Crossing a lane ahead of a walker 1.5 m off at full speed: the threat of the walker
    taken on the drone held still (it would break off the crossing) is left out."""
    field = PotentialField(AvoidanceParams(yield_walkers=True))
    cmd = VelocityCommand((0.5, 0.0, 0.0), 0.0)
    walker = _walker(-1.5, -0.9, 0.3, turns=((-2.5, -0.9), (3.0, -0.9)))
    out = field.update(0.0, (0.0, -1.2, 1.0), math.pi / 2, (0.0, 1.6, 1.0), cmd, [walker])
    assert out.yield_mps is None and not out.threats
    plain = PotentialField(AvoidanceParams(yield_walkers=False))
    old = plain.update(0.0, (0.0, -1.2, 1.0), math.pi / 2, (0.0, 1.6, 1.0), cmd, [walker])
    assert old.threats


def test_inside_a_lane_the_drone_goes_on_ahead_of_a_walker_coming_up_behind() -> None:
    """On a walker's line (inside its lane), the walker 1 m behind at 0.3 m/s: the crossing
    is not clear by the plan's margins, nor is backing out (toward the walker's way as much
    as forward), but going on at 0.5 m/s is clear with GO_ON_CLEAR_M and no margin: the drone
    goes on (no sideways move from inside the lane, layout_084's 0.019 m). Nearer, it does
    not: the threats' move it is."""
    p, path = (0.0, -0.6), [(0.0, 1.6)]
    far = ((-2.5, -0.6), (3.0, -0.6))
    behind = _walker(-1.0, -0.6, 0.3, turns=far)
    ln = lane(p, path, behind, HULL, 0.15, 3.0)
    assert ln is not None and ln.s_in_m == 0.0
    assert crossing_start(p, path, [ln], 0.5, 0.5)[2] != 0.0        # not clear now
    out = Yielder(HULL, 0.15, 0.5, 3.0, 0.05).update(0.0, p, path, [behind], 0.5)
    assert out.limit_mps is None and out.planned == frozenset({"walker1"})
    near = _walker(-0.7, -0.6, 0.3, turns=far)
    out = Yielder(HULL, 0.15, 0.5, 3.0, 0.05).update(0.0, p, path, [near], 0.5)
    assert out.limit_mps is None and not out.planned


def test_a_leg_whose_crossings_fail_twice_steps_round() -> None:
    """A walker that is now clear to cross ahead of, now not, in turns of 5 s (a way along
    its lane, layout_137): each clear moment restarts the YIELD_MAX_S count, but a crossing
    begun at full speed and then held back again is a failed one, and after YIELD_FAILED_MAX
    of them the leg steps round the walker (before, the drone waited, began and waited again
    until the mission's time limit); the next leg waits again."""
    from mocapnav.core.avoidance import YIELD_FAILED_MAX, YIELD_MAX_S

    field = PotentialField(AvoidanceParams(yield_walkers=True))
    cmd = VelocityCommand((0.5, 0.0, 0.0), 0.0)
    wait = _walker(0.9, -0.6, 0.3)                              # its turn unseen: wait
    clear = _walker(-3.0, -0.6, 0.2)                            # 12 s away: on
    t = 0.0
    while t < 3.0 * YIELD_MAX_S and not field.yield_gave_up:
        ob = wait if int(t // 5.0) % 2 == 0 else clear
        field.update(t, (0.0, -1.6, 1.0), math.pi / 2, (0.0, 1.6, 1.0), cmd, [ob])
        t += 0.05
    assert field.yield_gave_up
    assert 5.0 * (2 * YIELD_FAILED_MAX) <= t < 5.0 * (2 * YIELD_FAILED_MAX) + 0.2
    nxt = field.update(t, (0.0, -1.6, 1.0), math.pi / 2, (0.0, 1.5, 1.0), cmd, [wait])
    assert nxt.yield_mps == 0.0 and not field.yield_gave_up


def test_a_walker_whose_lane_the_drone_and_its_way_stay_out_of_does_not_move_it() -> None:
    """A drone arriving at a waypoint 0.45 m of hull clearance beside a walker's line (outside
    its lane: 0.15 m), the walker coming along it: it passes the drone by more than the lane's
    clearance if the drone holds, so the drone is not pushed aside off its waypoint (stepping
    round, the walker's predicted closest approach pushes it away). A drone inside the lane is
    pushed aside as before."""
    cmd = VelocityCommand((0.05, 0.0, 0.0), 0.0)
    walker = _walker(-1.2, 0.0, 0.3, turns=((-2.0, 0.0), (2.0, 0.0)))
    at, goal = (0.0, 0.94, 1.0), (0.0, 0.95, 1.0)
    out = PotentialField(AvoidanceParams()).update(0.0, at, math.pi / 2, goal, cmd, [walker])
    assert not out.threats and out.weight == 0.0
    assert out.command.v_b_mps[:2] == pytest.approx((0.05, 0.0))
    stepping = PotentialField(AvoidanceParams(yield_walkers=False))
    old = stepping.update(0.0, at, math.pi / 2, goal, cmd, [walker])
    (th,) = old.threats
    assert th.w > 0.3 and th.n_w == pytest.approx((0.0, 1.0))
    # inside its lane (0.1 m of hull clearance beside its line), the threat moves it aside
    near, near_goal = (0.0, 0.59, 1.0), (0.0, 0.6, 1.0)
    inside = PotentialField(AvoidanceParams()).update(0.0, near, math.pi / 2, near_goal, cmd,
                                                      [walker])
    (th,) = inside.threats
    assert th.w > 0.5 and th.n_w == pytest.approx((0.0, 1.0))
