"""Position controller: four PIDs (x, y, z, yaw) producing a body-frame velocity command.

Per axis (thesis, "Position controller", without its defects)::

    e      = setpoint - estimate            (yaw: wrapped to (-pi, pi])
    I     += ki * (e + e_prev) / 2 * dt     (trapezoid), then clamped to +-i_max   (anti-windup;
                                            held while the output saturates toward the error)
    D      = -kd * v_est                    (derivative on measurement: no setpoint kick)
    u      = clamp(kp * e + I + D, +-out_max)

x and y are computed in the world frame and rotated into the body frame by the estimated yaw,
``[vx_b, vy_b] = R(-yaw) [vx_w, vy_w]``, then saturated per body axis. z and yaw pass through.
"""

from __future__ import annotations

from dataclasses import dataclass

from mocapnav.core.frames import world_to_body_xy, wrap_to_pi
from mocapnav.core.types import Estimate, Setpoint, VelocityCommand, new_velocity_command


@dataclass(frozen=True, slots=True)
class PidGains:
    """Gains and limits of one axis, in that axis's units (m or rad; output m/s or rad/s)."""

    kp: float
    ki: float
    kd: float
    i_max: float
    out_max: float


class Pid:
    """One axis. ``update`` takes the error and the measured rate; time as ``dt_s``."""

    __slots__ = ("_e_prev", "gains", "integral")

    def __init__(self, gains: PidGains) -> None:
        self.gains = gains
        self.integral = 0.0
        self._e_prev: float | None = None

    def reset(self) -> None:
        self.integral = 0.0
        self._e_prev = None

    def update(self, error: float, rate: float, dt_s: float, integrate: bool = True) -> float:
        """``integrate`` False holds the integral (e.g. while an obstacle pushes the drone off
        its setpoint: that error is wanted, not a bias to learn). The integral also holds while
        the output saturates in the error's direction (conditional integration), so a long leg
        does not wind it up into an overshoot."""
        g = self.gains
        out_max = g.out_max
        e_prev = self._e_prev
        if integrate and e_prev is not None and dt_s > 0.0:
            u = g.kp * error + self.integral - g.kd * rate
            if not ((u >= out_max and error > 0.0) or (u <= -out_max and error < 0.0)):
                i = self.integral + g.ki * 0.5 * (error + e_prev) * dt_s
                i_max = g.i_max
                # clamped: i_max if i > i_max else max(i, -i_max), as comparisons
                self.integral = i_max if i > i_max else (-i_max if -i_max > i else i)
        self._e_prev = error
        u = g.kp * error + self.integral - g.kd * rate
        return out_max if u > out_max else (-out_max if -out_max > u else u)


class PositionController:
    """The four PIDs and the world-to-body rotation. Time arrives as the estimate's ``t_s``."""

    def __init__(self, x: PidGains, y: PidGains, z: PidGains, yaw: PidGains) -> None:
        self.x, self.y, self.z, self.yaw = Pid(x), Pid(y), Pid(z), Pid(yaw)
        self._t_prev: float | None = None

    def reset(self) -> None:
        for p in (self.x, self.y, self.z, self.yaw):
            p.reset()
        self._t_prev = None

    def update(self, sp: Setpoint, est: Estimate, integrate_xy: bool = True) -> VelocityCommand:
        """``integrate_xy`` False holds the horizontal integrals (see :meth:`Pid.update`)."""
        t, t_prev = est.t_s, self._t_prev
        dt = 0.0 if t_prev is None else (t - t_prev if t - t_prev > 0.0 else 0.0)  # max(0, .)
        self._t_prev = t
        sp_p, p, v = sp.p_w_m, est.p_w_m, est.v_w_mps
        vx_w = self.x.update(sp_p[0] - p[0], v[0], dt, integrate_xy)
        vy_w = self.y.update(sp_p[1] - p[1], v[1], dt, integrate_xy)
        vz = self.z.update(sp_p[2] - p[2], v[2], dt)
        r = self.yaw.update(wrap_to_pi(sp.yaw_w_rad - est.yaw_w_rad), est.yaw_rate_radps, dt)
        vx_b, vy_b = world_to_body_xy(vx_w, vy_w, est.yaw_w_rad)
        lx, ly = self.x.gains.out_max, self.y.gains.out_max
        vx_b = lx if vx_b > lx else (-lx if -lx > vx_b else vx_b)    # clamped per body axis
        vy_b = ly if vy_b > ly else (-ly if -ly > vy_b else vy_b)
        return new_velocity_command((vx_b, vy_b, vz), r)

