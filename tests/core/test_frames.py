"""Frames and angles: wrap_to_pi, yaw <-> quaternion, Motive Y-up -> world Z-up, body <-> world.

References are built here from rotation matrices and the Hamilton quaternion product, not from
the functions under test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.core.frames import (
    body_to_world_xy,
    world_to_body_xy,
    wrap_to_pi,
    yaw_from_quat_xyzw,
    yup_to_zup_position,
    yup_to_zup_quat,
)

angles = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
unit = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)


# -- independent references -------------------------------------------------------------------
def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    ])


def qrotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate v by the unit quaternion q: q v q*."""
    conj = np.array([-q[0], -q[1], -q[2], q[3]])
    return qmul(qmul(q, np.array([v[0], v[1], v[2], 0.0])), conj)[:3]


def q_axis_angle(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    s = math.sin(0.5 * angle)
    return np.array([axis[0] * s, axis[1] * s, axis[2] * s, math.cos(0.5 * angle)])


def random_unit_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


# -- wrap_to_pi ---------------------------------------------------------------------------------
@given(angles)
@settings(max_examples=2000, deadline=None)
def test_wrap_to_pi_range_idempotent_and_congruent(a: float) -> None:
    w = wrap_to_pi(a)
    assert -math.pi < w <= math.pi
    assert wrap_to_pi(w) == w                              # exactly, not just close
    k = (a - w) / (2.0 * math.pi)
    assert abs(k - round(k)) < 1e-9 * max(1.0, abs(a))   # differs by whole turns only


@pytest.mark.parametrize(("a", "expected"), [
    (0.0, 0.0), (math.pi, math.pi), (-math.pi, math.pi), (3 * math.pi, math.pi),
    (-3 * math.pi, math.pi), (2 * math.pi, 0.0), (math.pi + 0.1, -math.pi + 0.1),
    (-math.pi - 0.1, math.pi - 0.1), (7.0, 7.0 - 2 * math.pi), (-1.0, -1.0),
])
def test_wrap_to_pi_table(a: float, expected: float) -> None:
    assert wrap_to_pi(a) == pytest.approx(expected, abs=1e-12)


any_finite = st.floats(allow_nan=False, allow_infinity=False)


@given(any_finite)
@settings(max_examples=2000, deadline=None)
def test_wrap_to_pi_over_every_finite_float(a: float) -> None:
    """The whole double range, not only plausible angles: range and exact idempotence."""
    w = wrap_to_pi(a)
    assert -math.pi < w <= math.pi
    assert wrap_to_pi(w) == w


@given(st.floats(min_value=-1e4, max_value=1e4, allow_nan=False))
@settings(max_examples=2000, deadline=None)
def test_wrap_to_pi_agrees_with_atan2_of_sin_cos(a: float) -> None:
    """The independent reference: atan2(sin a, cos a) names the same direction. Near the cut
    the two may land on opposite sides (pi vs -pi + eps), so compare on the circle."""
    w = wrap_to_pi(a)
    ref = math.atan2(math.sin(a), math.cos(a))
    d = abs(w - ref)
    assert min(d, 2.0 * math.pi - d) < 1e-9 * max(1.0, abs(a))
    if abs(abs(ref) - math.pi) > 1e-6:                    # away from the cut: the same number
        assert w == pytest.approx(ref, abs=1e-9 * max(1.0, abs(a)))


def test_wrap_to_pi_boundary() -> None:
    """(-pi, pi]: both ends map to +pi; one step past either end crosses over."""
    assert wrap_to_pi(math.pi) == math.pi
    assert wrap_to_pi(-math.pi) == math.pi
    assert wrap_to_pi(3.0 * math.pi) == pytest.approx(math.pi)
    assert wrap_to_pi(-3.0 * math.pi) == pytest.approx(math.pi)
    just_below_minus_pi = math.nextafter(-math.pi, -math.inf)
    assert wrap_to_pi(just_below_minus_pi) == pytest.approx(math.pi, abs=1e-15)
    assert wrap_to_pi(just_below_minus_pi) <= math.pi
    assert wrap_to_pi(math.nextafter(math.pi, math.inf)) == math.pi   # an ulp out: onto the cut
    assert wrap_to_pi(math.pi + 1e-9) == pytest.approx(-math.pi + 1e-9, abs=1e-15)
    just_above_minus_pi = math.nextafter(-math.pi, 0.0)
    assert wrap_to_pi(just_above_minus_pi) == just_above_minus_pi
    assert wrap_to_pi(-0.0) == 0.0


@pytest.mark.parametrize("a", [math.nan, math.inf, -math.inf])
def test_wrap_to_pi_non_finite_is_nan(a: float) -> None:
    """Decided: NaN out, never an exception (math.fmod would raise on inf)."""
    assert math.isnan(wrap_to_pi(a))


def test_one_wrap_to_pi_in_the_package() -> None:
    """Every module uses core.frames.wrap_to_pi; no second definition creeps back."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "mocapnav"
    defs = [str(p.relative_to(root)) for p in root.rglob("*.py")
            for n in ast.walk(ast.parse(p.read_text(encoding="utf-8")))
            if isinstance(n, ast.FunctionDef) and n.name == "wrap_to_pi"]
    assert defs == ["core/frames.py"]


# -- yaw <-> quaternion ---------------------------------------------------------------------------
def quat_xyzw_from_yaw(yaw_rad: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a pure rotation by ``yaw_rad`` about +z (the reference)."""
    return (0.0, 0.0, math.sin(0.5 * yaw_rad), math.cos(0.5 * yaw_rad))


@given(st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False))
@settings(max_examples=500, deadline=None)
def test_yaw_quat_round_trip(yaw: float) -> None:
    back = yaw_from_quat_xyzw(*quat_xyzw_from_yaw(yaw))
    assert abs(wrap_to_pi(back - yaw)) < 1e-12
    assert -math.pi < back <= math.pi


@pytest.mark.parametrize("yaw", [0.0, 0.5, math.pi / 2, math.pi, -math.pi / 2, -2.5])
def test_quat_from_yaw_matches_rotation_matrix(yaw: float) -> None:
    q = np.array(quat_xyzw_from_yaw(yaw))
    for v in (np.array([1.0, 0.0, 0.0]), np.array([0.3, -2.0, 0.7])):
        np.testing.assert_allclose(qrotate(q, v), rot_z(yaw) @ v, atol=1e-12)


def test_yaw_is_counter_clockwise_about_z() -> None:
    # body x forward turned +90 deg points along world +y (REP 103)
    q = np.array(quat_xyzw_from_yaw(math.pi / 2))
    np.testing.assert_allclose(qrotate(q, np.array([1.0, 0.0, 0.0])), [0.0, 1.0, 0.0],
                               atol=1e-12)


def test_yaw_from_tilted_quat_is_the_zyx_yaw() -> None:
    rng = np.random.default_rng(7)
    for _ in range(500):
        yaw, pitch, roll = rng.uniform(-math.pi, math.pi), rng.uniform(-1.2, 1.2), \
            rng.uniform(-1.2, 1.2)
        q = qmul(qmul(q_axis_angle((0, 0, 1), yaw), q_axis_angle((0, 1, 0), pitch)),
                 q_axis_angle((1, 0, 0), roll))
        R = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
        ref = math.atan2(R[1, 0], R[0, 0])
        got = yaw_from_quat_xyzw(*q)
        assert abs(wrap_to_pi(got - ref)) < 1e-9
        assert abs(wrap_to_pi(got - yaw)) < 1e-9


# -- Motive Y-up -> world Z-up -------------------------------------------------------------------
R_YUP_TO_ZUP = rot_x(math.pi / 2)   # +90 deg about x


def test_yup_to_zup_matrix_is_what_the_thesis_describes() -> None:
    # Y-up's up axis becomes Z-up's up axis; y_zup = -z_yup, z_zup = y_yup, x unchanged
    np.testing.assert_allclose(R_YUP_TO_ZUP @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(R_YUP_TO_ZUP @ [0.0, 0.0, 1.0], [0.0, -1.0, 0.0], atol=1e-15)


def test_yup_to_zup_position_is_the_rotation() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        p = rng.uniform(-5, 5, size=3)
        np.testing.assert_allclose(yup_to_zup_position(*p), R_YUP_TO_ZUP @ p, atol=1e-12)


def test_yup_to_zup_quat_rotates_vectors_consistently() -> None:
    """Rotating a vector in Motive and then converting equals converting then rotating."""
    rng = np.random.default_rng(2)
    for _ in range(300):
        q_mc = random_unit_quat(rng)
        q_w = np.array(yup_to_zup_quat(*q_mc))
        assert np.linalg.norm(q_w) == pytest.approx(1.0, abs=1e-12)
        v_mc = rng.uniform(-2, 2, size=3)
        before = R_YUP_TO_ZUP @ qrotate(q_mc, v_mc)          # rotate, then convert
        after = qrotate(q_w, R_YUP_TO_ZUP @ v_mc)            # convert, then rotate
        np.testing.assert_allclose(after, before, atol=1e-12)


@pytest.mark.parametrize("theta", [0.0, 0.4, math.pi / 2, -2.0, math.pi])
def test_motive_heading_becomes_world_yaw(theta: float) -> None:
    # a rotation about Motive's up axis (+y) is a yaw about world +z by the same angle
    q_mc = q_axis_angle((0, 1, 0), theta)
    yaw = yaw_from_quat_xyzw(*yup_to_zup_quat(*q_mc))
    assert abs(wrap_to_pi(yaw - theta)) < 1e-12


# -- body <-> world -------------------------------------------------------------------------------
def test_world_body_rotation_against_matrix() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        yaw = rng.uniform(-4, 4)
        v = rng.uniform(-3, 3, size=2)
        R = rot_z(yaw)[:2, :2]
        np.testing.assert_allclose(world_to_body_xy(v[0], v[1], yaw), R.T @ v, atol=1e-12)
        np.testing.assert_allclose(body_to_world_xy(v[0], v[1], yaw), R @ v, atol=1e-12)
        np.testing.assert_allclose(body_to_world_xy(*world_to_body_xy(v[0], v[1], yaw), yaw),
                                   v, atol=1e-12)


@pytest.mark.parametrize(("yaw", "body"), [
    (0.0, (1.0, 0.0)), (math.pi / 2, (0.0, -1.0)), (math.pi, (-1.0, 0.0)),
    (-math.pi / 2, (0.0, 1.0)),
])
def test_world_x_in_body_frame(yaw: float, body: tuple[float, float]) -> None:
    np.testing.assert_allclose(world_to_body_xy(1.0, 0.0, yaw), body, atol=1e-12)
