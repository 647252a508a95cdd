"""Live terminal dashboard: a pure ``screen(snapshot, ...)`` (the state table beside the room's
map, :mod:`mocapnav.ui.map`) and a thin rich ``Live`` around it."""

from __future__ import annotations

import math
import textwrap
import time

from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

from mocapnav.core.geofence import GeofenceParams
from mocapnav.mission import Mission
from mocapnav.runtime.flight import Snapshot
from mocapnav.ui.console import PipeConsole
from mocapnav.ui.map import MapScene, render_map

REFRESH_S = 0.1   # ~10 Hz, wall time: enough for a human, cheap for the loop
WIDTH = 80            # the dashboard fits a default terminal: 80 columns...
HEIGHT = 24           # ...by 24 lines
LABEL_W = 14          # the label column
VALUE_W = WIDTH - LABEL_W - 4   # the value column (a space of padding each side of each)
MAP_W = 22            # the map's columns beside the table on a terminal under 103 columns
MAP_MIN_H = 6         # the map's lines at the least (a legend and four of the room)
TABLE_MIN_W = 44      # a narrower table leaves no room for the map: the table alone
FAILSAFE_LINES = 2    # a long failsafe line (why no pose came) wraps this far, then "..."
WARNINGS_SHOWN = 3
KEY_LINES = 4


def _fmt(v: float | None, nd: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:+.{nd}f}"


def _xyz(v) -> str:
    return "  ".join(_fmt(c) for c in v)


def _wrapped(text: str, lines: int, value_w: int = VALUE_W) -> str:
    """``text`` wrapped to the value column, at most ``lines`` lines (the last cut "...")."""
    out = textwrap.wrap(text, value_w) or [""]
    if len(out) > lines:
        out = out[:lines]
        out[-1] = out[-1][:value_w - 3].rstrip() + "..."
    return "\n".join(out)


def _keys(keys: tuple[str, ...], value_w: int = VALUE_W) -> str:
    """The pilot's keys ("w forward", ...) packed whole into at most KEY_LINES lines."""
    lines: list[str] = []
    for key in (" ".join(k.split()) for k in keys):
        if lines and len(lines[-1]) + 3 + len(key) <= value_w:
            lines[-1] += "   " + key
        else:
            lines.append(key)
    return (_wrapped("\n".join(lines), KEY_LINES, value_w) if len(lines) > KEY_LINES
            else "\n".join(lines))


def _title(snap: Snapshot, mission_name: str) -> str:
    return f"mocapnav  {mission_name}  {snap.t_s:7.2f} s"


def _table(width: int, title: str | None = None) -> Table:
    t = Table(title=title, show_header=False, box=None, expand=False, padding=(0, 1),
              title_justify="left")
    t.add_column("item", style="bold", width=LABEL_W, no_wrap=True, overflow="ellipsis")
    t.add_column("value", max_width=width - LABEL_W - 4, no_wrap=True, overflow="ellipsis")
    return t


def render(snap: Snapshot, mission_name: str = "") -> Table:
    """One table from one snapshot, at most WIDTH x HEIGHT characters; no I/O."""
    t = _table(WIDTH, _title(snap, mission_name))
    _state_rows(t, snap, VALUE_W)
    _message_rows(t, snap, VALUE_W)
    return t


def _state_rows(t: Table, snap: Snapshot, value_w: int) -> None:
    """The flight's state: phase, failsafe, link, waypoints, estimate, ..., battery."""
    t.add_row("phase", f"{snap.phase.value} / {snap.mode.value}   {snap.control_mode}"
              + (f"  ({snap.input_device})" if snap.input_device else ""))
    t.add_row("failsafe", _wrapped(snap.stage, FAILSAFE_LINES, value_w))
    link = "-" if snap.link_age_s is None else f"heard {snap.link_age_s:.2f} s ago"
    mocap = f"{snap.mocap_rate_hz:.0f} Hz" + (
        "" if snap.frame_age_s is None else f"  last pose {snap.frame_age_s * 1000:.0f} ms ago")
    t.add_row("link / mocap", f"{link}   {mocap}"
              + (f"  {snap.rejected} dropped" if snap.rejected else ""))
    t.add_row("waypoints", f"reached {snap.waypoint_index} of {snap.waypoints_total}")
    e = snap.estimate
    if e is not None:
        t.add_row("position w m", f"{_xyz(e.p_w_m)}   yaw {_fmt(math.degrees(e.yaw_w_rad), 1)}"
                  " deg")
        t.add_row("velocity w m/s", f"{_xyz(e.v_w_mps)}   "
                  + ("coasting" if e.coasting else "measured")
                  + ("" if snap.sigma_p_m is None else f"  sigma {snap.sigma_p_m:.3f} m"))
    if snap.setpoint is not None:
        t.add_row("setpoint w m", _xyz(snap.setpoint.p_w_m))
        if e is not None:
            err = [s - p for s, p in zip(snap.setpoint.p_w_m, e.p_w_m)]
            t.add_row("error m", f"{_xyz(err)}  distance "
                      f"{math.dist(snap.setpoint.p_w_m, e.p_w_m):.2f} m")
    if snap.command is not None:
        c = snap.command
        t.add_row("command", f"{c.action.value}  v_b {_xyz(c.twist_b.v_b_mps)} m/s")
    a = snap.avoidance
    if a is not None and math.isfinite(a.min_clearance_m):
        t.add_row("avoidance", f"weight {a.weight:.2f}  clearance {a.min_clearance_m:.2f} m"
                  + ("  escaping" if a.escaping else ""))
    if snap.fence_m is not None:
        t.add_row("geofence", f"{snap.fence_m:.2f} m to the nearest wall" if snap.fence_m >= 0
                  else f"{-snap.fence_m:.2f} m PAST a wall")
    t.add_row("battery", ("-" if snap.battery_pct is None else f"{snap.battery_pct:.0f} %")
              + f"   mocap frames {snap.mocap_frames}, coasted {snap.coasted}")


def _message_rows(t: Table, snap: Snapshot, value_w: int) -> None:
    """The last event, the latest warnings and the pilot's keys."""
    if snap.events:
        last = snap.events[-1]
        t.add_row("last event", f"{last.t_s:.2f} s {last.label} {last.detail}")
        warnings = [e for e in snap.events if e.label == "warning"][-WARNINGS_SHOWN:]
        for w in warnings:
            t.add_row("warning", f"{w.t_s:.2f} s {w.detail}")
    if snap.keys:
        t.add_row("keys", _keys(snap.keys, value_w))


def _message_lines(snap: Snapshot, value_w: int) -> int:
    """How many lines :func:`_message_rows` takes."""
    n = 0
    if snap.events:
        n += 1 + len([e for e in snap.events if e.label == "warning"][-WARNINGS_SHOWN:])
    if snap.keys:
        n += len(_keys(snap.keys, value_w).split("\n"))
    return n


def fence_box(fence: GeofenceParams | None) -> tuple[float, float, float, float] | None:
    """The fence's plan (x_min, x_max, y_min, y_max), metres; None when it is off."""
    if fence is None or not fence.enabled:
        return None
    return (fence.x_min_m, fence.x_max_m, fence.y_min_m, fence.y_max_m)


def map_scene(snap: Snapshot, fence_w_m: tuple[float, float, float, float] | None = None
              ) -> MapScene:
    """What the map draws of ``snap``: the estimate, the setpoint, the field's route ahead and
    the tracked obstacles."""
    e, sp, av = snap.estimate, snap.setpoint, snap.avoidance
    return MapScene(drone_w_m=None if e is None else (e.p_w_m[0], e.p_w_m[1]),
                    yaw_w_rad=None if e is None else e.yaw_w_rad,
                    setpoint_w_m=None if sp is None else (sp.p_w_m[0], sp.p_w_m[1]),
                    route_w_m=() if av is None else tuple(av.route_w_m),
                    obstacles=tuple(snap.obstacles), fence_w_m=fence_w_m)


def split(width: int) -> tuple[int, int]:
    """(state table, map) columns of a ``width``-column terminal (a column between them):
    the map takes MAP_W beside a narrowed table, or everything past a full-width table; 0
    when the table would be narrower than TABLE_MIN_W."""
    if width >= WIDTH + 1 + MAP_W:
        return WIDTH, width - WIDTH - 1
    if width - 1 - MAP_W >= TABLE_MIN_W:
        return width - 1 - MAP_W, MAP_W
    return width, 0


def screen(snap: Snapshot, mission_name: str = "",
           fence_w_m: tuple[float, float, float, float] | None = None,
           width: int = WIDTH, height: int = HEIGHT) -> Group:
    """The whole dashboard in ``width`` x ``height`` cells (no I/O): the title line; the
    state table and, beside it, the room's map; the messages (last event, warnings, keys)
    across the whole width. The map takes the height the messages leave, less a line for the
    terminal's cursor."""
    table_w, map_w = split(width)
    title = Text(_title(snap, mission_name), style="italic", no_wrap=True, overflow="ellipsis")
    state = _table(table_w)
    _state_rows(state, snap, table_w - LABEL_W - 4)
    messages = _table(width)
    _message_rows(messages, snap, width - LABEL_W - 4)
    if map_w == 0:
        return Group(title, state, messages)
    map_h = max(height - 2 - _message_lines(snap, width - LABEL_W - 4), MAP_MIN_H)
    top = Table.grid(padding=(0, 1))
    top.add_column(width=table_w, no_wrap=True)
    top.add_column(width=map_w, no_wrap=True)
    top.add_row(state, render_map(map_scene(snap, fence_w_m), map_w, map_h))
    return Group(title, top, messages)


class Dashboard:
    def __init__(self, mission: Mission, console: Console | None = None,
                 fence: GeofenceParams | None = None) -> None:
        self.mission = mission
        self.console = console or PipeConsole()   # a reader gone: OSError, not exit
        self.fence_w_m = fence_box(fence)
        self._live: Live | None = None
        self._last = -math.inf

    def start(self) -> None:
        """Start the live display; OSError when stdout is already gone (a reader closed, a
        terminal hung up), with nothing left for :meth:`stop` to undo."""
        live = Live(console=self.console, auto_refresh=False, transient=False)
        try:
            live.start()
        except OSError:
            self.console.clear_live()
            raise
        self._live = live

    def update(self, snap: Snapshot) -> None:
        now = time.monotonic()
        if self._live is None or now - self._last < REFRESH_S:
            return
        self._last = now
        w, h = self.console.size
        self._live.update(screen(snap, self.mission.name, self.fence_w_m, w, h), refresh=True)

    def stop(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None
