"""Missions that cannot be flown are refused by ``check`` and before the flight (issue 16,
finding 8): an obstacle over the start or a waypoint, an obstacle faster than the drone
flees."""

from __future__ import annotations

from pathlib import Path

import pytest

from mocapnav.cli import main
from mocapnav.config import Config
from mocapnav.errors import ConfigError
from mocapnav.mission import load_mission

from helpers import write_file

HEAD = "name: m\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 1}\n  - {x_m: 2, y_m: 0, z_m: 1}\n"


@pytest.mark.parametrize(("obstacle", "key"), [
    ("{name: box, size_m: [0.6, 0.6], x_m: 0.0, y_m: 0.0}", "sim.start"),
    ("{name: box, size_m: [0.6, 0.6], x_m: 2.2, y_m: 0.0}", "waypoints[1]"),
    ("{name: box, size_m: [0.4, 0.4], path_m: [[2.0, 0.3], [2.0, 2.0]]}", "waypoints[1]"),
])
def test_an_obstacle_over_the_start_or_a_waypoint_is_refused(tmp_path: Path, obstacle: str,
                                                            key: str) -> None:
    p = write_file(tmp_path, "m.yaml", HEAD + f"obstacles:\n  - {obstacle}\n")
    with pytest.raises(ConfigError) as e:
        load_mission(p, Config())
    msg = str(e.value)
    assert msg.startswith(f"{p}: {key}: ") and "overlaps obstacle 'box'" in msg, msg


def test_a_box_just_clear_of_the_hull_is_accepted(tmp_path: Path) -> None:
    # hull radius 0.3 m, half size 0.3 m: centre 0.61 m from the start clears it
    p = write_file(tmp_path, "m.yaml", HEAD + "obstacles:\n  - {name: box, size_m: [0.6, 0.6],"
                   " x_m: 0.0, y_m: 0.61}\n")
    assert load_mission(p, Config()).obstacles


def test_an_obstacle_faster_than_the_drone_flees_is_refused_by_check(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = write_file(tmp_path, "m.yaml", HEAD + "obstacles:\n  - {name: w, size_m: [0.4, 0.4], "
                   "path_m: [[-2, 1], [2, 1]], speed_mps: 3.0}\n")
    assert main(["check", str(p)]) == 2
    err = capsys.readouterr().err
    assert "obstacles[0].speed_mps: expected at most 0.5 m/s" in err and "got 3" in err


# -- names as the flight will use them --------------------------------------------------------
def test_a_rigid_body_name_no_mocap_can_stream_is_refused_by_check(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_file(tmp_path, "c.yaml", "drone:\n  rigid_body: " + "a" * 100_000 + "\n")
    assert main(["check", "missions/hover.yaml", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "drone.rigid_body: expected a rigid-body name of 1 to 255 characters, got 100000" \
        in err
    p = write_file(tmp_path, "m.yaml", HEAD + 'obstacles:\n  - {name: "a\\tb", size_m: [0.4, '
                   '0.4], x_m: 2, y_m: 2}\n')
    assert main(["check", str(p)]) == 2
    assert "obstacles[0].name: expected a rigid-body name without control characters" in \
        capsys.readouterr().err


def test_a_vrpn_device_name_too_long_is_refused_before_the_flight(
        capsys: pytest.CaptureFixture[str]) -> None:
    name = "a" * 300
    assert main(["fly", "missions/hover.yaml", "--headless", "--no-log", "--mocap",
                 f"vrpn://{name}@tcp://127.0.0.1:9", "--link", "ardrone://127.0.0.1:9"]) == 2
    assert "--mocap: the device name: expected a rigid-body name of 1 to 255" in \
        capsys.readouterr().err


def test_a_log_that_cannot_be_created_is_refused_with_exit_2(
        capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 16 (finding 9): docs/safety.md says a --log that cannot be written is bad input
    (exit 2, before anything flies); /dev/full takes the header and fails it."""
    assert main(["fly", "missions/hover.yaml", "--fast", "--headless", "--log", "/dev/full"]) \
        == 2
    assert "/dev/full: cannot write the flight log" in capsys.readouterr().err
