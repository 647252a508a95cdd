"""The AR.Drone's tilt in effect and the air it flies in, from the commands sent and the
estimate's position: what the watchdog envelope (core/envelope.py) starts a stopping path
from.

**The tilt in effect.** A FLY command computed from the estimate of ``t_s`` (the pose's capture
time) leaves with the link's next 30 Hz cycle and the drone obeys it ``command_delay_s``
after it arrives: it acts at about ``t_s + send_lag_s + command_delay_s`` (``send_lag_s``: the
mocap latency and half a link cycle, 0.02 s). :class:`TiltHistory` keeps the body-frame tilt
references ``(fwd, left)`` (rad) of the commands still to act with those times, and follows
the first-order response (``tau_tilt_s``, exact) over the ones that have; of the commands
within one link cycle (1/30 s) the newest is kept, at the cycle's first time, as the link
sends the newest::

    tilt(t + h) = tilt_ref + (tilt(t) - tilt_ref) e^(-h / tau_tilt)

Any other command (the onboard hover, a take-off, a landing) or a gap of more than ``gap_s``
between two commands makes the tilt unknown until the next FLY, which starts from level (the
onboard loops hold the drone near level): the observer resets there (a mode change).

**The air.** The drone's horizontal dynamics (docs/simulator.md; world frame ENU, per axis)::

    p' = v
    v' = u - d (v - w)          u = (Rz(yaw) g (tan fwd, tan left))_axis,  d the drag (1/s)
    w' = 0                      w the air's velocity (m/s): a held tilt balances the drag on
                                the *air-relative* velocity

:class:`WindObserver` is a Luenberger observer of ``(p, v, w)`` with the tilt in effect as
its known input ``u`` and the estimate's position as its measurement. Each estimate step ``h``
it predicts exactly with ``u`` at the step's midpoint tilt (``v_eq = u / d + w``)::

    p <- p + v_eq h + (v - v_eq) (1 - e^(-d h)) / d        v <- v_eq + (v - v_eq) e^(-d h)

then corrects by the position's error ``e = p_est - p``: ``p += l1 h e``, ``v += l2 h e``,
``w += l3 h e``, with the error's poles all at ``-lam`` (``rate_per_s``, 5/s)::

    (s + lam)^3 = s^3 + (l1 + d) s^2 + (l2 + d l1) s + d l3
    l1 = 3 lam - d      l2 = 3 lam^2 - d l1      l3 = lam^3 / d

``w`` is bounded at ``max_mps`` per axis (0.5 m/s: anything larger is not a wind the model can
stand for). Its velocity ``v`` is the one the envelope starts a path from: the estimator's
velocity (a constant-velocity filter) lags by up to 0.1 m/s while the drone accelerates, the
observer's does not, as it knows the tilt driving it. A coasting estimate is only predicted
through (no correction); an unknown tilt, a gap over ``gap_s``, or a velocity more than
``diverged_mps`` from the estimate's starts it afresh from the estimate (``w = 0``).

Why these numbers (obstacle_in_path seed 196, every command of 5-18 s, the envelope's path
against the simulator given that command and then nothing): with the observer's velocity the
error at 1.5-2 s into the path is p99 0.05 m without wind (0.26 m from the estimate's
velocity), with the default wind (sigma 0.1 m/s, tau 2 s) p99 0.17 m for poles at 5/s, 0.19 m
at 2/s, 0.15 m at 8/s, where without wind 8/s already gives 0.13 m (the link's cycle and the
tilt's timing read as air).

Pure: the time is the estimate's, no clock, no I/O.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from mocapnav.core.tilt import G_MPS2
from mocapnav.core.types import Estimate

SEND_LAG_S = 0.02
"""From the estimate's capture time to the command leaving: the mocap latency (5 ms) and half
of the AR.Drone link's 1/30 s cycle."""

LINK_CYCLE_S = 1.0 / 30.0
"""The AR.Drone link's cycle: of the commands computed within one, the newest goes out."""


@dataclass(frozen=True, slots=True)
class ObserverParams:
    rate_per_s: float = 5.0      # the observer's error poles, all at -rate_per_s (1/s)
    max_mps: float = 0.5         # the air velocity's bound, each horizontal axis
    gap_s: float = 0.1           # a longer pause between estimates starts afresh
    diverged_mps: float = 0.5    # the observer's velocity this far from the estimate's: afresh


class TiltHistory:
    """The commands in flight and the tilt they leave (module doc). :meth:`sent` each command
    as it goes out; :meth:`tilt_at` follows the response to a time (never back); then
    :meth:`pending` lists the reference in effect and those still to act."""

    def __init__(self, command_delay_s: float, tau_tilt_s: float, gap_s: float = 0.1,
                 send_lag_s: float = SEND_LAG_S) -> None:
        self.act_delay_s = command_delay_s + send_lag_s   # from an estimate's time to acting
        self.tau_s, self.gap_s = tau_tilt_s, gap_s
        self._refs: deque[tuple[float, float, float]] = deque()   # (t_act_s, fwd, left)
        self._cur: tuple[float, float] = (0.0, 0.0)    # the reference in effect at _t_s
        self._tilt: tuple[float, float] | None = None   # at _t_s; None: unknown
        self._t_s = -math.inf
        self._last_sent_s = -math.inf

    def sent(self, t_s: float, refs: tuple[float, float] | None) -> None:
        """The command computed from the estimate of ``t_s`` goes out: its tilt references
        (fwd, left, rad), None for anything but FLY (the tilt becomes unknown)."""
        if refs is None or t_s - self._last_sent_s > self.gap_s:
            self._refs.clear()
            self._tilt, self._cur = None, (0.0, 0.0)
        self._last_sent_s = t_s
        if refs is None:
            return
        if self._tilt is None:      # after the onboard loops: near level
            self._tilt, self._t_s = (0.0, 0.0), t_s
        t_act = t_s + self.act_delay_s
        kept = self._refs
        while kept and kept[-1][0] >= t_act:    # time went back
            kept.pop()
        if kept and t_act - kept[-1][0] < LINK_CYCLE_S - 1e-9:   # the same link cycle
            kept[-1] = (kept[-1][0], refs[0], refs[1])
        else:
            kept.append((t_act, refs[0], refs[1]))

    def tilt_at(self, t_s: float) -> tuple[float, float] | None:
        """The tilt (fwd, left, rad) the drone flies at ``t_s``; None when unknown (no FLY
        command since a reset, or none for ``gap_s``)."""
        if self._tilt is None or t_s - self._last_sent_s > self.gap_s:
            return None
        refs = self._refs
        while refs and refs[0][0] <= t_s:
            t_act, f, lft = refs.popleft()
            self._follow(t_act)
            self._cur = (f, lft)
        self._follow(t_s)
        return self._tilt

    def pending(self, t_s: float) -> list[tuple[float, float, float]]:
        """After :meth:`tilt_at` ``(t_s)``: the reference in effect, then those still to act,
        as (seconds from ``t_s``, fwd rad, left rad)."""
        return [(0.0, *self._cur)] + [(t - t_s, f, lft) for t, f, lft in self._refs]

    def max_tan(self) -> float:
        """The largest ``|tan(tilt)|`` of the tilt now and of every reference kept."""
        f0, l0 = self._tilt or (0.0, 0.0)
        hypot, tan = math.hypot, math.tan
        best = hypot(tan(f0), tan(l0))        # max() over them: a later one when greater
        f, lft = self._cur
        m = hypot(tan(f), tan(lft))
        if m > best:
            best = m
        for _, f, lft in self._refs:
            m = hypot(tan(f), tan(lft))
            if m > best:
                best = m
        return best

    def _follow(self, t_s: float) -> None:
        if self._tilt is not None and t_s > self._t_s:
            e = math.exp(-(t_s - self._t_s) / self.tau_s)
            (f, lft), (rf, rl) = self._tilt, self._cur
            self._tilt = (rf + (f - rf) * e, rl + (lft - rl) * e)
            self._t_s = t_s


class WindObserver:
    """The horizontal air velocity and the drone's velocity (world frame, m/s) from the
    estimates and the tilt in effect (module doc): :meth:`update` with every estimate, after
    the history knows the commands sent before it; :attr:`w_mps`, :attr:`v_mps`."""

    def __init__(self, history: TiltHistory, drag_per_s: float,
                 params: ObserverParams | None = None) -> None:
        self.history, self.drag_per_s = history, drag_per_s
        self.p = params or ObserverParams()
        lam, d = self.p.rate_per_s, drag_per_s
        # the error's characteristic polynomial (s + lam)^3
        self._gains = (3.0 * lam - d, 3.0 * lam * lam - d * (3.0 * lam - d),
                       lam ** 3 / d if d > 0.0 else 0.0)
        self.w_mps = (0.0, 0.0)
        self.v_mps: tuple[float, float] | None = None    # None: not observing
        self._p = (0.0, 0.0)
        self._t_s = -math.inf
        self._tilt = (0.0, 0.0)
        self._h, self._step = math.nan, (1.0, 0.0)   # the last step's e^(-d h), its integral

    def reset(self) -> None:
        self.w_mps, self.v_mps, self._t_s = (0.0, 0.0), None, -math.inf

    def update(self, est: Estimate) -> tuple[float, float]:
        """Predict to ``est.t_s`` over the tilt in effect, correct by its position (not while
        it coasts); the air velocity after it (world frame, m/s)."""
        tilt = self.history.tilt_at(est.t_s)
        h = est.t_s - self._t_s
        if tilt is None or self.drag_per_s <= 0.0 or not 0.0 <= h <= self.p.gap_s \
                or self.v_mps is None:
            self.reset()
            if tilt is not None and not est.coasting:
                self._start(est, tilt)
            return self.w_mps
        fm, lm = 0.5 * (self._tilt[0] + tilt[0]), 0.5 * (self._tilt[1] + tilt[1])
        c, s = math.cos(est.yaw_w_rad), math.sin(est.yaw_w_rad)
        afx, afy = G_MPS2 * math.tan(fm), G_MPS2 * math.tan(lm)
        if h != self._h:
            d = self.drag_per_s
            e = math.exp(-d * h)
            self._h, self._step = h, (e, (1.0 - e) / d)
        e, g1 = self._step
        d = self.drag_per_s
        lim = self.p.max_mps
        (px, py), (vx, vy), (wx, wy) = self._p, self.v_mps, self.w_mps
        # both axes, each as: predict over h, correct by the position's error, bound the air
        vx_eq = (c * afx - s * afy) / d + wx
        vy_eq = (s * afx + c * afy) / d + wy
        px, py = px + vx_eq * h + (vx - vx_eq) * g1, py + vy_eq * h + (vy - vy_eq) * g1
        vx, vy = vx_eq + (vx - vx_eq) * e, vy_eq + (vy - vy_eq) * e
        if not est.coasting:
            l1, l2, l3 = self._gains
            l1h, l2h, l3h = l1 * h, l2 * h, l3 * h
            ex, ey = est.p_w_m[0] - px, est.p_w_m[1] - py
            px, vx, wx = px + l1h * ex, vx + l2h * ex, wx + l3h * ex
            py, vy, wy = py + l1h * ey, vy + l2h * ey, wy + l3h * ey
        wx = wx if wx < lim else lim           # max(-lim, min(lim, w))
        wx = wx if wx > -lim else -lim
        wy = wy if wy < lim else lim
        wy = wy if wy > -lim else -lim
        self._t_s, self._tilt, self._p = est.t_s, tilt, (px, py)
        self.v_mps, self.w_mps = (vx, vy), (wx, wy)
        if not est.coasting and math.hypot(vx - est.v_w_mps[0], vy - est.v_w_mps[1]) \
                > self.p.diverged_mps:
            self.reset()
            self._start(est, tilt)
        return self.w_mps

    def _start(self, est: Estimate, tilt: tuple[float, float]) -> None:
        self._t_s, self._tilt = est.t_s, tilt
        self._p = (est.p_w_m[0], est.p_w_m[1])
        self.v_mps = (est.v_w_mps[0], est.v_w_mps[1])
