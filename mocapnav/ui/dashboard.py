"""Live terminal dashboard: a pure ``render(snapshot)`` and a thin rich ``Live`` around it."""

from __future__ import annotations

import math
import textwrap
import time

from rich.console import Console
from rich.live import Live
from rich.table import Table

from mocapnav.mission import Mission
from mocapnav.runtime.flight import Snapshot

REFRESH_S = 0.1   # ~10 Hz, wall time: enough for a human, cheap for the loop
WIDTH = 80            # the dashboard fits a default terminal: 80 columns...
HEIGHT = 24           # ...by 24 lines
LABEL_W = 14          # the label column
VALUE_W = WIDTH - LABEL_W - 4   # the value column (a space of padding each side of each)
FAILSAFE_LINES = 2    # a long failsafe line (why no pose came) wraps this far, then "..."
WARNINGS_SHOWN = 3
KEY_LINES = 4


def _fmt(v: float | None, nd: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:+.{nd}f}"


def _xyz(v) -> str:
    return "  ".join(_fmt(c) for c in v)


def _wrapped(text: str, lines: int) -> str:
    """``text`` wrapped to the value column, at most ``lines`` lines (the last cut "...")."""
    out = textwrap.wrap(text, VALUE_W) or [""]
    if len(out) > lines:
        out = out[:lines]
        out[-1] = out[-1][:VALUE_W - 3].rstrip() + "..."
    return "\n".join(out)


def _keys(keys: tuple[str, ...]) -> str:
    """The pilot's keys ("w forward", ...) packed whole into at most KEY_LINES lines."""
    lines: list[str] = []
    for key in (" ".join(k.split()) for k in keys):
        if lines and len(lines[-1]) + 3 + len(key) <= VALUE_W:
            lines[-1] += "   " + key
        else:
            lines.append(key)
    return _wrapped("\n".join(lines), KEY_LINES) if len(lines) > KEY_LINES else "\n".join(lines)


def render(snap: Snapshot, mission_name: str = "") -> Table:
    """One table from one snapshot, at most WIDTH x HEIGHT characters; no I/O."""
    t = Table(title=f"mocapnav  {mission_name}  {snap.t_s:7.2f} s", show_header=False,
              box=None, expand=False, padding=(0, 1), title_justify="left")
    t.add_column("item", style="bold", width=LABEL_W, no_wrap=True, overflow="ellipsis")
    t.add_column("value", max_width=VALUE_W, no_wrap=True, overflow="ellipsis")
    t.add_row("phase", f"{snap.phase.value} / {snap.mode.value}   {snap.control_mode}"
              + (f"  ({snap.input_device})" if snap.input_device else ""))
    t.add_row("failsafe", _wrapped(snap.stage, FAILSAFE_LINES))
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
    if snap.events:
        last = snap.events[-1]
        t.add_row("last event", f"{last.t_s:.2f} s {last.label} {last.detail}")
        warnings = [e for e in snap.events if e.label == "warning"][-WARNINGS_SHOWN:]
        for w in warnings:
            t.add_row("warning", f"{w.t_s:.2f} s {w.detail}")
    if snap.keys:
        t.add_row("keys", _keys(snap.keys))
    return t


class Dashboard:
    def __init__(self, mission: Mission, console: Console | None = None) -> None:
        self.mission = mission
        self.console = console or Console()
        self._live: Live | None = None
        self._last = -math.inf

    def start(self) -> None:
        self._live = Live(console=self.console, auto_refresh=False, transient=False)
        self._live.start()

    def update(self, snap: Snapshot) -> None:
        now = time.monotonic()
        if self._live is None or now - self._last < REFRESH_S:
            return
        self._last = now
        self._live.update(render(snap, self.mission.name), refresh=True)

    def stop(self) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None


def print_summary(summary: dict, console: Console | None = None) -> None:
    console = console or Console()
    t = Table(title="flight summary")
    t.add_column("key", style="bold")
    t.add_column("value")
    for k, v in summary.items():
        if k == "events":
            continue
        t.add_row(k, str(v))
    console.print(t)
