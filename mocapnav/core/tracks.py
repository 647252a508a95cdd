"""Obstacle tracks: each mocap-tracked obstacle's position and a filtered, bounded velocity.

Pure; time is an argument (the mocap capture time, seconds). Per obstacle, on each tracked pose
at ``t`` after the previous one at ``t_prev`` (``dt = t - t_prev``)::

    v_raw = (c - c_prev) / dt                      finite difference of the centre, m/s
    a     = 1 - exp(-dt / tau)                     first-order low pass, time constant tau
    v     = v + a (v_raw - v),  then |v| <= v_max  (scaled down along its direction)

A walker turning round reverses at once, and the filter would take about ``tau ln 2`` to
pass through zero (the walker a still box for a moment, then slower than it walks): when the
raw velocity is against the direction of motion ``u`` (below) and at least ``REVERSE_SHARE``
of the filtered speed (and ``moving_min_mps``), the filter restarts from it, ``v = v_raw``.

**How sure the velocity is.** A slower low pass of the same velocity, ``v_slow`` (time
constant ``spread_tau_s``), lags every change; ``spread = |v - v_slow|`` (m/s) is the
velocity's recent change: 0 on a steady walk, ``|v_slow|`` as a walker stops, decaying with
``spread_tau_s`` once the motion is steady again. A turn round restarts both filters (the turn
itself is predicted from the turns below). The field
widens a walker's predicted place by it (:mod:`mocapnav.core.yielding`).

The first pose of a track gives ``v = 0``. Poses closer than ``min_dt_s`` to the previous one
are kept for the position but wait to be differenced (a mocap's jitter would otherwise
divide sub-millimetre noise by microseconds). A track not updated for ``stale_s`` keeps its
last position (forgetting an obstacle would be worse) and reports ``v = 0``: an unseen box is
not predicted to walk on.

Turning round: while a track moves (``|v| >= moving_min_mps`` and ``|v| > 0``: with
``moving_min_mps`` 0 any velocity is motion) its direction of motion is kept;
when the velocity turns against it (``v . u < 0``, moving) the track's position is a *turn*,
kept as the latest turn on that side (``u`` then the new direction). A walker pacing to and
fro between two points shows both after its first two turns; the field predicts it back from
them (:mod:`mocapnav.core.yielding`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from mocapnav.core.checked import DAY_S, PERIOD_MIN_S, SPEED_MAX_MPS, Checked, num
from mocapnav.core.records import fast_new
from mocapnav.core.types import Obstacle

TURN_APART_M = 0.1   # a turn this near the new one is the same end of the beat
_ZERO_V = (0.0, 0.0)
_new_obstacle = fast_new(Obstacle)   # every field, positionally: one per box and step
REVERSE_SHARE = 0.5  # a raw velocity against the motion this large (of |v|) is a turn


@dataclass(frozen=True, slots=True)
class TrackParams(Checked):
    """Velocity filter of the obstacle tracks (seconds, m/s)."""

    tau_s: float = num(0.3, ge=PERIOD_MIN_S, le=DAY_S)
    v_max_mps: float = num(1.5, ge=0, le=SPEED_MAX_MPS)
    min_dt_s: float = num(0.02, ge=0, le=DAY_S)
    stale_s: float = num(0.5, gt=0, le=DAY_S)
    moving_min_mps: float = num(0.05, ge=0, le=SPEED_MAX_MPS)
    spread_tau_s: float = num(1.0, ge=PERIOD_MIN_S, le=DAY_S)


@dataclass(slots=True)
class _Track:
    t_s: float                      # last pose
    c_w_m: tuple[float, float]
    t_ref_s: float                  # last differenced pose
    c_ref_w_m: tuple[float, float]
    v_w_mps: tuple[float, float]
    size_m: tuple[float, float]
    yaw_w_rad: float
    u: tuple[float, float] = (0.0, 0.0)      # direction of motion (unit; 0 until it moved)
    turns: tuple[tuple[float, float], ...] = ()   # the latest turn each way
    v_slow_w_mps: tuple[float, float] = (0.0, 0.0)    # the slower low pass (spread)


class ObstacleTracks:
    """One track per obstacle name; :meth:`obstacles` gives the boxes with their velocities."""

    def __init__(self, params: TrackParams | None = None) -> None:
        self.p = params if params is not None else TrackParams()
        self._tracks: dict[str, _Track] = {}

    def update(self, t_s: float, name: str, c_w_m: tuple[float, float],
               size_m: tuple[float, float], yaw_w_rad: float) -> None:
        """Fold in a tracked pose of ``name`` (world frame, metres) captured at ``t_s``.
        A pose not newer than the track's last is ignored."""
        c = (float(c_w_m[0]), float(c_w_m[1]))
        tr = self._tracks.get(name)
        if tr is None:
            self._tracks[name] = _Track(t_s, c, t_s, c, (0.0, 0.0), size_m, yaw_w_rad)
            return
        if t_s <= tr.t_s:
            return
        tr.t_s, tr.c_w_m, tr.size_m, tr.yaw_w_rad = t_s, c, size_m, yaw_w_rad
        dt = t_s - tr.t_ref_s
        p = self.p
        if dt < p.min_dt_s:
            return
        ref, v0, s0 = tr.c_ref_w_m, tr.v_w_mps, tr.v_slow_w_mps
        if (c[0] == ref[0] and c[1] == ref[1] and v0[0] == 0.0 and v0[1] == 0.0
                and s0[0] == 0.0 and s0[1] == 0.0 and p.moving_min_mps > 0.0
                and p.v_max_mps >= 0.0):
            # a still box where it was: the raw velocity is a zero, and a zero filtered
            # toward a zero is +0.0 whatever the zeros' signs (v + a (r - v) with v, r = +-0
            # and 0 <= a < 1); no turn (|r| = 0 < moving_min_mps), nothing to bound. So the
            # steps below would give exactly this
            tr.v_w_mps = tr.v_slow_w_mps = _ZERO_V
            tr.t_ref_s, tr.c_ref_w_m = t_s, c
            return
        rx = (c[0] - ref[0]) / dt
        ry = (c[1] - ref[1]) / dt
        a = 1.0 - math.exp(-dt / p.tau_s)
        vx = v0[0] + a * (rx - v0[0])
        vy = v0[1] + a * (ry - v0[1])
        raw = math.hypot(rx, ry)
        b = 1.0 - math.exp(-dt / p.spread_tau_s)
        sx, sy = s0
        sx, sy = sx + b * (vx - sx), sy + b * (vy - sy)
        u0 = tr.u
        turned = rx * u0[0] + ry * u0[1] < 0.0 and raw >= p.moving_min_mps and \
            raw >= REVERSE_SHARE * math.hypot(v0[0], v0[1])
        if turned:
            vx, vy = rx, ry
        speed = math.hypot(vx, vy)
        if speed > p.v_max_mps:
            k = p.v_max_mps / speed
            vx, vy = vx * k, vy * k
        # turned round: both filters restart from it (the turn is predicted from the turns
        # kept below, it is not an uncertainty)
        tr.v_slow_w_mps = (vx, vy) if turned else (sx, sy)
        tr.v_w_mps, tr.t_ref_s, tr.c_ref_w_m = (vx, vy), t_s, c
        speed = math.hypot(vx, vy)
        if speed >= p.moving_min_mps and speed > 0.0:     # (moving_min_mps 0: any speed)
            u = (vx / speed, vy / speed)
            if vx * u0[0] + vy * u0[1] < 0.0:
                # turned round: keep this turn and the latest one on the other side, ahead
                # of it by more than TURN_APART_M (the turn before it at this end is a few
                # millimetres off this one, and is not the end it now walks to)
                old = [q for q in tr.turns
                       if (q[0] - c[0]) * u[0] + (q[1] - c[1]) * u[1] > TURN_APART_M]
                tr.turns = (c, *old[:1])
            tr.u = u

    def obstacles(self, now_s: float) -> list[Obstacle]:
        """Every tracked box as last seen, with its velocity (zero once stale at ``now_s``)."""
        out = []
        stale_s = self.p.stale_s
        for name, tr in self._tracks.items():
            if now_s - tr.t_s <= stale_s:
                v = tr.v_w_mps
                spread = math.hypot(v[0] - tr.v_slow_w_mps[0], v[1] - tr.v_slow_w_mps[1])
            else:
                v, spread = (0.0, 0.0), 0.0
            out.append(_new_obstacle(name, tr.c_w_m, tr.size_m, tr.yaw_w_rad, v, tr.turns,
                                     spread))
        return out

    def __len__(self) -> int:
        return len(self._tracks)
