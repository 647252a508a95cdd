"""The dashboard's top-down map of the room: pure, a :class:`MapScene` in, rich ``Text`` out.

The plan is drawn world frame, +x to the right, +y up, in a grid of terminal cells. A cell is
about twice as tall as it is wide, so a row spans ``ASPECT`` times the metres of a column and
the room keeps its shape. The view holds the fence (when there is one) and everything drawn,
centred. What is drawn, each over the ones before::

    ┌─┐│└┘  the geofence           ·  the route ahead (o its corners)
    :→      a moving obstacle's predicted centre over PREDICT_S seconds, arrow at the end
    #       an obstacle's footprint   X  the setpoint
    @       the drone, and beside it an arrow along its heading (one of → ↗ ↑ ↖ ← ↙ ↓ ↘)

The last two lines are a legend and the scale (metres per column).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from rich.text import Text

from mocapnav.core.types import Obstacle

Point = tuple[float, float]

ASPECT = 2.0          # a terminal row is this many columns tall
PREDICT_S = 2.0       # a moving obstacle's predicted motion is drawn this far ahead
MOVING_MPS = 0.05     # slower than this an obstacle is drawn still
MARGIN_M = 0.3        # around the drawn things when there is no fence
SPAN_MIN_M = 2.0      # the smallest view, metres either way
LEGEND_LINES = 2
ARROWS = "→↗↑↖←↙↓↘"   # by screen angle, counter-clockwise from +x in steps of 45 deg

STYLES = {"@": "bold green", "X": "bold yellow", "#": "bold red", "·": "cyan", "o": "cyan",
          ":": "magenta", "fence": "dim", "heading": "green", "predicted": "magenta"}


@dataclass(frozen=True)
class MapScene:
    """What the map shows, world frame, metres and radians; None: not known."""

    drone_w_m: Point | None = None
    yaw_w_rad: float | None = None
    setpoint_w_m: Point | None = None
    route_w_m: tuple[Point, ...] = ()        # corners ahead, then the goal
    obstacles: tuple[Obstacle, ...] = ()     # with their tracks' velocities
    fence_w_m: tuple[float, float, float, float] | None = None   # x_min, x_max, y_min, y_max


class _Grid:
    """Cells and their styles, with the world-to-cell mapping of one view."""

    def __init__(self, scene: MapScene, width: int, height: int) -> None:
        self.w, self.h = width, height
        self.chars = [[" "] * width for _ in range(height)]
        self.styles: list[list[str | None]] = [[None] * width for _ in range(height)]
        xs, ys = _extent(scene)
        span_x = max(xs[1] - xs[0], SPAN_MIN_M)
        span_y = max(ys[1] - ys[0], SPAN_MIN_M)
        self.col_m = max(span_x / max(width - 1, 1), span_y / (max(height - 1, 1) * ASPECT))
        self.row_m = self.col_m * ASPECT
        # the width binds: no more rows than the view spans (the legend follows the room)
        self.h = min(height, math.ceil(span_y / self.row_m - 1e-9) + 1)
        self.chars, self.styles = self.chars[:self.h], self.styles[:self.h]
        self.cx, self.cy = (xs[0] + xs[1]) / 2.0, (ys[0] + ys[1]) / 2.0

    def cell(self, p: Point) -> tuple[int, int]:
        """(row, column) of the world point ``p`` (may lie outside the grid)."""
        col = round((p[0] - self.cx) / self.col_m + (self.w - 1) / 2.0)
        row = round((self.cy - p[1]) / self.row_m + (self.h - 1) / 2.0)
        return row, col

    def put(self, row: int, col: int, ch: str, style: str | None) -> None:
        if 0 <= row < self.h and 0 <= col < self.w:
            self.chars[row][col] = ch
            self.styles[row][col] = style

    def line(self, a: Point, b: Point, ch: str, style: str | None) -> None:
        """Cells along the segment a-b, ends included."""
        ra, ca = self.cell(a)
        rb, cb = self.cell(b)
        n = max(abs(rb - ra), abs(cb - ca), 1)
        for k in range(n + 1):
            self.put(round(ra + (rb - ra) * k / n), round(ca + (cb - ca) * k / n), ch, style)

    def arrow(self, d_w: Point) -> tuple[str, int, int]:
        """The arrow along the world direction ``d_w`` and the neighbour cell it points to."""
        a = math.atan2(d_w[1] / self.row_m, d_w[0] / self.col_m)     # screen: up positive
        k = round(a / (math.pi / 4.0)) % 8
        step = [(0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1), (1, 0), (1, 1)][k]
        return ARROWS[k], step[0], step[1]


def _corners(ob: Obstacle) -> list[Point]:
    c, s = math.cos(ob.yaw_w_rad), math.sin(ob.yaw_w_rad)
    hx, hy = ob.size_m[0] / 2.0, ob.size_m[1] / 2.0
    return [(ob.c_w_m[0] + c * x - s * y, ob.c_w_m[1] + s * x + c * y)
            for x, y in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))]


def _moving(ob: Obstacle) -> bool:
    return math.hypot(*ob.v_w_mps) >= MOVING_MPS


def _ahead(ob: Obstacle) -> Point:
    return (ob.c_w_m[0] + ob.v_w_mps[0] * PREDICT_S, ob.c_w_m[1] + ob.v_w_mps[1] * PREDICT_S)


def _extent(scene: MapScene) -> tuple[Point, Point]:
    """((x_min, x_max), (y_min, y_max)) of the view, metres."""
    pts: list[Point] = []
    pts += [p for p in (scene.drone_w_m, scene.setpoint_w_m) if p is not None]
    pts += list(scene.route_w_m)
    for ob in scene.obstacles:
        pts += _corners(ob) + ([_ahead(ob)] if _moving(ob) else [])
    margin = MARGIN_M
    if scene.fence_w_m is not None:
        x0, x1, y0, y1 = scene.fence_w_m
        pts += [(x0, y0), (x1, y1)]
        margin = 0.0 if all(x0 <= p[0] <= x1 and y0 <= p[1] <= y1 for p in pts) else MARGIN_M
    if not pts:
        pts = [(0.0, 0.0)]
    xs = [p[0] for p in pts]
    ys = [p[1] for p in pts]
    return (min(xs) - margin, max(xs) + margin), (min(ys) - margin, max(ys) + margin)


def _inside(ob: Obstacle, p: Point) -> bool:
    c, s = math.cos(ob.yaw_w_rad), math.sin(ob.yaw_w_rad)
    dx, dy = p[0] - ob.c_w_m[0], p[1] - ob.c_w_m[1]
    return (abs(c * dx + s * dy) <= ob.size_m[0] / 2.0
            and abs(-s * dx + c * dy) <= ob.size_m[1] / 2.0)


def _fence(g: _Grid, fence: tuple[float, float, float, float]) -> None:
    x0, x1, y0, y1 = fence
    st = STYLES["fence"]
    g.line((x0, y1), (x1, y1), "─", st)
    g.line((x0, y0), (x1, y0), "─", st)
    g.line((x0, y0), (x0, y1), "│", st)
    g.line((x1, y0), (x1, y1), "│", st)
    for p, ch in (((x0, y1), "┌"), ((x1, y1), "┐"), ((x0, y0), "└"), ((x1, y0), "┘")):
        g.put(*g.cell(p), ch, st)


def _obstacle(g: _Grid, ob: Obstacle) -> None:
    xs = [p[0] for p in _corners(ob)]
    ys = [p[1] for p in _corners(ob)]
    r0, c0 = g.cell((min(xs), max(ys)))
    r1, c1 = g.cell((max(xs), min(ys)))
    for r in range(r0, r1 + 1):
        for c in range(c0, c1 + 1):
            centre = (g.cx + (c - (g.w - 1) / 2.0) * g.col_m,
                      g.cy - (r - (g.h - 1) / 2.0) * g.row_m)
            if _inside(ob, centre):
                g.put(r, c, "#", STYLES["#"])
    g.put(*g.cell(ob.c_w_m), "#", STYLES["#"])     # a box smaller than a cell still shows


def cells(scene: MapScene, width: int, height: int) -> tuple[list[str], list[list[str | None]],
                                                            float]:
    """The grid's lines (at most ``height`` strings of ``width`` characters: no more than the
    view needs), each cell's style and the scale (metres per column)."""
    g = _Grid(scene, width, height)
    if scene.fence_w_m is not None:
        _fence(g, scene.fence_w_m)
    if scene.drone_w_m is not None and scene.route_w_m:
        pts = [scene.drone_w_m, *scene.route_w_m]
        for a, b in zip(pts, pts[1:]):
            g.line(a, b, "·", STYLES["·"])
        for p in scene.route_w_m[:-1]:
            g.put(*g.cell(p), "o", STYLES["o"])
    for ob in scene.obstacles:
        if _moving(ob):
            end = _ahead(ob)
            g.line(ob.c_w_m, end, ":", STYLES[":"])
            ch, dr, dc = g.arrow(ob.v_w_mps)
            r, c = g.cell(end)
            g.put(r, c, ch, STYLES["predicted"])
    for ob in scene.obstacles:
        _obstacle(g, ob)
    if scene.setpoint_w_m is not None:
        g.put(*g.cell(scene.setpoint_w_m), "X", STYLES["X"])
    if scene.drone_w_m is not None:
        r, c = g.cell(scene.drone_w_m)
        if scene.yaw_w_rad is not None:
            ch, dr, dc = g.arrow((math.cos(scene.yaw_w_rad), math.sin(scene.yaw_w_rad)))
            g.put(r + dr, c + dc, ch, STYLES["heading"])
        g.put(r, c, "@", STYLES["@"])
    return ["".join(row) for row in g.chars], g.styles, g.col_m


def legend(width: int, col_m: float) -> list[str]:
    """The two lines under the map (shorter words under 28 columns), each cut to ``width``."""
    if width >= 28:
        lines = ["@→ drone  X setpoint  · route",
                 f"# box  :→ in {PREDICT_S:g} s  {col_m:.2f} m/col"]
    else:
        lines = ["@→drone X goal ·route", f"#box :→{PREDICT_S:g} s {col_m:.2f} m/col"]
    return [line[:width] for line in lines]


def render_map(scene: MapScene, width: int, height: int) -> Text:
    """The map in ``width`` x ``height`` cells: the grid, then the legend (no I/O)."""
    grid_h = max(height - LEGEND_LINES, 1)
    lines, styles, col_m = cells(scene, width, grid_h)
    out = Text(no_wrap=True, overflow="crop")
    for line, row_styles in zip(lines, styles):
        for ch, st in zip(line, row_styles):
            out.append(ch, style=st)
        out.append("\n")
    out.append("\n".join(legend(width, col_m)), style="dim")
    return out
