"""AR.Drone 2.0 flight model (docs/simulator.md, "The model"; identified by Engel et al. 2012).

Pure and deterministic: no clock, no I/O; randomness only from the ``numpy.random.Generator``
passed in. State is world frame (x forward/east, y left/north, z up), metres, radians, seconds.

Per substep (semi-implicit Euler, >= 1 kHz)::

    tilt' = (tilt_ref - tilt) / tau_tilt                      roll and pitch, tilt_ref = u tilt_max
    a_xy_w = R(yaw) g (tan(pitch_fwd), tan(roll_left)) - drag (v_xy_w - wind_xy_w)
    vz' = (u_gaz vz_max - vz) / tau_vz        r' = (u_yaw_ccw r_max - r) / tau_r      yaw' = r

The drone's configurable limits (``tilt_max_rad``, ``vz_max_mps``, ``yaw_rate_max_radps``,
``altitude_max_m``: control:euler_angle_max, control_vz_max, control_yaw, altitude_max) start
at the factory values of ``params`` and change with :meth:`configure`, as an AT*CONFIG changes
them on the drone. Commands act ``command_delay_s`` after they are received. All-zero with the
hover flag (PCMD flag 0) is the onboard optical-flow hover:
``tilt_ref = -atan(v_est_b / (g t_brake))`` with a biased, noisy velocity estimate. After
``link_timeout_s`` without a command the drone hovers.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from mocapnav.core.simparams import VehicleParams
from mocapnav.core.frames import wrap_to_pi
from mocapnav.core.tilt import G_MPS2, HOVER, TiltCommand
from mocapnav.core.types import DroneMode
from mocapnav.sim.model.vehicle import VehicleModel

TAKEOFF_DONE_M = 0.05  # take-off reports done this close to its altitude


class ArdroneVehicle(VehicleModel):
    """One simulated AR.Drone. Feed it with :meth:`receive_*`, advance it with :meth:`step_to`."""

    def __init__(self, params: VehicleParams, rng: np.random.Generator,
                 p_w_m: tuple[float, float, float] = (0.0, 0.0, 0.0), yaw_w_rad: float = 0.0
                 ) -> None:
        self.p = params
        self.rng = rng
        super().__init__(p_w_m, yaw_w_rad)
        self.mode = DroneMode.LANDED
        self._cmd = HOVER
        self._pending: deque[tuple[float, object]] = deque()  # (apply time, command or mode)
        self._last_rx_s = -math.inf
        self._hover_bias = (0.0, 0.0)
        self._next_bias_s = 0.0
        self._hover_noise = (0.0, 0.0)
        self.commands_received = 0
        self.tilt_max_rad = params.tilt_max_rad
        self.vz_max_mps = params.vz_max_mps
        self.yaw_rate_max_radps = params.yaw_rate_max_radps
        self.altitude_max_m = params.altitude_max_m

    def configure(self, *, tilt_max_rad: float | None = None, vz_max_mps: float | None = None,
                  yaw_rate_max_radps: float | None = None,
                  altitude_max_m: float | None = None) -> None:
        """Set the limits a configuration changed (None: unchanged); PCMD fractions scale with
        them from the next substep on."""
        if tilt_max_rad is not None:
            self.tilt_max_rad = tilt_max_rad
        if vz_max_mps is not None:
            self.vz_max_mps = vz_max_mps
        if yaw_rate_max_radps is not None:
            self.yaw_rate_max_radps = yaw_rate_max_radps
        if altitude_max_m is not None:
            self.altitude_max_m = altitude_max_m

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
    def measured_velocity_b(self) -> tuple[float, float, float]:
        """What the drone's own optical flow reports (navdata vx, vy; body FLU, m/s): the true
        body velocity plus the slow bias and the noise of the onboard estimate."""
        vbx, vby = self.v_body()
        return (vbx + self._hover_bias[0] + self._hover_noise[0],
                vby + self._hover_bias[1] + self._hover_noise[1], self.vz_w_mps)

    # -- dynamics ---------------------------------------------------------------------------
    @property
    def draining(self) -> bool:
        return self.mode is not DroneMode.LANDED and self.mode is not DroneMode.EMERGENCY

    def _integrate(self, t_s: float, n: int, dt_s: float) -> None:
        self._draw_hover_noise(t_s)
        for _ in range(n):
            self.t_s += dt_s
            while self._pending and self._pending[0][0] <= self.t_s:
                self._apply(self._pending.popleft()[1])
            self._substep(dt_s)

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
        elif not fly and self.mode is DroneMode.EMERGENCY and self.z_w_m <= 0.0:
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
            self.vx_w_mps = self.vy_w_mps = self.vz_w_mps = self.yaw_rate_radps = 0.0
            self.roll_left_rad = self.pitch_fwd_rad = 0.0
            self.z_w_m = 0.0
            return
        if mode is DroneMode.EMERGENCY:
            self._emergency_substep(dt)
            return
        link_lost = self.t_s - self._last_rx_s > p.link_timeout_s
        cmd = self._cmd
        if mode is DroneMode.TAKING_OFF:
            # climb, easing in on the take-off altitude (the real drone settles at 0.7-1.0 m)
            onboard, r_ref = True, 0.0
            vz_ref = min(self.vz_max_mps, max(0.1, 0.7 * (p.takeoff_altitude_m - self.z_w_m)))
            if self.z_w_m >= p.takeoff_altitude_m - TAKEOFF_DONE_M:
                self.mode = DroneMode.HOVERING
        elif mode is DroneMode.LANDING:
            onboard, vz_ref, r_ref = True, -p.land_speed_mps, 0.0
        elif cmd.hover or link_lost:
            onboard, vz_ref, r_ref = True, 0.0, 0.0
            self.mode = DroneMode.HOVERING
        else:
            onboard = False
            vz_ref = cmd.gaz_cmd_norm * self.vz_max_mps
            r_ref = -cmd.yaw_cmd_norm * self.yaw_rate_max_radps   # AR.Drone yaw is + clockwise
            self.mode = DroneMode.FLYING
        if onboard:
            vbx, vby = self.v_body()
            ex = vbx + self._hover_bias[0] + self._hover_noise[0]
            ey = vby + self._hover_bias[1] + self._hover_noise[1]
            k = G_MPS2 * p.hover_brake_s
            fwd_ref = _clamp(-math.atan(ex / k), self.tilt_max_rad)
            left_ref = _clamp(-math.atan(ey / k), self.tilt_max_rad)
        else:
            fwd_ref = -cmd.pitch_cmd_norm * self.tilt_max_rad
            left_ref = -cmd.roll_cmd_norm * self.tilt_max_rad
        if self.z_w_m >= self.altitude_max_m and vz_ref > 0.0:
            vz_ref = 0.0
        self.pitch_fwd_rad += (fwd_ref - self.pitch_fwd_rad) * dt / p.tau_tilt_s
        self.roll_left_rad += (left_ref - self.roll_left_rad) * dt / p.tau_tilt_s
        c, s = math.cos(self.yaw_w_rad), math.sin(self.yaw_w_rad)
        afx = G_MPS2 * math.tan(self.pitch_fwd_rad)
        afy = G_MPS2 * math.tan(self.roll_left_rad)
        ax = c * afx - s * afy - p.drag_per_s * (self.vx_w_mps - self.wind_xy_w[0])
        ay = s * afx + c * afy - p.drag_per_s * (self.vy_w_mps - self.wind_xy_w[1])
        self.vx_w_mps += ax * dt
        self.vy_w_mps += ay * dt
        self.vz_w_mps += (vz_ref - self.vz_w_mps) * dt / p.tau_vz_s
        self.yaw_rate_radps += (r_ref - self.yaw_rate_radps) * dt / p.tau_yaw_s
        self.x_w_m += self.vx_w_mps * dt
        self.y_w_m += self.vy_w_mps * dt
        self.z_w_m += self.vz_w_mps * dt
        self.yaw_w_rad = wrap_to_pi(self.yaw_w_rad + self.yaw_rate_radps * dt)
        if self.z_w_m <= 0.0:
            self.z_w_m = 0.0
            if self.mode is DroneMode.LANDING:
                self.mode = DroneMode.LANDED
            self.vz_w_mps = max(0.0, self.vz_w_mps)

    def _emergency_substep(self, dt: float) -> None:
        if self.z_w_m <= 0.0:
            self.z_w_m = 0.0
            self.vx_w_mps = self.vy_w_mps = self.vz_w_mps = self.yaw_rate_radps = 0.0
            return
        self.vz_w_mps -= G_MPS2 * dt
        self.vx_w_mps -= self.p.drag_per_s * self.vx_w_mps * dt
        self.vy_w_mps -= self.p.drag_per_s * self.vy_w_mps * dt
        self.x_w_m += self.vx_w_mps * dt
        self.y_w_m += self.vy_w_mps * dt
        self.z_w_m = max(0.0, self.z_w_m + self.vz_w_mps * dt)


def _clamp(v: float, lim: float) -> float:
    return lim if v > lim else (max(v, -lim))
