"""The dashboard is a pure function of a snapshot: rendered to a captured console."""

from __future__ import annotations

import math

from rich.console import Console

from mocapnav.core.avoidance import AvoidanceOutput
from mocapnav.core.supervisor import Event, EventKind, Phase
from mocapnav.core.types import (
    DroneMode,
    Estimate,
    LinkAction,
    LinkCommand,
    Setpoint,
    VelocityCommand,
)
from mocapnav.runtime.flight import Snapshot
from mocapnav.ui.dashboard import print_summary, render


def _text(renderable) -> str:
    console = Console(width=100, color_system=None, record=True)
    console.print(renderable)
    return console.export_text()


def test_render_shows_state_in_units() -> None:
    est = Estimate(12.5, (0.25, -1.5, 1.0), math.pi / 2, (0.1, 0.0, 0.0), 0.0, (0.0,) * 3, 0.0,
                   (0.0,) * 3, 0.0, coasting=True)
    snap = Snapshot(t_s=12.5, phase=Phase.MISSION, mode=DroneMode.FLYING, estimate=est,
                    setpoint=Setpoint((0.0, 1.5, 1.0), 0.0),
                    command=LinkCommand(LinkAction.FLY, VelocityCommand((0.3, 0.0, 0.0), 0.0)),
                    avoidance=AvoidanceOutput(VelocityCommand((0.3, 0.0, 0.0), 0.0), (0.0, 0.1),
                                              0.42, True, 0.31),
                    waypoint_index=1, waypoints_total=3, battery_pct=87.0, mocap_frames=1500,
                    coasted=12, events=[Event(12.0, EventKind.WAYPOINT_REACHED, "0")])
    text = _text(render(snap, "square"))
    assert "mocapnav  square" in text
    assert "12.50 s" in text and "mission / flying" in text and "1 / 3" in text
    assert "+0.25  -1.50  +1.00" in text          # metres, world frame
    assert "+90.0" in text                         # yaw shown in degrees
    assert "coasting" in text and "escaping" in text and "clearance 0.31 m" in text
    assert "87 %" in text and "1500 / 12" in text and "waypoint_reached" in text


def test_render_before_any_estimate() -> None:
    text = _text(render(Snapshot(), ""))
    assert "wait_pose / unknown" in text and "battery" in text and "position" not in text


def test_summary_table_leaves_events_out() -> None:
    console = Console(width=80, color_system=None, record=True)
    print_summary({"completed": True, "collisions": 0, "events": [{"kind": "x"}]}, console)
    text = console.export_text()
    assert "completed" in text and "True" in text and "events" not in text


def test_render_shows_the_pilot_what_the_daemon_sees() -> None:
    from mocapnav.core.pilot import help_lines

    est = Estimate(3.0, (0.5, 0.0, 1.0), 0.0, (0.0,) * 3, 0.0, (0.04, 0.09, 0.01), 0.0,
                   (0.0,) * 3, 0.0, coasting=True, t_pose_s=2.2)
    snap = Snapshot(t_s=3.0, phase=Phase.MISSION, mode=DroneMode.HOVERING, estimate=est,
                    setpoint=Setpoint((1.0, 0.0, 1.0), 0.0), control_mode="manual",
                    input_device="/dev/input/js0", link_age_s=0.04, mocap_rate_hz=118.0,
                    frame_age_s=0.8, sigma_p_m=0.3, stage="mocap lost: hovering onboard",
                    fence_m=0.42, rejected=3, keys=tuple(help_lines()),
                    events=[Event(2.9, EventKind.WARNING, "battery low: 19 %")])
    text = _text(render(snap, "hold"))
    assert "manual  (/dev/input/js0)" in text and "mocap lost: hovering onboard" in text
    assert "heard 0.04 s ago" in text and "118 Hz  last pose 800 ms ago  3 dropped" in text
    assert "sigma 0.300 m" in text and "+0.50  +0.00  +0.00  distance 0.50 m" in text
    assert "0.42 m to the nearest wall" in text and "battery low: 19 %" in text
    assert "space EMERGENCY stop" in text and "m manual mode" in text
