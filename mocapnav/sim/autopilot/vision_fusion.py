"""The simulated autopilot's position estimate from external vision, fused at the time the
firmware believes each sample was taken (:mod:`.timesync` says what that time is).

EKF2 and EKF3 fuse an external position against their state at the sample's time (a delayed
horizon with the IMU propagating the output to now): a sample timed right corrects the estimate
by its noise only; one timed ``d`` late is compared with where the vehicle was ``d`` later, so
while it moves the estimate is pulled ``v d`` behind it. The model: the IMU is perfect, so the
estimate's errors (position ``error_p_w_m``, velocity ``error_v_w_mps``, world ENU) change only
at a fusion, by an alpha-beta correction of the innovation against the vehicle's true position
at the believed time (interpolated from :meth:`VisionFusion.record`, the truth the simulator
advanced to). A sample believed older than ``HORIZON_S`` or from the future is not fused (PX4:
EKF2's observation buffer never reaches it; ArduPilot's EKF3 clamps an old one to its oldest
IMU sample, ``MAX(timeStamp_ms, imuDataDelayed.time_ms)``: ``clamp_old``): the vehicle then
has no position from it (its position-loss failsafe counts from the last fused one). The
errors are measured, not yet flown: the multicopter model's loops still fly the truth.
"""

from __future__ import annotations

import bisect
import math
from collections import deque

HORIZON_S = 0.5
"""How far back a sample may be fused (the estimators' buffers of IMU and observations)."""

ALPHA = 0.3
BETA = 0.05
"""The correction gains (position, velocity per fusion interval): a stiff vision fusion, as
with the mocap's 1 cm sigma."""

_Vec3 = tuple[float, float, float]


class VisionFusion:
    """The estimate's errors against the truth, corrected by each fused sample."""

    def __init__(self, clamp_old: bool = False) -> None:
        self.clamp_old = clamp_old
        self._t: deque[float] = deque(maxlen=400)
        self._p: deque[_Vec3] = deque(maxlen=400)
        self.error_p_w_m: _Vec3 = (0.0, 0.0, 0.0)
        self.error_v_w_mps: _Vec3 = (0.0, 0.0, 0.0)
        self._last_fused_s: float | None = None
        self.fused = 0
        self.dropped = 0          # believed older than the horizon or from the future
        self.lag_s = 0.0          # the latest fused sample's age as believed (now - its time)

    def record(self, t_s: float, p_w_m: _Vec3) -> None:
        """The vehicle's true position at ``t_s`` (the simulator's time, non-decreasing)."""
        if self._t and t_s <= self._t[-1]:
            return
        self._t.append(t_s)
        self._p.append(p_w_m)

    def _truth_at(self, t_s: float) -> _Vec3 | None:
        ts = self._t
        if not ts or t_s < ts[0]:
            return None
        i = bisect.bisect_right(ts, t_s)
        if i >= len(ts):
            return self._p[-1]
        t0, t1 = ts[i - 1], ts[i]
        w = (t_s - t0) / (t1 - t0)
        p0, p1 = self._p[i - 1], self._p[i]
        return (p0[0] + w * (p1[0] - p0[0]), p0[1] + w * (p1[1] - p0[1]),
                p0[2] + w * (p1[2] - p0[2]))

    def fuse(self, now_s: float, sample_t_s: float, p_w_m: _Vec3) -> bool:
        """A sample measured at ``p_w_m`` (world ENU), believed taken at ``sample_t_s`` (the
        autopilot's clock): fused (True) or dropped."""
        if not all(math.isfinite(c) for c in (*p_w_m, sample_t_s)) or sample_t_s > now_s + 1e-6:
            self.dropped += 1
            return False
        if sample_t_s < now_s - HORIZON_S:
            if not self.clamp_old:
                self.dropped += 1
                return False
            sample_t_s = now_s - HORIZON_S
        truth = self._truth_at(sample_t_s)
        if truth is None:
            self.dropped += 1
            return False
        dt = 0.0 if self._last_fused_s is None else max(0.0, now_s - self._last_fused_s)
        ep, ev = self.error_p_w_m, self.error_v_w_mps
        ep = tuple(e + v * dt for e, v in zip(ep, ev))     # the IMU carried the velocity error
        innovation = [m - (t + e) for m, t, e in zip(p_w_m, truth, ep)]
        k_v = BETA / dt if dt > 1e-3 else 0.0
        self.error_p_w_m = tuple(e + ALPHA * i for e, i in zip(ep, innovation))  # type: ignore
        self.error_v_w_mps = tuple(e + k_v * i for e, i in zip(ev, innovation))  # type: ignore
        self._last_fused_s = now_s
        self.lag_s = now_s - sample_t_s
        self.fused += 1
        return True
