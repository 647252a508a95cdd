"""The simulated AR.Drone's own sensors: what its full navdata reports (docs/simulator.md,
"Full navdata").

Pure: time is an argument, randomness only from the ``numpy.random.Generator`` passed in (its
own stream, so that reading the sensors never changes the flight). Each :meth:`ArdroneSensors.read`
samples the vehicle's true state and returns what the drone's sensors say, in the drone's
conventions (body front-right-down, theta + nose up, phi + right wing down):

- accelerometers: the specific force ``R_wb^T (a_w - g_w)``, ``a_w`` the velocity's change
  since the previous read, plus a constant bias per axis (drawn once) and white noise;
- gyroscopes: the body rates from the Euler angles' change since the previous read, plus a
  constant bias per axis and white noise;
- the accelerometers' tilt (the Euler-angles option): ``atan2`` of the noisy specific force,
  right only at rest, as on the drone (in flight drag tilts it);
- ultrasound: the height above the highest surface its beam reaches (the floor, or the top of a
  :class:`Surface` overlapping the footprint of its cone), plus noise; closer than
  ``us_min_range_m`` it reads that minimum, farther than ``us_max_range_m`` there is no echo and
  it holds its last reading;
- optical flow: the vehicle model's own velocity measurement
  (:meth:`~mocapnav.sim.model.ardrone.ArdroneVehicle.measured_velocity_b`: the slowly
  changing bias and the noise of the onboard hover), the same one demo navdata carries.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mocapnav.core.avoidance import clearance_m
from mocapnav.core.checked import Checked, num
from mocapnav.core.tilt import G_MPS2
from mocapnav.core.types import Obstacle
from mocapnav.sim.model.ardrone import ArdroneVehicle

@dataclass(frozen=True, slots=True)
class SensorParams(Checked):
    """Noise and limits of the drone's sensors (SI units in the names). The defaults are of
    the AR.Drone 2.0's class of MEMS sensors: the real capture at rest shows gyro offsets of
    about 0.1 deg/s (0.002 rad/s) and accelerometer errors of a few tens of milli-g."""

    accel_noise_mps2: float = num(0.05, ge=0, le=10.0)
    accel_bias_mps2: float = num(0.2, ge=0, le=10.0)        # each axis uniform in +-this
    gyro_noise_radps: float = num(0.003, ge=0, le=1.0)
    gyro_bias_radps: float = num(0.003, ge=0, le=1.0)       # each axis uniform in +-this
    us_noise_m: float = num(0.005, ge=0, le=1.0)
    us_min_range_m: float = num(0.25, ge=0, le=10.0)         # the capture, landed: 243 mm
    us_max_range_m: float = num(6.0, gt=0, le=100.0)
    us_half_beam_rad: float = num(0.45, gt=0, lt=1.5)        # the cone's half angle


@dataclass(frozen=True, slots=True)
class Surface:
    """Something the ultrasound can see below it: a box (world frame) whose top is
    ``top_m`` above the floor."""

    box: Obstacle
    top_m: float


@dataclass(frozen=True, slots=True)
class SensorReading:
    """One read of every sensor at ``t_s``, in the drone's conventions (body FRD; theta + nose
    up, phi + right wing down, psi + clockwise): what its full-navdata options carry."""

    t_s: float
    specific_force_b_frd_mps2: tuple[float, float, float]
    rates_b_frd_radps: tuple[float, float, float]
    tilt_theta_rad: float          # the accelerometers' tilt (Euler-angles option)
    tilt_phi_rad: float
    ultrasound_m: float
    vz_up_mps: float               # the drone's vertical speed estimate
    v_flow_b_frd_mps: tuple[float, float, float]   # optical flow
    theta_rad: float               # the attitude at the capture
    phi_rad: float
    psi_rad: float


def _body_of_world(v: tuple[float, float, float], roll: float, pitch: float, yaw: float
                   ) -> tuple[float, float, float]:
    """``R^T v`` for ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (FLU body in the z-up world)."""
    cy, sy = math.cos(yaw), math.sin(yaw)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cr, sr = math.cos(roll), math.sin(roll)
    x = cy * v[0] + sy * v[1]                 # Rz^T
    y = -sy * v[0] + cy * v[1]
    x, z = cp * x - sp * v[2], sp * x + cp * v[2]   # Ry^T
    return (x, cr * y + sr * z, -sr * y + cr * z)   # Rx^T


class ArdroneSensors:
    """The sensors of one simulated AR.Drone; call :meth:`read` at each full-navdata packet."""

    def __init__(self, params: SensorParams, rng: np.random.Generator,
                 surfaces: Sequence[Surface] = ()) -> None:
        self.p = params
        self.rng = rng
        self.surfaces = tuple(surfaces)
        self.accel_bias_b_frd = tuple(float(b) for b in rng.uniform(
            -params.accel_bias_mps2, params.accel_bias_mps2, 3))
        self.gyro_bias_b_frd = tuple(float(b) for b in rng.uniform(
            -params.gyro_bias_radps, params.gyro_bias_radps, 3))
        self._last: tuple[float, tuple[float, ...], tuple[float, ...]] | None = None
        self._us_m = params.us_min_range_m

    def ultrasound_m(self, x_w_m: float, y_w_m: float, z_w_m: float) -> float:
        """The range the ultrasound reads at that position (noise included); the tilt does not
        matter while it is inside the beam (the nearest echo is straight below)."""
        p = self.p
        floor = 0.0
        footprint_m = max(0.0, z_w_m) * math.tan(p.us_half_beam_rad)
        for s in self.surfaces:
            if s.top_m < z_w_m and clearance_m(x_w_m, y_w_m, s.box, footprint_m) < 0.0:
                floor = max(floor, s.top_m)
        height = z_w_m - floor
        if height > p.us_max_range_m:
            return self._us_m                     # no echo: the last reading holds
        noise = p.us_noise_m * float(self.rng.standard_normal()) if p.us_noise_m else 0.0
        self._us_m = max(p.us_min_range_m, height + noise)
        return self._us_m

    def read(self, vehicle: ArdroneVehicle, t_s: float) -> SensorReading:
        """Every sensor at ``t_s`` (seconds), the vehicle already advanced there."""
        p, rng = self.p, self.rng
        roll, pitch, yaw = -vehicle.roll_left_rad, vehicle.pitch_fwd_rad, vehicle.yaw_w_rad
        angles = (roll, pitch, yaw)
        v_w = (vehicle.vx_w_mps, vehicle.vy_w_mps, vehicle.vz_w_mps)
        a_w = (0.0, 0.0, 0.0)
        rates_flu = (0.0, 0.0, 0.0)
        if self._last is not None and t_s > self._last[0]:
            dt = t_s - self._last[0]
            a_w = tuple((v - u) / dt for v, u in zip(v_w, self._last[1]))  # type: ignore
            d_roll = (roll - self._last[2][0]) / dt
            d_pitch = (pitch - self._last[2][1]) / dt
            d_yaw = math.remainder(yaw - self._last[2][2], math.tau) / dt
            cr, sr = math.cos(roll), math.sin(roll)
            cp, sp = math.cos(pitch), math.sin(pitch)
            rates_flu = (d_roll - d_yaw * sp,                 # Euler rates -> body rates (ZYX)
                         d_pitch * cr + d_yaw * sr * cp,
                         -d_pitch * sr + d_yaw * cr * cp)
        self._last = (t_s, v_w, angles)
        f_flu = _body_of_world((a_w[0], a_w[1], a_w[2] + G_MPS2), roll, pitch, yaw)
        n_a = rng.standard_normal(3) * p.accel_noise_mps2
        n_g = rng.standard_normal(3) * p.gyro_noise_radps
        b_a, b_g = self.accel_bias_b_frd, self.gyro_bias_b_frd
        f_frd = (f_flu[0] + b_a[0] + float(n_a[0]), -f_flu[1] + b_a[1] + float(n_a[1]),
                 -f_flu[2] + b_a[2] + float(n_a[2]))
        w_frd = (rates_flu[0] + b_g[0] + float(n_g[0]), -rates_flu[1] + b_g[1] + float(n_g[1]),
                 -rates_flu[2] + b_g[2] + float(n_g[2]))
        us = self.ultrasound_m(vehicle.x_w_m, vehicle.y_w_m, vehicle.z_w_m)
        v_fwd, v_left, _ = vehicle.measured_velocity_b()
        return SensorReading(
            t_s=t_s, specific_force_b_frd_mps2=f_frd, rates_b_frd_radps=w_frd,
            tilt_theta_rad=math.atan2(f_frd[0], -f_frd[2]),
            tilt_phi_rad=math.atan2(-f_frd[1], -f_frd[2]),
            ultrasound_m=us, vz_up_mps=vehicle.vz_w_mps,
            v_flow_b_frd_mps=(v_fwd, -v_left, -vehicle.vz_w_mps),
            theta_rad=-pitch, phi_rad=roll, psi_rad=-yaw)
