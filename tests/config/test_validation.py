"""Validation that refuses what cannot fly: every number finite, of sane size and within its
physical bounds; YAML 1.2 numbers; duplicate keys and absurd nesting refused; the NatNet
multicast group checked; the same rules for navigation lists and for ``--seed``.

Each case drives the real loaders (``load_config``, ``load_mission``) or the CLI (``check``
must exit 2 with ``mocapnav: error: FILE: KEY PATH: expected ...`` and no traceback).
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Iterator
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import pytest

from mocapnav.cli import main
from mocapnav.config import Config, load_config
from mocapnav.core.avoidance import AvoidanceParams
from mocapnav.errors import ConfigError
from mocapnav.mission import load_mission

from helpers import write_file

ROOT = Path(__file__).resolve().parents[2]
HUGE = "9" * 400                     # a 400-digit integer
GOOD = "name: t\nwaypoints:\n  - {x_m: 1.0, y_m: 0.0, z_m: 1.0, hold_s: 1.0}\n"


def _refused(load: Any, p: Path, key: str, expected: str = "expected") -> str:
    with pytest.raises(ConfigError) as e:
        load(p)
    msg = str(e.value)
    assert msg.startswith(f"{p}: {key}: "), msg
    assert expected in msg, msg
    return msg


# -- every number key of the config, found from the dataclasses ----------------------------------
def _number_keys(cls: type, prefix: str = "") -> Iterator[tuple[str, Any, Any]]:
    """(dotted key path, type, default) of every int, float or tuple-of-float key."""
    hints = get_type_hints(cls)
    default = cls()
    for f in dataclasses.fields(cls):
        tp, path = hints[f.name], f"{prefix}{f.name}"
        if dataclasses.is_dataclass(tp):
            yield from _number_keys(tp, path + ".")
        elif tp in (int, float) or get_origin(tp) is tuple:
            yield path, tp, getattr(default, f.name)


NUMBER_KEYS = list(_number_keys(Config))
FLOAT_KEYS = [(k, tp, d) for k, tp, d in NUMBER_KEYS
              if tp is not int and not (get_origin(tp) is tuple
                                        and all(a is int for a in get_args(tp)))]


def _yaml_for(key: str, tp: Any, default: Any, literal: str) -> tuple[str, str]:
    """A config setting ``key`` to ``literal`` (the first item of a tuple key), and the key
    path an error must name."""
    if get_origin(tp) is tuple:
        literal = "[" + ", ".join([literal, *map(repr, default[1:])]) + "]"
        key += "[0]"
    *sections, leaf = key.split(".")
    text = ""
    for depth, s in enumerate(sections):
        text += "  " * depth + f"{s}:\n"
    return text + "  " * len(sections) + f"{leaf.split('[')[0]}: {literal}\n", key


def test_the_number_keys_are_found() -> None:
    keys = {k for k, _, _ in NUMBER_KEYS}
    assert {"controller.x.kp_per_s", "estimator.coast_period_s", "sim.seed",
            "estimator.meas_sigma_xyz_m", "sim.wind.mean_w_mps", "avoidance.centre_m"} <= keys
    assert len(keys) > 60


@pytest.mark.parametrize(("key", "tp", "default"), NUMBER_KEYS, ids=[k for k, *_ in NUMBER_KEYS])
def test_every_config_number_refuses_a_400_digit_integer(tmp_path: Path, key: str, tp: Any,
                                                         default: Any) -> None:
    text, key = _yaml_for(key, tp, default, HUGE)
    _refused(load_config, write_file(tmp_path, "c.yaml", text), key,
             "expected a number of sane size (|n| < 2**63), got an integer of 400 digits")


def test_a_5000_digit_integer_is_refused_without_converting_it(tmp_path: Path) -> None:
    p = write_file(tmp_path, "c.yaml", f"controller:\n  x: {{kp_per_s: {'9' * 5000}}}\n")
    _refused(load_config, p, "controller.x.kp_per_s", "an integer of 5000 digits")
    p = write_file(tmp_path, "m.yaml", GOOD + f"sim: {{seed: -{'1' * 5000}}}\n")
    _refused(load_mission, p, "sim.seed", "an integer of 5000 digits")


@pytest.mark.parametrize("literal", [".nan", ".inf", "-.inf", "1e400"])
@pytest.mark.parametrize(("key", "tp", "default"), FLOAT_KEYS, ids=[k for k, *_ in FLOAT_KEYS])
def test_every_config_float_refuses_non_finite(tmp_path: Path, key: str, tp: Any, default: Any,
                                               literal: str) -> None:
    text, key = _yaml_for(key, tp, default, literal)
    _refused(load_config, write_file(tmp_path, "c.yaml", text), key, "expected a finite number")


@pytest.mark.parametrize(("key", "tp", "default"), NUMBER_KEYS, ids=[k for k, *_ in NUMBER_KEYS])
def test_every_config_number_has_an_upper_bound(tmp_path: Path, key: str, tp: Any,
                                                default: Any) -> None:
    ints = tp is int or (get_origin(tp) is tuple and all(a is int for a in get_args(tp)))
    literal = str(2**62) if ints else "1.0e+308"    # sane size, absurd value
    text, key = _yaml_for(key, tp, default, literal)
    _refused(load_config, write_file(tmp_path, "c.yaml", text), key, "<")


@pytest.mark.parametrize(("text", "key", "expected"), [
    ("estimator: {coast_period_s: 1.0e-300}\n", "estimator.coast_period_s", ">= 0.0001"),
    ("sim: {vehicle: {substep_s: 1.0e-9}}\n", "sim.vehicle.substep_s", ">= 0.0001"),
    ("sim: {wind: {tau_s: 1.0e-300}}\n", "sim.wind.tau_s", ">= 0.0001"),
    ("navigator: {nominal_speed_mps: 1.0e-300}\n", "navigator.nominal_speed_mps", ">= 0.01"),
    ("estimator: {meas_sigma_xyz_m: [1.0e-300, 0.01, 0.01]}\n",
     "estimator.meas_sigma_xyz_m[0]", ">= 1e-06"),
    ("navigator: {takeoff_timeout_s: 90000}\n", "navigator.takeoff_timeout_s", "<= 86400"),
    ("sim: {vehicle: {altitude_max_m: 25}}\n", "sim.vehicle.altitude_max_m", "<= 20"),
    ("sim: {seed: 4294967296}\n", "sim.seed", "<= 4294967295"),
    ("sim: {wind: {mean_w_mps: [0, -1.0e+308]}}\n", "sim.wind.mean_w_mps[1]", ">= -20"),
    ("avoidance: {centre_m: .nan}\n", "avoidance.centre_m", "finite"),   # had no bounds at all
    ("sim: {wind: {mean_w_mps: [.nan, 0]}}\n", "sim.wind.mean_w_mps[0]", "finite"),
])
def test_config_bounds(tmp_path: Path, text: str, key: str, expected: str) -> None:
    _refused(load_config, write_file(tmp_path, "c.yaml", text), key, expected)


def test_config_bounds_are_inclusive_where_documented(tmp_path: Path) -> None:
    cfg = load_config(write_file(tmp_path, "c.yaml", (
        "estimator: {coast_period_s: 0.0001}\nsim: {seed: 4294967295, vehicle: "
        "{altitude_max_m: 20}}\nnavigator: {takeoff_timeout_s: 86400}\n")))
    assert cfg.estimator.coast_period_s == 1e-4 and cfg.sim.seed == 2**32 - 1


def test_checked_refuses_non_finite_even_without_bounds() -> None:
    with pytest.raises(ValueError, match="centre_m: expected a finite number"):
        AvoidanceParams(centre_m=math.nan)


# -- missions -------------------------------------------------------------------------------------
@pytest.mark.parametrize(("text", "key", "expected"), [
    (GOOD.replace("x_m: 1.0", "x_m: .nan"), "waypoints[0].x_m", "finite"),
    (GOOD.replace("y_m: 0.0", "y_m: .inf"), "waypoints[0].y_m", "finite"),
    (GOOD.replace("z_m: 1.0", "z_m: -.inf"), "waypoints[0].z_m", "finite"),
    (GOOD.replace("hold_s: 1.0", "hold_s: .nan"), "waypoints[0].hold_s", "finite"),
    (GOOD.replace("hold_s: 1.0", "yaw_deg: .nan"), "waypoints[0].yaw_deg", "finite"),
    (GOOD.replace("x_m: 1.0", "x_m: 1.0e+308"), "waypoints[0].x_m", "<= 100"),
    (GOOD.replace("y_m: 0.0", "y_m: -100.5"), "waypoints[0].y_m", ">= -100"),
    (GOOD.replace("z_m: 1.0", "z_m: 1.0e+6"), "waypoints[0].z_m", "<= 20"),
    (GOOD.replace("hold_s: 1.0", "hold_s: 1.0e+308"), "waypoints[0].hold_s", "<= 86400"),
    (GOOD.replace("x_m: 1.0", f"x_m: {HUGE}"), "waypoints[0].x_m", "400 digits"),
    (GOOD + "timeout_s: .inf\n", "timeout_s", "finite"),
    (GOOD + "timeout_s: 86401\n", "timeout_s", "<= 86400"),
    (GOOD + "obstacles:\n  - {name: b, size_m: [0.4, 0.4], x_m: .nan, y_m: 0}\n",
     "obstacles[0].x_m", "finite"),
    (GOOD + "obstacles:\n  - {name: b, size_m: [0.4, 0.4], x_m: 0, y_m: 1.0e+308}\n",
     "obstacles[0].y_m", "<= 100"),
    (GOOD + "obstacles:\n  - {name: b, size_m: [.inf, 0.4], x_m: 0, y_m: 0}\n",
     "obstacles[0].size_m[0]", "finite"),
    (GOOD + "obstacles:\n  - {name: b, size_m: [0.4, 1000], x_m: 0, y_m: 0}\n",
     "obstacles[0].size_m[1]", "<= 100"),
    (GOOD + "obstacles:\n  - {name: w, size_m: [0.4, 0.4], path_m: [[0, 0], [.nan, 1]]}\n",
     "obstacles[0].path_m[1][0]", "finite"),
    (GOOD + "obstacles:\n  - {name: w, size_m: [0.4, 0.4], path_m: [[0, 0], [1, 500]]}\n",
     "obstacles[0].path_m[1][1]", "<= 100"),
    (GOOD + "obstacles:\n  - {name: w, size_m: [0.4, 0.4], path_m: [[0, 0]], "
            "speed_mps: 1.0e+308}\n", "obstacles[0].speed_mps", "<= 20"),
    (GOOD + "sim: {start: {x_m: .nan}}\n", "sim.start.x_m", "finite"),
    (GOOD + "sim: {start: {z_m: -0.5}}\n", "sim.start.z_m", ">= 0"),
    (GOOD + "sim: {occlusions: [{start_s: 1.0e+308, duration_s: 1}]}\n",
     "sim.occlusions[0].start_s", "<= 86400"),
    (GOOD + "sim: {wind: {mean_mps: [.nan, 0]}}\n", "sim.wind.mean_mps[0]", "finite"),
    (GOOD + "sim: {wind: {tau_s: 1.0e-300}}\n", "sim.wind.tau_s", ">= 0.0001"),
    (GOOD + "sim: {seed: 4294967296}\n", "sim.seed", "<= 4294967295"),
    (GOOD + "tolerance: {position_m: 1.0e+308}\n", "tolerance.position_m", "<= 100"),
])
def test_mission_numbers_finite_and_bounded(tmp_path: Path, text: str, key: str,
                                            expected: str) -> None:
    _refused(load_mission, write_file(tmp_path, "m.yaml", text), key, expected)


def test_mission_bounds_admit_a_large_room(tmp_path: Path) -> None:
    m = load_mission(write_file(tmp_path, "m.yaml", (
        "name: hall\nwaypoints:\n  - {x_m: -100, y_m: 100, z_m: 20, hold_s: 86400}\n"
        "  - {x_m: 100, y_m: -100, z_m: 0}\ntimeout_s: 86400\n"
        "obstacles:\n  - {name: w, size_m: [100, 0.4], path_m: [[-100, 0], [100, 0]]}\n")))
    assert m.waypoints[0].p_w_m == (-100.0, 100.0, 20.0) and m.timeout_s == 86400.0


# -- navigation lists: the same rules as YAML waypoints -------------------------------------------
@pytest.mark.parametrize(("text", "line", "expected"), [
    ("0 0 1 0\n0 0 -1 0\n", 2, "z_m: expected a number >= 0"),
    ("1e308 0 1 0\n", 1, "x_m: expected a number <= 100"),
    ("0 0 1 0\n\n# far\n0, -1e6, 1, 0\n", 4, "y_m: expected a number >= -100"),
    ("0 0 21 0\n", 1, "z_m: expected a number <= 20"),
    ("0 0 1 nan\n", 1, "finite"),
])
def test_navigation_list_bounds_name_the_line(tmp_path: Path, text: str, line: int,
                                              expected: str) -> None:
    p = write_file(tmp_path, "path.txt", text)
    with pytest.raises(ConfigError) as e:
        load_mission(p)
    assert str(e.value).startswith(f"{p}: line {line}: "), str(e.value)
    assert expected in str(e.value)
    yaml_mission = write_file(tmp_path, "m.yaml", "name: n\nnavigation_list: path.txt\n")
    with pytest.raises(ConfigError, match=rf"path\.txt: line {line}: "):
        load_mission(yaml_mission)


def test_navigation_list_within_bounds_loads(tmp_path: Path) -> None:
    m = load_mission(write_file(tmp_path, "path.txt", "-100 100 20 3.1416\n0 0 0 -7\n"))
    assert [w.p_w_m for w in m.waypoints] == [(-100.0, 100.0, 20.0), (0.0, 0.0, 0.0)]


# -- YAML 1.2 numbers ------------------------------------------------------------------------------
def test_yaml_1_2_numbers_are_numbers(tmp_path: Path) -> None:
    cfg = load_config(write_file(tmp_path, "c.yaml", (
        "controller:\n  x: {kp_per_s: 1e0, ki_per_s2: 5E-1, kd: .5, out_max_mps: 1.5e0}\n"
        "avoidance: {centre_m: -2E-4}\nsim: {seed: 12, vehicle: {hover_bias_period_s: 1e1}}\n"
        "estimator: {coast_period_s: 3e-2}\n")))
    x = cfg.controller.x
    assert (x.kp_per_s, x.ki_per_s2, x.kd, x.out_max_mps) == (1.0, 0.5, 0.5, 1.5)
    assert cfg.avoidance.centre_m == -2e-4
    assert cfg.sim.vehicle.hover_bias_period_s == 10.0 and cfg.estimator.coast_period_s == 0.03
    assert cfg.sim.seed == 12 and isinstance(cfg.sim.seed, int)     # integers stay integers
    m = load_mission(write_file(tmp_path, "m.yaml",
                            "name: t\nwaypoints:\n  - {x_m: -1.5e0, y_m: -.5, z_m: 1e0}\n"))
    assert m.waypoints[0].p_w_m == (-1.5, -0.5, 1.0)


def test_a_quoted_number_is_still_a_string(tmp_path: Path) -> None:
    _refused(load_config, write_file(tmp_path, "c.yaml", "controller:\n  x: {kp_per_s: '1e3'}\n"),
             "controller.x.kp_per_s", "expected a number, got '1e3'")


def test_a_1e3_seed_is_not_an_integer(tmp_path: Path) -> None:
    _refused(load_config, write_file(tmp_path, "c.yaml", "sim: {seed: 1e3}\n"), "sim.seed",
             "expected an integer, got 1000.0")


def test_a_date_like_name_is_a_string(tmp_path: Path) -> None:
    m = load_mission(write_file(tmp_path, "m.yaml", GOOD.replace("name: t", "name: 2024-13-45")))
    assert m.name == "2024-13-45"


# -- duplicate keys -------------------------------------------------------------------------------
@pytest.mark.parametrize(("text", "key", "lines"), [
    ("name: t\nwaypoints:\n  - x_m: 1\n    y_m: 0\n    x_m: 2\n    z_m: 1\n",
     "waypoints[0].x_m", (3, 5)),
    (GOOD + "name: u\n", "name", (1, 4)),
    (GOOD + "sim:\n  start: {x_m: 0, 'x_m': 1}\n", "sim.start.x_m", (5, 5)),
    (GOOD + "sim:\n  wind: {sigma_mps: 0.1}\n  seed: 1\n  wind: {tau_s: 2}\n", "sim.wind",
     (5, 7)),
])
def test_duplicate_mission_keys_are_refused(tmp_path: Path, text: str, key: str,
                                            lines: tuple[int, int]) -> None:
    name = key.rsplit(".", 1)[-1].split("[")[0]
    _refused(load_mission, write_file(tmp_path, "m.yaml", text), key,
             f"duplicate key {name!r} (lines {lines[0]} and {lines[1]})")


def test_duplicate_config_keys_are_refused_at_any_depth(tmp_path: Path) -> None:
    _refused(load_config, write_file(tmp_path, "c.yaml", "sim:\n  vehicle:\n    tau_vz_s: 0.7\n"
                                                     "    tau_vz_s: 0.8\n"),
             "sim.vehicle.tau_vz_s", "duplicate key 'tau_vz_s' (lines 3 and 4)")


def test_a_merge_key_may_still_override(tmp_path: Path) -> None:
    m = load_mission(write_file(tmp_path, "m.yaml", (
        "name: t\nwaypoints:\n  - &w {x_m: 0, y_m: 0, z_m: 1}\n  - {<<: *w, x_m: 1}\n")))
    assert [w.p_w_m for w in m.waypoints] == [(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)]


# -- nesting depth ---------------------------------------------------------------------------------
@pytest.mark.parametrize("opener", ["[", "{a: "])
def test_pathological_nesting_is_refused_before_parsing(tmp_path: Path, opener: str) -> None:
    """5000 levels (PyYAML's scanner is quadratic in them) are counted before it runs."""
    closer = "]" if opener == "[" else "}"
    p = write_file(tmp_path, "deep.yaml", "drone:\n  rigid_body: " + opener * 5000 + "0"
               + closer * 5000 + "\n")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(p))}: expected at most 32 levels "
                                          r".*\(line 2\)$"):
        load_config(p)


@pytest.mark.parametrize("opener", ["[", "{a: "])
def test_deep_nesting_is_refused_with_the_line(tmp_path: Path, opener: str) -> None:
    closer = "]" if opener == "[" else "}"
    p = write_file(tmp_path, "deep.yaml", "drone:\n  rigid_body: " + opener * 100 + "0"
               + closer * 100 + "\n")
    part = r"\[0\]" if opener == "[" else r"\.a"
    pattern = (rf"^{re.escape(str(p))}: drone\.rigid_body({part}){{30}}: "
               r"expected at most 32 levels .*\(line 2, column \d+\)$")
    with pytest.raises(ConfigError, match=pattern):
        load_config(p)
    with pytest.raises(ConfigError, match="expected at most 32 levels"):
        load_mission(p)


def test_deep_block_nesting_is_refused(tmp_path: Path) -> None:
    text = "".join("  " * i + "a:\n" for i in range(2000)) + "  " * 2000 + "a: 1\n"
    with pytest.raises(ConfigError, match=r"deep\.yaml: a(\.a)+: expected at most 32 levels.*"
                                          r"\(line 33, "):
        load_config(write_file(tmp_path, "deep.yaml", text))


def test_32_levels_are_fine(tmp_path: Path) -> None:
    p = write_file(tmp_path, "ok.yaml", "drone:\n  rigid_body: " + "[" * 30 + "]" * 30 + "\n")
    _refused(load_config, p, "drone.rigid_body", "expected a string, got a list")


# -- NatNet multicast group ----------------------------------------------------------------------
@pytest.mark.parametrize("group", ["x", "10.0.0.1", "240.0.0.1", "239.255.42", "ff02::1",
                                   "239.255.42.99 "])
def test_multicast_group_must_be_ipv4_multicast(tmp_path: Path, group: str) -> None:
    p = write_file(tmp_path, "c.yaml", f"mocap: {{natnet_multicast_group: '{group}'}}\n")
    _refused(load_config, p, "mocap.natnet_multicast_group",
             f"expected an IPv4 multicast address (224.0.0.0 to 239.255.255.255) or null, "
             f"got {group!r}")


@pytest.mark.parametrize("group", ["239.255.42.99", "224.0.0.0", "239.255.255.255"])
def test_multicast_group_accepted(tmp_path: Path, group: str) -> None:
    cfg = load_config(write_file(tmp_path, "c.yaml",
                                 f"mocap: {{natnet_multicast_group: {group}}}\n"))
    assert cfg.mocap.natnet_multicast_group == group


# -- the CLI: exit code 2, one line naming file and key, never a traceback -----------------------
CLI_CASES = [
    # (config text or None, mission file name, mission text, which file is bad, key path)
    (f"controller:\n  x: {{kp_per_s: {HUGE}}}\n", "m.yaml", GOOD, "c", "controller.x.kp_per_s"),
    ("drone:\n  rigid_body: " + "[" * 100 + "]" * 100 + "\n", "m.yaml", GOOD, "c",
     "drone.rigid_body" + "[0]" * 30),
    (None, "m.yaml", GOOD.replace("x_m: 1.0", "x_m: .nan"), "m", "waypoints[0].x_m"),
    (None, "m.yaml", GOOD.replace("x_m: 1.0", "x_m: 1.0e+308"), "m", "waypoints[0].x_m"),
    (None, "m.yaml", GOOD.replace("z_m: 1.0", "z_m: 1.0e+6"), "m", "waypoints[0].z_m"),
    (None, "m.yaml", GOOD.replace("hold_s: 1.0", "hold_s: 1.0e+308"), "m",
     "waypoints[0].hold_s"),
    (None, "m.yaml", GOOD + "obstacles:\n  - {name: b, size_m: [0.4, 0.4], x_m: .nan, y_m: 0}\n",
     "m", "obstacles[0].x_m"),
    ("estimator: {coast_period_s: 1.0e-300}\n", "m.yaml", GOOD, "c", "estimator.coast_period_s"),
    (None, "m.yaml", "name: t\nwaypoints:\n  - x_m: 1\n    y_m: 0\n    x_m: 2\n    z_m: 1\n",
     "m", "waypoints[0].x_m"),
    ("mocap: {natnet_multicast_group: x}\n", "m.yaml", GOOD, "c", "mocap.natnet_multicast_group"),
    (None, "path.txt", "0 0 1 0\n0 0 -1 0\n", "m", "line 2: z_m"),
    (None, "path.txt", "1e308 0 1 0\n", "m", "line 1: x_m"),
]


@pytest.mark.parametrize(("cfg_text", "mission_name", "mission_text", "bad", "key"), CLI_CASES,
                         ids=[c[4][:40] for c in CLI_CASES])
def test_check_refuses_with_exit_code_2(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                        cfg_text: str | None, mission_name: str,
                                        mission_text: str, bad: str, key: str) -> None:
    cfg = write_file(tmp_path, "c.yaml", cfg_text or "drone: {rigid_body: drone}\n")
    mission = write_file(tmp_path, mission_name, mission_text)
    assert main(["check", str(mission), "--config", str(cfg)]) == 2
    out, err = capsys.readouterr()
    culprit = cfg if bad == "c" else mission
    assert err.startswith(f"mocapnav: error: {culprit}: {key}: expected"), err
    assert "Traceback" not in err and err.count("\n") == 1 and out == ""


def test_check_accepts_yaml_1_2_numbers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cfg = write_file(tmp_path, "c.yaml", "navigator: {nominal_speed_mps: 2e-1}\n")
    mission = write_file(tmp_path, "m.yaml",
                         "name: t\nwaypoints:\n  - {x_m: 1e0, y_m: 0, z_m: 1}\n")
    assert main(["check", str(mission), "--config", str(cfg)]) == 0
    assert ": ok: mission 't'" in capsys.readouterr().out


@pytest.mark.parametrize("path", sorted((ROOT / "missions").rglob("*.yaml")),
                         ids=lambda p: p.relative_to(ROOT / "missions").as_posix())
def test_shipped_missions_pass_check(path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(path), "--config", str(ROOT / "configs" / "default.yaml")]) == 0
    assert "nan" not in capsys.readouterr().out


@pytest.mark.parametrize("seed", [str(2**32), str(10**30), "-1"])
def test_fly_seed_must_be_a_32_bit_unsigned_integer(capsys: pytest.CaptureFixture[str],
                                                    seed: str) -> None:
    argv = ["fly", str(ROOT / "missions" / "hover.yaml"), "--fast", "--headless", "--no-log",
            "--seed", seed]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err == f"mocapnav: error: --seed: expected an integer from 0 to 4294967295, " \
                  f"got {seed}\n"


def test_typing_helpers_are_exhaustive() -> None:
    """Every config field is a dataclass, a number, a tuple of numbers, a bool, a str or a
    Literal/Optional of those: nothing numeric escapes :func:`_number_keys`."""
    def leaves(cls: type) -> Iterator[Any]:
        for name, tp in get_type_hints(cls).items():
            if dataclasses.is_dataclass(tp):
                yield from leaves(tp)
            else:
                yield name, tp
    for name, tp in leaves(Config):
        if get_origin(tp) in (typing.Union, types.UnionType):
            assert all(a in (str, type(None)) or get_origin(a) is typing.Literal
                       for a in get_args(tp)), name
        elif get_origin(tp) is tuple:
            args = get_args(tp)
            assert all(a is float for a in args) or all(a is int for a in args), name
        else:
            assert tp in (int, float, bool, str) or get_origin(tp) is typing.Literal, name
