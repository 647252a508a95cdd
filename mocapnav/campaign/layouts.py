"""Generated obstacle layouts around a mission's path, each written as a mission file.

Layout ``i`` of a family is drawn from ``numpy.random.default_rng([layout_seed, i])`` alone,
so it does not depend on how many layouts are drawn or in which order. A layout is the base
mission's path (waypoints, start, occlusions, wind; its own obstacles are left out) with
``boxes`` static boxes whose centres lie
within ``near_m`` of the path (start, then the waypoints, in the plan), with probability
``walkers`` one walker crossing the path at right angles at a speed drawn from
``walker_speed_mps``, and, with ``yaw_change_deg``, a new heading at every waypoint after the
first. Nothing is placed within ``keepout_m`` of the start or a waypoint (footprint edge to
point, in the plan), boxes do not overlap one another or a walker's track, everything
stays inside the config's geofence less its margin, and the boxes leave a way from the start
through the waypoints with ``PASS_CLEARANCE_M`` of hull clearance (else they are drawn again).

That is the ``crowded`` family. The harder ones (``family``, drawn by campaign/families.py
with the same drawer):

- ``two_walkers``: the boxes and always two walkers, their tracks apart (box radius to box
  radius);
- ``stopping_walker``: the boxes and one walker that walks in from ``walker_reach_m`` aside
  and stops on the path for good (``stops``);
- ``narrow_gap``: a wall of ``boxes`` boxes (at least two) in a row across the path, face to
  face, with gaps of ``gap_m`` between them (each wider than the hull, ``2 hull_radius_m``;
  by default 0.9-1.2 m, the hull's 0.6 m and ``PASS_CLEARANCE_M`` each side with 0.1 m to
  spare), somewhere across the path within ``near_m``; no walker.

Every layout of these families is checked feasible: a path from the start through the
waypoints exists around the still boxes (a stopped walker where it stops) grown by the hull,
inside the fence less its margin (analysis/shortest.py); a draw that fails is drawn again.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from mocapnav.analysis.shortest import footprint, shortest_path_m
from mocapnav.config import Config
from mocapnav.errors import ConfigError
from mocapnav.mission import Mission

ATTEMPTS = 400   # draws per box or walker before the layout is declared impossible
FAMILIES = ("crowded", "two_walkers", "stopping_walker", "narrow_gap")
PASS_CLEARANCE_M = 0.10   # a layout leaves a way through its boxes with this hull clearance


@dataclass(frozen=True)
class LayoutOptions:
    """A family of layouts (metres, m/s, degrees; ranges inclusive)."""

    count: int
    seed: int = 0
    boxes: tuple[int, int] = (2, 5)
    box_size_m: tuple[float, float] = (0.4, 0.4)
    box_yaw_deg: tuple[float, float] = (0.0, 90.0)
    near_m: float = 0.8
    walkers: float = 0.6
    walker_speed_mps: tuple[float, float] = (0.2, 0.4)
    walker_reach_m: float = 1.2
    yaw_change_deg: tuple[float, float] = (0.0, 0.0)
    keepout_m: float = 0.6
    family: str = "crowded"
    gap_m: tuple[float, float] = (0.9, 1.2)     # narrow_gap: face to face between boxes

    def as_dict(self) -> dict:
        return {"count": self.count, "seed": self.seed, "boxes": list(self.boxes),
                "box_size_m": list(self.box_size_m), "box_yaw_deg": list(self.box_yaw_deg),
                "near_m": self.near_m, "walkers": self.walkers,
                "walker_speed_mps": list(self.walker_speed_mps),
                "walker_reach_m": self.walker_reach_m,
                "yaw_change_deg": list(self.yaw_change_deg), "keepout_m": self.keepout_m,
                "family": self.family, "gap_m": list(self.gap_m)}


@dataclass(frozen=True)
class Box:
    c_w_m: tuple[float, float]
    side_m: float
    yaw_deg: float

    @property
    def radius_m(self) -> float:
        """Half the diagonal: no part of the box is farther from its centre."""
        return self.side_m * math.sqrt(0.5)


@dataclass(frozen=True)
class Walker:
    a_w_m: tuple[float, float]
    b_w_m: tuple[float, float]
    side_m: float
    speed_mps: float
    stops: bool = False      # from a to b once, then still at b


@dataclass(frozen=True)
class Layout:
    index: int
    boxes: tuple[Box, ...]
    walkers: tuple[Walker, ...]
    yaw_deg: tuple[float | None, ...]   # per waypoint: the heading to hold


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    n2 = float(ab @ ab)
    t = 0.0 if n2 == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / n2))
    return float(np.linalg.norm(p - (a + t * ab)))


def _box_point_dist(box: Box, p: np.ndarray) -> float:
    """Distance from ``p`` to the box footprint (0 inside)."""
    c, s = math.cos(math.radians(box.yaw_deg)), math.sin(math.radians(box.yaw_deg))
    d = p - np.array(box.c_w_m)
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
    out = np.maximum(np.abs(local) - box.side_m / 2.0, 0.0)
    return float(np.linalg.norm(out))


def _round(x: float) -> float:
    return round(float(x), 3) + 0.0


class _Drawer:
    def __init__(self, mission: Mission, cfg: Config, opts: LayoutOptions) -> None:
        self.opts = opts
        # a box may come no nearer a point the drone holds than its hull: the mission loader
        # refuses a start or waypoint whose hull overlaps a static obstacle
        self.box_keepout_m = max(opts.keepout_m, cfg.avoidance.hull_radius_m)
        self.hull_m = cfg.avoidance.hull_radius_m
        pts = [mission.start_p_w_m[:2]] + [w.p_w_m[:2] for w in mission.waypoints]
        self.keep = [np.array(p, float) for p in pts]
        self.legs = [(np.array(a, float), np.array(b, float)) for a, b in zip(pts, pts[1:])
                     if math.dist(a, b) > 1e-6]
        g = cfg.geofence
        inset = g.margin_m if g.enabled else 0.0
        self.lo = np.array([g.x_min_m + inset, g.y_min_m + inset])
        self.hi = np.array([g.x_max_m - inset, g.y_max_m - inset])
        if not g.enabled:
            span = max(4.0, *(float(np.max(np.abs(p))) + 2.0 for p in self.keep))
            self.lo, self.hi = np.array([-span, -span]), np.array([span, span])

    def on_path(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A point of the path (uniform along its plan length) and the unit normal there."""
        if not self.legs:
            return self.keep[-1], np.array([0.0, 1.0])
        lengths = np.array([np.linalg.norm(b - a) for a, b in self.legs])
        i = int(rng.choice(len(self.legs), p=lengths / lengths.sum()))
        a, b = self.legs[i]
        u = (b - a) / lengths[i]
        return a + rng.uniform(0.0, 1.0) * (b - a), np.array([-u[1], u[0]])

    def passable(self, boxes: Sequence[Box]) -> bool:
        """Is there a way from the start through the waypoints around ``boxes`` that keeps
        the hull ``PASS_CLEARANCE_M`` clear (boxes of unbounded height, in the plan)? The
        issue's targets ask every run for that clearance: a layout without such a way (a
        gap narrower than the hull, boxes closing the path) no drone could fly."""
        polys = [footprint(b.c_w_m, (b.side_m, b.side_m), math.radians(b.yaw_deg),
                           self.hull_m + PASS_CLEARANCE_M) for b in boxes]
        pts = [(float(k[0]), float(k[1]), 0.0) for k in self.keep]
        return math.isfinite(shortest_path_m(pts, polys))

    def inside(self, p: np.ndarray, radius_m: float) -> bool:
        return bool(np.all(p - radius_m >= self.lo) and np.all(p + radius_m <= self.hi))

    def walker(self, rng: np.random.Generator) -> Walker:
        o = self.opts
        side = float(rng.uniform(*o.box_size_m))
        speed = float(rng.uniform(*o.walker_speed_mps))
        for _ in range(ATTEMPTS):
            p, n = self.on_path(rng)
            a, b = p - o.walker_reach_m * n, p + o.walker_reach_m * n
            if rng.uniform() < 0.5:
                a, b = b, a
            r = side * math.sqrt(0.5)
            if not (self.inside(a, r) and self.inside(b, r)):
                continue
            if all(_seg_dist(k, a, b) - r >= o.keepout_m for k in self.keep):
                return Walker((_round(a[0]), _round(a[1])), (_round(b[0]), _round(b[1])),
                              _round(side), _round(speed))
        raise ConfigError(f"--layouts: no walker track of {2 * o.walker_reach_m:g} m across "
                          f"the path keeps {o.keepout_m:g} m from the start and the waypoints "
                          f"inside the geofence (lower --keepout-m or --walker-reach-m)")

    def box(self, rng: np.random.Generator, placed: list[Box],
            walkers: Sequence[Walker]) -> Box:
        o = self.opts
        for _ in range(ATTEMPTS):
            side = float(rng.uniform(*o.box_size_m))
            yaw = float(rng.uniform(*o.box_yaw_deg))
            p, n = self.on_path(rng)
            c = p + rng.uniform(-o.near_m, o.near_m) * n
            box = Box((_round(c[0]), _round(c[1])), _round(side), _round(yaw))
            cc = np.array(box.c_w_m)
            if not self.inside(cc, box.radius_m):
                continue
            if any(_box_point_dist(box, k) < self.box_keepout_m for k in self.keep):
                continue
            if any(math.dist(box.c_w_m, q.c_w_m) < box.radius_m + q.radius_m for q in placed):
                continue
            if any(_seg_dist(cc, np.array(w.a_w_m), np.array(w.b_w_m))
                   < box.radius_m + w.side_m * math.sqrt(0.5) for w in walkers):
                continue
            return box
        n = len(placed) + 1
        raise ConfigError(f"--layouts: cannot place {n} box{'es' if n > 1 else ''} within "
                          f"{o.near_m:g} m of the path, {o.keepout_m:g} m from the start and "
                          f"the waypoints, apart and inside the geofence (lower --boxes, "
                          f"--box-size-m or --keepout-m, or raise --near-m)")


def generate(mission: Mission, cfg: Config, opts: LayoutOptions, index: int) -> Layout:
    """Layout ``index`` of the crowded family ``opts`` around ``mission`` (deterministic;
    campaign/families.py draws the others)."""
    rng = np.random.default_rng([opts.seed, index])
    d = _Drawer(mission, cfg, opts)
    walkers = (d.walker(rng),) if rng.uniform() < opts.walkers else ()
    n = int(rng.integers(opts.boxes[0], opts.boxes[1] + 1))
    for _ in range(ATTEMPTS):
        boxes: list[Box] = []
        for _ in range(n):
            boxes.append(d.box(rng, boxes, walkers))
        if d.passable(boxes):
            break
    else:
        raise ConfigError(f"--layouts: no draw of {n} boxes leaves a way along the path with "
                          f"{PASS_CLEARANCE_M:g} m of clearance (lower --boxes)")
    return Layout(index, tuple(boxes), walkers, headings(mission, opts, rng))


def headings(mission: Mission, opts: LayoutOptions, rng: np.random.Generator
             ) -> tuple[float | None, ...]:
    """Per waypoint the heading to hold (degrees; None: the mission's), turned at each
    waypoint after the first by ``yaw_change_deg`` either way."""
    yaws: list[float | None] = [None if w.yaw_w_rad is None else math.degrees(w.yaw_w_rad)
                                for w in mission.waypoints]
    if opts.yaw_change_deg[1] > 0.0:
        heading = math.degrees(mission.start_yaw_w_rad)
        for i in range(len(yaws)):
            if i > 0:
                turn = float(rng.uniform(*opts.yaw_change_deg)) * (1 if rng.uniform() < 0.5
                                                                   else -1)
                heading = (heading + turn + 180.0) % 360.0 - 180.0
                yaws[i] = _round(heading)
            elif yaws[i] is not None:
                heading = yaws[i]
    return tuple(yaws)


def document(mission: Mission, layout: Layout, name: str) -> dict:
    """The mission file of ``layout``: ``mission``'s path with the layout's obstacles (in
    place of the mission's own) and headings."""
    wps = []
    for w, yaw in zip(mission.waypoints, layout.yaw_deg):
        d = {"x_m": w.p_w_m[0], "y_m": w.p_w_m[1], "z_m": w.p_w_m[2]}
        if yaw is not None:
            d["yaw_deg"] = yaw
        if w.hold_s:
            d["hold_s"] = w.hold_s
        wps.append(d)
    obstacles: list[dict] = []
    for k, b in enumerate(layout.boxes):
        obstacles.append({"name": f"box{k + 1}", "size_m": [b.side_m, b.side_m],
                          "x_m": b.c_w_m[0], "y_m": b.c_w_m[1], "yaw_deg": b.yaw_deg})
    for k, w in enumerate(layout.walkers):
        obstacles.append({"name": f"walker{k + 1}", "size_m": [w.side_m] * 2,
                          "path_m": [list(w.a_w_m), list(w.b_w_m)], "speed_mps": w.speed_mps,
                          **({"stops": True} if w.stops else {})})
    doc: dict = {"name": name, "waypoints": wps,
                 "tolerance": {"position_m": mission.tolerance.position_m,
                               "yaw_deg": math.degrees(mission.tolerance.yaw_rad)},
                 "on_finish": mission.on_finish.value}
    if mission.timeout_s is not None:
        doc["timeout_s"] = mission.timeout_s
    doc["obstacles"] = obstacles
    sx, sy, sz = mission.start_p_w_m
    sim: dict = {"start": {"x_m": sx, "y_m": sy, "z_m": sz,
                           "yaw_deg": math.degrees(mission.start_yaw_w_rad)}}
    if mission.occlusions:
        sim["occlusions"] = [{"start_s": o.start_s, "duration_s": o.duration_s, "mode": o.mode}
                             for o in mission.occlusions]
    wind = {k: v for k, v in (("sigma_mps", mission.wind.sigma_mps),
                              ("tau_s", mission.wind.tau_s)) if v is not None}
    if mission.wind.mean_mps != (0.0, 0.0):
        wind["mean_mps"] = list(mission.wind.mean_mps)
    if wind:
        sim["wind"] = wind
    doc["sim"] = sim
    return doc


def write(path: Path, doc: dict, comment: str) -> None:
    text = yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=100)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"# {comment}\n{text}", encoding="utf-8")
