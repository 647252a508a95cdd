"""ENU <-> NED and FLU <-> FRD conversions of vectors, yaw, quaternions and Euler angles.

The frame conventions are spelled out in :mod:`mocapnav.codecs.mavlink`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from mocapnav.codecs.mavlink.constants import Quat, Vec3
from mocapnav.core.frames import wrap_to_pi

# --- ENU <-> NED ------------------------------------------------------------------------------


def enu_to_ned(p: Sequence[float]) -> Vec3:
    """World ENU vector (position m or velocity m/s) -> MAVLink local NED, same unit."""
    return (float(p[1]), float(p[0]), -float(p[2]))


def ned_to_enu(p: Sequence[float]) -> Vec3:
    """MAVLink local NED vector -> world ENU, same unit (the swap is its own inverse)."""
    return (float(p[1]), float(p[0]), -float(p[2]))


def flu_to_frd(v: Sequence[float]) -> Vec3:
    """Body FLU vector -> body FRD, same unit (also FRD -> FLU: the map is an involution)."""
    return (float(v[0]), -float(v[1]), -float(v[2]))


frd_to_flu = flu_to_frd


def yaw_enu_to_ned(yaw_w_rad: float) -> float:
    """ENU yaw (0 = facing east, CCW positive) -> NED yaw (0 = north, CW positive), rad."""
    return wrap_to_pi(math.pi / 2.0 - yaw_w_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """NED yaw -> ENU yaw, rad, wrapped to (-pi, pi]."""
    return wrap_to_pi(math.pi / 2.0 - yaw_ned_rad)


def _swap_frames_wxyz(w: float, x: float, y: float, z: float) -> Quat:
    # q_T (x) q (x) q_B with q_T = (0, s, s, 0), q_B = (0, 1, 0, 0), s = 1/sqrt(2), sign flipped
    # so identity maps to a positive-w quaternion; the map is an involution.
    s = math.sqrt(0.5)
    return (s * (w + z), s * (x + y), s * (x - y), s * (w - z))


def quat_enu_to_ned(q_wb_xyzw: Sequence[float]) -> Quat:
    """Attitude world-ENU/body-FLU (Hamilton, xyzw) -> NED/FRD as MAVLink's [w, x, y, z]."""
    x, y, z, w = (float(c) for c in q_wb_xyzw)
    return _swap_frames_wxyz(w, x, y, z)


def quat_ned_to_enu(q_ned_wxyz: Sequence[float]) -> Quat:
    """Attitude NED/FRD as MAVLink's [w, x, y, z] -> world-ENU/body-FLU, Hamilton xyzw."""
    w, x, y, z = _swap_frames_wxyz(*(float(c) for c in q_ned_wxyz))
    return (x, y, z, w)


def euler_from_quat_wxyz(q_wxyz: Sequence[float]) -> Vec3:
    """ZYX Euler (roll, pitch, yaw) in rad of a Hamilton quaternion [w, x, y, z]."""
    w, x, y, z = (float(c) for c in q_wxyz)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - z * x)
    pitch = math.asin(min(1.0, max(-1.0, sin_pitch))) if math.isfinite(sin_pitch) else math.nan
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def quat_wxyz_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """Hamilton quaternion [w, x, y, z] of ZYX Euler angles (rad); NaN if any is not finite."""
    if not all(math.isfinite(a) for a in (roll_rad, pitch_rad, yaw_rad)):
        return (math.nan, math.nan, math.nan, math.nan)
    cr, sr = math.cos(roll_rad / 2.0), math.sin(roll_rad / 2.0)
    cp, sp = math.cos(pitch_rad / 2.0), math.sin(pitch_rad / 2.0)
    cy, sy = math.cos(yaw_rad / 2.0), math.sin(yaw_rad / 2.0)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def euler_enu_to_ned(roll_rad: float, pitch_rad: float, yaw_w_rad: float) -> Vec3:
    """ZYX Euler ENU/FLU -> NED/FRD (roll, pitch, yaw) in rad."""
    return (roll_rad, -pitch_rad, yaw_enu_to_ned(yaw_w_rad))


def euler_ned_to_enu(roll_rad: float, pitch_rad: float, yaw_ned_rad: float) -> Vec3:
    """ZYX Euler NED/FRD -> ENU/FLU (roll, pitch, yaw) in rad."""
    return (roll_rad, -pitch_rad, yaw_ned_to_enu(yaw_ned_rad))

