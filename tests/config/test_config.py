"""Config and mission validation: unknown keys, wrong types, out-of-range values and missing
keys are refused with the file and the key path; the shipped files load."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from mocapnav.config import Config, load_config
from mocapnav.core.supervisor import OnFinish
from mocapnav.errors import ConfigError
from mocapnav.mission import load_mission

from helpers import write_file

ROOT = Path(__file__).resolve().parents[2]


def test_default_yaml_equals_builtin_defaults() -> None:
    assert load_config(ROOT / "configs" / "default.yaml") == Config()


def test_user_config_overrides_a_subset(tmp_path: Path) -> None:
    p = write_file(tmp_path, "c.yaml", "controller:\n  x: {kp_per_s: 0.7}\nsim: {seed: 5}\n")
    cfg = load_config(p)
    assert cfg.controller.x.kp_per_s == 0.7
    assert cfg.controller.x.ki_per_s2 == Config().controller.x.ki_per_s2   # untouched siblings
    assert cfg.controller.y == Config().controller.y
    assert cfg.sim.seed == 5
    assert dataclasses.replace(cfg, controller=Config().controller,
                               sim=Config().sim) == Config()


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        ("controler: {}\n", "controler", "unknown key"),
        ("controller:\n  x: {kp: 1}\n", "controller.x.kp", "unknown key"),
        ("controller:\n  x: {kp_per_s: fast}\n", "controller.x.kp_per_s", "expected a number"),
        ("controller:\n  x: {kp_per_s: -1}\n", "controller.x.kp_per_s", ">= 0"),
        ("estimator: {accel_noise_xyz_mps2: [1, 2]}\n", "estimator.accel_noise_xyz_mps2",
         "3 items"),
        ("estimator: {coast_period_s: 0}\n", "estimator.coast_period_s", ">= 0.0001"),
        ("avoidance: {blend: 1.5}\n", "avoidance.blend", "<= 1"),
        ("sim: {seed: 1.5}\n", "sim.seed", "expected an integer"),
        ("sim: {mocap: {rate_hz: 50}}\n", "sim.mocap.rate_hz", ">= 100"),
        ("drone: {rigid_body: 7}\n", "drone.rigid_body", "expected a string"),
        ("drone: [1, 2]\n", "drone", "expected a mapping"),
        ("navigator: {yaw_tolerance_deg: .nan}\n", "navigator.yaw_tolerance_deg", "finite"),
        ("sim: {vehicle: {tau_tilt_s: true}}\n", "sim.vehicle.tau_tilt_s", "expected a number"),
    ],
)
def test_bad_config_names_file_and_key(tmp_path: Path, text: str, key: str,
                                       expected: str) -> None:
    p = write_file(tmp_path, "bad.yaml", text)
    with pytest.raises(ConfigError) as e:
        load_config(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: {key}: "), msg
    assert expected in msg


def test_config_not_yaml_names_line(tmp_path: Path) -> None:
    p = write_file(tmp_path, "broken.yaml", "drone:\n  rigid_body: [unclosed\n")
    with pytest.raises(ConfigError, match=r"broken.yaml: not valid YAML \(line \d+"):
        load_config(p)


def test_missing_config_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="file not found"):
        load_config(tmp_path / "nope.yaml")


GOOD = """
name: t
waypoints:
  - {x_m: 1.0, y_m: 0.0, z_m: 1.0, yaw_deg: 90, hold_s: 1.0}
  - {x_m: 1.0, y_m: 1.0, z_m: 1.0}
"""


def test_good_mission_units_converted(tmp_path: Path) -> None:
    m = load_mission(write_file(tmp_path, "m.yaml", GOOD))
    assert m.waypoints[0].p_w_m == (1.0, 0.0, 1.0)
    assert m.waypoints[0].yaw_w_rad == pytest.approx(math.pi / 2)
    assert m.waypoints[1].yaw_w_rad is None and m.waypoints[1].hold_s == 0.0
    assert m.tolerance.position_m == 0.2
    assert m.tolerance.yaw_rad == pytest.approx(0.15, abs=1e-3)
    assert m.on_finish is OnFinish.LAND


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        (GOOD + "colour: red\n", "colour", "unknown key"),
        (GOOD.replace("yaw_deg: 90", "yaw_deg: north"), "waypoints[0].yaw_deg",
         "expected a number, got 'north'"),
        (GOOD.replace("z_m: 1.0}", "z_m: -1.0}"), "waypoints[1].z_m", ">= 0"),
        (GOOD.replace("hold_s: 1.0", "hold_s: -2"), "waypoints[0].hold_s", ">= 0"),
        (GOOD.replace("{x_m: 1.0, y_m: 1.0, z_m: 1.0}", "{x_m: 1.0, z_m: 1.0}"),
         "waypoints[1].y_m", "missing required key"),
        (GOOD + "on_finish: crash\n", "on_finish", "expected one of land, hover"),
        (GOOD + "tolerance: {position_m: 0}\n", "tolerance.position_m", "> 0"),
        (GOOD + "obstacles:\n  - {name: b, size_m: [0.4], x_m: 0, y_m: 0}\n",
         "obstacles[0].size_m", "2 items"),
        (GOOD + "obstacles:\n  - {name: b, size_m: [0.4, 0.4], x_m: 0}\n",
         "obstacles[0].y_m", "static obstacle needs"),
        (GOOD + "obstacles:\n  - {name: b, size_m: [0.4, 0.4]}\n", "obstacles[0]",
         "either x_m and y_m"),
        (GOOD + "obstacles:\n  - {name: drone, size_m: [0.4, 0.4], x_m: 0, y_m: 0}\n",
         "obstacles[0].name", "unique"),
        (GOOD + "sim: {occlusions: [{start_s: 1, duration_s: 0}]}\n",
         "sim.occlusions[0].duration_s", "> 0"),
        (GOOD + "sim: {occlusions: [{start_s: 1, duration_s: 2, mode: gone}]}\n",
         "sim.occlusions[0].mode", "absent, untracked"),
        (GOOD + "sim: {start: {x_m: 0, heading: 1}}\n", "sim.start.heading", "unknown key"),
        (GOOD + "timeout_s: 0\n", "timeout_s", "> 0"),
        ("name: t\nwaypoints: []\n", "waypoints", "at least one"),
        ("waypoints: [{x_m: 0, y_m: 0, z_m: 1}]\n", "name", "missing required key"),
        ("- 1\n- 2\n", "<top>", "expected a mapping"),
    ],
)
def test_bad_mission_names_file_and_key(tmp_path: Path, text: str, key: str,
                                        expected: str) -> None:
    p = write_file(tmp_path, "bad.yaml", text)
    with pytest.raises(ConfigError) as e:
        load_mission(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: {key}: "), msg
    assert expected in msg


def test_navigation_list_mission(tmp_path: Path) -> None:
    p = write_file(tmp_path, "path.txt", "0 0 1 0\n1 0 1 1.5708\n\n# back\n0 0 1 0")
    m = load_mission(p)
    assert [w.p_w_m for w in m.waypoints] == [(0, 0, 1), (1, 0, 1), (0, 0, 1)]
    assert m.waypoints[1].yaw_w_rad == pytest.approx(1.5708)


def test_navigation_list_referenced_from_yaml(tmp_path: Path) -> None:
    write_file(tmp_path, "path.txt", "0 0 1 0\n0.5 0 1 0\n")
    m = load_mission(write_file(tmp_path, "m.yaml", "name: n\nnavigation_list: path.txt\n"))
    assert len(m.waypoints) == 2


def test_bad_navigation_list_names_line(tmp_path: Path) -> None:
    p = write_file(tmp_path, "path.txt", "0 0 1 0\n1 0 one 0\n")
    with pytest.raises(ConfigError, match=r"path.txt: line 2: expected numbers"):
        load_mission(p)


@pytest.mark.parametrize("path", sorted((ROOT / "missions").rglob("*.yaml")),
                         ids=lambda p: p.name)
def test_shipped_missions_load(path: Path) -> None:
    assert load_mission(path).waypoints
