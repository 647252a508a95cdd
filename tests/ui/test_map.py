"""The dashboard's top-down map (ui/map.py) on a known scene, the dashboard's layout with it
at 80x24 and larger (ui/dashboard.py screen), and a flight's snapshots carrying what it draws."""

from __future__ import annotations

import math
from pathlib import Path

from rich.console import Console

from mocapnav.config import Config
from mocapnav.core.avoidance import AvoidanceOutput
from mocapnav.core.types import Estimate, Obstacle, Setpoint, VelocityCommand
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import fly_simulated
from mocapnav.runtime.flight import Snapshot
from mocapnav.ui.dashboard import fence_box, map_scene, screen
from mocapnav.ui.map import STYLES, MapScene, cells, render_map

ROOT = Path(__file__).resolve().parents[2]
FENCE = (-3.0, 3.0, -3.0, 3.0)
BOX = Obstacle("box", (1.0, 0.0), (0.5, 0.5))
WALKER = Obstacle("walker", (-2.0, 1.0), (0.4, 0.4), 0.0, (0.5, 0.0))   # 0.5 m/s along +x
SCENE = MapScene(drone_w_m=(0.0, -1.5), yaw_w_rad=math.pi / 2, setpoint_w_m=(0.0, 2.0),
                 route_w_m=((-0.5, 0.0), (0.0, 2.0)), obstacles=(BOX, WALKER), fence_w_m=FENCE)


def _at(lines: list[str], row: int, col: int) -> str:
    return lines[row][col]


def test_a_known_scene_puts_each_thing_in_its_cell() -> None:
    # 25 columns over the 6 m fence: 0.25 m a column, 0.5 m a row, 13 rows (of 20 allowed);
    # the cell of (x, y) is row 6 - 2 y, column 12 + 4 x
    lines, styles, col_m = cells(SCENE, 25, 20)
    assert col_m == 0.25 and len(lines) == 13 and all(len(line) == 25 for line in lines)
    assert (lines[0][0], lines[0][24], lines[12][0], lines[12][24]) == ("┌", "┐", "└", "┘")
    assert set(lines[0][1:24]) == {"─"} and lines[5][0] == "│" and lines[5][24] == "│"
    assert _at(lines, 9, 12) == "@" and _at(lines, 8, 12) == "↑"     # facing +y: up
    assert _at(lines, 2, 12) == "X"                                  # the setpoint
    assert lines[6][15:18] == "###" and lines[6][14] != "#" and lines[6][18] != "#"
    assert lines[5][15:18] != "###"                                  # the box is one row
    # the walker at (-2, 1), 2 s ahead at (-1, 1): its body, the trail, the arrow
    assert lines[4][4:9] == "#:::→"
    assert _at(lines, 6, 10) == "o"                                  # the route's corner
    assert {_at(lines, r, c) for r, c in ((7, 11), (8, 11))} == {"·"}   # drone -> corner
    assert styles[9][12] == STYLES["@"] and styles[6][15] == STYLES["#"]


def test_the_heading_arrow_turns_with_the_yaw() -> None:
    for yaw_deg, ch, (dr, dc) in ((0, "→", (0, 1)), (180, "←", (0, -1)), (-90, "↓", (1, 0)),
                                  (45, "↗", (-1, 1))):
        # square cells in metres (two columns to a row): 45 deg is the diagonal cell
        scene = MapScene(drone_w_m=(0.0, 0.0), yaw_w_rad=math.radians(yaw_deg),
                         fence_w_m=FENCE)
        lines, _, _ = cells(scene, 25, 20)
        ch_got = lines[6 + dr][12 + dc] if yaw_deg != 45 else lines[5][13]
        assert lines[6][12] == "@" and ch_got == ch, (yaw_deg, "\n".join(lines))


def test_without_a_fence_the_view_holds_everything_drawn() -> None:
    scene = MapScene(drone_w_m=(10.0, 10.0), yaw_w_rad=0.0, setpoint_w_m=(14.0, 10.0),
                     obstacles=(Obstacle("b", (12.0, 11.0), (0.4, 0.4)),))
    lines, _, _ = cells(scene, 30, 12)
    text = "\n".join(lines)
    assert text.count("@") == 1 and text.count("X") == 1 and "#" in text
    assert not any(ch in text for ch in "┌┐└┘")
    row = next(r for r, line in enumerate(lines) if "@" in line)
    assert lines[row].index("@") < lines[row].index("X")             # +x is to the right


def test_a_drone_outside_the_fence_is_still_on_the_map() -> None:
    scene = MapScene(drone_w_m=(4.5, 0.0), yaw_w_rad=0.0, fence_w_m=FENCE)
    lines, _, _ = cells(scene, 30, 20)
    assert "@" in "\n".join(lines) and "┐" in "\n".join(lines)


def test_render_map_is_the_grid_then_the_legend() -> None:
    text = render_map(SCENE, 25, 15)
    plain = text.plain.split("\n")
    assert plain[:13] == cells(SCENE, 25, 15)[0]
    assert plain[13].startswith("@→drone X goal") and "0.25 m/col" in plain[14]
    wide = render_map(SCENE, 30, 15).plain.split("\n")
    assert wide[-2].startswith("@→ drone  X setpoint  · route") and "m/col" in wide[-1]
    narrow = render_map(SCENE, 22, 15).plain.split("\n")
    assert all(len(line) <= 22 for line in narrow) and "m/col" in narrow[-1]


def _busy_snapshot() -> Snapshot:
    from mocapnav.core.pilot import help_lines
    from mocapnav.core.supervisor import Event, EventKind

    est = Estimate(3.0, (0.0, -1.5, 1.0), math.pi / 2, (0.0, 0.3, 0.0), 0.0, (0.0,) * 3, 0.0,
                   (0.0,) * 3, 0.0, coasting=False)
    long = "the rigid body's x axis is not along the drone's nose: " * 3
    return Snapshot(t_s=3.0, estimate=est, setpoint=Setpoint((0.0, 2.0, 1.0), 0.0),
                    avoidance=AvoidanceOutput(VelocityCommand((0.3, 0.0, 0.0), 0.0),
                                              (0.0, 0.1), 0.42, False, 0.31,
                                              route_w_m=((-0.5, 0.0), (0.0, 2.0))),
                    obstacles=(BOX, WALKER), stage=long, keys=tuple(help_lines()),
                    link_age_s=0.02, mocap_rate_hz=120.0, frame_age_s=0.01, rejected=3,
                    events=[Event(1.0 + i, EventKind.WARNING, f"{i}: {long}") for i in range(5)])


def _screen(width: int, height: int) -> list[str]:
    console = Console(width=width, height=height, color_system=None, record=True)
    console.print(screen(_busy_snapshot(), "crowded", FENCE, width, height))
    return console.export_text().rstrip("\n").split("\n")


def test_the_dashboard_with_its_map_fits_80_by_24() -> None:
    lines = _screen(80, 24)
    assert len(lines) <= 24 and all(len(line) <= 80 for line in lines), "\n".join(lines)
    text = "\n".join(lines)
    # the map beside the state table: fence, drone, heading, setpoint, boxes, the walker
    assert "┌" in text and "┘" in text and "@" in text and "↑" in text and "X" in text
    assert "#:" in text and "→" in text and "m/col" in text
    drone_row = next(line for line in lines if "@" in line and "drone" not in line)
    assert drone_row.index("@") > 57                                  # in the right column
    # the table's rows and the messages are all still there
    assert "position w m" in text and "+0.00  -1.50  +1.00" in text
    assert sum(line.startswith(" warning ") for line in lines) == 3
    assert "space EMERGENCY stop" in text and " q yaw left (CCW) " in text


def test_a_larger_terminal_gets_the_full_table_and_a_larger_map() -> None:
    lines = _screen(140, 50)
    assert len(lines) <= 50 and all(len(line) <= 140 for line in lines)
    text = "\n".join(lines)
    top = [line for line in lines if "┌" in line][0]
    assert top.index("┌") == 81                                       # beside 80 columns
    assert top.count("─") > 40
    assert "120 Hz  last pose 10 ms ago  3 dropped" in text           # not cut: full width


def test_a_terminal_too_narrow_for_the_map_shows_the_table() -> None:
    lines = _screen(60, 24)
    assert all(len(line) <= 60 for line in lines)
    assert "@" not in "\n".join(lines) and "position w m" in "\n".join(lines)


def test_map_scene_reads_the_snapshot() -> None:
    s = map_scene(_busy_snapshot(), FENCE)
    assert s.drone_w_m == (0.0, -1.5) and s.yaw_w_rad == math.pi / 2
    assert s.setpoint_w_m == (0.0, 2.0) and s.route_w_m == ((-0.5, 0.0), (0.0, 2.0))
    assert s.obstacles == (BOX, WALKER)
    empty = map_scene(Snapshot())
    assert empty.drone_w_m is None and empty.obstacles == () and empty.route_w_m == ()
    assert fence_box(Config().geofence) == FENCE
    from dataclasses import replace
    assert fence_box(replace(Config().geofence, enabled=False)) is None


def test_a_flight_snapshot_carries_the_tracked_walker_and_the_route() -> None:
    """moving_obstacle flown: what the map draws comes from the flight (the walker's track
    velocity and the field's route)."""
    cfg = Config()
    mission = load_mission(ROOT / "missions/thesis/moving_obstacle.yaml", cfg)
    seen = {"walker_mps": 0.0, "route": 0}

    def look(snap: Snapshot) -> None:
        for ob in snap.obstacles:
            seen["walker_mps"] = max(seen["walker_mps"], math.hypot(*ob.v_w_mps))
        if snap.avoidance is not None and len(snap.avoidance.route_w_m) > 1:
            seen["route"] += 1
            if seen["route"] == 1:
                lines, _, _ = cells(map_scene(snap, fence_box(cfg.geofence)), 40, 20)
                assert "@" in "\n".join(lines) and "o" in "\n".join(lines)

    fly_simulated(cfg, mission, fast=True, seed=0, on_snapshot=look)
    assert 0.2 < seen["walker_mps"] < 0.4            # it walks at 0.3 m/s
    assert seen["route"] > 0


def test_the_live_dashboard_draws_the_map_at_the_terminal_size() -> None:
    import io

    from mocapnav.ui.dashboard import Dashboard

    cfg = Config()
    console = Console(file=io.StringIO(), width=80, height=24, record=True,
                      force_terminal=True, color_system=None)
    dash = Dashboard(load_mission(ROOT / "missions/crowded.yaml", cfg), console, cfg.geofence)
    dash.start()
    dash.update(_busy_snapshot())
    dash.stop()
    text = console.export_text()
    assert "┌" in text and "@" in text and "m/col" in text and "space EMERGENCY stop" in text
    # the map's column next to the narrowed table (as screen(..., 80, 24) lays it out)
    assert any(line.rstrip().endswith("┐") and "phase" in line for line in text.split("\n"))
