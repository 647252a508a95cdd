"""The harder layout families beside ``crowded`` (campaign/layouts.py has the crowded one and
the drawer they share): two walkers, a walker stopping in the path, a wall with narrow gaps.

Layout ``i`` of a family is drawn from ``numpy.random.default_rng([layout_seed, i])`` alone,
as the crowded ones are. Each layout is checked feasible before it is returned: a path from
the start through the waypoints exists around every still box (a stopped walker where it
stops) grown by the hull radius and inside the fence less its margin and the hull (a wall
1 m thick beyond each side, :func:`feasible`); an infeasible draw is drawn again, up to
``ATTEMPTS`` times.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence

import numpy as np

from mocapnav.analysis.shortest import footprint, shortest_path_m
from mocapnav.campaign.layouts import (
    ATTEMPTS,
    FAMILIES,
    Box,
    Layout,
    LayoutOptions,
    Walker,
    _box_point_dist,
    _Drawer,
    _round,
    _seg_dist,
    headings,
)
from mocapnav.campaign.layouts import generate as generate_crowded
from mocapnav.config import Config
from mocapnav.errors import ConfigError
from mocapnav.mission import Mission

WALL_M = 1.0   # thickness of the fence's stand-in walls in the feasibility check


def generate(mission: Mission, cfg: Config, opts: LayoutOptions, index: int) -> Layout:
    """Layout ``index`` of ``opts.family`` around ``mission`` (deterministic)."""
    if opts.family == "crowded":
        return generate_crowded(mission, cfg, opts, index)
    if opts.family not in DRAW:
        raise ConfigError(f"--family: expected one of {', '.join(FAMILIES)}, got "
                          f"{opts.family!r}")
    rng = np.random.default_rng([opts.seed, index])
    d = _Drawer(mission, cfg, opts)
    hull = cfg.avoidance.hull_radius_m
    why: Counter[str] = Counter()   # each failed draw's reason
    for _ in range(ATTEMPTS):
        try:
            boxes, walkers = DRAW[opts.family](d, rng, opts, hull)
        except ConfigError as e:
            if opts.family == "narrow_gap" and opts.gap_m[0] <= 2.0 * hull:
                raise
            why[str(e).removeprefix("--layouts: ")] += 1
            continue
        if feasible(d, boxes, walkers, hull):
            return Layout(index, boxes, walkers, headings(mission, opts, rng))
        why["no path round the boxes (grown by the hull) from the start through the waypoints "
            "(lower --boxes, or widen --near-m or --gap-m)"] += 1
    reason, n = why.most_common(1)[0]
    raise ConfigError(f"--layouts: no feasible {opts.family} layout in {ATTEMPTS} draws; "
                      f"{n} of them: {reason}")


def feasible(d: _Drawer, boxes: Sequence[Box], walkers: Sequence[Walker], hull_m: float
             ) -> bool:
    """A path from the start through the waypoints clears every still box and stopped walker
    by the hull and stays inside the drawer's room (the fence less its margin) less the hull."""
    polys = [footprint(b.c_w_m, (b.side_m, b.side_m), math.radians(b.yaw_deg), hull_m)
             for b in boxes]
    polys += [footprint(w.b_w_m, (w.side_m, w.side_m), 0.0, hull_m) for w in walkers
              if w.stops]
    (x0, y0), (x1, y1) = d.lo, d.hi
    t = WALL_M + hull_m
    for c, size in ((((x0 + x1) / 2, y0 - t / 2 + hull_m), (x1 - x0 + 2 * t, t)),
                    (((x0 + x1) / 2, y1 + t / 2 - hull_m), (x1 - x0 + 2 * t, t)),
                    ((x0 - t / 2 + hull_m, (y0 + y1) / 2), (t, y1 - y0 + 2 * t)),
                    ((x1 + t / 2 - hull_m, (y0 + y1) / 2), (t, y1 - y0 + 2 * t))):
        polys.append(footprint(c, size, 0.0, 0.0))
    pts = [(float(p[0]), float(p[1]), 0.0) for p in d.keep]
    return math.isfinite(shortest_path_m(pts, polys))


def _boxes(d: _Drawer, rng: np.random.Generator, opts: LayoutOptions,
           walkers: Sequence[Walker]) -> tuple[Box, ...]:
    """``boxes`` boxes drawn as the crowded family draws them, as many as fit beside the
    walkers' tracks (at least one: else the draw starts again)."""
    n = int(rng.integers(opts.boxes[0], opts.boxes[1] + 1))
    boxes: list[Box] = []
    for _ in range(n):
        try:
            boxes.append(d.box(rng, boxes, walkers))
        except ConfigError:
            if not boxes:
                raise
            break
    return tuple(boxes)


def _two_walkers(d: _Drawer, rng: np.random.Generator, opts: LayoutOptions, hull_m: float
                 ) -> tuple[tuple[Box, ...], tuple[Walker, ...]]:
    first = d.walker(rng)
    for _ in range(ATTEMPTS):
        second = d.walker(rng)
        if _tracks_apart(first, second):
            walkers = (first, second)
            return _boxes(d, rng, opts, walkers), walkers
    raise ConfigError("--layouts: no second walker track clear of the first (lower "
                      "--walker-reach-m or --keepout-m)")


def _tracks_apart(a: Walker, b: Walker) -> bool:
    """The two tracks never bring the walkers' boxes together (radius plus radius)."""
    pa = [np.array(a.a_w_m), np.array(a.b_w_m)]
    pb = [np.array(b.a_w_m), np.array(b.b_w_m)]
    if _cross(pa, pb):
        return False
    gap = min(min(_seg_dist(p, *pb) for p in pa), min(_seg_dist(p, *pa) for p in pb))
    return gap >= (a.side_m + b.side_m) * math.sqrt(0.5)


def _cross(p: list[np.ndarray], q: list[np.ndarray]) -> bool:
    def side(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))

    return (side(p[0], p[1], q[0]) * side(p[0], p[1], q[1]) < 0
            and side(q[0], q[1], p[0]) * side(q[0], q[1], p[1]) < 0)


def _stopping_walker(d: _Drawer, rng: np.random.Generator, opts: LayoutOptions, hull_m: float
                     ) -> tuple[tuple[Box, ...], tuple[Walker, ...]]:
    side = float(rng.uniform(*opts.box_size_m))
    speed = float(rng.uniform(*opts.walker_speed_mps))
    r = side * math.sqrt(0.5)
    for _ in range(ATTEMPTS):
        p, n = d.on_path(rng)
        a = p + (opts.walker_reach_m if rng.uniform() < 0.5 else -opts.walker_reach_m) * n
        if not (d.inside(a, r) and d.inside(p, r)):
            continue
        stopped = Box((_round(p[0]), _round(p[1])), side, 0.0)
        # where it stops, the mission's points stay reachable (as for a box)
        if all(_seg_dist(k, a, p) - r >= opts.keepout_m for k in d.keep) and all(
                _box_point_dist(stopped, k) >= d.box_keepout_m for k in d.keep):
            w = Walker((_round(a[0]), _round(a[1])), (_round(p[0]), _round(p[1])),
                       _round(side), _round(speed), stops=True)
            return _boxes(d, rng, opts, (w,)), (w,)
    raise ConfigError(f"--layouts: no walker track into the path keeps {opts.keepout_m:g} m "
                      f"from the start and the waypoints inside the geofence (lower "
                      f"--keepout-m or --walker-reach-m)")


def _narrow_gap(d: _Drawer, rng: np.random.Generator, opts: LayoutOptions, hull_m: float
                ) -> tuple[tuple[Box, ...], tuple[Walker, ...]]:
    if opts.gap_m[0] <= 2.0 * hull_m:
        raise ConfigError(f"--gap-m: expected gaps wider than the hull (2 x "
                          f"avoidance.hull_radius_m = {2 * hull_m:g} m), got {opts.gap_m[0]:g}")
    n = max(2, int(rng.integers(opts.boxes[0], opts.boxes[1] + 1)))
    for _ in range(ATTEMPTS):
        side = float(rng.uniform(*opts.box_size_m))
        gaps = rng.uniform(*opts.gap_m, size=n - 1)
        p, nrm = d.on_path(rng)
        span = n * side + float(gaps.sum())
        # the wall's middle within near_m of the path, and the path crossing the wall
        off = float(rng.uniform(-1.0, 1.0)) * min(opts.near_m, span / 2.0 - side / 2.0)
        yaw = math.degrees(math.atan2(-nrm[0], nrm[1]))     # sides along the leg
        at = off - span / 2.0 + side / 2.0
        boxes = []
        for k in range(n):
            c = p + at * nrm
            boxes.append(Box((_round(c[0]), _round(c[1])), _round(side), _round(yaw)))
            if k < n - 1:
                at += side + float(gaps[k])
        if all(d.inside(np.array(b.c_w_m), b.radius_m) for b in boxes) and all(
                _box_point_dist(b, k) >= d.box_keepout_m for b in boxes for k in d.keep):
            return tuple(boxes), ()
    raise ConfigError(f"--layouts: cannot place a wall of {n} boxes across the path inside "
                      f"the geofence, {opts.keepout_m:g} m from the start and the waypoints "
                      f"(lower --boxes or --gap-m)")


DRAW = {"two_walkers": _two_walkers, "stopping_walker": _stopping_walker,
        "narrow_gap": _narrow_gap}


def draws_walkers(opts: LayoutOptions) -> bool:
    """Whether layouts of ``opts`` may hold a walker (narrow_gap never does; crowded with
    probability ``opts.walkers``)."""
    return opts.family != "narrow_gap" and (opts.family != "crowded" or opts.walkers > 0.0)
