"""The dashboard is a pure function of a snapshot: rendered to a captured console."""

from __future__ import annotations

import io
import math

import pytest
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
from mocapnav.ui.dashboard import render
from mocapnav.ui.summary import summary_lines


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
    assert "12.50 s" in text and "mission / flying" in text and "reached 1 of 3" in text
    assert "+0.25  -1.50  +1.00" in text          # metres, world frame
    assert "+90.0" in text                         # yaw shown in degrees
    assert "coasting" in text and "escaping" in text and "clearance 0.31 m" in text
    assert "87 %" in text and "mocap frames 1500, coasted 12" in text
    assert "waypoint_reached" in text


def test_render_before_any_estimate() -> None:
    text = _text(render(Snapshot(), ""))
    assert "wait_pose / unknown" in text and "battery" in text and "position" not in text


def test_summary_table_leaves_events_out() -> None:
    text = "\n".join(summary_lines({"completed": True, "collisions": 0,
                                    "events": [{"kind": "x"}]}, 80))
    assert "completed" in text and "True" in text and "events" not in text


SUMMARY = {"mission": "hover", "completed": True, "reason": "completed", "collisions": 0,
           "rejected": {"pose:outlier": 12}, "error": None, ":x:": "[bold]as it is[/bold]"}


@pytest.mark.parametrize("columns", [120, 80, 40])
def test_summary_table_is_the_one_rich_draws(columns: int) -> None:
    """Printed without rich (a headless flight loads none of it), the same table as a rich
    Table of the two columns on a plain terminal of that width."""
    from rich.markup import escape
    from rich.table import Table

    t = Table(title="flight summary")
    t.add_column("key", style="bold")
    t.add_column("value")
    for k, v in SUMMARY.items():
        t.add_row(escape(k), escape(str(v)))
    console = Console(width=columns, color_system=None, record=True, emoji=False,
                      file=io.StringIO())
    console.print(t)
    assert "\n".join(summary_lines(SUMMARY, columns)) + "\n" == console.export_text()


def test_a_long_value_wraps_inside_its_cell() -> None:
    lines = summary_lines({"error": "word " * 40, "reason": "x"}, 60)
    assert max(len(line) for line in lines) == 60
    assert sum("│ " in line and "word" in line for line in lines) >= 4
    assert all(line.startswith("│ error ") or line.startswith("│       ")
               for line in lines if "word" in line)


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


def _screen(renderable) -> list[str]:
    """What a default terminal shows: 80 columns, 24 lines."""
    console = Console(width=80, height=24, color_system=None, record=True)
    console.print(renderable)
    return console.export_text().rstrip("\n").split("\n")


def _busiest() -> Snapshot:
    """Every row the dashboard has, each as long as it gets."""
    from mocapnav.core.pilot import help_lines

    est = Estimate(1234.5, (-10.25, -11.5, 12.0), -math.pi / 2, (-1.1, -2.2, -3.3), 0.0,
                   (0.04, 0.09, 0.01), 0.0, (0.0,) * 3, 0.0, coasting=True, t_pose_s=2.2)
    long = ("no pose of rigid body 'drone' in 5.0 s: 598 frames from 192.168.100.200:1510 "
            "carried bodies 'Drone1', 'box', 'wand', 'table', 'chair', 'another_long_body'; "
            "set drone.rigid_body to the drone's name")
    events = [Event(100.0 + i, EventKind.WARNING, f"{i}: {long}") for i in range(6)]
    return Snapshot(t_s=1234.5, phase=Phase.MISSION, mode=DroneMode.HOVERING, estimate=est,
                    setpoint=Setpoint((-10.0, -11.0, 12.5), 0.0),
                    command=LinkCommand(LinkAction.FLY, VelocityCommand((-0.3, -0.4, -0.5), 0.1)),
                    avoidance=AvoidanceOutput(VelocityCommand((0.3, 0.0, 0.0), 0.0), (0.0, 0.1),
                                              0.42, True, 0.31),
                    waypoint_index=12, waypoints_total=15, battery_pct=100.0,
                    mocap_frames=123456789, coasted=1234567, control_mode="autonomous",
                    input_device="/dev/input/by-id/usb-Logitech_Extreme_3D_pro-joystick",
                    link_age_s=12.34, mocap_rate_hz=1200.0, frame_age_s=12.5, sigma_p_m=0.3,
                    stage=long, fence_m=-1.25, rejected=123456, keys=tuple(help_lines()),
                    events=events)


def test_the_busiest_dashboard_fits_80_by_24() -> None:
    lines = _screen(render(_busiest(), "a_mission_with_a_rather_long_name_indeed"))
    assert len(lines) <= 24, "\n".join(lines)
    assert all(len(line) <= 80 for line in lines), "\n".join(lines)
    text = "\n".join(lines)
    # what matters is still there: the state, how far, the reason cut with "...", the keys
    assert "mission / hovering" in text and "reached 12 of 15" in text
    assert "no pose of rigid body 'drone'" in text and "..." in text
    assert "space EMERGENCY stop" in text and "1.25 m PAST a wall" in text
    assert sum(line.startswith(" warning ") for line in lines) == 3
    assert " q yaw left (CCW) " in text     # a key and its action on one line


def test_waypoints_say_reached() -> None:
    text = "\n".join(_screen(render(Snapshot(waypoint_index=1, waypoints_total=5), "sq")))
    assert "reached 1 of 5" in text and "1 / 5" not in text
