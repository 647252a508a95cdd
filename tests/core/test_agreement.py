"""The mocap's motion against the vehicle's own velocity (issue 16 item 3): a real flight with
a real optical flow's bias, scale error and noise agrees; a forged stream moving the body (or
holding it still while the real drone moves) does not, and while the two part the position is
dead-reckoned from the last trusted fix."""

from __future__ import annotations

import math
import random

import pytest

from mocapnav.core.agreement import MotionAgreement

DT_MOCAP_S, DT_NAV_S = 1 / 120, 1 / 15     # Motive's frames, the AR.Drone's demo navdata


def _fly(a: MotionAgreement, path, t1_s: float, rng: random.Random, *, bias_mps: float = 0.05,
         scale: float = 1.0, noise_mps: float = 0.03, forged=None, flip_y: bool = False):
    """Feed ``a`` a flight: ``path(t) -> (x, y, yaw, vx_w, vy_w)`` is the real drone; the
    mocap sees it moved by ``forged(t) -> (dx, dy)``; the vehicle reports its velocity in its
    body frame (FLU) with a constant bias, a scale error and noise. Returns the conflicts as
    (t, sentence)."""
    found, t, next_nav = [], 0.0, 0.0
    bx, by = rng.uniform(-bias_mps, bias_mps), rng.uniform(-bias_mps, bias_mps)
    while t < t1_s:
        x, y, yaw, vx, vy = path(t)
        dx, dy = forged(t) if forged else (0.0, 0.0)
        a.fix(t, (x + dx, y + dy, 1.0), yaw)
        if t >= next_nav:
            c, s = math.cos(yaw), math.sin(yaw)
            fwd, left = c * vx + s * vy, -s * vx + c * vy     # world ENU -> body FLU
            a.vehicle(t, (scale * fwd + bx + rng.gauss(0, noise_mps),
                          (-1 if flip_y else 1) * (scale * left + by + rng.gauss(0, noise_mps)),
                          0.0))
            next_nav += DT_NAV_S
        if (p := a.judge(t)) is not None:
            found.append((t, p))
        t += DT_MOCAP_S
    return found


def _square(t: float):
    """A 1.5 m square at 0.5 m/s with 1 s holds, the yaw turning at 0.3 rad/s throughout."""
    legs = [(1.5, 0.0), (0.0, 1.5), (-1.5, 0.0), (0.0, -1.5)]
    period = 3.0 + 1.0
    k, u = int(t // period) % 4, t % period
    x = y = 0.0
    for dx, dy in legs[:k]:
        x, y = x + dx, y + dy
    dx, dy = legs[k]
    f = min(u / 3.0, 1.0)
    moving = u < 3.0
    return (x + f * dx, y + f * dy, 0.3 * t, dx / 3.0 if moving else 0.0,
            dy / 3.0 if moving else 0.0)


@pytest.mark.parametrize("seed", range(30))
def test_a_real_flight_with_a_real_optical_flow_agrees(seed: int) -> None:
    rng = random.Random(seed)
    a = MotionAgreement()
    found = _fly(a, _square, 60.0, rng, bias_mps=0.05, scale=rng.uniform(0.85, 1.15),
                 noise_mps=rng.uniform(0.0, 0.08))
    assert found == [] and not a.in_doubt
    assert a.worst_m < 0.0


def test_the_mocap_moving_a_body_the_vehicle_says_is_still_is_a_conflict() -> None:
    """Hovering at (0, 2); from t = 5 s the mocap drifts the body toward -y at 0.25 m/s."""
    a = MotionAgreement()
    found = _fly(a, lambda t: (0.0, 2.0, 0.0, 0.0, 0.0), 20.0, random.Random(1),
                 forged=lambda t: (0.0, -0.25 * max(0.0, t - 5.0)))
    assert len(found) == 1
    t, problem = found[0]
    assert 6.0 < t < 10.0 and "its own velocity says" in problem


def test_the_real_drone_moving_while_the_mocap_holds_it_still_is_a_conflict() -> None:
    """The controller chasing a forged pose: the real drone moves +y at 0.25 m/s, the mocap
    (forged to cancel it) shows it still."""
    a = MotionAgreement()

    def path(t: float):
        return (0.0, 2.0 + 0.25 * max(0.0, t - 5.0), 0.0, 0.0, 0.25 if t > 5.0 else 0.0)
    found = _fly(a, path, 20.0, random.Random(2),
                 forged=lambda t: (0.0, -0.25 * max(0.0, t - 5.0)))
    assert found and 6.0 < found[0][0] < 10.0


def test_the_vehicle_frame_matters_a_wrong_sign_of_y_is_a_conflict() -> None:
    """The velocity is turned from the body frame by the yaw: flying +y world at yaw 90 deg
    is body-forward and agrees; the same report with its y axis flipped (NED's y right read
    as FLU's y left, unconverted) does not, on a sideways leg."""
    def sideways(t: float):      # yaw 90 deg, flying along -x world = body +y (left)
        return (-0.3 * t, 0.0, math.pi / 2, -0.3, 0.0)
    assert _fly(MotionAgreement(), sideways, 15.0, random.Random(3)) == []
    assert _fly(MotionAgreement(), sideways, 15.0, random.Random(3), flip_y=True) != []


def test_without_vehicle_velocity_nothing_is_judged() -> None:
    a = MotionAgreement()
    for k in range(2000):                       # the mocap moves, the vehicle never reports
        a.fix(k / 120.0, (k / 240.0, 0.0, 1.0), 0.0)
        assert a.judge(k / 120.0) is None
    assert not a.in_doubt and a.dead_reckoned(20.0) is None


def test_while_in_doubt_the_position_is_dead_reckoned_from_the_last_trusted_fix() -> None:
    """The real drone flies +y at 0.25 m/s from t = 5 s while the mocap holds it at y = 2:
    in doubt, the dead-reckoned position follows the vehicle's own track."""
    a = MotionAgreement()

    def path(t: float):
        return (0.0, 2.0 + 0.25 * max(0.0, t - 5.0), 0.0, 0.0, 0.25 if t > 5.0 else 0.0)

    def forged(t: float):
        return (0.0, -0.25 * max(0.0, t - 5.0))
    assert a.dead_reckoned(0.0) is None
    assert _fly(a, path, 7.2, random.Random(4), bias_mps=0.0, noise_mps=0.0,
                forged=forged) == []                      # parting, not yet a conflict
    assert a.in_doubt
    dr = a.dead_reckoned(7.2)
    assert dr is not None and dr[0] == pytest.approx(0.0, abs=0.02)
    assert dr[1] == pytest.approx(2.0 + 0.25 * 2.2, abs=0.05)   # where the real drone is
    a.reset()                                    # no conflict had fired: trusted again
    assert a.dead_reckoned(7.2) is None
    b = MotionAgreement()                        # after a conflict the doubt stays
    assert _fly(b, path, 10.0, random.Random(4), bias_mps=0.0, noise_mps=0.0, forged=forged)
    b.reset()
    assert b.in_doubt and b.dead_reckoned(10.0) is not None


def _fly_mavlink(a: MotionAgreement, t1_s: float, *, forged=None,
                 frame_offset=(0.0, 0.0), circle: bool = True):
    """A MAVLink vehicle: it reports its own local position (its EKF's, in its local frame,
    here ``frame_offset`` from the mocap's world) and velocity at 30 Hz, 40 ms after the mocap
    frame of the same instant. Returns the conflicts as (t, sentence)."""
    found, t, next_nav = [], 0.0, 0.0

    def path(t: float):
        if not circle:
            return 0.0, 0.0, 0.0, 0.0
        w = 0.5
        return (math.cos(w * t), math.sin(w * t), -w * math.sin(w * t), w * math.cos(w * t))

    while t < t1_s:
        x, y, _, _ = path(t)
        dx, dy = forged(t) if forged else (0.0, 0.0)
        a.fix(t, (x + dx, y + dy, 1.0), 0.0)
        if t >= next_nav:
            px, py, vx, vy = path(t - 0.04)
            a.vehicle(t, (vx, vy, 0.0), (px + frame_offset[0], py + frame_offset[1], 1.0))
            next_nav += 1 / 30
        if (p := a.judge(t)) is not None:
            found.append((t, p))
        t += DT_MOCAP_S
    return found


def test_a_mavlink_vehicles_own_position_agrees_in_any_constant_frame_offset() -> None:
    a = MotionAgreement()
    assert _fly_mavlink(a, 30.0, frame_offset=(1.5, -0.7)) == []
    assert a.worst_m < -0.3


def test_a_teleport_its_ekf_refused_is_a_conflict_by_its_own_position_before_a_horizon() -> None:
    """The mocap jumps 2 m at 1 s; the vehicle's EKF refused it (its position and velocity
    stay): the position check fires after its 1 s hold, before the displacement check has a
    whole 3 s horizon."""
    a = MotionAgreement()
    found = _fly_mavlink(a, 6.0, forged=lambda t: (2.0, 0.0) if t > 1.0 else (0.0, 0.0),
                         circle=False)
    assert found and 1.9 < found[0][0] < 2.2, found
    assert "own position estimate" in found[0][1]
