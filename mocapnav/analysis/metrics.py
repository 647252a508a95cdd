"""Measures of a flight against the simulator's ground truth.

Smoothness (issue 18): *path efficiency* is the flown length over the shortest collision-free
length (:mod:`mocapnav.analysis.shortest`); *oscillation* counts how often the drone's lateral
velocity changes sign while the obstacle field repels it, per second of being repelled::

    u      = (g - p) / |g - p|              unit vector from the drone to its setpoint (plan)
    v_lat  = u_x v_y - u_y v_x              lateral velocity, m/s (+ to the left of u)
    change = v_lat passing from beyond +band to beyond -band or back (hysteresis: noise
             around zero is no change); the side is forgotten whenever the field lets go
    rate   = changes / max(repelled time, OSCILLATION_MIN_S)      1/s

A drone that slides once around a box changes side once or twice; one that dances between
two boxes, reaching for the goal and escaping left then right, changes side every second.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from mocapnav.analysis.shortest import footprint, shortest_path_m
from mocapnav.config import Config
from mocapnav.core.supervisor import Phase
from mocapnav.mission import Mission
from mocapnav.runtime.assembly import FlightResult
from mocapnav.sim.model.simulator import Simulator

EFFICIENCY_MIN_PATH_M = 0.5
"""Below this shortest length (a hover, a turn on the spot) the ratio measures hover jitter,
not the path: path efficiency is left out (None)."""
OSCILLATION_BAND_MPS = 0.05   # the lateral velocity's hysteresis band, each side of zero
OSCILLATION_MIN_S = 1.0       # a shorter repelled time is counted as this long


class _Recorded(Protocol):
    """What a flight's recorder gives (analysis/experiments.py ``Recorder``): per control
    step ``t_s`` and ``wp_index`` arrays."""

    def arrays(self) -> dict[str, np.ndarray]: ...


def truth_arrays(sim: Simulator) -> dict[str, np.ndarray]:
    """Ground truth per mocap frame: t_s, p_w_m (n, 3), yaw_w_rad, occluded."""
    tr = sim.truth
    return {
        "t_s": np.array([s.t_s for s in tr]),
        "p_w_m": np.array([s.p_w_m for s in tr]).reshape(-1, 3),
        "yaw_w_rad": np.array([s.yaw_w_rad for s in tr]),
        "occluded": np.array([s.occluded for s in tr], dtype=bool),
    }


def rms(values: np.ndarray) -> float:
    """Root mean square of ``values`` (NaN when empty)."""
    return float(math.sqrt(np.mean(np.square(values)))) if values.size else math.nan


def path_lengths(result: FlightResult, mission: Mission, cfg: Config, rec: _Recorded
                 ) -> tuple[float | None, float | None]:
    """(flown, shortest) horizontal metres from the mission's start (take-off done) to the
    landing; the climb and the descent count on neither side. Flown: the ground truth's length
    in the plan, each stretch spent within the mission's position tolerance of the waypoint
    being flown to (hovering there, holding, turning on the spot) counted as the straight
    lines from where it began to the waypoint and on to where it ended, so the hover's jitter
    is not path and the flown path, like the shortest, runs through every waypoint
    (:func:`flown_xy_m`; ``rec``: the flight's recorder, for the waypoint flown to). Shortest:
    from where the mission started through the waypoints around the static boxes inflated by
    the hull radius (shortest.py); a walker that stops counts as a box where it stops."""
    sup = result.flight.supervisor
    if result.sim is None or sup.t_mission_s is None:
        return None, None
    tr = truth_arrays(result.sim)
    t0 = sup.t_mission_s
    land = [e.t_s for e in sup.events if e.phase is Phase.LANDING and e.t_s >= t0]
    t1 = land[0] if land else float(tr["t_s"][-1])
    sel = (tr["t_s"] >= t0) & (tr["t_s"] <= t1)
    if sel.sum() < 2:
        return None, None
    p = tr["p_w_m"][sel][:, :2]
    flown = flown_xy_m(p, tr["t_s"][sel], mission, rec)
    # the still boxes, and a walker that stops where it stays (the drone must pass it there)
    statics = [o for o in mission.obstacles if o.still_at_end]
    polys = [footprint(o.position(math.inf), o.size_m, o.yaw_w_rad, cfg.drone.hull_radius_m)
             for o in statics]
    pts = [(p[0][0], p[0][1], 0.0)] + [(w.p_w_m[0], w.p_w_m[1], 0.0) for w in mission.waypoints]
    return flown, shortest_path_m(pts, polys)


def flown_xy_m(p: np.ndarray, t_s: np.ndarray, mission: Mission, rec: _Recorded) -> float:
    """Plan length of ``p`` (n, 2) with every run of samples within the position tolerance
    (per axis) of the waypoint flown to at ``t_s`` replaced by the two straight lines from
    where it began to that waypoint's centre and from there to where it ended. The hover's
    jitter is not path, and the flown path is closed to each waypoint as the shortest path
    (which runs through the centres) is: a waypoint reached on entering its tolerance, with
    no hold, and the mission's last, where the flight ends on entering it, count to their
    centre, so flown / shortest >= 1 up to the shortest path's few millimetres."""
    ra = rec.arrays()
    if ra["t_s"].size:
        k = np.clip(np.searchsorted(ra["t_s"], t_s, side="right") - 1, 0, None)
        index = ra["wp_index"][k]
    else:
        index = np.zeros(len(t_s), dtype=int)
    goals = np.array([w.p_w_m[:2] for w in mission.waypoints], float)
    which = np.clip(index, 0, len(goals) - 1)
    target = goals[which]
    near = np.all(np.abs(p - target) < mission.tolerance.position_m, axis=1)
    pts: list[np.ndarray] = []
    i, n = 0, len(p)
    while i < n:
        if not near[i]:
            pts.append(p[i])
            i += 1
            continue
        j = i
        while j + 1 < n and near[j + 1] and which[j + 1] == which[i]:
            j += 1
        # the flight ends in the last one: its path ends at the centre
        pts.extend((p[i], target[i]) if j == n - 1 else (p[i], target[i], p[j]))
        i = j + 1
    q = np.asarray(pts, float).reshape(-1, 2)
    return float(np.sum(np.linalg.norm(np.diff(q, axis=0), axis=1))) if len(q) > 1 else 0.0


def flown_m(p_w_m: np.ndarray) -> float:
    """Length (metres) of the polyline through the positions ``p_w_m`` (n, 2 or 3)."""
    p = np.asarray(p_w_m, float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


def path_efficiency(flown_m: float | None, shortest_m: float | None) -> float | None:
    """flown / shortest; None when either is unknown, the way is closed (inf) or the
    shortest path is below EFFICIENCY_MIN_PATH_M."""
    if flown_m is None or shortest_m is None or not math.isfinite(shortest_m) \
            or shortest_m < EFFICIENCY_MIN_PATH_M:
        return None
    return flown_m / shortest_m


def lateral_velocity_mps(t_s: np.ndarray, p_xy_w_m: np.ndarray, goal_xy_w_m: np.ndarray
                         ) -> np.ndarray:
    """Per sample, the plan velocity across the line to the goal (m/s, + to its left): the
    positions (n, 2) differenced over ``t_s`` (seconds); 0 where the goal is under the
    drone (within a millimetre) or fewer than two samples exist."""
    t = np.asarray(t_s, float)
    p = np.asarray(p_xy_w_m, float).reshape(-1, 2)
    g = np.asarray(goal_xy_w_m, float).reshape(-1, 2)
    if t.size < 2:
        return np.zeros(t.size)
    v = np.gradient(p, t, axis=0)
    to = g - p
    n = np.linalg.norm(to, axis=1)
    far = n > 1e-3
    u = np.zeros_like(to)
    u[far] = to[far] / n[far, None]
    return u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]


def oscillation(t_s: Sequence[float] | np.ndarray, lateral_mps: Sequence[float] | np.ndarray,
                repelled: Sequence[bool] | np.ndarray, band_mps: float = OSCILLATION_BAND_MPS
                ) -> tuple[float, int, float]:
    """(rate 1/s, sign changes, repelled seconds): sign changes of ``lateral_mps`` beyond
    ``band_mps`` each way, counted only over samples where ``repelled``; a sample's time is
    up to the next sample."""
    t = np.asarray(t_s, float)
    lat = np.asarray(lateral_mps, float)
    rep = np.asarray(repelled, bool)
    changes, side, held_s = 0, 0, 0.0
    for k in range(t.size):
        if not rep[k] or not math.isfinite(lat[k]):
            side = 0
            continue
        if k + 1 < t.size:
            held_s += float(t[k + 1] - t[k])
        now = 1 if lat[k] > band_mps else (-1 if lat[k] < -band_mps else 0)
        if now == 0 or now == side:
            continue
        changes += side != 0
        side = now
    return changes / max(held_s, OSCILLATION_MIN_S), changes, held_s
