"""The estimators that exist (``estimator.kind``) and the constant-velocity filter's parameters
(:mod:`mocapnav.core.estimator`), apart from the filters so that the config can check them
without those modules."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from mocapnav.core.checked import Checked, num

EstimatorKind = Literal["cv", "ekf"]
"""The estimators that exist: ``cv`` (constant velocity), ``ekf`` (attitude-driven EKF)."""

ESTIMATOR_KINDS: tuple[str, ...] = ("cv", "ekf")


@dataclass(frozen=True, slots=True)
class EstimatorParams(Checked):
    """Noise and timing: white-acceleration noise, measurement noise and the initial velocity
    uncertainty, for the position axes and for yaw; the coasting period."""

    accel_noise_xyz_mps2: tuple[float, float, float] = num((0.2, 0.2, 0.2), gt=0)
    accel_noise_yaw_radps2: float = num(0.1, gt=0)
    meas_sigma_xyz_m: tuple[float, float, float] = num((0.01, 0.01, 0.01), gt=0)
    meas_sigma_yaw_rad: float = num(0.01, gt=0)
    coast_period_s: float = num(0.03, gt=0)
    initial_vel_sigma_xyz_mps: tuple[float, float, float] = num((1.0, 1.0, 1.0), gt=0)
    initial_vel_sigma_yaw_radps: float = num(1.0, gt=0)
    # the outlier gate: a pose is refused when its position innovation is both improbable
    # (squared Mahalanobis distance over 3 degrees of freedom above gate_chi2) and large
    # (farther than gate_min_m from the prediction), or its yaw differs by more than
    # flip_max_rad (a flipped rigid body); after reset_after_rejections refusals in a row the
    # next pose re-initialises the filter (the drone really is elsewhere)
    gate_chi2: float = num(25.0, gt=0, le=1e6)
    gate_min_m: float = num(0.2, ge=0, le=100.0)
    flip_max_rad: float = num(0.8, gt=0, le=math.pi)
    reset_after_rejections: int = num(12, ge=1, le=100_000)
    # the vehicle's own velocity measurement's noise (m/s), for CoastingEstimator.vehicle_sample
    vehicle_velocity_sigma_mps: float = num(0.05, gt=0, le=100.0)

    @property
    def accel_noise_per_axis(self) -> tuple[float, float, float, float]:
        """(x, y, z) in m/s^2, then yaw in rad/s^2: the filter's state order."""
        return (*self.accel_noise_xyz_mps2, self.accel_noise_yaw_radps2)

    @property
    def meas_sigma_per_axis(self) -> tuple[float, float, float, float]:
        """(x, y, z) in m, then yaw in rad."""
        return (*self.meas_sigma_xyz_m, self.meas_sigma_yaw_rad)

    @property
    def initial_vel_sigma_per_axis(self) -> tuple[float, float, float, float]:
        """(x, y, z) in m/s, then the yaw rate in rad/s."""
        return (*self.initial_vel_sigma_xyz_mps, self.initial_vel_sigma_yaw_radps)
