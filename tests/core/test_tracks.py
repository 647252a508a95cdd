"""Obstacle tracks: the velocity of a tracked box, filtered and bounded, time passed in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mocapnav.core.checked import RangeError
from mocapnav.core.tracks import ObstacleTracks, TrackParams

SIZE = (0.4, 0.4)


def walk(tracks: ObstacleTracks, v: tuple[float, float], t_end_s: float, rate_hz: float = 120.0,
         sigma_m: float = 0.0, seed: int = 0, name: str = "walker") -> float:
    rng = np.random.default_rng(seed)
    n = int(t_end_s * rate_hz)
    for k in range(n + 1):
        t = k / rate_hz
        nx, ny = rng.normal(0.0, sigma_m, 2) if sigma_m else (0.0, 0.0)
        tracks.update(t, name, (1.0 + v[0] * t + nx, -2.0 + v[1] * t + ny), SIZE, 0.0)
    return n / rate_hz


def test_a_new_track_is_still_and_where_it_was_seen() -> None:
    tr = ObstacleTracks()
    tr.update(5.0, "box", (1.0, 2.0), SIZE, 0.3)
    (ob,) = tr.obstacles(5.0)
    assert (ob.name, ob.c_w_m, ob.size_m, ob.yaw_w_rad, ob.v_w_mps) == \
        ("box", (1.0, 2.0), SIZE, 0.3, (0.0, 0.0))


@pytest.mark.parametrize("v", [(0.3, 0.0), (-0.2, 0.25), (0.0, -0.4)])
def test_a_steady_walk_is_estimated_within_a_centimetre_per_second(v) -> None:
    tr = ObstacleTracks()
    t = walk(tr, v, 2.0, sigma_m=0.0005)          # Motive's sub-millimetre noise
    (ob,) = tr.obstacles(t)
    assert math.dist(ob.v_w_mps, v) < 0.01, ob.v_w_mps


def test_the_filter_follows_a_step_with_its_time_constant() -> None:
    p = TrackParams(tau_s=0.3)
    tr = ObstacleTracks(p)
    walk(tr, (0.0, 0.0), 1.0)                      # standing
    t0 = 1.0
    for k in range(1, 37):                         # then 0.4 m/s along +y for 0.3 s
        t = t0 + k / 120.0
        tr.update(t, "walker", (1.0, -2.0 + 0.4 * (t - t0)), SIZE, 0.0)
    (ob,) = tr.obstacles(t)
    # after one time constant about 1 - 1/e of the step (differenced every min_dt_s)
    assert 0.4 * 0.5 < ob.v_w_mps[1] < 0.4 * 0.75, ob.v_w_mps


def test_the_speed_is_bounded_along_its_direction() -> None:
    tr = ObstacleTracks(TrackParams(v_max_mps=1.0))
    tr.update(0.0, "b", (0.0, 0.0), SIZE, 0.0)
    tr.update(0.1, "b", (3.0, 4.0), SIZE, 0.0)    # a relabelled body jumps 5 m
    (ob,) = tr.obstacles(0.1)
    assert math.hypot(*ob.v_w_mps) == pytest.approx(1.0)
    assert ob.v_w_mps[1] / ob.v_w_mps[0] == pytest.approx(4.0 / 3.0)


def test_jittered_close_poses_do_not_blow_up_the_velocity() -> None:
    tr = ObstacleTracks()
    tr.update(0.0, "b", (0.0, 0.0), SIZE, 0.0)
    tr.update(1e-6, "b", (0.001, 0.0), SIZE, 0.0)  # 1 mm in a microsecond: not differenced
    (ob,) = tr.obstacles(1e-6)
    assert ob.v_w_mps == (0.0, 0.0) and ob.c_w_m == (0.001, 0.0)


def test_old_or_repeated_poses_are_ignored() -> None:
    tr = ObstacleTracks()
    walk(tr, (0.3, 0.0), 1.0)
    before = tr.obstacles(1.0)
    tr.update(0.5, "walker", (9.0, 9.0), SIZE, 0.0)
    tr.update(1.0, "walker", (9.0, 9.0), SIZE, 0.0)
    assert tr.obstacles(1.0) == before


def test_a_stale_track_stays_put_and_is_not_predicted() -> None:
    tr = ObstacleTracks(TrackParams(stale_s=0.5))
    t = walk(tr, (0.3, 0.0), 1.0)
    (fresh,) = tr.obstacles(t + 0.5)
    (stale,) = tr.obstacles(t + 0.51)
    assert fresh.v_w_mps[0] > 0.25 and stale.v_w_mps == (0.0, 0.0)
    assert stale.c_w_m == fresh.c_w_m


def test_tracks_are_independent_per_name() -> None:
    tr = ObstacleTracks()
    walk(tr, (0.3, 0.0), 1.0, name="a")
    walk(tr, (0.0, -0.2), 1.0, name="b")
    obs = {o.name: o for o in tr.obstacles(1.0)}
    assert obs["a"].v_w_mps[0] > 0.28 and abs(obs["a"].v_w_mps[1]) < 1e-9
    assert obs["b"].v_w_mps[1] < -0.18 and abs(obs["b"].v_w_mps[0]) < 1e-9
    assert len(tr) == 2


def test_params_are_checked() -> None:
    with pytest.raises(RangeError):
        TrackParams(tau_s=0.0)
    with pytest.raises(RangeError):
        TrackParams(v_max_mps=-1.0)
