"""Crowds on the simulated clock (issue 18): a walker on a collision course with a hovering
drone, and a layout the field alone circled in until the mission's time limit. Flown through
the whole daemon (NatNet in, AR.Drone out) and judged on the simulator's ground truth."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mocapnav.analysis.metrics import truth_arrays
from mocapnav.config import Config
from mocapnav.core.avoidance import clearance_m
from mocapnav.mission import load_mission
from mocapnav.runtime.assembly import fly_simulated

from helpers import write_file

WALKER_FROM_M = 2.9          # the walker turns toward the hover point this far from it
WALKER_SIDE_M = 1.2
REACHED_S = 5.0              # about when the drone holds at its waypoint after take-off


def _fly(tmp_path: Path, text: str, seed: int, cfg: Config | None = None):
    cfg = cfg if cfg is not None else Config()
    mission = load_mission(write_file(tmp_path, "m.yaml", text), cfg)
    return mission, fly_simulated(cfg, mission, fast=True, seed=seed)


def _walker_at_hover(heading_deg: float, speed_mps: float) -> str:
    """Hold at the origin while a 0.4 m walker heads straight through it along
    ``heading_deg`` (world frame): it steps ``WALKER_SIDE_M`` sideways first (so that it turns
    toward the drone after take-off), then walks through the origin and on (and back: it
    ping-pongs). Undisturbed the hold would end as the walker crosses; then the drone moves
    1.5 m off the walker's line and lands there, out of the way of its walk back."""
    a = math.radians(heading_deg)
    ax, ay = -WALKER_FROM_M * math.cos(a), -WALKER_FROM_M * math.sin(a)
    sx, sy = ax - WALKER_SIDE_M * math.sin(a), ay + WALKER_SIDE_M * math.cos(a)
    ox, oy = 1.5 * math.sin(a), -1.5 * math.cos(a)
    hold_s = _crossing_s(speed_mps) - REACHED_S
    return f"""name: walker_at_hover
waypoints:
  - {{x_m: 0.0, y_m: 0.0, z_m: 1.0, yaw_deg: 0, hold_s: {hold_s:.2f}}}
  - {{x_m: {ox:.3f}, y_m: {oy:.3f}, z_m: 1.0, hold_s: 0.5}}
on_finish: land
timeout_s: 120
obstacles:
  - {{name: walker, size_m: [0.4, 0.4], speed_mps: {speed_mps},
     path_m: [[{sx:.3f}, {sy:.3f}], [{ax:.3f}, {ay:.3f}], [{-ax:.3f}, {-ay:.3f}]]}}
sim:
  start: {{x_m: 0.0, y_m: 0.0, z_m: 0.0, yaw_deg: 0}}
"""


def _crossing_s(speed_mps: float) -> float:
    """When the walker passes the origin (seconds since the simulator started)."""
    return (WALKER_SIDE_M + WALKER_FROM_M) / speed_mps


@pytest.mark.parametrize(("heading_deg", "speed_mps"),
                         [(0.0, 0.2), (90.0, 0.3), (225.0, 0.4), (150.0, 0.25)])
def test_a_walker_heading_for_a_hovering_drone_pushes_it_aside(
        tmp_path: Path, heading_deg: float, speed_mps: float) -> None:
    mission, r = _fly(tmp_path, _walker_at_hover(heading_deg, speed_mps), seed=1)
    s = r.summary()
    assert s["completed"] and s["collisions"] == 0, s
    tr = truth_arrays(r.sim)
    (walker,) = mission.obstacles
    clear = [clearance_m(p[0], p[1], walker.at(t), 0.3) for t, p in zip(tr["t_s"], tr["p_w_m"])]
    assert min(clear) >= 0.10, min(clear)
    # when the walker passes the hover point the drone is out of its way, aside of its path
    a = math.radians(heading_deg)
    across = np.array([-math.sin(a), math.cos(a)])
    i = int(np.argmin(np.abs(tr["t_s"] - _crossing_s(speed_mps))))
    offset = tr["p_w_m"][i, :2]
    assert abs(offset @ across) > 0.2 + 0.3 + 0.1, offset       # half walker + hull + 0.1
    assert s["waypoints_reached"] == 2      # and it went back to hold there before moving on


# Three boxes: one on a 3.2 m there-and-back, two either side of the path beyond it. The
# field alone (and the landed code before issue 18) slides around the first, meets the pair,
# escapes, is pulled back, and circles until the time limit lands it (seeds 0-3 and 7: 89 s,
# only the start waypoint reached). A route around all three completes in about 28 s.
CIRCLED = """name: circled_pair
waypoints:
  - {x_m: 0.0, y_m: -1.6, z_m: 1.0, yaw_deg: 0, hold_s: 0.5}
  - {x_m: 0.0, y_m: 1.6, z_m: 1.0, hold_s: 0.5}
  - {x_m: 0.0, y_m: -1.6, z_m: 1.0, yaw_deg: -90, hold_s: 0.5}
on_finish: land
obstacles:
  - {name: box0, size_m: [0.4, 0.4], x_m: 0.0, y_m: -0.13}
  - {name: box1, size_m: [0.4, 0.4], x_m: -0.49, y_m: 0.64}
  - {name: box2, size_m: [0.4, 0.4], x_m: 0.53, y_m: 0.78}
sim:
  start: {x_m: 0.0, y_m: -1.6, z_m: 0.0, yaw_deg: 0}
"""


@pytest.mark.parametrize("seed", [0, 7])
def test_a_layout_the_field_circled_in_completes_in_its_time_limit(tmp_path: Path,
                                                                   seed: int) -> None:
    mission, r = _fly(tmp_path, CIRCLED, seed)
    s = r.summary()
    assert s["completed"] and s["reason"] == "completed", s
    assert s["waypoints_reached"] == 3 and s["collisions"] == 0
    assert s["min_clearance_m"] >= 0.10
    limit = mission.default_timeout_s(Config())
    assert s["duration_s"] < 0.5 * limit, (s["duration_s"], limit)


# A 3.2 m leg with a walker pacing across its middle at 0.3 m/s (issue 18's path efficiency):
# the drone waits for it along the way, so the walker costs time, not path.
CROSSED = """name: crossed_leg
waypoints:
  - {x_m: 0.0, y_m: -1.6, z_m: 1.0, yaw_deg: 90, hold_s: 0.5}
  - {x_m: 0.0, y_m: 1.6, z_m: 1.0, hold_s: 0.5}
on_finish: land
obstacles:
  - {name: walker, size_m: [0.4, 0.4], speed_mps: 0.3, path_m: [[-1.2, 0.2], [1.2, 0.2]]}
sim:
  start: {x_m: 0.0, y_m: -1.6, z_m: 0.0, yaw_deg: 90}
"""


@pytest.mark.parametrize("seed", [0, 3])
def test_a_walker_across_the_way_is_waited_for_not_stepped_round(tmp_path: Path,
                                                                 seed: int) -> None:
    from mocapnav.analysis.experiments import Recorder
    from mocapnav.analysis.metrics import path_efficiency, path_lengths

    effs = {}
    for wait in (True, False):
        cfg = _with_yield(Config(), wait)
        mission = load_mission(write_file(tmp_path, "m.yaml", CROSSED), cfg)
        rec = Recorder()
        r = fly_simulated(cfg, mission, fast=True, seed=seed, on_snapshot=rec)
        s = r.summary()
        assert s["completed"] and s["collisions"] == 0, s
        if wait:
            assert s["min_clearance_m"] >= 0.10, s["min_clearance_m"]
        effs[wait] = path_efficiency(*path_lengths(r, mission, cfg, rec))
    assert effs[True] < 1.8, effs                  # 1.48 and 1.73 on seeds 0 and 3
    assert effs[True] < effs[False], effs          # stepping round cost more


def _with_yield(cfg: Config, wait: bool) -> Config:
    from dataclasses import replace
    return replace(cfg, avoidance=replace(cfg.avoidance, yield_walkers=wait))


# Two walkers pacing across a 3.2 m there-and-back 0.6 m apart (the campaign's two_walkers
# layout_041, layout seed 0): their lanes overlap, so the crossing needs both away at once,
# which the prediction rarely finds. After YIELD_MAX_S of waiting the leg steps round them;
# round their sweeps (where they will be over predict_s) the drone ended between the two
# lanes and was run into (on fee2218: 5 collisions, -0.41 m, a timeout). Round their beats
# (between the turns each was seen to make) it keeps clear of both.
TWO_WALKERS = """name: two_walkers_041
waypoints:
  - {x_m: 0.0, y_m: -1.6, z_m: 1.0, yaw_deg: 90.0, hold_s: 0.5}
  - {x_m: 0.0, y_m: 1.6, z_m: 1.0, hold_s: 0.5}
  - {x_m: 0.0, y_m: 1.6, z_m: 1.0, yaw_deg: -90.0, hold_s: 0.5}
  - {x_m: 0.0, y_m: -1.6, z_m: 1.0, hold_s: 0.5}
tolerance: {position_m: 0.2, yaw_deg: 8.6}
on_finish: land
timeout_s: 120.0
obstacles:
  - {name: box1, size_m: [0.4, 0.4], x_m: 0.665, y_m: -0.755, yaw_deg: 76.52}
  - {name: box2, size_m: [0.4, 0.4], x_m: 0.056, y_m: -0.743, yaw_deg: 68.726}
  - {name: box3, size_m: [0.4, 0.4], x_m: -0.745, y_m: -0.652, yaw_deg: 66.926}
  - {name: walker1, size_m: [0.4, 0.4], speed_mps: 0.364,
     path_m: [[1.2, -0.002], [-1.2, -0.002]]}
  - {name: walker2, size_m: [0.4, 0.4], speed_mps: 0.362,
     path_m: [[-1.2, 0.601], [1.2, 0.601]]}
sim:
  start: {x_m: 0.0, y_m: -1.6, z_m: 0.0, yaw_deg: 90.0}
"""


@pytest.mark.parametrize("seed", [0, 1])
def test_two_walkers_with_overlapping_lanes_are_gone_round_by_their_beats(
        tmp_path: Path, seed: int) -> None:
    mission, r = _fly(tmp_path, TWO_WALKERS, seed)
    s = r.summary()
    assert s["completed"] and s["reason"] == "completed", s
    assert s["waypoints_reached"] == 4 and s["collisions"] == 0, s
    tr = truth_arrays(r.sim)
    walkers = [ob for ob in mission.obstacles if ob.name.startswith("walker")]
    clear = min(clearance_m(p[0], p[1], w.at(t), 0.3)
                for t, p in zip(tr["t_s"], tr["p_w_m"]) for w in walkers)
    assert clear >= 0.15, clear
    assert r.flight.supervisor.avoider.beat_legs >= 1     # the way round was the beats'
