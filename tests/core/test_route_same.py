"""core/route.py made cheaper without changing any route, pinned by a digest: seeded maps of 0
to 60 boxes (still and walking, small to large, some overlapping the start or the goal), in a
room or not, at both clearances, through ``planning_boxes``, ``plan`` (every corner of every
route by its bits, None where there is none) and ``_free`` (random segments, with and
without the shrink at their ends); and a ``RouteFollower`` re-planning over a seeded walk
past a crowd. ``DIGEST`` is what 6ebb373 gives: ``python -c "import sys;
sys.path.insert(0, 'tests/core'); import test_route_same as t; print(t.digest())"`` run in
that tree. A deliberate change to the routes changes it: say so in the commit and take the
new digest."""

from __future__ import annotations

import hashlib
import math

import numpy as np

from helpers import bits
from mocapnav.core.route import RouteFollower, RouteParams, _free, plan, planning_boxes
from mocapnav.core.types import Obstacle

DIGEST = "55e2abc21956b843402f4190d8c0d770968f6e3d45a33986b2baec166e694c4b"


_h = bits   # floats by their bits, everything else by repr (helpers.bits)


def _boxes(rng: np.random.Generator, n: int) -> list[Obstacle]:
    out = []
    for i in range(n):
        c = (float(rng.uniform(-3.0, 3.0)), float(rng.uniform(-3.0, 3.0)))
        size = (float(rng.uniform(0.05, 1.0)), float(rng.uniform(0.05, 1.0)))
        v = ((0.0, 0.0) if rng.uniform() < 0.7
             else (float(rng.normal(0.0, 0.4)), float(rng.normal(0.0, 0.4))))
        out.append(Obstacle(f"b{i}", c, size, float(rng.uniform(-math.pi, math.pi)), v))
    return out


def digest() -> str:
    rng = np.random.default_rng(20261224)
    out = hashlib.sha256()
    p = RouteParams()
    rooms = (None, (-2.5, 2.5, -2.5, 2.5), (-3.5, 3.5, -1.0, 1.0))
    for i in range(240):
        n = (0, 1, 2, 5, 10, 20, 35, 60)[i % 8]
        obs = _boxes(rng, n)
        start = (float(rng.uniform(-3.0, 3.0)), float(rng.uniform(-3.0, 3.0)))
        goal = (float(rng.uniform(-3.0, 3.0)), float(rng.uniform(-3.0, 3.0)))
        if n and i % 5 == 0:       # the start inside or near a box: the shrink
            start = (obs[0].c_w_m[0] + float(rng.normal(0.0, 0.2)),
                     obs[0].c_w_m[1] + float(rng.normal(0.0, 0.2)))
        clearance = p.clearance_m if i % 2 else p.clearance_min_m
        boxes = planning_boxes(obs, p, clearance)
        out.update(_h([(b.cx, b.cy, b.c, b.s, b.hx, b.hy, b.r) for b in boxes]).encode())
        out.update(_h(plan(start, goal, boxes, rooms[i % 3])).encode())
        for _ in range(20):
            a = (float(rng.uniform(-3.5, 3.5)), float(rng.uniform(-3.5, 3.5)))
            e = (float(rng.uniform(-3.5, 3.5)), float(rng.uniform(-3.5, 3.5)))
            shrink = ((a,), (e,), (a, e), ())[int(rng.integers(0, 4))]
            out.update(_h(_free(boxes, a, e, shrink)).encode())
    # the follower over a walk past a crowd (two walking), re-planned every 0.25 s
    for seed in range(6):
        rng = np.random.default_rng([20261224, seed])
        obs = _boxes(rng, (5, 12, 30)[seed % 3])
        f = RouteFollower(p, (-3.5, 3.5, -3.5, 3.5))
        x, y = -3.2, -3.2
        goal = (3.2, 3.2)
        for k in range(400):
            t = k / 30.0
            moved = [Obstacle(o.name, (o.c_w_m[0] + o.v_w_mps[0] * t,
                                       o.c_w_m[1] + o.v_w_mps[1] * t), o.size_m, o.yaw_w_rad,
                              o.v_w_mps) for o in obs]
            carrot = f.update(t, (x, y), goal, moved)
            tx, ty = carrot if carrot is not None else goal
            d = math.hypot(tx - x, ty - y)
            if d > 0.0:
                x += 0.02 * (tx - x) / d
                y += 0.02 * (ty - y) / d
            out.update(_h((carrot, f.route, f.clear, f.waiting, f.plans)).encode())
    return out.hexdigest()


def test_the_routes_are_6ebb373s_to_the_bit() -> None:
    assert digest() == DIGEST
