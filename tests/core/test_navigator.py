"""Waypoint navigator and the thesis's navigation-list format."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.core.navigator import (
    Navigator,
    NavState,
    Tolerance,
    Waypoint,
    parse_navigation_list,
)
from mocapnav.core.types import Estimate, Setpoint

TOL = Tolerance(position_m=0.20, yaw_rad=0.15)


def est(t: float, p=(0.0, 0.0, 1.0), yaw: float = 0.0) -> Estimate:
    return Estimate(t, tuple(p), yaw, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0, False)


# -- tolerance -----------------------------------------------------------------------------------
@pytest.mark.parametrize(("offset", "reached"), [
    ((0.19, 0.19, 0.19), True),     # per axis, not Euclidean: |offset| = 0.33 m > 0.20 m
    ((-0.19, 0.19, -0.19), True),
    ((0.21, 0.0, 0.0), False),
    ((0.0, 0.21, 0.0), False),
    ((0.0, 0.0, -0.21), False),
    ((0.19, 0.19, 0.25), False),    # inside on two axes, outside on one
    ((0.25, 0.19, 0.19), False),
])
def test_per_axis_position_tolerance(offset, reached) -> None:
    target = (1.0, -2.0, 1.5)
    nav = Navigator([Waypoint(target, 0.0)], TOL)
    p = tuple(t + o for t, o in zip(target, offset))
    assert nav.within_tolerance(est(0.0, p)) is reached
    assert (nav.update(est(0.0, p)) == 0) is reached


@pytest.mark.parametrize(("yaw_sp", "yaw_est", "reached"), [
    (math.pi, -math.pi + 0.01, True),      # 0.01 rad apart across the cut
    (-math.pi + 0.05, math.pi - 0.05, True),
    (math.pi - 0.1, -math.pi + 0.1, False),  # 0.2 rad apart across the cut
    (0.0, 0.14, True),
    (0.0, -0.16, False),
    (3 * math.pi, math.pi, True),          # the setpoint is wrapped
])
def test_yaw_by_wrapped_difference(yaw_sp, yaw_est, reached) -> None:
    nav = Navigator([Waypoint((0.0, 0.0, 1.0), yaw_sp)], TOL)
    assert nav.within_tolerance(est(0.0, yaw=yaw_est)) is reached


def test_yaw_none_keeps_the_previous_yaw() -> None:
    wps = [Waypoint((0.0, 0.0, 1.0), None), Waypoint((1.0, 0.0, 1.0), 1.2),
           Waypoint((1.0, 1.0, 1.0), None), Waypoint((0.0, 1.0, 1.0), -0.5),
           Waypoint((0.0, 0.0, 1.0), None)]
    nav = Navigator(wps, TOL, initial=Setpoint((0.0, 0.0, 1.0), 0.7))
    yaws = []
    for k, wp in enumerate(wps):
        yaws.append(nav.setpoint.yaw_w_rad)
        assert nav.setpoint.p_w_m == wp.p_w_m
        assert nav.update(est(float(k), wp.p_w_m, nav.setpoint.yaw_w_rad)) == k
    assert yaws == pytest.approx([0.7, 1.2, 1.2, -0.5, -0.5], abs=1e-15)


# -- hold ------------------------------------------------------------------------------------------
def test_hold_must_be_continuous_and_restarts_on_leaving() -> None:
    target = (0.0, 0.0, 1.0)
    outside = (0.5, 0.0, 1.0)
    nav = Navigator([Waypoint(target, 0.0, hold_s=1.0), Waypoint((2.0, 0.0, 1.0), 0.0)], TOL)
    # inside for 0.0..0.875 s (not long enough), out at 0.875, back in from 1.0 s
    timeline = [(k * 0.125, target) for k in range(7)] + [(0.875, outside)]
    timeline += [(1.0 + k * 0.125, target) for k in range(9)]      # 1.0 .. 2.0 s inclusive
    hits = []
    for t, p in timeline:
        r = nav.update(est(t, p))
        if r is not None:
            hits.append((t, r))
    assert hits == [(2.0, 0)]                    # hold restarted at 1.0 s, complete at 2.0 s
    assert nav.index == 1 and nav.reached == 1


def test_hold_counts_from_the_first_estimate_inside() -> None:
    nav = Navigator([Waypoint((0.0, 0.0, 1.0), 0.0, hold_s=0.5)], TOL)
    assert nav.update(est(10.0)) is None
    assert nav.update(est(10.25)) is None
    assert nav.update(est(10.4375)) is None
    assert nav.update(est(10.5)) == 0


def test_zero_hold_reaches_at_once() -> None:
    nav = Navigator([Waypoint((0.0, 0.0, 1.0), 0.0)], TOL)
    assert nav.update(est(0.0)) == 0


# -- sequencing ------------------------------------------------------------------------------------
def test_finishes_after_the_last_waypoint() -> None:
    wps = [Waypoint((float(i), 0.0, 1.0), 0.0) for i in range(3)]
    nav = Navigator(wps, TOL)
    assert nav.update(est(0.0, (5.0, 0.0, 1.0))) is None          # far away: nothing
    results = [nav.update(est(1.0 + i, wp.p_w_m)) for i, wp in enumerate(wps)]
    assert results == [0, 1, 2]
    assert nav.state is NavState.FINISHED
    assert nav.reached == 3
    assert nav.setpoint.p_w_m == wps[-1].p_w_m                     # the last one is held
    assert nav.update(est(10.0, wps[-1].p_w_m)) is None           # no more events
    assert nav.reached == 3


def test_a_waypoint_is_not_skipped_by_being_near_the_next_one() -> None:
    wps = [Waypoint((0.0, 0.0, 1.0), 0.0), Waypoint((1.0, 0.0, 1.0), 0.0)]
    nav = Navigator(wps, TOL)
    assert nav.update(est(0.0, (1.0, 0.0, 1.0))) is None
    assert nav.index == 0


def test_empty_mission_is_refused() -> None:
    with pytest.raises(ValueError):
        Navigator([], TOL)


# -- navigation list -----------------------------------------------------------------------------
THESIS_LIST = """\
# square in XY at 1 m
0 0 1 0

1.5 0 1 1.5708
1.5, 1.5, 1, 3.1416   # commas are fine
   0 1.5 1 -1.5708
0 0 1 0"""      # no newline at the end: the original's eof loop lost or doubled this one


def test_parse_thesis_list() -> None:
    wps = parse_navigation_list(THESIS_LIST)
    assert [w.p_w_m for w in wps] == [(0.0, 0.0, 1.0), (1.5, 0.0, 1.0), (1.5, 1.5, 1.0),
                                      (0.0, 1.5, 1.0), (0.0, 0.0, 1.0)]
    assert [w.yaw_w_rad for w in wps] == [0.0, 1.5708, 3.1416, -1.5708, 0.0]


@pytest.mark.parametrize("ending", ["", "\n", "\n\n\n", "\r\n", "\n# trailing comment", "\n   "])
def test_no_line_dropped_or_duplicated_whatever_the_ending(ending: str) -> None:
    body = "\n".join(f"{i} {-i} 1 {i / 10}" for i in range(7))
    wps = parse_navigation_list(body + ending)
    assert [w.p_w_m[0] for w in wps] == [float(i) for i in range(7)]


def test_crlf_list() -> None:
    wps = parse_navigation_list("1 2 3 0\r\n4 5 6 0.5\r\n")
    assert [w.p_w_m for w in wps] == [(1.0, 2.0, 3.0), (4.0, 5.0, 6.0)]


coord = st.floats(min_value=-100, max_value=100, allow_nan=False).map(lambda v: round(v, 4))


@given(st.lists(st.tuples(coord, coord, coord, coord), min_size=1, max_size=40),
       st.lists(st.sampled_from(["", "   ", "# c", "\t"]), max_size=40),
       st.sampled_from([" ", "  ", "\t", ", ", ","]), st.booleans(), st.integers(0, 1000))
@settings(max_examples=200, deadline=None)
def test_parse_round_trip(points, fillers, sep, trailing_newline, seed) -> None:
    lines = [sep.join(repr(v) for v in p) for p in points]
    for i, f in enumerate(fillers):                   # sprinkle blank and comment lines
        lines.insert((seed * (i + 1)) % (len(lines) + 1), f)
    text = "\n".join(lines) + ("\n" if trailing_newline else "")
    wps = parse_navigation_list(text)
    assert [(*w.p_w_m, w.yaw_w_rad) for w in wps] == [tuple(p) for p in points]


@pytest.mark.parametrize(("text", "line"), [
    ("0 0 1 0\n1 2 3\n", 2),
    ("0 0 1 0\n\n# ok\n1 2 x 0\n", 4),
    ("0 0 1 0\n1 2 3 4 5", 2),
    ("nan 0 1 0", 1),
    ("0 0 1 0\n0 inf 1 0", 2),
])
def test_errors_name_the_source_and_line(text: str, line: int) -> None:
    with pytest.raises(ValueError, match=rf"^square\.txt: line {line}: "):
        parse_navigation_list(text, source="square.txt")


@pytest.mark.parametrize("text", ["", "\n\n", "# only a comment\n"])
def test_empty_list_is_an_error(text: str) -> None:
    with pytest.raises(ValueError, match="no waypoints"):
        parse_navigation_list(text, source="empty.txt")
