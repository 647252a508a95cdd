"""Collision-free routes around the obstacle map, re-planned at a few Hz (pure, deterministic).

The field alone has local minima: two boxes either side of the path repel the drone back
along it, the escape slides it around one, the goal pulls it back, and it circles until the
mission's time limit. A route gives it somewhere to go that is known to be free.

**The map.** Each box is inflated by ``r = hull + clearance``: the points closer than ``r`` to
the box (its Minkowski sum with a disc, a rectangle with rounded corners; until issue 18's
targets it was that shape's bounding box, which made every route round a corner about
``0.41 r`` longer than it needs to be). A moving box (``|v| >= moving_min_mps``) is planned around
as the box it sweeps over the next ``predict_s``: aligned with its velocity, centred at
``c + v predict_s / 2``, ``|v| predict_s`` longer.
A walker pacing to and fro may instead be given as its *beat* (:func:`beat_box`, a still
box: from one seen turn to the other, its box beyond each, ``BEAT_PAD_M`` all round), which
:mod:`mocapnav.core.avoidance` does on a leg that gave up waiting for walkers.

**The graph.** Visibility graph: the drone, the goal and, per corner of every box,
``ARC_NODES`` points of the polygon circumscribing its rounded corner at ``r + CORNER_PAD_M``
(nodes inside another inflated box dropped); an edge wherever the segment does not come closer
than ``r`` to a box (slab clipping against the inflated box's bounding rectangle in the box
frame, then the distance to the box's corner for a segment that only cuts a rounded corner). A
segment from the drone, or to the goal, tests a box that point is already closer than ``r`` to with
the inflation shrunk to just under that point's own distance (it may leave, not go deeper), and
ignores a box the point is inside of. A* with the straight-line distance as heuristic, edges
tested lazily. A route is the polyline of corners from the drone to the goal.

**The follower** (:class:`RouteFollower`). A leg is one goal (a waypoint); its route is
planned when the leg starts and every ``replan_period_s`` after, from
where the drone is, with the walkers where they are now. No route while the straight line is
free at ``clearance_m``. The route at ``clearance_m`` is flown unless the one at
``clearance_min_m`` (through a gap that admits the hull with little to spare, or the straight
line) is shorter than ``NARROW_GAIN`` times it; with none at either the route being flown is
kept while it is free at ``clearance_min_m``, else the field is left alone (its escape is the
fallback). Corners lie inside ``room_w_m`` (the fence less its soft walls). Hysteresis: a new route
replaces the one being flown only when it is shorter by ``switch_m`` or the old one is no longer
free at ``clearance_min_m``, so two routes of about the same length around either side of an
obstacle never take turns; a new route that is the old one with corners left out
(:func:`shortcut`: the drone was carried or pushed past a corner, and from where it is now
the way to the next one is free) replaces it at once. When only a walker's sweep is across
the old one, the new one (clear of the sweep) is taken if it passes behind the walker
(:func:`crosses_ahead`) and is at most ``DETOUR_MAX`` times longer; else the old one is kept
and :attr:`RouteFollower.waiting` asks the field to hold until the walker has passed (at most
``WAIT_MAX_S``). (Waiting for a walker pacing to and fro along the way round kept the drone
waiting behind it until the mission's time limit.) A
corner closer than ``reach_m`` is passed. (A pilot's stick goal gets no route: the field is
asked for none.)
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Sequence
from dataclasses import dataclass

from mocapnav.core.checked import DAY_S, LENGTH_MAX_M, PERIOD_MIN_S, SPEED_MAX_MPS, Checked, num
from mocapnav.core.geofence import GeofenceParams
from mocapnav.core.records import fast_new
from mocapnav.core.types import Obstacle

CORNER_PAD_M = 0.01    # a corner node sits this far outside its inflated box
ARC_NODES = 2          # nodes per rounded corner of an inflated box
NARROW_GAIN = 0.8      # a route at clearance_min_m is flown only when this much shorter
WAIT_MAX_S = 6.0       # the longest wait for a walker across the route before turning round
DETOUR_MAX = 1.5       # a route clear of a walker's sweep this much longer is waited for, not
#                        taken (a shorter one is taken at once: it passes behind the walker)
INSIDE_PAD_M = 0.01    # a point closer than r keeps this much of its own distance
# a box whose centre is further than its half diagonal + r + this (m, along x or y) from a
# point or a segment's bounding box cannot come within r of it: far above the distance's
# rounding (1e-14 m at room scale), so skipping it gives what testing it gives
FAR_SLACK_M = 1e-6

Point = tuple[float, float]


@dataclass(frozen=True, slots=True)
class RouteParams(Checked):
    """Clearances are hull-to-surface (metres), times seconds."""

    hull_radius_m: float = num(0.3, ge=0, le=LENGTH_MAX_M)
    clearance_m: float = num(0.25, ge=0, le=LENGTH_MAX_M)
    clearance_min_m: float = num(0.2, ge=0, le=LENGTH_MAX_M)
    replan_period_s: float = num(0.25, ge=PERIOD_MIN_S, le=DAY_S)
    predict_s: float = num(3.0, ge=0, le=DAY_S)
    moving_min_mps: float = num(0.05, ge=0, le=SPEED_MAX_MPS)
    switch_m: float = num(0.3, ge=0, le=LENGTH_MAX_M)
    reach_m: float = num(0.15, ge=0, le=LENGTH_MAX_M)


@dataclass(frozen=True, slots=True)
class _Box:
    """An inflated box in the form the segment test wants: centre, rotation, half sizes of the
    raw box and the inflation; ``far``: ``hypot(hx, hy) + r + FAR_SLACK_M``, beyond which
    (along x or y from the centre) nothing is within ``r`` of the box."""

    cx: float
    cy: float
    c: float
    s: float
    hx: float
    hy: float
    r: float
    far: float

    def local(self, x: float, y: float) -> Point:
        dx, dy = x - self.cx, y - self.cy
        return self.c * dx + self.s * dy, -self.s * dx + self.c * dy

    def distance(self, x: float, y: float) -> float:
        """Euclidean distance of ``(x, y)`` to the raw box (negative inside: minus the depth):
        the inflation that just reaches the point."""
        lx, ly = self.local(x, y)
        ox, oy = abs(lx) - self.hx, abs(ly) - self.hy
        if ox <= 0.0 and oy <= 0.0:
            return max(ox, oy)
        return math.hypot(max(ox, 0.0), max(oy, 0.0))

    def corners(self) -> list[Point]:
        """The nodes around the inflated box: per corner of the raw box, ``ARC_NODES`` points
        of the polygon circumscribing the quarter circle of radius ``r + CORNER_PAD_M`` (its
        edges, and the lines between neighbouring corners' nodes, clear the box by that)."""
        step = (math.pi / 2.0) / ARC_NODES
        rr = (self.r + CORNER_PAD_M) / math.cos(step / 2.0)
        out = []
        for k, (sx, sy) in enumerate(((1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0))):
            a0 = k * math.pi / 2.0
            for j in range(ARC_NODES):
                a = a0 + (j + 0.5) * step
                lx, ly = sx * self.hx + rr * math.cos(a), sy * self.hy + rr * math.sin(a)
                out.append((self.cx + self.c * lx - self.s * ly,
                            self.cy + self.s * lx + self.c * ly))
        return out


_new_box = fast_new(_Box)   # every field, positionally: 2 per box and re-plan


def _blocks(b: _Box, a: Point, e: Point, r: float) -> bool:
    """Does segment a-e come closer than ``r`` to the raw box ``b`` (enter the open interior
    of the box inflated by ``r``, rounded at its corners)? The inflated box's bounding
    rectangle first (Liang-Barsky); only a segment through it is measured exactly."""
    ax, ay = b.local(a[0], a[1])
    ex, ey = b.local(e[0], e[1])
    dx, dy = ex - ax, ey - ay
    t0, t1 = 0.0, 1.0
    for p0, d, h in ((ax, dx, b.hx + r), (ay, dy, b.hy + r)):
        if d == 0.0:
            if not -h < p0 < h:
                return False
            continue
        ta, tb = (-h - p0) / d, (h - p0) / d
        if ta > tb:
            ta, tb = tb, ta
        t0, t1 = max(t0, ta), min(t1, tb)
        if t0 >= t1:
            return False
    # the part inside the bounding rectangle: blocked unless it only cuts a rounded corner,
    # i.e. unless it stays r or more from the corner point of that quadrant
    px, py = ax + t0 * dx, ay + t0 * dy
    qx, qy = ax + t1 * dx, ay + t1 * dy
    hx, hy = b.hx, b.hy
    if (abs(px) <= hx or abs(py) <= hy) or (abs(qx) <= hx or abs(qy) <= hy):
        return True
    if (px > 0.0) != (qx > 0.0) or (py > 0.0) != (qy > 0.0):
        return True             # from one corner region to another: across a side band
    cx, cy = math.copysign(hx, px), math.copysign(hy, py)
    sx, sy = qx - px, qy - py
    n2 = sx * sx + sy * sy
    u = 0.0 if n2 == 0.0 else min(1.0, max(0.0, ((cx - px) * sx + (cy - py) * sy) / n2))
    return math.hypot(px + u * sx - cx, py + u * sy - cy) < r


def half_extents(ob: Obstacle, heading_rad: float) -> tuple[float, float]:
    """Half extents of ``ob``'s box along and across the direction ``heading_rad`` (world
    frame, radians; metres): the half sides projected on it."""
    a = ob.yaw_w_rad - heading_rad                  # the box's x axis in that direction's frame
    hx, hy = 0.5 * ob.size_m[0], 0.5 * ob.size_m[1]
    return (abs(hx * math.cos(a)) + abs(hy * math.sin(a)),
            abs(hx * math.sin(a)) + abs(hy * math.cos(a)))


def planning_boxes(obstacles: Sequence[Obstacle], p: RouteParams, clearance_m: float
                   ) -> list[_Box]:
    """The inflated map: static boxes as they are, moving ones as the box they sweep."""
    r = p.hull_radius_m + clearance_m
    out = []
    for ob in obstacles:
        vx, vy = ob.v_w_mps
        speed = math.hypot(vx, vy)
        hx, hy = 0.5 * ob.size_m[0], 0.5 * ob.size_m[1]
        if speed < p.moving_min_mps or speed == 0.0 or p.predict_s == 0.0:
            out.append(_new_box(ob.c_w_m[0], ob.c_w_m[1], math.cos(ob.yaw_w_rad),
                                math.sin(ob.yaw_w_rad), hx, hy, r,
                                math.hypot(hx, hy) + r + FAR_SLACK_M))
            continue
        ux, uy = vx / speed, vy / speed
        along, across = half_extents(ob, math.atan2(uy, ux))
        half_sweep = 0.5 * speed * p.predict_s
        hs = along + half_sweep
        out.append(_new_box(ob.c_w_m[0] + ux * half_sweep, ob.c_w_m[1] + uy * half_sweep, ux, uy,
                            hs, across, r, math.hypot(hs, across) + r + FAR_SLACK_M))
    return out


BEAT_PAD_M = 0.1   # a beat reaches this far past the turns seen and beside the line between
#                    them (a turn is read a few frames after it; a person sways)


def _turn_line(ob: Obstacle) -> tuple[Point, Point, float, float, float] | None:
    """Walker ``ob``'s first two seen turns, the unit vector from the first to the second and
    their distance (world frame, metres); None with fewer than two, or two that coincide."""
    if len(ob.turns_w_m) < 2:
        return None
    (ax, ay), (bx, by) = ob.turns_w_m[0], ob.turns_w_m[1]
    n = math.hypot(bx - ax, by - ay)
    if n == 0.0:
        return None
    return (ax, ay), (bx, by), (bx - ax) / n, (by - ay) / n, n


def beat_box(ob: Obstacle, pad_m: float = BEAT_PAD_M) -> Obstacle | None:
    """The still box a walker pacing to and fro between its two seen turns sweeps (its own
    name; world frame, metres): along the line between the turns, from one turn to the other
    plus the walker's box beyond each and ``pad_m``, as wide as the walker's box across that
    line plus ``pad_m`` each side. None with fewer than two turns seen, or two that coincide.
    A route round it keeps clear of the walker for as long as it keeps to its beat
    (:func:`on_beat`)."""
    line = _turn_line(ob)
    if line is None:
        return None
    (ax, ay), (bx, by), ux, uy, n = line
    heading = math.atan2(uy, ux)
    along, across = half_extents(ob, heading)
    return Obstacle(ob.name, (0.5 * (ax + bx), 0.5 * (ay + by)),
                    (n + 2.0 * (along + pad_m), 2.0 * (across + pad_m)), heading)


def on_beat(ob: Obstacle, pad_m: float = BEAT_PAD_M) -> bool:
    """Is walker ``ob``'s centre still on the line between its two seen turns (within
    ``pad_m`` of it, and of the stretch between them), so that its box is inside its
    :func:`beat_box`? False with fewer than two turns seen."""
    line = _turn_line(ob)
    if line is None:
        return False
    (ax, ay), _, ux, uy, n = line
    dx, dy = ob.c_w_m[0] - ax, ob.c_w_m[1] - ay
    s = dx * ux + dy * uy                 # along the line from the first turn, metres
    slack = 1e-9
    return -pad_m - slack <= s <= n + pad_m + slack and abs(dy * ux - dx * uy) <= pad_m + slack


def _free(boxes: Sequence[_Box], a: Point, e: Point, shrink: Sequence[Point]) -> bool:
    """Segment a-e is free of every box; for each point of ``shrink`` among its ends, a box
    that point is closer than r to is tested only as far as that point (see the module). A
    box further than ``far`` + ``INSIDE_PAD_M`` from the segment's bounding box is passed
    over: neither end is within ``r + INSIDE_PAD_M`` of it (no shrink) and the segment does
    not come within ``r`` (no block), which is what testing it says."""
    ax, ay = a
    ex, ey = e
    for b in boxes:
        f = b.far + INSIDE_PAD_M
        lo, hi = b.cx - f, b.cx + f       # each a pair of comparisons: a NaN end is tested
        if (lo > ax and lo > ex) or (hi < ax and hi < ex):
            continue
        lo, hi = b.cy - f, b.cy + f
        if (lo > ay and lo > ey) or (hi < ay and hi < ey):
            continue
        r = b.r
        for q in shrink:
            d = b.distance(q[0], q[1])
            if d <= 0.0:
                r = -1.0
                break
            if d < r + INSIDE_PAD_M:
                r = min(r, d - INSIDE_PAD_M)
        if r >= 0.0 and _blocks(b, a, e, r):
            return False
    return True


Room = tuple[float, float, float, float]      # x_min, x_max, y_min, y_max (world, metres)


def plan(start: Point, goal: Point, boxes: Sequence[_Box], room: Room | None = None
         ) -> list[Point] | None:
    """Shortest visibility-graph route ``[corner, ..., goal]`` (the start left out) from
    ``start`` to ``goal`` around ``boxes``, through corners inside ``room``; ``[goal]`` when
    the straight line is free, None when no route exists."""
    if _free(boxes, start, goal, (start, goal)):
        return [goal]
    nodes: list[Point] = [start, goal]
    for b in boxes:
        for q in b.corners():
            if room is not None and not (room[0] <= q[0] <= room[1]
                                         and room[2] <= q[1] <= room[3]):
                continue
            qx, qy = q
            # a box whose far reach the node is outside of clears it (o.far): not measured
            if all(o.distance(qx, qy) >= o.r for o in boxes
                   if not (o.cx - o.far > qx or o.cx + o.far < qx
                           or o.cy - o.far > qy or o.cy + o.far < qy)):
                nodes.append(q)
    n = len(nodes)
    g = [math.inf] * n
    parent = [-1] * n
    g[0] = 0.0
    heap = [(math.dist(start, goal), 0)]
    closed = [False] * n
    while heap:
        _, i = heapq.heappop(heap)
        if closed[i]:
            continue
        if i == 1:
            out = []
            while i != 0:
                out.append(nodes[i])
                i = parent[i]
            return out[::-1]
        closed[i] = True
        a = nodes[i]
        for j in range(1, n):
            if closed[j]:
                continue
            e = nodes[j]
            cost = g[i] + math.dist(a, e)
            if cost >= g[j]:
                continue
            ends = ((a,) if i == 0 else ()) + ((e,) if j == 1 else ())
            if not _free(boxes, a, e, ends):
                continue
            g[j], parent[j] = cost, i
            heapq.heappush(heap, (cost + math.dist(e, goal), j))
    return None


def fence_room(fence: GeofenceParams) -> Room | None:
    """Where a route's corners may be: inside the fence, clear of its soft walls (None when
    the fence is off)."""
    if not fence.enabled:
        return None
    m = fence.margin_m
    return (fence.x_min_m + m, fence.x_max_m - m, fence.y_min_m + m, fence.y_max_m - m)


def crosses_ahead(start: Point, route: Sequence[Point], obstacles: Sequence[Obstacle],
                  moving_min_mps: float) -> bool:
    """Does the polyline ``start, *route`` cross the line a moving obstacle walks along
    ahead of it (where it is going, not behind it)? A route round the front of a walker's
    sweep races the walker: the sweep moves on with it."""
    pts = [start, *route]
    for ob in obstacles:
        vx, vy = ob.v_w_mps
        if math.hypot(vx, vy) < moving_min_mps:
            continue
        cx, cy = ob.c_w_m
        for a, e in zip(pts, pts[1:]):
            sa = (a[0] - cx) * vy - (a[1] - cy) * vx        # side of the walker's line
            se = (e[0] - cx) * vy - (e[1] - cy) * vx
            if (sa > 0.0) == (se > 0.0) or sa == se:
                continue
            k = sa / (sa - se)
            qx, qy = a[0] + k * (e[0] - a[0]), a[1] + k * (e[1] - a[1])
            if (qx - cx) * vx + (qy - cy) * vy > 0.0:
                return True
    return False


def shortcut(new: Sequence[Point], old: Sequence[Point]) -> bool:
    """Is ``new`` the route ``old`` with some of its corners left out (the same corners,
    in the same order, the same goal)? From where the drone is now a corner it has passed
    (or was pushed past) is no longer on the shortest way; the hysteresis is for two ways
    round an obstacle, not for this."""
    if not new or not old or new[-1] != old[-1] or len(new) > len(old):
        return False
    k = 0
    for q in old:
        if k < len(new) and new[k] == q:
            k += 1
    return k == len(new)


def route_length(start: Point, route: Sequence[Point]) -> float:
    pts = [start, *route]
    return sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))


class RouteFollower:
    """The route of the current leg and its next corner (see the module docstring)."""

    def __init__(self, params: RouteParams, room_w_m: Room | None = None) -> None:
        self.p = params
        self.room = room_w_m        # where corners may be (inside the fence's soft walls)
        self.route: list[Point] | None = None   # corners ahead, then the goal
        self._goal: Point | None = None
        self._t_plan_s = -math.inf
        self._t_wait_s: float | None = None
        self.plans = 0          # routes adopted (a new one, not a kept one)
        self.clear = False      # no route because the straight line to the goal is free

    def reset(self) -> None:
        self.route = None
        self._goal = None
        self._t_wait_s = None
        self.clear = False

    def force_replan(self) -> None:
        """Re-plan at the next update, without hysteresis (the progress monitor's call)."""
        self._t_plan_s = -math.inf
        self.route = None

    def update(self, t_s: float, p_w_m: Point, goal_w_m: Point,
               obstacles: Sequence[Obstacle]) -> Point | None:
        """The point to steer for (world frame, metres), or None to fly straight at the goal."""
        if goal_w_m != self._goal:
            self._goal = goal_w_m
            self.route = None
            self._t_plan_s = -math.inf
        if obstacles and t_s - self._t_plan_s >= self.p.replan_period_s:
            self._t_plan_s = t_s
            self.clear = False
            self._replan(t_s, p_w_m, goal_w_m, obstacles)
        elif not obstacles:
            self.route, self.clear = None, True
        route = self.route
        if route is None:
            return None
        while len(route) > 1 and math.dist(p_w_m, route[0]) < self.p.reach_m:
            route.pop(0)
        if len(route) == 1:         # only the goal is left: the straight line is free
            self.route, self.clear = None, True
            return None
        return route[0]

    @property
    def waiting(self) -> bool:
        """The route being flown has a walker's sweep across it: hold, let it pass."""
        return self._t_wait_s is not None

    def _replan(self, t_s: float, start: Point, goal: Point, obstacles: Sequence[Obstacle]
                ) -> None:
        p = self.p
        wide = planning_boxes(obstacles, p, p.clearance_m)
        new = plan(start, goal, wide, self.room)
        if new is not None and len(new) == 1:
            self.route, self._t_wait_s = None, None     # the straight line is free
            self.clear = True
            return
        narrow = planning_boxes(obstacles, p, p.clearance_min_m)
        # the narrow route is no shorter than the straight line: when that is not
        # NARROW_GAIN of the wide route, the narrow one cannot win and is not planned
        if new is None or math.dist(start, goal) < NARROW_GAIN * route_length(start, new):
            alt = plan(start, goal, narrow, self.room)
            if alt is not None and (new is None or route_length(start, alt)
                                    < NARROW_GAIN * route_length(start, new)):
                new = alt
        if new is None:                 # boxed in: keep the route while it is free
            self.route = self._still_free(start, narrow)
            return
        if len(new) == 1:               # straight, close by: the field bends it
            self.route, self.clear = None, True
            return
        old = self.route
        if old is not None:
            if self._still_free(start, narrow) is not None:
                self._t_wait_s = None
                if new == old:
                    return
                if not shortcut(new, old) and \
                        route_length(start, new) > route_length(start, old) - p.switch_m:
                    return
            elif (self._still_free(start, self._still_boxes(obstacles)) is not None
                  and (route_length(start, new) > DETOUR_MAX * route_length(start, old)
                       or crosses_ahead(start, new, obstacles, p.moving_min_mps))):
                # only a walker's sweep is across it and the way clear of the sweep is much
                # longer or races the walker across its path: wait for the walker to pass,
                # at most WAIT_MAX_S
                if self._t_wait_s is None:
                    self._t_wait_s = t_s
                if t_s - self._t_wait_s < WAIT_MAX_S:
                    return
        self._t_wait_s = None
        self.route = new
        self.plans += 1

    def _still_boxes(self, obstacles: Sequence[Obstacle]) -> list[_Box]:
        """The still obstacles' boxes at ``clearance_min_m``."""
        p = self.p
        slow = p.moving_min_mps * p.moving_min_mps
        still = [o for o in obstacles if o.v_w_mps[0] ** 2 + o.v_w_mps[1] ** 2 < slow]
        return planning_boxes(still, p, p.clearance_min_m)

    def _still_free(self, start: Point, boxes: Sequence[_Box] | None) -> list[Point] | None:
        """The route being flown, if every leg of it is still free of ``boxes``."""
        old = self.route
        if old is None or boxes is None:
            return None
        pts = [start, *old]
        for k, (a, e) in enumerate(zip(pts, pts[1:])):
            ends = ((a,) if k == 0 else ()) + ((e,) if k == len(old) - 1 else ())
            if not _free(boxes, a, e, ends):
                return None
        return old
