"""The vehicle's velocity bias, learnt against the mocap while the pose is tracked.

The AR.Drone's optical-flow velocity (navdata; MAVLink's local velocity likewise) carries a
slow bias. While the mocap tracks the drone, :class:`FlowBiasCalibration` compares each
velocity sample with the velocity the mocap itself shows at the sample's time and low-passes
the difference (time constant ``tau_s``); across an occlusion the estimator subtracts it.

The mocap's velocity is the central difference of the fused poses around the sample::

    v_ref(t) = (p(t + half_s) - p(t - half_s)) / (2 half_s)      world frame, m/s

(positions linearly interpolated between the poses that bracket each end), so a sample waits
``half_s`` for the pose after it. The constant-velocity filter's own velocity is no reference:
it lags an acceleration by ``sqrt(2) a / omega`` (about 0.05 m/s when the drone accelerates at
2 m/s^2 onto a leg, with the default filter's bandwidth omega of about 60 rad/s), which a bias
learnt against it keeps for seconds. The central difference has no lag; its error is the
jerk's ``p''' half_s^2 / 6`` and the mocap noise over ``2 half_s``.

Body frame FLU (x forward, y left), the sample's yaw; times in seconds, passed in.
"""

from __future__ import annotations

import math
from collections import deque

REFERENCE_HALF_S = 0.05   # the central difference's half-width
POSE_GAP_MAX_S = 0.05     # bracketing poses farther apart than this: no reference there


class FlowBiasCalibration:
    """The bias of a body-frame horizontal velocity sensor (module doc): :meth:`pose` with each
    fused mocap position, :meth:`sample` with each velocity sample while tracked, :meth:`drop`
    when the pose is lost (the samples still waiting can no longer be compared)."""

    __slots__ = ("_pending", "_poses", "_t_s", "bias_b_mps", "half_s", "tau_s", "used")

    def __init__(self, tau_s: float, half_s: float = REFERENCE_HALF_S) -> None:
        self.tau_s, self.half_s = tau_s, half_s
        self.bias_b_mps = (0.0, 0.0)
        self._t_s: float | None = None      # the newest sample learnt from
        self._poses: deque[tuple[float, float, float]] = deque()    # (t, x, y), world
        self._pending: deque[tuple[float, float, float, float]] = deque()  # (t, vx, vy, yaw)
        self.used = 0                       # samples learnt from

    def pose(self, t_s: float, x_w_m: float, y_w_m: float) -> None:
        """A fused pose's position at its capture time ``t_s``; learns from every waiting
        sample the poses now bracket."""
        poses = self._poses
        if poses and t_s <= poses[-1][0]:
            return                          # a late or repeated pose: the history is in order
        poses.append((t_s, x_w_m, y_w_m))
        keep_s = t_s - 4.0 * self.half_s - POSE_GAP_MAX_S
        while len(poses) > 2 and poses[1][0] < keep_s:
            poses.popleft()
        if self._pending:       # (with no sample waiting there is nothing to learn)
            self._learn()

    def sample(self, t_s: float, v_b_xy_mps: tuple[float, float], yaw_w_rad: float) -> None:
        """A velocity sample (body FLU, m/s) taken at ``t_s`` with the drone at ``yaw_w_rad``:
        learnt from once the pose ``half_s`` after it has come."""
        self._pending.append((t_s, v_b_xy_mps[0], v_b_xy_mps[1], yaw_w_rad))
        self._learn()

    def drop(self) -> None:
        """The pose is lost: forget the samples waiting and the poses (the next reference
        needs poses on both sides of its sample)."""
        self._pending.clear()
        self._poses.clear()

    def _learn(self) -> None:
        pending, poses = self._pending, self._poses
        if not poses:
            return
        newest = poses[-1][0]
        while pending and pending[0][0] + self.half_s <= newest:
            t, vx, vy, yaw = pending.popleft()
            a = self._position_at(t - self.half_s)
            b = self._position_at(t + self.half_s)
            if a is None or b is None:
                continue
            w = 0.5 / self.half_s
            rx, ry = (b[0] - a[0]) * w, (b[1] - a[1]) * w       # v_ref, world
            c, s = math.cos(yaw), math.sin(yaw)
            ex = vx - (c * rx + s * ry)                            # sample - R(yaw)' v_ref
            ey = vy - (-s * rx + c * ry)
            dt = t - self._t_s if self._t_s is not None else 0.0
            k = min(1.0, max(0.0, dt) / self.tau_s)
            bx, by = self.bias_b_mps
            self.bias_b_mps = (bx + k * (ex - bx), by + k * (ey - by))
            self._t_s = t
            self.used += 1

    def _position_at(self, t_s: float) -> tuple[float, float] | None:
        """The position at ``t_s`` between the two poses that bracket it (None: none do, or
        they are more than ``POSE_GAP_MAX_S`` apart)."""
        after = None
        for p in reversed(self._poses):       # the ends sought are near the newest poses
            if p[0] <= t_s:
                if after is None:
                    return (p[1], p[2]) if p[0] == t_s else None
                span = after[0] - p[0]
                if span > POSE_GAP_MAX_S:
                    return None
                f = (t_s - p[0]) / span
                return (p[1] + f * (after[1] - p[1]), p[2] + f * (after[2] - p[2]))
            after = p
        return None
