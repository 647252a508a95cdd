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


def _pace(tracks: ObstacleTracks, t_end_s: float, v_mps: float = 0.377, end_m: float = 1.0,
          rate_hz: float = 120.0) -> list[tuple[float, tuple, tuple]]:
    """A walker pacing between -end_m and end_m along x (turning round at once, as the
    simulator's walkers do); (t, turns, v) after every pose."""
    out = []
    for k in range(1, int(t_end_s * rate_hz) + 1):
        t = k / rate_hz
        s = math.fmod(v_mps * t + end_m, 4.0 * end_m)       # ping-pong from the middle
        x = (s if s <= 2.0 * end_m else 4.0 * end_m - s) - end_m
        tracks.update(t, "w", (x, 0.5), SIZE, 0.0)
        (ob,) = tracks.obstacles(t)
        out.append((t, ob.turns_w_m, ob.v_w_mps))
    return out


def test_a_pacing_walker_keeps_one_turn_at_each_end_beat_after_beat() -> None:
    """After the third turn the track kept the previous turn at the same end (3 mm off the
    new one) as the end it walks to: a walker pacing for 60 s (nine turns) has, after its
    second turn, always one turn at each end (the simulator's ping-pong at 120 Hz)."""
    rows = _pace(ObstacleTracks(), 60.0)
    later = [turns for t, turns, _ in rows if t > 8.5]       # the second turn is at 8 s
    assert later
    for turns in later:
        ends = sorted(q[0] for q in turns)
        assert len(ends) == 2 and ends[0] < -0.9 and ends[1] > 0.9, turns


def test_a_turn_round_is_seen_at_once_and_the_speed_kept() -> None:
    """The walker reverses at x = 1 at t = 2.65 s: the velocity points back at most of its
    walking speed within two differencing intervals (the low pass alone passed through zero,
    a still box for a moment, 0.2 s later, and was at 0.25 m/s only 0.5 s later), and the
    turn is kept within 2 cm of the true end."""
    rows = _pace(ObstacleTracks(), 4.0)
    t_turn = 1.0 / 0.377
    t, turns, v = next(r for r in rows if r[0] > t_turn + 0.05)
    assert v[0] < -0.19, v
    assert turns and turns[0][0] > 0.98
    assert all(v[0] < -0.35 for t, _, v in rows if t > t_turn + 0.6)
    assert all(math.hypot(*v) > 0.19 for t, _, v in rows if t_turn - 1.0 < t < t_turn + 0.5)


def test_the_spread_is_zero_on_a_steady_walk_and_grows_as_the_walker_stops() -> None:
    tr = ObstacleTracks()
    t = walk(tr, (0.3, 0.0), 5.0)          # a new track starts still: 5 spread_tau_s on
    (ob,) = tr.obstacles(t)
    assert ob.v_spread_mps < 0.01
    x = 1.0 + 0.3 * t
    for k in range(1, 61):              # stands still for 0.5 s
        tr.update(t + k / 120.0, "walker", (x, -2.0), SIZE, 0.0)
    (ob,) = tr.obstacles(t + 0.5)
    assert ob.v_spread_mps > 0.1, ob       # the velocity changed: the prediction widens
    paced = ObstacleTracks()                # a clean turn round is no uncertainty
    _pace(paced, 1.0 / 0.377 + 0.5)
    (w,) = paced.obstacles(1.0 / 0.377 + 0.5)
    assert w.v_spread_mps < 0.05, w


def test_moving_min_mps_zero_counts_any_velocity_as_motion_and_never_divides_by_zero() -> None:
    """``moving_min_mps`` 0 is allowed (ge=0): a box standing still (speed exactly 0) is
    then below no threshold, and the direction of motion ``v / |v|`` was 0 / 0 (a
    ZeroDivisionError on main). Now it has no direction; any speed at all is motion."""
    tracks = ObstacleTracks(TrackParams(moving_min_mps=0.0))
    tracks.update(0.0, "still", (1.0, 2.0), (0.4, 0.4), 0.0)
    tracks.update(0.1, "still", (1.0, 2.0), (0.4, 0.4), 0.0)
    for k in range(10):
        tracks.update(k * 0.1, "walker", (0.3 * k * 0.1, 0.0), (0.4, 0.4), 0.0)
    (still, walker) = tracks.obstacles(0.9)
    assert still.v_w_mps == (0.0, 0.0) and walker.v_w_mps[0] > 0.0
    assert tracks._tracks["still"].u == (0.0, 0.0) and tracks._tracks["walker"].u == (1.0, 0.0)
