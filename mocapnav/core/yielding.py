"""Yielding to walkers along the way: a speed limit on the path ahead from each walker's
predicted comings and goings across it (planning in space and time along the path; pure,
deterministic, time passed in; world frame, metres, seconds).

Stepping aside from a walker that crosses the way costs path; slowing down or waiting so that
it passes first costs none. The path ahead is the polyline from the drone through the route's
corners to the goal (``s``: arc length along it from the drone, up to ``lookahead_m``).

**A walker's lane.** Walker ``j`` (centre ``c``, velocity ``v``, ``e = v / |v|``, ``n`` its
left) walks along its line. With ``a_j``, ``b_j`` its box's half extents across and along
its path, ``W = a_j + hull + clear`` and ``L = b_j + hull + clear``, the drone at ``q`` is
clear of it when ``|(q - c) . n| >= W`` (outside its lane) or ``|(q - c) . e - x_j(t)| >= L``
(``x_j(t)``: where the walker may be along its line at time ``t``, an interval; the box
grown by a disc). The nominal place ``x0(t)`` walks on at ``|v|`` and turns round at the
track's turns (:mod:`mocapnav.core.tracks`): the one before the latest (the end it walks to;
at once when it has walked past it) and then the latest (the end it walks away from): a
walker pacing to and fro is predicted back. The interval is where it may be as well::

    x_j(t) = [x0(t) - sigma t, x0(t) + sigma t]        sigma: the track's v_spread_mps
    no turn ahead seen:  its low end  min(x0(t), max(-|v| t, behind)) - sigma t

so a walker whose velocity changed lately (turning round, stopping, starting) takes more
room the farther ahead, and one whose turn that way is unseen may turn round at once and
walk back (until its turn is seen: the drone does not enter its lane behind it).

**Backing out, going on.** Inside a crossing whose way ahead is not clear, the drone backs
straight out (opposite the way ahead, at ``V``, a negative limit) when that is clear of the
walkers; else it goes on at full speed when the way ahead out of the lanes is clear with
``GO_ON_CLEAR_M`` of clearance and no margin (the lanes narrowed to ``a_j + hull +
GO_ON_CLEAR_M``, no walk added): a drone that flew the crossing a little slower than
planned is still ahead of the walker coming up behind it, and a sideways move from inside
the lane (the threats') would take it across the walker's way.

**The crossing.** The stretch ``[s_in, s_out]`` of the path inside any walker's lane, lanes
less than ``GAP_M`` apart along the path taken as one (the drone could not wait between
them). The drone flies on at the controller's speed ``V`` (at most the field's output bound)
to the lane's edge, arriving at ``ta = s_in / V``, and crosses at ``V`` from a start ``T >=
ta``; ``T`` is the first of ``ta, ta + STEP_S, ...`` up to ``HORIZON_S`` for which every point
of the crossing, sampled every ``SAMPLE_S``, is clear of every walker at its time and at that
time plus ``LAG_S`` (the drone there late: it speeds up from a wait), each ``L`` grown by the
walker's walk in ``margin_s`` and half a sample::

    T = ta:   on at full speed (it is across first, or the walker has gone)
    T > ta:   the speed along the path is at most  s_in / (T - now)   (0 at the lane's edge)
    none:     wait at the lane's edge (0), looked at again at the next plan

``T`` is searched every ``PLAN_S`` (and when the walkers crossed change) and kept as a time,
so the limit between plans follows the drone's progress. Inside a lane the drone goes on at
full speed (it cannot wait there), unless it was waiting for that walker and drifted in: it
holds. A walker heading at a drone inside its lane is the threats' (the sideways move of
:func:`mocapnav.core.avoidance.threats`), and so is a goal inside a lane: no waiting there.

**Out of the way.** A walker whose lane neither the drone is in nor its way ahead (up to
``lookahead_m``) enters passes the drone by the lane's clearance or more while the drone
keeps to its way (:attr:`YieldOutput.clear`; checked every frame): the field weighs it as a
walker the plan keeps clear of. A walker passing 0.3-0.45 m beside a drone holding a waypoint
pushed it off by its predicted closest approach (0.2-0.3 m, flown out and back: most of what
a walker cost the crowded layouts' paths); one whose lane the drone is in, or whose lane
holds the drone's goal, is the threats' (above), as before.

**Failed crossings.** A crossing begun at full speed and then held back again (a wait or
backing out) before it was done has failed; :attr:`Yielder.failed` counts them on the way to
the current goal (the field steps round the walkers after a few: a way along a walker's lane
may never have a window).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from mocapnav.core.types import Obstacle

GAP_M = 0.3         # lanes nearer than this along the path are one crossing
SPEED_MIN_MPS = 0.15  # the speed assumed along the path when the controller asks for less
HORIZON_S = 12.0    # the latest start of a crossing looked for
STEP_S = 0.25       # between the starts tried
SAMPLE_S = 0.2      # between the crossing's points checked
PLAN_S = 0.25       # between searches for the start
HOLD_SHORT_M = 0.1  # a wait aims to arrive this far short of the lane
LAG_S = 0.5         # the drone is where the plan has it about this much later (it speeds up
#                     from a wait, and flies a little under the speed asked for)
GO_ON_CLEAR_M = 0.05  # inside a crossing: going on is judged with this clearance, no margin

Point = tuple[float, float]


@dataclass(frozen=True, slots=True)
class Lane:
    """A walker's lane (module docstring): its line (``c``, ``e``, ``n``), half widths ``w``
    (across) and ``half`` (along, m), speed (m/s), its turns along ``e`` ahead (> 0) and
    behind (< 0) (None: unknown), and the path's stretch in it (arc lengths, m)."""

    name: str
    c: Point
    e: Point
    n: Point
    w: float
    half: float
    speed: float
    ahead: float | None
    behind: float | None
    s_in_m: float
    s_out_m: float
    r: float = 0.0          # hull + clear: the lane is the box grown by it
    spread: float = 0.0     # the track's v_spread_mps: the interval widens by it per second

    def along_at(self, t_s: float) -> float:
        """Where the walker is along ``e`` at ``t_s`` from now (m from where it is)."""
        v, a, b = self.speed, self.ahead, self.behind
        if a is None:
            return v * t_s
        t1 = a / v
        if t_s <= t1:
            return v * t_s
        if b is None:
            return a - v * (t_s - t1)
        leg = (a - b) / v
        r = (t_s - t1) % (2.0 * leg)
        return a - v * r if r <= leg else b + v * (r - leg)

    def along_range(self, t_s: float) -> tuple[float, float]:
        """Where the walker may be along ``e`` at ``t_s`` from now: (low, high), m from where
        it is (module docstring)."""
        x = self.along_at(t_s)
        lo = x
        if self.ahead is None:        # it may turn round at once
            back = -self.speed * t_s
            lo = min(x, back if self.behind is None else max(back, self.behind))
        w = self.spread * t_s
        return lo - w, x + w


def lane(p: Point, path: Sequence[Point], ob: Obstacle, hull_m: float, clear_m: float,
         lookahead_m: float) -> Lane | None:
    """Moving ``ob``'s lane and the stretch of the polyline ``p, *path`` in it (the first
    entry to the last exit within ``lookahead_m``); None when the path stays out of it."""
    vx, vy = ob.v_w_mps
    speed = math.hypot(vx, vy)
    if speed == 0.0:
        return None
    ex, ey = vx / speed, vy / speed
    nx, ny = -ey, ex
    a = ob.yaw_w_rad - math.atan2(ey, ex)
    hx, hy = 0.5 * ob.size_m[0], 0.5 * ob.size_m[1]
    ca, sa = abs(math.cos(a)), abs(math.sin(a))
    w = hx * sa + hy * ca + hull_m + clear_m
    cx, cy = ob.c_w_m
    s0 = 0.0
    s_in, s_out = math.inf, -math.inf
    prev = p
    for q in path:
        seg = math.dist(prev, q)
        if seg > 0.0:
            ya = (prev[0] - cx) * nx + (prev[1] - cy) * ny
            yb = (q[0] - cx) * nx + (q[1] - cy) * ny
            if yb == ya:
                lo, hi = (0.0, 1.0) if abs(ya) < w else (1.0, 0.0)
            else:
                u1, u2 = (-w - ya) / (yb - ya), (w - ya) / (yb - ya)
                lo, hi = max(0.0, min(u1, u2)), min(1.0, max(u1, u2))
            if lo < hi:
                s_in, s_out = min(s_in, s0 + lo * seg), max(s_out, s0 + hi * seg)
        s0 += seg
        prev = q
        if s0 >= lookahead_m:
            break
    if s_in > s_out:
        return None
    # the track's latest turn is the end it walks away from, the one before it the end it
    # walks to (past it already: it turns now)
    along = [(q[0] - cx) * ex + (q[1] - cy) * ey for q in ob.turns_w_m[:2]]
    behind = along[0] if along else None
    ahead = max(along[1], 1e-3) if len(along) > 1 else None
    if behind is not None and ahead is not None and behind >= ahead:
        behind = None
    half = hx * ca + hy * sa + hull_m + clear_m
    return Lane(ob.name, (cx, cy), (ex, ey), (nx, ny), w,
                half, speed, ahead,
                min(behind, -1e-3) if behind is not None else None, s_in, s_out,
                hull_m + clear_m, ob.v_spread_mps)


def outside_lane(p: Point, ob: Obstacle, hull_m: float, clear_m: float) -> bool:
    """Is ``p`` outside moving ``ob``'s lane (``|(p - c) . n| >= W``, the lane of
    :func:`lane`)?"""
    vx, vy = ob.v_w_mps
    speed = math.hypot(vx, vy)
    if speed == 0.0:
        return False
    ex, ey = vx / speed, vy / speed
    a = ob.yaw_w_rad - math.atan2(ey, ex)
    w = 0.5 * ob.size_m[0] * abs(math.sin(a)) + 0.5 * ob.size_m[1] * abs(math.cos(a)) \
        + hull_m + clear_m
    return abs(-(p[0] - ob.c_w_m[0]) * ey + (p[1] - ob.c_w_m[1]) * ex) >= w


def first_crossing(lanes: Sequence[Lane]) -> list[Lane]:
    """The lanes of the first crossing along the path (those less than ``GAP_M`` apart)."""
    out: list[Lane] = []
    end = -math.inf
    for ln in sorted(lanes, key=lambda ln: (ln.s_in_m, ln.name)):
        if out and ln.s_in_m > end + GAP_M:
            break
        out.append(ln)
        end = max(end, ln.s_out_m)
    return out


def _points(p: Point, path: Sequence[Point], s_from: float, s_to: float, ds: float
            ) -> list[Point]:
    """Points of the polyline ``p, *path`` every ``ds`` from arc length ``s_from`` to
    ``s_to`` (both ends included)."""
    out: list[Point] = []
    want = s_from
    s0 = 0.0
    prev = p
    for q in path:
        seg = math.dist(prev, q)
        while seg > 0.0 and want <= s0 + seg and want <= s_to + 1e-9:
            k = (want - s0) / seg
            out.append((prev[0] + k * (q[0] - prev[0]), prev[1] + k * (q[1] - prev[1])))
            want += ds
        s0 += seg
        prev = q
        if want > s_to + 1e-9:
            break
    return out


def crossing_start(p: Point, path: Sequence[Point], lanes: Sequence[Lane], speed_mps: float,
                   margin_s: float) -> tuple[float, float, float | None]:
    """(s_in, ta, T) of the first crossing: the arc length of its entry, when the drone
    arrives there at ``speed_mps`` and the first clear start (s from now; None: none within
    the horizon)."""
    s_in = max(0.0, min(ln.s_in_m for ln in lanes))
    s_out = max(ln.s_out_m for ln in lanes)
    ta = s_in / speed_mps
    rel = _in_lanes(_points(p, path, s_in, s_out, speed_mps * SAMPLE_S), lanes, margin_s)
    start = ta
    while start <= ta + HORIZON_S:
        if _clear(rel, start) and _clear(rel, start + LAG_S):
            return s_in, ta, start
        start += STEP_S
    return s_in, ta, None


def _in_lanes(pts: Sequence[Point], lanes: Sequence[Lane], margin_s: float
              ) -> list[tuple[Lane, float, float, float]]:
    """Per point ``k`` (reached ``k SAMPLE_S`` after the first) inside a lane: the lane, that
    time, the point's place along the walker's line, how far it is outside the box's side
    (``|y| - a``, m) and the box's half length grown by the walker's walk in ``margin_s`` and
    half a sample."""
    rel = []
    for ln in lanes:
        cx, cy = ln.c
        grow = ln.half - ln.r + ln.speed * (margin_s + 0.5 * SAMPLE_S)
        for k, q in enumerate(pts):
            dx, dy = q[0] - cx, q[1] - cy
            y = abs(dx * ln.n[0] + dy * ln.n[1])
            if y < ln.w:
                rel.append((ln, k * SAMPLE_S, dx * ln.e[0] + dy * ln.e[1],
                            max(0.0, y - (ln.w - ln.r)), grow))
    return rel


def _clear(rel: Sequence[tuple[Lane, float, float, float, float]], start: float) -> bool:
    """Every point clear of its walker's (grown) box by the lane's ``r`` at its time (the
    box grown by a disc: rounded at the corners)."""
    for ln, u, x, side, grow in rel:
        lo, hi = ln.along_range(start + u)
        along = max(lo - x, x - hi, 0.0) - grow
        if along < ln.r and (along <= 0.0 or math.hypot(along, side) < ln.r):
            return False
    return True


def back_out_clear(p: Point, path: Sequence[Point], lanes: Sequence[Lane], speed_mps: float,
                   margin_s: float) -> bool:
    """Inside a crossing: is backing straight out (opposite the way ahead, at
    ``speed_mps``, until out of every lane of it) clear of the walkers now?"""
    ux, uy = path[0][0] - p[0], path[0][1] - p[1]
    n = math.hypot(ux, uy)
    if n == 0.0:
        return False
    ux, uy = -ux / n, -uy / n
    back = 0.0
    for ln in lanes:
        y0 = (p[0] - ln.c[0]) * ln.n[0] + (p[1] - ln.c[1]) * ln.n[1]
        rate = ux * ln.n[0] + uy * ln.n[1]
        if abs(y0) >= ln.w:
            continue
        if abs(rate) < 0.2:
            return False                    # along the lane: no quick way out backward
        back = max(back, ((ln.w if rate > 0 else -ln.w) - y0) / rate)
    ds = speed_mps * SAMPLE_S
    pts = [(p[0] + ux * k * ds, p[1] + uy * k * ds) for k in range(int(back / ds) + 2)]
    rel = _in_lanes(pts, lanes, margin_s)
    return _clear(rel, 0.0) and _clear(rel, LAG_S)


@dataclass(frozen=True, slots=True)
class YieldOutput:
    """The speed limit along the path (m/s; None: none) and the walkers the plan keeps clear
    of: waited for outside their lanes, or crossed ahead of at full speed (they pass the
    drone by the lane's clearance if it flies the plan)."""

    limit_mps: float | None
    planned: frozenset[str] = frozenset()
    clear: frozenset[str] = frozenset()     # walkers whose lanes the drone and its way ahead
    #                                         stay out of (module docstring, "Out of the way")


NO_YIELD = YieldOutput(None)


class Yielder:
    """Stateful for the crossing's start (kept as a time between plans); one per drone."""

    def __init__(self, hull_m: float, clear_m: float, margin_s: float, lookahead_m: float,
                 moving_min_mps: float, speed_max_mps: float = math.inf) -> None:
        """``speed_max_mps``: the fastest the field lets the drone fly (its output bound)."""
        self.hull_m, self.clear_m = hull_m, clear_m
        self.speed_max_mps = speed_max_mps
        self.margin_s, self.lookahead_m = margin_s, lookahead_m
        self.moving_min_mps = moving_min_mps
        self._names: frozenset[str] = frozenset()
        self._t_plan_s = -math.inf
        self._start_s: float | None = None      # absolute; None: no clear start found
        self._waiting: frozenset[str] = frozenset()
        self.yields = 0      # crossings waited for
        self.failed = 0      # crossings begun at full speed and then held back again (a
        #                      wait or backing out), on the way to the current goal
        self._goal: Point | None = None
        self._free: frozenset[str] = frozenset()   # the crossing flown at full speed
        self._clear: frozenset[str] = frozenset()  # walkers out of the way (YieldOutput)

    def reset(self) -> None:
        self._names, self._t_plan_s, self._waiting = frozenset(), -math.inf, frozenset()

    def update(self, t_s: float, p: Point, path: Sequence[Point],
               obstacles: Sequence[Obstacle], speed_mps: float, still: bool = False
               ) -> YieldOutput:
        """The limit for the drone at ``p`` flying ``path`` (corners, then the goal) at
        ``speed_mps``. ``still``: the caller knows every box's velocity to be exactly zero
        (with ``moving_min_mps`` > 0): no walker, so no lane and none out of the way; the
        answer (NO_YIELD) and the state left are those of the full update, without its pass
        over the boxes."""
        if path[-1] != self._goal:
            self._goal, self.failed, self._free = path[-1], 0, frozenset()
        if still and self.moving_min_mps > 0.0:
            self._clear = frozenset()
            self.reset()
            self._free = NO_YIELD.planned
            return NO_YIELD
        out = self._update(t_s, p, path, obstacles, speed_mps)
        if self._clear:
            out = YieldOutput(out.limit_mps, out.planned, self._clear)
        if out.limit_mps is None:
            self._free = out.planned
        else:
            if self._free & self._names:
                self.failed += 1
            self._free = frozenset()
        return out

    def _update(self, t_s: float, p: Point, path: Sequence[Point],
                obstacles: Sequence[Obstacle], speed_mps: float) -> YieldOutput:
        slow = self.moving_min_mps * self.moving_min_mps
        lanes = []
        clear: list[str] = []
        for ob in obstacles:
            if ob.v_w_mps[0] ** 2 + ob.v_w_mps[1] ** 2 < slow:
                continue
            ln = lane(p, path, ob, self.hull_m, self.clear_m, self.lookahead_m)
            if ln is not None:
                lanes.append(ln)
            elif outside_lane(p, ob, self.hull_m, self.clear_m):
                clear.append(ob.name)
        self._clear = frozenset(clear)
        if not lanes:
            self.reset()
            return NO_YIELD
        first = first_crossing(lanes)
        g = path[-1]
        if any(abs((g[0] - ln.c[0]) * ln.n[0] + (g[1] - ln.c[1]) * ln.n[1]) < ln.w
               for ln in first):
            # the goal is in the lane: the drone would stay in the walker's way there; the
            # threats' sideways move is for that (a hovering drone yields)
            self.reset()
            return NO_YIELD
        names = frozenset(ln.name for ln in first)
        v = max(min(speed_mps, self.speed_max_mps), SPEED_MIN_MPS)
        s_in = max(0.0, min(ln.s_in_m for ln in first))
        if names != self._names or t_s - self._t_plan_s >= PLAN_S:
            _, ta, start = crossing_start(p, path, first, v, self.margin_s)
            self._names, self._t_plan_s = names, t_s
            # kept as a time; -inf: clear at full speed now
            self._start_s = None if start is None else (
                -math.inf if start <= ta else t_s + start)
        start_s = self._start_s
        if start_s is not None and start_s - t_s <= s_in / v:
            self._waiting = frozenset()
            return YieldOutput(None, names)       # on at full speed
        if s_in <= 0.0:
            # inside the lane and not clear ahead: back out if that is clear, else on, unless
            # this was a wait and the drone drifted in (hold)
            if names & self._waiting:
                return YieldOutput(0.0)
            if back_out_clear(p, path, first, v, self.margin_s):
                return YieldOutput(-v, names)
            if self._go_on_clear(p, path, obstacles, names, v):
                return YieldOutput(None, names)
            return NO_YIELD
        if not self._waiting:
            self.yields += 1
        self._waiting = names
        limit = 0.0 if start_s is None else max(0.0, s_in - HOLD_SHORT_M) / max(
            start_s - t_s, 1e-6)
        return YieldOutput(min(limit, v), names)

    def _go_on_clear(self, p: Point, path: Sequence[Point], obstacles: Sequence[Obstacle],
                     names: frozenset[str], v: float) -> bool:
        """Inside a crossing: is going on at ``v`` out of its lanes, narrowed to
        ``GO_ON_CLEAR_M`` of clearance, clear of the walkers now and ``LAG_S`` later, with no
        margin (module docstring)?"""
        narrow = [ln for ob in obstacles if ob.name in names
                  for ln in (lane(p, path, ob, self.hull_m, GO_ON_CLEAR_M,
                                  self.lookahead_m),) if ln is not None]
        if not narrow:
            return True
        s_out = max(ln.s_out_m for ln in narrow)
        rel = _in_lanes(_points(p, path, 0.0, s_out, v * SAMPLE_S), narrow, 0.0)
        return _clear(rel, 0.0) and _clear(rel, LAG_S)
