"""Mission files: YAML (see docs/missions.md) or the thesis's navigation list.

A mission is refused before take-off with a :class:`ConfigError` naming the file, the key path
and what was expected. Degrees in the file become radians here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from mocapnav.config import Config, read_yaml
from mocapnav.core.checked import (
    DAY_S,
    LENGTH_MAX_M,
    PERIOD_MIN_S,
    ROOM_XY_M,
    ROOM_Z_M,
    SEED_MAX,
    SPEED_MAX_MPS,
    Checked,
    name_problem,
    num,
    valid,
)
from mocapnav.core.geofence import Geofence
from mocapnav.core.navigator import Tolerance, Waypoint, parse_navigation_list
from mocapnav.core.simparams import ObstacleSpec, Occlusion
from mocapnav.core.events import OnFinish
from mocapnav.errors import ConfigError
from mocapnav.files import read_text_file
from mocapnav.yaml_binding import Builder

NAV_LIST_SUFFIXES = (".txt", ".nav", ".list")


@dataclass(frozen=True, slots=True)
class WaypointSpec(Checked):
    """A waypoint as written (YAML, or a navigation list's line): the bounds of both."""

    x_m: float = num(..., ge=-ROOM_XY_M, le=ROOM_XY_M)
    y_m: float = num(..., ge=-ROOM_XY_M, le=ROOM_XY_M)
    z_m: float = num(..., ge=0, le=ROOM_Z_M)
    yaw_deg: float | None = None
    hold_s: float = num(0.0, ge=0, le=DAY_S)

    def waypoint(self) -> Waypoint:
        return Waypoint((self.x_m, self.y_m, self.z_m),
                        None if self.yaw_deg is None else math.radians(self.yaw_deg), self.hold_s)

    @classmethod
    def check(cls, w: Waypoint) -> None:
        """Apply these bounds to a waypoint parsed elsewhere; raise RangeError if outside."""
        cls(*w.p_w_m, None if w.yaw_w_rad is None else math.degrees(w.yaw_w_rad), w.hold_s)


@dataclass(frozen=True, slots=True)
class ToleranceSpec(Checked):
    position_m: float = num(0.20, gt=0, le=LENGTH_MAX_M)
    yaw_deg: float = num(8.6, gt=0, le=180)


@dataclass(frozen=True, slots=True)
class ObstacleFileSpec(Checked):
    """Static (``x_m``, ``y_m``) or moving along ``path_m`` at ``speed_mps`` (simulator)."""

    name: str = valid(..., name_problem)
    size_m: tuple[float, float] = num(..., gt=0, le=LENGTH_MAX_M)
    x_m: float | None = num(None, ge=-ROOM_XY_M, le=ROOM_XY_M)
    y_m: float | None = num(None, ge=-ROOM_XY_M, le=ROOM_XY_M)
    yaw_deg: float = 0.0
    path_m: tuple[tuple[float, float], ...] | None = num(None, ge=-ROOM_XY_M, le=ROOM_XY_M)
    speed_mps: float = num(0.0, ge=0, le=SPEED_MAX_MPS)
    stops: bool = False      # along path_m once, then still at its end (else back and forth)


@dataclass(frozen=True, slots=True)
class StartSpec(Checked):
    x_m: float = num(0.0, ge=-ROOM_XY_M, le=ROOM_XY_M)
    y_m: float = num(0.0, ge=-ROOM_XY_M, le=ROOM_XY_M)
    z_m: float = num(0.0, ge=0, le=ROOM_Z_M)
    yaw_deg: float = 0.0


@dataclass(frozen=True, slots=True)
class OcclusionSpec(Checked):
    start_s: float = num(..., ge=0, le=DAY_S)
    duration_s: float = num(..., gt=0, le=DAY_S)
    mode: Literal["absent", "untracked"] = "absent"


@dataclass(frozen=True, slots=True)
class WindSpec(Checked):
    sigma_mps: float | None = num(None, ge=0, le=SPEED_MAX_MPS)
    tau_s: float | None = num(None, ge=PERIOD_MIN_S, le=DAY_S)
    mean_mps: tuple[float, float] = num((0.0, 0.0), ge=-SPEED_MAX_MPS, le=SPEED_MAX_MPS)


@dataclass(frozen=True, slots=True)
class SimSpec(Checked):
    start: StartSpec = field(default_factory=StartSpec)
    occlusions: tuple[OcclusionSpec, ...] = ()
    wind: WindSpec = field(default_factory=WindSpec)
    seed: int | None = num(None, ge=0, le=SEED_MAX)


@dataclass(frozen=True, slots=True)
class MissionFile(Checked):
    name: str
    waypoints: tuple[WaypointSpec, ...] | None = None
    navigation_list: str | None = None
    tolerance: ToleranceSpec | None = None
    on_finish: Literal["land", "hover"] = "land"
    timeout_s: float | None = num(None, gt=0, le=DAY_S)
    obstacles: tuple[ObstacleFileSpec, ...] = ()
    sim: SimSpec = field(default_factory=SimSpec)


@dataclass(frozen=True, slots=True)
class Mission:
    """A validated mission in SI units and the world frame."""

    name: str
    source: str
    waypoints: tuple[Waypoint, ...]
    tolerance: Tolerance = field(default_factory=Tolerance)
    on_finish: OnFinish = OnFinish.LAND
    timeout_s: float | None = None
    obstacles: tuple[ObstacleSpec, ...] = ()
    start_p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_yaw_w_rad: float = 0.0
    occlusions: tuple[Occlusion, ...] = ()
    wind: WindSpec = field(default_factory=WindSpec)
    seed: int | None = None

    @classmethod
    def hover(cls, p_w_m: tuple[float, float, float] = (0.0, 0.0, 1.0),
              name: str = "hover") -> Mission:
        """One waypoint at ``p_w_m`` (world, metres), then land: what ``sim`` serves alone."""
        return cls(name, "<none>", (Waypoint(p_w_m),))

    def seed_for(self, cfg: Config, override: int | None = None) -> int:
        """The simulator's seed: ``override`` (``--seed``), else the mission's, else the
        config's. A seed of 0 is a seed like any other."""
        if override is not None:
            return override
        return self.seed if self.seed is not None else cfg.sim.seed

    def default_timeout_s(self, cfg: Config) -> float:
        """Path length at the nominal speed, plus holds, take-off, landing and a margin."""
        pts = [self.start_p_w_m] + [w.p_w_m for w in self.waypoints]
        path = sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))
        n = cfg.navigator
        holds = sum(w.hold_s for w in self.waypoints)
        return path / n.nominal_speed_mps + holds + n.takeoff_timeout_s + n.timeout_margin_s


def load_mission(path: str | Path, cfg: Config | None = None) -> Mission:
    """Load a YAML mission or a navigation list (``.txt``); raise ConfigError when invalid.

    With ``cfg`` and its ``geofence.enabled``, every waypoint, the simulator's start and every
    obstacle position or path point must lie inside the fence box (walls included; the start
    may stand on the ground, z = 0, below a raised fence floor). Without ``cfg`` the file is
    checked against its own bounds only: the fence belongs to a config (the CLI always passes
    one, the built-in defaults when no ``--config`` is given)."""
    fence = Geofence(cfg.geofence) if cfg is not None and cfg.geofence.enabled else None
    cfg = cfg or Config()
    p = Path(path)
    default_tol = Tolerance(cfg.navigator.position_tolerance_m, cfg.yaw_tolerance_rad)
    if p.suffix.lower() in NAV_LIST_SUFFIXES:
        return _mission_from_waypoints(p.stem, str(p), _read_nav_list(p, fence), default_tol)
    data = read_yaml(p)
    b = Builder(str(p))
    mf = b.build(MissionFile, data)
    if (mf.waypoints is None) == (mf.navigation_list is None):
        raise b.fail("waypoints", "expected exactly one of 'waypoints' or 'navigation_list'")
    if mf.waypoints is not None:
        if not mf.waypoints:
            raise b.fail("waypoints", "expected at least one waypoint")
        wps = [w.waypoint() for w in mf.waypoints]
    else:
        nav = Path(mf.navigation_list)  # type: ignore[arg-type]
        if nav.is_absolute():
            raise b.fail("navigation_list", "expected a path relative to the mission file")
        wps = _read_nav_list(p.parent / nav, fence)
    tol = default_tol if mf.tolerance is None else Tolerance(
        mf.tolerance.position_m, math.radians(mf.tolerance.yaw_deg))
    obstacles = []
    names = {cfg.drone.rigid_body}
    for i, o in enumerate(mf.obstacles):
        key = f"obstacles[{i}]"
        if o.name in names:
            raise b.fail(f"{key}.name", f"expected a unique rigid-body name, got {o.name!r} twice"
                         " (or the drone's name)")
        names.add(o.name)
        static = o.x_m is not None or o.y_m is not None
        if static == (o.path_m is not None):
            raise b.fail(key, "expected either x_m and y_m (static) or path_m (moving)")
        if static:
            if o.x_m is None or o.y_m is None:
                raise b.fail(f"{key}.{'y_m' if o.x_m is not None else 'x_m'}",
                             "expected a number (a static obstacle needs x_m and y_m)")
            path = ((o.x_m, o.y_m),)
        else:
            if not o.path_m:
                raise b.fail(f"{key}.path_m", "expected at least one [x, y] point")
            path = o.path_m
        obstacles.append(ObstacleSpec(o.name, o.size_m, path, o.speed_mps,
                                      math.radians(o.yaw_deg), o.stops))
    s = mf.sim
    if fence is not None:
        _check_fence(b, fence, mf)
    _check_obstacles(b, cfg, tuple(obstacles), wps, (s.start.x_m, s.start.y_m))
    occl = tuple(Occlusion(o.start_s, o.duration_s, o.mode) for o in s.occlusions)
    return Mission(mf.name, str(p), tuple(wps), tol, OnFinish(mf.on_finish), mf.timeout_s,
                   tuple(obstacles), (s.start.x_m, s.start.y_m, s.start.z_m),
                   math.radians(s.start.yaw_deg), occl, s.wind, s.seed)


def _check_fence(b: Builder, fence: Geofence, mf: MissionFile) -> None:
    """Refuse the first waypoint, start or obstacle point outside the fence box, naming its key
    path (a navigation list's waypoints are checked line by line as it is read)."""
    st = mf.sim.start
    # standing on the ground is fine whatever the fence floor: the take-off climbs through it
    ground = Geofence(dataclasses.replace(fence.p, z_min_m=0.0)) if st.z_m == 0.0 else fence
    points: list[tuple[str, tuple[float, ...], Geofence]] = [
        (f"waypoints[{i}]", (w.x_m, w.y_m, w.z_m), fence)
        for i, w in enumerate(mf.waypoints or ())]
    points.append(("sim.start", (st.x_m, st.y_m, st.z_m), ground))
    for i, o in enumerate(mf.obstacles):    # boxes of unbounded height: x and y only
        if o.path_m is not None:
            points += [(f"obstacles[{i}].path_m[{j}]", q, fence) for j, q in enumerate(o.path_m)]
        elif o.x_m is not None and o.y_m is not None:
            points.append((f"obstacles[{i}]", (o.x_m, o.y_m), fence))
    for key, q, f in points:
        crossing = f.crossing(q)
        if crossing is not None:
            raise b.fail(key, f"{_OUTSIDE}{crossing}{_WHERE}")


def _check_obstacles(b: Builder, cfg: Config, obstacles: tuple[ObstacleSpec, ...],
                     wps: Sequence[Waypoint], start_xy_m: tuple[float, float]) -> None:
    """Refuse what cannot be flown around: the start or a waypoint whose hull
    (``avoidance.hull_radius_m``) overlaps a static obstacle (the drone would take off or hold
    inside it), and an obstacle that moves faster than the drone may fly away from it
    (``avoidance.out_max_mps``)."""
    if not obstacles:
        return
    from mocapnav.core.avoidance import clearance_m   # the field's module: only with boxes

    hull, fastest = cfg.avoidance.hull_radius_m, cfg.avoidance.out_max_mps
    for i, ob in enumerate(obstacles):
        if ob.speed_mps > fastest and len(ob.path_m) > 1:
            raise b.fail(f"obstacles[{i}].speed_mps", f"expected at most {fastest:g} m/s (the "
                         f"fastest the drone flees, avoidance.out_max_mps), got {ob.speed_mps:g}")
        if not ob.still_at_end:
            continue                  # a moving box: the field steers round it in flight
        box = ob.at(math.inf) if ob.stops else ob.at(0.0)   # where it stays
        points = [("sim.start", start_xy_m)] + [(f"waypoints[{j}]", w.p_w_m[:2])
                                                for j, w in enumerate(wps)]
        for key, (x, y) in points:
            c = clearance_m(x, y, box, hull)
            if c < 0.0:
                raise b.fail(key, f"expected a point the drone can reach: its hull overlaps "
                             f"obstacle {ob.name!r} (clearance {c:.2f} m, hull radius "
                             f"{hull:g} m)")


_OUTSIDE = "outside the geofence: "
_WHERE = " (geofence in the config)"


def _fence_check(fence: Geofence) -> Callable[[Waypoint], None]:
    """A navigation list's per-line check: the YAML waypoint's bounds, then the fence."""
    def check(w: Waypoint) -> None:
        WaypointSpec.check(w)
        crossing = fence.crossing(w.p_w_m)
        if crossing is not None:
            raise ValueError(f"{_OUTSIDE}{crossing}{_WHERE}")
    return check


def _read_nav_list(p: Path, fence: Geofence | None = None) -> list[Waypoint]:
    text = read_text_file(p)
    try:
        check = WaypointSpec.check if fence is None else _fence_check(fence)
        return parse_navigation_list(text, str(p), check=check)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _mission_from_waypoints(name: str, source: str, wps: list[Waypoint],
                            tol: Tolerance) -> Mission:
    return Mission(name, source, tuple(wps), tol)
