"""core/avoidance.py made cheaper without changing any output, pinned by a digest: seeded
boxes (still and walking, overlapping to far, some with the drone inside) against seeded
points through ``surface_offset``, ``clearance_m``, ``repulsion_w``, ``_repulsion`` (with the
still and the yield shifts), ``closest_approach`` and ``_free_room``; and seeded flights
through ``PotentialField.update``: a drone that follows the field's command (its body-frame
velocity turned to the world, integrated at 30 Hz) toward waypoints past still boxes and
walkers, with routes and the yield (the defaults), routes only, and neither (the escape),
every output field of every step. Every float goes into the digest by its bits
(``float.hex``). ``DIGEST`` is what cb57819 gives: ``python -c "import sys;
sys.path.insert(0, 'tests/core'); import test_avoidance_same as t; print(t.digest())"`` run
in that tree. A deliberate change to what the field does changes it: say so in the commit
and take the new digest. Taken again for issue 18's fifth round (branch h-crowds: routes
0.25 m clear, ``core.route.shortcut``, ``YieldOutput.clear``); with those three undone
(``route_clearance_m=0.35``, ``shortcut`` False, ``clear`` empty) the field gives cb57819's
``bdc3b127...`` still. Taken again for the side of a dodge kept when the walker is too near
to cross its path (``avoidance._too_near_to_cross``); with it always False the field gives
the digest before it, ``ff0f7840...``, still."""

from __future__ import annotations

import dataclasses
import hashlib
import math

import numpy as np

from helpers import bits
from mocapnav.core.avoidance import (
    AvoidanceParams,
    PotentialField,
    _free_room,
    _repulsion,
    clearance_m,
    closest_approach,
    repulsion_w,
    surface_offset,
)
from mocapnav.core.types import Obstacle, VelocityCommand

DIGEST = "d78cde5473c3c538e99b1fcac988dcd5ab11fe3510f32e8d05f021ae3fb0ba83"


def _h(x: object) -> str:
    """Floats by their bits, everything else by repr (helpers.bits); an obstacle by its fields."""
    return bits(x, lambda v: (v.name, v.c_w_m, v.size_m, v.yaw_w_rad, v.v_w_mps, v.turns_w_m,
                              v.v_spread_mps) if isinstance(v, Obstacle) else None, records=True)


def _boxes(rng: np.random.Generator, n: int, walkers: int) -> list[Obstacle]:
    out = []
    for i in range(n):
        c = (float(rng.uniform(-2.0, 2.0)), float(rng.uniform(-1.5, 1.5)))
        size = (float(rng.uniform(0.0, 0.8)), float(rng.uniform(0.05, 0.8)))
        yaw = float(rng.choice([0.0, -0.0, float(rng.uniform(-math.pi, math.pi))]))
        v = (0.0, 0.0)
        if i < walkers:
            a = float(rng.uniform(-math.pi, math.pi))
            sp = float(rng.choice([0.04, 0.2, 0.4, 0.05]))
            v = (sp * math.cos(a), sp * math.sin(a))
        out.append(Obstacle(f"b{i}", c, size, yaw, v))
    return out


def _points(rng: np.random.Generator, boxes: list[Obstacle], k: int
            ) -> list[tuple[float, float]]:
    """Points near, on and inside the boxes, and far."""
    pts = [(float(x), float(y)) for x, y in rng.uniform(-3.0, 3.0, (k, 2))]
    for b in boxes:
        pts.append(b.c_w_m)
        pts.append((b.c_w_m[0] + 0.5 * b.size_m[0], b.c_w_m[1]))
        pts.append((b.c_w_m[0] + float(rng.normal(0.0, 0.3)),
                    b.c_w_m[1] + float(rng.normal(0.0, 0.3))))
    return pts


def _pure(out: hashlib._Hash) -> None:
    p = AvoidanceParams()
    rng = np.random.default_rng(20261224)
    for case in range(60):
        boxes = _boxes(rng, int(rng.integers(0, 9)), int(rng.integers(0, 3)))
        for px, py in _points(rng, boxes, 25):
            for ob in boxes:
                out.update(_h((surface_offset(px, py, ob), clearance_m(px, py, ob, 0.3),
                               closest_approach(px, py, ob, p))).encode())
            out.update(_h(repulsion_w(px, py, boxes, p)).encode())
            for shift, yielded, safe in ((0.35, frozenset(), 0.1),
                                         (0.0, frozenset({"b0", "b1"}), 0.1),
                                         (-0.2, frozenset({"b0"}), -math.inf)):
                out.update(_h(_repulsion(px, py, boxes, p, shift, yielded, safe)).encode())
            out.update(_h((_free_room(px, py, boxes, p), _free_room(px, py, boxes, p, "b0")))
                       .encode())


def _flight(out: hashlib._Hash, p: AvoidanceParams, seed: int) -> None:
    rng = np.random.default_rng([seed, 7])
    boxes = _boxes(rng, int(rng.integers(1, 7)), int(rng.integers(0, 3)))
    room = (-3.0, 3.0, -2.5, 2.5) if seed % 2 else None
    field = PotentialField(p, room)
    x, y, yaw = -2.6, float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-math.pi, math.pi))
    goals = [(2.6, float(rng.uniform(-0.6, 0.6)), 1.0), (-2.6, 0.0, 1.0)]
    t, dt, leg = 0.0, 1.0 / 30.0, 0
    for k in range(900):
        goal = goals[leg]
        if math.hypot(goal[0] - x, goal[1] - y) < 0.15:
            leg = (leg + 1) % len(goals)
            goal = goals[leg]
        # a P controller's body command toward the goal, saturated per axis
        ex, ey = goal[0] - x, goal[1] - y
        c, s = math.cos(yaw), math.sin(yaw)
        bx, by = c * ex + s * ey, -s * ex + c * ey
        cmd = VelocityCommand((max(-0.5, min(0.5, 1.2 * bx)), max(-0.5, min(0.5, 1.2 * by)),
                               0.0), 0.1)
        obs = [dataclasses.replace(b, c_w_m=(b.c_w_m[0] + b.v_w_mps[0] * t,
                                             b.c_w_m[1] + b.v_w_mps[1] * t)) for b in boxes]
        manual = k % 300 > 270
        av = field.update(t, (x, y, 1.0), yaw, goal, cmd, obs, route=not manual)
        out.update(_h((av, field.escape_side, field.escape_from, field.stalls,
                       field.escape_flips, field.yield_gave_up)).encode())
        if k == 450:
            field.reset()
        vx, vy = av.command.v_b_mps[0], av.command.v_b_mps[1]
        x += (c * vx - s * vy) * dt
        y += (s * vx + c * vy) * dt
        yaw = math.remainder(yaw + 0.1 * dt, 2.0 * math.pi)
        t += dt


def digest() -> str:
    out = hashlib.sha256()
    _pure(out)
    base = AvoidanceParams()
    for seed in range(12):
        _flight(out, base, seed)
        _flight(out, dataclasses.replace(base, yield_walkers=False), seed)
        _flight(out, dataclasses.replace(base, plan_routes=False, yield_walkers=False), seed)
    return out.hexdigest()


def test_the_field_is_cb57819s_to_the_bit() -> None:
    assert digest() == DIGEST


# -- the far-box pre-test against cb57819's repulsion, kept verbatim as the oracle ------------

def _old_surface_offset(px: float, py: float, ob: Obstacle) -> tuple[float, float, float]:
    """cb57819's surface_offset, verbatim but for the name."""
    c = math.cos(ob.yaw_w_rad)
    s = math.sin(ob.yaw_w_rad)
    dx = px - ob.c_w_m[0]
    dy = py - ob.c_w_m[1]
    lx = c * dx + s * dy
    ly = -s * dx + c * dy
    hx = 0.5 * ob.size_m[0]
    hy = 0.5 * ob.size_m[1]
    ox = lx - (hx if lx > hx else (max(lx, -hx)))
    oy = ly - (hy if ly > hy else (max(ly, -hy)))
    if ox == 0.0 and oy == 0.0:
        px_in, py_in = hx - abs(lx), hy - abs(ly)
        if px_in < py_in:
            ox, oy, dist = math.copysign(1.0, lx), 0.0, -px_in
        else:
            ox, oy, dist = 0.0, math.copysign(1.0, ly), -py_in
        return (c * ox - s * oy, s * ox + c * oy, dist)
    dist = math.hypot(ox, oy)
    return (c * ox - s * oy, s * ox + c * oy, dist)


def _old_repulsion(px, py, obstacles, p, still_shift_m=0.0, yielded=frozenset(), safe_m=0.1):
    """cb57819's _repulsion, verbatim but for the names (no pre-test: every box measured)."""
    from mocapnav.core.avoidance import _aside

    rx = ry = 0.0
    s_max = 0.0
    min_clear = math.inf
    strongest = None
    slope, centre, infl, hull = p.slope_per_m, p.centre_m, p.influence_m, p.hull_radius_m
    slow = p.moving_min_mps * p.moving_min_mps
    for ob in obstacles:
        ux, uy, dist = _old_surface_offset(px, py, ob)
        d = dist - hull
        min_clear = min(min_clear, d)
        vx, vy = ob.v_w_mps
        moving = vx * vx + vy * vy >= slow
        if not moving:
            d += still_shift_m
        elif ob.name in yielded and d >= safe_m:
            d += p.influence_m - p.yield_clearance_m
        if d >= infl:
            continue
        norm = math.hypot(ux, uy)
        if norm == 0.0:
            continue
        e = -slope * (d - centre)
        f = 1.0 - 1.0 / (1.0 + math.exp(e)) if e < 700.0 else 1.0
        ux, uy = ux / norm, uy / norm
        if moving:
            ux, uy = _aside(ux, uy, vx, vy, px - ob.c_w_m[0], py - ob.c_w_m[1])
        rx += f * ux
        ry += f * uy
        if f > s_max:
            s_max = f
            strongest = None if moving else ob
    v = p.repulsion_max_mps
    return rx * v, ry * v, min(1.0, s_max), min_clear, strongest


def _bits(x: tuple) -> tuple:
    return tuple(v.hex() if isinstance(v, float) else v for v in x)


def test_far_boxes_passed_over_change_nothing_even_at_the_threshold() -> None:
    """Boxes placed so that the drone sits within micrometres of the pre-test's threshold
    (the box's reach: influence plus hull plus half sizes, or the least clearance so far), on
    both sides of it, at every angle, with the shifts (still, yield, negative) and with
    hulls, influences and sizes from zero up: every result is cb57819's to the bit, and the
    least clearance too."""
    rng = np.random.default_rng(20261225)
    skipped = 0
    for case in range(3000):
        p = AvoidanceParams(hull_radius_m=float(rng.choice([0.0, 0.3, 1.7])),
                            influence_m=float(rng.choice([0.05, 0.9, 3.0])),
                            yield_clearance_m=float(rng.choice([0.15, 2.5])))
        px, py = (float(v) for v in rng.uniform(-50.0, 50.0, 2))
        boxes = []
        for i in range(int(rng.integers(1, 6))):
            size = (float(rng.choice([0.0, 1e-9, 0.4, float(rng.uniform(0, 3))])),
                    float(rng.choice([0.0, 0.4, float(rng.uniform(0, 3))])))
            hx, hy = 0.5 * size[0], 0.5 * size[1]
            # at the threshold |p - c| = reach + hx + hy (+- a few ulps to micrometres)
            reach = p.influence_m + p.hull_radius_m + hx + hy + float(
                rng.choice([-1e-6, -1e-9, 0.0, 1e-12, 1e-9, 1e-6, 1e-3, 0.5]))
            a = float(rng.uniform(-math.pi, math.pi))
            c = (px - reach * math.cos(a), py - reach * math.sin(a))
            v = (0.0, 0.0) if rng.random() < 0.6 else (0.3 * math.cos(a), 0.3 * math.sin(a))
            yaw = float(rng.choice([0.0, float(rng.uniform(-math.pi, math.pi))]))
            boxes.append(Obstacle(f"b{i}", c, size, yaw, v))
            d_far = math.hypot(px - c[0], py - c[1]) - hx - hy - p.hull_radius_m
            skipped += d_far > p.influence_m + 1e-6
        for shift, yielded, safe in ((0.0, frozenset(), 0.1), (0.35, frozenset({"b1"}), 0.1),
                                     (-0.3, frozenset({"b0", "b2"}), -math.inf)):
            new = _repulsion(px, py, boxes, p, shift, yielded, safe)
            old = _old_repulsion(px, py, boxes, p, shift, yielded, safe)
            assert _bits(new[:4]) == _bits(old[:4]) and new[4] is old[4], (case, new, old)
    assert skipped > 1000      # the pre-test did pass boxes over
