"""Stopping paths: what a vehicle flies on its last command, and how close that comes to the
boxes and the fence (the arithmetic of the watchdog envelope, core/envelope.py).

A path is a list of points ``(t_s from now, x_w_m, y_w_m, z_w_m)``, world frame: the
AR.Drone's (:func:`tilt_path`: the held tilt to the watchdog, then its hover's brake) or a
MAVLink autopilot's (:func:`velocity_path`: the setpoint to the offboard timeout, then a
straight brake), time-stepped in steps of ``step_s``. :func:`path_clearance` is the smallest
clearance of the hull to every box (each moved along its tracked velocity for the time into the
path) and the smallest depth inside the walls over the path's points; :func:`nearest_box` the
box the path comes nearest and where. These run several times for each bounded command, so
they are written for plain-float speed: one box's geometry (its yaw's cosine and sine, its half
sides) computed once per path, not once per point; boxes that cannot come nearer than what is
already found are skipped by a bound on the path's reach (the signed distance to a box is
1-Lipschitz in the point and in the box's shift) or on the path's horizontal box
(:func:`path_extent`: the box centre's distance to it less the half diagonal), the walls by
that box's depth. The numbers are those of :func:`mocapnav.core.avoidance.surface_offset` at
every point, to the bit. The envelope's per-step shortcuts that rely on these (each box's
clearance at the start computed once, the first steps of every candidate's path shared,
the candidates' clearances nearest box first) are in core/envelope.py and
docs/performance.md.
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Sequence
from dataclasses import dataclass, field

from mocapnav.core.avoidance import clearance_m, surface_offset
from mocapnav.core.frames import body_to_world_xy
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import G_MPS2, TiltParams
from mocapnav.core.types import Estimate, LinkAction, LinkCommand, Obstacle, VelocityCommand

STOPPED_MPS = 0.02   # the stopping path ends once the horizontal speed is below this
PX4_OFFBOARD_LOSS_S = 1.0      # COM_OF_LOSS_T default
ARDUPILOT_GUIDED_TIMEOUT_S = 3.0   # GUID_TIMEOUT default
# a box is skipped when a bound on its clearance beats the best found by this much (m): far
# above the bound's rounding (1e-15 m at room scale), far below anything judged
SKIP_SLACK_M = 1e-9

Point = tuple[float, float, float, float]   # (t_s from now, x_w_m, y_w_m, z_w_m)
Walls = tuple[tuple[float, float], ...]     # ((x_min, x_max), (y_min, y_max), (z_min, z_max))
# (reach m, x_min, x_max, y_min, y_max, z_max m, the arc's memo: _arc): path_extent
Extent = tuple[float, float, float, float, float, float, list]
# one box as the path tests use it (box_geometry): centre x, y (m), its yaw's cosine and sine,
# half sides x, y (m), velocity x, y (m/s), speed (m/s), half the footprint's diagonal (m),
# moving, half the diagonal of all of size_m (m: capsule_keeps' box radius)
Geometry = tuple[float, float, float, float, float, float, float, float, float, float, bool,
                 float]


@dataclass(frozen=True, slots=True)
class TiltHold:
    """An AR.Drone's failsafe on its last PCMD (the tilt model's constants: VehicleParams)."""

    tilt: TiltParams            # the velocity loop the link applies (drag, kv, limits)
    watchdog_s: float = 2.0     # VehicleParams.link_timeout_s
    command_delay_s: float = 0.10
    tau_tilt_s: float = 0.10
    tau_vz_s: float = 0.71
    tau_yaw_s: float = 0.10
    hover_brake_s: float = 0.5
    brake_max_s: float = 3.0    # the hover's brake is followed this long at most
    # what the model leaves out (the air's changes, the onboard hover's flow bias, the link's
    # cycle) as a margin on the boxes growing with the time into the path: this much per
    # second (m/s), up to residual_max_m (docs/safety.md has why these numbers)
    residual_mps: float = 0.02
    residual_max_m: float = 0.02

    @classmethod
    def of(cls, tilt: TiltParams, vehicle: VehicleParams) -> TiltHold:
        return cls(tilt, vehicle.link_timeout_s, vehicle.command_delay_s, vehicle.tau_tilt_s,
                   vehicle.tau_vz_s, vehicle.tau_yaw_s, vehicle.hover_brake_s)


@dataclass(frozen=True, slots=True)
class VelocityHold:
    """A MAVLink autopilot's failsafe on its last velocity setpoint."""

    timeout_s: float            # COM_OF_LOSS_T / GUID_TIMEOUT
    tau_v_s: float = 0.3        # the velocity servo's time constant
    brake_mps2: float = 2.0     # the stop after the timeout

    @classmethod
    def of(cls, flavour: str) -> VelocityHold:
        return cls(ARDUPILOT_GUIDED_TIMEOUT_S if flavour == "ardupilot" else PX4_OFFBOARD_LOSS_S)


Decays = tuple[float, float, float, float, float]
Residual = tuple[float, float]   # (m/s into the path, at most m): min(rate t, cap)


@dataclass(frozen=True, slots=True)
class PathStart:
    """Where an AR.Drone path starts besides the estimate (core/wind_observer.py): the tilt
    flown (fwd, left, rad), the commands in flight (``TiltHistory.pending``: seconds from now,
    fwd, left; those acting before the new one), when the new one acts (s), the horizontal
    velocity and the air's (world frame, m/s). ``memo``: a dict for :func:`tilt_path` to keep
    the path's part up to the new command's effect in (the same for any held command from the
    same estimate, model and step: one bound()'s candidates); None: none kept."""

    tilt: tuple[float, float]
    flight: list[tuple[float, float, float]]
    act_s: float
    v_w_mps: tuple[float, float]
    air_w_mps: tuple[float, float]
    memo: dict | None = field(default=None, compare=False, repr=False)


def step_decays(m: TiltHold, h: float, cache: dict[float, Decays]) -> Decays:
    """The first-order factors of a step of ``h`` s (tilt at its midpoint, yaw rate, drag and
    its integral, climb rate), kept in ``cache`` (16 step lengths at most)."""
    got = cache.get(h)
    if got is None:
        d = m.tilt.drag_per_s
        e_d = math.exp(-d * h)
        got = (math.exp(-0.5 * h / m.tau_tilt_s), math.exp(-h / m.tau_yaw_s), e_d,
               (1.0 - e_d) / d if d > 0.0 else h, math.exp(-h / m.tau_vz_s))
        if len(cache) < 16:
            cache[h] = got
    return got


def tilt_path(m: TiltHold, step_s: float, est: Estimate, prev_tilt: tuple[float, float],
              held: tuple[float, float, float, float] | None,
              cache: dict[float, Decays], start: PathStart | None = None) -> list[Point]:
    """The AR.Drone's stopping path from ``est``: the previous command's tilt ``prev_tilt``
    (fwd, left, rad) for ``command_delay_s``, then the held (fwd tilt, left tilt, vz_ref,
    yaw rate) ``held`` to the watchdog (None: the onboard hover from the command's effect),
    then the hover's brake ``tilt_ref = -atan(v_b / (g hover_brake_s))`` until the drone is
    still or ``brake_max_s`` has passed. Tilt, yaw rate and climb rate are first order.
    With ``start`` (core/wind_observer.py): the commands in flight act until the new one
    does (from the tilt flown), the watchdog counts from its arrival, the path starts from
    the observer's velocity and the drag acts on the velocity in the air, ``v - w`` (the
    hover then settles at the drift ``d w tb / (1 + d tb)``, followed straight). A
    ``start.memo`` keeps the steps before the new command acts for the next call with the
    same ``est``, ``m``, ``step_s`` and ``start`` (they do not depend on ``held``)."""
    act = m.command_delay_s if start is None else start.act_s
    if held is not None:
        fwd_c, left_c, vz_c, r_c = held
        hover_from = m.watchdog_s if start is None else m.watchdog_s + act - m.command_delay_s
    else:   # HOVER: the onboard brake from the moment it acts
        fwd_c = left_c = vz_c = r_c = 0.0
        hover_from = act
    tmax = m.tilt.tilt_max_rad
    x, y, z = est.p_w_m
    vx, vy, vz = est.v_w_mps
    yaw, r = est.yaw_w_rad, est.yaw_rate_radps
    fwd, left = prev_tilt
    flight = [(0.0, fwd, left)]
    wx = wy = sx = sy = 0.0
    if start is not None:
        fwd, left = start.tilt
        flight = list(start.flight)
        (vx, vy), (wx, wy) = start.v_w_mps, start.air_w_mps
        kb = 1.0 / m.hover_brake_s + m.tilt.drag_per_s
        sx, sy = m.tilt.drag_per_s * wx / kb, m.tilt.drag_per_s * wy / kb
    d, k_hover = m.tilt.drag_per_s, G_MPS2 * m.hover_brake_s
    delay, tau_yaw, tau_vz = act, m.tau_yaw_s, m.tau_vz_s
    t, end = 0.0, hover_from + m.brake_max_s
    pts: list[Point] = [(0.0, x, y, z)]
    append = pts.append
    tan, cos, sin, atan = math.tan, math.cos, math.sin, math.atan
    stopped2 = STOPPED_MPS * STOPPED_MPS
    get = cache.get
    g = G_MPS2
    # the phases' ends less 1e-9 s, the same floats every step: computed once
    end_e, delay_e, hover_e = end - 1e-9, delay - 1e-9, hover_from - 1e-9
    # Three loops, one a phase (t only grows), each step the same operations in the same order
    # as one loop over them would do; what a phase holds fixed (its references, a full step's
    # factors and their 1 - e, 0.5 h, ref h) is computed once.
    memo = start.memo if start is not None and end_e >= delay_e else None
    known = memo.get(step_s) if memo is not None else None
    if known is not None:   # the first phase as computed before (end_e never bound it)
        t, x, y, z, vx, vy, vz, yaw, r, fwd, left, first = known
        pts = list(first)
        append = pts.append
    while known is None and t < end_e and t < delay_e:   # the commands in flight still act
        while len(flight) > 1 and flight[1][0] <= t + 1e-9:
            flight.pop(0)
        h = (flight[1][0] if len(flight) > 1 else delay) - t
        fr, lr, vzr, rr = flight[0][1], flight[0][2], vz, r
        if step_s < h:
            h = step_s
        e_half, e_r, e_d, g1, e_z = get(h) or step_decays(m, h, cache)
        df, dl, dr = fwd - fr, left - lr, r - rr
        de, dle = df * e_half, dl * e_half
        fmid, lmid = fr + de, lr + dle
        fwd, left = fr + de * e_half, lr + dle * e_half
        ymid = yaw + 0.5 * h * (r + rr)
        yaw += rr * h + dr * tau_yaw * (1.0 - e_r)
        r = rr + dr * e_r
        afx, afy = g * tan(fmid), g * tan(lmid)
        c, sn = cos(ymid), sin(ymid)
        ax, ay = c * afx - sn * afy, sn * afx + c * afy
        if d > 0.0:
            ex_, ey_ = ax / d + wx, ay / d + wy
            dvx, dvy = vx - ex_, vy - ey_
            x += ex_ * h + dvx * g1
            y += ey_ * h + dvy * g1
            vx, vy = ex_ + dvx * e_d, ey_ + dvy * e_d
        else:
            x += (vx + 0.5 * ax * h) * h
            y += (vy + 0.5 * ay * h) * h
            vx, vy = vx + ax * h, vy + ay * h
        dvz = vz - vzr
        z += vzr * h + dvz * tau_vz * (1.0 - e_z)
        vz = vzr + dvz * e_z
        t += h
        append((t, x, y, z))
    if memo is not None and known is None:
        memo[step_s] = (t, x, y, z, vx, vy, vz, yaw, r, fwd, left, tuple(pts))
    full = get(step_s) or step_decays(m, step_s, cache)
    fr, lr, vzr, rr = fwd_c, left_c, vz_c, r_c
    h = -1.0
    while t < end_e and t < hover_e:     # the held command, to the watchdog
        hn = hover_from - t
        if hn >= step_s:      # min(step_s, hover_from - t)
            hn = step_s
        if hn != h:           # a full step's factors but at the phase's end
            h = hn
            e_half, e_r, e_d, g1, e_z = full if h == step_s else (get(h)
                                                                  or step_decays(m, h, cache))
            hh, rrh, vzrh, om_r, om_z = 0.5 * h, rr * h, vzr * h, 1.0 - e_r, 1.0 - e_z
        df, dl, dr = fwd - fr, left - lr, r - rr
        de, dle = df * e_half, dl * e_half
        fmid, lmid = fr + de, lr + dle
        fwd, left = fr + de * e_half, lr + dle * e_half
        ymid = yaw + hh * (r + rr)
        yaw += rrh + dr * tau_yaw * om_r
        r = rr + dr * e_r
        afx, afy = g * tan(fmid), g * tan(lmid)
        c, sn = cos(ymid), sin(ymid)
        ax, ay = c * afx - sn * afy, sn * afx + c * afy
        if d > 0.0:
            ex_, ey_ = ax / d + wx, ay / d + wy
            dvx, dvy = vx - ex_, vy - ey_
            x += ex_ * h + dvx * g1
            y += ey_ * h + dvy * g1
            vx, vy = ex_ + dvx * e_d, ey_ + dvy * e_d
        else:
            x += (vx + 0.5 * ax * h) * h
            y += (vy + 0.5 * ay * h) * h
            vx, vy = vx + ax * h, vy + ay * h
        dvz = vz - vzr
        z += vzrh + dvz * tau_vz * om_z
        vz = vzr + dvz * e_z
        t += h
        append((t, x, y, z))
    h = step_s
    e_half, e_r, e_d, g1, e_z = full
    hh, zh, om_r, om_z = 0.5 * h, 0.0 * h, 1.0 - e_r, 1.0 - e_z   # zh: the refs' 0 times h
    while t < end_e:     # the onboard hover's brake, references 0 but the tilt's
        if (vx - sx) * (vx - sx) + (vy - sy) * (vy - sy) < stopped2:
            if sx != 0.0 or sy != 0.0:   # then the drift, straight
                append((end, x + sx * (end - t), y + sy * (end - t), z))
            break
        c, sn = cos(yaw), sin(yaw)       # the body frame's velocity: R(-yaw) v
        vbx, vby = c * vx + sn * vy, -sn * vx + c * vy
        fr = -atan(vbx / k_hover)        # max(-tmax, min(tmax, .)), NaN alike
        fr = tmax if not fr < tmax else fr
        fr = -tmax if not fr > -tmax else fr
        lr = -atan(vby / k_hover)
        lr = tmax if not lr < tmax else lr
        lr = -tmax if not lr > -tmax else lr
        df, dl, dr = fwd - fr, left - lr, r - 0.0
        de, dle = df * e_half, dl * e_half
        fmid, lmid = fr + de, lr + dle
        fwd, left = fr + de * e_half, lr + dle * e_half
        ymid = yaw + hh * (r + 0.0)
        yaw += zh + dr * tau_yaw * om_r
        r = 0.0 + dr * e_r
        afx, afy = g * tan(fmid), g * tan(lmid)
        c, sn = cos(ymid), sin(ymid)
        ax, ay = c * afx - sn * afy, sn * afx + c * afy
        if d > 0.0:
            ex_, ey_ = ax / d + wx, ay / d + wy
            dvx, dvy = vx - ex_, vy - ey_
            x += ex_ * h + dvx * g1
            y += ey_ * h + dvy * g1
            vx, vy = ex_ + dvx * e_d, ey_ + dvy * e_d
        else:
            x += (vx + 0.5 * ax * h) * h
            y += (vy + 0.5 * ay * h) * h
            vx, vy = vx + ax * h, vy + ay * h
        dvz = vz - 0.0
        z += zh + dvz * tau_vz * om_z
        vz = 0.0 + dvz * e_z
        t += h
        append((t, x, y, z))
    return pts


def velocity_path(m: VelocityHold, step_s: float, est: Estimate, lc: LinkCommand
                  ) -> list[Point]:
    """MAVLink: the stopping path of ``lc``: the setpoint followed (first order, ``tau_v_s``)
    until ``timeout_s``, then a straight deceleration at ``brake_mps2``; steps of
    ``step_s``."""
    tw = lc.twist_b if lc.action is LinkAction.FLY else VelocityCommand((0.0, 0.0, 0.0),
                                                                         0.0)
    cx, cy = body_to_world_xy(tw.v_b_mps[0], tw.v_b_mps[1], est.yaw_w_rad)
    cz = tw.v_b_mps[2]
    x, y, z = est.p_w_m
    vx, vy, vz = est.v_w_mps
    pts: list[Point] = [(0.0, x, y, z)]
    t, e = 0.0, math.exp(-step_s / m.tau_v_s)
    while t < m.timeout_s - 1e-9:
        h = min(step_s, m.timeout_s - t)
        e_h = e if h == step_s else math.exp(-h / m.tau_v_s)
        g = m.tau_v_s * (1.0 - e_h)
        x, y, z = x + cx * h + (vx - cx) * g, y + cy * h + (vy - cy) * g, z + cz * h + (
            vz - cz) * g
        vx, vy, vz = cx + (vx - cx) * e_h, cy + (vy - cy) * e_h, cz + (vz - cz) * e_h
        t += h
        pts.append((t, x, y, z))
    speed = math.sqrt(vx * vx + vy * vy + vz * vz)
    stop_s = speed / m.brake_mps2
    n = max(1, math.ceil(stop_s / step_s))
    for i in range(1, n + 1):     # a straight deceleration at brake_mps2
        s = stop_s * i / n
        f = (s - 0.5 * m.brake_mps2 * s * s / max(speed, 1e-9)) if speed > 0 else 0.0
        pts.append((t + s, x + vx * f, y + vy * f, z + vz * f))
    return pts


def _box_nearest(path: list[Point], g: Geometry, hull_m: float, best: float,
                 enough: float = -math.inf, residual: Residual = (0.0, 0.0),
                 arc: list[float] | None = None) -> tuple[float, int]:
    """The smallest hull clearance to the box ``g`` (:func:`box_geometry`; moved at its
    velocity) over ``path`` if below ``best``, and the index of the first point that has it;
    else ``(best, -1)``. Each point's clearance is
    :func:`~mocapnav.core.avoidance.clearance_m`'s, operation for operation. Once one is below
    ``enough`` that one is returned at once (the rest are not looked at). Each clearance is
    less the residual margin ``min(rate t, cap)`` (``residual``).

    With the path's ``arc`` (:func:`path_arc`) the points that cannot come below ``best``
    are not looked at: the signed distance to a box is 1-Lipschitz, so from a point ``i``
    with clearance ``q`` a later point ``j`` has at least ``q`` less its length along the
    path (``arc[j] - arc[i]``), the box's travel (``|v| (t_end - t_i)`` at most) and the
    residual's growth (to its value at the end at most); every point whose arc is short of
    ``arc[i] + q - best`` less those and ``SKIP_SLACK_M`` is passed over. None of them would
    have lowered ``best`` (nor changed the index): the same answer."""
    cx, cy, c, s, hx, hy, vox, voy, speed, _, moving, _ = g
    hypot = math.hypot
    at = -1
    rate, cap = residual
    if arc is None:     # every point, the loop as it was
        for i, (t, px, py, _) in enumerate(path):
            if moving:
                dx = px - (cx + vox * t)
                dy = py - (cy + voy * t)
            else:
                dx = px - cx
                dy = py - cy
            lx = c * dx + s * dy           # into the box frame: R(-yaw)
            ly = -s * dx + c * dy
            ox = lx - (hx if lx > hx else (-hx if -hx > lx else lx))
            oy = ly - (hy if ly > hy else (-hy if -hy > ly else ly))
            if ox == 0.0 and oy == 0.0:    # inside: the depth to the nearest face
                px_in, py_in = hx - abs(lx), hy - abs(ly)
                dist = -px_in if px_in < py_in else -py_in
            else:
                dist = hypot(ox, oy)
            if rate > 0.0:
                dist -= rate * t if rate * t < cap else cap
            if dist - hull_m < best:
                best, at = dist - hull_m, i
                if best < enough:
                    break
        return best, at
    # the same clearances, point by point, but for those the arc passes over
    n = len(path)
    t_end = path[-1][0]
    res_end = (rate * t_end if rate * t_end < cap else cap) if rate > 0.0 else 0.0
    i = 0
    while i < n:
        t, px, py, _ = path[i]
        if moving:
            dx = px - (cx + vox * t)
            dy = py - (cy + voy * t)
        else:
            dx = px - cx
            dy = py - cy
        lx = c * dx + s * dy           # into the box frame: R(-yaw)
        ly = -s * dx + c * dy
        ox = lx - (hx if lx > hx else (-hx if -hx > lx else lx))
        oy = ly - (hy if ly > hy else (-hy if -hy > ly else ly))
        if ox == 0.0 and oy == 0.0:    # inside: the depth to the nearest face
            px_in, py_in = hx - abs(lx), hy - abs(ly)
            dist = -px_in if px_in < py_in else -py_in
        else:
            dist = hypot(ox, oy)
        res = 0.0
        if rate > 0.0:
            res = rate * t if rate * t < cap else cap
            dist -= res
        q = dist - hull_m
        i += 1
        if q < best:
            best, at = q, i - 1
            if best < enough:
                break
        else:
            gap = q - best - SKIP_SLACK_M - (res_end - res) - speed * (t_end - t)
            if gap > 0.0:
                i = bisect_left(arc, arc[i - 1] + gap, i)
    return best, at


def path_reach(path: list[Point]) -> float:
    """The largest horizontal distance of a point of ``path`` from its first (m)."""
    it = iter(path)
    _, x0, y0, _ = next(it)
    hypot = math.hypot
    far = hypot(x0 - x0, y0 - y0)   # as max() began (0.0, NaN for a NaN start) and went on:
    for _, px, py, _ in it:          # a later one only when greater
        r = hypot(px - x0, py - y0)
        if r > far:
            far = r
    return far


def path_extent(path: list[Point]) -> Extent:
    """In one pass: :func:`path_reach` (the same float), the path's horizontal box
    ``x_min, x_max, y_min, y_max`` and its highest ``z`` (``max`` of the points' z, the same
    float: the first of the highest) (m); and an empty memo for its arc (:func:`_arc`). Every
    point is inside that box (NaN coordinates are left out of it and judged by no test that
    uses it)."""
    it = iter(path)
    _, x0, y0, z0 = next(it)
    hypot = math.hypot
    far = hypot(x0 - x0, y0 - y0)
    xl = xh = x0
    yl = yh = y0
    zh = z0
    for _, px, py, pz in it:
        r = hypot(px - x0, py - y0)
        if r > far:
            far = r
        if px < xl:
            xl = px
        elif px > xh:
            xh = px
        if py < yl:
            yl = py
        elif py > yh:
            yh = py
        if pz > zh:
            zh = pz
    return far, xl, xh, yl, yh, zh, []


def path_arc(path: list[Point]) -> list[float] | None:
    """Each point's horizontal length along ``path`` from its first (m, a running sum of the
    steps' lengths: never decreasing); None when it is not finite."""
    hypot = math.hypot
    it = iter(path)
    _, xp, yp, _ = next(it)
    s = 0.0
    arc = [s]
    append = arc.append
    for _, px, py, _ in it:
        s += hypot(px - xp, py - yp)
        append(s)
        xp, yp = px, py
    return arc if s - s == 0.0 else None      # finite: s - s is 0


def _arc(path: list[Point], ext: Extent) -> list[float] | None:
    """The arc for the next box checked point by point on ``path`` (``ext``: its extent,
    whose memo keeps the count): none for the first (one box does not pay for the pass),
    :func:`path_arc` from the second on, computed once."""
    memo = ext[6]
    if not memo:
        memo.append(None)
        return None
    if len(memo) == 1:
        memo.append(path_arc(path))
    return memo[1]


def box_geometry(obstacles: Sequence[Obstacle]) -> list[Geometry]:
    """Each box in the form the path tests use (:data:`Geometry`), each number the float they
    computed per box per call (``cos(yaw)``, ``0.5 size``, ``hypot(v)``, ``0.5 hypot(size)``):
    one envelope step computes it once for all its paths and tests."""
    cos, sin, hypot = math.cos, math.sin, math.hypot
    out = []
    for ob in obstacles:
        cx, cy = ob.c_w_m
        vx, vy = ob.v_w_mps
        sx, sy = ob.size_m[0], ob.size_m[1]
        out.append((cx, cy, cos(ob.yaw_w_rad), sin(ob.yaw_w_rad), 0.5 * sx, 0.5 * sy, vx, vy,
                    hypot(vx, vy), 0.5 * hypot(sx, sy), vx != 0.0 or vy != 0.0,
                    0.5 * hypot(*ob.size_m)))
    return out


def start_clearances(x_w_m: float, y_w_m: float, obstacles: Sequence[Obstacle], hull_m: float,
                     geometry: Sequence[Geometry] | None = None) -> list[float]:
    """Each box's :func:`~mocapnav.core.avoidance.clearance_m` from ``(x_w_m, y_w_m)``, the
    same floats (its operations in its order, the offset's direction left out), in one loop:
    where every path of one envelope step starts. ``geometry``: :func:`box_geometry` of
    ``obstacles`` (computed when not given)."""
    hypot = math.hypot
    out = []
    for cx, cy, c, s, hx, hy, _, _, _, _, _, _ in (geometry if geometry is not None
                                                else box_geometry(obstacles)):
        dx = x_w_m - cx
        dy = y_w_m - cy
        lx = c * dx + s * dy           # into the box frame: R(-yaw)
        ly = -s * dx + c * dy
        ox = lx - (hx if lx > hx else (-hx if -hx > lx else lx))
        oy = ly - (hy if ly > hy else (-hy if -hy > ly else ly))
        if ox == 0.0 and oy == 0.0:    # inside: the depth to the nearest face
            px_in, py_in = hx - abs(lx), hy - abs(ly)
            out.append((-px_in if px_in < py_in else -py_in) - hull_m)
        else:
            out.append(hypot(ox, oy) - hull_m)
    return out


def _box_bound(g: Geometry, ext: Extent, hull_m: float, t_end: float, res_end: float
               ) -> float:
    """A lower bound, ``SKIP_SLACK_M`` under, on the hull's clearance to the box ``g``
    (:func:`box_geometry`; moved at its velocity for up to ``t_end``, less the residual margin
    up to ``res_end``) from any point in the path's box ``ext`` (:func:`path_extent`): the box
    centre's distance to that box less the half diagonal (the signed distance to a rectangle
    is at least the distance to its centre less that, inside too), the hull, the box's travel
    and ``res_end``."""
    cx, cy = g[0], g[1]
    _, xl, xh, yl, yh, _, _ = ext
    dx = xl - cx if cx < xl else (cx - xh if cx > xh else 0.0)
    dy = yl - cy if cy < yl else (cy - yh if cy > yh else 0.0)
    return math.hypot(dx, dy) - g[9] - hull_m - g[8] * t_end - res_end - SKIP_SLACK_M


def _walls_depth(ext: Extent, walls: Walls) -> float:
    """The path box's depth inside ``walls``: no point of the path is less deep (each of
    :func:`_wall_depth`'s terms is monotone in its coordinate, so in floats too)."""
    _, xl, xh, yl, yh, zh, _ = ext
    (wxl, wxh), (wyl, wyh), (_, wzh) = walls
    return min(xl - wxl, wxh - xh, yl - wyl, wyh - yh, wzh - zh)


def path_clearance(path: list[Point], obstacles: Sequence[Obstacle], hull_m: float,
                   cap_m: float, walls: Walls | None, wall_shift_m: float,
                   floor_m: float = -math.inf, residual: Residual = (0.0, 0.0),
                   extent: Extent | None = None, starts: Sequence[float] | None = None,
                   nearest_first: bool = False, geometry: Sequence[Geometry] | None = None
                   ) -> float:
    """The smallest of the hull's clearance to each box (moved at its velocity) and the depth
    inside ``walls`` (x, y and the ceiling) plus ``wall_shift_m``, over ``path``'s points
    (m); at most ``cap_m``: a box or wall whose bound from the start (its clearance there less
    the path's reach and the box's travel) or from the path's box (:func:`path_extent`,
    :func:`_box_bound`) is not below what is found is not looked at point by point. Exact when
    above ``floor_m``; else some value below ``floor_m`` (the search stops at the first point
    ``SKIP_SLACK_M`` under it: a caller that only wants to know whether the path beats
    ``floor_m`` learns that it does not); the boxes are looked at in their order, or with
    ``nearest_first`` nearest bound first (sooner under ``floor_m``, then another value under
    it; the same when above it: a minimum). The boxes'
    clearances are less the residual margin (``residual``, :func:`_box_nearest`); the walls'
    are not. ``extent``: :func:`path_extent` of ``path``; ``starts``: each box's
    :func:`~mocapnav.core.avoidance.clearance_m` at the path's first point; ``geometry``:
    :func:`box_geometry` of ``obstacles`` (each computed when not given)."""
    _, x0, y0, z0 = path[0]
    ext = extent if extent is not None else path_extent(path)
    reach = ext[0]
    t_end = path[-1][0]
    best = cap_m
    enough = floor_m - SKIP_SLACK_M
    res_end = min(residual[0] * t_end, residual[1])
    geo = geometry if geometry is not None else box_geometry(obstacles)
    near: list[tuple[float, int, Geometry]] = []
    for i, g in enumerate(geo):
        c0 = starts[i] if starts is not None else clearance_m(x0, y0, obstacles[i], hull_m)
        bound = c0 - reach - g[8] * t_end - res_end
        if bound >= best:
            continue
        box = _box_bound(g, ext, hull_m, t_end, res_end)
        if box >= best:
            continue
        near.append((bound if bound > box else box, i, g))
    if nearest_first and len(near) > 1:
        near.sort()
    for bound, _, g in near:
        if bound >= best:     # what is found now beats it
            continue
        best = _box_nearest(path, g, hull_m, best, enough, residual, _arc(path, ext))[0]
        if best < enough:
            return best
    if walls is not None:
        (xl, xh), (yl, yh), (_, zh) = walls
        climb = ext[5] - z0
        if (min(x0 - xl, xh - x0, y0 - yl, yh - y0) - reach + wall_shift_m < best or (
                zh - z0 - climb + wall_shift_m < best)) \
                and _walls_depth(ext, walls) + wall_shift_m < best:
            for _, px, py, pz in path:
                depth = _wall_depth(px, py, pz, xl, xh, yl, yh, zh) + wall_shift_m
                if depth < best:
                    best = depth
                    if best < enough:
                        return best
    return best


def _wall_depth(px: float, py: float, pz: float, xl: float, xh: float, yl: float, yh: float,
                zh: float) -> float:
    """How far the point (m) is inside the walls: ``min(px - xl, xh - px, py - yl, yh - py,
    zh - pz)``, compared in that order (the same float as that min)."""
    depth = px - xl
    if xh - px < depth:
        depth = xh - px
    if py - yl < depth:
        depth = py - yl
    if yh - py < depth:
        depth = yh - py
    if zh - pz < depth:
        depth = zh - pz
    return depth


def path_keeps(path: list[Point], obstacles: Sequence[Obstacle], hull_m: float,
               margin_m: float, walls: Walls | None, wall_shift_m: float,
               residual: Residual = (0.0, 0.0), extent: Extent | None = None,
               starts: Sequence[float] | None = None,
               geometry: Sequence[Geometry] | None = None) -> bool:
    """True when every point of ``path`` keeps the hull ``margin_m`` clear of every box and
    :func:`path_clearance`'s wall depth at ``margin_m`` or more: then ``path_clearance`` is
    ``margin_m`` or more too, found with fewer points looked at (a box whose bound from the
    start or from the path's box is ``SKIP_SLACK_M`` past ``margin_m`` is skipped, not one
    within ``cap_m``; the walls when the path's box is ``margin_m`` deep). False at the first
    point that does not (``path_clearance`` then says by how much). ``extent``, ``starts``,
    ``geometry``: as :func:`path_clearance`'s."""
    _, x0, y0, z0 = path[0]
    ext = extent if extent is not None else path_extent(path)
    reach = ext[0]
    t_end = path[-1][0]
    need = margin_m + SKIP_SLACK_M
    res_end = min(residual[0] * t_end, residual[1])
    for i, g in enumerate(geometry if geometry is not None else box_geometry(obstacles)):
        if _box_bound(g, ext, hull_m, t_end, res_end) >= margin_m:
            continue
        c0 = starts[i] if starts is not None else clearance_m(x0, y0, obstacles[i], hull_m)
        if c0 - reach - g[8] * t_end - res_end >= need:
            continue
        if _box_nearest(path, g, hull_m, margin_m, math.inf, residual,
                        _arc(path, ext))[1] >= 0:
            return False
    if walls is not None:
        (xl, xh), (yl, yh), (_, zh) = walls
        climb = ext[5] - z0
        if (min(x0 - xl, xh - x0, y0 - yl, yh - y0) - reach + wall_shift_m < need or (
                zh - z0 - climb + wall_shift_m < need)) \
                and _walls_depth(ext, walls) + wall_shift_m < margin_m:
            for _, px, py, pz in path:
                if _wall_depth(px, py, pz, xl, xh, yl, yh, zh) + wall_shift_m < margin_m:
                    return False
    return True


def disc_keeps(p0_w_m: tuple[float, float, float], starts: Sequence[float],
               obstacles: Sequence[Obstacle], radius_m: float, up_m: float, t_end_s: float,
               residual_m: float, margin_m: float, walls: Walls | None, wall_shift_m: float,
               geometry: Sequence[Geometry] | None = None) -> bool:
    """True when a path that stays within ``radius_m`` of ``p0_w_m`` (horizontally; at most
    ``up_m`` higher; ``t_end_s`` long) keeps every box (its hull clearance from ``p0_w_m``,
    ``starts``, less ``radius_m``, its travel and ``residual_m``) and the walls (their depth
    less ``radius_m`` plus ``wall_shift_m``) ``margin_m`` clear: the envelope's first test,
    before any path (core/envelope.py ``reach_m``). ``geometry``: :func:`box_geometry` of
    ``obstacles`` (computed when not given)."""
    x0, y0, z0 = p0_w_m
    for c0, g in zip(starts, geometry if geometry is not None else box_geometry(obstacles)):
        if c0 - radius_m - g[8] * t_end_s - residual_m < margin_m:
            return False
    if walls is not None:
        (xl, xh), (yl, yh), (_, zh) = walls
        if (min(x0 - xl, xh - x0, y0 - yl, yh - y0) - radius_m + wall_shift_m < margin_m
                or zh - z0 - up_m + wall_shift_m < margin_m):
            return False
    return True


def capsule_keeps(p0_w_m: tuple[float, float, float], drift_w_m: tuple[float, float],
                  radius_m: float, up_m: float, t_end_s: float, obstacles: Sequence[Obstacle],
                  hull_m: float, margin_m: float, walls: Walls | None, wall_shift_m: float,
                  geometry: Sequence[Geometry] | None = None) -> bool:
    """True when a path that stays within ``radius_m`` of the segment from ``p0_w_m`` to
    ``p0_w_m + drift_w_m`` (horizontally; at most ``up_m`` higher; ``t_end_s`` long) keeps the
    hull ``margin_m`` + ``SKIP_SLACK_M`` clear of every box (each within the circle round its
    corners, moved at its speed for ``t_end_s``) and :func:`path_clearance`'s wall depth
    that much or more: then such a path's clearance is ``margin_m`` or more. ``geometry``:
    :func:`box_geometry` of ``obstacles`` (computed when not given)."""
    x0, y0, z0 = p0_w_m
    dx, dy = drift_w_m
    x1, y1 = x0 + dx, y0 + dy
    l2 = dx * dx + dy * dy
    need = margin_m + SKIP_SLACK_M
    hypot = math.hypot
    for g in geometry if geometry is not None else box_geometry(obstacles):
        cx, cy = g[0], g[1]
        u = ((cx - x0) * dx + (cy - y0) * dy) / l2 if l2 > 0.0 else 0.0
        u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        if hypot(cx - x0 - u * dx, cy - y0 - u * dy) - g[11] - hull_m \
                - radius_m - g[8] * t_end_s < need:
            return False
    if walls is not None:
        (xl, xh), (yl, yh), (_, zh) = walls
        if (min(min(x0, x1) - xl, xh - max(x0, x1), min(y0, y1) - yl, yh - max(y0, y1))
                - radius_m + wall_shift_m < need or zh - z0 - up_m + wall_shift_m < need):
            return False
    return True


def nearest_box(path: list[Point], obstacles: Sequence[Obstacle], hull_m: float,
                below_m: float, residual: Residual = (0.0, 0.0), extent: Extent | None = None,
                starts: Sequence[float] | None = None,
                geometry: Sequence[Geometry] | None = None) -> tuple[Obstacle, int] | None:
    """The box the path comes nearest, its hull within ``below_m`` (each box moved at its
    velocity; the first box and point in order among equals), moved to where it is at that
    point's time, and the point's index; None when no box comes within ``below_m``.
    ``extent``, ``starts``, ``geometry``: as :func:`path_clearance`'s."""
    if not obstacles:
        return None
    _, x0, y0, _ = path[0]
    ext = extent if extent is not None else path_extent(path)
    reach = ext[0]
    t_end = path[-1][0]
    worst, hit, at = below_m, None, -1
    res_end = min(residual[0] * t_end, residual[1])
    for i, g in enumerate(geometry if geometry is not None else box_geometry(obstacles)):
        ob = obstacles[i]
        c0 = starts[i] if starts is not None else clearance_m(x0, y0, ob, hull_m)
        bound = c0 - reach - g[8] * t_end - res_end
        if bound - SKIP_SLACK_M >= worst or _box_bound(g, ext, hull_m, t_end, res_end) >= worst:
            continue
        c, k = _box_nearest(path, g, hull_m, worst, -math.inf, residual, _arc(path, ext))
        if k >= 0:
            worst, hit, at = c, ob, k
    if hit is None:
        return None
    vox, voy = hit.v_w_mps
    if vox != 0.0 or voy != 0.0:
        t = path[at][0]
        hit = Obstacle(hit.name, (hit.c_w_m[0] + vox * t, hit.c_w_m[1] + voy * t), hit.size_m,
                       hit.yaw_w_rad)
    return hit, at


def toward_box(x_w_m: float, y_w_m: float, path: list[Point], hit: Obstacle, at: int
               ) -> list[tuple[float, float]]:
    """World-frame unit vectors toward ``hit`` (where it is at point ``at`` of ``path``): from
    that point to the box's nearest point, then from the drone now, ``(x_w_m, y_w_m)``, to
    the box's point nearest it."""
    _, px, py, _ = path[at]
    ux, uy, _ = surface_offset(px, py, hit)
    ax, ay, _ = surface_offset(x_w_m, y_w_m, hit)
    return [(-vx / n, -vy / n) for vx, vy in ((ux, uy), (ax, ay))
            if (n := math.hypot(vx, vy)) > 0.0]
