"""core/stopping.py's arithmetic made cheaper without changing any output, pinned by a digest:
seeded AR.Drone paths (with and without the commands in flight and the air, the hover, no
drag), their reach, clearances with and without a floor, ``path_keeps``, ``nearest_box`` and
``capsule_keeps`` against seeded boxes (still and moving, overlapping to far) and walls, and
the watchdog envelope's bound (the observer on) over a seeded stream of estimates. Every
float goes into the digest by its bits (``float.hex``). ``DIGEST`` is what 4e3ff28 gives:
``python -c "import sys; sys.path.insert(0, 'tests/core'); import test_stopping_same as t;
print(t.digest())"`` run in that tree. A deliberate change to what the paths are changes it:
say so in the commit and take the new digest."""

from __future__ import annotations

import hashlib
import math

import numpy as np

from helpers import bits
from mocapnav.core.envelope import EnvelopeParams, WatchdogEnvelope
from mocapnav.core.geofence import Geofence, GeofenceParams
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.stopping import (
    PathStart,
    TiltHold,
    capsule_keeps,
    nearest_box,
    path_clearance,
    path_keeps,
    path_reach,
    tilt_path,
)
from mocapnav.core.tilt import TiltParams
from mocapnav.core.types import Estimate, LinkAction, LinkCommand, Obstacle, VelocityCommand

DIGEST = "5323b9b9cf9b7afbd67759eca20c6d2988054b0ece4459751aa06639b2da38d9"


def _h(x: object) -> str:
    """Floats by their bits, everything else by repr (helpers.bits); an obstacle by its fields."""
    return bits(x, lambda v: (v.name, v.c_w_m, v.size_m, v.yaw_w_rad, v.v_w_mps)
                if isinstance(v, Obstacle) else None)


def _est(rng: np.random.Generator, t: float) -> Estimate:
    p = rng.uniform(-2.5, 2.5, 2)
    v = rng.normal(0.0, 0.6, 3)
    return Estimate(t, (float(p[0]), float(p[1]), float(rng.uniform(0.3, 2.3))),
                    float(rng.uniform(-math.pi, math.pi)), (float(v[0]), float(v[1]),
                                                            float(0.3 * v[2])),
                    float(rng.normal(0.0, 0.5)), (1e-6,) * 3, 1e-6, (1e-4,) * 3, 1e-4, False)


def _boxes(rng: np.random.Generator) -> list[Obstacle]:
    out = []
    for i in range(int(rng.integers(0, 6))):
        c = rng.uniform(-3.0, 3.0, 2)
        v = (0.0, 0.0) if rng.uniform() < 0.6 else tuple(float(x) for x in rng.normal(0, 0.4, 2))
        out.append(Obstacle(f"b{i}", (float(c[0]), float(c[1])),
                            tuple(float(x) for x in rng.uniform(0.1, 0.8, 3)),
                            float(rng.uniform(-math.pi, math.pi)), v))
    return out


def digest() -> str:
    rng = np.random.default_rng(20261224)
    out = hashlib.sha256()
    holds = [TiltHold.of(TiltParams(), VehicleParams()),
             TiltHold.of(TiltParams(drag_per_s=0.0), VehicleParams()),
             TiltHold(TiltParams(), watchdog_s=0.5, command_delay_s=0.03, hover_brake_s=0.2)]
    walls = Geofence(GeofenceParams()).p
    wall_b = tuple(walls.bounds(a) for a in "xyz")
    for i in range(1500):
        m = holds[i % len(holds)]
        e = _est(rng, 0.0)
        prev = tuple(float(x) for x in rng.uniform(-0.2, 0.2, 2))
        held = (None if rng.uniform() < 0.15 else
                tuple(float(x) for x in (*rng.uniform(-0.21, 0.21, 2), rng.normal(0, 0.3),
                                         rng.normal(0, 0.5))))
        start = None
        if rng.uniform() < 0.6:
            n = int(rng.integers(0, 4))
            ts = sorted(float(x) for x in rng.uniform(0.0, 0.12, n))
            flight = [(0.0, *prev)] + [(t, *(float(x) for x in rng.uniform(-0.2, 0.2, 2)))
                                       for t in ts]
            start = PathStart(tuple(float(x) for x in rng.uniform(-0.2, 0.2, 2)), flight,
                              0.12, tuple(float(x) for x in rng.normal(0, 0.5, 2)),
                              tuple(float(x) for x in rng.normal(0, 0.2, 2)))
        path = tilt_path(m, 0.2, e, prev, held, {}, start)
        boxes = _boxes(rng)
        res = (0.02, 0.02) if i % 2 else (0.0, 0.0)
        w = wall_b if i % 3 else None
        floor = float(rng.uniform(-0.2, 0.3))
        vals = [path, path_reach(path),
                path_clearance(path, boxes, 0.3, 1.05, w, 0.05, -math.inf, res),
                path_clearance(path, boxes, 0.3, 1.05, w, 0.05, floor, res),
                path_keeps(path, boxes, 0.3, 0.05, w, 0.05, res),
                nearest_box(path, boxes, 0.3, 0.05, res),
                capsule_keeps(e.p_w_m, tuple(float(x) for x in rng.normal(0, 0.5, 2)),
                              float(rng.uniform(0.0, 2.0)), 0.5, 3.0, boxes, 0.3, 0.05, w,
                              0.05)]
        out.update(_h(vals).encode())
    # the envelope end to end, the observer on, over a stream (its state carried)
    env = WatchdogEnvelope(holds[0], EnvelopeParams(), Geofence(GeofenceParams()))
    p, v = np.array([0.0, 0.0]), np.array([0.0, 0.0])
    boxes = [Obstacle("a", (1.2, 0.3), (0.4, 0.4, 1.0), 0.3),
             Obstacle("b", (-1.0, 1.5), (0.6, 0.3, 1.0), -0.8),
             Obstacle("w", (0.0, -1.5), (0.4, 0.4, 1.8), 0.0, (0.3, 0.1))]
    for k in range(3000):
        t = k / 120.0
        v = 0.98 * v + rng.normal(0.0, 0.05, 2)
        p = np.clip(p + v / 120.0, -2.7, 2.7)
        e = Estimate(t, (float(p[0]), float(p[1]), 1.0), 0.2 * math.sin(t),
                     (float(v[0]), float(v[1]), 0.0), 0.0, (1e-6,) * 3, 1e-6, (1e-4,) * 3,
                     1e-4, False)
        if k % 400 == 399:
            lc = LinkCommand(LinkAction.HOVER)
        else:
            c = rng.normal(0.0, 0.5, 2)
            lc = LinkCommand(LinkAction.FLY, VelocityCommand((float(c[0]), float(c[1]), 0.0),
                                                             0.0),
                             (float(v[0]), float(v[1]), 0.0), e.yaw_w_rad)
        got = env.bound(e, lc, boxes)
        out.update(_h((got.action.value, got.twist_b.v_b_mps, got.twist_b.yaw_rate_radps,
                       got is lc, env.bounded)).encode())
    return out.hexdigest()


def test_the_paths_and_the_bounds_are_4e3ff28s_to_the_bit() -> None:
    assert digest() == DIGEST


def test_nearest_first_is_the_same_where_it_counts() -> None:
    """``path_clearance(..., nearest_first=True)`` (the envelope's candidates) gives the same
    bits as the boxes in their order whenever that is at or above the floor less
    ``SKIP_SLACK_M`` (where the search is exact); below it both are below the floor; given
    the path's extent and the boxes' start clearances it is the same again."""
    from mocapnav.core.avoidance import clearance_m
    from mocapnav.core.stopping import SKIP_SLACK_M, path_extent

    rng = np.random.default_rng(1524)
    m = TiltHold.of(TiltParams(), VehicleParams())
    wall_b = tuple(Geofence(GeofenceParams()).p.bounds(a) for a in "xyz")
    below = exact = 0
    for i in range(1500):
        e = _est(rng, 0.0)
        held = tuple(float(x) for x in (*rng.uniform(-0.21, 0.21, 2), 0.0, 0.0))
        path = tilt_path(m, 0.2, e, (0.0, 0.0), held, {})
        boxes = _boxes(rng) + _boxes(rng)
        floor = float(rng.uniform(-0.2, 0.3))
        w = wall_b if i % 2 else None
        ordered = path_clearance(path, boxes, 0.3, 1.05, w, 0.05, floor, (0.02, 0.02))
        starts = [clearance_m(e.p_w_m[0], e.p_w_m[1], ob, 0.3) for ob in boxes]
        for kw in ({}, {"extent": path_extent(path), "starts": starts}):
            got = path_clearance(path, boxes, 0.3, 1.05, w, 0.05, floor, (0.02, 0.02),
                                 nearest_first=True, **kw)
            if ordered >= floor - SKIP_SLACK_M:
                assert got.hex() == ordered.hex()
                exact += 1
            else:
                assert got < floor
                below += 1
    assert exact > 500 and below > 500, (exact, below)


def test_start_clearances_are_clearance_m_to_the_bit() -> None:
    from mocapnav.core.avoidance import clearance_m
    from mocapnav.core.stopping import start_clearances

    rng = np.random.default_rng(77)
    n = 0
    for _ in range(400):
        boxes = _boxes(rng) + _boxes(rng)
        x, y = (float(v) for v in rng.uniform(-3.0, 3.0, 2))
        got = start_clearances(x, y, boxes, 0.3)
        assert [c.hex() for c in got] == [clearance_m(x, y, ob, 0.3).hex() for ob in boxes]
        n += sum(c < -0.3 for c in got)     # inside a box too
    assert n > 10


def test_the_arc_skips_no_point_that_counts() -> None:
    """``_box_nearest`` given the path's arc (``path_arc``: the points that cannot
    come below ``best`` passed over) answers as it does looking at every point: the same
    clearance bits and index, for still and moving boxes, with and without the residual, an
    ``enough`` or not, ``best`` from below every clearance to above all of them; and it does
    pass points over."""
    from mocapnav.core.stopping import _box_nearest, box_geometry, path_arc

    rng = np.random.default_rng(2412)
    holds = [TiltHold.of(TiltParams(), VehicleParams()),
             TiltHold(TiltParams(), watchdog_s=0.5, command_delay_s=0.03, hover_brake_s=0.2)]
    found = 0
    for i in range(1500):
        e = _est(rng, 0.0)
        held = (None if rng.uniform() < 0.15 else
                tuple(float(x) for x in (*rng.uniform(-0.21, 0.21, 2), rng.normal(0, 0.3),
                                         rng.normal(0, 0.5))))
        path = tilt_path(holds[i % 2], 0.2, e, (0.0, 0.0), held, {})
        arc = path_arc(path)
        assert arc is not None and len(arc) == len(path)
        res = ((0.02, 0.02), (0.0, 0.0), (0.05, 0.1))[i % 3]
        for g in box_geometry(_boxes(rng)):
            for best in (-0.5, 0.05, 0.3, 1.05, 3.0):
                enough = -math.inf if i % 2 else best - float(rng.uniform(0.0, 0.3))
                want = _box_nearest(path, g, 0.3, best, enough, res)
                got = _box_nearest(path, g, 0.3, best, enough, res, arc)
                assert (got[0].hex(), got[1]) == (want[0].hex(), want[1])
                found += want[1] >= 0
    assert found > 1000
