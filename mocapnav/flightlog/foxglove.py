"""Foxglove's well-known messages in the flight log: the 3-D scene, transforms and log lines.

Beside mocapnav's own channels (which replay and analysis read) the log carries channels in
Foxglove's JSON schemas, so that Foxglove's 3-D and Log panels show a flight as it is:

- ``/foxglove/tf/estimate``: ``foxglove.FrameTransform`` world -> ``drone``, from the estimate,
  at most every :data:`TF_PERIOD_S` (about 30 Hz);
- ``/foxglove/tf/truth``: ``foxglove.FrameTransform`` world -> ``drone_truth``, from the
  simulator's ground truth (simulated flights only), at the same rate;
- ``/foxglove/scene``: ``foxglove.SceneUpdate`` with the geofence box, the waypoints, the flown
  paths (estimate and truth) and the drone's hull, every :data:`SCENE_PERIOD_S`;
- ``/foxglove/obstacles``: ``foxglove.SceneUpdate`` with the obstacle boxes where the mocap
  tracks them, every :data:`OBSTACLE_PERIOD_S` (missions with obstacles only);
- ``/foxglove/log``: ``foxglove.Log``, one per ``/event``.

Frames: ``world`` is mocapnav's world frame (ENU-like, x forward, y left, z up, metres);
``drone`` and ``drone_truth`` are the body frame (x forward, y left, z up) at the estimated and
the true pose. The estimator tracks yaw only, and the simulator's truth sample holds yaw only,
so both rotations are a yaw about world +z (no roll or pitch). Each SceneUpdate is complete in
itself (every entity, every time), so a panel that seeks into the file needs only the latest
message of each topic. Scene coordinates are rounded to millimetres to keep messages small.

The schema files in ``schemas/`` are vendored from ``@foxglove/schemas`` (see its README); the
channels' schema data is those files byte for byte. Pure: no I/O beyond reading the schema
files once, no clock; the caller hands in log times (daemon clock, seconds).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"
SCHEMA_FILES = MappingProxyType({
    "foxglove.FrameTransform": "FrameTransform.json",
    "foxglove.SceneUpdate": "SceneUpdate.json",
    "foxglove.Log": "Log.json",
})

TF_ESTIMATE = "/foxglove/tf/estimate"
TF_TRUTH = "/foxglove/tf/truth"
SCENE = "/foxglove/scene"
OBSTACLES = "/foxglove/obstacles"
LOG = "/foxglove/log"
TOPICS: Mapping[str, tuple[str, str]] = MappingProxyType({   # topic -> (schema, description)
    TF_ESTIMATE: ("foxglove.FrameTransform", "world -> drone from the estimate, ~30 Hz"),
    TF_TRUTH: ("foxglove.FrameTransform", "world -> drone_truth from the simulator, ~30 Hz"),
    SCENE: ("foxglove.SceneUpdate", "geofence, waypoints, flown paths, hull; every 1 s"),
    OBSTACLES: ("foxglove.SceneUpdate", "obstacle boxes where the mocap tracks them; 5 Hz"),
    LOG: ("foxglove.Log", "one log line per /event"),
})
TOPIC_PREFIX = "/foxglove/"

WORLD_FRAME = "world"
DRONE_FRAME = "drone"
TRUTH_FRAME = "drone_truth"
NODE_NAME = "mocapnav"

TF_PERIOD_S = 1.0 / 30.0      # the 3-D panel's transform rate: smooth, a quarter of 120 Hz
SCENE_PERIOD_S = 1.0          # the paths grow; the rest is static
OBSTACLE_PERIOD_S = 0.2       # obstacles move at walking pace at most
PERIOD_SLACK_S = 1e-3         # a frame a hair early still counts (120 Hz frames, 30 Hz out)
PATH_STEP_M = 0.05            # a path point when the drone moved this far from the last
PATH_POINTS_MAX = 1000        # then every second point is dropped: bounded, whole flight
OBSTACLE_HEIGHT_M = 2.5       # obstacle boxes reach the ceiling; without a fence, this one
DIGITS = 3                    # scene coordinates, m: millimetres

# foxglove.Log levels (foxglove.LogLevel)
UNKNOWN, DEBUG, INFO, WARNING, ERROR, FATAL = range(6)
ERROR_KINDS = frozenset({"geofence", "timeout", "link_lost"})
WARNING_KINDS = frozenset({"warning", "tracking_lost"})
_FINE_DETAILS = frozenset({"", "completed"})


def schema_bytes(name: str) -> bytes:
    """The vendored schema file of ``name`` (e.g. ``foxglove.SceneUpdate``), byte for byte."""
    return (SCHEMA_DIR / SCHEMA_FILES[name]).read_bytes()


# -- message parts ------------------------------------------------------------------------------

def stamp(t_s: float) -> dict[str, int]:
    """``t_s`` (daemon clock, s; finite) as Foxglove's time ``{sec, nsec}``, nanoseconds
    rounded as the log time is (negative times clamp to 0, as the log time does)."""
    sec, nsec = divmod(max(0, round(t_s * 1e9)), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def quat_from_yaw(yaw_rad: float) -> dict[str, float]:
    """A rotation by ``yaw_rad`` about +z as a Foxglove quaternion ``{x, y, z, w}``."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(0.5 * yaw_rad), "w": math.cos(0.5 * yaw_rad)}


def _vec(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": round(x, DIGITS), "y": round(y, DIGITS), "z": round(z, DIGITS)}


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, yaw_rad: float = 0.0) -> dict:
    return {"position": _vec(x, y, z), "orientation": quat_from_yaw(yaw_rad)}


def _rgba(r: float, g: float, b: float, a: float) -> dict[str, float]:
    return {"r": r, "g": g, "b": b, "a": a}


FENCE_COLOR = _rgba(0.35, 0.6, 1.0, 0.9)
WAYPOINT_COLOR = _rgba(0.2, 0.85, 0.3, 0.3)
TEXT_COLOR = _rgba(1.0, 1.0, 1.0, 1.0)
PATH_COLOR = _rgba(1.0, 0.6, 0.1, 1.0)
TRUTH_COLOR = _rgba(0.8, 0.8, 0.8, 0.8)
OBSTACLE_COLOR = _rgba(0.9, 0.2, 0.2, 0.55)
HULL_COLOR = _rgba(0.2, 0.5, 1.0, 0.45)
HULL_TRUTH_COLOR = _rgba(0.9, 0.9, 0.9, 0.3)


def frame_transform(t_s: float, child: str, p_w_m: Sequence[float],
                    yaw_w_rad: float) -> dict[str, Any]:
    """``foxglove.FrameTransform`` world -> ``child`` at ``p_w_m`` (m, world) with yaw
    ``yaw_w_rad`` (rad about world +z)."""
    return {"timestamp": stamp(t_s), "parent_frame_id": WORLD_FRAME, "child_frame_id": child,
            "translation": {"x": p_w_m[0], "y": p_w_m[1], "z": p_w_m[2]},
            "rotation": quat_from_yaw(yaw_w_rad)}


def log_level(kind: str, detail: str = "") -> int:
    """The ``foxglove.LogLevel`` of an event: faults that start a failsafe (geofence breach,
    timeout, lost link, the vehicle's emergency) ERROR; warnings, lost tracking and a landing
    for any reason but completion WARNING; the rest INFO."""
    if kind in ERROR_KINDS or (kind == "vehicle_mode" and detail == "emergency"):
        return ERROR
    if kind in WARNING_KINDS or (kind.startswith("phase:") and detail not in _FINE_DETAILS):
        return WARNING
    return INFO


def log_message(t_s: float, kind: str, detail: str = "") -> dict[str, Any]:
    """``foxglove.Log`` for one event: the message is ``kind`` and, when there is one, ``:``
    and the detail (the Log panel shows no other field that could carry the kind)."""
    text = f"{kind}: {detail}" if detail else kind
    return {"timestamp": stamp(t_s), "level": log_level(kind, detail), "message": text,
            "name": NODE_NAME, "file": "", "line": 0}


def entity(t_s: float, id_: str, frame_id: str = WORLD_FRAME, *, frame_locked: bool = False,
           **primitives: list[dict[str, Any]]) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` (every field is required by the schema: the primitive lists
    not given are empty). Lifetime 0: it stays until the next update replaces it."""
    out: dict[str, Any] = {"timestamp": stamp(t_s), "frame_id": frame_id, "id": id_,
                           "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": frame_locked,
                           "metadata": []}
    for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts",
                 "models"):
        out[kind] = primitives.pop(kind, [])
    if primitives:
        raise TypeError(f"unknown primitives {sorted(primitives)}")
    return out


def line(points: list[dict[str, float]], color: dict[str, float], thickness_m: float,
         type_: int = 0) -> dict[str, Any]:
    """A ``foxglove.LinePrimitive`` in its entity's frame (type 0 strip, 2 list)."""
    return {"type": type_, "pose": _pose(), "thickness": thickness_m, "scale_invariant": False,
            "points": points, "color": color, "colors": [], "indices": []}


def text(x: float, y: float, z: float, label: str) -> dict[str, Any]:
    return {"pose": _pose(x, y, z), "billboard": True, "font_size": 14.0,
            "scale_invariant": True, "color": TEXT_COLOR, "text": label}


def arrow(x: float, y: float, z: float, yaw_rad: float, length_m: float,
          color: dict[str, float]) -> dict[str, Any]:
    """An arrow from (x, y, z) pointing along ``yaw_rad`` (about +z)."""
    return {"pose": _pose(x, y, z, yaw_rad), "shaft_length": 0.7 * length_m,
            "shaft_diameter": 0.03, "head_length": 0.3 * length_m, "head_diameter": 0.08,
            "color": color}


def scene_update(entities: list[dict[str, Any]]) -> dict[str, Any]:
    return {"deletions": [], "entities": entities}


# -- what the scene is made of ------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Box:
    """An axis-aligned box in the world frame, metres: (min, max) per axis."""

    lo_m: tuple[float, float, float]
    hi_m: tuple[float, float, float]

    def edges(self) -> list[dict[str, float]]:
        """The 12 edges as 24 points (a LINE_LIST)."""
        (x0, y0, z0), (x1, y1, z1) = self.lo_m, self.hi_m
        c = [(x, y, z) for z in (z0, z1) for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]
        pairs = [(i, (i + 1) % 4) for i in range(4)] + [(4 + i, 4 + (i + 1) % 4)
                                                        for i in range(4)]
        pairs += [(i, i + 4) for i in range(4)]
        return [_vec(*c[k]) for a, b in pairs for k in (a, b)]


@dataclass(frozen=True, slots=True)
class WaypointMark:
    p_w_m: tuple[float, float, float]
    yaw_w_rad: float | None


@dataclass(frozen=True, slots=True)
class SceneSpec:
    """The static scene of a flight: the fence box (None: no fence), the waypoints and their
    position tolerance (m), the obstacles' sizes by rigid-body name (full x and y lengths, m),
    their height (m) and the drone's name and hull radius (m)."""

    fence: Box | None = None
    waypoints: tuple[WaypointMark, ...] = ()
    tolerance_m: float = 0.2
    obstacle_sizes_m: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    obstacle_height_m: float = OBSTACLE_HEIGHT_M
    drone_name: str = "drone"
    hull_radius_m: float = 0.3

    @classmethod
    def from_header(cls, config: Any, mission: Any) -> SceneSpec:
        """From the log header's ``config`` and ``mission`` as JSON values (what
        ``to_jsonable`` makes of ``Config`` and ``Mission``). Whatever is missing or not of
        the expected shape is left out of the scene: the log never fails for its pictures."""
        cfg = config if isinstance(config, dict) else {}
        mis = mission if isinstance(mission, dict) else {}
        fence = None
        gf = cfg.get("geofence")
        if isinstance(gf, dict) and gf.get("enabled") is True:
            lo = [_num(gf.get(f"{a}_min_m")) for a in "xyz"]
            hi = [_num(gf.get(f"{a}_max_m")) for a in "xyz"]
            if None not in lo and None not in hi:
                fence = Box(tuple(lo), tuple(hi))  # type: ignore[arg-type]
        marks = []
        for w in _list(mis.get("waypoints")):
            p = _point(w.get("p_w_m")) if isinstance(w, dict) else None
            if p is not None:
                marks.append(WaypointMark(p, _num(w.get("yaw_w_rad"))))
        sizes = {}
        for o in _list(mis.get("obstacles")):
            size = o.get("size_m") if isinstance(o, dict) else None
            if (isinstance(o, dict) and isinstance(o.get("name"), str)
                    and isinstance(size, list) and len(size) == 2
                    and None not in (sx := tuple(_num(v) for v in size))):
                sizes[o["name"]] = sx
        tol = _num((mis.get("tolerance") or {}).get("position_m")
                   if isinstance(mis.get("tolerance"), dict) else None)
        drone = cfg.get("drone") if isinstance(cfg.get("drone"), dict) else {}
        name = drone.get("rigid_body")
        hull = _num(drone.get("hull_radius_m"))
        return cls(fence, tuple(marks), tol if tol is not None else 0.2,
                   MappingProxyType(sizes),  # type: ignore[arg-type]
                   fence.hi_m[2] if fence is not None else OBSTACLE_HEIGHT_M,
                   name if isinstance(name, str) else "drone",
                   hull if hull is not None else 0.3)


def _num(v: Any) -> float | None:
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    return None


def _list(v: Any) -> list[Any]:
    return v if isinstance(v, list) else []


def _point(v: Any) -> tuple[float, float, float] | None:
    if isinstance(v, list) and len(v) == 3:
        p = tuple(_num(x) for x in v)
        if None not in p:
            return p  # type: ignore[return-value]
    return None


class Path3:
    """A flown path, bounded: a point when the position moved :data:`PATH_STEP_M` from the
    last one; past :data:`PATH_POINTS_MAX` points every second one is dropped (the first and
    the newest stay), so the line always spans the whole flight."""

    __slots__ = ("points", "_last")

    def __init__(self) -> None:
        self.points: list[dict[str, float]] = []
        self._last: tuple[float, float, float] | None = None

    def add(self, p_w_m: Sequence[float]) -> None:
        x, y, z = p_w_m[0], p_w_m[1], p_w_m[2]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return
        last = self._last
        if last is not None and ((x - last[0]) ** 2 + (y - last[1]) ** 2 + (z - last[2]) ** 2
                                 < PATH_STEP_M * PATH_STEP_M):
            return
        self._last = (x, y, z)
        self.points.append(_vec(x, y, z))
        if len(self.points) > PATH_POINTS_MAX:
            self.points = self.points[:-1:2] + self.points[-1:]


# -- the view: fed as the log is written, writes the Foxglove channels --------------------------

Write = Callable[[str, float, Any], None]


class FoxgloveView:
    """Derives the Foxglove channels from what the flight log is given, and writes them with
    ``write(topic, t_s, payload)`` (the FlightLog's own ``write``). Decimated: per call it
    compares a time or two; a message is built only when one is due."""

    def __init__(self, spec: SceneSpec, write: Write) -> None:
        self.spec = spec
        self._write = write
        self.path = Path3()
        self.truth_path = Path3()
        self._truth_seen = False
        self._tf_due_s = -math.inf
        self._tf_truth_due_s = -math.inf
        self._scene_due_s = -math.inf
        self._obstacles_due_s = -math.inf
        self._obstacles: dict[str, tuple[float, float, float]] = {}   # name -> x, y, yaw
        self._t_last_s = -math.inf

    def estimate(self, t_s: float, p_w_m: Sequence[float], yaw_w_rad: float) -> None:
        if not math.isfinite(t_s):
            return
        self.path.add(p_w_m)
        if t_s >= self._tf_due_s and _finite(p_w_m, yaw_w_rad):
            self._tf_due_s = t_s + TF_PERIOD_S - PERIOD_SLACK_S
            self._write(TF_ESTIMATE, t_s, frame_transform(t_s, DRONE_FRAME, p_w_m, yaw_w_rad))
        self._tick(t_s)

    def truth(self, t_s: float, p_w_m: Sequence[float], yaw_w_rad: float) -> None:
        if not math.isfinite(t_s):
            return
        self._truth_seen = True
        self.truth_path.add(p_w_m)
        if t_s >= self._tf_truth_due_s and _finite(p_w_m, yaw_w_rad):
            self._tf_truth_due_s = t_s + TF_PERIOD_S - PERIOD_SLACK_S
            self._write(TF_TRUTH, t_s, frame_transform(t_s, TRUTH_FRAME, p_w_m, yaw_w_rad))
        self._tick(t_s)

    def frame(self, t_s: float, bodies: Sequence[Any]) -> None:
        """A mocap frame's bodies (``BodyPose``: name, p_w_m, yaw_w_rad, tracking_valid)."""
        if not math.isfinite(t_s) or not self.spec.obstacle_sizes_m:
            return
        if t_s >= self._obstacles_due_s:
            self._obstacles_due_s = t_s + OBSTACLE_PERIOD_S - PERIOD_SLACK_S
            sizes = self.spec.obstacle_sizes_m
            for b in bodies:
                if b.name in sizes and b.tracking_valid and _finite(b.p_w_m, b.yaw_w_rad):
                    self._obstacles[b.name] = (b.p_w_m[0], b.p_w_m[1], b.yaw_w_rad)
            if self._obstacles:
                self._write(OBSTACLES, t_s, self.obstacle_update(t_s))

    def event(self, t_s: float, kind: str, detail: str) -> None:
        if math.isfinite(t_s):
            self._write(LOG, t_s, log_message(t_s, kind, detail))

    def finish(self, t_s: float) -> None:
        """The last scene, with the whole path (call before the log closes)."""
        if math.isfinite(self._t_last_s):
            t = max(t_s, self._t_last_s) if math.isfinite(t_s) else self._t_last_s
            self._write(SCENE, t, self.scene_update(t))

    def _tick(self, t_s: float) -> None:
        self._t_last_s = max(self._t_last_s, t_s)
        if t_s >= self._scene_due_s:
            self._scene_due_s = t_s + SCENE_PERIOD_S - PERIOD_SLACK_S
            self._write(SCENE, t_s, self.scene_update(t_s))

    # -- the messages ---------------------------------------------------------------------------
    def scene_update(self, t_s: float) -> dict[str, Any]:
        """Every entity of ``/foxglove/scene`` at ``t_s``."""
        s = self.spec
        out = []
        if s.fence is not None:
            out.append(entity(t_s, "geofence", lines=[line(s.fence.edges(), FENCE_COLOR,
                                                            0.02, type_=2)]))
        if s.waypoints:
            d = 2.0 * s.tolerance_m
            spheres, arrows, texts = [], [], []
            for i, w in enumerate(s.waypoints):
                x, y, z = w.p_w_m
                spheres.append({"pose": _pose(x, y, z), "size": _vec(d, d, d),
                                "color": WAYPOINT_COLOR})
                texts.append(text(x, y, z + s.tolerance_m + 0.1, f"wp {i}"))
                if w.yaw_w_rad is not None:
                    arrows.append(arrow(x, y, z, w.yaw_w_rad, 0.3, _rgba(0.2, 0.85, 0.3, 1.0)))
            out.append(entity(t_s, "waypoints", spheres=spheres, arrows=arrows, texts=texts))
        if self.path.points:
            out.append(entity(t_s, "path/estimate",
                              lines=[line(self.path.points, PATH_COLOR, 0.02)]))
        if self.truth_path.points:
            out.append(entity(t_s, "path/truth",
                              lines=[line(self.truth_path.points, TRUTH_COLOR, 0.01)]))
        out.append(self._hull(t_s, DRONE_FRAME, HULL_COLOR))
        if self._truth_seen:
            out.append(self._hull(t_s, TRUTH_FRAME, HULL_TRUTH_COLOR))
        return scene_update(out)

    def _hull(self, t_s: float, frame_id: str, color: dict[str, float]) -> dict[str, Any]:
        """The drone's hull (a disc of the avoidance hull radius) and a nose arrow, locked to
        ``frame_id``: it moves with that frame's transforms."""
        d = 2.0 * self.spec.hull_radius_m
        return entity(t_s, f"hull/{frame_id}", frame_id, frame_locked=True,
                      cylinders=[{"pose": _pose(), "size": _vec(d, d, 0.08),
                                  "bottom_scale": 1.0, "top_scale": 1.0, "color": color}],
                      arrows=[arrow(0.0, 0.0, 0.05, 0.0, max(0.2, d), color)])

    def obstacle_update(self, t_s: float) -> dict[str, Any]:
        """Every obstacle box where it was last tracked, floor to ceiling."""
        h = self.spec.obstacle_height_m
        sizes = self.spec.obstacle_sizes_m
        out = []
        for name, (x, y, yaw) in self._obstacles.items():
            sx, sy = sizes[name]
            out.append(entity(t_s, f"obstacle/{name}",
                              cubes=[{"pose": _pose(x, y, 0.5 * h, yaw), "size": _vec(sx, sy, h),
                                      "color": OBSTACLE_COLOR}],
                              texts=[text(x, y, h + 0.1, name)]))
        return scene_update(out)


def _finite(p: Sequence[float], yaw: float) -> bool:
    return math.isfinite(p[0]) and math.isfinite(p[1]) and math.isfinite(p[2]) and \
        math.isfinite(yaw)
