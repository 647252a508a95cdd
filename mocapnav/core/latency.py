"""Latency compensation for a tilt-commanded vehicle (the AR.Drone): the controller acts on the
state predicted to the moment the drone will obey the command it is computing.

A command put in the link's mailbox at ``now`` leaves with the link's next cycle ``t_send``
(the AR.Drone link's fixed 30 Hz: 17 ms later on average) and the drone obeys it
``command_delay_s`` after that (its identified ~100 ms: ``mocapnav log identify``). So the
command computed from the estimate at ``t_est`` (the pose's capture time) first acts at::

    t_act = t_send + command_delay_s

and what happens to the drone between ``t_est`` and ``t_act`` is already decided: the commands
sent before. :class:`LatencyCompensator` keeps them (a command history: each FLY command's tilt
and climb references as the link's velocity loop turns it into a PCMD, with the time it takes
effect) and predicts the estimate forward with the vehicle's own model (docs/simulator.md,
"The model"; world frame ENU, body FLU)::

    tilt' = (tilt_ref - tilt) / tau_tilt                 pitch_fwd and roll_left, exact
    v_xy' = Rz(yaw) g (tan pitch_fwd, tan roll_left) - drag v_xy      (exact around the
                                                          step's midpoint tilt, steps <= 10 ms)
    vz'   = (vz_ref - vz) / tau_vz                        exact

``tilt_ref = -u tilt_max`` (u the PCMD's pitch / roll fraction, AR.Drone signs) and
``vz_ref = u_gaz vz_max``. The tilt the drone flies at ``t_est`` is not measured by the
estimate: the compensator follows it by running the first-order response over the commands
that have taken effect. Any command but FLY (the onboard hover, a take-off, a landing) in the
window leaves the estimate as it is (the onboard loops are the drone's own, not modelled), and
so does a coasting estimate (the velocity is a prediction already). Wind is not predicted:
the integral learns it.

Pure: time is passed in, nothing is read from a clock.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

from mocapnav.core.checked import Checked, num
from mocapnav.core.tilt import G_MPS2, TiltParams, velocity_to_tilt
from mocapnav.core.types import Estimate, LinkAction, LinkCommand

COMMAND_DELAY_S = 0.10
"""The AR.Drone 2.0's command delay as identified (``mocapnav log identify`` on a simulated
flight recovers the simulator's 0.10 s; Engel et al. 2012 measured about 100 ms)."""

@dataclass(frozen=True, slots=True)
class LatencyParams(Checked):
    """``latency:`` in the config: the vehicle's delay and time constants the prediction uses.

    - ``enabled``: predict (False: the controller acts on the estimate as it is).
    - ``command_delay_s``: from a command leaving to the drone acting on it.
    - ``tau_tilt_s``, ``tau_vz_s``: the first-order tilt and climb-rate responses.
    - ``max_step_s``: the prediction's longest step.
    The drag is ``velocity_loop.drag_per_s`` (the same identified model)."""

    enabled: bool = False
    command_delay_s: float = num(COMMAND_DELAY_S, ge=0.0, le=1.0)
    tau_tilt_s: float = num(0.10, ge=0.001, le=10.0)
    tau_vz_s: float = num(0.71, ge=0.001, le=10.0)
    max_step_s: float = num(0.01, ge=0.001, le=0.1)


@dataclass(frozen=True, slots=True)
class _Reference:
    """What the drone flies toward from ``t_s`` on: body tilt (rad) and climb rate (m/s);
    None: a command the model does not cover (the onboard hover, take-off, landing)."""

    t_s: float
    fwd_rad: float | None
    left_rad: float | None
    vz_mps: float


class LatencyCompensator:
    """The command history and the prediction (module doc). Feed every command with
    :meth:`sent`; ask :meth:`predict` before computing the next."""

    def __init__(self, params: LatencyParams, tilt: TiltParams) -> None:
        self.params, self.tilt = params, tilt
        self._refs: deque[_Reference] = deque()
        self._t_s = -math.inf             # the tilt state's time
        self._fwd = self._left = 0.0      # the tilt the drone flies at _t_s (rad)
        self._known = False               # whether that tilt follows from modelled commands
        self.predictions = 0

    def act_time_s(self, send_s: float) -> float:
        """When a command leaving at ``send_s`` takes effect."""
        return send_s + self.params.command_delay_s

    def sent(self, command: LinkCommand, send_s: float) -> None:
        """``command`` leaves at ``send_s`` (the link's next cycle): it takes effect at
        :meth:`act_time_s`. A newer command for the same cycle replaces it."""
        t = self.act_time_s(send_s)
        if command.action is LinkAction.FLY:
            u = velocity_to_tilt(command.twist_b, command.v_b_est_mps, self.tilt)
            ref = _Reference(t, -u.pitch_cmd_norm * self.tilt.tilt_max_rad,
                             -u.roll_cmd_norm * self.tilt.tilt_max_rad,
                             u.gaz_cmd_norm * self.tilt.vz_max_mps)
        else:
            ref = _Reference(t, None, None, 0.0)
        refs = self._refs
        while refs and refs[-1].t_s >= t:       # the same cycle (or a clock step back)
            refs.pop()
        refs.append(ref)

    def _advance(self, t_s: float) -> _Reference | None:
        """Follow the tilt over the commands in effect up to ``t_s``; the one in effect then."""
        refs, tau = self._refs, self.params.tau_tilt_s
        while len(refs) > 1 and refs[1].t_s <= t_s:
            self._follow(refs[0], refs[1].t_s, tau)
            refs.popleft()
        if not refs or refs[0].t_s > t_s:
            return None
        self._follow(refs[0], t_s, tau)
        return refs[0]

    def _follow(self, ref: _Reference, t_s: float, tau: float) -> None:
        if ref.fwd_rad is None or ref.left_rad is None:
            self._known = False
            self._fwd = self._left = 0.0
        else:
            if not self._known:                 # after the onboard hover: near level
                self._fwd = self._left = 0.0
                self._known, self._t_s = True, ref.t_s
            h = t_s - max(self._t_s, ref.t_s)
            if h > 0.0:
                e = math.exp(-h / tau)
                self._fwd = ref.fwd_rad + (self._fwd - ref.fwd_rad) * e
                self._left = ref.left_rad + (self._left - ref.left_rad) * e
        self._t_s = max(self._t_s, t_s)

    def predict(self, est: Estimate | None, act_s: float) -> Estimate | None:
        """``est`` predicted to ``act_s`` (position, velocity; yaw and the variances as they
        are, stamped ``est.t_s`` so the controller's time steps are the estimates'); ``est``
        itself when disabled, coasting, or when a command the model does not cover is in
        effect or pending."""
        if est is None or not self.params.enabled or est.coasting:
            return est
        current = self._advance(est.t_s)
        if current is None or not self._known:
            return est
        pending = [r for r in self._refs if est.t_s < r.t_s < act_s]
        if any(r.fwd_rad is None for r in pending):
            return est
        p = self.params
        x, y, z = est.p_w_m
        vx, vy, vz = est.v_w_mps
        c, s = math.cos(est.yaw_w_rad), math.sin(est.yaw_w_rad)
        fwd, left = self._fwd, self._left
        drag = self.tilt.drag_per_s
        t = est.t_s
        ref = current
        for nxt in [*pending, None]:
            t_end = act_s if nxt is None else nxt.t_s
            assert ref.fwd_rad is not None and ref.left_rad is not None
            while t < t_end - 1e-12:
                h = min(p.max_step_s, t_end - t)
                e_half = math.exp(-0.5 * h / p.tau_tilt_s)
                f_mid = ref.fwd_rad + (fwd - ref.fwd_rad) * e_half
                l_mid = ref.left_rad + (left - ref.left_rad) * e_half
                fwd = ref.fwd_rad + (fwd - ref.fwd_rad) * e_half * e_half
                left = ref.left_rad + (left - ref.left_rad) * e_half * e_half
                afx, afy = G_MPS2 * math.tan(f_mid), G_MPS2 * math.tan(l_mid)
                ax, ay = c * afx - s * afy, s * afx + c * afy      # body -> world
                x, vx = _drag_step(x, vx, ax, drag, h)
                y, vy = _drag_step(y, vy, ay, drag, h)
                e_z = math.exp(-h / p.tau_vz_s)                    # vz first order, exact
                z += ref.vz_mps * h + (vz - ref.vz_mps) * p.tau_vz_s * (1.0 - e_z)
                vz = ref.vz_mps + (vz - ref.vz_mps) * e_z
                t += h
            if nxt is not None:
                ref = nxt
        self.predictions += 1
        return replace(est, p_w_m=(x, y, z), v_w_mps=(vx, vy, vz))


def _drag_step(p: float, v: float, a: float, drag: float, h: float) -> tuple[float, float]:
    """``v' = a - drag v`` over ``h`` with ``a`` held, exact: the new position and velocity."""
    if drag <= 0.0:
        return p + (v + 0.5 * a * h) * h, v + a * h
    e = math.exp(-drag * h)
    v_eq = a / drag
    return p + v_eq * h + (v - v_eq) * (1.0 - e) / drag, v_eq + (v - v_eq) * e
