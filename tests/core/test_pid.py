"""PID axes and the position controller (thesis, "Position controller", without its defects)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mocapnav.core.pid import Pid, PidGains, PositionController
from mocapnav.core.types import Estimate, Setpoint


def est(t: float, p=(0.0, 0.0, 1.0), yaw: float = 0.0, v=(0.0, 0.0, 0.0),
        yaw_rate: float = 0.0) -> Estimate:
    return Estimate(t, tuple(p), yaw, tuple(v), yaw_rate, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0,
                    False)


def p_only(kp: float = 1.0, out_max: float = 10.0) -> PidGains:
    return PidGains(kp=kp, ki=0.0, kd=0.0, i_max=0.0, out_max=out_max)


def controller(x: PidGains, y: PidGains | None = None, z: PidGains | None = None,
               yaw: PidGains | None = None) -> PositionController:
    return PositionController(x, y or x, z or x, yaw or x)


# -- one axis ------------------------------------------------------------------------------------
finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
updates = st.lists(st.tuples(finite, finite, st.floats(min_value=0.0, max_value=10.0)),
                   min_size=1, max_size=80)


@given(updates, st.floats(min_value=0.0, max_value=5.0), st.floats(min_value=0.0, max_value=10.0),
       st.floats(min_value=0.01, max_value=5.0))
@settings(max_examples=500, deadline=None)
def test_integral_and_output_never_exceed_their_limits(seq, ki, i_max, out_max) -> None:
    pid = Pid(PidGains(kp=1.3, ki=ki, kd=0.4, i_max=i_max, out_max=out_max))
    for error, rate, dt in seq:
        u = pid.update(error, rate, dt)
        assert abs(pid.integral) <= i_max
        assert abs(u) <= out_max


def test_integral_saturates_at_exactly_its_limit_both_ways() -> None:
    pid = Pid(PidGains(kp=0.0, ki=1.0, kd=0.0, i_max=0.1, out_max=1.0))
    for _ in range(100):
        pid.update(5.0, 0.0, 0.1)
    assert pid.integral == 0.1
    for _ in range(100):
        u = pid.update(-5.0, 0.0, 0.1)
    assert pid.integral == -0.1
    assert u == -0.1          # not -out_max: the thesis's y clamp defect


def test_trapezoid_integral_of_a_ramp_is_exact() -> None:
    """e(t) = a t integrated by the trapezoid rule is exact for any step sizes: ki a T^2 / 2.
    (A rectangle rule would be off by ki a sum(dt^2) / 2, ~2e-3 here.)"""
    rng = np.random.default_rng(4)
    ki, a = 0.7, 0.3
    pid = Pid(PidGains(kp=0.0, ki=ki, kd=0.0, i_max=1e9, out_max=1e9))
    t = 0.0
    pid.update(a * t, 0.0, 0.0)
    while t < 2.0:
        dt = float(rng.uniform(0.002, 0.02))
        t += dt
        u = pid.update(a * t, 0.0, dt)
    assert pid.integral == pytest.approx(ki * a * t * t / 2.0, rel=1e-12)
    assert u == pytest.approx(ki * a * t * t / 2.0, rel=1e-12)


def test_first_update_and_zero_dt_do_not_integrate() -> None:
    pid = Pid(PidGains(kp=0.0, ki=1.0, kd=0.0, i_max=10.0, out_max=10.0))
    pid.update(1.0, 0.0, 0.5)                 # no previous error yet
    assert pid.integral == 0.0
    pid.update(1.0, 0.0, 0.0)
    assert pid.integral == 0.0
    pid.update(1.0, 0.0, 0.5)
    assert pid.integral == pytest.approx(0.5)
    pid.reset()
    assert pid.integral == 0.0
    pid.update(3.0, 0.0, 0.5)
    assert pid.integral == 0.0


def test_integral_is_not_reset_by_a_zero_error() -> None:
    # the original reset the integral only when an error was exactly zero
    pid = Pid(PidGains(kp=0.0, ki=1.0, kd=0.0, i_max=10.0, out_max=10.0))
    pid.update(1.0, 0.0, 0.0)
    pid.update(1.0, 0.0, 1.0)
    pid.update(0.0, 0.0, 1.0)
    assert pid.integral == pytest.approx(1.0 + 0.5)


@pytest.mark.parametrize("ki", [0.0, 0.8])
def test_setpoint_step_has_no_derivative_kick(ki: float) -> None:
    """The output jump on a setpoint step is kp*step plus the integral's increment over that
    step; the derivative contributes nothing (the rate is unchanged)."""
    kp, kd, dt, step = 1.2, 0.9, 0.01, 0.7
    g = PidGains(kp=kp, ki=ki, kd=kd, i_max=100.0, out_max=100.0)
    ctl = controller(g)
    v = (0.3, -0.2, 0.1)
    e = est(0.0, (0.0, 0.0, 1.0), 0.0, v)
    sp = Setpoint((0.1, 0.0, 1.0), 0.0)
    ctl.update(sp, e)
    before = ctl.update(sp, est(dt, (0.0, 0.0, 1.0), 0.0, v))
    after = ctl.update(Setpoint((0.1 + step, 0.0, 1.0), 0.0),
                       est(2 * dt, (0.0, 0.0, 1.0), 0.0, v))
    expected_jump = kp * step + ki * 0.5 * (0.1 + (0.1 + step)) * dt   # trapezoid increment
    assert after.v_b_mps[0] - before.v_b_mps[0] == pytest.approx(expected_jump, abs=1e-12)
    assert after.v_b_mps[1] == pytest.approx(before.v_b_mps[1], abs=1e-12)


def test_derivative_acts_on_the_measured_rate_only() -> None:
    kd = 0.9
    pid = Pid(PidGains(kp=2.0, ki=0.0, kd=kd, i_max=0.0, out_max=100.0))
    u1 = pid.update(0.5, 0.0, 0.01)
    u2 = pid.update(0.5, 0.4, 0.01)
    assert u2 - u1 == pytest.approx(-kd * 0.4, abs=1e-12)
    u3 = pid.update(0.9, 0.4, 0.01)         # error changes, rate does not: no D contribution
    assert u3 - u2 == pytest.approx(2.0 * 0.4, abs=1e-12)


def test_output_saturates_per_axis() -> None:
    ctl = PositionController(p_only(1.0, 0.5), p_only(1.0, 0.3), p_only(1.0, 0.2),
                             p_only(1.0, 0.7))
    cmd = ctl.update(Setpoint((10.0, -10.0, 11.0), 3.0), est(0.0))
    assert cmd.v_b_mps == pytest.approx((0.5, -0.3, 0.2), abs=1e-12)
    assert cmd.yaw_rate_radps == pytest.approx(0.7)
    cmd = ctl.update(Setpoint((0.1, 0.05, 1.1), 0.1), est(0.1))      # inside the limits
    assert cmd.v_b_mps == pytest.approx((0.1, 0.05, 0.1), abs=1e-12)
    assert cmd.yaw_rate_radps == pytest.approx(0.1)


def test_body_frame_saturation_after_rotation() -> None:
    # yaw pi/2: a large world +x error becomes body -y; it is clamped by the y limit
    ctl = PositionController(p_only(1.0, 0.5), p_only(1.0, 0.3), p_only(), p_only())
    cmd = ctl.update(Setpoint((10.0, 0.0, 1.0), math.pi / 2), est(0.0, yaw=math.pi / 2))
    assert cmd.v_b_mps[0] == pytest.approx(0.0, abs=1e-12)
    assert cmd.v_b_mps[1] == pytest.approx(-0.3, abs=1e-12)


@pytest.mark.parametrize(("yaw", "err_w", "body"), [
    (0.0, (0.2, 0.0), (0.2, 0.0)),
    (math.pi / 2, (0.2, 0.0), (0.0, -0.2)),      # world +x is on the drone's right
    (math.pi, (0.2, 0.0), (-0.2, 0.0)),
    (math.pi / 2, (0.0, 0.2), (0.2, 0.0)),       # world +y is ahead
    (-math.pi / 2, (0.2, 0.0), (0.0, 0.2)),
    (math.pi / 4, (0.1, 0.1), (0.1 * math.sqrt(2), 0.0)),
])
def test_world_error_rotated_into_the_body_frame(yaw, err_w, body) -> None:
    ctl = controller(p_only())
    cmd = ctl.update(Setpoint((1.0 + err_w[0], 2.0 + err_w[1], 1.0), yaw),
                     est(0.0, (1.0, 2.0, 1.0), yaw))
    assert cmd.v_b_mps[0] == pytest.approx(body[0], abs=1e-12)
    assert cmd.v_b_mps[1] == pytest.approx(body[1], abs=1e-12)
    assert cmd.yaw_rate_radps == pytest.approx(0.0, abs=1e-12)


def test_rotation_against_rotation_matrix() -> None:
    rng = np.random.default_rng(6)
    ctl = controller(p_only())
    for k in range(200):
        yaw = float(rng.uniform(-math.pi, math.pi))
        e = rng.uniform(-0.4, 0.4, size=2)
        cmd = ctl.update(Setpoint((e[0], e[1], 1.0), yaw), est(float(k), (0.0, 0.0, 1.0), yaw))
        c, s = math.cos(yaw), math.sin(yaw)
        R_wb = np.array([[c, -s], [s, c]])
        np.testing.assert_allclose(cmd.v_b_mps[:2], R_wb.T @ e, atol=1e-12)


def test_yaw_error_wraps_the_short_way() -> None:
    # setpoint 179 deg, estimate -179 deg: the short way is -2 deg (clockwise)
    kp = 1.5
    ctl = controller(p_only(), yaw=p_only(kp, 10.0))
    cmd = ctl.update(Setpoint((0.0, 0.0, 1.0), math.radians(179)),
                     est(0.0, yaw=math.radians(-179)))
    assert cmd.yaw_rate_radps == pytest.approx(kp * math.radians(-2.0), abs=1e-12)
    cmd = ctl.update(Setpoint((0.0, 0.0, 1.0), math.radians(-179)),
                     est(0.1, yaw=math.radians(179)))
    assert cmd.yaw_rate_radps == pytest.approx(kp * math.radians(2.0), abs=1e-12)


def test_y_integral_negative_clamp_uses_i_max() -> None:
    """The thesis's y axis clamped its negative integral to the velocity limit."""
    g = PidGains(kp=0.0, ki=1.0, kd=0.0, i_max=0.1, out_max=0.5)
    ctl = controller(g)
    for k in range(200):
        cmd = ctl.update(Setpoint((3.0, -3.0, 1.0), 0.0), est(0.05 * k))
    assert ctl.y.integral == -0.1
    assert ctl.x.integral == 0.1
    assert cmd.v_b_mps[:2] == pytest.approx((0.1, -0.1), abs=1e-12)


def test_dt_comes_from_estimate_timestamps() -> None:
    g = PidGains(kp=0.0, ki=1.0, kd=0.0, i_max=100.0, out_max=100.0)
    ctl = controller(g)
    sp = Setpoint((1.0, 0.0, 1.0), 0.0)           # x error 1 m throughout
    ctl.update(sp, est(10.0))
    ctl.update(sp, est(10.25))
    assert ctl.x.integral == pytest.approx(0.25)
    ctl.update(sp, est(10.1))                      # an older estimate: dt clamps at 0
    assert ctl.x.integral == pytest.approx(0.25)
    ctl.reset()
    ctl.update(sp, est(50.0))                      # after reset: no dt from the old time
    assert ctl.x.integral == 0.0


def test_integral_holds_while_output_saturates_toward_the_error() -> None:
    """Conditional integration: a long leg (saturated output) must not wind the integral up."""
    from mocapnav.core.pid import Pid, PidGains

    pid = Pid(PidGains(kp=1.0, ki=1.0, kd=0.0, i_max=0.3, out_max=0.5))
    for _ in range(100):
        assert pid.update(2.0, 0.0, 0.01) == 0.5       # 2 m short: saturated
    assert pid.integral == 0.0
    for _ in range(100):
        pid.update(0.1, 0.0, 0.01)                     # in the linear range: it integrates
    # trapezoid: the first step averages with the previous (saturated) error of 2 m
    assert pid.integral == pytest.approx(0.5 * (2.0 + 0.1) * 0.01 + 99 * 0.1 * 0.01, rel=1e-9)
    held = pid.integral
    pid.update(0.1, 0.0, 0.01, integrate=False)
    assert pid.integral == held
