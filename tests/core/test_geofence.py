"""Geofence: parameter rules, the box distances on a table, the soft walls (zero outside the
band, growing toward the wall), the hard cut (never more outward, never cutting inward motion),
the body/world rotation with yaw, floor and ceiling, and the disabled fence as the identity."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.core.checked import RangeError
from mocapnav.core.geofence import WALLS, Geofence, GeofenceParams
from mocapnav.core.types import VelocityCommand

P = GeofenceParams()          # x, y in [-3, 3], z in [0, 2.5], margin 0.3, breach 0.1, 0.5 m/s
FENCE = Geofence(P)
OFF = Geofence(dataclasses.replace(P, enabled=False))
NORMALS = {  # outward unit normal of each wall, world frame
    "x_min_m": (-1.0, 0.0, 0.0), "x_max_m": (1.0, 0.0, 0.0),
    "y_min_m": (0.0, -1.0, 0.0), "y_max_m": (0.0, 1.0, 0.0),
    "z_min_m": (0.0, 0.0, -1.0), "z_max_m": (0.0, 0.0, 1.0),
}

coord_x = st.floats(-4.0, 4.0)
coord_z = st.floats(-1.0, 3.5)
points = st.tuples(coord_x, coord_x, coord_z)
speeds = st.floats(-2.0, 2.0)
velocities = st.tuples(speeds, speeds, speeds)
yaws = st.floats(-4.0, 4.0)


def rot(yaw: float) -> np.ndarray:
    """R(yaw) about z, body -> world (an independent reference for core/frames.py)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def in_band(wall: str, p: tuple[float, float, float], fence: Geofence = FENCE) -> bool:
    """The band, computed here from the depths (independent of ``Geofence.in_band``)."""
    d = fence.depths_m(p)[WALLS.index(wall)]
    return d < fence.p.margin_m or d <= 0.0


def outward(v: tuple[float, ...], wall: str) -> float:
    return float(np.dot(v, NORMALS[wall]))


# -- parameters ---------------------------------------------------------------------------------
def test_defaults() -> None:
    assert (P.enabled, P.x_min_m, P.x_max_m, P.y_min_m, P.y_max_m, P.z_min_m, P.z_max_m) == (
        True, -3.0, 3.0, -3.0, 3.0, 0.0, 2.5)
    assert (P.margin_m, P.breach_m, P.repulsion_max_mps) == (0.3, 0.1, 0.5)


@pytest.mark.parametrize(("kwargs", "field", "expected"), [
    ({"x_min_m": 1.0, "x_max_m": 1.0}, "x_max_m", "> x_min_m (1.0)"),
    ({"y_min_m": 2.0, "y_max_m": -2.0}, "y_max_m", "> y_min_m (2.0)"),
    ({"z_min_m": 2.5}, "z_max_m", "> z_min_m (2.5)"),
    ({"margin_m": -0.1}, "margin_m", ">= 0"),
    ({"breach_m": -0.1}, "breach_m", ">= 0"),
    ({"margin_m": 1.25}, "margin_m", "< 1.25 (half the fence's smallest side, z)"),
    ({"x_min_m": -0.5, "x_max_m": 0.5, "margin_m": 0.5}, "margin_m", "< 0.5"),
    ({"breach_m": 2.0}, "breach_m", "< 1.25"),
    ({"repulsion_max_mps": -1.0}, "repulsion_max_mps", ">= 0"),
    ({"repulsion_max_mps": 21.0}, "repulsion_max_mps", "<= 20"),
    ({"x_max_m": math.inf}, "x_max_m", "finite"),
    ({"margin_m": math.nan}, "margin_m", "finite"),
    ({"z_min_m": -0.5}, "z_min_m", ">= 0"),
    ({"x_max_m": 101.0}, "x_max_m", "<= 100"),
])
def test_params_refuse(kwargs: dict, field: str, expected: str) -> None:
    with pytest.raises(RangeError) as e:
        GeofenceParams(**kwargs)
    assert e.value.field == field and expected in e.value.message, str(e.value)


def test_params_accept_a_zero_margin_and_a_raised_floor() -> None:
    g = Geofence(GeofenceParams(z_min_m=0.5, z_max_m=3.0, margin_m=0.0, breach_m=0.0))
    assert g.contains((0.0, 0.0, 0.5)) and not g.contains((0.0, 0.0, 0.4))


# -- distances on a table -----------------------------------------------------------------------
@pytest.mark.parametrize(("p", "outside", "contains", "breached"), [
    ((0.0, 0.0, 1.25), -1.25, True, False),      # the centre: nearest walls floor/ceiling
    ((0.0, 0.0, 1.0), -1.0, True, False),        # 1 m above the floor
    ((2.5, 0.0, 1.25), -0.5, True, False),
    ((3.0, 0.0, 1.0), 0.0, True, False),         # on a wall: inside
    ((3.05, 0.0, 1.0), 0.05, False, False),      # past, within breach_m
    ((3.09, 0.0, 1.0), 0.09, False, False),
    ((3.125, 0.0, 1.0), 0.125, False, True),    # past breach_m
    ((3.2, 0.0, 1.0), 0.2, False, True),
    ((-3.5, 0.0, 1.0), 0.5, False, True),
    ((0.0, 3.4, 1.0), 0.4, False, True),
    ((0.0, -3.01, 1.0), 0.01, False, False),
    ((0.0, 0.0, -0.2), 0.2, False, True),        # under the floor
    ((0.0, 0.0, 2.55), 0.05, False, False),      # above the ceiling, within breach_m
    ((0.0, 0.0, 2.7), 0.2, False, True),
    ((4.0, -3.5, 3.0), 1.0, False, True),        # past three walls: the furthest
    ((50.0, 0.0, 1.0), 47.0, False, True),
    ((2.0, 1.0), -1.0, True, False),             # 2-D: x and y only
    ((2.0, 3.3), 0.3, False, True),
])
def test_box_distances(p: tuple[float, ...], outside: float, contains: bool,
                       breached: bool) -> None:
    assert FENCE.outside_m(p) == pytest.approx(outside, abs=1e-12)
    assert FENCE.contains(p) is contains
    assert FENCE.breached(p) is breached


def test_contains_with_an_inset() -> None:
    assert FENCE.contains((2.75, 0.0, 1.0), inset_m=0.25)    # exactly the inset: inside
    assert not FENCE.contains((2.76, 0.0, 1.0), inset_m=0.25)
    assert not FENCE.contains((0.0, 0.0, 0.2), inset_m=0.3)
    assert FENCE.contains((3.25, 0.0, 1.0), inset_m=-0.25)   # a negative inset reaches out
    assert not FENCE.contains((3.3, 0.0, 1.0), inset_m=-0.25)


def test_depths_name_the_walls_in_order() -> None:
    assert WALLS == ("x_min_m", "x_max_m", "y_min_m", "y_max_m", "z_min_m", "z_max_m")
    assert FENCE.depths_m((1.0, -2.0, 0.5)) == (4.0, 2.0, 1.0, 5.0, 0.5, 2.0)
    assert len(FENCE.depths_m((1.0, -2.0))) == 4
    with pytest.raises(ValueError, match="2-D or 3-D"):
        FENCE.depths_m((1.0,))


@given(points)
def test_outside_is_minus_the_nearest_wall_inside(p: tuple[float, float, float]) -> None:
    d = FENCE.depths_m(p)
    assert FENCE.outside_m(p) == -min(d)
    assert FENCE.contains(p) == (FENCE.outside_m(p) <= 0.0)


# -- soft walls ---------------------------------------------------------------------------------
@given(st.floats(-2.699, 2.699), st.floats(-2.699, 2.699), st.floats(0.301, 2.199))
def test_no_repulsion_inside_the_inner_box(x: float, y: float, z: float) -> None:
    assert FENCE.repulsion_w((x, y, z)) == (0.0, 0.0, 0.0)
    v = (0.3, -0.2, 0.1)
    assert FENCE.limit_w((x, y, z), v) == v         # no band: untouched


@pytest.mark.parametrize("wall", WALLS)
def test_repulsion_grows_toward_each_wall_and_points_inward(wall: str) -> None:
    n = np.array(NORMALS[wall])
    axis = int(np.argmax(np.abs(n)))
    centre = np.array([0.0, 0.0, 1.25])
    wall_at = getattr(P, wall)
    mags = []
    for depth in (0.5, 0.3, 0.25, 0.2, 0.15, 0.1, 0.05, 0.0, -0.1, -1.0):  # into the band, past
        p = centre.copy()
        p[axis] = wall_at - depth * n[axis]
        rep = np.array(FENCE.repulsion_w(tuple(p)))
        assert rep @ n <= 0.0                      # inward (or zero)
        assert np.allclose(rep - (rep @ n) * n, 0.0)   # along the wall's normal only
        mags.append(float(-(rep @ n)))
    assert mags[:2] == pytest.approx([0.0, 0.0], abs=1e-12)   # outside the band, its edge
    assert all(a < b for a, b in zip(mags[1:8], mags[2:8]))   # strictly growing to the wall
    assert mags[3] == pytest.approx(0.5 * (1 - 0.2 / 0.3))     # linear in the depth
    assert mags[7:] == [pytest.approx(0.5)] * 3    # repulsion_max_mps at the wall and beyond


@given(points)
def test_repulsion_is_bounded_per_axis(p: tuple[float, float, float]) -> None:
    assert all(abs(r) <= P.repulsion_max_mps + 1e-12 for r in FENCE.repulsion_w(p))


def test_a_corner_pushes_along_both_walls() -> None:
    rx, ry, rz = FENCE.repulsion_w((3.0, -3.0, 1.0))
    assert (rx, ry, rz) == pytest.approx((-0.5, 0.5, 0.0))


# -- hard cut -----------------------------------------------------------------------------------
@settings(max_examples=300)
@given(points, velocities)
def test_limit_never_increases_the_outward_component_in_the_band(
        p: tuple[float, float, float], v: tuple[float, float, float]) -> None:
    out = FENCE.limit_w(p, v)
    assert FENCE.in_band(p) == tuple(in_band(wall, p) for wall in WALLS)
    for wall in WALLS:
        if in_band(wall, p):
            assert outward(out, wall) <= 0.0                 # nothing further out
            assert outward(out, wall) <= outward(v, wall) + 1e-12   # never more outward


@settings(max_examples=300)
@given(points, velocities)
def test_limit_never_cuts_inward_motion(p: tuple[float, float, float],
                                        v: tuple[float, float, float]) -> None:
    out = FENCE.limit_w(p, v)
    rep = FENCE.repulsion_w(p)
    for i in range(3):
        lo, hi = WALLS[2 * i], WALLS[2 * i + 1]
        expected = v[i] + rep[i]
        if in_band(hi, p) and expected > 0.0:
            expected = 0.0
        if in_band(lo, p) and expected < 0.0:
            expected = 0.0
        assert out[i] == pytest.approx(expected, abs=1e-12)


def test_limit_examples() -> None:
    # in the x_max band at depth 0.1: push 0.5 * (1 - 0.1/0.3) = 1/3 m/s inward
    assert FENCE.limit_w((2.9, 0.0, 1.0), (1.0, 0.2, 0.0)) == pytest.approx((0.0, 0.2, 0.0))
    assert FENCE.limit_w((2.9, 0.0, 1.0), (0.0, 0.0, 0.0)) == pytest.approx((-1 / 3, 0.0, 0.0))
    assert FENCE.limit_w((2.9, 0.0, 1.0), (-0.4, 0.0, 0.0)) == pytest.approx(
        (-0.4 - 1 / 3, 0.0, 0.0))                            # inward motion kept, and pushed
    assert FENCE.limit_w((2.9, 0.0, 1.0), (0.2, 0.0, 0.0)) == pytest.approx(
        (0.2 - 1 / 3, 0.0, 0.0))                             # the push outweighs the command
    # past the wall: full push back, never further out
    assert FENCE.limit_w((3.5, 0.0, 1.0), (2.0, 0.0, 0.0)) == pytest.approx((0.0, 0.0, 0.0))
    assert FENCE.limit_w((3.5, 0.0, 1.0), (0.0, 0.0, 0.0)) == pytest.approx((-0.5, 0.0, 0.0))


def test_zero_margin_cuts_only_on_and_past_the_wall() -> None:
    g = Geofence(dataclasses.replace(P, margin_m=0.0))
    assert g.limit_w((2.99, 0.0, 1.0), (1.0, 0.0, 0.0)) == (1.0, 0.0, 0.0)
    assert g.limit_w((3.0, 0.0, 1.0), (1.0, 0.0, 0.0)) == pytest.approx((0.0, 0.0, 0.0))
    assert g.repulsion_w((3.0, 0.0, 1.0)) == pytest.approx((-0.5, 0.0, 0.0))


# -- floor and ceiling --------------------------------------------------------------------------
def test_floor_stops_a_descent_and_lifts() -> None:
    cmd = VelocityCommand((0.1, 0.0, -0.5), 0.2)
    out = FENCE.limit((0.0, 0.0, 0.1), 0.0, cmd)
    assert out.v_b_mps == pytest.approx((0.1, 0.0, 0.0))
    out = FENCE.limit((0.0, 0.0, 0.1), 0.0, VelocityCommand((0.0, 0.0, 0.0), 0.0))
    assert out.v_b_mps[2] == pytest.approx(0.5 * (1 - 0.1 / 0.3))     # lifted
    out = FENCE.limit((0.0, 0.0, 0.1), 0.0, VelocityCommand((0.0, 0.0, 0.4), 0.0))
    assert out.v_b_mps[2] == pytest.approx(0.4 + 0.5 * (1 - 0.1 / 0.3))   # climbing: kept


def test_ceiling_stops_a_climb_and_presses_down() -> None:
    out = FENCE.limit((0.0, 0.0, 2.45), 1.0, VelocityCommand((0.0, 0.0, 0.7), 0.0))
    assert out.v_b_mps == pytest.approx((0.0, 0.0, 0.0))
    out = FENCE.limit((0.0, 0.0, 2.6), 1.0, VelocityCommand((0.0, 0.0, 0.0), 0.0))
    assert out.v_b_mps == pytest.approx((0.0, 0.0, -0.5))
    assert FENCE.breached((0.0, 0.0, 2.65)) and not FENCE.breached((0.0, 0.0, 2.55))


def test_a_2d_position_leaves_z_alone() -> None:
    assert FENCE.limit_w((0.0, 0.0), (0.0, 0.0, -5.0)) == (0.0, 0.0, -5.0)
    assert FENCE.repulsion_w((2.9, 0.0))[2] == 0.0


# -- body frame and yaw -------------------------------------------------------------------------
@settings(max_examples=200)
@given(points, velocities, yaws, st.floats(-1.0, 1.0))
def test_limit_rotates_body_to_world_and_back(p: tuple[float, float, float],
                                              v_b: tuple[float, float, float], yaw: float,
                                              yaw_rate: float) -> None:
    out = FENCE.limit(p, yaw, VelocityCommand(v_b, yaw_rate))
    v_w = rot(yaw) @ np.array(v_b)
    expected_b = rot(yaw).T @ np.array(FENCE.limit_w(p, tuple(v_w)))
    assert np.allclose(out.v_b_mps, expected_b, atol=1e-9)
    assert out.yaw_rate_radps == yaw_rate                    # passes through


@pytest.mark.parametrize(("yaw", "v_b", "expected_b"), [
    (0.0, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)),            # facing the x_max wall: stopped
    (math.pi, (-1.0, 0.0, 0.0), (0.0, 0.0, 0.0)),       # backing into it
    (math.pi / 2, (0.0, -1.0, 0.0), (0.0, 0.0, 0.0)),   # sideways (body -y = world +x)
    (math.pi / 2, (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),    # along the wall (world +y): kept
    (math.pi, (1.0, 0.0, 0.0), (1.0, 0.0, 0.0)),        # facing away, going away: kept
])
def test_the_cut_follows_the_yaw_at_the_wall(yaw: float, v_b: tuple[float, float, float],
                                             expected_b: tuple[float, float, float]) -> None:
    g = Geofence(dataclasses.replace(P, repulsion_max_mps=0.0))   # the cut alone
    out = g.limit((2.95, 0.0, 1.0), yaw, VelocityCommand(v_b, 0.0))
    assert out.v_b_mps == pytest.approx(expected_b, abs=1e-12)


def test_the_push_is_rotated_into_the_body_frame() -> None:
    # at the x_max wall facing +y (yaw 90 deg), world -x is body +y (left)
    out = FENCE.limit((3.0, 0.0, 1.0), math.pi / 2, VelocityCommand((0.0, 0.0, 0.0), 0.0))
    assert out.v_b_mps == pytest.approx((0.0, 0.5, 0.0), abs=1e-12)


# -- disabled -----------------------------------------------------------------------------------
@given(points, velocities, yaws)
def test_a_disabled_fence_is_the_identity(p: tuple[float, float, float],
                                          v: tuple[float, float, float], yaw: float) -> None:
    cmd = VelocityCommand(v, 0.3)
    assert OFF.limit(p, yaw, cmd) is cmd
    assert OFF.limit_w(p, v) == v
    assert OFF.repulsion_w(p) == (0.0, 0.0, 0.0)
    assert OFF.contains(p) and not OFF.breached(p)


# -- problems -----------------------------------------------------------------------------------
def test_problems_name_the_point_the_wall_and_the_distance() -> None:
    pts = [("waypoints[0]", (0.0, 0.0, 1.0)),
           ("waypoints[3]", (4.0, 0.0, 1.0)),
           ("waypoints[4]", (3.0, -3.0, 2.5)),               # on three walls: inside
           ("sim.start", (0.0, 0.0, -0.5)),
           ("waypoints[5]", (-3.3, 3.25, 2.7)),
           ("obstacles[0].path_m[1]", (0.0, 3.5)),          # 2-D: x and y only
           ("obstacles[1]", (1.0, 1.0))]
    assert FENCE.problems(pts) == [
        "waypoints[3] (4.0, 0.0, 1.0) is 1.0 m past x_max_m 3.0",
        "sim.start (0.0, 0.0, -0.5) is 0.5 m past z_min_m 0.0",
        "waypoints[5] (-3.3, 3.25, 2.7) is 0.3 m past x_min_m -3.0 and 0.25 m past y_max_m "
        "3.0 and 0.2 m past z_max_m 2.5",
        "obstacles[0].path_m[1] (0.0, 3.5) is 0.5 m past y_max_m 3.0",
    ]
    assert FENCE.problems([]) == []
    assert FENCE.crossing((1.0, 1.0, 1.0)) is None
