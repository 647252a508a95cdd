"""The simulated PX4's sideways drift on a climb with zero horizontal velocity setpoints
(sim/model/px4.py ClimbDrift): as a real PX4, 0.3-0.5 m on the way to 1 m, seeded."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.sim.model.px4 import CLIMB_DRIFT_PER_M, ClimbDrift, Px4State, Px4Vehicle


def _climb(drift: ClimbDrift | None, position_target: bool = False) -> tuple[float, float]:
    """Arm in OFFBOARD, climb at 0.5 m/s to 1 m, then hold zero velocity 2 s: the sideways
    offset at 1 m and at the end (m)."""
    v = Px4Vehicle()
    v.commander.climb_drift = drift
    t = 0.0

    def step(vz: float) -> None:
        nonlocal t
        t += 0.05
        v.receive_mocap(t)
        if position_target:
            v.receive_position(t, (0.0, 0.0, v.z_w_m + vz * 0.5))
        else:
            v.receive_velocity(t, v_w_mps=(0.0, 0.0, vz))
        v.step_to(t)

    for _ in range(30):
        step(0.0)
    assert v.request_offboard(t).verdict.value == "accepted" and v.arm(t).verdict.value == \
        "accepted" and v.state is Px4State.OFFBOARD
    while v.z_w_m < 1.0 and t < 20.0:
        step(0.5)
    at_1m = math.hypot(v.x_w_m, v.y_w_m)
    for _ in range(40):
        step(0.0)
    return at_1m, math.hypot(v.x_w_m, v.y_w_m)


def test_velocity_only_climb_drifts_as_much_as_the_real_px4() -> None:
    at_1m, end = _climb(ClimbDrift(0.4, 0.7))
    assert 0.25 < at_1m < 0.4 and end == pytest.approx(0.4, abs=0.03)


def test_no_drift_without_the_model_or_with_a_position_target() -> None:
    assert _climb(None) == (0.0, 0.0)
    _, end = _climb(ClimbDrift(0.4, 0.7), position_target=True)
    assert end < 0.01


def test_the_drift_is_seeded_and_in_range() -> None:
    draws = [ClimbDrift.seeded(np.random.default_rng(s)) for s in range(50)]
    lo, hi = CLIMB_DRIFT_PER_M
    assert all(lo <= d.per_m <= hi and -math.pi <= d.heading_rad <= math.pi for d in draws)
    again = ClimbDrift.seeded(np.random.default_rng(7))
    assert (again.per_m, again.heading_rad) == (draws[7].per_m, draws[7].heading_rad)
    assert ClimbDrift(0.4, 0.0).velocity(1.2, 0.5) == (0.0, 0.0)      # above the first metre
    assert ClimbDrift(0.4, 0.0).velocity(0.5, -0.3) == (0.0, 0.0)     # descending
