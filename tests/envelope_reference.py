"""REFERENCE ONLY (tests): core/envelope.py as it was at 630bbfa, before the speed work of
issue 18, kept verbatim below this docstring as the oracle of tests/core/test_envelope_same.py:
the fast envelope must bound every command to the same bits. Not part of mocapnav."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from mocapnav.core.avoidance import clearance_m, surface_offset
from mocapnav.core.frames import body_to_world_xy, world_to_body_xy
from mocapnav.core.geofence import Geofence
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.tilt import G_MPS2, TiltParams, velocity_to_tilt
from mocapnav.core.types import Estimate, LinkAction, LinkCommand, Obstacle, VelocityCommand

FAR_M = 1.0          # clearances beyond margin_m + this are not computed exactly
STOPPED_MPS = 0.02   # the stopping path ends once the horizontal speed is below this
PX4_OFFBOARD_LOSS_S = 1.0      # COM_OF_LOSS_T default
ARDUPILOT_GUIDED_TIMEOUT_S = 3.0   # GUID_TIMEOUT default
# the sidestep's shares: how far the part toward the threat goes to the stop's (1: all of the
# way, beyond: pushing away by that much more of the stop's)
SIDESTEP_SHARES = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
SIDESTEP_EXTRA_M = 0.05   # a sidestep must keep this much more than margin_m (m)

_Point = tuple[float, float, float, float]   # (t_s from now, x_w_m, y_w_m, z_w_m)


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


@dataclass(frozen=True, slots=True)
class EnvelopeParams:
    hull_radius_m: float = 0.3
    margin_m: float = 0.05        # hull to box surface, at every point of the stopping path
    # the path's depth inside the walls and under the ceiling, at least (negative: past the
    # wall); None: margin_m short of a breach (-(breach_m - margin_m), -0.05 m by default)
    fence_margin_m: float | None = None
    step_s: float = 0.2           # the prediction's step (margin_m covers its sampling)
    # boxes moving faster than this (their tracked speed, m/s) are the obstacle field's alone,
    # unless ``walkers``: then they are judged where their tracked velocity takes them
    moving_min_mps: float = 0.05
    walkers: bool = False


class WatchdogEnvelope:
    """Bounds each FLY command so that its stopping path, were it the last command the vehicle
    got, is clear (module docstring). :attr:`bounded` counts the commands it changed."""

    def __init__(self, model: TiltHold | VelocityHold, params: EnvelopeParams,
                 fence: Geofence | None = None) -> None:
        self.model, self.p = model, params
        self.fence = fence if fence is not None and fence.enabled else None
        self._walls = (tuple(fence.p.bounds(a) for a in "xyz") if self.fence is not None
                       else ())
        fm = params.fence_margin_m
        if fm is None:
            fm = params.margin_m - (fence.p.breach_m if self.fence is not None else 0.0)
        self._fence_shift = params.margin_m - fm     # depth + this is judged against margin_m
        self.bounded = 0
        self._prev_tilt = (0.0, 0.0)   # AR.Drone: the last command's (fwd, left) tilt, rad
        self._tried: dict[float | None, tuple[LinkCommand, float]] = {}   # one bound()'s
        self._decay: dict[float, tuple[float, float, float, float, float]] = {}

    # -- the decision -------------------------------------------------------------------------
    def bound(self, est: Estimate, lc: LinkCommand, obstacles: Sequence[Obstacle]
              ) -> LinkCommand:
        """``lc`` itself when its stopping path is clear, else the gentlest clear candidate
        (or the one with the largest clearance). Only FLY commands are bounded. The path is
        computed only when a bound on its reach (:meth:`reach_m`) gets near something."""
        if lc.action is not LinkAction.FLY:
            return lc
        if not self.p.walkers:
            slow = self.p.moving_min_mps ** 2
            obstacles = [o for o in obstacles
                         if o.v_w_mps[0] * o.v_w_mps[0] + o.v_w_mps[1] * o.v_w_mps[1] <= slow]
        if self._far(est, lc, obstacles):
            self._remember(lc)
            return lc
        lc_path = self.path(est, lc)
        best, best_clear = lc, self.clearance_m(lc_path, obstacles)
        if best_clear < self.p.margin_m:
            best, best_clear = self._sidestep(est, lc, lc_path, obstacles, best, best_clear)
        if best_clear < self.p.margin_m:
            for k in _search_order(lambda k: self._clear(est, lc, k, obstacles)):
                cand, c = self._tried[k]
                if c > best_clear:
                    best, best_clear = cand, c
                if c >= self.p.margin_m:
                    best = cand
                    break
            self._tried.clear()
        self.bounded += best is not lc
        self._remember(best)
        return best

    def _sidestep(self, est: Estimate, lc: LinkCommand, lc_path: list[_Point],
                  obstacles: Sequence[Obstacle], best: LinkCommand, best_clear: float
                  ) -> tuple[LinkCommand, float]:
        """The first clear of the candidates that keep ``lc``'s part across the threat (the
        box the path comes nearest, :func:`_threats`: the dodge goes on) and take away more
        and more of its part toward it (:data:`SIDESTEP_SHARES`), else ``best`` if none beats
        it."""
        for toward in _threats(est.p_w_m[0], est.p_w_m[1], lc_path, obstacles,
                               self.p.hull_radius_m, self.p.margin_m):
            for s in SIDESTEP_SHARES:
                cand = self._toward_removed(est, lc, toward, s)
                if cand is None:
                    break
                c = self.clearance_m(self.path(est, cand), obstacles)
                if c > best_clear:
                    best, best_clear = cand, c
                if c >= self.p.margin_m + SIDESTEP_EXTRA_M:
                    return cand, c
        return best, best_clear

    def _toward_removed(self, est: Estimate, lc: LinkCommand, toward: tuple[float, float],
                        s: float) -> LinkCommand | None:
        """``lc`` with its held acceleration's (MAVLink: setpoint's) component along ``toward``
        (world frame, unit) moved the share ``s`` of the way to the stop's (AR.Drone: the
        forcing that stops the drone by the watchdog; MAVLink: zero), the part across kept;
        None when that component is already no nearer the box than the stop's."""
        nx, ny = world_to_body_xy(toward[0], toward[1], est.yaw_w_rad)
        if isinstance(self.model, VelocityHold):
            return _setpoint_removed(lc, nx, ny, s)
        fwd, left, vz_ref, r_ref = self._tilt_refs(lc)
        af, al = G_MPS2 * math.tan(fwd), G_MPS2 * math.tan(left)
        sf, sl = self._stop_forcing(est)
        # the stop's part toward the box, none of it when the drone moves away from the box
        stop_n = min(sf * nx + sl * ny, 0.0)
        cut = s * (af * nx + al * ny - stop_n)
        if cut <= 0.0:
            return None
        return self._tilt_command(lc, af - cut * nx, al - cut * ny, vz_ref, r_ref)

    def _clear(self, est: Estimate, lc: LinkCommand, k: float | None,
               obstacles: Sequence[Obstacle]) -> bool:
        """Candidate ``k`` (a blend, None: the onboard hover) judged and kept in ``_tried``."""
        if k is None:
            cand: LinkCommand | None = LinkCommand(LinkAction.HOVER, yaw_w_rad=lc.yaw_w_rad)
        else:
            cand = self._candidate(est, lc, k)
        c = -math.inf if cand is None else self.clearance_m(self.path(est, cand), obstacles)
        self._tried[k] = (cand or lc, c)
        return c >= self.p.margin_m

    def _candidate(self, est: Estimate, lc: LinkCommand, k: float) -> LinkCommand | None:
        """The command keeping the share ``k`` of ``lc``'s held acceleration (AR.Drone: blended
        toward the stop by the watchdog; MAVLink: the setpoint scaled)."""
        if isinstance(self.model, VelocityHold):
            return LinkCommand(LinkAction.FLY, _scaled(lc.twist_b, k), lc.v_b_est_mps,
                               lc.yaw_w_rad)
        fwd, left, vz_ref, r_ref = self._tilt_refs(lc)
        sf, sl = self._stop_forcing(est)
        return self._tilt_command(lc, k * G_MPS2 * math.tan(fwd) + (1.0 - k) * sf,
                                  k * G_MPS2 * math.tan(left) + (1.0 - k) * sl,
                                  k * vz_ref, k * r_ref)

    def _far(self, est: Estimate, lc: LinkCommand, obstacles: Sequence[Obstacle]) -> bool:
        """Nothing within :meth:`reach_m` of the drone (plus ``margin_m``): clear unseen."""
        horizontal_m, up_m, t_end_s = self.reach_m(est, lc)
        x0, y0, z0 = est.p_w_m
        m = self.p.margin_m
        hull = self.p.hull_radius_m
        for ob in obstacles:
            if clearance_m(x0, y0, ob, hull) - horizontal_m - math.hypot(*ob.v_w_mps) \
                    * t_end_s < m:
                return False
        if self.fence is not None:
            (xl, xh), (yl, yh), (_, zh) = self._walls
            shift = self._fence_shift
            if (min(x0 - xl, xh - x0, y0 - yl, yh - y0) - horizontal_m + shift < m
                    or zh - z0 - up_m + shift < m):
                return False
        return True

    def reach_m(self, est: Estimate, lc: LinkCommand) -> tuple[float, float, float]:
        """Bounds on the stopping path of ``lc`` (FLY): how far it can go horizontally and up
        (metres), and how long it lasts (seconds). Under a forcing of at most ``|a|`` (the held
        tilt, the previous one) and the drag ``d``, ``|v(t)| <= e^(-dt) |v0| + |a| (1 - e^(-dt))
        / d``, whatever its direction does; the brake from ``v`` covers at most
        ``v tb / (1 + d tb)`` unsaturated (decel >= v / tb + d v), ``v^2 / (2 a_max)`` more
        above ``a_max tb``, and ``2 tau_tilt`` of the end speed while its tilt comes in."""
        vx, vy, vz = est.v_w_mps
        v0 = math.hypot(vx, vy)
        m = self.model
        if isinstance(m, VelocityHold):
            tw = lc.twist_b.v_b_mps
            v = max(v0, math.hypot(tw[0], tw[1]))
            horizontal = v * (m.timeout_s + m.tau_v_s) + v * v / (2.0 * m.brake_mps2)
            up = max(vz, tw[2], 0.0) * (m.timeout_s + m.tau_v_s + 1.0)
            return horizontal, up, m.timeout_s + v / m.brake_mps2 + m.tau_v_s
        fwd, left, vz_c, _ = self._tilt_refs(lc)
        pf, pl = self._prev_tilt
        a = G_MPS2 * max(math.hypot(math.tan(fwd), math.tan(left)),
                         math.hypot(math.tan(pf), math.tan(pl)))
        hold = m.watchdog_s
        tb, d = m.hover_brake_s, m.tilt.drag_per_s
        t_f = hold + m.tau_tilt_s      # the forcing acts until the brake's tilt is in
        if d > 0.0:   # v(t) = e^(-dt) v0 + int e^(-d(t-s)) a(s) ds, |a(s)| <= a
            g1 = -math.expm1(-d * t_f) / d
            v_end = v0 * math.exp(-d * t_f) + a * g1
            horizontal = v0 * g1 + a / d * (t_f - g1)
        else:
            v_end = v0 + a * t_f
            horizontal = v0 * t_f + 0.5 * a * t_f * t_f
        a_max = G_MPS2 * math.tan(m.tilt.tilt_max_rad)
        v_sat = a_max * tb
        horizontal += min(v_end, v_sat) * tb / (1.0 + d * tb) + 2.0 * m.tau_tilt_s * v_end
        if v_end > v_sat:
            horizontal += (v_end * v_end - v_sat * v_sat) / (2.0 * a_max)
        up = max(vz, vz_c, 0.0) * (hold + m.tau_vz_s)
        return horizontal, up, hold + m.brake_max_s

    def _remember(self, lc: LinkCommand) -> None:
        if isinstance(self.model, TiltHold):
            self._prev_tilt = self._tilt_refs(lc)[:2] if lc.action is LinkAction.FLY else (0.0,
                                                                                          0.0)

    # -- the AR.Drone: tilt ---------------------------------------------------------------------
    def _tilt_refs(self, lc: LinkCommand) -> tuple[float, float, float, float]:
        """The held (fwd tilt rad, left tilt rad, vz_ref m/s, yaw rate rad/s) of a FLY command,
        as the link's velocity loop makes them (core/tilt.py)."""
        t = self.model.tilt  # type: ignore[union-attr]
        tc = velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, t)
        return (-tc.pitch_cmd_norm * t.tilt_max_rad, -tc.roll_cmd_norm * t.tilt_max_rad,
                tc.gaz_cmd_norm * t.vz_max_mps, -tc.yaw_cmd_norm * t.yaw_rate_max_radps)

    def _stop_forcing(self, est: Estimate) -> tuple[float, float]:
        """The body-frame forcing (m/s^2) that, held from the command's effect to the watchdog,
        brings the horizontal velocity to zero there: ``-d v e^(-dT) / (1 - e^(-dT))``."""
        m = self.model
        assert isinstance(m, TiltHold)
        d, hold = m.tilt.drag_per_s, max(m.watchdog_s - m.command_delay_s, 1e-3)
        k = d * math.exp(-d * hold) / -math.expm1(-d * hold) if d > 0.0 else 1.0 / hold
        vbx, vby = world_to_body_xy(est.v_w_mps[0], est.v_w_mps[1], est.yaw_w_rad)
        return -k * vbx, -k * vby

    def _tilt_command(self, lc: LinkCommand, af: float, al: float, vz_ref: float,
                      r_ref: float) -> LinkCommand | None:
        """The FLY command whose velocity loop (core/tilt.py) gives the forcing ``(af, al)``
        (body frame, m/s^2, within the tilt limit), climb ``vz_ref`` and yaw rate ``r_ref``;
        None when the loop cannot express it (no drag and no velocity gain)."""
        t = self.model.tilt  # type: ignore[union-attr]
        a_max = G_MPS2 * math.tan(t.tilt_max_rad)
        af, al = max(-a_max, min(a_max, af)), max(-a_max, min(a_max, al))
        v = lc.v_b_est_mps
        gain = t.drag_per_s + (t.kv_per_s if v is not None else 0.0)
        if gain <= 0.0:
            return None
        ex, ey, ez = (0.0, 0.0, 0.0) if v is None else (t.kv_per_s * v[0], t.kv_per_s * v[1],
                                                        t.kvz * v[2])
        vz = (vz_ref + ez) / (1.0 + (t.kvz if v is not None else 0.0))
        return LinkCommand(LinkAction.FLY, VelocityCommand(((af + ex) / gain, (al + ey) / gain,
                                                            vz), r_ref),
                           v, lc.yaw_w_rad)

    def _decays(self, h: float) -> tuple[float, float, float, float, float]:
        """The first-order factors of a step of ``h`` s (tilt at its midpoint, yaw rate, drag
        and its integral, climb rate), computed once per step length."""
        got = self._decay.get(h)
        if got is None:
            m = self.model
            assert isinstance(m, TiltHold)
            d = m.tilt.drag_per_s
            e_d = math.exp(-d * h)
            got = (math.exp(-0.5 * h / m.tau_tilt_s), math.exp(-h / m.tau_yaw_s), e_d,
                   (1.0 - e_d) / d if d > 0.0 else h, math.exp(-h / m.tau_vz_s))
            if len(self._decay) < 16:
                self._decay[h] = got
        return got

    def _tilt_path(self, est: Estimate, lc: LinkCommand) -> list[_Point]:
        m = self.model
        assert isinstance(m, TiltHold)
        if lc.action is LinkAction.FLY:
            fwd_c, left_c, vz_c, r_c = self._tilt_refs(lc)
            hover_from = m.watchdog_s
        else:   # HOVER: the onboard brake from the moment it acts
            fwd_c = left_c = vz_c = r_c = 0.0
            hover_from = m.command_delay_s
        tmax = m.tilt.tilt_max_rad
        x, y, z = est.p_w_m
        vx, vy, vz = est.v_w_mps
        yaw, r = est.yaw_w_rad, est.yaw_rate_radps
        fwd, left = self._prev_tilt
        d, k_hover = m.tilt.drag_per_s, G_MPS2 * m.hover_brake_s
        t, end = 0.0, hover_from + m.brake_max_s
        pts: list[_Point] = [(0.0, x, y, z)]
        tan, cos, sin = math.tan, math.cos, math.sin
        while t < end - 1e-9:
            if t < m.command_delay_s - 1e-9:
                h = m.command_delay_s - t
                fr, lr, vzr, rr = fwd, left, vz, r       # the previous command still acts
            elif t < hover_from - 1e-9:
                h = min(self.p.step_s, hover_from - t)
                fr, lr, vzr, rr = fwd_c, left_c, vz_c, r_c
            else:
                if vx * vx + vy * vy < STOPPED_MPS * STOPPED_MPS:
                    break
                h = self.p.step_s
                vbx, vby = world_to_body_xy(vx, vy, yaw)
                fr = max(-tmax, min(tmax, -math.atan(vbx / k_hover)))
                lr = max(-tmax, min(tmax, -math.atan(vby / k_hover)))
                vzr = rr = 0.0
            h = min(h, self.p.step_s)
            e_half, e_r, e_d, g1, e_z = self._decays(h)
            fmid, lmid = fr + (fwd - fr) * e_half, lr + (left - lr) * e_half
            fwd, left = fr + (fwd - fr) * e_half * e_half, lr + (left - lr) * e_half * e_half
            ymid = yaw + 0.5 * h * (r + rr)
            yaw += rr * h + (r - rr) * m.tau_yaw_s * (1.0 - e_r)
            r = rr + (r - rr) * e_r
            afx, afy = G_MPS2 * tan(fmid), G_MPS2 * tan(lmid)
            c, sn = cos(ymid), sin(ymid)
            ax, ay = c * afx - sn * afy, sn * afx + c * afy
            if d > 0.0:
                ex_, ey_ = ax / d, ay / d
                x += ex_ * h + (vx - ex_) * g1
                y += ey_ * h + (vy - ey_) * g1
                vx, vy = ex_ + (vx - ex_) * e_d, ey_ + (vy - ey_) * e_d
            else:
                x += (vx + 0.5 * ax * h) * h
                y += (vy + 0.5 * ay * h) * h
                vx, vy = vx + ax * h, vy + ay * h
            z += vzr * h + (vz - vzr) * m.tau_vz_s * (1.0 - e_z)
            vz = vzr + (vz - vzr) * e_z
            t += h
            pts.append((t, x, y, z))
        return pts

    # -- the judgement ---------------------------------------------------------------------------
    def path(self, est: Estimate, lc: LinkCommand) -> list[_Point]:
        """The stopping path of ``lc`` were it the last command received now: (t_s from now,
        x, y, z), world frame, metres."""
        if isinstance(self.model, VelocityHold):
            return _velocity_path(self.model, self.p.step_s, est, lc)
        return self._tilt_path(est, lc)

    def clearance_m(self, path: list[_Point], obstacles: Sequence[Obstacle]) -> float:
        """The smallest of: the hull's clearance to each box (moved at its velocity) and the
        depth inside the fence's walls and ceiling less ``fence_margin_m`` plus ``margin_m``
        (so that both are judged against ``margin_m``), over the path (metres). Capped at
        ``margin_m`` + :data:`FAR_M`: what is further is not looked at point by point."""
        _, x0, y0, z0 = path[0]
        reach = max(math.hypot(px - x0, py - y0) for _, px, py, _ in path)
        t_end = path[-1][0]
        best = self.p.margin_m + FAR_M
        hull = self.p.hull_radius_m
        for ob in obstacles:
            vox, voy = ob.v_w_mps
            moving = vox != 0.0 or voy != 0.0
            if clearance_m(x0, y0, ob, hull) - reach - math.hypot(vox, voy) * t_end >= best:
                continue
            for t, px, py, _ in path:
                o = ob if not moving else Obstacle(ob.name, (ob.c_w_m[0] + vox * t,
                                                             ob.c_w_m[1] + voy * t),
                                                   ob.size_m, ob.yaw_w_rad)
                c = clearance_m(px, py, o, hull)
                if c < best:
                    best = c
        fence = self.fence
        if fence is not None:
            (xl, xh), (yl, yh), (_, zh) = self._walls
            shift = self._fence_shift
            climb = max(pz for _, _, _, pz in path) - z0
            if min(x0 - xl, xh - x0, y0 - yl, yh - y0) - reach + shift < best or (
                    zh - z0 - climb + shift < best):
                for _, px, py, pz in path:
                    depth = min(px - xl, xh - px, py - yl, yh - py, zh - pz) + shift
                    if depth < best:
                        best = depth
        return best


def _velocity_path(m: VelocityHold, step_s: float, est: Estimate, lc: LinkCommand
                   ) -> list[_Point]:
    """MAVLink: the stopping path of ``lc`` (:meth:`WatchdogEnvelope.path`), steps of
    ``step_s``."""
    tw = lc.twist_b if lc.action is LinkAction.FLY else VelocityCommand((0.0, 0.0, 0.0),
                                                                         0.0)
    cx, cy = body_to_world_xy(tw.v_b_mps[0], tw.v_b_mps[1], est.yaw_w_rad)
    cz = tw.v_b_mps[2]
    x, y, z = est.p_w_m
    vx, vy, vz = est.v_w_mps
    pts: list[_Point] = [(0.0, x, y, z)]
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


def _threats(x_w_m: float, y_w_m: float, path: list[_Point], obstacles: Sequence[Obstacle],
             hull_m: float, margin_m: float) -> list[tuple[float, float]]:
    """World-frame unit vectors toward the box the path comes nearest (its hull within
    ``margin_m``; each box moved at its velocity): from the path's nearest point to the box's
    nearest point, then from the drone now, ``(x_w_m, y_w_m)``, to the box's point nearest it
    (where the box is at that time). Empty when the nearest is not such a box (the fence)."""
    worst, hit = margin_m, None
    for ob in obstacles:
        vox, voy = ob.v_w_mps
        for t, px, py, _ in path:
            o = ob if vox == 0.0 and voy == 0.0 else Obstacle(
                ob.name, (ob.c_w_m[0] + vox * t, ob.c_w_m[1] + voy * t), ob.size_m,
                ob.yaw_w_rad)
            ux, uy, dist = surface_offset(px, py, o)
            if dist - hull_m < worst:
                worst, hit = dist - hull_m, (ux, uy, o)
    if hit is None:
        return []
    ux, uy, o = hit
    ax, ay, _ = surface_offset(x_w_m, y_w_m, o)
    return [(-vx / n, -vy / n) for vx, vy in ((ux, uy), (ax, ay))
            if (n := math.hypot(vx, vy)) > 0.0]


def _setpoint_removed(lc: LinkCommand, nx: float, ny: float, s: float) -> LinkCommand | None:
    """MAVLink: ``lc`` with the share ``s`` (up to all) of its setpoint's part along the body
    frame unit vector ``(nx, ny)`` taken away; None when that part is not toward it or
    ``s`` is past all of it (nothing new)."""
    v = lc.twist_b.v_b_mps
    vn = v[0] * nx + v[1] * ny
    if vn <= 0.0 or s > 1.0:
        return None
    return LinkCommand(LinkAction.FLY, VelocityCommand(
        (v[0] - s * vn * nx, v[1] - s * vn * ny, v[2]), lc.twist_b.yaw_rate_radps),
        lc.v_b_est_mps, lc.yaw_w_rad)


def _search_order(clear: Callable[[float | None], bool]) -> Iterator[float | None]:
    """The ladder searched from its middle: 1/2; clear, 3/4 (kept if clear too); else 1/4, 0,
    the hover (None), gentler and gentler. ``clear(k)`` judges (and keeps) candidate k."""
    if clear(0.5):
        yield 0.75 if clear(0.75) else 0.5
        return
    for k in (0.25, 0.0, None):
        clear(k)
        yield k
    yield 0.5


def _scaled(tw: VelocityCommand, k: float) -> VelocityCommand:
    v = tw.v_b_mps
    return VelocityCommand((k * v[0], k * v[1], k * v[2]), k * tw.yaw_rate_radps)


def for_link(link_name: str, flavour: str | None, tilt: TiltParams, vehicle: VehicleParams,
             hull_radius_m: float, fence: Geofence | None) -> WatchdogEnvelope | None:
    """The envelope of a flight over the link called ``link_name`` ("ardrone": the tilt
    model with ``tilt``, the velocity loop, and ``vehicle``'s identified constants;
    "mavlink": the autopilot ``flavour``'s timeout); None for any other link (a replay)."""
    params = EnvelopeParams(hull_radius_m)
    if link_name == "ardrone":
        return WatchdogEnvelope(TiltHold.of(tilt, vehicle), params, fence)
    if link_name == "mavlink":
        return WatchdogEnvelope(VelocityHold.of(flavour or "px4"), params, fence)
    return None
