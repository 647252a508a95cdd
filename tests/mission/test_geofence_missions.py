"""Missions against the geofence: a waypoint, the start or an obstacle point outside the fence
box is refused by ``load_mission`` and by ``mocapnav check`` (exit 2, the file and the key path);
a bigger or disabled fence accepts it; the fence's config keys are validated; every shipped
mission passes with the default fence."""

from __future__ import annotations

from pathlib import Path

import pytest

from mocapnav.cli import main
from mocapnav.config import Config, load_config
from mocapnav.errors import ConfigError
from mocapnav.mission import load_mission

from helpers import write_file

ROOT = Path(__file__).resolve().parents[2]
CFG = Config()
FAR = ("name: far\nwaypoints:\n  - {x_m: 0.0, y_m: 0.0, z_m: 1.0}\n"
       "  - {x_m: 50.0, y_m: 0.0, z_m: 1.0}\n")
FAR_MSG = ("waypoints[1]: outside the geofence: (50.0, 0.0, 1.0) is 47.0 m past x_max_m 3.0 "
           "(geofence in the config)")
OK = "name: ok\nwaypoints:\n  - {x_m: 1.0, y_m: 0.0, z_m: 1.0}\n"
SHIPPED = sorted([*(ROOT / "missions").rglob("*.yaml"), ROOT / "tests" / "data" /
                  "replay_hover.yaml"])


def _refused(p: Path, key: str, expected: str, cfg: Config = CFG) -> str:
    with pytest.raises(ConfigError) as e:
        load_mission(p, cfg)
    msg = str(e.value)
    assert msg.startswith(f"{p}: {key}: outside the geofence: "), msg
    assert expected in msg and msg.endswith("(geofence in the config)"), msg
    return msg


def test_a_far_waypoint_is_refused(tmp_path: Path) -> None:
    p = write_file(tmp_path, "far.yaml", FAR)
    assert _refused(p, "waypoints[1]", "47.0 m past x_max_m 3.0") == f"{p}: {FAR_MSG}"


def test_check_refuses_a_far_waypoint_with_exit_code_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = write_file(tmp_path, "far.yaml", FAR)
    assert main(["check", str(p)]) == 2
    out, err = capsys.readouterr()
    assert err == f"mocapnav: error: {p}: {FAR_MSG}\n" and out == ""
    cfg = ROOT / "configs" / "default.yaml"
    assert main(["check", str(p), "--config", str(cfg)]) == 2
    assert capsys.readouterr().err.startswith(f"mocapnav: error: {p}: waypoints[1]: ")


@pytest.mark.parametrize(("extra", "key", "expected"), [
    ("obstacles:\n  - {name: w, size_m: [0.4, 0.4], path_m: [[0, 0], [1, 3.5], [0, 1]]}\n",
     "obstacles[0].path_m[1]", "(1.0, 3.5) is 0.5 m past y_max_m 3.0"),
    ("obstacles:\n  - {name: b, size_m: [0.4, 0.4], x_m: 0, y_m: 0}\n"
     "  - {name: c, size_m: [0.4, 0.4], x_m: -4, y_m: 0}\n",
     "obstacles[1]", "(-4.0, 0.0) is 1.0 m past x_min_m -3.0"),
    ("sim: {start: {x_m: 0, y_m: -3.5}}\n", "sim.start", "0.5 m past y_min_m -3.0"),
    ("sim: {start: {x_m: 0, y_m: 0, z_m: 3.0}}\n", "sim.start", "0.5 m past z_max_m 2.5"),
])
def test_obstacles_and_the_start_outside_are_refused(tmp_path: Path, extra: str, key: str,
                                                     expected: str) -> None:
    _refused(write_file(tmp_path, "m.yaml", OK + extra), key, expected)


@pytest.mark.parametrize(("waypoint", "expected"), [
    ("{x_m: 0, y_m: 0, z_m: 2.6}", "(0.0, 0.0, 2.6) is 0.1 m past z_max_m 2.5"),
    ("{x_m: 3.5, y_m: -3.25, z_m: 1}", "0.5 m past x_max_m 3.0 and 0.25 m past y_min_m -3.0"),
])
def test_waypoint_z_and_corners_are_checked(tmp_path: Path, waypoint: str,
                                            expected: str) -> None:
    p = write_file(tmp_path, "m.yaml", f"name: m\nwaypoints:\n  - {{x_m: 0, y_m: 0, z_m: 1}}\n"
                                   f"  - {waypoint}\n")
    _refused(p, "waypoints[1]", expected)


def test_the_walls_themselves_are_inside(tmp_path: Path) -> None:
    m = load_mission(write_file(tmp_path, "m.yaml", (
        "name: edge\nwaypoints:\n  - {x_m: 3, y_m: -3, z_m: 2.5}\n  - {x_m: -3, y_m: 3, z_m: 0}\n"
        "obstacles:\n  - {name: w, size_m: [0.4, 0.4], path_m: [[-3, -3], [3, 3]]}\n"
        "sim: {start: {x_m: 3, y_m: 3, z_m: 0}}\n")), CFG)
    assert len(m.waypoints) == 2


def test_the_start_may_stand_on_the_ground_below_a_raised_floor(tmp_path: Path) -> None:
    cfg = load_config(write_file(tmp_path, "c.yaml", "geofence: {z_min_m: 0.5}\n"))
    m = load_mission(write_file(tmp_path, "m.yaml", OK + "sim: {start: {x_m: 0, y_m: 0}}\n"), cfg)
    assert m.start_p_w_m == (0.0, 0.0, 0.0)
    p = write_file(tmp_path, "low.yaml", OK + "sim: {start: {z_m: 0.2}}\n")   # not on the ground
    _refused(p, "sim.start", "0.3 m past z_min_m 0.5", cfg)
    p = write_file(tmp_path, "wp.yaml", "name: w\nwaypoints:\n  - {x_m: 0, y_m: 0, z_m: 0.25}\n")
    _refused(p, "waypoints[0]", "0.25 m past z_min_m 0.5", cfg)


def test_a_bigger_fence_accepts_and_check_exits_0(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = write_file(tmp_path, "far.yaml", FAR + "obstacles:\n  - {name: w, size_m: [0.4, 0.4], "
                                           "path_m: [[0, 1], [40, 1]]}\n")
    c = write_file(tmp_path, "hall.yaml", "geofence: {x_max_m: 60.0}\n")
    assert load_mission(p, load_config(c)).waypoints[1].p_w_m == (50.0, 0.0, 1.0)
    assert main(["check", str(p), "--config", str(c)]) == 0
    assert ": ok: mission 'far'" in capsys.readouterr().out


def test_a_disabled_fence_accepts(tmp_path: Path) -> None:
    p = write_file(tmp_path, "far.yaml", FAR + "sim: {start: {x_m: -40, y_m: 10}}\n")
    cfg = load_config(write_file(tmp_path, "c.yaml", "geofence: {enabled: false}\n"))
    assert load_mission(p, cfg).start_p_w_m == (-40.0, 10.0, 0.0)


def test_without_a_config_only_the_files_own_bounds_apply(tmp_path: Path) -> None:
    """The fence is the config's: ``load_mission(path)`` alone does not apply it (the CLI
    always passes a config, the built-in defaults without ``--config``)."""
    assert load_mission(write_file(tmp_path, "far.yaml", FAR)).waypoints[1].p_w_m[0] == 50.0


# -- navigation lists: checked line by line ------------------------------------------------------
def test_a_navigation_list_outside_names_the_line(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    nav = write_file(tmp_path, "path.txt", "0 0 1 0\n# far\n0 5 1 0\n")
    msg = (f"{nav}: line 3: outside the geofence: (0.0, 5.0, 1.0) is 2.0 m past y_max_m 3.0 "
           "(geofence in the config)")
    with pytest.raises(ConfigError) as e:
        load_mission(nav, CFG)
    assert str(e.value) == msg
    m = write_file(tmp_path, "m.yaml", "name: n\nnavigation_list: path.txt\n")
    with pytest.raises(ConfigError) as e:
        load_mission(m, CFG)
    assert str(e.value) == msg
    assert main(["check", str(nav)]) == 2
    assert capsys.readouterr().err == f"mocapnav: error: {msg}\n"


def test_a_navigation_list_keeps_its_own_bounds_first(tmp_path: Path) -> None:
    nav = write_file(tmp_path, "path.txt", "0 0 -1 0\n")
    with pytest.raises(ConfigError, match=r"line 1: z_m: expected a number >= 0"):
        load_mission(nav, CFG)


# -- the config section -------------------------------------------------------------------------
@pytest.mark.parametrize(("text", "key", "expected"), [
    ("geofence: {x_max_m: -4.0}\n", "geofence.x_max_m", "expected a number > x_min_m (-3.0)"),
    ("geofence: {z_min_m: 1.0, z_max_m: 1.0}\n", "geofence.z_max_m", "> z_min_m (1.0)"),
    ("geofence: {margin_m: 2.0}\n", "geofence.margin_m", "expected a number < 1.25"),
    ("geofence: {breach_m: -0.1}\n", "geofence.breach_m", ">= 0"),
    ("geofence: {repulsion_max_mps: .nan}\n", "geofence.repulsion_max_mps", "finite"),
    ("geofence: {enabled: 1}\n", "geofence.enabled", "expected true or false"),
    ("geofence: {x_max: 4}\n", "geofence.x_max", "unknown key"),
])
def test_bad_fence_config_names_the_key(tmp_path: Path, text: str, key: str,
                                        expected: str) -> None:
    p = write_file(tmp_path, "c.yaml", text)
    with pytest.raises(ConfigError) as e:
        load_config(p)
    assert str(e.value).startswith(f"{p}: {key}: ") and expected in str(e.value), str(e.value)


def test_default_yaml_carries_the_fence() -> None:
    cfg = load_config(ROOT / "configs" / "default.yaml")
    assert cfg.geofence == Config().geofence and cfg.geofence.enabled
    text = (ROOT / "configs" / "default.yaml").read_text(encoding="utf-8")
    assert "\ngeofence:" in text


# -- shipped missions ---------------------------------------------------------------------------
@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_shipped_missions_are_inside_the_default_fence(
        path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = load_mission(path, CFG)
    assert m.waypoints
    assert main(["check", str(path)]) == 0
    assert ": ok: mission" in capsys.readouterr().out
