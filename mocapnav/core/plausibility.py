"""Plausibility gates at the boundary into the core: what the adapters decoded is checked against
physics before the estimator or the supervisor sees it.

A codec accepts whatever its protocol can carry; a tracked pose 2 000 km away, a quaternion of
norm 0, a navdata velocity of 300 m/s or a battery at 140 % are well-formed bytes and nonsense.
Each gate returns the reason it refused a value (None: accepted); the flight counts refusals per
reason and drops the value (a pose) or the field (a velocity, a battery reading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mocapnav.core.checked import LENGTH_MAX_M, SPEED_MAX_MPS, Checked, num
from mocapnav.core.types import BodyPose

QUAT_NORM_TOLERANCE = 0.01   # a unit quaternion's norm, after the codec normalised it
_isfinite = math.isfinite
_sqrt = math.sqrt


@dataclass(frozen=True, slots=True)
class PlausibilityParams(Checked):
    """The room a tracked pose may be in (world frame, metres), the fastest the vehicle may
    report moving (m/s) and the battery range (percent)."""

    room_xy_m: float = num(50.0, gt=0, le=LENGTH_MAX_M)
    room_z_min_m: float = num(-5.0, ge=-LENGTH_MAX_M, le=0)
    room_z_max_m: float = num(20.0, gt=0, le=LENGTH_MAX_M)
    speed_max_mps: float = num(10.0, gt=0, le=SPEED_MAX_MPS)
    battery_min_pct: float = num(0.0, ge=0, le=100)
    battery_max_pct: float = num(100.0, ge=0, le=100)


def pose_problem(body: BodyPose, p: PlausibilityParams) -> str | None:
    """Why ``body`` cannot be a real pose ("non_finite", "outside_room", "bad_attitude"), or
    None when it can."""
    x, y, z = body.p_w_m
    q0, q1, q2, q3 = body.q_wb_xyzw
    yaw = body.yaw_w_rad
    total = x + y + z + yaw + q0 + q1 + q2 + q3
    # a finite sum (total - total == 0) has only finite terms: each one is tested only when
    # it is not (an infinite or NaN term, or finite ones whose sum overflowed)
    if total - total != 0.0:
        fin = _isfinite
        if not (fin(x) and fin(y) and fin(z) and fin(yaw) and fin(q0) and fin(q1) and fin(q2)
                and fin(q3)):
            return "non_finite"
    room = p.room_xy_m
    if abs(x) > room or abs(y) > room or not p.room_z_min_m <= z <= p.room_z_max_m:
        return "outside_room"
    norm = _sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    if abs(norm - 1.0) > QUAT_NORM_TOLERANCE:
        return "bad_attitude"
    return None


def velocity_problem(v_mps: tuple[float, float, float], p: PlausibilityParams) -> str | None:
    """Why a vehicle-reported velocity cannot be real ("non_finite", "too_fast"), or None."""
    if not all(math.isfinite(c) for c in v_mps):
        return "non_finite"
    if math.sqrt(v_mps[0] ** 2 + v_mps[1] ** 2 + v_mps[2] ** 2) > p.speed_max_mps:
        return "too_fast"
    return None


def battery_problem(pct: float, p: PlausibilityParams) -> str | None:
    """Why a battery reading cannot be real ("non_finite", "battery_range"), or None."""
    if not math.isfinite(pct):
        return "non_finite"
    if not p.battery_min_pct <= pct <= p.battery_max_pct:
        return "battery_range"
    return None
