"""Frames, angles and the one place where mocap Y-up becomes world Z-up.

Frames (house style): ``w`` world, ENU-like REP 103 (x forward/east, y left/north, z up);
``mc`` mocap native (Motive streams Y-up by default); ``b`` body (x forward, y left, z up).
Angles are radians; yaw is the rotation about world +z, counter-clockwise seen from above.
Quaternions are ordered ``xyzw``.
"""

from __future__ import annotations

import math

TWO_PI = 2.0 * math.pi
_PI = math.pi
_NAN = math.nan
_fmod = math.fmod


def wrap_to_pi(angle_rad: float) -> float:
    """Wrap an angle to (-pi, pi] radians: the one wrap every module uses.

    ``+pi`` and ``-pi`` both become ``+pi``. The result differs from the input by whole turns
    and is idempotent (wrapping a wrapped angle returns it bit for bit). A non-finite angle
    (NaN or +-inf) becomes NaN: it propagates as arithmetic does, for the plausibility checks
    to catch, instead of raising inside a control loop. The fmod form (not ``math.remainder``)
    is kept on purpose: committed flight logs replay bit for bit through it.

    Called several times a mocap frame, so no test of every angle: an infinite one is told
    by fmod's own ValueError, a NaN (which goes through fmod) by ``a != a``, on the one
    branch it can take; either gives ``math.nan`` itself.
    """
    try:
        a = _fmod(angle_rad + _PI, TWO_PI)
    except ValueError:   # +-inf
        return _NAN
    if a <= 0.0:
        a += TWO_PI
    elif a != a:         # NaN
        return _NAN
    return a - _PI


def yaw_from_quat_xyzw(qx: float, qy: float, qz: float, qw: float) -> float:
    """Yaw (rotation about +z) of a Z-up attitude quaternion, radians in (-pi, pi]."""
    return wrap_to_pi(math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz)))


def yup_to_zup_position(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Motive Y-up position to Z-up world: a +90 deg rotation about x, p_w = (x, -z, y)."""
    return (x, -z, y)


def yup_to_zup_quat(
    qx: float, qy: float, qz: float, qw: float
) -> tuple[float, float, float, float]:
    """Motive Y-up attitude to Z-up world, same rotation as the position: (qx, -qz, qy, qw)."""
    return (qx, -qz, qy, qw)


def zup_to_yup_position(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Z-up world back to Motive Y-up (the simulator's endpoints): the inverse rotation,
    p_mc = (x, z, -y)."""
    return (x, z, -y)


def zup_to_yup_quat(
    qx: float, qy: float, qz: float, qw: float
) -> tuple[float, float, float, float]:
    """Inverse of :func:`yup_to_zup_quat`: (qx, qz, -qy, qw)."""
    return (qx, qz, -qy, qw)


UP_AXES = ("y", "z")
"""The mocap's vertical axis: "y" (Motive's default, Y-up) or "z" (already the Z-up world)."""

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def check_up_axis(up_axis: str) -> str:
    """``up_axis`` if it is one of :data:`UP_AXES`, else ValueError."""
    if up_axis not in UP_AXES:
        raise ValueError(f"up_axis must be one of {UP_AXES}, got {up_axis!r}")
    return up_axis


def mocap_to_world(p_mc_m: Vec3, q_mc_xyzw: Quat, up_axis: str) -> tuple[Vec3, Quat]:
    """A pose in the mocap's native frame as world (Z-up) position and attitude."""
    if up_axis == "y":
        return yup_to_zup_position(*p_mc_m), yup_to_zup_quat(*q_mc_xyzw)
    return p_mc_m, q_mc_xyzw


def world_to_mocap(p_w_m: Vec3, q_wb_xyzw: Quat, up_axis: str) -> tuple[Vec3, Quat]:
    """Inverse of :func:`mocap_to_world` (the simulator's mocap endpoints)."""
    if up_axis == "y":
        return zup_to_yup_position(*p_w_m), zup_to_yup_quat(*q_wb_xyzw)
    return p_w_m, q_wb_xyzw


def world_to_body_xy(vx_w: float, vy_w: float, yaw_rad: float) -> tuple[float, float]:
    """Rotate a horizontal world vector into the body frame: [x_b, y_b] = R(-yaw) [x_w, y_w]."""
    c = math.cos(yaw_rad)
    s = math.sin(yaw_rad)
    return (c * vx_w + s * vy_w, -s * vx_w + c * vy_w)


def body_to_world_xy(vx_b: float, vy_b: float, yaw_rad: float) -> tuple[float, float]:
    """Rotate a horizontal body vector into the world frame: [x_w, y_w] = R(yaw) [x_b, y_b]."""
    c = math.cos(yaw_rad)
    s = math.sin(yaw_rad)
    return (c * vx_b - s * vy_b, s * vx_b + c * vy_b)
