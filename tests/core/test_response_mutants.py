"""The in-air heading check by the vehicle's response (core/response.py,
HeadingCheck.response_problem) at the edges mutation testing found unpinned (docs/safety.md,
"Mutation testing"): a first-order vehicle in its steady state, flown at 2 m/s, so that both
sides of the 0.5 s window pass twice ``heading_check_m`` within a few steps."""

from __future__ import annotations

import math

from mocapnav.core.preflight import HeadingCheck, PreflightParams
from mocapnav.core.response import Response, ResponseWindow

DT_S = 1.0 / 30.0


def _fly(check: HeadingCheck, r: Response, *, t0_s: float = 0.0, off_deg: float = 0.0,
         speed_mps: float = 2.0, steps: int = 60, rearm_first: bool = False
         ) -> tuple[str | None, int]:
    """Steady flight along the body's +x command at ``speed_mps`` (the daemon's yaw 0), the
    vehicle truly moving ``off_deg`` off it (a rigid body defined so): (the first problem,
    the step it came at; -1 for none)."""
    a = math.radians(off_deg)
    v = (speed_mps * math.cos(a), speed_mps * math.sin(a))
    for i in range(steps):
        t = t0_s + i * DT_S
        p = (v[0] * (t - t0_s), v[1] * (t - t0_s), 1.0)
        got = check.response_problem(t, p, (v[0], v[1], 0.0), 0.0, (speed_mps, 0.0), r,
                                     rearm=rearm_first and i == 0)
        if got is not None:
            return got, i
    return None, -1


def test_a_rearm_through_response_problem_judges_the_next_move_again() -> None:
    """Judged once (a right body passes, done); ``rearm=True`` (a prediction, tracking back)
    arms it again: a body then yawed 90 deg is caught."""
    r = Response(1.0, 0.0, None, 0.5)
    check = HeadingCheck(PreflightParams())
    assert _fly(check, r) == (None, -1) and check.done
    problem, _ = _fly(check, r, t0_s=10.0, off_deg=90.0, rearm_first=True)
    assert problem is not None and "+90 deg off the commanded direction" in problem


def _flown(check: HeadingCheck, r: Response, times_s: list[float], cmd_mps: float,
           v_w_mps: tuple[float, float]) -> list[str | None]:
    """The command +x at ``cmd_mps`` (body = world, yaw 0) at each of ``times_s``, the
    vehicle moving steadily at ``v_w_mps`` from the origin: every step's verdict."""
    out = []
    for t in times_s:
        p = (v_w_mps[0] * t, v_w_mps[1] * t, 1.0)
        out.append(check.response_problem(t, p, (v_w_mps[0], v_w_mps[1], 0.0), 0.0,
                                          (cmd_mps, 0.0), r))
    return out


def test_a_vehicle_barely_moving_across_a_clear_command_is_not_judged() -> None:
    """2 m/s asked along +x, the vehicle drifting 0.3 m/s along +y (it does not answer, say
    the wind): what was seen stays under twice heading_check_m, so no heading verdict."""
    check = HeadingCheck(PreflightParams())
    got = _flown(check, Response(1.0, 0.0, None, 0.5), [i * DT_S for i in range(60)],
                 2.0, (0.0, 0.3))
    assert got == [None] * 60 and not check.done


def test_a_vehicle_pushed_fast_across_a_small_command_is_not_judged() -> None:
    """0.3 m/s asked along +x, the vehicle carried 2 m/s along +y: what the commands explain
    stays under twice heading_check_m, so no heading verdict either."""
    check = HeadingCheck(PreflightParams())
    got = _flown(check, Response(1.0, 0.0, None, 0.5), [i * DT_S for i in range(60)],
                 0.3, (0.0, 2.0))
    assert got == [None] * 60 and not check.done


def test_both_sides_at_exactly_twice_heading_check_m_are_judged() -> None:
    """Steps at 0, 0.25 and 0.5 s (exact in binary), 1.2 m/s asked along +x: both sides are
    exactly 0.6 m (2 x heading_check_m 0.3) at 0.5 s, and the check judges then: a vehicle
    moving along +y is caught at that step, one along +x passes there."""
    times = [0.0, 0.25, 0.5, 0.75]
    r = Response(1.0, 0.0, None, 0.5)
    check = HeadingCheck(PreflightParams())
    got = _flown(check, r, times, 1.2, (0.0, 1.2))
    assert got[:2] == [None, None] and got[2] is not None and "+90 deg off" in got[2]
    right = HeadingCheck(PreflightParams())
    assert _flown(right, r, times[:3], 1.2, (1.2, 0.0)) == [None] * 3 and right.done


def test_a_window_ignores_a_second_state_of_the_same_time() -> None:
    """A state of a time already held (a repeated estimate) changes neither side: the first
    state of each time is kept."""
    w = ResponseWindow(Response(1.0, 0.0, None, 0.5))
    for t in (0.0, 0.25, 0.5):
        w.add(t, (1.2 * t, 0.0), (1.2, 0.0), (1.2, 0.0))
    before = w.sides()
    w.add(0.5, (0.0, 0.6), (0.0, 1.2), (0.0, 1.2))
    assert before == ((0.6, 0.0), (0.6, 0.0)) and w.sides() == before


def test_a_window_far_from_the_origin_is_the_same_window() -> None:
    """Positions of 5 m and more (beyond the times, in seconds): the same sides as at the
    origin, the states ordered by their time, not their place."""
    w = ResponseWindow(Response(1.0, 0.0, None, 0.5))
    for t in (0.0, 0.25, 0.5):
        w.add(t, (5.0 + 1.2 * t, -7.0), (1.2, 0.0), (1.2, 0.0))
    got = w.sides()
    assert got is not None and got[0] == (0.6, 0.0)
    assert math.isclose(got[1][0], 0.6, abs_tol=1e-12) and got[1][1] == 0.0


def test_a_window_keeps_only_the_last_span_after_a_gap() -> None:
    """States at 0, 0.25, 0.5 and then 1.0 s (a 0.5 s span): the stretch judged is the last
    0.5 s, 0.5 to 1.0 s (0.6 m at 1.2 m/s on both sides), not one reaching back further."""
    w = ResponseWindow(Response(1.0, 0.0, None, 0.5))
    for t in (0.0, 0.25, 0.5, 1.0):
        w.add(t, (1.2 * t, 0.0), (1.2, 0.0), (1.2, 0.0))
    assert w.sides() == ((0.6, 0.0), (0.6, 0.0))
