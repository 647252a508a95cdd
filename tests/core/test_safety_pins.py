"""One test per safety mechanism that a one-line change could switch off unnoticed: the outlier
gate's yaw-flip refusal, the room's height bounds, the preflight's at-rest check, the heading
check's two sides, and the geofence under manual flight. Each fails with its mechanism removed."""

from __future__ import annotations

import math

import pytest

from mocapnav.core.estimator import CoastingEstimator, EstimatorParams, Gate
from mocapnav.core.geofence import Geofence, GeofenceParams
from mocapnav.core.pilot import OperatorRequest
from mocapnav.core.plausibility import PlausibilityParams, pose_problem
from mocapnav.core.preflight import HeadingCheck, Preflight, PreflightParams
from mocapnav.core.types import BodyPose, DroneMode, LinkAction, VelocityCommand
from test_supervisor import airborne, est, make

LEVEL = (0.0, 0.0, 0.0, 1.0)


# -- the outlier gate: a flipped rigid body ---------------------------------------------------
def test_the_gate_refuses_a_yaw_flip_with_the_position_unchanged() -> None:
    gate = Gate(chi2=25.0, min_m=0.2, flip_max_rad=0.8)
    assert gate.refuses(0.0, 0.0, math.pi)            # same place, turned half round
    assert gate.refuses(0.0, 0.0, -0.81)
    assert not gate.refuses(0.0, 0.0, 0.79)


def test_a_flipped_pose_does_not_reach_the_estimate() -> None:
    ce = CoastingEstimator(EstimatorParams())
    for i in range(20):
        assert ce.measurement(0.01 * i, (0.0, 0.0, 1.0, 0.0)) is not None
    assert ce.measurement(0.20, (0.0, 0.0, 1.0, math.pi)) is None     # flipped: refused
    after = ce.measurement(0.21, (0.0, 0.0, 1.0, 0.0))
    assert after is not None and abs(after.yaw_w_rad) < 0.05


# -- the room's height bounds -----------------------------------------------------------------
@pytest.mark.parametrize("z", [25.0, -7.0])
def test_a_pose_above_the_ceiling_or_below_the_floor_is_outside_the_room(z: float) -> None:
    p = PlausibilityParams()        # z in [-5, 20] m
    assert pose_problem(BodyPose("drone", (0.0, 0.0, z), LEVEL, 0.0), p) == "outside_room"
    assert pose_problem(BodyPose("drone", (0.0, 0.0, 1.0), LEVEL, 0.0), p) is None


# -- the preflight's at-rest check ------------------------------------------------------------
def test_the_preflight_refuses_a_drone_that_is_moving() -> None:
    pre = Preflight(PreflightParams())
    for i in range(101):                              # 100 Hz, sliding 0.2 m/s on the floor
        t = 0.01 * i
        pre.add(t, (0.2 * t, 0.0, 0.0))
    ready, problems = pre.verdict(1.0, True, None, None)
    assert not ready and any("not at rest" in p for p in problems)
    still = Preflight(PreflightParams())
    for i in range(101):
        still.add(0.01 * i, (0.0, 0.0, 0.0))
    assert still.verdict(1.0, True, None, None) == (True, [])


# -- the heading check, on both sides ---------------------------------------------------------
@pytest.mark.parametrize("side", [+1.0, -1.0])
def test_the_heading_check_catches_an_offset_either_way(side: float) -> None:
    """Commanded +x; the mocap sees the drone go 60 deg to the left, or to the right."""
    hc = HeadingCheck(PreflightParams())
    off = side * math.radians(60.0)
    problem = None
    for i in range(40):
        d = 0.01 * i
        problem = hc.problem((d * math.cos(off), d * math.sin(off), 1.0), 0.0, (0.5, 0.0, 0.0))
        if hc.done:
            break
    assert hc.done and problem is not None and "60 deg off the commanded direction" in problem


def test_the_heading_check_passes_a_small_offset_either_way() -> None:
    for side in (+1.0, -1.0):
        hc = HeadingCheck(PreflightParams())
        off = side * math.radians(10.0)
        for i in range(40):
            d = 0.01 * i
            assert hc.problem((d * math.cos(off), d * math.sin(off), 1.0), 0.0,
                              (0.5, 0.0, 0.0)) is None
        assert hc.done


def test_the_heading_check_waits_out_motion_across_the_command() -> None:
    """Commanded +y while the drone still slides -x from the previous leg at 0.5 m/s, decaying:
    no window opens until the slide is under half of heading_min_mps; from there the drone
    goes +y and passes. The same slide judged from the first command reads +42 deg off."""
    hc, p, t = HeadingCheck(PreflightParams()), [0.0, 0.0], 0.0
    vx = -0.5
    while not hc.done and t < 5.0:
        vy = min(0.5, 0.5 * t)
        p = [p[0] + vx * 0.02, p[1] + vy * 0.02]
        assert hc.problem((p[0], p[1], 1.0), 0.0, (0.0, 0.5, 0.0), (vx, vy, 0.0)) is None
        vx *= 0.96
        t += 0.02
    assert hc.done and p[1] > 0.3


def test_the_heading_check_restarts_when_the_command_turns() -> None:
    """A command that swings from +x to +y before 0.3 m is no steady demand: the window that
    opened on +x closes unjudged, and the drone that then flies +y passes."""
    hc = HeadingCheck(PreflightParams())
    for i in range(20):                          # 0.19 m along +x, commanded +x
        assert hc.problem((0.01 * i, 0.0, 1.0), 0.0, (0.5, 0.0, 0.0)) is None
    for i in range(1, 40):                       # then +y, commanded +y
        assert hc.problem((0.19, 0.01 * i, 1.0), 0.0, (0.0, 0.5, 0.0)) is None
    assert hc.done


def test_the_heading_check_judges_again_after_a_mode_change() -> None:
    """Passed once; re-armed (a hand-back), the next move 90 deg off is caught; coasting
    re-arms it too."""
    hc = HeadingCheck(PreflightParams())
    for i in range(40):
        hc.problem((0.01 * i, 0.0, 1.0), 0.0, (0.5, 0.0, 0.0))
    assert hc.done
    assert hc.problem((0.4, 0.0, 1.0), 0.0, (0.5, 0.0, 0.0), rearm=True) is None
    assert not hc.done
    problem = None
    for i in range(40):
        problem = hc.problem((0.4, 0.01 * i, 1.0), 0.0, (0.5, 0.0, 0.0), (0.0, 0.0, 0.0))
        if hc.done:
            break
    assert problem is not None and "+90 deg off" in problem
    hc.rearm()
    assert not hc.done


# -- the geofence under manual flight ---------------------------------------------------------
def test_the_pilots_stick_cannot_push_through_a_wall() -> None:
    """Manual flight, 0.15 m inside the y = 1 m wall, the stick full toward it: the command
    that goes out has no outward part."""
    sup = make()
    sup.geofence = Geofence(GeofenceParams(y_max_m=1.0))
    t0 = airborne(sup)
    sup.operator(t0, OperatorRequest.MANUAL)
    sup.manual_twist_b = VelocityCommand((0.0, 0.5, 0.0), 0.0)    # body +y = world +y (yaw 0)
    out = sup.step(t0 + 0.1, est(t0 + 0.1, (0.0, 0.85, 1.0)), DroneMode.FLYING, [])
    assert sup.manual and out.command.action is LinkAction.FLY
    assert out.command.twist_b.v_b_mps[1] <= 0.0
