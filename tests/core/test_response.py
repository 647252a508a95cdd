"""The vehicle's response to the command sent (core/response.py) and the heading check that
judges by it (HeadingCheck.response_problem), against the simulator's AR.Drone in closed loop:
momentum from a previous leg and the watchdog envelope's bound do not make a right body look
wrong, and a rigid body defined 90 deg off the nose is still caught."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from mocapnav.core.envelope import for_link as envelope_for
from mocapnav.core.frames import world_to_body_xy
from mocapnav.core.geofence import Geofence, GeofenceParams
from mocapnav.core.preflight import HeadingCheck, PreflightParams
from mocapnav.core.response import Response, ResponseWindow, for_link
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import TiltCommand, TiltParams, velocity_to_tilt
from mocapnav.core.types import DroneMode, Estimate, LinkAction, LinkCommand, VelocityCommand
from mocapnav.sim.model.ardrone import ArdroneVehicle

STILL = VehicleParams(hover_bias_mps=0.0, hover_noise_mps=0.0)
DT_S = 1.0 / 30.0          # the AR.Drone link's cycle


def _est(t_s: float, p: tuple[float, float], v: tuple[float, float], yaw: float) -> Estimate:
    return Estimate(t_s, (p[0], p[1], 1.0), yaw, (v[0], v[1], 0.0), 0.0, (1e-6,) * 3, 1e-6,
                    (1e-4,) * 3, 1e-4, False)


def _fly(demand_w: Callable[[tuple[float, float]], tuple[float, float]], *,
         p0: tuple[float, float] = (0.0, 0.0), v0: tuple[float, float] = (0.0, 0.0),
         offset_deg: float = 0.0, bound: bool = False, t_end_s: float = 4.0
         ) -> tuple[str | None, float, HeadingCheck, int]:
    """The simulated AR.Drone (nose along world +x) flown by the link's velocity loop toward
    ``demand_w(p)`` (world m/s), the daemon believing its yaw ``offset_deg`` off the nose (a
    rigid body defined so); with ``bound`` through the watchdog envelope in the default fence.
    (problem, when, the check, commands the envelope changed)."""
    tp = TiltParams()
    resp = for_link("ardrone", None, tp, STILL)
    assert resp is not None
    env = envelope_for("ardrone", None, tp, STILL, 0.3, Geofence(GeofenceParams()))
    assert env is not None
    drone = ArdroneVehicle(STILL, np.random.default_rng(0), (p0[0], p0[1], 1.0), 0.0)
    drone.mode = DroneMode.FLYING
    drone._cmd = TiltCommand()
    drone.vx_w_mps, drone.vy_w_mps = v0
    yaw = math.radians(offset_deg)           # what the mocap says the drone's yaw is
    check = HeadingCheck(PreflightParams())
    t = 0.0
    while t < t_end_s:
        drone.step_to(t)
        p, v = (drone.x_w_m, drone.y_w_m), (drone.vx_w_mps, drone.vy_w_mps)
        vb = world_to_body_xy(*demand_w(p), yaw)
        vb_est = world_to_body_xy(v[0], v[1], yaw)
        lc = LinkCommand(LinkAction.FLY, VelocityCommand((vb[0], vb[1], 0.0), 0.0),
                         (vb_est[0], vb_est[1], 0.0), yaw)
        if bound:
            lc = env.bound(_est(t, p, v, yaw), lc, [])
        problem = check.response_problem(t, (p[0], p[1], 1.0), (v[0], v[1], 0.0), yaw,
                                         resp.setpoint_b(lc), resp)
        if problem is not None or check.done:
            return problem, t, check, env.bounded
        if lc.action is LinkAction.FLY:
            drone.receive_pcmd(t, velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, tp))
        t += DT_S
    return None, t, check, env.bounded


def _toward(goal: tuple[float, float], speed_mps: float = 0.5
            ) -> Callable[[tuple[float, float]], tuple[float, float]]:
    """A position loop's demand: toward ``goal`` at ``speed_mps`` (slower within 0.5 m)."""
    def demand(p: tuple[float, float]) -> tuple[float, float]:
        dx, dy = goal[0] - p[0], goal[1] - p[1]
        d = math.hypot(dx, dy)
        s = min(speed_mps, d) / d if d > 1e-9 else 0.0
        return dx * s, dy * s
    return demand


def test_the_window_sides_agree_for_a_first_order_vehicle_with_momentum() -> None:
    """v' = k (u - v) integrated finely, u lagged, starting at 0.6 m/s across: both sides of
    the window (what the setpoints explain, what was seen) agree within 1 cm."""
    r = Response(0.58, 0.2)
    w = ResponseWindow(r, span_s=1.5)
    p, v = [0.0, 0.0], [0.0, 0.6]
    sent: list[tuple[float, float, float]] = []
    t, h = 0.0, 0.001
    for i in range(3000):
        t = i * h
        u = (1.5 * math.cos(2.0 * t), -0.8 + 0.3 * math.sin(5.0 * t))
        if i % 33 == 0:
            w.add(t, (p[0], p[1]), (v[0], v[1]), u)
            sent.append((t, *u))
        act = [s for s in sent if s[0] <= t - r.lag_s]
        ua = act[-1][1:] if act else (0.0, 0.0)
        for j in range(2):
            v[j] += r.k_per_s * (ua[j] - v[j]) * h
            p[j] += v[j] * h
    got = w.sides()
    assert got is not None
    (cx, cy), (ox, oy) = got
    assert math.hypot(cx, cy) > 0.5 and math.hypot(cx - ox, cy - oy) < 0.01


def test_a_hover_or_a_landing_has_no_setpoint_and_mavlink_flies_its_own() -> None:
    r = for_link("ardrone", None, TiltParams(), STILL)
    assert r is not None and r.k_per_s == TiltParams().drag_per_s
    assert math.isclose(r.lag_s, STILL.command_delay_s + STILL.tau_tilt_s)
    assert r.setpoint_b(LinkCommand(LinkAction.HOVER)) is None
    m = for_link("mavlink", "px4", TiltParams(), STILL)
    assert m is not None and m.tilt is None and math.isclose(m.k_per_s, 1.0 / 0.3)
    assert r.span_s == 0.5 and m.span_s == 2.0
    assert m.setpoint_b(LinkCommand(LinkAction.FLY, VelocityCommand((0.4, -0.2, 0.1), 0.0))
                        ) == (0.4, -0.2)
    assert for_link("replay", None, TiltParams(), STILL) is None
    assert for_link("ardrone", None, TiltParams(drag_per_s=0.0), STILL) is None


def test_a_right_body_flying_out_of_a_sideways_slide_passes() -> None:
    """Still sliding +y at 0.5 m/s from the previous leg when the command turns to +x: the
    old check had to wait the slide out; judged by the response it passes at once."""
    problem, t, check, _ = _fly(_toward((2.0, 0.0)), v0=(0.0, 0.5))
    assert check.done and problem is None and t < 1.5


@pytest.mark.parametrize("offset_deg", [90.0, -90.0])
def test_a_body_yawed_off_the_nose_is_caught_even_out_of_a_slide(offset_deg: float) -> None:
    problem, t, _, _ = _fly(_toward((2.0, 0.0)), v0=(0.0, 0.5), offset_deg=offset_deg)
    assert problem is not None and "x axis is not along the drone's nose" in problem
    assert t < 1.5
    off = float(problem.split(" deg off")[0].split()[-1])
    assert abs(abs(off) - 90.0) < 15.0 and math.copysign(1.0, off) == -math.copysign(1.0,
                                                                                    offset_deg)


def test_a_right_body_braked_by_the_envelope_at_the_fence_passes() -> None:
    """Toward the +x wall (3 m) at 0.8 m/s, asked to go on: the watchdog envelope bounds the
    command (its stop would breach the fence) and the drone brakes; judged on the command
    sent, that is what it was told: no alarm over the 4 s (the braking stretch explains too
    little to be judged, then the drone holds short of the wall)."""
    problem, t, _, bounded = _fly(_toward((4.0, 0.0), 0.8), p0=(1.2, 0.0), v0=(0.8, 0.0),
                                  bound=True)
    assert bounded > 20 and problem is None and t >= 4.0


@pytest.mark.parametrize("offset_deg", [90.0, -90.0])
def test_a_yawed_body_bounded_by_the_envelope_is_still_caught(offset_deg: float) -> None:
    """The case the two rejected fixes lost: the envelope bounds the yawed drone's command
    as its wrong-way speed builds (judging that bounded velocity, it looked like what the
    drone did: the old check on this sent command judges nothing in 4 s). Its tilt is what
    the drone got, and the drone went 90 deg off it."""
    problem, t, _, bounded = _fly(_toward((4.0, 0.0), 0.8), p0=(1.2, 0.0),
                                  offset_deg=offset_deg, bound=True)
    assert problem is not None and "x axis is not along the drone's nose" in problem
    assert t < 2.0 and bounded > 0
