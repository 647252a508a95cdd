"""Limit cycles, pure: a controlled axis that keeps overshooting its setpoint.

Gains set too high make an axis oscillate around its setpoint instead of settling (10x the
yaw gain turned the yaw about +-15 deg at ~1 Hz for a whole mission, thousands of degrees in
all). Each axis's error (setpoint minus estimate: x, y, z in metres, yaw in radians, world
frame) is watched for crossings: the error passing from beyond +``amplitude`` to beyond
-``amplitude`` or back (a hysteresis, so noise around zero is no crossing). More than
``warn_crossings`` within ``window_s`` is a warning, more than ``land_crossings`` a landing.
The yaw error is wrapped to [-pi, pi): a sign change that jumps by more than pi from one step
to the next is the wrap (a setpoint facing the other way, the error at +-pi flipping with the
noise), not a crossing of the setpoint, which passes through zero. Times are seconds on the
caller's clock.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

from mocapnav.core.frames import wrap_to_pi
from mocapnav.core.types import Estimate, Setpoint

AXES = ("x", "y", "z", "yaw")
YAW = 3
AMPLITUDE = (0.1, 0.1, 0.1, 0.1)     # m, m, m, rad: an overshoot this big on both sides
WINDOW_S = 10.0
WARN_CROSSINGS = 6
LAND_CROSSINGS = 12


@dataclass
class LimitCycleWatch:
    """:meth:`update` with each step's errors returns None, or ``(land, message)`` the first
    time an axis passes the warning bound (land False), and at every crossing past the landing
    bound (land True)."""

    window_s: float = WINDOW_S
    warn_crossings: int = WARN_CROSSINGS
    land_crossings: int = LAND_CROSSINGS
    amplitude: tuple[float, ...] = AMPLITUDE
    _side: list[int] = field(default_factory=lambda: [0] * len(AXES))
    _times: list[collections.deque[float]] = field(
        default_factory=lambda: [collections.deque() for _ in AXES])
    _warned: bool = False
    _yaw_last: float | None = None   # the last yaw error (rad), to tell the wrap from a crossing

    def update(self, t_s: float, errors: tuple[float, float, float, float]
               ) -> tuple[bool, str] | None:
        found: tuple[bool, str] | None = None
        for i, e in enumerate(errors):
            if not math.isfinite(e):
                continue
            a = self.amplitude[i]
            side = 1 if e > a else (-1 if e < -a else 0)
            wrapped = False
            if i == YAW:
                last, self._yaw_last = self._yaw_last, e
                wrapped = last is not None and abs(e - last) > math.pi
            if side == 0 or side == self._side[i]:
                continue
            crossed, self._side[i] = self._side[i] != 0 and not wrapped, side
            times = self._times[i]
            if crossed:
                times.append(t_s)
            while times and times[0] < t_s - self.window_s:
                times.popleft()
            n = len(times)
            what = (f"limit cycle: the {AXES[i]} axis crossed its setpoint {n} times in "
                    f"{self.window_s:g} s (by more than {a:g} {'rad' if i == 3 else 'm'} each "
                    f"way): the gains (controller.{AXES[i]}) are too high")
            if n > self.land_crossings:
                return True, what + "; landing"
            if n > self.warn_crossings and not self._warned:
                self._warned = True
                found = (False, what)
        return found

    def step(self, t_s: float, est: Estimate | None, sp: Setpoint | None, steered: bool
             ) -> tuple[bool, str] | None:
        """One control step: the errors of ``est`` against ``sp``; nothing is counted (and
        the past forgotten) without either, or while something else ``steered`` the drone
        (the obstacle field, the pilot)."""
        if est is None or sp is None or steered:
            self.reset()
            return None
        p, q = sp.p_w_m, est.p_w_m
        return self.update(t_s, (p[0] - q[0], p[1] - q[1], p[2] - q[2],
                                 wrap_to_pi(sp.yaw_w_rad - est.yaw_w_rad)))

    def reset(self) -> None:
        """Forget the past (a new phase, the pilot's stick, the obstacle field steering)."""
        self._side = [0] * len(AXES)
        self._yaw_last = None
        for times in self._times:
            times.clear()
