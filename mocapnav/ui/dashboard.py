"""Live terminal dashboard: a pure ``render(snapshot)`` and a thin rich ``Live`` around it."""

from __future__ import annotations

import math
import time

from rich.console import Console
from rich.live import Live
from rich.table import Table

from mocapnav.mission import Mission
from mocapnav.runtime.flight import Snapshot

REFRESH_S = 0.1   # ~10 Hz, wall time: enough for a human, cheap for the loop


def _fmt(v: float | None, nd: int = 2) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:+.{nd}f}"


def render(snap: Snapshot, mission_name: str = "") -> Table:
    """One table from one snapshot; no I/O."""
    t = Table(title=f"mocapnav  {mission_name}", show_header=True, expand=False)
    t.add_column("item", style="bold")
    t.add_column("value")
    t.add_row("time", f"{snap.t_s:7.2f} s")
    t.add_row("phase / vehicle", f"{snap.phase.value} / {snap.mode.value}")
    t.add_row("control", snap.control_mode + (f"  ({snap.input_device})"
                                               if snap.input_device else ""))
    t.add_row("failsafe", snap.stage)
    t.add_row("link", "-" if snap.link_age_s is None else f"heard {snap.link_age_s:.2f} s ago")
    t.add_row("mocap", f"{snap.mocap_rate_hz:.0f} Hz" + (
        "" if snap.frame_age_s is None else f"  last pose {snap.frame_age_s * 1000:.0f} ms ago")
        + (f"  {snap.rejected} dropped" if snap.rejected else ""))
    t.add_row("waypoints", f"{snap.waypoint_index} / {snap.waypoints_total}")
    e = snap.estimate
    if e is not None:
        t.add_row("position w (m)", "  ".join(_fmt(v) for v in e.p_w_m))
        t.add_row("yaw w (deg)", _fmt(math.degrees(e.yaw_w_rad), 1))
        t.add_row("velocity w (m/s)", "  ".join(_fmt(v) for v in e.v_w_mps))
        t.add_row("estimate", ("coasting" if e.coasting else "measured")
                  + ("" if snap.sigma_p_m is None else f"  sigma {snap.sigma_p_m:.3f} m"))
    if snap.setpoint is not None:
        t.add_row("setpoint w (m)", "  ".join(_fmt(v) for v in snap.setpoint.p_w_m))
        if e is not None:
            err = [s - p for s, p in zip(snap.setpoint.p_w_m, e.p_w_m)]
            t.add_row("error to setpoint (m)", "  ".join(_fmt(v) for v in err)
                      + f"  distance {math.dist(snap.setpoint.p_w_m, e.p_w_m):.2f} m")
    if snap.command is not None:
        c = snap.command
        t.add_row("command", f"{c.action.value}  v_b " + " ".join(_fmt(v) for v in
                                                              c.twist_b.v_b_mps))
    a = snap.avoidance
    if a is not None and math.isfinite(a.min_clearance_m):
        t.add_row("avoidance", f"weight {a.weight:.2f}  clearance {a.min_clearance_m:.2f} m"
                  + ("  escaping" if a.escaping else ""))
    if snap.fence_m is not None:
        t.add_row("geofence", f"{snap.fence_m:.2f} m to the nearest wall" if snap.fence_m >= 0
                  else f"{-snap.fence_m:.2f} m PAST a wall")
    t.add_row("battery", "-" if snap.battery_pct is None else f"{snap.battery_pct:.0f} %")
    t.add_row("mocap frames / coasted", f"{snap.mocap_frames} / {snap.coasted}")
    if snap.events:
        last = snap.events[-1]
        t.add_row("last event", f"{last.t_s:.2f} s {last.label} {last.detail}")
        warnings = [e for e in snap.events if e.label == "warning"][-3:]
        for w in warnings:
            t.add_row("warning", f"{w.t_s:.2f} s {w.detail}")
    if snap.keys:
        keys = [" ".join(k.split()) for k in snap.keys]     # "w forward", "space EMERGENCY stop"
        t.add_row("keys", "\n".join("   ".join(keys[i:i + 3]) for i in range(0, len(keys), 3)))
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
