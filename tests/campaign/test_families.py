"""The harder layout families (campaign/families.py): each generates what it says,
deterministically from its seed, and only feasible layouts."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mocapnav.analysis.shortest import _halfplanes, blocked, footprint
from mocapnav.campaign import LayoutOptions, generate
from mocapnav.campaign.families import feasible
from mocapnav.campaign.layouts import (
    PASS_CLEARANCE_M,
    Box,
    Walker,
    _box_point_dist,
    _Drawer,
    _seg_dist,
)
from mocapnav.campaign.layouts import document, write
from mocapnav.cli import main
from mocapnav.config import Config
from mocapnav.errors import ConfigError
from mocapnav.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]
CROWDED = ROOT / "missions" / "crowded.yaml"
COUNT = 12
CFG = Config()
MISSION = load_mission(CROWDED, CFG)
HULL = CFG.avoidance.hull_radius_m
KEEP = [np.array(p) for p in [MISSION.start_p_w_m[:2]] + [w.p_w_m[:2] for w in
                                                         MISSION.waypoints]]


def _family(name: str, seed: int = 5, **kw) -> list:
    opts = LayoutOptions(count=COUNT, seed=seed, family=name, **kw)
    return [generate(MISSION, CFG, opts, i) for i in range(COUNT)]


@pytest.mark.parametrize("name", ["two_walkers", "stopping_walker", "narrow_gap"])
def test_a_family_is_deterministic_from_its_seed(name: str) -> None:
    first = _family(name)
    assert first == _family(name)
    # layout i is its own draw: the family's size does not change it
    small = LayoutOptions(count=3, seed=5, family=name)
    assert [generate(MISSION, CFG, small, i) for i in range(3)] == first[:3]
    assert _family(name, seed=6)[0] != first[0]
    assert len({lay for lay in first}) == COUNT
    d = _Drawer(MISSION, CFG, small)
    assert all(feasible(d, lay.boxes, lay.walkers, HULL) for lay in first)


def test_two_walkers_cross_apart_among_boxes() -> None:
    for lay in _family("two_walkers"):
        assert len(lay.walkers) == 2 and not any(w.stops for w in lay.walkers)
        assert 1 <= len(lay.boxes) <= 5
        a, b = lay.walkers
        ends = [np.array(p) for p in (a.a_w_m, a.b_w_m, b.a_w_m, b.b_w_m)]
        gap = min(_seg_dist(ends[0], ends[2], ends[3]), _seg_dist(ends[1], ends[2], ends[3]),
                  _seg_dist(ends[2], ends[0], ends[1]), _seg_dist(ends[3], ends[0], ends[1]))
        assert gap >= (a.side_m + b.side_m) * math.sqrt(0.5) - 2e-3
        for w in lay.walkers:      # each crosses the path (x = 0), 1.2 m either side
            assert w.a_w_m[0] * w.b_w_m[0] < 0 and abs(w.a_w_m[1] - w.b_w_m[1]) < 1e-9
            assert all(_seg_dist(box_c, np.array(w.a_w_m), np.array(w.b_w_m)) >=
                       bx.radius_m + w.side_m * math.sqrt(0.5) - 2e-3
                       for bx in lay.boxes for box_c in [np.array(bx.c_w_m)])


def test_the_stopping_walker_walks_into_the_path_and_stays(tmp_path: Path) -> None:
    for i, lay in enumerate(_family("stopping_walker")):
        (w,) = lay.walkers
        assert w.stops and w.b_w_m[0] == 0.0                 # it stops on the path, x = 0
        assert abs(w.a_w_m[0]) == pytest.approx(1.2)         # from 1.2 m aside
        assert -1.6 < w.b_w_m[1] < 1.6
        stopped = Box(w.b_w_m, w.side_m, 0.0)
        assert all(_box_point_dist(stopped, k) >= 0.6 - 1e-3 for k in KEEP)
        assert 1 <= len(lay.boxes) <= 5
        if i == 0:   # the mission file says so, and the simulator stops it there
            path = tmp_path / "stop.yaml"
            write(path, document(MISSION, lay, "stop"), "test")
            assert "stops: true" in path.read_text()
            ob = load_mission(path, CFG).obstacles[-1]
            assert ob.stops and ob.position(1e6) == w.b_w_m
            t_end = math.dist(w.a_w_m, w.b_w_m) / w.speed_mps
            assert ob.position(t_end / 2) != w.b_w_m and ob.position(t_end + 30) == w.b_w_m
            assert main(["check", str(path)]) == 0


def _wall_gaps(lay) -> list[float]:
    """Face-to-face gaps between neighbouring boxes of the wall (all along one line)."""
    boxes = sorted(lay.boxes, key=lambda b: (b.c_w_m[0], b.c_w_m[1]))
    return [math.dist(a.c_w_m, b.c_w_m) - (a.side_m + b.side_m) / 2
            for a, b in zip(boxes, boxes[1:])]


def test_the_narrow_gap_wall_admits_the_hull_and_blocks_the_line() -> None:
    for lay in _family("narrow_gap"):
        assert lay.walkers == () and 2 <= len(lay.boxes) <= 5
        ys = {b.c_w_m[1] for b in lay.boxes}
        assert len(ys) == 1                                  # a row across the path (y const)
        gaps = _wall_gaps(lay)
        assert all(0.9 - 2e-3 <= g <= 1.2 + 2e-3 for g in gaps), gaps
        # the hull with the targets' 0.10 m of clearance each side, and 0.1 m to spare
        assert all(g >= 2 * (HULL + PASS_CLEARANCE_M) + 0.1 - 2e-3 for g in gaps)
        xs = sorted(b.c_w_m[0] for b in lay.boxes)
        assert xs[0] - lay.boxes[0].side_m / 2 < 0.0 < xs[-1] + lay.boxes[0].side_m / 2
        # every gap lets the hull through straight across the wall
        y = ys.pop()
        polys = [footprint(b.c_w_m, (b.side_m, b.side_m), math.radians(b.yaw_deg), HULL)
                 for b in lay.boxes]
        srt = sorted(lay.boxes, key=lambda b: b.c_w_m[0])
        for a, b in zip(srt, srt[1:]):
            mid = (a.c_w_m[0] + b.c_w_m[0]) / 2
            seg = (np.array([mid, y - 1.0]), np.array([mid, y + 1.0]))
            assert not any(blocked(*seg, _halfplanes(p)) for p in polys)


def test_narrower_gaps_than_the_hull_are_refused() -> None:
    opts = LayoutOptions(count=1, family="narrow_gap", gap_m=(0.5, 0.8))
    with pytest.raises(ConfigError, match="^--gap-m: expected gaps wider than the hull"):
        generate(MISSION, CFG, opts, 0)


def test_feasible_refuses_a_closed_room() -> None:
    d = _Drawer(MISSION, CFG, LayoutOptions(count=1))
    # a wall across the whole room at y = 0 with 0.3 m gaps: the hull cannot pass
    wall = tuple(Box((x, 0.0), 0.4, 0.0) for x in np.arange(-2.8, 2.81, 0.7))
    assert not feasible(d, wall, (), HULL)
    assert feasible(d, wall[::2], (), HULL)                  # every other box: 1.0 m gaps
    # a walker stopping in the only gap closes it; one passing through does not
    gappy = wall[::2]
    gap_x = (gappy[0].c_w_m[0] + gappy[1].c_w_m[0]) / 2
    others = tuple(b for b in wall if b not in gappy and abs(b.c_w_m[0] - gap_x) > 0.1)
    room = gappy + others
    assert feasible(d, room, (), HULL)
    stop = Walker((gap_x, -1.0), (gap_x, 0.0), 0.4, 0.3, stops=True)
    assert not feasible(d, room, (stop,), HULL)
    assert feasible(d, room, (Walker((gap_x, -1.0), (gap_x, 0.0), 0.4, 0.3),), HULL)


def test_the_cli_takes_a_family(tmp_path: Path, capsys) -> None:
    out = tmp_path / "bad"
    assert main(["campaign", str(CROWDED), "--layouts", "1", "--family", "narrow_gap",
                 "--gap-m", "0.2-0.4", "--out", str(out), "--quiet"]) == 2
    assert "--gap-m: expected gaps wider than the hull" in capsys.readouterr().err


def test_the_cli_offers_every_family() -> None:
    from mocapnav.campaign.layouts import FAMILIES
    from mocapnav.cli import _parser

    args = _parser().parse_args(["campaign", str(CROWDED), "--layouts", "1", "--out", "x",
                                 "--family", "two_walkers"])
    assert args.family == "two_walkers"
    camp = next(a for a in _parser()._subparsers._group_actions[0].choices["campaign"]._actions
                if a.dest == "family")
    assert tuple(camp.choices) == FAMILIES


def test_a_walker_that_stops_on_a_waypoint_is_refused(tmp_path: Path) -> None:
    text = ("name: stop\nwaypoints:\n  - {x_m: 0.0, y_m: 1.0, z_m: 1.0}\n"
            "obstacles:\n  - {name: w, size_m: [0.4, 0.4], path_m: [[-1.5, 1.0], [%s, 1.0]], "
            "speed_mps: 0.3, stops: true}\n")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text % "0.0")
    with pytest.raises(ConfigError, match="hull overlaps obstacle 'w'"):
        load_mission(bad, CFG)
    passing = tmp_path / "ok.yaml"      # walking through the waypoint without stopping: fine
    passing.write_text((text % "0.0").replace(", stops: true", ""))
    assert not load_mission(passing, CFG).obstacles[0].stops
    aside = tmp_path / "aside.yaml"
    aside.write_text(text % "-1.0")
    assert load_mission(aside, CFG).obstacles[0].position(100.0) == (-1.0, 1.0)
