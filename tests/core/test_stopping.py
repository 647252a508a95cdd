"""The stopping paths' shortcuts (core/stopping.py): each one may only skip work whose result it
knows. The AR.Drone's path stays inside the capsule round its drift that lets the envelope skip
it; ``path_keeps`` says clear exactly when ``path_clearance`` reaches the margin; with a floor
``path_clearance`` is exact above it and below it when the true value is."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.core.envelope import for_link
from mocapnav.core.geofence import Geofence, GeofenceParams
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.stopping import path_clearance, path_keeps
from mocapnav.core.tilt import TiltParams
from mocapnav.core.types import Estimate, LinkAction, LinkCommand, Obstacle, VelocityCommand

FENCE = Geofence(GeofenceParams())


def _state(rng: np.random.Generator) -> tuple[Estimate, LinkCommand]:
    v = rng.uniform(-2.0, 2.0, 3) * rng.uniform(0.0, 1.0) * (1.0, 1.0, 0.3)
    cmd = rng.uniform(-1.5, 1.5, 3) * rng.uniform(0.0, 1.0) * (1.0, 1.0, 0.5)
    yaw = float(rng.uniform(-3.0, 3.0))
    vb = (math.cos(yaw) * v[0] + math.sin(yaw) * v[1],
          -math.sin(yaw) * v[0] + math.cos(yaw) * v[1], v[2])
    lc = LinkCommand(LinkAction.FLY, VelocityCommand(tuple(cmd), float(rng.uniform(-1, 1))),
                     vb if rng.random() < 0.9 else None, yaw)
    est = Estimate(0.0, (0.0, 0.0, 1.0), yaw, tuple(v), float(rng.uniform(-1, 1)),
                   (1e-6,) * 3, 1e-6, (1e-4,) * 3, 1e-4, False)
    return est, lc


def _segment_m(x: float, y: float, dx: float, dy: float) -> float:
    l2 = dx * dx + dy * dy
    u = 0.0 if l2 == 0.0 else min(1.0, max(0.0, (x * dx + y * dy) / l2))
    return math.hypot(x - u * dx, y - u * dy)


@pytest.mark.parametrize("tilt", [TiltParams(), TiltParams(drag_per_s=0.0),
                                  TiltParams(drag_per_s=2.0, kv_per_s=5.0),
                                  TiltParams(tilt_max_rad=0.5)])
def test_the_ardrone_path_stays_in_the_capsule_round_its_drift(tilt: TiltParams) -> None:
    """(20000 such states over these four: the widest was 0.84 of the radius.)"""
    env = for_link("ardrone", None, tilt, VehicleParams(), 0.3, None)
    assert env is not None
    rng = np.random.default_rng(1824)
    widest = 0.0
    for _ in range(600):
        est, lc = _state(rng)
        if rng.random() < 0.7:
            lim = tilt.tilt_max_rad
            env._prev_tilt = tuple(float(t) for t in rng.uniform(-lim, lim, 2))
        horizontal_m, _, _ = env.reach_m(est, lc)
        g = env.drift_s()
        dx, dy = est.v_w_mps[0] * g, est.v_w_mps[1] * g
        radius_m = horizontal_m - math.hypot(dx, dy)
        for _, x, y, _ in env.path(est, lc):
            off = _segment_m(x, y, dx, dy)
            assert off <= radius_m + 1e-9, (est, lc)
            widest = max(widest, off / max(radius_m, 1e-9))
    assert widest > 0.4          # the capsule is not so wide that nothing tests it


def test_path_keeps_is_path_clearance_at_the_margin_and_the_floor_only_lowers() -> None:
    env = for_link("ardrone", None, TiltParams(), VehicleParams(), 0.3, FENCE)
    assert env is not None
    rng = np.random.default_rng(1825)
    walls = tuple(FENCE.p.bounds(a) for a in "xyz")
    margin, shift, cap = env.p.margin_m, env._fence_shift, env.p.margin_m + 1.0
    kept = 0
    for _ in range(800):
        est, lc = _state(rng)
        est = Estimate(0.0, (float(rng.uniform(-2.8, 2.8)), float(rng.uniform(-2.8, 2.8)), 1.0),
                       est.yaw_w_rad, est.v_w_mps, 0.0, (1e-6,) * 3, 1e-6, (1e-4,) * 3, 1e-4,
                       False)
        boxes = [Obstacle(f"b{i}", (est.p_w_m[0] + float(rng.uniform(-2, 2)),
                                    est.p_w_m[1] + float(rng.uniform(-2, 2))),
                          (float(rng.uniform(0.1, 0.6)), float(rng.uniform(0.1, 0.6))),
                          float(rng.uniform(-3, 3))) for i in range(int(rng.integers(0, 5)))]
        path = env.path(est, lc)
        exact = path_clearance(path, boxes, 0.3, cap, walls, shift)
        assert path_keeps(path, boxes, 0.3, margin, walls, shift) == (exact >= margin)
        kept += exact >= margin
        floor = float(rng.uniform(-0.5, 1.0))
        got = path_clearance(path, boxes, 0.3, cap, walls, shift, floor)
        if exact > floor:
            assert got == exact
        else:       # stopped short of the true minimum, but below the floor
            assert exact <= got <= floor
    assert 100 < kept < 700       # both answers were given
