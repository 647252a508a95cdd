"""AR.Drone 2.0 flight model (docs: shared simulator-model, identified by Engel et al. 2012).

Pure and deterministic: no clock, no I/O; randomness only from the ``numpy.random.Generator``
passed in. State is world frame (x forward/east, y left/north, z up), metres, radians, seconds.

Per substep (semi-implicit Euler, >= 1 kHz)::

    tilt' = (tilt_ref - tilt) / tau_tilt                      roll and pitch, tilt_ref = u tilt_max
    a_xy_w = R(yaw) g (tan(pitch_fwd), tan(roll_left)) - drag (v_xy_w - wind_xy_w)
    vz' = (u_gaz vz_max - vz) / tau_vz        r' = (u_yaw_ccw r_max - r) / tau_r      yaw' = r

Commands act ``command_delay_s`` after they are received. All-zero with the hover flag (PCMD
flag 0) is the onboard optical-flow hover: ``tilt_ref = -atan(v_est_b / (g t_brake))`` with a
biased, noisy velocity estimate. After ``link_timeout_s`` without a command the drone hovers.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mocapnav.config import VehicleParams
from mocapnav.core.frames import wrap_to_pi
from mocapnav.core.tilt import G_MPS2, HOVER, TiltCommand
from mocapnav.core.types import DroneMode

TAKEOFF_DONE_M = 0.05  # take-off reports done this close to its altitude


class Vehicle:
    """One simulated AR.Drone. Feed it with :meth:`receive_*`, advance it with :meth:`step_to`."""

    def __init__(self, params: VehicleParams, rng: np.random.Generator,
                 p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw_w_rad: float = 0.0
                 ) -> None:
        self.p = params
        self.rng = rng
        self.t_s = 0.0
        self.x, self.y, self.z = p_w_m
        self.vx = self.vy = self.vz = 0.0
        self.roll_left = self.pitch_fwd = 0.0   # tilt angles, rad: + rolls left, + noses down
        self.yaw = wrap_to_pi(yaw_w_rad)
        self.r = 0.0
        self.mode = DroneMode.LANDED
        self.battery_pct = 100.0
        self.wind_xy_w = (0.0, 0.0)
        self._cmd = HOVER
        self._pending: deque[tuple[float, object]] = deque()  # (apply time, command or mode)
        self._last_rx_s = -math.inf
        self._hover_bias = (0.0, 0.0)
        self._next_bias_s = 0.0
        self._hover_noise = (0.0, 0.0)
        self.commands_received = 0

    # -- inputs (AR.Drone semantics) -------------------------------------------------------
    def receive_pcmd(self, t_s: float, cmd: TiltCommand) -> None:
        self._pending.append((t_s + self.p.command_delay_s, cmd))
        self._last_rx_s = t_s
        self.commands_received += 1

    def receive_ref(self, t_s: float, fly: bool, emergency: bool) -> None:
        """REF is a level: ``fly`` True asks for flight (take off if landed), False to land;
        ``emergency`` True cuts the motors."""
        self._last_rx_s = t_s
        self._pending.append((t_s + self.p.command_delay_s, ("ref", fly, emergency)))

    # -- outputs ----------------------------------------------------------------------------
    @property
    def airborne(self) -> bool:
        return self.z > 0.0 and self.mode is not DroneMode.LANDED

    def measured_velocity_b(self) -> tuple[float, float, float]:
        """What the drone's own optical flow reports (navdata vx, vy; body FLU, m/s): the true
        body velocity plus the slow bias and the noise of the onboard estimate."""
        vbx, vby = self.v_body()
        return (vbx + self._hover_bias[0] + self._hover_noise[0],
                vby + self._hover_bias[1] + self._hover_noise[1], self.vz)

    def v_body(self) -> tuple[float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return (c * self.vx + s * self.vy, -s * self.vx + c * self.vy)

    # -- dynamics ---------------------------------------------------------------------------
    def step_to(self, t_s: float) -> None:
        """Integrate from the current time to ``t_s`` (seconds) in substeps <= substep_s."""
        span = t_s - self.t_s
        if span <= 0.0:
            return
        n = max(1, math.ceil(span / self.p.substep_s - 1e-9))
        dt = span / n
        self._draw_hover_noise(t_s)
        for _ in range(n):
            self.t_s += dt
            while self._pending and self._pending[0][0] <= self.t_s:
                self._apply(self._pending.popleft()[1])
            self._substep(dt)
        if self.mode is not DroneMode.LANDED and self.mode is not DroneMode.EMERGENCY:
            self.battery_pct = max(0.0, self.battery_pct - self.p.battery_drain_pct_per_s * span)

    def _apply(self, item: object) -> None:
        if isinstance(item, TiltCommand):
            self._cmd = item
            return
        _, fly, emergency = item  # type: ignore[misc]
        if emergency:
            if self.mode is not DroneMode.LANDED:
                self.mode = DroneMode.EMERGENCY
            return
        if fly and self.mode in (DroneMode.LANDED,):
            self.mode = DroneMode.TAKING_OFF
            self._cmd = HOVER
        elif not fly and self.mode in (DroneMode.FLYING, DroneMode.HOVERING,
                                       DroneMode.TAKING_OFF):
            self.mode = DroneMode.LANDING
        elif not fly and self.mode is DroneMode.EMERGENCY and self.z <= 0.0:
            self.mode = DroneMode.LANDED  # REF without the emergency bit resets after a crash

    def _draw_hover_noise(self, t_s: float) -> None:
        p = self.p
        if t_s >= self._next_bias_s:
            b = self.rng.uniform(-p.hover_bias_mps, p.hover_bias_mps, 2)
            self._hover_bias = (float(b[0]), float(b[1]))
            self._next_bias_s = t_s + p.hover_bias_period_s
        n = self.rng.uniform(-p.hover_noise_mps, p.hover_noise_mps, 2)
        self._hover_noise = (float(n[0]), float(n[1]))

    def _substep(self, dt: float) -> None:
        p = self.p
        mode = self.mode
        if mode is DroneMode.LANDED:
            self.vx = self.vy = self.vz = self.r = 0.0
            self.roll_left = self.pitch_fwd = 0.0
            self.z = 0.0
            return
        if mode is DroneMode.EMERGENCY:
            self._emergency_substep(dt)
            return
        link_lost = self.t_s - self._last_rx_s > p.link_timeout_s
        cmd = self._cmd
        if mode is DroneMode.TAKING_OFF:
            # climb, easing in on the take-off altitude (the real drone settles at 0.7-1.0 m)
            onboard, r_ref = True, 0.0
            vz_ref = min(p.vz_max_mps, max(0.1, 0.7 * (p.takeoff_altitude_m - self.z)))
            if self.z >= p.takeoff_altitude_m - TAKEOFF_DONE_M:
                self.mode = DroneMode.HOVERING
        elif mode is DroneMode.LANDING:
            onboard, vz_ref, r_ref = True, -p.land_speed_mps, 0.0
        elif cmd.hover or link_lost:
            onboard, vz_ref, r_ref = True, 0.0, 0.0
            self.mode = DroneMode.HOVERING
        else:
            onboard = False
            vz_ref = cmd.gaz * p.vz_max_mps
            r_ref = -cmd.yaw * p.yaw_rate_max_radps   # AR.Drone yaw is + clockwise
            self.mode = DroneMode.FLYING
        if onboard:
            vbx, vby = self.v_body()
            ex = vbx + self._hover_bias[0] + self._hover_noise[0]
            ey = vby + self._hover_bias[1] + self._hover_noise[1]
            k = G_MPS2 * p.hover_brake_s
            fwd_ref = _clamp(-math.atan(ex / k), p.tilt_max_rad)
            left_ref = _clamp(-math.atan(ey / k), p.tilt_max_rad)
        else:
            fwd_ref = -cmd.pitch * p.tilt_max_rad
            left_ref = -cmd.roll * p.tilt_max_rad
        if self.z >= p.altitude_max_m and vz_ref > 0.0:
            vz_ref = 0.0
        self.pitch_fwd += (fwd_ref - self.pitch_fwd) * dt / p.tau_tilt_s
        self.roll_left += (left_ref - self.roll_left) * dt / p.tau_tilt_s
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        afx = G_MPS2 * math.tan(self.pitch_fwd)
        afy = G_MPS2 * math.tan(self.roll_left)
        ax = c * afx - s * afy - p.drag_per_s * (self.vx - self.wind_xy_w[0])
        ay = s * afx + c * afy - p.drag_per_s * (self.vy - self.wind_xy_w[1])
        self.vx += ax * dt
        self.vy += ay * dt
        self.vz += (vz_ref - self.vz) * dt / p.tau_vz_s
        self.r += (r_ref - self.r) * dt / p.tau_yaw_s
        self.x += self.vx * dt
        self.y += self.vy * dt
        self.z += self.vz * dt
        self.yaw = wrap_to_pi(self.yaw + self.r * dt)
        if self.z <= 0.0:
            self.z = 0.0
            if self.mode is DroneMode.LANDING:
                self.mode = DroneMode.LANDED
            self.vz = max(0.0, self.vz)

    def _emergency_substep(self, dt: float) -> None:
        if self.z <= 0.0:
            self.z = 0.0
            self.vx = self.vy = self.vz = self.r = 0.0
            return
        self.vz -= G_MPS2 * dt
        self.vx -= self.p.drag_per_s * self.vx * dt
        self.vy -= self.p.drag_per_s * self.vy * dt
        self.x += self.vx * dt
        self.y += self.vy * dt
        self.z = max(0.0, self.z + self.vz * dt)


def _clamp(v: float, lim: float) -> float:
    return lim if v > lim else (max(v, -lim))
