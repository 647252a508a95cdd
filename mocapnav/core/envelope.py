"""The watchdog envelope: every command sent is one the vehicle could fly as its last.

A link can fall silent at any moment (Wi-Fi, a radio, a frozen daemon). What the vehicle flies
then is its own failsafe applied to the last command it received, and nothing the daemon sends
afterwards reaches it:

- **AR.Drone** (docs/simulator.md, the tilt model): it holds the last PCMD's tilt until its
  command watchdog fires, ``watchdog_s`` (2 s) after the last command arrived; the PCMD acts
  ``command_delay_s`` after it arrives. A constant tilt is a constant acceleration
  ``g tan(tilt)`` against the drag ``drag_per_s``. Then its optical-flow hover brakes it,
  ``tilt_ref = -atan(v_b / (g hover_brake_s))``; tilt is first order (``tau_tilt_s``).
- **MAVLink**: the velocity setpoint is followed (a first-order servo, ``tau_v_s``) until the
  autopilot's offboard timeout, ``timeout_s`` (PX4 ``COM_OF_LOSS_T``, default 1 s; ArduCopter
  ``GUID_TIMEOUT``, 3 s: mode_guided.cpp stops the vehicle once the target is older), then the
  vehicle brakes to a stop (``brake_mps2``, below the autopilots' default horizontal
  acceleration limits, e.g. PX4 ``MPC_ACC_HOR`` 3 m/s^2).

:meth:`WatchdogEnvelope.bound` predicts that stopping path for a FLY command (world frame,
from the estimate's position and velocity) and judges it: the hull (``hull_radius_m``) must
stay ``margin_m`` clear of every known box, each moved along its tracked velocity for the
time into the path, and the drone ``margin_m`` short of a fence breach (``breach_m`` past a
wall or the ceiling; ``fence_margin_m`` sets another depth).
A command whose path is clear is returned unchanged (the same object: open-space flight is not
touched; the path is not even computed while a bound on its reach, :meth:`reach_m` (a disc
round the drone; AR.Drone: also a capsule round the drift of its velocity), keeps away from
everything; core/stopping.py has the paths and these bounds). Otherwise it is replaced by a
gentler one. First a sidestep: the command's part across the box its path comes nearest kept
(the dodge goes on, no weave) and its held acceleration (MAVLink: setpoint) toward that box
taken away, 1/4 of the way to the stop's, 1/2, ... up to 3 times it, the first whose path keeps
``margin_m`` + 0.05 m. Else the command's own held acceleration blended toward the one that
stops the drone by the watchdog (MAVLink: the setpoint scaled), keeping 3/4 of it if that is
clear, else 1/2, else the first clear of 1/4, none of it, and (AR.Drone) the onboard hover,
whose brake is the vehicle's own closed loop. When none is clear, the one whose path keeps the
largest clearance. Pure: the time is the estimate's, no clock, no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass

from mocapnav.core.frames import world_to_body_xy
from mocapnav.core.geofence import Geofence
from mocapnav.core.simparams import VehicleParams
from mocapnav.core.stopping import (
    Decays,
    Extent,
    Geometry,
    PathStart,
    Point,
    Residual,
    TiltHold,
    VelocityHold,
    box_geometry,
    nearest_box,
    path_clearance,
    path_extent,
    path_keeps,
    capsule_keeps,
    disc_keeps,
    start_clearances,
    tilt_path,
    toward_box,
    velocity_path,
)
from mocapnav.core.tilt import G_MPS2, TiltParams, velocity_to_tilt
from mocapnav.core.records import fast_new
from mocapnav.core.types import (
    Estimate,
    LinkAction,
    LinkCommand,
    Obstacle,
    VelocityCommand,
    new_link_command,
    new_velocity_command,
)
from mocapnav.core.wind_observer import TiltHistory, WindObserver

FAR_M = 1.0          # clearances beyond margin_m + this are not computed exactly
# the sidestep's shares: how far the part toward the threat goes to the stop's (1: all of the
# way, beyond: pushing away by that much more of the stop's)
SIDESTEP_SHARES = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)
SIDESTEP_EXTRA_M = 0.05   # a sidestep must keep this much more than margin_m (m)

_new_start = fast_new(PathStart)   # every field, positionally: one per bound() with a path

__all__ = ["EnvelopeParams", "TiltHold", "VelocityHold", "WatchdogEnvelope", "for_link"]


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
    # AR.Drone: the commands in flight, the observed velocity and air, the residual margin
    # (core/wind_observer.py); False: the path from the estimate as it is, the last command's
    # tilt for command_delay_s, no air (the model before them)
    air: bool = True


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
        self._prev_tilt = (0.0, 0.0)   # AR.Drone without the observer: the last command's tilt
        self.air: WindObserver | None = None
        self.tilts = TiltHistory(getattr(model, "command_delay_s", 0.0),
                                 getattr(model, "tau_tilt_s", 1.0))
        if isinstance(model, TiltHold) and params.air:   # the commands in flight, the air
            self.air = WindObserver(self.tilts, model.tilt.drag_per_s)
        self._res: Residual = ((model.residual_mps, model.residual_max_m)
                               if self.air is not None else (0.0, 0.0))
        self._k = _reach_constants(model, self.tilts.act_delay_s, self.air is not None)
        self._tried: dict[float | None, tuple[LinkCommand, float]] = {}   # one bound()'s
        self._decay: dict[float, Decays] = {}
        self._refs: tuple[LinkCommand | None, tuple[float, float, float, float]] = (
            None, (0.0, 0.0, 0.0, 0.0))
        # one bound()'s: each box's clearance from the drone now (every path starts there)
        self._starts: list[float] = []
        self._geo: list = []     # one bound()'s: each box's geometry (stopping.box_geometry)
        # the stop's forcing for an estimate, until the observer's next update
        self._stop: tuple[Estimate | None, tuple[float, float]] = (None, (0.0, 0.0))
        self._stop_k = _stop_gain(model) if isinstance(model, TiltHold) else 0.0
        self._tan: tuple[LinkCommand | None, tuple[float, float]] = (None, (0.0, 0.0))
        self._start: tuple[Estimate | None, PathStart | None] = (None, None)   # its paths'

    # -- the decision -------------------------------------------------------------------------
    def bound(self, est: Estimate, lc: LinkCommand, obstacles: Sequence[Obstacle]
              ) -> LinkCommand:
        """``lc`` itself when its stopping path is clear, else the gentlest clear candidate
        (or the one with the largest clearance). Only FLY commands are bounded. The path is
        computed only when a bound on its reach (:meth:`reach_m`) gets near something."""
        if self.air is not None:
            self._start = (None, None)   # a path() before this call started before the update
            self._stop = (None, (0.0, 0.0))
            self.air.update(est)
        if lc.action is not LinkAction.FLY:
            if self.air is not None:      # the onboard loops from here: tilt unknown
                self._remember(lc, est)
            return lc
        if not self.p.walkers:
            slow = self.p.moving_min_mps ** 2
            obstacles = [o for o in obstacles
                         if o.v_w_mps[0] * o.v_w_mps[0] + o.v_w_mps[1] * o.v_w_mps[1] <= slow]
        x0, y0, _ = est.p_w_m
        hull = self.p.hull_radius_m
        self._geo = geo = box_geometry(obstacles)
        self._starts = starts = start_clearances(x0, y0, obstacles, hull, geo)
        if self._far(est, lc, obstacles):
            self._remember(lc, est)
            return lc
        lc_path = self.path(est, lc)
        ext = path_extent(lc_path)
        if path_keeps(lc_path, obstacles, hull, self.p.margin_m,
                      self._walls if self.fence is not None else None, self._fence_shift,
                      self._res, ext, starts, geo):
            self._remember(lc, est)      # clear: what clearance_m would have said, sooner
            return lc
        best, best_clear = lc, self.clearance_m(lc_path, obstacles, extent=ext, starts=starts,
                                                geometry=geo)
        if best_clear < self.p.margin_m:
            best, best_clear = self._sidestep(est, lc, lc_path, ext, obstacles, best,
                                              best_clear)
        if best_clear < self.p.margin_m:
            floor = best_clear      # it only grows: below it a candidate changes nothing
            for k in _search_order(lambda k: self._clear(est, lc, k, obstacles, floor)):
                cand, c = self._tried[k]
                if c > best_clear:
                    best, best_clear = cand, c
                if c >= self.p.margin_m:
                    best = cand
                    break
            self._tried.clear()
        self.bounded += best is not lc
        self._remember(best, est)
        return best

    def passed(self, est: Estimate, lc: LinkCommand) -> None:
        """``lc`` goes out unbounded (the obstacle field's dodge): the observer sees it."""
        if self.air is not None:
            self._start = (None, None)
            self._stop = (None, (0.0, 0.0))
            self.air.update(est)
            self._remember(lc, est)

    def _sidestep(self, est: Estimate, lc: LinkCommand, lc_path: list[Point], ext: Extent,
                  obstacles: Sequence[Obstacle], best: LinkCommand, best_clear: float
                  ) -> tuple[LinkCommand, float]:
        """The first clear of the candidates that keep ``lc``'s part across the threat (the
        box the path comes nearest, :func:`_threats`: the dodge goes on) and take away more
        and more of its part toward it (:data:`SIDESTEP_SHARES`), else ``best`` if none beats
        it."""
        near = nearest_box(lc_path, obstacles, self.p.hull_radius_m, self.p.margin_m,
                           self._res, ext, self._starts, self._geo)
        if near is None:    # the nearest is not a box (the fence)
            return best, best_clear
        for toward in toward_box(est.p_w_m[0], est.p_w_m[1], lc_path, *near):
            for s in SIDESTEP_SHARES:
                cand = self._toward_removed(est, lc, toward, s)
                if cand is None:
                    break
                # only a clearance above best_clear changes anything: exact above it
                c = self._floored(self.path(est, cand), obstacles, best_clear)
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
        _, _, vz_ref, r_ref = self._tilt_refs(lc)
        tf, tl = self._held_tan(lc)
        af, al = G_MPS2 * tf, G_MPS2 * tl
        sf, sl = self._stop_forcing(est)
        # the stop's part toward the box, none of it when the drone moves away from the box
        stop_n = min(sf * nx + sl * ny, 0.0)
        cut = s * (af * nx + al * ny - stop_n)
        if cut <= 0.0:
            return None
        return self._tilt_command(lc, af - cut * nx, al - cut * ny, vz_ref, r_ref)

    def _clear(self, est: Estimate, lc: LinkCommand, k: float | None,
               obstacles: Sequence[Obstacle], floor_m: float) -> bool:
        """Candidate ``k`` (a blend, None: the onboard hover) judged and kept in ``_tried``
        (its clearance exact when above ``floor_m``)."""
        if k is None:
            cand: LinkCommand | None = LinkCommand(LinkAction.HOVER, yaw_w_rad=lc.yaw_w_rad)
        else:
            cand = self._candidate(est, lc, k)
        c = -math.inf if cand is None else self._floored(self.path(est, cand), obstacles,
                                                          floor_m)
        self._tried[k] = (cand or lc, c)
        return c >= self.p.margin_m

    def _candidate(self, est: Estimate, lc: LinkCommand, k: float) -> LinkCommand | None:
        """The command keeping the share ``k`` of ``lc``'s held acceleration (AR.Drone: blended
        toward the stop by the watchdog; MAVLink: the setpoint scaled)."""
        if isinstance(self.model, VelocityHold):
            return LinkCommand(LinkAction.FLY, _scaled(lc.twist_b, k), lc.v_b_est_mps,
                               lc.yaw_w_rad)
        _, _, vz_ref, r_ref = self._tilt_refs(lc)
        tf, tl = self._held_tan(lc)
        sf, sl = self._stop_forcing(est)
        return self._tilt_command(lc, k * G_MPS2 * tf + (1.0 - k) * sf,
                                  k * G_MPS2 * tl + (1.0 - k) * sl, k * vz_ref, k * r_ref)

    def _far(self, est: Estimate, lc: LinkCommand, obstacles: Sequence[Obstacle]) -> bool:
        """Nothing within :meth:`reach_m` of the drone (plus ``margin_m``), or (AR.Drone) of
        the capsule round its own drift (:meth:`drift_s`): clear unseen."""
        horizontal_m, up_m, t_end_s = self.reach_m(est, lc)
        walls = self._walls if self.fence is not None else None
        if not disc_keeps(est.p_w_m, self._starts, obstacles, horizontal_m, up_m, t_end_s,
                          min(self._res[0] * t_end_s, self._res[1]), self.p.margin_m, walls,
                          self._fence_shift, self._geo):
            if not isinstance(self.model, TiltHold):
                return False
            g = self.drift_s()
            vx, vy = self._v_w(est)
            return capsule_keeps(est.p_w_m, (vx * g, vy * g),
                                 horizontal_m - math.hypot(vx, vy) * g
                                 + min(self._res[0] * t_end_s, self._res[1]), up_m, t_end_s,
                                 obstacles, self.p.hull_radius_m, self.p.margin_m, walls,
                                 self._fence_shift, self._geo)
        return True

    def drift_s(self) -> float:
        """AR.Drone: how far the velocity now carries the drone under the drag to the end of
        the held forcing, in seconds of it (``(1 - e^(-d t_f)) / d``): :meth:`reach_m`'s
        bound is ``|v0|`` times this plus the reach of the forcing and of the brake, which
        is the radius round that drift's segment the path stays in."""
        return self._k[0]

    def reach_m(self, est: Estimate, lc: LinkCommand) -> tuple[float, float, float]:
        """Bounds on the stopping path of ``lc`` (FLY): how far it can go horizontally and up
        (metres), and how long it lasts (seconds). Under a forcing of at most ``|a|`` (the held
        tilt, the previous one) and the drag ``d``, ``|v(t)| <= e^(-dt) |v0| + |a| (1 - e^(-dt))
        / d``, whatever its direction does; the brake from ``v`` covers at most
        ``v tb / (1 + d tb)`` unsaturated (decel >= v / tb + d v), ``v^2 / (2 a_max)`` more
        above ``a_max tb``, and ``2 tau_tilt`` of the end speed while its tilt comes in."""
        (vx, vy), vz = self._v_w(est), est.v_w_mps[2]
        v0 = math.hypot(vx, vy)
        m = self.model
        if isinstance(m, VelocityHold):
            tw = lc.twist_b.v_b_mps
            v = max(v0, math.hypot(tw[0], tw[1]))
            horizontal = v * (m.timeout_s + m.tau_v_s) + v * v / (2.0 * m.brake_mps2)
            up = max(vz, tw[2], 0.0) * (m.timeout_s + m.tau_v_s + 1.0)
            return horizontal, up, m.timeout_s + v / m.brake_mps2 + m.tau_v_s
        fwd, left, vz_c, _ = self._tilt_refs(lc)
        d = m.tilt.drag_per_s
        w = math.hypot(*self._air_mps())
        # the held tilts (the commands in flight too) and the air's drag, d |w|
        pf, pl = self._prev_tilt
        flying = (self.tilts.max_tan() if self.air is not None
                  else math.hypot(math.tan(pf), math.tan(pl)))
        a = G_MPS2 * max(math.hypot(math.tan(fwd), math.tan(left)), flying) + d * w
        # what depends on the model alone (_reach_constants): the forcing acts until the
        # brake's tilt is in, t_f = hold + tau_tilt
        _, t_f, e_f, g1, tf_g1, tb, kb, v_sat, v_sat2, two_a_max, two_tau, t_end, up_s = self._k
        if d > 0.0:   # v(t) = e^(-dt) v0 + int e^(-d(t-s)) a(s) ds, |a(s)| <= a
            v_end = v0 * e_f + a * g1
            horizontal = v0 * g1 + a / d * tf_g1
        else:
            v_end = v0 + a * t_f
            horizontal = v0 * t_f + 0.5 * a * t_f * t_f
        horizontal += min(v_end, v_sat) * tb / kb + two_tau * v_end
        if v_end > v_sat:
            horizontal += (v_end * v_end - v_sat2) / two_a_max
        # and the hover's drift in the air, d w tb / (1 + d tb), to t_end = hold + brake_max
        horizontal += d * w * tb / kb * t_end
        up = max(vz, vz_c, 0.0) * up_s
        return horizontal, up, t_end

    def _air_mps(self) -> tuple[float, float]:
        """The air velocity the observer holds (world frame, m/s; MAVLink: none)."""
        return self.air.w_mps if self.air is not None else (0.0, 0.0)

    def _v_w(self, est: Estimate) -> tuple[float, float]:
        """The horizontal velocity the path starts from (world frame, m/s): the observer's
        (the estimate's lags while the drone accelerates), else the estimate's."""
        v = self.air.v_mps if self.air is not None else None
        return v if v is not None else (est.v_w_mps[0], est.v_w_mps[1])

    def _remember(self, lc: LinkCommand, est: Estimate) -> None:
        """``lc`` goes out after ``est``: the AR.Drone's history of commands in flight (its
        tilt alone without the observer)."""
        if self.air is not None:
            self._start = (None, None)   # the history changes: the next path starts anew
            self.tilts.sent(est.t_s, self._tilt_refs(lc)[:2] if lc.action is LinkAction.FLY
                            else None)
        elif isinstance(self.model, TiltHold):
            self._prev_tilt = self._tilt_refs(lc)[:2] if lc.action is LinkAction.FLY else (0.0,
                                                                                          0.0)

    # -- the AR.Drone: tilt ---------------------------------------------------------------------
    def _tilt_refs(self, lc: LinkCommand) -> tuple[float, float, float, float]:
        """The held (fwd tilt rad, left tilt rad, vz_ref m/s, yaw rate rad/s) of a FLY command,
        as the link's velocity loop makes them (core/tilt.py); the last command's kept (one
        bound() asks for them up to three times: its reach, its path, the tilt it leaves)."""
        if lc is self._refs[0]:
            return self._refs[1]
        t = self.model.tilt  # type: ignore[union-attr]
        tc = velocity_to_tilt(lc.twist_b, lc.v_b_est_mps, t)
        refs = (-tc.pitch_cmd_norm * t.tilt_max_rad, -tc.roll_cmd_norm * t.tilt_max_rad,
                tc.gaz_cmd_norm * t.vz_max_mps, -tc.yaw_cmd_norm * t.yaw_rate_max_radps)
        self._refs = (lc, refs)
        return refs

    def _held_tan(self, lc: LinkCommand) -> tuple[float, float]:
        """``tan`` of a FLY command's held tilts (fwd, left), kept for the last command asked
        about (the sidestep's shares and the ladder's blends of one)."""
        if self._tan[0] is not lc:
            fwd, left, _, _ = self._tilt_refs(lc)
            self._tan = (lc, (math.tan(fwd), math.tan(left)))
        return self._tan[1]

    def _stop_forcing(self, est: Estimate) -> tuple[float, float]:
        """The body-frame forcing (m/s^2) that, held from the command's effect to the watchdog,
        brings the horizontal velocity to zero there: ``-d v e^(-dT) / (1 - e^(-dT))``; kept
        for ``est`` until the observer's next update (a sidestep's and a ladder's candidates
        each ask for it)."""
        if self._stop[0] is est:
            return self._stop[1]
        m = self.model
        assert isinstance(m, TiltHold)
        d, k = m.tilt.drag_per_s, self._stop_k
        vbx, vby = world_to_body_xy(*self._v_w(est), est.yaw_w_rad)
        wbx, wby = world_to_body_xy(*self._air_mps(), est.yaw_w_rad)   # against the air
        out = (-k * vbx - d * wbx, -k * vby - d * wby)
        self._stop = (est, out)
        return out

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
        return new_link_command(LinkAction.FLY, new_velocity_command(
            ((af + ex) / gain, (al + ey) / gain, vz), r_ref), v, lc.yaw_w_rad)

    def _tilt_path(self, est: Estimate, lc: LinkCommand) -> list[Point]:
        assert isinstance(self.model, TiltHold)
        held = self._tilt_refs(lc) if lc.action is LinkAction.FLY else None
        if self.air is None:
            return tilt_path(self.model, self.p.step_s, est, self._prev_tilt, held, self._decay)
        start = self._start[1] if self._start[0] is est else None   # one bound()'s paths'
        if start is None:     # tilt_path copies flight
            tilts = self.tilts
            tilt0 = tilts.tilt_at(est.t_s)
            flight = ([p for p in tilts.pending(est.t_s) if p[0] < tilts.act_delay_s - 1e-9]
                      if tilt0 is not None else [(0.0, 0.0, 0.0)])
            start = _new_start(tilt0 or (0.0, 0.0), flight, tilts.act_delay_s,
                               self._v_w(est), self._air_mps(), {})
            self._start = (est, start)
        return tilt_path(self.model, self.p.step_s, est, self._prev_tilt, held, self._decay,
                         start)

    # -- the judgement ---------------------------------------------------------------------------
    def path(self, est: Estimate, lc: LinkCommand) -> list[Point]:
        """The stopping path of ``lc`` were it the last command received now: (t_s from now,
        x, y, z), world frame, metres."""
        if isinstance(self.model, VelocityHold):
            return velocity_path(self.model, self.p.step_s, est, lc)
        return self._tilt_path(est, lc)

    def clearance_m(self, path: list[Point], obstacles: Sequence[Obstacle],
                    floor_m: float = -math.inf, *, extent: Extent | None = None,
                    starts: Sequence[float] | None = None, nearest_first: bool = False,
                    geometry: Sequence[Geometry] | None = None) -> float:
        """The smallest of: the hull's clearance to each box (moved at its velocity) and the
        depth inside the fence's walls and ceiling less ``fence_margin_m`` plus ``margin_m``
        (so that both are judged against ``margin_m``), over the path (metres). Capped at
        ``margin_m`` + :data:`FAR_M`: what is further is not looked at point by point. Exact
        above ``floor_m``; below it only known to be below (core/stopping.py; ``extent``,
        ``starts``, ``nearest_first``, ``geometry``: path_clearance's)."""
        return path_clearance(path, obstacles, self.p.hull_radius_m, self.p.margin_m + FAR_M,
                              self._walls if self.fence is not None else None,
                              self._fence_shift, floor_m, self._res, extent, starts,
                              nearest_first, geometry)

    def _floored(self, path: list[Point], obstacles: Sequence[Obstacle], floor_m: float
                 ) -> float:
        """A candidate's :meth:`clearance_m`, exact above ``floor_m``; below it (nothing the
        sidestep or the ladder takes) the nearest box first gets there sooner."""
        return self.clearance_m(path, obstacles, floor_m, starts=self._starts,
                                nearest_first=True, geometry=self._geo)


def _reach_constants(m: TiltHold | VelocityHold, act_delay_s: float, air: bool
                     ) -> tuple[float, ...]:
    """AR.Drone: what :meth:`WatchdogEnvelope.reach_m` and ``drift_s`` use that depends on the
    model alone, each the float they computed per call: (drift_s, t_f, e^(-d t_f),
    (1 - e^(-d t_f)) / d, t_f - that, tb, 1 + d tb, a_max tb, (a_max tb)^2, 2 a_max,
    2 tau_tilt, t_end, hold + tau_vz); () for MAVLink."""
    if not isinstance(m, TiltHold):
        return ()
    d, tb = m.tilt.drag_per_s, m.hover_brake_s
    t_w = m.watchdog_s + m.tau_tilt_s
    drift = -math.expm1(-d * t_w) / d if d > 0.0 else t_w
    hold = m.watchdog_s + act_delay_s - m.command_delay_s if air else m.watchdog_s
    t_f = hold + m.tau_tilt_s
    e_f = g1 = tf_g1 = math.nan      # used only with drag
    if d > 0.0:
        g1 = -math.expm1(-d * t_f) / d
        e_f, tf_g1 = math.exp(-d * t_f), t_f - g1
    a_max = G_MPS2 * math.tan(m.tilt.tilt_max_rad)
    v_sat = a_max * tb
    return (drift, t_f, e_f, g1, tf_g1, tb, 1.0 + d * tb, v_sat, v_sat * v_sat, 2.0 * a_max,
            2.0 * m.tau_tilt_s, hold + m.brake_max_s, hold + m.tau_vz_s)


def _stop_gain(m: TiltHold) -> float:
    """``d e^(-dT) / (1 - e^(-dT))`` (1/s; ``1 / T`` without drag), ``T`` the hold from the
    command's effect to the watchdog: what :meth:`WatchdogEnvelope._stop_forcing` multiplies
    the velocity by (computed once per envelope: the same float every time)."""
    d, hold = m.tilt.drag_per_s, max(m.watchdog_s - m.command_delay_s, 1e-3)
    return d * math.exp(-d * hold) / -math.expm1(-d * hold) if d > 0.0 else 1.0 / hold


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
