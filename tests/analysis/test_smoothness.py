"""Smoothness measures (analysis/metrics.py) and the thresholds the obstacle experiments judge
them by (analysis/experiments.py SMOOTHNESS): synthetic tracks, no flight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.analysis.experiments import SMOOTHNESS, smoothness_checks
from mocapnav.analysis.metrics import (
    OSCILLATION_BAND_MPS,
    flown_m,
    lateral_velocity_mps,
    oscillation,
    path_efficiency,
)
from mocapnav.analysis.shortest import footprint, shortest_path_m

GOAL = np.array([0.0, 3.0])
DT = 0.01


def _track(weave_m: float, period_s: float = 2.0, speed_mps: float = 0.3) -> tuple:
    """From (0, 0) toward GOAL along y at ``speed_mps``, weaving ``weave_m`` either side in x
    (a sine of ``period_s``); every sample repelled."""
    t = np.arange(0.0, 3.0 / speed_mps, DT)
    p = np.stack([weave_m * np.sin(2 * math.pi * t / period_s), speed_mps * t], axis=1)
    goal = np.tile(GOAL, (t.size, 1))
    return t, p, goal, np.ones(t.size, bool)


def _measures(t, p, goal, repelled) -> dict:
    lat = lateral_velocity_mps(t, p, goal)
    rate, changes, held = oscillation(t, lat, repelled)
    shortest = shortest_path_m([(0.0, 0.0, 1.0), (0.0, 3.0, 1.0)], [])
    return {"path_efficiency": path_efficiency(flown_m(p), shortest), "oscillation_hz": rate,
            "oscillation_changes": changes, "repelled_s": held}


def test_lateral_velocity_is_across_the_line_to_the_goal() -> None:
    t = np.array([0.0, 1.0, 2.0])
    p = np.array([[0.0, 0.0], [-0.5, 0.0], [-1.0, 0.0]])       # moving -x, goal ahead in +y
    lat = lateral_velocity_mps(t, p, np.tile(GOAL, (3, 1)))
    assert lat == pytest.approx([0.5, 0.5, 0.5], abs=0.05)      # -x is left of +y
    along = lateral_velocity_mps(t, np.array([[0, 0], [0, 0.5], [0, 1.0]]),
                                 np.tile(GOAL, (3, 1)))
    assert along == pytest.approx([0, 0, 0], abs=1e-12)


def test_a_straight_track_does_not_oscillate_and_is_efficient() -> None:
    m = _measures(*_track(0.0))
    assert m["oscillation_changes"] == 0 and m["oscillation_hz"] == 0.0
    assert m["path_efficiency"] == pytest.approx(1.0, abs=0.01)
    assert m["repelled_s"] == pytest.approx(10.0, abs=0.02)


def test_a_weaving_track_changes_side_twice_a_period() -> None:
    m = _measures(*_track(0.15, period_s=2.0))
    # 10 s of weaving at 0.5 Hz: the lateral speed +-0.47 m/s changes side twice a period
    assert m["oscillation_changes"] == pytest.approx(10, abs=1)
    assert m["oscillation_hz"] == pytest.approx(1.0, abs=0.1)
    assert m["path_efficiency"] > 1.1


@pytest.mark.parametrize("name", sorted(SMOOTHNESS))
def test_the_thresholds_pass_a_straight_track_and_fail_an_oscillating_one(name: str) -> None:
    eff_max, osc_max = SMOOTHNESS[name]
    straight = smoothness_checks(_measures(*_track(0.0)), eff_max, osc_max)
    assert [c.passed for c in straight] == [True, True]
    dance = smoothness_checks(_measures(*_track(0.3, period_s=1.0)), eff_max, osc_max)
    assert [c.passed for c in dance] == [False, False], [(c.metric, c.measured) for c in dance]
    # an unfinished flight has no path efficiency: that criterion fails
    unknown = smoothness_checks({"path_efficiency": None, "oscillation_hz": 0.0}, eff_max,
                                osc_max)
    assert [c.passed for c in unknown] == [False, True]


def test_noise_inside_the_band_and_unrepelled_weaving_are_not_counted() -> None:
    t = np.arange(0.0, 10.0, DT)
    noise = 0.9 * OSCILLATION_BAND_MPS * np.sin(2 * math.pi * t)
    assert oscillation(t, noise, np.ones(t.size, bool))[1] == 0
    weave = 0.3 * np.sin(2 * math.pi * t)
    assert oscillation(t, weave, np.zeros(t.size, bool)) == (0.0, 0, 0.0)
    # repelled only around each crest, let go between: the side is forgotten each time
    crest = np.abs(weave) > 0.25
    assert oscillation(t, weave, crest)[1] == 0
    assert oscillation(t, weave, np.ones(t.size, bool))[1] == 19


def test_a_short_repelled_time_counts_as_a_second() -> None:
    t = np.arange(0.0, 0.2, DT)
    lat = np.where(t < 0.1, 0.2, -0.2)
    rate, changes, held = oscillation(t, lat, np.ones(t.size, bool))
    assert changes == 1 and held < 0.2 and rate == pytest.approx(1.0)


def test_path_efficiency_around_a_box() -> None:
    box = footprint((0.0, 1.5), (0.4, 0.4), 0.0, 0.3)
    shortest = shortest_path_m([(0.0, 0.0, 1.0), (0.0, 3.0, 1.0)], [box])
    assert shortest > 3.0
    assert path_efficiency(shortest, shortest) == pytest.approx(1.0)
    assert path_efficiency(3.0, math.inf) is None
    assert path_efficiency(0.4, 0.3) is None                   # a hover: no ratio
    assert path_efficiency(None, 3.0) is None
