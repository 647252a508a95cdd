"""The campaign's parts that fly nothing: seed lists, ranges, --set parsing, layouts, the
shortest collision-free path."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mocapnav.campaign import (Campaign, LayoutOptions, format_seeds, generate, parse_range,
                               parse_seeds, plan)
from mocapnav.campaign.layouts import _box_point_dist, _seg_dist, document
from mocapnav.campaign.overrides import parse_sets
from mocapnav.analysis.shortest import footprint, shortest_path_m
from mocapnav.config import Config
from mocapnav.errors import ConfigError
from mocapnav.mission import load_mission

ROOT = Path(__file__).resolve().parents[2]
CROWDED = ROOT / "missions" / "crowded.yaml"


@pytest.mark.parametrize("text, seeds", [
    ("0-3", (0, 1, 2, 3)), ("7", (7,)), ("0,3,5-9", (0, 3, 5, 6, 7, 8, 9)),
    ("5-6,0,5", (0, 5, 6)), (" 1 - 2 , 4 ", (1, 2, 4)), ("4294967295", (4294967295,))])
def test_seed_lists(text: str, seeds: tuple[int, ...]) -> None:
    assert parse_seeds(text) == seeds
    assert parse_seeds(format_seeds(seeds)) == seeds


@pytest.mark.parametrize("text", ["", "a", "3-1", "1,,2", "-1", "0-4294967296", "1.5",
                                  "0-99999999"])
def test_bad_seed_lists_are_refused(text: str) -> None:
    with pytest.raises(ConfigError, match="^--seeds"):
        parse_seeds(text)


def test_ranges() -> None:
    assert parse_range("2-5", "--boxes", integer=True) == (2, 5)
    assert parse_range("0.4", "--box-size-m") == (0.4, 0.4)
    assert parse_range("0.2-0.4", "--walker-speed-mps") == (0.2, 0.4)
    for bad in ("5-2", "x", "1.5", "-1"):
        with pytest.raises(ConfigError, match="^--boxes"):
            parse_range(bad, "--boxes", integer=True)


def test_set_product_in_order() -> None:
    sets = parse_sets(["controller.x.kp_per_s=1.0,2", "avoidance.blend=0.5,0.65"], Config())
    assert [s.as_dict() for s in sets] == [
        {"controller.x.kp_per_s": 1.0, "avoidance.blend": 0.5},
        {"controller.x.kp_per_s": 1.0, "avoidance.blend": 0.65},
        {"controller.x.kp_per_s": 2, "avoidance.blend": 0.5},
        {"controller.x.kp_per_s": 2, "avoidance.blend": 0.65}]
    cfg = sets[3].apply(Config())
    assert cfg.controller.x.kp_per_s == 2.0 and cfg.avoidance.blend == 0.65
    assert cfg.controller.y == Config().controller.y     # the rest untouched
    tup = parse_sets(["estimator.meas_sigma_xyz_m=[0.003, 0.003, 0.004],[0.01,0.01,0.01]"],
                     Config())
    assert tup[0].apply(Config()).estimator.meas_sigma_xyz_m == (0.003, 0.003, 0.004)
    assert len(tup) == 2


@pytest.mark.parametrize("opt, message", [
    ("controller.x.kp=1.0", r"^--set controller\.x\.kp: unknown key"),
    ("controller.x.kp_per_s=1.0,-1", r"^--set controller\.x\.kp_per_s: expected a number >= 0"),
    ("controller.x.kp_per_s=fast", r"^--set controller\.x\.kp_per_s: expected a number"),
    ("controller.x.kp_per_s=nan", r"^--set controller\.x\.kp_per_s: expected a finite"),
    ("nosuch=1", r"^--set nosuch: unknown key"),
    ("controller.x.kp_per_s", r"^--set controller\.x\.kp_per_s: expected KEY=VALUE"),
    ("controller.x.kp_per_s=", r"^--set controller\.x\.kp_per_s: expected a value"),
    # the rest is read as a config file's value is, by the same loader:
    # a date is a string there (YAML 1.2 has no implicit timestamps), not a datetime.date
    ("controller.x.kp_per_s=2024-01-31",
     r"^--set controller\.x\.kp_per_s: expected a number, got '2024-01-31'$"),
    # nesting is bounded (this was a RecursionError, an "internal error")
    ("controller.x.kp_per_s=" + "[" * 3000 + "]" * 3000,
     r"^--set controller\.x\.kp_per_s: expected at most 32 levels of nested lists"),
    ("controller.x.kp_per_s=" + "[" * 40 + "]" * 40,
     r"^--set controller\.x\.kp_per_s: (\[0\]){32}: expected at most 32 levels"),
    ("avoidance.blend={a: 1, a: 2}",
     r"^--set avoidance\.blend: a: expected each key once, got a duplicate key 'a'"),
    ("avoidance.blend=0.5\x01", r"^--set avoidance\.blend: not valid YAML \(line 1, column 4\): "
                                 r"unacceptable character #x0001"),
    ("avoidance.blend=[1,", r"^--set avoidance\.blend: not valid YAML \(line"),
    # each run flies its own seed: a set of sim.seed flew seed 0 under each label
    ("sim.seed=1,2", r"^--set sim\.seed: sim\.seed is the campaign's --seeds"),
    ("sim={seed: 3}", r"^--set sim: sim\.seed is the campaign's --seeds"),
])
def test_bad_sets_name_the_key(opt: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        parse_sets([opt], Config())


def _keep_points(m) -> list[np.ndarray]:
    return [np.array(m.start_p_w_m[:2])] + [np.array(w.p_w_m[:2]) for w in m.waypoints]


def test_layouts_are_deterministic_and_keep_out() -> None:
    cfg = Config()
    m = load_mission(CROWDED, cfg)
    opts = LayoutOptions(count=40, seed=3)
    walkers = 0
    for i in range(opts.count):
        lay = generate(m, cfg, opts, i)
        assert lay == generate(m, cfg, opts, i)
        # layout i is its own draw: the family's size does not change it
        assert lay == generate(m, cfg, LayoutOptions(count=5, seed=3), i) if i < 5 else True
        assert 2 <= len(lay.boxes) <= 5
        walkers += len(lay.walkers)
        for b in lay.boxes:
            for k in _keep_points(m):
                assert _box_point_dist(b, k) >= opts.keepout_m - 1e-9
            # near the path (x = 0 from y = -1.6 to 1.6) and inside the fence less its margin
            assert abs(b.c_w_m[0]) <= opts.near_m + 1e-3
            assert max(abs(b.c_w_m[0]), abs(b.c_w_m[1])) + b.radius_m <= 3.0 - 0.3 + 1e-3
        for a in lay.boxes:
            assert all(a is b or math.dist(a.c_w_m, b.c_w_m) >= a.radius_m + b.radius_m - 1e-3
                       for b in lay.boxes)
        for w in lay.walkers:
            assert 0.2 <= w.speed_mps <= 0.4
            for k in _keep_points(m):
                assert _seg_dist(k, np.array(w.a_w_m), np.array(w.b_w_m)) - \
                    w.side_m * math.sqrt(0.5) >= opts.keepout_m - 2e-3
    assert 0.3 * opts.count <= walkers <= 0.9 * opts.count     # 60 % expected
    assert generate(m, cfg, opts, 0) != generate(m, cfg, LayoutOptions(count=40, seed=4), 0)


def test_a_layout_file_loads_as_written(tmp_path: Path) -> None:
    from mocapnav.campaign.layouts import write

    cfg = Config()
    m = load_mission(CROWDED, cfg)
    lay = generate(m, cfg, LayoutOptions(count=1, seed=0, yaw_change_deg=(30.0, 90.0)), 0)
    path = tmp_path / "layout_000.yaml"
    write(path, document(m, lay, "crowded-layout_000"), "test")
    again = load_mission(path, cfg)
    assert again.waypoints[0].p_w_m == m.waypoints[0].p_w_m
    assert len(again.obstacles) == len(lay.boxes) + len(lay.walkers)
    assert [o.path_m[0] for o in again.obstacles[:len(lay.boxes)]] == [b.c_w_m for b in lay.boxes]
    yaws = [w.yaw_w_rad for w in again.waypoints[1:]]
    assert all(y is not None for y in yaws)


def test_impossible_keepout_is_refused() -> None:
    cfg = Config()
    m = load_mission(CROWDED, cfg)
    with pytest.raises(ConfigError, match="^--layouts: cannot place"):
        generate(m, cfg, LayoutOptions(count=1, boxes=(5, 5), walkers=0.0, keepout_m=2.0), 0)


def test_shortest_path_around_a_post() -> None:
    """A post of radius r (a point box inflated by r) between two points 2a apart: the exact
    length is two tangents and an arc; the polygon is a little longer, never shorter."""
    a, r = 1.5, 0.3
    post = footprint((0.0, 0.0), (1e-9, 1e-9), 0.0, r)
    exact = 2 * math.sqrt(a * a - r * r) + r * (math.pi - 2 * math.acos(r / a))
    got = shortest_path_m([(0.0, -a, 1.0), (0.0, a, 1.0)], [post])
    assert exact <= got <= exact + 0.01
    assert shortest_path_m([(0.0, -a, 1.0), (0.0, a, 1.0)], []) == pytest.approx(2 * a)
    # a climb along the way: the plan length and the climb, Pythagoras
    climb = shortest_path_m([(0.0, -a, 0.0), (0.0, a, 1.0)], [post])
    assert climb == pytest.approx(math.hypot(got, 1.0))
    # a box beside the line does not lengthen it
    aside = footprint((1.0, 0.0), (0.4, 0.4), 0.3, r)
    assert shortest_path_m([(0.0, -a, 1.0), (0.0, a, 1.0)], [aside]) == pytest.approx(2 * a)


def test_flown_length_counts_a_hover_at_a_waypoint_as_its_chord() -> None:
    """Path efficiency's flown side: in the plan, and the jitter of a hover within the
    mission's tolerance of the waypoint flown to is not path; a wander out of it is."""
    from mocapnav.analysis.experiments import Recorder
    from mocapnav.analysis.metrics import flown_xy_m

    m = load_mission(CROWDED, Config())          # waypoints (0, -1.6), (0, 1.6) twice, ...
    rng = np.random.default_rng(3)
    leg = np.stack([np.zeros(321), np.linspace(-1.6, 1.6, 321)], axis=1)   # 3.2 m, 1 cm steps
    hover = np.array([0.0, 1.6]) + rng.uniform(-0.05, 0.05, (500, 2))      # jitter at wp 1
    out = np.array([[0.0, 1.6], [0.5, 1.6], [0.5, 1.9], [0.0, 1.6]])      # 1.5 m outside
    p = np.concatenate([leg, hover, out])
    t = np.arange(len(p)) * 0.01
    rec = Recorder()
    rec.t_s, rec.wp_index = [0.0, 3.2], [1, 2]                # wp 2: the turn at (0, 1.6)
    rec.p_w_m, rec.yaw_w_rad = [(0.0, 0.0, 1.0)] * 2, [0.0, 0.0]
    rec.coasting, rec.phase = [False, False], ["mission", "mission"]
    jitter = float(np.sum(np.linalg.norm(np.diff(hover, axis=0), axis=1)))
    assert jitter > 10.0                                       # what the old measure counted
    got = flown_xy_m(p, t, m, rec)
    # the leg up to the tolerance box, the chords of the two hovers, the wander outside it
    assert 3.0 + 0.2 + 1.5 - 0.4 < got < 3.2 + 0.2 + 1.5 + 0.2, got


def test_a_layout_no_drone_could_fly_is_not_drawn() -> None:
    """The generator's feasibility check: boxes that close every way from the start at the
    targets' 0.10 m of hull clearance are drawn again; the default family needs no redraw
    (its first 30 layouts: the boxes of the first draw)."""
    from mocapnav.campaign.layouts import Box, _Drawer

    cfg = Config()
    m = load_mission(CROWDED, cfg)
    d = _Drawer(m, cfg, LayoutOptions(count=1))
    ring = [Box(c, 0.8, 0.0) for c in ((0.9, -1.6), (-0.9, -1.6), (0.0, -0.7), (0.0, -2.5))]
    assert not d.passable(ring)                                 # the start walled in
    assert d.passable(ring[:3])                                 # a way out backwards
    assert d.passable([Box((0.0, 0.0), 0.4, 0.0)])              # round a box on the path
    for i in range(30):
        rng = np.random.default_rng([0, i])
        lay = generate(m, cfg, LayoutOptions(count=30), i)
        assert d.passable(lay.boxes)
        walkers = (d.walker(rng),) if rng.uniform() < 0.6 else ()
        n = int(rng.integers(2, 6))
        first: list[Box] = []
        for _ in range(n):
            first.append(d.box(rng, first, walkers))
        assert tuple(first) == lay.boxes and walkers == lay.walkers


@pytest.mark.parametrize("opts, sets, message", [
    # a walker faster than the drone flees: said of the option, not of a generated file
    (LayoutOptions(count=1, walkers=1.0, walker_speed_mps=(0.6, 0.8)), (),
     r"^--walker-speed-mps: expected at most 0\.5 m/s, the fastest the drone flees "
     r"\(avoidance\.out_max_mps\), got 0\.8$"),
    (LayoutOptions(count=1, family="two_walkers", walker_speed_mps=(0.6, 0.8)),
     ("avoidance.out_max_mps=1.0,0.55",),
     r"^--walker-speed-mps: expected at most 0\.55 m/s, the fastest the drone flees "
     r"\(avoidance\.out_max_mps with --set avoidance\.out_max_mps=0\.55\), got 0\.8$"),
    # a set the generator did not draw for (its hull overlaps a box at the start)
    (LayoutOptions(count=3), ("avoidance.hull_radius_m=0.3,1.0",),
     r"^--layouts: the generated layout_000 cannot be flown with --set "
     r"avoidance\.hull_radius_m=1\.0: .*layout_000\.yaml: sim\.start: expected a point"),
])
def test_a_generated_layout_that_cannot_be_flown_names_the_option(
        tmp_path: Path, opts: LayoutOptions, sets: tuple[str, ...], message: str) -> None:
    earlier = tmp_path / "out" / "layouts" / "layout_000.yaml"   # an earlier campaign's
    earlier.parent.mkdir(parents=True)
    earlier.write_text("name: earlier\n")
    with pytest.raises(ConfigError, match=message):
        plan(Campaign(tmp_path / "out", mission=CROWDED, layouts=opts, sets=sets))
    # an option is refused before the folder is cleared; a drawn layout, once written
    kept = earlier.read_text() == "name: earlier\n"
    assert kept == message.startswith("^--walker-speed-mps")


def test_walkers_may_be_fast_where_none_are_drawn_or_the_drone_flees_faster(
        tmp_path: Path) -> None:
    for opts, sets in ((LayoutOptions(count=1, walkers=0.0, walker_speed_mps=(2.0, 2.0)), ()),
                       (LayoutOptions(count=1, family="narrow_gap",
                                      walker_speed_mps=(2.0, 2.0)), ()),
                       (LayoutOptions(count=1, walkers=1.0, walker_speed_mps=(0.6, 0.8)),
                        ("avoidance.out_max_mps=1.0",))):
        specs = plan(Campaign(tmp_path / "out", mission=CROWDED, layouts=opts, sets=sets)).specs
        assert len(specs) == 1 and specs[0].meta["layout"] == "layouts/layout_000.yaml"


@pytest.mark.parametrize("family, reason", [
    ("two_walkers", r"400 of them: no walker track of 2\.4 m across the path keeps 0\.6 m"),
    ("stopping_walker", r"400 of them: no walker track into the path keeps 0\.6 m"),
    ("narrow_gap", r"\d+ of them: cannot place a wall of \d boxes across the path"),
])
def test_a_family_that_cannot_be_drawn_says_the_commonest_reason(family: str,
                                                                reason: str) -> None:
    """square_xy's 1 m square has no room for these families' tracks and walls: the error
    says why the draws failed (it said "widen --near-m or --gap-m" whatever the reason)."""
    m = load_mission(ROOT / "missions" / "square_xy.yaml", Config())
    with pytest.raises(ConfigError, match=rf"^--layouts: no feasible {family} layout in 400 "
                                          rf"draws; {reason}"):
        generate(m, Config(), LayoutOptions(count=1, family=family), 0)


@pytest.mark.parametrize("text", ["1", "+1", "-0", "012", "0x1F", "1_000", "1:30", "1e3", "-.5",
                                  "1.5e3", "-2E-4", ".inf", "2024-01-31", "true", "no", "null",
                                  "~", "fast", "'nan'", "[1, 2]", "[0.003, 0.003, 0.004]",
                                  "{a: 1}", "١٢٣"])
def test_a_set_value_is_what_a_config_file_reads(text: str) -> None:
    """The reference: the same text as a key's value in a config file (``012`` is YAML 1.1's
    octal 10 there: Python's int() made it 12 here)."""
    from mocapnav.campaign.overrides import parse_value
    from mocapnav.config import parse_yaml

    assert parse_value(text, "k") == parse_yaml(f"k: {text}\n", "file.yaml")["k"]


def test_the_words_nan_and_inf_are_floats() -> None:
    from mocapnav.campaign.overrides import parse_value

    assert math.isnan(parse_value("nan", "k")) and math.isnan(parse_value("NaN", "k"))
    assert parse_value("-inf", "k") == -math.inf == -parse_value("Infinity", "k")
    assert parse_value("'nan'", "k") == "nan"
