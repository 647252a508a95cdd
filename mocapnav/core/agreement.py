"""Does the mocap's motion of the drone agree with the vehicle's own, pure: a forged stream
that moves the body while the vehicle says it is still (or holds the body still while the
controller, chasing the forgery, moves the real drone) disagrees with the vehicle's velocity.

The vehicle reports its velocity in its body frame (FLU: x forward, y left; the AR.Drone's
navdata ``vx, vy`` from its optical flow, converted by the codec; a MAVLink vehicle's
LOCAL_POSITION_NED is in NED and would be turned to ENU by its codec first). It is turned into
the world frame (ENU) by the drone's yaw and integrated into a *vehicle track* ``q``. Over
the last ``horizon_s`` the mocap's horizontal displacement ``p(t) - p(t - H)`` and the
track's ``q(t) - q(t - H)`` must agree within ``tol_m + tol_rel`` times the larger of the two
(the optical flow's scale error and bias grow with the distance flown). Above that for
``hold_s`` seconds in a row is a conflict. Displacements, not speeds, so that a slow drift
(a forger moving the body at a speed within the flow's noise) still adds up.

Where the vehicle also reports its own position (a MAVLink vehicle's LOCAL_POSITION_NED: its
EKF's estimate in its local frame, which with external vision as its only position source is
the mocap's world; the codec turns NED into this ENU), the mocap's position must also stay
within ``pos_tol_m`` of the vehicle's, relative to their offset when the judging began (a
constant offset of the two frames is no conflict; a 2 m teleport its EKF's innovation gate
refused is). Above that for ``hold_s`` is a conflict too. PX4 and ArduPilot reset their
position to a vision they refused for 1 s and 7 s, so the position check can lose the
forgery again; the displacement check, on the vehicle's velocity (which no position reset
moves), does not.

While the two disagree (and after a conflict) the mocap is *in doubt*: :meth:`dead_reckoned`
gives the position from the last fix before the disagreement began plus the vehicle's own
track since, for the geofence to be judged on as well.

Times are seconds on the daemon's clock; positions metres, world frame ENU; velocities m/s.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

AGREE_HORIZON_S = 3.0
AGREE_TOL_M = 0.3
AGREE_TOL_REL = 0.3
AGREE_HOLD_S = 1.0
AGREE_POS_TOL_M = 0.5    # the vehicle's own position against the mocap's (MAVLink)
SAMPLE_S = 0.05          # the history keeps a sample at most this often
MAX_GAP_S = 0.5          # vehicle reports further apart: the track is not integrated across
# The conflicts' sentences (MotionAgreement.judge fills them in when one fires).
_DISPLACEMENT = ("mocap conflict: the mocap moved the drone {:.2f} m in {:.1f} s, its own "
                 "velocity says {:.2f} m ({:.2f} m apart): the mocap stream is not the drone's")
_POSITION = ("mocap conflict: the mocap puts the drone {:.2f} m from where its own position "
             "estimate says it is: the mocap stream is not the drone's")


@dataclass(frozen=True, slots=True)
class _Sample:
    t_s: float
    p_xy: tuple[float, float]      # the mocap's (world, m)
    q_xy: tuple[float, float]      # the vehicle track's (world, m)


@dataclass
class MotionAgreement:
    """Feeds on trusted mocap fixes (:meth:`fix`) and the vehicle's velocity
    (:meth:`vehicle`); :meth:`judge` returns the conflict found (a sentence) or None."""

    horizon_s: float = AGREE_HORIZON_S
    tol_m: float = AGREE_TOL_M
    tol_rel: float = AGREE_TOL_REL
    hold_s: float = AGREE_HOLD_S
    pos_tol_m: float = AGREE_POS_TOL_M
    worst_m: float = -math.inf           # the largest disagreement less its tolerance, m
    in_doubt: bool = False
    _q_xy: tuple[float, float] = (0.0, 0.0)
    _t_v_s: float | None = None          # the track is integrated up to here
    _v_w: tuple[float, float] = (0.0, 0.0)
    _t_report_s: float | None = None     # the vehicle's latest velocity report
    _reports_since_s: float | None = None   # ... and the first of its unbroken run
    _yaw: float | None = None
    _hist: collections.deque[_Sample] = field(default_factory=collections.deque)
    _since_s: float | None = None
    _anchor: _Sample | None = None       # the last fix trusted, while in doubt
    _fired: bool = False
    _fix: tuple[float, tuple[float, float]] | None = None      # the latest mocap fix
    _own_p: tuple[float, tuple[float, float]] | None = None    # the vehicle's own position
    _offset0: tuple[float, float] | None = None   # mocap less vehicle when judging began
    # the displacement last judged: its two samples and what _displacement found
    _judged: tuple[_Sample, _Sample, tuple] | None = field(default=None, repr=False,
                                                           compare=False)

    def fix(self, t_s: float, p_w_m: tuple[float, ...], yaw_w_rad: float) -> None:
        """A mocap estimate of the drone (not coasted) at ``t_s``."""
        self._yaw = yaw_w_rad
        self._advance(t_s)
        self._fix = (t_s, (p_w_m[0], p_w_m[1]))
        hist = self._hist
        if hist and t_s - hist[-1].t_s < SAMPLE_S:
            return
        hist.append(_Sample(t_s, (p_w_m[0], p_w_m[1]), self._q_xy))
        while len(hist) > 2 and hist[1].t_s <= t_s - self.horizon_s:
            hist.popleft()

    def vehicle(self, t_s: float, v_b_mps: tuple[float, ...],
                p_w_m: tuple[float, ...] | None = None) -> None:
        """The vehicle's own velocity (body FLU, m/s) measured at ``t_s``, and its own
        position where it reports one (world ENU, m: its local frame)."""
        self._advance(t_s)
        if self._yaw is None:
            return
        self._own_p = None if p_w_m is None else (t_s, (p_w_m[0], p_w_m[1]))
        last = self._t_report_s
        if last is None or t_s - last > MAX_GAP_S:
            self._reports_since_s = t_s
        self._t_report_s = t_s
        c, s = math.cos(self._yaw), math.sin(self._yaw)
        self._v_w = (c * v_b_mps[0] - s * v_b_mps[1], s * v_b_mps[0] + c * v_b_mps[1])

    def reset(self) -> None:
        """Forget the history (the drone on the ground, or a phase where nothing is judged)."""
        self._hist.clear()
        self._since_s, self._t_v_s, self._v_w = None, None, (0.0, 0.0)
        self._t_report_s = self._reports_since_s = None
        self._fix = self._own_p = self._offset0 = None
        if not self._fired:
            self.in_doubt, self._anchor = False, None

    def judge(self, t_s: float) -> str | None:
        """The conflict, once, when the two have disagreed for ``hold_s``; else None.

        Each check returns its excess and, only when that excess is positive, the values its
        sentence is made of: the sentence itself is written once, when the conflict fires
        (a judged frame formats nothing)."""
        disp, pos = self._displacement(t_s), self._position(t_s)
        if disp is None and pos is None:
            return None                  # no whole horizon of both yet
        worst = self.worst_m
        if disp is not None and disp[0] > worst:
            worst = disp[0]
        if pos is not None and pos[0] > worst:
            worst = pos[0]
        self.worst_m = worst
        if disp is not None and disp[0] > 0.0:
            parted = disp
        elif pos is not None and pos[0] > 0.0:
            parted = pos
        else:
            self._since_s = None
            if not self._fired:
                self.in_doubt, self._anchor = False, None
            return None
        if self._since_s is None:
            self._since_s = t_s
            if self._anchor is None and self._hist:
                self._anchor = self._hist[0]   # the last fix before the two began to part
        self.in_doubt = True
        if self._fired or t_s - self._since_s < self.hold_s:
            return None
        self._fired = True
        return parted[1].format(*parted[2])

    def _displacement(self, t_s: float) -> tuple[float, str, tuple] | None:
        """The displacements over the horizon: (disagreement less its tolerance, m; the
        conflict's sentence's format and, when the excess is positive, its values), None
        before a whole horizon of both."""
        hist, since = self._hist, self._reports_since_s
        if (len(hist) < 2 or hist[-1].t_s - hist[0].t_s < 0.8 * self.horizon_s
                or since is None or self._t_report_s is None or hist[0].t_s < since
                or t_s - self._t_report_s > MAX_GAP_S):
            return None
        a, b = hist[0], hist[-1]
        last = self._judged
        if last is not None and last[0] is a and last[1] is b:
            return last[2]      # the same two samples (a new one comes every SAMPLE_S)
        dp = (b.p_xy[0] - a.p_xy[0], b.p_xy[1] - a.p_xy[1])
        dq = (b.q_xy[0] - a.q_xy[0], b.q_xy[1] - a.q_xy[1])
        off = math.hypot(dp[0] - dq[0], dp[1] - dq[1])
        moved_p, moved_q = math.hypot(*dp), math.hypot(*dq)
        excess = off - (self.tol_m + self.tol_rel * max(moved_p, moved_q))
        found = (excess, _DISPLACEMENT,
                 () if excess <= 0.0 else (moved_p, b.t_s - a.t_s, moved_q, off))
        self._judged = (a, b, found)
        return found

    def _position(self, t_s: float) -> tuple[float, str, tuple] | None:
        """The mocap's position against the vehicle's own (moved on by its velocity to the
        fix's time), less their offset when judging began; None without both, recent."""
        fix, own = self._fix, self._own_p
        if (fix is None or own is None or t_s - own[0] > MAX_GAP_S
                or t_s - fix[0] > MAX_GAP_S):
            return None
        dt = max(-MAX_GAP_S, min(MAX_GAP_S, fix[0] - own[0]))
        q = (own[1][0] + self._v_w[0] * dt, own[1][1] + self._v_w[1] * dt)
        offset = (fix[1][0] - q[0], fix[1][1] - q[1])
        if self._offset0 is None:
            self._offset0 = offset
        off = math.hypot(offset[0] - self._offset0[0], offset[1] - self._offset0[1])
        return off - self.pos_tol_m, _POSITION, (off,)

    def dead_reckoned(self, t_s: float) -> tuple[float, float] | None:
        """While in doubt: the last trusted fix plus the vehicle's own track since (world
        ENU, m); None when the mocap is trusted."""
        anchor = self._anchor
        if not self.in_doubt or anchor is None:
            return None
        self._advance(t_s)
        q = self._q_xy
        return (anchor.p_xy[0] + q[0] - anchor.q_xy[0], anchor.p_xy[1] + q[1] - anchor.q_xy[1])

    def _advance(self, t_s: float) -> None:
        """Integrate the track to ``t_s`` at the latest velocity (held over short gaps)."""
        last = self._t_v_s
        if last is not None and t_s > last and self._t_report_s is not None:
            dt = min(t_s - last, MAX_GAP_S)
            self._q_xy = (self._q_xy[0] + self._v_w[0] * dt, self._q_xy[1] + self._v_w[1] * dt)
        if last is None or t_s > last:
            self._t_v_s = t_s
