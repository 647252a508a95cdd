"""The latency compensator (core/latency.py): its prediction against the simulator's own
AR.Drone model driven by the same commands, and where it must leave the estimate alone."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mocapnav.core.latency import LatencyCompensator, LatencyParams
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import TiltParams, ardrone_inputs
from mocapnav.core.types import Estimate, LinkAction, LinkCommand, VelocityCommand
from mocapnav.sim.model.ardrone import ArdroneVehicle

PERIOD_S = 1.0 / 30.0
TILT = TiltParams()


def _estimate(v: ArdroneVehicle, coasting: bool = False) -> Estimate:
    """The true state as an estimate (a perfect filter)."""
    return Estimate(v.t_s, (v.x_w_m, v.y_w_m, v.z_w_m), v.yaw_w_rad,
                    (v.vx_w_mps, v.vy_w_mps, v.vz_w_mps), v.yaw_rate_radps,
                    (1e-6,) * 3, 1e-6, (1e-4,) * 3, 1e-4, coasting)


def _flying(yaw: float = 0.4) -> ArdroneVehicle:
    params = VehicleParams(hover_noise_mps=0.0, hover_bias_mps=0.0)
    v = ArdroneVehicle(params, np.random.default_rng(0), (0.0, 0.0, 1.0), yaw)
    v.receive_ref(0.0, fly=True, emergency=False)
    v.step_to(5.0)                                   # taken off, hovering
    return v


def _fly(t: float, k: int) -> LinkCommand:
    """A demand that changes every cycle (a weave), with the body velocity fed back as zero."""
    twist = VelocityCommand((0.4 * math.sin(1.3 * t + k), 0.3 * math.cos(2.1 * t), 0.2), 0.0)
    return LinkCommand(LinkAction.FLY, twist, (0.0, 0.0, 0.0), 0.0)


def test_the_prediction_is_where_the_simulated_drone_is_when_it_obeys() -> None:
    """Commands leave every 1/30 s and act 0.1 s later in the simulator; the prediction from
    the true state at a send instant to the next command's effect matches the simulator's
    state there within a millimetre, where the unpredicted estimate is centimetres off."""
    v = _flying()
    comp = LatencyCompensator(LatencyParams(enabled=True), TILT)
    t = v.t_s
    errors, naive = [], []
    for k in range(90):
        t += PERIOD_S
        v.step_to(t)
        if k > 10:      # the history covers the delay
            est = _estimate(v)
            act = comp.act_time_s(t)
            pred = comp.predict(est, act)
            assert pred is not est
            future = _future(v, act)
            errors.append(np.subtract(pred.p_w_m, future))
            naive.append(np.subtract(est.p_w_m, future))
        cmd = _fly(t, k)
        comp.sent(cmd, t)
        v.receive_pcmd(t, ardrone_inputs(cmd, TILT).tilt)
    worst = float(np.max(np.linalg.norm(errors, axis=1)))
    worst_naive = float(np.max(np.linalg.norm(naive, axis=1)))
    assert worst < 1e-3
    assert worst_naive > 0.01
    assert comp.predictions == len(errors)


def _future(v: ArdroneVehicle, t_s: float) -> tuple[float, float, float]:
    """Where ``v`` is at ``t_s`` with the commands it already has (a copy flies on)."""
    import copy

    w = copy.deepcopy(v)
    w.step_to(t_s)
    return (w.x_w_m, w.y_w_m, w.z_w_m)


def test_a_newer_command_for_the_same_cycle_replaces_the_older() -> None:
    comp = LatencyCompensator(LatencyParams(enabled=True), TILT)
    hover = LinkCommand(LinkAction.FLY, VelocityCommand((0.0, 0.0, 0.0), 0.0))
    comp.sent(LinkCommand(LinkAction.HOVER), 1.0)
    comp.sent(hover, 1.0)                            # the cycle carries this one
    est = replace(_estimate(_flying()), t_s=1.2)
    assert comp.predict(est, comp.act_time_s(1.05)) is not est


@pytest.mark.parametrize("case", ["disabled", "coasting", "hover pending", "hover in effect",
                                  "no history"])
def test_the_estimate_is_left_alone_where_the_model_does_not_reach(case: str) -> None:
    params = LatencyParams(enabled=case != "disabled")
    comp = LatencyCompensator(params, TILT)
    fly = LinkCommand(LinkAction.FLY, VelocityCommand((0.3, 0.0, 0.0), 0.0))
    if case != "no history":
        comp.sent(fly, 0.0)
        comp.sent(LinkCommand(LinkAction.HOVER) if case == "hover in effect" else fly, 0.5)
        if case == "hover pending":
            comp.sent(LinkCommand(LinkAction.HOVER), 1.0)
    est = replace(_estimate(_flying()), t_s=1.0, coasting=case == "coasting")
    assert comp.predict(est, comp.act_time_s(1.02)) is est
    assert comp.predict(None, 1.0) is None


def test_a_steady_demand_predicts_the_drag_balanced_motion() -> None:
    """At the drag-balancing tilt for 0.5 m/s forward, held long, the prediction moves the
    drone 0.5 m/s times the horizon along its heading and keeps the speed."""
    comp = LatencyCompensator(LatencyParams(enabled=True), TILT)
    yaw = 0.7
    cmd = LinkCommand(LinkAction.FLY, VelocityCommand((0.5, 0.0, 0.0), 0.0), (0.5, 0.0, 0.0))
    for k in range(100):
        comp.sent(cmd, k * PERIOD_S)
    t0 = 3.0
    v_w = (0.5 * math.cos(yaw), 0.5 * math.sin(yaw), 0.0)
    est = Estimate(t0, (1.0, 2.0, 1.0), yaw, v_w, 0.0, (0.0,) * 3, 0.0, (0.0,) * 3, 0.0, False)
    horizon = 0.15
    pred = comp.predict(est, t0 + horizon)
    assert pred is not None
    assert pred.p_w_m == pytest.approx((1.0 + v_w[0] * horizon, 2.0 + v_w[1] * horizon, 1.0),
                                       abs=1e-4)
    assert pred.v_w_mps == pytest.approx(v_w, abs=1e-4)
    assert pred.t_s == t0 and pred.yaw_w_rad == yaw
