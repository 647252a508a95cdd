"""Potential-field obstacle avoidance: repulsion, moving obstacles by their predicted closest
approach, a route to track, and the local-minimum escape.

For each obstacle box (thesis, "Obstacle avoidance", over any number of obstacles)::

    d_i   = distance from the drone's hull (radius r_hull) to the box surface, metres
    f(d)  = 1 - 1 / (1 + exp(-slope (d - centre)))   for d < influence, else 0
    rep_w = v_rep_max * sum_i f(d_i) * u_i          u_i: unit vector from the box to the drone

Blend (the thesis blends always, halving the speed in free space; here the blend fades in with
the strongest weight ``s = min(1, max f)``)::

    v_xy = (1 - pond s) v_ctrl + pond rep          (rotated into the body frame once, by R(-yaw))

Local minimum: an obstacle dead ahead makes repulsion cancel the controller. When repulsion is
active and the distance to the goal has not shrunk by ``stall_progress_m`` over ``stall_window_s``,
the field latches an escape: the tangential part of the controller's command is replaced by
``tangent_mps`` along the repulsion's tangent (the radial part still balances the repulsion, so
the distance holds), passing the most repelling obstacle on the side away from it relative to
the line to the goal (counter-clockwise when it is dead ahead; the side is kept for the rest of
that leg, so the drone never dithers). It slides
around until the goal no longer lies behind the obstacle or the repulsion fades. Deterministic.
The escape is the fallback: the field first flies a route around the obstacles
(:mod:`mocapnav.core.route`), and the escape acts only without one, around still boxes.

Moving obstacles (a velocity from their tracks, :mod:`mocapnav.core.tracks`): the predicted
closest approach pushes the drone aside, perpendicular to the walker's path, with priority
over the goal (:func:`threats`); a closing walker's static push loses its part along the
walker's path. With ``yield_walkers`` (the default) a walker crossing the way is waited for
along it (:mod:`mocapnav.core.yielding`), and a leg held back by walkers for ``YIELD_MAX_S``
steps round them instead for the rest of that leg: round the beats of the walkers pacing to
and fro when a route round them all exists (:meth:`PotentialField._beats`), else round their
sweeps.
docs/architecture.md, "Moving obstacles and routes", has the equations.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mocapnav.core.avoidance_params import AvoidanceParams
from mocapnav.core.records import fast_new
from mocapnav.core.route import (
    Room,
    RouteFollower,
    beat_box,
    half_extents,
    on_beat,
    plan,
    planning_boxes,
)
from mocapnav.core.types import Obstacle, VelocityCommand, new_velocity_command
from mocapnav.core.yielding import NO_YIELD, Yielder

ACTIVE_WEIGHT = 0.05  # below this the repulsion is "inactive" (for stall logic and telemetry)
DEAD_AHEAD = 0.05     # sin of the angle within which an obstacle counts as dead ahead (~3 deg)
ESCAPE_MOVE_M = 0.2   # an escape that moves less than this ...
ESCAPE_STUCK_WINDOWS = 3.0  # ... in this many stall windows is jammed: try the other side
STEER_SETTLE_S = 1.0    # the drone carries a bent command's motion about this long after it
YIELD_SAFE_M = 0.10     # a walker waited for that comes nearer than this pushes in full
YIELD_MAX_S = 30.0      # a leg held back by walkers this long steps round them instead...
YIELD_FAILED_MAX = 2    # ... and so does one whose crossings failed this often


def surface_offset(px: float, py: float, ob: Obstacle) -> tuple[float, float, float]:
    """Vector (x, y) from the closest point of the box to ``(px, py)`` and its length, world
    frame, metres. Inside the box the length is negative (penetration depth) and the vector
    points out through the nearest face."""
    yaw = ob.yaw_w_rad
    c = math.cos(yaw)
    s = math.sin(yaw)
    cw, size = ob.c_w_m, ob.size_m
    dx = px - cw[0]
    dy = py - cw[1]
    lx = c * dx + s * dy           # into the box frame: R(-yaw)
    ly = -s * dx + c * dy
    hx = 0.5 * size[0]
    hy = 0.5 * size[1]
    # the clamp max(l, -h) as a comparison: the same value, no call
    ox = lx - (hx if lx > hx else (-hx if -hx > lx else lx))
    oy = ly - (hy if ly > hy else (-hy if -hy > ly else ly))
    if ox == 0.0 and oy == 0.0:    # inside: leave through the nearest face
        px_in, py_in = hx - abs(lx), hy - abs(ly)
        if px_in < py_in:
            ox, oy, dist = math.copysign(1.0, lx), 0.0, -px_in
        else:
            ox, oy, dist = 0.0, math.copysign(1.0, ly), -py_in
        return (c * ox - s * oy, s * ox + c * oy, dist)
    dist = math.hypot(ox, oy)
    return (c * ox - s * oy, s * ox + c * oy, dist)


def _surface_dist(px: float, py: float, cx: float, cy: float, yaw: float,
                  size: tuple[float, float]) -> float:
    """:func:`surface_offset`'s length for a box centred at ``(cx, cy)`` (the same operations
    in the same order, without turning the vector back into the world)."""
    c = math.cos(yaw)
    s = math.sin(yaw)
    dx = px - cx
    dy = py - cy
    lx = c * dx + s * dy
    ly = -s * dx + c * dy
    hx = 0.5 * size[0]
    hy = 0.5 * size[1]
    ox = lx - (hx if lx > hx else (-hx if -hx > lx else lx))
    oy = ly - (hy if ly > hy else (-hy if -hy > ly else ly))
    if ox == 0.0 and oy == 0.0:
        px_in, py_in = hx - abs(lx), hy - abs(ly)
        return -px_in if px_in < py_in else -py_in
    return math.hypot(ox, oy)


def clearance_m(px: float, py: float, ob: Obstacle, hull_radius_m: float) -> float:
    """Signed distance from the hull (a circle of ``hull_radius_m``) to the box surface."""
    cw = ob.c_w_m
    return _surface_dist(px, py, cw[0], cw[1], ob.yaw_w_rad, ob.size_m) - hull_radius_m


def repulsion_w(
    px: float, py: float, obstacles: Sequence[Obstacle], p: AvoidanceParams
) -> tuple[float, float, float, float]:
    """World-frame repulsion velocity (m/s), strongest weight ``s`` and minimum clearance (m,
    ``inf`` without obstacles)."""
    return _repulsion(px, py, obstacles, p)[:4]


FAR_PAD_M = 1e-6    # the pre-test's margin over the float rounding of the exact distance


def _repulsion(
    px: float, py: float, obstacles: Sequence[Obstacle], p: AvoidanceParams,
    still_shift_m: float = 0.0, yielded: frozenset[str] = frozenset(),
    safe_m: float = YIELD_SAFE_M,
) -> tuple[float, float, float, float, Obstacle | None]:
    """:func:`repulsion_w` plus the obstacle with the strongest weight; a still obstacle's
    weight is that of a clearance ``still_shift_m`` larger (metres), a walker's in
    ``yielded`` (the yield's plan keeps clear of it, :mod:`mocapnav.core.yielding`) that of a
    clearance ``influence_m - yield_clearance_m`` larger (none at the lane's edge) while the
    clearance is ``safe_m`` or more (the drone waits for it; crossing ahead of it, -inf:
    always).

    A box far from the drone is passed over by a bounding test first: its clearance is at
    least ``|p - c| - (hx + hy) - hull`` (the box lies within ``hx + hy`` of its centre, ``h``
    its half sizes, in absolute value), so when that exceeds both the weighing reach
    (``influence_m`` less the largest shift down) and the least clearance so far, by
    ``FAR_PAD_M`` (far above the rounding of the exact distance, below 1e-12 m within
    ``LENGTH_MAX_M``), the box can neither weigh nor lower the minimum: the same result as
    measuring it."""
    rx = ry = 0.0
    s_max = 0.0
    min_clear = math.inf
    strongest: Obstacle | None = None
    slope, centre, infl, hull = p.slope_per_m, p.centre_m, p.influence_m, p.hull_radius_m
    slow = p.moving_min_mps * p.moving_min_mps
    yield_shift = infl - p.yield_clearance_m
    lowest = min(0.0, still_shift_m, yield_shift)   # the most a shift lowers a clearance
    weighs = infl - lowest      # a clearance this large or more has no weight
    pad = hull + FAR_PAD_M
    exp, hypot, copysign = math.exp, math.hypot, math.copysign
    for ob in obstacles:
        cw, size = ob.c_w_m, ob.size_m
        dx = px - cw[0]
        dy = py - cw[1]
        hx = 0.5 * size[0]
        hy = 0.5 * size[1]
        far = (weighs if weighs > min_clear else min_clear) + pad \
            + (hx if hx >= 0.0 else -hx) + (hy if hy >= 0.0 else -hy)
        if far > 0.0 and dx * dx + dy * dy > far * far:
            continue            # beyond reach and the least clearance so far (docstring)
        # surface_offset, inline (the same operations in the same order)
        yaw = ob.yaw_w_rad
        c = math.cos(yaw)
        s = math.sin(yaw)
        lx = c * dx + s * dy
        ly = -s * dx + c * dy
        ox = lx - (hx if lx > hx else (-hx if -hx > lx else lx))
        oy = ly - (hy if ly > hy else (-hy if -hy > ly else ly))
        if ox == 0.0 and oy == 0.0:
            px_in, py_in = hx - abs(lx), hy - abs(ly)
            if px_in < py_in:
                ox, oy, dist = copysign(1.0, lx), 0.0, -px_in
            else:
                ox, oy, dist = 0.0, copysign(1.0, ly), -py_in
        else:
            dist = hypot(ox, oy)
        ux = c * ox - s * oy
        uy = s * ox + c * oy
        d = dist - hull
        if d < min_clear:
            min_clear = d
        vx, vy = ob.v_w_mps
        moving = vx * vx + vy * vy >= slow
        if not moving:
            d += still_shift_m
        elif d >= safe_m and ob.name in yielded:
            d += yield_shift
        if d >= infl:
            continue
        norm = hypot(ux, uy)
        if norm == 0.0:
            continue
        e = -slope * (d - centre)
        f = 1.0 - 1.0 / (1.0 + exp(e)) if e < 700.0 else 1.0
        ux, uy = ux / norm, uy / norm
        if moving:
            ux, uy = _aside(ux, uy, vx, vy, dx, dy)
        rx += f * ux
        ry += f * uy
        if f > s_max:
            s_max = f
            # the escape slides around still boxes only: around a walker it would follow it
            strongest = None if moving else ob
    v = p.repulsion_max_mps
    return rx * v, ry * v, (s_max if s_max < 1.0 else 1.0), min_clear, strongest


def _aside(ux: float, uy: float, vx: float, vy: float, rx: float, ry: float
           ) -> tuple[float, float]:
    """The push ``u`` (unit, world) of an obstacle moving at ``v`` toward the drone (``r``:
    from its centre to the drone) without its part along ``v``: fleeing ahead of a walker
    only delays it, stepping aside ends it (the threat term says which side when ``u`` is
    along ``v``). Unchanged for a receding obstacle."""
    vv = vx * vx + vy * vy
    if rx * vx + ry * vy <= 0.0:
        return ux, uy
    along = (ux * vx + uy * vy) / vv
    return ux - along * vx, uy - along * vy


def _sigmoid(d: float, p: AvoidanceParams) -> float:
    """The thesis's weight of a clearance ``d`` (m): 1 - 1 / (1 + exp(-slope (d - centre)))."""
    if d >= p.influence_m:
        return 0.0
    e = -p.slope_per_m * (d - p.centre_m)
    return 1.0 - 1.0 / (1.0 + math.exp(e)) if e < 700.0 else 1.0


@dataclass(frozen=True, slots=True)
class Threat:
    """A moving obstacle's predicted closest approach: when (``t_s`` from now), the hull's
    clearance then (m), the weight ``w`` and the unit push ``n_w`` (world frame,
    perpendicular to the obstacle's path)."""

    name: str
    t_s: float
    clearance_m: float
    w: float
    n_w: tuple[float, float]


def closest_approach(px: float, py: float, ob: Obstacle, p: AvoidanceParams
                     ) -> tuple[float, float] | None:
    """Time (s) until moving ``ob`` comes closest to the drone at ``(px, py)``, and the hull's
    clearance then (m); None when ``ob`` is still or moving away.

    The obstacle goes straight on; the drone is taken to stay where it is (its own motion is
    the field's to choose: a drone fleeing ahead of a walker at the walker's speed is not out
    of its way, and a dodge already under way must not switch the threat off). So the
    relative velocity is the obstacle's, ``v_r = v_ob``, and with ``r0 = p - c``::

        t* = min(r0 . v_r / |v_r|^2, horizon)        (closing: r0 . v_r > 0)
        d* = clearance of the box moved to c + v_r t*
    """
    vx, vy = ob.v_w_mps
    vv = vx * vx + vy * vy
    if vv < p.moving_min_mps * p.moving_min_mps:
        return None
    closing = (px - ob.c_w_m[0]) * vx + (py - ob.c_w_m[1]) * vy
    if closing <= 0.0:
        return None
    t = min(closing / vv, p.threat_horizon_s)
    # the box moved to c + v t (its clearance there, without building the moved box)
    return t, _surface_dist(px, py, ob.c_w_m[0] + vx * t, ob.c_w_m[1] + vy * t, ob.yaw_w_rad,
                            ob.size_m) - p.hull_radius_m


def _ramp(x: float, full: float, horizon: float) -> float:
    """1 up to ``full``, falling linearly to 0 at ``horizon``."""
    if x <= full:
        return 1.0
    return max(0.0, (horizon - x) / (horizon - full)) if horizon > full else 0.0


def urgency(t_s: float, speed_mps: float, p: AvoidanceParams) -> float:
    """How soon a closest approach ``t_s`` ahead is: 1 within ``threat_full_s`` or within
    ``threat_full_m`` of the obstacle's walk (``speed_mps t_s``), falling linearly to 0 at
    ``threat_horizon_s`` and ``threat_horizon_m`` (the larger of the two: a slow walker
    close by is as urgent as a fast one far away)."""
    return max(_ramp(t_s, p.threat_full_s, p.threat_horizon_s),
               _ramp(speed_mps * t_s, p.threat_full_m, p.threat_horizon_m))


def _free_room(qx: float, qy: float, obstacles: Sequence[Obstacle], p: AvoidanceParams,
               threat: str | None = None) -> float:
    """The hull's clearance (m) at ``(qx, qy)`` to the still obstacles and to the lanes of
    the moving ones but ``threat`` (the strip a walker walks along: its line, its box's half
    width across it; a dodge into another walker's way is none), inf without."""
    out = math.inf
    for o in obstacles:
        vx, vy = o.v_w_mps
        speed = math.hypot(vx, vy)
        if speed < p.moving_min_mps or speed == 0.0:     # (moving_min_mps 0: no lane)
            out = min(out, clearance_m(qx, qy, o, p.hull_radius_m))
        elif o.name != threat:
            a = o.yaw_w_rad - math.atan2(vy, vx)
            across = 0.5 * (o.size_m[0] * abs(math.sin(a)) + o.size_m[1] * abs(math.cos(a)))
            off = abs((qx - o.c_w_m[0]) * vy - (qy - o.c_w_m[1]) * vx) / speed
            out = min(out, off - across - p.hull_radius_m)
    return out


DODGE_PROBE_M = 0.6     # the side to dodge to is judged by the room this far out
MISS_DEAD_M = 0.05      # a drone within this of a walker's path is dead ahead of it
SIDE_HOLD_S = 2.0       # a dodge's side is kept this long after the threat last showed
SIDE_FLIP_M = 0.1       # a kept side is given up when the drone is this far across the path
THREAT_TAKEOVER = 0.5   # a threat this strong drops the route (a fainter one bends it)
GOAL_NEAR_M = 0.3       # this close to its goal the drone holds it: no stall, no escape


def threats(t_s: float, px: float, py: float, goal_w_m: Sequence[float],
            obstacles: Sequence[Obstacle], p: AvoidanceParams,
            sides: dict[str, tuple[tuple[float, float], float, bool]],
            yielded: frozenset[str] = frozenset(), safe_m: float = YIELD_SAFE_M
            ) -> list[Threat]:
    """Every moving obstacle closing on the drone, with its push (perpendicular to the
    obstacle's own path: the relative one turns as the drone dodges). ``sides`` (name ->
    (the push, world frame; when last a threat; changed once already)) keeps the side of the
    room chosen until the obstacle has been no threat for ``SIDE_HOLD_S`` (a dodge can make it
    stop closing for a moment); it is updated in place. A new threat's side: away from the
    still obstacles when one side has no room (clearance < ``route_clearance_min_m`` at
    ``DODGE_PROBE_M``), else the side of its path the drone is on, else toward the goal, else
    left; but the side the drone is clearly on when it is too near to cross the walker's path
    (:func:`_too_near_to_cross`). A kept side changes once per encounter, to a side with
    room, when the drone is ``SIDE_FLIP_M`` across the walker's path from it or it has no
    room left (not across the walker's path when it is too near for that). A walker in
    ``yielded`` (the yield's plan keeps clear of it, :mod:`mocapnav.core.yielding`) whose
    closest approach keeps ``safe_m`` weighs as one ``influence_m - yield_clearance_m``
    farther; with ``safe_m`` -inf (the drone crosses ahead of it at full speed, or backs out
    of its way) it is no threat while the plan holds."""
    out = []
    slow = p.moving_min_mps * p.moving_min_mps
    for ob in obstacles:
        vx, vy = ob.v_w_mps
        if vx * vx + vy * vy < slow and ob.name not in sides:
            continue                                    # still: no threat (the common case)
        ca = closest_approach(px, py, ob, p)
        w = 0.0
        if ob.name in yielded and safe_m == -math.inf:
            # crossed ahead of (or backed out of the way of) by the yield's plan, which
            # keeps clear of where it may be: the plan is re-checked every PLAN_S, and a plan
            # that fails lets the threat back in (a threat on the drone taken as still broke
            # off crossings the plan had clear, racing ahead of the walker along its lane)
            ca = None
        if ca is not None:
            t, d = ca
            shift = p.influence_m - p.yield_clearance_m \
                if ob.name in yielded and d >= safe_m else 0.0
            w = _sigmoid(d + shift, p) * urgency(t, math.hypot(*ob.v_w_mps), p)
        kept = sides.get(ob.name)
        if w <= 0.0:
            if kept is not None and t_s - kept[1] > SIDE_HOLD_S:
                del sides[ob.name]
            continue
        assert ca is not None
        t, d = ca
        vox, voy = ob.v_w_mps
        norm = math.hypot(vox, voy)
        lx, ly = -voy / norm, vox / norm            # left of the obstacle's path
        flipped = False
        if kept is None:
            side = _choose_side(px, py, lx, ly, ob, goal_w_m, obstacles, p, t)
        else:       # the same side of the room (a walker that turned round flips its left)
            side = 1 if lx * kept[0][0] + ly * kept[0][1] >= 0.0 else -1
            # ... unless the drone is now clearly on the other side of the walker's path
            # (the goal drew it across while the threat was faint), or the kept side has no
            # room left (the dodge drifted toward a box): the other side, if it has room
            # (once per encounter: two reasons taking turns would dither)
            offset = (px - ob.c_w_m[0]) * lx + (py - ob.c_w_m[1]) * ly
            flipped = kept[2]
            # (never across the walker's path when it is too near for that: the drone on the
            # kept side of it stays there)
            if not flipped and (offset * side < -SIDE_FLIP_M
                    or not _room(px, py, side * lx, side * ly, obstacles, p, ob.name)) \
                    and _room(px, py, -side * lx, -side * ly, obstacles, p, ob.name) \
                    and not (offset * side > MISS_DEAD_M and _too_near_to_cross(ob, offset, t, p)):
                side, flipped = -side, True
        n = (side * lx, side * ly)
        sides[ob.name] = (n, t_s, flipped)
        out.append(Threat(ob.name, t, d, w, n))
    return out


def _room(px: float, py: float, nx: float, ny: float, obstacles: Sequence[Obstacle],
          p: AvoidanceParams, threat: str | None = None) -> bool:
    """Is there room to dodge along unit ``n`` (``DODGE_PROBE_M`` out, still obstacles and
    the other walkers' lanes)?"""
    return _free_room(px + DODGE_PROBE_M * nx, py + DODGE_PROBE_M * ny, obstacles, p, threat) \
        >= p.route_clearance_min_m


def _too_near_to_cross(ob: Obstacle, offset_m: float, t_ca_s: float, p: AvoidanceParams
                       ) -> bool:
    """Would a drone ``offset_m`` beside moving ``ob``'s path (its closest approach
    ``t_ca_s`` away) still be in the walker's way when it arrives, were it to cross to the
    other side at the field's output bound? Crossing takes ``(across + hull + |offset|) /
    out_max_mps``; the walker's box reaches the hull ``(along + hull) / |v|`` before its
    closest approach (``across``, ``along``: its box's half extents across and along its
    path)."""
    vx, vy = ob.v_w_mps
    speed = math.hypot(vx, vy)
    if speed == 0.0 or p.out_max_mps <= 0.0:
        return True
    along, across = half_extents(ob, math.atan2(vy, vx))
    hull = p.hull_radius_m
    return (across + hull + abs(offset_m)) / p.out_max_mps > t_ca_s - (along + hull) / speed


def _choose_side(px: float, py: float, lx: float, ly: float, ob: Obstacle,
                 goal_w_m: Sequence[float], obstacles: Sequence[Obstacle],
                 p: AvoidanceParams, t_ca_s: float = math.inf) -> int:
    """A new threat's side (:func:`threats`); ``t_ca_s``: the time to its closest approach.
    A drone clearly on one side of the walker's path stays on it when crossing ahead of the
    walker could not be done in time (:func:`_too_near_to_cross`), whatever the room on
    either side: the room is judged ``DODGE_PROBE_M`` out, and the way across is through the
    walker."""
    offset = (px - ob.c_w_m[0]) * lx + (py - ob.c_w_m[1]) * ly
    if abs(offset) > MISS_DEAD_M and _too_near_to_cross(ob, offset, t_ca_s, p):
        return 1 if offset > 0.0 else -1
    room_l = _free_room(px + DODGE_PROBE_M * lx, py + DODGE_PROBE_M * ly, obstacles, p, ob.name)
    room_r = _free_room(px - DODGE_PROBE_M * lx, py - DODGE_PROBE_M * ly, obstacles, p, ob.name)
    tight = p.route_clearance_min_m
    if (room_l < tight) != (room_r < tight):
        return 1 if room_l > room_r else -1
    if abs(offset) > MISS_DEAD_M:
        return 1 if offset > 0.0 else -1
    toward = (goal_w_m[0] - px) * lx + (goal_w_m[1] - py) * ly
    return -1 if toward < -MISS_DEAD_M else 1


def _all_zero_velocity(obstacles: Sequence[Obstacle]) -> bool:
    """Every box's velocity exactly zero (a still box's track): with ``moving_min_mps`` > 0
    each is still by :func:`_still`'s and :func:`threats`' tests alike."""
    for o in obstacles:
        v = o.v_w_mps
        if v[0] != 0.0 or v[1] != 0.0:
            return False
    return True


def _still(obstacles: Sequence[Obstacle], p: AvoidanceParams) -> list[Obstacle]:
    slow = p.moving_min_mps * p.moving_min_mps
    return [o for o in obstacles if o.v_w_mps[0] ** 2 + o.v_w_mps[1] ** 2 < slow]


def _limit_along(cx: float, cy: float, px: float, py: float, q: Sequence[float],
                 limit_mps: float) -> tuple[float, float]:
    """The world command ``c`` when its part toward ``q`` (from the drone at ``p``) is at
    most ``limit_mps``, else ``limit_mps`` toward ``q`` alone (a part across, left after the
    cut, would drift the waiting drone off its way: the controller's axes saturate apart)."""
    ux, uy = q[0] - px, q[1] - py
    n = math.hypot(ux, uy)
    if n == 0.0:
        return cx, cy
    ux, uy = ux / n, uy / n
    if cx * ux + cy * uy <= limit_mps:
        return cx, cy
    return limit_mps * ux, limit_mps * uy


def along_line(cx: float, cy: float, gx: float, gy: float, dist: float
               ) -> tuple[float, float]:
    """The world command ``c`` (m/s) reduced to its part along the line to the goal (``g``:
    from the drone to the goal, ``dist`` its length, > 0), the part across dropped.

    After the field has bent a leg (a route round a box, a push, a dodge) the drone is off
    the leg's line and the controller's command is no longer along the way to the goal: its
    axes saturate apart (``out_max`` each), so a far goal gets the 45 degree diagonal. Past a
    box that diagonal pointed up to 12 degrees beside the goal; the velocity loop followed
    it, the drone cut across the line to the goal and bowed back into the goal (obstacle_in_path
    seeds 34 and 47: the lateral velocity -0.05 to -0.14 m/s, one sign change within the
    field's reach; after a dodge the latency profile's stiffer x loop swung the drone 2.5 cm
    past the line and back, moving_obstacle seed 23). Flown along the line, the way to the
    goal is the straight line a route's last leg is: the lateral velocity the bend left
    decays in the velocity loop (first order, no overshoot), and the controller's braking
    (its part along the line, negative) is kept."""
    along = (cx * gx + cy * gy) / dist
    return along * gx / dist, along * gy / dist


@dataclass(frozen=True, slots=True)
class AvoidanceOutput:
    command: VelocityCommand
    repulsion_w_mps: tuple[float, float]
    weight: float
    escaping: bool
    min_clearance_m: float
    route_w_m: tuple[tuple[float, float], ...] = ()   # corners ahead, then the goal
    threats: tuple[Threat, ...] = ()
    steered: bool = False   # the field bends the command (repelled or routed), or did so
    #                         within STEER_SETTLE_S (the drone still carries that motion)
    yield_mps: float | None = None   # the speed limit along the way for a walker's crossing


_new_output = fast_new(AvoidanceOutput)   # every field, positionally: one per step


class PotentialField:
    """Stateful for the route, the threats' sides, the stall detector and the escape; one per
    drone."""

    def __init__(self, params: AvoidanceParams, room_w_m: Room | None = None) -> None:
        """``room_w_m``: (x_min, x_max, y_min, y_max), world metres, where a route may go."""
        self.p = params
        self.router = RouteFollower(params.route(), room_w_m)
        self.yielder = Yielder(params.hull_radius_m, params.yield_clearance_m,
                               params.yield_margin_s, params.yield_lookahead_m,
                               params.moving_min_mps, params.out_max_mps)
        self._yielding = False
        self._t_unlimited_s = -math.inf   # when the yield last let the drone fly freely
        self.yield_gave_up = False        # this leg steps round the walkers instead
        self.beats_on = False             # ... round their beats (:meth:`_beats`)
        self.beat_legs = 0                # legs that went round the walkers' beats
        self._goal: tuple[float, float] | None = None
        self._ref_dist = math.inf
        self._ref_t = 0.0
        self.escape_side = 0        # +1 counter-clockwise, -1 clockwise, 0 not escaping
        self.escape_from: str | None = None   # the obstacle being slid around
        self._leg_sides: dict[str, int] = {}  # side chosen per obstacle on this leg
        self._esc_ref = (0.0, 0.0, 0.0)       # where and when the escape last made headway
        self._threat_sides: dict[str, tuple[tuple[float, float], float, bool]] = {}
        self._t_steered_s = -math.inf
        self._leg_steered = False   # the field has bent this leg's command (a route, a push)
        self.stalls = 0
        self.escape_flips = 0

    def reset(self) -> None:
        self._goal = None
        self._stop_escape()
        self._leg_sides = {}
        self._threat_sides = {}
        self.router.reset()
        self.yielder.reset()
        self.yield_gave_up = False
        self.beats_on = False
        self._leg_steered = False

    def _stop_escape(self) -> None:
        self.escape_side = 0
        self.escape_from = None

    def update(
        self, t_s: float, p_w_m: Sequence[float], yaw_w_rad: float,
        goal_w_m: Sequence[float], cmd_b: VelocityCommand, obstacles: Sequence[Obstacle],
        route: bool = True,
    ) -> AvoidanceOutput:
        """Blend the controller's body-frame command with the repulsion of ``obstacles``;
        ``route`` False: no route to the goal (a pilot's stick goal)."""
        p = self.p
        px, py = p_w_m[0], p_w_m[1]
        goal = (goal_w_m[0], goal_w_m[1])
        gx, gy = goal[0] - px, goal[1] - py
        dist = math.hypot(gx, gy)
        # everything is combined in the world frame; one rotation takes it to the body (the
        # yaw's cosine and sine serve both turns: frames.body_to_world_xy, world_to_body_xy)
        cos_y, sin_y = math.cos(yaw_w_rad), math.sin(yaw_w_rad)
        bvx, bvy = cmd_b.v_b_mps[0], cmd_b.v_b_mps[1]
        cx, cy = cos_y * bvx - sin_y * bvy, sin_y * bvx + cos_y * bvy
        # every box still (velocity exactly zero, the tracks' still box): the still ones are
        # all of them and none is a threat (the same lists and results, without the passes)
        all_still = p.moving_min_mps > 0.0 and _all_zero_velocity(obstacles)
        carrot = None
        line = False            # flown along the line to the goal (:func:`along_line`)
        if goal != self._goal:
            self.yield_gave_up = False
            self.beats_on = False
            self._t_unlimited_s = t_s
            self._leg_steered = False
        waits = p.yield_walkers and not self.yield_gave_up
        beaten: frozenset[str] = frozenset()
        mapped = obstacles
        if self.beats_on:
            mapped, beaten = self._beats(px, py, obstacles)
        if p.plan_routes and route and obstacles:
            # yielding to walkers, routes go round the still boxes only (the walkers are
            # waited for along the way); given up, round the walkers' beats when known
            carrot = self.router.update(t_s, (px, py), goal, mapped if all_still or not waits
                                        else _still(obstacles, p))
        elif self.router.route is not None:
            self.router.reset()
        yo = NO_YIELD
        if waits and route and obstacles and dist > 0.0:
            path = self.router.route if carrot is not None and self.router.route else [goal]
            yo = self.yielder.update(t_s, (px, py), path, obstacles, math.hypot(cx, cy),
                                     all_still)
            if yo.limit_mps is not None and yo.limit_mps >= 0.0 and (
                    t_s - self._t_unlimited_s > YIELD_MAX_S
                    or self.yielder.failed >= YIELD_FAILED_MAX):
                # no crossing clear of the walkers' beats for YIELD_MAX_S, or crossings begun
                # and then held back again (a way along a walker's lane: layout_137 waited,
                # began, backed out or waited again, every 15 s until the time limit): step
                # round them for the rest of the leg (routes round their sweeps, the threats
                # in full)
                self.yield_gave_up = True
                self.router.force_replan()
                self.yielder.reset()
                yo = NO_YIELD
                if p.plan_routes:
                    # round the beats of the walkers pacing to and fro, when a way round
                    # them all exists: never where a walker may be (a sweep is where it
                    # will be over predict_s: the drone stepped round into the next
                    # walker's way, between two lanes)
                    mapped, beaten = self._beats(px, py, obstacles)
                    if beaten and plan((px, py), goal, planning_boxes(
                            mapped, self.router.p, self.router.p.clearance_min_m),
                            self.router.room) is not None:
                        self.beats_on = True
                        self.beat_legs += 1
                        carrot = self.router.update(t_s, (px, py), goal, mapped)
                    else:
                        beaten = frozenset()
        if yo.limit_mps is None or yo.limit_mps < 0.0:
            self._t_unlimited_s = t_s
        self._yielding = yo.limit_mps is not None
        safe = -math.inf if yo.limit_mps is None or yo.limit_mps < 0.0 else YIELD_SAFE_M
        # the plan keeps clear of these walkers (the yield's, or a route round their beats)
        kept_clear = yo.planned | yo.clear
        if beaten:
            kept_clear |= beaten
        found = threats(t_s, px, py, goal, obstacles, p, self._threat_sides, kept_clear, safe) \
            if obstacles and not (all_still and not self._threat_sides) else []
        if carrot is not None and found and any(th.w >= THREAT_TAKEOVER for th in found):
            carrot = None           # a walker closing in has priority over the way to the goal
        # on a way known to be free (a route planned route_clearance_m clear of the still
        # boxes, or the straight line to the goal when it is free) their push starts
        # free_way_shift_m nearer: it acts on what the tracking misses, not on the way itself
        # (it held a drone off a waypoint 0.3 m from two boxes until the mission's time
        # limit; at the route's own clearance it pushed the drone out to about that shift:
        # routes planned nearer than it flew no shorter)
        known = not (found and any(th.w >= ACTIVE_WEIGHT for th in found)) and (
            carrot is not None or (p.plan_routes and route and bool(obstacles)
                                   and self.router.clear))
        rx, ry, s, min_clear, strongest = _repulsion(
            px, py, obstacles, p, p.free_way_shift_m if known else 0.0, kept_clear, safe)
        self._track_progress(t_s, goal, dist, s, rx, ry, gx, gy, strongest, px, py,
                             carrot is not None)
        if carrot is not None:
            # track the route: the controller's speed, toward the next corner; the repulsion
            # may push sideways but not back along a route known to be free
            ux, uy = carrot[0] - px, carrot[1] - py
            n = math.hypot(ux, uy)
            ux, uy = ux / n, uy / n
            speed = 0.0 if self.router.waiting else math.hypot(cx, cy)
            cx, cy = speed * ux, speed * uy
            back = rx * ux + ry * uy
            if back < 0.0:
                rx, ry = rx - back * ux, ry - back * uy
        else:
            esc = self._escape_direction(px, py, obstacles, gx, gy) if self.escape_side else None
            if esc is not None:
                # slide around the obstacle: keep the controller's radial part (it balances
                # the repulsion, so the distance holds), its tangential part is tangent_mps
                ux, uy = esc
                tx, ty = -uy * self.escape_side, ux * self.escape_side
                radial = cx * ux + cy * uy
                cx = radial * ux + p.tangent_mps * tx
                cy = radial * uy + p.tangent_mps * ty
            elif route and self._leg_steered and dist >= GOAL_NEAR_M and not yo.planned:
                cx, cy = along_line(cx, cy, gx, gy, dist)
                line = True
        if yo.limit_mps is not None:
            cx, cy = _limit_along(cx, cy, px, py, carrot if carrot is not None else goal,
                                  yo.limit_mps)
        elif yo.planned and carrot is None and dist > 0.0:
            # crossing a walker's lane as planned: along the planned way (the straight line
            # to the goal), not the controller's diagonal (its axes saturate apart: it bowed
            # toward a walker the plan had passed behind)
            speed = math.hypot(cx, cy)
            cx, cy = speed * gx / dist, speed * gy / dist
        vr = p.repulsion_max_mps
        for th in found:
            # the predicted approach pushes aside, and has priority over the goal: the share
            # w of the command's part toward the walker's path is dropped
            nx, ny = th.n_w
            rx += vr * th.w * nx
            ry += vr * th.w * ny
            into = cx * nx + cy * ny
            if into < 0.0:
                cx, cy = cx - th.w * into * nx, cy - th.w * into * ny
            s = max(s, th.w)
        s = s if s < 1.0 else 1.0       # min(1.0, s)
        blend = p.blend
        k = 1.0 - blend * s
        wx, wy = k * cx + blend * rx, k * cy + blend * ry
        vx_b, vy_b = cos_y * wx + sin_y * wy, -sin_y * wx + cos_y * wy
        lim = p.out_max_mps
        if line:
            big = max(abs(vx_b), abs(vy_b))
            if big > lim:           # scaled, not cut per axis: a cut axis bends it again
                vx_b, vy_b = vx_b * lim / big, vy_b * lim / big
        # each clamped to +-lim: lim if v > lim else max(v, -lim), as comparisons
        vx_b = lim if vx_b > lim else (-lim if -lim > vx_b else vx_b)
        vy_b = lim if vy_b > lim else (-lim if -lim > vy_b else vy_b)
        cmd = new_velocity_command((vx_b, vy_b, cmd_b.v_b_mps[2]), cmd_b.yaw_rate_radps)
        ahead = tuple(self.router.route) if carrot is not None and self.router.route else ()
        if s >= ACTIVE_WEIGHT or ahead or self._yielding:
            self._t_steered_s = t_s
            self._leg_steered = True
        steered = t_s - self._t_steered_s < STEER_SETTLE_S
        return _new_output(cmd, (rx, ry), s, self.escape_side != 0, min_clear, ahead,
                           tuple(found) if found else (), steered, yo.limit_mps)

    def _beats(self, px: float, py: float, obstacles: Sequence[Obstacle]
               ) -> tuple[list[Obstacle], frozenset[str]]:
        """The map with each walker pacing between two seen turns, on its beat, replaced by
        its beat (:func:`mocapnav.core.route.beat_box`, a still box), and the names of those
        the drone is clear of (hull outside the beat): a route round the beat keeps clear of
        them, so they are no threat while they keep to it. A walker that left its beat, or
        whose beat holds the drone, is the threats' as before."""
        mapped: list[Obstacle] = []
        names = []
        hull = self.p.hull_radius_m
        for ob in obstacles:
            beat = beat_box(ob)
            if beat is None or not on_beat(ob):
                mapped.append(ob)
                continue
            mapped.append(beat)
            if clearance_m(px, py, beat, hull) > 0.0:
                names.append(ob.name)
        return mapped, frozenset(names)

    def _escape_direction(self, px: float, py: float, obstacles: Sequence[Obstacle],
                          gx: float, gy: float) -> tuple[float, float] | None:
        """Unit vector from the escaped obstacle's surface to the drone, or None when the
        escape is over: that obstacle is gone, out of influence, or no longer between the
        drone and the goal."""
        if not self.escape_side:
            return None
        ob = next((o for o in obstacles if o.name == self.escape_from), None)
        if ob is None:
            self._stop_escape()
            return None
        ux, uy, d = surface_offset(px, py, ob)
        n = math.hypot(ux, uy)
        if n == 0.0 or d - self.p.hull_radius_m >= self.p.influence_m or ux * gx + uy * gy >= 0.0:
            self._stop_escape()
            return None
        return ux / n, uy / n

    def _track_progress(self, t_s: float, goal: tuple[float, float], dist: float, s: float,
                        rx: float, ry: float, gx: float, gy: float,
                        strongest: Obstacle | None, px: float, py: float,
                        routed: bool) -> None:
        """Stall detection: repelled (``s``) without getting closer to the goal for
        ``stall_window_s``. ``(rx, ry)`` repulsion, ``(gx, gy)`` drone-to-goal vector. On a
        route the remedy is a fresh route; without one, the escape."""
        if goal != self._goal:
            self._goal = goal
            self._ref_dist, self._ref_t = dist, t_s
            self._stop_escape()
            self._leg_sides = {}
        if routed:
            self._stop_escape()
            if s < ACTIVE_WEIGHT or dist < self._ref_dist - self.p.stall_progress_m or \
                    self.router.waiting or self._yielding:
                self._ref_dist, self._ref_t = dist, t_s
            elif t_s - self._ref_t >= ESCAPE_STUCK_WINDOWS * self.p.stall_window_s:
                self._ref_dist, self._ref_t = dist, t_s
                self.router.force_replan()
                self.stalls += 1
            return
        if dist < GOAL_NEAR_M or self._yielding:
            # holding the waypoint, or waiting for a walker to pass (a box's push only offsets
            # the hold): no local minimum
            self._stop_escape()
            self._ref_dist, self._ref_t = dist, t_s
            return
        if self.escape_side:
            self._ref_dist, self._ref_t = dist, t_s
            self._check_escape_moving(t_s, px, py)
            return
        if s < ACTIVE_WEIGHT:
            self._ref_dist, self._ref_t = dist, t_s
            return
        if dist < self._ref_dist - self.p.stall_progress_m:
            self._ref_dist, self._ref_t = dist, t_s
            return
        if t_s - self._ref_t >= self.p.stall_window_s and strongest is not None:
            side = self._leg_sides.get(strongest.name)
            if side is None:
                # pass on the side away from the obstacle: an obstacle right of the line to the
                # goal is circled clockwise; within DEAD_AHEAD of the line, counter-clockwise
                ox, oy = strongest.c_w_m[0] - px, strongest.c_w_m[1] - py
                cross = gx * oy - gy * ox
                side = -1 if cross < -DEAD_AHEAD * dist * math.hypot(ox, oy) else 1
                self._leg_sides[strongest.name] = side
            self.escape_side = side
            self.escape_from = strongest.name
            self._esc_ref = (px, py, t_s)
            self._ref_dist, self._ref_t = dist, t_s   # the next stall needs a window of its own
            self.stalls += 1

    def _check_escape_moving(self, t_s: float, px: float, py: float) -> None:
        """Sliding can jam too (a second obstacle across the way): if the drone has not moved
        ``ESCAPE_MOVE_M`` in ``ESCAPE_STUCK_WINDOWS`` stall windows, try the other side."""
        rx, ry, rt = self._esc_ref
        if math.hypot(px - rx, py - ry) > ESCAPE_MOVE_M:
            self._esc_ref = (px, py, t_s)
        elif t_s - rt > ESCAPE_STUCK_WINDOWS * self.p.stall_window_s:
            self.escape_side = -self.escape_side
            if self.escape_from is not None:
                self._leg_sides[self.escape_from] = self.escape_side
            self._esc_ref = (px, py, t_s)
            self.escape_flips += 1
